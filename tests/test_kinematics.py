"""Root pitch kinematics: the paper's sinusoid and the smooth start."""

import math

import numpy as np
import pytest

from piezotail_env.kinematics import HarmonicPitch, PitchController, smooth_ramp


def test_no_ramp_is_the_papers_sinusoid():
    m = HarmonicPitch(math.radians(8.0), 6.7)
    t = np.linspace(0, 1, 101)
    th, thd, thdd = m.evaluate(t)
    w = 2 * math.pi * 6.7
    np.testing.assert_allclose(th, math.radians(8.0) * np.sin(w * t), atol=1e-15)
    np.testing.assert_allclose(thd, math.radians(8.0) * w * np.cos(w * t), atol=1e-12)
    np.testing.assert_allclose(thdd, -(w**2) * th, atol=1e-9)


def test_ramp_derivatives_are_consistent_and_start_from_rest():
    m = HarmonicPitch(0.14, 5.0, ramp_time_s=0.6)
    t = np.linspace(0.0, 1.0, 400001)
    th, thd, thdd = m.evaluate(t)
    np.testing.assert_allclose(np.gradient(th, t)[1:-1], thd[1:-1], atol=1e-6 * np.max(np.abs(thd)))
    np.testing.assert_allclose(np.gradient(thd, t)[1:-1], thdd[1:-1], atol=1e-5 * np.max(np.abs(thdd)))
    assert th[0] == thd[0] == thdd[0] == 0.0
    after = t >= 0.6
    np.testing.assert_allclose(th[after], 0.14 * np.sin(2 * math.pi * 5.0 * t[after]), atol=1e-15)
    # bounded: the ramp never overshoots the amplitude
    assert np.max(np.abs(th)) <= 0.14 + 1e-12


def test_smooth_ramp_is_monotone_and_flat_at_both_ends():
    tau = np.linspace(-0.5, 1.5, 20001)
    s, ds, dds = smooth_ramp(tau)
    assert np.all(np.diff(s) >= 0) and s[0] == 0.0 and s[-1] == 1.0
    ends = (np.abs(tau) < 0.02) | (np.abs(tau - 1) < 0.02)
    assert np.max(np.abs(ds[ends])) < 1e-12 and np.max(np.abs(dds[ends])) < 1e-12
    assert s[np.searchsorted(tau, 0.5)] == pytest.approx(0.5)


def test_controller_changes_command_smoothly_and_phase_continuously():
    from piezotail_env.kinematics import PitchController

    c = PitchController(math.radians(8.0), 4.0)
    t_switch = 0.37
    c_old_theta = c.evaluate(np.array([t_switch]))
    c.command(t_switch, math.radians(11.0), 9.0, transition_s=0.05)
    t = np.linspace(0.0, 1.0, 400001)
    after = t >= t_switch
    th, thd, thdd = c.evaluate(t[after])
    assert th[0] == pytest.approx(float(c_old_theta[0][0]), abs=1e-12)
    np.testing.assert_allclose(np.gradient(th, t[after])[1:-1], thd[1:-1], atol=1e-5 * np.max(np.abs(thd)))
    np.testing.assert_allclose(np.gradient(thd, t[after])[1:-1], thdd[1:-1], atol=1e-4 * np.max(np.abs(thdd)))
    # after the transition: the new sinusoid, and the phase advanced by exactly 2 pi int f
    late = t[after] > t_switch + 0.05
    w = 2 * math.pi * 9.0
    np.testing.assert_allclose(np.max(np.abs(th[late])), math.radians(11.0), rtol=1e-4)
    np.testing.assert_allclose(thdd[late], -(w**2) * th[late], atol=1e-6 * w**2)
    t_end = c.time_to_phase(t_switch, c.phase(t_switch) + 2 * math.pi)
    assert c.phase(t_end) == pytest.approx(c.phase(t_switch) + 2 * math.pi, abs=1e-9)


def test_time_to_phase_inverts_the_phase_during_and_after_transitions():
    """Random commands: phi(time_to_phase(t, target)) = target to round-off, never before t."""
    rng = np.random.default_rng(1)
    for _ in range(300):
        c = PitchController(0.1, rng.uniform(2, 13))
        t = rng.uniform(0, 1)
        c.command(t, 0.1, rng.uniform(2, 13), rng.uniform(0, 0.3) * (rng.uniform() > 0.1))
        t1 = t + rng.uniform(0, 0.3)
        target = float(c.phase(t1)) + 2 * math.pi * rng.uniform(0.0, 2)
        t_hit = c.time_to_phase(t1, target)
        assert t_hit >= t1
        assert float(c.phase(t_hit)) == pytest.approx(target, abs=1e-11)
