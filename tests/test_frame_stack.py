"""Policies with a memory (``--frame-stack K``, agents/envs.py): the policy sees its env's latest K
observations, oldest first; the tag's hidden load is then a function of what it sees (the store's
change with the harvest); runs train, resume and evaluate through the env of their run config."""

import json

import numpy as np
import pytest
from stable_baselines3.common.env_checker import check_env
from test_agents import EPISODE, TINY_HP, TINY_OFF_POLICY_HP, tiny_env, train_argv

from agents import evaluate as ev
from agents import train as tr
from agents.envs import check_frame_stack, run_env_args
from agents.rollout import run_episode
from agents.rules import rule_for

OBS = 14  # the env's observation
SOC = 12  # its tag entry: 2 E / E_max - 1
HARVEST = 8  # mean harvested power / harvest_reference_w


def test_the_stacked_observation_is_the_latest_observations_oldest_first():
    plain, stacked = tiny_env(task="tag"), tiny_env(task="tag", frame_stack=3)
    try:
        assert stacked.observation_space.shape == (3 * OBS,)
        o, _ = plain.reset(seed=4)
        s, _ = stacked.reset(seed=4)
        history = [o, o, o]  # before the first step: the reset observation, repeated
        np.testing.assert_array_equal(s, np.concatenate(history))
        action = np.array([0.2, 0.9, -0.1], dtype=np.float32)
        for _ in range(4):
            o, *_ = plain.step(action)
            s, *_ = stacked.step(action)
            history = [*history[1:], o]
            np.testing.assert_array_equal(s, np.concatenate(history))
    finally:
        plain.close()
        stacked.close()


def test_two_frames_reveal_the_tags_hidden_load():
    """E' = E + (P_h - P_s) dt: with the last two states of charge and the step's harvest in view
    (and its duration dt, ``cycles_per_step`` / f, f observed too), P_s = P_h - dE/dt, the load the
    task does not observe."""
    env = tiny_env(task="tag", frame_stack=2)
    try:
        obs, _ = env.reset(seed=2)
        task, base = env.unwrapped.task, env.unwrapped
        obs, _, _, _, info = env.step(np.array([0.0, 0.5, 0.0], dtype=np.float32))  # (with the spin-up)
        steps, time_s = 0, info["time_s"]
        for _ in range(EPISODE - 1):
            obs, _, _, _, info = env.step(np.array([0.0, 0.5, 0.0], dtype=np.float32))
            soc_before, soc_after = 0.5 * (obs[SOC] + 1.0), 0.5 * (obs[OBS + SOC] + 1.0)
            if not 0.0 < soc_after < 1.0:  # a full or flat store hides part of the change
                time_s = info["time_s"]
                continue
            harvest_w = float(obs[OBS + HARVEST]) * base.harvest_reference_w
            change_j = (soc_after - soc_before) * task.store_capacity_j
            duration_s, time_s = info["time_s"] - time_s, info["time_s"]
            load_w = harvest_w - change_j / duration_s
            assert load_w == pytest.approx(info["sensor_load_w"], rel=1e-3)
            steps += 1
        assert steps > 0
    finally:
        env.close()


def test_a_stacked_residual_env_passes_the_sb3_checker_and_keeps_the_rule():
    env = tiny_env(task="thrust_tracking", residual_scale=0.5, frame_stack=2)
    plain = tiny_env(task="thrust_tracking")
    try:
        check_env(env, warn=True)
        assert env.observation_space.shape == (2 * (OBS + 3),)

        class Zero:
            def predict(self, obs):
                return np.zeros(3, dtype=np.float32)

        assert run_episode(env, Zero(), seed=3).rewards == run_episode(plain, rule_for(plain), seed=3).rewards
    finally:
        env.close()
        plain.close()


@pytest.mark.parametrize("bad", [0, 17, 2.0, True, "2", -1])
def test_bad_frame_stacks_name_the_range(bad):
    with pytest.raises(ValueError, match=r"frame_stack must be an integer in \[1, 16\]"):
        check_frame_stack(bad)


def test_frame_stack_runs_train_resume_and_evaluate_through_their_run_config(tmp_path, capsys):
    out = tmp_path / "fs"
    argv = train_argv(out, "--algo", "sac", "--task", "tag", "--frame-stack", "2", timesteps=64)
    i = argv.index("--hyperparams")
    argv[i + 1 : i + 1 + len(TINY_HP)] = TINY_OFF_POLICY_HP
    assert tr.main(argv) == 0
    assert json.loads((out / "run_config.json").read_text())["frame_stack"] == 2
    # resume keeps it; another is refused (it changes the policy's inputs)
    assert tr.main(["--resume", str(out), "--timesteps", "32", "--no-progress-bar", "--verbose", "0"]) == 0
    assert json.loads((out / "run_config.json").read_text())["frame_stack"] == 2
    with pytest.raises(SystemExit):
        tr.main(["--resume", str(out), "--frame-stack", "3", "--timesteps", "8", "--verbose", "0"])
    assert "--frame-stack 3 differs from the resumed run's (2)" in capsys.readouterr().err
    evaluation = ["--episodes", "1", "--seed", "5", "--no-plots"]
    assert ev.main([str(out), *evaluation, "--out", str(tmp_path / "e")]) == 0
    summary = json.loads((tmp_path / "e" / "summary.json").read_text())
    assert summary["env"]["frame_stack"] == 2
    assert ev.main([str(out), "--baseline", "rule", *evaluation, "--out", str(tmp_path / "r")]) == 0
    assert json.loads((tmp_path / "r" / "summary.json").read_text())["env"]["frame_stack"] == 1


def test_a_run_config_gives_the_policy_its_view_and_a_rule_the_plain_env():
    rule = {"rule": "TagRule", "soc_full": 0.9, "soc_low": 0.3}
    cfg = {"env_id": "PiezoTail-v0", "task": "tag", "env_kwargs": {"fidelity": "fast"},
           "max_episode_steps": 8, "residual_scale": [0.3, 0.0, 0.0], "frame_stack": 2,
           "residual_rule": rule}  # fmt: skip
    policy, plain = run_env_args(cfg), run_env_args(cfg, policy=False)
    assert policy == {**cfg, "residual_scale": [0.3, 0.0, 0.0], "frame_stack": 2, "residual_rule": rule}
    assert plain == {**cfg, "residual_scale": None, "frame_stack": 1, "residual_rule": None}
    # a run written before these keys existed: the env's defaults
    assert run_env_args({"task": "tag"}) == {"env_id": "PiezoTail-v0", "task": "tag", "env_kwargs": {},
                                               "max_episode_steps": None, "residual_scale": None,
                                               "frame_stack": 1, "residual_rule": None}  # fmt: skip


def test_bad_frame_stack_on_the_command_line_exits_with_a_message(tmp_path, capsys):
    with pytest.raises(SystemExit) as exc:
        tr.main(train_argv(tmp_path / "x", "--task", "tag", "--frame-stack", "0"))
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert "--frame-stack" in err and "Traceback" not in err


def test_stacked_runs_are_their_own_learning_curve():
    from agents.curves import run_label

    assert run_label({"algo": "sac", "frame_stack": 2}) == "sac+stack(2)"
    assert run_label({"algo": "sac", "residual_scale": 0.3, "frame_stack": 4}) == "sac+rule(0.3)+stack(4)"
    assert run_label({"algo": "td3", "frame_stack": 1}) == run_label({"algo": "td3"}) == "td3"
