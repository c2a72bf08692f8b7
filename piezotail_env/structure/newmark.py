"""Newmark average-acceleration time marching of the beam with the condensed circuit (eqs. 41-48).

One step from t_m to t_{m+1} solves, with alpha = gamma = 1/2 (the paper's choice: the trapezoidal
rule, unconditionally stable, second order, no numerical damping)::

    q1 = q0 + dt v0 + dt^2/4 (a0 + a1)                  (eq. 42)
    v1 = v0 + dt/2 (a0 + a1)                            (eq. 43)
    M a1 + C v1 + K(theta_t1) q1 + Theta V1 B = theta_tt1 f_theta + F1     (eq. 38 at m+1)
    V1 = -(eta2/eta1) V0 + Theta/(2 eta1) B.(v1 + v0)   (eq. 36)

Eliminating V1 gives eq. 41: the circuit adds the damping matrix C_e = Theta^2/(2 eta1) B B^T and the
history load Theta (eta2/eta1) V0 B - Theta^2/(2 eta1) (B.v0) B. The unknown is a1 (equivalent to the
paper's {q, q_t} form of eqs. 44-49).

Strong coupling: the load F1 may depend on the state at m+1. A caller linearises it about an iterate
(q*, v*, a*) as F1 ~ f - M_a a1 - C_a v1 - K_a q1 and passes ``force``, ``added_mass``,
``added_damping``, ``added_stiffness``; a Newton loop (eqs. 49-51) repeats the step with updated
linearisations. In vacuo all four are zero and one step is one linear solve.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from piezotail_env.structure.beam import BeamModel
from piezotail_env.structure.electrics import circuit_coefficients

__all__ = ["BeamState", "NewmarkIntegrator"]


@dataclass
class BeamState:
    """State of the beam and circuit at one time level (SI units).

    :ivar t: time (s).
    :ivar q: DOFs [w_1, w'_1, ..., w_N, w'_N] (m, rad) in the rotating frame.
    :ivar v: dq/dt.
    :ivar a: d2q/dt2.
    :ivar voltage: V (V).
    """

    t: float
    q: np.ndarray
    v: np.ndarray
    a: np.ndarray
    voltage: float

    def copy(self) -> BeamState:
        return BeamState(self.t, self.q.copy(), self.v.copy(), self.a.copy(), self.voltage)


class NewmarkIntegrator:
    """Advances a :class:`BeamState` by one time step of fixed size (eqs. 41-48).

    :param beam: assembled beam (:func:`piezotail_env.structure.build_beam`).
    :param load_resistance_ohm: load R (Ohm), > 0.
    :param dt: time step (s), > 0.
    """

    def __init__(self, beam: BeamModel, load_resistance_ohm: float, dt: float) -> None:
        if not (load_resistance_ohm > 0.0 and np.isfinite(load_resistance_ohm)):
            raise ValueError(f"load_resistance_ohm must be in (0, inf), got {load_resistance_ohm!r}")
        if not (dt > 0.0 and np.isfinite(dt)):
            raise ValueError(f"dt must be positive and finite, got {dt!r}")
        self.beam = beam
        self.dt = float(dt)
        self.load_resistance_ohm = float(load_resistance_ohm)
        self.theta_c = beam.coupling
        self.has_circuit = beam.coupling != 0.0 and beam.capacitance > 0.0 and beam.n_dof > 0
        if self.has_circuit:
            self.eta1, self.eta2 = circuit_coefficients(load_resistance_ohm, beam.capacitance, dt)
        else:
            self.eta1, self.eta2 = 1.0, 0.0
        b = beam.coupling_vector
        self.electric_damping = (
            self.theta_c**2 / (2.0 * self.eta1) * np.outer(b, b)
            if self.has_circuit
            else np.zeros_like(beam.mass)
        )

    def initial_state(
        self, theta_ddot0: float, force0: np.ndarray | None = None, added_mass: np.ndarray | None = None
    ) -> BeamState:
        """The tail at rest, undeformed, with V = 0; a0 from eq. 38 at t = 0."""
        n = self.beam.n_dof
        q = np.zeros(n)
        a = np.zeros(n)
        if n:
            m = self.beam.mass if added_mass is None else self.beam.mass + added_mass
            f = theta_ddot0 * self.beam.inertial_load
            if force0 is not None:
                f = f + force0
            a = np.linalg.solve(m, f)
        return BeamState(0.0, q, q.copy(), a, 0.0)

    def step(
        self,
        s0: BeamState,
        theta_dot1: float,
        theta_ddot1: float,
        force: np.ndarray | None = None,
        added_mass: np.ndarray | None = None,
        added_damping: np.ndarray | None = None,
        added_stiffness: np.ndarray | None = None,
    ) -> BeamState:
        """The state at t0 + dt (eqs. 41-48, 36); ``s0`` is not modified.

        :param theta_dot1: root pitch rate at t0 + dt (rad/s).
        :param theta_ddot1: root pitch acceleration at t0 + dt (rad/s^2).
        :param force: linearised external load f at t0 + dt (N, N m), see module docstring.
        :param added_mass: M_a of the linearised load.
        :param added_damping: C_a of the linearised load.
        :param added_stiffness: K_a of the linearised load.
        """
        beam, dt = self.beam, self.dt
        t1 = s0.t + dt
        if beam.n_dof == 0:
            return BeamState(t1, s0.q, s0.v, s0.a, 0.0)
        q_hat = s0.q + dt * s0.v + 0.25 * dt * dt * s0.a
        v_hat = s0.v + 0.5 * dt * s0.a
        m = beam.mass if added_mass is None else beam.mass + added_mass
        c = beam.damping + self.electric_damping
        if added_damping is not None:
            c = c + added_damping
        k = beam.stiffness(theta_dot1)
        if added_stiffness is not None:
            k = k + added_stiffness
        rhs = theta_ddot1 * beam.inertial_load - c @ v_hat - k @ q_hat
        if force is not None:
            rhs = rhs + force
        b = beam.coupling_vector
        if self.has_circuit:
            th = self.theta_c
            rhs = (
                rhs + (th * self.eta2 / self.eta1 * s0.voltage - th * th / (2.0 * self.eta1) * (b @ s0.v)) * b
            )
        s = m + 0.5 * dt * c + 0.25 * dt * dt * k
        a1 = np.linalg.solve(s, rhs)
        q1 = q_hat + 0.25 * dt * dt * a1
        v1 = v_hat + 0.5 * dt * a1
        if self.has_circuit:
            v_new = -self.eta2 / self.eta1 * s0.voltage + self.theta_c / (2.0 * self.eta1) * (b @ (v1 + s0.v))
        else:
            v_new = 0.0
        return BeamState(t1, q1, v1, a1, float(v_new))

    def root_torque(self, s: BeamState, theta_dot: float, theta_ddot: float) -> float:
        """Torque the root applies to the tail about +y, from its inertia and elasticity (N m).

        tau = d/dt p_theta with p_theta = theta_t (I_0 - q^T K_G q) - f_theta . q_t the momentum
        conjugate to theta of the Lagrangian whose Euler-Lagrange equations are eq. 38; so
        mean(tau theta_t) over a periodic cycle equals the mean power dissipated in R, in the
        structural damping and (with a fluid) given to the fluid. See docs/model.md.
        """
        beam = self.beam
        if beam.n_dof == 0:
            return theta_ddot * beam.rotary_inertia
        kg = beam.stiffness_geometric
        return float(
            theta_ddot * (beam.rotary_inertia - s.q @ kg @ s.q)
            - 2.0 * theta_dot * (s.q @ kg @ s.v)
            - beam.inertial_load @ s.a
        )
