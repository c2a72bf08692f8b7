"""UVLM kernels against hand-derived values and their naive numpy twins (tests/naive.py)."""

from __future__ import annotations

import naive
import numpy as np
import pytest

from piezotail_env.fluid.uvlm import kernels as K
from piezotail_env.fluid.uvlm.wake import WakeBuffer

RTOL = 1e-10


def _random_lattice(rng, nr, nc, scale=1.0):
    x = np.arange(nr + 1, dtype=float)[:, None] * np.ones((1, nc + 1))
    y = np.ones((nr + 1, 1)) * np.arange(nc + 1, dtype=float)[None, :]
    verts = np.stack([x, y, np.zeros_like(x)], axis=-1)
    verts += 0.2 * rng.standard_normal(verts.shape)
    return scale * verts


def test_segment_velocity_hand_values():
    # long straight line: Gamma / (2 pi h), direction e_segment x e_perp
    h = 0.3
    u, v, w = K.segment_velocity(0.0, 0.0, h, 0.0, -1e4, 0.0, 0.0, 1e4, 0.0, 0.0)
    # segment along +Y, point at +Z: (B - A) x r = Y x Z = +X
    assert u == pytest.approx(1.0 / (2 * np.pi * h), rel=1e-7)
    assert abs(v) < 1e-14 and abs(w) < 1e-14
    # algebraic core: h / (2 pi (h^2 + rc^2))
    rc = 0.2
    u, _, _ = K.segment_velocity(0.0, 0.0, h, 0.0, -1e4, 0.0, 0.0, 1e4, 0.0, rc**2)
    assert u == pytest.approx(h / (2 * np.pi * (h**2 + rc**2)), rel=1e-7)
    # on the segment's line and at its ends: exactly zero
    for p in [(0.0, 2.0, 0.0), (0.0, 0.5, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 0.0)]:
        vel = K.segment_velocity(*p, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0)
        assert np.all(np.abs(vel) < 1e-12)


def test_square_ring_centre_is_downwash():
    # ring visited +Y, +X, -Y, -X (the package's order): velocity -Z at the centre, 2 sqrt2 / (pi a)
    a = 0.7
    verts = np.array([[[0.0, 0.0, 0.0], [0.0, a, 0.0]], [[a, 0.0, 0.0], [a, a, 0.0]]], dtype=float)
    seg = np.zeros((7, K.lattice_segment_count(1, 1)))
    K.lattice_segments(verts, np.ones((1, 1)), seg)
    out = np.zeros((1, 3))
    K.induced_velocity(np.array([[a / 2, a / 2, 0.0]]), seg, 0.0, out)
    assert out[0, 2] == pytest.approx(-2 * np.sqrt(2) / (np.pi * a), rel=1e-12)
    assert abs(out[0, 0]) < 1e-14 and abs(out[0, 1]) < 1e-14


@pytest.mark.parametrize("core", [0.0, 0.05])
def test_segment_velocity_vs_naive(core):
    rng = np.random.default_rng(1)
    p = rng.standard_normal((200, 3))
    a = rng.standard_normal(3)
    b = rng.standard_normal(3)
    ref = naive.segment_velocity(p, a, b, 1.7, core)
    got = np.array([K.segment_velocity(*pp, *a, *b, core**2) for pp in p]) * 1.7
    np.testing.assert_allclose(got, ref, rtol=RTOL, atol=1e-13)


@pytest.mark.parametrize("scale", [1e-5, 1.0, 1e3])
def test_unit_segment_velocities_vs_naive_at_every_scale(scale):
    """The vectorised per-point pass (one division per evaluation) equals the textbook law for
    lattices from 10 um to 1 km, including points at a segment's ends and on its line (zero)."""
    rng = np.random.default_rng(3)
    seg = np.zeros((7, 40))
    seg[:6] = scale * rng.standard_normal((6, 40))
    core = 0.01 * scale
    pts = [scale * rng.standard_normal(3) for _ in range(20)]
    pts += [seg[0:3, 5].copy(), seg[3:6, 7].copy(), 0.5 * (seg[0:3, 9] + seg[3:6, 9])]
    for rc in (0.0, core):
        for p in pts:
            out = np.empty((3, 40))
            K.unit_segment_velocities(*p, seg, rc**2, out)
            ref = np.array([naive.segment_velocity(p, seg[0:3, s], seg[3:6, s], 1.0, rc) for s in range(40)])
            np.testing.assert_allclose(out.T, ref, rtol=RTOL, atol=1e-12 / scale)


@pytest.mark.parametrize("core", [0.0, 0.03])
def test_lattice_velocity_vs_naive(core):
    rng = np.random.default_rng(2)
    verts = _random_lattice(rng, 4, 5)
    gamma = rng.standard_normal((4, 5))
    pts = rng.uniform(-1, 6, size=(50, 3))
    seg = np.zeros((7, K.lattice_segment_count(4, 5)))
    K.lattice_segments(verts, gamma, seg)
    out = np.zeros((50, 3))
    K.induced_velocity(pts, seg, core**2, out)
    ref = naive.lattice_velocity(pts, verts, gamma, core)
    np.testing.assert_allclose(out, ref, rtol=1e-9, atol=1e-12)


def test_single_precision_velocity_of_a_far_wake_vs_naive():
    """induced_velocity_single (float32) on the accurate fidelity's far wake: a 0.3 m sheet of
    1 mm rows starting 0.1 chord (9 mm) behind points on a 9 cm plate. Error below 1e-5 of the
    largest velocity (float32's 6e-8 of the coordinates over the 9 mm distance), far above
    float64's, and exactly zero on a segment's line as in float64."""
    rng = np.random.default_rng(5)
    rows, cols = 300, 10
    x = 0.099 + 1e-3 * np.arange(rows + 1)[:, None] * np.ones((1, cols + 1))
    y = np.linspace(-0.045, 0.045, cols + 1)[None, :] * np.ones((rows + 1, 1))
    z = 0.02 * np.sin(2 * np.pi * x / 0.04)
    verts = np.stack([x, y, z], axis=-1)
    noise = 1.0 + 0.1 * rng.standard_normal((rows, cols))
    gamma = 1e-3 * np.sin(2 * np.pi * x[:-1, :-1] / 0.04 + 0.3) * noise
    seg = np.zeros((7, K.lattice_segment_count(rows, cols)))
    K.lattice_segments(verts, gamma, seg)
    pts = np.stack([rng.uniform(0.0, 0.09, 60), rng.uniform(-0.045, 0.045, 60), rng.uniform(-0.01, 0.01, 60)],
                   axis=-1)  # fmt: skip
    core = 1e-3 * 0.09
    ref = naive.lattice_velocity(pts, verts, gamma, core)
    single = np.zeros((60, 3))
    K.induced_velocity_single(pts, seg.astype(np.float32), core**2, single)
    err = np.abs(single - ref).max() / np.abs(ref).max()
    assert 1e-9 < err < 1e-5
    on_line = np.zeros((1, 3))
    K.induced_velocity_single(np.array([[0.0, 2.0, 0.0]]), np.array([[0, 0, 0, 0, 1, 0, 1.0]], np.float32).T,
                              0.0, on_line)  # fmt: skip
    assert np.all(on_line == 0.0)


def test_a_segment_of_zero_length_adds_nothing_in_either_precision():
    """Two wake vertices 1.7e-9 m apart, which coincide in float32, make a segment of zero length
    0.2 mm from a point (a vertex and a segment of the tail's free wake at 6.7 Hz). Among 64
    segments (the vectorised loop) it adds nothing in float64 and float32 beyond round-off: no
    0 / 0, whose NaN stopped that free-wake run."""
    rng = np.random.default_rng(3)
    seg = np.zeros((7, 64))
    seg[:3] = rng.uniform(-0.05, 0.05, (3, 64))
    seg[3:6] = seg[:3] + rng.uniform(-0.01, 0.01, (3, 64))
    seg[6] = rng.uniform(-0.03, 0.03, 64)
    point = np.array([[0.21035782600079225, 0.0, -0.0723185514454737]])  # a vertex of the free wake
    a = [0.21032738932778963, 0.0, -0.07252200570871882]  # 0.2 mm from it, on y = 0
    b = [0.2103273806817337, 0.0, -0.07252200428646706]  # 1.7e-9 m from a
    seg[:, 40] = [*a, *b, 6.938893903907228e-18]
    core2 = (0.0285 * 0.09) ** 2
    for kernel, s in ((K.induced_velocity, seg), (K.induced_velocity_single, seg.astype(np.float32))):
        v, v_without = np.zeros((1, 3)), np.zeros((1, 3))
        kernel(point, np.ascontiguousarray(s), core2, v)
        kernel(point, np.ascontiguousarray(np.delete(s, 40, axis=1)), core2, v_without)
        assert np.all(np.isfinite(v))
        np.testing.assert_allclose(v, v_without, rtol=1e-5 if s.dtype == np.float32 else 1e-13)


@pytest.mark.parametrize("core", [0.0, 0.03])
def test_ring_induction_matrix_vs_naive_rings(core):
    """Column r of the induction matrix is ring r's own velocity (four legs, textbook order)."""
    rng = np.random.default_rng(7)
    nr, nc = 3, 4
    verts = _random_lattice(rng, nr, nc)
    seg = np.zeros((7, K.lattice_segment_count(nr, nc)))
    K.lattice_segments(verts, rng.standard_normal((nr, nc)), seg)
    # the ring -> segment incidence, as FluidJacobian builds it
    d = np.zeros((seg.shape[1], nr * nc))
    unit = np.empty_like(seg)
    for r in range(nr * nc):
        g = np.zeros((nr, nc))
        g.flat[r] = 1.0
        K.lattice_segments(verts, g, unit)
        d[:, r] = unit[6]
    ring_seg = np.array([np.flatnonzero(d[:, r]) for r in range(nr * nc)], dtype=np.int64)
    ring_sign = np.ascontiguousarray(np.take_along_axis(d.T, ring_seg, axis=1))
    pts = rng.uniform(-1, 5, size=(40, 3))
    out = np.zeros((40, 3, nr * nc))
    K.ring_induction_matrix(pts, seg, ring_seg, ring_sign, core**2, out)
    for r in range(nr * nc):
        ref = naive.ring_velocity(pts, naive.ring_corners(verts, *divmod(r, nc)), 1.0, core)
        np.testing.assert_allclose(out[:, :, r], ref, rtol=1e-9, atol=1e-12)


def test_influence_matrix_vs_naive():
    rng = np.random.default_rng(3)
    verts = _random_lattice(rng, 3, 4)
    colloc = 0.25 * (verts[:-1, :-1] + verts[1:, :-1] + verts[:-1, 1:] + verts[1:, 1:])
    colloc = colloc.reshape(-1, 3) + 0.01 * rng.standard_normal((12, 3))
    normals = rng.standard_normal((12, 3))
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    aic = np.zeros((12, 12))
    K.influence_matrix(verts, colloc, normals, 1e-4, aic)
    ref = naive.influence_matrix(verts, colloc, normals, 1e-2)
    np.testing.assert_allclose(aic, ref, rtol=1e-9, atol=1e-12)


@pytest.mark.parametrize("n_shed", [3, 7, 12])
def test_wake_ring_buffer_segments_vs_naive(n_shed):
    """The ring buffer (wrapped or not) gives the same field as the plain ordered lattice."""
    rng = np.random.default_rng(4)
    ny, cap = 4, 7
    wk = WakeBuffer(cap, ny)
    te = np.stack([np.zeros(ny + 1), np.arange(ny + 1.0), np.zeros(ny + 1)], axis=1)
    lines, gams = [], []
    for n in range(n_shed):  # line shed at step n sits at x = n_shed - n
        line = te + [n_shed - n, 0.0, 0.0] + 0.1 * rng.standard_normal(te.shape)
        g = rng.standard_normal(ny)
        wk.shed(line, g)
        lines.append(line)
        gams.append(g)
    assert wk.count == min(n_shed, cap)
    ordered = np.array([te] + lines[::-1][: wk.count])
    ordered_g = np.array(gams[::-1][: wk.count])
    np.testing.assert_array_equal(wk.ordered_lines(te), ordered)
    np.testing.assert_array_equal(wk.ordered_gamma(), ordered_g)
    near, far = wk.segments(te)
    assert near.shape[1] == 2 * ny + 1 and near.flags.c_contiguous and far.flags.c_contiguous
    seg = np.concatenate([near, far], axis=1)
    pts = rng.uniform(-1, 8, size=(30, 3))
    out = np.zeros((30, 3))
    K.induced_velocity(pts, seg, 0.0, out)
    ref = naive.lattice_velocity(pts, ordered, ordered_g)
    np.testing.assert_allclose(out, ref, rtol=1e-9, atol=1e-12)


def test_leg_forces_vs_cross():
    rng = np.random.default_rng(5)
    seg = rng.standard_normal((7, 20))
    vel = rng.standard_normal((20, 3))
    out = np.zeros((20, 3))
    K.leg_forces(seg, vel, 998.0, out)
    ref = 998.0 * seg[6][:, None] * np.cross(vel, (seg[3:6] - seg[0:3]).T)
    np.testing.assert_allclose(out, ref, rtol=1e-12)
