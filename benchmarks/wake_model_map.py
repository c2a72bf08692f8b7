"""The wake's model form over the action range: the prescribed wake against the regularised free wake.

For each pitch amplitude theta0 and frequency f of a grid (or each reduced frequency k, with
``--k``) the strongly coupled tail runs twice at the same R, 8 periods, the last two averaged:
once with the reference's default prescribed wake (convected with U_inf) and once with a free wake
(convected with the local velocity; span symmetry on, the convection core and the frozen far wake
of ``--convection-core`` and ``--free-length``, docs/validation.md). Per point it reports both
runs' thrust, input power, harvest and tip amplitude, the free wake's peak vertex speed, and the
ratios free / prescribed.

    python benchmarks/wake_model_map.py                                   # theta0 {2,5,8,12} x f {3,6,9,13}
    python benchmarks/wake_model_map.py --k 2 4 6 8 11 --theta0 8 --tail bare unimorph
    python benchmarks/wake_model_map.py --help

R defaults to eq. 30's R_opt(f) of the unimorph tail (the bare tail has no circuit). Writes
``--out`` (CSV, one row per point and tail, units in the column names) as it goes and, with
``--plot``, a figure of the ratios; ``--plot-k-sweep`` draws a ``--k`` sweep's loads and the
unimorph's thrust gain over the bare tail against the paper's fig. 7a. ``--from-csv`` redraws the
figures from a CSV without running. ``--workers`` runs points in parallel processes.
"""

from __future__ import annotations

import argparse
import csv
import math
import sys
import time
from concurrent.futures import ProcessPoolExecutor, as_completed
from pathlib import Path

from free_wake_regularisation import run_case as run_free

import piezotail_env as pt

#: The columns compared between the two wakes.
LOADS = ("thrust_n", "input_power_w", "harvested_power_mw", "tip_amplitude_ratio")


def run_prescribed(frequency_hz: float, theta0_deg: float, resistance_ohm: float, cycles: int, piezo: bool):
    """The reference's default run (prescribed wake, default settings); its loads."""
    cfg = pt.TailConfig(piezo=piezo)
    t0 = time.perf_counter()
    s = pt.simulate(cfg, frequency_hz, theta0_deg, resistance_ohm, cycles=cycles, fluid="uvlm").summary()
    return {
        "thrust_n": s["thrust_n"],
        "input_power_w": s["input_power_w"],
        "harvested_power_mw": 1e3 * s["harvested_power_w"],
        "tip_amplitude_ratio": s["tip_amplitude_ratio"],
        # St = f A / U_inf, A the trailing edge's peak-to-peak excursion (A / A_inf times 2 c sin theta0)
        "strouhal_number": frequency_hz
        * 2.0
        * s["tip_amplitude_ratio"]
        * cfg.chord_m
        * math.sin(math.radians(theta0_deg))
        / cfg.freestream_speed_m_s,
        "energy_balance_residual": s["energy_balance_residual"],
        "wall_s": time.perf_counter() - t0,
    }


def run_point(point: dict, args: argparse.Namespace) -> dict:
    """Both wakes at one point; one CSV row."""
    f, th, r, piezo = point["frequency_hz"], point["theta0_deg"], point["resistance_ohm"], point["piezo"]
    pres = run_prescribed(f, th, r, args.cycles, piezo)
    free = run_free(
        f,
        th,
        r,
        args.cycles,
        args.core,
        args.convection_core,
        args.scheme,
        None,
        None,
        args.wake_length,
        args.free_length,
        piezo=piezo,
    )
    cfg = pt.TailConfig()
    row = {
        "tail": "unimorph" if piezo else "bare",
        "theta0_deg": th,
        "frequency_hz": f,
        "reduced_frequency": cfg.reduced_frequency(f),
        "resistance_ohm": r,
        "strouhal_number": pres["strouhal_number"],
        "convection_core_radius_chords": args.convection_core,
        "core_radius_chords": args.core,
        "wake_length_chords": args.wake_length,
        "free_length_chords": args.free_length if args.free_length is not None else args.wake_length,
    }
    for key in LOADS:
        row[f"prescribed_{key}"] = pres[key]
        row[f"free_{key}"] = free.get(key, math.nan)
    for key in ("thrust_n", "harvested_power_mw", "input_power_w"):
        p, q = pres[key], free.get(key, math.nan)
        row[f"free_over_prescribed_{key.rsplit('_', 1)[0]}"] = q / p if p else math.nan
    row["prescribed_energy_balance_residual"] = pres["energy_balance_residual"]
    row["free_energy_balance_residual"] = free.get("energy_balance_residual", math.nan)
    row["free_peak_wake_speed_u_inf"] = free.get("peak_wake_speed_u_inf", math.nan)
    row["free_failed"] = free.get("failed", "")
    row["prescribed_wall_s"] = pres["wall_s"]
    row["free_wall_s"] = free["wall_s"]
    return row


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        description=__doc__.split("\n\n")[0], formatter_class=argparse.RawDescriptionHelpFormatter
    )
    p.add_argument(
        "--theta0",
        type=float,
        nargs="+",
        default=[2.0, 5.0, 8.0, 12.0],
        help="pitch amplitudes (deg, default 2 5 8 12: the env's action range)",
    )
    p.add_argument(
        "--frequency",
        type=float,
        nargs="+",
        default=[3.0, 6.0, 9.0, 13.0],
        help="flapping frequencies (Hz, default 3 6 9 13)",
    )
    p.add_argument(
        "--k",
        type=float,
        nargs="+",
        default=None,
        help="reduced frequencies k = omega c / (2 U_inf) instead of --frequency",
    )
    p.add_argument(
        "--tail",
        choices=("unimorph", "bare"),
        nargs="+",
        default=["unimorph"],
        help="tails run (default unimorph; bare = substrate only, no circuit)",
    )
    p.add_argument(
        "--resistance", type=float, default=None, help="load resistance (Ohm); default eq. 30's R_opt(f)"
    )
    p.add_argument("--cycles", type=int, default=8, help="periods simulated, the last 2 averaged (default 8)")
    p.add_argument(
        "--core",
        type=float,
        default=1e-2,
        help="the free wake's body core radius (fraction of the chord, default 1e-2)",
    )
    p.add_argument(
        "--convection-core",
        type=float,
        default=0.1,
        help="the free wake's convection core radius (fraction of the chord, default 0.1)",
    )
    p.add_argument("--scheme", choices=("euler", "ab2"), default="euler", help="free-wake convection scheme")
    p.add_argument("--wake-length", type=float, default=3.0, help="wake length (chords, default 3)")
    p.add_argument(
        "--free-length",
        type=float,
        default=None,
        help="free near wake (chords); beyond it the wake is frozen (default: all free)",
    )
    p.add_argument("--workers", type=int, default=1, help="parallel processes (default 1)")
    p.add_argument("--out", type=Path, default=Path("wake_model_map.csv"), help="CSV written")
    p.add_argument("--plot", type=Path, default=None, help="also draw the free/prescribed ratios (PNG)")
    p.add_argument(
        "--plot-k-sweep",
        type=Path,
        default=None,
        metavar="PNG",
        help="also draw thrust, harvest and the unimorph/bare thrust gain against k, both wakes "
        "(for a --k sweep with both tails)",
    )
    p.add_argument(
        "--from-csv",
        type=Path,
        default=None,
        metavar="CSV",
        help="run nothing: read the points from this CSV (one written by --out) and only draw the figures",
    )
    p.add_argument("--no-progress-bar", action="store_true", help="no progress bar")
    return p


def points(args: argparse.Namespace) -> list[dict]:
    """The grid's points, in the order of the CSV."""
    cfg = pt.TailConfig()
    freqs = [cfg.frequency_hz(k) for k in args.k] if args.k else list(args.frequency)
    out = []
    for tail in args.tail:
        for th in args.theta0:
            for f in freqs:
                r = args.resistance if args.resistance is not None else cfg.optimal_resistance_ohm(f)
                out.append(
                    {"piezo": tail == "unimorph", "theta0_deg": th, "frequency_hz": f, "resistance_ohm": r}
                )
    return out


def write(rows: list[dict], path: Path) -> None:
    fields = list(dict.fromkeys(key for r in rows for key in r))
    with open(path, "w", newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=fields)
        writer.writeheader()
        writer.writerows(rows)


def plot(rows: list[dict], path: Path) -> None:
    """Free / prescribed thrust and harvest against frequency, one line per theta0 and tail."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(10, 4), sharex=True)
    groups = sorted({(r["tail"], r["theta0_deg"]) for r in rows})
    for tail, th in groups:
        sel = sorted(
            (r for r in rows if (r["tail"], r["theta0_deg"]) == (tail, th)), key=lambda r: r["frequency_hz"]
        )
        f = [r["frequency_hz"] for r in sel]
        style = "o-" if tail == "unimorph" else "s--"
        axes[0].plot(f, [r["free_over_prescribed_thrust"] for r in sel], style, label=f"{tail}, {th:g} deg")
        if tail == "unimorph":
            axes[1].plot(
                f, [r["free_over_prescribed_harvested_power"] for r in sel], style, label=f"{th:g} deg"
            )
    axes[0].set_ylabel("thrust, free / prescribed wake")
    axes[1].set_ylabel("harvested power, free / prescribed wake")
    for ax in axes:
        ax.axhline(1.0, color="0.5", lw=0.8)
        ax.set_xlabel("flapping frequency f (Hz)")
        ax.legend(fontsize=8)
        ax.grid(alpha=0.3)
    fig.suptitle("Wake model form: the regularised free wake against the prescribed wake (R = R_opt)")
    fig.tight_layout()
    fig.savefig(path, dpi=120)


#: Fig. 7a of the paper: the largest thrust of the unimorph over the bare tail, about 7 at k about 6
PAPER_FIG7A_GAIN = (6.0, 7.0)


def plot_k_sweep(rows: list[dict], path: Path) -> None:
    """Thrust (both tails), harvest and the unimorph / bare thrust against k, prescribed and free."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    by = {t: sorted((r for r in rows if r["tail"] == t), key=lambda r: r["reduced_frequency"])
          for t in ("bare", "unimorph")}  # fmt: skip
    if not by["bare"] or not by["unimorph"]:
        raise SystemExit("--plot-k-sweep needs rows of both tails (--tail bare unimorph)")
    fig, axes = plt.subplots(1, 3, figsize=(13, 4))
    for wake, style in (("prescribed", "s--"), ("free", "o-")):
        for tail, color in (("bare", "C0"), ("unimorph", "C1")):
            sel = by[tail]
            k, t = [r["reduced_frequency"] for r in sel], [r[f"{wake}_thrust_n"] for r in sel]
            axes[0].plot(k, t, style, color=color, label=f"{tail}, {wake}")
        uni = by["unimorph"]
        k, h = [r["reduced_frequency"] for r in uni], [r[f"{wake}_harvested_power_mw"] for r in uni]
        axes[1].plot(k, h, style, color="C1", label=wake)
        bare = {round(r["reduced_frequency"], 6): r[f"{wake}_thrust_n"] for r in by["bare"]}
        both = [r for r in uni if round(r["reduced_frequency"], 6) in bare]
        gain = [r[f"{wake}_thrust_n"] / bare[round(r["reduced_frequency"], 6)] for r in both]
        color = "C2" if wake == "free" else "C3"
        axes[2].plot([r["reduced_frequency"] for r in both], gain, style, color=color, label=wake)
    axes[2].plot(*PAPER_FIG7A_GAIN, "k*", ms=12, label="paper, fig. 7a (largest gain)")
    axes[0].set_ylabel("mean thrust (N)")
    axes[1].set_ylabel("harvested power (mW), unimorph")
    axes[2].set_ylabel("thrust, unimorph / bare")
    for ax in axes:
        ax.set_xlabel("reduced frequency k")
        ax.legend(fontsize=8)
        ax.grid(alpha=0.3)
    th = sorted({r["theta0_deg"] for r in rows})
    amplitudes = ", ".join(f"{t:g}" for t in th)
    fig.suptitle(f"Prescribed (dashed) and free (solid) wake, theta0 = {amplitudes} deg, R = R_opt")
    fig.tight_layout()
    fig.savefig(path, dpi=120)


def read(path: Path) -> list[dict]:
    """Rows of a CSV written by :func:`write`: numbers as floats, the rest ("tail") as text."""

    def value(text: str) -> float | str:
        try:
            return float(text)
        except ValueError:
            return text

    with open(path, newline="") as fh:
        return [{key: value(v) for key, v in r.items()} for r in csv.DictReader(fh)]


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    if args.from_csv is not None:
        rows = read(args.from_csv)
        if args.plot is not None:
            plot(rows, args.plot)
        if args.plot_k_sweep is not None:
            plot_k_sweep(rows, args.plot_k_sweep)
        return 0
    if args.workers < 1:
        raise SystemExit(f"--workers must be >= 1, got {args.workers}")
    from tqdm.auto import tqdm

    grid = points(args)
    rows: list[dict] = []
    bar = tqdm(total=len(grid), desc="wake-model points", disable=args.no_progress_bar)
    with ProcessPoolExecutor(max_workers=args.workers) as pool:
        futures = [pool.submit(run_point, p, args) for p in grid]
        for fut in as_completed(futures):
            rows.append(fut.result())
            bar.update()
            order = {(p["piezo"], p["theta0_deg"], p["frequency_hz"]): i for i, p in enumerate(grid)}
            rows.sort(key=lambda r: order[(r["tail"] == "unimorph", r["theta0_deg"], r["frequency_hz"])])
            write(rows, args.out)
    bar.close()
    print("tail | theta0 (deg) | f (Hz) | St | thrust free/pres | harvest free/pres | peak wake speed / U")
    for r in rows:
        print(f"{r['tail']} | {r['theta0_deg']:g} | {r['frequency_hz']:.3g} | {r['strouhal_number']:.3g} | "
              f"{r['free_over_prescribed_thrust']:.3f} | {r['free_over_prescribed_harvested_power']:.3f} | "
              f"{r['free_peak_wake_speed_u_inf']:.3g}")  # fmt: skip
    if args.plot is not None:
        plot(rows, args.plot)
    if args.plot_k_sweep is not None:
        plot_k_sweep(rows, args.plot_k_sweep)
    print(f"wrote {args.out}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
