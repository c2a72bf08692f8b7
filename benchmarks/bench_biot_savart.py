"""The Biot-Savart kernels' cost per point-segment evaluation, float64 and float32 (docs/performance.md).

    python benchmarks/bench_biot_savart.py                  # 558 points x 11,600 segments, best of 7
    python benchmarks/bench_biot_savart.py --points 1000 --segments 20000 --repeats 11

Times ``kernels.induced_velocity`` (float64) and ``kernels.induced_velocity_single`` (float32
segments, float64 points and sums out) on random points and segments in a 0.2 m cube, on one core
(the kernels are single threaded), after one call that compiles them. Prints the best time of
``--repeats`` calls over points x segments. The default sizes are those of a 3-chord wake seen
from the free lines at k = 6.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from piezotail_env.fluid.uvlm import kernels as K


def ns_per_evaluation(kernel, points: np.ndarray, seg: np.ndarray, repeats: int) -> float:
    """Best wall time of ``repeats`` calls of ``kernel``, per point-segment evaluation (ns)."""
    out = np.zeros((points.shape[0], 3))
    core2 = seg.dtype.type(1e-6)
    kernel(points, seg, core2, out)  # compile
    best = np.inf
    for _ in range(repeats):
        t = time.perf_counter()
        kernel(points, seg, core2, out)
        best = min(best, time.perf_counter() - t)
    return best * 1e9 / (points.shape[0] * seg.shape[1])


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--points", type=int, default=558, help="evaluation points (default 558)")
    p.add_argument("--segments", type=int, default=11600, help="vortex segments (default 11,600)")
    p.add_argument("--repeats", type=int, default=7, help="timed calls; the best is kept (default 7)")
    args = p.parse_args(argv)
    sizes = {"--points": args.points, "--segments": args.segments, "--repeats": args.repeats}
    for name, value in sizes.items():
        if value < 1:
            raise SystemExit(f"{name} must be >= 1, got {value}")
    rng = np.random.default_rng(0)
    points = rng.uniform(-0.1, 0.1, (args.points, 3))
    seg = rng.uniform(-0.1, 0.1, (7, args.segments))
    t64 = ns_per_evaluation(K.induced_velocity, points, seg, args.repeats)
    t32 = ns_per_evaluation(K.induced_velocity_single, points, seg.astype(np.float32), args.repeats)
    print(f"{args.points} points x {args.segments} segments, best of {args.repeats}:")
    print(f"  float64 induced_velocity:        {t64:.2f} ns per point-segment")
    print(f"  float32 induced_velocity_single: {t32:.2f} ns per point-segment ({t64 / t32:.2f}x)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
