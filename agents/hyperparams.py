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
  steps the deterministic evaluation return was -28 with 0.95 against -80 with 0.995); 0.98 for
  ``tag`` (the energy store carries a gait's consequences over a few load segments).
* Env steps are expensive (a coupled UVLM solve per cycle), so rollouts are short (``n_steps`` 256 per
  env) and re-used (``n_epochs`` 10); the small MLP (64, 64) is ample for a 14 -> 3 map.
* ``log_std_init`` -0.5 (std 0.6): with the default std of 1 most sampled actions would be clipped at
  the bounds of the [-1, 1] box.
"""

from __future__ import annotations

import copy
import inspect
import math
from typing import Any

from agents.cli_utils import deep_merge

__all__ = [
    "HYPERPARAMS",
    "NORMALIZE_KEYS",
    "RESERVED_KEYS",
    "check_rollout",
    "hyperparams_for",
    "split_hyperparams",
]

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
    # the store carries the consequences of a gait for the next steps: a segment of the hidden load
    # lasts 6-16 steps and the 20 mJ store drains in 5-20 steps at a 30 mW load, so the horizon
    # must span a few segments (1 / (1 - gamma) = 50 steps, most of a 64-step episode)
    "tag": {**copy.deepcopy(_COMMON), "gamma": 0.98},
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
    :raises ValueError: for an unknown task or key, naming the allowed ones, or a value out of its range
        (naming the key and the range: ``n_steps must be an integer in [1, 10000000], got 0``).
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
    _check_values(hp)
    return hp


def _is_number(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def _is_int(v: Any) -> bool:
    return isinstance(v, int) and not isinstance(v, bool)


# name: (kind, low, high, low_open): kind "int" or "float"; a callable (a schedule) is also accepted for
# the two keys that SB3 allows schedules for
_RANGES: dict[str, tuple[str, float, float, bool]] = {
    "n_steps": ("int", 1, 10**7, False),
    "batch_size": ("int", 2, 10**7, False),
    "n_epochs": ("int", 1, 1000, False),
    "learning_rate": ("float", 0.0, 1.0, True),
    "gamma": ("float", 0.0, 1.0, True),
    "gae_lambda": ("float", 0.0, 1.0, False),
    "clip_range": ("float", 0.0, 10.0, True),
    "ent_coef": ("float", 0.0, 10.0, False),
    "vf_coef": ("float", 0.0, 100.0, False),
    "max_grad_norm": ("float", 0.0, 1e6, True),
    "stats_window_size": ("int", 1, 10**6, False),
    "sde_sample_freq": ("int", -1, 10**7, False),
}
_SCHEDULES = ("learning_rate", "clip_range")
_NORMALIZE_RANGES = {"clip_obs": (0.0, 1e6), "clip_reward": (0.0, 1e6), "epsilon": (0.0, 1.0)}


def _range_text(kind: str, lo: float, hi: float, low_open: bool) -> str:
    if kind == "int":
        return f"an integer in {'(' if low_open else '['}{int(lo)}, {int(hi)}]"
    return f"a number in {'(' if low_open else '['}{lo:g}, {hi:g}]"


def _check_values(hp: dict[str, Any]) -> None:  # noqa: C901 - one check per key, flat
    """Raise ValueError naming the key and its valid range for a value PPO would reject or misuse."""
    for key, (kind, lo, hi, low_open) in _RANGES.items():
        if key not in hp or (key in _SCHEDULES and callable(hp[key])):
            continue
        v = hp[key]
        ok = _is_int(v) if kind == "int" else _is_number(v)
        if ok:
            ok = (lo < v if low_open else lo <= v) and v <= hi
        if not ok:
            raise ValueError(f"{key} must be {_range_text(kind, lo, hi, low_open)}, got {v!r}")
    for key in ("clip_range_vf", "target_kl"):
        v = hp.get(key)
        if v is not None and not (callable(v) and key == "clip_range_vf") and not (_is_number(v) and v > 0):
            raise ValueError(f"{key} must be None or a number > 0, got {v!r}")
    for key in ("normalize_advantage", "use_sde"):
        if key in hp and not isinstance(hp[key], bool):
            raise ValueError(f"{key} must be True or False, got {hp[key]!r}")
    if hp.get("policy", "MlpPolicy") != "MlpPolicy":
        raise ValueError(f"policy must be 'MlpPolicy' (the observations are a vector), got {hp['policy']!r}")
    pk = hp.get("policy_kwargs", {})
    if pk is None:
        pk = {}
    if not isinstance(pk, dict):
        raise ValueError(f"policy_kwargs must be a dict, got {pk!r}")
    if "net_arch" in pk:
        arch = pk["net_arch"]
        layers = list(arch.values()) if isinstance(arch, dict) else [arch]
        if isinstance(arch, dict) and not set(arch) <= {"pi", "vf"}:
            layers = [None]
        if not all(isinstance(x, (list, tuple)) and all(_is_int(n) and 1 <= n <= 100_000 for n in x)
                   for x in layers):  # fmt: skip
            raise ValueError("policy_kwargs.net_arch must be a list of layer sizes (integers in [1, 100000]) "
                             f"or a dict {{'pi': [...], 'vf': [...]}}, got {arch!r}")  # fmt: skip
    log_std = pk.get("log_std_init", 0.0)
    if not (_is_number(log_std) and -20 <= log_std <= 5):
        raise ValueError(f"policy_kwargs.log_std_init must be a number in [-20, 5], got {log_std!r}")
    norm = hp.get("normalize", {})
    for key in ("norm_obs", "norm_reward"):
        if key in norm and not isinstance(norm[key], bool):
            raise ValueError(f"normalize.{key} must be True or False, got {norm[key]!r}")
    for key, (lo, hi) in _NORMALIZE_RANGES.items():
        if key in norm and not (_is_number(norm[key]) and lo < norm[key] <= hi):
            raise ValueError(f"normalize.{key} must be a number in ({lo:g}, {hi:g}], got {norm[key]!r}")


def check_rollout(hp: dict[str, Any], n_envs: int) -> None:
    """Check the rollout size that depends on the number of envs (PPO normalises advantages over it).

    :param hp: validated hyperparameters.
    :param n_envs: the number of parallel envs.
    :raises ValueError: when ``n_steps * n_envs`` < 2 with advantage normalisation on.
    """
    n_steps = hp.get("n_steps", 2048)
    if hp.get("normalize_advantage", True) and n_steps * n_envs < 2:
        raise ValueError(f"n_steps * n_envs must be >= 2 (PPO normalises the advantages over a rollout), "
                         f"got n_steps={n_steps} with {n_envs} env(s)")  # fmt: skip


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
