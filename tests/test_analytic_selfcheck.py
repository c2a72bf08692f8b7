"""Self-checks of the independent closed-form references in ``tests/analytic.py``.

These make the references trustworthy before the FE model is compared against them.
Realistic case: the paper's unimorph tail (L = 0.09 m, m = 0.178443 kg/m,
EI = 0.0411398 N m^2, Theta = 8.9619e-5 N m/V, Cp = 6.4056e-7 F, f1 ~ 33.2 Hz).
"""

from __future__ import annotations

import math
import os
import sys

import numpy as np
import pytest

sys.path.insert(0, os.path.dirname(__file__))
import analytic as an  # noqa: E402

L, M, EI, THETA, CP = 0.09, 0.178443, 0.0411398, 8.9619e-5, 6.4056e-7
TH0 = 0.1
W1 = an.cantilever_roots(1)[0] ** 2 / L**2 * math.sqrt(EI / M)  # rad/s


def rel(a, b):
    return abs(a - b) / abs(b)


# ---------------------------------------------------------------------------
# roots and modes
# ---------------------------------------------------------------------------
def test_cantilever_roots_known_values():
    z = an.cantilever_roots(6)
    ref = [
        1.8751040687119611,
        4.6940911329741746,
        7.8547574382376126,
        10.995540734875467,
        14.137168391046470,
        17.278759532088236,
    ]
    np.testing.assert_allclose(z, ref, rtol=0, atol=1e-12)
    z = an.cantilever_roots(40)
    assert np.all(np.abs(1 + np.cos(z) * np.cosh(z)) / np.cosh(z) < 1e-13)
    np.testing.assert_allclose(z[-5:], (np.arange(36, 41) - 0.5) * np.pi, atol=1e-12)


def test_clamped_guided_roots():
    z = an.clamped_guided_roots(4)
    np.testing.assert_allclose(z[:3], [2.3650203724, 5.4978039190, 8.6393798287], atol=1e-9)
    assert np.all(np.abs(np.tan(z) + np.tanh(z)) < 1e-9)


def test_first_frequency_paper():
    assert abs(W1 / (2 * np.pi) - 33.2) < 0.1


def test_modes_orthonormal_and_bcs():
    n = 30  # beta L up to ~ 92
    x, wq = np.polynomial.legendre.leggauss(600)
    x = 0.5 * L * (x + 1)
    wq = 0.5 * L * wq
    beta, phi, dphi, ddphi = an.cantilever_modes(x, L, M, n)
    assert np.all(np.isfinite(phi))
    mass = (phi * wq) @ phi.T * M
    stiff = (ddphi * wq) @ ddphi.T * EI
    np.testing.assert_allclose(mass, np.eye(n), atol=1e-10)
    wr2 = beta**4 * EI / M
    np.testing.assert_allclose(stiff / np.sqrt(np.outer(wr2, wr2)), np.eye(n), atol=1e-10)
    # boundary conditions (scaled by beta^k so that they are O(1))
    b0, p0, dp0, _ = an.cantilever_modes([0.0], L, M, n)
    _, _, _, ddpL = an.cantilever_modes([L], L, M, n)
    dddpL = an._mode_dddphi([L], L, M, n)
    s = math.sqrt(M * L)
    assert np.max(np.abs(p0)) * s < 1e-13
    assert np.max(np.abs(dp0[:, 0] / beta)) * s < 1e-13
    assert np.max(np.abs(ddpL[:, 0] / beta**2)) * s < 1e-10
    assert np.max(np.abs(dddpL[:, 0] / beta**3)) * s < 1e-10
    # agrees with the textbook (cancelling) formula where that one is still accurate
    z = beta[:4] * L
    sig = (np.sinh(z) - np.sin(z)) / (np.cosh(z) + np.cos(z))
    bx = np.outer(beta[:4], x)
    naive = (np.cosh(bx) - np.cos(bx) - sig[:, None] * (np.sinh(bx) - np.sin(bx))) / s
    np.testing.assert_allclose(phi[:4], naive, atol=1e-9 / s)
    # tip amplitude |phi_r(L)| sqrt(mL) = 2 exactly for the mass-normalised cantilever
    _, pL, _, _ = an.cantilever_modes([L], L, M, n)
    np.testing.assert_allclose(np.abs(pL[:, 0]) * s, 2.0, rtol=1e-10)


def test_modal_load_factor_closed_form():
    x, wq = np.polynomial.legendre.leggauss(400)
    x = 0.5 * L * (x + 1)
    wq = 0.5 * L * wq
    _, phi, _, _ = an.cantilever_modes(x, L, M, 10)
    np.testing.assert_allclose(an.modal_load_factors(L, M, 10), (M * x * phi) @ wq, rtol=1e-10)


# ---------------------------------------------------------------------------
# rotational spring at the tip
# ---------------------------------------------------------------------------
def test_spring_tip_limits():
    f_cant = an.cantilever_roots(5) ** 2 / L**2 * math.sqrt(EI / M) / (2 * np.pi)
    np.testing.assert_allclose(an.spring_tip_frequencies_hz(EI, M, L, 0.0, 5), f_cant, rtol=1e-13)
    zg = an.clamped_guided_roots(5)
    f_guid = zg**2 / L**2 * math.sqrt(EI / M) / (2 * np.pi)
    np.testing.assert_allclose(an.spring_tip_frequencies_hz(EI, M, L, np.inf, 5), f_guid, rtol=1e-13)
    big = an.spring_tip_frequencies_hz(EI, M, L, 1e7 * EI / L, 5)
    np.testing.assert_allclose(big, f_guid, rtol=1e-6)
    # monotone in k_rot, bounded by the two limits
    prev = f_cant
    for k in [0.1, 1.0, 10.0, 100.0]:
        f = an.spring_tip_frequencies_hz(EI, M, L, k * EI / L, 5)
        assert np.all(f > prev) and np.all(f < f_guid)
        prev = f


def test_spring_tip_small_k_perturbation():
    # Rayleigh: d(omega_r^2)/dk = phi_r'(L)^2 for mass-normalised modes
    k = 1e-4 * EI / L
    f = an.spring_tip_frequencies_hz(EI, M, L, k, 3)
    beta, _, dphi, _ = an.cantilever_modes([L], L, M, 3)
    w0 = beta**2 * math.sqrt(EI / M)
    pred = np.sqrt(w0**2 + k * dphi[:, 0] ** 2) / (2 * np.pi)
    np.testing.assert_allclose(f, pred, rtol=1e-8)


# ---------------------------------------------------------------------------
# exact harmonic solution vs modal expansion
# ---------------------------------------------------------------------------
W_R = 2 * np.pi * an.spring_tip_frequencies_hz(EI, M, L, 0.0, 4)
OMEGAS = [
    0.05 * W1,
    0.5 * W1,
    0.9 * W1,
    1.1 * W1,
    0.5 * (W_R[0] + W_R[1]),
    0.5 * (W_R[1] + W_R[2]),
    0.5 * (W_R[2] + W_R[3]),
]
CASES = [
    (x1, x2, a, b)
    for (x1, x2) in [(0.0, None), (0.01, 0.06), (0.0, 0.045), (0.03, L)]
    for (a, b) in [(0.0, 0.0), (3.0, 2e-5)]
]


def _tip_tail_per_volt(x1, x2, n):
    """sum_{r>n} phi_r'(L) chi_r / omega_r^2 / Theta-scaled: exact static minus n-term sum."""
    x2 = L if x2 is None else x2
    beta, _, dphi, _ = an.cantilever_modes([x1, x2, L], L, M, n)
    wr2 = beta**4 * EI / M
    chi = THETA * (dphi[:, 1] - dphi[:, 0])
    return an._static_slope_per_volt(EI, L, THETA, x1, x2, L) + dphi[:, 2] @ (chi / wr2)


def test_plain_modal_tip_slope_error_is_the_truncation_tail():
    x1, x2, om = 0.03, L, OMEGAS[5]
    e = an.harmonic_response_exact(EI, M, L, THETA, CP, 1e6, om, TH0, x1, x2)
    for n in (20, 40, 80):
        d = an.harmonic_response_modal(EI, M, L, THETA, CP, 1e6, om, TH0, x1, x2, n_modes=n)
        err = abs(d.tip_slope - e.tip_slope)
        assert rel(err, abs(_tip_tail_per_volt(x1, x2, n) * e.voltage)) < 0.05


@pytest.mark.parametrize("R", [1e2, 1e4, 1e6, 1e8])
@pytest.mark.parametrize("x1,x2,a,b", CASES)
def test_exact_vs_modal(R, x1, x2, a, b):
    for om in OMEGAS:
        e = an.harmonic_response_exact(EI, M, L, THETA, CP, R, om, TH0, x1, x2, a, b)
        d = an.harmonic_response_modal(EI, M, L, THETA, CP, R, om, TH0, x1, x2, a, b, n_modes=40)
        c = an.harmonic_response_modal(
            EI, M, L, THETA, CP, R, om, TH0, x1, x2, a, b, n_modes=40, residual_correction=True
        )
        # plain 40-mode series: voltage within 0.1 %; the slope series driven by the
        # electrode couples converges like 1/N, so the tip slope is within 0.1 % plus the
        # (predicted) quasi-static tail of the truncated modes times V.  That tail only
        # matters where the tip slope itself nearly vanishes (x1=0.03, x2=L, om ~ 11.9 w1:
        # 4.5 % relative there); everywhere else the tip slope is within 0.1 %.
        tail = _tip_tail_per_volt(x1, x2, 40)
        assert abs(d.tip_slope - e.tip_slope) < (1e-3 * abs(e.tip_slope) + 1.2 * abs(tail * e.voltage)), om
        assert rel(d.voltage, e.voltage) < 1e-3, om
        assert rel(d.tip_deflection, e.tip_deflection) < 1e-3, om
        # with the static residual of the truncated modes (mode acceleration): <= 1e-6
        assert rel(c.tip_slope, e.tip_slope) < 1e-6, om
        assert rel(c.voltage, e.voltage) < 1e-6, om
        assert rel(c.delta_slope, e.delta_slope) < 1e-6, om
        assert e.power_mean_w == pytest.approx(abs(e.voltage) ** 2 / (2 * R), rel=1e-14)


def test_exact_vs_modal_high_frequency():
    # between modes 20 and 21 (beta L ~ 64): exercises the stable bases
    z = an.cantilever_roots(21)
    om = 0.5 * (z[19] ** 2 + z[20] ** 2) / L**2 * math.sqrt(EI / M)
    for x1, x2 in [(0.0, None), (0.01, 0.06)]:
        e = an.harmonic_response_exact(EI, M, L, THETA, CP, 1e4, om, TH0, x1, x2, 1.0, 1e-6)
        c = an.harmonic_response_modal(
            EI, M, L, THETA, CP, 1e4, om, TH0, x1, x2, 1.0, 1e-6, n_modes=120, residual_correction=True
        )
        assert np.isfinite(e.tip_slope)
        assert rel(c.tip_slope, e.tip_slope) < 1e-6
        assert rel(c.voltage, e.voltage) < 1e-6


def test_exact_satisfies_jump_and_boundary_conditions():
    x1, x2, a, b = 0.02, 0.07, 2.0, 1e-5
    om, R = 1.7 * W1, 3e4
    e = an.harmonic_response_exact(EI, M, L, THETA, CP, R, om, TH0, x1, x2, a, b)
    D = EI * (1 + 1j * om * b)
    V = e.voltage
    h = 1e-12
    s = e.shape
    for xj, sgn in [(x1, -1.0), (x2, +1.0)]:
        for k in (0, 1, 3):
            jump = s([xj + h], k)[0] - s([xj - h], k)[0]
            assert abs(jump) <= 1e-6 * abs(s([xj], k)[0]) + 1e-12
        jump2 = s([xj + h], 2)[0] - s([xj - h], 2)[0]
        assert abs(D * jump2 - sgn * THETA * V) < 1e-6 * abs(THETA * V)
    assert abs(s([0.0], 0)[0]) < 1e-15 and abs(s([0.0], 1)[0]) < 1e-12 * TH0
    assert abs(s([L], 2)[0]) < 1e-9 * np.max(np.abs(s(np.linspace(0, L, 50), 2)))
    assert abs(s([L], 3)[0]) < 1e-9 * np.max(np.abs(s(np.linspace(0, L, 50), 3)))
    # interior residual of the PDE: D w'''' - m (om^2 - i om a) w = -m om^2 theta0 x
    xs = np.array([0.005, 0.03, 0.05, 0.08])
    w = s(xs, 0)
    d4 = (M * (om**2 - 1j * om * a) / D) * (w - TH0 * om / (om - 1j * a) * xs)
    # 4th derivative from the 3rd by central differences
    hh = 1e-6
    d4_fd = (s(xs + hh, 3) - s(xs - hh, 3)) / (2 * hh)
    np.testing.assert_allclose(d4_fd, d4, rtol=1e-5, atol=1e-6 * np.max(np.abs(d4)))
    # circuit (eq. 28): V = i om Theta R dslope / (1 + i om Cp R)
    assert rel(V, 1j * om * THETA * R * e.delta_slope / (1 + 1j * om * CP * R)) < 1e-12


# ---------------------------------------------------------------------------
# limits
# ---------------------------------------------------------------------------
def test_static_limit_short_circuit():
    for om in [1e-2 * W1, 1e-3 * W1]:
        e = an.harmonic_response_exact(EI, M, L, THETA, CP, 0.0, om, TH0)
        qs = om**2 * TH0 * M * L**4 / (8 * EI)  # p0 L^3/(8 EI), p0 = m om^2 theta0 L
        assert e.voltage == 0
        assert rel(e.tip_slope_amp, qs) < 2 * (om / W1) ** 2 + 1e-9
        assert e.tip_slope.real < 0  # lags the root: w'(L) ~ -theta_tt
    assert an.static_tip_slope_per_theta_tt(EI, M, L) == pytest.approx(M * L**4 / (8 * EI))


def test_static_limit_with_electrodes():
    # quasi-static, open circuit: V = Theta dslope/Cp, dslope = s_m theta_tt - Theta(x2-x1)/EI V
    om = 1e-3 * W1
    for x1, x2 in [(0.0, L), (0.01, 0.06)]:
        e = an.harmonic_response_exact(EI, M, L, THETA, CP, np.inf, om, TH0, x1, x2)
        sm = an.static_tip_slope_per_theta_tt(EI, M, L, x2) - an.static_tip_slope_per_theta_tt(EI, M, L, x1)
        tht = -(om**2) * TH0
        V = THETA * sm * tht / (CP + THETA**2 * (x2 - x1) / EI)
        assert rel(e.voltage, V) < 1e-5


def test_resistance_limits():
    om = 0.7 * W1
    Vs = [
        an.harmonic_response_exact(EI, M, L, THETA, CP, R, om, TH0).voltage
        for R in [1e-3, 1e-2, 1e10, 1e12, np.inf]
    ]
    e0 = an.harmonic_response_exact(EI, M, L, THETA, CP, 0.0, om, TH0)
    assert e0.voltage == 0 and e0.power_mean_w == 0
    # R -> 0: V ~ i om Theta R dslope (linear in R)
    assert rel(Vs[1] / Vs[0], 10.0) < 1e-4
    assert rel(Vs[0], 1j * om * THETA * 1e-3 * e0.delta_slope) < 1e-5
    # R -> inf: saturates at V = Theta dslope / Cp
    einf = an.harmonic_response_exact(EI, M, L, THETA, CP, np.inf, om, TH0)
    assert np.isfinite(einf.voltage) and abs(einf.voltage) > 0
    assert rel(Vs[3], Vs[4]) < 1e-6 and rel(Vs[2], Vs[4]) < 1e-4
    assert rel(einf.voltage, THETA * einf.delta_slope / CP) < 1e-12
    assert einf.power_mean_w == 0


def test_power_peak_weak_coupling():
    th = THETA * 1e-3
    for om in [0.5 * W1, 2.5 * W1]:
        Ropt = 1.0 / (CP * om)
        Rs = Ropt * np.logspace(-0.5, 0.5, 201)
        P = [an.harmonic_response_exact(EI, M, L, th, CP, R, om, TH0).power_mean_w for R in Rs]
        i = int(np.argmax(P))
        assert 0 < i < len(Rs) - 1
        assert abs(np.log10(Rs[i] / Ropt)) < 0.006
        # eq. (30): P_max = Theta^2 om |dslope|^2 / (4 Cp)
        e = an.harmonic_response_exact(EI, M, L, th, CP, Ropt, om, TH0)
        assert rel(e.power_mean_w, th**2 * om * abs(e.delta_slope) ** 2 / (4 * CP)) < 1e-6


def test_open_circuit_resonance_is_spring_tip():
    # open circuit, full electrodes: V = Theta w'(L)/Cp, EI w''(L) = -Theta V  =>  k = Theta^2/Cp
    f_oc = an.spring_tip_frequencies_hz(EI, M, L, THETA**2 / CP, 2)
    f_sc = an.spring_tip_frequencies_hz(EI, M, L, 0.0, 2)
    assert np.all(f_oc > f_sc)
    for f in f_oc:
        amp = [
            an.harmonic_response_exact(
                EI, M, L, THETA, CP, np.inf, 2 * np.pi * f * (1 + d), TH0
            ).tip_slope_amp
            for d in (-1e-4, 1e-4)
        ]
        # pole at f: amplitude ~ 1/|d| symmetric about it (an offset of 1e-6 f breaks it)
        assert abs(amp[0] / amp[1] - 1) < 0.03
        off = an.harmonic_response_exact(EI, M, L, THETA, CP, np.inf, 2 * np.pi * f * 1.1, TH0).tip_slope_amp
        assert min(amp) > 100 * off
    # short circuit: poles at the cantilever frequencies
    for f in f_sc:
        amp = [
            an.harmonic_response_exact(EI, M, L, THETA, CP, 0.0, 2 * np.pi * f * (1 + d), TH0).tip_slope_amp
            for d in (-1e-4, 1e-4)
        ]
        assert abs(amp[0] / amp[1] - 1) < 0.03


# ---------------------------------------------------------------------------
# root power = dissipation = work of the inertial pitch load
# ---------------------------------------------------------------------------
@pytest.mark.parametrize(
    "x1,x2,a,b,R",
    [
        (0.0, None, 0.0, 0.0, 1e4),
        (0.0, None, 3.0, 2e-5, 1e5),
        (0.01, 0.06, 3.0, 2e-5, 1e3),
        (0.0, None, 3.0, 0.0, np.inf),
    ],
)
def test_mean_root_power_energy_balance(x1, x2, a, b, R):
    for om in [0.8 * W1, 3.0 * W1]:
        tot, pe, pa, pb = an.mean_root_power_w(
            EI, M, L, THETA, CP, R, om, TH0, x1, x2, a, b, return_parts=True
        )
        e = an.harmonic_response_exact(EI, M, L, THETA, CP, R, om, TH0, x1, x2, a, b)
        assert pe == pytest.approx(e.power_mean_w, rel=1e-14)
        assert tot == pytest.approx(pe + pa + pb)
        # mean work rate of the load p = -m om^2 theta0 x on the velocity i om w
        # (piecewise Gauss-Legendre: w'' jumps at the electrode ends)
        edges = sorted({0.0, x1, L if x2 is None else x2, L})
        pin = 0.0
        for lo, hi in zip(edges[:-1], edges[1:], strict=True):
            xg, wg = np.polynomial.legendre.leggauss(100)
            xg = lo + 0.5 * (hi - lo) * (xg + 1)
            wg = 0.5 * (hi - lo) * wg
            p = -M * om**2 * TH0 * xg
            pin += 0.5 * np.real(np.sum(wg * p * np.conj(1j * om * e.shape(xg, 0))))
        assert tot > 0
        assert rel(tot, pin) < 1e-9
