"""The tasks' own state and rewards: the tag's energy store (bookkeeping, flat penalty, its
observation) and the order in which the environment advances a task's schedule."""

import gymnasium as gym
import numpy as np
import pytest
from schedules import held_levels

from piezotail_env.tasks import RewardScales, TagTask, make_task

SCALES = RewardScales(thrust_n=0.44, power_w=0.145, harvest_w=1e-2)


def _stats(harvest_w, duration_s, thrust_n=0.1, input_w=0.1):
    return {"harvested_power_w": harvest_w, "duration_s": duration_s, "thrust_n": thrust_n,
            "input_power_w": input_w}  # fmt: skip


def test_the_store_integrates_harvest_minus_load_within_its_capacity():
    """E += (P_h - P_s) dt, clipped to [0, E_max]; the part of the load a flat store cannot cover
    is the uncovered fraction, and the penalty is flat_weight times it."""
    task = make_task("tag", store_capacity_j=0.02, sensor_load_range_w=(0.01, 0.011), flat_weight=2.0)
    task.reset(np.random.default_rng(0))
    e0, load = task.energy_j, task.load_w
    r, terms = task.reward(_stats(0.03, 0.1), 0.0, SCALES)  # charging
    assert task.energy_j == pytest.approx(min(e0 + (0.03 - load) * 0.1, 0.02), rel=1e-12)
    assert terms["flat"] == 0.0
    assert r == pytest.approx(terms["thrust"] + terms["effort"])
    task.energy_j = 0.0005
    r, terms = task.reward(_stats(0.0, 0.1), 0.0, SCALES)  # 1 mJ needed, 0.5 mJ stored
    assert task.energy_j == 0.0
    assert task.info()["uncovered_energy_j"] == pytest.approx(load * 0.1 - 0.0005, rel=1e-12)
    assert terms["flat"] == pytest.approx(-2.0 * (load * 0.1 - 0.0005) / (load * 0.1), rel=1e-12)
    task.energy_j = 0.0199
    task.reward(_stats(1.0, 0.1), 0.0, SCALES)  # far more than the capacity: the rest is lost
    assert task.energy_j == 0.02 and task.state_of_charge() == 1.0 and task.observation() == 1.0


def test_the_load_is_held_in_segments_and_drawn_from_its_range():
    task = make_task("tag", sensor_load_range_w=(0.005, 0.03), demand_segment_steps=(3, 5))
    loads, runs = held_levels(task, lambda: task.load_w)
    assert loads.min() >= 0.005 and loads.max() <= 0.03
    assert runs.min() >= 3 and runs.max() <= 5


@pytest.mark.parametrize(
    "kwargs, name",
    [({"store_capacity_j": 0.0}, "store_capacity_j"), ({"store_capacity_j": np.inf}, "store_capacity_j"),
     ({"sensor_load_range_w": (0.0, 0.01)}, "sensor_load_range_w"),
     ({"sensor_load_range_w": (0.02, 0.01)}, "sensor_load_range_w"), ({"flat_weight": -1.0}, "flat_weight")],
)  # fmt: skip
def test_bad_tag_settings_name_the_parameter(kwargs, name):
    with pytest.raises(ValueError, match=name):
        TagTask(**kwargs)
    with pytest.raises(ValueError, match=name):
        gym.make("PiezoTail-v0", task="tag", **kwargs)


SMALL = {"config": {"n_chordwise": 4, "n_spanwise": 4, "n_elements": 4}, "steps_per_cycle": 16,
         "spin_up_cycles": 0.5}  # fmt: skip


def test_the_env_observes_the_state_of_charge_and_charges_the_load_of_the_step_taken():
    """Observation 12 is 2 E / E_max - 1 after the step; the store is charged with the step's
    harvest against the load in effect during the step (the schedule moves on after the reward)."""
    env = gym.make("PiezoTail-v0", task="tag", **SMALL)
    obs, info = env.reset(seed=3)
    assert obs[12] == pytest.approx(2.0 * info["state_of_charge"] - 1.0, abs=1e-6)
    task = env.unwrapped.task
    for _ in range(5):
        e0, load = task.energy_j, task.load_w
        obs, _, _, _, info = env.step(env.action_space.sample())
        assert info["sensor_load_w"] == load
        duration = env.unwrapped.last_statistics["duration_s"]
        expected = min(max(e0 + (info["harvested_power_w"] - load) * duration, 0.0), task.store_capacity_j)
        assert info["stored_energy_j"] == pytest.approx(expected, rel=1e-9, abs=1e-15)
        assert obs[12] == pytest.approx(2.0 * info["state_of_charge"] - 1.0, abs=1e-6)


def test_the_tag_store_is_reproducible_from_the_seed():
    runs = []
    for _ in range(2):
        env = gym.make("PiezoTail-v0", task="tag", **SMALL)
        env.reset(seed=7)
        env.action_space.seed(7)
        runs.append([env.step(env.action_space.sample())[4]["stored_energy_j"] for _ in range(4)])
    assert runs[0] == runs[1]


def test_a_harvesting_gait_charges_the_store_that_an_efficient_gait_drains():
    """The state decides the gait (accurate fidelity, paper's tail): against a 20 mW load, 12 deg at
    13 Hz and R_opt harvests ~50 mW and charges the store, 4 deg at 7 Hz (the efficient gait,
    T/T_ref - 0.2 P_in/P_ref = +0.14 against -0.47) harvests ~4 mW and drains it."""
    soc = {}
    for name, (amp, f) in {"harvesting": (12.0, 13.0), "efficient": (4.0, 7.0)}.items():
        env = gym.make("PiezoTail-v0", task="tag", sensor_load_range_w=(0.02, 0.0201), spin_up_cycles=1.0)
        base = env.unwrapped
        start = base.command_to_action(amp, f, base.base_config.optimal_resistance_ohm(f))
        env.reset(seed=0, options={"initial_action": start})
        s0 = base.task.state_of_charge()
        rewards = []
        for _ in range(3):
            _, r, _, _, info = env.step(start)
            rewards.append(info["reward_thrust"] + info["reward_effort"])
        soc[name] = (base.task.state_of_charge() - s0, float(np.mean(rewards)))
    assert soc["harvesting"][0] > 0.0 > soc["efficient"][0]
    assert soc["efficient"][1] > soc["harvesting"][1] + 0.3


def test_the_tradeoff_prices_the_harvest_at_a_level_held_in_segments():
    """lambda = harvest_weight x price, the price drawn from its range and held 3-5 steps; the
    reward is T/T_ref + lambda P_h/P_h_ref - effort_weight P_in/P_ref and observation 12 is lambda."""
    task = make_task(
        "tradeoff", harvest_weight=2.0, harvest_price_range=(0.1, 0.2), demand_segment_steps=(3, 5)
    )
    task.reset(np.random.default_rng(3))
    rng = np.random.default_rng(4)
    prices = []
    for _ in range(200):
        lam = task.observation()
        r, terms = task.reward(_stats(0.02, 0.1, thrust_n=0.22, input_w=0.029), 0.0, SCALES)
        assert terms["harvest"] == pytest.approx(lam * 0.02 / 1e-2, rel=1e-12)
        assert r == pytest.approx(0.5 + lam * 2.0 - 0.2 * 0.2, rel=1e-12)
        assert task.info() == {"harvest_price": lam}
        prices.append(lam / 2.0)
        task.after_step(rng)
    prices = np.array(prices)
    assert prices.min() >= 0.1 and prices.max() <= 0.2
    runs = np.diff(np.flatnonzero(np.diff(prices) != 0.0))
    assert runs.min() >= 3 and runs.max() <= 5


def test_a_fixed_price_gives_the_stationary_tradeoff():
    task = make_task("tradeoff", harvest_price_range=(1.0, 1.0))
    task.reset(np.random.default_rng(0))
    for _ in range(20):
        task.after_step(np.random.default_rng(1))
        assert task.observation() == 1.0


@pytest.mark.parametrize("bad", [(0.3, 0.1), (-0.1, 0.2), (0.0, np.inf), (0.1,)])
def test_a_bad_price_range_names_the_parameter(bad):
    with pytest.raises(ValueError, match="harvest_price_range"):
        make_task("tradeoff", harvest_price_range=bad)
    with pytest.raises(ValueError, match="harvest_price_range"):
        gym.make("PiezoTail-v0", harvest_price_range=bad)


def test_every_task_has_a_role_and_the_env_default_is_thrust_tracking():
    from piezotail_env.tasks import BENCHMARK_TASKS, DEFAULT_TASK, TASK_ROLES, TASKS

    assert all(make_task(name).role in TASK_ROLES for name in TASKS)
    assert set(BENCHMARK_TASKS) == {n for n in TASKS if make_task(n).role == "benchmark"}
    assert DEFAULT_TASK == "thrust_tracking"
    env = gym.make("PiezoTail-v0", fidelity="fast")
    try:
        assert env.unwrapped.task.name == DEFAULT_TASK
    finally:
        env.close()


def test_a_task_without_a_role_is_refused():
    from piezotail_env.tasks import Task, register_task

    class Unsorted(Task):
        name = "unsorted"

    with pytest.raises(ValueError, match="role must be one of"):
        register_task(Unsorted)
