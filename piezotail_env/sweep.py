"""Parameter sweeps of :func:`piezotail_env.simulate`, in parallel over the cores or a Dask cluster.

Each case is a plain dict of ``simulate`` arguments plus the tail variant (``piezo``); a sweep
returns one row per case: the case, its ``summary()`` and, on request, a few time histories.
Rows are written to CSV (units in the column names) with a JSON sidecar (configuration, version,
run time). Workers are the processes of a Dask cluster (:mod:`piezotail_env.cluster`; numba caches
its compiled kernels on disk, so a worker compiles nothing); one worker runs in this process.
"""

from __future__ import annotations

import csv
import json
import math
import os
import time
import warnings
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from piezotail_env.cluster import (
    DEFAULT_RETRIES,
    check_retries,
    engine,
    require_distributed,
    resolve_workers,
    run_tasks,
)
from piezotail_env.config import TailConfig
from piezotail_env.journal import append_row, jsonable, open_journal, read_rows

__all__ = ["Case", "check_case", "read_journal", "run_case", "run_sweep", "write_rows", "default_workers"]

#: Arguments of a case forwarded to :func:`simulate` (the rest build the config).
_SIM_KEYS = ("frequency_hz", "pitch_amplitude_deg", "load_resistance_ohm", "cycles", "fluid", "dt",
             "average_cycles", "ramp_cycles", "wake", "fidelity")  # fmt: skip

Case = dict[str, Any]


def default_workers() -> int:
    """Worker processes: the cores this process may use."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # pragma: no cover - not Linux
        return max(1, os.cpu_count() or 1)


def check_case(case: Case) -> None:
    """Refuse a case that is not a dict or has a key that is neither a :func:`simulate` argument nor
    a TailConfig field (a misspelt key would otherwise be ignored and the run use the default)."""
    if not isinstance(case, dict):
        raise ValueError(
            f"a sweep case must be a dict of simulate arguments and TailConfig fields, got {case!r}"
        )
    unknown = sorted(k for k in case if k not in _SIM_KEYS and k not in TailConfig.__dataclass_fields__)
    if unknown:
        raise ValueError(
            f"unknown sweep case key(s) {unknown}: a case takes simulate's arguments {list(_SIM_KEYS)} "
            "and TailConfig fields"
        )


def _config_of(case: Case, base: TailConfig) -> TailConfig:
    changes = {k: v for k, v in case.items() if k in TailConfig.__dataclass_fields__}
    return base.replace(**changes) if changes else base


def run_case(case: Case, base: TailConfig | None = None, histories: Sequence[str] = ()) -> dict:
    """Simulate one case; returns ``{"case": case, "summary": ..., "histories": {...}, "wall_s": ...}``.

    :param case: ``simulate`` arguments and TailConfig fields (e.g. ``{"piezo": False,
        "frequency_hz": 6.7, "fluid": "uvlm"}``).
    :param histories: names from :meth:`SimulationResult.histories` to keep (last
        ``average_cycles`` cycles only, to keep rows small).
    """
    from piezotail_env.simulate import simulate

    check_case(case)
    cfg = _config_of(case, base or TailConfig())
    t0 = time.perf_counter()
    res = simulate(cfg, **{k: case[k] for k in _SIM_KEYS if k in case})
    wall = time.perf_counter() - t0
    out = {"case": dict(case), "summary": res.summary(), "wall_s": wall}
    if histories:
        h = res.histories()
        t_start = res.t[-1] - res.average_cycles * res.period_s
        sel = res.t >= t_start - 1e-9 * res.dt
        out["histories"] = {k: np.asarray(h[k])[sel].tolist() for k in histories}
        if res.wake_circulation is not None:
            out["wake_circulation_m2_s"] = res.wake_circulation.tolist()
            out["wake_vertices_m"] = res.wake_vertices.tolist()
    return out


def _key(case: Case) -> str:
    return json.dumps(case, sort_keys=True, default=jsonable)


def _header(base: TailConfig) -> dict:
    return {"base_config": base.to_dict()}


def read_journal(path: str | Path, base: TailConfig) -> dict[str, dict]:
    """The finished rows of a sweep journal (:func:`run_sweep`'s ``journal``), by case; refuses a
    journal written for another base configuration. A torn last line (a crash mid-write) is skipped."""
    return read_rows(path, _header(base), lambda rec: _key(rec["case"]) if "case" in rec else None,
                     "tail configuration")  # fmt: skip


def _error_row(case: Case, exc: BaseException) -> dict:
    return {"case": dict(case), "error": f"{type(exc).__name__}: {exc}"}


def _case_task(case: Case, base: TailConfig, histories: tuple[str, ...]) -> dict:
    """One case on a Dask worker: its row, or its error row for an error another try cannot cure (a
    bad argument, a solver failure); any other error is raised, so that Dask tries again."""
    from piezotail_env.solvers.base import SolverError

    try:
        return run_case(case, base, histories)
    except (ValueError, SolverError, ArithmeticError) as exc:
        return _error_row(case, exc)


def _workers(workers: int | None, client: Any) -> int:
    """The worker count of a local run (see :func:`piezotail_env.cluster.resolve_workers`), warning
    when all cores were meant but Dask is missing."""
    n, note = resolve_workers(workers, default_workers())
    if note and client is None:
        warnings.warn(note, stacklevel=3)
    return n


def run_sweep(
    cases: Iterable[Case],
    base: TailConfig | None = None,
    workers: int | None = None,
    progress: bool = True,
    histories: Sequence[str] = (),
    desc: str = "sweep",
    journal: str | Path | None = None,
    resume: bool = False,
    client: Any = None,
    retries: int = DEFAULT_RETRIES,
) -> list[dict]:
    """Run every case; rows come back in the cases' order.

    One worker runs the cases here, in order (no Dask needed). More workers (default: the cores,
    :func:`default_workers`; one when Dask is missing, with a warning) run them on a new Dask
    ``LocalCluster`` of that many processes, and ``client`` (a :class:`distributed.Client`) on an
    existing cluster, ``workers`` then ignored (see :mod:`piezotail_env.cluster`; a case that raised
    an error another try may cure is tried ``retries`` more times, one whose worker died is run
    again elsewhere).

    A case that fails (bad argument, solver failure) gives a row with ``"error"`` instead of a
    summary; the sweep goes on. With ``journal`` (a path) every row is appended to it as a JSON
    line (flushed and fsynced) the moment it finishes, so an interrupt, a killed worker or a crash
    loses only the runs in flight; with ``resume`` the rows already in the journal are taken from it
    instead of run again (:func:`read_journal`).

    :raises ValueError: for an unknown case key, ``workers`` < 1 or ``retries`` outside [0, 100].
    :raises piezotail_env.cluster.MissingExtraError: when more than one worker is asked for and Dask
        is not installed.
    """
    cases = list(cases)
    for c in cases:  # before any work: a bad key must not cost a sweep
        check_case(c)
    check_retries(retries)
    base = base or TailConfig()
    workers = _workers(workers, client)
    done = read_journal(journal, base) if journal is not None and resume else {}
    rows: list[dict | None] = [done.get(_key(c)) for c in cases]
    todo = [i for i, r in enumerate(rows) if r is None]
    parallel = client is not None or (workers > 1 and len(todo) > 1)
    if parallel and client is None:  # before the journal is touched
        require_distributed(f"a sweep on {workers} workers")
    fh = None if journal is None else open_journal(journal, _header(base), resume)
    bar = None
    if progress:
        from tqdm.auto import tqdm

        bar = tqdm(total=len(cases), initial=len(cases) - len(todo), desc=desc, unit="run")

    def _store(i: int, fn) -> None:
        try:
            rows[i] = fn()
        except Exception as exc:  # noqa: BLE001 - one failed case must not lose the sweep
            rows[i] = _error_row(cases[i], exc)
        if fh is not None:
            append_row(fh, rows[i])  # type: ignore[arg-type]
        if bar is not None:
            bar.update(1)

    try:
        if not parallel:  # here, in order: no Dask
            for i in todo:
                _store(i, lambda c=cases[i]: run_case(c, base, histories))
        else:
            with engine(workers, client) as c:
                tasks = {i: (cases[i], base, tuple(histories)) for i in todo}
                run_tasks(c, _case_task, tasks, _store, retries=retries, name="run_case")
    finally:
        if bar is not None:
            bar.close()
        if fh is not None:
            fh.close()
    return rows  # type: ignore[return-value]


def write_rows(rows: list[dict], path: str | Path, metadata: dict | None = None) -> Path:
    """Write sweep rows to CSV (case columns, then summary columns; units in the names) + JSON.

    The JSON sidecar is ``path`` with the suffix ``.json``, so ``path`` must not end in ``.json``
    (the sidecar would overwrite the CSV): that raises ValueError before anything is written.
    Missing parent folders are created.
    """
    from piezotail_env._version import __version__

    path = Path(path)
    if path.suffix.lower() == ".json":
        raise ValueError(
            f"path must not end in .json (the JSON sidecar {path.with_suffix('.json').name!r} would "
            f"overwrite the CSV; use a .csv name), got {str(path)!r}"
        )
    path.parent.mkdir(parents=True, exist_ok=True)
    case_keys: list[str] = []
    sum_keys: list[str] = []
    for r in rows:
        for k in r["case"]:
            if k not in case_keys:
                case_keys.append(k)
        for k in r.get("summary", {}):
            if k not in sum_keys:
                sum_keys.append(k)
    sum_keys = [k for k in sum_keys if k not in case_keys]
    with path.open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(case_keys + sum_keys + ["error"])
        for r in rows:
            s = r.get("summary", {})
            w.writerow([r["case"].get(k, "") for k in case_keys] + [s.get(k, math.nan) for k in sum_keys]
                       + [r.get("error", "")])  # fmt: skip
    meta = {"piezotail_version": __version__, "rows": len(rows),
            "failed": sum(1 for r in rows if "error" in r)}  # fmt: skip
    meta.update(metadata or {})
    path.with_suffix(".json").write_text(json.dumps(meta, indent=2, default=str))
    return path
