"""One strongly coupled fluid-structure-circuit time step (paper sections 2.3.1-2.3.2, eqs. 41-51).

:class:`CoupledSolver` advances the beam + circuit (:mod:`piezotail_env.structure.newmark`) together with the
fluid, with the hydrodynamic load evaluated at the new time level n+1. For ``fluid="uvlm"`` each
step is a Newton-Raphson iteration on zeta = {q, q_t}^{n+1} (eqs. 49-50):

1. predictor q_tt^{n+1} = q_tt^n;
2. UVLM loads F* at the iterate (q*, q_t*) with the wake frozen for the step (its induced velocity
   is computed once per step);
3. the fluid Jacobian J = dF/dq_t, built analytically from the UVLM (:mod:`piezotail_env.fluid.uvlm.jacobian`)
   once per step: F ~ F* + J (q_t - q_t*), i.e. added damping C_a = -J, which the Newmark step folds
   into the structural matrices (added mass ~ C_a dt / 2, the reason why the mass ratio of 45
   defeats plain fixed-point coupling);
4. one linear Newmark solve; stop when |q - q*| / |q| <= epsilon (eq. 51, ``config.newton_tolerance``).

The geometric part dF/dq is left out of the Jacobian (quasi-Newton): it is small for the beam's
small deflections. ``fluid="none"`` is one linear solve per step (in vacuo).

It implements :class:`piezotail_env.solvers.base.Solver` (registered as ``"reference"`` and, with
the numerical settings of :mod:`piezotail_env.solvers.medium`, ``"medium"``). No Gymnasium here.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from piezotail_env.config import TailConfig
from piezotail_env.solvers.base import (
    ConvergenceError,
    DivergenceError,
    EnergyAudit,
    Trajectory,
    check_physical,
)
from piezotail_env.structure.beam import build_beam
from piezotail_env.structure.newmark import BeamState, NewmarkIntegrator

if TYPE_CHECKING:
    from piezotail_env.fluid.uvlm import UVLMSolver
    from piezotail_env.fluid.uvlm.jacobian import FluidJacobian

__all__ = ["FLUID_MODELS", "WAKE_MODELS", "ConvergenceError", "CoupledSolver", "StepRecord"]

#: Fluid models: in vacuo, or the 3D unsteady vortex lattice.
FLUID_MODELS = ("none", "uvlm")
#: Wake convection models of the UVLM.
WAKE_MODELS = ("prescribed", "free")
#: the Newton loop's first-iterate predictors (CoupledSolver.predictor)
PREDICTORS = ("linear_acceleration", "constant_acceleration")
#: the reference rebuilds its fluid Jacobian every this many steps (docs/model.md, section 8)
REFERENCE_JACOBIAN_INTERVAL = 4
#: a step still iterating after this many solves rebuilds a lagged Jacobian at its iterate
JACOBIAN_REBUILD_ITERATIONS = 8


@dataclass
class StepRecord:
    """What one coupled step produced (SI units; fluid quantities are 0 in vacuo).

    :ivar state: beam + circuit state at the new level.
    :ivar root_torque_n_m: torque the root applies to the tail about +y (inertia, elasticity and
        the fluid moment), so ``root_torque * theta_dot`` is the actuator's power.
    :ivar thrust_n: -F_X, positive forward. :ivar lateral_force_n: F_Z.
    :ivar input_power_w: eq. 32, the power the root gives the fluid through the hydrodynamic moment.
    :ivar fluid_power_w: total power from the body to the fluid (includes the deformation).
    :ivar propulsive_power_w: thrust U_inf, eq. 33.
    :ivar newton_iterations: UVLM solves used by the step (0 in vacuo).
    """

    state: BeamState
    root_torque_n_m: float
    thrust_n: float = 0.0
    lateral_force_n: float = 0.0
    input_power_w: float = 0.0
    fluid_power_w: float = 0.0
    propulsive_power_w: float = 0.0
    newton_iterations: int = 0


class CoupledSolver:
    """Beam + circuit + fluid, advanced one strongly coupled step at a time.

    :param config: the tail.
    :param load_resistance_ohm: R (Ohm); may be changed between steps (:meth:`set_load_resistance`).
    :param dt: time step (s).
    :param fluid: "none" (in vacuo) or "uvlm".
    :param wake: "prescribed" (free-stream convection, default) or "free" (UVLM only): the
        converged free wake of docs/validation.md
        (:func:`~piezotail_env.fluid.uvlm.wake_models.free_wake_options`: body core 1e-2 c,
        convection core delta_99 of the trailing-edge boundary layer, span symmetry, frozen beyond
        1 chord, the velocity on free lines at most 0.4 cores apart, the far wake in float32);
        ``uvlm_options`` override any of these.
    :param uvlm_options: extra keyword arguments of :class:`~piezotail_env.fluid.uvlm.UVLMSolver`
        (``wake_length_chords``, ``core_radius``, ``convection_core_radius``,
        ``far_wake_coarsening``, ...); ``"wake"`` may give the convection object itself (e.g.
        ``FreeWake(span_symmetry=True, scheme="ab2")``), whose name must be ``wake``.
    """

    def __init__(
        self,
        config: TailConfig,
        load_resistance_ohm: float,
        dt: float,
        fluid: str = "none",
        wake: str = "prescribed",
        uvlm_options: dict | None = None,
        min_flow_speed: float | None = None,
    ) -> None:
        if fluid not in FLUID_MODELS:
            raise ValueError(f"fluid must be one of {FLUID_MODELS}, got {fluid!r}")
        if wake not in WAKE_MODELS:
            raise ValueError(f"wake must be one of {WAKE_MODELS}, got {wake!r}")
        self.config = config
        self.beam = build_beam(config)
        #: the discrete energy budget, checked every ENERGY_WINDOW_STEPS steps (no silent divergence)
        self.energy_audit = EnergyAudit(self.beam, config)
        self.dt = float(dt)
        self.fluid = fluid
        self.integrator = NewmarkIntegrator(
            self.beam, load_resistance_ohm, self.dt, rho_infinity=self.config.rho_infinity
        )
        self.uvlm: UVLMSolver | None = None
        self.jacobian: FluidJacobian | None = None
        if fluid == "uvlm":
            from piezotail_env.fluid.uvlm import UVLMSolver
            from piezotail_env.fluid.uvlm.jacobian import FluidJacobian
            from piezotail_env.fluid.uvlm.wake_models import free_wake_options

            opts: dict[str, Any] = {"reuse_wake_velocity": True}
            if wake == "free":
                # the converged free wake of docs/validation.md: a body core of 1e-2 c (its
                # filaments pass near the collocation points as it rolls up), the trailing-edge
                # boundary layer as the convection core, frozen beyond 1 chord
                opts.update(free_wake_options(config.chord_m, config.freestream_speed_m_s, self.dt))
            opts.update(uvlm_options or {})
            convection = opts.pop("wake", wake)
            if getattr(convection, "name", convection) != wake:
                raise ValueError(f"uvlm_options['wake'] must be a {wake!r} wake convection "
                                 f"(as wake={wake!r}), got {convection!r}")  # fmt: skip
            if min_flow_speed is not None:
                opts["min_flow_speed"] = min_flow_speed
            self.uvlm = UVLMSolver(config, self.dt, wake=convection, **opts)
            self.jacobian = FluidJacobian(self.uvlm)
        self.state: BeamState | None = None
        self.step_index = 0
        #: refresh the frozen wake velocity at the converged geometry (see _step_uvlm)
        self.refresh_wake_velocity = True
        #: Anderson-accelerate the quasi-Newton iteration (see _step_uvlm)
        self.anderson = True
        #: relative change of q below which the far-wake velocity is refreshed (once per step)
        self.refresh_tolerance = 1e-4
        #: if the first iterate's relative change of q is already below refresh_tolerance, its
        #: far-wake velocity (at the predictor geometry) is the refreshed one: no second evaluation
        self.accept_predictor_wake = True
        #: the first iterate's acceleration: "linear_acceleration" (q_tt^{n+1} = 2 q_tt^n -
        #: q_tt^{n-1}, default) or "constant_acceleration" (q_tt^{n+1} = q_tt^n)
        self.predictor = "linear_acceleration"
        #: rebuild the fluid Jacobian every this many steps (1 = every step); the Newton loop
        #: converges to the same tolerance with a lagged Jacobian (quasi-Newton), only its rate
        #: changes, and a step that needs JACOBIAN_REBUILD_ITERATIONS iterations rebuilds it
        #: (docs/model.md, section 8; the medium fidelity uses 8, docs/medium.md)
        self.jacobian_interval = REFERENCE_JACOBIAN_INTERVAL
        self._a_prev: np.ndarray | None = None  # q_tt at the step before the current state
        self._c_a: np.ndarray | None = None  # -dF/dq_t of the fluid Jacobian, lagged (jacobian_interval)

    @property
    def load_resistance_ohm(self) -> float:
        return self.integrator.load_resistance_ohm

    def set_load_resistance(self, load_resistance_ohm: float) -> None:
        """Change R for the following steps (the circuit recursion's eta_1, eta_2, eq. 37)."""
        self.integrator = NewmarkIntegrator(
            self.beam, load_resistance_ohm, self.dt, rho_infinity=self.config.rho_infinity
        )

    def set_flow_speed(self, speed_m_s: float) -> None:
        """Swim at U_inf = ``speed_m_s`` from the next step on (:meth:`UVLMSolver.set_flow_speed
        <piezotail_env.fluid.uvlm.UVLMSolver.set_flow_speed>`: prescribed wake, at least the
        ``min_flow_speed`` the wake buffer was sized for); the beam state and the wake carry on, the
        fluid Jacobian is rebuilt at the next step."""
        if self.uvlm is None:
            raise ValueError("set_flow_speed needs fluid='uvlm' (in vacuo there is no flow)")
        self.uvlm.set_flow_speed(speed_m_s)
        u = self.uvlm.speed
        if u != self.config.freestream_speed_m_s:
            from piezotail_env.fluid.uvlm.jacobian import FluidJacobian

            self.config = self.config.replace(freestream_speed_m_s=u)
            self.energy_audit.set_flow_speed(u)
            self.jacobian = FluidJacobian(self.uvlm)
            self._c_a = None

    @property
    def n_dof(self) -> int:
        return self.beam.n_dof

    def reset(self, theta_ddot0: float = 0.0) -> Trajectory:
        """Tail at rest and undeformed, fluid at rest (no wake), V = 0, at t = 0."""
        self.state = self.integrator.initial_state(theta_ddot0)
        self.step_index = 0
        self._c_a = None
        self._a_prev = None
        if self.uvlm is not None:
            self.uvlm.reset()
        self.energy_audit.reset()
        out = Trajectory.empty(1, self.beam.n_dof)
        out.root_torque[0] = self.integrator.root_torque(self.state, 0.0, theta_ddot0)
        return out

    def advance(self, theta: np.ndarray, theta_dot: np.ndarray, theta_ddot: np.ndarray) -> Trajectory:
        """``len(theta)`` coupled steps (:meth:`step`), recorded (see the protocol)."""
        n = len(theta)
        out = Trajectory.empty(n, self.beam.n_dof)
        # the speed scale of the divergence check: U + c max|theta_t| over the interval
        scale = self.config.freestream_speed_m_s + self.config.chord_m * float(
            np.abs(np.asarray(theta_dot, dtype=np.float64)).max(initial=0.0)
        )
        for i in range(n):
            rec = self.step(float(theta[i]), float(theta_dot[i]), float(theta_ddot[i]))
            s = rec.state
            if not (np.all(np.isfinite(s.q)) and math.isfinite(s.voltage) and math.isfinite(rec.thrust_n)):
                raise DivergenceError(self.step_index, s.t, "non-finite state or load")
            if s.q.size:
                check_physical(s.q[None], s.v[None], np.zeros((1, 1)), self.config.chord_m, scale,
                               self.step_index, s.t - self.dt, self.dt)  # fmt: skip
            out.q[i], out.v[i], out.voltage[i] = s.q, s.v, s.voltage
            out.root_torque[i] = rec.root_torque_n_m
            out.thrust[i] = rec.thrust_n
            out.lateral_force[i] = rec.lateral_force_n
            out.input_power[i] = rec.input_power_w
            out.fluid_power[i] = rec.fluid_power_w
            out.propulsive_power[i] = rec.propulsive_power_w
            out.newton_iterations[i] = rec.newton_iterations
            if self.uvlm is not None:
                out.max_wake_circulation[i] = self.uvlm.max_wake_circulation()
        if n:
            self.energy_audit.update(out, np.asarray(theta_dot, dtype=np.float64), self.load_resistance_ohm,
                                     self.step_index - n + 1, s.t - n * self.dt, self.dt)  # fmt: skip
        return out

    def wake_snapshot(self) -> tuple[np.ndarray, np.ndarray] | None:
        """The UVLM's wake circulations and vertex lines, newest first (None in vacuo)."""
        if self.uvlm is None:
            return None
        return self.uvlm.wake_circulation(), self.uvlm.wake_vertices()

    def step(self, theta1: float, theta_dot1: float, theta_ddot1: float) -> StepRecord:
        """One coupled step to t + dt under the root pitch (theta, theta_t, theta_tt) at the new
        level (the unit :meth:`advance` repeats)."""
        if self.state is None:
            raise RuntimeError("call reset() before step()")
        s0 = self.state
        self.step_index += 1
        if self.uvlm is None:
            s1 = self.integrator.step(s0, theta_dot1, theta_ddot1)
            torque = self.integrator.root_torque(s1, theta_dot1, theta_ddot1)
            self.state = s1
            return StepRecord(s1, torque)
        return self._step_uvlm(s0, theta1, theta_dot1, theta_ddot1)

    def _first_iterate(self, s0: BeamState) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(q_hat, v_hat, q, v) of the Newton loop's first iterate: q_tt^{n+1} extrapolated
        (``linear_acceleration``: 2 q_tt^n - q_tt^{n-1}, error O(dt^2 q_tttt); or q_tt^n), on the
        Newmark manifold v = v_hat + gamma/(beta dt)(q - q_hat) (eqs. 42-43)."""
        if self.predictor not in PREDICTORS:
            raise ValueError(f"predictor must be one of {PREDICTORS}, got {self.predictor!r}")
        integ, dt = self.integrator, self.dt
        q_hat, v_hat = integ.predict(s0)
        a_pred = s0.a
        if self.predictor == "linear_acceleration" and self._a_prev is not None:
            a_pred = 2.0 * s0.a - self._a_prev
        return q_hat, v_hat, q_hat + integ.beta * dt * dt * a_pred, v_hat + integ.gamma * dt * a_pred

    def _added_damping(self, slow: bool) -> tuple[np.ndarray, bool]:
        """(C_a = -dF/dq_t, rebuilt?): the fluid Jacobian, rebuilt at the current iterate every
        ``jacobian_interval`` steps and in a step that converges slowly (``slow``), else lagged."""
        assert self.jacobian is not None  # a UVLM step
        rebuild = slow or self._c_a is None or (self.step_index - 1) % self.jacobian_interval == 0
        if rebuild:
            self._c_a = -self.jacobian.matrix()
        assert self._c_a is not None
        return self._c_a, rebuild

    def _step_uvlm(self, s0: BeamState, theta1: float, theta_dot1: float, theta_ddot1: float) -> StepRecord:
        cfg, dt, uv, jac = self.config, self.dt, self.uvlm, self.jacobian
        assert uv is not None and jac is not None  # step() calls this only with a UVLM
        n = self.beam.n_dof
        integ = self.integrator
        q_hat, v_hat, q_it, v_it = self._first_iterate(s0)
        g_prev = f_prev = None
        c_a: np.ndarray | None = None
        s1 = s0
        residual = math.inf
        iters = 0
        res = None
        # Newton iterations with the far wake's induced velocity frozen at the first iterate's
        # geometry (cheap), refreshed once at an iterate within refresh_tolerance and iterated again
        # -- unless the first iterate is already within it (accept_predictor_wake): a wake velocity
        # staler than that acts as a small lag that destabilises long runs at coarse dt.
        refreshed = False
        fresh_jacobian = False
        for iters in range(1, cfg.max_newton_iterations + 1):  # noqa: B007
            res = uv.solve(theta1, theta_dot1, q_it, v_it)
            if n == 0:
                s1 = self.integrator.step(s0, theta_dot1, theta_ddot1)
                residual = 0.0
                break
            if c_a is None or (iters == JACOBIAN_REBUILD_ITERATIONS and not fresh_jacobian):
                c_a, rebuilt = self._added_damping(slow=c_a is not None)
                if rebuilt:
                    fresh_jacobian = True
                    g_prev = f_prev = None
            force = res.generalized_force + c_a @ v_it
            s1 = self.integrator.step(s0, theta_dot1, theta_ddot1, force=force, added_damping=c_a)
            if not np.all(np.isfinite(s1.q)):
                residual = math.nan
                break
            f_k = s1.q - q_it  # fixed-point residual of the quasi-Newton map q -> G(q)
            residual = float(np.linalg.norm(f_k) / max(float(np.linalg.norm(s1.q)), 1e-300))
            if iters == 1 and self.accept_predictor_wake and residual <= self.refresh_tolerance:
                refreshed = True  # the predictor geometry is as close as a refresh would be
            if residual <= cfg.newton_tolerance and (refreshed or not self.refresh_wake_velocity):
                break
            if self.refresh_wake_velocity and not refreshed and residual <= self.refresh_tolerance:
                # close enough to the converged geometry: re-evaluate the far wake's velocity there
                # once, then finish converging with it frozen
                refreshed = True
                uv.refresh_wake_velocity()
                residual = math.inf
                g_prev = f_prev = None
                q_it, v_it = s1.q, s1.v
                continue
            # Anderson acceleration (depth 1) of the linearly converging quasi-Newton iteration
            q_next = s1.q
            if self.anderson and f_prev is not None:
                df = f_k - f_prev
                den = float(df @ df)
                if den > 0.0:
                    q_next = s1.q - (float(df @ f_k) / den) * (s1.q - g_prev)
            g_prev, f_prev = s1.q, f_k
            q_it = q_next
            v_it = integ.velocity(q_it, q_hat, v_hat)
        if not residual <= cfg.newton_tolerance:
            raise ConvergenceError(self.step_index, s0.t + dt, s1, residual)
        assert res is not None  # converged, so the loop ran (max_newton_iterations >= 1)
        uv.advance()
        self._a_prev = s0.a
        torque = self.integrator.root_torque(s1, theta_dot1, theta_ddot1) - float(res.moment_root_n_m[1])
        self.state = s1
        return StepRecord(
            state=s1,
            root_torque_n_m=torque,
            thrust_n=res.thrust_n,
            lateral_force_n=res.lateral_force_n,
            input_power_w=res.input_power_w,
            fluid_power_w=res.fluid_power_w,
            propulsive_power_w=res.propulsive_power_w,
            newton_iterations=iters,
        )
