"""Hermite beam elements (eqs. 38-40) against Euler-Bernoulli theory."""

import math

import numpy as np
import pytest

from piezotail_env import TailConfig
from piezotail_env.structure.beam import (
    build_beam,
    hermite_shape_functions,
    interpolation_matrices,
    modal_analysis,
)

BETA_L = np.array([1.87510406871, 4.69409113297, 7.85475743824])  # 1 + cos(bL) cosh(bL) = 0


def euler_bernoulli_hz(cfg: TailConfig) -> np.ndarray:
    c = cfg.chord_m
    return (
        (BETA_L / c) ** 2 * math.sqrt(cfg.bending_stiffness_n_m2 / cfg.mass_per_length_kg_m) / (2 * math.pi)
    )


def uniform_load_vector(cfg: TailConfig, p: float) -> np.ndarray:
    """Consistent nodal load of a uniform lateral load p (N/m), by Gauss quadrature of N(x)."""
    xg, wg = np.polynomial.legendre.leggauss(6)
    l = cfg.chord_m / cfg.n_elements
    f = np.zeros(2 * cfg.n_elements)
    for e in range(cfg.n_elements):
        x = e * l + 0.5 * l * (xg + 1)
        n, _, _ = interpolation_matrices(x, cfg.chord_m, cfg.n_elements)
        f += p * (0.5 * l * wg) @ n
    return f


@pytest.mark.parametrize("piezo", [True, False])
def test_short_circuit_frequencies_match_euler_bernoulli(piezo):
    cfg = TailConfig(piezo=piezo)
    f = modal_analysis(cfg, "short").frequencies_hz[:3]
    np.testing.assert_allclose(f, euler_bernoulli_hz(cfg), rtol=1e-3)
    if piezo:
        assert f[0] == pytest.approx(33.17, abs=0.01)


def test_static_tip_deflection_under_uniform_load_is_qL4_over_8EI():
    cfg = TailConfig()
    beam = build_beam(cfg)
    p = 3.7  # N/m
    q = np.linalg.solve(beam.stiffness_bending, uniform_load_vector(cfg, p))
    ei, c = cfg.bending_stiffness_n_m2, cfg.chord_m
    assert q[-2] == pytest.approx(p * c**4 / (8 * ei), rel=1e-12)
    assert q[-1] == pytest.approx(p * c**3 / (6 * ei), rel=1e-12)
    # Hermite elements are nodally exact for EB statics: every node, w(x) = p x^2 (6c^2 - 4cx + x^2)/24EI
    x = beam.x_nodes[1:]
    np.testing.assert_allclose(q[0::2], p * x**2 * (6 * c**2 - 4 * c * x + x**2) / (24 * ei), rtol=1e-12)


def test_inertial_load_of_pitch_acceleration_is_m_x_theta_ddot():
    """f_theta = int m x N dx: the static response to theta_tt is that of the linear load m theta_tt x."""
    cfg = TailConfig(n_elements=5)
    beam = build_beam(cfg)
    p0 = cfg.mass_per_length_kg_m * 1.0 * cfg.chord_m  # load at the tip for theta_tt = 1 rad/s^2
    q = np.linalg.solve(beam.stiffness_bending, beam.inertial_load)
    ei, c = cfg.bending_stiffness_n_m2, cfg.chord_m
    assert q[-2] == pytest.approx(11 * p0 * c**4 / (120 * ei), rel=1e-12)
    assert q[-1] == pytest.approx(p0 * c**3 / (8 * ei), rel=1e-12)


def test_mass_matrix_and_inertial_load_integrate_exactly():
    """w = x^2 is representable: q^T M q = int m x^4 dx and f_theta . q = int m x^3 dx."""
    cfg = TailConfig()
    beam = build_beam(cfg)
    m, c = cfg.mass_per_length_kg_m, cfg.chord_m
    x = beam.x_nodes[1:]
    q = np.zeros(beam.n_dof)
    q[0::2] = x**2
    q[1::2] = 2 * x
    assert q @ beam.mass @ q == pytest.approx(m * c**5 / 5, rel=1e-12)
    assert beam.inertial_load @ q == pytest.approx(m * c**4 / 4, rel=1e-12)
    assert q @ beam.stiffness_bending @ q == pytest.approx(cfg.bending_stiffness_n_m2 * 4 * c, rel=1e-12)
    assert beam.rotary_inertia == pytest.approx(m * c**3 / 3)


def test_centrifugal_terms_give_the_in_plane_southwell_coefficient():
    """Rotating cantilever bending in its plane of rotation (eq. 20): omega^2 = omega_0^2 + (a1 - 1) Omega^2.

    The Southwell coefficient a1 = int T~ phi'^2 / int m phi^2 with T~ = m (c^2 - x^2)/2, evaluated
    here with the exact first Euler-Bernoulli mode (independent of the elements).
    """
    cfg = TailConfig()
    c, bl = cfg.chord_m, BETA_L[0]
    x = np.linspace(0.0, c, 20001)
    b = bl / c
    sig = (math.sinh(bl) - math.sin(bl)) / (math.cosh(bl) + math.cos(bl))
    phi = np.cosh(b * x) - np.cos(b * x) - sig * (np.sinh(b * x) - np.sin(b * x))
    dphi = b * (np.sinh(b * x) + np.sin(b * x) - sig * (np.cosh(b * x) - np.cos(b * x)))
    a1 = np.trapezoid(0.5 * (c**2 - x**2) * dphi**2, x) / np.trapezoid(phi**2, x)
    assert a1 == pytest.approx(1.193, abs=1e-3)  # the classical value for zero hub radius
    beam = build_beam(cfg)
    omega0 = 2 * math.pi * modal_analysis(cfg).frequencies_hz[0]
    spin = 0.05 * omega0
    k = beam.stiffness(spin)
    lam = np.linalg.eigvals(np.linalg.solve(beam.mass, k)).real
    omega = math.sqrt(np.min(lam))
    assert (omega**2 - omega0**2) / spin**2 == pytest.approx(a1 - 1.0, rel=2e-3)


def test_shape_functions_interpolate_cubics_exactly():
    l = 0.0113
    s = np.linspace(0, l, 7)
    n, dn, ddn = hermite_shape_functions(s, l)
    poly = np.polynomial.Polynomial([0.3, -1.2, 4.0, 7.5])
    dofs = np.array([poly(0), poly.deriv()(0), poly(l), poly.deriv()(l)])
    np.testing.assert_allclose(n @ dofs, poly(s), rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(dn @ dofs, poly.deriv()(s), rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(ddn @ dofs, poly.deriv(2)(s), rtol=1e-8, atol=1e-9)


def test_interpolation_matrices_reproduce_nodal_values_and_reject_outside_points():
    cfg = TailConfig()
    beam = build_beam(cfg)
    rng = np.random.default_rng(1)
    q = rng.normal(size=beam.n_dof)
    n, dn, _ = interpolation_matrices(beam.x_nodes, cfg.chord_m, cfg.n_elements)
    np.testing.assert_allclose(n @ q, np.r_[0.0, q[0::2]], atol=1e-14)
    np.testing.assert_allclose(dn @ q, np.r_[0.0, q[1::2]], atol=1e-12)
    with pytest.raises(ValueError, match="stations"):
        interpolation_matrices(np.array([0.1]), cfg.chord_m, cfg.n_elements)


def test_bare_beam_has_no_coupling_and_rigid_tail_no_dofs():
    bare = build_beam(TailConfig(piezo=False))
    assert bare.coupling == 0.0 and not np.any(bare.coupling_vector)
    rigid = build_beam(TailConfig(rigid=True))
    assert rigid.n_dof == 0
    with pytest.raises(ValueError, match="rigid"):
        modal_analysis(TailConfig(rigid=True))


def test_electrode_coupling_vector_is_the_slope_difference():
    cfg = TailConfig(electrode_start_m=0.02, electrode_end_m=0.07)
    beam = build_beam(cfg)
    rng = np.random.default_rng(2)
    q = rng.normal(size=beam.n_dof)
    _, dn, _ = interpolation_matrices(np.array([0.02, 0.07]), cfg.chord_m, cfg.n_elements)
    assert beam.coupling_vector @ q == pytest.approx((dn[1] - dn[0]) @ q)
    full = build_beam(TailConfig())
    expected = np.zeros(full.n_dof)
    expected[-1] = 1.0  # R_o + R_c of eq. 39 after clamping: only the trailing-edge slope
    np.testing.assert_array_equal(full.coupling_vector, expected)


def test_rayleigh_damping_matches_the_ratio_at_the_first_two_modes():
    cfg = TailConfig(damping_ratio=0.02)
    beam = build_beam(cfg)
    a, b = beam.rayleigh
    w = 2 * math.pi * modal_analysis(cfg).frequencies_hz[:2]
    np.testing.assert_allclose(a / (2 * w) + b * w / 2, 0.02, rtol=1e-12)
