"""The UVLM time stepper: lattice + wake ring buffer + circulation solve + loads.

Usage (one step of the coupled scheme; ``solve`` may be repeated inside a Newton loop)::

    s = UVLMSolver(cfg, dt)
    s.reset()
    res = s.solve(theta, theta_dot, q, q_dot)   # loads at the new time level, state unchanged
    s.advance()                                 # accept: shed (Kutta), convect, store Gamma

The pieces are exposed separately so that a coupling Jacobian is cheap: :meth:`prepare` (geometry,
influence matrix and its inverse at a given (theta, q)), :meth:`wake_velocity` (the wake's
induced velocity on the lattice, computed once per step and geometry), :meth:`body_rhs_matrix`
(the right-hand side is linear in (theta_dot, q_dot) at fixed geometry) and :meth:`rhs`.
"""

from __future__ import annotations

import math

import numpy as np

from piezotail_env.config import TailConfig
from piezotail_env.fluid.uvlm.kernels import (
    add_induced_velocity,
    influence_matrix,
    lattice_segment_count,
    lattice_segments,
)
from piezotail_env.fluid.uvlm.lattice import (
    Geometry,
    SpanMirror,
    build_geometry,
    build_stations,
    lattice_mirrors,
    load_point_velocity,
    vertex_velocity,
    with_trailing_offset,
)
from piezotail_env.fluid.uvlm.loads import UVLMResult, compute_loads, segment_body_velocity
from piezotail_env.fluid.uvlm.wake import WakeBuffer
from piezotail_env.fluid.uvlm.wake_models import (
    CoarsenedWakeInfluence,
    ExactWakeInfluence,
    WakeConvection,
    WakeInfluence,
    make_convection,
)

__all__ = [
    "UVLMSolver",
    "DEFAULT_WAKE_LENGTH_CHORDS",
    "DEFAULT_CORE_RADIUS_CHORDS",
    "DEFAULT_SHED_OFFSET",
    "MAX_WAKE_ROWS",
    "DEFAULT_TIP_INSET",
]

#: Default wake length (chords) kept in the ring buffer; see docs/validation.md (convergence).
DEFAULT_WAKE_LENGTH_CHORDS = 3.0
#: Default algebraic vortex-core radius, as a fraction of the chord; see docs/validation.md.
DEFAULT_CORE_RADIUS_CHORDS = 1e-3
#: Trailing leg of the last bound row (= first wake line) behind the trailing edge, in U dt.
#: 0.5 centres each shed ring on the time its circulation belongs to (second order in dt).
#: The most wake rows a solver holds (memory: the linear model keeps 2 K N_y doubles per row, 13 kB
#: on the paper's lattice; the default step needs about 2,000 rows at 25 Hz).
MAX_WAKE_ROWS = 50_000
DEFAULT_SHED_OFFSET = 0.5
#: Spanwise inset of the lattice from the tips, in panel spans (Hough's quarter-panel rule).
DEFAULT_TIP_INSET = 0.25


def _check_far_wake(coarsening: float, single: object, wake_model: str) -> tuple[float, bool]:
    """The far wake's options on the body, checked: (far_wake_coarsening, far_wake_single_precision)."""
    if not (0.0 <= coarsening <= 1.0):
        raise ValueError(f"far_wake_coarsening must be in [0, 1], got {coarsening!r}")
    if coarsening > 0.0 and wake_model != "prescribed":
        raise ValueError("far_wake_coarsening needs wake='prescribed' (a free wake moves as a whole)")
    if not isinstance(single, (bool, np.bool_)):
        raise ValueError(f"far_wake_single_precision must be True or False, got {single!r}")
    return float(coarsening), bool(single)


def check_flow_speed(name: str, speed: object, min_flow_speed: float) -> float:
    """``speed`` (m/s) as a float in [``min_flow_speed``, 50], the range a solver's wake buffer was
    sized for (``set_flow_speed``); ValueError naming ``name`` otherwise."""
    u = float(speed) if isinstance(speed, (int, float, np.integer, np.floating)) else math.nan
    if not (math.isfinite(u) and min_flow_speed * (1.0 - 1e-12) <= u <= 50.0):
        raise ValueError(
            f"{name} must be in [min_flow_speed = {min_flow_speed:g}, 50] m/s (the wake buffer is sized for "
            f"min_flow_speed), got {speed!r}"
        )
    return u


def _check_convection_core(value: object, wake_model: str) -> float | None:
    """``UVLMSolver(convection_core_radius=...)`` checked: None, or a fraction of the chord in
    [0, 0.5) for a free wake."""
    if value is None:
        return None
    if wake_model != "free":
        raise ValueError("convection_core_radius needs wake='free' (a prescribed wake moves with U_inf)")
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not 0.0 <= value < 0.5:
        raise ValueError(f"convection_core_radius (fraction of the chord) must be in [0, 0.5) or None, "
                         f"got {value!r}")  # fmt: skip
    return float(value)


class UVLMSolver:
    """3D unsteady vortex-lattice solver of the pitching (and deflecting) tail.

    :param cfg: the tail; uses chord, span, U_inf, rho, n_chordwise, n_spanwise, n_elements, rigid.
    :param dt: time step (s); ``None`` = ``cfg.paper_time_step_s``.
    :param wake: how the wake moves: ``"prescribed"`` (with the free stream; default), ``"free"``
        (with the local velocity, forward Euler; all-pairs cost per step) or a
        :class:`~piezotail_env.fluid.uvlm.wake_models.WakeConvection`.
    :param wake_length_chords: wake kept behind the trailing edge, in chords; the ring buffer holds
        ``ceil(L c / (U dt))`` rows, so memory and cost per step are constant.
    :param core_radius: algebraic vortex-core radius as a fraction of the chord (0 = singular).
    :param convection_core_radius: the core radius, as a fraction of the chord, of the velocity
        that convects a free wake (at its vertices and the shed line); None (default) =
        ``core_radius``. A regularisation of the sheet's self-induction that leaves the body's
        influence coefficients and loads on ``core_radius`` (docs/validation.md, "The free
        wake's stability"); free wake only.
    :param shed_offset: distance of the first wake line behind the trailing edge, in U dt.
    :param circulation_rate: ``"bdf2"`` (second order, default) or ``"euler"`` (first order)
        finite difference for dGamma/dt.
    :param reuse_wake_velocity: if True, the wake-induced velocity on the lattice is computed at the
        first :meth:`solve` after :meth:`advance` and reused by later solves of the same step even if
        q changes (cheaper Newton iterations, error O(|dq| * grad v_wake)); if False (default) it is
        recomputed whenever the geometry changes.
    :param tip_inset: spanwise inset of the lattice from each tip, in panel spans (0.25 = Hough's
        quarter-panel rule; 0 = vortices on the tips).
    :param unsteady_term: ``"midpoint"`` (default): rho A d(mu)/dt n at each panel centre with the
        doublet mu there the mean of the two rings overlapping it (the ring strength is the doublet
        at the panel's trailing edge); ``"ring"``: the classic rho A dGamma/dt n at the collocation
        point (first order in dx).
    :param te_leg_force: apply Kutta-Joukowski also to the trailing legs of the last ring row (net
        circulation Gamma_TE - Gamma_wake1, the vorticity shed during the last step). Default False:
        that vorticity lies in the force-free wake, and including it makes mean thrust converge
        only to first order in dt (second order without it; docs/validation.md).
    :param far_wake_coarsening: evaluate the far wake's induced velocity on the body with its rings
        amalgamated into geometric groups, each at most this fraction of its distance from the last
        collocation point long (:class:`~piezotail_env.fluid.uvlm.wake_models.CoarsenedWakeInfluence`;
        the stored wake is unchanged). 0 (default) = exact; prescribed wake only. Error ~
        coarsening^2 (docs/medium.md).
    :param far_wake_single_precision: evaluate the far wake's induced velocity on the body (the
        segments off the first wake line) in float32
        (:func:`~piezotail_env.fluid.uvlm.kernels.induced_velocity_single`, relative error ~1e-6,
        three times the throughput). Default False; the converged free wake takes True
        (:func:`~piezotail_env.fluid.uvlm.wake_models.free_wake_options`).
    :param min_flow_speed: the lowest speed :meth:`set_flow_speed` will be given (m/s), in (0, U_inf];
        default U_inf. The wake buffer holds the wake length at it. Prescribed wake only.
    :param span_symmetry: evaluate the induced velocities on the body (wake and bound lattice, at
        the collocation points and the legs' midpoints) at the points with y <= 0 only and mirror
        them (:class:`~piezotail_env.fluid.uvlm.lattice.SpanMirror`): exact, because the model's vortex
        system is symmetric about y = 0, and half the Biot-Savart work. False evaluates every point
        (for checking; the results agree to round-off, tested).
    """

    def __init__(
        self,
        cfg: TailConfig,
        dt: float | None = None,
        *,
        wake: str | WakeConvection = "prescribed",
        wake_length_chords: float = DEFAULT_WAKE_LENGTH_CHORDS,
        core_radius: float = DEFAULT_CORE_RADIUS_CHORDS,
        convection_core_radius: float | None = None,
        shed_offset: float = DEFAULT_SHED_OFFSET,
        circulation_rate: str = "bdf2",
        reuse_wake_velocity: bool = False,
        tip_inset: float = DEFAULT_TIP_INSET,
        unsteady_term: str = "midpoint",
        te_leg_force: bool = False,
        far_wake_coarsening: float = 0.0,
        span_symmetry: bool = True,
        far_wake_single_precision: bool = False,
        min_flow_speed: float | None = None,
    ) -> None:
        self.wake_convection = make_convection(wake)
        if circulation_rate not in ("bdf2", "euler"):
            raise ValueError(f"circulation_rate must be 'bdf2' or 'euler', got {circulation_rate!r}")
        dt = cfg.paper_time_step_s if dt is None else float(dt)
        if not (dt > 0.0 and math.isfinite(dt)):
            raise ValueError(f"dt must be a positive finite time step (s), got {dt!r}")
        if not (wake_length_chords > 0.0 and math.isfinite(wake_length_chords)):
            raise ValueError(f"wake_length_chords must be > 0, got {wake_length_chords!r}")
        if not (0.0 <= core_radius < 0.5):
            raise ValueError(f"core_radius (fraction of the chord) must be in [0, 0.5), got {core_radius!r}")
        convection_core = _check_convection_core(convection_core_radius, self.wake_convection.name)
        if unsteady_term not in ("midpoint", "ring"):
            raise ValueError(f"unsteady_term must be 'midpoint' or 'ring', got {unsteady_term!r}")
        if not (0.0 <= tip_inset < 0.5):
            raise ValueError(f"tip_inset (fraction of a panel span) must be in [0, 0.5), got {tip_inset!r}")
        if not (0.0 <= shed_offset <= 20.0):
            raise ValueError(f"shed_offset (in U dt) must be in [0, 20], got {shed_offset!r}")
        self.far_wake_coarsening, self.far_wake_single_precision = _check_far_wake(
            far_wake_coarsening, far_wake_single_precision, self.wake_convection.name
        )
        self.cfg = cfg
        self.dt = dt
        self.wake_model = self.wake_convection.name
        self.wake_length_chords = float(wake_length_chords)
        self.core_radius = float(core_radius)
        self.shed_offset = float(shed_offset)
        self.circulation_rate = circulation_rate
        self.reuse_wake_velocity = bool(reuse_wake_velocity)
        self.speed = cfg.freestream_speed_m_s
        self.rho = cfg.fluid_density
        self._core2 = (self.core_radius * cfg.chord_m) ** 2
        self.convection_core_radius = self.core_radius if convection_core is None else convection_core
        self._convection_core2 = (self.convection_core_radius * cfg.chord_m) ** 2
        self.tip_inset = float(tip_inset)
        self.unsteady_term = unsteady_term
        self.te_leg_force = bool(te_leg_force)
        dx = cfg.chord_m / cfg.n_chordwise
        self._dx = dx
        self._shed_dist = self.shed_offset * self.speed * dt  # shed line behind the TE
        te_offset = self._shed_dist
        self.stations = build_stations(cfg, te_offset, self.tip_inset, unsteady_term == "midpoint")
        self.nx, self.ny = cfg.n_chordwise, cfg.n_spanwise
        self.n_panels = self.nx * self.ny
        self.n_dof = self.stations.n_dof
        u_min = self.speed if min_flow_speed is None else float(min_flow_speed)
        if not (math.isfinite(u_min) and 0.0 < u_min <= self.speed):
            raise ValueError(
                f"min_flow_speed must be in (0, U_inf = {self.speed:g}] m/s, got {min_flow_speed!r}"
            )
        if min_flow_speed is not None and self.wake_model != "prescribed":
            raise ValueError(
                f"min_flow_speed (a changing flow speed) needs the prescribed wake, got {wake!r}"
            )
        self.min_flow_speed = u_min
        cap = self._rows_for(u_min)
        if cap > MAX_WAKE_ROWS:
            raise ValueError(
                f"the wake would need {cap:,} rows (wake_length_chords * chord_m / (U dt)), more than "
                f"{MAX_WAKE_ROWS:,}: raise dt (here {dt:.3g} s) or U, or shorten the wake"
            )
        offset = float(self.stations.x_vert[self.nx] - self.stations.x_col[self.nx - 1])
        self.wake = WakeBuffer(cap, self.ny)
        self.wake.set_row_limit(self._rows_for(self.speed))
        self.wake_influence: WakeInfluence = (
            CoarsenedWakeInfluence(self.far_wake_coarsening, self.speed * dt, offset)
            if self.far_wake_coarsening > 0.0
            else ExactWakeInfluence()
        )
        self._n_seg_b = lattice_segment_count(self.nx, self.ny)
        self._aic = np.zeros((self.n_panels, self.n_panels))
        self.span_symmetry = bool(span_symmetry)
        self._mirror_col = self._mirror_mid = None
        if self.span_symmetry:
            col, mid = lattice_mirrors(self.nx, self.ny)
            self._mirror_col, self._mirror_mid = SpanMirror(col), SpanMirror(mid)
        self.reset()

    def _rows_for(self, speed: float) -> int:
        """Rows that cover the wake length at ``speed`` (m/s): ceil(L c / (U dt))."""
        return max(1, math.ceil(self.wake_length_chords * self.cfg.chord_m / (speed * self.dt) - 1e-9))

    # ------------------------------------------------------------------ state
    def reset(self) -> None:
        """Flow at rest: empty wake, zero circulation history, t = 0."""
        self.wake.reset()
        self._g_hist = np.zeros((2, self.n_panels))  # Gamma^n, Gamma^{n-1}
        self.time_s = 0.0
        self.n_steps = 0
        self._geom_key: tuple[float, bytes] | None = None
        self._geom: Geometry | None = None
        self._wake_key: tuple[tuple[float, bytes] | None, int] | None = None
        self._wake_vel: tuple[np.ndarray, np.ndarray] | None = None
        self._refresh_far = False
        self._last: tuple[Geometry, np.ndarray, np.ndarray, float, np.ndarray] | None = None
        #: evaluations of the far wake's velocity at the body since the reset (the costly part of a
        #: step: once or twice per coupled step, docs/model.md section 8)
        self.far_wake_evaluations = 0

    def set_flow_speed(self, speed: float) -> None:
        """Swim at U_inf = ``speed`` (m/s, in [min_flow_speed, 50]) from the next step on (the
        body frame's free stream; prescribed wake only). The stored wake keeps its rows and from
        now on convects at the new speed; the shed line moves to shed_offset U dt behind the
        trailing edge, and the newest rows that cover the wake length are kept."""
        if self.wake_model != "prescribed":
            raise ValueError(
                f"a changing flow speed needs the prescribed wake, this solver's is {self.wake_model!r}"
            )
        u = check_flow_speed("speed", speed, self.min_flow_speed)
        if u == self.speed:
            return
        self.speed = u
        self.cfg = self.cfg.replace(freestream_speed_m_s=u)
        self._shed_dist = self.shed_offset * u * self.dt
        self.stations = with_trailing_offset(self.stations, self.cfg, self._shed_dist)
        offset = float(self.stations.x_vert[self.nx] - self.stations.x_col[self.nx - 1])
        if self.far_wake_coarsening > 0.0:
            self.wake_influence = CoarsenedWakeInfluence(self.far_wake_coarsening, u * self.dt, offset)
        self.wake.set_row_limit(self._rows_for(u))
        self._geom_key = None  # the last bound row's trailing leg moved
        self._wake_key = None
        self._wake_vel = None

    @property
    def wake_rows(self) -> int:
        """Number of wake rows currently held (<= wake capacity)."""
        return self.wake.count

    @property
    def wake_capacity(self) -> int:
        """Maximum number of wake rows (the truncation length in rows)."""
        return self.wake.capacity

    # ------------------------------------------------------------------ building blocks
    def _q(self, q) -> np.ndarray:
        if self.n_dof == 0:
            return np.zeros(0)
        if q is None:
            return np.zeros(self.n_dof)
        q = np.asarray(q, dtype=np.float64).reshape(-1)
        if q.size != self.n_dof:
            raise ValueError(f"beam state must have n_dof = {self.n_dof} entries, got {q.size}")
        return q

    def prepare(self, theta: float, q=None) -> Geometry:
        """Geometry and influence matrix at (theta, q); cached until they change."""
        q = self._q(q)
        key = (float(theta), q.tobytes())
        if key != self._geom_key:
            geom = build_geometry(self.stations, float(theta), q)
            influence_matrix(geom.verts, geom.colloc, geom.normals, self._core2, self._aic)
            self._geom, self._geom_key, self._geom_q = geom, key, q
        assert self._geom is not None  # set together with _geom_key (never None after a prepare)
        return self._geom

    def influence(self) -> np.ndarray:
        """The influence matrix of the last :meth:`prepare` (a copy)."""
        return self._aic.copy()

    def shed_line(self, geom: Geometry) -> np.ndarray:
        """The body line (Ny+1, 3) from which the wake is shed: the trailing leg of the last bound
        row (at ``shed_offset`` U dt behind the trailing edge)."""
        return geom.verts[self.nx]

    def wake_velocity(self, geom: Geometry) -> tuple[np.ndarray, np.ndarray]:
        """Wake-induced velocity at the collocation points (K, 3) and at the bound legs' midpoints
        (S_b, 3).

        The far wake (all segments not touching the first wake line) is evaluated once per wake
        state and geometry (once per wake state with ``reuse_wake_velocity``); the near
        segments, which move with the trailing edge, are evaluated at every call.
        """
        far_key = (None if self.reuse_wake_velocity else self._geom_key, self.wake.version)
        if self._refresh_far:  # requested by refresh_wake_velocity(): evaluate at this geometry
            self._wake_key = None
            self._refresh_far = False
        near, far = self.wake_influence.segments(self.wake, self.shed_line(geom))
        mids = self._bound_midpoints(geom)
        if far_key != self._wake_key:
            v_col = np.zeros((self.n_panels, 3))
            v_mid = np.zeros((self._n_seg_b, 3))
            if far.shape[1]:
                if self.far_wake_single_precision:
                    far = np.ascontiguousarray(far, dtype=np.float32)
                self._add_induced(geom.colloc, self._mirror_col, far, v_col)
                self._add_induced(mids, self._mirror_mid, far, v_mid)
            self._wake_vel, self._wake_key = (v_col, v_mid), far_key
            self.far_wake_evaluations += 1
        assert self._wake_vel is not None  # set together with _wake_key
        v_col = self._wake_vel[0].copy()
        v_mid = self._wake_vel[1].copy()
        if near.shape[1]:
            self._add_induced(geom.colloc, self._mirror_col, near, v_col)
            self._add_induced(mids, self._mirror_mid, near, v_mid)
        return v_col, v_mid

    def _add_induced(self, points: np.ndarray, mirror, seg: np.ndarray, out: np.ndarray) -> None:
        """out += velocity of ``seg`` at the body ``points`` (half of them with span symmetry)."""
        if mirror is None:
            add_induced_velocity(points, seg, self._core2, out)
        else:
            mirror.add_induced(points, seg, self._core2, out)

    def refresh_wake_velocity(self) -> None:
        """Re-evaluate the far wake's induced velocity at the geometry of the next :meth:`solve`
        (and, with ``reuse_wake_velocity``, keep it for the following solves of the step). The
        strongly coupled step calls this once its iterate is close to convergence, so that the
        frozen far-wake velocity belongs to the converged geometry (docs/model.md, section 8)."""
        self._refresh_far = True

    @property
    def core_radius_squared(self) -> float:
        """r_c^2 of the algebraic vortex core (m^2)."""
        return self._core2

    @property
    def last_solve(self) -> tuple[Geometry, np.ndarray, np.ndarray, float, np.ndarray] | None:
        """(geometry, ring circulations (K,), bound segments (7, S_b), theta_dot, q_dot) of the last
        :meth:`solve` of this step, or None after :meth:`advance`."""
        return self._last

    def _bound_midpoints(self, geom: Geometry) -> np.ndarray:
        v = geom.verts
        span = 0.5 * (v[:, :-1] + v[:, 1:])
        stream = 0.5 * (v[:-1] + v[1:])
        return np.ascontiguousarray(np.concatenate([span.reshape(-1, 3), stream.reshape(-1, 3)]))

    def body_rhs_matrix(self, geom: Geometry) -> np.ndarray:
        """B (K, 1 + n_dof) with rhs_body = B @ [theta_dot, q_dot] (normal body velocity)."""
        return np.concatenate([geom.bn_theta[:, None], geom.bn_q], axis=1)

    def rhs(self, geom: Geometry, theta_dot: float, q_dot, v_wake_col: np.ndarray) -> np.ndarray:
        """Right-hand side of the no-penetration condition, (K,):
        ``-(U X + v_wake) . n + v_body . n`` (free stream, wake, body motion)."""
        b = -self.speed * geom.normals[:, 0] - np.einsum("kd,kd->k", v_wake_col, geom.normals)
        b += theta_dot * geom.bn_theta
        if self.n_dof:
            b += geom.bn_q @ q_dot
        return b

    def circulation(self, b: np.ndarray) -> np.ndarray:
        """Ring circulations (K,) (or (K, m) for m right-hand sides) at the last :meth:`prepare`d
        geometry: one LU solve of the influence matrix (LAPACK gesv; a third of the cost of
        inverting it, and the geometry changes at every Newton iterate)."""
        return np.linalg.solve(self._aic, b)

    def circulation_rate_of(self, gamma: np.ndarray) -> np.ndarray:
        """dGamma/dt at the new level from the stored history (BDF2 or backward Euler)."""
        g0, g1 = self._g_hist
        if self.circulation_rate == "bdf2":
            return (3.0 * gamma - 4.0 * g0 + g1) / (2.0 * self.dt)
        return (gamma - g0) / self.dt

    def doublet_rate(self, gamma_dot: np.ndarray) -> np.ndarray:
        """Rate of the doublet strength at the unsteady-term load points, (K,) (or (m, K) for m
        stacked rates; linear in ``gamma_dot``)."""
        if self.unsteady_term == "ring":
            return gamma_dot
        g = gamma_dot.reshape(-1, self.nx, self.ny)
        out = 0.5 * g
        out[:, 1:] += 0.5 * g[:, :-1]
        return out.reshape(gamma_dot.shape)

    # ------------------------------------------------------------------ step
    def solve(self, theta: float, theta_dot: float, q=None, q_dot=None) -> UVLMResult:
        """Bound circulation and loads at the new time level for the given kinematics, with the
        current wake. Changes no state except caches; may be called repeatedly within a step.

        :param theta: root pitch (rad); :param theta_dot: pitch rate (rad/s).
        :param q, q_dot: beam DOFs and their rates (rotating frame), length n_dof; None = zeros
            (and ignored for a rigid tail).
        """
        q = self._q(q)
        q_dot = self._q(q_dot)
        geom = self.prepare(theta, q)
        v_wake_col, v_wake_mid = self.wake_velocity(geom)
        gamma = self.circulation(self.rhs(geom, theta_dot, q_dot, v_wake_col))
        gamma_dot = self.circulation_rate_of(gamma)

        seg = np.empty((7, self._n_seg_b))
        lattice_segments(geom.verts, gamma.reshape(self.nx, self.ny), seg)
        mids = 0.5 * (seg[0:3] + seg[3:6]).T
        vel = np.ascontiguousarray(mids) * 0.0
        vel[:, 0] = self.speed
        vel += v_wake_mid
        self._add_induced(np.ascontiguousarray(mids), self._mirror_mid, seg, vel)
        v_vert = vertex_velocity(self.stations, geom, theta_dot, q_dot)
        v_mid = segment_body_velocity(self.stations, v_vert)
        vel -= v_mid
        # net circulation of the trailing-edge legs: minus the newest wake ring
        te0 = self.nx * self.ny
        seg_net = seg.copy()
        if self.te_leg_force:
            seg_net[6, te0 : te0 + self.ny] += self.wake.first_row_gamma()
        else:
            seg_net[6, te0 : te0 + self.ny] = 0.0
        v_ld = load_point_velocity(self.stations, geom, theta_dot, q_dot)
        res = compute_loads(
            self.stations, geom, seg_net, vel, v_mid, v_ld, gamma, gamma_dot,
            self.doublet_rate(gamma_dot), theta_dot, self.rho, self.speed,
        )  # fmt: skip
        self._last = (geom, gamma, seg, theta_dot, q_dot)
        return res

    def advance(self) -> None:
        """Accept the last :meth:`solve`: convect the wake, shed the trailing-edge row (Kutta
        condition: the new wake ring takes the trailing-edge bound circulation), store Gamma."""
        if self._last is None:
            raise RuntimeError("advance() needs a solve() at the new time level first")
        geom, gamma, seg_b, _, _ = self._last
        te_line = self.shed_line(geom).copy()
        dt = self.dt
        wk = self.wake
        new_line = self.wake_convection.convect(wk, te_line, seg_b, self.speed, dt, self._convection_core2)
        g = gamma.reshape(self.nx, self.ny)
        wk.shed(new_line, g[self.nx - 1])
        self._g_hist[1] = self._g_hist[0]
        self._g_hist[0] = gamma
        self.time_s += dt
        self.n_steps += 1
        self._last = None
        self._wake_key = None
        self._wake_vel = None

    def step(self, theta: float, theta_dot: float, q=None, q_dot=None) -> UVLMResult:
        """``solve`` then ``advance`` (prescribed kinematics)."""
        res = self.solve(theta, theta_dot, q, q_dot)
        self.advance()
        return res

    # ------------------------------------------------------------------ diagnostics
    def wake_circulation(self) -> np.ndarray:
        """Wake ring circulations (rows, Ny), newest row first (m^2/s)."""
        return self.wake.ordered_gamma()

    def wake_vertices(self) -> np.ndarray:
        """Wake vertex lines (rows + 1, Ny + 1, 3), line 0 = trailing leg of the last bound row at
        the last solved geometry (or at the last prepared one), newest first (m)."""
        geom = self._geom if self._geom is not None else self.prepare(0.0)
        return self.wake.ordered_lines(self.shed_line(geom))

    def max_wake_circulation(self) -> float:
        """max |Gamma| over the wake rings (m^2/s), the quantity of the paper's fig. 5."""
        if self.wake.count == 0:
            return 0.0
        return float(np.abs(self.wake.gamma[self.wake.slots()]).max())
