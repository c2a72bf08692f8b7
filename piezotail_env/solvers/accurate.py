"""The ``accurate`` fidelity: the reference's geometrically nonlinear UVLM, strongly coupled, with a
whole control interval in one numba call (:mod:`piezotail_env.solvers.accurate_kernel`,
docs/accurate.md).

It keeps every nonlinearity the reference needs at large amplitude (the wake at its shed lateral
positions, the deflected and rotated lattice with exact normals and body velocities, the loads
on the deflected lattice) and the medium fidelity's numerical settings (far wake coarsened into
geometric groups, Newton tolerance 1e-5), and differs from the reference in how a step is solved:
one lattice per step at the Newmark predictor, the circulation linear in the new beam velocity
there, and a quasi-Newton iteration with the linearised lattice's added damping and stiffness.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from piezotail_env.config import TailConfig
from piezotail_env.fluid.linear.operators import FastOperators, build_operators
from piezotail_env.fluid.uvlm.lattice import Stations, build_stations, lattice_mirrors, with_trailing_offset
from piezotail_env.fluid.uvlm.solver import UVLMSolver, check_flow_speed
from piezotail_env.solvers.accurate_kernel import N_OUT, STATUS_CONVERGENCE, STATUS_OK, run_interval
from piezotail_env.solvers.base import (
    ConvergenceError,
    DivergenceError,
    EnergyAudit,
    Trajectory,
    check_physical,
)
from piezotail_env.structure.beam import build_beam
from piezotail_env.structure.newmark import BeamState, NewmarkIntegrator

__all__ = ["ACCURATE_FAR_WAKE_COARSENING", "ACCURATE_NEWTON_TOLERANCE", "AccurateSolver"]

#: Far-wake coarsening (the medium fidelity's; docs/medium.md: ~1 % on thrust at k = 6, 8 deg).
ACCURATE_FAR_WAKE_COARSENING = 0.1
#: Tolerance of the coupled iteration on the relative change of q (eq. 51; the medium's).
ACCURATE_NEWTON_TOLERANCE = 1e-5


def _mirror_tables(
    mirror: np.ndarray, skip: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(evaluated points, source row of every point, sign of v) of a span mirror (lattice.SpanMirror).
    Points in ``skip`` (and their images) are not evaluated; their source row is 0 (a caller
    that skips them must not use their velocity)."""
    p = np.arange(mirror.size)
    keep = p <= mirror
    if skip is not None:
        keep[skip] = False
    evaluated = np.flatnonzero(keep)
    pos = np.zeros(mirror.size, dtype=np.int64)
    pos[evaluated] = np.arange(evaluated.size)
    return evaluated.astype(np.int64), pos[np.minimum(p, mirror)], np.where(p <= mirror, 1.0, -1.0)


def _trailing_legs(nx: int, ny: int) -> np.ndarray:
    """The spanwise legs of the last vertex line in ``kernels.lattice_segments`` order: they carry
    the vorticity shed in the last step and get no force, so their velocity is never needed."""
    return np.arange(nx * ny, (nx + 1) * ny)


class AccurateSolver:
    """Beam + circuit + nonlinear UVLM (prescribed wake), one numba call per control interval.

    :param config: the tail. :param load_resistance_ohm: R (Ohm). :param dt: time step (s).
    :param far_wake_coarsening: far-wake grouping for the body's view of the wake, in [0, 1]
        (0 = every ring exact).
    :param tolerance: relative change of q that ends the coupled iteration, in (0, 1e-2].
    :param uvlm_options: lattice keywords of :class:`~piezotail_env.fluid.uvlm.UVLMSolver`
        (``wake_length_chords``, ``core_radius``, ``shed_offset``, ``tip_inset``).
    :param operators: the linearised lattice of (config, dt) (its added damping and stiffness
        are the iteration's Jacobian); built (or loaded from ``cache_dir``) when None.
    :param min_time_step: the smallest step :meth:`set_time_step` will be given (s), default dt;
        the wake buffer is sized for it.
    :param min_flow_speed: the lowest speed :meth:`set_flow_speed` will be given (m/s), default
        U_inf; the wake buffer is sized for it too.
    """

    def __init__(
        self,
        config: TailConfig,
        load_resistance_ohm: float,
        dt: float,
        far_wake_coarsening: float = ACCURATE_FAR_WAKE_COARSENING,
        tolerance: float = ACCURATE_NEWTON_TOLERANCE,
        uvlm_options: dict[str, Any] | None = None,
        operators: FastOperators | None = None,
        cache_dir: str | None = None,
        min_time_step: float | None = None,
        min_flow_speed: float | None = None,
    ) -> None:
        if not isinstance(config, TailConfig):
            raise ValueError(f"config must be a TailConfig, got {type(config).__name__}")
        if not (0.0 <= far_wake_coarsening <= 1.0):
            raise ValueError(f"far_wake_coarsening must be in [0, 1], got {far_wake_coarsening!r}")
        if not (0.0 < tolerance <= 1e-2):
            raise ValueError(f"tolerance must be in (0, 1e-2], got {tolerance!r}")
        opts = dict(uvlm_options or {})
        for key in opts:
            if key not in ("wake_length_chords", "core_radius", "shed_offset", "tip_inset"):
                raise ValueError(f"the accurate fidelity does not take uvlm option {key!r}")
        self.config = config
        self.beam = build_beam(config)
        #: the discrete energy budget, checked every ENERGY_WINDOW_STEPS steps (no silent divergence)
        self.energy_audit = EnergyAudit(self.beam, config)
        #: the R-independent matrices of the kernel's generalized-alpha balance
        self._c_mech = np.ascontiguousarray(self.beam.damping)
        self._mass_inv = (
            np.ascontiguousarray(np.linalg.inv(self.beam.mass)) if self.beam.n_dof else np.zeros((0, 0))
        )
        self._opts = opts
        self.far_wake_coarsening = float(far_wake_coarsening)
        self.tolerance = float(tolerance)
        self.max_iterations = int(config.max_newton_iterations)
        #: lattices built per step: 1 = at the Newmark predictor only (docs/accurate.md)
        self.geometry_passes = 1
        #: with geometry_passes > 1: re-evaluate the far wake on the last lattice (as the reference)
        self.refresh_far_wake = False
        #: predictor of the new velocity: v* = v^n + e (v^n - v^{n-1}); 0 = Newmark's a* = a^n
        self.extrapolation = 1.0
        #: far-wake groups beyond this many chords behind the last collocation point are sampled
        #: every ``slow_wake_every`` steps and extrapolated quadratically in time in between
        #: (docs/accurate.md: 0.1 chords and every 2 steps move the cycle means by < 0.35 % at 48
        #: steps per cycle; every 4 by up to 1.8 %); slow_wake_every = 1 evaluates every group
        #: at every step
        self.slow_wake_from_chords = 0.1
        self.slow_wake_every = 2
        #: the far wake's velocity at the body (every segment but those touching the first wake
        #: line) in single precision: three times the float64 throughput; moves the cycle means by
        #: < 1e-4 relative (tested; docs/accurate.md)
        self.far_wake_single_precision = True
        #: the bound lattice's induction at its legs (a function of the deflection in the body
        #: frame) sampled every this many steps, quadratic in time between (1 = every step; 2
        #: moves the cycle means by <= 0.12 %, 3 by <= 0.46 %, docs/accurate.md)
        self.bound_every = 2
        #: sample the influence matrix with the bound induction (it moves the means by up to 0.5 %
        #: at every 2 steps, the input power at k = 11; off: built at every step)
        self.sample_influence_matrix = False
        dt = float(dt)
        if not (dt > 0.0 and math.isfinite(dt)):
            raise ValueError(f"dt must be a positive finite time step (s), got {dt!r}")
        dt_min = dt if min_time_step is None else float(min_time_step)
        if not (0.0 < dt_min <= dt):
            raise ValueError(f"min_time_step must be in (0, dt = {dt:g}] s, got {min_time_step!r}")
        self.min_time_step = dt_min
        # the wake buffer holds the wake at the smallest step and speed
        uv = UVLMSolver(config, dt_min, min_flow_speed=min_flow_speed, **opts)
        self.min_flow_speed = uv.min_flow_speed
        self._uv = uv
        self._wake_length_m = uv.wake_length_chords * config.chord_m
        self._core2 = uv.core_radius_squared
        self._shed_offset = uv.shed_offset
        self._tip_inset = uv.tip_inset
        if operators is None:
            operators = build_operators(config, dt, opts, cache_dir=cache_dir)
        #: the speed of the linearised lattice (the iteration's Jacobian), m/s
        self._jacobian_speed = config.freestream_speed_m_s
        self._jacobian_parts(operators)
        col, mid = lattice_mirrors(config.n_chordwise, config.n_spanwise)
        self._col = _mirror_tables(col)
        self._mid = _mirror_tables(mid, skip=_trailing_legs(config.n_chordwise, config.n_spanwise))
        self._ring_seg, self._ring_sign = uv_ring_incidence(config.n_chordwise, config.n_spanwise)
        self.state: BeamState | None = None
        self.step_index = 0
        self._load_resistance = 1.0
        self.dt = dt
        self._dt_prev = dt
        self.stations: Stations | None = None
        self._configure(dt, load_resistance_ohm)

    def _jacobian_parts(self, ops: FastOperators) -> None:
        """The linear lattice's generalized force per unit Gamma^{n+1}, split into its quasi-steady
        part and its BDF2 part (proportional to 1/dt), and Gamma per unit q and q_t (dt-free)."""
        n = self.beam.n_dof
        if not n:
            self._p_qs = self._p_u_dt = np.zeros((0, ops.n_panels))
            self._z_q = self._z_v = np.zeros((ops.n_panels, 0))
            return
        ny = ops.ny
        n_leg = np.repeat(ops.n_span, ny, axis=0)
        n_ld = np.repeat(ops.n_load, ny, axis=0)
        self._p_qs = n_leg.T @ ops.fz_leg
        self._p_u_dt = 3.0 * (n_ld.T @ ops.fz_uns) * ops.dt
        self._z_q, self._z_v = ops.z_q, ops.z_v

    def _configure(self, dt: float, load_resistance_ohm: float) -> None:
        """Everything that depends on the time step: the shed line at shed_offset U dt behind the
        trailing edge (the stations), the circuit recursion, the Jacobian's BDF2 part, the wake's
        row count for its length."""
        cfg = self.config
        speed = cfg.freestream_speed_m_s
        delta = self._shed_offset * speed * dt
        if self.stations is None:
            st = build_stations(cfg, delta, self._tip_inset, True)
        else:  # a new step moves only the trailing line
            st = with_trailing_offset(self.stations, cfg, delta)
        self.stations = st
        self._dy = float(st.dy)
        self._offset = float(st.x_vert[st.nx] - st.x_col[st.nx - 1])
        self._stn = tuple(
            np.ascontiguousarray(a, dtype=np.float64)
            for a in (st.x_vert, st.y_vert, st.x_col, st.y_mid, st.x_load, np.diff(st.x_panel))
        )
        self._interp = tuple(
            np.ascontiguousarray(a, dtype=np.float64) for a in (st.n_stack, st.n_col, st.n_vert, st.n_load)
        )
        self._max_rows = min(
            self._uv.wake_capacity, max(1, math.ceil(self._wake_length_m / (speed * dt) - 1e-9))
        )
        if self.beam.n_dof:
            # the quasi-steady force and Gamma per unit q scale with U (Kutta-Joukowski, the
            # normal wash U dw/dx; z_q to 1.2 % between 0.2 and 0.33 m/s), the rest is U-free: a
            # changed speed keeps the iteration's rate without rebuilding the lattice
            u_ratio = speed / self._jacobian_speed
            p_gen = u_ratio * self._p_qs + self._p_u_dt / dt
            self._c_a = np.ascontiguousarray(-p_gen @ self._z_v)
            self._k_a = np.ascontiguousarray(-p_gen @ (u_ratio * self._z_q))
        else:
            self._c_a = self._k_a = np.zeros((0, 0))
        self.dt = dt
        self.set_load_resistance(load_resistance_ohm)

    def set_time_step(self, dt: float) -> None:
        """Use the time step dt (s, >= min_time_step: the wake buffer is sized for it) from the next
        step on. The circulation rate continues with the variable-step BDF2; the stored wake keeps
        its rows (the newest ones cover the wake length at the new step)."""
        dt = float(dt)
        if not (math.isfinite(dt) and dt >= self.min_time_step * (1.0 - 1e-12)):
            raise ValueError(f"dt must be >= min_time_step = {self.min_time_step:g} s, got {dt!r}")
        if dt != self.dt:  # every change, round-off included: the run is a function of its steps
            self._configure(dt, self.load_resistance_ohm)
        if self.step_index == 0:  # no step since the reset: the BDF2 history starts at this step
            self._dt_prev = self.dt

    def set_flow_speed(self, speed_m_s: float) -> None:
        """Swim at U_inf = ``speed_m_s`` (m/s, in [min_flow_speed, 50]) from the next step on: the
        wake convects at the new speed, the shed line moves to shed_offset U dt behind the trailing
        edge, the newest rows that cover the wake length are kept, the beam state carries on."""
        u = check_flow_speed("speed_m_s", speed_m_s, self.min_flow_speed)
        if u != self.config.freestream_speed_m_s:
            self.config = self.config.replace(freestream_speed_m_s=u)
            self.energy_audit.set_flow_speed(u)
            self._configure(self.dt, self.load_resistance_ohm)

    @property
    def n_dof(self) -> int:
        return self.beam.n_dof

    @property
    def load_resistance_ohm(self) -> float:
        return self.integrator.load_resistance_ohm

    def set_load_resistance(self, load_resistance_ohm: float) -> None:
        """Change R for the following steps (the circuit recursion's eta_1, eta_2, eq. 37)."""
        self.integrator = NewmarkIntegrator(
            self.beam, load_resistance_ohm, self.dt, rho_infinity=self.config.rho_infinity
        )
        self._load_resistance = float(load_resistance_ohm)
        b = self.beam
        self._c_tot = np.ascontiguousarray(b.damping + self.integrator.electric_damping)

    def reset(self, theta_ddot0: float = 0.0) -> Trajectory:
        """Tail at rest and undeformed, fluid at rest (no wake), V = 0, at t = 0."""
        uv = self._uv
        self.state = self.integrator.initial_state(theta_ddot0)
        self._dt_prev = self.dt
        self.step_index = 0
        self._v_prev = self.state.v.copy()
        k = uv.n_panels
        self._g0 = np.zeros(k)
        self._g1 = np.zeros(k)
        cap = uv.wake_capacity
        self._lines = np.zeros((cap, uv.ny + 1, 3))
        self._wgam = np.zeros((cap, uv.ny))
        self._head_count = np.array([cap - 1, 0], dtype=np.int64)
        kh, ph = self._col[0].size, self._mid[0].size
        self._slow_col = np.zeros((3, kh, 3))
        self._slow_mid = np.zeros((3, ph, 3))
        self._slow_t = np.zeros(3)
        self._slow_state = np.zeros(2, dtype=np.int64)
        self._t_clock = np.zeros(1)
        self._bound_hist = np.zeros((3, ph, 3, kh))
        self._aic_hist = np.zeros((3, kh, kh))
        self._bound_t = np.zeros(3)
        self._bound_state = np.zeros(2, dtype=np.int64)
        self.energy_audit.reset()
        out = Trajectory.empty(1, self.beam.n_dof)
        out.root_torque[0] = self.integrator.root_torque(self.state, 0.0, theta_ddot0)
        return out

    def advance(self, theta: np.ndarray, theta_dot: np.ndarray, theta_ddot: np.ndarray) -> Trajectory:
        """Advance len(theta) steps in one numba call (see the module docstring)."""
        if self.state is None:
            raise RuntimeError("call reset() before advance()")
        theta = np.ascontiguousarray(theta, dtype=np.float64)
        theta_dot = np.ascontiguousarray(theta_dot, dtype=np.float64)
        theta_ddot = np.ascontiguousarray(theta_ddot, dtype=np.float64)
        n_steps = theta.shape[0]
        s = self.state
        nd = self.beam.n_dof
        q, v, a = s.q.copy(), s.v.copy(), s.a.copy()
        volt = np.array([s.voltage])
        forcing = np.zeros(nd) if s.forcing is None else s.forcing.copy()
        pitch_rate = np.array([s.theta_dot])
        out = np.zeros((n_steps, N_OUT))
        q_hist = np.zeros((n_steps, nd))
        v_hist = np.zeros((n_steps, nd))
        b, integ, cfg = self.beam, self.integrator, self.config
        status, bad = run_interval(  # type: ignore[call-arg]  # numba.Dispatcher stub: fixed arity
            theta, theta_dot, theta_ddot,
            self.dt, self._dt_prev, self._max_rows,
            cfg.freestream_speed_m_s, cfg.fluid_density, self._core2, self.tolerance,
            self.max_iterations,
            *self._stn[:6], self._dy, *self._interp[:2], self._interp[2], self._interp[3],
            *self._col, *self._mid, self._ring_seg, self._ring_sign,
            np.ascontiguousarray(b.mass), self._c_tot, np.ascontiguousarray(b.stiffness_bending),
            np.ascontiguousarray(b.stiffness_geometric), np.ascontiguousarray(b.inertial_load),
            np.ascontiguousarray(b.coupling_vector), bool(integ.has_circuit), float(integ.theta_c),
            float(integ.eta1), float(integ.eta2), float(b.rotary_inertia),
            self._c_a, self._k_a,
            self.far_wake_coarsening, cfg.freestream_speed_m_s * self.dt, self._offset,
            self.geometry_passes, self.refresh_far_wake, self.extrapolation,
            self.slow_wake_from_chords * cfg.chord_m, self.slow_wake_every,
            bool(self.far_wake_single_precision),
            self._slow_col, self._slow_mid, self._slow_t, self._slow_state, self._t_clock,
            self.bound_every, self.sample_influence_matrix,
            self._bound_hist, self._aic_hist, self._bound_t, self._bound_state,
            float(integ.alpha_m), float(integ.alpha_f), self._c_mech, self._mass_inv,
            q, v, a, self._v_prev, volt, self._g0, self._g1, self._lines, self._wgam, self._head_count,
            forcing, pitch_rate,
            out, q_hist, v_hist,
        )  # fmt: skip
        if status != STATUS_OK:
            t_bad = s.t + (bad + 1) * self.dt
            self.step_index += bad + 1
            if status == STATUS_CONVERGENCE:
                raise ConvergenceError(self.step_index, t_bad, s, math.nan)
            raise DivergenceError(self.step_index, t_bad, "non-finite state or load")
        scale = cfg.freestream_speed_m_s + cfg.chord_m * float(np.abs(theta_dot).max(initial=0.0))
        check_physical(q_hist, v_hist, out, cfg.chord_m, scale, self.step_index + 1, s.t, self.dt)
        first_step = self.step_index + 1
        self._dt_prev = self.dt
        self.step_index += n_steps
        self.state = BeamState(
            s.t + n_steps * self.dt, q, v, a, float(volt[0]), forcing, float(pitch_rate[0])
        )
        tr = Trajectory(
            q=q_hist, v=v_hist, voltage=out[:, 5], root_torque=out[:, 4], thrust=out[:, 0],
            lateral_force=out[:, 1], input_power=out[:, 2], fluid_power=out[:, 3],
            propulsive_power=out[:, 0] * cfg.freestream_speed_m_s, newton_iterations=out[:, 6].copy(),
            max_wake_circulation=out[:, 7].copy(),
        )  # fmt: skip
        self.energy_audit.update(tr, theta_dot, self.load_resistance_ohm, first_step, s.t, self.dt)
        return tr

    def wake_snapshot(self) -> tuple[np.ndarray, np.ndarray] | None:
        """Wake ring circulations (rows, Ny) and vertex lines (rows + 1, Ny + 1, 3), newest first."""
        if self.state is None:
            return None
        head, count = (int(x) for x in self._head_count)
        cap = self._lines.shape[0]
        slots = (head - np.arange(count) + cap) % cap
        # line 0, the trailing leg at the last geometry, is the newest line before its convection
        te = self._lines[head] - np.array([self.config.freestream_speed_m_s * self.dt, 0.0, 0.0])
        lines = np.concatenate([te[None], self._lines[slots]], axis=0) if count else te[None]
        return self._wgam[slots].copy(), lines


def uv_ring_incidence(nx: int, ny: int) -> tuple[np.ndarray, np.ndarray]:
    """(K, 4) segment indices and signs of each ring in ``kernels.lattice_segments`` order: the
    leading (+1) and trailing (-1) spanwise legs, the left (-1) and right (+1) streamwise legs."""
    n_span = (nx + 1) * ny
    k = nx * ny
    seg = np.empty((k, 4), dtype=np.int64)
    sign = np.empty((k, 4))
    for i in range(nx):
        for j in range(ny):
            r = i * ny + j
            seg[r] = (i * ny + j, (i + 1) * ny + j, n_span + i * (ny + 1) + j, n_span + i * (ny + 1) + j + 1)
            sign[r] = (1.0, -1.0, -1.0, 1.0)
    return seg, sign
