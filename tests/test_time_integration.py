"""Generalized-alpha time integration (structure/newmark.py, docs/model.md "Time integration"):
the beam's free modes against the method's amplification matrix, its order, and the long coupled
runs that the paper's undamped rule cannot finish."""

from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.linalg as sl

import piezotail_env as pt
from piezotail_env.solvers import SolverError
from piezotail_env.structure.beam import build_beam
from piezotail_env.structure.newmark import BeamState, NewmarkIntegrator

BARE = pt.TailConfig(piezo=False)


def amplification_matrix(omega_dt: float, rho_inf: float) -> np.ndarray:
    """Generalized-alpha's amplification matrix of (x, dt v, dt^2 a) for x'' + omega^2 x = 0
    (Chung & Hulbert 1993), written independently of the integrator."""
    am = (2 * rho_inf - 1) / (rho_inf + 1)
    af = rho_inf / (rho_inf + 1)
    gamma = 0.5 - am + af
    beta = 0.25 * (1 - am + af) ** 2
    h2 = omega_dt**2
    lhs = np.array([[1, 0, -beta], [0, 1, -gamma], [(1 - af) * h2, 0, 1 - am]])
    rhs = np.array([[1, 1, 0.5 - beta], [0, 1, 1 - gamma], [-af * h2, 0, -am]])
    return np.linalg.solve(lhs, rhs)


def spectral_radius(omega_dt: float, rho_inf: float) -> float:
    """|eigenvalue| of the oscillating pair of :func:`amplification_matrix`."""
    ev = np.linalg.eigvals(amplification_matrix(omega_dt, rho_inf))
    return float(np.abs(ev[np.argmax(np.abs(ev.imag))]))


def _modes(beam):
    w2, phi = sl.eigh(beam.stiffness_bending, beam.mass)
    return np.sqrt(w2), phi


def _free_vibration(integ, q0, n_steps):
    """q(t) of the beam released from rest at q0 in vacuo, with no pitch (R = inf-like circuit)."""
    beam = integ.beam
    a0 = np.linalg.solve(beam.mass, -beam.stiffness_bending @ q0)
    s = BeamState(
        0.0, q0.copy(), np.zeros_like(q0), a0, 0.0, beam.mass @ a0 + beam.stiffness_bending @ q0, 0.0
    )
    out = [s.q]
    for _ in range(n_steps):
        s = integ.step(s, 0.0, 0.0)
        out.append(s.q)
    return np.array(out)


def test_the_paper_rule_is_the_limit_rho_one():
    integ = NewmarkIntegrator(build_beam(BARE), 1e6, 1e-3, rho_infinity=1.0)
    assert (integ.alpha_m, integ.alpha_f, integ.beta, integ.gamma) == (0.0, 0.0, 0.25, 0.5)
    with pytest.raises(ValueError, match="rho_infinity"):
        NewmarkIntegrator(build_beam(BARE), 1e6, 1e-3, rho_infinity=1.2)
    with pytest.raises(ValueError, match="rho_infinity must be in"):
        pt.TailConfig(rho_infinity=-0.1)


@pytest.mark.parametrize("rho_inf", [0.9, 0.6])
def test_each_free_mode_follows_the_amplification_matrix(rho_inf):
    """Released in its lowest mode (omega dt = 2 pi / 96, resolved) or its highest (far beyond the
    Nyquist frequency), the beam's modal coordinate is the SDOF amplification matrix's sequence to
    round-off: the resolved mode loses < 1e-4 of its amplitude per period (1.3e-7 at rho_inf = 0.9),
    the highest about 1 - rho_inf per step."""
    beam = build_beam(BARE)
    omega, phi = _modes(beam)
    dt = 2 * math.pi / omega[0] / 96
    integ = NewmarkIntegrator(beam, 1e15, dt, rho_infinity=rho_inf)  # R -> inf: no electrical loss
    for mode, n_steps in ((0, 96 * 5), (len(omega) - 1, 40)):
        q = _free_vibration(integ, 1e-4 * phi[:, mode], n_steps)
        x = phi[:, mode] @ beam.mass @ q.T  # modal coordinate (phi M-orthonormal)
        amp = amplification_matrix(omega[mode] * dt, rho_inf)
        y = np.array([1e-4, 0.0, -((omega[mode] * dt) ** 2) * 1e-4])
        expected = [y[0]]
        for _ in range(n_steps):
            y = amp @ y
            expected.append(y[0])
        np.testing.assert_allclose(x, expected, rtol=0, atol=1e-8 * 1e-4)
    assert spectral_radius(omega[0] * dt, rho_inf) ** 96 > 1 - 1e-4
    assert spectral_radius(omega[-1] * dt, rho_inf) < 0.5 * (1.0 + rho_inf)


def test_free_vibration_is_second_order_in_dt():
    beam = build_beam(BARE)
    omega, phi = _modes(beam)
    period = 2 * math.pi / omega[0]
    errors = []
    for n in (48, 96, 192):
        integ = NewmarkIntegrator(beam, 1e15, period / n, rho_infinity=pt.DEFAULT_RHO_INFINITY)
        q = _free_vibration(integ, 1e-4 * phi[:, 0], 2 * n)
        amp = phi[:, 0] @ beam.mass @ q.T
        exact = 1e-4 * np.cos(omega[0] * np.arange(2 * n + 1) * period / n)
        errors.append(np.max(np.abs(amp - exact)))
    orders = np.log2(np.array(errors[:-1]) / np.array(errors[1:]))
    assert np.all(orders > 1.9), orders


def _nonperiodic_thrust(rho_inf, cycles, steps_per_cycle=96):
    cfg = pt.TailConfig(piezo=False, rho_infinity=rho_inf)
    f = cfg.frequency_hz(11.0)
    res = pt.simulate(cfg, f, 8.0, 2e4, cycles=cycles, fluid="uvlm", fidelity="accurate",
                      dt=1.0 / (f * steps_per_cycle))  # fmt: skip
    d = np.abs(res.thrust[steps_per_cycle:] - res.thrust[:-steps_per_cycle])
    return d[-10 * steps_per_cycle :].max()


def test_long_coupled_runs_need_the_numerical_damping():
    """The bare tail at k = 11 and 96 steps per period (the default step): with the paper's rule a
    mode near the Nyquist frequency grows until the coupled step fails (cycle 36 measured; the
    reference fails at cycle 39); with the default rho_inf the cycle-to-cycle change of the thrust
    decays to round-off: the float32 far wake's, 4e-7 N of a 0.09 N thrust (7e-12 N with the far wake
    in float64)."""
    with pytest.raises(SolverError):
        _nonperiodic_thrust(1.0, 45)
    assert _nonperiodic_thrust(pt.DEFAULT_RHO_INFINITY, 45) < 2e-6
