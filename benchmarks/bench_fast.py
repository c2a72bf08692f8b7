"""FAST fidelity (issue 5): speed and agreement with the reference UVLM.

    python benchmarks/bench_fast.py speed [--k 4]    # steps/s per core, fast vs reference, same run
    python benchmarks/bench_fast.py compare [--quick] [--csv out.csv]
                                                     # summary() quantities vs simulate(fluid="uvlm")

Keep runs short on a shared machine: ``speed`` takes ~1 min, ``compare`` ~10 min (``--quick``: k = 4
only). Results are recorded in docs/fast.md.
"""

from __future__ import annotations

import argparse
import csv
import math
import sys
import time
from pathlib import Path

import numpy as np

import piezotail_env as pt
from piezotail_env.kinematics import HarmonicPitch
from piezotail_env.solvers.fast import FastCoupledSolver
from piezotail_env.solvers.reference import CoupledSolver

# the fast model's Python step-by-step twin (NaiveFastSolver) lives with the tests, not in the package
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
from naive import NaiveFastSolver  # noqa: E402

QUANTITIES = ("harvested_power_w", "voltage_amplitude_v", "tip_amplitude_ratio", "thrust_n", "input_power_w")


def _pitch(cfg, k, n_steps, amp_deg=8.0):
    f = cfg.frequency_hz(k)
    dt = pt.default_time_step(cfg, f)
    t = np.arange(n_steps + 1) * dt
    return f, dt, HarmonicPitch(math.radians(amp_deg), f, ramp_time_s=2.0 / f).evaluate(t)


def speed(k: float = 4.0, ref_steps: int = 100, fast_steps: int = 20000) -> dict:
    """Coupled steps per second on one core at steady wake occupancy (wake buffer full)."""
    cfg = pt.TailConfig()
    f, dt, (th, thd, thdd) = _pitch(cfg, k, fast_steps + ref_steps + 1)
    fs = FastCoupledSolver(cfg, 2e4, dt)
    fs.reset(thdd[0])
    cap = fs.ops.capacity
    fs.advance(th[1 : cap + 2], thd[1 : cap + 2], thdd[1 : cap + 2])  # fill the wake, JIT warm-up
    t0 = time.perf_counter()
    fs.advance(th[1 : fast_steps + 1], thd[1 : fast_steps + 1], thdd[1 : fast_steps + 1])
    fast_rate = fast_steps / (time.perf_counter() - t0)
    # the Python step-by-step twin on the same operators, its wake buffer full as well
    py = NaiveFastSolver(cfg, 2e4, dt, operators=fs.ops)
    py.reset(thdd[0])
    py.advance(th[1 : cap + 2], thd[1 : cap + 2], thdd[1 : cap + 2])
    t0 = time.perf_counter()
    for i in range(1, 201):
        py.step(th[i], thd[i], thdd[i])
    py_rate = 200 / (time.perf_counter() - t0)
    ref = CoupledSolver(cfg, 2e4, dt, fluid="uvlm")
    ref.reset(thdd[0])
    n_fill = cap + 2  # reference wake full too (its cost grows with the wake)
    ref.advance(th[1:n_fill], thd[1:n_fill], thdd[1:n_fill])
    t0 = time.perf_counter()
    for i in range(n_fill, n_fill + ref_steps):
        ref.step(th[i], thd[i], thdd[i])
    ref_rate = ref_steps / (time.perf_counter() - t0)
    return {"k": k, "dt": dt, "wake_rows": cap, "fast_kernel_steps_s": fast_rate,
            "fast_python_steps_s": py_rate, "reference_steps_s": ref_rate,
            "ratio_kernel_vs_reference": fast_rate / ref_rate}  # fmt: skip


def compare(
    ks=(2, 4, 6, 8, 11), rs=(1e3, 2e4, 1e6), cycles: int = 8, out=None, fidelity: str = "fast"
) -> list[dict]:
    """summary() of ``simulate(fidelity=...)`` against the reference, bare and unimorph tails at 8 deg
    (the issue-5 matrix); one row per case, written to ``out`` (CSV) as it goes."""
    rows = []
    for piezo in (False, True):
        for k in ks:
            for r in rs if piezo else rs[1:2]:
                cfg = pt.TailConfig(piezo=piezo)
                f = cfg.frequency_hz(k)
                times = {}
                res = {}
                for fid in ("reference", fidelity):
                    t0 = time.perf_counter()
                    run = pt.simulate(cfg, f, 8.0, r, cycles=cycles, fluid="uvlm", fidelity=fid)
                    res[fid] = run.summary()
                    times[fid] = time.perf_counter() - t0
                a, b = res["reference"], res[fidelity]
                row = {"piezo": piezo, "k": k, "R_ohm": r, "reference_time_s": times["reference"],
                       f"{fidelity}_time_s": times[fidelity]}  # fmt: skip
                for qn in QUANTITIES:
                    row[f"ref_{qn}"] = a[qn]
                    row[f"{fidelity}_{qn}"] = b[qn]
                    row[f"err_{qn}"] = (b[qn] - a[qn]) / abs(a[qn]) if a[qn] else float("nan")
                rows.append(row)
                print(" ".join(f"{key}={val:.4g}" if isinstance(val, float) else f"{key}={val}"
                               for key, val in row.items() if not key.startswith(("ref_", f"{fidelity}_"))),
                      flush=True)  # fmt: skip
                if out:
                    with open(out, "w", newline="") as fh:
                        w = csv.DictWriter(fh, fieldnames=list(rows[0]))
                        w.writeheader()
                        w.writerows(rows)
    return rows


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("what", choices=("speed", "compare"))
    p.add_argument("--quick", action="store_true")
    p.add_argument("--csv", default=None)
    p.add_argument("--k", type=float, default=4.0, help="reduced frequency of the speed run")
    a = p.parse_args(argv)
    if a.what == "speed":
        for key, val in speed(k=a.k).items():
            print(f"{key}: {val:.6g}")
    else:
        compare(ks=(4,) if a.quick else (2, 4, 6, 8, 11), out=a.csv)
    return 0


if __name__ == "__main__":
    sys.exit(main())
