"""Runs that would need absurd memory or time are refused before any work, naming the cause."""

import pytest

import piezotail_env as pt
from piezotail_env.fluid.uvlm.solver import MAX_WAKE_ROWS, UVLMSolver
from piezotail_env.simulate import MAX_FREQUENCY_HZ, MAX_STEPS


def test_simulate_refuses_more_than_max_steps():
    with pytest.raises(ValueError, match=f"more than {MAX_STEPS:,}"):
        pt.simulate(pt.TailConfig(), 1e-6, cycles=5)


@pytest.mark.parametrize("fidelity", ["fast", "accurate", "reference"])
def test_a_wake_longer_than_max_wake_rows_is_refused(fidelity):
    cfg = pt.TailConfig(freestream_speed_m_s=0.001)  # 3 chords of wake at 1 mm/s and T/96 at 20 Hz
    with pytest.raises(ValueError, match=f"more than {MAX_WAKE_ROWS:,}"):
        pt.simulate(cfg, 20.0, cycles=2, fluid="uvlm", fidelity=fidelity)


def test_the_default_runs_are_far_below_the_limits():
    cfg = pt.TailConfig()
    dt = pt.default_time_step(cfg, MAX_FREQUENCY_HZ)
    assert UVLMSolver(cfg, dt).wake_capacity < MAX_WAKE_ROWS / 10
