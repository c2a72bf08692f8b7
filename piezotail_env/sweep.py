"""Parameter sweeps of :func:`piezotail_env.simulate`, in parallel over the available cores.

Each case is a plain dict of ``simulate`` arguments plus the tail variant (``piezo``); a sweep
returns one row per case: the case, its ``summary()`` and, on request, a few time histories.
Rows are written to CSV (units in the column names) with a JSON sidecar (configuration, version,
run time). Workers are separate processes (numba caches its compiled kernels on disk, so a worker
compiles nothing).
"""

from __future__ import annotations

import csv
import json
import math
import os
import time
from collections.abc import Iterable, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from multiprocessing import get_context
from pathlib import Path
from typing import Any

import numpy as np

from piezotail_env.config import TailConfig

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


def _worker_init() -> None:  # pragma: no cover - runs in the workers
    os.environ.setdefault("NUMBA_NUM_THREADS", "1")
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")


def _key(case: Case) -> str:
    return json.dumps(case, sort_keys=True, default=_jsonable)


def _jsonable(x):
    if isinstance(x, (np.floating, np.integer)):
        return x.item()
    if isinstance(x, np.bool_):
        return bool(x)
    if isinstance(x, np.ndarray):
        return x.tolist()
    raise TypeError(f"not JSON serialisable: {type(x).__name__}")


def read_journal(path: str | Path, base: TailConfig) -> dict[str, dict]:
    """The finished rows of a sweep journal (:func:`run_sweep`'s ``journal``), by case; refuses a
    journal written for another base configuration. A torn last line (a crash mid-write) is skipped."""
    path = Path(path)
    done: dict[str, dict] = {}
    if not path.exists():
        return done
    with path.open() as fh:
        for n, line in enumerate(fh):
            try:
                rec = json.loads(line)
            except json.JSONDecodeError:
                continue  # the line a crash cut short
            if n == 0 and "base_config" in rec:
                if rec["base_config"] != json.loads(json.dumps(base.to_dict(), default=_jsonable)):
                    raise ValueError(f"the journal {str(path)!r} was written for another tail configuration")
                continue
            if "case" in rec:
                done[_key(rec["case"])] = rec
    return done


def _open_journal(path: Path, base: TailConfig, resume: bool, cases: list[Case], rows: list) -> Any:
    """Fill ``rows`` from the journal when resuming; the journal opened for appending (a new one
    starts with the base configuration)."""
    done = read_journal(path, base) if resume else {}
    for i, c in enumerate(cases):
        rows[i] = done.get(_key(c))
    path.parent.mkdir(parents=True, exist_ok=True)
    fresh = not (resume and path.exists())
    fh = path.open("w" if fresh else "a")
    if fresh:
        fh.write(json.dumps({"base_config": base.to_dict()}, default=_jsonable) + "\n")
    return fh


def _execute(todo: list[int], cases: list[Case], base: TailConfig, histories, workers: int, store) -> None:
    """Run the cases ``todo`` (serially or on a forkserver pool), handing each result to ``store``."""
    if workers == 1 or len(todo) <= 1:
        for i in todo:
            store(i, lambda c=cases[i]: run_case(c, base, histories))
        return
    ctx = get_context("forkserver")
    ex = ProcessPoolExecutor(max_workers=workers, mp_context=ctx, initializer=_worker_init)
    try:
        futs = {ex.submit(run_case, cases[i], base, tuple(histories)): i for i in todo}
        for fut in as_completed(futs):
            store(futs[fut], fut.result)
    finally:  # on an interrupt: drop the queued runs, do not wait for the ones in flight
        ex.shutdown(wait=False, cancel_futures=True)


def run_sweep(
    cases: Iterable[Case],
    base: TailConfig | None = None,
    workers: int | None = None,
    progress: bool = True,
    histories: Sequence[str] = (),
    desc: str = "sweep",
    journal: str | Path | None = None,
    resume: bool = False,
) -> list[dict]:
    """Run every case (in parallel when ``workers > 1``); rows come back in the cases' order.

    A case that fails (bad argument, solver failure) gives a row with ``"error"`` instead of a
    summary; the sweep goes on. With ``journal`` (a path) every row is appended to it as a JSON
    line (flushed and fsynced) the moment it finishes, so an interrupt or a crash loses only the runs
    in flight; with ``resume`` the rows already in the journal are taken from it instead of run
    again (:func:`read_journal`).
    """
    cases = list(cases)
    for c in cases:  # before any work: a bad key must not cost a sweep
        check_case(c)
    base = base or TailConfig()
    workers = default_workers() if workers is None else max(1, int(workers))
    rows: list[dict | None] = [None] * len(cases)
    fh = None if journal is None else _open_journal(Path(journal), base, resume, cases, rows)
    todo = [i for i, r in enumerate(rows) if r is None]
    bar = None
    if progress:
        from tqdm.auto import tqdm

        bar = tqdm(total=len(cases), initial=len(cases) - len(todo), desc=desc, unit="run")

    def _store(i: int, fn) -> None:
        try:
            rows[i] = fn()
        except Exception as exc:  # noqa: BLE001 - one failed case must not lose the sweep
            rows[i] = {"case": cases[i], "error": f"{type(exc).__name__}: {exc}"}
        if fh is not None:
            fh.write(json.dumps(rows[i], default=_jsonable) + "\n")
            fh.flush()
            os.fsync(fh.fileno())
        if bar is not None:
            bar.update(1)

    try:
        _execute(todo, cases, base, histories, workers, _store)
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
