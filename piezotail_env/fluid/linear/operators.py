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

import contextlib
import hashlib
import json
import os
import uuid
import warnings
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
    "OperatorCacheWarning",
    "build_operators",
    "operator_cache_key",
]

#: Bump when the operators' definition or the cache file's layout changes: invalidates every on-disk
#: cache file (3: request, scalars and array names under the file's digest).
OPERATOR_FORMAT = 3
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


def _request_payload(cfg: TailConfig, dt: float, uvlm_options: dict | None, wake_lumping: float) -> str:
    """Canonical JSON of everything the operators depend on (hashed by :func:`operator_cache_key`)."""
    return json.dumps(
        {"cfg": cfg.to_dict(), "dt": float(dt).hex(), "opts": sorted((uvlm_options or {}).items()),
         "lumping": float(wake_lumping).hex(), "format": OPERATOR_FORMAT, "version": __version__},
        sort_keys=True, default=repr,
    )  # fmt: skip


def operator_cache_key(
    cfg: TailConfig, dt: float, uvlm_options: dict | None = None, wake_lumping: float = DEFAULT_WAKE_LUMPING
) -> str:
    """SHA-256 of everything the operators depend on: configuration (every field), dt (exact bits),
    lattice options, wake lumping, operator format and package version."""
    return hashlib.sha256(_request_payload(cfg, dt, uvlm_options, wake_lumping).encode()).hexdigest()


class OperatorCacheWarning(RuntimeWarning):
    """The operator cache could not be used (a file rejected and rebuilt, or not writable); the
    operators returned are correct, built in memory."""


def _file_digest(arrays: dict, meta: dict) -> str:
    """SHA-256 of a cache file's content: every array (name, dtype, shape, bytes) and every metadata
    field but the digest itself (key, request, scalars, array names)."""
    h = hashlib.sha256()
    signed = {k: v for k, v in meta.items() if k != "digest"}
    h.update(json.dumps(signed, sort_keys=True).encode())
    for name in sorted(arrays):
        a = np.ascontiguousarray(arrays[name])
        h.update(b"\0" + name.encode() + b"\0")
        h.update(str(a.dtype).encode() + str(a.shape).encode())
        h.update(a.tobytes())
    return h.hexdigest()


def _scalar(value: object) -> int | float:
    if isinstance(value, (int, np.integer)) and not isinstance(value, (bool, np.bool_)):
        return int(value)
    return float(value)  # type: ignore[arg-type]


def _expected_scalars(cfg: TailConfig, dt: float, wake_lumping: float) -> dict[str, int | float]:
    """The stored scalars that follow from the request alone (the others are checked via shapes)."""
    nx, ny = cfg.n_chordwise, cfg.n_spanwise
    return {"speed": float(cfg.freestream_speed_m_s), "rho": float(cfg.fluid_density), "dt": float(dt),
            "nx": nx, "ny": ny, "n_panels": nx * ny, "n_half": (ny + 1) // 2,
            "wake_lumping": float(wake_lumping)}  # fmt: skip


def _shape_problems(data: dict, sc: dict) -> list[str]:
    """Disagreements between the stored arrays' shapes and the stored scalars."""
    k, n, cap, nx, ny = sc["n_panels"], sc["n_dof"], sc["capacity"], sc["nx"], sc["ny"]
    ng, nh = sc["n_groups"], sc["n_half"]
    kh = 2 * nx * nh
    want = {"ainv": (k, k), "vb": (k, k), "z_q": (k, n), "z_v": (k, n), "p_gen": (n, k), "q_hist": (n, k),
            "wake_op": (cap, ny, 2 * k), "group_start": (ng + 1,), "group_centre": (ng,),
            "wake_a": (ng, ny, 2 * k), "wake_b": (ng, ny, 2 * k),
            "wake_half_a": (ng, nh, kh), "wake_half_b": (ng, nh, kh)}  # fmt: skip
    out = [f"{name} missing" for name in want if name not in data]
    out += [f"{name} has shape {data[name].shape}, the scalars say {shape}"
            for name, shape in want.items() if name in data and data[name].shape != shape]  # fmt: skip
    return out


def _check_file(data: dict, meta: dict, key: str, payload: str, expected: dict) -> str | None:
    """Why a read cache file must not be used (None: it is good)."""
    if meta.get("key") != key:
        return f"its key {str(meta.get('key'))[:12]}... is not the requested {key[:12]}..."
    if meta.get("request") != payload:
        return "its stored request differs from the requested one"
    if meta.get("digest") != _file_digest(data, meta):
        return "its digest does not match its content (corrupt or edited)"
    sc = meta.get("scalars")
    if not isinstance(sc, dict) or sorted(sc) != sorted(_SCALARS):
        return "its scalars are missing or incomplete"
    bad = [f"{k} = {sc[k]!r} (asked {v!r})" for k, v in expected.items() if sc[k] != v]
    if bad:
        return "its stored scalars disagree with the request: " + ", ".join(bad)
    if sorted(data) != sorted(meta.get("arrays", ())):
        return "its arrays are not the ones its metadata lists"
    problems = _shape_problems(data, sc)
    if problems:
        return "its arrays disagree with its scalars: " + "; ".join(problems)
    return None


def _load(path: Path, key: str, payload: str, expected: dict) -> FastOperators | None:
    """The operators stored in ``path``, or None (with a warning naming the reason) if the file is
    unreadable or does not hold exactly what was asked."""
    try:
        with np.load(path, allow_pickle=False) as z:
            data = {k: z[k] for k in z.files}
        meta = json.loads(str(data.pop("__meta__")))
        if not isinstance(meta, dict):
            raise ValueError("metadata is not a JSON object")
        reason = _check_file(data, meta, key, payload, expected)
    except Exception as exc:  # noqa: BLE001 - any unreadable file is rebuilt
        reason = f"could not read it ({type(exc).__name__}: {exc})"
    if reason is not None:
        warnings.warn(f"operator cache file {path} rebuilt: {reason}", OperatorCacheWarning, stacklevel=3)
        return None
    ops = FastOperators.__new__(FastOperators)
    ops.stations = None
    for name, val in data.items():
        setattr(ops, name, np.ascontiguousarray(val))
    for name, val in meta["scalars"].items():
        setattr(ops, name, val)
    return ops


def _store(path: Path, arrays: dict, meta: dict) -> None:
    """Write ``path`` atomically: a uniquely named temporary file in the same folder (created with
    O_EXCL and mode 0o666 less the umask, like any new file), then :func:`os.replace`. Concurrent
    writers (threads or processes) each use their own temporary file and the last replace wins; a
    reader sees the old file or a complete new one. The temporary file is removed on any failure."""
    path.parent.mkdir(parents=True, exist_ok=True)
    for _ in range(100):
        tmp = path.parent / f".{path.name}.{uuid.uuid4().hex}.tmp"
        try:
            fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL | getattr(os, "O_BINARY", 0), 0o666)
            break
        except FileExistsError:
            continue
    else:
        raise FileExistsError(f"no free temporary name in {path.parent}")
    try:
        with os.fdopen(fd, "wb") as fh:
            np.savez(fh, __meta__=np.array(json.dumps(meta)), **arrays)
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise


def build_operators(
    cfg: TailConfig,
    dt: float,
    uvlm_options: dict | None = None,
    cache_dir: str | Path | None = None,
    wake_lumping: float = DEFAULT_WAKE_LUMPING,
) -> FastOperators:
    """The :class:`FastOperators` of (cfg, dt), optionally through an on-disk cache.

    With ``cache_dir`` the operators are stored in ``cache_dir/fast-<key>.npz`` (key:
    :func:`operator_cache_key`) together with the key, the request it hashes, the scalars, the list
    of arrays and a SHA-256 over all of these and the arrays. A file that cannot be read, whose
    digest does not match, or whose stored key, request or scalars disagree with what was asked is
    rebuilt and overwritten, never used, with an :class:`OperatorCacheWarning` naming the file and
    the reason. A cache that cannot be written (an unwritable or odd ``cache_dir``: a regular file,
    a folder in place of the cache file, a full disk) gives an :class:`OperatorCacheWarning` naming
    the path and the reason, and the operators built are returned; no temporary file is left. The
    file is written atomically under a unique temporary name, so concurrent builders of one cache,
    threads or processes, all succeed (the last one's identical file stays). Loaded operators have
    ``stations = None`` (not needed by the solver).
    """
    if cache_dir is None:
        return FastOperators(cfg, dt, uvlm_options, wake_lumping)
    payload = _request_payload(cfg, dt, uvlm_options, wake_lumping)
    key = hashlib.sha256(payload.encode()).hexdigest()
    path = Path(cache_dir) / f"fast-{key}.npz"
    expected = _expected_scalars(cfg, dt, wake_lumping)
    if path.is_file():
        loaded = _load(path, key, payload, expected)
        if loaded is not None:
            return loaded
    ops = FastOperators(cfg, dt, uvlm_options, wake_lumping)
    arrays = {k: v for k, v in vars(ops).items() if isinstance(v, np.ndarray)}
    meta: dict = {"key": key, "request": payload, "scalars": {k: _scalar(getattr(ops, k)) for k in _SCALARS},
                  "arrays": sorted(arrays)}  # fmt: skip
    meta["digest"] = _file_digest(arrays, meta)
    try:
        _store(path, arrays, meta)
    except (OSError, ValueError) as exc:
        warnings.warn(
            f"operator cache: could not write {path} ({type(exc).__name__}: {exc}); "
            "the operators built in memory are returned",
            OperatorCacheWarning,
            stacklevel=2,
        )
    return ops
