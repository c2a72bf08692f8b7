"""Train PPO, SAC or TD3 on PiezoTail-v0 (``python train.py ...`` or ``python -m agents.train ...``).

A thin layer over Stable-Baselines3: SB3's ``PPO``, ``SAC`` or ``TD3`` (``--algo``; ``"MlpPolicy"``) on a
``SubprocVecEnv`` (one numba/torch thread per worker) wrapped in ``VecNormalize``, with ``EvalCallback``
(the same validation episodes at every evaluation), periodic checkpoints (with the normalisation
statistics), SB3's CSV logger (and TensorBoard when it is installed), a progress bar, and resume
from any checkpoint. ``python train.py --help`` explains every flag; docs/training.md explains the
outputs.

Robustness:

* every setting is checked before training starts (:func:`preflight`: the env is built and reset, the
  model is built or the resumed checkpoint loaded, ``--out`` is created and written): a bad one is a one-line
  error naming the option, exit status 2;
* a model and its VecNormalize statistics (and an off-policy model's replay buffer) are always committed
  together, atomically
  (:func:`agents.checkpoints.commit_checkpoint`), and ``--resume`` refuses a pair that its manifest did
  not commit (exit status 2);
* SIGINT (Ctrl-C) and SIGTERM stop training at the next env step, commit a checkpoint and exit with 130
  or 143; further signals during the save are deferred until it is done (:mod:`agents.stopping`).
"""

from __future__ import annotations

import argparse
import datetime
import importlib.util
import json
import os
import signal
import sys
import warnings
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from agents import stopping
from agents.algorithms import ALGORITHMS, OFF_POLICY, build_model, detect_algorithm
from agents.checkpoints import (
    CHECKPOINT_FORMAT,
    MANIFEST,
    MODEL,
    REPLAY_BUFFER,
    RUN_CONFIG,
    VEC_NORMALIZE,
    atomic_write_bytes,
    clear_checkpoints,
    commit_checkpoint,
    find_run_dir,
    load_run_config,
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
from agents.envs import DEFAULT_ENV_ID, MAX_FRAME_STACK
from agents.hyperparams import check_rollout, hyperparams_for, split_hyperparams
from agents.residual import ResidualScale, check_residual_scale, parse_residual_scale
from agents.rules import RULES, rule_settings
from piezotail_env.tasks import DEFAULT_TASK, TASKS, task_class

__all__ = ["TrainSettings", "build_parser", "main", "preflight", "resolve_settings", "train"]

EXIT_INTERRUPTED = 130  # the shell's convention for SIGINT (143 for SIGTERM: agents.stopping.EXIT_CODES)
EXIT_USAGE = 2
#: Largest --seed (env i gets seed + i, the evaluation env seed + 10000; numpy takes < 2**32).
MAX_SEED = 2**31 - 1
MAX_ENVS = 256
MAX_TIMESTEPS = 10**12
#: Hyperparameters that shape the network, which a resumed model cannot change.
NETWORK_KEYS = ("policy", "policy_kwargs")


@dataclass
class TrainSettings:
    """Everything a training session needs, resolved from the command line (and, on resume, from the
    run's ``run_config.json``). Fields mirror the flags of :func:`build_parser`."""

    task: str
    timesteps: int
    n_envs: int
    seed: int
    out: Path
    algo: str = "ppo"
    env_id: str = DEFAULT_ENV_ID
    env_kwargs: dict[str, Any] = field(default_factory=dict)
    max_episode_steps: int | None = None
    residual_scale: ResidualScale | None = None
    #: the rule a residual policy corrects (:func:`agents.rules.rule_settings`), recorded in
    #: run_config.json so that the policy keeps its rule when a rule's defaults change
    residual_rule: dict[str, Any] | None = None
    frame_stack: int = 1
    hyperparams: dict[str, Any] = field(default_factory=dict)
    hyperparam_overrides: dict[str, Any] = field(default_factory=dict)
    vec_env: str = "subproc"
    eval_freq: int = 10_000
    eval_episodes: int = 5
    checkpoint_freq: int = 20_000
    resume: Path | None = None
    resume_vec_normalize: Path | None = None
    resume_num_timesteps: int | None = None
    resume_replay_buffer: Path | None = None
    clear_out: bool = False
    device: str = "cpu"
    torch_threads: int = 1
    progress_bar: bool = True
    tensorboard: bool = True
    verbose: int = 1
    history: list[dict[str, Any]] = field(default_factory=list)
    #: warnings about the settings, printed once :func:`preflight` has accepted them
    notes: list[str] = field(default_factory=list)

    def env_args(self) -> dict[str, Any]:
        """The :func:`agents.envs.make_env` / ``make_vec_env`` arguments of the run's env (the
        agent's view: its residual scale and frame stack)."""
        return {"env_id": self.env_id, "task": self.task, "env_kwargs": self.env_kwargs,
                "max_episode_steps": self.max_episode_steps, "residual_scale": self.residual_scale,
                "frame_stack": self.frame_stack, "residual_rule": self.residual_rule}  # fmt: skip


def build_parser() -> argparse.ArgumentParser:
    """The command line of ``train.py`` (every flag documented in its help)."""
    p = OneLineArgumentParser(
        prog="train.py",
        description="Train SB3 PPO, SAC or TD3 (MlpPolicy) on PiezoTail-v0 with VecNormalize, periodic "
        "evaluation, checkpoints and CSV logs. Every setting is checked before training starts. Ctrl-C "
        "(SIGINT) or SIGTERM stops at the next env step and commits a consistent checkpoint (model.zip + "
        "vecnormalize.pkl + checkpoint.json, written atomically) in --out; signals during the save are "
        "deferred, and a third signal interrupts an update at once (the checkpoint is still committed).",
        epilog="Example: python train.py --algo sac --task tag --timesteps 20000 --n-envs 2 --seed 0 "
        "--out runs/t0 --env-kwargs flat_weight=3.0 config.n_chordwise=4   |   resume: python train.py "
        "--resume runs/t0 --timesteps 100000. Exit status: 0 finished; 2 a bad argument or a checkpoint "
        "that cannot be resumed (one line on stderr); 130 stopped by SIGINT, 143 by SIGTERM (resumable). "
        "Loading a model .zip or .pkl unpickles it: only load trusted files. Details: docs/training.md.",
    )
    p.add_argument(
        "--task",
        choices=TASKS,
        default=None,
        help=f"environment task and hyperparameter set (default: {DEFAULT_TASK}; on --resume: the run's): "
        + "; ".join(f"{n}, a {task_class(n).role}: {task_class(n).description}" for n in TASKS)
        + " (a benchmark: learned policies beat its rule; a check: its rule is near-optimal, docs/tasks.md)",
    )
    p.add_argument(
        "--algo",
        choices=tuple(ALGORITHMS),
        default=None,
        help="SB3 algorithm: ppo (on-policy), sac or td3 (off-policy: a replay buffer, saved with each "
        "checkpoint so that --resume learns on from it); its settings per task are in "
        "agents/hyperparams.py (default: ppo; on --resume: the run's, read from run_config.json or the "
        "model zip)",
    )
    p.add_argument(
        "--timesteps",
        type=int_in_range(1, MAX_TIMESTEPS),
        required=True,
        metavar="N",
        help="environment steps (flapping cycles, summed over the envs) to train in this call, an integer "
        "in [1, 1e12] (1e5 is accepted); on --resume, steps added to those already done",
    )
    p.add_argument(
        "--n-envs",
        type=int_in_range(1, MAX_ENVS),
        default=None,
        metavar="N",
        help=f"parallel environments, 1 to {MAX_ENVS} (default: min(8, CPU count); on --resume: the run's)",
    )
    p.add_argument(
        "--seed",
        type=int_in_range(0, MAX_SEED),
        default=None,
        help=f"seed of the algorithm and of env i (seed + i), in [0, {MAX_SEED}] (default: 0; on --resume: "
        "the run's seed + the session number, so a resumed run sees new episodes)",
    )
    p.add_argument(
        "--out",
        type=Path,
        default=None,
        metavar="DIR",
        help="run folder for models, checkpoints, logs and run_config.json, created if needed and checked "
        "writable before training (default: runs/<task>_seed<seed>; on --resume: the resumed run's folder)",
    )
    p.add_argument(
        "--env-id",
        default=None,
        help=f"Gymnasium id to train on (default: {DEFAULT_ENV_ID}; 'module:Id' imports module; checked by "
        "building and resetting the env before training)",
    )
    p.add_argument(
        "--env-kwargs",
        nargs="+",
        default=None,
        metavar="KEY=VALUE",
        help="env constructor arguments; VALUE is a Python literal (ast.literal_eval) or a bare "
        "word; nested keys with dots: harvest_weight=0.5 config.n_chordwise=4 "
        "frequency_range_hz=(2.0,13.0) fidelity=fast (on --resume: merged into the run's); the env "
        "must accept them (it is built and reset before training)",
    )
    p.add_argument(
        "--max-episode-steps",
        type=int_in_range(1, 10**7),
        default=None,
        metavar="N",
        help="episode length in env steps, 1 to 1e7 (default: the registration's, 64)",
    )
    p.add_argument(
        "--residual-scale",
        type=str,
        default=None,
        metavar="S",
        help="learn a residual policy on the task's hand-written rule (agents/rules.py): the env's action "
        "is clip(rule + S * action, -1, 1) and the observation gains the rule's action "
        "(agents/residual.py); S in (0, 2], or S_theta0,S_f,S_R, one per action entry in [0, 2] "
        "(0 leaves that entry to the rule, e.g. 0.3,0.3,0 keeps the rule's R) (default: none, the "
        "policy gives the whole action; on --resume: the run's, which cannot change)",
    )
    p.add_argument(
        "--frame-stack",
        type=int_in_range(1, MAX_FRAME_STACK),
        default=None,
        metavar="K",
        help="the policy sees the latest K observations, oldest first (a memory of K - 1 steps: e.g. the "
        "change of the tag's store, which reveals its hidden load); K in "
        f"[1, {MAX_FRAME_STACK}] (default: 1, the current observation; on --resume: the run's, which "
        "cannot change)",
    )
    p.add_argument(
        "--hyperparams",
        nargs="+",
        default=None,
        metavar="KEY=VALUE",
        help="override the algorithm's settings for the task in agents/hyperparams.py (same syntax as "
        "--env-kwargs): gamma=0.99 n_steps=512 policy_kwargs.net_arch=[32,32] "
        "normalize.norm_reward=False (SAC/TD3: gradient_steps=4 action_noise.sigma=0.2 ...); values are "
        "range-checked (n_steps >= 1, batch_size >= 2, 0 < gamma <= 1, ...) and the model is built with "
        "them before training; on --resume only settings that do not change the network (learning_rate, "
        "n_steps, ent_coef, ...; not policy or policy_kwargs)",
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
        type=int_in_range(0, MAX_TIMESTEPS),
        default=None,
        metavar="N",
        help="evaluate the deterministic policy every N total steps; 0 disables (default 10000; on "
        "--resume: the run's); a new best model is committed with its statistics in best/",
    )
    p.add_argument(
        "--eval-episodes",
        type=int_in_range(1, 10**6),
        default=None,
        metavar="N",
        help="episodes per evaluation, >= 1 (default 5; on --resume: the run's)",
    )
    p.add_argument(
        "--checkpoint-freq",
        type=int_in_range(0, MAX_TIMESTEPS),
        default=None,
        metavar="N",
        help="commit checkpoints/<algo>_<N>_steps.zip + <algo>_vecnormalize_<N>_steps.pkl (+ "
        "<algo>_replay_buffer_<N>_steps.pkl for sac/td3) + <algo>_<N>_steps.json every N total steps; 0 "
        "disables (default 20000; on --resume: the run's)",
    )
    p.add_argument(
        "--resume",
        type=Path,
        default=None,
        metavar="PATH",
        help="continue from a run folder (its model.zip), a best/ folder or a checkpoint .zip, with its "
        "VecNormalize statistics (and replay buffer, for sac/td3); refused (exit 2) when they are not "
        "what its manifest (checkpoint.json, <algo>_<N>_steps.json) committed, or fail to load. Folders "
        "written before manifests (e.g. agents/pretrained/) load with a warning (trusted files only: "
        "loading unpickles them)",
    )
    p.add_argument(
        "--overwrite",
        action="store_true",
        help="allow --out to be a folder that already holds a run (its checkpoints are removed when "
        "training starts and its other files replaced)",
    )
    p.add_argument(
        "--device",
        default="cpu",
        help="torch device of the model: cpu, cuda, cuda:N, mps or auto (default cpu: best for MlpPolicy)",
    )
    p.add_argument(
        "--torch-threads",
        type=int_in_range(1, 1024),
        default=1,
        metavar="N",
        help="torch threads of the trainer process, 1 to 1024 (default 1; each env worker uses one)",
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


def _setting(given: int | None, saved: dict[str, Any], key: str, default: int) -> int:
    """The command line's value, else the resumed run's, else the default."""
    if given is not None:
        return given
    value = saved.get(key)
    return int(value) if isinstance(value, int) and not isinstance(value, bool) else default


def _kept_on_resume(option: str, given: Any, value: Any, saved: Any) -> Any:
    """The resumed run's value of a setting that shapes the policy's inputs; ``value`` (``given`` as
    checked) must equal it when the option is given.

    :raises ValueError: naming the option, when the command line asks for another value.
    """
    if given is not None and value != saved:
        raise ValueError(f"{option} {given} differs from the resumed run's ({saved}); it changes the "
                         "policy's inputs: start a new run")  # fmt: skip
    return saved


def resolve_settings(args: argparse.Namespace) -> TrainSettings:  # noqa: C901 - one branch per option
    """Settings from parsed arguments (and the resumed run's configuration).

    :param args: from :func:`build_parser`.
    :return: the settings.
    :raises ValueError: on bad ``KEY=VALUE`` pairs or hyperparameters, an occupied ``--out``, or a
        checkpoint to resume whose model and statistics are not a committed pair (naming the option).
    :raises FileNotFoundError: when ``--resume`` names nothing loadable.
    """
    env_overrides = parse_kv_pairs(args.env_kwargs, option="--env-kwargs")
    hp_overrides = parse_kv_pairs(args.hyperparams, option="--hyperparams")
    saved: dict[str, Any] = {}
    resume = stats = files = replay = None
    resume_steps = None
    notes: list[str] = []
    if args.resume is not None:
        try:
            files = resolve_model_files(args.resume)
        except FileNotFoundError as exc:
            run_dir = find_run_dir(args.resume) if Path(args.resume).exists() else None
            if run_dir is not None and "checkpoint_format" in load_run_config(run_dir):
                raise FileNotFoundError(f"--resume: {run_dir} holds no committed checkpoint (the run was "
                                        "stopped before its first save); start it again with --out "
                                        f"{run_dir} --overwrite") from None  # fmt: skip
            raise FileNotFoundError(f"--resume: {exc}") from None
        try:
            saved = load_run_config(files.run_dir)
            ckpt = verify_checkpoint(files)
        except ValueError as exc:  # InconsistentCheckpointError included
            raise ValueError(f"--resume: {exc}") from None
        resume, stats, resume_steps = ckpt.model, ckpt.vec_normalize, ckpt.num_timesteps
        replay = ckpt.replay_buffer
        if not stats.is_file():  # fail before starting any worker
            raise FileNotFoundError(f"--resume: VecNormalize statistics {stats} for {resume} do not exist; "
                                    "resume from a run folder or a checkpoint saved by train.py")  # fmt: skip
        if ckpt.manifest is None:
            notes.append(f"warning: {resume} has no checkpoint manifest (written before train.py had them), "
                         f"so nothing shows that {stats.name} belongs to it")  # fmt: skip
        for given, used in ((files.model, resume), (files.vec_normalize, stats)):
            if given != used:
                notes.append(f"warning: {given} does not match {ckpt.manifest}; using its committed copy "
                             f"{used}")  # fmt: skip
        if not saved:
            notes.append(f"no {RUN_CONFIG} found near {args.resume}; using the command line's env settings")
        changed = sorted(k for k in hp_overrides if k in NETWORK_KEYS)
        if changed:
            raise ValueError(f"--hyperparams: {', '.join(changed)} shape(s) the network, which a resumed "
                             "model cannot change; start a new run instead")  # fmt: skip
    task = args.task or saved.get("task", DEFAULT_TASK)
    if task not in TASKS:
        raise ValueError(f"--resume: the run's task {task!r} is none of {list(TASKS)}")
    if saved.get("task") not in (None, task):
        raise ValueError(f"--task {task} differs from the resumed run's task {saved['task']!r}")
    saved_algo = saved.get("algo") or (detect_algorithm(resume) if resume is not None else None)
    algo = args.algo or saved_algo or "ppo"
    if saved_algo not in (None, algo):
        raise ValueError(f"--algo {algo} differs from the resumed run's algorithm {saved_algo!r}")
    if resume is not None and algo in OFF_POLICY and replay is None:
        notes.append(f"warning: {resume} was committed without its replay buffer; {algo.upper()} goes on "
                     "learning from an empty one")  # fmt: skip
    session = len(saved.get("sessions", []))
    seed = args.seed if args.seed is not None else int(saved.get("seed", 0)) + session
    n_envs = args.n_envs or int(saved.get("n_envs", min(8, os.cpu_count() or 1)))
    if args.out is not None:
        out = Path(args.out)
    elif resume is not None:  # continue in place
        out = files.run_dir if files.run_dir is not None else resume.parent
    else:
        out = Path("runs") / f"{task}_seed{seed}"
    source = None if files is None else (files.run_dir or resume.parent)
    in_place = source is not None and out.resolve() == source.resolve()
    occupied = any((out / name).exists() for name in (RUN_CONFIG, MODEL, MANIFEST))
    if occupied and not in_place and not args.overwrite:
        hint = f"continue it with --resume {out}, " if resume is None else ""
        raise ValueError(f"--out: {out} already holds a run; {hint}choose another --out, or pass --overwrite")
    try:
        hp_base = saved.get("hyperparams") if saved.get("hyperparams") else hyperparams_for(task, algo=algo)
        hyperparams = hyperparams_for(task, deep_merge(hp_base, hp_overrides), algo=algo)
    except ValueError as exc:
        raise ValueError(f"--hyperparams: {exc}") from None
    env_kwargs = deep_merge(saved.get("env_kwargs", {}), env_overrides)
    max_steps = args.max_episode_steps
    if max_steps is None:
        max_steps = saved.get("max_episode_steps")
    vec_env = args.vec_env or ("subproc" if n_envs > 1 else "dummy")
    residual = None if args.residual_scale is None else parse_residual_scale(args.residual_scale)
    if residual is not None and task not in RULES:
        raise ValueError(f"--residual-scale: the task {task!r} has no hand-written rule to correct "
                         f"(the rules: {sorted(RULES)})")  # fmt: skip
    frames = args.frame_stack if args.frame_stack is not None else 1
    if resume is not None:
        residual = _kept_on_resume("--residual-scale", args.residual_scale, residual,
                                   check_residual_scale(saved.get("residual_scale")))  # fmt: skip
        frames = _kept_on_resume("--frame-stack", args.frame_stack, frames, saved.get("frame_stack", 1))
    # a new run records the task's rule as it is now; a resumed one keeps the rule it was trained on
    if residual is None:
        rule = None
    elif resume is not None:
        rule = saved.get("residual_rule")
    else:
        rule = rule_settings(task)
    return TrainSettings(
        task=task, timesteps=args.timesteps, n_envs=n_envs, seed=seed, out=out, algo=algo,
        env_id=args.env_id or saved.get("env_id", DEFAULT_ENV_ID), env_kwargs=env_kwargs,
        max_episode_steps=max_steps, residual_scale=residual, residual_rule=rule, frame_stack=frames,
        hyperparams=hyperparams,
        hyperparam_overrides=hp_overrides,
        vec_env=vec_env, eval_freq=_setting(args.eval_freq, saved, "eval_freq", 10_000),
        eval_episodes=_setting(args.eval_episodes, saved, "eval_episodes", 5),
        checkpoint_freq=_setting(args.checkpoint_freq, saved, "checkpoint_freq", 20_000),
        resume=resume, resume_vec_normalize=stats,
        resume_num_timesteps=resume_steps, resume_replay_buffer=replay, clear_out=occupied and not in_place,
        device=args.device,
        torch_threads=args.torch_threads, progress_bar=args.progress_bar, tensorboard=args.tensorboard,
        verbose=args.verbose, history=list(saved.get("sessions", [])), notes=notes,
    )  # fmt: skip


def preflight(s: TrainSettings) -> None:  # noqa: C901 - one check per setting, in order
    """Check every setting before training starts, the way training will use it: the ranges of the
    seed and env count, the device, the env (built and reset with the settings), the model (built with the
    hyperparameters, or the resumed checkpoint loaded onto the env) and ``--out`` (created, written).

    :param s: the settings.
    :raises ValueError: for the first bad setting, naming its option and what is allowed.
    """
    from stable_baselines3.common.utils import get_device
    from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

    from agents.checkpoints import load_model, load_vec_normalize
    from agents.envs import make_env

    if not 0 <= s.seed <= MAX_SEED:
        raise ValueError(f"--seed must be an integer in [0, {MAX_SEED}], got {s.seed}")
    if not 1 <= s.n_envs <= MAX_ENVS:
        raise ValueError(f"--n-envs must be an integer in [1, {MAX_ENVS}], got {s.n_envs}")
    try:
        check_rollout(s.hyperparams, s.n_envs)
    except ValueError as exc:
        raise ValueError(f"--hyperparams: {exc}") from None
    try:
        get_device(s.device)
    except (RuntimeError, TypeError, ValueError):
        raise ValueError(f"--device must be cpu, cuda, cuda:N, mps or auto, got {s.device!r}") from None
    try:
        env = make_env(**s.env_args())
    except ValueError as exc:
        option = "--env-id" if str(exc).startswith("unknown env id") else "--env-kwargs"
        raise ValueError(f"{option}: {exc}") from None
    try:
        try:
            env.reset(seed=s.seed)
        except Exception as exc:  # the env's own checks, or a solver that cannot start
            raise ValueError(f"--env-kwargs: {s.env_id} fails to reset with {s.env_kwargs}: "
                             f"{type(exc).__name__}: {one_line(exc)}") from None  # fmt: skip
        venv = DummyVecEnv([lambda: env])
        _, _, norm_kwargs = split_hyperparams(s.hyperparams)
        if s.resume is None:
            check_hp = dict(s.hyperparams)
            if s.algo == "ppo":  # one env here: n_steps * n_envs >= 2 is checked above, so let one env have 2
                check_hp["n_steps"] = max(2, int(check_hp.get("n_steps", 2048)))
            else:  # a buffer of the real size is allocated when training starts, not for this check
                check_hp["buffer_size"] = min(int(check_hp.get("buffer_size", 1)), 1000)
                check_hp["batch_size"] = min(int(check_hp.get("batch_size", 1)), 1000)
            try:
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore")
                    build_model(
                        s.algo, check_hp, VecNormalize(venv, **norm_kwargs), seed=s.seed, device=s.device
                    )
            except Exception as exc:  # SB3's and torch's own checks
                raise ValueError(f"--hyperparams: {s.algo.upper()} rejects these settings: "
                                 f"{type(exc).__name__}: {one_line(exc)}") from None  # fmt: skip
        else:
            try:
                vec_normalize = load_vec_normalize(s.resume_vec_normalize, venv)
                _, overrides, _ = split_hyperparams({"normalize": {}, **s.hyperparam_overrides})
                model = load_model(s.resume, env=vec_normalize, device=s.device, algo=s.algo, **overrides)
            except (ValueError, FileNotFoundError) as exc:
                raise ValueError(f"--resume: {exc}") from None
            if s.resume_num_timesteps is not None and model.num_timesteps != s.resume_num_timesteps:
                raise ValueError(f"--resume: {s.resume} holds {model.num_timesteps} steps but its manifest "
                                 f"records {s.resume_num_timesteps}: not the committed model")  # fmt: skip
    finally:
        env.close()
    check_output_dir(s.out, "--out")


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
        "task": s.task, "algo": s.algo, "env_id": s.env_id, "env_kwargs": s.env_kwargs,
        "max_episode_steps": s.max_episode_steps, "residual_scale": s.residual_scale,
        "residual_rule": s.residual_rule, "frame_stack": s.frame_stack, "hyperparams": s.hyperparams,
        "seed": sessions[0]["seed"],
        "n_envs": s.n_envs, "vec_env": s.vec_env, "eval_freq": s.eval_freq, "eval_episodes": s.eval_episodes,
        "checkpoint_freq": s.checkpoint_freq, "num_timesteps": num_timesteps, "status": status,
        "checkpoint_format": CHECKPOINT_FORMAT, "sessions": sessions, "versions": _versions(),
    }  # fmt: skip
    with stopping.critical():
        atomic_write_bytes(s.out / RUN_CONFIG, (json.dumps(jsonable(cfg), indent=2) + "\n").encode())


def _save(model, vec_normalize, folder: Path, replay_buffer: bool = False) -> None:
    """Commit ``model`` + its statistics (+ its replay buffer) in ``folder`` (atomically; see
    :func:`commit_checkpoint`)."""
    commit_checkpoint(folder, model, vec_normalize, replay_name=REPLAY_BUFFER if replay_buffer else None)


def _close_env(env) -> None:
    """Close a VecEnv, also after a ``KeyboardInterrupt`` inside ``step_wait`` left some workers' replies
    unread (SB3's ``close`` would then wait for replies that were already read)."""
    if env is None:
        return
    from stable_baselines3.common.vec_env import SubprocVecEnv

    base = env
    while not isinstance(base, SubprocVecEnv) and hasattr(base, "venv"):
        base = base.venv
    if isinstance(base, SubprocVecEnv) and base.waiting and not base.closed:
        for remote in base.remotes:
            try:
                if remote.poll(2.0):
                    remote.recv()
            except (EOFError, OSError):
                pass
        base.waiting = False
    try:
        env.close()
    except (EOFError, BrokenPipeError, ConnectionResetError, OSError):  # workers already gone
        pass


def _logger_formats(s: TrainSettings) -> list[str]:
    formats = ["csv"]
    if s.verbose >= 1:
        formats.insert(0, "stdout")
    if s.tensorboard and importlib.util.find_spec("tensorboard") is not None:
        formats.append("tensorboard")
    return formats


def train(s: TrainSettings, callbacks: Sequence[Any] = ()) -> int:  # noqa: C901 - the session, in order
    """Run one training session and commit ``model.zip`` + ``vecnormalize.pkl`` in ``s.out``.

    SIGINT / SIGTERM (handled here unless :func:`main` or ``train.py`` already does) end training at the
    next env step; the checkpoint is committed with signals deferred.

    :param s: the settings (see :func:`preflight` for checking them first).
    :param callbacks: extra SB3 callbacks (appended after the built-in ones).
    :return: 0 when finished, 130 when stopped by SIGINT or ``KeyboardInterrupt``, 143 by SIGTERM (a
        consistent checkpoint is committed either way).
    """
    import torch
    from stable_baselines3.common.logger import configure
    from stable_baselines3.common.vec_env import VecNormalize

    from agents.callbacks import (
        VALIDATION_SEED_OFFSET,
        AtomicCheckpointCallback,
        CommitBestCallback,
        FixedEpisodesEvalCallback,
        PhysicsLoggerCallback,
        StoppableCallbackList,
        TqdmProgressCallback,
    )
    from agents.checkpoints import load_model, load_vec_normalize
    from agents.envs import make_vec_env

    installed_here = stopping.install()
    torch.set_num_threads(s.torch_threads)
    s.out.mkdir(parents=True, exist_ok=True)
    session = len(s.history)
    log_dir = s.out / "logs" / f"run_{session:03d}"
    _, _, norm_kwargs = split_hyperparams(s.hyperparams)
    off_policy = s.algo in OFF_POLICY
    env_args = s.env_args()
    venv = eval_venv = None
    try:
        venv = make_vec_env(s.n_envs, s.seed, vec_env=s.vec_env, monitor_dir=str(log_dir / "monitor"),
                            **env_args)  # fmt: skip
        if s.resume is not None:
            vec_normalize = load_vec_normalize(s.resume_vec_normalize, venv)
            vec_normalize.training = True
            for key, value in norm_kwargs.items():
                setattr(vec_normalize, key, value)
            # only what the command line changes (the zip holds the rest)
            _, overrides, _ = split_hyperparams({"normalize": {}, **s.hyperparam_overrides})
            model = load_model(s.resume, env=vec_normalize, device=s.device, algo=s.algo, **overrides)
            model.set_random_seed(s.seed)
            if off_policy and s.resume_replay_buffer is not None:
                model.load_replay_buffer(str(s.resume_replay_buffer))
        else:
            vec_normalize = VecNormalize(venv, **norm_kwargs)
            model = build_model(s.algo, s.hyperparams, vec_normalize, seed=s.seed, device=s.device,
                                verbose=s.verbose)  # fmt: skip
        model.verbose = s.verbose
        model.set_logger(configure(str(log_dir), _logger_formats(s)))

        cbs: list[Any] = [PhysicsLoggerCallback()]
        if s.checkpoint_freq > 0:
            cbs.append(AtomicCheckpointCallback(max(s.checkpoint_freq // s.n_envs, 1), s.out / "checkpoints",
                                                name_prefix=s.algo, verbose=s.verbose,
                                                replay_buffer=off_policy))  # fmt: skip
        if s.eval_freq > 0:
            # statistics copied from the training env at each evaluation (EvalCallback syncs them)
            eval_venv = VecNormalize(
                make_vec_env(1, s.seed + VALIDATION_SEED_OFFSET, vec_env="dummy", **env_args), training=False,
                norm_reward=False, norm_obs=norm_kwargs.get("norm_obs", True),
                clip_obs=norm_kwargs.get("clip_obs", 10.0),
            )  # fmt: skip
            cbs.append(FixedEpisodesEvalCallback(
                eval_venv, n_eval_episodes=s.eval_episodes, eval_freq=max(s.eval_freq // s.n_envs, 1),
                log_path=str(log_dir / "eval"), best_model_save_path=None, deterministic=True,
                callback_on_new_best=CommitBestCallback(s.out / "best"), verbose=s.verbose,
                validation_seed=s.seed + VALIDATION_SEED_OFFSET,
            ))  # fmt: skip
        use_rich = s.progress_bar and importlib.util.find_spec("rich") is not None
        if s.progress_bar and not use_rich:
            cbs.append(TqdmProgressCallback())
        cbs.extend(callbacks)

        started = datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds")
        start_steps = int(model.num_timesteps)
        record = {"session": session, "seed": s.seed, "started_utc": started,
                  "timesteps_requested": s.timesteps, "start_num_timesteps": start_steps,
                  "resumed_from": None if s.resume is None else str(s.resume), "n_envs": s.n_envs,
                  "log_dir": str(log_dir.relative_to(s.out)),
                  "validation_seed": s.seed + VALIDATION_SEED_OFFSET if s.eval_freq > 0 else None,
                  "hyperparam_overrides": s.hyperparam_overrides}  # fmt: skip
        sessions = [*s.history, record]
        if s.clear_out:  # --overwrite: the old run's checkpoints must not pair with this run
            with stopping.critical():
                clear_checkpoints(s.out)
        _write_run_config(s, sessions, start_steps, "running")
        target = s.timesteps if s.resume is None else start_steps + s.timesteps
        status, code = "finished", 0
        try:
            if not stopping.stop_requested():
                with stopping.forcible():
                    model.learn(total_timesteps=s.timesteps, callback=StoppableCallbackList(cbs),
                                reset_num_timesteps=s.resume is None, progress_bar=use_rich)  # fmt: skip
        except KeyboardInterrupt:
            status, code = "interrupted", stopping.exit_code(EXIT_INTERRUPTED)
        except Exception:  # save what there is, then let the error through
            with stopping.critical():
                record.update(status="crashed", end_num_timesteps=int(model.num_timesteps))
                _save(model, vec_normalize, s.out, off_policy)
                _write_run_config(s, sessions, int(model.num_timesteps), "crashed")
            raise
        else:
            if stopping.stop_requested() and model.num_timesteps < target:
                status, code = "interrupted", stopping.exit_code(EXIT_INTERRUPTED)
        with stopping.critical():
            _save(model, vec_normalize, s.out, off_policy)
            record.update(status=status, end_num_timesteps=int(model.num_timesteps))
            if stopping.received() is not None:
                record["signal"] = signal.Signals(stopping.received()).name
            _write_run_config(s, sessions, int(model.num_timesteps), status)
        if status == "interrupted":
            print(f"\ntrain.py: interrupted at {model.num_timesteps} steps; committed {s.out / MODEL} with "
                  f"{s.out / VEC_NORMALIZE} (continue with --resume {s.out})", file=sys.stderr)  # fmt: skip
        model.logger.close()
        if s.verbose:
            print(f"train.py: {status} at {model.num_timesteps} steps; model in {s.out / MODEL}")
        return code
    finally:
        for env in (eval_venv, venv):
            _close_env(env)
        if installed_here:
            stopping.uninstall()


def main(argv: Sequence[str] | None = None, callbacks: Sequence[Any] = ()) -> int:
    """Entry point of ``train.py``: parse, resolve and check every setting (:func:`preflight`), then train.

    :param argv: command-line arguments (None: ``sys.argv[1:]``).
    :param callbacks: extra SB3 callbacks (for tests and scripts).
    :return: the exit status (0 done, 130 / 143 stopped by SIGINT / SIGTERM).
    :raises SystemExit: with status 2 and one line on stderr for a bad argument or a checkpoint that
        cannot be resumed.
    """
    installed_here = stopping.install()
    try:
        parser = build_parser()
        args = parser.parse_args(argv)
        try:
            settings = resolve_settings(args)
            preflight(settings)
        except (ValueError, FileNotFoundError) as exc:
            parser.fail(exc)
        for note in settings.notes:
            print(f"{parser.prog}: {note}", file=sys.stderr)
        return train(settings, callbacks)
    finally:
        if installed_here:
            stopping.uninstall()


if __name__ == "__main__":
    stopping.install("train.py")
    try:
        code = main()
    finally:  # a late signal must not turn the exit status into -2 / -15
        stopping.ignore_for_exit()
    sys.exit(code)
