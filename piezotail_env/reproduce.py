"""``piezotail reproduce``: the paper's figures 3-11 and Table 2 from one command.

One sweep over reduced frequency k (bare and unimorph) and load resistance R (unimorph) feeds every
figure but fig. 4 (four runs of their own that keep the wake); each figure is written as a PNG and
a CSV (units in the column names) under ``out/``, with ``reproduce.json`` holding the
configuration, the grids and the run time. ``quick=True`` runs a reduced grid (the test suite uses
it); ``wake="free"`` runs every UVLM case with the converged free wake (docs/validation.md) instead of
the prescribed default.
"""

from __future__ import annotations

import csv
import json
import math
import time
import warnings
from pathlib import Path

import numpy as np

from piezotail_env.cluster import engine, require_distributed, resolve_workers
from piezotail_env.config import TailConfig
from piezotail_env.sweep import default_workers, run_sweep, write_rows

__all__ = ["reproduce", "PAPER_REDUCED_FREQUENCIES", "PAPER_RESISTANCES"]

#: Reduced frequencies of the sweep: the paper's range 1.7-11.1 (2-13 Hz), including the values it
#: discusses (2.17, 2.6, 3.8, 4, 5.2, 6, 7) and 6.7 Hz (k = 5.74, Table 2).
PAPER_REDUCED_FREQUENCIES = (1.7136, 2.17, 2.6, 3.0, 3.8, 4.0, 4.5, 5.2, 5.7406, 6.0, 7.0, 8.0, 9.5, 11.1384)
#: Load resistances of the R sweep (Ohm); R_opt(f) of eq. 30 is added per frequency.
PAPER_RESISTANCES = (1e2, 1e3, 1e4, 2e4, 5e4, 1e5, 1e6, 1e7, 1e8)
#: The paper's R for the bare/unimorph comparisons (figs. 4-7, 10).
R_COMPARE = 2e4


def _grid(quick: bool) -> tuple[tuple[float, ...], tuple[float, ...], int]:
    if quick:
        return (1.7136, 4.0, 5.2, 11.1384), (1e3, 2e4, 1e8), 4
    return PAPER_REDUCED_FREQUENCIES, PAPER_RESISTANCES, 8


def _cases(cfg: TailConfig, ks, rs, cycles: int, fluid: str, wake: str = "prescribed") -> list[dict]:
    cases = []
    for k in ks:
        f = cfg.frequency_hz(k)
        common = {"frequency_hz": f, "pitch_amplitude_deg": 8.0, "cycles": cycles, "fluid": fluid,
                  "average_cycles": 2, "ramp_cycles": 1.0, "reduced_frequency_nominal": k}  # fmt: skip
        if fluid == "uvlm" and wake != "prescribed":
            common["wake"] = wake
        cases.append({**common, "piezo": False, "load_resistance_ohm": R_COMPARE})
        r_opt = cfg.optimal_resistance_ohm(f)
        for r in sorted(set(rs) | {r_opt}):
            cases.append({**common, "piezo": True, "load_resistance_ohm": r, "is_r_opt": r == r_opt})
    return cases


#: fig. 4's reduced frequencies (the paper's) and load
FIG4_REDUCED_FREQUENCIES = (2.17, 3.8)
FIG4_RESISTANCE_OHM = 2e4


def _wake_figure(
    cfg: TailConfig, out: Path, cycles: int, workers, progress: bool, plt, save, resume: bool = False,
    client=None, timings: dict | None = None, wake: str = "prescribed",
) -> None:  # fmt: skip
    """Fig. 4: the wake's ring circulation over the sheet (downstream distance x span), bare vs
    unimorph at k = 2.17 and 3.8, R = 20 kOhm, after ``cycles`` periods (reference fidelity);
    PNG of four surface plots and a long-format CSV. The runs' wall time (s) goes to
    ``timings["fig04_runs"]``."""
    cases = [{"piezo": piezo, "frequency_hz": cfg.frequency_hz(k), "pitch_amplitude_deg": 8.0,
              "load_resistance_ohm": FIG4_RESISTANCE_OHM, "cycles": cycles, "fluid": "uvlm"}
             for k in FIG4_REDUCED_FREQUENCIES for piezo in (False, True)]  # fmt: skip
    if wake != "prescribed":
        for c in cases:
            c["wake"] = wake
    journal = out / "fig04.partial.jsonl"
    t0 = time.perf_counter()
    rows = run_sweep(cases, workers=workers, progress=progress, histories=("time_s",), desc="fig. 4 wakes",
                     journal=journal, resume=resume, client=client)  # fmt: skip
    if timings is not None:
        timings["fig04_runs"] = time.perf_counter() - t0
        timings["fig04_run_s_sum"] = sum(r.get("wall_s", 0.0) for r in rows)
    fig = plt.figure(figsize=(11, 8))
    table = []
    for i, (case, row) in enumerate(zip(cases, rows, strict=True)):
        if "wake_circulation_m2_s" not in row:
            continue
        gam = np.asarray(row["wake_circulation_m2_s"])
        verts = np.asarray(row["wake_vertices_m"])
        x = 0.25 * (verts[1:, 1:, 0] + verts[1:, :-1, 0] + verts[:-1, 1:, 0] + verts[:-1, :-1, 0])
        y = 0.25 * (verts[1:, 1:, 1] + verts[1:, :-1, 1] + verts[:-1, 1:, 1] + verts[:-1, :-1, 1])
        x_te = x - cfg.chord_m
        ax = fig.add_subplot(2, 2, i + 1, projection="3d")
        ax.plot_surface(x_te / cfg.chord_m, y / cfg.span_m, gam, cmap="coolwarm", linewidth=0)
        tail = "unimorph" if case["piezo"] else "bare"
        k = cfg.reduced_frequency(case["frequency_hz"])
        ax.set(xlabel="(X - c) / c", ylabel="Y / b", zlabel="Gamma (m^2/s)", title=f"{tail}, k = {k:.2f}")
        for (m, j), g in np.ndenumerate(gam):
            table.append([tail, k, m, j, x[m, j], y[m, j], g])
    fig.suptitle(f"fig. 4: wake ring circulation after {cycles} periods (R = 20 kOhm, 8 deg)")
    save(fig, "fig04_wake_circulation")
    _write_csv(out / "fig04_wake_circulation.csv",
               ["tail", "reduced_frequency", "ring_row_newest_first", "span_index", "x_m", "y_m",
                "circulation_m2_s"], table)  # fmt: skip
    journal.unlink(missing_ok=True)


def _write_csv(path: Path, header: list[str], rows: list[list]) -> None:
    with path.open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(header)
        w.writerows(rows)


def reproduce(out: str | Path, quick: bool = False, workers: int | None = None, progress: bool = True,
              fluid: str = "uvlm", resume: bool = False, client=None,
              wake: str = "prescribed") -> dict:  # fmt: skip
    """Run the sweep and write every figure; returns the metadata written to reproduce.json.

    The runs go to one engine for the whole call (:func:`piezotail_env.sweep.run_sweep`'s: this
    process for one worker, a Dask ``LocalCluster`` of ``workers`` processes, or the cluster of
    ``client``). Every finished run is journalled under ``out`` (``sweep.partial.jsonl``,
    ``fig04.partial.jsonl``) as it ends; with ``resume`` the runs of an interrupted call are taken
    from there. ``reproduce.json`` records the wall times (s) of the cluster's start, the runs, and
    the figures and files written here (``timings_s``).

    :param wake: the UVLM wake of every run, "prescribed" (default) or "free" (the converged free
        wake of :func:`~piezotail_env.fluid.uvlm.wake_models.free_wake_options`)."""
    from piezotail_env.solvers.registry import WAKE_MODELS

    if wake not in WAKE_MODELS:
        raise ValueError(f"wake must be one of {WAKE_MODELS}, got {wake!r}")
    t0 = time.perf_counter()
    n, note = resolve_workers(workers, default_workers())
    if note and client is None:
        warnings.warn(note, stacklevel=2)
    if client is None and n > 1:
        require_distributed(f"reproduce on {n} workers")
    with engine(n, client) as c:
        timings = {"cluster_start": time.perf_counter() - t0}
        meta = _reproduce(Path(out), quick, n, progress, fluid, resume, c, timings, wake)
    meta["timings_s"]["total"] = meta["wall_s"] = time.perf_counter() - t0
    meta["workers"] = n if client is None else len(client.nthreads())
    (Path(out) / "reproduce.json").write_text(json.dumps(meta, indent=2))
    return meta


def _reproduce(out: Path, quick: bool, workers: int, progress: bool, fluid: str, resume: bool, client,  # noqa: C901 - one block per figure, in the paper's order, read top to bottom
               timings: dict, wake: str = "prescribed") -> dict:  # fmt: skip
    """:func:`reproduce` on an engine that is running (``client`` None: this process)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out.mkdir(parents=True, exist_ok=True)
    cfg = TailConfig()
    ks, rs, cycles = _grid(quick)
    cases = _cases(cfg, ks, rs, cycles, fluid, wake)
    hist_keys = ("time_s", "tip_slope_rad", "thrust_coefficient", "lateral_force_coefficient",
                 "power_coefficient", "voltage_v")  # fmt: skip
    for c in cases:  # simulate() does not take these bookkeeping keys
        c.setdefault("is_r_opt", False)
    t0 = time.perf_counter()
    sim_cases = [{k: v for k, v in c.items() if k not in ("reduced_frequency_nominal", "is_r_opt")}
                 for c in cases]  # fmt: skip
    rows = run_sweep(sim_cases, workers=workers, progress=progress,
                     histories=hist_keys if fluid != "none" else hist_keys[:2] + ("voltage_v",),
                     desc="reproduce", journal=out / "sweep.partial.jsonl", resume=resume,
                     client=client)  # fmt: skip
    wall = time.perf_counter() - t0
    timings["sweep_runs"] = wall
    timings["sweep_run_s_sum"] = sum(r.get("wall_s", 0.0) for r in rows)
    t_files = time.perf_counter()
    for c, r in zip(cases, rows, strict=True):
        r["case"]["reduced_frequency_nominal"] = c["reduced_frequency_nominal"]
        r["case"]["is_r_opt"] = c["is_r_opt"]
    write_rows(rows, out / "sweep.csv", {"config": cfg.to_dict(), "wall_s": wall})
    (out / "sweep.partial.jsonl").unlink(missing_ok=True)
    ok = [r for r in rows if "summary" in r]

    def select(piezo: bool, r=None, ropt=False):
        sel = [x for x in ok if x["case"]["piezo"] == piezo]
        if ropt:
            sel = [x for x in sel if x["case"]["is_r_opt"]]
        elif r is not None:
            sel = [x for x in sel if x["case"]["load_resistance_ohm"] == r and not x["case"]["is_r_opt"]]
        return sorted(sel, key=lambda x: x["summary"]["reduced_frequency"])

    figs: dict[str, str] = {}

    def save(fig, name: str) -> None:
        fig.tight_layout()
        fig.savefig(out / f"{name}.png", dpi=120)
        plt.close(fig)
        figs[name] = f"{name}.png"

    # ---- fig. 3: voltage and power vs R for several k (unimorph)
    fig, ax = plt.subplots(1, 2, figsize=(10, 4))
    rows3 = []
    for k in ks:
        sel = [x for x in ok if x["case"]["piezo"] and x["case"]["reduced_frequency_nominal"] == k]
        sel.sort(key=lambda x: x["case"]["load_resistance_ohm"])
        r_ = [x["case"]["load_resistance_ohm"] for x in sel]
        v_ = [x["summary"]["voltage_rms_v"] for x in sel]
        p_ = [x["summary"]["harvested_power_w"] for x in sel]
        ax[0].loglog(r_, v_, "o-", label=f"k = {k:.2f}")
        ax[1].loglog(r_, p_, "o-", label=f"k = {k:.2f}")
        rows3 += [[k, a, b, c] for a, b, c in zip(r_, v_, p_, strict=True)]
    ax[0].set(xlabel="R (Ohm)", ylabel="V_rms (V)", title="fig. 3a: voltage")
    ax[1].set(xlabel="R (Ohm)", ylabel="mean power (W)", title="fig. 3b: harvested power")
    ax[0].legend(fontsize=7)
    save(fig, "fig03_voltage_power_vs_R")
    _write_csv(
        out / "fig03_voltage_power_vs_R.csv",
        ["reduced_frequency", "load_resistance_ohm", "voltage_rms_v", "harvested_power_w"],
        rows3,
    )

    # ---- figs. 5, 7, 10: bare vs unimorph vs k at R = 2e4
    bare, uni = select(False, R_COMPARE), select(True, R_COMPARE)
    keys = (
        "max_wake_circulation",
        "thrust_coefficient",
        "power_coefficient",
        "propulsive_efficiency",
        "tip_amplitude_ratio",
        "te_slope_amplitude_rad",
        "lateral_force_coefficient_amplitude",
    )
    rows_k = [["bare" if not x["case"]["piezo"] else "unimorph", x["summary"]["reduced_frequency"]]
              + [x["summary"][k] for k in keys] for x in bare + uni]  # fmt: skip
    _write_csv(out / "fig05_07_10_bare_vs_unimorph.csv",
               ["tail", "reduced_frequency", "max_wake_circulation_m2_s", "thrust_coefficient",
                "power_coefficient", "propulsive_efficiency", "tip_amplitude_ratio",
                "te_slope_amplitude_rad", "lateral_force_coefficient_amplitude"], rows_k)  # fmt: skip

    def vs_k(ax_, key, label):
        for sel, name, st in ((bare, "bare", "s--"), (uni, "unimorph", "o-")):
            ax_.plot([x["summary"]["reduced_frequency"] for x in sel], [x["summary"][key] for x in sel],
                     st, label=name)  # fmt: skip
        ax_.set(xlabel="k", ylabel=label)
        ax_.legend()

    fig, ax = plt.subplots(figsize=(5, 4))
    vs_k(ax, "max_wake_circulation", "max |wake circulation| (m^2/s)")
    ax.set_title("fig. 5: maximum wake circulation")
    save(fig, "fig05_max_wake_circulation")
    fig, ax = plt.subplots(1, 3, figsize=(13, 4))
    vs_k(ax[0], "thrust_coefficient", "C_T")
    vs_k(ax[1], "power_coefficient", "C_P")
    vs_k(ax[2], "propulsive_efficiency", "eta")
    ax[0].axhline(0, color="k", lw=0.5)
    fig.suptitle("fig. 7: thrust, power coefficient, efficiency (R = 20 kOhm)")
    save(fig, "fig07_thrust_power_efficiency")
    fig, ax = plt.subplots(1, 2, figsize=(10, 4))
    vs_k(ax[0], "tip_amplitude_ratio", "A / A_inf")
    vs_k(ax[1], "te_slope_amplitude_rad", "TE slope amplitude (rad)")
    fig.suptitle("fig. 10: trailing-edge amplitude and slope")
    save(fig, "fig10_amplitude_slope")

    # ---- fig. 6: time histories at k = 4 (R = 2e4)
    k6 = min(ks, key=lambda k: abs(k - 4.0))
    fig, ax = plt.subplots(3, 1, figsize=(7, 8), sharex=True)
    rows6 = []
    for sel, name in ((bare, "bare"), (uni, "unimorph")):
        x = [y for y in sel if y["case"]["reduced_frequency_nominal"] == k6]
        if not x or "histories" not in x[0] or "thrust_coefficient" not in x[0]["histories"]:
            continue
        h = x[0]["histories"]
        ts = np.asarray(h["time_s"]) * cfg.freestream_speed_m_s / cfg.chord_m
        for a, key in zip(ax, ("lateral_force_coefficient", "thrust_coefficient", "power_coefficient"),
                          strict=True):  # fmt: skip
            a.plot(ts, h[key], label=name)
            a.set_ylabel(key.replace("_coefficient", "").replace("lateral_force", "C_L").replace(
                "thrust", "C_T").replace("power", "C_P"))  # fmt: skip
        rows6 += [[name, a, b, c, d] for a, b, c, d in zip(ts, h["lateral_force_coefficient"],
                  h["thrust_coefficient"], h["power_coefficient"], strict=True)]  # fmt: skip
    ax[0].legend()
    ax[-1].set_xlabel("U t / c")
    fig.suptitle(f"fig. 6: force and power coefficients at k = {k6:.2f}")
    save(fig, "fig06_time_histories_k4")
    _write_csv(out / "fig06_time_histories_k4.csv",
               ["tail", "nondimensional_time", "lateral_force_coefficient", "thrust_coefficient",
                "power_coefficient"], rows6)  # fmt: skip

    # ---- fig. 8: eq. 30 vs simulated power vs R at k = 5.2 and 11.14
    fig, ax = plt.subplots(1, 2, figsize=(10, 4))
    rows8 = []
    for a, k in zip(ax, (5.2, ks[-1]), strict=True):
        sel = sorted([x for x in ok if x["case"]["piezo"] and x["case"]["reduced_frequency_nominal"] == k],
                     key=lambda x: x["case"]["load_resistance_ohm"])  # fmt: skip
        r_ = [x["case"]["load_resistance_ohm"] for x in sel]
        a.loglog(r_, [x["summary"]["harvested_power_w"] for x in sel], "o", label="simulated")
        a.loglog(r_, [x["summary"]["harvested_power_eq29_w"] for x in sel], "-", label="eq. 29/30")
        a.set(xlabel="R (Ohm)", ylabel="mean power (W)", title=f"fig. 8: k = {k:.2f}")
        a.legend()
        rows8 += [[k, x["case"]["load_resistance_ohm"], x["summary"]["harvested_power_w"],
                   x["summary"]["harvested_power_eq29_w"]] for x in sel]  # fmt: skip
    save(fig, "fig08_analytic_vs_simulated_power")
    _write_csv(out / "fig08_analytic_vs_simulated_power.csv",
               ["reduced_frequency", "load_resistance_ohm", "harvested_power_w", "harvested_power_eq30_w"],
               rows8)  # fmt: skip

    # ---- fig. 9: tip slope histories at k = 5.2 and 11.14, R = 1e3 and 1e8
    fig, ax = plt.subplots(figsize=(7, 4))
    rows9 = []
    for k in (5.2, ks[-1]):
        for r in (1e3, 1e8):
            x = [y for y in ok if y["case"]["piezo"] and y["case"]["reduced_frequency_nominal"] == k
                 and y["case"]["load_resistance_ohm"] == r and "histories" in y]  # fmt: skip
            if not x:
                continue
            h = x[0]["histories"]
            ts = np.asarray(h["time_s"]) * cfg.freestream_speed_m_s / cfg.chord_m
            ax.plot(ts - ts[0], h["tip_slope_rad"], label=f"k = {k:.2f}, R = {r:.0e}")
            rows9 += [[k, r, a, b] for a, b in zip(ts, h["tip_slope_rad"], strict=True)]
    ax.set(xlabel="U t / c (from the start of the last cycles)", ylabel="TE slope (rad)",
           title="fig. 9: trailing-edge slope")  # fmt: skip
    ax.legend(fontsize=8)
    save(fig, "fig09_tip_slope_history")
    _write_csv(
        out / "fig09_tip_slope_history.csv",
        ["reduced_frequency", "load_resistance_ohm", "nondimensional_time", "tip_slope_rad"],
        rows9,
    )

    # ---- fig. 11: input, propulsive, harvested power vs k and R
    fig, ax = plt.subplots(1, 3, figsize=(14, 4))
    rows11 = []
    for r in rs:
        sel = select(True, r)
        kk = [x["summary"]["reduced_frequency"] for x in sel]
        for a, key in zip(ax, ("input_power_w", "propulsive_power_w", "harvested_power_w"), strict=True):
            a.semilogy(kk, [max(abs(x["summary"][key]), 1e-12) for x in sel], "o-", label=f"R = {r:.0e}")
        rows11 += [
            [
                x["summary"]["reduced_frequency"],
                r,
                x["summary"]["input_power_w"],
                x["summary"]["propulsive_power_w"],
                x["summary"]["harvested_power_w"],
            ]
            for x in sel
        ]
    for a, t in zip(ax, ("input power (W)", "|propulsive power| (W)", "harvested power (W)"), strict=True):
        a.set(xlabel="k", ylabel=t)
    ax[0].legend(fontsize=7)
    fig.suptitle("fig. 11: power balance of the unimorph tail")
    save(fig, "fig11_power_balance")
    _write_csv(out / "fig11_power_balance.csv",
               ["reduced_frequency", "load_resistance_ohm", "input_power_w", "propulsive_power_w",
                "harvested_power_w"], rows11)  # fmt: skip

    # ---- fig. 4: wake circulation of the bare and the unimorph tail at k = 2.17 and 3.8 (R = 2e4)
    if fluid != "none":
        _wake_figure(cfg, out, 4 if quick else 8, workers, progress, plt, save, resume, client, timings, wake)

    # ---- Table 2: harvested power at 2 Hz and 6.7 Hz
    t2 = []
    for f_hz in (2.0, 6.7):
        k = min(ks, key=lambda kk: abs(kk - cfg.reduced_frequency(f_hz)))
        sel = [x for x in ok if x["case"]["piezo"] and x["case"]["reduced_frequency_nominal"] == k]
        if not sel:
            continue
        best = max(sel, key=lambda x: x["summary"]["harvested_power_w"])
        ropt = [x for x in sel if x["case"]["is_r_opt"]]
        t2.append([cfg.frequency_hz(k), k, best["case"]["load_resistance_ohm"],
                   best["summary"]["harvested_power_w"] * 1e6,
                   ropt[0]["summary"]["harvested_power_w"] * 1e6 if ropt else math.nan])  # fmt: skip
    _write_csv(out / "table2_harvested_power.csv",
               ["frequency_hz", "reduced_frequency", "best_load_resistance_ohm", "best_mean_power_uw",
                "power_at_eq30_r_opt_uw"], t2)  # fmt: skip

    timings["figures_and_files"] = time.perf_counter() - t_files - timings.get("fig04_runs", 0.0)
    return {"config": cfg.to_dict(), "reduced_frequencies": list(ks), "resistances_ohm": list(rs),
            "cycles": cycles, "fluid": fluid, "wake": wake, "runs": len(rows), "failed": len(rows) - len(ok),
            "figures": figs, "quick": quick, "timings_s": timings}  # fmt: skip
