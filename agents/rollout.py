"""The policy protocol and the one rollout loop that every evaluation uses (PPO and the baselines).

A *policy* is any object with ``predict(obs) -> action``: ``obs`` is one observation of the env
(float32, shape (14,) for PiezoTail-v0), the action one float32 action in [-1, 1]^3. An optional
``reset(seed)`` is called at the start of each episode with the episode's seed (the random baseline
re-seeds itself there, so its episodes are reproducible).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Protocol, runtime_checkable

import numpy as np

__all__ = ["STEP_KEYS", "Episode", "Policy", "run_episode", "summarize_episode"]

#: ``info`` entries kept for every step (units in the names).
STEP_KEYS = (
    "pitch_amplitude_deg",
    "frequency_hz",
    "load_resistance_ohm",
    "thrust_n",
    "thrust_demand_n",
    "harvested_power_w",
    "input_power_w",
    "propulsive_power_w",
    "propulsive_efficiency",
    "voltage_rms_v",
    "time_s",
    "speed_m_s",
    "target_speed_m_s",
    "solver_failed",
)


@runtime_checkable
class Policy(Protocol):
    """Anything that maps one observation to one action."""

    def predict(self, obs: np.ndarray) -> np.ndarray:
        """The action (float32, the env's action shape) for observation ``obs``."""
        ...


@dataclass
class Episode:
    """One rollout.

    :param seed: the seed passed to ``env.reset``.
    :param rewards: reward of each step.
    :param steps: per step, the :data:`STEP_KEYS` of ``info`` and the raw ``action``.
    :param terminated: whether the episode ended by termination (a solver failure) rather than truncation.
    :param frames: rendered RGB frames (when rendering was asked for).
    """

    seed: int
    rewards: list[float] = field(default_factory=list)
    steps: list[dict[str, Any]] = field(default_factory=list)
    terminated: bool = False
    frames: list[np.ndarray] = field(default_factory=list)

    @property
    def episode_return(self) -> float:
        """Undiscounted sum of the rewards."""
        return float(sum(self.rewards))


def run_episode(env, policy: Policy, seed: int, options: dict | None = None, max_steps: int | None = None,
                render: bool = False) -> Episode:  # fmt: skip
    """Roll ``policy`` out for one episode of ``env`` (until terminated, truncated or ``max_steps``).

    :param env: a Gymnasium env (not vectorised).
    :param policy: see :class:`Policy`; its ``reset(seed)`` is called first when it has one.
    :param seed: passed to ``env.reset(seed=...)`` and ``policy.reset``.
    :param options: passed to ``env.reset(options=...)`` (e.g. ``{"initial_action": a}``).
    :param max_steps: stop after this many steps (None: the env's own episode end).
    :param render: collect ``env.render()`` frames (the env must have ``render_mode="rgb_array"``).
    :return: the episode.
    """
    if hasattr(policy, "reset"):
        policy.reset(seed)
    obs, _ = env.reset(seed=seed, options=options)
    ep = Episode(seed=int(seed))
    if render:
        ep.frames.append(env.render())
    done = False
    while not done and (max_steps is None or len(ep.rewards) < max_steps):
        action = np.asarray(policy.predict(obs), dtype=np.float32)
        obs, reward, terminated, truncated, info = env.step(action)
        ep.rewards.append(float(reward))
        row = {k: info.get(k, 0.0) for k in STEP_KEYS}
        row["reward"] = float(reward)
        row["action"] = action.tolist()
        ep.steps.append(row)
        if render:
            ep.frames.append(env.render())
        ep.terminated = bool(terminated)
        done = terminated or truncated
    return ep


def summarize_episode(ep: Episode) -> dict[str, float]:
    """Per-episode figures: return, length, means of thrust (N), demand and |error| (N), the body's
    speed and its |error| against the target (m/s; 0 where the task sets no speed), harvested and
    input power (W), the episode's propulsive efficiency (sum of T U over sum of input power), the mean
    commands (amplitude in deg, frequency in Hz, geometric mean of R in Ohm) and solver failures.

    :param ep: the episode.
    :return: a flat dict of floats.
    """
    ok = [s for s in ep.steps if not s["solver_failed"]] or ep.steps

    def mean(key: str) -> float:
        return float(np.mean([float(s[key]) for s in ok])) if ok else float("nan")

    p_in = sum(float(s["input_power_w"]) for s in ok)
    p_prop = sum(float(s["propulsive_power_w"]) for s in ok)
    log_r = [math.log10(float(s["load_resistance_ohm"])) for s in ok if float(s["load_resistance_ohm"]) > 0]
    err = [abs(float(s["thrust_n"]) - float(s["thrust_demand_n"])) for s in ok]
    # a task that sets the swimming speed (cruise): the body's speed after each step against its target
    speed_err = [abs(float(s["speed_m_s"]) - float(s["target_speed_m_s"])) for s in ok]
    return {
        "seed": ep.seed,
        "return": ep.episode_return,
        "length": len(ep.rewards),
        "mean_thrust_n": mean("thrust_n"),
        "mean_thrust_demand_n": mean("thrust_demand_n"),
        "mean_abs_thrust_error_n": float(np.mean(err)) if err else float("nan"),
        "mean_speed_m_s": mean("speed_m_s"),
        "mean_abs_speed_error_m_s": float(np.mean(speed_err)) if speed_err else float("nan"),
        "mean_harvested_power_w": mean("harvested_power_w"),
        "mean_input_power_w": mean("input_power_w"),
        "propulsive_efficiency": p_prop / p_in if p_in > 0 else 0.0,
        "mean_pitch_amplitude_deg": mean("pitch_amplitude_deg"),
        "mean_frequency_hz": mean("frequency_hz"),
        "geomean_load_resistance_ohm": float(10.0 ** np.mean(log_r)) if log_r else float("nan"),
        "solver_failures": int(sum(bool(s["solver_failed"]) for s in ep.steps)),
    }
