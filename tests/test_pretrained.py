"""The committed pretrained policies (agents/pretrained/<task>/) reproduce their documented returns.

Each folder holds the SB3 zip, its VecNormalize statistics, the run's run_config.json and training
logs, and ``evaluation.json``: the output of ``python -m agents.evaluate agents/pretrained/<task>
--episodes 10 --seed 1000`` quoted in docs/results.md. The env and the policy are deterministic, so
a re-run reproduces each episode's return up to floating-point differences between machines.
"""

import json
from pathlib import Path

import pytest

from agents import evaluate as ev
from agents.checkpoints import load_run_config
from agents.envs import make_env, run_env_args
from agents.rollout import run_episode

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
