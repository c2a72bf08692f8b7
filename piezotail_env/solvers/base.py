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

from dataclasses import dataclass, fields
from typing import TYPE_CHECKING, Protocol, runtime_checkable

import numpy as np

from piezotail_env.config import TailConfig

if TYPE_CHECKING:
    from piezotail_env.structure.newmark import BeamState

__all__ = [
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
