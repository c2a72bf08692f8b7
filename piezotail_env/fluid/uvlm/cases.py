"""Canned UVLM runs of a rigid flat plate, shared by the tests, the convergence study
(``benchmarks/uvlm_convergence.py``) and ``docs/validation.md``.

* :func:`steady_lift_slope` - plate held at a small angle until the wake is steady;
* :func:`impulsive_start` - plate started impulsively at a fixed angle (Wagner's problem);
* :func:`pitching_means` - plate pitching harmonically about its leading edge; cycle means.
"""

from __future__ import annotations

import math

import numpy as np

from piezotail_env.config import TailConfig
from piezotail_env.fluid.uvlm.solver import UVLMSolver

__all__ = ["plate", "steady_lift_slope", "impulsive_start", "pitching_means"]


def plate(aspect_ratio: float, nx: int = 8, ny: int = 10, chord_m: float = 0.09) -> TailConfig:
    """A rigid flat plate of the given aspect ratio, otherwise the paper's flow."""
    return TailConfig(
        rigid=True, chord_m=chord_m, span_m=chord_m * aspect_ratio, n_chordwise=nx, n_spanwise=ny
    )


def _q_ref(cfg: TailConfig) -> float:
    return 0.5 * cfg.fluid_density * cfg.freestream_speed_m_s**2 * cfg.span_m * cfg.chord_m


def steady_lift_slope(
    cfg: TailConfig, angle_rad: float = math.radians(1.0), wake_chords: float = 100.0, **solver_kw
) -> float:
    """dC_L/d(alpha) (1/rad) of the plate held at ``angle_rad`` (nose up), C_L = F_Z / (q b c).

    Uses long time steps (U dt = 2 c; the steady answer does not depend on dt) and a wake of
    ``wake_chords`` chords so that the starting vortex is far away.
    """
    udt = 2.0
    dt = udt * cfg.chord_m / cfg.freestream_speed_m_s
    s = UVLMSolver(cfg, dt, wake_length_chords=wake_chords, **solver_kw)
    res = None
    for _ in range(int(wake_chords / udt) + 5):
        res = s.step(angle_rad, 0.0)
    assert res is not None  # the loop runs at least 5 steps
    return res.lateral_force_n / (_q_ref(cfg) * angle_rad)


def impulsive_start(
    cfg: TailConfig, angle_rad: float, n_steps: int, dt: float | None = None, **solver_kw
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Lift history of an impulsive start at ``angle_rad``.

    :return: (s, C_L, Gamma_total): s = U t / (c/2) at each step's new time level, C_L = F_Z/(q b c),
        and the total bound circulation at mid-span (sum over the chordwise rings).
    """
    dt = cfg.paper_time_step_s if dt is None else dt
    length = n_steps * cfg.freestream_speed_m_s * dt / cfg.chord_m + 1.0
    s = UVLMSolver(cfg, dt, wake_length_chords=length, **solver_kw)
    cl = np.empty(n_steps)
    gam = np.empty(n_steps)
    for n in range(n_steps):
        r = s.step(angle_rad, 0.0)
        cl[n] = r.lateral_force_n / _q_ref(cfg)
        gam[n] = r.bound_circulation[-1, cfg.n_spanwise // 2]
    sv = 2.0 * cfg.freestream_speed_m_s * dt * np.arange(1, n_steps + 1) / cfg.chord_m
    return sv, cl, gam


def pitching_means(
    cfg: TailConfig,
    k: float,
    amplitude_rad: float,
    steps_per_period: int | None = 64,
    periods: int = 4,
    dt: float | None = None,
    **solver_kw,
) -> dict:
    """Rigid plate pitching theta = A sin(omega t) about its leading edge; means over the last
    period.

    :param k: reduced frequency omega c / (2 U).
    :param steps_per_period: time steps per period (``None``: use ``dt`` or the paper's dt).
    :return: dict with ``C_T``, ``C_P`` (input power), ``C_P_fluid``, ``eta``, ``C_L_amp`` (max
        |C_L| over the last period), ``max_wake_gamma`` and the solver.
    """
    f = cfg.frequency_hz(k)
    w = 2.0 * math.pi * f
    if steps_per_period is not None:
        n_per = int(steps_per_period)
        dt = 1.0 / (f * n_per)
    else:
        dt = cfg.paper_time_step_s if dt is None else dt
        n_per = int(round(1.0 / (f * dt)))
    s = UVLMSolver(cfg, dt, **solver_kw)
    n_tot = n_per * periods
    thrust = np.empty(n_tot)
    power = np.empty(n_tot)
    fpower = np.empty(n_tot)
    lat = np.empty(n_tot)
    for n in range(n_tot):
        t = (n + 1) * dt
        r = s.step(amplitude_rad * math.sin(w * t), amplitude_rad * w * math.cos(w * t))
        thrust[n] = r.thrust_n
        power[n] = r.input_power_w
        fpower[n] = r.fluid_power_w
        lat[n] = r.lateral_force_n
    qa = _q_ref(cfg)
    u = cfg.freestream_speed_m_s
    sl = slice(n_tot - n_per, n_tot)
    ct = thrust[sl].mean() / qa
    cp = power[sl].mean() / (qa * u)
    return {
        "C_T": float(ct),
        "C_P": float(cp),
        "C_P_fluid": float(fpower[sl].mean() / (qa * u)),
        "eta": float(ct / cp) if cp != 0 else float("nan"),
        "C_L_amp": float(np.abs(lat[sl]).max() / qa),
        "max_wake_gamma": s.max_wake_circulation(),
        "solver": s,
    }
