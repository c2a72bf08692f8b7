"""Hyperparameters per algorithm and task, as data (one dict per pair), and their validation.

``HYPERPARAMS[algo][task]`` holds keyword arguments of the Stable-Baselines3 class of ``algo``
(:mod:`agents.algorithms`: ``ppo``, ``sac``, ``td3``) plus reserved keys:

* ``policy``: the SB3 policy name (``"MlpPolicy"``);
* ``normalize``: keyword arguments of :class:`stable_baselines3.common.vec_env.VecNormalize` (its
  ``gamma`` is always the algorithm's ``gamma``, so the reward scale matches the discounted return);
* ``action_noise`` (SAC, TD3): ``None`` or ``{"type": "normal" | "ornstein_uhlenbeck", "sigma": s}``,
  the exploration noise added to the actions (in action units: the env's actions span [-1, 1]).

``train.py --hyperparams KEY=VALUE ...`` overrides any of them, nested keys with dots
(``gamma=0.99 policy_kwargs.net_arch=[32,32] normalize.norm_reward=False``). The choices are
justified in ``docs/training.md``; in short:

* One env step is one flapping cycle and an episode is 64 cycles, ended by truncation, which SB3
  bootstraps through (``TimeLimit.truncated``). ``gamma`` 0.95 for ``tradeoff`` and
  ``thrust_tracking``: the price or the demand is observed one step ahead and the reward depends on
  the current command, so the tasks are nearly myopic and a 20-step horizon cuts the return
  variance (on the tracking task after 60,000 PPO steps the deterministic evaluation return was -28
  with 0.95 against -80 with 0.995); 0.98 for ``tag`` (the energy store carries a gait's
  consequences over a few load segments).
* PPO: env steps are expensive (a coupled UVLM solve per cycle), so rollouts are short (``n_steps``
  256 per env) and re-used (``n_epochs`` 10); the small MLP (64, 64) is ample for a 14 -> 3 map;
  ``log_std_init`` -0.5 (std 0.6): with the default std of 1 most sampled actions would be clipped at
  the bounds of the [-1, 1] box.
* SAC and TD3 learn from a replay buffer, which suits a costly env: ``buffer_size`` 100,000 keeps
  every transition of a run; ``learning_starts`` 500 (about 8 episodes of uniformly random commands
  fill the buffer over the whole action box first); two gradient steps per env step
  (``gradient_steps`` 2: an env step of the accurate fidelity costs about 50 gradient steps of these
  networks, so a higher update-to-data ratio buys sample efficiency cheaply); SB3's (256, 256)
  networks, batch 256, tau 0.005 and learning rate 3e-4; SAC's entropy coefficient tuned
  automatically (``ent_coef="auto"``); TD3 explores with Gaussian noise of std 0.1 (5 % of the
  action range) and SB3's target smoothing (0.2, clipped at 0.5) and policy delay (2).
"""

from __future__ import annotations

import copy
import inspect
import math
from typing import Any

from agents.algorithms import ALGORITHMS, OFF_POLICY, algorithm_class
from agents.cli_utils import deep_merge

__all__ = [
    "HYPERPARAMS",
    "NORMALIZE_KEYS",
    "RESERVED_KEYS",
    "TASK_GAMMA",
    "check_rollout",
    "hyperparams_for",
    "split_hyperparams",
]

_NORMALIZE = {"norm_obs": True, "norm_reward": True, "clip_obs": 10.0, "clip_reward": 10.0}

#: The discount of each task, for every algorithm (see the module docstring and docs/training.md).
TASK_GAMMA: dict[str, float] = {
    "tradeoff": 0.95,
    "thrust_tracking": 0.95,
    # the store carries the consequences of a gait for the next steps: a segment of the hidden load
    # lasts 6-16 steps and the 40 mJ store drains in 7-13 steps at a 40 mW load, so the horizon
    # must span a few segments (1 / (1 - gamma) = 50 steps, most of a 64-step episode)
    "tag": 0.98,
    # the body's speed carries a gait's consequences: its time constant is 1 s (5-13 steps at the
    # gaits that hold the targets) and a target is held 0.5-1.2 s (6-16 steps at 13 Hz), so the
    # horizon spans about two targets (1 / (1 - gamma) = 33 steps)
    "cruise": 0.97,
}

#: The settings SAC and TD3 share (see the module docstring).
_OFF_POLICY_COMMON: dict[str, Any] = {
    "policy": "MlpPolicy",
    "learning_rate": 3e-4,
    "buffer_size": 100_000,
    "learning_starts": 500,
    "batch_size": 256,
    "tau": 0.005,
    "train_freq": 1,
    "gradient_steps": 2,
    "policy_kwargs": {"net_arch": [256, 256]},
    "normalize": _NORMALIZE,
}

#: The settings of each algorithm that every task shares (see the module docstring).
_COMMON: dict[str, dict[str, Any]] = {
    "ppo": {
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
        "normalize": _NORMALIZE,
    },
    "sac": {**_OFF_POLICY_COMMON, "ent_coef": "auto"},
    "td3": {
        **_OFF_POLICY_COMMON,
        "policy_delay": 2,
        "target_policy_noise": 0.2,
        "target_noise_clip": 0.5,
        "action_noise": {"type": "normal", "sigma": 0.1},
    },
}

#: ``HYPERPARAMS[algo][task]``: the common settings of the algorithm with the task's discount.
HYPERPARAMS: dict[str, dict[str, dict[str, Any]]] = {
    algo: {task: {**copy.deepcopy(common), "gamma": gamma} for task, gamma in TASK_GAMMA.items()}
    for algo, common in _COMMON.items()
}

#: Keys of a hyperparameter dict that are not keyword arguments of the algorithm as they stand.
RESERVED_KEYS = ("policy", "normalize", "action_noise")
#: Keys allowed under ``normalize`` (VecNormalize keyword arguments; ``gamma`` follows the algorithm's).
NORMALIZE_KEYS = ("norm_obs", "norm_reward", "clip_obs", "clip_reward", "epsilon", "norm_obs_keys")
# set by train.py itself, or not expressible as data
_MANAGED = ("self", "policy", "env", "verbose", "seed", "device", "tensorboard_log", "_init_setup_model",
            "replay_buffer_class", "action_noise")  # fmt: skip


def _algo_keys(algo: str) -> tuple[str, ...]:
    cls = algorithm_class(algo)
    return tuple(k for k in inspect.signature(cls.__init__).parameters if k not in _MANAGED)


def hyperparams_for(task: str, overrides: dict[str, Any] | None = None, algo: str = "ppo") -> dict[str, Any]:
    """The validated hyperparameters of ``algo`` on ``task`` with ``overrides`` merged in.

    :param task: a key of :data:`TASK_GAMMA` (an environment task).
    :param overrides: nested values that win (e.g. parsed from ``--hyperparams``).
    :param algo: a key of :data:`agents.algorithms.ALGORITHMS`.
    :return: a new dict (``policy``, ``normalize``, off-policy ``action_noise`` and keyword arguments
        of the algorithm).
    :raises ValueError: for an unknown algorithm, task or key, naming the allowed ones, or a value out of
        its range (naming the key and the range: ``n_steps must be an integer in [1, 10000000], got 0``).
    """
    if algo not in ALGORITHMS:
        raise ValueError(f"algorithm must be one of {list(ALGORITHMS)}, got {algo!r}")
    if task not in HYPERPARAMS[algo]:
        raise ValueError(f"no hyperparameters for task {task!r}; known tasks: {sorted(HYPERPARAMS[algo])}")
    hp = deep_merge(HYPERPARAMS[algo][task], overrides or {})
    allowed = set(_algo_keys(algo)) | {"policy", "normalize"}
    if algo in OFF_POLICY:
        allowed.add("action_noise")
    unknown = sorted(set(hp) - allowed)
    if unknown:
        raise ValueError(f"unknown {algo} hyperparameter(s) {unknown}; allowed: {sorted(allowed)} "
                         f"(env settings go to --env-kwargs)")  # fmt: skip
    norm = hp.get("normalize")
    if not isinstance(norm, dict):
        raise ValueError(f"hyperparameter 'normalize' must be a dict of VecNormalize arguments, got {norm!r}")
    bad = sorted(set(norm) - set(NORMALIZE_KEYS))
    if bad:
        raise ValueError(f"unknown normalize key(s) {bad}; allowed: {list(NORMALIZE_KEYS)} "
                         "(its gamma is always the algorithm's gamma)")  # fmt: skip
    _check_values(hp, algo)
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
    # off-policy (SAC, TD3)
    "buffer_size": ("int", 1, 10**8, False),
    "learning_starts": ("int", 0, 10**9, False),
    "tau": ("float", 0.0, 1.0, True),
    "gradient_steps": ("int", -1, 10**5, False),
    "target_update_interval": ("int", 1, 10**7, False),
    "policy_delay": ("int", 1, 1000, False),
    "target_policy_noise": ("float", 0.0, 10.0, False),
    "target_noise_clip": ("float", 0.0, 10.0, False),
}
#: keys whose range differs by algorithm
_ALGO_RANGES: dict[str, dict[str, tuple[str, float, float, bool]]] = {
    "ppo": {"n_steps": ("int", 1, 10**7, False)},
    "sac": {"n_steps": ("int", 1, 1000, False)},  # n-step returns
    "td3": {"n_steps": ("int", 1, 1000, False)},
}
#: the keys a dict ``net_arch`` may have
_NET_ARCH_KEYS = {"ppo": {"pi", "vf"}, "sac": {"pi", "qf"}, "td3": {"pi", "qf"}}
_SCHEDULES = ("learning_rate", "clip_range")
_NORMALIZE_RANGES = {"clip_obs": (0.0, 1e6), "clip_reward": (0.0, 1e6), "epsilon": (0.0, 1.0)}


def _range_text(kind: str, lo: float, hi: float, low_open: bool) -> str:
    if kind == "int":
        return f"an integer in {'(' if low_open else '['}{int(lo)}, {int(hi)}]"
    return f"a number in {'(' if low_open else '['}{lo:g}, {hi:g}]"


def _check_values(hp: dict[str, Any], algo: str = "ppo") -> None:  # noqa: C901 - one check per key, flat
    """Raise ValueError naming the key and its valid range for a value the algorithm would reject or
    misuse."""
    ranges = {**_RANGES, **_ALGO_RANGES[algo]}
    if algo == "sac" and isinstance(hp.get("ent_coef"), str):
        ranges.pop("ent_coef")
        _check_auto_ent_coef(hp["ent_coef"])
    if algo in OFF_POLICY:
        _check_train_freq(hp.get("train_freq", 1))
        _check_action_noise(hp.get("action_noise"))
    for key, (kind, lo, hi, low_open) in ranges.items():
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
        keys = _NET_ARCH_KEYS[algo]
        if isinstance(arch, dict) and not set(arch) <= keys:
            layers = [None]
        if not all(isinstance(x, (list, tuple)) and all(_is_int(n) and 1 <= n <= 100_000 for n in x)
                   for x in layers):  # fmt: skip
            shape = ", ".join(f"{k!r}: [...]" for k in sorted(keys))
            raise ValueError("policy_kwargs.net_arch must be a list of layer sizes (integers in [1, 100000]) "
                             f"or a dict {{{shape}}}, got {arch!r}")  # fmt: skip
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


def _check_auto_ent_coef(v: str) -> None:
    ok = v == "auto"
    if v.startswith("auto_"):
        try:
            ok = math.isfinite(float(v[5:])) and float(v[5:]) > 0
        except ValueError:
            ok = False
    if not ok:
        raise ValueError(f"ent_coef must be a number >= 0, 'auto' or 'auto_<initial value > 0>', got {v!r}")


def _check_train_freq(v: Any) -> None:
    if _is_int(v) and 1 <= v <= 10**7:
        return
    if (isinstance(v, (list, tuple)) and len(v) == 2 and _is_int(v[0]) and 1 <= v[0] <= 10**7
            and v[1] in ("step", "episode")):  # fmt: skip
        return
    raise ValueError(
        f"train_freq must be an integer in [1, 10000000] or a pair (n, 'step' | 'episode'), got {v!r}"
    )


def _check_action_noise(v: Any) -> None:
    if v is None:
        return
    if (isinstance(v, dict) and set(v) == {"type", "sigma"} and v["type"] in ("normal", "ornstein_uhlenbeck")
            and _is_number(v["sigma"]) and 0.0 < v["sigma"] <= 10.0):  # fmt: skip
        return
    raise ValueError("action_noise must be None or {'type': 'normal' | 'ornstein_uhlenbeck', 'sigma': s} "
                     f"with 0 < s <= 10 (action units), got {v!r}")  # fmt: skip


def check_rollout(hp: dict[str, Any], n_envs: int) -> None:
    """Check the rollout size that depends on the number of envs (PPO normalises advantages over it).

    :param hp: validated hyperparameters.
    :param n_envs: the number of parallel envs.
    :raises ValueError: when ``n_steps * n_envs`` < 2 with advantage normalisation on.
    """
    if "n_epochs" not in hp:  # off-policy: no rollout of its own
        if hp.get("batch_size", 256) > hp.get("buffer_size", 10**6):
            raise ValueError(
                f"batch_size ({hp['batch_size']}) must not exceed buffer_size ({hp['buffer_size']})"
            )
        return
    n_steps = hp.get("n_steps", 2048)
    if hp.get("normalize_advantage", True) and n_steps * n_envs < 2:
        raise ValueError(f"n_steps * n_envs must be >= 2 (PPO normalises the advantages over a rollout), "
                         f"got n_steps={n_steps} with {n_envs} env(s)")  # fmt: skip


def split_hyperparams(hp: dict[str, Any]) -> tuple[str, dict[str, Any], dict[str, Any]]:
    """``(policy, algorithm_kwargs, vec_normalize_kwargs)`` of a dict from :func:`hyperparams_for`.

    :param hp: validated hyperparameters.
    :return: the policy name, the algorithm's keyword arguments (with ``action_noise`` still a spec:
        :func:`agents.algorithms.build_model` makes the noise) and VecNormalize keyword arguments (with
        the algorithm's gamma).
    """
    hp = copy.deepcopy(hp)
    policy = hp.pop("policy", "MlpPolicy")
    norm = hp.pop("normalize", {})
    norm["gamma"] = hp.get("gamma", 0.99)
    return policy, hp, norm
