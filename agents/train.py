"""Train PPO on PiezoTail-v0 (``python train.py ...`` or ``python -m agents.train ...``).

A thin layer over Stable-Baselines3: SB3's ``PPO("MlpPolicy")`` on a ``SubprocVecEnv`` (one
numba/torch thread per worker) wrapped in ``VecNormalize``, with ``EvalCallback``,
``CheckpointCallback`` (with the normalisation statistics), SB3's CSV logger (and TensorBoard when it
is installed), a progress bar, resume from any checkpoint, and a usable checkpoint on Ctrl-C.
``python train.py --help`` explains every flag; docs/training.md explains the outputs.
"""

from __future__ import annotations

import argparse
import datetime
import importlib.util
import json
import os
import sys
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from agents.checkpoints import MODEL, RUN_CONFIG, VEC_NORMALIZE, load_run_config, resolve_model_files
from agents.cli_utils import deep_merge, jsonable, parse_kv_pairs
from agents.envs import DEFAULT_ENV_ID
from agents.hyperparams import hyperparams_for, split_hyperparams
from piezotail_env.tasks import TASKS

__all__ = ["TrainSettings", "build_parser", "main", "resolve_settings", "train"]

EXIT_INTERRUPTED = 130  # the shell's convention for SIGINT


@dataclass
class TrainSettings:
    """Everything a training session needs, resolved from the command line (and, on resume, from the
    run's ``run_config.json``). Fields mirror the flags of :func:`build_parser`."""

    task: str
    timesteps: int
    n_envs: int
    seed: int
    out: Path
    env_id: str = DEFAULT_ENV_ID
    env_kwargs: dict[str, Any] = field(default_factory=dict)
    max_episode_steps: int | None = None
    hyperparams: dict[str, Any] = field(default_factory=dict)
    hyperparam_overrides: dict[str, Any] = field(default_factory=dict)
    vec_env: str = "subproc"
    eval_freq: int = 10_000
    eval_episodes: int = 5
    checkpoint_freq: int = 20_000
    resume: Path | None = None
    resume_vec_normalize: Path | None = None
    device: str = "cpu"
    torch_threads: int = 1
    progress_bar: bool = True
    tensorboard: bool = True
    verbose: int = 1
    history: list[dict[str, Any]] = field(default_factory=list)


def _positive_int(text: str) -> int:
    try:
        value = int(float(text)) if "e" in text.lower() else int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {text!r}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {text!r}")
    return value


def _non_negative_int(text: str) -> int:
    if text.strip() == "0":
        return 0
    return _positive_int(text)


def build_parser() -> argparse.ArgumentParser:
    """The command line of ``train.py`` (every flag documented in its help)."""
    p = argparse.ArgumentParser(
        prog="train.py",
        description="Train SB3 PPO (MlpPolicy) on PiezoTail-v0 with VecNormalize, periodic evaluation, "
        "checkpoints and CSV logs. Ctrl-C saves a usable checkpoint (model.zip + vecnormalize.pkl) in --out.",
        epilog="Example: python train.py --task tradeoff --timesteps 200000 --n-envs 2 --seed 0 "
        "--out runs/t0 --env-kwargs harvest_weight=0.5 config.n_chordwise=4   |   resume: python train.py "
        "--resume runs/t0 --timesteps 100000. Loading a model .zip or .pkl unpickles it: only load trusted "
        "files. Details: docs/training.md.",
    )
    p.add_argument(
        "--task",
        choices=TASKS,
        default=None,
        help="environment task and hyperparameter set (default: tradeoff; on --resume: the run's)",
    )
    p.add_argument(
        "--timesteps",
        type=_positive_int,
        required=True,
        metavar="N",
        help="environment steps (flapping cycles, summed over the envs) to train in this call; "
        "on --resume, steps added to those already done",
    )
    p.add_argument(
        "--n-envs",
        type=_positive_int,
        default=None,
        metavar="N",
        help="parallel environments (default: min(8, CPU count); on --resume: the run's)",
    )
    p.add_argument(
        "--seed",
        type=int,
        default=None,
        help="seed of PPO and of env i (seed + i) (default: 0; on --resume: the run's seed + "
        "the session number, so a resumed run sees new episodes)",
    )
    p.add_argument(
        "--out",
        type=Path,
        default=None,
        metavar="DIR",
        help="run folder for models, checkpoints, logs and run_config.json (default: "
        "runs/<task>_seed<seed>; on --resume: the resumed run's folder)",
    )
    p.add_argument(
        "--env-id",
        default=None,
        help=f"Gymnasium id to train on (default: {DEFAULT_ENV_ID}; 'module:Id' imports module)",
    )
    p.add_argument(
        "--env-kwargs",
        nargs="+",
        default=None,
        metavar="KEY=VALUE",
        help="env constructor arguments; VALUE is a Python literal (ast.literal_eval) or a bare "
        "word; nested keys with dots: harvest_weight=0.5 config.n_chordwise=4 "
        "frequency_range_hz=(2.0,13.0) fidelity=fast (on --resume: merged into the run's)",
    )
    p.add_argument(
        "--max-episode-steps",
        type=_positive_int,
        default=None,
        metavar="N",
        help="episode length in env steps (default: the registration's, 64)",
    )
    p.add_argument(
        "--hyperparams",
        nargs="+",
        default=None,
        metavar="KEY=VALUE",
        help="override the task's PPO settings in agents/hyperparams.py (same syntax as "
        "--env-kwargs): gamma=0.99 n_steps=512 policy_kwargs.net_arch=[32,32] "
        "normalize.norm_reward=False; on --resume only settings that do not change the "
        "network (learning_rate, n_steps, ent_coef, ...)",
    )
    p.add_argument(
        "--vec-env",
        choices=("subproc", "dummy"),
        default=None,
        help="'subproc': one process per env (default when --n-envs > 1); 'dummy': all in "
        "this process (default for one env; good for debugging)",
    )
    p.add_argument(
        "--eval-freq",
        type=_non_negative_int,
        default=10_000,
        metavar="N",
        help="evaluate the deterministic policy every N total steps; 0 disables (default 10000)",
    )
    p.add_argument(
        "--eval-episodes",
        type=_positive_int,
        default=5,
        metavar="N",
        help="episodes per evaluation (default 5)",
    )
    p.add_argument(
        "--checkpoint-freq",
        type=_non_negative_int,
        default=20_000,
        metavar="N",
        help="save checkpoints/ppo_<N>_steps.zip + statistics every N total steps; 0 disables "
        "(default 20000)",
    )
    p.add_argument(
        "--resume",
        type=Path,
        default=None,
        metavar="PATH",
        help="continue from a run folder (its model.zip), a best/ folder or a checkpoint .zip, "
        "with its VecNormalize statistics (trusted files only: loading unpickles them)",
    )
    p.add_argument(
        "--overwrite",
        action="store_true",
        help="allow --out to be a folder that already holds a run (its files are replaced)",
    )
    p.add_argument("--device", default="cpu", help="torch device for PPO (default cpu: best for MlpPolicy)")
    p.add_argument(
        "--torch-threads",
        type=_positive_int,
        default=1,
        metavar="N",
        help="torch threads of the trainer process (default 1; each env worker uses one)",
    )
    p.add_argument(
        "--progress-bar",
        action=argparse.BooleanOptionalAction,
        default=True,
        help="show a progress bar (SB3's with rich, else plain tqdm) (default: on)",
    )
    p.add_argument(
        "--tensorboard",
        action=argparse.BooleanOptionalAction,
        default=True,
        help="also write TensorBoard logs when the tensorboard package is installed (it is not a "
        "dependency: the CSV log logs/run_<k>/progress.csv is always written) (default: on)",
    )
    p.add_argument(
        "--verbose",
        type=int,
        choices=(0, 1, 2),
        default=1,
        help="SB3 verbosity: 0 silent, 1 training tables, 2 debug (default 1)",
    )
    return p


def resolve_settings(args: argparse.Namespace) -> TrainSettings:
    """Settings from parsed arguments (and the resumed run's configuration).

    :param args: from :func:`build_parser`.
    :return: the settings.
    :raises ValueError: on bad ``KEY=VALUE`` pairs or hyperparameters, or an occupied ``--out``.
    :raises FileNotFoundError: when ``--resume`` names nothing loadable.
    """
    env_overrides = parse_kv_pairs(args.env_kwargs, option="--env-kwargs")
    hp_overrides = parse_kv_pairs(args.hyperparams, option="--hyperparams")
    saved: dict[str, Any] = {}
    resume = stats = None
    if args.resume is not None:
        files = resolve_model_files(args.resume)
        resume, stats = files.model, files.vec_normalize
        if not stats.is_file():  # fail before starting any worker
            raise FileNotFoundError(f"VecNormalize statistics {stats} for {resume} do not exist; resume from "
                                    "a run folder or a checkpoint saved by train.py")  # fmt: skip
        saved = load_run_config(files.run_dir)
        if not saved:
            print(f"train.py: no {RUN_CONFIG} found near {args.resume}; using the command line's env "
                  "settings", file=sys.stderr)  # fmt: skip
    task = args.task or saved.get("task", "tradeoff")
    if saved.get("task") not in (None, task):
        raise ValueError(f"--task {task} differs from the resumed run's task {saved['task']!r}")
    session = len(saved.get("sessions", []))
    seed = args.seed if args.seed is not None else int(saved.get("seed", 0)) + session
    n_envs = args.n_envs or int(saved.get("n_envs", min(8, os.cpu_count() or 1)))
    if args.out is not None:
        out = Path(args.out)
    elif resume is not None:  # continue in place
        out = files.run_dir if files.run_dir is not None else resume.parent
    else:
        out = Path("runs") / f"{task}_seed{seed}"
    if resume is None and not args.overwrite and ((out / RUN_CONFIG).exists() or (out / MODEL).exists()):
        raise ValueError(f"{out} already holds a run; continue it with --resume {out}, choose another --out, "
                         "or pass --overwrite")  # fmt: skip
    hp_base = saved.get("hyperparams") if saved.get("hyperparams") else hyperparams_for(task)
    hyperparams = hyperparams_for(task, deep_merge(hp_base, hp_overrides))
    env_kwargs = deep_merge(saved.get("env_kwargs", {}), env_overrides)
    max_steps = args.max_episode_steps
    if max_steps is None:
        max_steps = saved.get("max_episode_steps")
    vec_env = args.vec_env or ("subproc" if n_envs > 1 else "dummy")
    return TrainSettings(
        task=task, timesteps=args.timesteps, n_envs=n_envs, seed=seed, out=out,
        env_id=args.env_id or saved.get("env_id", DEFAULT_ENV_ID), env_kwargs=env_kwargs,
        max_episode_steps=max_steps, hyperparams=hyperparams, hyperparam_overrides=hp_overrides,
        vec_env=vec_env, eval_freq=args.eval_freq, eval_episodes=args.eval_episodes,
        checkpoint_freq=args.checkpoint_freq, resume=resume, resume_vec_normalize=stats, device=args.device,
        torch_threads=args.torch_threads, progress_bar=args.progress_bar, tensorboard=args.tensorboard,
        verbose=args.verbose, history=list(saved.get("sessions", [])),
    )  # fmt: skip


def _versions() -> dict[str, str]:
    import gymnasium
    import numpy
    import stable_baselines3
    import torch

    out = {"stable_baselines3": stable_baselines3.__version__, "gymnasium": gymnasium.__version__,
           "torch": torch.__version__, "numpy": numpy.__version__,
           "python": sys.version.split()[0]}  # fmt: skip
    try:
        import piezotail_env

        out["piezotail"] = piezotail_env.__version__
    except ImportError:  # pragma: no cover
        pass
    return out


def _write_run_config(s: TrainSettings, sessions: list[dict], num_timesteps: int, status: str) -> None:
    cfg = {
        "task": s.task, "env_id": s.env_id, "env_kwargs": s.env_kwargs,
        "max_episode_steps": s.max_episode_steps,
        "hyperparams": s.hyperparams, "seed": sessions[0]["seed"],
        "n_envs": s.n_envs, "vec_env": s.vec_env, "num_timesteps": num_timesteps, "status": status,
        "sessions": sessions, "versions": _versions(),
    }  # fmt: skip
    path = s.out / RUN_CONFIG
    tmp = path.with_suffix(".json.tmp")
    tmp.write_text(json.dumps(jsonable(cfg), indent=2) + "\n")
    os.replace(tmp, path)


def _save(model, vec_normalize, folder: Path) -> None:
    folder.mkdir(parents=True, exist_ok=True)
    model.save(str(folder / MODEL))
    vec_normalize.save(str(folder / VEC_NORMALIZE))


def _logger_formats(s: TrainSettings) -> list[str]:
    formats = ["csv"]
    if s.verbose >= 1:
        formats.insert(0, "stdout")
    if s.tensorboard and importlib.util.find_spec("tensorboard") is not None:
        formats.append("tensorboard")
    return formats


def train(s: TrainSettings, callbacks: Sequence[Any] = ()) -> int:
    """Run one training session and save ``model.zip`` + ``vecnormalize.pkl`` in ``s.out``.

    :param s: the settings.
    :param callbacks: extra SB3 callbacks (appended after the built-in ones).
    :return: 0 when finished, 130 when interrupted by Ctrl-C (a usable checkpoint is saved either way).
    """
    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.callbacks import CallbackList, CheckpointCallback, EvalCallback
    from stable_baselines3.common.logger import configure
    from stable_baselines3.common.vec_env import VecNormalize

    from agents.callbacks import PhysicsLoggerCallback, SaveVecNormalizeCallback, TqdmProgressCallback
    from agents.checkpoints import load_model, load_vec_normalize
    from agents.envs import make_vec_env

    torch.set_num_threads(s.torch_threads)
    s.out.mkdir(parents=True, exist_ok=True)
    session = len(s.history)
    log_dir = s.out / "logs" / f"run_{session:03d}"
    policy, ppo_kwargs, norm_kwargs = split_hyperparams(s.hyperparams)
    env_args = {"env_id": s.env_id, "task": s.task, "env_kwargs": s.env_kwargs,
                "max_episode_steps": s.max_episode_steps}  # fmt: skip
    venv = make_vec_env(s.n_envs, s.seed, vec_env=s.vec_env, monitor_dir=str(log_dir / "monitor"), **env_args)
    eval_venv = None
    try:
        if s.resume is not None:
            vec_normalize = load_vec_normalize(s.resume_vec_normalize, venv)
            vec_normalize.training = True
            for key, value in norm_kwargs.items():
                setattr(vec_normalize, key, value)
            # only what the command line changes (the zip holds the rest)
            _, ppo_overrides, _ = split_hyperparams({"normalize": {}, **s.hyperparam_overrides})
            model = load_model(s.resume, env=vec_normalize, device=s.device, **ppo_overrides)
            model.set_random_seed(s.seed)
        else:
            vec_normalize = VecNormalize(venv, **norm_kwargs)
            model = PPO(policy, vec_normalize, seed=s.seed, device=s.device, verbose=s.verbose, **ppo_kwargs)
        model.verbose = s.verbose
        model.set_logger(configure(str(log_dir), _logger_formats(s)))

        cbs: list[Any] = [PhysicsLoggerCallback()]
        if s.checkpoint_freq > 0:
            cbs.append(CheckpointCallback(save_freq=max(s.checkpoint_freq // s.n_envs, 1),
                                          save_path=str(s.out / "checkpoints"), name_prefix="ppo",
                                          save_vecnormalize=True, verbose=s.verbose))  # fmt: skip
        if s.eval_freq > 0:
            # statistics copied from the training env at each evaluation (EvalCallback syncs them)
            eval_venv = VecNormalize(
                make_vec_env(1, s.seed + 10_000, vec_env="dummy", **env_args), training=False,
                norm_reward=False, norm_obs=norm_kwargs.get("norm_obs", True),
                clip_obs=norm_kwargs.get("clip_obs", 10.0),
            )  # fmt: skip
            cbs.append(EvalCallback(
                eval_venv, n_eval_episodes=s.eval_episodes, eval_freq=max(s.eval_freq // s.n_envs, 1),
                log_path=str(log_dir / "eval"), best_model_save_path=str(s.out / "best"), deterministic=True,
                callback_on_new_best=SaveVecNormalizeCallback(str(s.out / "best")), verbose=s.verbose,
            ))  # fmt: skip
        use_rich = s.progress_bar and importlib.util.find_spec("rich") is not None
        if s.progress_bar and not use_rich:
            cbs.append(TqdmProgressCallback())
        cbs.extend(callbacks)

        started = datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds")
        record = {"session": session, "seed": s.seed, "started_utc": started,
                  "timesteps_requested": s.timesteps, "start_num_timesteps": int(model.num_timesteps),
                  "resumed_from": None if s.resume is None else str(s.resume), "n_envs": s.n_envs,
                  "log_dir": str(log_dir.relative_to(s.out)),
                  "hyperparam_overrides": s.hyperparam_overrides}  # fmt: skip
        sessions = [*s.history, record]
        _write_run_config(s, sessions, int(model.num_timesteps), "running")
        status, code = "finished", 0
        try:
            model.learn(total_timesteps=s.timesteps, callback=CallbackList(cbs),
                        reset_num_timesteps=s.resume is None, progress_bar=use_rich)  # fmt: skip
        except KeyboardInterrupt:
            status, code = "interrupted", EXIT_INTERRUPTED
            print(f"\ntrain.py: interrupted at {model.num_timesteps} steps; saving {s.out / MODEL} and "
                  f"{s.out / VEC_NORMALIZE} (continue with --resume {s.out})", file=sys.stderr)  # fmt: skip
        except Exception:  # save what there is, then let the error through
            record.update(status="crashed", end_num_timesteps=int(model.num_timesteps))
            _save(model, vec_normalize, s.out)
            _write_run_config(s, sessions, int(model.num_timesteps), "crashed")
            raise
        _save(model, vec_normalize, s.out)
        record.update(status=status, end_num_timesteps=int(model.num_timesteps))
        _write_run_config(s, sessions, int(model.num_timesteps), status)
        model.logger.close()
        if s.verbose:
            print(f"train.py: {status} at {model.num_timesteps} steps; model in {s.out / MODEL}")
        return code
    finally:
        for env in (eval_venv, venv):
            if env is not None:
                try:
                    env.close()
                except (EOFError, BrokenPipeError, ConnectionResetError, OSError):  # workers already gone
                    pass


def main(argv: Sequence[str] | None = None, callbacks: Sequence[Any] = ()) -> int:
    """Entry point of ``train.py``.

    :param argv: command-line arguments (None: ``sys.argv[1:]``).
    :param callbacks: extra SB3 callbacks (for tests and scripts).
    :return: the exit status (0 done, 130 interrupted; 2 for bad arguments, via argparse).
    """
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        settings = resolve_settings(args)
    except (ValueError, FileNotFoundError) as exc:
        parser.error(str(exc))
    return train(settings, callbacks)


if __name__ == "__main__":
    sys.exit(main())
