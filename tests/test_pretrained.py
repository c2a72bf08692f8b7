"""The committed pretrained policies (agents/pretrained/<task>/) reproduce their documented returns,
and each task's role says what they achieve against its baselines.

Each folder holds the SB3 zip, its VecNormalize statistics, the run's run_config.json and training
logs, and ``evaluation.json``: the output of ``python -m agents.evaluate agents/pretrained/<task>
--episodes 10 --seed 1000`` quoted in docs/results.md; ``rule_evaluation.json`` and
``constant_evaluation.json``, the task's rule and best constant command on the same episodes
(``--baseline rule``, ``--baseline constant --command ...``). The env, the policy and the baselines
are deterministic, so a re-run reproduces each episode's return up to floating-point differences
between machines.
"""

import json
from pathlib import Path

import numpy as np
import pytest
from scipy import stats

from agents import evaluate as ev
from agents.checkpoints import load_run_config
from agents.envs import make_env, run_env_args
from agents.rollout import run_episode
from agents.rules import RULES, rule_for
from piezotail_env.tasks import make_task

PRETRAINED = Path(__file__).resolve().parents[1] / "agents" / "pretrained"
TASKS = sorted(p.name for p in PRETRAINED.glob("*") if (p / "evaluation.json").exists())


def test_every_pretrained_policy_is_for_a_registered_task():
    from piezotail_env.tasks import TASKS as REGISTERED

    assert TASKS and set(TASKS) <= set(REGISTERED)


@pytest.mark.parametrize("task", TASKS)
def test_pretrained_policy_reproduces_its_documented_return(task):
    folder = PRETRAINED / task
    doc = json.loads((folder / "evaluation.json").read_text())
    cfg = load_run_config(folder)
    assert cfg["task"] == task == doc["env"]["task"]
    env = make_env(**run_env_args(cfg))  # the policy's view: its residual scale and frame stack
    try:
        policy = ev.load_policy(folder, env)
        for rec in doc["per_episode"][:3]:
            ep = run_episode(env, policy, rec["seed"])
            assert ep.episode_return == pytest.approx(rec["return"], rel=1e-3, abs=1e-3)
    finally:
        env.close()


def _returns(task: str, name: str) -> tuple[np.ndarray, dict]:
    doc = json.loads((PRETRAINED / task / name).read_text())
    assert doc["episodes"] == 10 and doc["seed"] == 1000 and doc["env"]["task"] == task
    return np.array([rec["return"] for rec in doc["per_episode"]]), doc


def _paired_interval(diff: np.ndarray) -> tuple[float, float]:
    """95 % Student t interval of the mean of paired differences."""
    half = stats.t.ppf(0.975, diff.size - 1) * diff.std(ddof=1) / np.sqrt(diff.size)
    return float(diff.mean() - half), float(diff.mean() + half)


@pytest.mark.parametrize("task", TASKS)
def test_the_pretrained_policy_beats_the_best_constant_and_the_rule_on_a_benchmark(task):
    """On every task the policy beats the best constant command (95 % paired interval above zero);
    on a benchmark it beats the rule too; on a check, whose rule is near-optimal, it reaches the
    rule's return within 2 %."""
    policy, _ = _returns(task, "evaluation.json")
    rule, _ = _returns(task, "rule_evaluation.json")
    constant, _ = _returns(task, "constant_evaluation.json")
    assert _paired_interval(policy - constant)[0] > 0.0
    low, _high = _paired_interval(policy - rule)
    if make_task(task).role == "benchmark":
        assert low > 0.0
    else:
        assert policy.mean() >= rule.mean() - 0.02 * abs(rule.mean())


def test_every_task_has_a_pretrained_policy_with_its_baselines():
    from piezotail_env.tasks import TASKS as REGISTERED

    assert set(TASKS) == set(REGISTERED)
    for task in TASKS:
        for name in ("rule_evaluation.json", "constant_evaluation.json"):
            assert (PRETRAINED / task / name).exists(), (task, name)


@pytest.mark.slow
@pytest.mark.parametrize("task", TASKS)
def test_the_stored_rule_returns_are_the_rules(task):
    rule_returns, doc = _returns(task, "rule_evaluation.json")
    assert doc["policy"] == f"rule {RULES[task].__name__}"
    env = make_env(task=task)
    try:
        rule = rule_for(env)
        for rec in doc["per_episode"][:2]:
            ep = run_episode(env, rule, rec["seed"])
            assert ep.episode_return == pytest.approx(rec["return"], rel=1e-3, abs=1e-3)
    finally:
        env.close()
