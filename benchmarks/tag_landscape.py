"""Where the tag task's optimum lies and how it moves with the store (docs/tasks.md).

``python benchmarks/tag_landscape.py --out docs/data/tag_landscape.csv \
--figure docs/figures/tag_landscape.png``

1. The steady landscape on the accurate fidelity: every (theta_0, f) of a grid at R = R_opt(f),
   8 cycles, the last 2 averaged, at the environment's time step: mean thrust, input power and
   harvest, and the tag's swimming reward T/T_ref - 0.2 P_in/P_ref.
2. The optimum against the value of stored energy: the command that maximises
   swim reward + lambda P_h / (10 mW) for a price lambda >= 0 of harvested energy. lambda = 0 is a
   full store (harvest is worth nothing), a large lambda an empty one: the optimum moves from the
   efficient gait to the harvesting one inside the action range.
3. The quasi-steady surrogate of the task (each step's statistics those of the steady cycle of its
   command, the store and the load schedule exactly the task's): the best constant command
   against a price rule lambda(SoC) = lambda_0 (1 - SoC)^p, over 200 seeded episodes. A first
   estimate of what feedback on the state of charge is worth; the env's own figures come from
   ``agents.baselines``.
"""

from __future__ import annotations

import argparse
import csv
import itertools
import time
from pathlib import Path

import numpy as np

import piezotail_env as pt
from piezotail_env.sweep import run_sweep
from piezotail_env.tasks import RewardScales, TagTask

AMPLITUDES_DEG = (2.0, 4.0, 6.0, 8.0, 10.0, 12.0)
FREQUENCIES_HZ = tuple(float(f) for f in range(2, 14))


def landscape(workers: int) -> list[dict]:
    cfg = pt.TailConfig()
    cases = []
    for amp, f in itertools.product(AMPLITUDES_DEG, FREQUENCIES_HZ):
        cases.append({"frequency_hz": f, "pitch_amplitude_deg": amp,
                      "load_resistance_ohm": cfg.optimal_resistance_ohm(f), "cycles": 8, "average_cycles": 2,
                      "ramp_cycles": 2.0, "fluid": "uvlm", "fidelity": "accurate",
                      "dt": 1.0 / (f * pt.steps_per_cycle(cfg, f))})  # fmt: skip
    rows = run_sweep(cases, workers=workers, desc="tag landscape")
    scales = _scales()
    out = []
    for c, r in zip(cases, rows, strict=True):
        s = r["summary"]
        out.append({
            "pitch_amplitude_deg": c["pitch_amplitude_deg"], "frequency_hz": c["frequency_hz"],
            "load_resistance_ohm": c["load_resistance_ohm"], "thrust_n": s["thrust_n"],
            "input_power_w": s["input_power_w"], "harvested_power_w": s["harvested_power_w"],
            "swim_reward": s["thrust_n"] / scales.thrust_n - 0.2 * s["input_power_w"] / scales.power_w,
        })  # fmt: skip
    return out


def _scales() -> RewardScales:
    cfg = pt.TailConfig()
    t_ref = 0.5 * cfg.fluid_density * cfg.freestream_speed_m_s**2 * cfg.span_m * cfg.chord_m
    return RewardScales(thrust_n=t_ref, power_w=t_ref * cfg.freestream_speed_m_s, harvest_w=1e-2)


def _priced(rows: list[dict], lam: float) -> dict:
    """The row maximising swim reward + lam P_h / 10 mW."""
    return max(rows, key=lambda r: r["swim_reward"] + lam * r["harvested_power_w"] / 1e-2)


def optimum_against_price(rows: list[dict], prices) -> list[tuple[float, dict]]:
    """The optimum for each price of harvested energy."""
    return [(lam, _priced(rows, lam)) for lam in prices]


def _surrogate_episode(policy, rng: np.random.Generator, task: TagTask, scales: RewardScales) -> float:
    """One 64-step episode of the quasi-steady surrogate."""
    task.reset(rng)
    ret = 0.0
    for _ in range(64):
        row = policy(task.state_of_charge())
        stats = {"harvested_power_w": row["harvested_power_w"], "duration_s": 1.0 / row["frequency_hz"],
                 "thrust_n": row["thrust_n"], "input_power_w": row["input_power_w"]}  # fmt: skip
        r, _ = task.reward(stats, 0.0, scales)
        task.after_step(rng)
        ret += r
    return ret


def surrogate(rows: list[dict], episodes: int = 200) -> dict:
    """Best constant command against the best price rule on the quasi-steady surrogate."""
    scales = _scales()

    def mean_return(policy) -> float:
        rng = np.random.default_rng(0)
        task = TagTask()
        return float(np.mean([_surrogate_episode(policy, rng, task, scales) for _ in range(episodes)]))

    constants = [(mean_return(lambda soc, r=r: r), r) for r in rows]
    best_c = max(constants, key=lambda x: x[0])
    rules = []
    for lam0, p in itertools.product((0.025, 0.05, 0.1, 0.2, 0.4, 0.8), (0.5, 1, 2, 3)):
        rules.append(
            (mean_return(lambda soc, lam0=lam0, p=p: _priced(rows, lam0 * (1.0 - soc) ** p)), lam0, p)
        )
    best_r = max(rules)
    return {"best_constant_return": best_c[0], "best_constant": best_c[1], "best_rule_return": best_r[0],
            "best_rule_lambda0": best_r[1], "best_rule_power": best_r[2],
            "efficient_constant_return": mean_return(lambda soc: _priced(rows, 0.0))}  # fmt: skip


def figure(rows: list[dict], path: Path, prices) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    amps, freqs = AMPLITUDES_DEG, FREQUENCIES_HZ
    grid = {(r["pitch_amplitude_deg"], r["frequency_hz"]): r for r in rows}
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.2), constrained_layout=True)
    panels = ((axes[0], "swim_reward", "swim reward T/T_ref - 0.2 P_in/P_ref", 1.0),
              (axes[1], "harvested_power_w", "harvested power at R_opt (mW)", 1e3))  # fmt: skip
    for ax, key, label, scale in panels:
        z = np.array([[grid[a, f][key] * scale for f in freqs] for a in amps])
        im = ax.pcolormesh(freqs, amps, z, shading="nearest", cmap="viridis")
        fig.colorbar(im, ax=ax, label=label)
        ax.set_xlabel("pitch frequency f (Hz)")
        ax.set_ylabel("pitch amplitude theta_0 (deg)")
    opt = optimum_against_price(rows, prices)
    axes[0].plot([r["frequency_hz"] for _, r in opt], [r["pitch_amplitude_deg"] for _, r in opt], "w-o", ms=4,
                 label="optimum as the stored energy's price rises")  # fmt: skip
    axes[0].legend(loc="lower right", fontsize=8)
    fig.suptitle(
        "tag task, accurate fidelity, R = R_opt(f): the optimum moves with the value of stored energy"
    )
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", default="tag_landscape.csv", help="CSV of the landscape (default %(default)s)")
    ap.add_argument("--figure", default=None, help="PNG of the landscape and the optimum's path (optional)")
    ap.add_argument("--workers", type=int, default=2, help="parallel runs (default 2)")
    args = ap.parse_args()
    t0 = time.perf_counter()
    rows = landscape(args.workers)
    with open(args.out, "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    prices = (0.0, 0.01, 0.02, 0.03, 0.05, 0.075, 0.1, 0.15, 0.2, 0.3)
    print(f"landscape: {len(rows)} runs, {time.perf_counter() - t0:.0f} s; wrote {args.out}")
    for lam, r in optimum_against_price(rows, prices):
        where = f"{r['pitch_amplitude_deg']:4.1f} deg, {r['frequency_hz']:4.1f} Hz"
        print(f"price {lam:4.2f}: optimum {where} (swim reward {r['swim_reward']:+.3f}, "
              f"harvest {1e3 * r['harvested_power_w']:.1f} mW)")  # fmt: skip
    res = surrogate(rows)
    c = res["best_constant"]
    print(
        f"surrogate, 200 episodes: best constant {c['pitch_amplitude_deg']:g} deg, {c['frequency_hz']:g} Hz,"
        f" R_opt: {res['best_constant_return']:.2f}"
    )
    print(
        f"price rule lambda = {res['best_rule_lambda0']:g} (1 - SoC)^{res['best_rule_power']}: "
        f"{res['best_rule_return']:.2f}; the efficient gait held: {res['efficient_constant_return']:.2f}"
    )
    if args.figure:
        figure(rows, Path(args.figure), prices)
        print(f"wrote {args.figure}")


if __name__ == "__main__":
    main()
