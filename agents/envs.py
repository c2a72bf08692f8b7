"""Environment construction for training and evaluation: one factory, used by every vectorised
worker, the evaluation env and the baselines.

The factory imports ``piezotail_env`` (Gymnasium 1.x has no plugin auto-registration), limits numba,
torch and BLAS to one thread (each :class:`~stable_baselines3.common.vec_env.SubprocVecEnv` worker is
a fresh interpreter: several multi-threaded workers on a few cores only oversubscribe them), and in a
worker process ignores SIGINT and SIGTERM (and the workers are forked from a fork server started with
both blocked, so that they never see them, even while starting), so that Ctrl-C (sent to the whole
process group) or a SIGTERM to the group reaches the trainer alone, which then saves a checkpoint and
closes the workers cleanly (a worker whose trainer is gone sees its pipe close and exits).
"""

from __future__ import annotations

import importlib
import multiprocessing
import os
import signal
import threading
import warnings
from typing import TYPE_CHECKING, Any

import gymnasium as gym
import numpy as np

if TYPE_CHECKING:
    from agents.residual import ResidualScale

__all__ = [
    "DEFAULT_ENV_ID",
    "MAX_FRAME_STACK",
    "THREAD_ENV_VARS",
    "check_frame_stack",
    "limit_threads",
    "make_env",
    "make_vec_env",
    "run_env_args",
]

DEFAULT_ENV_ID = "PiezoTail-v0"
#: Environment variables that cap the thread pools of numba and the BLAS/OpenMP libraries.
THREAD_ENV_VARS = ("NUMBA_NUM_THREADS", "OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")
#: Most observations a policy may see at once (``frame_stack``): 16 steps span a load or demand
#: segment of the tasks (6-16 steps).
MAX_FRAME_STACK = 16


def check_frame_stack(value: Any, name: str = "frame_stack") -> int:
    """``value`` as an integer in [1, :data:`MAX_FRAME_STACK`] (1: the current observation only).

    :raises ValueError: naming ``name`` and the valid range.
    """
    if value is None:
        return 1
    integer = isinstance(value, (int, np.integer)) and not isinstance(value, bool)
    if not integer or not 1 <= value <= MAX_FRAME_STACK:
        raise ValueError(f"{name} must be an integer in [1, {MAX_FRAME_STACK}] (the number of the latest "
                         f"observations the policy sees), got {value!r}")  # fmt: skip
    return int(value)


def limit_threads(n: int = 1) -> None:
    """Cap numba, torch and BLAS at ``n`` threads in this process (and in processes it starts later).

    :param n: the number of threads (>= 1).
    """
    for var in THREAD_ENV_VARS:
        os.environ[var] = str(n)
    try:
        import numba

        numba.set_num_threads(min(n, numba.config.NUMBA_NUM_THREADS))
    except (ImportError, ValueError):  # pragma: no cover - numba is a dependency
        pass
    try:
        import torch

        torch.set_num_threads(n)
    except ImportError:  # pragma: no cover - torch is a dependency
        pass


def _import_env_package(env_id: str) -> str:
    """Import the package that registers ``env_id``; return the registered name."""
    if ":" in env_id:  # "module:Env-v0": gym.make would import the module itself; do it here to check
        module, _, name = env_id.partition(":")
        importlib.import_module(module)
        return name
    importlib.import_module("piezotail_env")  # registers PiezoTail-v0
    return env_id


def make_env(
    env_id: str = DEFAULT_ENV_ID,
    task: str | None = None,
    env_kwargs: dict[str, Any] | None = None,
    max_episode_steps: int | None = None,
    render_mode: str | None = None,
    worker_threads: int = 1,
    residual_scale: ResidualScale | None = None,
    frame_stack: int = 1,
    residual_rule: dict[str, Any] | None = None,
) -> gym.Env:
    """One environment, built with :func:`gymnasium.make`.

    :param env_id: the registered id (``PiezoTail-v0``, or ``module:Id``).
    :param task: the env's ``task`` argument; None: the env's default
        (:data:`piezotail_env.tasks.DEFAULT_TASK` for PiezoTail-v0).
    :param env_kwargs: further constructor arguments of the env (``config`` may be a dict of
        ``TailConfig`` fields); ``task`` and ``render_mode`` are not allowed here.
    :param max_episode_steps: episode length in env steps (flapping cycles); None keeps the
        registration's (64 for PiezoTail-v0).
    :param render_mode: None or ``"rgb_array"``.
    :param worker_threads: threads for numba/torch/BLAS when called in a worker process.
    :param residual_scale: None for the env itself; a number in (0, 2], or three (θ0, f, R) in
        [0, 2], for the env of a residual policy on the task's rule
        (:class:`agents.residual.ResidualRuleWrapper`).
    :param frame_stack: the policy sees its env's latest ``frame_stack`` observations (residual
        ones, for a residual policy), oldest first, flattened into one vector
        (:class:`gymnasium.wrappers.FrameStackObservation`, the reset observation repeated before
        the first step): a memory of ``frame_stack - 1`` steps, e.g. to infer the tag's hidden load
        from the change of its store. 1 (default): the current observation only.
    :param residual_rule: the rule a residual policy corrects, as :meth:`settings` of a rule in
        :mod:`agents.rules` gives it (a run's ``run_config.json`` records it); None: the task's
        default rule.
    :return: the environment (wrapped by Gymnasium's TimeLimit and checkers).
    :raises ValueError: on an unknown env id or an argument the env rejects (its message names it).
    """
    from agents.residual import check_residual_scale

    residual_scale = check_residual_scale(residual_scale)
    frame_stack = check_frame_stack(frame_stack)
    env_kwargs = dict(env_kwargs or {})
    for reserved in ("task", "render_mode"):
        if reserved in env_kwargs:
            raise ValueError(f"pass {reserved!r} with its own option (--{reserved.replace('_', '-')}), "
                             "not inside --env-kwargs")  # fmt: skip
    if multiprocessing.parent_process() is not None:  # a vectorised worker, or a Dask worker process
        limit_threads(worker_threads)
        if threading.current_thread() is threading.main_thread():  # a Dask task runs in another thread
            signal.signal(signal.SIGINT, signal.SIG_IGN)
            signal.signal(signal.SIGTERM, signal.SIG_IGN)
    try:
        gym.spec(_import_env_package(env_id))
    except (gym.error.Error, ImportError) as exc:  # unknown id, or 'module:Id' whose module fails
        raise ValueError(f"unknown env id {env_id!r}: {_one_line(exc)}") from exc
    kwargs: dict[str, Any] = {**({} if task is None else {"task": task}), **env_kwargs}
    if render_mode is not None:
        kwargs["render_mode"] = render_mode
    if max_episode_steps is not None:
        kwargs["max_episode_steps"] = int(max_episode_steps)
    try:
        env = gym.make(env_id, **kwargs)
    except TypeError as exc:  # an unknown keyword argument
        raise ValueError(f"cannot make {env_id} with {kwargs}: {_one_line(exc)}") from exc
    except gym.error.Error as exc:  # e.g. a render mode the env does not have
        raise ValueError(f"cannot make {env_id} with {kwargs}: {_one_line(exc)}") from exc
    return _wrap(env, residual_scale, frame_stack, residual_rule)


def run_env_args(cfg: dict[str, Any], policy: bool = True) -> dict[str, Any]:
    """The :func:`make_env` arguments of the env a ``train.py`` run trained on, from its
    ``run_config.json`` (:func:`agents.checkpoints.load_run_config`): the env id, task, env kwargs and
    episode length, and with ``policy`` the run's residual scale, rule and frame stack (the agent's
    view; without it the plain env, as a baseline or a rule acts on). A residual run that records
    no rule (trained before ``train.py`` recorded it) gets the task's current rule, with a warning:
    a rule's defaults may have changed since."""
    from piezotail_env.tasks import DEFAULT_TASK

    if policy and cfg.get("residual_scale") is not None and cfg.get("residual_rule") is None:
        warnings.warn("the run records no residual_rule (trained before train.py recorded the rule "
                      "a residual policy corrects): its residual acts on the task's current rule, whose "
                      "settings may differ from those it was trained on (agents/rules.py, CHANGELOG)",
                      stacklevel=2)  # fmt: skip
    return {
        "env_id": cfg.get("env_id") or DEFAULT_ENV_ID,
        "task": cfg.get("task") or DEFAULT_TASK,
        "env_kwargs": dict(cfg.get("env_kwargs") or {}),
        "max_episode_steps": cfg.get("max_episode_steps"),
        "residual_scale": cfg.get("residual_scale") if policy else None,
        "frame_stack": cfg.get("frame_stack", 1) if policy else 1,
        "residual_rule": cfg.get("residual_rule") if policy else None,
    }


def _wrap(env: gym.Env, residual_scale: ResidualScale | None, frame_stack: int,
          residual_rule: dict[str, Any] | None = None) -> gym.Env:  # fmt: skip
    """The agent's view of ``env``: a residual on the task's rule, then the frame stack."""
    from agents.residual import ResidualRuleWrapper

    try:
        if residual_scale is not None:
            env = ResidualRuleWrapper(env, residual_scale, residual_rule)
    except ValueError:
        env.close()
        raise
    if frame_stack > 1:
        env = gym.wrappers.FlattenObservation(gym.wrappers.FrameStackObservation(env, frame_stack))
    return env


def _one_line(exc: BaseException) -> str:
    return " ".join(str(exc).split())


def _start_shielded_forkserver() -> None:
    """Start multiprocessing's fork server (which SB3's SubprocVecEnv uses where it exists) with SIGINT
    and SIGTERM blocked, as CPython starts its resource tracker: the server and every worker it forks
    then never receive them, not even while a worker is still importing, before :func:`make_env` can
    ignore them. The trainer's own handlers are untouched; a signal arriving meanwhile is delivered to
    them when the mask is restored, microseconds later."""
    if "forkserver" not in multiprocessing.get_all_start_methods() or not hasattr(signal, "pthread_sigmask"):
        return
    if threading.current_thread() is not threading.main_thread():
        return
    from multiprocessing import forkserver

    old = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT, signal.SIGTERM})
    try:
        forkserver.ensure_running()
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, old)


def make_vec_env(
    n_envs: int,
    seed: int,
    env_id: str = DEFAULT_ENV_ID,
    task: str | None = None,
    env_kwargs: dict[str, Any] | None = None,
    max_episode_steps: int | None = None,
    vec_env: str = "subproc",
    monitor_dir: str | None = None,
    residual_scale: ResidualScale | None = None,
    frame_stack: int = 1,
    residual_rule: dict[str, Any] | None = None,
):
    """``n_envs`` monitored copies of :func:`make_env` in an SB3 VecEnv (no normalisation).

    :param n_envs: number of parallel environments (>= 1).
    :param seed: env ``i`` is seeded with ``seed + i`` (by SB3's ``make_vec_env``).
    :param env_id: see :func:`make_env`.
    :param task: see :func:`make_env`.
    :param env_kwargs: see :func:`make_env`.
    :param max_episode_steps: see :func:`make_env`.
    :param vec_env: ``"subproc"`` (one process per env) or ``"dummy"`` (all in this process).
    :param monitor_dir: folder for the Monitor CSVs (``<rank>.monitor.csv``), or None.
    :param residual_scale: see :func:`make_env`.
    :param frame_stack: see :func:`make_env`.
    :param residual_rule: see :func:`make_env`.
    :return: the VecEnv.
    """
    from stable_baselines3.common.env_util import make_vec_env as sb3_make_vec_env
    from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv

    if isinstance(n_envs, bool) or not isinstance(n_envs, int) or n_envs < 1:
        raise ValueError(f"n_envs must be an integer >= 1, got {n_envs!r}")
    if vec_env not in ("subproc", "dummy"):
        raise ValueError(f"vec_env must be 'subproc' or 'dummy', got {vec_env!r}")
    kwargs = {"env_id": env_id, "task": task, "env_kwargs": env_kwargs,
              "max_episode_steps": max_episode_steps, "residual_scale": residual_scale,
              "frame_stack": frame_stack, "residual_rule": residual_rule}  # fmt: skip
    # fail fast here (a clear ValueError) rather than inside a worker
    make_env(**kwargs).close()
    if vec_env == "subproc":
        # workers inherit these when the forkserver starts; make_env caps them again in the worker
        for var in THREAD_ENV_VARS:
            os.environ.setdefault(var, "1")
        _start_shielded_forkserver()
    cls = SubprocVecEnv if vec_env == "subproc" else DummyVecEnv
    return sb3_make_vec_env(make_env, n_envs=n_envs, seed=seed, env_kwargs=kwargs, vec_env_cls=cls,
                            monitor_dir=monitor_dir)  # fmt: skip
