"""The training / evaluation layer (train.py, agents/): CLI, checkpoints, resume, Ctrl-C, baselines.

Everything runs on a deliberately tiny configuration of PiezoTail-v0 (coarse lattice, high frequencies,
quarter-cycle steps, 8-step episodes, 32-step rollouts) so that the whole file takes well under two
minutes; the settings are passed through ``--env-kwargs`` exactly as a user would.
"""

import csv
import json
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from stable_baselines3.common.callbacks import BaseCallback

from agents import evaluate as ev
from agents import train as tr
from agents.baselines import ConstantPolicy, RandomPolicy, grid_search
from agents.checkpoints import load_model, resolve_model_files
from agents.cli_utils import parse_kv_pairs
from agents.envs import make_env
from agents.hyperparams import HYPERPARAMS, hyperparams_for
from agents.rollout import run_episode

ROOT = Path(__file__).resolve().parents[1]
TINY_ENV = ["config.n_chordwise=4", "config.n_spanwise=4", "config.n_elements=4", "steps_per_cycle=16",
            "spin_up_cycles=0.5", "frequency_range_hz=(12.0,13.0)", "cycles_per_step=0.25"]  # fmt: skip
TINY_HP = ["n_steps=32", "batch_size=32", "n_epochs=2"]
TINY_ENV_KWARGS = parse_kv_pairs(TINY_ENV)
EPISODE = 8


def train_argv(out, *extra, n_envs=1, timesteps=64):
    return ["--timesteps", str(timesteps), "--n-envs", str(n_envs), "--seed", "0", "--out", str(out),
            "--env-kwargs", *TINY_ENV, "--hyperparams", *TINY_HP, "--max-episode-steps", str(EPISODE),
            "--no-progress-bar", "--verbose", "0", "--eval-freq", "0", "--checkpoint-freq", "32",
            *extra]  # fmt: skip


def tiny_env(**kw):
    kw.setdefault("task", "tradeoff")
    return make_env(env_kwargs=TINY_ENV_KWARGS, max_episode_steps=EPISODE, **kw)


@pytest.fixture(scope="module")
def trained_run(tmp_path_factory):
    """A smoke training run: SubprocVecEnv with 2 workers, evaluation and checkpoints on."""
    out = tmp_path_factory.mktemp("run") / "smoke"
    argv = train_argv(out, n_envs=2, timesteps=128)
    i = argv.index("--eval-freq")
    argv[i + 1 : i + 2] = ["64", "--eval-episodes", "1", "--vec-env", "subproc"]
    assert tr.main(argv) == 0
    return out


# ---------------------------------------------------------------------------- command line
@pytest.mark.parametrize("module", [tr, ev])
def test_help_lists_every_flag(module, capsys):
    with pytest.raises(SystemExit) as exc:
        module.build_parser().parse_args(["--help"])
    assert exc.value.code == 0
    text = capsys.readouterr().out
    for action in module.build_parser()._actions:  # noqa: SLF001
        for flag in action.option_strings:
            assert flag in text
        assert action.help, f"{action.option_strings or action.dest} has no help"


def test_train_py_script_help():
    res = subprocess.run([sys.executable, str(ROOT / "train.py"), "--help"], capture_output=True, text=True,
                         cwd=ROOT, timeout=60)  # fmt: skip
    assert res.returncode == 0
    for flag in ("--task", "--timesteps", "--n-envs", "--seed", "--out", "--env-kwargs", "--resume"):
        assert flag in res.stdout


def test_env_kwargs_parsing_nested_and_literals():
    kw = parse_kv_pairs(["harvest_weight=0.5", "config.n_chordwise=4", "config.n_spanwise=6",
                         "frequency_range_hz=(2.0, 13.0)", "flow_speed_range=None", "fidelity=fast",
                         "name='x y'", "config={'n_elements': 3}"])  # fmt: skip
    assert kw == {"harvest_weight": 0.5, "config": {"n_chordwise": 4, "n_spanwise": 6, "n_elements": 3},
                  "frequency_range_hz": (2.0, 13.0), "flow_speed_range": None, "fidelity": "fast",
                  "name": "x y"}  # fmt: skip


@pytest.mark.parametrize(("items", "match"), [
    (["harvest_weight=0.5.3"], "harvest_weight"),
    (["frequency_range_hz=(2.0,"], "frequency_range_hz"),
    (["harvest_weight"], "KEY=VALUE"),
    (["config..n=3"], "bad key"),
    (["=3"], "bad key"),
    (["config=4", "config.n_chordwise=4"], "config"),
])  # fmt: skip
def test_env_kwargs_bad_syntax_is_a_clear_error(items, match):
    with pytest.raises(ValueError, match=match):
        parse_kv_pairs(items)


def test_bad_env_kwargs_on_the_command_line_exit_with_a_message(tmp_path, capsys):
    with pytest.raises(SystemExit) as exc:
        tr.main(["--timesteps", "10", "--out", str(tmp_path / "x"), "--env-kwargs", "harvest_weight=0.5.3"])
    assert exc.value.code == 2
    assert "harvest_weight" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        tr.main(["--timesteps", "10", "--out", str(tmp_path / "x"), "--hyperparams", "gama=0.99"])
    assert "gama" in capsys.readouterr().err


def test_hyperparams_are_data_with_the_documented_discounts():
    # docs/training.md: the observed price and demand make those tasks nearly myopic; the tag's store
    # carries a gait's consequences over a few load segments, the cruise's body speed over about two targets
    for algo, per_task in HYPERPARAMS.items():
        assert {t: hp["gamma"] for t, hp in per_task.items()} == {"tradeoff": 0.95, "thrust_tracking": 0.95,
                                                                  "tag": 0.98, "cruise": 0.97}  # fmt: skip
        for task, hp in per_task.items():
            assert hp["policy"] == "MlpPolicy", task
            assert hyperparams_for(task, algo=algo)["normalize"]["norm_obs"]
    hp = hyperparams_for("tradeoff", parse_kv_pairs(["gamma=0.99", "policy_kwargs.net_arch=[8]"],
                                                     option="--hyperparams"))  # fmt: skip
    assert hp["gamma"] == 0.99 and hp["policy_kwargs"]["net_arch"] == [8]
    ppo = HYPERPARAMS["ppo"]["tradeoff"]
    assert hp["policy_kwargs"]["log_std_init"] == ppo["policy_kwargs"]["log_std_init"]
    assert ppo["gamma"] != 0.99  # the defaults are not modified
    with pytest.raises(ValueError, match="unknown ppo hyperparameter"):
        hyperparams_for("tradeoff", {"learning_rat": 1e-3})
    with pytest.raises(ValueError, match="normalize"):
        hyperparams_for("tradeoff", {"normalize": {"gamma": 0.9}})


@pytest.mark.parametrize(("algo", "bad", "words"), [
    ("sac", {"n_epochs": 3}, "unknown sac hyperparameter"),
    ("td3", {"ent_coef": 0.1}, "unknown td3 hyperparameter"),
    ("ppo", {"buffer_size": 10}, "unknown ppo hyperparameter"),
    ("sac", {"ent_coef": "autox"}, "ent_coef must be"),
    ("sac", {"ent_coef": -1.0}, "ent_coef must be"),
    ("sac", {"tau": 0.0}, r"tau must be a number in \(0, 1\]"),
    ("sac", {"train_freq": (4, "minute")}, "train_freq"),
    ("td3", {"action_noise": {"type": "normal", "sigma": 0.0}}, "action_noise"),
    ("td3", {"policy_kwargs": {"net_arch": {"pi": [8], "vf": [8]}}}, "'qf'"),
    ("sac", {"gradient_steps": -2}, "gradient_steps"),
])  # fmt: skip
def test_off_policy_hyperparameters_are_checked_per_algorithm(algo, bad, words):
    with pytest.raises(ValueError, match=words):
        hyperparams_for("tag", bad, algo=algo)
    with pytest.raises(ValueError, match="algorithm must be one of"):
        hyperparams_for("tag", algo="a2c")


def test_refuses_to_overwrite_a_run(trained_run):
    args = tr.build_parser().parse_args(["--timesteps", "10", "--out", str(trained_run)])
    with pytest.raises(ValueError, match="--resume"):
        tr.resolve_settings(args)


# ---------------------------------------------------------------------------- training
def test_smoke_training_gives_a_loadable_model_that_evaluates(trained_run, tmp_path, capsys):
    for rel in ("model.zip", "vecnormalize.pkl", "checkpoint.json", "run_config.json", "best/best_model.zip",
                "best/vecnormalize.pkl", "best/checkpoint.json", "checkpoints/ppo_64_steps.zip",
                "checkpoints/ppo_vecnormalize_64_steps.pkl", "checkpoints/ppo_64_steps.json",
                "logs/run_000/progress.csv", "logs/run_000/monitor/0.monitor.csv",
                "logs/run_000/monitor/1.monitor.csv"):  # fmt: skip
        assert (trained_run / rel).is_file(), rel
    cfg = json.loads((trained_run / "run_config.json").read_text())
    assert cfg["status"] == "finished" and cfg["num_timesteps"] == 128 and cfg["n_envs"] == 2
    assert cfg["env_kwargs"]["config"]["n_chordwise"] == 4 and cfg["hyperparams"]["n_steps"] == 32
    with (trained_run / "logs/run_000/progress.csv").open() as fh:
        header = next(csv.reader(fh))
    assert "physics/thrust_n" in header and "rollout/ep_rew_mean" in header and "eval/mean_reward" in header

    out = tmp_path / "eval"
    assert ev.main([str(trained_run), "--episodes", "2", "--seed", "5", "--out", str(out)]) == 0
    table = capsys.readouterr().out
    assert "return" in table and "mean" in table
    summary = json.loads((out / "summary.json").read_text())
    assert [e["seed"] for e in summary["per_episode"]] == [5, 6]
    assert all(e["length"] == EPISODE for e in summary["per_episode"])
    for key in ("return", "mean_thrust_n", "mean_harvested_power_w", "propulsive_efficiency",
                "mean_pitch_amplitude_deg", "mean_frequency_hz", "geomean_load_resistance_ohm"):  # fmt: skip
        assert np.isfinite(summary["aggregate"][key]["mean"]), key
    for name in ("episodes.csv", "steps.csv", "episode.png", "learning_curve.png"):
        assert (out / name).is_file(), name
    with (out / "steps.csv").open() as fh:
        assert len(list(csv.DictReader(fh))) == 2 * EPISODE
    curve = ev.learning_curve(trained_run)
    assert curve["train_returns"].size >= 128 // EPISODE - 2 and curve["train_timesteps"][-1] <= 128
    assert curve["eval_returns"].size == 2


def test_evaluation_is_deterministic_and_uses_eval_mode_statistics(trained_run):
    env = tiny_env()
    policy = ev.load_policy(trained_run, env)
    vn = policy.vec_normalize
    assert not vn.training and not vn.norm_reward and vn.obs_rms.count > 100
    count = vn.obs_rms.count
    a = [ep.episode_return for ep in ev.evaluate(env, policy, 2, seed=1)]
    b = [ep.episode_return for ep in ev.evaluate(env, policy, 2, seed=1)]
    assert a == b and vn.obs_rms.count == count
    env.close()


def test_resume_continues_from_a_checkpoint(trained_run, tmp_path):
    run = tmp_path / "run"
    shutil.copytree(trained_run, run)
    ckpt = run / "checkpoints" / "ppo_64_steps.zip"
    files = resolve_model_files(ckpt)
    assert files.vec_normalize.name == "ppo_vecnormalize_64_steps.pkl" and files.run_dir == run
    # the task, env kwargs and hyperparameters come from the run; --out defaults to the run folder
    assert (
        tr.main(
            [
                "--resume",
                str(ckpt),
                "--timesteps",
                "64",
                "--no-progress-bar",
                "--verbose",
                "0",
                "--eval-freq",
                "0",
                "--checkpoint-freq",
                "0",
                "--hyperparams",
                "learning_rate=1e-4",
            ]
        )
        == 0
    )
    cfg = json.loads((run / "run_config.json").read_text())
    assert cfg["num_timesteps"] == 128 and len(cfg["sessions"]) == 2
    assert cfg["sessions"][1]["start_num_timesteps"] == 64 and cfg["sessions"][1]["resumed_from"] == str(ckpt)
    assert cfg["sessions"][1]["seed"] == 1 and cfg["env_kwargs"]["config"] == TINY_ENV_KWARGS["config"]
    model = load_model(run / "model.zip")
    assert model.num_timesteps == 128 and model.learning_rate == 1e-4
    assert (run / "logs" / "run_001" / "progress.csv").is_file()
    assert (run / "logs" / "run_000" / "progress.csv").is_file()  # the first session's log is kept
    curve = ev.learning_curve(run)
    assert curve["train_timesteps"][-1] <= 128 + 1e-9


class _Interrupt(BaseCallback):
    """Raise KeyboardInterrupt (as Ctrl-C would) after ``n`` env steps."""

    def __init__(self, n):
        super().__init__()
        self.n = n

    def _on_step(self):
        if self.num_timesteps >= self.n:
            raise KeyboardInterrupt
        return True


def test_ctrl_c_saves_a_loadable_checkpoint(tmp_path, capsys):
    out = tmp_path / "interrupted"
    code = tr.main(train_argv(out, timesteps=1000), callbacks=[_Interrupt(40)])
    assert code == tr.EXIT_INTERRUPTED
    assert "--resume" in capsys.readouterr().err
    cfg = json.loads((out / "run_config.json").read_text())
    assert cfg["status"] == "interrupted" and cfg["num_timesteps"] == 40
    env = tiny_env()
    policy = ev.load_policy(out, env)
    assert policy.model.num_timesteps == 40 and policy.vec_normalize.obs_rms.count > 1
    (ep,) = ev.evaluate(env, policy, 1, seed=0)
    assert len(ep.rewards) == EPISODE
    env.close()


def test_missing_or_corrupt_model_is_a_clear_error(trained_run, tmp_path, capsys):
    env = tiny_env()
    missing = tmp_path / "nothing"
    with pytest.raises(FileNotFoundError, match=str(missing)):
        ev.load_policy(missing, env)
    empty = tmp_path / "empty"
    empty.mkdir()
    with pytest.raises(FileNotFoundError, match="model.zip"):
        ev.load_policy(empty, env)
    bad = tmp_path / "bad"
    bad.mkdir()
    (bad / "model.zip").write_bytes(b"this is not a zip file")
    with pytest.raises(ValueError, match=str(bad / "model.zip")):
        ev.load_policy(bad, env)
    no_stats = tmp_path / "no_stats"
    no_stats.mkdir()
    shutil.copy(trained_run / "model.zip", no_stats / "model.zip")
    with pytest.raises(FileNotFoundError, match="vecnormalize.pkl"):
        ev.load_policy(no_stats, env)
    (no_stats / "vecnormalize.pkl").write_bytes(b"garbage")
    with pytest.raises(ValueError, match="vecnormalize.pkl"):
        ev.load_policy(no_stats, env)
    env.close()
    with pytest.raises(SystemExit) as exc:  # the command lines say so too, with exit status 2
        ev.main([str(missing), "--out", str(tmp_path / "e")])
    assert exc.value.code == 2 and str(missing) in capsys.readouterr().err
    with pytest.raises(SystemExit) as exc:
        tr.main(["--resume", str(bad / "model.zip"), "--timesteps", "8", "--verbose", "0"])
    assert exc.value.code == 2 and "vecnormalize.pkl" in capsys.readouterr().err


# ---------------------------------------------------------------------------- baselines
def test_grid_search_finds_the_best_constant_command():
    amps, freqs, res = (3.0, 10.0), (12.5,), (1e3, 3e4)
    steps = 3
    result = grid_search(tiny_env, amps, freqs, res, episodes=1, seed=7, max_steps=steps)
    env = tiny_env()
    brute = {}
    for amp in amps:
        for r in res:
            a = env.unwrapped.command_to_action(amp, freqs[0], r)
            env.reset(seed=7, options={"initial_action": a})
            brute[(amp, r)] = sum(env.step(a)[1] for _ in range(steps))
    env.close()
    best = max(brute, key=brute.get)
    assert len(result.rows) == 4
    for row in result.rows:
        key = (row["pitch_amplitude_deg"], row["load_resistance_ohm"])
        assert row["mean_return"] == pytest.approx(brute[key])
    assert (result.best_row["pitch_amplitude_deg"], result.best_row["load_resistance_ohm"]) == best
    amp, f, r = result.best.command
    assert (amp, f, r) == pytest.approx((best[0], freqs[0], best[1]))
    with pytest.raises(ValueError, match="empty"):
        grid_search(tiny_env, (), freqs, res)


def test_random_baseline_is_seeded_and_deterministic():
    p = RandomPolicy(3, seed=0)
    obs = np.zeros(14, dtype=np.float32)
    p.reset(3)
    a = [p.predict(obs) for _ in range(4)]
    p.reset(3)
    b = [p.predict(obs) for _ in range(4)]
    p.reset(4)
    c = p.predict(obs)
    assert all(np.array_equal(x, y) for x, y in zip(a, b, strict=True)) and not np.array_equal(a[0], c)
    assert all(x.dtype == np.float32 and x.shape == (3,) and np.all(np.abs(x) <= 1) for x in a)
    env = tiny_env()
    r1 = run_episode(env, RandomPolicy(3), seed=2, max_steps=3)
    r2 = run_episode(env, RandomPolicy(3), seed=2, max_steps=3)
    assert r1.rewards == r2.rewards and [s["action"] for s in r1.steps] == [s["action"] for s in r2.steps]
    env.close()


def test_baselines_through_the_evaluate_command(tmp_path, capsys):
    common = ["--task", "thrust_tracking", "--env-kwargs", *TINY_ENV, "--max-episode-steps", "3",
              "--episodes", "1", "--no-plots"]  # fmt: skip
    assert ev.main(["--baseline", "random", "--out", str(tmp_path / "rand"), *common]) == 0
    assert ev.main(["--baseline", "constant", "--command", "8,12.5,3e4", "--out", str(tmp_path / "const"),
                    *common]) == 0  # fmt: skip
    summary = json.loads((tmp_path / "const" / "summary.json").read_text())
    assert summary["aggregate"]["mean_pitch_amplitude_deg"]["mean"] == pytest.approx(8.0)
    assert summary["env"]["task"] == "thrust_tracking"
    assert np.isfinite(summary["aggregate"]["mean_abs_thrust_error_n"]["mean"])
    assert "random" in capsys.readouterr().out


def test_constant_policy_validates_its_action():
    with pytest.raises(ValueError, match="finite"):
        ConstantPolicy([0.0, np.nan, 0.0])


def test_report_mean_and_confidence_interval_across_seeds(tmp_path, capsys):
    from agents import report

    paths = []
    for i, ret in enumerate((10.0, 14.0, 12.0)):
        p = tmp_path / f"s{i}.json"
        agg = {"return": {"mean": ret, "std": 0.0}, "mean_thrust_n": {"mean": 0.1, "std": 0.0}}
        p.write_text(json.dumps({"policy": f"PPO {i}", "aggregate": agg}))
        paths.append(p)
    rows, mean, half = report.summarise(paths)
    assert mean == pytest.approx(12.0) and half == pytest.approx(4.3027 * 2.0 / np.sqrt(3), rel=1e-4)
    # the t quantiles of a table (two-sided 95 %), also beyond 10 degrees of freedom
    for dof, t in ((1, 12.706), (4, 2.776), (11, 2.201), (15, 2.131), (20, 2.086), (60, 2.000)):
        assert report.t_quantile_975(dof) == pytest.approx(t, abs=6e-4)
    assert report.main([str(p) for p in paths[:2]] + ["--baseline", str(paths[2])]) == 0
    out = capsys.readouterr().out
    assert "policy / baseline = 1.000" in out and "| PPO 0 | 10.0 |" in out
    assert "| 10.0 | 0.1 | - |" in out  # no demand in these evaluations: no thrust error column value
    with pytest.raises(SystemExit):
        report.main([str(tmp_path / "missing.json")])


def test_every_registered_task_has_hyperparameters():
    from agents.hyperparams import HYPERPARAMS
    from piezotail_env.tasks import TASKS

    for algo in ("ppo", "sac", "td3"):
        assert set(TASKS) == set(HYPERPARAMS[algo])


TINY_OFF_POLICY_HP = ["learning_starts=16", "batch_size=16", "buffer_size=1000", "gradient_steps=1",
                      "policy_kwargs.net_arch=[16,16]"]  # fmt: skip


@pytest.mark.parametrize("algo", ["sac", "td3"])
def test_off_policy_runs_commit_their_replay_buffer_and_resume_from_it(algo, tmp_path):
    """SAC and TD3 train, checkpoint, resume and evaluate like PPO; the replay buffer is committed with
    the model and statistics, and a resumed run learns on from the buffer it left."""
    from agents.algorithms import detect_algorithm
    from agents.checkpoints import resolve_checkpoint

    out = tmp_path / algo
    argv = train_argv(out, "--algo", algo, timesteps=64)
    i = argv.index("--hyperparams")
    argv[i + 1 : i + 1 + len(TINY_HP)] = TINY_OFF_POLICY_HP
    assert tr.main(argv) == 0
    cfg = json.loads((out / "run_config.json").read_text())
    assert cfg["algo"] == algo and cfg["hyperparams"]["gradient_steps"] == 1
    assert detect_algorithm(out / "model.zip") == algo
    ckpt = resolve_checkpoint(out)
    assert ckpt.replay_buffer is not None and ckpt.replay_buffer.name == "replay_buffer.pkl"
    periodic = resolve_checkpoint(out / "checkpoints" / f"{algo}_32_steps.zip")
    assert periodic.replay_buffer.name == f"{algo}_replay_buffer_32_steps.pkl"
    # resume: the run's algorithm and evaluation / checkpoint frequencies; the buffer goes on filling
    assert tr.main(["--resume", str(out), "--timesteps", "32", "--no-progress-bar", "--verbose", "0"]) == 0
    assert (out / "checkpoints" / f"{algo}_96_steps.json").is_file()  # every 32 steps, as the run said
    assert json.loads((out / "run_config.json").read_text())["eval_freq"] == 0
    model = load_model(out / "model.zip")
    assert type(model).__name__ == algo.upper() and model.num_timesteps == 96
    model.load_replay_buffer(str(resolve_checkpoint(out).replay_buffer))
    assert model.replay_buffer.size() == 96
    with pytest.raises(SystemExit):  # another algorithm than the run's
        tr.main(["--resume", str(out), "--algo", "ppo", "--timesteps", "8", "--verbose", "0"])
    with pytest.raises(ValueError, match="not PPO"):
        load_model(out / "model.zip", algo="ppo")
    # evaluate reads the algorithm from the zip
    evaluation = tmp_path / "eval"
    assert ev.main([str(out), "--episodes", "1", "--seed", "5", "--out", str(evaluation), "--no-plots"]) == 0
    summary = json.loads((tmp_path / "eval" / "summary.json").read_text())
    assert summary["policy"].startswith(algo.upper())


def test_the_rule_baseline_through_the_evaluate_command(tmp_path):
    out = tmp_path / "rule"
    assert ev.main(["--baseline", "rule", "--task", "tag", "--env-kwargs", *TINY_ENV, "--max-episode-steps",
                    "3", "--episodes", "1", "--out", str(out), "--no-plots"]) == 0  # fmt: skip
    assert json.loads((out / "summary.json").read_text())["policy"] == "rule TagRule"


def _fake_run(folder, algo, seed, evals):
    """A run folder with the files agents.curves reads (run_config.json, the SB3 progress.csv)."""
    (folder / "logs" / "run_000").mkdir(parents=True)
    cfg = {"task": "tag", "algo": algo, "seed": seed, "sessions": [{"log_dir": "logs/run_000"}]}
    (folder / "run_config.json").write_text(json.dumps(cfg))
    with (folder / "logs" / "run_000" / "progress.csv").open("w") as fh:
        fh.write("time/total_timesteps,eval/mean_reward\n")
        for t, r in evals:
            fh.write(f"{t},{r}\n")


def test_learning_curves_average_the_seeds_with_a_t_interval(tmp_path):
    from agents import curves

    runs = []
    for seed, (a, b) in enumerate(((1.0, 10.0), (3.0, 14.0), (2.0, 12.0))):
        runs.append(tmp_path / f"sac{seed}")
        _fake_run(
            runs[-1], "sac", seed, [(1000, a), (2000, b), (3000, 0.0)] if seed else [(1000, a), (2000, b)]
        )
    runs.append(tmp_path / "td3")
    _fake_run(runs[-1], "td3", 0, [(1000, -5.0)])
    out = tmp_path / "curves.csv"
    assert curves.main([*map(str, runs), "--out", str(out), "--figure", str(tmp_path / "c.png"),
                        "--reference", "rule=6.4"]) == 0  # fmt: skip
    with out.open() as fh:
        rows = list(csv.DictReader(fh))
    sac = [r for r in rows if r["algo"] == "sac"]
    assert [int(r["timesteps"]) for r in sac] == [1000, 2000]  # the steps every seed reached
    assert float(sac[1]["mean_return"]) == pytest.approx(12.0)
    half = 4.3027 * 2.0 / np.sqrt(3)  # t(0.975, 2) x sd / sqrt(n)
    assert float(sac[1]["ci95_high"]) - 12.0 == pytest.approx(half, rel=1e-4)
    (td3,) = [r for r in rows if r["algo"] == "td3"]
    assert td3["n_seeds"] == "1" and float(td3["ci95_low"]) == float(td3["ci95_high"]) == -5.0
    assert (tmp_path / "c.png").stat().st_size > 1000
    with pytest.raises(SystemExit):
        curves.main([str(tmp_path), "--out", str(out)])  # not a run folder


def test_curves_minus_the_rule_subtract_its_return_on_each_runs_validation_episodes(tmp_path, capsys):
    """--minus-rule: each run's returns less the rule's on that run's validation episodes (the first
    from the recorded seed, the next from the env's generator), computed independently here."""
    from agents import curves
    from agents.rollout import run_episode
    from agents.rules import rule_for

    run = tmp_path / "sac0"
    _fake_run(run, "sac", 0, [(1000, 2.0), (2000, 3.0)])
    cfg = json.loads((run / "run_config.json").read_text())
    cfg.update(env_kwargs=TINY_ENV_KWARGS, max_episode_steps=EPISODE, eval_episodes=2)
    cfg["sessions"][0]["validation_seed"] = 10_000
    (run / "run_config.json").write_text(json.dumps(cfg))
    env = tiny_env(task="tag")
    try:
        rule = rule_for(env)
        first = run_episode(env, rule, seed=10_000).episode_return
        obs, _ = env.reset()  # the second validation episode continues the env's generator
        rule.reset(0)
        second, done = 0.0, False
        while not done:
            obs, r, terminated, truncated, _ = env.step(rule.predict(obs))
            second, done = second + r, terminated or truncated
    finally:
        env.close()
    expected = 0.5 * (first + second)
    groups = curves.group_curves([run], minus_rule=True)
    (entry,) = groups[("sac", "tag")]
    assert entry["rule_return"] == pytest.approx(expected, rel=1e-12)
    np.testing.assert_allclose(entry["returns"], np.array([2.0, 3.0]) - expected, rtol=1e-12)
    old = tmp_path / "old"
    _fake_run(old, "sac", 0, [(1000, 2.0)])  # no validation seed recorded
    with pytest.raises(SystemExit):
        curves.main([str(old), "--out", str(tmp_path / "c.csv"), "--minus-rule"])
    assert "--minus-rule needs a run whose sessions record one validation seed" in capsys.readouterr().err


def test_train_py_records_the_validation_seed_of_its_evaluations(trained_run):
    cfg = json.loads((trained_run / "run_config.json").read_text())
    assert [s["validation_seed"] for s in cfg["sessions"]] == [10_000] * len(cfg["sessions"])
