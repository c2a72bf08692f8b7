"""Free-wake convection cost: the all-pairs velocity against its cost-saving evaluations.

One full 3-chord wake of the paper's lattice at k = 6 (simulate's default step, 96 per period, 550
rows) is built once; then the velocity at the shed line and the wake lines
(:meth:`FreeWake.velocity`, the part of a free-wake step that grows with the square of the wake) is
timed for each evaluation:

* all pairs: every wake vertex, float64;
* span symmetry: the y <= 0 half, mirrored (exact);
* + float32 far wake (round-off, 1e-5 of the largest);
* + a frozen far wake beyond ``--free-length`` chords (``FreeWake(free_rows=...)``; the free
  lines exact, the frozen ones move with U_inf; its effect on the loads is in docs/validation.md).

With ``--coupled`` it also runs the strongly coupled unimorph tail (8 periods, k = 6, 8 deg,
20 kOhm, convection core 0.1 c) with the whole wake free and with the frozen far wake, in the same
process, and prints both wall times and loads.

    NUMBA_NUM_THREADS=1 taskset -c 0 python benchmarks/bench_free_wake.py [--coupled]
"""

from __future__ import annotations

import argparse
import math
import time

import numpy as np

import piezotail_env as pt
from piezotail_env.fluid.uvlm import UVLMSolver
from piezotail_env.fluid.uvlm.wake_models import FreeWake


def full_wake(k: float, wake_length: float):
    """A solver with a full prescribed wake at k, its shed line and bound lattice, and dt."""
    cfg = pt.TailConfig()
    f = cfg.frequency_hz(k)
    dt = pt.default_time_step(cfg, f)
    s = UVLMSolver(cfg, dt, wake_length_chords=wake_length)
    w, th0 = 2 * math.pi * f, math.radians(8.0)
    for n in range(s.wake_capacity + 2):
        t = n * dt
        s.step(th0 * math.sin(w * t), th0 * w * math.cos(w * t))
    t = (s.wake_capacity + 2) * dt
    s.solve(th0 * math.sin(w * t), th0 * w * math.cos(w * t))
    assert s._last is not None
    geom, _, seg_b, _, _ = s._last
    return s, s.shed_line(geom).copy(), seg_b, dt, cfg


def rows_for(length_chords: float, cfg, dt: float) -> int:
    return max(1, math.ceil(length_chords * cfg.chord_m / (cfg.freestream_speed_m_s * dt) - 1e-9))


def time_velocity(conv: FreeWake, s, te_line, seg_b, repeats: int) -> tuple[float, np.ndarray]:
    core2 = (1e-2 * s.cfg.chord_m) ** 2
    vel = conv.velocity(s.wake, te_line, seg_b, s.speed, core2)  # compile
    t0 = time.perf_counter()
    for _ in range(repeats):
        vel = conv.velocity(s.wake, te_line, seg_b, s.speed, core2)
    return (time.perf_counter() - t0) / repeats, vel


def coupled(free_rows: int | None) -> tuple[float, dict]:
    cfg = pt.TailConfig()
    f = cfg.frequency_hz(6.0)
    conv = FreeWake(span_symmetry=True, free_rows=free_rows)
    opts = {"uvlm_options": {"core_radius": 1e-2, "convection_core_radius": 0.1, "wake": conv}}
    t0 = time.perf_counter()
    res = pt.simulate(cfg, f, 8.0, 2e4, cycles=8, fluid="uvlm", wake="free", solver_options=opts)
    return time.perf_counter() - t0, res.summary()


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--k", type=float, default=6.0, help="reduced frequency of the wake (default 6)")
    ap.add_argument("--wake-length", type=float, default=3.0, help="wake length (chords, default 3)")
    ap.add_argument("--free-length", type=float, default=1.0, help="free near wake (chords, default 1)")
    ap.add_argument("--repeats", type=int, default=5, help="evaluations timed per variant (default 5)")
    ap.add_argument("--coupled", action="store_true", help="also time the coupled 8-period runs")
    args = ap.parse_args(argv)
    s, te_line, seg_b, dt, cfg = full_wake(args.k, args.wake_length)
    n_free = rows_for(args.free_length, cfg, dt)
    print(f"k = {args.k:g}: {s.wake.count} wake rows ({args.wake_length:g} c), {n_free} free rows "
          f"({args.free_length:g} c), {(s.wake.count + 1) * (s.ny + 1)} wake vertices")  # fmt: skip
    variants = [
        ("all pairs", FreeWake()),
        ("span symmetry", FreeWake(span_symmetry=True)),
        ("+ float32 far wake", FreeWake(span_symmetry=True, single_precision=True)),
        (f"symmetry + frozen beyond {args.free_length:g} c", FreeWake(span_symmetry=True, free_rows=n_free)),
        ("+ float32 far wake", FreeWake(span_symmetry=True, single_precision=True, free_rows=n_free)),
    ]
    base = None
    npl = s.ny + 1
    print("evaluation | ms per step | speed-up | max |dv| / max |v| on the free lines")
    for name, conv in variants:
        sec, vel = time_velocity(conv, s, te_line, seg_b, args.repeats)
        if base is None:
            base, ref = sec, vel
        m = (min(conv.n_free(s.wake), s.wake.count) + 1) * npl
        err = np.abs(vel[:m] - ref[:m]).max() / np.abs(ref).max()
        print(f"{name} | {1e3 * sec:.1f} | {base / sec:.2f} | {err:.1e}")
    if args.coupled:
        for label, rows in (("whole wake free", None), (f"frozen beyond {args.free_length:g} c", n_free)):
            wall, summ = coupled(rows)
            print(f"coupled, {label}: {wall:.1f} s, thrust {summ['thrust_n']:.4f} N, "
                  f"harvest {1e3 * summ['harvested_power_w']:.3f} mW")  # fmt: skip
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
