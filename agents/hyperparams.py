"""PPO hyperparameters per task, as data (one dict per task), and their validation.

Each entry of :data:`HYPERPARAMS` holds keyword arguments of :class:`stable_baselines3.PPO` plus two
reserved keys:

* ``policy``: the SB3 policy name (``"MlpPolicy"``);
* ``normalize``: keyword arguments of :class:`stable_baselines3.common.vec_env.VecNormalize` (its
  ``gamma`` is always the PPO ``gamma``, so the reward scale matches the discounted return).

``train.py --hyperparams KEY=VALUE ...`` overrides any of them, nested keys with dots
(``gamma=0.99 policy_kwargs.net_arch=[32,32] normalize.norm_reward=False``). The choices are
justified in ``docs/training.md``; in short:

* One env step is one flapping cycle and an episode is 64 cycles, ended by truncation, which SB3
  bootstraps through (``TimeLimit.truncated``). The rewards are cycle averages, like MuJoCo Swimmer's,
  where PPO needs a discount close to 1 (RL Zoo uses 0.9999): ``gamma`` 0.999 for ``tradeoff`` (a
  stationary objective: the discounted return approximates the average reward) and 0.95 for
  ``thrust_tracking`` (the demand is observed one step ahead and the reward depends on the current
  command, so the task is nearly myopic; a 20-step horizon cuts the return variance: after 60,000
  steps the deterministic evaluation return was -28 with 0.95 against -80 with 0.995).
* Env steps are expensive (a coupled UVLM solve per cycle), so rollouts are short (``n_steps`` 256 per
  env) and re-used (``n_epochs`` 10); the small MLP (64, 64) is ample for a 14 -> 3 map.
* ``log_std_init`` -0.5 (std 0.6): with the default std of 1 most sampled actions would be clipped at
  the bounds of the [-1, 1] box.
"""

from __future__ import annotations

import copy
import inspect
from typing import Any

from agents.cli_utils import deep_merge

__all__ = ["HYPERPARAMS", "NORMALIZE_KEYS", "RESERVED_KEYS", "hyperparams_for", "split_hyperparams"]

#: PPO settings shared by the tasks (see the module docstring and docs/training.md).
_COMMON: dict[str, Any] = {
    "policy": "MlpPolicy",
    "n_steps": 256,
    "batch_size": 128,
    "n_epochs": 10,
    "learning_rate": 3e-4,
    "gae_lambda": 0.95,
    "clip_range": 0.2,
    "ent_coef": 0.0,
    "vf_coef": 0.5,
    "max_grad_norm": 0.5,
    "policy_kwargs": {"net_arch": {"pi": [64, 64], "vf": [64, 64]}, "log_std_init": -0.5},
    "normalize": {"norm_obs": True, "norm_reward": True, "clip_obs": 10.0, "clip_reward": 10.0},
}

#: Per-task PPO settings: the common ones plus the task's discount (the stationary tradeoff needs
#: gamma close to 1; the tracking task's demand is observed and its reward nearly myopic).
HYPERPARAMS: dict[str, dict[str, Any]] = {
    "tradeoff": {**copy.deepcopy(_COMMON), "gamma": 0.999},
    "thrust_tracking": {**copy.deepcopy(_COMMON), "gamma": 0.95},
}

#: Keys of a hyperparameter dict that are not PPO keyword arguments.
RESERVED_KEYS = ("policy", "normalize")
#: Keys allowed under ``normalize`` (VecNormalize keyword arguments; ``gamma`` follows PPO's).
NORMALIZE_KEYS = ("norm_obs", "norm_reward", "clip_obs", "clip_reward", "epsilon", "norm_obs_keys")
# set by train.py itself, not by hyperparameters
_MANAGED = ("self", "policy", "env", "verbose", "seed", "device", "tensorboard_log", "_init_setup_model")


def _ppo_keys() -> tuple[str, ...]:
    from stable_baselines3 import PPO

    return tuple(k for k in inspect.signature(PPO.__init__).parameters if k not in _MANAGED)


def hyperparams_for(task: str, overrides: dict[str, Any] | None = None) -> dict[str, Any]:
    """The validated hyperparameters of ``task`` with ``overrides`` merged in.

    :param task: a key of :data:`HYPERPARAMS` (an environment task).
    :param overrides: nested values that win (e.g. parsed from ``--hyperparams``).
    :return: a new dict (``policy``, ``normalize`` and PPO keyword arguments).
    :raises ValueError: for an unknown task or key, naming the allowed ones.
    """
    if task not in HYPERPARAMS:
        raise ValueError(f"no hyperparameters for task {task!r}; known tasks: {sorted(HYPERPARAMS)}")
    hp = deep_merge(HYPERPARAMS[task], overrides or {})
    allowed = set(_ppo_keys()) | set(RESERVED_KEYS)
    unknown = sorted(set(hp) - allowed)
    if unknown:
        raise ValueError(f"unknown hyperparameter(s) {unknown}; allowed: {sorted(allowed)} "
                         f"(env settings go to --env-kwargs)")  # fmt: skip
    norm = hp.get("normalize")
    if not isinstance(norm, dict):
        raise ValueError(f"hyperparameter 'normalize' must be a dict of VecNormalize arguments, got {norm!r}")
    bad = sorted(set(norm) - set(NORMALIZE_KEYS))
    if bad:
        raise ValueError(f"unknown normalize key(s) {bad}; allowed: {list(NORMALIZE_KEYS)} "
                         "(its gamma is always PPO's gamma)")  # fmt: skip
    gamma = hp.get("gamma", 0.99)
    if not (isinstance(gamma, (int, float)) and 0.0 < gamma <= 1.0):
        raise ValueError(f"gamma must be in (0, 1], got {gamma!r}")
    return hp


def split_hyperparams(hp: dict[str, Any]) -> tuple[str, dict[str, Any], dict[str, Any]]:
    """``(policy, ppo_kwargs, vec_normalize_kwargs)`` of a dict from :func:`hyperparams_for`.

    :param hp: validated hyperparameters.
    :return: the policy name, PPO keyword arguments and VecNormalize keyword arguments (with PPO's gamma).
    """
    hp = copy.deepcopy(hp)
    policy = hp.pop("policy", "MlpPolicy")
    norm = hp.pop("normalize", {})
    norm["gamma"] = hp.get("gamma", 0.99)
    return policy, hp, norm
