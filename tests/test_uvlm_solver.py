"""UVLM solver: API contract, identities between its outputs, ring buffer, naive-twin loads."""

from __future__ import annotations

import math

import naive
import numpy as np
import pytest
from motions import pitch_and_bend

from piezotail_env.config import TailConfig
from piezotail_env.fluid.uvlm import UVLMSolver
from piezotail_env.fluid.uvlm.cases import plate
from piezotail_env.simulate import default_time_step


def _pitch(s: UVLMSolver, n: int, amp=None, omega=20.0, q_amp=None):
    amp = math.radians(5.0) if amp is None else amp
    res = None
    for i in range(n):
        t = (i + 1) * s.dt
        q = qd = None
        if q_amp is not None:
            q, qd = q_amp * math.sin(omega * t), q_amp * omega * math.cos(omega * t)
        res = s.step(amp * math.sin(omega * t), amp * omega * math.cos(omega * t), q, qd)
    return res


def test_bad_arguments_fail_fast():
    cfg = TailConfig(rigid=True)
    with pytest.raises(ValueError, match="wake"):
        UVLMSolver(cfg, wake="rolled")
    with pytest.raises(ValueError, match="dt"):
        UVLMSolver(cfg, -1.0)
    s = UVLMSolver(TailConfig())
    with pytest.raises(ValueError, match="n_dof"):
        s.solve(0.0, 0.0, np.zeros(3), np.zeros(3))
    with pytest.raises(RuntimeError):
        s.advance()


def test_solve_changes_no_state_and_is_repeatable():
    s = UVLMSolver(TailConfig(rigid=True))
    _pitch(s, 10)
    rows, t = s.wake_rows, s.time_s
    gw = s.wake_circulation()
    r1 = s.solve(0.05, 0.3)
    r2 = s.solve(0.02, -0.1)
    r3 = s.solve(0.05, 0.3)
    assert s.wake_rows == rows and s.time_s == t
    np.testing.assert_array_equal(s.wake_circulation(), gw)
    np.testing.assert_array_equal(r1.force_n, r3.force_n)
    assert not np.allclose(r1.force_n, r2.force_n)


def test_rigid_fluid_power_equals_input_power():
    s = UVLMSolver(TailConfig(rigid=True))
    for _ in range(5):
        r = _pitch(s, 7)
        assert r.fluid_power_w == pytest.approx(r.input_power_w, rel=1e-10, abs=1e-14)
        assert r.propulsive_power_w == pytest.approx(r.thrust_n * 0.33)
        assert r.thrust_n == -r.force_n[0] and r.lateral_force_n == r.force_n[2]


def test_power_identity_and_generalized_force_flexible():
    """-sum F.v = -M_Y theta_dot - q_dot . Q  (Q = generalized force): the projection N^T F.z_B
    is the virtual work of the same load points that the powers use."""
    cfg = TailConfig()
    s = UVLMSolver(cfg)
    rng = np.random.default_rng(0)
    qa = 2e-3 * rng.standard_normal(2 * cfg.n_elements)
    _pitch(s, 12, q_amp=qa)
    q = 1e-3 * rng.standard_normal(2 * cfg.n_elements)
    qd = 5e-2 * rng.standard_normal(2 * cfg.n_elements)
    r = s.solve(0.07, 0.4, q, qd)
    assert r.generalized_force.shape == (2 * cfg.n_elements,)
    assert r.fluid_power_w == pytest.approx(r.input_power_w - qd @ r.generalized_force, rel=1e-10)
    np.testing.assert_allclose(r.panel_forces_n.sum(axis=(0, 1)), r.force_n, rtol=1e-12, atol=1e-15)


def test_panel_forces_sum_and_symmetry():
    s = UVLMSolver(TailConfig(rigid=True))
    r = _pitch(s, 15)
    np.testing.assert_allclose(r.panel_forces_n.sum(axis=(0, 1)), r.force_n, rtol=1e-12, atol=1e-15)
    g = r.bound_circulation
    np.testing.assert_allclose(g, g[:, ::-1], rtol=1e-9, atol=1e-12)  # span symmetry
    assert abs(r.force_n[1]) < 1e-9 * abs(r.force_n[2])


def test_body_rhs_is_linear_in_velocities():
    cfg = TailConfig()
    s = UVLMSolver(cfg)
    _pitch(s, 5, q_amp=1e-3 * np.ones(16))
    rng = np.random.default_rng(1)
    q = 1e-3 * rng.standard_normal(16)
    g = s.prepare(0.03, q)
    vw, _ = s.wake_velocity(g)
    thd, qd = 0.7, rng.standard_normal(16) * 1e-2
    b = s.rhs(g, thd, qd, vw) - s.rhs(g, 0.0, np.zeros(16), vw)
    np.testing.assert_allclose(s.body_rhs_matrix(g) @ np.concatenate([[thd], qd]), b, rtol=1e-12)
    # the circulation solve is linear in the right-hand side (Jacobian columns by matvec)
    gam = s.circulation(s.rhs(g, thd, qd, vw))
    np.testing.assert_allclose(s.influence() @ gam, s.rhs(g, thd, qd, vw), rtol=1e-9, atol=1e-12)


def test_ring_buffer_truncates_at_constant_size():
    cfg = TailConfig(rigid=True)
    s = UVLMSolver(cfg, wake_length_chords=1.0)
    cap = s.wake_capacity
    assert cap == math.ceil(1.0 * cfg.chord_m / (cfg.freestream_speed_m_s * s.dt) - 1e-9)
    buf = s.wake.lines
    _pitch(s, 3 * cap + 5)
    assert s.wake_rows == cap and s.wake.lines is buf
    # prescribed wake: line m sits m U dt behind the first wake line (which is delta behind the TE)
    s.reset()
    for _ in range(cap + 3):
        s.step(0.0, 0.0)
    xs = s.wake_vertices()[:, 0, 0]
    udt = cfg.freestream_speed_m_s * s.dt
    np.testing.assert_allclose(np.diff(xs), udt, rtol=1e-12)
    assert xs[0] == pytest.approx(cfg.chord_m + 0.5 * udt)
    assert xs[-1] - xs[0] == pytest.approx(cap * udt)


def test_reset_restores_the_start():
    s = UVLMSolver(TailConfig(rigid=True))
    r1 = _pitch(s, 20)
    s.reset()
    r2 = _pitch(s, 20)
    np.testing.assert_array_equal(r1.force_n, r2.force_n)


def test_kutta_joukowski_matches_naive_ring_by_ring():
    """KJ part of the force (total minus the unsteady term) against a ring-by-ring, leg-by-leg
    sum with velocities from the naive lattice twin (bound + wake)."""
    cfg = plate(2.0, 4, 5)
    s = UVLMSolver(cfg, core_radius=0.0, wake_length_chords=0.5, te_leg_force=True)
    amp, om = 0.1, 15.0
    _pitch(s, 12, amp, om)
    t = (s.n_steps + 1) * s.dt
    th, thd = amp * math.sin(om * t), amp * om * math.cos(om * t)
    r = s.solve(th, thd)
    g = s.prepare(th)
    verts = g.verts
    gam = r.bound_circulation
    wv = s.wake_vertices()
    wg = s.wake_circulation()
    u = np.array([cfg.freestream_speed_m_s, 0.0, 0.0])

    def vel(p):
        v = naive.lattice_velocity(p, verts, gam) + naive.lattice_velocity(p, wv, wg)
        body = thd * np.stack([p[:, 2], np.zeros(len(p)), -p[:, 0]], axis=1)
        return u - body + v

    f = naive.kutta_joukowski_total(verts, gam, vel, cfg.fluid_density)
    # the trailing legs carry Gamma_TE - Gamma_wake1: add wake ring 1's leading legs
    for j in range(cfg.n_spanwise):
        a, b = wv[0, j], wv[0, j + 1]
        f += cfg.fluid_density * wg[0, j] * np.cross(vel(0.5 * (a + b)[None])[0], b - a)
    np.testing.assert_allclose(r.force_n - r.unsteady_force_n, f, rtol=1e-8, atol=1e-12)


def test_influence_matrix_matches_naive():
    cfg = plate(1.0, 3, 4)
    s = UVLMSolver(cfg, core_radius=0.01)
    g = s.prepare(0.1)
    ref = naive.influence_matrix(g.verts, g.colloc, g.normals, 0.01 * cfg.chord_m)
    np.testing.assert_allclose(s.influence(), ref, rtol=1e-9, atol=1e-12)


@pytest.mark.parametrize("rigid", [True, False])
def test_geometry_kernel_matches_the_point_by_point_twin(rigid):
    """build_geometry (one stacked product + the numba kernel) = the lattice rotated point by
    point, for a deflected tail (w up to 2 mm, slopes up to 0.1) at several pitch angles."""
    cfg = TailConfig(rigid=rigid)
    s = UVLMSolver(cfg)
    rng = np.random.default_rng(4)
    for theta in (0.0, 0.21, -0.35):
        q = np.zeros(s.n_dof)
        q[0::2] = 2e-3 * rng.standard_normal(s.n_dof // 2)
        q[1::2] = 0.1 * rng.standard_normal(s.n_dof // 2)
        g = s.prepare(theta, q)
        ref = naive.build_geometry(s.stations, theta, q)
        for name, want in ref.items():
            np.testing.assert_allclose(getattr(g, name), want, rtol=1e-13, atol=1e-15, err_msg=name)


@pytest.mark.parametrize("ny", [5, 6])
def test_span_mirror_maps_each_body_point_to_its_image(ny):
    cfg = TailConfig(n_spanwise=ny)
    s = UVLMSolver(cfg)
    g = s.prepare(0.3, 1e-3 * np.ones(s.n_dof))
    mids = s._bound_midpoints(g)
    for pts, m in ((g.colloc, s._mirror_col), (mids, s._mirror_mid)):
        # every point is an evaluated one, or the image (x, -y, z) of one
        rebuilt = pts[m.evaluated][m.source] * np.c_[np.ones_like(m.sign_v), m.sign_v, np.ones_like(m.sign_v)]
        np.testing.assert_allclose(rebuilt, pts, atol=1e-15)
        assert np.all(pts[m.evaluated, 1] <= 1e-12)
        assert m.evaluated.size == (pts.shape[0] + np.sum(np.abs(pts[:, 1]) < 1e-12)) // 2


@pytest.mark.parametrize(
    "ny,opts",
    [(5, {}), (6, {}), (6, {"wake": "free"}), (5, {"far_wake_coarsening": 0.1})],
)  # fmt: skip
def test_span_symmetry_changes_nothing_but_round_off(ny, opts):
    """Half the body points evaluated and mirrored = every point evaluated, over 40 steps of a
    pitching, bending tail (the wake, bound circulation and loads stay symmetric), with the
    prescribed, free and coarsened (medium) wakes."""
    cfg = TailConfig(n_spanwise=ny)
    dt = default_time_step(cfg, 6.0)
    runs = []
    for sym in (True, False):
        s = UVLMSolver(cfg, dt, span_symmetry=sym, **opts)
        runs.append(np.array([np.concatenate([r.force_n, r.moment_root_n_m, r.generalized_force,
                                              r.bound_circulation.ravel(), r.panel_forces_n.ravel()])
                              for r in pitch_and_bend(s)]))  # fmt: skip
    np.testing.assert_allclose(runs[0], runs[1], rtol=1e-10, atol=1e-12 * np.abs(runs[1]).max())


def test_geometry_rotation_convention():
    cfg = TailConfig(rigid=True)
    s = UVLMSolver(cfg)
    th = 0.2
    g = s.prepare(th)
    np.testing.assert_allclose(g.rot, naive.rotation_y(th))
    # trailing-edge side of the lattice is at Z = -x sin(theta) (TE down for theta > 0)
    x_te = g.verts[-1, 0]
    assert x_te[2] == pytest.approx(-(cfg.chord_m + 0.5 * 0.33 * s.dt) * math.sin(th))
    np.testing.assert_allclose(g.normals[0], [math.sin(th), 0.0, math.cos(th)], atol=1e-15)


def test_flexible_geometry_follows_beam():
    """Deflection w(x) moves the collocation points along z_B by N(x) q."""
    from piezotail_env.structure.beam import interpolation_matrices

    cfg = TailConfig()
    s = UVLMSolver(cfg)
    q = np.zeros(16)
    q[-2] = 0.004  # tip deflection
    g0 = s.prepare(0.0, np.zeros(16))
    g1 = s.prepare(0.0, q)
    n, _, _ = interpolation_matrices(s.stations.x_col, cfg.chord_m, cfg.n_elements)
    dz = (g1.colloc - g0.colloc)[:, 2].reshape(cfg.n_chordwise, cfg.n_spanwise)
    np.testing.assert_allclose(dz[:, 0], n @ q, rtol=1e-12)


def test_positive_pitch_gives_positive_lateral_force_and_circulation():
    s = UVLMSolver(TailConfig(rigid=True))
    for _ in range(100):
        r = s.step(math.radians(2.0), 0.0)
    assert r.lateral_force_n > 0 and np.all(r.bound_circulation > 0)
    assert r.thrust_n < 0  # steady 3D plate: induced drag, no thrust


def test_free_wake_deforms_and_prescribed_does_not():
    cfg = TailConfig(rigid=True)
    fr = UVLMSolver(cfg, wake="free", wake_length_chords=1.0, core_radius=0.02)
    pr = UVLMSolver(cfg, wake_length_chords=1.0, core_radius=0.02)
    for _ in range(30):
        rf = fr.step(math.radians(5.0), 0.0)
        rp = pr.step(math.radians(5.0), 0.0)
    zf = fr.wake_vertices()[1:, :, 2]
    zp = pr.wake_vertices()[1:, :, 2]
    assert np.ptp(zp) == pytest.approx(0.0, abs=1e-15)
    assert np.ptp(zf) > 1e-4 * cfg.chord_m  # downwash and tip roll-up move the free wake
    assert rf.lateral_force_n == pytest.approx(rp.lateral_force_n, rel=0.05)


def test_reuse_wake_velocity_option():
    cfg = TailConfig()
    a = UVLMSolver(cfg, reuse_wake_velocity=True)
    b = UVLMSolver(cfg)
    for s in (a, b):
        _pitch(s, 10)
    q = 1e-6 * np.ones(16)  # a Newton correction's size (1 um at the nodes)
    ra1 = a.solve(0.05, 0.1, np.zeros(16), np.zeros(16))
    ra2 = a.solve(0.05, 0.1, q, np.zeros(16))
    rb2 = b.solve(0.05, 0.1, q, np.zeros(16))
    assert ra1.thrust_n != ra2.thrust_n
    assert ra2.lateral_force_n == pytest.approx(rb2.lateral_force_n, rel=1e-4)
    assert ra2.lateral_force_n - ra1.lateral_force_n == pytest.approx(
        rb2.lateral_force_n - ra1.lateral_force_n, rel=0.1
    )


@pytest.mark.parametrize("rigid", [False, True])
def test_moving_the_trailing_line_equals_building_the_stations_anew(rigid):
    """A new time step moves only the last ring row's trailing leg (delta = shed_offset U dt):
    with_trailing_offset gives build_stations' stations for the new offset, every array equal."""
    from dataclasses import fields

    from piezotail_env.fluid.uvlm.lattice import build_stations, with_trailing_offset

    cfg = TailConfig(rigid=rigid)
    moved = with_trailing_offset(build_stations(cfg, 4e-4), cfg, 1.3e-3)
    fresh = build_stations(cfg, 1.3e-3)
    for f in fields(fresh):
        np.testing.assert_array_equal(getattr(moved, f.name), getattr(fresh, f.name), err_msg=f.name)
    assert moved.x_vert[cfg.n_chordwise] == pytest.approx(cfg.chord_m + 1.3e-3)
