"""Fixed-size ring buffer of wake vortex rings (constant memory and cost per step).

The wake is a lattice whose line 0 is the trailing leg of the last bound ring row (it moves with
the body and is not stored here) and whose lines 1..count (1 = newest) are stored in a ring buffer
of ``capacity`` lines. Ring m lies between lines m-1 and m; its circulation is stored with line m.
Shedding a row advances ``head`` by one slot and overwrites the oldest line when the buffer is full,
which truncates the wake at ``capacity`` rows (``wake_length_chords * c / (U dt)``).

How the body sees the stored wake (exactly, or with the far wake coarsened into the groups of
:func:`wake_groups`) and how the wake moves are strategies of :mod:`.wake_models`.
"""

from __future__ import annotations

import math

import numpy as np

from piezotail_env.fluid.uvlm.kernels import lattice_segment_count, wake_segments

__all__ = ["WakeBuffer", "wake_groups"]


def wake_groups(capacity: int, row_m: float, offset_m: float, lumping: float) -> np.ndarray:
    """Start ages of the wake-row groups (n_groups + 1,), the last entry = ``capacity``.

    A group starting at age m (distance d = offset + m * row from the last collocation point) holds
    max(1, floor(lumping * d / row)) rows: rows are exact near the trailing edge and grouped
    geometrically further away (the group's relative length is at most ``lumping``).
    """
    if not (0.0 <= lumping <= 1.0):
        raise ValueError(f"wake_lumping must be in [0, 1], got {lumping!r}")
    starts = [0]
    m = 0
    while m < capacity:
        size = max(1, int(math.floor(lumping * (offset_m + m * row_m) / row_m)))
        m = min(capacity, m + size)
        starts.append(m)
    return np.array(starts, dtype=np.int64)


class WakeBuffer:
    """Ring buffer of ``capacity`` wake lines of ``ny + 1`` points and their ring circulations.

    :param capacity: maximum number of wake rings kept (>= 1).
    :param ny: rings per wake row (the bound lattice's N_y).
    """

    def __init__(self, capacity: int, ny: int) -> None:
        if capacity < 1:
            raise ValueError(f"wake capacity must be >= 1 row, got {capacity}")
        self.capacity = int(capacity)
        #: rows kept (<= capacity): the wake length in rows at the current U dt (set_row_limit)
        self.row_limit = self.capacity
        self.ny = int(ny)
        self.lines = np.zeros((self.capacity, ny + 1, 3), dtype=np.float64)
        self.gamma = np.zeros((self.capacity, ny), dtype=np.float64)
        self._near = np.zeros((7, 2 * ny + 1), dtype=np.float64)
        self._buf = np.zeros(7 * lattice_segment_count(self.capacity, ny), dtype=np.float64)
        self.reset()

    def reset(self) -> None:
        """Empty the wake."""
        self.head = self.capacity - 1  # so the first shed goes to slot 0
        self.count = 0
        self.version = 0

    def slots(self) -> np.ndarray:
        """Buffer slots of wake lines 1..count (newest first)."""
        return (self.head - np.arange(self.count) + self.capacity) % self.capacity

    def first_row_gamma(self) -> np.ndarray:
        """Circulation of the newest wake row (zeros if the wake is empty), (ny,)."""
        if self.count == 0:
            return np.zeros(self.ny)
        return self.gamma[self.head]

    def shed(self, line: np.ndarray, gamma_row: np.ndarray) -> None:
        """Push a new newest line (ny+1, 3) with the circulation of the ring it closes (ny,)."""
        self.head = (self.head + 1) % self.capacity
        self.lines[self.head] = line
        self.gamma[self.head] = gamma_row
        self.count = min(self.count + 1, self.row_limit)
        self.version += 1

    def set_row_limit(self, rows: int) -> None:
        """Keep at most ``rows`` (1..capacity) rows from now on; older rows beyond it are dropped
        (a change of U dt changes how many rows cover the wake length)."""
        rows = int(rows)
        if not 1 <= rows <= self.capacity:
            raise ValueError(f"the wake's row limit must be in [1, {self.capacity}], got {rows}")
        self.row_limit = rows
        if self.count > rows:
            self.count = rows
            self.version += 1

    def segments(self, te_line: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Segment lists (7, S_near) and (7, S_far) of the wake with line 0 = ``te_line``: the
        2 ny + 1 segments touching line 0, and the rest. C-contiguous views into work arrays
        (overwritten by the next call); both empty when the wake is empty."""
        if self.count == 0:
            return self._near[:, :0], self._buf[:0].reshape(7, 0)
        n_far = lattice_segment_count(self.count, self.ny) - (2 * self.ny + 1)
        far = self._buf[: 7 * n_far].reshape(7, n_far)
        wake_segments(
            np.ascontiguousarray(te_line), self.lines, self.gamma, self.head, self.count,
            self._near, far,
        )  # fmt: skip
        return self._near, far

    @property
    def near_buffer(self) -> np.ndarray:
        """Work array (7, 2 ny + 1) for the segments touching wake line 0."""
        return self._near

    def far_buffer(self, n_segments: int) -> np.ndarray:
        """A C-contiguous work view (7, n_segments) for far-wake segments (at most the full wake's)."""
        return self._buf[: 7 * n_segments].reshape(7, n_segments)

    def ordered_lines(self, te_line: np.ndarray) -> np.ndarray:
        """Wake vertices (count+1, ny+1, 3), line 0 = te_line, newest first (a copy)."""
        return np.concatenate([te_line[None], self.lines[self.slots()]], axis=0)

    def ordered_gamma(self) -> np.ndarray:
        """Wake ring circulations (count, ny), newest first (a copy)."""
        return self.gamma[self.slots()].copy()
