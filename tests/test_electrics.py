"""The harvesting circuit: recursion eqs. 35-37 and harmonic relations eqs. 28-30."""

import math

import numpy as np
import pytest

from piezotail_env import TailConfig
from piezotail_env.structure import electrics

CFG = TailConfig()
THETA, CP = CFG.coupling_n_m_per_v, CFG.capacitance_f


def test_eq_36_satisfies_the_trapezoidal_circuit_eq_35():
    r, dt = 3.3e4, 1e-3
    v0, qd0, qd1 = 0.7, -0.2, 0.45
    v1 = electrics.voltage_update(v0, qd0, qd1, r, CP, THETA, dt)
    residual = (v1 + v0) / (2 * r) + CP * (v1 - v0) / dt - THETA * (qd1 + qd0) / 2
    assert abs(residual) < 1e-15 * (abs(v0) / r + CP / dt)
    eta1, eta2 = electrics.circuit_coefficients(r, CP, dt)
    assert (eta1, eta2) == pytest.approx((1 / (2 * r) + CP / dt, 1 / (2 * r) - CP / dt))


@pytest.mark.parametrize("r", [1e2, 1e4, 1.24e5, 1e6, 1e8])
def test_recursion_converges_to_the_harmonic_solution_of_eq_25(r):
    """Slope q_c = a sin(wt) driven through eq. 36; steady amplitude vs the phasor solution of eq. 25."""
    a, f = 0.03, 2.0
    w = 2 * math.pi * f
    n_per = 400
    dt = 1 / (f * n_per)
    tau = r * CP
    n = int(max(12, 12 * tau * f) * n_per) + 2 * n_per  # let the RC transient die out
    t = np.arange(n + 1) * dt
    qd = a * w * np.cos(w * t)
    v = np.zeros(n + 1)
    for i in range(n):
        v[i + 1] = electrics.voltage_update(v[i], qd[i], qd[i + 1], r, CP, THETA, dt)
    last = v[-n_per:]
    exact = abs(THETA * 1j * w * a / (1 / r + 1j * w * CP))  # V (1/R + i w Cp) = Theta i w a
    assert 0.5 * (last.max() - last.min()) == pytest.approx(exact, rel=2e-4)
    assert electrics.voltage_amplitude_v(a, r, CP, THETA, w) == pytest.approx(exact, rel=1e-12)


def test_power_of_eq_29_peaks_at_r_opt_with_p_max_of_eq_30():
    w, a = 2 * math.pi * 6.7, 0.01
    rs = np.logspace(2, 8, 6001)
    p = np.array([electrics.harvested_power_w(a, r, CP, THETA, w) for r in rs])
    r_best = rs[np.argmax(p)]
    r_opt = electrics.optimal_resistance_ohm(CP, w)
    assert r_best == pytest.approx(r_opt, rel=3e-3)
    assert p.max() == pytest.approx(electrics.max_power_w(a, CP, THETA, w), rel=1e-6)
    assert CFG.max_power_w(6.7, a) == pytest.approx(electrics.max_power_w(a, CP, THETA, w))
    assert CFG.optimal_resistance_ohm(6.7) == pytest.approx(r_opt)


def test_limits_short_and_open_circuit():
    w, a = 2 * math.pi * 5.0, 0.02
    assert electrics.voltage_amplitude_v(a, 1e-6, CP, THETA, w) < 1e-9
    v_open = THETA * a / CP  # R -> inf: C_p V = Theta q_c
    assert electrics.voltage_amplitude_v(a, 1e14, CP, THETA, w) == pytest.approx(v_open, rel=1e-9)
    assert electrics.voltage_rms_v(a, 1e14, CP, THETA, w) == pytest.approx(v_open / math.sqrt(2), rel=1e-9)
