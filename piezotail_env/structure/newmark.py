"""Newmark time marching of the beam with the condensed circuit (eqs. 41-48), with optional
generalized-alpha numerical damping.

With rho_inf = 1 one step from t_m to t_{m+1} is the paper's average-acceleration rule (Newmark's
parameters 1/4 and 1/2: the trapezoidal rule, unconditionally stable, second order, no numerical
damping)::

    q1 = q0 + dt v0 + dt^2/4 (a0 + a1)                  (eq. 42)
    v1 = v0 + dt/2 (a0 + a1)                            (eq. 43)
    M a1 + C v1 + K(theta_t1) q1 + Theta V1 B = theta_tt1 f_theta + F1     (eq. 38 at m+1)
    V1 = -(eta2/eta1) V0 + Theta/(2 eta1) B.(v1 + v0)   (eq. 36)

Generalized-alpha (Chung & Hulbert 1993) with the spectral radius rho_inf in [0, 1) at
omega dt -> inf: alpha_m = (2 rho_inf - 1)/(rho_inf + 1), alpha_f = rho_inf/(rho_inf + 1),
Newmark's gamma = 1/2 - alpha_m + alpha_f and beta = (1 - alpha_m + alpha_f)^2/4 in
q1 = q0 + dt v0 + dt^2 ((1/2 - beta) a0 + beta a1), v1 = v0 + dt ((1 - gamma) a0 + gamma a1), and
eq. 38 balanced between the levels::

    M ((1 - alpha_m) a1 + alpha_m a0) + (1 - alpha_f) R1 + alpha_f R0 = 0,
    R = C v + K(theta_t) q + Theta V B - theta_tt f_theta - F

It is second order in dt, damps modes with omega dt >> 1 by rho_inf per step and the resolved ones
least among such methods (algorithmic damping ratio O((omega dt)^3)); rho_inf = 1 is the rule above
(taken as alpha_m = alpha_f = 0). The circuit (eq. 36) stays the trapezoidal recursion. The a1 of
the scheme balances the weighted equation, not eq. 38 at t1: quantities that need the acceleration
at t1 (the root torque) use :meth:`NewmarkIntegrator.equilibrium_acceleration`.

Eliminating V1 gives eq. 41: the circuit adds the damping matrix C_e = Theta^2/(2 eta1) B B^T and the
history load Theta (eta2/eta1) V0 B - Theta^2/(2 eta1) (B.v0) B. The unknown is a1 (equivalent to the
paper's {q, q_t} form of eqs. 44-49).

Strong coupling: the load F1 may depend on the state at m+1. A caller linearises it about an iterate
(q*, v*, a*) as F1 ~ f - M_a a1 - C_a v1 - K_a q1 and passes ``force``, ``added_mass``,
``added_damping``, ``added_stiffness``; a Newton loop (eqs. 49-51) repeats the step with updated
linearisations. In vacuo all four are zero and one step is one linear solve. The returned state
keeps R's load part at its level (``forcing`` = theta_tt f_theta + F, the linearised F at the
solution, and ``theta_dot``) for the next step's R0.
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
    :ivar forcing: theta_tt f_theta + F at this level (N, N m), the load part of R in the
        generalized-alpha balance; None = zero (a state not made by :meth:`NewmarkIntegrator`).
    :ivar theta_dot: root pitch rate at this level (rad/s), for K(theta_t) in R0.
    """

    t: float
    q: np.ndarray
    v: np.ndarray
    a: np.ndarray
    voltage: float
    forcing: np.ndarray | None = None
    theta_dot: float = 0.0

    def copy(self) -> BeamState:
        f = None if self.forcing is None else self.forcing.copy()
        return BeamState(self.t, self.q.copy(), self.v.copy(), self.a.copy(), self.voltage, f, self.theta_dot)


class NewmarkIntegrator:
    """Advances a :class:`BeamState` by one time step of fixed size (eqs. 41-48, generalized-alpha).

    :param beam: assembled beam (:func:`piezotail_env.structure.build_beam`).
    :param load_resistance_ohm: load R (Ohm), > 0.
    :param dt: time step (s), > 0.
    :param rho_infinity: spectral radius at omega dt -> inf, in [0, 1] (1 = the paper's
        average-acceleration rule, no numerical damping).
    """

    def __init__(
        self, beam: BeamModel, load_resistance_ohm: float, dt: float, rho_infinity: float = 1.0
    ) -> None:
        if not (load_resistance_ohm > 0.0 and np.isfinite(load_resistance_ohm)):
            raise ValueError(f"load_resistance_ohm must be in (0, inf), got {load_resistance_ohm!r}")
        if not (dt > 0.0 and np.isfinite(dt)):
            raise ValueError(f"dt must be positive and finite, got {dt!r}")
        if not (0.0 <= rho_infinity <= 1.0):
            raise ValueError(f"rho_infinity must be in [0, 1], got {rho_infinity!r}")
        self.beam = beam
        self.dt = float(dt)
        self.rho_infinity = float(rho_infinity)
        r = self.rho_infinity
        #: weights of the old level in the inertia and in R (0 and 0 at rho_inf = 1)
        self.alpha_m = 0.0 if r == 1.0 else (2.0 * r - 1.0) / (r + 1.0)
        self.alpha_f = 0.0 if r == 1.0 else r / (r + 1.0)
        #: Newmark's parameters of the q- and v-updates (1/4 and 1/2 at rho_inf = 1)
        self.gamma = 0.5 - self.alpha_m + self.alpha_f
        self.beta = 0.25 * (1.0 - self.alpha_m + self.alpha_f) ** 2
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
        f = np.zeros(n)
        if n:
            m = self.beam.mass if added_mass is None else self.beam.mass + added_mass
            f = theta_ddot0 * self.beam.inertial_load
            if force0 is not None:
                f = f + force0
            a = np.linalg.solve(m, f)
        return BeamState(0.0, q, q.copy(), a, 0.0, self.beam.mass @ a if n else f, 0.0)

    def predict(self, s0: BeamState) -> tuple[np.ndarray, np.ndarray]:
        """(q_hat, v_hat): the parts of q1 and v1 known at t0, q1 = q_hat + beta dt^2 a1 and
        v1 = v_hat + gamma dt a1 (eqs. 42-43)."""
        dt = self.dt
        return (s0.q + dt * s0.v + (0.5 - self.beta) * dt * dt * s0.a, s0.v + (1.0 - self.gamma) * dt * s0.a)

    def velocity(self, q1: np.ndarray, q_hat: np.ndarray, v_hat: np.ndarray) -> np.ndarray:
        """The v1 that goes with q1 on the Newmark manifold: v_hat + gamma/(beta dt) (q1 - q_hat)."""
        return v_hat + (self.gamma / (self.beta * self.dt)) * (q1 - q_hat)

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
        beam, dt, am, af = self.beam, self.dt, self.alpha_m, self.alpha_f
        t1 = s0.t + dt
        if beam.n_dof == 0:
            return BeamState(t1, s0.q, s0.v, s0.a, 0.0, s0.forcing, theta_dot1)
        q_hat, v_hat = self.predict(s0)
        n = beam.n_dof
        m_a = np.zeros((n, n)) if added_mass is None else added_mass
        c_a = np.zeros((n, n)) if added_damping is None else added_damping
        k_a = np.zeros((n, n)) if added_stiffness is None else added_stiffness
        f = np.zeros(n) if force is None else force
        c = beam.damping + self.electric_damping + c_a
        k = beam.stiffness(theta_dot1) + k_a
        forcing = theta_ddot1 * beam.inertial_load + f  # the added terms go to the left-hand side
        rhs = forcing - c @ v_hat - k @ q_hat
        b = beam.coupling_vector
        if self.has_circuit:
            th = self.theta_c
            rhs = (
                rhs + (th * self.eta2 / self.eta1 * s0.voltage - th * th / (2.0 * self.eta1) * (b @ s0.v)) * b
            )
        s = (1.0 - am) * beam.mass + (1.0 - af) * (m_a + self.gamma * dt * c + self.beta * dt * dt * k)
        rhs = (1.0 - af) * rhs
        if af != 0.0 or am != 0.0:
            f0 = np.zeros(n) if s0.forcing is None else s0.forcing
            r0 = beam.damping @ s0.v + beam.stiffness(s0.theta_dot) @ s0.q - f0
            if self.has_circuit:
                r0 = r0 + self.theta_c * s0.voltage * b
            rhs = rhs - af * r0 - am * (beam.mass @ s0.a)
        a1 = np.linalg.solve(s, rhs)
        q1 = q_hat + self.beta * dt * dt * a1
        v1 = v_hat + self.gamma * dt * a1
        if self.has_circuit:
            v_new = -self.eta2 / self.eta1 * s0.voltage + self.theta_c / (2.0 * self.eta1) * (b @ (v1 + s0.v))
        else:
            v_new = 0.0
        forcing1 = forcing - m_a @ a1 - c_a @ v1 - k_a @ q1
        return BeamState(t1, q1, v1, a1, float(v_new), forcing1, float(theta_dot1))

    def equilibrium_acceleration(self, s: BeamState) -> np.ndarray:
        """q_tt that satisfies eq. 38 at the state's own level: M^-1 (forcing - C v - K q - Theta V B).

        Generalized-alpha's a1 balances the weighted equation, so it approximates the acceleration
        at t1 - (alpha_m - alpha_f) dt only to first order; the root torque needs the one at t1.
        Equal to ``s.a`` at rho_inf = 1 (returned as is)."""
        beam = self.beam
        if self.rho_infinity == 1.0 or beam.n_dof == 0 or s.forcing is None:
            return s.a
        r = s.forcing - beam.damping @ s.v - beam.stiffness(s.theta_dot) @ s.q
        if self.has_circuit:
            r = r - self.theta_c * s.voltage * beam.coupling_vector
        return np.linalg.solve(beam.mass, r)

    def root_torque(self, s: BeamState, theta_dot: float, theta_ddot: float) -> float:
        """Torque the root applies to the tail about +y, from its inertia and elasticity (N m).

        tau = d/dt p_theta with p_theta = theta_t (I_0 - q^T K_G q) - f_theta . q_t the momentum
        conjugate to theta of the Lagrangian whose Euler-Lagrange equations are eq. 38; so
        mean(tau theta_t) over a periodic cycle equals the mean power dissipated in R, in the
        structural damping and (with a fluid) given to the fluid. See docs/model.md. Uses
        :meth:`equilibrium_acceleration` (generalized-alpha's a1 is not the one at t1).
        """
        beam = self.beam
        if beam.n_dof == 0:
            return theta_ddot * beam.rotary_inertia
        kg = beam.stiffness_geometric
        return float(
            theta_ddot * (beam.rotary_inertia - s.q @ kg @ s.q)
            - 2.0 * theta_dot * (s.q @ kg @ s.v)
            - beam.inertial_load @ self.equilibrium_acceleration(s)
        )
