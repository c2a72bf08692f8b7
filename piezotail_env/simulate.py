"""The solver API: ``simulate(config, ...)`` -> :class:`SimulationResult`.

No Gymnasium here: this is the physics entry point used by the CLI, sweeps and the figures. A run
advances a solver of the registry (:func:`piezotail_env.solvers.registry.make_solver`, any
fidelity) under the prescribed root pitch of :mod:`piezotail_env.kinematics`; ``fluid="none"`` is
in vacuo. The steady-cycle summary is :func:`piezotail_env.diagnostics.window_statistics`, the
same statistics the environment reports.
"""

from __future__ import annotations

import csv
import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from piezotail_env._version import __version__
from piezotail_env.config import TailConfig
from piezotail_env.diagnostics import window_statistics
from piezotail_env.kinematics import HarmonicPitch
from piezotail_env.solvers.base import Trajectory
from piezotail_env.solvers.registry import FIDELITIES, FLUID_MODELS, fidelity_info, make_solver
from piezotail_env.structure.beam import build_beam
from piezotail_env.structure.electrics import harvested_power_w

__all__ = [
    "FIDELITIES",
    "FLUID_MODELS",
    "MAX_FREQUENCY_HZ",
    "MIN_STEPS_PER_PERIOD",
    "SimulationResult",
    "default_time_step",
    "simulate",
    "steps_per_cycle",
]

#: Fewest time steps per pitch period of the default time step (docs/model.md, convergence study).
MIN_STEPS_PER_PERIOD = 96
#: The most time steps one simulate() call takes (the CLI's limit too).
MAX_STEPS = 10_000_000
#: Highest pitch frequency accepted (Hz). The default time step is converged to 0.5 % up to here.
MAX_FREQUENCY_HZ = 25.0


def default_time_step(config: TailConfig, frequency_hz: float) -> float:
    """Default dt (s): the paper's U dt / c = 1/(4 N_x + 1), refined to at least
    ``MIN_STEPS_PER_PERIOD`` steps per period and to a whole number of steps per period."""
    period = 1.0 / frequency_hz
    n = max(MIN_STEPS_PER_PERIOD, math.ceil(period / config.paper_time_step_s - 1e-9))
    return period / n


#: The environment's fewest solver steps per flapping cycle on a variable-step fidelity, and the
#: reduced frequency above which they grow in proportion to k (docs/accurate.md, "Time step").
ENV_STEPS_PER_CYCLE = 48
ENV_STEP_KNEE_REDUCED_FREQUENCY = 7.0


def steps_per_cycle(
    config: TailConfig,
    frequency_hz: float,
    minimum: int = ENV_STEPS_PER_CYCLE,
    knee_reduced_frequency: float = ENV_STEP_KNEE_REDUCED_FREQUENCY,
) -> int:
    """Solver steps per flapping cycle of the environment's variable step: ``minimum`` up to the
    reduced frequency k = omega c / (2 U_inf) = ``knee_reduced_frequency``, ceil(minimum k / knee)
    above it (77 at 13 Hz on the paper's tail). The UVLM's input power converges at first order in
    dt with an error that grows with k (docs/validation.md); at a fixed 48 steps per cycle the bare
    tail's input power at k = 11 is 12.9 % below the reference's, with this rule 8.0 %."""
    k = config.reduced_frequency(frequency_hz)
    return max(int(minimum), math.ceil(minimum * k / knee_reduced_frequency - 1e-9))


def _check_real(name: str, value: Any, lo: float, hi: float, lo_open: bool = True) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise ValueError(f"{name} must be a real number, got {value!r}")
    v = float(value)
    ok = math.isfinite(v) and (v > lo if lo_open else v >= lo) and v <= hi
    if not ok:
        left = "(" if lo_open else "["
        raise ValueError(f"{name} must be in {left}{lo:g}, {hi:g}], got {value!r}")
    return v


def _check_count(name: str, value: Any, lo: int, hi: int) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
        raise ValueError(f"{name} must be an integer in [{lo}, {hi}], got {value!r}")
    if not lo <= int(value) <= hi:
        raise ValueError(f"{name} must be an integer in [{lo}, {hi}], got {value!r}")
    return int(value)


def _filled(history: np.ndarray | None) -> np.ndarray:
    """A load history of a constructed :class:`SimulationResult` (``__post_init__`` fills None with zeros)."""
    assert history is not None, "SimulationResult.__post_init__ fills the load histories"
    return history


@dataclass
class SimulationResult:
    """Time histories of one run and their steady-cycle summary (SI units throughout).

    Arrays have one entry per time level (``n_steps + 1``). ``q`` holds the beam DOFs
    [w_1, w'_1, ..., w_N, w'_N] in the rotating frame.
    """

    config: TailConfig
    frequency_hz: float
    pitch_amplitude_deg: float
    load_resistance_ohm: float
    cycles: int
    average_cycles: int
    dt: float
    fluid: str
    t: np.ndarray
    theta: np.ndarray
    theta_dot: np.ndarray
    theta_ddot: np.ndarray
    q: np.ndarray
    q_dot: np.ndarray
    voltage: np.ndarray
    root_torque: np.ndarray
    wake: str = "prescribed"
    fidelity: str = "reference"
    thrust: np.ndarray | None = None
    lateral_force: np.ndarray | None = None
    input_power: np.ndarray | None = None
    fluid_power: np.ndarray | None = None
    propulsive_power: np.ndarray | None = None
    newton_iterations: np.ndarray | None = None
    max_wake_circulation: np.ndarray | None = None
    wake_circulation: np.ndarray | None = None
    wake_vertices: np.ndarray | None = None
    extras: dict[str, np.ndarray] = field(default_factory=dict)

    def __post_init__(self) -> None:
        for name in ("thrust", "lateral_force", "input_power", "fluid_power", "propulsive_power",
                     "newton_iterations", "max_wake_circulation"):  # fmt: skip
            if getattr(self, name) is None:
                setattr(self, name, np.zeros_like(self.t))

    # ------------------------------------------------------------------ derived histories
    @property
    def tip_deflection(self) -> np.ndarray:
        """w(c, t) in the rotating frame (m)."""
        return self.q[:, -2] if self.q.shape[1] else np.zeros_like(self.t)

    @property
    def tip_slope(self) -> np.ndarray:
        """Trailing-edge slope q_c = w'(c, t) in the rotating frame (rad), eq. 26."""
        return self.q[:, -1] if self.q.shape[1] else np.zeros_like(self.t)

    @property
    def electrical_power(self) -> np.ndarray:
        """Instantaneous V^2 / R (W)."""
        return self.voltage**2 / self.load_resistance_ohm

    @property
    def root_power(self) -> np.ndarray:
        """Instantaneous power delivered at the root, tau theta_t (W)."""
        return self.root_torque * self.theta_dot

    @property
    def damping_power(self) -> np.ndarray:
        """Instantaneous structural damping dissipation q_t^T C q_t (W)."""
        c = build_beam(self.config).damping
        if c.size == 0:
            return np.zeros_like(self.t)
        return np.einsum("ti,ij,tj->t", self.q_dot, c, self.q_dot)

    @property
    def te_lateral_position(self) -> np.ndarray:
        """Trailing-edge lateral position in the inertial frame, Z = -c sin theta + w cos theta (m)."""
        c = self.config.chord_m
        return -c * np.sin(self.theta) + self.tip_deflection * np.cos(self.theta)

    @property
    def period_s(self) -> float:
        return 1.0 / self.frequency_hz

    @property
    def dynamic_force_scale(self) -> float:
        """1/2 rho U^2 b c (N), the force scale of eq. 34."""
        c = self.config
        return 0.5 * c.fluid_density * c.freestream_speed_m_s**2 * c.span_m * c.chord_m

    @property
    def nondimensional_time(self) -> np.ndarray:
        """U_inf t / c (-)."""
        return self.t * self.config.freestream_speed_m_s / self.config.chord_m

    def histories(self) -> dict[str, np.ndarray]:
        """Named time histories, units in the names."""
        out = {
            "time_s": self.t,
            "theta_rad": self.theta,
            "theta_dot_rad_s": self.theta_dot,
            "tip_deflection_m": self.tip_deflection,
            "tip_slope_rad": self.tip_slope,
            "te_lateral_position_m": self.te_lateral_position,
            "voltage_v": self.voltage,
            "electrical_power_w": self.electrical_power,
            "root_torque_n_m": self.root_torque,
            "root_power_w": self.root_power,
        }
        if self.fluid != "none":
            thrust, lateral_force = _filled(self.thrust), _filled(self.lateral_force)
            input_power = _filled(self.input_power)
            out.update(
                {
                    "thrust_n": thrust,
                    "lateral_force_n": lateral_force,
                    "input_power_w": input_power,
                    "fluid_power_w": _filled(self.fluid_power),
                    "propulsive_power_w": _filled(self.propulsive_power),
                    "thrust_coefficient": thrust / self.dynamic_force_scale,
                    "lateral_force_coefficient": lateral_force / self.dynamic_force_scale,
                    "power_coefficient": input_power
                    / (self.dynamic_force_scale * self.config.freestream_speed_m_s),
                    "max_wake_circulation_m2_s": _filled(self.max_wake_circulation),
                    "newton_iterations": _filled(self.newton_iterations),
                }
            )
        out.update(self.extras)
        return out

    # ------------------------------------------------------------------ summary
    def summary(self, average_cycles: int | None = None) -> dict[str, float]:
        """Means and amplitudes over the last ``average_cycles`` full cycles (default: the run's).

        Keys: ``reduced_frequency``, ``voltage_rms_v``, ``voltage_amplitude_v``,
        ``harvested_power_w`` (mean V^2/R), ``harvested_power_eq29_w`` (eq. 29 from the simulated
        slope amplitude), ``te_slope_amplitude_rad``, ``tip_deflection_amplitude_m``,
        ``tip_amplitude_ratio`` (A / A_inf: peak-to-peak inertial trailing-edge excursion over
        that of the rigid tail, 2 c sin theta_0), ``root_power_w``, ``damping_power_w``,
        ``energy_balance_residual`` ((root - electrical - damping - fluid) / root),
        fluid: ``thrust_n``, ``thrust_coefficient``, ``power_coefficient`` (eq. 34 with the input
        power of eq. 32), ``propulsive_efficiency`` (eq. 34), ``lateral_force_coefficient_amplitude``,
        ``input_power_w`` (eq. 32), ``fluid_power_w`` (all power given to the fluid, including the
        deformation's), ``propulsive_power_w`` (eq. 33), ``max_wake_circulation`` (m^2/s),
        ``mean_newton_iterations`` (UVLM solves per step); ``periodicity_error``
        (max |q_c(t) - q_c(t - T)| / max |q_c| over the last cycle: small once the run is periodic;
        NaN when dt does not divide the period).
        """
        n = (
            self.average_cycles
            if average_cycles is None
            else _check_count("average_cycles", average_cycles, 1, self.cycles)
        )
        t0 = self.t[-1] - n * self.period_s
        i0 = min(int(np.searchsorted(self.t, t0 - 1e-9 * self.dt)), len(self.t) - 2)  # the start level
        cfg = self.config
        stats = window_statistics(
            self.trajectory(i0 + 1), self.theta[i0 + 1 :], self.trajectory(i0, i0 + 1), float(self.theta[i0]),
            cfg, self.load_resistance_ohm, math.radians(self.pitch_amplitude_deg),
            damping=build_beam(cfg).damping, theta_dot=self.theta_dot[i0 + 1 :],
        )  # fmt: skip
        omega = 2.0 * math.pi * self.frequency_hz
        slope_amp = stats["te_slope_amplitude_rad"]
        if cfg.piezo and not cfg.rigid:
            p_eq29 = harvested_power_w(
                slope_amp, self.load_resistance_ohm, cfg.capacitance_f, cfg.coupling_n_m_per_v, omega
            )
        else:
            p_eq29 = 0.0
        qa = self.dynamic_force_scale
        u = cfg.freestream_speed_m_s
        p_in, p_out, thrust = stats["input_power_w"], stats["propulsive_power_w"], stats["thrust_n"]
        # periodicity: how much the last cycle differs from the one before (0 in a steady state)
        n_per = self.period_s / self.dt
        lag = int(round(n_per))
        if abs(n_per - lag) < 1e-6 and len(self.t) > 2 * lag:
            y = self.tip_slope if self.q.shape[1] else self.theta
            last, prev = y[-lag - 1 :], y[-2 * lag - 1 : -lag]
            periodicity = float(np.max(np.abs(last - prev)) / max(np.max(np.abs(last)), 1e-300))
        else:
            periodicity = math.nan
        return {
            "frequency_hz": self.frequency_hz,
            "reduced_frequency": cfg.reduced_frequency(self.frequency_hz),
            "pitch_amplitude_deg": self.pitch_amplitude_deg,
            "load_resistance_ohm": self.load_resistance_ohm,
            "voltage_rms_v": stats["voltage_rms_v"],
            "voltage_amplitude_v": stats["voltage_amplitude_v"],
            "harvested_power_w": stats["harvested_power_w"],
            "harvested_power_eq29_w": p_eq29,
            "te_slope_amplitude_rad": slope_amp,
            "tip_deflection_amplitude_m": stats["tip_deflection_amplitude_m"],
            "tip_amplitude_ratio": stats["tip_amplitude_ratio"],
            "root_power_w": stats["root_power_w"],
            "damping_power_w": stats["damping_power_w"],
            "energy_balance_residual": stats["energy_balance_residual"],
            "periodicity_error": periodicity,
            "thrust_n": thrust,
            "thrust_coefficient": thrust / qa,
            "power_coefficient": p_in / (qa * u),
            "propulsive_efficiency": p_out / p_in if p_in != 0.0 else 0.0,
            "lateral_force_coefficient_amplitude": stats["lateral_force_amplitude_n"] / qa,
            "input_power_w": p_in,
            "fluid_power_w": stats["fluid_power_w"],
            "propulsive_power_w": p_out,
            "max_wake_circulation": stats["max_wake_circulation"],
            "mean_newton_iterations": stats["mean_newton_iterations"],
        }

    def trajectory(self, start: int = 0, stop: int | None = None) -> Trajectory:
        """The solver records of levels ``start:stop`` (a :class:`~piezotail_env.solvers.base.Trajectory`)."""
        sl = slice(start, stop)
        return Trajectory(
            q=self.q[sl], v=self.q_dot[sl], voltage=self.voltage[sl], root_torque=self.root_torque[sl],
            thrust=_filled(self.thrust)[sl], lateral_force=_filled(self.lateral_force)[sl],
            input_power=_filled(self.input_power)[sl], fluid_power=_filled(self.fluid_power)[sl],
            propulsive_power=_filled(self.propulsive_power)[sl],
            newton_iterations=_filled(self.newton_iterations)[sl],
            max_wake_circulation=_filled(self.max_wake_circulation)[sl],
        )  # fmt: skip

    # ------------------------------------------------------------------ export
    def metadata(self) -> dict[str, Any]:
        """Run parameters and configuration (JSON-serialisable)."""
        return {
            "piezotail_version": __version__,
            "config": self.config.to_dict(),
            "frequency_hz": self.frequency_hz,
            "pitch_amplitude_deg": self.pitch_amplitude_deg,
            "load_resistance_ohm": self.load_resistance_ohm,
            "cycles": self.cycles,
            "average_cycles": self.average_cycles,
            "dt_s": self.dt,
            "fluid": self.fluid,
            "wake": self.wake,
            "fidelity": self.fidelity,
        }

    def to_csv(self, path: str | Path) -> Path:
        """Write the time histories to CSV (units in the column names) and a JSON sidecar."""
        path = Path(path)
        h = self.histories()
        names = list(h)
        with path.open("w", newline="") as fh:
            w = csv.writer(fh)
            w.writerow(names)
            w.writerows(np.column_stack([h[k] for k in names]).tolist())
        meta = self.metadata()
        meta["summary"] = self.summary()
        path.with_suffix(".json").write_text(json.dumps(meta, indent=2))
        return path


def _solver_options(options: Any) -> dict[str, Any]:
    """``simulate(solver_options=...)`` checked: a dict of keywords other than simulate's own."""
    if options is None:
        return {}
    if not isinstance(options, dict) or not all(isinstance(k, str) for k in options):
        raise ValueError(f"solver_options must be a dict of keyword arguments or None, got {options!r}")
    taken = sorted(set(options) & {"fidelity", "config", "dt", "load_resistance_ohm", "fluid", "wake"})
    if taken:
        raise ValueError(f"solver_options must not set {taken}: they are simulate()'s own arguments")
    return options


def simulate(
    config: TailConfig,
    frequency_hz: float,
    pitch_amplitude_deg: float = 8.0,
    load_resistance_ohm: float = 2e4,
    cycles: int = 10,
    fluid: str = "none",
    dt: float | None = None,
    wake: str = "prescribed",
    fidelity: str = "reference",
    average_cycles: int = 2,
    ramp_cycles: float | None = None,
    progress: bool = False,
    motion: Any = None,
    solver_options: dict[str, Any] | None = None,
) -> SimulationResult:
    """Simulate the tail pitching at its root, theta = theta_0 sin(omega t).

    :param config: the tail (:class:`~piezotail_env.config.TailConfig`).
    :param frequency_hz: pitch frequency f (Hz), in (0, ``MAX_FREQUENCY_HZ``].
    :param pitch_amplitude_deg: pitch amplitude theta_0 (degrees), in (0, 30].
    :param load_resistance_ohm: load resistance R (Ohm), in (0, 1e15].
    :param cycles: number of pitch periods simulated, >= 1.
    :param fluid: "none" (in vacuo) or "uvlm" (3D unsteady vortex lattice, strongly coupled).
    :param wake: UVLM wake convection, "prescribed" (with the free stream, default) or "free".
    :param fidelity: "reference" (the nonlinear UVLM, strongly coupled), "medium" (the same model
        with a coarsened far wake and a looser Newton tolerance, :mod:`piezotail_env.solvers.medium`, within
        ~1-2 % of the reference and 2.5-7x faster; docs/medium.md) or "fast" (the linearised
        frozen-wake model of :mod:`piezotail_env.solvers.fast`, ~500-1500x faster, exact to first order but
        overstating the in-water resonance at large amplitude, k ~ 4-9; trust map in docs/fast.md).
    :param dt: time step (s); default :func:`default_time_step`. At most a quarter period.
    :param average_cycles: how many final full cycles :meth:`SimulationResult.summary` averages.
    :param ramp_cycles: duration of the smooth start in periods (0 = the paper's impulsive start);
        must leave ``average_cycles`` full cycles after it. Default: min(2, cycles - average_cycles).
    :param progress: show a progress bar.
    :param motion: a root-pitch law other than the harmonic one: any object with
        ``evaluate(t) -> (theta, theta_dot, theta_ddot)`` (rad, rad/s, rad/s^2), for example a
        :class:`~piezotail_env.kinematics.PitchController`; ``pitch_amplitude_deg`` then only sets
        the scale A_inf of the tip amplitude ratio, and ``ramp_cycles`` is not used.
    :param solver_options: the fidelity's own keywords, passed to
        :func:`~piezotail_env.solvers.registry.make_solver`; for the reference, e.g.
        ``{"uvlm_options": {"core_radius": 1e-2, "convection_core_radius": 5e-2}}``
        (:class:`~piezotail_env.solvers.reference.CoupledSolver`). Default: none.
    """
    if not isinstance(config, TailConfig):
        raise ValueError(f"config must be a TailConfig, got {type(config).__name__}")
    f = _check_real("frequency_hz", frequency_hz, 0.0, MAX_FREQUENCY_HZ)
    th0_deg = _check_real("pitch_amplitude_deg", pitch_amplitude_deg, 0.0, 30.0)
    r = _check_real("load_resistance_ohm", load_resistance_ohm, 0.0, 1e15)
    n_cycles = _check_count("cycles", cycles, 1, 100_000)
    n_avg = _check_count("average_cycles", average_cycles, 1, n_cycles)
    if ramp_cycles is None:
        ramp_cycles = min(2.0, float(n_cycles - n_avg))
    ramp = _check_real("ramp_cycles", ramp_cycles, 0.0, float(n_cycles - n_avg), lo_open=False)
    spec = fidelity_info(fidelity)
    if motion is not None and not callable(getattr(motion, "evaluate", None)):
        raise ValueError(
            f"motion must have an evaluate(t) -> (theta, theta_dot, theta_ddot) method, got {motion!r}"
        )
    period = 1.0 / f
    if dt is None:
        step = default_time_step(config, f)
    else:
        step = _check_real("dt", dt, 0.0, period / 4.0)
    n_steps = int(math.ceil(n_cycles * period / step - 1e-9))
    if n_steps > MAX_STEPS:
        raise ValueError(
            f"the run would take {n_steps:,} time steps (cycles / (frequency_hz dt)), more than "
            f"{MAX_STEPS:,}: lower cycles or raise frequency_hz or dt"
        )

    if motion is None:
        motion = HarmonicPitch(math.radians(th0_deg), f, ramp_time_s=ramp * period)
    t = np.arange(n_steps + 1) * step
    theta, theta_dot, theta_ddot = (np.asarray(x, dtype=np.float64) for x in motion.evaluate(t))
    options = _solver_options(solver_options)
    solver = make_solver(spec.name, config, step, r, fluid=fluid, wake=wake, **options)
    # one stepping loop for every fidelity: a cycle per advance() call (the progress bar's unit)
    parts = [solver.reset(float(theta_ddot[0]))]
    per_call = max(1, int(round(period / step)))
    bar = None
    if progress:
        from tqdm.auto import tqdm

        bar = tqdm(total=n_steps, desc=f"simulate {f:g} Hz ({fluid}, {fidelity})", unit="step")
    for i in range(1, n_steps + 1, per_call):
        j = min(i + per_call, n_steps + 1)
        parts.append(solver.advance(theta[i:j], theta_dot[i:j], theta_ddot[i:j]))
        if bar is not None:
            bar.update(j - i)
    if bar is not None:
        bar.close()
    rec = Trajectory.concatenate(parts)
    snapshot = solver.wake_snapshot()
    wake_gamma, wake_verts = snapshot if snapshot is not None else (None, None)
    return SimulationResult(
        config=config,
        frequency_hz=f,
        pitch_amplitude_deg=th0_deg,
        load_resistance_ohm=r,
        cycles=n_cycles,
        average_cycles=n_avg,
        dt=step,
        fluid=fluid,
        t=t,
        theta=theta,
        theta_dot=theta_dot,
        theta_ddot=theta_ddot,
        q=rec.q,
        q_dot=rec.v,
        voltage=rec.voltage,
        root_torque=rec.root_torque,
        wake=wake,
        fidelity=fidelity,
        thrust=rec.thrust,
        lateral_force=rec.lateral_force,
        input_power=rec.input_power,
        fluid_power=rec.fluid_power,
        propulsive_power=rec.propulsive_power,
        newton_iterations=rec.newton_iterations,
        max_wake_circulation=rec.max_wake_circulation,
        wake_circulation=wake_gamma,
        wake_vertices=wake_verts,
    )
