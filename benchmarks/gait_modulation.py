"""Does changing the gait from cycle to cycle beat every steady gait? (docs/tasks.md)

``python benchmarks/gait_modulation.py --out docs/data/gait_modulation.csv \
--figure docs/figures/gait_modulation.png``

A steady map (thrust, input power and harvest of each steady gait) describes everything a policy
can reach only if the tail's unsteady response, what the map leaves out, is worth nothing. This
measures it on the environment itself, the accurate fidelity at U_inf = 0.33 m/s, each env step
one flapping cycle with the env's half-cycle transition between commands:

1. **Steady gaits**: every (theta_0, f) of a grid at R = R_opt(f) (eq. 30), 8 steps, the last 2
   averaged over time.
2. **Modulated gaits**: periodic sequences of two grid gaits, A B A B ... (one cycle each) and
   A A B A A B ..., drawn at random from the grid, 10 or 12 steps, the last two periods averaged
   over time (the tail's stored energy returns each period, so the averages are those of a
   periodic gait).
3. Each modulated gait's time-averaged input power against the **steady envelope** at the same
   mean thrust: the lower convex hull of the steady (thrust, input power) points, which is what
   time-sharing steady gaits reaches (a lower bound of the steady gaits' own envelope), so a
   modulation below it gains from the tail's unsteady response alone. Likewise the net power
   P_in - P_h against thrust, and the harvest against input power (upper hull).

``--reference-check N`` repeats the N modulations with the largest gain, and the two steady gaits
of each, on ``fidelity="reference"`` (about 30 s per run), to tell a transient of the accurate
fidelity from one of the tail.
"""

from __future__ import annotations

import argparse
import csv
import itertools
import time
from pathlib import Path

import numpy as np
from tqdm import tqdm

import piezotail_env  # noqa: F401  (registers PiezoTail-v0)
from piezotail_env.config import TailConfig

AMPLITUDES_DEG = tuple(float(a) for a in range(2, 13))
FREQUENCIES_HZ = tuple(float(f) for f in range(3, 14))
#: the modulations' gaits: every other point of the steady grid
MODULATION_AMPLITUDES_DEG = (2.0, 4.0, 6.0, 8.0, 10.0, 12.0)
MODULATION_FREQUENCIES_HZ = (3.0, 5.0, 7.0, 9.0, 11.0, 13.0)
PATTERNS = {"AB": (0, 1), "AAB": (0, 0, 1)}


def make_env(fidelity: str):
    import gymnasium as gym

    # the task only scores the steps; the physics read here (last_statistics) is the same for all
    return gym.make("PiezoTail-v0", task="tradeoff", fidelity=fidelity).unwrapped


def gait(amplitude_deg: float, frequency_hz: float) -> tuple[float, float, float]:
    """(theta_0 deg, f Hz, R_opt(f) Ohm)."""
    return amplitude_deg, frequency_hz, TailConfig().optimal_resistance_ohm(frequency_hz)


def time_averages(env, commands, averaged_steps: int, seed: int = 0) -> dict[str, float]:
    """Run the commands one env step (cycle) each from a reset; the time averages of thrust (N),
    input power (W) and harvest (W) over the last ``averaged_steps`` steps, and their duration (s)."""
    env.reset(seed=seed)
    rows = []
    for cmd in commands:
        env.step(env.command_to_action(*cmd))
        st = env.last_statistics
        if st is None:
            raise RuntimeError(f"the solver failed at the command {cmd}")
        rows.append((st["thrust_n"], st["input_power_w"], st["harvested_power_w"], st["duration_s"]))
    x = np.array(rows[-averaged_steps:])
    w = x[:, 3]
    mean = (x[:, :3] * w[:, None]).sum(axis=0) / w.sum()
    return {"thrust_n": float(mean[0]), "input_power_w": float(mean[1]), "harvested_power_w": float(mean[2]),
            "duration_s": float(w.sum())}  # fmt: skip


def lower_hull(points: np.ndarray) -> np.ndarray:
    """The lower convex hull of 2-D points (x ascending), Andrew's monotone chain."""
    pts = sorted({(float(x), float(y)) for x, y in points})
    hull: list[tuple[float, float]] = []
    for p in pts:
        while len(hull) >= 2:
            (x1, y1), (x2, y2) = hull[-2], hull[-1]
            if (x2 - x1) * (p[1] - y1) - (y2 - y1) * (p[0] - x1) <= 0.0:  # hull[-1] on or above the chord
                hull.pop()
            else:
                break
        hull.append(p)
    return np.array(hull)


def hull_value(hull: np.ndarray, x: float) -> float:
    """The hull's value at x (NaN outside its range)."""
    if x < hull[0, 0] or x > hull[-1, 0]:
        return float("nan")
    return float(np.interp(x, hull[:, 0], hull[:, 1]))


GAIT_KEYS = ("pitch_amplitude_a_deg", "frequency_a_hz", "pitch_amplitude_b_deg", "frequency_b_hz")


def _gait_columns(a: tuple[float, float], b: tuple[float, float] | None = None) -> dict[str, float | str]:
    """A row's gaits A and B (B empty for a steady gait)."""
    return dict(zip(GAIT_KEYS, (*a, *(b if b is not None else ("", ""))), strict=True))


def _gaits(row: dict) -> tuple[tuple[float, float], tuple[float, float]]:
    """(A, B) of a modulated gait's row, each (theta_0 deg, f Hz)."""
    return ((row["pitch_amplitude_a_deg"], row["frequency_a_hz"]),
            (row["pitch_amplitude_b_deg"], row["frequency_b_hz"]))  # fmt: skip


def _label(row: dict) -> str:
    a, b = _gaits(row)
    return f"{row['pattern']}: {a[0]:g} deg {a[1]:g} Hz / {b[0]:g} deg {b[1]:g} Hz"


def steady_gaits(env, progress: bool) -> list[dict]:
    out = []
    grid = list(itertools.product(AMPLITUDES_DEG, FREQUENCIES_HZ))
    for amp, f in tqdm(grid, desc="steady gaits", disable=not progress):
        out.append({"pattern": "steady", **_gait_columns((amp, f)),
                    **time_averages(env, [gait(amp, f)] * 8, 2)})  # fmt: skip
    return out


def modulated_gaits(env, count: int, rng: np.random.Generator, progress: bool) -> list[dict]:
    grid = list(itertools.product(MODULATION_AMPLITUDES_DEG, MODULATION_FREQUENCIES_HZ))
    pairs = [(a, b) for a in grid for b in grid if a != b]
    picks = rng.choice(len(pairs), size=min(count, len(pairs)), replace=False)
    out = []
    for k, i in enumerate(tqdm(picks, desc="modulated gaits", disable=not progress)):
        (a, b), name = pairs[i], ("AB", "AAB")[k % 2]
        period = [gait(*(a, b)[j]) for j in PATTERNS[name]]
        out.append({"pattern": name, **_gait_columns(a, b),
                    **time_averages(env, period * (12 // len(period)), 2 * len(period))})  # fmt: skip
    return out


def gains(steady: list[dict], modulated: list[dict]) -> None:
    """Add each modulated gait's gain over the steady hulls (in place; % of the hull's value)."""
    t = np.array([r["thrust_n"] for r in steady])
    p = np.array([r["input_power_w"] for r in steady])
    h = np.array([r["harvested_power_w"] for r in steady])
    power = lower_hull(np.column_stack([t, p]))
    net = lower_hull(np.column_stack([t, p - h]))
    harvest = lower_hull(np.column_stack([p, -h]))  # upper hull of the harvest against input power
    by_gait = {_gaits(r)[0]: r for r in steady}
    for r in modulated:
        a, b = _gaits(r)
        mix = steady_mix(r["pattern"], by_gait[a], by_gait[b])
        for k, v in transient_excess(r, mix).items():
            r[f"{k.rsplit('_', 1)[0]}_over_steady_mix_pct"] = v
        hp = hull_value(power, r["thrust_n"])
        hn = hull_value(net, r["thrust_n"])
        hh = -hull_value(harvest, r["input_power_w"])
        r["input_power_saving_pct"] = 100.0 * (hp - r["input_power_w"]) / hp
        r["net_power_saving_pct"] = 100.0 * (hn - (r["input_power_w"] - r["harvested_power_w"])) / hn
        r["harvest_gain_pct"] = 100.0 * (r["harvested_power_w"] - hh) / hh


def figure(steady: list[dict], modulated: list[dict], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(11, 4.2), constrained_layout=True)
    t = np.array([r["thrust_n"] for r in steady])
    p = np.array([r["input_power_w"] for r in steady])
    h = np.array([r["harvested_power_w"] for r in steady])
    hull = lower_hull(np.column_stack([t, p]))
    ax = axes[0]
    ax.plot(t, p, ".", color="0.6", label="steady gaits")
    ax.plot(hull[:, 0], hull[:, 1], "k-", lw=1, label="steady envelope (lower hull)")
    for name, marker in (("AB", "x"), ("AAB", "+")):
        m = [r for r in modulated if r["pattern"] == name]
        ax.plot([r["thrust_n"] for r in m], [r["input_power_w"] for r in m], marker,
                label=f"modulated, {name}")  # fmt: skip
    ax.set_xlabel("mean thrust (N)")
    ax.set_ylabel("mean input power (W)")
    ax.legend(fontsize=8)
    ax = axes[1]
    hh = lower_hull(np.column_stack([p, -h]))
    ax.plot(p, 1e3 * h, ".", color="0.6", label="steady gaits")
    ax.plot(hh[:, 0], -1e3 * hh[:, 1], "k-", lw=1, label="steady envelope (upper hull)")
    ax.plot([r["input_power_w"] for r in modulated], [1e3 * r["harvested_power_w"] for r in modulated], "x",
            label="modulated")  # fmt: skip
    ax.set_xlabel("mean input power (W)")
    ax.set_ylabel("mean harvested power (mW)")
    ax.legend(fontsize=8)
    fig.suptitle("accurate fidelity, U = 0.33 m/s: gaits changed every cycle against the steady envelope")
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120)


def summary(modulated: list[dict]) -> str:
    lines = []
    for key, what in (("input_power_saving_pct", "input power at equal thrust"),
                      ("net_power_saving_pct", "net power at equal thrust"),
                      ("harvest_gain_pct", "harvest at equal input power")):  # fmt: skip
        v = np.array([r[key] for r in modulated])
        v = v[np.isfinite(v)]
        best = max((r for r in modulated if np.isfinite(r[key])), key=lambda r: r[key])
        lines.append(
            f"{what}: median {np.median(v):+.1f} %, 90th percentile {np.percentile(v, 90):+.1f} %, "
            f"best {v.max():+.1f} % ({_label(best)}); "
            f"{int((v > 0).sum())} of {v.size} above the steady envelope"
        )
    for key, what in (("thrust_over_steady_mix_pct", "thrust"),
                      ("input_power_over_steady_mix_pct", "input power"),
                      ("harvested_power_over_steady_mix_pct", "harvest")):  # fmt: skip
        v = np.array([r[key] for r in modulated])
        lines.append(f"{what} over the steady mix of the gaits (the transients' share): median "
                     f"{np.median(v):+.1f} %, range {v.min():+.1f} to {v.max():+.1f} %")  # fmt: skip
    return "\n".join(lines)


def steady_mix(pattern: str, steady_a: dict, steady_b: dict) -> dict[str, float]:
    """What the period's cycles would give were each at its steady gait: the steady averages of A and
    B weighted by the time each takes in a period."""
    counts = np.bincount(PATTERNS[pattern], minlength=2)
    w = counts * np.array([steady_a["duration_s"], steady_b["duration_s"]]) / 2.0  # 2 cycles averaged each
    keys = ("thrust_n", "input_power_w", "harvested_power_w")
    return {k: float((w[0] * steady_a[k] + w[1] * steady_b[k]) / w.sum()) for k in keys}


def transient_excess(mod: dict, mix: dict) -> dict[str, float]:
    """The modulation's averages over the steady mix of its gaits (%): the unsteady response's share."""
    return {k: 100.0 * (mod[k] - mix[k]) / mix[k] for k in ("thrust_n", "input_power_w", "harvested_power_w")}


def reference_check(steady: list[dict], modulated: list[dict], count: int, progress: bool) -> list[dict]:
    """The ``count`` modulations of largest input-power saving on the reference, with their two steady
    gaits: each fidelity's transient excess (the modulation over its own steady mix)."""
    env = make_env("reference")
    by_gait = {_gaits(r)[0]: r for r in steady}
    top = sorted((r for r in modulated if np.isfinite(r["input_power_saving_pct"])),
                 key=lambda r: -r["input_power_saving_pct"])[:count]  # fmt: skip
    out = []
    for r in tqdm(top, desc="reference check", disable=not progress):
        a, b = _gaits(r)
        period = [gait(*(a, b)[j]) for j in PATTERNS[r["pattern"]]]
        mod = time_averages(env, period * (12 // len(period)), 2 * len(period))
        sa, sb = time_averages(env, [gait(*a)] * 8, 2), time_averages(env, [gait(*b)] * 8, 2)
        out.append({"label": _label(r),
                    "accurate": transient_excess(r, steady_mix(r["pattern"], by_gait[a], by_gait[b])),
                    "reference": transient_excess(mod, steady_mix(r["pattern"], sa, sb))})  # fmt: skip
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", default="gait_modulation.csv",
                    help="CSV of every steady and modulated gait (default %(default)s)")  # fmt: skip
    ap.add_argument("--figure", default=None, help="PNG of the gaits against the steady envelope (optional)")
    ap.add_argument("--modulations", type=int, default=120,
                    help="modulated gaits drawn from the grid's pairs, >= 1 "
                         "(default %(default)s)")  # fmt: skip
    ap.add_argument("--seed", type=int, default=0, help="seed of the draw of the pairs (default %(default)s)")
    ap.add_argument("--reference-check", type=int, default=0, metavar="N",
                    help="repeat the N modulations of largest gain on the reference fidelity "
                         "(default 0)")  # fmt: skip
    ap.add_argument("--no-progress", action="store_true", help="no progress bars")
    args = ap.parse_args()
    if args.modulations < 1:
        ap.error(f"--modulations must be >= 1, got {args.modulations}")
    if args.reference_check < 0:
        ap.error(f"--reference-check must be >= 0, got {args.reference_check}")
    t0 = time.perf_counter()
    env = make_env("accurate")
    progress = not args.no_progress
    steady = steady_gaits(env, progress)
    modulated = modulated_gaits(env, args.modulations, np.random.default_rng(args.seed), progress)
    gains(steady, modulated)
    rows = steady + modulated
    keys = ["pattern", *GAIT_KEYS, "thrust_n", "input_power_w", "harvested_power_w", "duration_s",
            "input_power_saving_pct", "net_power_saving_pct", "harvest_gain_pct",
            "thrust_over_steady_mix_pct", "input_power_over_steady_mix_pct",
            "harvested_power_over_steady_mix_pct"]  # fmt: skip
    with open(args.out, "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=keys, restval="")
        w.writeheader()
        w.writerows(rows)
    print(f"{len(steady)} steady and {len(modulated)} modulated gaits, {time.perf_counter() - t0:.0f} s; "
          f"wrote {args.out}")  # fmt: skip
    print(summary(modulated))
    if args.figure:
        figure(steady, modulated, Path(args.figure))
        print(f"wrote {args.figure}")
    for c in reference_check(steady, modulated, args.reference_check, progress):
        acc, ref = c["accurate"], c["reference"]
        print(f"{c['label']}, over the steady mix of its gaits: "
              f"accurate thrust {acc['thrust_n']:+.1f} %, P_in {acc['input_power_w']:+.1f} %, P_h "
              f"{acc['harvested_power_w']:+.1f} %; reference thrust {ref['thrust_n']:+.1f} %, P_in "
              f"{ref['input_power_w']:+.1f} %, P_h {ref['harvested_power_w']:+.1f} %")  # fmt: skip


if __name__ == "__main__":
    main()
