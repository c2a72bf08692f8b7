"""Baseline policies (same :class:`~agents.rollout.Policy` protocol as the trained agents).

* :class:`RandomPolicy`: uniform actions in [-1, 1]^3, re-seeded at each episode (reproducible).
* :class:`ConstantPolicy`: one fixed command (theta_0, f, R) for the whole episode.
* :func:`grid_search`: the best constant command over a grid of (theta_0, f, R), the paper's design
  approach (choose the operating point from a parameter sweep). Each command is scored by the mean
  return of ``episodes`` seeded episodes that start at that command (``reset(options={"initial_action":
  ...})``): the steady operating point, without the transient from a random initial command.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from agents.rollout import run_episode, summarize_episode

__all__ = [
    "DEFAULT_GRID",
    "COMMAND_PARTS",
    "ConstantPolicy",
    "GridSearchResult",
    "RandomPolicy",
    "check_command",
    "command_problems",
    "grid_search",
]

#: The default grid: amplitudes (deg), frequencies (Hz) and load resistances (Ohm). The resistances
#: bracket R_opt = 1/(C_p omega), about 124 kOhm at 2 Hz to 19 kOhm at 13 Hz (docs/model.md).
DEFAULT_GRID: dict[str, tuple[float, ...]] = {
    "amplitudes_deg": (4.0, 8.0, 12.0),
    "frequencies_hz": (2.0, 4.5, 7.0, 9.5, 12.0),
    "resistances_ohm": (1e3, 1e4, 3e4, 1e5, 1e6),
}


#: The components of a command: (name, unit, the env attribute holding its range).
COMMAND_PARTS = (
    ("THETA0_DEG (pitch amplitude)", "deg", "amplitude_range_deg"),
    ("F_HZ (frequency)", "Hz", "frequency_range_hz"),
    ("R_OHM (load resistance)", "Ohm", "resistance_range_ohm"),
)


def command_problems(env, index: int, values: Sequence[float]) -> list[str]:
    """Why values of command component ``index`` cannot be commanded on ``env`` (empty when they can).

    :param env: a PiezoTail-v0 env (wrapped or not); an env without the range attribute accepts anything
        finite.
    :param index: 0 (amplitude), 1 (frequency) or 2 (resistance), see :data:`COMMAND_PARTS`.
    :param values: the values.
    :return: one message per bad value, naming the component and its range.
    """
    name, unit, attr = COMMAND_PARTS[index]
    lo_hi = getattr(env.unwrapped, attr, None)
    out = []
    for v in values:
        v = float(v)
        if not math.isfinite(v):
            out.append(f"{name} must be a finite number, got {v!r}")
        elif lo_hi is not None and not (lo_hi[0] <= v <= lo_hi[1]):
            out.append(f"{name} must be in [{lo_hi[0]:g}, {lo_hi[1]:g}] {unit} (the env's {attr}), got {v:g}")
    return out


def check_command(env, amplitude_deg: float, frequency_hz: float, resistance_ohm: float) -> None:
    """Check a physical command against the env's action ranges.

    :raises ValueError: naming every component outside its range (or not finite) and the range.
    """
    problems = [p for i, v in enumerate((amplitude_deg, frequency_hz, resistance_ohm))
                for p in command_problems(env, i, [v])]  # fmt: skip
    if problems:
        raise ValueError("; ".join(problems))


class RandomPolicy:
    """Uniformly random actions.

    :param action_dim: size of the action (3 for PiezoTail-v0).
    :param seed: seed used until the first :meth:`reset`.
    """

    def __init__(self, action_dim: int = 3, seed: int = 0) -> None:
        self.action_dim = int(action_dim)
        self.rng = np.random.default_rng(seed)

    def reset(self, seed: int) -> None:
        """Re-seed, so that an episode's actions depend only on its seed.

        :param seed: the episode's seed.
        """
        self.rng = np.random.default_rng(seed)

    def predict(self, obs: np.ndarray) -> np.ndarray:
        """A uniform action in [-1, 1] (float32); ``obs`` is ignored."""
        return self.rng.uniform(-1.0, 1.0, size=self.action_dim).astype(np.float32)


class ConstantPolicy:
    """The same action at every step.

    :param action: the action in [-1, 1]^3 (float32).
    :param command: the physical command it stands for, ``(theta_0 deg, f Hz, R Ohm)`` (for reports).
    """

    def __init__(self, action: Sequence[float], command: tuple[float, float, float] | None = None) -> None:
        self.action = np.asarray(action, dtype=np.float32).copy()
        if self.action.ndim != 1 or not np.all(np.isfinite(self.action)):
            raise ValueError(f"action must be a finite 1-D vector, got {action!r}")
        self.command = command

    @classmethod
    def from_command(cls, env, amplitude_deg: float, frequency_hz: float, resistance_ohm: float):
        """The policy that holds a physical command.

        :param env: a PiezoTail-v0 env (for its action map, ``command_to_action``).
        :param amplitude_deg: pitch amplitude theta_0 (deg).
        :param frequency_hz: pitch frequency f (Hz).
        :param resistance_ohm: load resistance R (Ohm).
        :return: the policy.
        :raises ValueError: when a component is outside the env's range or not finite (see
            :func:`check_command`).
        """
        check_command(env, amplitude_deg, frequency_hz, resistance_ohm)
        base = env.unwrapped
        action = base.command_to_action(amplitude_deg, frequency_hz, resistance_ohm)
        return cls(action, base.action_to_command(action))

    def predict(self, obs: np.ndarray) -> np.ndarray:
        """The fixed action; ``obs`` is ignored."""
        return self.action.copy()


@dataclass
class GridSearchResult:
    """The outcome of :func:`grid_search`.

    :param best: the best constant policy.
    :param rows: one row per grid point: the command, its mean return and mean physical figures.
    """

    best: ConstantPolicy
    rows: list[dict[str, Any]] = field(default_factory=list)

    @property
    def best_row(self) -> dict[str, Any]:
        """The row of the best command."""
        return max(self.rows, key=lambda r: r["mean_return"])


def grid_search(
    make_env: Callable[[], Any],
    amplitudes_deg: Sequence[float] = DEFAULT_GRID["amplitudes_deg"],
    frequencies_hz: Sequence[float] = DEFAULT_GRID["frequencies_hz"],
    resistances_ohm: Sequence[float] = DEFAULT_GRID["resistances_ohm"],
    episodes: int = 1,
    seed: int = 0,
    max_steps: int | None = None,
    progress: bool = False,
) -> GridSearchResult:
    """The constant command of the grid with the highest mean return (ties: the first in grid order).

    :param make_env: builds the env to score on (called once).
    :param amplitudes_deg: pitch amplitudes theta_0 (deg).
    :param frequencies_hz: pitch frequencies f (Hz).
    :param resistances_ohm: load resistances R (Ohm).
    :param episodes: seeded episodes per command (seeds ``seed, seed + 1, ...``, the same for every
        command, so commands are compared on the same demand sequences and flow speeds).
    :param seed: first episode seed.
    :param max_steps: steps per episode (None: the env's episode length).
    :param progress: show a tqdm bar over the grid.
    :return: the best policy and every grid point's row.
    :raises ValueError: on an empty grid or ``episodes < 1``.
    """
    grid = list(itertools.product(amplitudes_deg, frequencies_hz, resistances_ohm))
    if not grid:
        raise ValueError("the grid is empty: give at least one amplitude, frequency and resistance")
    if episodes < 1:
        raise ValueError(f"episodes must be >= 1, got {episodes!r}")
    env = make_env()
    rows: list[dict[str, Any]] = []
    best: tuple[float, ConstantPolicy] | None = None
    iterator = grid
    if progress:
        from tqdm.auto import tqdm

        iterator = tqdm(grid, desc="grid search", unit="command")
    try:
        for amp, f, r in iterator:
            policy = ConstantPolicy.from_command(env, float(amp), float(f), float(r))
            start = {"initial_action": policy.action}
            stats = [summarize_episode(run_episode(env, policy, seed + i, options=start, max_steps=max_steps))
                     for i in range(episodes)]  # fmt: skip
            row = {"pitch_amplitude_deg": float(amp), "frequency_hz": float(f),
                   "load_resistance_ohm": float(r)}  # fmt: skip
            for key in ("return", "mean_thrust_n", "mean_harvested_power_w", "mean_input_power_w",
                        "propulsive_efficiency", "mean_abs_thrust_error_n"):  # fmt: skip
                row[f"mean_{key}" if key == "return" else key] = float(np.mean([s[key] for s in stats]))
            row["solver_failures"] = int(sum(s["solver_failures"] for s in stats))
            rows.append(row)
            if best is None or row["mean_return"] > best[0]:
                best = (row["mean_return"], policy)
    finally:
        env.close()
    return GridSearchResult(best=best[1], rows=rows)
