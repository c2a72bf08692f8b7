"""A task's schedule stepped on its own: the levels it holds and how long it holds each."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np


def held_levels(task, read: Callable[[], float], steps: int = 200, seeds: tuple[int, int] = (1, 2),
                check: Callable[[], None] | None = None) -> tuple[np.ndarray, np.ndarray]:  # fmt: skip
    """(the value ``read()`` at each of ``steps`` steps of ``task``'s schedule, the lengths of the
    segments between its changes): the task is reset with ``seeds[0]`` and advanced with a generator
    of ``seeds[1]``; ``check()`` runs at every step."""
    task.reset(np.random.default_rng(seeds[0]))
    rng = np.random.default_rng(seeds[1])
    values = []
    for _ in range(steps):
        values.append(read())
        if check is not None:
            check()
        task.after_step(rng)
    values = np.array(values)
    return values, np.diff(np.flatnonzero(np.diff(values) != 0.0))
