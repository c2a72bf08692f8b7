"""Fixed-size ring buffer of wake vortex rings (constant memory and cost per step).

The wake is a lattice whose line 0 is the trailing leg of the last bound ring row (it moves with
the body and is not stored here) and whose lines 1..count (1 = newest) are stored in a ring buffer
of ``capacity`` lines. Ring m lies between lines m-1 and m; its circulation is stored with line m.
Shedding a row advances ``head`` by one slot and overwrites the oldest line when the buffer is full,
which truncates the wake at ``capacity`` rows (``wake_length_chords * c / (U dt)``).

Far-wake coarsening (optional, ``coarsening > 0``): for the induced velocity on the body the rings
are amalgamated into geometric groups (:func:`wake_groups`), each one ring with the group's mean
circulation between the group's first and last line. The stored wake is untouched, so the
coarsening is a property of the evaluation only (docs/medium.md, convergence study).
"""

from __future__ import annotations

import math

import numpy as np

from piezotail_env.fluid.uvlm.kernels import (
    coarse_wake_segment_count,
    coarse_wake_segments,
    lattice_segment_count,
    near_wake_segments,
    wake_segments,
)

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
    :param coarsening: far-wake coarsening for :meth:`segments` (0 = exact; in [0, 1]): a group of
        rings is at most this fraction of its distance from the body (:func:`wake_groups`).
    :param row_m: length of a wake row, U dt (m); :param offset_m: distance from the last
        collocation point to wake line 0 (m). Both only matter with ``coarsening > 0``.
    """

    def __init__(
        self, capacity: int, ny: int, coarsening: float = 0.0, row_m: float = 1.0, offset_m: float = 0.0
    ) -> None:
        if capacity < 1:
            raise ValueError(f"wake capacity must be >= 1 row, got {capacity}")
        if not (0.0 <= coarsening <= 1.0):
            raise ValueError(f"far_wake_coarsening must be in [0, 1], got {coarsening!r}")
        self.coarsening = float(coarsening)
        self._row_m = float(row_m)
        self._offset_m = float(offset_m)
        self._groups: dict[int, np.ndarray] = {}
        self._gbar = np.zeros((capacity, ny))
        self.capacity = int(capacity)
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
        self.count = min(self.count + 1, self.capacity)
        self.version += 1

    def segments(self, te_line: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Segment lists (7, S_near) and (7, S_far) of the wake with line 0 = ``te_line``: the
        2 ny + 1 segments touching line 0, and the rest. C-contiguous views into work arrays
        (overwritten by the next call); both empty when the wake is empty."""
        if self.count == 0:
            return self._near[:, :0], self._buf[:0].reshape(7, 0)
        if self.coarsening > 0.0 and self.count > 1:
            return self._coarse_segments(te_line)
        n_far = lattice_segment_count(self.count, self.ny) - (2 * self.ny + 1)
        far = self._buf[: 7 * n_far].reshape(7, n_far)
        wake_segments(
            np.ascontiguousarray(te_line), self.lines, self.gamma, self.head, self.count,
            self._near, far,
        )  # fmt: skip
        return self._near, far

    def groups(self) -> np.ndarray:
        """Group boundaries in rings (G + 1,) of the coarsened far wake at the current count; group
        0 is always ring 1 alone (its near segments move with the body)."""
        st = self._groups.get(self.count)
        if st is None:
            st = wake_groups(self.count, self._row_m, self._offset_m, self.coarsening)
            if st[1] != 1:
                st = np.insert(st, 1, 1)
            self._groups[self.count] = st
        return st

    def _coarse_segments(self, te_line: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        near = self._near
        near_wake_segments(np.ascontiguousarray(te_line), self.lines, self.gamma, self.head, self.count, near)
        st = self.groups()
        n_far = coarse_wake_segment_count(len(st) - 1, self.ny)
        far = self._buf[: 7 * n_far].reshape(7, n_far)
        coarse_wake_segments(self.lines, self.gamma, self.head, st, self._gbar, far)
        return near, far

    def ordered_lines(self, te_line: np.ndarray) -> np.ndarray:
        """Wake vertices (count+1, ny+1, 3), line 0 = te_line, newest first (a copy)."""
        return np.concatenate([te_line[None], self.lines[self.slots()]], axis=0)

    def ordered_gamma(self) -> np.ndarray:
        """Wake ring circulations (count, ny), newest first (a copy)."""
        return self.gamma[self.slots()].copy()
