"""Geometry of the bound vortex lattice on the (rigid or deflected) pitching plate.

Body frame B: x from the leading edge (root, pitch axis) to the trailing edge, y spanwise, z normal;
inertial frame I: ``r_I = R_y(theta) r_B`` with R_y = [[cos, 0, sin], [0, 1, 0], [-sin, 0, cos]].
A body point is r_B = (x, y, w(x, t)); behind the trailing edge (x > c) the rigid extension
w(c) + w'(c) (x - c) is used. The inertial velocity of a body point is
``v_I = theta_dot * Y x r_I + R_y(theta) (0, 0, w_dot)``.

Stations (fixed for a solver, uniform spacing dx = c / Nx, dy = b / Ny):

* ring vertex lines ``x_vert[i] = i dx + dx/4`` for i < Nx (leading legs at the panel quarter
  chords) and ``x_vert[Nx] = c + delta`` (the trailing leg of the last ring row, which is also the
  leading line of the wake; delta = shed_offset * U dt, see ``docs/uvlm.md``);
* collocation points at the panel three-quarter chords ``x_col[i] = i dx + 3 dx / 4``, mid-span of
  each panel column;
* panel edges ``x_panel[i] = i dx`` (areas).
* spanwise, the lattice is inset from each tip by a quarter of the panel span (Hough 1973), with
  uniform ring spacing (b - dy/2) / Ny; collocation points at the rings' mid-spans.

Each station has a row of the interpolation matrix that maps the beam DOFs q to w (and w' at the
collocation points), so the geometry of a deflected tail is a few small mat-vec products.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from piezotail_env.config import TailConfig
from piezotail_env.fluid.uvlm.kernels import add_induced_velocity, lattice_geometry
from piezotail_env.structure.beam import interpolation_matrices

__all__ = [
    "Stations",
    "Geometry",
    "SpanMirror",
    "build_stations",
    "with_trailing_offset",
    "build_geometry",
    "rotation_y",
]


def rotation_y(theta: float) -> np.ndarray:
    """R_y(theta): body -> inertial (a rotation by theta about +Y)."""
    c, s = np.cos(theta), np.sin(theta)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]], dtype=np.float64)


def _extrapolated_matrices(x: np.ndarray, cfg: TailConfig) -> tuple[np.ndarray, np.ndarray]:
    """(N, dN) at stations x, extended rigidly beyond the trailing edge (x > c)."""
    c = cfg.chord_m
    n_el = cfg.n_elements
    if cfg.rigid:
        return np.zeros((x.size, 0)), np.zeros((x.size, 0))
    xc = np.minimum(x, c)
    n, dn, _ = interpolation_matrices(xc, c, n_el)
    over = np.maximum(x - c, 0.0)[:, None]
    return n + over * dn, dn.copy()


@dataclass(frozen=True)
class Stations:
    """Fixed body-frame stations of a lattice and their beam interpolation rows.

    :ivar nx, ny: panels along the chord and the span.
    :ivar x_vert: (nx+1,) ring vertex lines (m); :ivar y_vert: (ny+1,) spanwise vertex positions (m).
    :ivar x_col: (nx,) collocation stations (m); :ivar y_mid: (ny,) panel mid-spans (m).
    :ivar x_panel: (nx+1,) panel edges (m); :ivar dy: panel span b / ny (m), used for areas.
    :ivar x_load: (nx,) stations where the unsteady term acts (panel centres, or the collocation
        stations for the classic ring form).
    :ivar n_vert, n_col, dn_col, n_panel, n_load, dn_load: interpolation rows (stations, n_dof) of
        w (w' for dn).
    :ivar n_dof: beam degrees of freedom (0 for a rigid plate).
    :ivar n_stack: (6 nx + 2, n_dof) the rows n_vert, n_col, dn_col, n_panel, n_load,
        dn_load stacked, so that one product gives every w and w' of a geometry.
    """

    nx: int
    ny: int
    x_vert: np.ndarray
    y_vert: np.ndarray
    x_col: np.ndarray
    y_mid: np.ndarray
    x_panel: np.ndarray
    dy: float
    n_vert: np.ndarray
    n_col: np.ndarray
    dn_col: np.ndarray
    n_panel: np.ndarray
    x_load: np.ndarray
    n_load: np.ndarray
    dn_load: np.ndarray
    n_dof: int
    n_stack: np.ndarray


def build_stations(
    cfg: TailConfig, te_offset_m: float, tip_inset: float = 0.25, load_at_panel_centre: bool = True
) -> Stations:
    """Stations of the cfg.n_chordwise x cfg.n_spanwise lattice.

    :param te_offset_m: delta, distance of the last ring row's trailing leg behind the trailing
        edge (m).
    :param tip_inset: inset of the lattice's side edges from the tips, as a fraction of the panel
        span b / Ny (Hough's quarter-panel rule, 0.25, the spanwise analogue of the 1/4-3/4 rule;
        0 puts the tip vortices on the tips). The rings stay uniformly spaced.
    :param load_at_panel_centre: unsteady term at the panel centres (True) or at the collocation
        points (False, the classic form).
    """
    nx, ny = cfg.n_chordwise, cfg.n_spanwise
    c, b = cfg.chord_m, cfg.span_m
    dx = c / nx
    x_panel = dx * np.arange(nx + 1, dtype=np.float64)
    x_vert = x_panel + 0.25 * dx
    x_vert[nx] = c + te_offset_m
    x_col = x_panel[:-1] + 0.75 * dx
    dy = b / ny
    inset = tip_inset * dy
    y_vert = -0.5 * b + inset + ((b - 2.0 * inset) / ny) * np.arange(ny + 1, dtype=np.float64)
    y_mid = 0.5 * (y_vert[:-1] + y_vert[1:])
    n_vert, _ = _extrapolated_matrices(x_vert, cfg)
    n_col, dn_col = _extrapolated_matrices(x_col, cfg)
    n_panel, _ = _extrapolated_matrices(x_panel, cfg)
    x_load = x_panel[:-1] + 0.5 * dx if load_at_panel_centre else x_col.copy()
    n_load, dn_load = _extrapolated_matrices(x_load, cfg)
    n_dof = 0 if cfg.rigid else 2 * cfg.n_elements
    return Stations(
        nx=nx, ny=ny, x_vert=x_vert, y_vert=y_vert, x_col=x_col, y_mid=y_mid, x_panel=x_panel,
        dy=dy, n_vert=n_vert, n_col=n_col, dn_col=dn_col, n_panel=n_panel,
        x_load=x_load, n_load=n_load, dn_load=dn_load, n_dof=n_dof,
        n_stack=np.ascontiguousarray(np.concatenate([n_vert, n_col, dn_col, n_panel, n_load, dn_load])),
    )  # fmt: skip


def with_trailing_offset(st: Stations, cfg: TailConfig, te_offset_m: float) -> Stations:
    """``st`` with the last ring row's trailing leg moved to c + te_offset_m: only that line and its
    interpolation row change (what a new time step changes, delta = shed_offset U dt), so this is
    :func:`build_stations` for the new offset at a fraction of its cost."""
    x_vert = st.x_vert.copy()
    x_vert[st.nx] = cfg.chord_m + te_offset_m
    row, _ = _extrapolated_matrices(x_vert[st.nx :], cfg)
    n_vert = st.n_vert.copy()
    n_vert[st.nx] = row[0]
    n_stack = st.n_stack.copy()
    n_stack[st.nx] = row[0]
    return replace(st, x_vert=x_vert, n_vert=n_vert, n_stack=n_stack)


@dataclass(frozen=True)
class Geometry:
    """Inertial-frame lattice at one (theta, q). All arrays float64, C-contiguous.

    :ivar rot: R_y(theta); :ivar z_body: R_y(theta) (0, 0, 1).
    :ivar verts: (nx+1, ny+1, 3) ring vertices (m); ``verts[nx]`` is the wake's leading line.
    :ivar colloc: (K, 3) collocation points, K = nx * ny, row-major (i, j) (m).
    :ivar normals: (K, 3) unit normals at the collocation points (from the beam slope).
    :ivar areas: (K,) panel areas (m^2).
    :ivar load_pts: (K, 3) points where the unsteady term acts; :ivar load_normals: (K, 3) normals.
    :ivar r_col_cross: (K, 3) Y x r_col, the collocation velocity per unit theta_dot (m).
    :ivar bn_theta: (K,) (Y x r_col) . n; :ivar bn_q: (K, n_dof) normal velocity per unit q_dot.
    """

    theta: float
    rot: np.ndarray
    z_body: np.ndarray
    verts: np.ndarray
    colloc: np.ndarray
    normals: np.ndarray
    areas: np.ndarray
    load_pts: np.ndarray
    load_normals: np.ndarray
    r_col_cross: np.ndarray
    bn_theta: np.ndarray
    bn_q: np.ndarray


def y_cross(r: np.ndarray) -> np.ndarray:
    """Y x r for (..., 3) arrays: (r_z, 0, -r_x)."""
    out = np.zeros_like(r)
    out[..., 0] = r[..., 2]
    out[..., 2] = -r[..., 0]
    return out


def build_geometry(st: Stations, theta: float, q: np.ndarray) -> Geometry:
    """Lattice geometry at pitch theta (rad) and beam DOFs q (m, rad), shape (n_dof,): one product
    for every w and w' at the stations, then the numba kernel ``kernels.lattice_geometry``
    (its numpy twin is ``tests/naive.py::build_geometry``)."""
    nx, ny, k = st.nx, st.ny, st.nx * st.ny
    rot = rotation_y(theta)
    w = st.n_stack @ q  # (6 nx + 2,); zeros for a rigid plate (n_dof = 0)
    verts = np.empty((nx + 1, ny + 1, 3))
    colloc = np.empty((k, 3))
    normals = np.empty((k, 3))
    areas = np.empty(k)
    load_pts = np.empty((k, 3))
    load_normals = np.empty((k, 3))
    r_cross = np.empty((k, 3))
    bn_theta = np.empty(k)
    bn_q = np.empty((k, st.n_dof))
    lattice_geometry(rot[0, 0], rot[0, 2], st.x_vert, st.y_vert, st.x_col, st.y_mid, st.x_load,
                     np.diff(st.x_panel), st.dy, w, st.n_col, verts, colloc, normals, areas,
                     load_pts, load_normals, r_cross, bn_theta, bn_q)  # fmt: skip
    return Geometry(
        theta=float(theta), rot=rot, z_body=rot[:, 2].copy(), verts=verts, colloc=colloc,
        normals=normals, areas=areas, load_pts=load_pts, load_normals=load_normals,
        r_col_cross=r_cross, bn_theta=bn_theta, bn_q=bn_q,
    )  # fmt: skip


class SpanMirror:
    """Mirror symmetry of a point set about the plane y = 0: evaluate an induced velocity at about
    half of the points and mirror it, (u, v, w)(x, -y, z) = (u, -v, w)(x, y, z).

    Exact whenever the vortex system is symmetric about y = 0, which the model guarantees: the
    lattice stations are symmetric, the deflection w(x) and the pitch about Y do not depend on y,
    so the bound circulation, the shed rows and (prescribed or free) the wake stay symmetric.

    :param mirror: (P,) int, the index of each point's mirror image (its own index on y = 0).
    """

    def __init__(self, mirror: np.ndarray) -> None:
        mirror = np.asarray(mirror, dtype=np.int64)
        p = np.arange(mirror.size)
        if not np.array_equal(mirror[mirror], p):
            raise ValueError("mirror must be an involution (the mirror of a mirror is the point)")
        #: points evaluated (each pair's first member, and the points on y = 0)
        self.evaluated = np.flatnonzero(p <= mirror)
        pos = np.empty(mirror.size, dtype=np.int64)
        pos[self.evaluated] = np.arange(self.evaluated.size)
        #: for each point, the row of the evaluated half that gives its velocity
        self.source = pos[np.minimum(p, mirror)]
        #: +1 for evaluated points, -1 for mirrored ones (the sign of v)
        self.sign_v = np.where(p <= mirror, 1.0, -1.0)

    def add_induced(self, points: np.ndarray, seg: np.ndarray, core2: float, out: np.ndarray) -> None:
        """``out += `` the velocity of ``seg`` at ``points`` (``kernels.add_induced_velocity``:
        float32 for a float32 ``seg``), from the evaluated half only."""
        half = np.zeros((self.evaluated.size, 3))
        add_induced_velocity(np.ascontiguousarray(points[self.evaluated]), seg, core2, half)
        full = half[self.source]
        out[:, 0] += full[:, 0]
        out[:, 1] += self.sign_v * full[:, 1]
        out[:, 2] += full[:, 2]


def lattice_mirrors(nx: int, ny: int) -> tuple[np.ndarray, np.ndarray]:
    """Mirror indices of the collocation points (K,) and of the bound legs' midpoints (S_b,), in
    the orders of ``Geometry.colloc`` and ``kernels.lattice_segments``."""
    i, j = np.divmod(np.arange(nx * ny), ny)
    col = i * ny + (ny - 1 - j)
    i, j = np.divmod(np.arange((nx + 1) * ny), ny)
    span = i * ny + (ny - 1 - j)
    i, j = np.divmod(np.arange(nx * (ny + 1)), ny + 1)
    stream = (nx + 1) * ny + i * (ny + 1) + (ny - j)
    return col, np.concatenate([span, stream])


def vertex_velocity(st: Stations, geom: Geometry, theta_dot: float, q_dot: np.ndarray) -> np.ndarray:
    """Inertial body velocity of the ring vertices, (nx+1, ny+1, 3) (m/s)."""
    v = theta_dot * y_cross(geom.verts)
    if st.n_dof:
        wd = st.n_vert @ q_dot
        v += wd[:, None, None] * geom.z_body[None, None, :]
    return v


def load_point_velocity(st: Stations, geom: Geometry, theta_dot: float, q_dot: np.ndarray) -> np.ndarray:
    """Inertial body velocity of the unsteady-term load points, (K, 3) (m/s)."""
    v = theta_dot * y_cross(geom.load_pts)
    if st.n_dof:
        wd = np.repeat(st.n_load @ q_dot, st.ny)
        v = v + wd[:, None] * geom.z_body[None, :]
    return v
