"""Kill test of train.py: signal tiny training runs at random moments, then check that they resume.

Each trial starts ``train.py`` (the fast fidelity, a few hundred timesteps, periodic evaluation and
checkpoints on, so that signals also land in those commits), either as a fresh run or as a ``--resume``
session of a finished run, and after a random delay sends it either SIGINT twice 5-50 ms apart (Ctrl-C
pressed twice) or SIGTERM, to the trainer alone or to its whole process group (as a terminal's Ctrl-C
does: the env workers get it too). The delay is drawn from [0.1 s, 80 % of the run's duration] (half of
them from 40-80 %), so signals land during start-up, training, checkpoint commits and the final save.
Then the trial checks that

* the process exited by itself (no hang) without a traceback, with status 130 (SIGINT), 143 (SIGTERM)
  or 0 (it had finished before the signal);
* the run folder is resumable: ``train.py --resume DIR --timesteps 64`` exits 0, marks the run
  ``finished``, and its model and statistics are the pair the manifest committed.

It prints one line per trial and a summary (trials, resumable, by signal kind and by session)::

    python benchmarks/kill_train.py --trials 24 --seed 0

``tests/test_train_hardening.py`` runs a few trials (marked slow). Exit status 0 when every trial was
resumable, 1 otherwise.
"""

from __future__ import annotations

import argparse
import json
import os
import random
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from collections import Counter
from dataclasses import asdict, dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

KINDS = ("2xSIGINT", "SIGTERM")
MODES = ("fresh", "resume")
TARGETS = ("process", "group")


def tiny_args(timesteps: int, n_envs: int) -> list[str]:
    """train.py arguments of a tiny run on the fast fidelity (about 2-4 s of training on one core)."""
    return ["--timesteps", str(timesteps), "--n-envs", str(n_envs), "--seed", "0",
            "--env-kwargs", "fidelity=fast", "--max-episode-steps", "16",
            "--hyperparams", "n_steps=64", "batch_size=32", "n_epochs=2",
            "--eval-freq", "128", "--eval-episodes", "1", "--checkpoint-freq", "128",
            "--no-progress-bar", "--verbose", "0", "--no-tensorboard"]  # fmt: skip


@dataclass
class Trial:
    """The outcome of one trial."""

    index: int
    kind: str
    mode: str
    target: str
    n_envs: int
    delay_s: float
    exit_status: int | None = None
    traceback: bool = False
    hung: bool = False
    status: str | None = None
    num_timesteps: int | None = None
    new_steps: int | None = None
    resume_status: int | None = None
    resumable: bool = False
    detail: str = ""


def _train_cmd(args: list[str]) -> list[str]:
    return [sys.executable, str(ROOT / "train.py"), *args]


def _run(args: list[str], timeout: float) -> subprocess.CompletedProcess:
    return subprocess.run(_train_cmd(args), cwd=ROOT, capture_output=True, text=True, timeout=timeout)


def _signal_run(args: list[str], kind: str, target: str, delay: float, gap: float, timeout: float):
    """Start train.py (in a new session: its own process group) and signal it after ``delay`` s.

    :return: (exit status, or None when it hung; its stderr; whether it hung).
    """
    proc = subprocess.Popen(_train_cmd(args), cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                            text=True, start_new_session=True)  # fmt: skip

    def send(sig: int) -> None:
        try:
            if target == "group":
                os.killpg(proc.pid, sig)
            else:
                proc.send_signal(sig)
        except (ProcessLookupError, PermissionError):  # it had finished already
            pass

    time.sleep(delay)
    if kind == "2xSIGINT":
        send(signal.SIGINT)
        time.sleep(gap)
        send(signal.SIGINT)
    else:
        send(signal.SIGTERM)
    try:
        _, err = proc.communicate(timeout=timeout)
        return proc.returncode, err, False
    except subprocess.TimeoutExpired:
        proc.kill()
        _, err = proc.communicate()
        return None, err, True


def _check_resumable(run_dir: Path, timeout: float) -> tuple[int | None, bool, str]:
    """Resume ``run_dir`` for 64 steps; return (exit status, resumable, detail)."""
    from agents.checkpoints import resolve_checkpoint

    if not (run_dir / "run_config.json").is_file():
        return None, False, "no run_config.json"
    try:
        res = _run(["--resume", str(run_dir), "--timesteps", "64", "--no-progress-bar", "--verbose", "0",
                    "--no-tensorboard"], timeout)  # fmt: skip
    except subprocess.TimeoutExpired:
        return None, False, "resume hung"
    if res.returncode != 0:
        lines = res.stderr.strip().splitlines()
        return res.returncode, False, f"resume failed: {lines[-1] if lines else ''}"
    cfg = json.loads((run_dir / "run_config.json").read_text())
    if cfg.get("status") != "finished":
        return res.returncode, False, f"resume left status {cfg.get('status')!r}"
    try:
        ckpt = resolve_checkpoint(run_dir)
    except (ValueError, FileNotFoundError) as exc:
        return res.returncode, False, f"after resume: {exc}"
    if ckpt.manifest is None or ckpt.num_timesteps != cfg.get("num_timesteps"):
        return res.returncode, False, "after resume: manifest and run_config disagree"
    return res.returncode, True, ""


def _timed_run(args: list[str], timeout: float) -> float:
    t0 = time.perf_counter()
    res = _run(args, timeout)
    if res.returncode != 0:
        raise RuntimeError(f"calibration run failed ({res.returncode}): {res.stderr.strip()[-500:]}")
    return time.perf_counter() - t0


def run_trials(trials: int = 24, seed: int = 0, timesteps: int = 512, workdir: Path | None = None,
               timeout: float = 180.0, log=print) -> list[Trial]:  # fmt: skip
    """Run the kill test.

    :param trials: number of trials (signal kinds and sessions alternate; n_envs and delays are random).
    :param seed: seed of the random choices.
    :param timesteps: timesteps of each signalled run.
    :param workdir: folder for the run folders (None: a temporary folder, removed afterwards).
    :param timeout: seconds after which a signalled run or a resume counts as hung.
    :param log: called with one line per trial.
    :return: the trials.
    """
    rng = random.Random(seed)
    tmp = None
    if workdir is None:
        tmp = tempfile.mkdtemp(prefix="kill_train_")
        workdir = Path(tmp)
    workdir = Path(workdir)
    workdir.mkdir(parents=True, exist_ok=True)
    try:
        # a finished run for the --resume sessions, and the durations the delays are drawn from
        base = workdir / "base"
        shutil.rmtree(base, ignore_errors=True)
        durations = {}
        for n_envs in (1, 2):
            out = workdir / f"calib_{n_envs}"
            shutil.rmtree(out, ignore_errors=True)
            fresh = [*tiny_args(timesteps, n_envs), "--out", str(out)]
            durations[("fresh", n_envs)] = _timed_run(fresh, timeout)
            t0 = time.perf_counter()
            res = _run(["--resume", str(out), "--timesteps", str(timesteps), "--no-progress-bar", "--verbose",
                        "0", "--no-tensorboard"], timeout)  # fmt: skip
            if res.returncode != 0:
                raise RuntimeError(f"calibration resume failed: {res.stderr.strip()[-500:]}")
            durations[("resume", n_envs)] = time.perf_counter() - t0
            shutil.rmtree(out, ignore_errors=True)
        _timed_run([*tiny_args(timesteps, 1), "--out", str(base)], timeout)
        base_steps = json.loads((base / "run_config.json").read_text())["num_timesteps"]
        log("durations of unsignalled runs (s): " + ", ".join(f"{m} n_envs={n}: {d:.1f}"
                                                             for (m, n), d in durations.items()))  # fmt: skip
        results = []
        for i in range(trials):
            kind = KINDS[i % len(KINDS)]
            mode = MODES[(i // len(KINDS)) % len(MODES)]
            n_envs = rng.choice((1, 2))
            target = rng.choice(TARGETS)
            # half the signals anywhere in the run, half late in it (training and the saves); not in the
            # last 20 % of the unsignalled run's time, where most runs have already finished
            d = durations[(mode, n_envs)]
            delay = rng.uniform(0.1, 0.8 * d) if rng.random() < 0.5 else rng.uniform(0.4 * d, 0.8 * d)
            gap = rng.uniform(0.005, 0.05)
            run_dir = workdir / f"trial_{i:03d}"
            shutil.rmtree(run_dir, ignore_errors=True)
            if mode == "fresh":
                args = [*tiny_args(timesteps, n_envs), "--out", str(run_dir)]
            else:
                shutil.copytree(base, run_dir)
                args = ["--resume", str(run_dir), "--timesteps", str(timesteps), "--n-envs", str(n_envs),
                        "--no-progress-bar", "--verbose", "0", "--no-tensorboard"]  # fmt: skip
            t = Trial(i, kind, mode, target, n_envs, round(delay, 3))
            t.exit_status, err, t.hung = _signal_run(args, kind, target, delay, gap, timeout)
            t.traceback = "Traceback" in err
            cfg_path = run_dir / "run_config.json"
            if cfg_path.is_file():
                cfg = json.loads(cfg_path.read_text())
                t.status, t.num_timesteps = cfg.get("status"), cfg.get("num_timesteps")
                start = 0 if mode == "fresh" else base_steps
                t.new_steps = None if t.num_timesteps is None else t.num_timesteps - start
            expected = {0, 130} if kind == "2xSIGINT" else {0, 143}
            problems = []
            if t.hung:
                problems.append("hung")
            elif t.exit_status not in expected:
                problems.append(f"exit status {t.exit_status}")
            if t.traceback:
                problems.append("traceback: " + err.strip().splitlines()[-1])
            t.resume_status, ok, detail = _check_resumable(run_dir, timeout)
            t.resumable = ok and not problems
            t.detail = "; ".join([*problems, detail] if detail else problems)
            results.append(t)
            verdict = "resumable" if t.resumable else "NOT resumable"
            log(f"trial {i:3d} {kind:8s} {mode:6s} to {target:7s} n_envs={n_envs} delay={delay:5.2f}s "
                f"exit={t.exit_status} "
                f"status={t.status} steps={t.num_timesteps} -> {verdict}"
                f"{' (' + t.detail + ')' if t.detail else ''}")  # fmt: skip
            shutil.rmtree(run_dir, ignore_errors=True)
        return results
    finally:
        if tmp is not None:
            shutil.rmtree(tmp, ignore_errors=True)


def summarize(results: list[Trial]) -> str:
    """The summary lines: trials, resumable, by signal kind, session, target and n_envs, exit statuses."""
    n = len(results)
    ok = sum(t.resumable for t in results)
    lines = [f"kill_train: {n} trials, {ok} resumable ({100.0 * ok / max(n, 1):.0f} %)"]
    groups = (("by signal", "kind", KINDS), ("by session", "mode", MODES), ("by target", "target", TARGETS),
              ("by n_envs", "n_envs", (1, 2)))  # fmt: skip
    for label, key, values in groups:
        parts = []
        for v in values:
            sel = [t for t in results if getattr(t, key) == v]
            parts.append(f"{v} {sum(t.resumable for t in sel)}/{len(sel)}")
        lines.append(f"  {label}: " + ", ".join(parts))
    statuses = Counter(t.exit_status for t in results)
    lines.append("  exit statuses: " + ", ".join(f"{k}: {v}" for k, v in sorted(statuses.items(), key=str))
                 + " (0: finished before the signal)")  # fmt: skip
    stopped = [t for t in results if t.status == "interrupted"]
    early = [t for t in stopped if not t.new_steps]
    finished = sum(t.status == "finished" for t in results)
    lines.append(f"  where the signal landed: {len(stopped) - len(early)} during training (new steps at the "
                 f"stop: {sorted(t.new_steps for t in stopped if t.new_steps)}), {len(early)} in start-up "
                 f"(0 new steps), {finished} after training had finished")  # fmt: skip
    lines.append(f"  tracebacks: {sum(t.traceback for t in results)}, hung: {sum(t.hung for t in results)}")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    """Command line: ``--trials``, ``--seed``, ``--timesteps``, ``--workdir``, ``--json``."""
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--trials", type=int, default=24, help="number of trials (default 24)")
    p.add_argument("--seed", type=int, default=0, help="seed of the random kinds, delays, n_envs (default 0)")
    p.add_argument("--timesteps", type=int, default=512, help="timesteps of each signalled run (default 512)")
    p.add_argument("--workdir", type=Path, default=None, help="folder for the runs (default: a temporary)")
    p.add_argument("--json", type=Path, default=None, help="also write the trials to this JSON file")
    args = p.parse_args(argv)
    os.environ.setdefault("PYTHONWARNINGS", "ignore")
    results = run_trials(args.trials, args.seed, args.timesteps, args.workdir)
    print(summarize(results))
    if args.json is not None:
        args.json.write_text(json.dumps([asdict(t) for t in results], indent=1) + "\n")
    return 0 if all(t.resumable for t in results) else 1


if __name__ == "__main__":
    sys.exit(main())
