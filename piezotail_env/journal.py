"""Journals of finished runs: one JSON line per run, appended (flushed and fsynced) as it ends.

The first line is a header (the settings every row depends on); :func:`read_rows` refuses a journal
whose header differs from the caller's, so a resume never mixes runs of two different studies. A
torn last line (a crash mid-write) is skipped. Used by :func:`piezotail_env.sweep.run_sweep` and
:func:`agents.baselines.grid_search`.
"""

from __future__ import annotations

import json
import os
from collections.abc import Callable
from pathlib import Path
from typing import IO, Any

import numpy as np

__all__ = ["JournalMismatch", "append_row", "jsonable", "open_journal", "read_rows"]


class JournalMismatch(ValueError):
    """The journal was written for other settings than the caller's."""


def jsonable(x: Any) -> Any:
    """``json.dumps``'s ``default``: numpy scalars and arrays as Python numbers and lists."""
    if isinstance(x, (np.floating, np.integer)):
        return x.item()
    if isinstance(x, np.bool_):
        return bool(x)
    if isinstance(x, np.ndarray):
        return x.tolist()
    raise TypeError(f"not JSON serialisable: {type(x).__name__}")


def _normal(header: dict) -> Any:
    """The header as it reads back from JSON (tuples as lists, numpy scalars as numbers)."""
    return json.loads(json.dumps(header, default=jsonable))


def read_rows(
    path: str | Path, header: dict, key: Callable[[dict], str | None], what: str
) -> dict[str, dict]:
    """The rows of the journal ``path`` by ``key(row)`` (rows whose key is None are skipped); empty
    when there is no file.

    :param header: the settings the rows must have been written with (the journal's first line).
    :param what: what the header describes, for the message (e.g. ``"tail configuration"``).
    :raises JournalMismatch: when the journal's header differs from ``header``.
    """
    path = Path(path)
    done: dict[str, dict] = {}
    if not path.exists():
        return done
    want = _normal(header)
    with path.open() as fh:
        for n, line in enumerate(fh):
            try:
                rec = json.loads(line)
            except json.JSONDecodeError:
                continue  # the line a crash cut short
            if n == 0 and isinstance(rec, dict) and set(rec) == set(want):
                if rec != want:
                    raise JournalMismatch(f"the journal {str(path)!r} was written for another {what}")
                continue
            k = key(rec) if isinstance(rec, dict) else None
            if k is not None:
                done[k] = rec
    return done


def open_journal(path: str | Path, header: dict, resume: bool) -> IO[str]:
    """The journal opened for appending: a new one (header first) unless ``resume`` and it exists."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fresh = not (resume and path.exists())
    fh = path.open("w" if fresh else "a")
    if fresh:
        append_row(fh, header)
    return fh


def append_row(fh: IO[str], row: dict) -> None:
    """One JSON line, flushed and fsynced (on disk when this returns)."""
    fh.write(json.dumps(row, default=jsonable) + "\n")
    fh.flush()
    os.fsync(fh.fileno())
