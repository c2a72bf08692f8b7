"""The solver seam: what every fidelity provides (:class:`Solver`), what it returns
(:class:`Trajectory`) and how it fails (:class:`SolverError`).

A solver advances the coupled beam + circuit + fluid under a root pitch prescribed at each new
time level. Drivers (:func:`piezotail_env.simulate.simulate`, the environment, sweeps) make one
through :func:`piezotail_env.solvers.registry.make_solver` and only ever call

* :meth:`Solver.reset` (the tail at rest, no wake, V = 0 at t = 0),
* :meth:`Solver.set_load_resistance` (R for the following steps),
* :meth:`Solver.advance` (one control interval of n steps; per-step records as arrays),
* :meth:`Solver.wake_snapshot` (the wake at the last level, where the model has one).

No Gymnasium here.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields
from typing import TYPE_CHECKING, Protocol, runtime_checkable

import numpy as np

from piezotail_env.config import TailConfig

if TYPE_CHECKING:
    from piezotail_env.structure.beam import BeamModel
    from piezotail_env.structure.newmark import BeamState

__all__ = [
    "ENERGY_WINDOW_STEPS",
    "MAX_ENERGY_CREATED",
    "MAX_ENERGY_DESTROYED",
    "EnergyAudit",
    "MAX_DEFLECTION_CHORDS",
    "MAX_RATE_FACTOR",
    "ConvergenceError",
    "DivergenceError",
    "Solver",
    "SolverError",
    "Trajectory",
    "check_physical",
]

#: A beam deflection beyond this many chords is outside every model here (a small-deflection beam
#: under a lattice on the plate): the solvers treat it as divergence. The paper's tail reaches 0.7
#: chords at most on the linear model (12 deg, 8 Hz, its overstated resonance), 0.25 on the
#: nonlinear ones.
MAX_DEFLECTION_CHORDS = 1.0
#: A deflection rate beyond this multiple of U_inf + c max|theta_t| is a blow-up: the rigid tail's
#: trailing edge moves at c |theta_t|, and the flexible tail amplifies its excursion 1.5-1.8x on the
#: nonlinear models (A/A_inf), up to 4x on the linear one near its overstated resonance.
MAX_RATE_FACTOR = 8.0

#: The discrete energy budget of a window of ENERGY_WINDOW_STEPS steps (:class:`EnergyAudit`) may
#: miss by at most these fractions of the work through the window. Measured on every fidelity
#: (unimorph, k = 2-11, 8-96 steps per cycle): -2e-3 to +0.17 (the accurate fidelity's one-lattice
#: step at 8 steps per cycle and k = 11; +5e-3 at 48), 1e-4 on the others; the spurious mode that
#: the fluid coupling feeds below dt = 0.3 ms reaches -0.3 while its thrust is still within 2x and
#: -0.85 at 40x (docs/validation.md, "Numerical damping").
MAX_ENERGY_DESTROYED = 0.05
MAX_ENERGY_CREATED = 0.5
ENERGY_WINDOW_STEPS = 24


class SolverError(RuntimeError):
    """A solver could not produce a physical state; the base of every solver failure.

    :ivar step_index: index of the failed step since the last reset (1 = the first step).
    :ivar time_s: time of the new level (s).
    """

    def __init__(self, message: str, step_index: int, time_s: float) -> None:
        super().__init__(message)
        self.step_index = step_index
        self.time_s = time_s


class ConvergenceError(SolverError):
    """The strongly coupled step did not converge within ``config.max_newton_iterations``.

    :ivar state: the last iterate (:class:`~piezotail_env.structure.newmark.BeamState`).
    :ivar residual: the last relative change of q (eq. 51).
    """

    def __init__(self, step_index: int, time_s: float, state: BeamState, residual: float) -> None:
        super().__init__(
            f"coupled step {step_index} (t = {time_s:.6g} s) did not converge: relative change of q "
            f"{residual:.3g} after the iteration cap; lower dt or raise config.max_newton_iterations",
            step_index,
            time_s,
        )
        self.state = state
        self.residual = residual


class DivergenceError(SolverError):
    """The solution left the physical range (non-finite, or growing without bound).

    :ivar reason: what was detected.
    """

    def __init__(self, step_index: int, time_s: float, reason: str) -> None:
        super().__init__(
            f"solver diverged at step {step_index} (t = {time_s:.6g} s): {reason}", step_index, time_s
        )
        self.reason = reason


def check_physical(
    q: np.ndarray,
    v: np.ndarray,
    records: np.ndarray,
    chord_m: float,
    speed_scale_m_s: float,
    first_step: int,
    t0: float,
    dt: float,
) -> None:
    """Raise :class:`DivergenceError` at the first of the rows (steps ``first_step``,
    ``first_step + 1``, ... at t0 + dt, t0 + 2 dt, ...) whose beam DOFs ``q``, rates ``v``
    (n, n_dof) or load ``records`` (n, m) are non-finite, whose deflection exceeds
    :data:`MAX_DEFLECTION_CHORDS` chords, or whose deflection rate exceeds
    :data:`MAX_RATE_FACTOR` times ``speed_scale_m_s`` (U_inf + c max|theta_t| of the interval)."""
    finite = np.isfinite(q).all(axis=1) & np.isfinite(v).all(axis=1) & np.isfinite(records).all(axis=1)
    defl = np.abs(q[:, ::2]).max(axis=1) if q.shape[1] else np.zeros(q.shape[0])
    rate = np.abs(v[:, ::2]).max(axis=1) if v.shape[1] else np.zeros(v.shape[0])
    bad = ~finite | (defl > MAX_DEFLECTION_CHORDS * chord_m) | (rate > MAX_RATE_FACTOR * speed_scale_m_s)
    if bad.any():
        i = int(np.argmax(bad))
        if not finite[i]:
            reason = "non-finite state or load"
        else:
            reason = (
                f"deflection {defl[i] / chord_m:.3g} chords, deflection rate {rate[i]:.3g} m/s "
                f"({rate[i] / speed_scale_m_s:.3g} x U + c |theta_t|): the tail is unstable (bounds "
                f"{MAX_DEFLECTION_CHORDS:g} chords, {MAX_RATE_FACTOR:g} x)"
            )
        raise DivergenceError(first_step + i, t0 + (i + 1) * dt, reason)


def _quadratic(x: np.ndarray, a: np.ndarray) -> np.ndarray:
    """x_t^T A x_t for every row t of x (n, d)."""
    return np.sum((x @ a) * x, axis=1)


class EnergyAudit:
    """The tail's discrete energy budget, checked every :data:`ENERGY_WINDOW_STEPS` steps.

    E = 1/2 q_t^T M q_t - theta_t f_theta . q_t + 1/2 theta_t^2 (I_0 - q^T K_G q) + 1/2 q^T K_E q
    + 1/2 C_p V^2, the energy of the Lagrangian whose Euler-Lagrange equations are eq. 38 (the
    root torque is d/dt of its theta momentum, ``NewmarkIntegrator.root_torque``) plus the
    piezo's electric energy, changes by the work of the root torque less the resistor's, the
    structural damping's and the fluid's (``Trajectory.fluid_power``; trapezoidal rule between
    levels). A window whose budget misses by more than :data:`MAX_ENERGY_DESTROYED` of the work
    through it (energy destroyed: the numerical damping absorbing a mode the fluid coupling feeds)
    or :data:`MAX_ENERGY_CREATED` (energy created) raises :class:`DivergenceError`: such a state
    is not the model's solution even when it is bounded and finite.

    The work through a window is counted with a floor, the power scale 1/2 rho U_inf^3 b c over the
    window's duration, so that the start from rest (works of 1e-28 J and their round-off) and very
    gentle motions are not judged on noise.

    :param beam: the solver's beam (M, C, K_E, K_G, f_theta, I_0, C_p).
    :param config: the tail (rho, U_inf, b, c of the power scale).
    """

    def __init__(self, beam: BeamModel, config: TailConfig) -> None:
        self.beam = beam
        self._config = config
        self.power_scale_w = 0.0
        self.set_flow_speed(config.freestream_speed_m_s)
        self.reset()

    def set_flow_speed(self, speed_m_s: float) -> None:
        """The floor's power scale at U_inf = ``speed_m_s`` (a solver whose flow speed changes)."""
        c = self._config
        self.power_scale_w = 0.5 * c.fluid_density * float(speed_m_s) ** 3 * c.span_m * c.chord_m

    def reset(self) -> None:
        """Forget the levels seen (a solver's reset: the next level starts a window)."""
        self._last: tuple[float, float, float, float, np.ndarray] | None = None
        self._defect = 0.0
        self._work = 0.0
        self._steps = 0
        #: the smallest and largest defect of the windows since the reset (fractions of their work)
        self.extremes = (math.inf, -math.inf)

    def update(
        self, tr: Trajectory, theta_dot: np.ndarray, r_ohm: float, first_step: int, t0: float, dt: float
    ) -> None:
        """Account the levels of one :meth:`Solver.advance` (steps ``first_step``, ... at t0 + dt,
        ...; ``theta_dot`` at those levels, R over them); raise :class:`DivergenceError` at the end
        of the first window whose budget misses.

        The root's and the fluid's works are the trapezoidal rule of their level powers; the
        resistor's and the damping's use the mid-step voltage and rates, as the time integration
        does (eqs. 36, 41-48): the trapezoidal circuit recursion rings at the Nyquist frequency
        when R C_p is far below dt (R = 100 Ohm), and V^2 / R at the levels would count that
        ringing's mid-step-free dissipation as work.
        """
        if tr.thrust.shape[0] == 0:
            return
        b = self.beam
        th_d = np.asarray(theta_dot, dtype=np.float64)
        q, v, volt = tr.q, tr.v, tr.voltage
        energy = 0.5 * th_d**2 * b.rotary_inertia + 0.5 * b.capacitance * volt**2
        if q.shape[1]:
            energy += (
                0.5 * _quadratic(v, b.mass)
                - th_d * (v @ b.inertial_load)
                - 0.5 * th_d**2 * _quadratic(q, b.stiffness_geometric)
                + 0.5 * _quadratic(q, b.stiffness_bending)
            )
        p_root = tr.root_torque * th_d
        net = p_root - tr.fluid_power
        absolute = np.abs(p_root) + np.abs(tr.fluid_power)
        first = 0
        if self._last is None:  # the first level after a reset opens the first window
            self._last = (float(energy[0]), float(net[0]), float(absolute[0]), float(volt[0]), v[0].copy())
            first = 1
        e0, p0, a0, volt0, v0 = self._last
        energy = np.concatenate([[e0], energy[first:]])
        net = np.concatenate([[p0], net[first:]])
        absolute = np.concatenate([[a0], absolute[first:]])
        volt = np.concatenate([[volt0], volt[first:]])
        v = np.concatenate([v0[None], v[first:]])
        if energy.shape[0] < 2:
            return
        v_mid = 0.5 * (volt[:-1] + volt[1:])
        rate_mid = 0.5 * (v[:-1] + v[1:])
        lost = dt * v_mid**2 / r_ohm
        if q.shape[1]:
            lost += dt * _quadratic(rate_mid, b.damping)
        step_work = 0.5 * dt * (net[:-1] + net[1:]) - lost
        defect = np.cumsum(np.diff(energy) - step_work)
        work = np.cumsum(0.5 * dt * (absolute[:-1] + absolute[1:]) + np.abs(lost))
        n = defect.shape[0]
        prev_d = prev_w = 0.0  # the sums up to the end of the last window closed here
        for end in range(ENERGY_WINDOW_STEPS - self._steps - 1, n, ENERGY_WINDOW_STEPS):
            self._defect += float(defect[end]) - prev_d
            self._work += float(work[end]) - prev_w
            prev_d, prev_w = float(defect[end]), float(work[end])
            self._check(first_step + first + end, t0 + (first + end + 1) * dt, dt)
        self._defect += float(defect[-1]) - prev_d
        self._work += float(work[-1]) - prev_w
        self._steps = (self._steps + n) % ENERGY_WINDOW_STEPS
        self._last = (float(energy[-1]), float(net[-1]), float(absolute[-1]), float(volt[-1]), v[-1].copy())

    def _check(self, step: int, t: float, dt: float) -> None:
        ratio = self._defect / (self._work + self.power_scale_w * ENERGY_WINDOW_STEPS * dt)
        self._defect = self._work = 0.0
        self.extremes = (min(self.extremes[0], ratio), max(self.extremes[1], ratio))
        if ratio < -MAX_ENERGY_DESTROYED or ratio > MAX_ENERGY_CREATED:
            what = "destroyed" if ratio < 0.0 else "created"
            raise DivergenceError(
                step, t,
                f"the energy budget of the last {ENERGY_WINDOW_STEPS} steps misses by {abs(ratio):.3g} of "
                f"the work through them (energy {what}; bounds {MAX_ENERGY_DESTROYED:g} destroyed, "
                f"{MAX_ENERGY_CREATED:g} created): a spurious mode, not the model's solution (below "
                "dt = 0.3 ms, use a longer step or a lower TailConfig.rho_infinity)",
            )  # fmt: skip


@dataclass
class Trajectory:
    """Per-step records of the levels a solver produced (SI units; row i = one new time level).

    :ivar q: beam DOFs (n, n_dof), rotating frame. :ivar v: their rates (n, n_dof).
    :ivar voltage: V (n,). :ivar root_torque: torque the root applies about +y (n,), N m.
    :ivar thrust: -F_X (n,), N. :ivar lateral_force: F_Z (n,), N.
    :ivar input_power: eq. 32 (n,), W. :ivar fluid_power: power from the body to the fluid (n,), W.
    :ivar propulsive_power: thrust U_inf, eq. 33 (n,), W.
    :ivar newton_iterations: fluid solves used by each step (n,); 0 in vacuo.
    :ivar max_wake_circulation: max |Gamma| over the wake after each step (n,), m^2/s; 0 where the
        model has no explicit wake.
    """

    q: np.ndarray
    v: np.ndarray
    voltage: np.ndarray
    root_torque: np.ndarray
    thrust: np.ndarray
    lateral_force: np.ndarray
    input_power: np.ndarray
    fluid_power: np.ndarray
    propulsive_power: np.ndarray
    newton_iterations: np.ndarray
    max_wake_circulation: np.ndarray

    @classmethod
    def empty(cls, n_steps: int, n_dof: int) -> Trajectory:
        """A trajectory of ``n_steps`` zero records."""
        arrays = {f.name: np.zeros(n_steps) for f in fields(cls)}
        arrays["q"] = np.zeros((n_steps, n_dof))
        arrays["v"] = np.zeros((n_steps, n_dof))
        return cls(**arrays)

    def __len__(self) -> int:
        return int(self.voltage.shape[0])

    @classmethod
    def concatenate(cls, parts: list[Trajectory]) -> Trajectory:
        """The records of ``parts`` one after the other."""
        return cls(**{f.name: np.concatenate([getattr(p, f.name) for p in parts]) for f in fields(cls)})


@runtime_checkable
class Solver(Protocol):
    """One fidelity of the coupled tail. Construction validates every option (``ValueError``)."""

    config: TailConfig
    #: time step (s)
    dt: float

    @property
    def n_dof(self) -> int:
        """Number of beam DOFs (0 for a rigid tail)."""
        ...

    @property
    def load_resistance_ohm(self) -> float:
        """The load R (Ohm) of the following steps."""
        ...

    @property
    def state(self) -> BeamState:
        """Beam and circuit state at the last level (after :meth:`reset`)."""
        ...

    def reset(self, theta_ddot0: float = 0.0) -> Trajectory:
        """Tail at rest and undeformed, fluid at rest (no wake), V = 0, at t = 0; returns the
        record of that level (one row; the root torque is the rigid inertia's)."""
        ...

    def set_load_resistance(self, load_resistance_ohm: float) -> None:
        """Change R for the following steps (the circuit recursion's eta_1, eta_2, eq. 37)."""
        ...

    def advance(self, theta: np.ndarray, theta_dot: np.ndarray, theta_ddot: np.ndarray) -> Trajectory:
        """Advance len(theta) steps under the root pitch (rad, rad/s, rad/s^2) at the new levels.

        Raises :class:`SolverError` (the state is then undefined: call :meth:`reset`)."""
        ...

    def wake_snapshot(self) -> tuple[np.ndarray, np.ndarray] | None:
        """(wake ring circulations (rows, Ny), wake vertex lines (rows + 1, Ny + 1, 3)), newest
        first, at the last level; None where the model has no explicit wake."""
        ...
