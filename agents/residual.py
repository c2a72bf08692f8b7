"""Residual policies: a learned correction on top of the task's hand-written rule.

The agent's action ``a`` in [-1, 1]^3 is added, times ``residual_scale``, to the action of the task's
rule (:mod:`agents.rules`) and the sum is clipped to the env's [-1, 1]^3:
``action = clip(rule(obs) + residual_scale * a, -1, 1)``. The scale is one number for every entry of
the action or one per entry (θ0, f, R); a zero entry leaves that part of the command to the rule
(e.g. ``(0.3, 0.3, 0)`` keeps the rule's load resistance, R_opt) (residual policy learning: Silver et al.
2018, arXiv:1812.06298; Johannink et al. 2019, ICRA). The policy starts where the rule is (a
deterministic SAC/TD3/PPO policy outputs about zero before it has learned) and explores around it,
so on a slow simulator it needs far fewer steps to improve on the rule than a policy learning the
whole map from the observation to the command.

The observation is the env's (14 entries) followed by the rule's action for the next step (3
entries, in [-1, 1]), since the rule may have a state of its own (the tracking rule's integrator)
that the env's observation does not show. The physics, rewards and info are the env's, untouched;
the learned policy is compared with the rule itself on the same episodes (docs/results.md).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import gymnasium as gym
import numpy as np

from agents.rules import rule_for

__all__ = [
    "ACTION_ENTRIES",
    "MAX_RESIDUAL_SCALE",
    "ResidualRuleWrapper",
    "ResidualScale",
    "check_residual_scale",
    "format_residual_scale",
    "parse_residual_scale",
]

#: Largest residual scale: 2 lets the residual reach any action from any rule action.
MAX_RESIDUAL_SCALE = 2.0
#: Entries of the action, in order, that a per-entry scale names.
ACTION_ENTRIES = ("theta0", "frequency", "resistance")

#: A residual scale as :func:`check_residual_scale` returns it: one number, or one per action entry.
ResidualScale = float | tuple[float, float, float]


def _is_number(value: Any) -> bool:
    return not isinstance(value, bool) and isinstance(value, (int, float, np.integer, np.floating))


def check_residual_scale(value: Any, name: str = "residual_scale") -> ResidualScale | None:
    """``value`` as a residual scale, or None for no residual.

    One number in (0, :data:`MAX_RESIDUAL_SCALE`] weighs every entry of the action alike; a sequence
    of three in [0, :data:`MAX_RESIDUAL_SCALE`], not all zero, weighs θ0, f and R apart (0 leaves the
    entry to the rule). Three equal entries are returned as one number, so that ``(0.3, 0.3, 0.3)``
    and ``0.3`` are the same setting.

    :raises ValueError: naming ``name`` and the valid range.
    """
    if value is None:
        return None
    if _is_number(value):
        v = float(value)
        if not 0.0 < v <= MAX_RESIDUAL_SCALE:  # NaN fails too
            raise ValueError(f"{name} must be in (0, {MAX_RESIDUAL_SCALE:g}] (a fraction of the action range "
                             f"[-1, 1] added to the rule's action), got {value!r}")  # fmt: skip
        return v
    if isinstance(value, (str, bytes)) or not isinstance(value, (Sequence, np.ndarray)):
        raise ValueError(f"{name} must be a number in (0, {MAX_RESIDUAL_SCALE:g}], three numbers "
                         f"(θ0, f, R) or None, got {value!r}")  # fmt: skip
    entries = list(value)
    if len(entries) != len(ACTION_ENTRIES) or not all(_is_number(e) for e in entries):
        raise ValueError(f"{name} must be a number or three numbers, one per action entry "
                         f"{ACTION_ENTRIES}, got {value!r}")  # fmt: skip
    scales = tuple(float(e) for e in entries)
    if not all(0.0 <= e <= MAX_RESIDUAL_SCALE for e in scales) or max(scales) == 0.0:
        raise ValueError(f"{name} entries must be in [0, {MAX_RESIDUAL_SCALE:g}] and not all 0, "
                         f"got {value!r}")  # fmt: skip
    if scales[0] == scales[1] == scales[2]:
        return scales[0]
    return scales  # type: ignore[return-value]


def format_residual_scale(scale: ResidualScale) -> str:
    """``0.3`` -> ``"0.3"``; ``(0.3, 0.3, 0.0)`` -> ``"0.3,0.3,0"`` (as ``--residual-scale`` takes it)."""
    checked = check_residual_scale(scale)
    if isinstance(checked, tuple):
        return ",".join(f"{e:g}" for e in checked)
    return f"{checked:g}"


def parse_residual_scale(text: str) -> ResidualScale:
    """``--residual-scale`` from the command line: ``S`` or ``S_theta0,S_f,S_R``.

    :raises ValueError: naming the option and the valid forms.
    """
    parts = [p.strip() for p in str(text).split(",")]
    try:
        numbers = [float(p) for p in parts]
    except ValueError:
        raise ValueError(f"--residual-scale must be S or S_theta0,S_f,S_R (numbers), got {text!r}") from None
    checked = check_residual_scale(numbers[0] if len(numbers) == 1 else numbers, "--residual-scale")
    assert checked is not None
    return checked


class ResidualRuleWrapper(gym.Wrapper):
    """The env seen by a residual policy: actions are corrections to the task's rule (module docstring).

    :param env: a PiezoTail-v0 env (wrapped or not) whose task has a rule.
    :param residual_scale: the action's weight against the rule's: a number in (0, 2], or one per
        action entry (θ0, f, R) in [0, 2] (:func:`check_residual_scale`).
    :param rule_settings: the rule corrected, as a rule's ``settings()`` gives it
        (:func:`agents.rules.rule_for`); None: the task's default rule.
    :raises ValueError: for a bad scale, a task without a rule (naming the tasks that have one) or
        settings that are not its rule's.
    """

    def __init__(self, env: gym.Env, residual_scale: ResidualScale | Sequence[float],
                 rule_settings: dict[str, Any] | None = None) -> None:  # fmt: skip
        if residual_scale is None:
            raise ValueError(f"residual_scale must be a number in (0, {MAX_RESIDUAL_SCALE:g}], got None")
        super().__init__(env)
        self.residual_scale = check_residual_scale(residual_scale)
        self._scale = np.asarray(self.residual_scale, dtype=np.float64)
        self.rule = rule_for(env, rule_settings)
        inner = env.observation_space
        n_act = int(np.prod(env.action_space.shape))
        self.observation_space = gym.spaces.Box(
            low=np.concatenate([inner.low, -np.ones(n_act)]).astype(np.float32),
            high=np.concatenate([inner.high, np.ones(n_act)]).astype(np.float32),
            dtype=np.float32,
        )
        self._rule_action = np.zeros(n_act)

    def _augment(self, obs: np.ndarray) -> np.ndarray:
        self._rule_action = np.asarray(self.rule.predict(obs), dtype=np.float64)
        return np.concatenate([obs, self._rule_action]).astype(np.float32)

    @property
    def rule_action(self) -> np.ndarray:
        """The rule's action for the next step (a copy)."""
        return self._rule_action.copy()

    def combined_action(self, action: Any) -> np.ndarray:
        """The env's action for the residual ``action``: clip(rule + scale * clip(action), -1, 1).

        :raises ValueError: for an action the env itself would reject (its own check and message).
        """
        a = self.env.unwrapped.validate_action(action)
        return np.clip(self._rule_action + self._scale * np.clip(a, -1.0, 1.0), -1.0, 1.0)

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        obs, info = self.env.reset(seed=seed, options=options)
        self.rule.reset(0 if seed is None else int(seed))
        return self._augment(obs), info

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(self.combined_action(action))
        return self._augment(obs), reward, terminated, truncated, info
