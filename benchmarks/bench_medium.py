"""MEDIUM fidelity (docs/medium.md): agreement with the reference, convergence, speed.

    python benchmarks/bench_medium.py compare [--csv out.csv]   # the issue-5 matrix at 8 deg
    python benchmarks/bench_medium.py convergence [--csv out.csv] # coarsening and tolerance study
    python benchmarks/bench_medium.py speed [--k 6]              # steps/s, medium vs reference

``compare`` runs simulate(fidelity="reference") and simulate(fidelity="medium") for the bare and
unimorph tails, k in {2, 4, 6, 8, 11}, R in {1e3, 2e4, 1e6} Ohm, 8 cycles (2 ramp, last 2 averaged):
about 10 minutes on one core. Results are recorded in docs/medium.md.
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
from piezotail_env.solvers import make_solver
from piezotail_env.solvers.medium import DEFAULT_FAR_WAKE_COARSENING
from piezotail_env.solvers.reference import CoupledSolver


def _write(rows, out):
    if out and rows:
        with open(out, "w", newline="") as fh:
            w = csv.DictWriter(fh, fieldnames=list(rows[0]))
            w.writeheader()
            w.writerows(rows)


def _print(row):
    print(" ".join(f"{k}={v:.4g}" if isinstance(v, float) else f"{k}={v}" for k, v in row.items()),
          flush=True)  # fmt: skip


def compare(out=None) -> list[dict]:
    """The issue-5 matrix, medium vs reference (the loop of bench_fast.compare)."""
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    from bench_fast import compare as compare_fidelity

    return compare_fidelity(out=out, fidelity="medium")


def _run(
    cfg, k, r, tolerance, coarsening, cycles=8, amp_deg=8.0, steps_per_period=None, jacobian_interval=1
) -> dict:
    """Same kinematics and averaging as simulate(): 2-cycle ramp, the last 2 cycles averaged."""
    f = cfg.frequency_hz(k)
    dt = pt.default_time_step(cfg, f) if steps_per_period is None else 1.0 / (f * steps_per_period)
    n = int(math.ceil(cycles / f / dt - 1e-9))
    motion = HarmonicPitch(math.radians(amp_deg), f, ramp_time_s=2.0 / f)
    th, thd, thdd = motion.evaluate(np.arange(n + 1) * dt)
    s = CoupledSolver(cfg.replace(newton_tolerance=tolerance), r, dt, fluid="uvlm",
                      uvlm_options={"far_wake_coarsening": coarsening})  # fmt: skip
    s.jacobian_interval = jacobian_interval
    s.reset(thdd[0])
    hist = np.zeros((n, 5))
    t0 = time.perf_counter()
    for i in range(1, n + 1):
        rec = s.step(th[i], thd[i], thdd[i])
        hist[i - 1] = (rec.state.voltage, rec.thrust_n, rec.input_power_w,
                       rec.state.q[-2] if rec.state.q.size else 0.0, rec.newton_iterations)  # fmt: skip
    elapsed = time.perf_counter() - t0
    last = hist[-int(round(2 / f / dt)) :]
    uv = s.uvlm
    n_groups = len(uv.wake_influence.groups(uv.wake.count)) - 1 if coarsening else uv.wake.count
    return {"voltage_amplitude_v": 0.5 * np.ptp(last[:, 0]), "thrust_n": last[:, 1].mean(),
            "input_power_w": last[:, 2].mean(), "tip_amplitude_m": 0.5 * np.ptp(last[:, 3]),
            "solves_per_step": hist[:, 4].mean(), "steps_per_s": n / elapsed,
            "wake_groups": n_groups}  # fmt: skip


# (piezo, k, theta0 deg, steps per period or None = simulate's default)
CASES = ((True, 6.0, 8.0, None), (True, 11.0, 8.0, None), (False, 4.0, 8.0, None), (True, 8.6, 12.0, 48))


def convergence(cases=CASES, out=None) -> list[dict]:
    """Each case: the reference (Newton to 1e-8, exact wake), then looser tolerances and coarsenings."""
    rows = []
    # (Newton tolerance, coarsening, Jacobian interval); the medium default is (1e-5, 0.1, 8)
    settings = ((1e-8, 0.0, 1), (1e-5, 0.0, 1), (1e-4, 0.0, 1), (1e-5, 0.05, 1), (1e-5, 0.1, 1),
                (1e-5, 0.2, 1), (1e-5, 0.3, 1), (1e-5, 0.1, 8))  # fmt: skip
    for piezo, k, amp, spp in cases:
        cfg = pt.TailConfig(piezo=piezo)
        base = None
        for tol, alpha, jac in settings:
            res = _run(cfg, k, 2e4, tol, alpha, amp_deg=amp, steps_per_period=spp, jacobian_interval=jac)
            base = base or res
            row = {"piezo": piezo, "k": k, "theta0_deg": amp, "steps_per_period": spp or 0,
                   "newton_tolerance": tol, "coarsening": alpha, "jacobian_interval": jac,
                   "wake_groups": res["wake_groups"],
                   "solves_per_step": res["solves_per_step"], "steps_per_s": res["steps_per_s"]}  # fmt: skip
            for qn in ("voltage_amplitude_v", "thrust_n", "input_power_w", "tip_amplitude_m"):
                row[f"err_{qn}"] = (res[qn] - base[qn]) / abs(base[qn]) if base[qn] else float("nan")
            rows.append(row)
            _print(row)
            _write(rows, out)
    return rows


def speed(k: float = 6.0, steps: int = 200) -> dict:
    """Steps/s on one core with the wake buffer full, medium and reference in the same run."""
    cfg = pt.TailConfig()
    f = cfg.frequency_hz(k)
    dt = pt.default_time_step(cfg, f)
    out = {"k": k, "dt_s": dt}
    for name in ("medium", "reference"):
        solver = make_solver(name, cfg, dt, 2e4, fluid="uvlm")
        cap = solver.uvlm.wake_capacity
        n = cap + 2 + steps
        motion = HarmonicPitch(math.radians(8.0), f, ramp_time_s=2.0 / f)
        th, thd, thdd = motion.evaluate(np.arange(n + 1) * dt)
        solver.reset(thdd[0])
        solver.advance(th[1 : cap + 2], thd[1 : cap + 2], thdd[1 : cap + 2])  # fill the wake
        t0 = time.perf_counter()
        for i in range(cap + 2, n + 1):
            solver.step(th[i], thd[i], thdd[i])
        out[f"{name}_steps_s"] = (n - cap - 1) / (time.perf_counter() - t0)
        out["wake_rows"] = cap
    out["ratio"] = out["medium_steps_s"] / out["reference_steps_s"]
    out["coarsening"] = DEFAULT_FAR_WAKE_COARSENING
    return out


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("what", choices=("compare", "convergence", "speed"))
    p.add_argument("--csv", default=None, help="write the rows to this CSV file")
    p.add_argument("--k", type=float, default=6.0, help="reduced frequency of the speed run")
    a = p.parse_args(argv)
    if a.what == "speed":
        for key, val in speed(k=a.k).items():
            print(f"{key}: {val:.6g}" if isinstance(val, float) else f"{key}: {val}")
    elif a.what == "convergence":
        convergence(out=a.csv)
    else:
        compare(out=a.csv)
    return 0


if __name__ == "__main__":
    sys.exit(main())
