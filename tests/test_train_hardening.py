"""Hardening of train.py (issue 17, item 2): atomic checkpoint commits, SIGINT / SIGTERM, refusing an
inconsistent checkpoint, and bad arguments as one-line errors (exit status 2) before training starts.

The commit logic is tested on stand-in objects (no torch), with crashes simulated by ``os._exit`` in a
subprocess at every phase of a commit; the trainer on the tiny configuration of tests/test_agents.py.
``test_kill_train_trials`` (slow) runs a few trials of benchmarks/kill_train.py.
"""

import hashlib
import importlib.util
import json
import os
import pickle
import shutil
import signal
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest
from stable_baselines3.common.callbacks import BaseCallback

from agents import checkpoints as ck
from agents import stopping
from agents import train as tr
from agents.checkpoints import InconsistentCheckpointError, resolve_model_files, verify_checkpoint

ROOT = Path(__file__).resolve().parents[1]
TINY_ENV = ["config.n_chordwise=4", "config.n_spanwise=4", "config.n_elements=4", "steps_per_cycle=16",
            "spin_up_cycles=0.5", "frequency_range_hz=(12.0,13.0)", "cycles_per_step=0.25"]  # fmt: skip
TINY_HP = ["n_steps=32", "batch_size=32", "n_epochs=2"]
QUIET = ["--no-progress-bar", "--verbose", "0", "--no-tensorboard"]


def train_argv(out, *extra, timesteps=64, checkpoint_freq=32):
    return ["--timesteps", str(timesteps), "--n-envs", "1", "--seed", "0", "--out", str(out),
            "--env-kwargs", *TINY_ENV, "--hyperparams", *TINY_HP, "--max-episode-steps", "8", *QUIET,
            "--eval-freq", "0", "--checkpoint-freq", str(checkpoint_freq), *extra]  # fmt: skip


def resume_argv(path, *extra, timesteps=32):
    return ["--resume", str(path), "--timesteps", str(timesteps), *QUIET, "--eval-freq", "0",
            "--checkpoint-freq", "0", *extra]  # fmt: skip


def manifest(folder, name=ck.MANIFEST):
    return json.loads((Path(folder) / name).read_text())


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    """A finished tiny run: 64 steps, checkpoints at 32 and 64."""
    out = tmp_path_factory.mktemp("hardening") / "run"
    assert tr.main(train_argv(out)) == 0
    return out


@pytest.fixture
def run_copy(run, tmp_path):
    dst = tmp_path / "run"
    shutil.copytree(run, dst)  # copies: the familiar names and the committed copies are separate files
    return dst


def replace_file(path, data: bytes):
    """Give ``path`` new content as a new file (as a non-atomic save of the old train.py would)."""
    tmp = path.with_name(path.name + ".new")
    tmp.write_bytes(data)
    os.replace(tmp, path)


# ---------------------------------------------------------------------------- the commit itself
class FakeModel:
    """Stands in for an SB3 model: a step count and bytes that ``save`` writes."""

    def __init__(self, steps, payload):
        self.num_timesteps = steps
        self.payload = payload

    def save(self, fh):
        fh.write(self.payload)


def read_pair(ckpt):
    return ckpt.model.read_bytes(), pickle.loads(ckpt.vec_normalize.read_bytes())


def test_commit_records_names_sizes_hashes_and_steps_and_cleans_up(tmp_path):
    ck.commit_checkpoint(tmp_path, FakeModel(100, b"model-100"), {"stats": 100})
    m = manifest(tmp_path)
    assert m["num_timesteps"] == 100 and m["model"]["name"] == "model.zip"
    assert m["model"]["size"] == 9 and m["model"]["sha256"] == hashlib.sha256(b"model-100").hexdigest()
    assert m["vec_normalize"]["name"] == "vecnormalize.pkl"
    ckpt = verify_checkpoint(resolve_model_files(tmp_path))
    assert ckpt.model == tmp_path / "model.zip" and ckpt.num_timesteps == 100
    assert read_pair(ckpt) == (b"model-100", {"stats": 100})
    ck.commit_checkpoint(tmp_path, FakeModel(200, b"model-200"), {"stats": 200})
    assert read_pair(verify_checkpoint(resolve_model_files(tmp_path))) == (b"model-200", {"stats": 200})
    assert len(list((tmp_path / ck.DATA_DIR).iterdir())) == 2  # the previous commit's files are gone
    assert not list(tmp_path.glob(".*.tmp"))


CRASH = textwrap.dedent("""
    import os, sys
    sys.path.insert(0, {root!r})
    from agents import checkpoints as ck

    class M:
        num_timesteps = 200
        def save(self, fh):
            fh.write(b"model-200")

    phase = sys.argv[1]
    ck._COMMIT_HOOK = lambda p: os._exit(7) if p == phase else None  # the process dies there
    ck.commit_checkpoint({folder!r}, M(), {{"stats": 200}})
""")


@pytest.mark.parametrize(("phase", "survivor"), [
    ("model", 100),  # the new model written, not its statistics
    ("vec_normalize", 100),  # both written, no manifest yet
    ("manifest", 200),  # committed, the familiar names still the old files
    ("alias:model.zip", 200),  # model.zip new, vecnormalize.pkl old
    ("alias:vecnormalize.pkl", 200),
])  # fmt: skip
def test_a_crash_at_any_phase_of_a_commit_leaves_a_consistent_pair(tmp_path, phase, survivor):
    ck.commit_checkpoint(tmp_path, FakeModel(100, b"model-100"), {"stats": 100})
    script = CRASH.format(root=str(ROOT), folder=str(tmp_path))
    assert subprocess.run([sys.executable, "-c", script, phase], timeout=60).returncode == 7
    ckpt = verify_checkpoint(resolve_model_files(tmp_path))
    assert ckpt.num_timesteps == survivor
    assert read_pair(ckpt) == (f"model-{survivor}".encode(), {"stats": survivor})
    # the next commit clears the crashed one's leftovers
    ck.commit_checkpoint(tmp_path, FakeModel(300, b"model-300"), {"stats": 300})
    assert read_pair(verify_checkpoint(resolve_model_files(tmp_path))) == (b"model-300", {"stats": 300})
    assert len(list((tmp_path / ck.DATA_DIR).iterdir())) == 2 and not list(tmp_path.glob(".*.tmp"))


def test_an_exception_while_writing_the_statistics_keeps_the_previous_commit(tmp_path):
    class Unpicklable:
        def __reduce__(self):
            raise RuntimeError("simulated failure while writing the statistics")

    ck.commit_checkpoint(tmp_path, FakeModel(100, b"model-100"), {"stats": 100})
    with pytest.raises(RuntimeError, match="simulated"):
        ck.commit_checkpoint(tmp_path, FakeModel(200, b"model-200"), Unpicklable())
    assert read_pair(verify_checkpoint(resolve_model_files(tmp_path))) == (b"model-100", {"stats": 100})
    assert len(list((tmp_path / ck.DATA_DIR).iterdir())) == 2


def test_signals_during_a_commit_are_deferred(tmp_path, monkeypatch):
    assert stopping.install()
    try:
        monkeypatch.setattr(ck, "_COMMIT_HOOK", lambda p: os.kill(os.getpid(), signal.SIGINT))
        ck.commit_checkpoint(tmp_path, FakeModel(100, b"model-100"), {"stats": 100})  # no KeyboardInterrupt
        assert stopping.stop_requested() and stopping.exit_code() == 130
    finally:
        stopping.uninstall()
    assert read_pair(verify_checkpoint(resolve_model_files(tmp_path))) == (b"model-100", {"stats": 100})


def test_a_corrupt_manifest_or_a_missing_one_in_a_manifest_run_is_refused(tmp_path):
    ck.commit_checkpoint(tmp_path, FakeModel(100, b"model-100"), {"stats": 100})
    (tmp_path / ck.MANIFEST).write_text("{")
    with pytest.raises(InconsistentCheckpointError, match="corrupt"):
        verify_checkpoint(resolve_model_files(tmp_path))
    (tmp_path / ck.MANIFEST).unlink()
    (tmp_path / ck.RUN_CONFIG).write_text(json.dumps({"checkpoint_format": 1}))
    with pytest.raises(InconsistentCheckpointError, match="no manifest"):
        verify_checkpoint(resolve_model_files(tmp_path))


# ---------------------------------------------------------------------------- the trainer's files
def test_every_save_of_a_run_is_a_committed_pair(run):
    cfg = json.loads((run / "run_config.json").read_text())
    assert cfg["status"] == "finished" and cfg["checkpoint_format"] == ck.CHECKPOINT_FORMAT
    top = verify_checkpoint(resolve_model_files(run))
    assert top.manifest == run / "checkpoint.json" and top.num_timesteps == cfg["num_timesteps"] == 64
    for n in (32, 64):
        c = verify_checkpoint(resolve_model_files(run / "checkpoints" / f"ppo_{n}_steps.zip"))
        assert c.num_timesteps == n and c.vec_normalize.name == f"ppo_vecnormalize_{n}_steps.pkl"
    assert not list(run.rglob("*.tmp"))


def test_resume_after_a_crash_between_model_and_statistics_uses_the_committed_pair(run_copy, capsys):
    # an interrupted save replaced model.zip (by the 32-step model) but not the statistics
    replace_file(run_copy / "model.zip", (run_copy / "checkpoints" / "ppo_32_steps.zip").read_bytes())
    assert tr.main(resume_argv(run_copy)) == 0
    assert "does not match" in capsys.readouterr().err  # it says it used the committed copy
    cfg = json.loads((run_copy / "run_config.json").read_text())
    assert cfg["sessions"][1]["start_num_timesteps"] == 64 and cfg["status"] == "finished"  # not 32


def test_resume_refuses_a_model_with_stale_statistics(run_copy, capsys):
    stale = (run_copy / "checkpoints" / "ppo_vecnormalize_32_steps.pkl").read_bytes()
    replace_file(run_copy / "vecnormalize.pkl", stale)
    for data in (run_copy / ck.DATA_DIR).glob("vecnormalize.pkl.*"):
        replace_file(data, stale)  # no committed copy to fall back on
    with pytest.raises(SystemExit) as exc:
        tr.main(resume_argv(run_copy))
    err = capsys.readouterr().err
    assert exc.value.code == 2 and len(err.strip().splitlines()) == 1
    assert "--resume" in err and "vecnormalize.pkl" in err and "checkpoint.json" in err
    assert json.loads((run_copy / "run_config.json").read_text())["status"] == "finished"  # untouched


def test_overwrite_removes_the_old_runs_checkpoints(run_copy):
    assert (run_copy / "checkpoints" / "ppo_64_steps.zip").is_file()
    assert tr.main(train_argv(run_copy, "--overwrite", timesteps=32, checkpoint_freq=0)) == 0
    assert not list((run_copy / "checkpoints").glob("ppo_*"))  # none of the old run's is left to pair
    assert verify_checkpoint(resolve_model_files(run_copy)).num_timesteps == 32


# ---------------------------------------------------------------------------- signals
class SignalAt(BaseCallback):
    """Send ``sig`` to this process ``times`` times once ``n`` env steps are done."""

    def __init__(self, n, sig, times=1):
        super().__init__()
        self.n, self.sig, self.times, self.sent = n, sig, times, False

    def _on_step(self):
        if not self.sent and self.num_timesteps >= self.n:
            self.sent = True
            for _ in range(self.times):
                os.kill(os.getpid(), self.sig)
        return True


def test_two_sigints_stop_training_and_commit_a_resumable_checkpoint(tmp_path, capsys):
    out = tmp_path / "int"
    code = tr.main(train_argv(out, timesteps=100_000), callbacks=[SignalAt(40, signal.SIGINT, times=2)])
    assert code == 130 and "--resume" in capsys.readouterr().err
    cfg = json.loads((out / "run_config.json").read_text())
    assert cfg["status"] == "interrupted" and cfg["sessions"][0]["signal"] == "SIGINT"
    assert 40 <= cfg["num_timesteps"] <= 41  # stopped at the next step
    assert verify_checkpoint(resolve_model_files(out)).num_timesteps == cfg["num_timesteps"]
    assert tr.main(resume_argv(out)) == 0
    assert json.loads((out / "run_config.json").read_text())["status"] == "finished"
    assert not stopping.installed()  # main restored the previous handlers


def test_a_signal_during_the_final_commit_does_not_corrupt_it(tmp_path, monkeypatch):
    out = tmp_path / "late"
    hits = []

    def hook(phase):  # two Ctrl-C presses while the final checkpoint is being written
        if phase == "model" and not hits:
            hits.append(phase)
            os.kill(os.getpid(), signal.SIGINT)
            os.kill(os.getpid(), signal.SIGINT)

    monkeypatch.setattr(ck, "_COMMIT_HOOK", hook)
    assert tr.main(train_argv(out, timesteps=32, checkpoint_freq=0)) == 0  # training had finished
    ckpt = verify_checkpoint(resolve_model_files(out))
    assert hits and ckpt.num_timesteps == 32
    assert json.loads((out / "run_config.json").read_text())["status"] == "finished"


SIGTERM_DRIVER = textwrap.dedent("""
    import os, signal, sys
    sys.path.insert(0, {root!r})
    from stable_baselines3.common.callbacks import BaseCallback
    from agents import train

    class Term(BaseCallback):
        def _on_step(self):
            if self.num_timesteps == 40:
                os.kill(os.getpid(), signal.SIGTERM)
            return True

    sys.exit(train.main(sys.argv[1:], callbacks=[Term()]))
""")


def test_sigterm_commits_a_checkpoint_and_exits_143(tmp_path):
    out = tmp_path / "term"
    script = SIGTERM_DRIVER.format(root=str(ROOT))
    res = subprocess.run([sys.executable, "-c", script, *train_argv(out, timesteps=100_000)], cwd=ROOT,
                         capture_output=True, text=True, timeout=300)  # fmt: skip
    assert res.returncode == 143, res.stderr[-2000:]
    assert "Traceback" not in res.stderr
    cfg = json.loads((out / "run_config.json").read_text())
    assert cfg["status"] == "interrupted" and cfg["sessions"][0]["signal"] == "SIGTERM"
    assert verify_checkpoint(resolve_model_files(out)).num_timesteps == cfg["num_timesteps"] in (40, 41)


# ---------------------------------------------------------------------------- bad arguments
def _legacy(folder):
    """Make a run folder look like one written before manifests."""
    (folder / "checkpoint.json").unlink()
    shutil.rmtree(folder / ck.DATA_DIR)
    cfg = json.loads((folder / "run_config.json").read_text())
    cfg.pop("checkpoint_format")
    (folder / "run_config.json").write_text(json.dumps(cfg))


def _both_copies(folder, name, data):
    replace_file(folder / name, data)
    for p in (folder / ck.DATA_DIR).glob(f"{name}.*"):
        replace_file(p, data)


BAD_RESUMES = {
    "legacy run, corrupt model.zip": (lambda d: (_legacy(d), replace_file(d / "model.zip", b"no zip")), None),
    "legacy run, corrupt vecnormalize.pkl": (
        lambda d: (_legacy(d), replace_file(d / "vecnormalize.pkl", b"no pickle")),
        None,
    ),
    "model.zip truncated, committed copy too": (
        lambda d: _both_copies(d, "model.zip", (d / "model.zip").read_bytes()[:1000]),
        None,
    ),
    "vecnormalize.pkl corrupt, committed copy too": (
        lambda d: _both_copies(d, "vecnormalize.pkl", b"garbage"),
        None,
    ),
    "manifest deleted": (lambda d: (d / "checkpoint.json").unlink(), None),
    "no committed checkpoint yet": (
        lambda d: [(d / n).unlink() for n in ("model.zip", "checkpoint.json")],
        None,
    ),  # fmt: skip
    "network change": (lambda d: None, ["--hyperparams", "policy_kwargs.net_arch=[8]"]),
    "bad env kwargs": (lambda d: None, ["--env-kwargs", "steps_per_cycle=3"]),
    "other task": (lambda d: None, ["--task", "tradeoff"]),
}


@pytest.mark.parametrize("case", list(BAD_RESUMES))
def test_bad_resumes_are_one_line_errors_before_training(case, run_copy, capsys):
    damage, extra = BAD_RESUMES[case]
    damage(run_copy)
    before = (run_copy / "run_config.json").read_bytes()
    with pytest.raises(SystemExit) as exc:
        tr.main(resume_argv(run_copy, *(extra or [])))
    err = capsys.readouterr().err
    assert exc.value.code == 2 and len(err.strip().splitlines()) == 1, err
    assert err.startswith("train.py: error: --") and "Traceback" not in err
    assert (run_copy / "run_config.json").read_bytes() == before  # nothing started


BAD_ARGS = [
    (["--timesteps", "1e400"], "--timesteps"),
    (["--timesteps", "1.5"], "--timesteps"),
    (["--n-envs", "100000"], "--n-envs"),
    (["--seed", "-1"], "--seed"),
    (["--seed", str(2**40)], "--seed"),
    (["--torch-threads", "100000000"], "--torch-threads"),
    (["--out", "/proc/x/run"], "--out"),
    (["--out", "FILE"], "--out"),
    (["--out", "FILE/sub"], "--out"),
    (["--env-id", "Bogus-v0"], "--env-id"),
    (["--env-id", "nomodule_xyz:X-v0"], "--env-id"),
    (["--env-kwargs", "bogus=1"], "--env-kwargs"),
    (["--env-kwargs", "fidelity=bogus"], "--env-kwargs"),
    (["--env-kwargs", "cycles_per_step=0"], "--env-kwargs"),
    (["--env-kwargs", "config.n_chordwise=0"], "--env-kwargs"),
    (["--env-kwargs", "task=x"], "--env-kwargs"),
    (["--hyperparams", "n_steps=0"], "n_steps must be an integer in [1, "),
    (["--hyperparams", "n_steps=1"], "n_steps * n_envs"),
    (["--hyperparams", "batch_size=1"], "batch_size must be an integer in [2, "),
    (["--hyperparams", "n_epochs=0"], "n_epochs"),
    (["--hyperparams", "learning_rate=abc"], "learning_rate"),
    (["--hyperparams", "learning_rate=-1"], "learning_rate"),
    (["--hyperparams", "clip_range=0"], "clip_range"),
    (["--hyperparams", "gae_lambda=2"], "gae_lambda"),
    (["--hyperparams", "policy=Bogus"], "policy"),
    (["--hyperparams", "policy_kwargs.net_arch=bogus"], "net_arch"),
    (["--hyperparams", "normalize.clip_obs=-1"], "clip_obs"),
    (["--device", "bogus"], "--device"),
]


@pytest.mark.parametrize(("extra", "expected"), BAD_ARGS, ids=[" ".join(a) for a, _ in BAD_ARGS])
def test_bad_arguments_are_one_line_errors_before_training(extra, expected, tmp_path, capsys):
    (tmp_path / "FILE").write_text("x")
    extra = [str(tmp_path / a) if a.startswith("FILE") else a for a in extra]
    out = tmp_path / "out"
    argv = train_argv(out)
    if "--out" in extra:
        i = argv.index("--out")
        del argv[i : i + 2]
    with pytest.raises(SystemExit) as exc:
        tr.main([*argv, *extra])
    err = capsys.readouterr().err
    assert exc.value.code == 2 and len(err.strip().splitlines()) == 1, err
    assert expected in err and extra[0] in err
    assert not out.exists()  # validated before anything was written


def test_the_script_prints_one_line_and_no_traceback():
    res = subprocess.run([sys.executable, str(ROOT / "train.py"), "--timesteps", "64", "--out", "/proc/x/y",
                          "--env-kwargs", "bogus=1"], cwd=ROOT, capture_output=True, text=True,
                         timeout=120)  # fmt: skip
    assert res.returncode == 2 and res.stderr.count("\n") == 1 and "Traceback" not in res.stderr
    assert res.stderr.startswith("train.py: error: --env-kwargs")


# ---------------------------------------------------------------------------- the kill test
@pytest.mark.slow
def test_kill_train_trials(tmp_path):
    spec = importlib.util.spec_from_file_location("kill_train", ROOT / "benchmarks" / "kill_train.py")
    kill_train = importlib.util.module_from_spec(spec)
    sys.modules["kill_train"] = kill_train  # its dataclass looks its module up there
    spec.loader.exec_module(kill_train)
    results = kill_train.run_trials(trials=4, seed=11, timesteps=256, workdir=tmp_path, log=lambda s: None)
    print(kill_train.summarize(results))
    assert all(t.resumable for t in results), [t for t in results if not t.resumable]
