"""Dask distributed as the parallel engine of sweeps, ``reproduce`` and the grid search.

One worker runs the tasks in this process, in order, and imports nothing from Dask (the base
install has no Dask). More workers start a :class:`distributed.LocalCluster` of that many worker
processes on this machine, one thread each; an existing cluster is reached with a
:class:`distributed.Client` (``client=`` in the API, ``--scheduler ADDRESS`` on the command lines;
docs/cluster.md). Dask comes with the ``cluster`` extra: ``pip install 'piezotail[cluster]'``.

Every task is a pure function of its arguments (the configuration, the case or command, the
settings), so Dask may run it again: on another worker when its worker dies (the scheduler does that
by itself), and ``retries`` more times when it raises an error that another try may cure (a full
disk, a numba cache written by two workers at once). Errors that another try cannot cure (a bad
argument, a solver failure) are returned by the task as results, not raised. The results are handed
over as they finish (:func:`run_tasks`), so the caller journals each one at once and an interrupt,
a killed worker or a crash loses at most the tasks in flight.

Worker processes run numba, OpenBLAS, MKL and OpenMP with one thread (:data:`WORKER_ENV`): a local
cluster sets these variables before it starts its processes (Dask's ``distributed.nanny.
pre-spawn-environ``, so they are read at import); for ``dask worker`` on other machines docs/cluster.md
gives the same settings on its command line.
"""

from __future__ import annotations

import contextlib
import functools
import importlib.util
import json
import logging
import math
import numbers
import signal
import socket
import threading
import uuid
from collections.abc import Callable, Iterator, Mapping, Sequence
from pathlib import Path
from typing import Any

__all__ = [
    "DEFAULT_RETRIES",
    "EXTRA_HINT",
    "MAX_RETRIES",
    "WORKER_ENV",
    "MissingExtraError",
    "check_retries",
    "connect",
    "distributed_available",
    "engine",
    "local_client",
    "require_distributed",
    "resolve_workers",
    "run_tasks",
]

#: How to install what this module needs.
EXTRA_HINT = "pip install 'piezotail[cluster]'"
#: Environment of every worker process of a local cluster: one thread for numba and the BLAS / OpenMP
#: pools (the workers are the parallelism; more threads only oversubscribe the cores).
WORKER_ENV = {"NUMBA_NUM_THREADS": "1", "OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1",
              "MKL_NUM_THREADS": "1"}  # fmt: skip
#: Further tries of a task that raised an error another try may cure (see the module docstring).
DEFAULT_RETRIES = 2
MAX_RETRIES = 100
#: Seconds to wait for a scheduler to answer.
CONNECT_TIMEOUT_S = 10.0


class MissingExtraError(ImportError):
    """Dask distributed is needed (more than one worker, or a scheduler) but not installed."""


def distributed_available() -> bool:
    """Whether Dask distributed can be imported (the ``cluster`` extra is installed)."""
    return importlib.util.find_spec("distributed") is not None


def require_distributed(what: str = "more than one worker") -> Any:
    """The ``distributed`` module; :class:`MissingExtraError` naming the extra when it is missing.

    :param what: what needs it (for the message), e.g. ``"--workers 4"``.
    """
    try:
        import distributed
    except ImportError as exc:
        raise MissingExtraError(
            f"{what} needs Dask distributed, which is not installed: {EXTRA_HINT} (or run with one worker)"
        ) from exc
    return distributed


def check_retries(retries: int) -> int:
    """``retries`` as an int in [0, :data:`MAX_RETRIES`]; ValueError naming it otherwise."""
    if isinstance(retries, bool) or not isinstance(retries, int) or not 0 <= retries <= MAX_RETRIES:
        raise ValueError(f"retries must be an integer in [0, {MAX_RETRIES}], got {retries!r}")
    return retries


def connect(address: str, timeout: float = CONNECT_TIMEOUT_S) -> Any:
    """A :class:`distributed.Client` of a running scheduler.

    :param address: ``tcp://host:port`` (``host:port`` also works), or the JSON file that
        ``dask scheduler --scheduler-file FILE`` writes (a name ending in ``.json``).
    :param timeout: seconds to wait for the scheduler (s).
    :raises MissingExtraError: without Dask.
    :raises ValueError: naming the address when no scheduler answers there (at once when nothing
        listens on its port).
    """
    distributed = require_distributed("a scheduler address")
    if not isinstance(address, str) or not address.strip():
        raise ValueError(
            f"the scheduler address must be tcp://HOST:PORT or a scheduler file, got {address!r}"
        )
    target = address
    if address.endswith(".json"):
        try:
            target = json.loads(Path(address).read_text())["address"]
        except (OSError, ValueError, KeyError, TypeError) as exc:
            raise ValueError(f"cannot read the scheduler address from {address!r} "
                             f"({type(exc).__name__}: {exc}); 'dask scheduler --scheduler-file FILE' writes "
                             "it") from None  # fmt: skip
    _probe(target, address, timeout)
    try:
        return distributed.Client(target, timeout=timeout)
    except (OSError, TimeoutError, ValueError) as exc:
        raise ValueError(
            _unreachable(address, timeout, " ".join(str(exc).split()) or type(exc).__name__)
        ) from None


def _unreachable(address: str, timeout: float, detail: str) -> str:
    return (f"cannot reach a Dask scheduler at {address!r} within {timeout:g} s ({detail}); start one with "
            "'dask scheduler' and give its tcp://HOST:PORT address or its --scheduler-file")  # fmt: skip


def _probe(target: str, address: str, timeout: float) -> None:
    """Fail at once (not after ``timeout``) when nothing listens on a tcp address's port."""
    from distributed.comm import parse_address
    from distributed.comm.addressing import parse_host_port

    try:
        scheme, loc = parse_address(target)
        if scheme != "tcp":
            return
        host, port = parse_host_port(loc)
    except (ValueError, TypeError) as exc:
        raise ValueError(f"the scheduler address must be tcp://HOST:PORT or a scheduler file, got "
                         f"{address!r} ({exc})") from None  # fmt: skip
    try:
        socket.create_connection((host, port), timeout=timeout).close()
    except OSError as exc:
        raise ValueError(_unreachable(address, timeout, exc.strerror or type(exc).__name__)) from None


def dask_setup(worker: Any = None) -> None:  # pragma: no cover - runs in the worker processes
    """Dask's preload hook, run in each worker process of a local cluster as it starts (before it
    takes a task): ignore SIGINT, so that Ctrl-C (sent to the whole process group) reaches the
    client alone, which then closes the cluster, instead of killing every worker with a traceback."""
    if threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGINT, signal.SIG_IGN)


@contextlib.contextmanager
def local_client(workers: int) -> Iterator[Any]:
    """A client of a new :class:`distributed.LocalCluster` of ``workers`` processes (one thread each,
    :data:`WORKER_ENV`), closed with its processes on exit (an interrupt included).

    :param workers: worker processes (>= 1).
    """
    distributed = require_distributed(f"{workers} workers")
    import dask

    environ = {**dask.config.get("distributed.nanny.pre-spawn-environ", default={}), **WORKER_ENV}
    with dask.config.set({"distributed.nanny.pre-spawn-environ": environ}):
        cluster = distributed.LocalCluster(
            n_workers=workers, threads_per_worker=1, processes=True, host="127.0.0.1",
            dashboard_address=None, silence_logs=logging.CRITICAL, preload=[__name__],
        )  # fmt: skip
    try:
        client = distributed.Client(cluster)
        try:
            yield client
        finally:
            client.close()
    finally:
        cluster.close()


@contextlib.contextmanager
def engine(workers: int, client: Any = None) -> Iterator[Any]:
    """The client that runs the tasks: ``client`` itself (left open), a new local cluster's when
    ``workers > 1``, or None (run in this process, in order) for one worker.

    :param workers: worker processes of a local cluster (ignored with ``client``).
    :param client: a :class:`distributed.Client` of an existing cluster, or None.
    """
    if client is not None:
        yield client
    elif workers > 1:
        with local_client(workers) as c:
            yield c
    else:
        yield None


def run_tasks(
    client: Any,
    fn: Callable[..., Any],
    tasks: Mapping[int, Sequence[Any]],
    store: Callable[[int, Callable[[], Any]], None],
    retries: int = DEFAULT_RETRIES,
    name: str = "task",
) -> None:
    """Run ``fn(*tasks[i])`` for every ``i`` and hand each result to ``store(i, get)`` as it finishes
    (``get()`` returns the result or raises the task's error).

    With ``client`` None they run here, in order; else they are submitted to the cluster at once
    (``retries`` further tries of a task that raised) and stored in the order they finish. On any
    exit before the end (an interrupt, an error in ``store``) the tasks not finished are cancelled.

    :param client: a :class:`distributed.Client`, or None.
    :param fn: a module-level function (pickled by reference; the workers must import its module).
    :param tasks: the arguments of each task, by index.
    :param store: called once per task, in this process.
    :param retries: further tries of a task that raised.
    :param name: the prefix of the task keys (shown on the Dask dashboard).
    """
    check_retries(retries)
    if client is None:
        for i, args in tasks.items():
            store(i, functools.partial(fn, *args))
        return
    from distributed import as_completed

    run = uuid.uuid4().hex[:12]
    futures = {client.submit(fn, *args, key=f"{name}-{i}-{run}", retries=retries, pure=False): i
               for i, args in tasks.items()}  # fmt: skip
    try:
        for future in as_completed(futures):
            store(futures[future], future.result)
    finally:
        left = [f for f in futures if not f.done()]
        if left:
            with contextlib.suppress(Exception):  # the client may be closing already
                client.cancel(left, force=True)


def resolve_workers(workers: int | None, available: int) -> tuple[int, str]:
    """The worker count to use and a warning (empty when none): ``workers`` itself, else all
    ``available`` cores, or 1 when that needs Dask and it is missing.

    :raises ValueError: for a count that is not an integer >= 1.
    """
    if workers is None:
        if available > 1 and not distributed_available():
            return 1, f"Dask is not installed ({EXTRA_HINT}): running on 1 worker, not the {available} cores"
        return max(1, available), ""
    if isinstance(workers, bool) or not isinstance(workers, numbers.Real) or not math.isfinite(workers) \
            or int(workers) != workers or workers < 1:  # fmt: skip
        raise ValueError(f"workers must be an integer >= 1, got {workers!r}")
    return int(workers), ""
