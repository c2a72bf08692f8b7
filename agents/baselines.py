"""Baseline policies (same :class:`~agents.rollout.Policy` protocol as the trained agents).

* :class:`RandomPolicy`: uniform actions in [-1, 1]^3, re-seeded at each episode (reproducible).
* :class:`ConstantPolicy`: one fixed command (theta_0, f, R) for the whole episode.
* :func:`grid_search`: the best constant command over a grid of (theta_0, f, R), the paper's design
  approach (choose the operating point from a parameter sweep). Each command is scored by the mean
  return of ``episodes`` seeded episodes that start at that command (``reset(options={"initial_action":
  ...})``): the steady operating point, without the transient from a random initial command. The
  commands run here or on a Dask cluster, journalled as they finish (resumable).
"""

from __future__ import annotations

import functools
import itertools
import json
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from agents.rollout import run_episode, summarize_episode
from piezotail_env.cluster import (
    DEFAULT_RETRIES,
    check_retries,
    engine,
    require_distributed,
    resolve_workers,
    run_tasks,
)
from piezotail_env.journal import append_row, open_journal, read_rows

__all__ = [
    "DEFAULT_GRID",
    "COMMAND_PARTS",
    "ConstantPolicy",
    "GridSearchResult",
    "RandomPolicy",
    "check_command",
    "command_problems",
    "grid_search",
    "score_command",
]

#: The command's keys in a grid-search row.
_COMMAND_KEYS = ("pitch_amplitude_deg", "frequency_hz", "load_resistance_ohm")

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


#: The physical figures a grid-search row averages over its episodes.
_ROW_KEYS = ("return", "mean_thrust_n", "mean_harvested_power_w", "mean_input_power_w",
             "propulsive_efficiency", "mean_abs_thrust_error_n")  # fmt: skip


def score_command(
    env, command: Sequence[float], episodes: int, seed: int, max_steps: int | None
) -> dict[str, Any]:
    """The grid-search row of one constant command: its mean return and mean physical figures over
    ``episodes`` seeded episodes (seeds ``seed, seed + 1, ...``) that start at the command.

    :param env: the env to score on (reset by each episode, so the row depends only on the arguments).
    :param command: ``(theta_0 deg, f Hz, R Ohm)``.
    :param episodes: episodes (>= 1).
    :param seed: first episode seed.
    :param max_steps: steps per episode (None: the env's episode length).
    :return: the row (command, ``mean_return``, figures, ``solver_failures``).
    """
    amp, f, r = (float(x) for x in command)
    policy = ConstantPolicy.from_command(env, amp, f, r)
    start = {"initial_action": policy.action}
    stats = [summarize_episode(run_episode(env, policy, seed + i, options=start, max_steps=max_steps))
             for i in range(episodes)]  # fmt: skip
    row: dict[str, Any] = {"pitch_amplitude_deg": amp, "frequency_hz": f, "load_resistance_ohm": r}
    for key in _ROW_KEYS:
        row[f"mean_{key}" if key == "return" else key] = float(np.mean([s[key] for s in stats]))
    row["solver_failures"] = int(sum(s["solver_failures"] for s in stats))
    return row


def _command_task(make_env: Callable[[], Any], command: tuple[float, float, float], episodes: int, seed: int,
                  max_steps: int | None) -> dict[str, Any]:  # fmt: skip
    """One command on a Dask worker, on an env of its own (the same row as on a shared env: every
    episode starts from ``reset(seed)``)."""
    env = make_env()
    try:
        return score_command(env, command, episodes, seed, max_steps)
    finally:
        env.close()


def _command_key(row: dict[str, Any]) -> str | None:
    """A journal row's command as ``json.dumps([theta_0, f, R])`` (None for a row without one)."""
    if not set(_COMMAND_KEYS) <= set(row):
        return None
    return json.dumps([float(row[k]) for k in _COMMAND_KEYS])


def grid_search(  # noqa: C901 - checks, the journal, then one engine or the other, in order
    make_env: Callable[[], Any],
    amplitudes_deg: Sequence[float] = DEFAULT_GRID["amplitudes_deg"],
    frequencies_hz: Sequence[float] = DEFAULT_GRID["frequencies_hz"],
    resistances_ohm: Sequence[float] = DEFAULT_GRID["resistances_ohm"],
    episodes: int = 1,
    seed: int = 0,
    max_steps: int | None = None,
    progress: bool = False,
    workers: int = 1,
    client: Any = None,
    journal: str | Path | None = None,
    resume: bool = False,
    journal_meta: dict[str, Any] | None = None,
    retries: int = DEFAULT_RETRIES,
) -> GridSearchResult:
    """The constant command of the grid with the highest mean return (ties: the first in grid order).

    Each command is a task (:func:`score_command`); one worker scores them here, in order, on one env.
    More workers score them on a new Dask ``LocalCluster`` of that many processes, ``client`` on an
    existing cluster (:mod:`piezotail_env.cluster`; the rows are the same: each task builds its env
    with ``make_env``, which must then be picklable, e.g. a module-level function or a
    :func:`functools.partial` of one).

    :param make_env: builds the env to score on.
    :param amplitudes_deg: pitch amplitudes theta_0 (deg).
    :param frequencies_hz: pitch frequencies f (Hz).
    :param resistances_ohm: load resistances R (Ohm).
    :param episodes: seeded episodes per command (seeds ``seed, seed + 1, ...``, the same for every
        command, so commands are compared on the same demand sequences and flow speeds).
    :param seed: first episode seed.
    :param max_steps: steps per episode (None: the env's episode length).
    :param progress: show a tqdm bar over the grid.
    :param workers: worker processes (1: here, no Dask needed).
    :param client: a :class:`distributed.Client` of an existing cluster (``workers`` then ignored).
    :param journal: a JSONL file to which every row is appended (flushed, fsynced) as it finishes;
        its first line holds ``episodes``, ``seed``, ``max_steps`` and ``journal_meta``.
    :param resume: take the rows already in ``journal`` instead of scoring those commands again (the
        journal must have been written with the same settings).
    :param journal_meta: further settings the rows depend on (e.g. the env's), for the journal's header.
    :param retries: further tries of a task that raised (Dask only).
    :return: the best policy and every grid point's row, in grid order.
    :raises ValueError: on an empty grid, ``episodes < 1``, a command outside the env's ranges, bad
        ``workers`` / ``retries``, or a journal written for other settings.
    :raises piezotail_env.cluster.MissingExtraError: for ``workers > 1`` without Dask.
    """
    grid = [(float(a), float(f), float(r)) for a, f, r in itertools.product(amplitudes_deg, frequencies_hz,
                                                                            resistances_ohm)]  # fmt: skip
    if not grid:
        raise ValueError("the grid is empty: give at least one amplitude, frequency and resistance")
    if episodes < 1:
        raise ValueError(f"episodes must be >= 1, got {episodes!r}")
    check_retries(retries)
    workers, _ = resolve_workers(workers, 1)
    env = make_env()
    fh = bar = None
    try:
        for command in grid:  # every command checked before any episode
            check_command(env, *command)
        header = {"grid_search": {"episodes": int(episodes), "seed": int(seed), "max_steps": max_steps,
                                  **(journal_meta or {})}}  # fmt: skip
        done = {} if journal is None or not resume else read_rows(
            journal, header, _command_key, "grid search (episodes, seed, max_steps or env)")  # fmt: skip
        rows: list[dict[str, Any] | None] = [done.get(json.dumps(list(c))) for c in grid]
        todo = [i for i, row in enumerate(rows) if row is None]
        parallel = client is not None or (workers > 1 and len(todo) > 1)
        if parallel and client is None:  # before the journal is touched
            require_distributed(f"a grid search on {workers} workers")
        fh = None if journal is None else open_journal(journal, header, resume)
        if progress:
            from tqdm.auto import tqdm

            bar = tqdm(total=len(grid), initial=len(grid) - len(todo), desc="grid search", unit="command")

        def store(i: int, get: Callable[[], dict[str, Any]]) -> None:
            rows[i] = get()
            if fh is not None:
                append_row(fh, rows[i])  # type: ignore[arg-type]
            if bar is not None:
                bar.update(1)

        if not parallel:
            for i in todo:
                store(i, functools.partial(score_command, env, grid[i], episodes, seed, max_steps))
        else:
            with engine(workers, client) as c:
                tasks = {i: (make_env, grid[i], episodes, seed, max_steps) for i in todo}
                run_tasks(c, _command_task, tasks, store, retries=retries, name="grid_command")
        best_i = max(range(len(grid)), key=lambda i: rows[i]["mean_return"])  # type: ignore[index]
        best = ConstantPolicy.from_command(env, *grid[best_i])
    finally:
        env.close()
        if bar is not None:
            bar.close()
        if fh is not None:
            fh.close()
    return GridSearchResult(best=best, rows=rows)  # type: ignore[arg-type]
