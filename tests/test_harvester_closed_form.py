"""The marched FE beam + circuit against the independent closed forms of tests/analytic.py.

analytic.py solves the continuum Euler-Bernoulli harvester under base rotation exactly in x
(Erturk-Inman-type distributed-parameter model); it shares no code with piezotail_env.
"""

import math

import analytic
import numpy as np
import pytest

import piezotail_env as pt
from piezotail_env.structure.beam import build_beam, modal_analysis

CFG = pt.TailConfig()


def exact(cfg: pt.TailConfig, f: float, theta0: float, r: float, a: float = 0.0, b: float = 0.0):
    return analytic.harmonic_response_exact(
        cfg.bending_stiffness_n_m2,
        cfg.mass_per_length_kg_m,
        cfg.chord_m,
        cfg.coupling_n_m_per_v,
        cfg.capacitance_f,
        r,
        2 * math.pi * f,
        theta0,
        x1=cfg.electrode_x1_m,
        x2=cfg.electrode_x2_m,
        a=a,
        b=b,
    )


def steady(cfg: pt.TailConfig, f: float, r: float, theta0_deg: float = 0.5) -> dict:
    ramp = max(4, math.ceil(f))  # ramp over >= 1 s: almost no free vibration is excited
    return pt.simulate(cfg, f, theta0_deg, r, cycles=ramp + 4, ramp_cycles=ramp).summary()


@pytest.mark.parametrize("f", [2.0, 5.0, 10.0, 15.0, 20.0])
@pytest.mark.parametrize("r", [1e2, 1e4, 1e6, 1e8])
def test_harmonic_response_matches_the_distributed_parameter_solution(f, r):
    s = steady(CFG, f, r)
    ref = exact(CFG, f, math.radians(0.5), r)
    assert s["te_slope_amplitude_rad"] == pytest.approx(ref.tip_slope_amp, rel=5e-3)
    assert s["voltage_amplitude_v"] == pytest.approx(ref.voltage_amp, rel=5e-3)
    assert s["harvested_power_w"] == pytest.approx(ref.power_mean_w, rel=1e-2)


@pytest.mark.parametrize("f", [6.7, 13.0])
def test_damped_partial_electrode_response_and_root_power(f):
    cfg = CFG.replace(electrode_start_m=0.0, electrode_end_m=0.06, damping_ratio=0.03)
    a, b = build_beam(cfg).rayleigh
    r = 5e4
    s = pt.simulate(cfg, f, 0.5, r, cycles=40, ramp_cycles=10).summary()
    th0 = math.radians(0.5)
    ref = exact(cfg, f, th0, r, a, b)
    assert s["te_slope_amplitude_rad"] == pytest.approx(ref.tip_slope_amp, rel=5e-3)
    assert s["voltage_amplitude_v"] == pytest.approx(ref.voltage_amp, rel=5e-3)
    p_root = analytic.mean_root_power_w(
        cfg.bending_stiffness_n_m2,
        cfg.mass_per_length_kg_m,
        cfg.chord_m,
        cfg.coupling_n_m_per_v,
        cfg.capacitance_f,
        r,
        2 * math.pi * f,
        th0,
        x1=0.0,
        x2=0.06,
        a=a,
        b=b,
    )
    assert s["root_power_w"] == pytest.approx(p_root, rel=1e-2)


def test_open_circuit_acts_as_a_tip_rotational_spring():
    k_rot = CFG.coupling_n_m_per_v**2 / CFG.capacitance_f
    ref = analytic.spring_tip_frequencies_hz(
        CFG.bending_stiffness_n_m2, CFG.mass_per_length_kg_m, CFG.chord_m, k_rot, 3
    )
    f_open = modal_analysis(CFG, "open").frequencies_hz[:3]
    f_short = modal_analysis(CFG, "short").frequencies_hz[:3]
    np.testing.assert_allclose(f_open, ref, rtol=1e-3)
    shift = f_open - f_short
    ref_short = analytic.spring_tip_frequencies_hz(
        CFG.bending_stiffness_n_m2, CFG.mass_per_length_kg_m, CFG.chord_m, 0.0, 3
    )
    np.testing.assert_allclose(shift, ref - ref_short, rtol=2e-2)
    assert shift[0] == pytest.approx(0.275, abs=0.01)  # Hz, about 0.8 % of the 33.2 Hz mode


def test_open_circuit_resonance_is_seen_by_the_time_march():
    """Near the first resonance, R -> inf stiffens the beam (eq. 25 integrates to a tip spring)."""
    f = 24.0
    s_short = pt.simulate(CFG, f, 0.2, 1e-2, cycles=80, ramp_cycles=40, dt=1 / (f * 192)).summary()
    s_open = pt.simulate(CFG, f, 0.2, 1e12, cycles=80, ramp_cycles=40, dt=1 / (f * 192)).summary()
    for s, r in ((s_short, 1e-2), (s_open, 1e12)):
        ref = exact(CFG, f, math.radians(0.2), r)
        assert s["te_slope_amplitude_rad"] == pytest.approx(ref.tip_slope_amp, rel=1e-2)
    assert s_open["te_slope_amplitude_rad"] < s_short["te_slope_amplitude_rad"]
