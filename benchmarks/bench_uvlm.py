"""UVLM speed: steps per second on one core, paper lattice, default (prescribed, truncated) wake.

Run ``python benchmarks/bench_uvlm.py`` (add ``--profile`` for a breakdown of one step). Pin to one
core with ``NUMBA_NUM_THREADS=1 taskset -c 0``; the kernels are single threaded anyway.
A "coupled-ready" step is one ``solve`` (geometry, influence matrix + inverse, wake velocity on
the lattice, circulation, loads) and one ``advance`` (shed, convect); ``--solves N`` adds N - 1
repeated solves with a changed beam state per step, as a Newton loop would.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from piezotail_env.config import TailConfig
from piezotail_env.fluid.uvlm import UVLMSolver
from piezotail_env.fluid.uvlm import kernels as K

#: Steps per pitch period of these timings: the rule of the former
#: ``piezotail_env.fluid.uvlm.default_time_step``, with which the figures in docs/performance.md were
#: measured (``piezotail_env.default_time_step`` of simulate() takes at least 96).
STEPS_PER_PERIOD = 64


def default_time_step(cfg: TailConfig, frequency_hz: float) -> float:
    """The paper's U dt / c = 1 / (4 Nx + 1), refined to at least STEPS_PER_PERIOD steps per period."""
    return min(cfg.paper_time_step_s, 1.0 / (frequency_hz * STEPS_PER_PERIOD))


def run(cfg, wake_length, n_steps, wake="prescribed", solves=1, k=2.0, **kw):
    f = cfg.frequency_hz(k)
    dt = default_time_step(cfg, f)
    s = UVLMSolver(cfg, dt, wake=wake, wake_length_chords=wake_length, **kw)
    w = 2 * np.pi * f
    th0 = np.deg2rad(8.0)
    nd = s.n_dof
    rng = np.random.default_rng(0)
    qshape = 1e-3 * rng.standard_normal(nd)
    # warm up (compilation, full wake)
    for n in range(s.wake_capacity + 5):
        t = n * dt
        s.step(th0 * np.sin(w * t), th0 * w * np.cos(w * t), qshape * np.sin(w * t), qshape * w)
    t0 = time.perf_counter()
    for n in range(n_steps):
        t = n * dt
        th, thd = th0 * np.sin(w * t), th0 * w * np.cos(w * t)
        for it in range(solves):
            s.solve(th, thd, qshape * (np.sin(w * t) + 1e-3 * it), qshape * w)
        s.advance()
    el = time.perf_counter() - t0
    return n_steps / el, s.wake_capacity, dt


def profile(cfg, wake_length):
    """Time the pieces of one solve + advance with a full default wake."""
    f = cfg.frequency_hz(2.0)
    dt = default_time_step(cfg, f)
    s = UVLMSolver(cfg, dt, wake_length_chords=wake_length)
    q = np.zeros(s.n_dof)
    for n in range(s.wake_capacity + 5):
        s.step(0.1 * np.sin(0.1 * n), 0.1, q, q)
    reps = 200
    out = {}

    def timeit(name, fn):
        fn()
        t0 = time.perf_counter()
        for _ in range(reps):
            fn()
        out[name] = (time.perf_counter() - t0) / reps * 1e6

    from piezotail_env.fluid.uvlm.lattice import build_geometry

    th = [0.0]

    def geom_only():
        th[0] += 1e-6
        return build_geometry(s.stations, th[0], q)

    g = build_geometry(s.stations, 0.05, q)
    aic = np.zeros((s.n_panels, s.n_panels))
    timeit("geometry (numpy)", geom_only)
    timeit("influence matrix (numba)", lambda: K.influence_matrix(g.verts, g.colloc, g.normals, 1e-8, aic))
    timeit("inverse (LAPACK)", lambda: np.linalg.inv(aic))
    seg_w = s.wake.segments(g.verts[s.nx])[1]
    mids = s._bound_midpoints(g)
    vc = np.zeros((s.n_panels, 3))
    vm = np.zeros((mids.shape[0], 3))
    timeit("wake segments (ring buffer -> list)", lambda: s.wake.segments(g.verts[s.nx]))
    timeit("wake -> collocation points", lambda: K.induced_velocity(g.colloc, seg_w, 1e-8, vc))
    timeit("wake -> bound leg midpoints", lambda: K.induced_velocity(mids, seg_w, 1e-8, vm))

    def full_solve():
        th[0] += 1e-6
        s.solve(th[0], 0.1, q, q)

    timeit("solve() total", full_solve)

    def solve_same():
        s.solve(th[0], 0.1, q, q)

    timeit("solve() again, same geometry", solve_same)
    n_eval = (s.n_panels + mids.shape[0]) * seg_w.shape[1]
    return out, n_eval, seg_w.shape[1]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=400)
    ap.add_argument("--profile", action="store_true")
    ap.add_argument("--free", action="store_true", help="also time the free wake")
    args = ap.parse_args()
    cfg = TailConfig()  # paper lattice 8 x 10, flexible tail (n_dof = 16)
    from piezotail_env.fluid.uvlm import DEFAULT_WAKE_LENGTH_CHORDS as L0

    print(f"paper lattice {cfg.n_chordwise} x {cfg.n_spanwise}, k = 2, dt = default_time_step")
    for L in [1.0, 2.0, L0, 6.0, 10.0, 20.0]:
        sps, cap, dt = run(cfg, L, args.steps)
        tag = "  <- default" if L == L0 else ""
        print(f"prescribed wake {L:5.1f} c ({cap:4d} rows): {sps:7.1f} steps/s{tag}", flush=True)
    sps, cap, _ = run(cfg, L0, args.steps, solves=3)
    print(f"prescribed wake {L0:5.1f} c, 3 solves per step, q changing: {sps:7.1f} steps/s")
    sps, cap, _ = run(cfg, L0, args.steps, solves=3, reuse_wake_velocity=True)
    print(f"  same with reuse_wake_velocity=True:            {sps:7.1f} steps/s")
    for k in (6.0, 11.0):
        sps, cap, dt = run(cfg, L0, args.steps, k=k)
        print(f"k = {k:4.1f} (64 steps/period, {cap} wake rows):         {sps:7.1f} steps/s")
    if args.free:
        for L in [2.0, L0]:
            sps, cap, _ = run(cfg, L, max(20, args.steps // 10), wake="free")
            print(f"free wake       {L:5.1f} c ({cap:4d} rows): {sps:7.1f} steps/s", flush=True)
    if args.profile:
        out, n_eval, n_seg = profile(cfg, L0)
        print(f"\nprofile (default wake, {n_seg} wake segments, {n_eval} point-segment evaluations)")
        for k, v in out.items():
            print(f"  {k:40s} {v:9.1f} us")
        t = out["wake -> collocation points"] + out["wake -> bound leg midpoints"]
        print(f"  Biot-Savart cost per point-segment: {t * 1e3 / n_eval:.2f} ns")


if __name__ == "__main__":
    main()
