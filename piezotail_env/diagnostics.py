"""Cycle statistics: one definition of every mean and amplitude, used by
:meth:`piezotail_env.simulate.SimulationResult.summary` and by the environment.

A *window* is a run of consecutive steps (the last full cycles of a run, or one env step); its
records are a :class:`~piezotail_env.solvers.base.Trajectory` of the window's new levels, and the
level just before the window is its *start*. The definitions (docs/model.md, section
"Cycle statistics"):

* a **mean** is the mean over the window's steps of the value at each step's new level; over whole
  periods of a periodic signal this is the trapezoidal rule (spectrally accurate);
* the **harvested power** is the mean over the steps of ((V^n + V^{n+1}) / 2)^2 / R with the
  step-averaged voltage: exactly the energy the trapezoidal circuit update (eq. 35) dissipates in
  R per step. Nodal V^2 / R would count the decaying (-1)^n ringing of that update after a sudden
  change of R (when dt >> R C_p) as harvest; the RMS voltage uses the same step averages;
* the **energy-balance residual** (root - electrical - damping - fluid) / root compares per-level
  powers throughout, tau theta_t, q_t^T C q_t, the fluid solver's power and V^2 / R at the levels
  (the fluid solvers report their power per level; mixing in the step-averaged harvest would add
  an O((omega dt)^2) mismatch of its own);
* an **amplitude** is half the peak-to-peak excursion of the samples of the start and the window,
  each extreme refined by the parabola through it and its two neighbours;
* the **tip amplitude ratio** A / A_inf is the peak-to-peak inertial trailing-edge excursion
  Z = -c sin(theta) + w(c) cos(theta) over that of the rigid tail, 2 c sin(theta_0).

No Gymnasium here.
"""

from __future__ import annotations

import math

import numpy as np

from piezotail_env.config import TailConfig
from piezotail_env.solvers.base import Trajectory

__all__ = ["amplitude", "extremum", "window_statistics"]


def extremum(y: np.ndarray, largest: bool) -> float:
    """Max (or min) of samples, refined by a parabola through the extreme sample and neighbours."""
    j = int(np.argmax(y) if largest else np.argmin(y))
    if 0 < j < len(y) - 1:
        a, b, c = y[j - 1], y[j], y[j + 1]
        den = a - 2.0 * b + c
        if den != 0.0:
            return float(b - 0.125 * (c - a) ** 2 / den)
    return float(y[j])


def amplitude(y: np.ndarray) -> float:
    """Half the peak-to-peak excursion (parabolic peak refinement); 0 for fewer than 3 samples."""
    if y.size < 3:
        return 0.0
    return 0.5 * (extremum(y, True) - extremum(y, False))


def window_statistics(
    window: Trajectory,
    theta: np.ndarray,
    start: Trajectory,
    theta_start: float,
    config: TailConfig,
    load_resistance_ohm: float,
    pitch_amplitude_rad: float,
    damping: np.ndarray | None = None,
    theta_dot: np.ndarray | None = None,
) -> dict[str, float]:
    """Means and amplitudes of one window (SI units, see the module docstring).

    :param window: the records of the window's steps (n >= 1 rows).
    :param theta: root pitch at the window's new levels (n,), rad.
    :param start: the record of the level before the window (one row).
    :param theta_start: root pitch at that level (rad).
    :param load_resistance_ohm: R over the window (Ohm).
    :param pitch_amplitude_rad: commanded theta_0, the scale of A_inf (rad).
    :param damping: structural damping matrix C; with ``theta_dot`` (n,) the root and damping
        powers and the energy-balance residual are added.
    :return: ``thrust_n``, ``lateral_force_amplitude_n``, ``input_power_w``, ``fluid_power_w``,
        ``propulsive_power_w``, ``harvested_power_w``, ``voltage_rms_v``, ``voltage_amplitude_v``,
        ``te_slope_amplitude_rad``, ``tip_deflection_amplitude_m``, ``tip_amplitude_ratio``,
        ``max_wake_circulation`` (m^2/s), ``mean_newton_iterations``; with ``damping``:
        ``root_power_w``, ``damping_power_w``, ``energy_balance_residual``
        ((root - harvested - damping - fluid) / root).
    """
    n = len(window)
    if n < 1:
        raise ValueError("a statistics window needs at least one step")
    v_all = np.concatenate([start.voltage[-1:], window.voltage])
    v_mid = 0.5 * (v_all[:-1] + v_all[1:])
    v2 = float(np.mean(v_mid**2))
    c = config.chord_m
    nd = window.q.shape[1]
    th_all = np.concatenate([[theta_start], theta])
    if nd:
        w_tip = np.concatenate([start.q[-1:, -2], window.q[:, -2]])
        slope = np.concatenate([start.q[-1:, -1], window.q[:, -1]])
    else:
        w_tip = slope = np.zeros(n + 1)
    z = -c * np.sin(th_all) + w_tip * np.cos(th_all)
    lateral = np.concatenate([start.lateral_force[-1:], window.lateral_force])
    a_rigid = 2.0 * c * math.sin(pitch_amplitude_rad)
    a_tip = extremum(z, True) - extremum(z, False) if z.size >= 3 else float(np.ptp(z))
    out = {
        "thrust_n": float(np.mean(window.thrust)),
        "lateral_force_amplitude_n": amplitude(lateral),
        "input_power_w": float(np.mean(window.input_power)),
        "fluid_power_w": float(np.mean(window.fluid_power)),
        "propulsive_power_w": float(np.mean(window.propulsive_power)),
        "harvested_power_w": v2 / load_resistance_ohm,
        "voltage_rms_v": math.sqrt(v2),
        "voltage_amplitude_v": amplitude(v_all),
        "te_slope_amplitude_rad": amplitude(slope),
        "tip_deflection_amplitude_m": amplitude(w_tip),
        "tip_amplitude_ratio": a_tip / a_rigid if a_rigid != 0.0 else 0.0,
        "max_wake_circulation": float(
            max(np.max(window.max_wake_circulation), start.max_wake_circulation[-1])
        ),
        "mean_newton_iterations": float(np.mean(window.newton_iterations)),
    }
    if damping is not None and theta_dot is not None:
        p_root = float(np.mean(window.root_torque * theta_dot))
        p_damp = float(np.mean(np.einsum("ti,ij,tj->t", window.v, damping, window.v))) if nd else 0.0
        # the balance compares per-level powers throughout (the fluid solvers report theirs per
        # level), so the electrical term here is the per-level V^2 / R, not the step-averaged harvest
        p_el = float(np.mean(window.voltage**2)) / load_resistance_ohm
        p_fluid = out["fluid_power_w"]
        scale = max(abs(p_root), abs(p_el) + abs(p_damp) + abs(p_fluid), 1e-300)
        out["root_power_w"] = p_root
        out["damping_power_w"] = p_damp
        out["energy_balance_residual"] = (p_root - p_el - p_damp - p_fluid) / scale
    return out
