"""SB3 callbacks used by ``train.py``: physics diagnostics in the logger, atomic checkpoints (the model
and its VecNormalize statistics committed together, periodically and for the best model), a graceful
stop on SIGINT / SIGTERM, and a plain tqdm progress bar where SB3's (tqdm + rich) is unavailable."""

from __future__ import annotations

import math
import os
import pickle
from collections import defaultdict
from pathlib import Path

import numpy as np
from stable_baselines3.common.callbacks import BaseCallback, CallbackList, EvalCallback

from agents import stopping
from agents.checkpoints import BEST_MODEL, VEC_NORMALIZE, atomic_write_bytes, commit_checkpoint

__all__ = [
    "PHYSICS_KEYS",
    "AtomicCheckpointCallback",
    "CommitBestCallback",
    "FixedEpisodesEvalCallback",
    "PhysicsLoggerCallback",
    "SaveVecNormalizeCallback",
    "StoppableCallbackList",
    "TqdmProgressCallback",
]

#: ``info`` keys averaged over each rollout and recorded as ``physics/<key>``.
PHYSICS_KEYS = (
    "thrust_n",
    "harvested_power_w",
    "input_power_w",
    "propulsive_power_w",
    "voltage_rms_v",
    "pitch_amplitude_deg",
    "frequency_hz",
)


class PhysicsLoggerCallback(BaseCallback):
    """Record the rollout means of the env's physical diagnostics under ``physics/`` (thrust in N,
    powers in W, voltage in V, commands in deg / Hz, ``log10_load_resistance_ohm``), the rollout's
    propulsive efficiency (sum of T U over sum of input power) and the count of solver failures.

    :param verbose: SB3 verbosity.
    """

    def __init__(self, verbose: int = 0) -> None:
        super().__init__(verbose)
        self._sums: dict[str, float] = defaultdict(float)
        self._n = 0
        self._failures = 0

    def _on_rollout_start(self) -> None:
        self._sums.clear()
        self._n = 0
        self._failures = 0

    def _on_step(self) -> bool:
        for info in self.locals.get("infos", ()):
            if info.get("solver_failed"):
                self._failures += 1
                continue
            if "thrust_n" not in info:
                continue
            self._n += 1
            for key in PHYSICS_KEYS:
                self._sums[key] += float(info.get(key, 0.0))
            r = float(info.get("load_resistance_ohm", 0.0))
            self._sums["log10_load_resistance_ohm"] += math.log10(r) if r > 0 else 0.0
        return True

    def _on_rollout_end(self) -> None:
        self.logger.record("physics/solver_failures", self._failures)
        if self._n == 0:
            return
        for key, total in self._sums.items():
            self.logger.record(f"physics/{key}", total / self._n)
        p_in = self._sums["input_power_w"]
        eff = self._sums["propulsive_power_w"] / p_in if p_in > 0 else 0.0
        self.logger.record("physics/propulsive_efficiency", eff)


class StoppableCallbackList(CallbackList):
    """A :class:`CallbackList` that ends training (``on_step`` returns False, before its callbacks run)
    once SIGINT or SIGTERM asked for a stop (:func:`agents.stopping.stop_requested`): PPO then returns
    from ``learn`` between two env steps, and the trainer commits a checkpoint."""

    def _on_step(self) -> bool:
        if stopping.stop_requested():
            return False
        return super()._on_step()


class AtomicCheckpointCallback(BaseCallback):
    """Every ``save_freq`` calls, commit the model with its VecNormalize statistics atomically
    (:func:`agents.checkpoints.commit_checkpoint`) as ``<save_path>/<name_prefix>_<N>_steps.zip``,
    ``<name_prefix>_vecnormalize_<N>_steps.pkl`` and the manifest ``<name_prefix>_<N>_steps.json``
    (SB3's :class:`~stable_baselines3.common.callbacks.CheckpointCallback` names, written safely).

    :param save_freq: calls (env steps of the vectorised env) between checkpoints.
    :param save_path: the folder.
    :param name_prefix: the file names' prefix.
    :param verbose: SB3 verbosity.
    :param replay_buffer: also commit an off-policy model's replay buffer
        (``<name_prefix>_replay_buffer_<N>_steps.pkl``), so that a resumed run learns on from it.
    """

    def __init__(self, save_freq: int, save_path: str | os.PathLike, name_prefix: str = "ppo",
                 verbose: int = 0, replay_buffer: bool = False) -> None:  # fmt: skip
        super().__init__(verbose)
        if isinstance(save_freq, bool) or not isinstance(save_freq, int) or save_freq < 1:
            raise ValueError(f"save_freq must be an integer >= 1, got {save_freq!r}")
        self.save_freq = save_freq
        self.save_path = Path(save_path)
        self.name_prefix = name_prefix
        self.replay_buffer = bool(replay_buffer)

    def _on_step(self) -> bool:
        if self.n_calls % self.save_freq == 0:
            vec_normalize = self.model.get_vec_normalize_env()
            if vec_normalize is None:
                raise RuntimeError("AtomicCheckpointCallback needs a VecNormalize-wrapped training env")
            n = self.num_timesteps
            ckpt = commit_checkpoint(self.save_path, self.model, vec_normalize,
                                     model_name=f"{self.name_prefix}_{n}_steps.zip",
                                     stats_name=f"{self.name_prefix}_vecnormalize_{n}_steps.pkl",
                                     manifest_name=f"{self.name_prefix}_{n}_steps.json",
                                     replay_name=f"{self.name_prefix}_replay_buffer_{n}_steps.pkl"
                                     if self.replay_buffer else None)  # fmt: skip
            if self.verbose >= 2:
                print(f"Saving model checkpoint to {ckpt.model}")
        return True


class CommitBestCallback(BaseCallback):
    """Commit the model and the training env's VecNormalize statistics atomically as
    ``<save_dir>/best_model.zip`` + ``vecnormalize.pkl`` (+ ``checkpoint.json``) whenever it is called:
    use it as ``EvalCallback(best_model_save_path=None, callback_on_new_best=...)``, so that the best model
    and the statistics it was evaluated with are one commit.

    :param save_dir: the folder of the best model.
    :param verbose: SB3 verbosity.
    """

    def __init__(self, save_dir: str | os.PathLike, verbose: int = 0) -> None:
        super().__init__(verbose)
        self.save_dir = Path(save_dir)

    def _on_step(self) -> bool:
        vec_normalize = self.model.get_vec_normalize_env()
        if vec_normalize is not None:
            commit_checkpoint(self.save_dir, self.model, vec_normalize, model_name=BEST_MODEL,
                              stats_name=VEC_NORMALIZE)  # fmt: skip
        return True


#: ``train.py``'s evaluation env is seeded with the run's seed + this (its validation episodes).
VALIDATION_SEED_OFFSET = 10_000


class FixedEpisodesEvalCallback(EvalCallback):
    """SB3's ``EvalCallback`` whose every evaluation runs the same episodes: the evaluation env is
    reseeded with ``validation_seed`` before each one (its first episode starts from that seed, the
    next ones from the env's generator after it, as in SB3's own evaluation). Without it each
    evaluation continues the generator and sees new episodes, so the curve's changes mix learning
    with the episodes' luck.

    :param validation_seed: the seed of every evaluation's first episode.
    Other arguments: those of :class:`stable_baselines3.common.callbacks.EvalCallback`.
    """

    def __init__(self, *args, validation_seed: int, **kwargs) -> None:
        super().__init__(*args, **kwargs)
        self.validation_seed = int(validation_seed)

    def _on_step(self) -> bool:
        if self.eval_freq > 0 and self.n_calls % self.eval_freq == 0:
            self.eval_env.seed(self.validation_seed)
        return super()._on_step()


class SaveVecNormalizeCallback(BaseCallback):
    """Save the training env's VecNormalize statistics (as ``<save_dir>/vecnormalize.pkl``, atomically)
    whenever it is called. ``train.py`` uses :class:`CommitBestCallback` instead, which commits the best
    model together with its statistics; this one is kept for scripts that save the model themselves.

    :param save_dir: folder of the best model.
    :param verbose: SB3 verbosity.
    """

    def __init__(self, save_dir: str, verbose: int = 0) -> None:
        super().__init__(verbose)
        self.save_dir = save_dir

    def _on_step(self) -> bool:
        vec_normalize = self.model.get_vec_normalize_env()
        if vec_normalize is not None:
            os.makedirs(self.save_dir, exist_ok=True)
            atomic_write_bytes(os.path.join(self.save_dir, VEC_NORMALIZE), pickle.dumps(vec_normalize))
        return True


class TqdmProgressCallback(BaseCallback):
    """A progress bar over the timesteps of this ``learn`` call, with plain tqdm (SB3's own bar needs
    ``rich`` too)."""

    def __init__(self) -> None:
        super().__init__()
        self._bar = None

    def _on_training_start(self) -> None:
        from tqdm.auto import tqdm

        total = int(np.asarray(self.locals["total_timesteps"]).item()) - self.model.num_timesteps
        self._bar = tqdm(total=max(total, 0), unit="step", desc="train", dynamic_ncols=True)

    def _on_step(self) -> bool:
        if self._bar is not None:
            self._bar.update(self.training_env.num_envs)
        return True

    def _on_training_end(self) -> None:
        if self._bar is not None:
            self._bar.close()
            self._bar = None
