"""The linearised lattice: frozen planar wake, circulation linear in the motion (docs/fast.md).

The circulation dynamics of the reference UVLM (:mod:`piezotail_env.fluid.uvlm`) are linearised
about the undeformed plate at theta = 0 aligned with the flow, with the wake a planar sheet frozen in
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

:class:`FastOperators` holds the matrices of one (config, dt, lattice options), built once;
:func:`build_operators` caches them on disk. The coupled solver that uses them is
:class:`piezotail_env.solvers.fast.FastCoupledSolver`.
"""

from __future__ import annotations

import hashlib
import json
import os
from pathlib import Path

import numpy as np

from piezotail_env._version import __version__
from piezotail_env.config import TailConfig
from piezotail_env.fluid.uvlm.kernels import influence_matrix
from piezotail_env.fluid.uvlm.lattice import Stations
from piezotail_env.fluid.uvlm.solver import UVLMSolver
from piezotail_env.fluid.uvlm.wake import wake_groups

__all__ = [
    "DEFAULT_WAKE_LUMPING",
    "OPERATOR_FORMAT",
    "FastOperators",
    "build_operators",
    "operator_cache_key",
]

#: Bump when the operators' definition changes: invalidates every on-disk cache file.
OPERATOR_FORMAT = 2
_SCALARS = (
    "speed",
    "rho",
    "dt",
    "nx",
    "ny",
    "n_panels",
    "n_dof",
    "capacity",
    "n_half",
    "wake_lumping",
    "n_groups",
)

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
        opts = dict(uvlm_options or {})
        for key, ok in (("unsteady_term", "midpoint"), ("te_leg_force", False), ("circulation_rate", "bdf2"),
                        ("wake", "prescribed"), ("far_wake_coarsening", 0.0)):  # fmt: skip
            if opts.get(key, ok) != ok:
                raise ValueError(f"the fast model supports only {key}={ok!r}")
        uv = UVLMSolver(cfg, dt, **opts)
        st = uv.stations
        self.stations: Stations | None = st  # None when loaded from the cache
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
    cfg: TailConfig,
    dt: float,
    uvlm_options: dict | None = None,
    cache_dir: str | Path | None = None,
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
    # mypy matches **arrays against savez's keyword-only allow_pickle: bool (the keys are array names)
    np.savez(tmp, __meta__=np.array(json.dumps(meta)), **arrays)  # type: ignore[arg-type]
    os.replace(tmp, path)
    return ops
