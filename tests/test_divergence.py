"""No silent divergence: every fidelity detects a blown-up state (non-finite, a deflection beyond
the chord, or a deflection rate beyond 8 x (U + c |theta_t|)) and raises a
SolverError; the environment turns it into a terminated step with the failure penalty; the
paper's tail never trips the bounds over the environment's action range."""

import math
import subprocess
import sys

import gymnasium as gym
import numpy as np
import pytest

import piezotail_env as pt
from piezotail_env.solvers import DivergenceError, SolverError
from piezotail_env.solvers.base import check_physical

SOFT = pt.TailConfig(substrate_modulus_pa=1e7, piezo=False)


def test_the_bounds_flag_the_first_bad_step():
    q = np.zeros((5, 4))
    v = np.zeros((5, 4))
    q[3, 2] = 0.2  # deflection 2.2 chords of a 9 cm tail at step 3
    with pytest.raises(DivergenceError, match="deflection") as info:
        check_physical(q, v, np.zeros((5, 2)), 0.09, 2.0, 10, 0.0, 1e-3)
    assert info.value.step_index == 13
    q[3, 2] = 0.0
    v[1, 0] = 8.0 * 2.0 * 1.01  # just beyond MAX_RATE_FACTOR x the speed scale
    with pytest.raises(DivergenceError, match="rate") as info:
        check_physical(q, v, np.zeros((5, 2)), 0.09, 2.0, 0, 0.0, 1e-3)
    assert info.value.step_index == 1
    recs = np.zeros((5, 2))
    recs[0, 1] = math.inf
    with pytest.raises(DivergenceError, match="non-finite"):
        check_physical(np.zeros((5, 4)), np.zeros((5, 4)), recs, 0.09, 2.0, 0, 0.0, 1e-3)
    check_physical(np.full((5, 4), 0.05), np.full((5, 4), 15.0), np.ones((5, 2)), 0.09, 2.0, 0, 0.0, 1e-3)


@pytest.mark.parametrize("fidelity", ["fast", "accurate", "medium"])
def test_a_soft_tail_raises_instead_of_returning_absurd_loads(fidelity):
    """E = 1e7 Pa: the linear model used to report -1.7e142 N of thrust."""
    with pytest.raises(SolverError):
        pt.simulate(SOFT, 2.0, cycles=20, fluid="uvlm", fidelity=fidelity)


def test_cli_reports_a_solver_failure_and_exits_nonzero():
    res = subprocess.run(
        [sys.executable, "-m", "piezotail_env", "simulate", "--frequency", "2", "--ei", "1e-5", "--fidelity",
         "fast", "--cycles", "20"], capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    assert res.returncode == 1
    assert "solver failed" in res.stderr and "Traceback" not in res.stderr


def test_env_on_a_soft_tail_terminates_with_the_penalty_and_bounded_rewards():
    # the bare substrate at 1e8 Pa (1/145 of Table 1's) is unstable at the larger commands; the
    # 1e9 Pa tail of the issue diverged only through the trapezoidal rule's undamped high modes and
    # now runs (numerical damping, docs/model.md "Time integration")
    env = gym.make("PiezoTail-v0", config={"substrate_modulus_pa": 1e8, "piezo": False}, failure_penalty=10.0)
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    rewards, failures = [], 0
    for _ in range(100):
        _, r, term, trunc, info = env.step(rng.uniform(-1, 1, 3).astype(np.float32))
        rewards.append(r)
        if term:
            assert info["solver_failed"] and r == -10.0
            failures += 1
        if term or trunc:
            env.reset()
    assert failures > 0
    assert max(rewards) < 1000.0  # was 4e6 with the observations pinned at +-10 (measured 77-270)


def _random_episode_steps(n_steps, seed):
    env = gym.make("PiezoTail-v0")
    rng = np.random.default_rng(seed)
    env.reset(seed=seed)
    worst = -math.inf
    for i in range(n_steps):
        if i % 7 == 0:  # the corners: 12 deg at 13 Hz, and abrupt switches of R across its range
            a = np.array([1.0, 1.0, rng.choice([-1.0, 1.0])], dtype=np.float32)
        else:
            a = rng.uniform(-1, 1, 3).astype(np.float32)
        _, r, term, trunc, info = env.step(a)
        assert not info["solver_failed"], info.get("failure_reason")
        worst = max(worst, abs(r))
        if term or trunc:
            env.reset()
    return worst


def test_paper_tail_never_trips_the_bounds_over_ten_thousand_random_steps():
    assert _random_episode_steps(10_000, seed=11) < 100.0
