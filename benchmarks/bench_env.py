"""Throughput of PiezoTail-v0 and of the coupled solver (run by hand; numbers go to docs/performance.md).

    python benchmarks/bench_env.py [--steps 20]

Reports, on one core: env steps per second (one flapping cycle per step) for each fidelity, and
coupled solver steps per second with the mean Newton iterations, at the default settings.
"""

from __future__ import annotations

import argparse
import math
import os
import time

os.environ.setdefault("NUMBA_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")

import piezotail_env as pt  # noqa: E402
from piezotail_env.env import FIDELITIES, PiezoTailEnv  # noqa: E402
from piezotail_env.kinematics import HarmonicPitch  # noqa: E402
from piezotail_env.solvers.reference import CoupledSolver  # noqa: E402


def bench_solver(f: float, cycles: int) -> tuple[float, float, int]:
    """Steps/s once the wake ring buffer is full (the steady cost), and mean Newton iterations."""
    cfg = pt.TailConfig()
    dt = pt.default_time_step(cfg, f)
    sol = CoupledSolver(cfg, 2e4, dt, fluid="uvlm")
    sol.reset()
    m = HarmonicPitch(math.radians(8.0), f, ramp_time_s=1.0 / f)
    warm = sol.uvlm.wake_capacity + 1  # fill the wake first
    n = int(round(cycles / (f * dt)))
    its = 0
    t0 = 0.0
    for i in range(1, warm + n + 1):
        if i == warm + 1:
            t0 = time.perf_counter()
        th, thd, thdd = (float(x) for x in m.evaluate(i * dt))
        rec = sol.step(th, thd, thdd)
        if i > warm:
            its += rec.newton_iterations
    wall = time.perf_counter() - t0
    return n / wall, its / n, sol.uvlm.wake_capacity


def bench_env(fidelity: str, steps: int, task: str = "tradeoff", warmup: int = 5) -> float:
    """Env steps per second with random commands, after ``warmup`` steps (JIT, operator build)."""
    env = PiezoTailEnv(fidelity=fidelity, task=task)
    env.reset(seed=0)
    env.action_space.seed(0)
    for _ in range(warmup):
        env.step(env.action_space.sample())
    t0 = time.perf_counter()
    for _ in range(steps):
        env.step(env.action_space.sample())
    return steps / (time.perf_counter() - t0)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--steps", type=int, default=10, help="reference env steps (default 10)")
    p.add_argument("--fast-steps", type=int, default=500, help="fast env steps per task (default 500)")
    p.add_argument("--skip-solver", action="store_true", help="only the env throughput")
    p.add_argument("--cycles", type=int, default=3, help="pitch cycles per solver benchmark (default 3)")
    args = p.parse_args()
    if not args.skip_solver:
        print("| pitch frequency (Hz) | solver steps/s (1 core) | mean Newton iterations | wake rows |")
        print("|---|---|---|---|")
        for f in (2.0, 6.7, 13.0):
            rate, its, rows = bench_solver(f, args.cycles)
            print(f"| {f:g} | {rate:.1f} | {its:.2f} | {rows} |")
        print()
    print("| fidelity | task | env steps/s (1 core, one cycle per step, random commands) |")
    print("|---|---|---|")
    for fid in FIDELITIES:
        for task in ("tradeoff", "thrust_tracking"):
            n = args.fast_steps if fid == "fast" else args.steps
            print(f"| {fid} | {task} | {bench_env(fid, n, task):.2f} |", flush=True)


if __name__ == "__main__":
    main()
