"""Qualitative claims of the paper's section 3, on a reduced sweep (the full one: reproduce)."""

import math

import pytest

import piezotail_env as pt
from piezotail_env.structure.electrics import optimal_resistance_ohm

CFG = pt.TailConfig()


@pytest.fixture(scope="module")
def k_sweep():
    out = {}
    for piezo in (False, True):
        for k in (1.7136, 3.0, 5.2):
            f = CFG.frequency_hz(k)
            out[piezo, k] = pt.simulate(
                CFG.replace(piezo=piezo), f, 8.0, 2e4, cycles=6, fluid="uvlm"
            ).summary()
    return out


def test_thrust_is_positive_and_small_at_low_k(k_sweep):
    for piezo in (False, True):
        ct = k_sweep[piezo, 1.7136]["thrust_coefficient"]
        assert 0.0 < ct < 0.15


def test_piezo_layer_shifts_the_amplitude_resonance_to_higher_k(k_sweep):
    """A/A_inf peaks near k = 2.6-3 for the bare beam and near k = 5.2 for the unimorph (fig. 10)."""
    bare = {k: k_sweep[False, k]["tip_amplitude_ratio"] for k in (1.7136, 3.0, 5.2)}
    uni = {k: k_sweep[True, k]["tip_amplitude_ratio"] for k in (1.7136, 3.0, 5.2)}
    assert bare[3.0] > bare[5.2] and bare[3.0] > bare[1.7136]
    assert uni[5.2] > uni[3.0] > uni[1.7136]
    assert 1.3 < max(bare.values()) < 1.7 and 1.3 < max(uni.values()) < 1.8  # paper: 1.45 and 1.6


def test_piezo_layer_lowers_thrust_at_low_k_raises_it_at_high_k_and_costs_efficiency(k_sweep):
    assert k_sweep[True, 1.7136]["thrust_coefficient"] < k_sweep[False, 1.7136]["thrust_coefficient"]
    assert k_sweep[True, 5.2]["thrust_coefficient"] > 2 * k_sweep[False, 5.2]["thrust_coefficient"]
    assert k_sweep[True, 5.2]["propulsive_efficiency"] < k_sweep[False, 5.2]["propulsive_efficiency"]
    for piezo in (False, True):
        assert 0.15 < k_sweep[piezo, 5.2]["propulsive_efficiency"] < 0.5


def test_simulated_power_follows_eq_29_and_peaks_near_r_opt():
    k = 5.2
    f = CFG.frequency_hz(k)
    r_opt = optimal_resistance_ohm(CFG.capacitance_f, 2 * math.pi * f)
    p = {}
    for fac in (1 / 4, 1.0, 4.0):
        s = pt.simulate(CFG, f, 8.0, r_opt * fac, cycles=8, fluid="uvlm").summary()
        p[fac] = s["harvested_power_w"]
        assert s["harvested_power_w"] == pytest.approx(s["harvested_power_eq29_w"], rel=0.03)
    assert p[1.0] > p[1 / 4] and p[1.0] > p[4.0]
