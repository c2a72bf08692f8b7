"""UVLM against theory: steady lift slope, Wagner's impulsive start, Theodorsen/Garrick pitching.

Reference values and the full comparison: docs/validation.md. Long sweeps are marked slow.
"""

from __future__ import annotations

import math

import naive
import numpy as np
import pytest

from piezotail_env.fluid.uvlm.cases import impulsive_start, pitching_means, plate, steady_lift_slope
from piezotail_env.fluid.uvlm.theory import (
    garrick_pitching,
    helmbold_lift_slope,
    lifting_line_lift_slope,
    wagner_jones,
)

#: Lifting-surface lift slopes (1/rad) of rectangular flat plates: this UVLM's steady solution
#: extrapolated to an infinitely fine lattice (Richardson, Nx = 8, Ny = 5 AR and 10 AR, both > 10);
#: see docs/validation.md for the cross-checks (Helmbold, lifting line, literature).
LIFT_SLOPE_REFERENCE = {1: 1.465, 2: 2.482, 4: 3.615, 8: 4.585, 20: 5.430}


def _lattice(ar):
    return plate(ar, 8, max(10, int(5 * ar)))


@pytest.mark.parametrize("ar", [1, 2, 4])
def test_steady_lift_slope(ar):
    got = steady_lift_slope(_lattice(ar), wake_chords=40.0)
    assert got == pytest.approx(LIFT_SLOPE_REFERENCE[ar], rel=0.02)


@pytest.mark.slow
@pytest.mark.parametrize("ar", [8, 20])
def test_steady_lift_slope_high_aspect_ratio(ar):
    got = steady_lift_slope(_lattice(ar), wake_chords=100.0)
    assert got == pytest.approx(LIFT_SLOPE_REFERENCE[ar], rel=0.02)


def test_lift_slope_references_agree_with_independent_theories():
    # Helmbold's lifting-surface approximation is good at low AR, Prandtl's lifting line at high AR
    assert LIFT_SLOPE_REFERENCE[1] == pytest.approx(helmbold_lift_slope(1.0), rel=0.02)
    assert LIFT_SLOPE_REFERENCE[20] == pytest.approx(lifting_line_lift_slope(20.0), rel=0.025)
    assert LIFT_SLOPE_REFERENCE[20] < lifting_line_lift_slope(20.0)  # lifting line is an upper bound


def test_paper_lattice_lift_slope_and_core_effect():
    """The paper's 8 x 10 lattice at AR 1 is within 1.5 % of the converged slope; the default core
    (1e-3 c) changes it by < 0.05 %, a 0.03 c core by more than 0.3 %."""
    cfg = plate(1.0, 8, 10)
    ref = steady_lift_slope(cfg, wake_chords=40.0, core_radius=0.0)
    assert ref == pytest.approx(LIFT_SLOPE_REFERENCE[1], rel=0.015)
    default = steady_lift_slope(cfg, wake_chords=40.0)
    big = steady_lift_slope(cfg, wake_chords=40.0, core_radius=0.03)
    assert default == pytest.approx(ref, rel=5e-4)
    assert abs(big / ref - 1.0) > 3e-3


def _wagner_case(ar, ny, n_steps):
    cfg = plate(ar, 8, ny)
    alpha = math.radians(1.0)
    s, cl, _ = impulsive_start(cfg, alpha, n_steps)
    return s, cl / (2.0 * math.pi * alpha)  # lift on the 2D steady value: compare with Phi(s)


def test_impulsive_start_follows_wagner():
    """Large-AR plate started impulsively: lift / (2 pi alpha q S) follows Wagner's function while
    the trailing vortices are still short (s = U t / (c/2) <= 3); it starts near one half."""
    s, ratio = _wagner_case(16.0, 32, 55)
    phi = wagner_jones(s)
    # step 1 holds the added-mass impulse, step 2 BDF2's undershoot after it
    assert ratio[0] > 5.0 and ratio[1] < 0.0
    early = ratio[2]
    assert 0.5 <= early <= 0.6  # "about half the steady value" just after the start
    window = (s >= 0.3) & (s <= 3.0)
    assert np.max(np.abs(ratio[window] - phi[window])) < 0.04
    assert np.all(np.diff(ratio[5:]) > 0)  # monotone rise towards the steady value


@pytest.mark.slow
def test_impulsive_start_reaches_steady_lift():
    cfg = plate(8.0, 8, 16)
    alpha = math.radians(1.0)
    s, cl, _ = impulsive_start(cfg, alpha, 400, dt=2 * cfg.paper_time_step_s)
    steady = steady_lift_slope(cfg, alpha, wake_chords=100.0)
    ratio = cl / (steady * alpha)
    assert ratio[-1] == pytest.approx(1.0, abs=0.02)
    assert ratio[-1] > ratio[len(ratio) // 2] > ratio[5]


#: Garrick's 2D theory vs this UVLM on an AR 8 plate (8 x 16, 64 steps / period, 1 deg): measured
#: ratios in docs/validation.md; the tolerances bound the 3D and discretisation effects there.
GARRICK_CASES = [
    # k, C_T ratio range, C_P ratio range
    (1.0, (0.95, 1.2), (1.0, 1.2)),
    (2.0, (0.9, 1.1), (1.0, 1.2)),
    (4.0, (0.85, 1.05), (1.05, 1.25)),
    (8.0, (0.8, 1.0), (1.1, 1.35)),
]


@pytest.mark.slow
@pytest.mark.parametrize("k, ct_range, cp_range", GARRICK_CASES)
def test_pitching_about_leading_edge_vs_garrick(k, ct_range, cp_range):
    amp = math.radians(1.0)
    r = pitching_means(plate(8.0, 8, 16), k, amp, 64, periods=3, wake_length_chords=3.0)
    g = garrick_pitching(k, a=-1.0)
    ct, cp = r["C_T"] / amp**2 / g["C_T"], r["C_P"] / amp**2 / g["C_P"]
    assert ct_range[0] <= ct <= ct_range[1]
    assert cp_range[0] <= cp <= cp_range[1]
    assert r["C_P_fluid"] == pytest.approx(r["C_P"], rel=1e-9)


def test_pitching_thrust_is_positive_and_quadratic():
    """Quick pitching check at k = 2: thrust > 0, C_T and C_P scale with amplitude^2."""
    cfg = plate(4.0, 8, 12)
    a1 = pitching_means(cfg, 2.0, math.radians(1.0), 48, periods=2, wake_length_chords=2.0)
    a2 = pitching_means(cfg, 2.0, math.radians(2.0), 48, periods=2, wake_length_chords=2.0)
    assert a1["C_T"] > 0 and a1["C_P"] > a1["C_T"] > 0
    assert a2["C_T"] / a1["C_T"] == pytest.approx(4.0, rel=0.02)
    assert a2["C_P"] / a1["C_P"] == pytest.approx(4.0, rel=0.02)
    g = garrick_pitching(2.0)
    assert 0.6 < a1["C_T"] / math.radians(1.0) ** 2 / g["C_T"] < 1.1


def test_mean_thrust_converges_at_second_order_in_dt():
    """AR 1 paper tail at k = 2, 8 deg: BDF2 + half-step shed offset give order ~2 in mean C_T."""
    amp = math.radians(8.0)
    ct = [
        pitching_means(plate(1.0), 2.0, amp, n, periods=3, wake_length_chords=2.0)["C_T"]
        for n in (32, 64, 128)
    ]
    order = math.log2(abs(ct[0] - ct[1]) / abs(ct[1] - ct[2]))
    assert order > 1.6


def test_2d_twin_with_matched_wake_lattice_converges_to_theodorsen():
    """The discretisation itself (lumped vortices at 1/4, collocation at 3/4, midpoint doublet
    rate, BDF2) converges to Theodorsen when the wake lattice continues the bound one
    (U dt = dx, first shed vortex dx/4 behind the trailing edge): this validates the reference
    formulas and the load formula independently of the 3D code."""
    for k in (1.0, 2.0):
        theory = complex(_theodorsen_pitch_lift(k))
        n = 32
        got = naive.lumped_vortex_2d_pitch(
            k, n, int(round(math.pi * n / k)), shed_offset_dx=0.25, wake_chords=30.0
        )
        assert abs(got) == pytest.approx(abs(theory), rel=5e-3)
        assert abs(np.angle(got / theory)) < math.radians(0.5)


def _theodorsen_pitch_lift(k, a=-1.0):
    from piezotail_env.fluid.uvlm.theory import theodorsen

    q = 1 + (0.5 - a) * 1j * k
    return math.pi * (1j * k + a * k * k) + 2 * math.pi * theodorsen(k) * q


@pytest.mark.slow
def test_uvlm_mid_span_strip_matches_2d_twin():
    """The 3D UVLM's mid-span strip of an AR 40 plate reproduces the 2D twin of the same
    discretisation (so the +8-9 % against Theodorsen at fine time steps, docs/validation.md, is
    the discretisation's, not the implementation's)."""

    k, spp = 2.0, 64
    got = _strip_lift(k, wake_length_chords=6.0)
    twin = naive.lumped_vortex_2d_pitch(k, 8, spp, wake_chords=10.0)
    assert abs(got) == pytest.approx(abs(twin), rel=0.015)
    assert abs(np.angle(got / twin)) < math.radians(1.0)
    assert abs(got) > 1.05 * abs(_theodorsen_pitch_lift(k))  # the documented discrepancy


def _strip_lift(k, **kw):
    """Complex sectional lift coefficient per unit pitch of the mid-span strip of an AR 40
    plate (8 x 20) pitching about its leading edge, 64 steps per period."""
    from piezotail_env.fluid.uvlm import UVLMSolver

    amp, spp = math.radians(1.0), 64
    cfg = plate(40.0, 8, 20)
    u, c = cfg.freestream_speed_m_s, cfg.chord_m
    f = cfg.frequency_hz(k)
    om, dt = 2 * math.pi * f, 1.0 / (f * spp)
    s = UVLMSolver(cfg, dt, **kw)
    lift, times = [], []
    for n in range(3 * spp):
        t = (n + 1) * dt
        r = s.step(amp * math.sin(om * t), amp * om * math.cos(om * t))
        lift.append(r.panel_forces_n[:, cfg.n_spanwise // 2, 2].sum())
        times.append(t)
    qs = 0.5 * cfg.fluid_density * u * u * c * cfg.span_m / cfg.n_spanwise
    lift, times = np.array(lift[-spp:]), np.array(times[-spp:])
    return 2 * np.mean(lift * np.exp(-1j * om * times)) / (-1j * amp) / qs


@pytest.mark.slow
@pytest.mark.parametrize("k", [1.0, 2.0])
def test_paper_lattice_sectional_lift_against_theodorsen(k):
    """The paper's 8-panel chord (U dt < dx at these k) overstates Theodorsen's sectional pitch
    lift by 8-9 %, the lattice's measured inconsistency at low k (docs/validation.md)."""
    theory = complex(_theodorsen_pitch_lift(k))
    plain = _strip_lift(k, wake_length_chords=12.0 / k)
    assert 1.06 * abs(theory) < abs(plain) < 1.12 * abs(theory)
