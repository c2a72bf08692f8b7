"""The reference's Newton loop: the plain first iterate against the cheaper one, in the same run.

The strongly coupled step (docs/model.md, section 8) iterates on q from a predictor, with the far
wake's velocity at the body evaluated at the first iterate and refreshed once near convergence.
Three settings of ``CoupledSolver`` make a step cheaper without changing what it converges to:

* ``predictor="linear_acceleration"``: the first iterate from q_tt^{n+1} = 2 q_tt^n - q_tt^{n-1}
  instead of q_tt^n (``"constant_acceleration"``);
* ``accept_predictor_wake=True``: when the first iterate's residual is already within the refresh
  tolerance, its far-wake velocity is the refreshed one (one far-wake evaluation instead of two);
* ``jacobian_interval=4``: the fluid Jacobian rebuilt every 4 steps (and in a step that needs 8
  iterations) instead of every step.

For each reduced frequency and wake this runs the unimorph tail (8 deg, R_opt, simulate's default
step, 8 periods with a one-period ramp, the last 2 averaged) with the plain loop and the default
one, alternately, ``--repeats`` times each, and prints the best wall time of each, the solves and
far-wake evaluations per step, and how far thrust and harvest moved::

    python benchmarks/bench_newton.py --ks 2,6,11 --wakes prescribed,free --out docs/data/newton_loop.csv
"""

from __future__ import annotations

import argparse
import csv
import math
import time
from pathlib import Path

import numpy as np

import piezotail_env as pt
from piezotail_env.kinematics import HarmonicPitch
from piezotail_env.solvers.reference import CoupledSolver

#: the Newton loop before the cheaper first iterate
PLAIN = {"predictor": "constant_acceleration", "accept_predictor_wake": False, "jacobian_interval": 1}
#: the reference's defaults (spelled out, so that the benchmark says what it measured)
DEFAULT = {"predictor": "linear_acceleration", "accept_predictor_wake": True, "jacobian_interval": 4}


def run(k: float, wake: str, loop: dict, cycles: int = 8) -> dict:
    """One coupled run; its wall time, solves and far-wake evaluations per step, mean thrust and
    harvest over the last 2 periods."""
    cfg = pt.TailConfig()
    f = cfg.frequency_hz(k)
    r = cfg.optimal_resistance_ohm(f)
    dt = pt.default_time_step(cfg, f)
    n_per = int(round(1.0 / (f * dt)))
    n = cycles * n_per
    th, thd, thdd = HarmonicPitch(math.radians(8.0), f, ramp_time_s=1.0 / f).evaluate(np.arange(n + 1) * dt)
    s = CoupledSolver(cfg, r, dt, fluid="uvlm", wake=wake)
    for key, value in loop.items():
        setattr(s, key, value)
    s.reset(thdd[0])
    t0 = time.perf_counter()
    recs = [s.step(th[i], thd[i], thdd[i]) for i in range(1, n + 1)]
    wall = time.perf_counter() - t0
    last = recs[-2 * n_per :]
    assert s.uvlm is not None
    return {
        "wall_s": wall,
        "solves_per_step": float(np.mean([x.newton_iterations for x in recs])),
        "far_wake_evaluations_per_step": s.uvlm.far_wake_evaluations / n,
        "thrust_n": float(np.mean([x.thrust_n for x in last])),
        "harvested_power_w": float(np.mean([x.state.voltage**2 for x in last])) / r,
    }


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--ks", default="2,6,11", help="reduced frequencies k, comma-separated (default 2,6,11)")
    p.add_argument("--wakes", default="prescribed,free", help="wakes, comma-separated (default both)")
    p.add_argument("--repeats", type=int, default=2, help="runs of each loop, alternating; the best "
                   "wall time is kept (default 2)")  # fmt: skip
    p.add_argument("--out", type=Path, default=None, help="CSV of the results (units in the column names)")
    a = p.parse_args(argv)
    ks = [float(x) for x in a.ks.split(",")]
    wakes = [w.strip() for w in a.wakes.split(",")]
    bad = sorted(set(wakes) - {"prescribed", "free"})
    if bad or a.repeats < 1:
        p.error(f"--wakes must name prescribed and/or free (got {bad}); --repeats must be >= 1")
    run(2.0, "prescribed", DEFAULT, cycles=1)  # compile the kernels outside the timings
    rows = []
    for wake in wakes:
        for k in ks:
            best: dict[str, dict] = {}
            for _ in range(a.repeats):
                for name, loop in (("plain", PLAIN), ("default", DEFAULT)):
                    res = run(k, wake, loop)
                    if name not in best or res["wall_s"] < best[name]["wall_s"]:
                        best[name] = res
            pl, de = best["plain"], best["default"]
            row = {
                "wake": wake, "k": k,
                "plain_wall_s": pl["wall_s"], "default_wall_s": de["wall_s"],
                "speed_up": pl["wall_s"] / de["wall_s"],
                "plain_solves_per_step": pl["solves_per_step"],
                "default_solves_per_step": de["solves_per_step"],
                "plain_far_wake_evaluations_per_step": pl["far_wake_evaluations_per_step"],
                "default_far_wake_evaluations_per_step": de["far_wake_evaluations_per_step"],
                "thrust_change_rel": de["thrust_n"] / pl["thrust_n"] - 1.0,
                "harvest_change_rel": de["harvested_power_w"] / pl["harvested_power_w"] - 1.0,
            }  # fmt: skip
            rows.append(row)
            print(f"{wake:10s} k={k:5.2f}  wall {pl['wall_s']:6.1f} -> {de['wall_s']:6.1f} s "
                  f"({row['speed_up']:.2f}x)  solves/step {pl['solves_per_step']:.2f} -> "
                  f"{de['solves_per_step']:.2f}  far wake/step {pl['far_wake_evaluations_per_step']:.2f} -> "
                  f"{de['far_wake_evaluations_per_step']:.2f}  thrust {row['thrust_change_rel']:+.1e}  "
                  f"harvest {row['harvest_change_rel']:+.1e}", flush=True)  # fmt: skip
    if a.out is not None:
        a.out.parent.mkdir(parents=True, exist_ok=True)
        with a.out.open("w", newline="") as fh:
            w = csv.DictWriter(fh, fieldnames=list(rows[0]))
            w.writeheader()
            w.writerows(rows)
        print(f"wrote {a.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
