"""Numba kernels of the UVLM: Biot-Savart of straight vortex segments, lattice -> segment lists,
influence matrix, Kutta-Joukowski leg forces, the lattice geometry of the pitched, deflected plate.

Every kernel takes explicit flat arrays (structure of arrays where it matters for the inner loop)
and writes into caller-owned outputs; there is no Python object per panel. All numba options live
in :data:`JIT_OPTIONS` (one place).

Conventions (see ``docs/uvlm.md``):

* A *lattice* is a grid of vertex lines ``verts[i, j]`` (i along the flow, j along +Y) with ring
  strengths ``gamma[i, j]`` for the ring between lines i and i+1 and columns j and j+1.
* A ring's corners are visited (i, j) -> (i, j+1) -> (i+1, j+1) -> (i+1, j) -> (i, j): the leading
  leg runs along +Y, so a positive ring circulation gives lift along +z (the body-frame normal n)
  in a stream along +x, and induces a velocity along -n inside the ring (downwash).
* A *segment list* is an array ``seg`` of shape (7, S): rows are the start point (ax, ay, az), the
  end point (bx, by, bz) and the circulation gamma of each straight segment (A -> B).
* Vortex core: the algebraic (Scully / Vatistas n = 1) core. With h the distance of the point from
  the segment's line and r_c the core radius, the 1/h of the singular Biot-Savart law becomes
  h / (h^2 + r_c^2); r_c = 0 recovers the singular law, which is set to zero on the segment's line.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from piezotail_env.jit import JIT_OPTIONS

__all__ = [
    "JIT_OPTIONS",
    "segment_velocity",
    "induced_velocity",
    "induced_velocity_cores",
    "induced_velocity_single",
    "add_induced_velocity",
    "lattice_segment_count",
    "lattice_segments",
    "wake_segments",
    "near_wake_segments",
    "coarse_wake_segment_count",
    "coarse_wake_segments",
    "unit_segment_velocities",
    "influence_matrix",
    "ring_induction_matrix",
    "leg_forces",
    "lattice_geometry",
]


_INV_4PI = 1.0 / (4.0 * math.pi)
#: Absolute regularisations against division by zero: of |r1|^2 and |r2|^2 (m^2) at a segment's
#: end points, and of the denominator |r1| |r2| (|r1 x r2|^2 + r_c^2 |r0|^2) (m^6), added after the
#: product so that it cannot underflow: a segment of zero length (two wake vertices that coincide
#: in the precision of the evaluation) gives 0 / tiny = 0, not 0 / 0.
_TINY_LEN2 = 1e-30
_TINY_DEN = 1e-60
#: A point closer to a segment's line than 1e-12 of its distance to the ends (h^2 <= 1e-24
#: (r1^2 + r2^2)) gets exactly zero from it: round-off of r1 x r2 for collinear points would
#: otherwise blow up without a core. A select, so the loop still vectorises.
_COLLINEAR = 1e-24


#: The same guards for the single-precision twin (:func:`induced_velocity_single`): 1e-36 is
#: within float32's normal range (1.2e-38), and float32 round-off of r1 x r2 for a collinear point
#: is ~1e-14 of r1^2 r2^2, so the collinear select is relative 1e-12 there. (The select alone does
#: not guard a 0 / 0: under fastmath the compiler may assume no NaN arises and drop it.)
_TINY_DEN_SINGLE = 1e-36
_COLLINEAR_SINGLE = 1e-12


def _make_biot_savart(ftype, tiny_len2: float, tiny_den: float, collinear: float):
    """The Biot-Savart body in the floating type ``ftype`` (its guards typed as ``ftype``, so a
    float32 body stays in float32 and vectorises twice as wide)."""
    tiny_len2 = ftype(tiny_len2)
    tiny_den = ftype(tiny_den)
    collinear = ftype(collinear)

    @njit(inline="always", **JIT_OPTIONS)
    def biot_savart(px, py, pz, ax, ay, az, bx, by, bz, core2):
        """(r1 x r2, f) with 4 pi v = f (r1 x r2) for a unit segment A -> B: the one Biot-Savart
        body of the package (see :func:`segment_velocity`). Every kernel calls it; ``inline="always"``
        inlines it into their loops at numba's IR level, so that LLVM vectorises the loops over
        segments (a plain call is not vectorised: 3-4x slower)."""
        r1x = px - ax
        r1y = py - ay
        r1z = pz - az
        r2x = px - bx
        r2y = py - by
        r2z = pz - bz
        cx = r1y * r2z - r1z * r2y
        cy = r1z * r2x - r1x * r2z
        cz = r1x * r2y - r1y * r2x
        r0x = r1x - r2x
        r0y = r1y - r2y
        r0z = r1z - r2z
        r0sq = r0x * r0x + r0y * r0y + r0z * r0z
        r1sq = r1x * r1x + r1y * r1y + r1z * r1z
        r2sq = r2x * r2x + r2y * r2y + r2z * r2z
        # r0 . (r1/|r1| - r2/|r2|) / den over one division: the loop is bound by the vector
        # square-root and division throughput, so two of the three divisions are saved
        l1 = math.sqrt(r1sq + tiny_len2)
        l2 = math.sqrt(r2sq + tiny_len2)
        num = (r0x * r1x + r0y * r1y + r0z * r1z) * l2 - (r0x * r2x + r0y * r2y + r0z * r2z) * l1
        c2 = cx * cx + cy * cy + cz * cz
        f = num / (l1 * l2 * (c2 + core2 * r0sq) + tiny_den)
        if c2 <= collinear * r0sq * (r1sq + r2sq):
            f = ftype(0.0)
        return cx, cy, cz, f

    return biot_savart


_biot_savart = _make_biot_savart(np.float64, _TINY_LEN2, _TINY_DEN, _COLLINEAR)
_biot_savart_single = _make_biot_savart(np.float32, _TINY_LEN2, _TINY_DEN_SINGLE, _COLLINEAR_SINGLE)


@njit(inline="always", **JIT_OPTIONS)
def segment_velocity(px, py, pz, ax, ay, az, bx, by, bz, core2):
    """Velocity induced at P by a unit-circulation straight segment A -> B (Katz & Plotkin eq. 10.115).

    ``v = (r1 x r2) / (4 pi (|r1 x r2|^2 + r_c^2 |r0|^2)) * r0 . (r1/|r1| - r2/|r2|)``, with
    r1 = P - A, r2 = P - B, r0 = B - A and core2 = r_c^2 (m^2).
    """
    cx, cy, cz, f = _biot_savart(px, py, pz, ax, ay, az, bx, by, bz, core2)
    f *= _INV_4PI
    return cx * f, cy * f, cz * f


@njit(**JIT_OPTIONS)
def induced_velocity(points, seg, core2, out):
    """Add the velocity induced by every segment of ``seg`` at every point to ``out``.

    :param points: (P, 3) evaluation points (m).
    :param seg: (7, S) segment list (A, B, gamma), see the module docstring.
    :param core2: squared core radius (m^2).
    :param out: (P, 3) velocities (m/s), accumulated in place.

    Cost: P * S point-segment evaluations (2.3-2.5 ns each on one AVX-512 Xeon core; the
    loop bounds are the array's own shape so that LLVM can drop index checks and vectorise).
    """
    n_pts = points.shape[0]
    n_seg = seg.shape[1]
    ax = seg[0]
    ay = seg[1]
    az = seg[2]
    bx = seg[3]
    by = seg[4]
    bz = seg[5]
    gm = seg[6]
    for p in range(n_pts):
        px = points[p, 0]
        py = points[p, 1]
        pz = points[p, 2]
        u = 0.0
        v = 0.0
        w = 0.0
        for s in range(n_seg):
            cx, cy, cz, f = _biot_savart(px, py, pz, ax[s], ay[s], az[s], bx[s], by[s], bz[s], core2)
            f *= gm[s]
            u += cx * f
            v += cy * f
            w += cz * f
        out[p, 0] += _INV_4PI * u
        out[p, 1] += _INV_4PI * v
        out[p, 2] += _INV_4PI * w


@njit(**JIT_OPTIONS)
def induced_velocity_cores(points, seg, core2, out):
    """:func:`induced_velocity` with a core of its own for every segment (a core that grows with
    the wake's age): ``core2`` is (S,), the squared core radius of each segment (m^2)."""
    n_pts = points.shape[0]
    n_seg = seg.shape[1]
    ax = seg[0]
    ay = seg[1]
    az = seg[2]
    bx = seg[3]
    by = seg[4]
    bz = seg[5]
    gm = seg[6]
    for p in range(n_pts):
        px = points[p, 0]
        py = points[p, 1]
        pz = points[p, 2]
        u = 0.0
        v = 0.0
        w = 0.0
        for s in range(n_seg):
            cx, cy, cz, f = _biot_savart(px, py, pz, ax[s], ay[s], az[s], bx[s], by[s], bz[s], core2[s])
            f *= gm[s]
            u += cx * f
            v += cy * f
            w += cz * f
        out[p, 0] += _INV_4PI * u
        out[p, 1] += _INV_4PI * v
        out[p, 2] += _INV_4PI * w


@njit(**JIT_OPTIONS)
def induced_velocity_single(points, seg, core2, out):
    """:func:`induced_velocity` in single precision, for segments far from the points: ``seg`` is a
    float32 (7, S) segment list; the points (float64, m) are rounded to float32, the sums are
    float32 and added to the float64 ``out``.

    Round-off: about 6e-8 of the coordinates' magnitude over the point-segment distance (a
    relative 1e-6 at 9 mm, 0.1 chord, from a 0.3 m wake; tested against :func:`induced_velocity`).
    Three times the float64 kernel's throughput (0.75 ns per evaluation on one AVX-512 core:
    twice the vector width and cheaper square roots and divisions).
    """
    n_pts = points.shape[0]
    n_seg = seg.shape[1]
    ax = seg[0]
    ay = seg[1]
    az = seg[2]
    bx = seg[3]
    by = seg[4]
    bz = seg[5]
    gm = seg[6]
    c2s = np.float32(core2)
    for p in range(n_pts):
        px = np.float32(points[p, 0])
        py = np.float32(points[p, 1])
        pz = np.float32(points[p, 2])
        u = np.float32(0.0)
        v = np.float32(0.0)
        w = np.float32(0.0)
        for s in range(n_seg):
            cx, cy, cz, f = _biot_savart_single(px, py, pz, ax[s], ay[s], az[s], bx[s], by[s], bz[s], c2s)
            f *= gm[s]
            u += cx * f
            v += cy * f
            w += cz * f
        out[p, 0] += _INV_4PI * u
        out[p, 1] += _INV_4PI * v
        out[p, 2] += _INV_4PI * w


def add_induced_velocity(points, seg, core2, out) -> None:
    """``out +=`` the velocity of ``seg`` at ``points``: :func:`induced_velocity` for a float64
    segment list, :func:`induced_velocity_single` for a float32 one."""
    kernel = induced_velocity_single if seg.dtype == np.float32 else induced_velocity
    kernel(points, seg, core2, out)


@njit(**JIT_OPTIONS)
def unit_segment_velocities(px, py, pz, seg, core2, out):
    """Velocity at P induced by each segment of ``seg`` with unit circulation, out (3, S) (its
    circulation row is ignored): the vectorised inner pass of the ring-influence kernels below."""
    ax = seg[0]
    ay = seg[1]
    az = seg[2]
    bx = seg[3]
    by = seg[4]
    bz = seg[5]
    ox = out[0]
    oy = out[1]
    oz = out[2]
    for s in range(seg.shape[1]):
        u, v, w = segment_velocity(px, py, pz, ax[s], ay[s], az[s], bx[s], by[s], bz[s], core2)
        ox[s] = u
        oy[s] = v
        oz[s] = w


def lattice_segment_count(n_rows: int, n_cols: int) -> int:
    """Number of unique segments of a lattice of n_rows x n_cols rings (spanwise + streamwise)."""
    return (n_rows + 1) * n_cols + n_rows * (n_cols + 1)


@njit(**JIT_OPTIONS)
def lattice_segments(verts, gamma, seg):
    """Unique segments of a lattice with their net circulation (free edges all round).

    Spanwise segment on line i from column j to j+1 (+Y): gamma[i, j] - gamma[i-1, j];
    streamwise segment in row i at column j from line i to i+1 (downstream):
    gamma[i, j-1] - gamma[i, j]; strengths outside the lattice are zero.

    :param verts: (R+1, C+1, 3) vertex lines.
    :param gamma: (R, C) ring circulations.
    :param seg: (7, S) output, S = lattice_segment_count(R, C); spanwise segments first (line-major),
        then streamwise (row-major).
    """
    nr = gamma.shape[0]
    nc = gamma.shape[1]
    k = 0
    for i in range(nr + 1):
        for j in range(nc):
            g = 0.0
            if i < nr:
                g += gamma[i, j]
            if i > 0:
                g -= gamma[i - 1, j]
            for d in range(3):
                seg[d, k] = verts[i, j, d]
                seg[3 + d, k] = verts[i, j + 1, d]
            seg[6, k] = g
            k += 1
    for i in range(nr):
        for j in range(nc + 1):
            g = 0.0
            if j > 0:
                g += gamma[i, j - 1]
            if j < nc:
                g -= gamma[i, j]
            for d in range(3):
                seg[d, k] = verts[i, j, d]
                seg[3 + d, k] = verts[i + 1, j, d]
            seg[6, k] = g
            k += 1


@njit(**JIT_OPTIONS)
def _wake_spanwise(te_line, lines, gam, head, count, m, seg, k):
    """Spanwise segments of wake line m (+Y), circulation g_{m+1} - g_m; returns the next k."""
    cap = lines.shape[0]
    nc = te_line.shape[0] - 1
    for j in range(nc):
        g = 0.0
        if m < count:
            g += gam[(head - m + cap) % cap, j]
        if m > 0:
            g -= gam[(head - m + 1 + cap) % cap, j]
        for d in range(3):
            if m == 0:
                seg[d, k] = te_line[j, d]
                seg[3 + d, k] = te_line[j + 1, d]
            else:
                slot = (head - m + 1 + cap) % cap
                seg[d, k] = lines[slot, j, d]
                seg[3 + d, k] = lines[slot, j + 1, d]
        seg[6, k] = g
        k += 1
    return k


@njit(**JIT_OPTIONS)
def _wake_streamwise(te_line, lines, gam, head, m, seg, k):
    """Streamwise segments of wake ring m (from line m-1 to m); returns the next k."""
    cap = lines.shape[0]
    nc = te_line.shape[0] - 1
    slot = (head - m + 1 + cap) % cap
    for j in range(nc + 1):
        g = 0.0
        if j > 0:
            g += gam[slot, j - 1]
        if j < nc:
            g -= gam[slot, j]
        for d in range(3):
            if m == 1:
                seg[d, k] = te_line[j, d]
            else:
                seg[d, k] = lines[(head - m + 2 + cap) % cap, j, d]
            seg[3 + d, k] = lines[slot, j, d]
        seg[6, k] = g
        k += 1
    return k


@njit(**JIT_OPTIONS)
def near_wake_segments(te_line, lines, gam, head, count, near):
    """Only the ``2 C + 1`` near segments of :func:`wake_segments` (count >= 1)."""
    k = _wake_spanwise(te_line, lines, gam, head, count, 0, near, 0)
    _wake_streamwise(te_line, lines, gam, head, 1, near, k)


@njit(**JIT_OPTIONS)
def wake_segments(te_line, lines, gam, head, count, near, far):
    """Unique segments of the wake held in a ring buffer (free edges all round).

    Wake line 0 is ``te_line`` (the trailing leg of the last bound row, it moves with the body);
    wake line m >= 1 (m = 1 newest) is ``lines[(head - m + 1) % cap]`` and ring m, between lines
    m-1 and m, has circulation ``gam[(head - m + 1) % cap]``. The bound trailing-edge ring's own
    trailing leg is not included (it belongs to the bound lattice).

    The ``2 C + 1`` *near* segments that touch line 0 (line 0 spanwise, ring 1 streamwise) go to
    ``near``, the others (lines 1..count spanwise, rings 2..count streamwise) to ``far``, so that
    the far part can be cached while the body (and line 0) moves.

    :param te_line: (C+1, 3); :param lines: (cap, C+1, 3) ring buffer of wake vertex lines.
    :param gam: (cap, C) ring buffer of wake ring circulations.
    :param head: slot of the newest line; :param count: number of wake rings (1 <= count <= cap).
    :param near: (7, 2 C + 1) output; :param far: (7, S - 2 C - 1) output with
        S = lattice_segment_count(count, C).
    """
    near_wake_segments(te_line, lines, gam, head, count, near)
    k = 0
    for m in range(1, count + 1):
        k = _wake_spanwise(te_line, lines, gam, head, count, m, far, k)
    for m in range(2, count + 1):
        k = _wake_streamwise(te_line, lines, gam, head, m, far, k)


def coarse_wake_segment_count(n_groups: int, n_cols: int) -> int:
    """Far segments of a wake of ``n_groups`` amalgamated groups (group 0 = ring 1 alone)."""
    return n_groups * n_cols + (n_groups - 1) * (n_cols + 1)


@njit(**JIT_OPTIONS)
def coarse_wake_segments(lines, gam, head, starts, gbar, far):  # noqa: C901 - numba kernel: one flat loop nest on purpose
    """Far segments of the wake with its rings amalgamated into groups (far-wake coarsening).

    Group g holds rings ``starts[g] + 1 .. starts[g + 1]`` (ring m between lines m-1 and m, as in
    :func:`wake_segments`) and becomes one ring between lines ``starts[g]`` and ``starts[g + 1]``
    carrying the group's mean circulation (the doublet integral of the group is kept). Group 0
    must be ring 1 alone, so that the near segments of :func:`wake_segments` are unchanged. With
    every group one ring this returns exactly the far list of :func:`wake_segments` (up to order).

    :param starts: (G + 1,) int64 group boundaries in rings, starts[0] = 0, starts[1] = 1,
        starts[G] = the number of wake rings. :param gbar: (G, C) work array (group means).
    :param far: (7, coarse_wake_segment_count(G, C)) output: spanwise segments on the boundary
        lines starts[1..G] (+Y, circulation gbar[g] - gbar[g-1], gbar[G] = 0), then the
        streamwise legs of groups 1..G-1 (downstream, gbar[g, j-1] - gbar[g, j]).
    """
    cap = lines.shape[0]
    nc = gam.shape[1]
    ng = starts.shape[0] - 1
    for g in range(ng):
        m0 = starts[g]
        m1 = starts[g + 1]
        inv = 1.0 / (m1 - m0)
        for j in range(nc):
            acc = 0.0
            for m in range(m0 + 1, m1 + 1):
                acc += gam[(head - m + 1 + cap) % cap, j]
            gbar[g, j] = acc * inv
    k = 0
    for g in range(1, ng + 1):
        slot = (head - starts[g] + 1 + cap) % cap
        for j in range(nc):
            s = -gbar[g - 1, j]
            if g < ng:
                s += gbar[g, j]
            for d in range(3):
                far[d, k] = lines[slot, j, d]
                far[3 + d, k] = lines[slot, j + 1, d]
            far[6, k] = s
            k += 1
    for g in range(1, ng):
        sa = (head - starts[g] + 1 + cap) % cap
        sb = (head - starts[g + 1] + 1 + cap) % cap
        for j in range(nc + 1):
            s = 0.0
            if j > 0:
                s += gbar[g, j - 1]
            if j < nc:
                s -= gbar[g, j]
            for d in range(3):
                far[d, k] = lines[sa, j, d]
                far[3 + d, k] = lines[sb, j, d]
            far[6, k] = s
            k += 1


@njit(**JIT_OPTIONS)
def ring_induction_matrix(points, seg, ring_seg, ring_sign, core2, out):
    """Velocity at each point per unit circulation of each ring, out (P, 3, K).

    The unit-strength velocity of every unique segment of ``seg`` (its own circulation row is
    ignored) is evaluated once per point and added to the rings that own the segment: ring r owns
    segments ``ring_seg[r, :]`` with orientation signs ``ring_sign[r, :]`` (+-1, the incidence of
    :func:`lattice_segments`). Cost: P * S evaluations + 4 P K adds (instead of 4 P K evaluations).

    :param points: (P, 3); :param seg: (7, S) segment list; :param ring_seg: (K, 4) int64;
    :param ring_sign: (K, 4); :param core2: squared core radius (m^2); :param out: (P, 3, K),
    overwritten.
    """
    n_pts = points.shape[0]
    n_ring = ring_seg.shape[0]
    n_leg = ring_seg.shape[1]
    unit = np.empty((3, seg.shape[1]))
    for p in range(n_pts):
        unit_segment_velocities(points[p, 0], points[p, 1], points[p, 2], seg, core2, unit)
        for r in range(n_ring):
            u = 0.0
            v = 0.0
            w = 0.0
            for leg in range(n_leg):
                s = ring_seg[r, leg]
                sg = ring_sign[r, leg]
                u += sg * unit[0, s]
                v += sg * unit[1, s]
                w += sg * unit[2, s]
            out[p, 0, r] = u
            out[p, 1, r] = v
            out[p, 2, r] = w


@njit(**JIT_OPTIONS)
def influence_matrix(verts, colloc, normals, core2, aic):
    """Normal-velocity influence of the bound rings on the collocation points.

    ``aic[k, l]`` = (velocity at collocation point k induced by ring l with unit circulation) . n_k,
    rings numbered l = i * C + j (row-major, like ``gamma.ravel()``). Each unique segment of the
    lattice (:func:`lattice_segments` order) is evaluated once per point and scattered to its two
    rings with the lattice's incidence signs.

    :param verts: (R+1, C+1, 3) bound vertex lines; :param colloc: (K, 3); :param normals: (K, 3).
    :param core2: squared core radius (m^2); :param aic: (K, R*C) output, overwritten.
    """
    nr = verts.shape[0] - 1
    nc = verts.shape[1] - 1
    n_span = (nr + 1) * nc
    seg = np.empty((7, n_span + nr * (nc + 1)))  # lattice_segment_count(nr, nc)
    lattice_segments(verts, np.zeros((nr, nc)), seg)
    unit = np.empty((3, seg.shape[1]))
    for k in range(colloc.shape[0]):
        unit_segment_velocities(colloc[k, 0], colloc[k, 1], colloc[k, 2], seg, core2, unit)
        nx = normals[k, 0]
        ny = normals[k, 1]
        nz = normals[k, 2]
        for l in range(nr * nc):
            aic[k, l] = 0.0
        # spanwise segment on line i (+Y): +1 for ring (i, j), -1 for ring (i-1, j)
        for i in range(nr + 1):
            for j in range(nc):
                s = i * nc + j
                vn = unit[0, s] * nx + unit[1, s] * ny + unit[2, s] * nz
                if i < nr:
                    aic[k, i * nc + j] += vn
                if i > 0:
                    aic[k, (i - 1) * nc + j] -= vn
        # streamwise segment in row i (downstream): +1 for ring (i, j-1), -1 for ring (i, j)
        for i in range(nr):
            for j in range(nc + 1):
                s = n_span + i * (nc + 1) + j
                vn = unit[0, s] * nx + unit[1, s] * ny + unit[2, s] * nz
                if j > 0:
                    aic[k, i * nc + j - 1] += vn
                if j < nc:
                    aic[k, i * nc + j] -= vn


@njit(**JIT_OPTIONS)
def leg_forces(seg, vel, rho, out):
    """Kutta-Joukowski force on each segment: ``F = rho * gamma * (V x (B - A))`` (N).

    :param seg: (7, S) segment list with net circulations; :param vel: (S, 3) total local fluid
        velocity relative to the body at each segment's midpoint (m/s); :param rho: density.
    :param out: (S, 3) output, overwritten.
    """
    n = seg.shape[1]
    for s in range(n):
        lx = seg[3, s] - seg[0, s]
        ly = seg[4, s] - seg[1, s]
        lz = seg[5, s] - seg[2, s]
        g = rho * seg[6, s]
        vx = vel[s, 0]
        vy = vel[s, 1]
        vz = vel[s, 2]
        out[s, 0] = g * (vy * lz - vz * ly)
        out[s, 1] = g * (vz * lx - vx * lz)
        out[s, 2] = g * (vx * ly - vy * lx)


@njit(**JIT_OPTIONS)
def lattice_geometry(cos_t, sin_t, x_vert, y_vert, x_col, y_mid, x_load, dx_panel, dy, w, n_col, verts,
                     colloc, normals, areas, load_pts, load_normals, r_cross, bn_theta, bn_q):  # fmt: skip
    """Inertial lattice of the pitched, deflected plate (``lattice.build_geometry``; conventions in
    ``lattice``'s docstring): a body point (x, y, w) maps to R_y(theta) (x, y, w), a body normal
    (-w', 0, 1) / sqrt(1 + w'^2) to R_y(theta) of it.

    :param cos_t, sin_t: cos and sin of the pitch theta.
    :param x_vert, y_vert, x_col, y_mid, x_load: the stations (m), see ``lattice.Stations``.
    :param dx_panel: (nx,) panel lengths along x (m); :param dy: panel span (m).
    :param w: the stacked deflections and slopes at the stations, ``Stations.n_stack @ q``: w at
        x_vert (nx+1), w and w' at x_col (2 nx), w at the panel edges (nx+1), w and w' at x_load
        (2 nx), in that order.
    :param n_col: (nx, n_dof) interpolation rows of w at x_col.
    :param verts, colloc, normals, areas, load_pts, load_normals, r_cross, bn_theta, bn_q: the
        ``Geometry`` arrays, overwritten (bn_q (K, n_dof) = ((R z) . n) N_col).
    """
    nx = x_col.shape[0]
    ny = y_mid.shape[0]
    o_col = nx + 1
    o_pan = 3 * nx + 1
    o_ld = 4 * nx + 2
    for i in range(nx + 1):
        for j in range(ny + 1):
            verts[i, j, 0] = cos_t * x_vert[i] + sin_t * w[i]
            verts[i, j, 1] = y_vert[j]
            verts[i, j, 2] = -sin_t * x_vert[i] + cos_t * w[i]
    n_dof = n_col.shape[1]
    for i in range(nx):
        wc = w[o_col + i]
        sc = w[o_col + nx + i]
        inv = 1.0 / math.sqrt(1.0 + sc * sc)
        nbx = -sc * inv
        nbz = inv
        n0 = cos_t * nbx + sin_t * nbz
        n2 = -sin_t * nbx + cos_t * nbz
        zn = sin_t * n0 + cos_t * n2  # (R z) . n
        wl = w[o_ld + i]
        sl = w[o_ld + nx + i]
        inv_l = 1.0 / math.sqrt(1.0 + sl * sl)
        l0 = cos_t * (-sl * inv_l) + sin_t * inv_l
        l2 = -sin_t * (-sl * inv_l) + cos_t * inv_l
        dw = w[o_pan + i + 1] - w[o_pan + i]
        area = dy * math.sqrt(dx_panel[i] * dx_panel[i] + dw * dw)
        cx = cos_t * x_col[i] + sin_t * wc
        cz = -sin_t * x_col[i] + cos_t * wc
        lx = cos_t * x_load[i] + sin_t * wl
        lz = -sin_t * x_load[i] + cos_t * wl
        for j in range(ny):
            k = i * ny + j
            colloc[k, 0] = cx
            colloc[k, 1] = y_mid[j]
            colloc[k, 2] = cz
            normals[k, 0] = n0
            normals[k, 1] = 0.0
            normals[k, 2] = n2
            load_pts[k, 0] = lx
            load_pts[k, 1] = y_mid[j]
            load_pts[k, 2] = lz
            load_normals[k, 0] = l0
            load_normals[k, 1] = 0.0
            load_normals[k, 2] = l2
            areas[k] = area
            r_cross[k, 0] = cz  # Y x r = (r_z, 0, -r_x)
            r_cross[k, 1] = 0.0
            r_cross[k, 2] = -cx
            bn_theta[k] = cz * n0 - cx * n2
            for d in range(n_dof):
                bn_q[k, d] = zn * n_col[i, d]
