"""No silent divergence: every fidelity detects a blown-up state (non-finite, a deflection beyond
the chord, or a deflection rate beyond 8 x (U + c |theta_t|)) and a bounded but unphysical one (a
discrete energy budget that misses by more than 5 % destroyed or 50 % created of the work through
24 steps) and raises a SolverError; the environment turns it into a terminated step with the
failure penalty; the paper's tail never trips the bounds over the environment's action range."""

import math
import subprocess
import sys

import gymnasium as gym
import numpy as np
import pytest

import piezotail_env as pt
from piezotail_env.kinematics import HarmonicPitch
from piezotail_env.solvers import DivergenceError, SolverError, make_solver
from piezotail_env.solvers.base import ENERGY_WINDOW_STEPS, EnergyAudit, Trajectory, check_physical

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


def _random_episode_steps(n_steps, seed, **env_kwargs):
    env = gym.make("PiezoTail-v0", **env_kwargs)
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


def test_paper_tail_never_trips_the_bounds_over_two_thousand_random_steps():
    """The default (accurate) env; 10,000 steps on it and on the linear model in the slow suite."""
    assert _random_episode_steps(2_000, seed=11) < 100.0


@pytest.mark.slow
@pytest.mark.parametrize("fidelity", ["accurate", "fast"])
def test_paper_tail_never_trips_the_bounds_over_ten_thousand_random_steps(fidelity):
    assert _random_episode_steps(10_000, seed=11, fidelity=fidelity) < 100.0


def _rigid_spin(n, dt, fluid_power_w):
    """A rigid tail spun up by its root torque tau = I_0 theta_tt (theta_t = t, theta_tt = 1),
    with a given fluid power."""
    beam = make_solver("fast", pt.TailConfig(rigid=True), dt, 1e4).beam
    tr = Trajectory.empty(n, 0)
    t = dt * np.arange(1, n + 1)
    tr.root_torque[:] = beam.rotary_inertia
    tr.fluid_power[:] = fluid_power_w
    return beam, tr, t


def test_energy_audit_closes_an_exact_budget_and_flags_energy_from_nowhere():
    """The root's work I_0 theta_t theta_tt is the change of 1/2 I_0 theta_t^2: no defect. Work taken
    by a fluid that the tail's energy does not lose is energy created; work given by a fluid that
    the tail does not gain, energy destroyed; both raise at the end of the window."""
    cfg = pt.TailConfig(rigid=True)
    dt = 1e-3
    beam, tr, t = _rigid_spin(3 * ENERGY_WINDOW_STEPS, dt, 0.0)
    audit = EnergyAudit(beam, cfg)
    audit.update(tr, t, 1e4, 1, 0.0, dt)
    assert max(abs(x) for x in audit.extremes) < 1e-12
    scale = audit.power_scale_w
    for power, what in ((10.0 * scale, "created"), (-scale, "destroyed")):
        beam, tr, t = _rigid_spin(3 * ENERGY_WINDOW_STEPS, dt, power)
        audit = EnergyAudit(beam, cfg)
        with pytest.raises(DivergenceError, match=f"energy {what}") as info:
            audit.update(tr, t, 1e4, 1, 0.0, dt)
        assert info.value.step_index == ENERGY_WINDOW_STEPS + 1  # the first window ends there
    # the windows run across calls: 10 + 14 steps close one window
    beam, tr, t = _rigid_spin(30, dt, 10.0 * scale)
    audit = EnergyAudit(beam, cfg)
    part = Trajectory(**{k: val[:11] for k, val in vars(tr).items()})
    audit.update(part, t[:11], 1e4, 1, 0.0, dt)
    rest = Trajectory(**{k: val[11:] for k, val in vars(tr).items()})
    with pytest.raises(DivergenceError, match="energy created") as info:
        audit.update(rest, t[11:], 1e4, 12, 11 * dt, dt)
    assert info.value.step_index == ENERGY_WINDOW_STEPS + 1


@pytest.mark.parametrize("fidelity", ["fast", "accurate", "medium", "reference"])
def test_energy_budget_closes_on_every_fidelity(fidelity):
    """Unimorph, 12 deg, k = 11, 48 steps per cycle, 3 cycles from rest: every window's budget
    within 2 % of its work (measured <= 0.6 %; the bounds are 5 % and 50 %)."""
    cfg = pt.TailConfig()
    f = cfg.frequency_hz(11.0)
    dt = 1.0 / (48 * f)
    s = make_solver(fidelity, cfg, dt, 2e4, fluid="uvlm")
    th, thd, thdd = HarmonicPitch(math.radians(12.0), f, ramp_time_s=1.0 / f).evaluate(dt * np.arange(145))
    s.reset(thdd[0])
    s.advance(th[1:], thd[1:], thdd[1:])
    lo, hi = s.energy_audit.extremes
    assert -0.02 < lo <= hi < 0.02


def test_a_load_switch_far_below_the_circuit_time_constant_keeps_the_budget():
    """15.7 MOhm -> 100 Ohm (R C_p = 64 us against dt = 1.6 ms): the trapezoidal circuit recursion
    rings at the Nyquist frequency; its dissipation is the mid-step voltage's, which the audit uses
    (with V^2 / R at the levels this window missed by 74 % "created" on a random env episode)."""
    cfg = pt.TailConfig()
    dt = 1.0 / (13.0 * 48)
    s = make_solver("fast", cfg, dt, 1.57e7, fluid="uvlm")
    n = 368
    th, thd, thdd = HarmonicPitch(math.radians(9.0), 4.35, ramp_time_s=0.23).evaluate(
        dt * np.arange(2 * n + 1)
    )
    s.reset(thdd[0])
    s.advance(th[1 : n + 1], thd[1 : n + 1], thdd[1 : n + 1])
    s.set_load_resistance(100.0)
    tr = s.advance(th[n + 1 :], thd[n + 1 :], thdd[n + 1 :])
    assert abs(tr.voltage[1]) > 2.0 and tr.voltage[1] * tr.voltage[2] < 0.0  # the ringing is there
    assert max(abs(x) for x in s.energy_audit.extremes) < 0.02


def _spurious_mode_case(fidelity, cycles):
    cfg = pt.TailConfig(piezo=False)
    f = cfg.frequency_hz(11.0)
    return pt.simulate(cfg, f, 8.0, 2e4, cycles=cycles, fluid="uvlm", fidelity=fidelity, dt=1.0 / (384 * f))


def test_the_spurious_mode_below_the_smallest_time_step_raises_instead_of_a_20_newton_thrust():
    """Bare tail, k = 11, dt = T/384 = 0.2 ms: a mode the fluid coupling feeds grows from cycle 8 to a
    bounded 20-40 N thrust (0.085 N converged) that every state bound passes; the numerical damping
    then destroys the power the fluid gives (the fluid power turns to -44 W against 0.2 W put in at
    the root). The energy audit raises at cycle 9.5, while the cycle's thrust is within 5 %."""
    with pytest.raises(DivergenceError, match="energy budget") as info:
        _spurious_mode_case("accurate", 16)
    assert 8 * 384 < info.value.step_index < 11 * 384


@pytest.mark.slow
def test_the_reference_has_no_spurious_mode_at_that_step():
    """The mode is the accurate fidelity's (its one lattice per step): the reference runs the same
    16 periods steadily (cycle-mean thrust 0.0852 N, periodic to 1e-4 over the last 8 periods)."""
    res = _spurious_mode_case("reference", 16)
    means = res.thrust[1:].reshape(16, -1).mean(axis=1)  # row 0 is the level at rest
    assert means[-1] == pytest.approx(0.0852, rel=2e-3)
    assert np.ptp(means[8:]) < 1e-4 * abs(means[-1])
