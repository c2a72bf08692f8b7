"""Hyperparameter search and multi-seed training on an Optuna storage: ``python -m agents.tune --help``.

Two commands share one design: a *study* in an Optuna storage (a SQLAlchemy URL: a sqlite file under
``--out`` by default, a server database such as PostgreSQL for several machines) holds a fixed set of
*slots*, one waiting trial each, enqueued once; every process that runs the same command against the
same storage and study name claims waiting trials one at a time and trains on each (PPO, SAC or TD3,
``--algo``; through
:mod:`agents.train`, so every check, checkpoint and signal rule of ``train.py`` applies), until none
is left. Any number of processes, on any number of machines, may join or leave at any time.

* ``search``: ``--trials N`` slots; the sampler (TPE by default) draws each slot's hyperparameters
  from the algorithm's space in :data:`SEARCH_SPACES` (data, with the reason for each range), a
  periodic deterministic evaluation is reported to the trial and a median pruner stops the poor ones
  early. The objective is the mean episode return of the last evaluation (the env's own rewards, not
  normalised).
* ``seeds``: one slot per seed of ``--seeds``, the seed fixed in the slot; the same hyperparameters
  for all (``--hyperparams``, or the best trial of a search study: ``--hyperparams-from``).

No two processes run the same slot (so the same seed): *the slots are enqueued once*, by the one
process whose ``create_study`` succeeded (a study name is unique in the storage; the others get
``DuplicatedStudyError``, wait until the creator has marked the study ready, and check that it was
made by the same command); *a slot is claimed atomically*: Optuna moves a trial from WAITING to
RUNNING in one transaction that fails for all but one process (a row lock; on sqlite every
transaction here is ``BEGIN IMMEDIATE``, so they are serialised). A process that finds no waiting
trial stops; one that loses the race for the last slot gets a fresh trial with no slot, which it
marks pruned (user attribute ``spare``) without training. A slot stopped by SIGINT / SIGTERM is
enqueued again (so a rerun finishes it); the slot of a process that died (no heartbeat for
2 x ``--heartbeat`` s) is failed and enqueued again by the next process that looks, at most
``--max-retries`` times. docs/cluster.md shows a SLURM array job.
"""

from __future__ import annotations

import argparse
import contextlib
import csv
import json
import math
import os
import random
import socket
import sys
import tempfile
import time
import warnings
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path
from typing import Any

from stable_baselines3.common.callbacks import BaseCallback

from agents import stopping
from agents.algorithms import ALGORITHMS
from agents.cli_utils import (
    OneLineArgumentParser,
    check_output_dir,
    deep_merge,
    int_in_range,
    jsonable,
    one_line,
    parse_kv_pairs,
)
from agents.envs import MAX_FRAME_STACK
from piezotail_env.cluster import EXTRA_HINT
from piezotail_env.tasks import DEFAULT_TASK, TASKS

__all__ = [
    "SEARCH_SPACE",
    "SEARCH_SPACES",
    "TrialEvalCallback",
    "build_parser",
    "check_space",
    "main",
    "open_storage",
    "parse_seeds",
    "sample_hyperparams",
]

PROG = "python -m agents.tune"
EXIT_USAGE = 2
#: User attributes of the study and its trials.
SETTINGS_ATTR = "piezotail_settings"
READY_ATTR = "piezotail_slots"
SLOT_ATTR = "slot"
SPARE_ATTR = "spare"
MAX_SEED = 2**31 - 1
MAX_SLOTS = 100_000
#: Seconds a joining process waits for the study's creator to enqueue the slots.
READY_TIMEOUT_S = 120.0

#: The search space of ``search --algo ppo``: one entry per PPO hyperparameter (dotted keys nest, as in
#: ``--hyperparams``). ``kind`` is ``float`` (``low``, ``high``, ``log``), ``int`` (``low``, ``high``,
#: ``log``) or ``categorical`` (``choices``: numbers or strings; ``values`` maps a string choice to
#: the hyperparameter's value). ``why`` is the reason for the range (shown by ``--help``). The
#: defaults of agents/hyperparams.py lie inside every range.
SEARCH_SPACE: dict[str, dict[str, Any]] = {
    "learning_rate": {
        "kind": "float", "low": 3e-5, "high": 1e-3, "log": True,
        "why": "Adam's step, the most sensitive PPO setting: log-uniform over a factor 30 around 3e-4",
    },
    "n_steps": {
        "kind": "categorical", "choices": [64, 128, 256, 512],
        "why": "rollout length per env: an env step is a whole coupled flapping cycle, so rollouts are "
        "short and updated often (256 by default)",
    },
    "batch_size": {
        "kind": "categorical", "choices": [32, 64, 128, 256],
        "why": "minibatch size, capped at the rollout (n_steps x n_envs) so that no minibatch is short",
    },
    "n_epochs": {
        "kind": "categorical", "choices": [5, 10, 20],
        "why": "passes over each rollout: expensive samples are re-used; the clip bounds the overfit",
    },
    "gamma": {
        "kind": "categorical", "choices": [0.95, 0.97, 0.98, 0.99, 0.995, 0.999],
        "why": "discount: 0.95 for the nearly myopic tradeoff and thrust tracking, 0.97-0.98 for the "
        "body's speed and the store (docs/training.md), up to 0.999; the search decides per task",
    },
    "gae_lambda": {
        "kind": "categorical", "choices": [0.9, 0.95, 0.98],
        "why": "GAE's bias-variance trade-off, around the usual 0.95",
    },
    "clip_range": {
        "kind": "categorical", "choices": [0.1, 0.2, 0.3],
        "why": "PPO's trust region, around the usual 0.2",
    },
    "ent_coef": {
        "kind": "float", "low": 1e-8, "high": 1e-2, "log": True,
        "why": "entropy bonus (0 by default): a little keeps the three commands exploring",
    },
    "policy_kwargs.log_std_init": {
        "kind": "float", "low": -2.0, "high": 0.0, "log": False,
        "why": "initial action noise, std e^x in [0.14, 1]: near 1 most actions are clipped at the "
        "[-1, 1] bounds (-0.5 by default)",
    },
    "policy_kwargs.net_arch": {
        "kind": "categorical", "choices": ["32x32", "64x64", "128x128"],
        "values": {"32x32": {"pi": [32, 32], "vf": [32, 32]}, "64x64": {"pi": [64, 64], "vf": [64, 64]},
                   "128x128": {"pi": [128, 128], "vf": [128, 128]}},
        "why": "hidden layers of the policy and value networks: a 14 -> 3 map needs few ((64, 64) by "
        "default)",
    },
}  # fmt: skip

#: The settings SAC and TD3 search alike (see :data:`SEARCH_SPACES`); the defaults of
#: agents/hyperparams.py lie inside every range.
_OFF_POLICY_SPACE: dict[str, dict[str, Any]] = {
    "learning_rate": {
        "kind": "float", "low": 1e-4, "high": 3e-3, "log": True,
        "why": "Adam's step of the actor and critics: log-uniform over a factor 30 around SB3's 3e-4",
    },
    "batch_size": {
        "kind": "categorical", "choices": [64, 128, 256, 512],
        "why": "replay minibatch (256 by default); a run of a few thousand steps holds few transitions, "
        "so larger batches re-use them more per gradient step",
    },
    "gamma": {
        "kind": "categorical", "choices": [0.9, 0.95, 0.97, 0.98, 0.99],
        "why": "discount: 0.95-0.98 by task (the horizon of the demand, the store or the body's speed, "
        "docs/training.md); the search decides per task",
    },
    "tau": {
        "kind": "categorical", "choices": [0.002, 0.005, 0.01, 0.02],
        "why": "Polyak rate of the target networks, around SB3's 0.005",
    },
    "learning_starts": {
        "kind": "categorical", "choices": [100, 250, 500, 1000],
        "why": "random-command steps that fill the buffer before learning (500, about 8 episodes, by "
        "default): each costs a coupled solve, so fewer start learning sooner",
    },
    "gradient_steps": {
        "kind": "categorical", "choices": [1, 2, 4],
        "why": "gradient steps per env step (2 by default): an env step costs about 50 of them, so a "
        "higher update-to-data ratio is cheap; too high overfits the critics to a small buffer",
    },
    "policy_kwargs.net_arch": {
        "kind": "categorical", "choices": ["64x64", "256x256", "400x300"],
        "values": {"64x64": [64, 64], "256x256": [256, 256], "400x300": [400, 300]},
        "why": "hidden layers of the actor and critics ((256, 256) by default, SB3's; (400, 300) is the "
        "TD3 paper's)",
    },
}  # fmt: skip

#: The search space of each algorithm (``search --algo``), as :data:`SEARCH_SPACE` is PPO's.
SEARCH_SPACES: dict[str, dict[str, dict[str, Any]]] = {
    "ppo": SEARCH_SPACE,
    "sac": {
        **_OFF_POLICY_SPACE,
        "ent_coef": {
            "kind": "categorical", "choices": ["auto", "auto_0.1", "0.01", "0.001"],
            "values": {"0.01": 0.01, "0.001": 0.001},
            "why": "entropy coefficient: tuned towards the target entropy ('auto', the default, from 1 "
            "or from 0.1) or fixed",
        },
    },
    "td3": {
        **_OFF_POLICY_SPACE,
        "action_noise.sigma": {
            "kind": "categorical", "choices": [0.05, 0.1, 0.2, 0.3],
            "why": "std of TD3's Gaussian exploration noise in action units ([-1, 1]; 0.1 by default)",
        },
        "policy_delay": {
            "kind": "categorical", "choices": [1, 2, 3],
            "why": "critic updates per actor update (2 by default, the TD3 paper's)",
        },
    },
}  # fmt: skip


# ---------------------------------------------------------------------------- the search space
def check_space(space: dict[str, dict[str, Any]]) -> None:
    """Refuse a malformed search space (naming the key): a kind other than float / int /
    categorical, bounds not finite or not ``low < high``, a log range that is not positive, or no
    choices.

    :raises ValueError: naming the key and what is allowed.
    """
    if not isinstance(space, dict) or not space:
        raise ValueError("the search space must be a non-empty dict of hyperparameter -> range")
    for key, dim in space.items():
        kind = dim.get("kind") if isinstance(dim, dict) else None
        if kind in ("float", "int"):
            lo, hi = dim.get("low"), dim.get("high")
            numbers = [v for v in (lo, hi) if isinstance(v, (int, float)) and not isinstance(v, bool)]
            ok = len(numbers) == 2 and all(math.isfinite(v) for v in numbers)
            if not ok or not numbers[0] < numbers[1] or (dim.get("log") and numbers[0] <= 0):
                raise ValueError(f"search space {key!r}: low and high must be finite numbers with low < high "
                                 f"(and low > 0 for a log range), got low={lo!r} high={hi!r}")  # fmt: skip
        elif kind == "categorical":
            choices = dim.get("choices")
            if not isinstance(choices, list) or not choices:
                raise ValueError(f"search space {key!r}: choices must be a non-empty list, got {choices!r}")
        else:
            raise ValueError(
                f"search space {key!r}: kind must be 'float', 'int' or 'categorical', got {kind!r}"
            )


def _set_dotted(out: dict[str, Any], key: str, value: Any) -> None:
    *parents, last = key.split(".")
    node = out
    for part in parents:
        node = node.setdefault(part, {})
    node[last] = value


def _dotted_keys(tree: dict[str, Any], prefix: str = "") -> set[str]:
    keys = set()
    for k, v in tree.items():
        keys.add(prefix + k)
        if isinstance(v, dict):
            keys |= _dotted_keys(v, prefix + k + ".")
    return keys


def sample_hyperparams(trial, space: dict[str, dict[str, Any]], fixed: dict[str, Any], n_envs: int) -> dict:
    """The hyperparameter overrides of one trial: every dimension of ``space`` that ``fixed`` (the
    ``--hyperparams`` overrides) does not set, drawn by the trial's sampler, then ``fixed`` merged in;
    PPO's ``batch_size`` capped at ``n_steps * n_envs``.

    :param trial: an :class:`optuna.Trial`.
    :return: nested overrides for :func:`agents.hyperparams.hyperparams_for`.
    """
    given = _dotted_keys(fixed)
    out: dict[str, Any] = {}
    for key, dim in space.items():
        if key in given:
            continue
        if dim["kind"] == "float":
            value = trial.suggest_float(key, dim["low"], dim["high"], log=bool(dim.get("log")))
        elif dim["kind"] == "int":
            value = trial.suggest_int(key, int(dim["low"]), int(dim["high"]), log=bool(dim.get("log")))
        else:
            value = trial.suggest_categorical(key, dim["choices"])
            value = dim.get("values", {}).get(value, value)
        _set_dotted(out, key, value)
    out = deep_merge(out, fixed)
    if "batch_size" in out and "n_steps" in out:  # PPO: no minibatch longer than the rollout
        out["batch_size"] = min(int(out["batch_size"]), int(out["n_steps"]) * n_envs)
    return out


def _flatten(tree: dict[str, Any], prefix: str = "") -> list[str]:
    """``KEY=VALUE`` strings (dotted keys, ``repr`` values) that :func:`parse_kv_pairs` reads back."""
    out = []
    for k, v in tree.items():
        if isinstance(v, dict) and v:
            out += _flatten(v, prefix + k + ".")
        else:
            out.append(f"{prefix}{k}={v!r}")
    return out


def parse_seeds(text: str) -> list[int]:
    """Seeds from ``0,1,5`` or ranges ``0-9`` (inclusive) or both (``0-3,10``), each in [0, 2**31 - 1],
    no repeats.

    :raises ValueError: naming ``--seeds`` and the rule.
    """
    seeds: list[int] = []
    for part in (p.strip() for p in str(text).split(",")):
        if not part:
            continue
        lo, sep, hi = part.partition("-")
        try:
            values = range(int(lo), int(hi) + 1) if sep else [int(lo)]
        except ValueError:
            raise ValueError(f"--seeds must list integers or ranges A-B (0-9,20), got {text!r}") from None
        seeds += list(values)
    if not seeds or len(seeds) > MAX_SLOTS or any(not 0 <= s <= MAX_SEED for s in seeds):
        raise ValueError(f"--seeds must list 1 to {MAX_SLOTS} integers in [0, {MAX_SEED}], got {text!r}")
    if len(set(seeds)) != len(seeds):
        raise ValueError(f"--seeds must not repeat a seed, got {text!r}")
    return seeds


# ---------------------------------------------------------------------------- the storage
def _sqlite_path(url: str) -> Path | None:
    """The database file of a ``sqlite:///FILE`` URL (None for other URLs and in-memory sqlite)."""
    from sqlalchemy.engine import make_url

    parsed = make_url(url)
    if parsed.get_backend_name() != "sqlite" or parsed.database in (None, "", ":memory:"):
        return None
    return Path(parsed.database)


def _serialize_sqlite(engine) -> None:
    """Make every transaction of ``engine`` (sqlite) ``BEGIN IMMEDIATE``: it takes the write lock at
    its start, so a claim (read the state, then write it) never interleaves with another process's,
    and a busy database is waited for (the connection's timeout) instead of failing with "database is
    locked" (SQLAlchemy's recipe for pysqlite)."""
    from sqlalchemy import event

    @event.listens_for(engine, "connect")
    def _no_implicit_begin(dbapi_connection, _record) -> None:
        dbapi_connection.isolation_level = None

    @event.listens_for(engine, "begin")
    def _begin_immediate(connection) -> None:
        connection.exec_driver_sql("BEGIN IMMEDIATE")

    engine.dispose()  # the connections opened so far predate the listeners


@contextlib.contextmanager
def _file_lock(path: Path | None) -> Iterator[None]:
    """An exclusive lock on ``path`` + ``.lock`` meanwhile (none when ``path`` is None): the first
    processes that open one new sqlite file create its tables one at a time."""
    if path is None:
        yield
        return
    import fcntl

    path.parent.mkdir(parents=True, exist_ok=True)
    with open(f"{path}.lock", "a") as fh:
        fcntl.flock(fh, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(fh, fcntl.LOCK_UN)


def open_storage(url: str, heartbeat_s: int = 60, max_retries: int = 2):
    """The Optuna RDB storage of ``url`` with heartbeats: a trial whose process stopped beating for
    ``2 * heartbeat_s`` is failed by the next process that looks and enqueued again (at most
    ``max_retries`` times; RetryHeartbeatStaleTrialCallback).

    :param url: a SQLAlchemy URL (``sqlite:///runs/tune/optuna.db``, ``postgresql://user@host/db``).
    :raises ValueError: naming ``--storage`` when the URL is malformed or the database cannot be opened.
    """
    import optuna
    import sqlalchemy

    try:
        db_file = _sqlite_path(url)
    except sqlalchemy.exc.ArgumentError as exc:
        raise ValueError(f"--storage must be a SQLAlchemy URL (sqlite:///FILE, postgresql://USER@HOST/DB), "
                         f"got {url!r}: {one_line(exc)}") from None  # fmt: skip
    engine_kwargs = {"connect_args": {"timeout": 120}} if db_file is not None else {}
    try:
        with _file_lock(db_file), warnings.catch_warnings():
            warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
            storage = optuna.storages.RDBStorage(
                url, engine_kwargs=engine_kwargs, heartbeat_interval=heartbeat_s,
                grace_period=2 * heartbeat_s,
                heartbeat_stale_trial_callback=optuna.storages.RetryHeartbeatStaleTrialCallback(max_retries),
            )  # fmt: skip
    except (
        sqlalchemy.exc.SQLAlchemyError,
        optuna.exceptions.StorageInternalError,
        ImportError,
        OSError,
    ) as exc:
        raise ValueError(f"--storage: cannot open {url!r}: {type(exc).__name__}: {one_line(exc)}") from None
    if db_file is not None:
        _serialize_sqlite(storage.engine)
    return storage


def _open_study(storage, name: str, settings: dict[str, Any], slots: list[dict[str, Any]], sampler, pruner):
    """The study ``name``: created with ``slots`` enqueued when it is new, else loaded once its creator
    marked it ready, and checked to come from the same ``settings``.

    :raises ValueError: when the study was made by another command (naming the differing settings) or
        was never made ready.
    """
    import optuna

    try:
        study = optuna.create_study(storage=storage, study_name=name, direction="maximize", sampler=sampler,
                                    pruner=pruner)  # fmt: skip
    except optuna.exceptions.DuplicatedStudyError:
        study = optuna.load_study(study_name=name, storage=storage, sampler=sampler, pruner=pruner)
    else:  # this process created it: it alone enqueues the slots
        study.set_user_attr(SETTINGS_ATTR, settings)
        for i, params in enumerate(slots):
            study.enqueue_trial(params, user_attrs={SLOT_ATTR: i})
        study.set_user_attr(READY_ATTR, len(slots))  # last: the study is complete
        return study
    deadline = time.monotonic() + READY_TIMEOUT_S
    while READY_ATTR not in study.user_attrs:
        if stopping.stop_requested():
            raise KeyboardInterrupt
        if time.monotonic() > deadline:
            raise ValueError(f"--study-name: study {name!r} exists but its slots were never all enqueued "
                             "(the process that created it stopped); delete it (optuna delete-study) and "
                             "start again")  # fmt: skip
        time.sleep(0.2 + 0.3 * random.random())
    theirs = study.user_attrs.get(SETTINGS_ATTR, {})
    differ = sorted(k for k in set(theirs) | set(settings) if theirs.get(k) != settings.get(k))
    if differ:
        raise ValueError(f"--study-name: study {name!r} in this storage was made by another command "
                         f"(it differs in {', '.join(differ)}); give the same options or another "
                         "--study-name")  # fmt: skip
    return study


# ---------------------------------------------------------------------------- one trial
class TrialEvalCallback(BaseCallback):
    """Evaluate the deterministic policy every ``eval_freq`` calls (one call = ``n_envs`` env steps)
    and at the end of training, report each mean episode return (the env's rewards) to the Optuna
    trial, and stop training when ``prune`` and the trial's pruner says so.

    :param trial: the :class:`optuna.Trial`.
    :param make_eval_env: builds the evaluation env: a VecNormalize in eval mode, whose statistics are
        copied from the training env before each evaluation (as SB3's EvalCallback does).
    :param eval_freq: calls between evaluations (0: only at the end).
    :param n_episodes: episodes per evaluation.
    :param prune: ask the pruner after each periodic evaluation.
    """

    def __init__(self, trial, make_eval_env: Callable[[], Any], eval_freq: int, n_episodes: int,
                 prune: bool) -> None:  # fmt: skip
        super().__init__(0)
        self.trial, self.make_eval_env = trial, make_eval_env
        self.eval_freq, self.n_episodes, self.prune = eval_freq, n_episodes, prune
        self.eval_env: Any = None
        self.last_mean: float | None = None
        self.last_step = -1
        self.pruned = False
        #: the last evaluation was at the end of training
        self.complete = False

    def _init_callback(self) -> None:
        self.eval_env = self.make_eval_env()

    def _evaluate(self) -> None:
        from stable_baselines3.common.evaluation import evaluate_policy
        from stable_baselines3.common.vec_env import sync_envs_normalization

        sync_envs_normalization(self.training_env, self.eval_env)
        mean, _ = evaluate_policy(
            self.model, self.eval_env, n_eval_episodes=self.n_episodes, deterministic=True
        )
        self.last_mean, self.last_step = float(mean), int(self.num_timesteps)
        self.trial.report(self.last_mean, self.last_step)

    def _on_step(self) -> bool:
        if self.eval_freq > 0 and self.n_calls % self.eval_freq == 0 and not stopping.stop_requested():
            self._evaluate()
            if self.prune and self.trial.should_prune():
                self.pruned = True
                return False
        return True

    def _on_training_end(self) -> None:
        try:
            if not self.pruned and not stopping.stop_requested() and self.last_step != self.num_timesteps:
                self._evaluate()
            self.complete = self.last_step == self.num_timesteps
        finally:
            if self.eval_env is not None:
                self.eval_env.close()


class _Stopped(Exception):
    """Training was stopped by SIGINT / SIGTERM (the slot is enqueued again)."""


def _train_argv(args: argparse.Namespace, seed: int, out: Path, overrides: dict[str, Any]) -> list[str]:
    argv = ["--task", args.task, "--algo", args.algo, "--timesteps", str(args.timesteps),
            "--n-envs", str(args.n_envs), "--seed", str(seed), "--out", str(out), "--overwrite",
            "--eval-freq", "0",
            "--checkpoint-freq", str(args.checkpoint_freq), "--no-progress-bar", "--verbose",
            str(args.train_verbose), "--torch-threads", str(args.torch_threads)]  # fmt: skip
    if args.env_kwargs:
        argv += ["--env-kwargs", *args.env_kwargs]
    if overrides:
        argv += ["--hyperparams", *_flatten(overrides)]
    if args.max_episode_steps is not None:
        argv += ["--max-episode-steps", str(args.max_episode_steps)]
    if args.residual_scale is not None:
        argv += ["--residual-scale", args.residual_scale]
    if args.frame_stack is not None:
        argv += ["--frame-stack", str(args.frame_stack)]
    return argv


def _train_settings(argv: list[str]):
    """train.py's settings for ``argv``, checked (:func:`agents.train.preflight`); ValueError otherwise."""
    from agents import train as tr

    parser = tr.build_parser()

    def _raise(message: str):
        raise ValueError(one_line(message))

    parser.error = _raise  # type: ignore[method-assign]  # a ValueError, not an exit
    settings = tr.resolve_settings(parser.parse_args(argv))
    tr.preflight(settings)
    return settings


def _eval_env_factory(settings) -> Callable[[], Any]:
    from stable_baselines3.common.vec_env import VecNormalize

    from agents.envs import make_vec_env
    from agents.hyperparams import split_hyperparams

    _, _, norm = split_hyperparams(settings.hyperparams)
    env_args = settings.env_args()

    def make() -> Any:
        venv = make_vec_env(1, settings.seed + 10_000, vec_env="dummy", **env_args)
        return VecNormalize(venv, training=False, norm_reward=False, norm_obs=norm.get("norm_obs", True),
                            clip_obs=norm.get("clip_obs", 10.0))  # fmt: skip

    return make


def _run_trial(args: argparse.Namespace, trial, seed: int, run_dir: Path, overrides: dict[str, Any],
               prune: bool) -> float:  # fmt: skip
    """Train one slot; the last evaluation's mean return, or TrialPruned / _Stopped."""
    import optuna

    from agents import train as tr

    trial.set_user_attr("hyperparams", jsonable(overrides))
    trial.set_user_attr("run_dir", str(run_dir))
    trial.set_user_attr("worker", f"{socket.gethostname()}:{os.getpid()}")
    settings = _train_settings(_train_argv(args, seed, run_dir, overrides))
    eval_freq = max(args.eval_freq // args.n_envs, 1) if args.eval_freq > 0 else 0
    cb = TrialEvalCallback(trial, _eval_env_factory(settings), eval_freq, args.eval_episodes, prune)
    code = tr.train(settings, callbacks=[cb])
    if code != 0 or not (cb.pruned or cb.complete):  # a signal ended it before its final evaluation
        raise _Stopped(f"stopped by a signal (exit status {code})")
    if cb.pruned:
        raise optuna.TrialPruned(f"pruned at {cb.last_step} steps (mean return {cb.last_mean:.4g})")
    if cb.last_mean is None:  # pragma: no cover - _on_training_end evaluates
        raise RuntimeError("no evaluation took place")
    return cb.last_mean


class _Objective:
    """The objective of one claimed slot (see the module docstring); ``spare`` is set when this process
    got a trial that is not a slot (the last one went to another process)."""

    def __init__(self, args: argparse.Namespace, space: dict[str, dict[str, Any]] | None,
                 fixed: dict[str, Any], study) -> None:  # fmt: skip
        self.args, self.space, self.fixed, self.study = args, space, fixed, study
        self.spare = False

    def __call__(self, trial) -> float:
        import optuna

        args = self.args
        slot = trial.user_attrs.get(SLOT_ATTR)
        if slot is None:
            self.spare = True
            trial.set_user_attr(SPARE_ATTR, True)
            raise optuna.TrialPruned("no slot left: another process claimed the last one")
        if self.space is None:
            seed = trial.suggest_int("seed", 0, MAX_SEED)
            run_dir, overrides, prune = args.out / "seeds" / f"seed_{seed}", self.fixed, False
        else:
            seed = args.seed
            run_dir = args.out / "trials" / f"slot_{slot:05d}"
            overrides = sample_hyperparams(trial, self.space, self.fixed, args.n_envs)
            prune = args.pruner != "none"
        what = f"trial {trial.number} (slot {slot}, seed {seed})"
        print(f"{PROG}: {what}: training in {run_dir}", file=sys.stderr)
        try:
            value = _run_trial(args, trial, seed, run_dir, overrides, prune)
        except _Stopped:
            self.study.enqueue_trial(
                dict(trial.params), user_attrs={SLOT_ATTR: slot, "requeued_from": trial.number}
            )
            print(f"{PROG}: {what}: stopped; its slot is enqueued again", file=sys.stderr)
            raise
        except optuna.TrialPruned as exc:
            print(f"{PROG}: {what}: {exc}", file=sys.stderr)
            raise
        except Exception as exc:
            print(f"{PROG}: {what}: failed: {type(exc).__name__}: {one_line(exc)}", file=sys.stderr)
            raise
        print(f"{PROG}: {what}: mean return {value:.6g}", file=sys.stderr)
        return value


# ---------------------------------------------------------------------------- the command line
def _space_epilog() -> str:
    parts = []
    for algo, space in SEARCH_SPACES.items():
        lines = []
        for key, dim in space.items():
            if dim["kind"] == "categorical":
                rng = "{" + ", ".join(str(c) for c in dim["choices"]) + "}"
            else:
                rng = f"[{dim['low']:g}, {dim['high']:g}]{' log' if dim.get('log') else ''}"
            lines.append(f"{key} {rng}: {dim['why']}")
        parts.append(f"{algo.upper()}: " + "; ".join(lines))
    return " || ".join(parts)


def _common_options(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--out",
        type=Path,
        required=True,
        metavar="DIR",
        help="study folder: one run folder per slot (trials/slot_<n>/ or seeds/seed_<s>/, train.py's "
        "layout), trials.csv, and the default sqlite storage; created and checked writable first",
    )
    p.add_argument(
        "--storage",
        default=None,
        metavar="URL",
        help="Optuna storage, a SQLAlchemy URL: sqlite:///FILE for the processes of one machine "
        "(default: sqlite:///DIR/optuna.db), postgresql://USER:PASSWORD@HOST/DB (or mysql://...) "
        "for several machines; every process of one study gives the same URL",
    )
    p.add_argument(
        "--study-name",
        default=None,
        metavar="NAME",
        help="the study in the storage (default: '<command>-<task>' for PPO, '<command>-<algo>-<task>' "
        "for SAC and TD3); processes with the same "
        "storage and name share its slots, and must give the same options (checked)",
    )
    p.add_argument("--task", choices=TASKS, default=DEFAULT_TASK, help=f"env task (default {DEFAULT_TASK})")
    p.add_argument(
        "--algo",
        choices=tuple(ALGORITHMS),
        default="ppo",
        help="SB3 algorithm of every trial (default ppo); a search draws from its own space (below)",
    )
    p.add_argument(
        "--timesteps",
        type=int_in_range(1, 10**12),
        required=True,
        metavar="N",
        help="env steps of each trial's training, an integer in [1, 1e12]",
    )
    p.add_argument(
        "--n-envs",
        type=int_in_range(1, 256),
        default=1,
        metavar="N",
        help="parallel envs of each trial, 1 to 256 (default 1: run one process per core instead)",
    )
    p.add_argument(
        "--env-kwargs",
        nargs="+",
        default=None,
        metavar="KEY=VALUE",
        help="env arguments of every trial, as for train.py (e.g. fidelity=fast harvest_weight=0.5)",
    )
    p.add_argument(
        "--hyperparams",
        nargs="+",
        default=None,
        metavar="KEY=VALUE",
        help="settings of the algorithm fixed for every trial, as for train.py; a key given here is not "
        "searched",
    )
    p.add_argument(
        "--residual-scale",
        default=None,
        metavar="S",
        help="every trial learns a residual policy on the task's rule, as train.py --residual-scale "
        "(S in (0, 2], or one scale per action entry: 0.3,2,0.3); default: none",
    )
    p.add_argument(
        "--frame-stack",
        type=int_in_range(1, MAX_FRAME_STACK),
        default=None,
        metavar="K",
        help=f"every trial's policy sees the latest K observations, as train.py --frame-stack, K in [1, "
        f"{MAX_FRAME_STACK}]; default: 1",
    )
    p.add_argument(
        "--max-episode-steps",
        type=int_in_range(1, 10**7),
        default=None,
        metavar="N",
        help="episode length in env steps, 1 to 1e7 (default: the registration's 64)",
    )
    p.add_argument(
        "--eval-freq",
        type=int_in_range(0, 10**12),
        default=10_000,
        metavar="N",
        help="evaluate every N total training steps (reported to the trial; the pruner looks at "
        "it) and at the end; 0: at the end only (default 10000)",
    )
    p.add_argument(
        "--eval-episodes",
        type=int_in_range(1, 10**6),
        default=5,
        metavar="N",
        help="episodes per evaluation, >= 1 (default 5); the objective is their mean return",
    )
    p.add_argument(
        "--checkpoint-freq",
        type=int_in_range(0, 10**12),
        default=0,
        metavar="N",
        help="train.py's periodic checkpoints every N steps; 0 (default): only the final model",
    )
    p.add_argument(
        "--heartbeat",
        type=int_in_range(1, 86_400),
        default=60,
        metavar="S",
        help="seconds between a running trial's heartbeats, 1 to 86400 (default 60); a trial "
        "silent for twice this (its process died) is failed and its slot enqueued again",
    )
    p.add_argument(
        "--max-retries",
        type=int_in_range(0, 100),
        default=2,
        metavar="N",
        help="how often a dead process's slot is enqueued again, 0 to 100 (default 2)",
    )
    p.add_argument(
        "--torch-threads",
        type=int_in_range(1, 1024),
        default=1,
        metavar="N",
        help="torch threads of each trial's trainer, 1 to 1024 (default 1)",
    )
    p.add_argument(
        "--train-verbose",
        type=int,
        choices=(0, 1, 2),
        default=0,
        help="SB3 verbosity of each trial's training (default 0)",
    )


def build_parser() -> OneLineArgumentParser:
    """The command line of ``python -m agents.tune``."""
    p = OneLineArgumentParser(
        prog=PROG,
        description="Hyperparameter search ('search') and multi-seed training ('seeds') of PPO, SAC or TD3 "
        "on PiezoTail-v0, on an Optuna storage shared by any number of processes and machines: run the same "
        "command in each (e.g. a SLURM array job, docs/cluster.md); each claims the study's waiting slots "
        "one at a time until none is left, and no slot (no seed) is run by two processes. Needs the "
        f"cluster extra ({EXTRA_HINT}).",
        epilog="Exit status: 0 when no waiting slot is left (others may still be running theirs); 2 a bad "
        "argument or a study made by another command (one line on stderr); 130 / 143 stopped by SIGINT / "
        "SIGTERM (the slot in training is enqueued again: rerun the command to finish it).",
    )
    sub = p.add_subparsers(dest="mode", required=True)
    s = sub.add_parser(
        "search",
        help="hyperparameter search: --trials slots, each trained with hyperparameters the sampler draws",
        description="Search the hyperparameters of --algo: the study holds --trials slots; each is trained "
        "with hyperparameters drawn by the sampler from the search space below (--hyperparams fixes some), "
        "evaluated every --eval-freq steps (reported for pruning) and at the end; the objective is the "
        "final mean evaluation return (maximised).",
        epilog="Search spaces (agents/tune.py SEARCH_SPACES): " + _space_epilog().replace("%", "%%"),
    )
    s.add_argument(
        "--trials",
        type=int_in_range(1, MAX_SLOTS),
        required=True,
        metavar="N",
        help=f"slots of the study in all (not per process), 1 to {MAX_SLOTS}; fixed when it is created",
    )
    s.add_argument(
        "--seed",
        type=int_in_range(0, MAX_SEED),
        default=0,
        help=f"training seed of every trial, in [0, {MAX_SEED}] (default 0)",
    )
    s.add_argument(
        "--sampler",
        choices=("tpe", "random"),
        default="tpe",
        help="Optuna sampler: 'tpe' (default; random for its first 10 trials) or 'random'",
    )
    s.add_argument(
        "--sampler-seed",
        type=int_in_range(0, MAX_SEED),
        default=None,
        help="seed of this process's sampler (default: none; give each process its own)",
    )
    s.add_argument(
        "--pruner",
        choices=("median", "none"),
        default="median",
        help="'median' (default): stop a trial whose evaluation is below the median of the "
        "finished trials' at the same step (after 3 finished trials and the first evaluation); "
        "'none'",
    )
    _common_options(s)
    d = sub.add_parser(
        "seeds",
        help="train the same settings with several seeds, one slot per seed",
        description="Train --algo with the same settings and each seed of --seeds (one slot per seed, "
        "claimed by one process); each run is evaluated at the end (and every --eval-freq steps). "
        "Prints the mean and spread of the final returns.",
    )
    d.add_argument(
        "--seeds",
        type=str,
        required=True,
        metavar="LIST",
        help="seeds, e.g. 0-9 or 0,1,2 or 0-4,10 (each in [0, 2**31 - 1], no repeats)",
    )
    d.add_argument(
        "--hyperparams-from",
        default=None,
        metavar="STUDY",
        help="start from the hyperparameters of the best trial of the search study STUDY in the "
        "same storage (--hyperparams still override them)",
    )
    _common_options(d)
    return p


def _settings(args: argparse.Namespace, fixed: dict[str, Any], space: dict[str, Any] | None,
              slots: list[dict[str, Any]]) -> dict[str, Any]:  # fmt: skip
    """What the study's runs depend on (every process must agree)."""
    keys = ("mode", "task", "algo", "timesteps", "n_envs", "max_episode_steps", "residual_scale",
            "frame_stack", "eval_freq", "eval_episodes", "checkpoint_freq")  # fmt: skip
    out = {k: getattr(args, k) for k in keys}
    out.update(env_kwargs=parse_kv_pairs(args.env_kwargs, option="--env-kwargs"), hyperparams=fixed,
               slots=slots)  # fmt: skip
    if space is not None:
        out.update(space=space, seed=args.seed, sampler=args.sampler, pruner=args.pruner)
    return jsonable(out)


def _best_hyperparams(storage, name: str) -> dict[str, Any]:
    import optuna

    try:
        study = optuna.load_study(study_name=name, storage=storage)
        best = study.best_trial
    except KeyError:
        raise ValueError(f"--hyperparams-from: no study {name!r} in this storage") from None
    except ValueError:
        raise ValueError(f"--hyperparams-from: study {name!r} has no finished trial yet") from None
    return dict(best.user_attrs.get("hyperparams", {}))


def _check(args: argparse.Namespace):
    """Every option checked (ValueError naming it); returns (study, objective)."""
    import optuna

    fixed = parse_kv_pairs(args.hyperparams, option="--hyperparams")
    if args.mode == "seeds":
        space, slots = None, [{"seed": s} for s in parse_seeds(args.seeds)]
    else:
        space, slots = SEARCH_SPACES[args.algo], [{} for _ in range(args.trials)]
        check_space(space)
    _check_hyperparams(args.task, fixed, space, args.algo)
    args.out = check_output_dir(args.out, "--out")
    url = args.storage or f"sqlite:///{(args.out / 'optuna.db').resolve()}"
    storage = open_storage(url, args.heartbeat, args.max_retries)
    if getattr(args, "hyperparams_from", None) is not None:
        fixed = deep_merge(_best_hyperparams(storage, args.hyperparams_from), fixed)
        _check_hyperparams(args.task, fixed, space, args.algo)
    probe = args.out / ".preflight"  # train.py's own checks, once, before any slot is claimed
    _train_settings(_train_argv(args, slots[0].get("seed", getattr(args, "seed", 0)), probe, fixed))
    _remove_tree(probe)
    if args.mode == "search":
        sampler = (optuna.samplers.TPESampler(seed=args.sampler_seed) if args.sampler == "tpe"
                   else optuna.samplers.RandomSampler(seed=args.sampler_seed))  # fmt: skip
        pruner = (optuna.pruners.MedianPruner(n_startup_trials=3, n_warmup_steps=0) if args.pruner == "median"
                  else optuna.pruners.NopPruner())  # fmt: skip
    else:
        sampler, pruner = optuna.samplers.RandomSampler(), optuna.pruners.NopPruner()
    name = args.study_name or "-".join([args.mode, *([args.algo] if args.algo != "ppo" else []), args.task])
    study = _open_study(storage, name, _settings(args, fixed, space, slots), slots, sampler, pruner)
    return study, _Objective(args, space, fixed, study)


def _check_hyperparams(task: str, fixed: dict[str, Any], space: dict[str, dict[str, Any]] | None,
                       algo: str = "ppo") -> None:  # fmt: skip
    """The fixed settings, and with them every end of every range of ``space``, are valid ``algo``
    settings."""
    from agents.hyperparams import hyperparams_for

    try:
        hyperparams_for(task, fixed, algo)
        for key, dim in (space or {}).items():
            ends = dim["choices"] if dim["kind"] == "categorical" else [dim["low"], dim["high"]]
            for v in ends:
                hp: dict[str, Any] = {}
                _set_dotted(hp, key, dim.get("values", {}).get(v, v) if isinstance(v, str) else v)
                hyperparams_for(task, deep_merge(hp, fixed), algo)
    except ValueError as exc:
        raise ValueError(f"--hyperparams: {exc}") from None


def _remove_tree(path: Path) -> None:
    import shutil

    shutil.rmtree(path, ignore_errors=True)


def _waiting(study) -> bool:
    from optuna.trial import TrialState

    return bool(study.get_trials(deepcopy=False, states=(TrialState.WAITING,)))


def _work(study, objective) -> None:
    """Claim and run slots until none is waiting, a signal arrives, or the last one went elsewhere."""
    import optuna

    while not stopping.stop_requested():
        if not _waiting(study):
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
                optuna.storages.fail_stale_trials(study)  # a dead process's slot comes back as waiting
            if not _waiting(study):
                return
        study.optimize(objective, n_trials=1, catch=(Exception,), gc_after_trial=False)
        if objective.spare:
            return


def _summary(study, out: Path) -> str:
    """One line on the study's state; writes ``out/trials.csv`` (atomically)."""
    from optuna.trial import TrialState

    trials = [t for t in study.get_trials(deepcopy=False) if not t.user_attrs.get(SPARE_ATTR)]
    counts = {s.name.lower(): sum(t.state == s for t in trials) for s in TrialState}
    rows = [{"number": t.number, "slot": t.user_attrs.get(SLOT_ATTR), "state": t.state.name, "value": t.value,
             "seed": t.params.get("seed"), "worker": t.user_attrs.get("worker"),
             "run_dir": t.user_attrs.get("run_dir"), "params": json.dumps(jsonable(t.params))}
            for t in trials]  # fmt: skip
    fd, tmp = tempfile.mkstemp(dir=out, prefix=".trials-", suffix=".csv")
    with os.fdopen(fd, "w", newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=list(rows[0]) if rows else ["number"])
        writer.writeheader()
        writer.writerows(rows)
    os.replace(tmp, out / "trials.csv")
    done = [t.value for t in trials if t.state == TrialState.COMPLETE and t.value is not None]
    text = (f"study {study.study_name!r}: {counts['complete']} complete, {counts['pruned']} pruned, "
            f"{counts['fail']} failed, {counts['running']} running, {counts['waiting']} waiting")  # fmt: skip
    if done:
        mean = sum(done) / len(done)
        std = math.sqrt(sum((v - mean) ** 2 for v in done) / len(done))
        best = max((t for t in trials if t.state == TrialState.COMPLETE), key=lambda t: t.value)
        text += (f"; mean return {mean:.6g} (std {std:.3g}); best {best.value:.6g} (trial {best.number}, "
                 f"{best.user_attrs.get('run_dir')})")  # fmt: skip
    return text


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``python -m agents.tune``.

    :return: 0 when no waiting slot is left; 130 / 143 when stopped by SIGINT / SIGTERM.
    :raises SystemExit: status 2 with one line on stderr for a bad argument.
    """
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        import optuna
    except ImportError:
        parser.fail(f"Optuna is not installed: {EXTRA_HINT}")
    optuna.logging.set_verbosity(optuna.logging.ERROR)  # this module prints what happens to each trial
    installed_here = stopping.install(PROG)
    try:
        try:
            study, objective = _check(args)
        except (ValueError, FileNotFoundError) as exc:
            parser.fail(exc)
        _work(study, objective)
        print(f"{PROG}: {_summary(study, args.out)}")
        return stopping.exit_code() if stopping.stop_requested() else 0
    except KeyboardInterrupt:  # a third signal during an update, after the slot was enqueued again
        return stopping.exit_code()
    finally:
        if installed_here:
            stopping.uninstall()


if __name__ == "__main__":
    stopping.install(PROG)
    try:
        code = main()
    finally:  # a late signal must not turn the exit status into -2 / -15
        stopping.ignore_for_exit()
    sys.exit(code)
