"""`python -m agents.tune` (issue 16, item 3): Optuna studies shared by several processes through one
sqlite storage. Two processes started together split the slots, and no slot (no seed) runs twice;
another command is refused on the same study; a stopped slot is enqueued again and a rerun finishes
it. Trainings are tiny (a coarse lattice, 64 env steps of quarter cycles), a second or two each.
"""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

optuna = pytest.importorskip("optuna")

from agents import tune  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
TINY = ["--timesteps", "64", "--eval-freq", "32", "--eval-episodes", "1", "--max-episode-steps", "8",
        "--env-kwargs", "config.n_chordwise=4", "config.n_spanwise=4", "config.n_elements=4",
        "steps_per_cycle=16", "spin_up_cycles=0.5", "frequency_range_hz=(12.0,13.0)",
        "cycles_per_step=0.25"]  # fmt: skip
SMALL_PPO = ["--hyperparams", "n_steps=32", "batch_size=32", "n_epochs=2"]


def start(argv: list[str]) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "agents.tune", *argv], cwd=ROOT, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, start_new_session=True)  # fmt: skip


def finish(procs: list[subprocess.Popen]) -> list[str]:
    errs = []
    for p in procs:
        _, err = p.communicate(timeout=300)
        assert p.returncode == 0 and "Traceback" not in err, err
        errs.append(err)
    return errs


def load(out: Path, name: str):
    return optuna.load_study(study_name=name, storage=f"sqlite:///{out / 'optuna.db'}")


def slot_trials(study):
    """The study's trials, less the spare ones (a process that lost the race for the last slot)."""
    trials = study.get_trials(deepcopy=False)
    for t in trials:
        if t.user_attrs.get(tune.SPARE_ATTR):
            assert t.state.name == "PRUNED" and not t.params
    return [t for t in trials if not t.user_attrs.get(tune.SPARE_ATTR)]


def test_two_processes_split_the_seeds_and_never_run_one_twice(tmp_path):
    argv = ["seeds", "--seeds", "0-3", "--out", str(tmp_path), *TINY, *SMALL_PPO]
    finish([start(argv), start(argv)])
    trials = slot_trials(load(tmp_path, "seeds-thrust_tracking"))
    assert sorted(t.params["seed"] for t in trials) == [0, 1, 2, 3]  # each seed once: no duplicate
    assert all(t.state.name == "COMPLETE" and t.value is not None for t in trials)
    # which process claims how many slots is a race (one may take all four when the other starts
    # late on a loaded machine); what must hold is that every slot ran exactly once
    for t in trials:
        cfg = json.loads((Path(t.user_attrs["run_dir"]) / "run_config.json").read_text())
        assert cfg["seed"] == t.params["seed"] and cfg["status"] == "finished" and len(cfg["sessions"]) == 1
    # the same command again: nothing left to do, nothing added
    assert tune.main(argv[:]) == 0
    assert len(load(tmp_path, "seeds-thrust_tracking").trials) == len(trials) + 0


def test_two_processes_share_a_search_of_n_trials(tmp_path):
    argv = ["search", "--trials", "4", "--pruner", "none", "--out", str(tmp_path), *TINY, "--hyperparams",
            "n_epochs=2", "n_steps=32"]  # fmt: skip
    finish([start(argv), start(argv)])
    trials = slot_trials(load(tmp_path, "search-thrust_tracking"))
    assert sorted(t.user_attrs[tune.SLOT_ATTR] for t in trials) == [0, 1, 2, 3]  # 4 in all, not 4 each
    assert all(t.state.name == "COMPLETE" for t in trials)
    for t in trials:  # sampled from the space; the fixed settings not searched
        assert "learning_rate" in t.params and "n_steps" not in t.params and "n_epochs" not in t.params
        hp = t.user_attrs["hyperparams"]
        assert hp["n_steps"] == 32 and hp["n_epochs"] == 2 and hp["batch_size"] <= 32
    rows = (tmp_path / "trials.csv").read_text().splitlines()
    assert len(rows) == 1 + 4


def test_another_command_on_the_same_study_is_refused(tmp_path, capsys):
    argv = ["seeds", "--seeds", "0", "--out", str(tmp_path), *TINY, *SMALL_PPO]
    assert tune.main(argv) == 0
    capsys.readouterr()
    other = [a if a != "0" else "1" for a in argv]  # --seeds 1
    with pytest.raises(SystemExit) as exc:
        tune.main(other)
    err = capsys.readouterr().err
    assert exc.value.code == 2 and len(err.strip().splitlines()) == 1
    assert "made by another command" in err and "slots" in err


def test_a_stopped_slot_is_enqueued_again_and_a_rerun_finishes_it(tmp_path):
    """SIGINT to the process group (Ctrl-C) mid-training: train.py commits a checkpoint, the trial
    fails, its seed is enqueued again (exit 130); the same command then trains that seed, once."""
    argv = ["seeds", "--seeds", "0", "--out", str(tmp_path), *TINY, *SMALL_PPO]
    argv[argv.index("--timesteps") + 1] = "640"  # a few seconds: long enough to be stopped mid-training
    proc = start(argv)
    deadline = time.time() + 120
    while time.time() < deadline and not list(tmp_path.glob("seeds/seed_0/logs/run_000/progress.csv")):
        time.sleep(0.05)
    os.killpg(proc.pid, signal.SIGINT)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 130 and "Traceback" not in err and "enqueued again" in err, err
    trials = load(tmp_path, "seeds-thrust_tracking").trials
    assert [t.state.name for t in trials] == ["FAIL", "WAITING"]
    assert trials[1].system_attrs["fixed_params"] == {"seed": 0}
    assert tune.main(argv) == 0  # the rerun
    trials = load(tmp_path, "seeds-thrust_tracking").trials
    assert [t.state.name for t in trials] == ["FAIL", "COMPLETE"] and trials[1].params == {"seed": 0}


@pytest.mark.parametrize(("text", "seeds"), [("0-3", [0, 1, 2, 3]), ("5,0-1", [5, 0, 1]), ("7", [7])])
def test_parse_seeds(text, seeds):
    assert tune.parse_seeds(text) == seeds


@pytest.mark.parametrize("text", ["", "a", "1-", "0,0", "-1", "3-1", str(2**31)])
def test_parse_seeds_refuses(text):
    with pytest.raises(ValueError, match="--seeds"):
        tune.parse_seeds(text)


@pytest.mark.parametrize(
    ("space", "words"),
    [
        ({"gamma": {"kind": "float", "low": 0.9, "high": 0.5}}, "low < high"),
        ({"ent_coef": {"kind": "float", "low": 0.0, "high": 0.1, "log": True}}, "low > 0"),
        ({"n_steps": {"kind": "categorical", "choices": []}}, "non-empty list"),
        ({"n_steps": {"kind": "grid"}}, "kind must be"),
        ({}, "non-empty dict"),
    ],
)
def test_check_space_refuses_a_malformed_space(space, words):
    with pytest.raises(ValueError, match=words):
        tune.check_space(space)


@pytest.mark.parametrize("algo", ["ppo", "sac", "td3"])
def test_each_search_space_is_valid_and_holds_the_defaults_of_every_task(algo):
    from agents.algorithms import ALGORITHMS
    from agents.hyperparams import HYPERPARAMS

    assert set(tune.SEARCH_SPACES) == set(ALGORITHMS)  # every algorithm of --algo has a space
    space = tune.SEARCH_SPACES[algo]
    tune.check_space(space)
    for task, defaults in HYPERPARAMS[algo].items():
        for key, dim in space.items():
            assert dim["why"]
            default = defaults
            for part in key.split("."):
                default = default[part]
            if dim["kind"] == "categorical":
                assert default in [dim.get("values", {}).get(c, c) for c in dim["choices"]], (task, key)
            elif key != "ent_coef":  # PPO's is 0 by default, outside any log range
                assert dim["low"] <= default <= dim["high"], (task, key)


def test_a_residual_sac_search_draws_from_the_sac_space_and_trains_that_policy(tmp_path):
    argv = ["search", "--algo", "sac", "--trials", "1", "--pruner", "none", "--out", str(tmp_path), *TINY,
            "--residual-scale", "0.3,0,0", "--frame-stack", "2",
            "--hyperparams", "learning_starts=16", "buffer_size=1000", "batch_size=16"]  # fmt: skip
    assert tune.main(argv) == 0
    (trial,) = slot_trials(load(tmp_path, "search-sac-thrust_tracking"))
    assert trial.state.name == "COMPLETE"
    assert set(trial.params) == set(tune.SEARCH_SPACES["sac"]) - {"learning_starts", "batch_size"}
    cfg = json.loads((Path(trial.user_attrs["run_dir"]) / "run_config.json").read_text())
    assert cfg["algo"] == "sac" and cfg["hyperparams"]["learning_starts"] == 16
    assert cfg["residual_scale"] == [0.3, 0.0, 0.0] and cfg["frame_stack"] == 2
    assert cfg["hyperparams"]["gamma"] == trial.params["gamma"]


def test_bad_options_are_one_line_errors(tmp_path, capsys):
    for argv, words in (
        (["seeds", "--seeds", "0-x", "--out", str(tmp_path), *TINY], "--seeds"),
        (["search", "--trials", "2", "--out", str(tmp_path), *TINY, "--hyperparams", "gamma=2"], "gamma"),
        (["search", "--trials", "2", "--out", str(tmp_path), *TINY, "--storage", "nonsense"], "--storage"),
        (["search", "--trials", "0", "--out", str(tmp_path), *TINY], "--trials"),
    ):
        with pytest.raises(SystemExit) as exc:
            tune.main(argv)
        err = capsys.readouterr().err
        assert exc.value.code == 2 and len(err.strip().splitlines()) == 1 and words in err, err
    assert not (tmp_path / "optuna.db").exists()  # refused before the storage was made
