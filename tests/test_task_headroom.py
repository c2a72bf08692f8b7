"""benchmarks/task_headroom.py: the tag oracle's dynamic programme finds the best gait sequence of a
known load schedule (checked against enumerating every sequence), and the optimum is never below the
rules on the surrogate."""

import importlib.util
import itertools
from pathlib import Path

import numpy as np
import pytest

from piezotail_env.tasks import TagTask

ROOT = Path(__file__).resolve().parents[1]
_spec = importlib.util.spec_from_file_location("task_headroom", ROOT / "benchmarks" / "task_headroom.py")
th = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(th)

#: three gaits: the efficient swim (little harvest), a middle one, the harvesting one (W, N, Hz)
GAITS = {
    "pitch_amplitude_deg": np.array([4.0, 8.0, 12.0]),
    "frequency_hz": np.array([7.0, 13.0, 13.0]),
    "thrust_n": np.array([0.10, 0.39, 0.75]),
    "input_power_w": np.array([0.12, 0.60, 1.60]),
    "harvested_power_w": np.array([0.004, 0.025, 0.051]),
}


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_the_tag_oracle_equals_the_best_of_every_gait_sequence(seed):
    rng = np.random.default_rng(seed)
    task, s = TagTask(), th.scales()
    loads = rng.uniform(0.005, 0.03, 5)
    e0 = float(rng.uniform(0.0, 0.3)) * task.store_capacity_j  # a low store: the flat penalty matters
    oracle = th.TagOracle(loads, GAITS, task, s)
    planned = th.replay_tag(e0, loads, GAITS, s, oracle.gait)
    best = max(th.replay_tag(e0, loads, GAITS, s, lambda n, t, seq=seq: seq[n])
               for seq in itertools.product(range(3), repeat=len(loads)))  # fmt: skip
    assert planned == pytest.approx(best, abs=2e-3)  # the 801-level energy grid's interpolation
    assert planned <= best + 1e-12


def test_on_the_surrogate_the_optima_are_never_below_the_rules():
    gaits, s = th.load_gaits(ROOT / "docs" / "data" / "tag_landscape.csv"), th.scales()
    for res in (th.tradeoff_episodes(gaits, 3, s), th.tag_episodes(gaits, 2, s, 101, 5)):
        assert np.all(res["optimal"] >= res["rule"] - 1e-9)
        assert np.all(res["optimal"] >= res["best constant"] - 1e-9)


def test_knowing_the_current_load_is_knowing_them_all_when_the_load_never_changes():
    """With a single load level the future loads are the current one: the load-aware policy's
    dynamic programme (over the load process) finds the clairvoyant oracle's return."""
    task, s = TagTask(sensor_load_range_w=(0.02, 0.02 + 1e-9)), th.scales()
    loads = np.full(6, 0.02)
    aware = th.TagLoadAware(GAITS, task, s, steps=loads.size, energy_levels=801, load_levels=2)
    oracle = th.TagOracle(loads, GAITS, task, s)
    for e0 in (0.05, 0.4, 0.9):
        e0 *= task.store_capacity_j
        planned = th.replay_tag(e0, loads, GAITS, s, oracle.gait)
        ages = np.arange(1, loads.size + 1)
        causal = th.replay_tag(e0, loads, GAITS, s, lambda n, t, a=ages: aware.gait(n, t, a[n]))
        assert causal == pytest.approx(planned, abs=2e-3)


def test_on_the_surrogate_the_load_aware_policy_lies_between_the_rule_and_the_oracle():
    gaits, s = th.load_gaits(ROOT / "docs" / "data" / "tag_landscape.csv"), th.scales()
    res = th.tag_episodes(gaits, 2, s, 101, 5)
    assert np.all(res["load aware"] <= res["optimal"] + 5e-2)  # the energy grids differ
    assert np.all(res["load aware"] >= res["rule"])


def test_the_state_of_charge_table_is_a_local_optimum_no_single_bin_can_improve():
    task, s = TagTask(), th.scales()
    rng = np.random.default_rng(7)
    episodes = [(float(rng.uniform(0.1, 0.9)) * task.store_capacity_j, rng.uniform(0.002, 0.04, 12))
                for _ in range(4)]  # fmt: skip
    table = th.best_soc_table(episodes, GAITS, s, bins=4, sweeps=50)

    def score(t):
        return np.mean([th.replay_tag(e0, loads, GAITS, s, th.table_policy(t)) for e0, loads in episodes])

    best = score(table)
    for b in range(4):
        for g in range(3):
            assert score([*table[:b], g, *table[b + 1 :]]) <= best + 1e-12
    start = th.nearest_gait(GAITS, 6.0, 13.0)  # the ascent starts from the 6 deg, 13 Hz gait everywhere
    assert best >= score([start] * 4)


@pytest.mark.slow  # the load-aware tables and two env episodes: about a minute
def test_on_the_env_the_rule_episode_is_the_rules_own_and_the_load_aware_one_differs():
    """--on-env: the rule's return is that of agents.rollout on the same seed, and the load-aware
    policy (told the hidden load) commands its own gaits."""
    from agents.envs import make_env
    from agents.rollout import run_episode
    from agents.rules import rule_for

    gaits = th.load_gaits(ROOT / "docs" / "data" / "tag_landscape.csv")
    (row,) = th.tag_load_aware_on_env(gaits, [1004], th.scales(), progress=False)
    env = make_env("PiezoTail-v0", "tag", {}, None)
    try:
        own = run_episode(env, rule_for(env), seed=1004)
    finally:
        env.close()
    assert row["rule_return"] == pytest.approx(own.episode_return, rel=1e-12)
    assert np.isfinite(row["load_aware_return"]) and row["load_aware_return"] != row["rule_return"]
