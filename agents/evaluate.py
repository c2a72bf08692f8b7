"""Evaluate a trained policy or a baseline on PiezoTail-v0: ``python -m agents.evaluate --help``.

Deterministic rollouts over N seeded episodes (seeds S, S+1, ...), with the run's VecNormalize
statistics applied to the observations in eval mode (no update, no reward normalisation: the returns
are the env's own rewards). The model and statistics must be the pair the run's manifest committed
(:func:`agents.checkpoints.verify_checkpoint`), and a policy is evaluated on the task it was trained on
unless ``--allow-task-mismatch`` says otherwise (another task's observations mean something else).
Every argument is checked before any rollout: a bad one is one line on stderr and exit status 2.

Writes to ``--out``: ``episodes.csv`` (one row per episode), ``steps.csv`` (every step),
``summary.json`` (settings, episodes, mean and std), ``episode.png`` (the three commands, thrust vs
demand and harvested power over the first episode), ``learning_curve.png`` (from the run's Monitor and
progress CSVs) and, with ``--video``, an MP4 (RecordVideo) or GIF of the first episode.
"""

from __future__ import annotations

import argparse
import contextlib
import csv
import functools
import importlib.util
import json
import os
import sys
import tempfile
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from agents.baselines import DEFAULT_GRID, ConstantPolicy, RandomPolicy, command_problems, grid_search
from agents.checkpoints import (
    RUN_CONFIG,
    find_run_dir,
    load_model,
    load_run_config,
    load_vec_normalize,
    resolve_checkpoint,
    resolve_model_files,
    verify_checkpoint,
)
from agents.cli_utils import (
    OneLineArgumentParser,
    check_output_dir,
    deep_merge,
    int_in_range,
    jsonable,
    one_line,
    parse_kv_pairs,
)
from agents.envs import DEFAULT_ENV_ID, make_env, run_env_args
from agents.rollout import STEP_KEYS, Episode, run_episode, summarize_episode
from agents.rules import rule_for
from piezotail_env.cluster import EXTRA_HINT
from piezotail_env.tasks import TASKS

__all__ = [
    "SB3Policy",
    "build_parser",
    "evaluate",
    "learning_curve",
    "load_policy",
    "main",
    "plot_episode",
    "plot_learning_curve",
    "write_gif",
]

PROG = "python -m agents.evaluate"
#: The grid search's journal in --out (one JSON line per scored command; removed once grid.csv is written).
GRID_JOURNAL = "grid.partial.jsonl"
#: Most --workers of the grid search.
MAX_WORKERS = 1024
EXIT_INTERRUPTED = 130
#: Largest --seed (numpy and Gymnasium take seeds below 2**32; the grid search adds 10000).
MAX_SEED = 2**31 - 1

TABLE_COLUMNS = (
    ("seed", "seed", "{:d}"),
    ("return", "return", "{:.4g}"),
    ("mean_thrust_n", "thrust N", "{:.4g}"),
    ("mean_harvested_power_w", "P_harv W", "{:.4g}"),
    ("mean_input_power_w", "P_in W", "{:.4g}"),
    ("propulsive_efficiency", "eff", "{:.3f}"),
    ("mean_pitch_amplitude_deg", "theta0 deg", "{:.3g}"),
    ("mean_frequency_hz", "f Hz", "{:.3g}"),
    ("geomean_load_resistance_ohm", "R Ohm", "{:.3g}"),
    ("solver_failures", "fails", "{:d}"),
)


class SB3Policy:
    """A trained SB3 model behind the policy protocol, with its observation normalisation.

    :param model: the SB3 model.
    :param vec_normalize: its VecNormalize statistics (switched to eval mode), or None.
    :param deterministic: use the distribution's mode (True) or sample.
    """

    def __init__(self, model, vec_normalize=None, deterministic: bool = True) -> None:
        self.model = model
        self.vec_normalize = vec_normalize
        if vec_normalize is not None:
            vec_normalize.training = False
            vec_normalize.norm_reward = False
        self.deterministic = deterministic

    def predict(self, obs: np.ndarray) -> np.ndarray:
        """The model's action for one raw observation."""
        x = np.asarray(obs, dtype=np.float32)
        if self.vec_normalize is not None:
            x = self.vec_normalize.normalize_obs(x).astype(np.float32)
        action, _ = self.model.predict(x, deterministic=self.deterministic)
        return np.asarray(action, dtype=np.float32)


def load_policy(path: str | Path, env, deterministic: bool = True, device: str = "cpu") -> SB3Policy:
    """Load a trained policy (model zip + VecNormalize statistics; unpickles them: trusted files only).

    :param path: a run folder, a ``best/`` folder or a model ``.zip`` (see
        :func:`agents.checkpoints.resolve_model_files`); the pair is checked against its manifest.
    :param env: the env to evaluate on (its spaces must match the model's).
    :param deterministic: see :class:`SB3Policy`.
    :param device: torch device.
    :return: the policy.
    :raises FileNotFoundError: when the model or its statistics are missing (the message names the path).
    :raises ValueError: when a file is corrupt, the model and statistics are not the committed pair
        (:class:`agents.checkpoints.InconsistentCheckpointError`), or the model does not match the env
        (the message names the path).
    """
    from stable_baselines3.common.vec_env import DummyVecEnv

    files = resolve_checkpoint(path)
    model = load_model(files.model, device=device)
    if model.observation_space.shape != env.observation_space.shape:
        raise ValueError(f"{files.model} expects observations of shape {model.observation_space.shape}, "
                         f"the env gives {env.observation_space.shape}")  # fmt: skip
    venv = DummyVecEnv([lambda: env])  # only to attach the statistics; rollouts use env itself
    return SB3Policy(model, load_vec_normalize(files.vec_normalize, venv), deterministic=deterministic)


def evaluate(env, policy, episodes: int, seed: int, render_first: bool = False) -> list[Episode]:
    """Roll ``policy`` out over ``episodes`` seeded episodes (seeds ``seed + i``).

    :param env: the env (rendering needs ``render_mode="rgb_array"``).
    :param policy: see :class:`agents.rollout.Policy`.
    :param episodes: number of episodes (>= 1).
    :param seed: first seed.
    :param render_first: collect frames of the first episode.
    :return: the episodes.
    """
    if episodes < 1:
        raise ValueError(f"episodes must be >= 1, got {episodes!r}")
    return [run_episode(env, policy, seed + i, render=render_first and i == 0) for i in range(episodes)]


# ---------------------------------------------------------------------------- outputs
def _write_csv(path: Path, rows: list[dict[str, Any]]) -> None:
    if not rows:
        return
    with path.open("w", newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)


def _aggregate(summaries: list[dict[str, Any]]) -> dict[str, dict[str, float]]:
    out = {}
    for key in summaries[0]:
        if key == "seed":
            continue
        values = np.array([float(s[key]) for s in summaries])
        out[key] = {"mean": float(np.mean(values)), "std": float(np.std(values))}
    return out


def format_table(summaries: list[dict[str, Any]]) -> str:
    """A plain-text table of the per-episode figures and their mean.

    :param summaries: rows from :func:`agents.rollout.summarize_episode`.
    :return: the table.
    """
    columns = list(TABLE_COLUMNS)
    if any(float(s["mean_thrust_demand_n"]) != 0.0 for s in summaries):  # thrust_tracking
        columns[3:3] = [("mean_thrust_demand_n", "demand N", "{:.4g}"),
                        ("mean_abs_thrust_error_n", "|T-Td| N", "{:.4g}")]  # fmt: skip
    if any(float(s.get("mean_speed_m_s", 0.0)) != 0.0 for s in summaries):  # cruise
        columns[3:3] = [("mean_speed_m_s", "U m/s", "{:.4g}"),
                        ("mean_abs_speed_error_m_s", "|U-U*| m/s", "{:.4g}")]  # fmt: skip
    header = [title for _, title, _ in columns]
    body = [[fmt.format(int(s[k]) if fmt == "{:d}" else float(s[k])) for k, _, fmt in columns]
            for s in summaries]  # fmt: skip
    agg = _aggregate(summaries)
    body.append(["mean"] + [fmt.replace(":d", ":.3g").format(agg[k]["mean"])
                            for k, _, fmt in columns[1:]])  # fmt: skip
    widths = [max(len(row[i]) for row in [header, *body]) for i in range(len(header))]
    lines = ["  ".join(c.rjust(w) for c, w in zip(row, widths, strict=True)) for row in [header, *body]]
    lines.insert(1, "  ".join("-" * w for w in widths))
    lines.insert(len(lines) - 1, lines[1])
    return "\n".join(lines)


def plot_episode(ep: Episode, path: Path, title: str = "") -> None:
    """Time series of one episode: theta_0 (deg), f (Hz), R (Ohm, log), thrust vs demand (N), harvested
    power (W), against the env step (one step = ``cycles_per_step`` flapping cycles).

    :param ep: the episode.
    :param path: the PNG to write.
    :param title: figure title.
    """
    import matplotlib

    matplotlib.use("Agg", force=False)
    from matplotlib.figure import Figure

    k = np.arange(1, len(ep.steps) + 1)

    def col(key: str) -> np.ndarray:
        return np.array([float(s[key]) for s in ep.steps])

    fig = Figure(figsize=(8, 10))
    axes = fig.subplots(5, 1, sharex=True)
    axes[0].step(k, col("pitch_amplitude_deg"), where="mid")
    axes[0].set_ylabel("theta_0 (deg)")
    axes[1].step(k, col("frequency_hz"), where="mid")
    axes[1].set_ylabel("f (Hz)")
    axes[2].step(k, col("load_resistance_ohm"), where="mid")
    axes[2].set_yscale("log")
    axes[2].set_ylabel("R (Ohm)")
    axes[3].plot(k, col("thrust_n"), "o-", ms=3, label="thrust")
    demand = col("thrust_demand_n")
    if np.any(demand != 0):
        axes[3].plot(k, demand, "--", label="demand")
    axes[3].axhline(0.0, color="0.7", lw=0.8)
    axes[3].set_ylabel("thrust (N)")
    axes[3].legend(loc="best", fontsize=8)
    axes[4].plot(k, col("harvested_power_w") * 1e3, "o-", ms=3, color="C2")
    axes[4].set_ylabel("P_harvested (mW)")
    axes[4].set_xlabel("env step (flapping cycles)")
    fig.suptitle(title or f"episode seed {ep.seed}, return {ep.episode_return:.4g}")
    fig.tight_layout()
    fig.savefig(path, dpi=100)


def _read_monitor(path: Path) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(returns, lengths, wall times) of one SB3 Monitor CSV."""
    with path.open() as fh:
        lines = [ln for ln in fh if not ln.startswith("#")]
    rows = list(csv.DictReader(lines))
    r = np.array([float(x["r"]) for x in rows])
    n = np.array([float(x["l"]) for x in rows])
    t = np.array([float(x["t"]) for x in rows])
    return r, n, t


def learning_curve(run_dir: str | Path) -> dict[str, np.ndarray]:
    """The learning curve of a run folder from its Monitor CSVs (training episode returns) and its SB3
    ``progress.csv`` files (evaluation mean returns), over every session.

    :param run_dir: the run folder (holding ``logs/run_<k>/``).
    :return: ``train_timesteps``, ``train_returns`` (one per finished training episode, x = total env
        steps when it ended) and ``eval_timesteps``, ``eval_returns`` (possibly empty).
    """
    run_dir = Path(run_dir)
    cfg = load_run_config(run_dir)
    starts = {s.get("log_dir"): s.get("start_num_timesteps") for s in cfg.get("sessions", [])}
    xs, ys, ex, ey = [], [], [], []
    offset = 0.0
    for session in sorted((run_dir / "logs").glob("run_*")):
        offset = float(starts.get(str(session.relative_to(run_dir)), offset) or offset)
        parts = [_read_monitor(p) for p in sorted((session / "monitor").glob("*.monitor.csv"))]
        if parts:
            r, n, t = (np.concatenate(a) for a in zip(*parts, strict=True))
            order = np.argsort(t, kind="stable")
            steps = offset + np.cumsum(n[order])
            xs.append(steps)
            ys.append(r[order])
            offset = float(steps[-1]) if steps.size else offset
        progress = session / "progress.csv"
        if progress.is_file():
            with progress.open() as fh:
                for row in csv.DictReader(fh):
                    if row.get("eval/mean_reward") and row.get("time/total_timesteps"):
                        ex.append(float(row["time/total_timesteps"]))
                        ey.append(float(row["eval/mean_reward"]))
    cat = lambda a: np.concatenate(a) if a else np.zeros(0)  # noqa: E731
    return {"train_timesteps": cat(xs), "train_returns": cat(ys), "eval_timesteps": np.array(ex),
            "eval_returns": np.array(ey)}  # fmt: skip


def plot_learning_curve(curve: dict[str, np.ndarray], path: Path, title: str = "learning curve") -> bool:
    """Plot :func:`learning_curve` (training returns, their moving mean, evaluation returns).

    :param curve: from :func:`learning_curve`.
    :param path: the PNG to write.
    :param title: figure title.
    :return: False when there was nothing to plot (no file written).
    """
    if curve["train_returns"].size == 0 and curve["eval_returns"].size == 0:
        return False
    import matplotlib

    matplotlib.use("Agg", force=False)
    from matplotlib.figure import Figure

    fig = Figure(figsize=(7, 4))
    ax = fig.subplots()
    x, y = curve["train_timesteps"], curve["train_returns"]
    if y.size:
        ax.plot(x, y, ".", ms=3, alpha=0.3, color="C0", label="training episodes")
        w = max(1, min(20, y.size // 5))
        ax.plot(x[w - 1:], np.convolve(y, np.ones(w) / w, mode="valid"), color="C0",
                label=f"moving mean ({w})")  # fmt: skip
    if curve["eval_returns"].size:
        ax.plot(curve["eval_timesteps"], curve["eval_returns"], "s-", color="C1",
                label="evaluation (deterministic)")  # fmt: skip
    ax.set_xlabel("environment steps")
    ax.set_ylabel("episode return")
    ax.set_title(title)
    ax.legend(loc="best", fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    return True


def write_gif(frames: list[np.ndarray], path: Path, fps: int) -> bool:
    """Write frames as a GIF with matplotlib's PillowWriter (only if pillow is installed).

    :param frames: RGB uint8 frames.
    :param path: the ``.gif`` to write.
    :param fps: frames per second.
    :return: False (with a message) when pillow is missing or there are no frames.
    """
    if importlib.util.find_spec("PIL") is None:
        print("evaluate: pillow is not installed; skipping the video (pip install pillow)", file=sys.stderr)
        return False
    if not frames:
        print("evaluate: no frames were rendered; skipping the video", file=sys.stderr)
        return False
    import matplotlib

    matplotlib.use("Agg", force=False)
    from matplotlib.animation import ArtistAnimation, PillowWriter
    from matplotlib.figure import Figure

    h, w = frames[0].shape[:2]
    fig = Figure(figsize=(w / 100, h / 100), dpi=100)
    ax = fig.add_axes([0, 0, 1, 1])
    ax.axis("off")
    artists = [[ax.imshow(f, animated=True)] for f in frames]
    animation = ArtistAnimation(fig, artists, interval=1000 / fps, blit=False)
    animation.save(str(path), writer=PillowWriter(fps=fps))
    return True


# ---------------------------------------------------------------------------- command line
def _floats(text: str) -> tuple[float, ...]:
    try:
        values = tuple(float(x) for x in text.split(",") if x.strip())
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected comma-separated numbers, got {text!r}") from None
    if not values:
        raise argparse.ArgumentTypeError(f"expected at least one number, got {text!r}")
    return values


def build_parser() -> argparse.ArgumentParser:
    """The command line of ``python -m agents.evaluate``."""
    p = OneLineArgumentParser(
        prog=PROG,
        description="Evaluate a trained policy (PPO, SAC or TD3: a run folder from train.py, its best/ "
        "folder or a checkpoint .zip) or a baseline over N seeded episodes; print a table and write CSV, "
        "JSON and plots to --out.",
        epilog="Examples: python -m agents.evaluate runs/t0 --episodes 10 --seed 100 --out runs/t0/eval  |  "
        "python -m agents.evaluate runs/t0 --baseline constant --out runs/t0/eval_constant (the run's env "
        "settings, the best constant command of a grid). Bad arguments exit with status 2 and one line on "
        "stderr, before any rollout. Loading a model unpickles it: trusted files only.",
    )
    p.add_argument(
        "model",
        nargs="?",
        type=Path,
        default=None,
        metavar="MODEL_DIR",
        help="run folder, best/ folder or model .zip (with a VecNormalize .pkl beside it, the pair its "
        "manifest committed); with --baseline only its run_config.json (env settings) is read, at or up to "
        "two folders above it, and no model is needed",
    )
    p.add_argument(
        "--episodes",
        type=int_in_range(1, 10**6),
        default=5,
        metavar="N",
        help="evaluation episodes, >= 1 (default 5)",
    )
    p.add_argument(
        "--seed",
        type=int_in_range(0, MAX_SEED),
        default=0,
        metavar="S",
        help=f"seed of the first episode, in [0, {MAX_SEED}]; episode i uses S + i (default 0)",
    )
    p.add_argument(
        "--out",
        type=Path,
        required=True,
        metavar="DIR",
        help="folder for the outputs (created; checked writable before anything runs)",
    )
    p.add_argument(
        "--baseline",
        choices=("random", "constant", "rule"),
        default=None,
        help="evaluate a baseline instead of MODEL_DIR: 'random' (seeded uniform actions), "
        "'constant' (--command, else the best command of the grid search) or 'rule' (the task's "
        "hand-written feedback rule, agents/rules.py)",
    )
    p.add_argument(
        "--command",
        type=_floats,
        default=None,
        metavar="THETA0_DEG,F_HZ,R_OHM",
        help="with --baseline constant: hold this command instead of searching the grid; each component "
        "must lie in the env's range (amplitude_range_deg, frequency_range_hz, resistance_range_ohm: by "
        "default 2-12 deg, 2-13 Hz, 1e2-1e8 Ohm)",
    )
    p.add_argument(
        "--grid-amplitudes",
        type=_floats,
        default=DEFAULT_GRID["amplitudes_deg"],
        metavar="DEG,...",
        help="grid search: pitch amplitudes in deg, within the env's range (default %(default)s, "
        "restricted to the range)",
    )
    p.add_argument(
        "--grid-frequencies",
        type=_floats,
        default=DEFAULT_GRID["frequencies_hz"],
        metavar="HZ,...",
        help="grid search: frequencies in Hz, within the env's range (default %(default)s, restricted "
        "to the range)",
    )
    p.add_argument(
        "--grid-resistances",
        type=_floats,
        default=DEFAULT_GRID["resistances_ohm"],
        metavar="OHM,...",
        help="grid search: load resistances in Ohm, within the env's range (default %(default)s, "
        "restricted to the range)",
    )
    p.add_argument(
        "--grid-episodes",
        type=int_in_range(1, 10**4),
        default=1,
        metavar="N",
        help="grid search: episodes per command, >= 1, seeds from --seed + 10000 (default 1)",
    )
    p.add_argument(
        "--workers",
        type=int_in_range(1, MAX_WORKERS),
        default=None,
        metavar="N",
        help=f"grid search: worker processes on this machine, 1 to {MAX_WORKERS} (default: all cores); more "
        f"than one runs a Dask LocalCluster (the cluster extra: {EXTRA_HINT}), one scores the commands here "
        "in order; the rows are the same either way",
    )
    p.add_argument(
        "--scheduler",
        default=None,
        metavar="ADDRESS",
        help="grid search on an existing Dask cluster: its scheduler's tcp://HOST:PORT or the JSON file of "
        "'dask scheduler --scheduler-file FILE' (docs/cluster.md); not with --workers",
    )
    p.add_argument(
        "--resume",
        action="store_true",
        help="grid search: take the commands that an interrupted run into the same --out scored (journalled "
        "in --out/grid.partial.jsonl as each one ends) and score only the rest; refused when the journal "
        "was written with other settings",
    )
    p.add_argument(
        "--task",
        choices=TASKS,
        default=None,
        help="env task (default: the run's, else the env's, thrust_tracking); a policy is refused on another "
        "task than the one it was trained on (its run_config.json says which) unless --allow-task-mismatch",
    )
    p.add_argument(
        "--allow-task-mismatch",
        action="store_true",
        help="evaluate a policy on another --task than it was trained on anyway (with a warning): its "
        "observations then mean something else than in training",
    )
    p.add_argument("--env-id", default=None, help=f"Gymnasium id (default: the run's, else {DEFAULT_ENV_ID})")
    p.add_argument(
        "--env-kwargs",
        nargs="+",
        default=None,
        metavar="KEY=VALUE",
        help="env arguments merged over the run's (same syntax as train.py), e.g. "
        "fidelity=reference to evaluate a policy trained on the fast model on the reference",
    )
    p.add_argument(
        "--max-episode-steps",
        type=int_in_range(1, 10**7),
        default=None,
        metavar="N",
        help="episode length in env steps (default: the run's, else the registration's 64)",
    )
    p.add_argument(
        "--stochastic",
        action="store_true",
        help="sample the policy's actions instead of its deterministic action",
    )
    p.add_argument(
        "--video",
        type=Path,
        default=None,
        metavar="OUT.mp4|OUT.gif",
        help="also record the first episode (render_mode='rgb_array_list': frames within every step) "
        "as an MP4 through gymnasium's RecordVideo (needs the 'video' extra, moviepy) or a GIF (needs "
        "pillow); its folder must be writable (checked first)",
    )
    p.add_argument("--no-plots", action="store_true", help="skip the PNG plots")
    p.add_argument(
        "--device",
        default="cpu",
        help="torch device for the model: cpu, cuda, cuda:N, mps or auto (default cpu)",
    )
    return p


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``python -m agents.evaluate``.

    :param argv: command-line arguments (None: ``sys.argv[1:]``).
    :return: the exit status (0; 2 for bad arguments, with one line on stderr).
    """
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.model is None and args.baseline is None:
        parser.error("give MODEL_DIR (a trained run) or --baseline random|constant|rule")
    if args.command is not None and (args.baseline != "constant" or len(args.command) != 3):
        parser.error("--command needs --baseline constant and three numbers THETA0_DEG,F_HZ,R_OHM")
    grid_options = [o for o, v in (("--workers", args.workers), ("--scheduler", args.scheduler),
                                   ("--resume", args.resume or None)) if v is not None]  # fmt: skip
    if grid_options and (args.baseline != "constant" or args.command is not None):
        parser.error(f"{', '.join(grid_options)}: only for the grid search (--baseline constant without "
                     "--command)")  # fmt: skip
    if args.workers is not None and args.scheduler is not None:
        parser.error("--workers and --scheduler exclude each other (the cluster's workers score the grid)")
    try:
        return _run(args)
    except (ValueError, FileNotFoundError) as exc:
        parser.fail(exc)
    except KeyboardInterrupt:
        journal = args.out / GRID_JOURNAL
        hint = (f"; the scored commands are in {journal}: run the same command with --resume to score the "
                "rest" if journal.exists() else "")  # fmt: skip
        print(f"{PROG}: interrupted{hint}", file=sys.stderr)
        return EXIT_INTERRUPTED


@contextlib.contextmanager
def _grid_engine(args: argparse.Namespace) -> Iterator[tuple[int, Any]]:
    """(workers, client) of the grid search: --scheduler's client (closed afterwards), else --workers
    (default all cores; one, with a note, when Dask is missing). ValueError naming the option when Dask
    is needed and missing, or no scheduler answers."""
    from piezotail_env.cluster import connect, distributed_available
    from piezotail_env.sweep import default_workers

    if args.scheduler is not None or (args.workers or 1) > 1:
        if not distributed_available():
            option = "--scheduler" if args.scheduler is not None else f"--workers {args.workers}"
            raise ValueError(f"{option} needs Dask distributed, which is not installed: {EXTRA_HINT}")
    if args.scheduler is None:
        workers = args.workers
        if workers is None:
            workers = default_workers() if distributed_available() else 1
            if default_workers() > 1 and workers == 1:
                print(f"{PROG}: note: Dask is not installed ({EXTRA_HINT}): the grid search runs on 1 worker",
                      file=sys.stderr)  # fmt: skip
        yield workers, None
        return
    try:
        client = connect(args.scheduler)
    except ValueError as exc:
        raise ValueError(f"--scheduler: {exc}") from None
    if not client.nthreads():
        print(f"{PROG}: note: the scheduler {args.scheduler} has no worker yet: the grid search waits for "
              f"'dask worker {args.scheduler}'", file=sys.stderr)  # fmt: skip
    try:
        yield 1, client
    finally:
        client.close()


def _grid_search(args: argparse.Namespace, env_args: dict[str, Any], grid, out: Path):
    """The grid search of ``--baseline constant``, journalled in ``out``; writes ``grid.csv``."""
    with _grid_engine(args) as (workers, client):
        result = grid_search(functools.partial(make_env, **env_args), *grid, episodes=args.grid_episodes,
                             seed=args.seed + 10_000, progress=True, workers=workers, client=client,
                             journal=out / GRID_JOURNAL, resume=args.resume,
                             journal_meta={"env": jsonable(env_args)})  # fmt: skip
    _write_csv(out / "grid.csv", result.rows)
    (out / GRID_JOURNAL).unlink(missing_ok=True)
    return result


def _check_video(path: Path) -> None:
    if path.suffix.lower() not in (".gif", ".mp4"):
        raise ValueError(f"--video: the file name must end in .mp4 or .gif, got {path}")
    if path.suffix.lower() == ".mp4" and importlib.util.find_spec("moviepy") is None:
        raise ValueError("--video: an .mp4 needs moviepy (pip install -e '.[video]'); or give a .gif")
    if path.is_dir():
        raise ValueError(f"--video: {path} is a folder; give a file name ending in .mp4 or .gif")
    check_output_dir(path.parent, "--video")


def _grid(env, index: int, values: tuple[float, ...], option: str) -> tuple[float, ...]:
    """The grid values of one command component: a user's list must lie in the env's range; the
    default list is restricted to it (its ends where none is left)."""
    problems = command_problems(env, index, values)
    if values is not DEFAULT_GRID[("amplitudes_deg", "frequencies_hz", "resistances_ohm")[index]]:
        if problems:
            raise ValueError(f"{option}: {'; '.join(problems)}")
        return values
    kept = tuple(v for v in values if not command_problems(env, index, [v]))
    if kept:
        return kept
    attr = ("amplitude_range_deg", "frequency_range_hz", "resistance_range_ohm")[index]
    return tuple(getattr(env.unwrapped, attr))


def _source(args: argparse.Namespace):
    """(checkpoint or None, run folder or None, run config) of MODEL_DIR."""
    if args.model is None:
        return None, None, {}
    if args.baseline is not None:  # only the env settings of the run are read
        if not args.model.exists():
            raise FileNotFoundError(f"MODEL_DIR: {args.model} does not exist")
        run_dir = find_run_dir(args.model)
        if run_dir is None:
            raise FileNotFoundError(f"MODEL_DIR: no {RUN_CONFIG} in or up to two folders above {args.model} "
                                    "(with --baseline only the run's env settings are read)")  # fmt: skip
        return None, run_dir, load_run_config(run_dir)
    try:
        files = resolve_model_files(args.model)
        ckpt = verify_checkpoint(files)
    except FileNotFoundError as exc:
        raise FileNotFoundError(f"MODEL_DIR: {exc}") from None
    except ValueError as exc:  # an inconsistent pair, or a corrupt run_config.json
        raise ValueError(f"MODEL_DIR: {exc}") from None
    for given, used in ((files.model, ckpt.model), (files.vec_normalize, ckpt.vec_normalize)):
        if given != used:
            print(f"{PROG}: warning: {given} does not match {ckpt.manifest}; using its committed copy {used}",
                  file=sys.stderr)  # fmt: skip
    return ckpt, ckpt.run_dir, load_run_config(ckpt.run_dir)


def _check_task(args: argparse.Namespace, run_dir: Path | None, cfg: dict[str, Any]) -> None:
    trained = cfg.get("task")
    if args.baseline is not None or args.task is None or trained in (None, args.task):
        if args.baseline is None and run_dir is None:
            print(f"{PROG}: warning: no {RUN_CONFIG} near {args.model}: the task and env settings the policy "
                  "was trained with are unknown, so they are not checked", file=sys.stderr)  # fmt: skip
        return
    where = run_dir / RUN_CONFIG
    if not args.allow_task_mismatch:
        raise ValueError(f"--task {args.task}: the policy was trained on task {trained!r} ({where}), whose "
                         "observations and rewards mean something else; evaluate it with "
                         f"--task {trained}, or pass --allow-task-mismatch to do it anyway")  # fmt: skip
    print(f"{PROG}: WARNING: evaluating a policy trained on task {trained!r} ({where}) on task "
          f"{args.task!r} (--allow-task-mismatch): its observations mean something else there",
          file=sys.stderr)  # fmt: skip


def _make_env_checked(env_args: dict[str, Any], **kwargs):
    try:
        return make_env(**env_args, **kwargs)
    except ValueError as exc:
        option = "--env-id" if str(exc).startswith("unknown env id") else "--env-kwargs"
        raise ValueError(f"{option}: {exc}") from None


def _run(args: argparse.Namespace) -> int:  # noqa: C901 - checks first, then the evaluation, in order
    # ---- every check before anything runs
    out = check_output_dir(args.out, "--out")
    if args.video is not None:
        _check_video(args.video)
    ckpt, run_dir, cfg = _source(args)
    _check_task(args, run_dir, cfg)
    if args.baseline is None:
        from stable_baselines3.common.utils import get_device

        try:
            get_device(args.device)
        except (RuntimeError, TypeError, ValueError):
            msg = f"--device must be cpu, cuda, cuda:N, mps or auto, got {args.device!r}"
            raise ValueError(msg) from None
    # a residual policy acts through its rule; a baseline gives the whole action itself
    env_args = run_env_args(cfg, policy=args.baseline is None)
    env_args.update(env_id=args.env_id or env_args["env_id"], task=args.task or env_args["task"],
                    env_kwargs=deep_merge(env_args["env_kwargs"], parse_kv_pairs(args.env_kwargs)),
                    max_episode_steps=args.max_episode_steps or env_args["max_episode_steps"])  # fmt: skip
    own_task = env_args["task"] == cfg.get("task")
    if not own_task:  # evaluated on another task (--allow-task-mismatch): that task's own rule
        env_args["residual_rule"] = None
    env = _make_env_checked(env_args)
    extra: dict[str, Any] = {}
    try:
        if args.command is not None:
            problems = [p for i, v in enumerate(args.command) for p in command_problems(env, i, [v])]
            if problems:
                raise ValueError(f"--command: {'; '.join(problems)}")
        grid = (_grid(env, 0, args.grid_amplitudes, "--grid-amplitudes"),
                _grid(env, 1, args.grid_frequencies, "--grid-frequencies"),
                _grid(env, 2, args.grid_resistances, "--grid-resistances"))  # fmt: skip
        try:
            env.reset(seed=args.seed)
        except Exception as exc:  # the env's own checks, or a solver that cannot start
            what = f"{env_args['env_id']} fails to reset with {env_args['env_kwargs']}"
            raise ValueError(f"--env-kwargs: {what}: {type(exc).__name__}: {one_line(exc)}") from None
        # ---- the evaluation
        if args.baseline == "random":
            policy, name = RandomPolicy(int(np.prod(env.action_space.shape)), seed=args.seed), "random"
        elif args.baseline == "rule":
            # a residual run's own rule, if it records one
            policy = rule_for(env, cfg.get("residual_rule") if own_task else None)
            name = f"rule {type(policy).__name__}"
        elif args.baseline == "constant":
            if args.command is not None:
                policy = ConstantPolicy.from_command(env, *args.command)
            else:
                result = _grid_search(args, env_args, grid, out)
                policy = result.best
                extra["grid_best"] = result.best_row
            name = "constant {:.3g} deg, {:.3g} Hz, {:.3g} Ohm".format(*policy.command)
            extra["command"] = policy.command
        else:
            try:
                policy = load_policy(args.model, env, deterministic=not args.stochastic, device=args.device)
            except (ValueError, FileNotFoundError) as exc:
                raise ValueError(f"MODEL_DIR: {exc}") from None
            name = f"{type(policy.model).__name__} {ckpt.model}"
        episodes = evaluate(env, policy, args.episodes, args.seed)
    finally:
        env.close()
    summaries = [summarize_episode(ep) for ep in episodes]
    print(f"{name} on {env_args['env_id']} task={env_args['task']}: {args.episodes} episodes "
          f"from seed {args.seed}")  # fmt: skip
    print(format_table(summaries))
    _write_csv(out / "episodes.csv", summaries)
    step_rows = []
    for ep in episodes:
        for i, s in enumerate(ep.steps):
            row = {"seed": ep.seed, "step": i + 1, **{k: s[k] for k in STEP_KEYS}, "reward": s["reward"]}
            row.update({f"action_{j}": a for j, a in enumerate(s["action"])})
            step_rows.append(row)
    _write_csv(out / "steps.csv", step_rows)
    summary = {"policy": name, "model": None if ckpt is None else str(ckpt.model), "env": env_args,
               "episodes": args.episodes, "seed": args.seed, "deterministic": not args.stochastic, **extra,
               "aggregate": _aggregate(summaries), "per_episode": summaries}  # fmt: skip
    (out / "summary.json").write_text(json.dumps(jsonable(summary), indent=2) + "\n")
    if not args.no_plots:
        plot_episode(episodes[0], out / "episode.png", title=f"{name}: seed {episodes[0].seed}")
        if run_dir is not None and args.baseline is None:
            plot_learning_curve(learning_curve(run_dir), out / "learning_curve.png",
                                title=f"learning curve: {run_dir.name}")  # fmt: skip
    if args.video is not None:
        _video(args, env_args, policy)
    print(f"wrote {out}")
    return 0


def _video(args: argparse.Namespace, env_args: dict[str, Any], policy) -> None:
    """The first episode as a video: ``render_mode="rgb_array_list"`` (frames within every step, so
    the tail moves); MP4 through ``gymnasium.wrappers.RecordVideo`` (the 'video' extra, moviepy) or
    GIF with matplotlib's PillowWriter."""
    path: Path = args.video
    path.parent.mkdir(parents=True, exist_ok=True)
    env = make_env(**env_args, render_mode="rgb_array_list")
    fps = int(env.metadata.get("render_fps", 16))
    if path.suffix.lower() == ".mp4":
        from gymnasium.wrappers import RecordVideo

        with tempfile.TemporaryDirectory(dir=path.parent) as tmp:
            folder = Path(tmp) / "video"  # a new folder: RecordVideo warns about an existing one
            rec = RecordVideo(env, str(folder), episode_trigger=lambda i: i == 0, name_prefix="episode")
            try:
                run_episode(rec, policy, args.seed)
            finally:
                rec.close()
            os.replace(folder / "episode-episode-0.mp4", path)
        print(f"wrote {path}")
        return
    try:
        ep = run_episode(env, policy, args.seed, render=True)
    finally:
        env.close()
    frames = [f for chunk in ep.frames for f in chunk]  # render() returns the frames since the last call
    if write_gif(frames, path, fps=fps):
        print(f"wrote {path}")


if __name__ == "__main__":
    sys.exit(main())
