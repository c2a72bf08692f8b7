"""The hand-written rules: what they command from what they observe, and that they run."""

import json

import gymnasium as gym
import numpy as np
import pytest

import piezotail_env.tasks
from agents.rules import (
    RULES,
    THRUST_13HZ_1DEG_N,
    THRUST_13HZ_N,
    PriceRule,
    TagRule,
    TrackingRule,
    amplitude_for_thrust,
    rule_for,
    rule_settings,
)

SMALL = {"config": {"n_chordwise": 4, "n_spanwise": 4, "n_elements": 4}, "steps_per_cycle": 16,
         "spin_up_cycles": 0.5}  # fmt: skip


def _obs(thrust_c=0.0, task_obs=0.0):
    obs = np.zeros(14, dtype=np.float32)
    obs[5], obs[12] = thrust_c, task_obs
    return obs


def test_the_tracking_rule_commands_the_steady_maps_amplitude_for_the_demand_at_13_hz_and_r_opt():
    env = gym.make("PiezoTail-v0", task="thrust_tracking", **SMALL)
    base = env.unwrapped
    rule = TrackingRule(env)
    for demand_c, observed in ((0.5, 0.2), (0.5, 0.9), (0.1, 0.1)):  # the observed thrust does not matter
        target = amplitude_for_thrust(demand_c * base.thrust_reference_n, THRUST_13HZ_1DEG_N)
        obs = _obs(thrust_c=observed, task_obs=demand_c)
        obs[:3] = base.command_to_action(target, 13.0, 1e4)  # already there: no lead
        amp, f, r = base.action_to_command(rule.predict(obs))
        assert amp == pytest.approx(target, rel=1e-5)
        assert f == pytest.approx(13.0, rel=1e-5)
        assert r == pytest.approx(base.base_config.optimal_resistance_ohm(13.0), rel=1e-4)
    # the map inverts the thrust tables it states, and holds at their ends
    for table in (THRUST_13HZ_N, THRUST_13HZ_1DEG_N):
        for amp, thrust in table:
            assert amplitude_for_thrust(thrust, table) == pytest.approx(amp, rel=1e-12)
        assert amplitude_for_thrust(10.0, table) == table[-1][0]
    # the 1 deg table is the 2 deg one, refined: the same thrust at the even amplitudes to 1 %
    fine = dict(THRUST_13HZ_1DEG_N)
    for amp, thrust in THRUST_13HZ_N:
        assert fine[amp] == pytest.approx(thrust, rel=0.01)


def test_the_tracking_rule_leads_the_transition_to_a_new_target_by_its_gain():
    env = gym.make("PiezoTail-v0", task="thrust_tracking", **SMALL)
    base = env.unwrapped
    target = amplitude_for_thrust(0.5 * base.thrust_reference_n, THRUST_13HZ_1DEG_N)
    for lead, previous in ((0.65, 4.0), (0.65, 9.0), (0.3, 6.0), (0.0, 3.0)):
        obs = _obs(task_obs=0.5)
        obs[:3] = base.command_to_action(previous, 13.0, 1e4)
        amp = base.action_to_command(TrackingRule(env, lead=lead).predict(obs))[0]
        assert amp == pytest.approx(target + lead * (target - previous), rel=1e-5)
    obs = _obs(task_obs=2.0)  # a demand beyond the table, from the bottom of the range: held at 12 deg
    obs[:3] = base.command_to_action(2.0, 13.0, 1e4)
    assert base.action_to_command(TrackingRule(env).predict(obs))[0] == pytest.approx(12.0, rel=1e-5)
    with pytest.raises(ValueError, match="lead"):
        TrackingRule(env, lead=-0.1)
    with pytest.raises(ValueError, match="gain_deg"):
        TrackingRule(env, gain_deg=-1.0)


def test_the_tracking_rules_table_is_the_envs_steady_thrust_at_13_hz():
    # the table's source: the default env's steady cycles at 13 Hz and R_opt (the last 2 of 8 averaged)
    env = gym.make("PiezoTail-v0", task="thrust_tracking").unwrapped
    table = dict(THRUST_13HZ_1DEG_N)
    for amp in (5.0, 9.0):
        env.reset(seed=0)
        r_opt = env.base_config.optimal_resistance_ohm(13.0)
        thrust = []
        for _ in range(8):
            env.step(env.command_to_action(amp, 13.0, r_opt))
            thrust.append(env.last_statistics["thrust_n"])
        assert np.mean(thrust[-2:]) == pytest.approx(table[amp], rel=2e-3)


def test_the_tracking_rule_with_a_gain_integrates_the_thrust_error():
    env = gym.make("PiezoTail-v0", task="thrust_tracking", **SMALL)
    base = env.unwrapped
    rule = TrackingRule(env, gain_deg=8.0, feedforward=False, lead=0.0)  # integral control alone
    amp0 = 0.5 * sum(base.amplitude_range_deg)
    a = rule.predict(_obs(thrust_c=0.2, task_obs=0.5))  # 0.3 too little thrust: + 2.4 deg
    assert base.action_to_command(a)[0] == pytest.approx(amp0 + 8.0 * 0.3, rel=1e-5)
    for _ in range(50):  # far too much thrust: held at the range's bottom
        a = rule.predict(_obs(thrust_c=5.0, task_obs=0.1))
    assert base.action_to_command(a)[0] == pytest.approx(base.amplitude_range_deg[0], rel=1e-5)
    rule.reset(1)
    first = base.action_to_command(rule.predict(_obs(thrust_c=0.5, task_obs=0.5)))[0]
    assert first == pytest.approx(amp0, rel=1e-5)
    with_map = TrackingRule(env, gain_deg=8.0, lead=0.0)  # the map plus the integral
    ff = amplitude_for_thrust(0.5 * base.thrust_reference_n, THRUST_13HZ_1DEG_N)
    a = with_map.predict(_obs(thrust_c=0.2, task_obs=0.5))
    assert base.action_to_command(a)[0] == pytest.approx(ff + 8.0 * 0.3, rel=1e-5)


def test_the_tag_rule_swims_efficiently_when_full_and_harvests_harder_as_the_store_empties():
    env = gym.make("PiezoTail-v0", task="tag", **SMALL)
    base = env.unwrapped
    rule = TagRule(env)
    amp, f, _ = base.action_to_command(rule.predict(_obs(task_obs=0.9)))  # SoC 0.95
    assert (amp, f) == pytest.approx((4.0, 7.0), rel=1e-5)
    gaits = [base.action_to_command(rule.predict(_obs(task_obs=2 * soc - 1)))[:2] for soc in (0.85, 0.3)]
    assert gaits == [pytest.approx((6.0, 13.0), rel=1e-5)] * 2  # the harvest's knee, until the store runs low
    amps = [base.action_to_command(rule.predict(_obs(task_obs=2 * soc - 1)))[0] for soc in (0.29, 0.15, 0.0)]
    assert 6.0 < amps[0] < amps[1] < amps[2] == pytest.approx(10.0, rel=1e-5)
    assert base.action_to_command(rule.predict(_obs(task_obs=-1.0)))[1] == pytest.approx(13.0, rel=1e-5)
    with pytest.raises(ValueError, match="soc_full"):
        TagRule(env, soc_full=0.0)
    with pytest.raises(ValueError, match="soc_low"):
        TagRule(env, soc_low=0.95)


def test_the_price_rule_swims_efficiently_at_no_price_and_harvests_harder_as_it_rises():
    env = gym.make("PiezoTail-v0", task="tradeoff", **SMALL)
    base = env.unwrapped
    rule = PriceRule(env)
    amp, f, _ = base.action_to_command(rule.predict(_obs(task_obs=0.0)))
    assert (amp, f) == pytest.approx((10.0, 4.0), rel=1e-5)
    # the landscape's steps 6 -> 8 -> 10 -> 12 deg at 13 Hz (docs/tasks.md)
    for price, want in ((0.04, 6.0), (0.12, 8.0), (0.2, 10.0), (0.3, 12.0), (5.0, 12.0)):
        amp, f, r = base.action_to_command(rule.predict(_obs(task_obs=price)))
        assert (amp, f) == pytest.approx((want, 13.0), rel=1e-5)
        assert r == pytest.approx(base.base_config.optimal_resistance_ohm(13.0), rel=1e-4)


def test_every_task_has_a_rule_that_runs_an_episode():
    for task in RULES:
        env = gym.make("PiezoTail-v0", task=task, max_episode_steps=3, **SMALL)
        rule = rule_for(env)
        obs, _ = env.reset(seed=0)
        for _ in range(3):
            obs, r, term, trunc, info = env.step(rule.predict(obs))
            assert np.isfinite(r) and not info["solver_failed"]
    assert set(RULES) == set(piezotail_env.tasks.TASKS)


@pytest.mark.parametrize("task", sorted(RULES))
def test_a_rules_settings_are_its_defaults_and_rebuild_it(task):
    env = gym.make("PiezoTail-v0", task=task, **SMALL)
    settings = rule_for(env).settings()
    assert settings == rule_settings(task)  # the defaults, read without an env
    stored = json.loads(json.dumps(settings))  # as run_config.json keeps them
    assert rule_for(env, stored).settings() == settings


def test_rule_settings_of_another_rule_or_with_bad_parameters_are_refused():
    env = gym.make("PiezoTail-v0", task="thrust_tracking", **SMALL)
    with pytest.raises(ValueError, match="TrackingRule"):
        rule_for(env, {"rule": "TagRule", "soc_full": 0.9, "soc_low": 0.3})
    with pytest.raises(ValueError, match="do not fit TrackingRule"):
        rule_for(env, {"rule": "TrackingRule", "gains": 1.0})
    with pytest.raises(ValueError, match="lead must be in"):
        rule_for(env, {"rule": "TrackingRule", "lead": 5.0})
    with pytest.raises(ValueError, match="no hand-written rule"):
        rule_settings("nonexistent")
