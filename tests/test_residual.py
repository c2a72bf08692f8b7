"""Residual policies on the hand-written rules (agents/residual.py): a zero residual is the rule itself,
step for step; a residual moves the command by its scale, within the action range; the policy sees the
rule's next action; runs train, resume and evaluate through the env of their run config."""

import json

import numpy as np
import pytest
from stable_baselines3.common.env_checker import check_env
from test_agents import EPISODE, TINY_HP, TINY_OFF_POLICY_HP, tiny_env, train_argv

from agents import evaluate as ev
from agents import train as tr
from agents.envs import run_env_args
from agents.residual import ResidualRuleWrapper, check_residual_scale, format_residual_scale
from agents.rollout import run_episode
from agents.rules import THRUST_13HZ_N, rule_for, rule_settings


class ZeroPolicy:
    def predict(self, obs):
        return np.zeros(3, dtype=np.float32)


@pytest.mark.parametrize("task", ["thrust_tracking", "tag", "tradeoff"])
def test_a_zero_residual_is_the_rule_step_for_step(task):
    plain, residual = tiny_env(task=task), tiny_env(task=task, residual_scale=0.3)
    try:
        by_rule = run_episode(plain, rule_for(plain), seed=11)
        by_zero = run_episode(residual, ZeroPolicy(), seed=11)
    finally:
        plain.close()
        residual.close()
    assert len(by_rule.rewards) == len(by_zero.rewards) == EPISODE
    assert by_zero.rewards == by_rule.rewards  # bit for bit: the same commands, the same physics
    for a, b in zip(by_rule.steps, by_zero.steps, strict=True):
        assert a["pitch_amplitude_deg"] == b["pitch_amplitude_deg"] and a["frequency_hz"] == b["frequency_hz"]


def test_a_residual_acts_on_the_rule_its_run_recorded_not_on_the_current_default():
    # the tracking rule before its 1 deg table and lead: a policy trained on it keeps it
    earlier = {"rule": "TrackingRule", "gain_deg": 0.0, "frequency_hz": 13.0, "feedforward": True,
               "lead": 0.0, "table": [list(row) for row in THRUST_13HZ_N]}  # fmt: skip
    plain = tiny_env(task="thrust_tracking")
    residual = tiny_env(task="thrust_tracking", residual_scale=0.3, residual_rule=earlier)
    try:
        by_earlier = run_episode(plain, rule_for(plain, earlier), seed=11)
        by_default = run_episode(plain, rule_for(plain), seed=11)
        by_zero = run_episode(residual, ZeroPolicy(), seed=11)
    finally:
        plain.close()
        residual.close()
    assert by_zero.rewards == by_earlier.rewards
    assert by_default.rewards != by_earlier.rewards
    # a run's config carries its rule to the policy's env; one that records none warns
    cfg = {"task": "thrust_tracking", "residual_scale": 0.3, "residual_rule": earlier}
    assert run_env_args(cfg)["residual_rule"] == earlier
    assert run_env_args(cfg, policy=False)["residual_rule"] is None
    with pytest.warns(UserWarning, match="records no residual_rule"):
        assert run_env_args({"task": "thrust_tracking", "residual_scale": 0.3})["residual_rule"] is None


def test_the_residual_moves_the_command_by_its_scale_and_is_clipped():
    env = tiny_env(task="tag", residual_scale=0.25)
    try:
        wrapper = env
        while not isinstance(wrapper, ResidualRuleWrapper):
            wrapper = wrapper.env
        obs, _ = env.reset(seed=3)
        rule_action = wrapper.rule_action
        assert obs.shape == (17,) and np.allclose(obs[14:], rule_action)
        residual = np.array([1.0, -1.0, 0.4])
        expected = np.clip(rule_action + 0.25 * residual, -1, 1)
        np.testing.assert_array_equal(wrapper.combined_action(residual), expected)
        clipped_first = np.clip(rule_action + 0.25 * np.array([1.0, -1.0, 1.0]), -1, 1)
        np.testing.assert_array_equal(wrapper.combined_action(10 * residual), clipped_first)
        _, _, _, _, info = env.step(residual.astype(np.float32))
        inner = env.unwrapped
        cmd = inner.action_to_command(expected)
        assert info["pitch_amplitude_deg"] == pytest.approx(cmd[0])
        assert info["frequency_hz"] == pytest.approx(cmd[1])
        assert info["load_resistance_ohm"] == pytest.approx(cmd[2])
        with pytest.raises(ValueError, match="finite"):
            env.step(np.array([np.nan, 0, 0], dtype=np.float32))
        with pytest.raises(ValueError, match="shape"):
            env.step(np.zeros(2, dtype=np.float32))
    finally:
        env.close()


def test_the_residual_env_passes_the_sb3_checker():
    env = tiny_env(task="thrust_tracking", residual_scale=0.5)
    try:
        check_env(env, warn=False)
    finally:
        env.close()


def _residual_wrapper(env):
    wrapper = env
    while not isinstance(wrapper, ResidualRuleWrapper):
        wrapper = wrapper.env
    return wrapper


def test_a_scale_per_entry_moves_each_entry_by_its_own_and_a_zero_keeps_the_rules():
    env = tiny_env(task="tag", residual_scale=(0.25, 0.1, 0.0))
    try:
        wrapper = _residual_wrapper(env)
        env.reset(seed=3)
        rule_action = wrapper.rule_action
        residual = np.array([-1.0, 1.0, 1.0])
        combined = wrapper.combined_action(residual)
        np.testing.assert_allclose(combined, np.clip(rule_action + [-0.25, 0.1, 0.0], -1, 1))
        assert combined[2] == rule_action[2]  # the rule's load resistance, whatever the policy asks
        _, _, _, _, info = env.step(residual.astype(np.float32))
        assert info["load_resistance_ohm"] == pytest.approx(env.unwrapped.action_to_command(rule_action)[2])
    finally:
        env.close()


def test_equal_entries_are_one_scale_and_labels_name_each_entry():
    assert check_residual_scale([0.3, 0.3, 0.3]) == 0.3
    assert check_residual_scale(np.array([0.3, 0.3, 0.0])) == (0.3, 0.3, 0.0)
    assert format_residual_scale((0.3, 0.3, 0.0)) == "0.3,0.3,0" and format_residual_scale(0.5) == "0.5"


@pytest.mark.parametrize("bad", [(0.3, 0.3), (0.0, 0.0, 0.0), (0.3, -0.1, 0.0), (0.3, 2.5, 0.0),
                                 (0.3, float("nan"), 0.0), ("0.3", 0.3, 0.3), (True, 0.3, 0.3)])  # fmt: skip
def test_bad_scales_per_entry_name_the_range(bad):
    with pytest.raises(ValueError, match=r"residual_scale (must be|entries must be)"):
        tiny_env(task="tag", residual_scale=bad)


@pytest.mark.parametrize("bad", [0.0, -0.1, 2.5, float("nan"), "0.3", True])
def test_bad_residual_scales_name_the_range(bad):
    with pytest.raises(ValueError, match=r"residual_scale must be"):
        tiny_env(task="tag", residual_scale=bad)


def test_a_task_without_a_rule_cannot_have_a_residual(monkeypatch):
    import agents.rules as rules

    monkeypatch.setattr(rules, "RULES", {k: v for k, v in rules.RULES.items() if k != "tag"})
    with pytest.raises(ValueError, match="no hand-written rule"):
        tiny_env(task="tag", residual_scale=0.3)


def test_residual_runs_train_resume_and_evaluate_through_their_run_config(tmp_path, capsys):
    out = tmp_path / "res"
    argv = train_argv(out, "--algo", "sac", "--task", "tag", "--residual-scale", "0.3", timesteps=64)
    i = argv.index("--hyperparams")
    argv[i + 1 : i + 1 + len(TINY_HP)] = TINY_OFF_POLICY_HP
    assert tr.main(argv) == 0
    cfg = json.loads((out / "run_config.json").read_text())
    assert cfg["residual_scale"] == 0.3
    assert cfg["residual_rule"] == rule_settings("tag")  # the rule it corrects, as it is now
    # resume keeps both; another scale is refused (it changes the policy's inputs)
    assert tr.main(["--resume", str(out), "--timesteps", "32", "--no-progress-bar", "--verbose", "0"]) == 0
    cfg = json.loads((out / "run_config.json").read_text())
    assert cfg["residual_scale"] == 0.3 and cfg["residual_rule"] == rule_settings("tag")
    with pytest.raises(SystemExit):
        tr.main(["--resume", str(out), "--residual-scale", "0.5", "--timesteps", "8", "--verbose", "0"])
    assert "--residual-scale 0.5 differs" in capsys.readouterr().err
    # evaluate builds the residual env from the run config; the rule baseline acts on the plain env
    evaluation = ["--episodes", "1", "--seed", "5", "--no-plots"]
    assert ev.main([str(out), *evaluation, "--out", str(tmp_path / "e")]) == 0
    summary = json.loads((tmp_path / "e" / "summary.json").read_text())
    assert summary["env"]["residual_scale"] == 0.3 and summary["policy"].startswith("SAC")
    assert ev.main([str(out), "--baseline", "rule", *evaluation, "--out", str(tmp_path / "r")]) == 0
    assert json.loads((tmp_path / "r" / "summary.json").read_text())["env"]["residual_scale"] is None


def test_a_scale_per_entry_trains_resumes_and_labels_its_curve(tmp_path, capsys):
    from agents.curves import run_label

    out = tmp_path / "res"
    argv = train_argv(out, "--algo", "sac", "--task", "tag", "--residual-scale", "0.3,0.3,0", timesteps=64)
    i = argv.index("--hyperparams")
    argv[i + 1 : i + 1 + len(TINY_HP)] = TINY_OFF_POLICY_HP
    assert tr.main(argv) == 0
    cfg = json.loads((out / "run_config.json").read_text())
    assert cfg["residual_scale"] == [0.3, 0.3, 0.0] and run_label(cfg) == "sac+rule(0.3,0.3,0)"
    # the same scale, written either way, resumes; another is refused
    resume = ["--resume", str(out), "--timesteps", "16", "--no-progress-bar", "--verbose", "0"]
    assert tr.main([*resume, "--residual-scale", "0.3, 0.3, 0.0"]) == 0
    with pytest.raises(SystemExit):
        tr.main([*resume, "--residual-scale", "0.3"])
    assert "--residual-scale 0.3 differs" in capsys.readouterr().err


@pytest.mark.parametrize("bad", ["0.3,0.3", "0.3,x,0", "0,0,0"])
def test_bad_scales_per_entry_on_the_command_line_exit_with_a_message(tmp_path, capsys, bad):
    with pytest.raises(SystemExit) as exc:
        tr.main(train_argv(tmp_path / "x", "--task", "tag", "--residual-scale", bad))
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert "--residual-scale" in err and "Traceback" not in err


def test_bad_residual_scale_on_the_command_line_exits_with_a_message(tmp_path, capsys):
    with pytest.raises(SystemExit) as exc:
        tr.main(train_argv(tmp_path / "x", "--task", "tag", "--residual-scale", "3"))
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert "--residual-scale must be in (0, 2]" in err and "Traceback" not in err


def test_residual_runs_are_their_own_learning_curve(tmp_path):
    from agents import curves

    runs = []
    for name, scale, value in (("plain", None, 1.0), ("res", 0.3, 7.0)):
        run = tmp_path / name
        (run / "logs" / "run_000").mkdir(parents=True)
        cfg = {"task": "tag", "algo": "sac", "seed": 0, "residual_scale": scale,
               "sessions": [{"log_dir": "logs/run_000"}]}  # fmt: skip
        (run / "run_config.json").write_text(json.dumps(cfg))
        (run / "logs" / "run_000" / "progress.csv").write_text(
            f"time/total_timesteps,eval/mean_reward\n500,{value}\n"
        )
        runs.append(run)
    groups = curves.group_curves(runs)
    assert set(groups) == {("sac", "tag"), ("sac+rule(0.3)", "tag")}
    assert groups[("sac+rule(0.3)", "tag")][0]["returns"].tolist() == [7.0]


def test_train_py_refuses_a_residual_for_a_task_without_a_rule(tmp_path, capsys, monkeypatch):
    monkeypatch.setattr(tr, "RULES", {})
    with pytest.raises(SystemExit) as exc:
        tr.main(train_argv(tmp_path / "x", "--task", "tag", "--residual-scale", "0.3"))
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert "--residual-scale: the task 'tag' has no hand-written rule" in err and "Traceback" not in err
