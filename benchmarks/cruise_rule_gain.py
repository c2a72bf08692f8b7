"""How far the cruise rule's feedback gain is from the best of its family (docs/tasks.md).

``python benchmarks/cruise_rule_gain.py [--gains 15,30,60,120,250] [--episodes 10] [--seed 1000]
[--out cruise_rule_gain.csv]``

`agents.rules.CruiseRule` (13 Hz, R_opt, the drag's feedforward plus ``gain_deg`` per unit of
(U* - U) / U_ref) with each gain on the same seeded episodes of the ``cruise`` task on the accurate
fidelity: what retuning the rule's one free setting is worth, the transients after each change of
the target included (a gain far above the default is nearly bang-bang). About 4 s per episode on
one core.
"""

from __future__ import annotations

import argparse
import csv
from pathlib import Path

import gymnasium as gym
import numpy as np

import piezotail_env  # noqa: F401  (registers PiezoTail-v0)
from agents.rollout import run_episode
from agents.rules import CruiseRule


def returns(gain_deg: float, seeds: list[int]) -> list[float]:
    """The episode returns of the rule with ``gain_deg`` (deg per unit of speed error / U_ref)."""
    env = gym.make("PiezoTail-v0", task="cruise")
    try:
        rule = CruiseRule(env, gain_deg=gain_deg)
        return [run_episode(env, rule, s).episode_return for s in seeds]
    finally:
        env.close()


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument(
        "--gains", default="15,30,60,120,250", help="feedback gains, deg per unit (default 15,30,60,120,250)"
    )
    p.add_argument("--episodes", type=int, default=10, help="episodes per gain (default 10)")
    p.add_argument("--seed", type=int, default=1000, help="seed of the first episode (default 1000)")
    p.add_argument("--out", type=Path, default=None, help="CSV: one row per gain and episode")
    args = p.parse_args(argv)
    seeds = list(range(args.seed, args.seed + args.episodes))
    gains = [float(g) for g in args.gains.split(",")]
    table = {g: returns(g, seeds) for g in gains}
    base = np.array(table.get(30.0, table[gains[0]]))
    print("| gain (deg per unit) | mean return | − the default gain's (30) | episodes above it |")
    print("|---|---|---|---|")
    for g, r in table.items():
        d = np.array(r) - base
        print(f"| {g:g} | {np.mean(r):.2f} | {d.mean():+.2f} | {(d > 0).sum()}/{d.size} |")
    if args.out is not None:
        with args.out.open("w", newline="") as fh:
            w = csv.writer(fh)
            w.writerow(["gain_deg_per_unit", "seed", "return"])
            w.writerows([g, s, r] for g, rs in table.items() for s, r in zip(seeds, rs, strict=True))
        print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
