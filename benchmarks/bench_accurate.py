"""The accurate fidelity against the reference, and its speed (docs/accurate.md).

``python benchmarks/bench_accurate.py accuracy --out acc.csv [--grid a|b|all] [--workers 2]``
    runs the reference (prescribed wake, its default dt; 8 cycles, 2 ramp, last 2 averaged) and the
    accurate fidelity at the reference's dt and at the environment's step
    (:func:`piezotail_env.steps_per_cycle`: 48 per cycle up to k = 7, in proportion to k above it;
    ``--env-steps`` sets the 48, ``--knee`` the 7) over
    (a) the agreement matrix (bare and unimorph, k in {2, 4, 6, 8, 11}, R in {1e3, 2e4, 1e6} Ohm,
    8 deg) and (b) the environment's action range (theta0 in {2, 5, 8, 12} deg x f in {3, 6, 9, 13}
    Hz at R_opt(f), plus 12 deg at R in {1e2, 1e6, 1e8} Ohm at 6 and 13 Hz); writes the errors
    (percent) per case and prints the worst case per quantity.
``python benchmarks/bench_accurate.py speed [--k K]``
    coupled solver steps per second per core at k (default 4 and 11) for the accurate fidelity,
    the medium fidelity, the reference and the linear model, in the same run, wake buffer full;
    and env steps per second per core on the accurate and the linear fidelity, both tasks, one
    cycle per step.
"""

from __future__ import annotations

import argparse
import csv
import math
import time

import numpy as np

import piezotail_env as pt
from piezotail_env.kinematics import HarmonicPitch
from piezotail_env.simulate import ENV_STEP_KNEE_REDUCED_FREQUENCY, ENV_STEPS_PER_CYCLE
from piezotail_env.solvers import make_solver
from piezotail_env.sweep import run_sweep
from piezotail_env.tasks import TASKS

QUANTITIES = ("harvested_power_w", "voltage_amplitude_v", "tip_amplitude_ratio", "thrust_n", "input_power_w")
TOLERANCE = {"harvested_power_w": 5.0, "voltage_amplitude_v": 5.0, "tip_amplitude_ratio": 5.0,
             "thrust_n": 10.0, "input_power_w": 10.0}  # fmt: skip


def grid(which: str) -> list[dict]:
    """The cases (simulate keywords + TailConfig fields) of grid a, b or both."""
    cases = []
    if which in ("a", "all"):
        for piezo in (False, True):
            cfg = pt.TailConfig(piezo=piezo)
            for k in (2.0, 4.0, 6.0, 8.0, 11.0):
                for r in (1e3, 2e4, 1e6) if piezo else (2e4,):
                    cases.append({"grid": "a", "piezo": piezo, "frequency_hz": cfg.frequency_hz(k),
                                  "pitch_amplitude_deg": 8.0, "load_resistance_ohm": r})  # fmt: skip
    if which in ("b", "all"):
        cfg = pt.TailConfig()
        for amp in (2.0, 5.0, 8.0, 12.0):
            for f in (3.0, 6.0, 9.0, 13.0):
                cases.append({"grid": "b", "piezo": True, "frequency_hz": f, "pitch_amplitude_deg": amp,
                              "load_resistance_ohm": cfg.optimal_resistance_ohm(f)})  # fmt: skip
        for f in (6.0, 13.0):
            for r in (1e2, 1e6, 1e8):
                cases.append({"grid": "b", "piezo": True, "frequency_hz": f, "pitch_amplitude_deg": 12.0,
                              "load_resistance_ohm": r})  # fmt: skip
    return cases


def accuracy(
    which: str,
    out: str,
    workers: int,
    env_steps: int = ENV_STEPS_PER_CYCLE,
    knee: float = ENV_STEP_KNEE_REDUCED_FREQUENCY,
    reference_wake: str = "prescribed",
    journal: str | None = None,
) -> None:
    base = grid(which)
    runs = []
    for c in base:
        common = {k: v for k, v in c.items() if k != "grid"}
        common.update(cycles=8, average_cycles=2, ramp_cycles=2.0, fluid="uvlm")
        runs.append({**common, "fidelity": "reference", "wake": reference_wake})
        runs.append({**common, "fidelity": "accurate"})
        n = pt.steps_per_cycle(pt.TailConfig(piezo=c["piezo"]), c["frequency_hz"], env_steps, knee)
        runs.append({**common, "fidelity": "accurate", "dt": 1.0 / (c["frequency_hz"] * n)})
    t0 = time.perf_counter()
    rows = run_sweep(
        runs, workers=workers, desc="accurate vs reference", journal=journal, resume=journal is not None
    )
    wall = time.perf_counter() - t0
    names = ["grid", "piezo", "frequency_hz", "pitch_amplitude_deg", "load_resistance_ohm"]
    table = []
    for i, c in enumerate(base):
        ref, acc, env = rows[3 * i : 3 * i + 3]
        rec = {n: c[n] for n in names}
        for label, row in (("ref_dt", acc), ("env_dt", env)):
            for q in QUANTITIES:
                if "error" in row or "error" in ref:
                    rec[f"{q}_err_pct_{label}"] = math.nan
                    continue
                a, b = row["summary"][q], ref["summary"][q]
                rec[f"{q}_err_pct_{label}"] = 100.0 * (a - b) / abs(b) if b != 0.0 else 0.0
        for q in QUANTITIES:
            rec[f"{q}_reference"] = ref["summary"][q] if "summary" in ref else math.nan
        rec["wall_s_reference"] = ref.get("wall_s", math.nan)
        rec["wall_s_accurate"] = acc.get("wall_s", math.nan)
        table.append(rec)
    with open(out, "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(table[0]))
        w.writeheader()
        w.writerows(table)
    print(f"wrote {out} ({len(table)} cases, {wall:.0f} s)")
    for label in ("ref_dt", "env_dt"):
        for q in QUANTITIES:
            errs = [r[f"{q}_err_pct_{label}"] for r in table]
            j = int(np.nanargmax(np.abs(errs)))
            worst = table[j]
            ok = "ok" if abs(errs[j]) <= TOLERANCE[q] else "OVER"
            tail = "unimorph" if worst["piezo"] else "bare"
            print(f"{label:6s} {q:22s} worst {errs[j]:+7.2f} % ({ok}, tolerance {TOLERANCE[q]:g} %) at "
                  f"{tail} f={worst['frequency_hz']:.3g} Hz theta0={worst['pitch_amplitude_deg']:g} "
                  f"R={worst['load_resistance_ohm']:.3g}")  # fmt: skip


def _steps_per_s(fidelity: str, k: float, n_steps: int) -> tuple[float, float]:
    cfg = pt.TailConfig()
    f = cfg.frequency_hz(k)
    dt = pt.default_time_step(cfg, f)
    s = make_solver(fidelity, cfg, dt, 2e4)
    cap = int(math.ceil(3.0 * cfg.chord_m / (cfg.freestream_speed_m_s * dt)))
    n_fill = cap + 10
    t = np.arange(n_fill + n_steps + 1) * dt
    th, thd, thdd = HarmonicPitch(math.radians(8.0), f, ramp_time_s=2.0 / f).evaluate(t)
    s.reset(thdd[0])
    s.advance(th[1 : n_fill + 1], thd[1 : n_fill + 1], thdd[1 : n_fill + 1])  # wake buffer full
    t0 = time.perf_counter()
    tr = s.advance(th[n_fill + 1 :], thd[n_fill + 1 :], thdd[n_fill + 1 :])
    return n_steps / (time.perf_counter() - t0), float(np.mean(tr.newton_iterations))


def _env_steps_per_s(task: str, n_steps: int, seed: int = 0, fidelity: str = "accurate") -> float:
    import gymnasium as gym

    env = gym.make("PiezoTail-v0", task=task, fidelity=fidelity)
    rng = np.random.default_rng(seed)
    env.reset(seed=seed)
    for _ in range(3):
        env.step(rng.uniform(-1, 1, 3).astype(np.float32))
    t0 = time.perf_counter()
    for _ in range(n_steps):
        _, _, term, trunc, _ = env.step(rng.uniform(-1, 1, 3).astype(np.float32))
        if term or trunc:
            env.reset()
    return n_steps / (time.perf_counter() - t0)


def speed(ks: list[float], env_steps: int) -> None:
    for k in ks:
        for fid, n in (("accurate", 400), ("medium", 150), ("reference", 40), ("fast", 5000)):
            rate, iters = _steps_per_s(fid, k, n)
            print(f"k = {k:g}: {fid:9s} {rate:10.0f} coupled steps/s ({iters:.2f} load evaluations per step)")
    for fid in ("accurate", "fast"):
        for task in TASKS:
            rate = _env_steps_per_s(task, env_steps * (10 if fid == "fast" else 1), fidelity=fid)
            print(f"env, fidelity={fid!r}, task={task}: {rate:.1f} env steps/s")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = ap.add_subparsers(dest="cmd", required=True)
    a = sub.add_parser("accuracy", help="the accurate fidelity against the reference over grids a and b")
    a.add_argument("--grid", choices=("a", "b", "all"), default="all", help="which grid (default all)")
    a.add_argument("--out", default="bench_accurate.csv", help="CSV of the errors (default %(default)s)")
    a.add_argument("--workers", type=int, default=2, help="parallel runs (default 2)")
    a.add_argument(
        "--env-steps",
        type=int,
        default=ENV_STEPS_PER_CYCLE,
        help="fewest steps per cycle of the environment's step (default %(default)s)",
    )
    a.add_argument(
        "--knee",
        type=float,
        default=ENV_STEP_KNEE_REDUCED_FREQUENCY,
        help="reduced frequency above which the environment's steps per cycle grow with k "
        "(default %(default)s)",
    )
    a.add_argument(
        "--reference-wake",
        choices=("prescribed", "free"),
        default="prescribed",
        help="the reference's wake model (default %(default)s; free: the same grid as information)",
    )
    a.add_argument(
        "--journal", default=None, help="JSON-lines journal of the finished runs; an existing one is resumed"
    )
    s = sub.add_parser("speed", help="steps per second: coupled solvers and the env")
    s.add_argument(
        "--k", type=float, action="append", help="reduced frequency (repeatable; default 4 and 11)"
    )
    s.add_argument("--env-steps", type=int, default=30, help="timed env steps per task (default 30)")
    args = ap.parse_args()
    if args.cmd == "accuracy":
        accuracy(
            args.grid, args.out, args.workers, args.env_steps, args.knee, args.reference_wake, args.journal
        )
    else:
        speed(args.k or [4.0, 11.0], args.env_steps)


if __name__ == "__main__":
    main()
