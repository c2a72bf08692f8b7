"""The Newmark building blocks of the numba kernels against NewmarkIntegrator (their Python twin)."""

import numpy as np
import pytest

import piezotail_env as pt
from piezotail_env.structure.beam import build_beam
from piezotail_env.structure.newmark import BeamState, NewmarkIntegrator
from piezotail_env.structure.newmark_kernels import (
    balance_residual,
    circuit_history,
    circuit_voltage,
    equilibrium_acceleration,
    lu_factor,
    lu_solve,
    root_torque,
)


def test_lu_solves_like_lapack():
    rng = np.random.default_rng(0)
    for n in (1, 5, 16, 40):
        a = rng.normal(size=(n, n)) + n * np.eye(n)
        a[[0, -1]] = a[[-1, 0]]  # a row order that needs pivoting
        b = rng.normal(size=n)
        lu, piv = a.copy(), np.empty(n, dtype=np.int64)
        lu_factor(lu, piv)
        x = b.copy()
        lu_solve(lu, piv, x)
        np.testing.assert_allclose(x, np.linalg.solve(a, b), rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("r", [1e2, 2e4, 1e8])
def test_root_torque_and_circuit_match_the_integrator(r):
    cfg = pt.TailConfig()
    beam = build_beam(cfg)
    integ = NewmarkIntegrator(beam, r, 1e-3)
    rng = np.random.default_rng(1)
    n = beam.n_dof
    q, v, a = 1e-3 * rng.normal(size=n), 0.1 * rng.normal(size=n), 10 * rng.normal(size=n)
    s = BeamState(0.0, q, v, a, 0.3)
    expect = integ.root_torque(s, 2.0, -50.0)
    got = root_torque(q, v, a, beam.stiffness_geometric, beam.inertial_load, beam.rotary_inertia, 2.0, -50.0)
    assert got == pytest.approx(expect, rel=1e-12)
    # one in-vacuo Newmark step by hand with the kernel's circuit terms = the integrator's step
    s1 = integ.step(s, 2.0, -50.0)
    b = beam.coupling_vector
    bv0 = float(b @ v)
    th, e1, e2 = integ.theta_c, integ.eta1, integ.eta2
    c = beam.damping + integ.electric_damping
    k = beam.stiffness(2.0)
    q_hat, v_hat = q + 1e-3 * v + 0.25e-6 * a, v + 0.5e-3 * a
    rhs = -50.0 * beam.inertial_load - c @ v_hat - k @ q_hat + circuit_history(0.3, bv0, th, e1, e2) * b
    a1 = np.linalg.solve(beam.mass + 0.5e-3 * c + 0.25e-6 * k, rhs)
    v1 = v_hat + 0.5e-3 * a1
    np.testing.assert_allclose(a1, s1.a, rtol=1e-10)
    assert circuit_voltage(0.3, float(b @ (v1 + v)), th, e1, e2) == pytest.approx(s1.voltage, rel=1e-10)


def test_equilibrium_acceleration_matches_the_integrator_and_balances_eq_38():
    """After a damped (generalized-alpha) step, the kernels' acceleration at the new level equals
    NewmarkIntegrator's and satisfies eq. 38 there; at rho_inf = 1 it is the step's own a1."""
    beam = build_beam(pt.TailConfig(damping_ratio=0.02))
    rng = np.random.default_rng(2)
    n = beam.n_dof
    s = BeamState(0.0, 1e-3 * rng.normal(size=n), 0.1 * rng.normal(size=n), 10 * rng.normal(size=n), 0.3)
    force = rng.normal(size=n)
    for rho_inf in (1.0, 0.8):
        integ = NewmarkIntegrator(beam, 2e4, 1e-3, rho_infinity=rho_inf)
        s1 = integ.step(s, 2.0, -50.0, force=force)
        a_py = integ.equilibrium_acceleration(s1)
        r, a_nb = np.empty(n), np.empty(n)
        kb, kg, b = beam.stiffness_bending, beam.stiffness_geometric, beam.coupling_vector
        balance_residual(
            s1.q, s1.v, s1.voltage, s1.forcing, beam.damping, kb, kg, 2.0, integ.theta_c, b, True, r
        )
        equilibrium_acceleration(np.linalg.inv(beam.mass), r, a_nb)
        np.testing.assert_allclose(a_nb, a_py, rtol=1e-9, atol=1e-12)
        lhs = (
            beam.mass @ a_py
            + beam.damping @ s1.v
            + beam.stiffness(2.0) @ s1.q
            + integ.theta_c * s1.voltage * b
        )
        eq38 = lhs - (-50.0 * beam.inertial_load + force)
        assert np.max(np.abs(eq38)) < 1e-9 * np.max(np.abs(force))
        if rho_inf == 1.0:
            np.testing.assert_allclose(a_py, s1.a, rtol=1e-9, atol=1e-9)
        else:
            assert np.max(np.abs(a_py - s1.a)) > 1e-3 * np.max(np.abs(s1.a))  # a1 is not the level's
