"""Hardening of ``python -m agents.evaluate`` (issue 17, item 3): commands checked against the env's
ranges, ``--out`` / ``--video`` checked before anything runs, a policy refused on another task than the
one it was trained on, ``--baseline`` needing only the run's ``run_config.json``, and every bad argument
a one-line error with exit status 2. On the tiny configuration of tests/test_agents.py."""

import csv
import json
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from agents import checkpoints as ck
from agents import evaluate as ev
from agents import train as tr

ROOT = Path(__file__).resolve().parents[1]
TINY_ENV = ["config.n_chordwise=4", "config.n_spanwise=4", "config.n_elements=4", "steps_per_cycle=16",
            "spin_up_cycles=0.5", "frequency_range_hz=(12.0,13.0)", "cycles_per_step=0.25"]  # fmt: skip
SHORT = ["--episodes", "1", "--max-episode-steps", "2", "--no-plots"]


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    """A tiny trained tradeoff run (32 steps)."""
    out = tmp_path_factory.mktemp("evalhard") / "run"
    assert tr.main(["--task", "tradeoff", "--timesteps", "32", "--n-envs", "1", "--seed", "0", "--out",
                    str(out), "--env-kwargs", *TINY_ENV, "--hyperparams", "n_steps=32", "batch_size=32",
                    "n_epochs=1",
                    "--max-episode-steps", "8", "--no-progress-bar", "--verbose", "0", "--eval-freq", "0",
                    "--checkpoint-freq", "0"]) == 0  # fmt: skip
    return out


def fails(argv, capsys):
    """Run the command line, expect exit status 2 with one line on stderr; return that line."""
    with pytest.raises(SystemExit) as exc:
        ev.main(argv)
    err = capsys.readouterr().err
    assert exc.value.code == 2, err
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err, err
    assert err.startswith("python -m agents.evaluate: error: ")
    return err


def baseline(tmp_path, *extra):
    return ["--baseline", "constant", "--env-kwargs", *TINY_ENV, "--out", str(tmp_path / "e"), *SHORT, *extra]


# ---------------------------------------------------------------------------- --command and the grid
@pytest.mark.parametrize(("command", "words"), [
    ("45,200,-1", ["THETA0_DEG", "[2, 12] deg", "F_HZ", "[12, 13] Hz", "R_OHM", "got -1"]),
    ("8,12.5,1e9", ["R_OHM", "[100, 1e+08] Ohm", "got 1e+09"]),
    ("nan,12.5,3e4", ["THETA0_DEG", "finite"]),
])  # fmt: skip
def test_command_outside_the_env_ranges_is_a_clear_error(command, words, tmp_path, capsys):
    err = fails(baseline(tmp_path, "--command", command), capsys)
    assert "--command" in err and "math domain" not in err
    for w in words:
        assert w in err
    assert not (tmp_path / "e" / "summary.json").exists()


def test_grid_values_outside_the_env_ranges_are_a_clear_error(tmp_path, capsys):
    err = fails(baseline(tmp_path, "--grid-resistances=-5,3e4"), capsys)
    assert "--grid-resistances" in err and "R_OHM" in err and "got -5" in err


def test_the_default_grid_is_restricted_to_the_env_range(tmp_path):
    # the tiny env's frequencies are 12-13 Hz: of the default 2, 4.5, ..., 12 Hz only 12 is commandable
    assert ev.main(baseline(tmp_path, "--grid-amplitudes", "8", "--grid-resistances", "3e4")) == 0
    with (tmp_path / "e" / "grid.csv").open() as fh:
        rows = list(csv.DictReader(fh))
    assert [float(r["frequency_hz"]) for r in rows] == [12.0]  # not five points clipped to 12 Hz


def test_a_command_inside_the_ranges_still_works(tmp_path):
    assert ev.main(baseline(tmp_path, "--command", "8,12.5,3e4")) == 0
    summary = json.loads((tmp_path / "e" / "summary.json").read_text())
    assert summary["command"] == pytest.approx([8.0, 12.5, 3e4], rel=1e-6)


# ---------------------------------------------------------------------------- outputs
def test_out_must_be_a_writable_folder(tmp_path, capsys):
    afile = tmp_path / "afile"
    afile.write_text("x")
    for out, what in (
        (afile, "not a folder"),
        (afile / "sub", "cannot create"),
        ("/proc/x/y", "cannot create"),
    ):
        argv = ["--baseline", "random", "--env-kwargs", *TINY_ENV, "--out", str(out), *SHORT]
        err = fails(argv, capsys)
        assert "--out" in err and what in err


def test_video_is_checked_before_anything_runs(tmp_path, capsys):
    for video, what in ((tmp_path, "must end in .mp4 or .gif"), (tmp_path / "v.avi", ".mp4 or .gif"),
                        (tmp_path / "afile" / "v.gif", "--video")):  # fmt: skip
        (tmp_path / "afile").write_text("x")
        err = fails(["--baseline", "random", "--env-kwargs", *TINY_ENV, "--out", str(tmp_path / "e"),
                     "--video", str(video), *SHORT], capsys)  # fmt: skip
        assert "--video" in err and what in err
        assert not (tmp_path / "e" / "summary.json").exists()


# ---------------------------------------------------------------------------- the policy's task
def test_a_policy_on_another_task_is_refused_unless_allowed(run, tmp_path, capsys):
    err = fails([str(run), "--task", "thrust_tracking", "--out", str(tmp_path / "e"), *SHORT], capsys)
    assert "'tradeoff'" in err and "run_config.json" in err and "--allow-task-mismatch" in err
    assert not (tmp_path / "e" / "summary.json").exists()
    argv = [
        str(run),
        "--task",
        "thrust_tracking",
        "--allow-task-mismatch",
        "--out",
        str(tmp_path / "e"),
        *SHORT,
    ]
    assert ev.main(argv) == 0
    assert "WARNING" in capsys.readouterr().err
    assert json.loads((tmp_path / "e" / "summary.json").read_text())["env"]["task"] == "thrust_tracking"
    # its own task, given or not, is fine
    assert ev.main([str(run), "--task", "tradeoff", "--out", str(tmp_path / "f"), *SHORT]) == 0


# ---------------------------------------------------------------------------- --baseline MODEL_DIR
def test_baseline_reads_only_the_run_config(run, tmp_path, capsys):
    only_cfg = tmp_path / "only_cfg"
    only_cfg.mkdir()
    shutil.copy(run / "run_config.json", only_cfg / "run_config.json")
    assert ev.main([str(only_cfg), "--baseline", "random", "--out", str(tmp_path / "e"), *SHORT]) == 0
    summary = json.loads((tmp_path / "e" / "summary.json").read_text())
    assert summary["env"]["env_kwargs"]["config"]["n_chordwise"] == 4  # the run's env settings
    err = fails(
        [str(tmp_path / "missing"), "--baseline", "random", "--out", str(tmp_path / "f"), *SHORT], capsys
    )
    assert "MODEL_DIR" in err and "does not exist" in err
    empty = tmp_path / "empty"
    empty.mkdir()
    err = fails([str(empty), "--baseline", "random", "--out", str(tmp_path / "g"), *SHORT], capsys)
    assert "MODEL_DIR" in err and "run_config.json" in err


# ---------------------------------------------------------------------------- the model's files
def test_a_model_with_stale_statistics_is_refused(run, tmp_path, capsys):
    bad = tmp_path / "bad"
    shutil.copytree(run, bad)
    for p in [bad / "vecnormalize.pkl", *(bad / ck.DATA_DIR).glob("vecnormalize.pkl.*")]:
        p.write_bytes(b"other statistics")
    err = fails([str(bad), "--out", str(tmp_path / "e"), *SHORT], capsys)
    assert "MODEL_DIR" in err and "vecnormalize.pkl" in err and "checkpoint.json" in err


def test_a_damaged_familiar_name_falls_back_to_the_committed_copy(run, tmp_path, capsys):
    bad = tmp_path / "bad"
    shutil.copytree(run, bad)
    (bad / "model.zip").write_bytes(b"truncated")
    assert ev.main([str(bad), "--out", str(tmp_path / "e"), *SHORT]) == 0
    assert "committed copy" in capsys.readouterr().err


# ---------------------------------------------------------------------------- other bad arguments
@pytest.mark.parametrize(("extra", "option"), [
    (["--seed", "-1"], "--seed"),
    (["--episodes", "0"], "--episodes"),
    (["--max-episode-steps", "0"], "--max-episode-steps"),
    (["--grid-episodes", "0"], "--grid-episodes"),
    (["--env-id", "Bogus-v0"], "--env-id"),
    (["--env-kwargs", "bogus=1"], "--env-kwargs"),
    (["--env-kwargs", "steps_per_cycle=3"], "--env-kwargs"),
    (["--command", "8,12.5"], "--command"),
])  # fmt: skip
def test_bad_arguments_are_one_line_errors(extra, option, tmp_path, capsys):
    argv = ["--baseline", "constant", "--env-kwargs", *TINY_ENV, "--out", str(tmp_path / "e"), *SHORT, *extra]
    assert option in fails(argv, capsys)


def test_bad_device_for_a_policy(run, tmp_path, capsys):
    assert "--device" in fails([str(run), "--device", "bogus", "--out", str(tmp_path / "e"), *SHORT], capsys)


def test_the_module_prints_one_line_and_no_traceback(tmp_path):
    cmd = [sys.executable, "-m", "agents.evaluate", "--baseline", "constant", "--command", "45,200,-1",
           "--out", str(tmp_path / "e")]  # fmt: skip
    res = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert res.returncode == 2 and res.stderr.count("\n") == 1 and "Traceback" not in res.stderr
    assert "--command" in res.stderr


@pytest.mark.parametrize("suffix", [".mp4", ".gif"])
def test_the_episode_video_shows_the_motion(tmp_path, capsys, suffix):
    """--video records frames within every step (render_mode='rgb_array_list'): an MP4 through
    RecordVideo (the 'video' extra) or a GIF, with several frames per env step."""
    pytest.importorskip("moviepy" if suffix == ".mp4" else "PIL")
    video = tmp_path / f"episode{suffix}"
    argv = ["--baseline", "random", "--env-kwargs", *TINY_ENV, "--out", str(tmp_path / "e"), "--video",
            str(video), "--max-episode-steps", "3", "--episodes", "1", "--no-plots"]  # fmt: skip
    rc = ev.main(argv)
    assert rc == 0 and video.stat().st_size > 5_000
    if suffix == ".gif":
        from PIL import Image

        with Image.open(video) as im:
            assert im.n_frames >= 3 * 2  # 8 frames per cycle x 0.25 cycles per step x 3 steps
