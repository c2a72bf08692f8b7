"""Where the cruise task's optimum lies and how it moves with the target speed (docs/tasks.md).

``python benchmarks/cruise_landscape.py --out docs/data/cruise_landscape.csv`` (``--from-csv`` that
file re-prints the table without running)

1. The steady landscape on the accurate fidelity at five swimming speeds: every (theta_0, f) of a
   grid at R = R_opt(f), 8 cycles, the last 2 averaged, at the environment's time step for that
   speed: mean thrust, input power and harvest (360 runs, about 3 minutes on 2 cores).
2. For each target speed U*, the gait that holds it at the least net power: the steady thrust
   (interpolated linearly in U, theta_0 and f) equal to the body's drag D_ref (U* / U_ref)^2
   within 1 %, the input power less the harvest least; beside it the cheapest gait at 13 Hz (the
   hand-written rule's frequency). Printed as a table.
3. The steady headroom over the rule's frequency: the net power that the cheapest gait saves over
   the cheapest 13 Hz gait, averaged over targets uniform on the task's range (41 targets), and
   what that saving is worth to the task's return over an episode (its effort weight, per 0.1 s,
   over 4.8 s): what a policy could gain over one at 13 Hz once every target is held, transients
   left out.
"""

from __future__ import annotations

import argparse
import csv
import itertools
from pathlib import Path

import numpy as np
from scipy.interpolate import RegularGridInterpolator

import piezotail_env as pt
from piezotail_env.sweep import run_sweep
from piezotail_env.tasks import make_task

SPEEDS_M_S = (0.2, 0.26, 0.33, 0.4, 0.47)
AMPLITUDES_DEG = (2.0, 4.0, 6.0, 8.0, 10.0, 12.0)
FREQUENCIES_HZ = tuple(float(f) for f in range(2, 14))
TARGETS_M_S = (0.22, 0.26, 0.30, 0.34, 0.38, 0.42)
COLUMNS = ("flow_speed_m_s", "pitch_amplitude_deg", "frequency_hz", "load_resistance_ohm", "thrust_n",
           "input_power_w", "harvested_power_w")  # fmt: skip


def landscape(workers: int) -> list[dict]:
    """The steady cycle of every (U, theta_0, f) of the grid, at R_opt(f)."""
    cfg = pt.TailConfig()
    cases = []
    for u, amp, f in itertools.product(SPEEDS_M_S, AMPLITUDES_DEG, FREQUENCIES_HZ):
        at_u = cfg.replace(freestream_speed_m_s=u)
        cases.append({"freestream_speed_m_s": u, "frequency_hz": f, "pitch_amplitude_deg": amp,
                      "load_resistance_ohm": cfg.optimal_resistance_ohm(f), "cycles": 8, "average_cycles": 2,
                      "ramp_cycles": 2.0, "fluid": "uvlm", "fidelity": "accurate",
                      "dt": 1.0 / (f * pt.steps_per_cycle(at_u, f))})  # fmt: skip
    rows = run_sweep(cases, workers=workers, desc="cruise landscape")
    out = []
    for c, r in zip(cases, rows, strict=True):
        if "error" in r:
            raise RuntimeError(f"case {c} failed: {r['error']}")
        s = r["summary"]
        out.append({"flow_speed_m_s": c["freestream_speed_m_s"],
                    "pitch_amplitude_deg": c["pitch_amplitude_deg"], "frequency_hz": c["frequency_hz"],
                    "load_resistance_ohm": c["load_resistance_ohm"],
                    "thrust_n": s["thrust_n"], "input_power_w": s["input_power_w"],
                    "harvested_power_w": s["harvested_power_w"]})  # fmt: skip
    return out


def _interpolants(rows: list[dict]) -> dict[str, RegularGridInterpolator]:
    axes = (SPEEDS_M_S, AMPLITUDES_DEG, FREQUENCIES_HZ)
    out = {}
    for key in ("thrust_n", "input_power_w", "harvested_power_w"):
        g = np.zeros(tuple(len(a) for a in axes))
        for r in rows:
            idx = tuple(a.index(r[k]) for a, k in zip(axes, COLUMNS[:3], strict=True))
            g[idx] = r[key]
        out[key] = RegularGridInterpolator(axes, g)
    return out


def cheapest_gaits(rows: list[dict], targets: tuple[float, ...] = TARGETS_M_S) -> list[dict]:
    """For each target speed, the cheapest gait that holds it (all frequencies, and 13 Hz only):
    along each frequency of a fine grid the amplitude whose interpolated thrust is the drag (the
    thrust rises monotonically with the amplitude at every grid frequency and speed), and there the
    least net power."""
    task = make_task("cruise")
    u_ref = pt.TailConfig().freestream_speed_m_s
    fn = _interpolants(rows)
    thetas = np.linspace(AMPLITUDES_DEG[0], AMPLITUDES_DEG[-1], 1001)
    out = []
    for u in targets:
        drag = task.body_drag_n * (u / u_ref) ** 2
        gaits = []
        for f in np.linspace(FREQUENCIES_HZ[0], FREQUENCIES_HZ[-1], 221):
            pts = np.stack([np.full(thetas.size, u), thetas, np.full(thetas.size, f)], axis=1)
            thrust = fn["thrust_n"](pts)
            if not thrust[0] <= drag <= thrust[-1]:
                continue
            amp = float(np.interp(drag, thrust, thetas))
            pt_ = np.array([[u, amp, f]])
            gaits.append(
                (float(fn["input_power_w"](pt_)[0] - fn["harvested_power_w"](pt_)[0]), amp, float(f))
            )
        best = min(gaits)
        at13 = min(g for g in gaits if np.isclose(g[2], 13.0))
        out.append({"target_speed_m_s": u, "drag_n": drag, "pitch_amplitude_deg": best[1],
                    "frequency_hz": best[2], "net_power_w": best[0], "13hz_pitch_amplitude_deg": at13[1],
                    "13hz_frequency_hz": 13.0, "13hz_net_power_w": at13[0]})  # fmt: skip
    return out


def steady_headroom(rows: list[dict], n_targets: int = 41) -> dict[str, float]:
    """The mean net power (W) that the cheapest gait saves over the cheapest 13 Hz gait, targets
    uniform on the task's range, and its worth to an episode's return: effort_weight x saving /
    P_ref per :attr:`~piezotail_env.tasks.CruiseTask.REWARD_INTERVAL_S`, over
    ``episode_duration_s``."""
    task = make_task("cruise")
    cfg = pt.TailConfig()
    t_ref = 0.5 * cfg.fluid_density * cfg.freestream_speed_m_s**2 * cfg.span_m * cfg.chord_m
    p_ref = t_ref * cfg.freestream_speed_m_s
    targets = tuple(float(u) for u in np.linspace(*task.target_speed_range, n_targets))
    gaits = cheapest_gaits(rows, targets)
    saving = float(np.mean([g["13hz_net_power_w"] - g["net_power_w"] for g in gaits]))
    at13 = float(np.mean([g["13hz_net_power_w"] for g in gaits]))
    intervals = task.episode_duration_s / task.REWARD_INTERVAL_S
    return {"mean_saving_w": saving, "mean_13hz_net_power_w": at13,
            "return_per_episode": task.effort_weight * saving / p_ref * intervals}  # fmt: skip


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--out", type=Path, default=Path("cruise_landscape.csv"), help="CSV of every run")
    p.add_argument("--workers", type=int, default=2, help="parallel runs (default 2)")
    p.add_argument("--from-csv", type=Path, default=None,
                   help="analyse the runs of this CSV (a previous --out), do not run them")  # fmt: skip
    args = p.parse_args(argv)
    if args.from_csv is not None:
        with args.from_csv.open() as fh:
            rows = [{k: float(v) for k, v in r.items()} for r in csv.DictReader(fh)]
    else:
        rows = landscape(args.workers)
        args.out.parent.mkdir(parents=True, exist_ok=True)
        with args.out.open("w", newline="") as fh:
            w = csv.DictWriter(fh, fieldnames=COLUMNS)
            w.writeheader()
            w.writerows(rows)
        print(f"wrote {args.out}")
    print("| target (m/s) | drag (N) | cheapest gait | net power (W) | cheapest at 13 Hz | net power (W) "
          "| 13 Hz costs |")  # fmt: skip
    print("|---|---|---|---|---|---|---|")
    for r in cheapest_gaits(rows):
        extra = r["13hz_net_power_w"] / r["net_power_w"] - 1.0
        print(
            f"| {r['target_speed_m_s']:.2f} | {r['drag_n']:.3f} | {r['pitch_amplitude_deg']:.1f} deg, "
            f"{r['frequency_hz']:.1f} Hz | {r['net_power_w']:.3f} | {r['13hz_pitch_amplitude_deg']:.1f} deg "
            f"| {r['13hz_net_power_w']:.3f} | +{100 * extra:.0f} % |"
        )
    h = steady_headroom(rows)
    print(f"steady headroom over 13 Hz, targets uniform on the range: {1e3 * h['mean_saving_w']:.1f} mW of "
          f"{1e3 * h['mean_13hz_net_power_w']:.0f} mW net power, worth {h['return_per_episode']:.2f} per "
          "episode of the return")  # fmt: skip


if __name__ == "__main__":
    main()
