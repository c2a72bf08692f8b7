"""The ``fast`` fidelity: beam + circuit + the linearised lattice, one linear solve per step.

The fluid is the frozen-wake, linear-circulation UVLM with quadratic loads of
:mod:`piezotail_env.fluid.linear.operators` (docs/fast.md). The coupled step is one linear Newmark
solve: Gamma^{n+1} = c_n + Z_q q + Z_v q_dot, so the fluid load is f - C_a q_dot - K_a q with
K_a = -P Z_q, C_a = -P Z_v (P maps Gamma^{n+1} to the generalized force, BDF2 included). A whole
control interval runs in one numba call (:func:`piezotail_env.solvers.fast_kernel.run_interval`);
its Python twin, step by step, is ``tests/naive.py``.

Exact to first order in the amplitude; at the paper's 8 deg it overstates the in-water resonance
(k ~ 4-8), trust map in docs/fast.md.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from piezotail_env.config import TailConfig
from piezotail_env.fluid.linear.operators import DEFAULT_WAKE_LUMPING, FastOperators, build_operators
from piezotail_env.fluid.uvlm.lattice import build_stations
from piezotail_env.fluid.uvlm.solver import DEFAULT_SHED_OFFSET, DEFAULT_TIP_INSET
from piezotail_env.solvers.base import EnergyAudit, Trajectory, check_physical
from piezotail_env.solvers.fast_kernel import N_OUT, run_interval
from piezotail_env.structure.beam import build_beam
from piezotail_env.structure.newmark import BeamState, NewmarkIntegrator

__all__ = ["FastCoupledSolver"]


class FastCoupledSolver:
    """Beam + circuit + linearised UVLM, one linear solve per step (a :class:`~.base.Solver`).

    :param config: the tail. :param load_resistance_ohm: R (Ohm). :param dt: time step (s).
    :param uvlm_options: UVLMSolver keywords defining the lattice (``wake_length_chords``,
        ``core_radius``, ``shed_offset``, ``tip_inset``); other options must keep their defaults.
    :param operators: prebuilt :class:`FastOperators` (shared between solvers of one (cfg, dt)).
    :param cache_dir: on-disk operator cache folder (:func:`build_operators`); None = no cache.
    :param wake_lumping: wake-row grouping (:data:`DEFAULT_WAKE_LUMPING`; 0 = every row exact).
    """

    #: scratch arrays of run_interval, allocated by the first advance() (and again if n_dof changes)
    _work: tuple[
        np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray,
        np.ndarray, np.ndarray, np.ndarray, np.ndarray,
    ]  # fmt: skip

    def __init__(
        self,
        config: TailConfig,
        load_resistance_ohm: float,
        dt: float,
        uvlm_options: dict | None = None,
        operators: FastOperators | None = None,
        cache_dir: str | Path | None = None,
        wake_lumping: float = DEFAULT_WAKE_LUMPING,
    ) -> None:
        self.config = config
        self.beam = build_beam(config)
        #: the discrete energy budget, checked every ENERGY_WINDOW_STEPS steps (no silent divergence)
        self.energy_audit = EnergyAudit(self.beam, config)
        self.dt = float(dt)
        if operators is None:
            operators = build_operators(config, self.dt, uvlm_options, cache_dir=cache_dir,
                                        wake_lumping=wake_lumping)  # fmt: skip
        self.ops = operators
        if abs(self.ops.dt - self.dt) > 1e-15 * self.dt:
            raise ValueError("operators were built for another dt")
        opts = dict(uvlm_options or {})
        st = build_stations(config, opts.get("shed_offset", DEFAULT_SHED_OFFSET) * config.freestream_speed_m_s
                            * self.dt, opts.get("tip_inset", DEFAULT_TIP_INSET), True)  # fmt: skip
        #: the planar frozen wake's line 0 (x of the last bound trailing leg) and span stations (m)
        self._wake_x0 = float(st.x_vert[st.nx])
        self._wake_y = np.asarray(st.y_vert, dtype=np.float64)
        self.state: BeamState | None = None
        self.step_index = 0
        self.set_load_resistance(load_resistance_ohm)
        b = self.beam  # the R-independent matrices of the kernel's generalized-alpha balance
        self._c_mech = np.ascontiguousarray(b.damping)
        self._mass = np.ascontiguousarray(b.mass)
        self._mass_inv = np.ascontiguousarray(np.linalg.inv(b.mass)) if b.n_dof else np.zeros((0, 0))
        self._k_bend = np.ascontiguousarray(b.stiffness_bending)
        self._c_a_c = np.ascontiguousarray(self.c_a)
        self._k_a_c = np.ascontiguousarray(self.k_a)

    @property
    def n_dof(self) -> int:
        return self.beam.n_dof

    @property
    def load_resistance_ohm(self) -> float:
        return self.integrator.load_resistance_ohm

    def set_load_resistance(self, load_resistance_ohm: float) -> None:
        """Change R for the following steps (rebuilds the 16 x 16 effective matrices)."""
        self.integrator = NewmarkIntegrator(
            self.beam, load_resistance_ohm, self.dt, rho_infinity=self.config.rho_infinity
        )
        ops, beam, dt = self.ops, self.beam, self.dt
        n = beam.n_dof
        self.k_a = -ops.p_gen @ ops.z_q if n else np.zeros((0, 0))
        self.c_a = -ops.p_gen @ ops.z_v if n else np.zeros((0, 0))
        if n:
            self._c_tot = np.ascontiguousarray(beam.damping + self.integrator.electric_damping + self.c_a)
            self._k_tot0 = np.ascontiguousarray(beam.stiffness_bending + self.k_a)
            integ = self.integrator  # generalized-alpha's effective matrix less its theta_t^2 K_G part
            s0 = (1.0 - integ.alpha_m) * beam.mass + (1.0 - integ.alpha_f) * (
                integ.gamma * dt * self._c_tot + integ.beta * dt * dt * self._k_tot0
            )
            self._s0 = np.ascontiguousarray(s0)
            self._pz_theta = ops.p_gen @ ops.g_theta
            self._pz_thetad = ops.p_gen @ ops.g_thetad
        else:
            z = np.zeros((0, 0))
            self._c_tot = self._k_tot0 = self._s0 = z
            self._pz_theta = self._pz_thetad = np.zeros(0)

    # ------------------------------------------------------------------ state
    def reset(self, theta_ddot0: float = 0.0) -> Trajectory:
        """Tail at rest and undeformed, fluid at rest (no wake), V = 0, at t = 0."""
        ops = self.ops
        self.state = self.integrator.initial_state(theta_ddot0)
        self.step_index = 0
        self.g0 = np.zeros(ops.n_panels)
        self.g1 = np.zeros(ops.n_panels)
        self.gw = np.zeros((ops.capacity, ops.ny))
        self.head = np.array([ops.capacity - 1], dtype=np.int64)
        self.last_circulation = np.zeros(ops.n_panels)
        self.energy_audit.reset()
        out = Trajectory.empty(1, self.beam.n_dof)
        out.root_torque[0] = self.integrator.root_torque(self.state, 0.0, theta_ddot0)
        return out

    def wake_snapshot(self) -> tuple[np.ndarray, np.ndarray] | None:
        """(ring circulations (rows, Ny), vertex lines (rows + 1, Ny + 1, 3)), newest first: the
        frozen planar wake, line m at x_TE + m U dt in the plane Z = 0 (docs/fast.md); None
        before ``reset()``."""
        if self.state is None:
            return None
        cap = self.ops.capacity
        rows = min(self.step_index, cap)
        slots = (self.head[0] - np.arange(rows) + cap) % cap
        gam = self.gw[slots].copy()
        verts = np.zeros((rows + 1, self._wake_y.size, 3))
        x = self._wake_x0 + self.ops.speed * self.dt * np.arange(rows + 1)
        verts[:, :, 0] = x[:, None]
        verts[:, :, 1] = self._wake_y[None, :]
        return gam, verts

    # ------------------------------------------------------------------ many steps in one call
    def advance(self, theta: np.ndarray, theta_dot: np.ndarray, theta_ddot: np.ndarray) -> Trajectory:
        """Advance len(theta) steps in one numba call (prescribed pitch at the new levels)."""
        if self.state is None:
            raise RuntimeError("call reset() before advance()")
        theta = np.ascontiguousarray(theta, dtype=np.float64)
        theta_dot = np.ascontiguousarray(theta_dot, dtype=np.float64)
        theta_ddot = np.ascontiguousarray(theta_ddot, dtype=np.float64)
        n_steps = theta.shape[0]
        ops, beam, integ = self.ops, self.beam, self.integrator
        nd = beam.n_dof
        s = self.state
        q, v, a = s.q.copy(), s.v.copy(), s.a.copy()
        volt = np.array([s.voltage])
        forcing = np.zeros(nd) if s.forcing is None else s.forcing.copy()
        pitch_rate = np.array([s.theta_dot])
        if not hasattr(self, "_work") or self._work[0].shape[0] != nd:
            k = ops.n_panels
            self._work = (
                np.zeros(nd), np.zeros((nd, nd)), np.zeros(nd), np.zeros(k), np.zeros(k),
                np.zeros(2 * k), np.zeros(nd), np.zeros(nd), np.zeros(2 * ops.nx * ops.n_half),
            )  # fmt: skip
        out = np.zeros((n_steps, N_OUT))
        q_hist = np.zeros((n_steps, nd))
        v_hist = np.zeros((n_steps, nd))
        kg = np.ascontiguousarray(beam.stiffness_geometric) if nd else np.zeros((0, 0))
        fth = np.ascontiguousarray(beam.inertial_load)
        bvec = np.ascontiguousarray(beam.coupling_vector)
        g0 = self.g0.copy()
        g1 = self.g1.copy()
        run_interval(
            theta, theta_dot, theta_ddot,
            self.dt, integ.has_circuit, float(integ.theta_c), float(integ.eta1), float(integ.eta2),
            self._s0, kg, self._c_tot, self._k_tot0, fth, bvec,
            self._pz_theta, self._pz_thetad, ops.p_gen, ops.q_hist,
            ops.g_theta, ops.g_thetad, ops.z_q, ops.z_v,
            ops.group_start, ops.group_centre, ops.wake_half_a, ops.wake_half_b,
            ops.vb, ops.span_len, ops.x_span, ops.n_span, ops.area, ops.x_load, ops.n_load, ops.dn_load,
            ops.rho, ops.speed, float(beam.rotary_inertia),
            float(integ.alpha_m), float(integ.alpha_f), self._mass, self._mass_inv,
            self._c_mech, self._k_bend, self._c_a_c, self._k_a_c,
            q, v, a, volt, forcing, pitch_rate, g0, g1, self.gw, self.head,
            *self._work, out, q_hist, v_hist,
        )  # fmt: skip
        self.g0, self.g1 = g0, g1
        self.last_circulation = g0.copy()
        self.step_index += n_steps
        self.state = BeamState(
            s.t + n_steps * self.dt, q, v, a, float(volt[0]), forcing, float(pitch_rate[0])
        )
        cfg = self.config
        scale = cfg.freestream_speed_m_s + cfg.chord_m * float(np.abs(theta_dot).max(initial=0.0))
        check_physical(q_hist, v_hist, out, cfg.chord_m, scale, self.step_index - n_steps + 1, s.t, self.dt)
        tr = Trajectory(
            q=q_hist, v=v_hist, voltage=out[:, 5], root_torque=out[:, 4], thrust=out[:, 0],
            lateral_force=out[:, 1], input_power=out[:, 2], fluid_power=out[:, 3],
            propulsive_power=out[:, 0] * self.config.freestream_speed_m_s,
            newton_iterations=np.ones(n_steps), max_wake_circulation=np.zeros(n_steps),
        )  # fmt: skip
        self.energy_audit.update(
            tr, theta_dot, self.load_resistance_ohm, self.step_index - n_steps + 1, s.t, self.dt
        )
        return tr
