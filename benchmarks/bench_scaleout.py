"""Wall time of ``piezotail reproduce`` on 1 and 2 workers, and its serial fraction.

    python benchmarks/bench_scaleout.py --quick            # the reduced grid (about 1 minute serially)
    python benchmarks/bench_scaleout.py                    # the full one (about 15 minutes serially)
    python benchmarks/bench_scaleout.py --workers 2 --wakes prescribed,free   # both wakes, same run

Each run is ``piezotail reproduce --workers W`` in a fresh process pinned to the first W cores
(``os.sched_setaffinity``). While it runs, the CPU use of every other process on the machine is
sampled (psutil): the table reports it as "background" (in cores), because another user's work on
the same cores slows the parallel run more than the serial one. ``--wait-idle S`` waits (at most
``S`` seconds) for the background to stay below 0.2 cores for 10 s before each run.

Printed: per run the wall time, the speedup, ``reproduce.json``'s ``timings_s`` (the cluster's
start, the runs of the sweep and of fig. 4, the figures and files written in the client) and the
background; then the serial fraction two ways:

* Amdahl from the two wall times: ``f = (W T_W / T_1 - 1) / (W - 1)``;
* measured: the time of the 1-worker run during which no simulation runs (setup, figures, files)
  over its total. The difference between the two is what the parallel run adds: the cluster's start
  and the last runs of each sweep, when one worker waits for the other.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import psutil


def _background_cores(own: set[int]) -> float:
    """CPU use (cores) of the processes not in ``own``, over the last sampling interval."""
    total = 0.0
    for p in psutil.process_iter(["pid"]):
        if p.pid in own:
            continue
        try:
            total += p.cpu_percent(None) / 100.0
        except psutil.Error:
            pass
    return total


def _tree(pid: int) -> set[int]:
    try:
        root = psutil.Process(pid)
        return {pid, *(c.pid for c in root.children(recursive=True)), os.getpid()}
    except psutil.Error:
        return {pid, os.getpid()}


def _wait_idle(limit_s: float) -> float:
    """Wait until the other processes use < 0.2 cores for 10 s (at most ``limit_s``); the last sample."""
    deadline, quiet_since, load = time.time() + limit_s, None, 0.0
    _background_cores({os.getpid()})
    while time.time() < deadline:
        time.sleep(1.0)
        load = _background_cores({os.getpid()})
        quiet_since = (quiet_since or time.time()) if load < 0.2 else None
        if quiet_since is not None and time.time() - quiet_since >= 10.0:
            break
    return load


def run(workers: int, quick: bool, out: Path, wake: str = "prescribed") -> dict:
    """One ``piezotail reproduce`` on ``workers`` pinned cores; its timings and the background."""
    cores = sorted(os.sched_getaffinity(0))[:workers]
    argv = [sys.executable, "-m", "piezotail_env", "reproduce", "--out", str(out), "--workers", str(workers),
            "--wake", wake]  # fmt: skip
    if quick:
        argv.append("--quick")
    t0 = time.perf_counter()
    proc = subprocess.Popen(argv, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                            preexec_fn=lambda: os.sched_setaffinity(0, cores))  # fmt: skip
    samples = []
    _background_cores(_tree(proc.pid))
    while proc.poll() is None:
        time.sleep(0.5)
        samples.append(_background_cores(_tree(proc.pid)))
    wall = time.perf_counter() - t0
    if proc.returncode != 0:
        raise SystemExit(f"reproduce --workers {workers} failed with status {proc.returncode}")
    meta = json.loads((out / "reproduce.json").read_text())
    t = meta["timings_s"]
    runs = t["sweep_runs"] + t.get("fig04_runs", 0.0)
    background = sum(samples) / max(len(samples), 1)
    return {"workers": workers, "wake": wake, "runs": meta["runs"], "wall_s": wall, "timings_s": t,
            "outside_runs_s": t["total"] - runs, "background_cores": background}  # fmt: skip


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--quick", action="store_true", help="piezotail reproduce --quick (the reduced grid)")
    p.add_argument("--workers", default="1,2", help="worker counts, comma-separated (default 1,2)")
    p.add_argument("--wait-idle", type=float, default=0.0, metavar="S",
                   help="wait at most S seconds for a quiet machine before each run (default 0)")  # fmt: skip
    p.add_argument("--wakes", default="prescribed",
                   help="UVLM wakes of reproduce --wake, comma-separated: prescribed, free "
                   "(default prescribed)")  # fmt: skip
    p.add_argument("--json", type=Path, default=None, help="also write the results to this JSON file")
    p.add_argument("--keep", type=Path, default=None, metavar="DIR",
                   help="keep each reproduce's figures and CSVs under DIR/WAKE-wW (default: a temporary "
                   "directory, deleted)")  # fmt: skip
    args = p.parse_args()
    counts = [int(x) for x in args.workers.split(",")]
    wakes = args.wakes.split(",")
    bad = [w for w in wakes if w not in ("prescribed", "free")]
    if bad:
        p.error(f"--wakes takes prescribed and free, got {bad}")
    results = []
    with tempfile.TemporaryDirectory(prefix="bench-scaleout-") as scratch:
        tmp = scratch if args.keep is None else args.keep
        for wake in wakes:
            for w in counts:
                if args.wait_idle > 0:
                    _wait_idle(args.wait_idle)
                results.append(run(w, args.quick, Path(tmp) / f"{wake}-w{w}", wake))
                r = results[-1]
                timings = {k: round(v, 2) for k, v in r["timings_s"].items()}
                print(f"{wake} wake, workers {w}: {r['wall_s']:.1f} s, background "
                      f"{r['background_cores']:.2f} cores, timings {json.dumps(timings)}",
                      flush=True)  # fmt: skip
    print(
        "\n| wake | workers | wall (s) | speedup | cluster start (s) | sweep runs (s) | fig. 4 runs (s) | "
        "figures and files (s) | background (cores) |"
    )
    print("|---|---|---|---|---|---|---|---|---|")
    for r in results:
        t = r["timings_s"]
        t1 = next((q for q in results if q["workers"] == 1 and q["wake"] == r["wake"]), None)
        speedup = f"{t1['wall_s'] / r['wall_s']:.2f}" if t1 else "-"
        print(f"| {r['wake']} | {r['workers']} | {r['wall_s']:.1f} | {speedup} | "
              f"{t['cluster_start']:.1f} | {t['sweep_runs']:.1f} | {t.get('fig04_runs', 0.0):.1f} | "
              f"{t['figures_and_files']:.1f} | {r['background_cores']:.2f} |")  # fmt: skip
    for wake in wakes:
        t1 = next((q for q in results if q["workers"] == 1 and q["wake"] == wake), None)
        if t1 is None:
            continue
        frac = t1["outside_runs_s"] / t1["wall_s"]
        print(f"\n{wake} wake: measured serial fraction (1 worker, no run in progress): "
              f"{t1['outside_runs_s']:.1f} s of {t1['wall_s']:.1f} s = {frac:.3f}")  # fmt: skip
        for r in results:
            w = r["workers"]
            if w > 1 and r["wake"] == wake:
                f = (w * r["wall_s"] / t1["wall_s"] - 1) / (w - 1)
                print(f"Amdahl serial fraction from 1 and {w} workers: {f:.3f}")
    if args.json is not None:
        args.json.write_text(json.dumps(results, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
