"""FAST fidelity: frozen-wake, linear-circulation UVLM with quadratic loads (issue 5).

The circulation dynamics of the reference UVLM (:mod:`piezotail_env.uvlm`) are linearised about
the undeformed plate at theta = 0 aligned with the flow, with the wake a planar sheet frozen in
place behind the trailing edge (rows at x = x_vert[Nx] + m U dt, z = 0, a shift register of the
shed trailing-edge circulations). The lattice (stations, tip inset, shed offset, core, wake
length, BDF2, midpoint unsteady term, force-free trailing legs) is exactly the reference's.

* circulation, first order:  A0 Gamma = U (w'_col - theta) + (w_dot_col - x_col theta_dot) - W gamma_w
* generalized force, first order (F . z_B ~ F_Z): rho U Gamma_net l_y on the spanwise legs
  (lines 0..Nx-1, the trailing legs are force-free as in the reference) + rho A mu_dot
* thrust, second order:  -F_X = sum rho Gamma_net l_y V_Z + sum rho A mu_dot Z'
  (V_Z the induced minus body Z velocity at the leg midpoints, Z' = -theta + w' at the panel
  centres); lateral force F_Z and the root moment M_y = -sum x F_Z to first order, so the input
  power -M_y theta_dot and the fluid power -sum F_Z v_Z are exact to second order.

The coupled step is one linear Newmark solve: Gamma^{n+1} = c_n + Z_q q + Z_v q_dot, so the
fluid load is f - C_a q_dot - K_a q with K_a = -P Z_q, C_a = -P Z_v (P maps Gamma^{n+1} to the
generalized force, BDF2 included). See ``docs/fast.md``.

API: :class:`FastCoupledSolver` has the interface of :class:`piezotail_env.coupling.CoupledSolver`
(``reset``, ``step``, ``set_load_resistance``, ``state``, ``dt``, ``beam``) plus
:meth:`FastCoupledSolver.run` (many steps in one numba call) and :func:`simulate_fast`.
"""

from __future__ import annotations

import hashlib
import json
import os
from pathlib import Path

import numpy as np

from piezotail_env.config import TailConfig
from piezotail_env.coupling import StepRecord
from piezotail_env.newmark import BeamState, NewmarkIntegrator
from piezotail_env.structure import build_beam
from piezotail_env.uvlm.kernels import influence_matrix
from piezotail_env.uvlm.wake import wake_groups

__all__ = [
    "FastOperators",
    "FastCoupledSolver",
    "build_operators",
    "operator_cache_key",
    "simulate_fast",
    "wake_groups",
]

#: Bump when the operators' definition changes: invalidates every on-disk cache file.
OPERATOR_FORMAT = 2
_SCALARS = ("speed", "rho", "dt", "nx", "ny", "n_panels", "n_dof", "capacity", "n_half", "wake_lumping",
            "n_groups")

#: Default wake lumping (docs/fast.md, "Wake lumping"): a group of wake rows may be as long as this
#: fraction of its distance from the last collocation point. 0 keeps every row exact.
DEFAULT_WAKE_LUMPING = 0.2


class FastOperators:
    """Operators of the linearised lattice for one (config, dt, UVLM options); built once.

    :ivar ainv: A0^-1 (K, K) at theta = 0, q = 0.
    :ivar g_theta, g_thetad: (K,) Gamma per unit theta and theta_dot (A0^-1 of -U and -x_col).
    :ivar z_q, z_v: (K, n) Gamma per unit q and q_dot.
    :ivar wake_op: (cap, ny, 2K) per wake ring (age m, span j): [A0^-1 W ; V_z at the legs].
    :ivar group_start: (n_groups + 1,) start ages of the lumped wake groups (:func:`wake_groups`).
    :ivar group_centre: (n_groups,) mean age of each group.
    :ivar wake_a, wake_b: (n_groups, ny, 2K) least-squares linear fit of ``wake_op`` over each group's
        ages, W_m ~ A_g + B_g (m - centre_g); the wake term is sum_g A_g S0_g + B_g S1_g with
        S0 = sum Gamma_m, S1 = sum Gamma_m (m - centre) (exact for every wake whose rows' operators vary
        linearly within a group; lumping = 0 is the exact frozen-wake model).
    :ivar vb: (K, K) Z velocity at the spanwise legs of lines 0..Nx-1 per unit ring Gamma.
    :ivar p_gen: (n, K) generalized force per unit Gamma^{n+1} (BDF2 3/(2dt) part included).
    :ivar q_hist: (n, K) generalized force per unit (-4 Gamma^n + Gamma^{n-1}).
    """

    def __init__(
        self, cfg: TailConfig, dt: float, uvlm_options: dict | None = None,
        wake_lumping: float = DEFAULT_WAKE_LUMPING,
    ) -> None:  # fmt: skip
        from piezotail_env.uvlm import UVLMSolver

        opts = dict(uvlm_options or {})
        for key, ok in (("unsteady_term", "midpoint"), ("te_leg_force", False), ("near_wake_lumping", False),
                        ("circulation_rate", "bdf2")):  # fmt: skip
            if opts.get(key, ok) != ok:
                raise ValueError(f"the fast model supports only {key}={ok!r}")
        uv = UVLMSolver(cfg, dt, **opts)
        st = uv.stations
        self.stations = st
        nx, ny = st.nx, st.ny
        k = nx * ny
        n = st.n_dof
        speed, rho = uv.speed, uv.rho
        self.speed, self.rho, self.dt = speed, rho, float(dt)
        self.nx, self.ny, self.n_panels, self.n_dof = nx, ny, k, n
        geom = uv.prepare(0.0, np.zeros(n))
        a0 = uv.influence()
        self.ainv = np.linalg.inv(a0)
        core2 = uv.core_radius_squared
        cap = uv.wake_capacity
        self.capacity = cap
        h = speed * dt
        # planar frozen wake lattice: line m at x_vert[Nx] + m U dt
        wv = np.zeros((cap + 1, ny + 1, 3))
        wv[:, :, 0] = (st.x_vert[nx] + h * np.arange(cap + 1))[:, None]
        wv[:, :, 1] = st.y_vert[None, :]
        w_col = np.zeros((k, cap * ny))
        influence_matrix(wv, geom.colloc, geom.normals, core2, w_col)
        # spanwise-leg midpoints of lines 0..Nx-1 (row-major like Gamma), Z velocity operators
        mids = np.zeros((k, 3))
        mids[:, 0] = np.repeat(st.x_vert[:nx], ny)
        mids[:, 1] = np.tile(0.5 * (st.y_vert[:-1] + st.y_vert[1:]), nx)
        zn = np.zeros((k, 3))
        zn[:, 2] = 1.0
        vb = np.zeros((k, k))
        influence_matrix(np.ascontiguousarray(geom.verts), mids, zn, core2, vb)
        vw = np.zeros((k, cap * ny))
        influence_matrix(wv, mids, zn, core2, vw)
        self.vb = vb
        aw = self.ainv @ w_col
        self.wake_op = np.ascontiguousarray(np.concatenate([aw, vw], axis=0).T.reshape(cap, ny, 2 * k))
        # wake lumping: groups of rows far from the plate share a linear fit of their operators
        self.wake_lumping = float(wake_lumping)
        starts = wake_groups(cap, h, float(st.x_vert[nx] - st.x_col[nx - 1]), self.wake_lumping)
        ng = len(starts) - 1
        self.n_groups = ng
        self.group_start = starts
        centre = np.zeros(ng)
        wa = np.zeros((ng, ny, 2 * k))
        wb = np.zeros((ng, ny, 2 * k))
        for g in range(ng):
            ages = np.arange(starts[g], starts[g + 1])
            centre[g] = ages.mean()
            rel = ages - centre[g]
            blk = self.wake_op[starts[g] : starts[g + 1]]
            wa[g] = blk.mean(axis=0)
            den = float(rel @ rel)
            if den > 0.0:
                wb[g] = np.tensordot(rel, blk, axes=(0, 0)) / den
        self.group_centre = centre
        self.wake_a, self.wake_b = wa, wb
        # half-span operators of the kernel: the lattice, the pitch and hence Gamma and the wake are
        # symmetric in y, so columns j and ny-1-j are folded and only rows j < nyh kept
        nyh = (ny + 1) // 2
        self.n_half = nyh
        self.wake_half_a = _fold_half(wa, nx, ny)
        self.wake_half_b = _fold_half(wb, nx, ny)
        # right-hand side pieces (see module docstring; signs checked against UVLMSolver.rhs)
        x_col = np.repeat(st.x_col, ny)
        self.g_theta = self.ainv @ (-speed * np.ones(k))
        self.g_thetad = self.ainv @ (-x_col)
        if n:
            s_col = np.repeat(st.dn_col, ny, axis=0)
            n_col = np.repeat(st.n_col, ny, axis=0)
            self.z_q = self.ainv @ (speed * s_col)
            self.z_v = self.ainv @ n_col
        else:
            self.z_q = np.zeros((k, 0))
            self.z_v = np.zeros((k, 0))
        # loads
        self.span_len = np.ascontiguousarray(np.diff(st.y_vert))
        self.x_span = np.ascontiguousarray(st.x_vert[:nx])
        self.n_span = np.ascontiguousarray(st.n_vert[:nx])
        self.area = np.ascontiguousarray(geom.areas)
        self.x_load = np.ascontiguousarray(st.x_load)
        self.n_load = np.ascontiguousarray(st.n_load)
        self.dn_load = np.ascontiguousarray(st.dn_load)
        # generalized force: F = G_s Gamma_net-form + G_u mu_dot
        # spanwise: row i gets rho U l_j (Gamma_i - Gamma_{i-1}) -> net operator
        net = np.eye(k)
        net[np.arange(ny, k), np.arange(0, k - ny)] = -1.0
        dbl = 0.5 * np.eye(k)
        dbl[np.arange(ny, k), np.arange(0, k - ny)] = 0.5
        self.net, self.dbl = net, dbl
        fz_leg = rho * speed * np.tile(self.span_len, nx)[:, None] * net  # (K, K): F_Z per leg
        fz_uns = (rho * self.area)[:, None] * dbl / (2.0 * dt)  # per unit (3G - 4G^n + G^{n-1})
        self.fz_leg, self.fz_uns = fz_leg, fz_uns
        if n:
            n_leg = np.repeat(self.n_span, ny, axis=0)  # (K, n)
            n_ld = np.repeat(self.n_load, ny, axis=0)
            self.p_gen = n_leg.T @ fz_leg + 3.0 * (n_ld.T @ fz_uns)
            self.q_hist = n_ld.T @ fz_uns
        else:
            self.p_gen = np.zeros((0, k))
            self.q_hist = np.zeros((0, k))
        for name in ("ainv", "g_theta", "g_thetad", "z_q", "z_v", "vb", "p_gen", "q_hist"):
            setattr(self, name, np.ascontiguousarray(getattr(self, name)))


def _fold_half(op: np.ndarray, nx: int, ny: int) -> np.ndarray:
    """(rows, ny, 2K) -> (rows, nyh, 2 nx nyh): mirror columns summed, only rows j < nyh kept."""
    rows = op.shape[0]
    nyh = (ny + 1) // 2
    full = op.reshape(rows, ny, 2, nx, ny)
    folded = full[:, :nyh].copy()
    folded[:, : ny // 2] += full[:, ny - 1 : ny - 1 - ny // 2 : -1]
    return np.ascontiguousarray(folded[..., :nyh].reshape(rows, nyh, 2 * nx * nyh))


def operator_cache_key(
    cfg: TailConfig, dt: float, uvlm_options: dict | None = None, wake_lumping: float = DEFAULT_WAKE_LUMPING
) -> str:
    """SHA-256 of everything the operators depend on: configuration, dt (exact bits), lattice
    options, wake lumping, operator format and package version."""
    from piezotail_env import __version__

    payload = json.dumps(
        {"cfg": cfg.to_dict(), "dt": float(dt).hex(), "opts": sorted((uvlm_options or {}).items()),
         "lumping": float(wake_lumping).hex(), "format": OPERATOR_FORMAT, "version": __version__},
        sort_keys=True, default=repr,
    )  # fmt: skip
    return hashlib.sha256(payload.encode()).hexdigest()


def _arrays_digest(arrays: dict) -> str:
    h = hashlib.sha256()
    for name in sorted(arrays):
        a = np.ascontiguousarray(arrays[name])
        h.update(name.encode())
        h.update(str(a.dtype).encode() + str(a.shape).encode())
        h.update(a.tobytes())
    return h.hexdigest()


def build_operators(
    cfg: TailConfig, dt: float, uvlm_options: dict | None = None, cache_dir: str | Path | None = None,
    wake_lumping: float = DEFAULT_WAKE_LUMPING,
) -> FastOperators:
    """The :class:`FastOperators` of (cfg, dt), optionally through an on-disk cache.

    With ``cache_dir`` the operators are stored in ``cache_dir/fast-<key>.npz`` (key:
    :func:`operator_cache_key`) together with the key and a SHA-256 of the arrays. A file whose key
    or checksum does not match, or that cannot be read, is rebuilt and overwritten (atomically),
    never used. Loaded operators have ``stations = None`` (not needed by the solver).
    """
    if cache_dir is None:
        return FastOperators(cfg, dt, uvlm_options, wake_lumping)
    key = operator_cache_key(cfg, dt, uvlm_options, wake_lumping)
    path = Path(cache_dir) / f"fast-{key}.npz"
    if path.exists():
        try:
            with np.load(path, allow_pickle=False) as z:
                data = {k: z[k] for k in z.files}
            meta = json.loads(str(data.pop("__meta__")))
            if meta["key"] == key and meta["digest"] == _arrays_digest(data):
                ops = FastOperators.__new__(FastOperators)
                ops.stations = None
                for name, val in data.items():
                    setattr(ops, name, np.ascontiguousarray(val))
                for name, val in meta["scalars"].items():
                    setattr(ops, name, val)
                return ops
        except Exception:  # noqa: BLE001 - any unreadable file is rebuilt
            pass
    ops = FastOperators(cfg, dt, uvlm_options, wake_lumping)
    arrays = {k: v for k, v in vars(ops).items() if isinstance(v, np.ndarray)}
    meta = {"key": key, "digest": _arrays_digest(arrays), "scalars": {k: getattr(ops, k) for k in _SCALARS}}
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(f".tmp{os.getpid()}.npz")
    np.savez(tmp, __meta__=np.array(json.dumps(meta)), **arrays)
    os.replace(tmp, path)
    return ops


class FastCoupledSolver:
    """Beam + circuit + linearised UVLM, one linear solve per step; same API as ``CoupledSolver``.

    :param config: the tail. :param load_resistance_ohm: R (Ohm). :param dt: time step (s).
    :param uvlm_options: UVLMSolver keywords defining the lattice (``wake_length_chords``,
        ``core_radius``, ``shed_offset``, ``tip_inset``); other options must keep their defaults.
    :param operators: prebuilt :class:`FastOperators` (shared between solvers of one (cfg, dt)).
    :param cache_dir: on-disk operator cache folder (:func:`build_operators`); None = no cache.
    :param wake_lumping: wake-row grouping (:data:`DEFAULT_WAKE_LUMPING`; 0 = every row exact).
    """

    fluid = "fast"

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
        self.dt = float(dt)
        if operators is None:
            operators = build_operators(config, self.dt, uvlm_options, cache_dir=cache_dir,
                                        wake_lumping=wake_lumping)  # fmt: skip
        self.ops = operators
        if abs(self.ops.dt - self.dt) > 1e-15 * self.dt:
            raise ValueError("operators were built for another dt")
        self.uvlm = None
        self.state: BeamState | None = None
        self.step_index = 0
        self.set_load_resistance(load_resistance_ohm)

    @property
    def load_resistance_ohm(self) -> float:
        return self.integrator.load_resistance_ohm

    def set_load_resistance(self, load_resistance_ohm: float) -> None:
        """Change R for the following steps (rebuilds the 16 x 16 effective matrices)."""
        self.integrator = NewmarkIntegrator(self.beam, load_resistance_ohm, self.dt)
        ops, beam, dt = self.ops, self.beam, self.dt
        n = beam.n_dof
        self.k_a = -ops.p_gen @ ops.z_q if n else np.zeros((0, 0))
        self.c_a = -ops.p_gen @ ops.z_v if n else np.zeros((0, 0))
        if n:
            self._c_tot = np.ascontiguousarray(beam.damping + self.integrator.electric_damping + self.c_a)
            self._k_tot0 = np.ascontiguousarray(beam.stiffness_bending + self.k_a)
            s0 = beam.mass + 0.5 * dt * self._c_tot + 0.25 * dt * dt * self._k_tot0
            self._s0 = np.ascontiguousarray(s0)
            self._pz_theta = ops.p_gen @ ops.g_theta
            self._pz_thetad = ops.p_gen @ ops.g_thetad
        else:
            z = np.zeros((0, 0))
            self._c_tot = self._k_tot0 = self._s0 = z
            self._pz_theta = self._pz_thetad = np.zeros(0)

    # ------------------------------------------------------------------ state
    def reset(self, theta_ddot0: float = 0.0) -> StepRecord:
        """Tail at rest and undeformed, fluid at rest (no wake), V = 0, at t = 0."""
        ops = self.ops
        self.state = self.integrator.initial_state(theta_ddot0)
        self.step_index = 0
        self.g0 = np.zeros(ops.n_panels)
        self.g1 = np.zeros(ops.n_panels)
        self.gw = np.zeros((ops.capacity, ops.ny))
        self.head = np.array([ops.capacity - 1], dtype=np.int64)
        self.last_circulation = np.zeros(ops.n_panels)
        torque = self.integrator.root_torque(self.state, 0.0, theta_ddot0)
        return StepRecord(self.state, torque)

    def _wake_term(self) -> np.ndarray:
        """[A0^-1 W gamma_w ; V_z(legs) of the wake] (2K,) from the lumped groups (newest first)."""
        ops = self.ops
        cap = ops.capacity
        slots = (self.head[0] - np.arange(cap) + cap) % cap
        g = self.gw[slots]
        rel = np.arange(cap) - np.repeat(ops.group_centre, np.diff(ops.group_start))
        s0 = np.add.reduceat(g, ops.group_start[:-1], axis=0)
        s1 = np.add.reduceat(g * rel[:, None], ops.group_start[:-1], axis=0)
        return np.einsum("gj,gjr->r", s0, ops.wake_a) + np.einsum("gj,gjr->r", s1, ops.wake_b)

    def step(self, theta1: float, theta_dot1: float, theta_ddot1: float) -> StepRecord:
        """Advance to t + dt under the root pitch (theta, theta_t, theta_tt) at the new level."""
        if self.state is None:
            raise RuntimeError("call reset() before step()")
        ops, beam = self.ops, self.beam
        k = ops.n_panels
        s0 = self.state
        self.step_index += 1
        ww = self._wake_term()
        c_n = theta1 * ops.g_theta + theta_dot1 * ops.g_thetad - ww[:k]
        if beam.n_dof:
            force = ops.p_gen @ c_n + ops.q_hist @ (-4.0 * self.g0 + self.g1)
            s1 = self.integrator.step(
                s0, theta_dot1, theta_ddot1, force=force, added_damping=self.c_a, added_stiffness=self.k_a
            )
            gam = c_n + ops.z_q @ s1.q + ops.z_v @ s1.v
        else:
            s1 = self.integrator.step(s0, theta_dot1, theta_ddot1)
            gam = c_n
        loads = self._loads(gam, ww[k:], theta1, theta_dot1, s1)
        torque = self.integrator.root_torque(s1, theta_dot1, theta_ddot1) - loads["moment"]
        # accept: history, shed
        self.g1, self.g0 = self.g0, gam
        cap = ops.capacity
        self.head[0] = (self.head[0] + 1) % cap
        self.gw[self.head[0]] = gam[(ops.nx - 1) * ops.ny :]
        self.last_circulation = gam
        self.state = s1
        return StepRecord(
            state=s1,
            root_torque_n_m=float(torque),
            thrust_n=loads["thrust"],
            lateral_force_n=loads["lateral"],
            input_power_w=loads["p_in"],
            fluid_power_w=loads["p_fluid"],
            propulsive_power_w=loads["thrust"] * ops.speed,
            newton_iterations=1,
        )

    def _loads(self, gam, vz_wake, theta, theta_dot, s1) -> dict:
        ops = self.ops
        ny, rho = ops.ny, ops.rho
        n = ops.n_dof
        qd = s1.v if n else np.zeros(0)
        q = s1.q if n else np.zeros(0)
        v_leg = np.repeat(-ops.x_span * theta_dot + ops.n_span @ qd, ny)
        v_ld = np.repeat(-ops.x_load * theta_dot + ops.n_load @ qd, ny)
        slope_ld = np.repeat(-theta + ops.dn_load @ q, ny)
        gnet = ops.net @ gam
        vz = ops.vb @ gam + vz_wake - v_leg
        l_y = np.tile(ops.span_len, ops.nx)
        fz_leg = rho * ops.speed * gnet * l_y
        fz_uns = ops.fz_uns @ (3.0 * gam - 4.0 * self.g0 + self.g1)
        fx = -np.sum(rho * gnet * l_y * vz) - np.sum(fz_uns * slope_ld)
        x_leg = np.repeat(ops.x_span, ny)
        x_ld = np.repeat(ops.x_load, ny)
        my = -float(x_leg @ fz_leg + x_ld @ fz_uns)
        return {
            "thrust": float(-fx),
            "lateral": float(fz_leg.sum() + fz_uns.sum()),
            "moment": my,
            "p_in": -my * theta_dot,
            "p_fluid": -float(fz_leg @ v_leg + fz_uns @ v_ld),
        }

    # ------------------------------------------------------------------ many steps in one call
    def run(self, theta, theta_dot, theta_ddot) -> np.ndarray:
        """Advance len(theta) steps in one numba call (prescribed pitch at the new levels).

        :return: (n_steps, 6): thrust, lateral force, input power, fluid power, root torque,
            voltage per step. ``state`` holds the final beam state afterwards and
            ``q_history``, ``v_history`` (n_steps, n_dof) the beam DOFs and rates per step.
        """
        from piezotail_env.fast_kernels import N_OUT, run_interval

        if self.state is None:
            raise RuntimeError("call reset() before run()")
        theta = np.ascontiguousarray(theta, dtype=np.float64)
        theta_dot = np.ascontiguousarray(theta_dot, dtype=np.float64)
        theta_ddot = np.ascontiguousarray(theta_ddot, dtype=np.float64)
        n_steps = theta.shape[0]
        ops, beam, integ = self.ops, self.beam, self.integrator
        nd = beam.n_dof
        s = self.state
        q, v, a = s.q.copy(), s.v.copy(), s.a.copy()
        volt = np.array([s.voltage])
        if not hasattr(self, "_work") or self._work[0].shape[0] != nd:
            k = ops.n_panels
            self._work = (
                np.zeros(nd), np.zeros((nd, nd)), np.zeros(nd), np.zeros(k), np.zeros(k),
                np.zeros(2 * k), np.zeros(nd), np.zeros(nd), np.zeros(2 * ops.nx * ops.n_half),
            )  # fmt: skip
        out = np.zeros((n_steps, N_OUT))
        #: beam DOFs and rates at the new levels of the last run() call, (n_steps, n_dof)
        self.q_history = np.zeros((n_steps, nd))
        self.v_history = np.zeros((n_steps, nd))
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
            q, v, a, volt, g0, g1, self.gw, self.head,
            *self._work, out, self.q_history, self.v_history,
        )  # fmt: skip
        self.g0, self.g1 = g0, g1
        self.last_circulation = g0.copy()
        self.step_index += n_steps
        self.state = BeamState(s.t + n_steps * self.dt, q, v, a, float(volt[0]))
        return out


def simulate_fast(
    config: TailConfig,
    frequency_hz: float,
    pitch_amplitude_deg: float = 8.0,
    load_resistance_ohm: float = 2e4,
    cycles: int = 10,
    dt: float | None = None,
    average_cycles: int = 2,
    ramp_cycles: float | None = None,
):
    """``simulate(..., fluid="uvlm", fidelity="fast")``: the fast model with the same kinematics,
    ramp, validation and result type as the reference (the whole run is one
    :meth:`FastCoupledSolver.run` call; no wake diagnostics; ``newton_iterations`` = 1)."""
    from piezotail_env.simulate import simulate

    return simulate(config, frequency_hz, pitch_amplitude_deg, load_resistance_ohm, cycles=cycles,
                    fluid="uvlm", dt=dt, fidelity="fast", average_cycles=average_cycles,
                    ramp_cycles=ramp_cycles)  # fmt: skip
