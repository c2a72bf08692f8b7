"""Sweeps and the grid search on real Dask clusters (issue 16): a LocalCluster of 2 worker processes,
and a scheduler and 2 workers started as separate processes on 127.0.0.1 (``dask scheduler``,
``dask worker``). Results equal the in-process sweep's; a worker SIGKILLed mid-sweep is replaced and the
sweep still gives the same rows, each once; SIGINT mid-sweep (the CLI in a process group of its own,
as Ctrl-C sends it) exits 130 with the finished rows on disk and ``--resume`` completes the rest.

Cases are in vacuo (``fluid="none"``, about 0.5 s each) so that "mid-sweep" is real and the file stays
well under a minute.
"""

import csv
import functools
import json
import os
import shutil
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

distributed = pytest.importorskip("distributed")
psutil = pytest.importorskip("psutil")

from signals import popen_interactive  # noqa: E402

from agents import evaluate as ev  # noqa: E402
from agents.baselines import grid_search  # noqa: E402
from agents.cli_utils import parse_kv_pairs  # noqa: E402
from agents.envs import make_env  # noqa: E402
from piezotail_env import cluster  # noqa: E402
from piezotail_env.sweep import run_sweep  # noqa: E402

FREQUENCIES = (2.0, 2.5, 3.0, 3.5, 4.0)
CYCLES = 70  # about 0.5 s per case on one core
#: the cases `piezotail sweep --frequencies ... --cycles 70 --fluid none` builds
CASES = [{"frequency_hz": f, "load_resistance_ohm": 2e4, "pitch_amplitude_deg": 8.0, "cycles": CYCLES,
          "fluid": "none", "wake": "prescribed", "fidelity": "reference"} for f in FREQUENCIES]  # fmt: skip
#: a longer sweep for the Ctrl-C test: after its first row the rest takes several seconds, so that a
#: test process starved of CPU (a loaded machine) still interrupts it mid-sweep
SIGINT_FREQUENCIES = tuple(2.0 + 0.25 * i for i in range(10))
TINY_ENV = ["config.n_chordwise=4", "config.n_spanwise=4", "config.n_elements=4", "steps_per_cycle=16",
            "spin_up_cycles=0.5", "frequency_range_hz=(12.0,13.0)", "cycles_per_step=0.25"]  # fmt: skip
GRID = ((3.0, 10.0), (12.5,), (1e3, 3e4))


def canon(rows):
    """The rows' summaries as exact text (floats by repr, NaN included)."""
    return json.dumps([r.get("summary", r.get("error")) for r in rows], sort_keys=True)


def journal_rows(path: Path) -> int:
    return len(path.read_text().splitlines()) - 1 if path.exists() else 0


def group_gone(pgid: int, timeout: float = 20.0) -> bool:
    """No live (non-zombie) process left in the process group ``pgid``."""
    deadline = time.time() + timeout
    while time.time() < deadline:
        alive = []
        for p in psutil.process_iter(["status"]):
            try:
                if os.getpgid(p.pid) == pgid and p.info["status"] != psutil.STATUS_ZOMBIE:
                    alive.append(p.pid)
            except (ProcessLookupError, psutil.Error):
                pass
        if not alive:
            return True
        time.sleep(0.2)
    return False


def stop_group(proc: subprocess.Popen) -> None:
    for sig, wait in ((signal.SIGTERM, 15), (signal.SIGKILL, 10)):
        try:
            os.killpg(proc.pid, sig)
        except ProcessLookupError:
            return
        try:
            proc.wait(wait)
            if group_gone(proc.pid, 5.0):
                return
        except subprocess.TimeoutExpired:
            pass


@pytest.fixture(scope="module")
def reference():
    """The in-process sweep (one worker, no Dask)."""
    return run_sweep(CASES, workers=1, progress=False)


@pytest.fixture(scope="module")
def sigint_reference():
    """The in-process sweep of :data:`SIGINT_FREQUENCIES`."""
    return run_sweep([{**CASES[0], "frequency_hz": f} for f in SIGINT_FREQUENCIES], workers=1, progress=False)


@pytest.fixture(scope="module")
def local_cluster():
    """A LocalCluster of 2 worker processes (piezotail_env.cluster.local_client)."""
    with cluster.local_client(2) as client:
        yield client


@pytest.fixture(scope="module")
def external_cluster(tmp_path_factory):
    """`dask scheduler` and two `dask worker` processes on 127.0.0.1, each in a session of its own;
    yields the scheduler's address; stopped (and checked gone) afterwards."""
    folder = tmp_path_factory.mktemp("dask")
    dask = shutil.which("dask", path=str(Path(sys.executable).parent)) or shutil.which("dask")
    assert dask, "the dask command line (dask[distributed]) is not installed"
    env = {**os.environ, **cluster.WORKER_ENV}
    procs = []

    def start(*argv: str) -> None:
        log = (folder / f"{argv[0]}-{len(procs)}.log").open("w")
        procs.append(subprocess.Popen([dask, *argv], stdout=log, stderr=log, env=env, cwd=folder,
                                      start_new_session=True))  # fmt: skip

    sched_file = folder / "scheduler.json"
    try:
        start("scheduler", "--host", "127.0.0.1", "--port", "0", "--no-dashboard", "--scheduler-file",
              str(sched_file))  # fmt: skip
        deadline = time.time() + 60
        while not sched_file.exists() and time.time() < deadline:
            time.sleep(0.1)
        address = json.loads(sched_file.read_text())["address"]
        for i in range(2):
            start("worker", address, "--nthreads", "1", "--host", "127.0.0.1", "--no-dashboard", "--name",
                  f"w{i}")  # fmt: skip
        with distributed.Client(address, timeout=30) as client:
            client.wait_for_workers(2, timeout=60)
        yield address
    finally:
        for p in reversed(procs):
            stop_group(p)
        assert all(group_gone(p.pid) for p in procs), "a dask process outlived the test"


# ---------------------------------------------------------------------------- a LocalCluster
def test_local_cluster_sweep_equals_the_in_process_sweep(reference):
    """run_sweep(workers=2): its own LocalCluster of 2 processes, closed afterwards."""
    before = set(psutil.Process().children(recursive=True))
    rows = run_sweep(CASES, workers=2, progress=False)
    assert canon(rows) == canon(reference)
    assert [r["case"] for r in rows] == CASES
    time.sleep(0.5)
    left = [
        p
        for p in set(psutil.Process().children(recursive=True)) - before
        if p.is_running()
        and p.status() != psutil.STATUS_ZOMBIE
        and "resource_tracker" not in " ".join(p.cmdline())
    ]  # multiprocessing's, for the session
    assert not left, f"worker processes left running: {[p.cmdline() for p in left]}"


def _threads() -> dict:
    import numba

    return {"numba": numba.config.NUMBA_NUM_THREADS, **{k: os.environ.get(k) for k in cluster.WORKER_ENV}}


def test_local_workers_run_numba_and_blas_on_one_thread(local_cluster):
    """Set before the worker processes start (pre-spawn-environ), so numba read it at import."""
    for threads in local_cluster.run(_threads).values():
        assert threads == {"numba": 1, **cluster.WORKER_ENV}
    assert set(local_cluster.nthreads().values()) == {1}


def test_a_worker_killed_mid_sweep_is_replaced_and_the_rows_are_the_same(tmp_path, reference, local_cluster):
    client = local_cluster
    pids = client.run(os.getpid)
    journal = tmp_path / "s.partial.jsonl"
    killed: dict[str, int] = {}

    def kill_a_busy_worker() -> None:
        deadline = time.time() + 120
        while time.time() < deadline and journal_rows(journal) < len(CASES):
            if journal_rows(journal) >= 1:  # mid-sweep: a row is on disk, others in flight
                busy = [addr for addr, keys in client.processing().items() if keys and addr in pids]
                if busy:
                    killed["pid"], killed["done"] = pids[busy[0]], journal_rows(journal)
                    os.kill(pids[busy[0]], signal.SIGKILL)
                    return
            time.sleep(0.02)

    killer = threading.Thread(target=kill_a_busy_worker)
    killer.start()
    rows = run_sweep(CASES, client=client, progress=False, journal=journal)
    killer.join()
    assert killed and 1 <= killed["done"] < len(CASES), killed
    gone = (
        not psutil.pid_exists(killed["pid"]) or psutil.Process(killed["pid"]).status() == psutil.STATUS_ZOMBIE
    )
    assert gone
    assert canon(rows) == canon(reference)
    assert journal_rows(journal) == len(CASES)  # each case journalled once, the re-run one included
    client.wait_for_workers(2, timeout=60)  # the nanny started a new worker


def _same_rows(a, b, rtol=1e-12):
    """Grid rows equal: the commands and counts exactly, the scores to round-off. Another process
    (a Dask worker, its BLAS on one thread) sums the same coupled steps in another order; measured
    up to 3e-15 relative on a clean clone (the in-vacuo sweeps above are bitwise)."""
    assert len(a) == len(b)
    for ra, rb in zip(a, b, strict=True):
        assert ra.keys() == rb.keys()
        for k in ra:
            if isinstance(ra[k], float) and k not in (
                "pitch_amplitude_deg",
                "frequency_hz",
                "load_resistance_ohm",
            ):
                assert ra[k] == pytest.approx(rb[k], rel=rtol, abs=1e-300), k
            else:
                assert ra[k] == rb[k], k


def test_grid_search_on_the_cluster_equals_the_serial_one_and_resumes(tmp_path, local_cluster, monkeypatch):
    make = functools.partial(make_env, env_kwargs=parse_kv_pairs(TINY_ENV), max_episode_steps=8)
    serial = grid_search(make, *GRID, episodes=2, seed=7, max_steps=3)
    dist = grid_search(make, *GRID, episodes=2, seed=7, max_steps=3, client=local_cluster)
    _same_rows(dist.rows, serial.rows)
    assert dist.best.command == serial.best.command
    # a journal of the first two commands (as an interrupted search leaves it), then --resume
    journal = tmp_path / "grid.partial.jsonl"
    grid_search(make, GRID[0][:1], GRID[1], GRID[2], episodes=2, seed=7, max_steps=3, journal=journal)
    import agents.baselines as bl

    scored = []
    real = bl.score_command
    monkeypatch.setattr(bl, "score_command", lambda env, c, *a: scored.append(c) or real(env, c, *a))
    resumed = grid_search(make, *GRID, episodes=2, seed=7, max_steps=3, journal=journal, resume=True)
    assert scored == [(10.0, 12.5, 1e3), (10.0, 12.5, 3e4)]  # only the two not in the journal
    _same_rows(resumed.rows, serial.rows)
    with pytest.raises(ValueError, match="another grid search"):
        grid_search(make, *GRID, episodes=1, seed=7, max_steps=3, journal=journal, resume=True)


def test_evaluate_grid_search_on_a_scheduler(tmp_path, local_cluster):
    """`agents.evaluate --baseline constant --scheduler ADDRESS`: grid.csv equals the serial one's."""
    common = ["--baseline", "constant", "--env-kwargs", *TINY_ENV, "--max-episode-steps", "3", "--episodes",
              "1", "--grid-amplitudes", "3,10", "--grid-frequencies", "12.5", "--grid-resistances", "1e3,3e4",
              "--no-plots"]  # fmt: skip
    assert ev.main([*common, "--out", str(tmp_path / "a"), "--workers", "1"]) == 0
    address = local_cluster.scheduler.address
    assert ev.main([*common, "--out", str(tmp_path / "b"), "--scheduler", address]) == 0
    a, b = ((tmp_path / x / "grid.csv").read_text().splitlines() for x in "ab")
    assert len(a) == len(b) == 5 and a[0] == b[0]  # the header
    for ra, rb in zip(a[1:], b[1:], strict=True):  # every value equal to round-off (see _same_rows)
        np.testing.assert_allclose([float(x) for x in ra.split(",")], [float(x) for x in rb.split(",")],
                                   rtol=1e-12)  # fmt: skip
    assert not (tmp_path / "b" / ev.GRID_JOURNAL).exists()


def test_evaluate_grid_search_interrupted_then_resumed(tmp_path, monkeypatch, capsys):
    """Ctrl-C during `agents.evaluate --baseline constant`'s grid search: exit 130, the scored commands
    journalled; `--resume` scores only the rest and grid.csv equals an uninterrupted run's."""
    import agents.baselines as bl

    common = ["--baseline", "constant", "--env-kwargs", *TINY_ENV, "--max-episode-steps", "3", "--episodes",
              "1", "--grid-amplitudes", "3,10", "--grid-frequencies", "12.5", "--grid-resistances", "1e3,3e4",
              "--no-plots", "--workers", "1", "--out"]  # fmt: skip
    assert ev.main([*common, str(tmp_path / "full")]) == 0
    real, scored = bl.score_command, []

    def interrupted(env, command, *args):
        if len(scored) == 2:
            raise KeyboardInterrupt
        scored.append(command)
        return real(env, command, *args)

    monkeypatch.setattr(bl, "score_command", interrupted)
    assert ev.main([*common, str(tmp_path / "cut")]) == ev.EXIT_INTERRUPTED
    assert "--resume" in capsys.readouterr().err
    assert journal_rows(tmp_path / "cut" / ev.GRID_JOURNAL) == 2
    scored.clear()
    monkeypatch.setattr(bl, "score_command", lambda env, c, *a: scored.append(c) or real(env, c, *a))
    assert ev.main([*common, str(tmp_path / "cut"), "--resume"]) == 0
    assert len(scored) == 2 and not (tmp_path / "cut" / ev.GRID_JOURNAL).exists()
    assert (tmp_path / "cut" / "grid.csv").read_text() == (tmp_path / "full" / "grid.csv").read_text()
    with pytest.raises(SystemExit) as exc:  # --resume is for the grid search only
        ev.main(["--baseline", "random", "--resume", "--out", str(tmp_path / "r")])
    assert exc.value.code == 2 and "only for the grid search" in capsys.readouterr().err


# ---------------------------------------------------------------------------- dask scheduler + dask worker
def test_external_cluster_sweep_equals_the_in_process_sweep(external_cluster, reference):
    client = cluster.connect(external_cluster)
    try:
        assert len(client.nthreads()) == 2
        rows = run_sweep(CASES, client=client, progress=False)
    finally:
        client.close()
    assert canon(rows) == canon(reference)


@pytest.mark.parametrize("engine", ["local", "external"])
def test_sigint_mid_sweep_keeps_the_rows_and_resume_completes(tmp_path, engine, request, sigint_reference):
    """`piezotail sweep --workers 2` (its own LocalCluster, whose workers share the command's process
    group) and `--scheduler ADDRESS` (the external cluster)."""
    where = (
        ["--workers", "2"]
        if engine == "local"
        else ["--scheduler", request.getfixturevalue("external_cluster")]
    )
    out = tmp_path / "s.csv"
    journal = tmp_path / "s.csv.partial.jsonl"
    frequencies = ",".join(map(str, SIGINT_FREQUENCIES))
    argv = [sys.executable, "-m", "piezotail_env", "sweep", "--frequencies", frequencies,
            "--cycles", str(CYCLES), "--fluid", "none", *where, "--out", str(out)]  # fmt: skip
    proc = popen_interactive(argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                             start_new_session=True)  # fmt: skip
    deadline = time.time() + 120
    while time.time() < deadline and journal_rows(journal) < 1 and proc.poll() is None:
        time.sleep(0.02)
    os.killpg(proc.pid, signal.SIGINT)  # as Ctrl-C: to the command's whole process group
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 130 and "Traceback" not in err and "--resume" in err, err
    done = journal_rows(journal)
    assert 1 <= done < len(SIGINT_FREQUENCIES) and not out.exists()
    assert group_gone(proc.pid)  # no worker process left behind
    res = subprocess.run([*argv, "--resume"], capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stderr
    assert not journal.exists()
    with out.open() as fh:
        table = list(csv.DictReader(fh))
    assert [float(r["frequency_hz"]) for r in table] == list(SIGINT_FREQUENCIES)
    for row, ref in zip(table, sigint_reference, strict=True):
        assert float(row["harvested_power_w"]) == ref["summary"]["harvested_power_w"]
        assert float(row["voltage_rms_v"]) == ref["summary"]["voltage_rms_v"]


# ---------------------------------------------------------------------------- without Dask, and bad input
def test_without_dask_one_worker_runs_and_more_say_which_extra(monkeypatch, capsys, tmp_path):
    from piezotail_env.cli import main

    monkeypatch.setitem(sys.modules, "distributed", None)  # `import distributed` fails
    monkeypatch.setattr(cluster, "distributed_available", lambda: False)
    rows = run_sweep(CASES[:2], workers=1, progress=False)
    assert all("summary" in r for r in rows)
    with pytest.raises(cluster.MissingExtraError, match=r"pip install 'piezotail\[cluster\]'"):
        run_sweep(CASES[:2], workers=2, progress=False)
    assert main(["sweep", "--frequencies", "3", "--cycles", "2", "--workers", "2", "--fluid", "none",
                 "--out", str(tmp_path / "s.csv")]) == 2  # fmt: skip
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and "--workers 2" in err and "piezotail[cluster]" in err


@pytest.mark.parametrize(
    ("argv", "words"),
    [
        (["--workers", "2", "--scheduler", "tcp://127.0.0.1:1"], ["not allowed with argument"]),
        (["--scheduler", "tcp://127.0.0.1:1"], ["--scheduler: cannot reach a Dask scheduler", "127.0.0.1:1"]),
    ],
)
def test_cli_engine_options_are_checked_first(tmp_path, argv, words):
    p = subprocess.run([sys.executable, "-m", "piezotail_env", "sweep", "--frequencies", "3", "--cycles", "2",
                        "--fluid", "none", "--out", str(tmp_path / "s.csv"), *argv],
                       capture_output=True, text=True, timeout=120)  # fmt: skip
    assert p.returncode == 2 and "Traceback" not in p.stderr, p.stderr
    for w in words:
        assert w in p.stderr
    assert not (tmp_path / "s.csv").exists()


def test_retries_and_workers_are_range_checked():
    with pytest.raises(ValueError, match=r"retries must be an integer in \[0, 100\], got -1"):
        run_sweep(CASES[:1], progress=False, retries=-1)
    with pytest.raises(ValueError, match="workers must be an integer >= 1, got 0"):
        run_sweep(CASES[:1], workers=0, progress=False)
