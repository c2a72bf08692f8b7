"""The Stable-Baselines3 algorithms that ``train.py`` trains, evaluates and resumes, by name.

* :data:`ALGORITHMS`: ``ppo`` (on-policy), ``sac`` and ``td3`` (off-policy, with a replay buffer);
* :func:`algorithm_class`: the SB3 class of a name;
* :func:`detect_algorithm`: the algorithm that wrote a model zip (from the zip's ``data`` entry, so a
  model loads without being told what it is);
* :func:`build_model`: a new model from validated hyperparameters (:mod:`agents.hyperparams`),
  including the exploration noise that TD3 needs.
"""

from __future__ import annotations

import json
import zipfile
from pathlib import Path
from typing import Any

__all__ = ["ALGORITHMS", "OFF_POLICY", "algorithm_class", "build_model", "detect_algorithm"]

#: name -> SB3 class name
ALGORITHMS: dict[str, str] = {"ppo": "PPO", "sac": "SAC", "td3": "TD3"}
#: the algorithms that learn from a replay buffer (saved with their checkpoints, see
#: :func:`agents.checkpoints.commit_checkpoint`)
OFF_POLICY = ("sac", "td3")
# keys of a saved model's data that only one algorithm has
_SIGNATURE_KEYS = {"ppo": "clip_range", "td3": "policy_delay", "sac": "target_entropy"}


def algorithm_class(algo: str) -> type:
    """The SB3 class of ``algo`` (``"ppo"``, ``"sac"`` or ``"td3"``).

    :raises ValueError: for another name, naming the known ones.
    """
    if algo not in ALGORITHMS:
        raise ValueError(f"algorithm must be one of {list(ALGORITHMS)}, got {algo!r}")
    import stable_baselines3

    return getattr(stable_baselines3, ALGORITHMS[algo])


def detect_algorithm(path: str | Path) -> str | None:
    """The algorithm that saved the SB3 model zip ``path``, read from its ``data`` entry (JSON; nothing is
    unpickled), or None when the file is no SB3 zip or the algorithm is none of :data:`ALGORITHMS`."""
    try:
        with zipfile.ZipFile(path) as zf:
            data = json.loads(zf.read("data"))
    except (OSError, KeyError, ValueError, zipfile.BadZipFile):
        return None
    if not isinstance(data, dict):
        return None
    for algo, key in _SIGNATURE_KEYS.items():
        if key in data:
            return algo
    return None


def _action_noise(spec: dict[str, Any] | None, action_dim: int):
    """SB3 action noise from ``{"type": "normal" | "ornstein_uhlenbeck", "sigma": s}`` (s in action
    units: the env's actions span [-1, 1]); None for None."""
    if spec is None:
        return None
    import numpy as np
    from stable_baselines3.common.noise import NormalActionNoise, OrnsteinUhlenbeckActionNoise

    cls = NormalActionNoise if spec["type"] == "normal" else OrnsteinUhlenbeckActionNoise
    return cls(mean=np.zeros(action_dim), sigma=float(spec["sigma"]) * np.ones(action_dim))


def build_model(
    algo: str, hyperparams: dict[str, Any], env, *, seed: int, device: str = "cpu", verbose: int = 0
):
    """A new ``algo`` model on ``env`` from validated hyperparameters.

    :param algo: a key of :data:`ALGORITHMS`.
    :param hyperparams: from :func:`agents.hyperparams.hyperparams_for` (``policy``, ``normalize`` and
        ``action_noise`` are consumed here; the rest are the algorithm's keyword arguments).
    :param env: the (VecNormalize-wrapped) VecEnv.
    :param seed: the model's seed.
    :param device: torch device.
    :param verbose: SB3 verbosity.
    :return: the model.
    """
    from agents.hyperparams import split_hyperparams

    policy, kwargs, _ = split_hyperparams(hyperparams)
    noise = kwargs.pop("action_noise", None)
    if algo in OFF_POLICY:
        kwargs["action_noise"] = _action_noise(noise, int(env.action_space.shape[0]))
    return algorithm_class(algo)(policy, env, seed=seed, device=device, verbose=verbose, **kwargs)
