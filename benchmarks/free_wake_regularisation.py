"""The free wake's regularisation on the coupled tail: the vortex cores against the sheet's blow-up.

The free wake of the flexible tail tangles by its third period at k = 6 (docs/validation.md, "The
free wake's stability"). This study runs the strongly coupled unimorph tail with a free wake for a
grid of the two cores the UVLM has,

* ``core_radius``: the core of every Biot-Savart evaluation on the body (its influence matrix and
  the wake's velocity at the collocation points and legs), and
* ``convection_core_radius``: the core of the velocity that convects the wake (its vertices and the
  shed line) only, fixed or (``--viscosity``) grown with each segment's age as a Lamb-Oseen core,

both as fractions of the chord, and reports per run the loads over the last two periods (thrust,
input power, harvest, energy-budget residual) and the sheet's health: the largest vertex speed
over the run and over its last period (in U_inf) and the wake's largest lateral excursion at the
end (m), over the whole sheet and within 2 chords of the trailing edge, against the trailing
edge's.

    python benchmarks/free_wake_regularisation.py --k 6 --core 1e-2 --convection-core 1e-2 5e-2 0.1
    python benchmarks/free_wake_regularisation.py --help

Writes ``--out`` (CSV, one row per run, units in the column names) and prints a table. Each run of
8 periods at the default step takes 1-2 minutes on one core (span symmetry on).
"""

from __future__ import annotations

import argparse
import csv
import math
import sys
import time
from pathlib import Path

import numpy as np

import piezotail_env as pt
from piezotail_env.fluid.uvlm.solver import DEFAULT_WAKE_LENGTH_CHORDS
from piezotail_env.fluid.uvlm.wake_models import FreeWake


class RecordingFreeWake(FreeWake):
    """The free wake, keeping the largest vertex speed (m/s) of every convection."""

    def __init__(self, **kwargs) -> None:
        super().__init__(**kwargs)
        self.peak_speeds: list[float] = []

    def convect(self, wake, te_line, bound_segments, speed, dt, core2):
        out = super().convect(wake, te_line, bound_segments, speed, dt, core2)
        self.peak_speeds.append(self.peak_speed)
        return out


def run_case(
    frequency_hz: float,
    theta0_deg: float,
    resistance_ohm: float,
    cycles: int,
    core: float,
    convection_core: float,
    scheme: str,
    steps_per_period: int | None,
    viscosity: float | None = None,
    wake_length_chords: float = DEFAULT_WAKE_LENGTH_CHORDS,
    free_length_chords: float | None = None,
    piezo: bool = True,
    lattice: tuple[int, int] | None = None,
    float32: str = "off",
    stride: int = 1,
) -> dict[str, float]:
    """One coupled free-wake run of the unimorph (or, ``piezo=False``, the bare) tail; its row of the
    study (see the module docstring)."""
    cfg = pt.TailConfig(piezo=piezo)
    if lattice is not None:
        cfg = cfg.replace(n_chordwise=lattice[0], n_spanwise=lattice[1])
    f = float(frequency_hz)
    dt = pt.default_time_step(cfg, f) if steps_per_period is None else 1.0 / (f * steps_per_period)
    free_rows = None
    if free_length_chords is not None:  # rows of U dt
        free_rows = max(
            1, math.ceil(free_length_chords * cfg.chord_m / (cfg.freestream_speed_m_s * dt) - 1e-9)
        )
    conv = RecordingFreeWake(
        span_symmetry=True, scheme=scheme, core_growth_viscosity=viscosity, free_rows=free_rows,
        single_precision=float32 != "off", stride=stride,
    )  # fmt: skip
    uvlm = {
        "core_radius": core,
        "convection_core_radius": convection_core,
        "wake": conv,
        "wake_length_chords": wake_length_chords,
        "far_wake_single_precision": float32 == "all",
    }
    t0 = time.perf_counter()
    try:
        res = pt.simulate(
            cfg,
            f,
            theta0_deg,
            resistance_ohm,
            cycles=cycles,
            fluid="uvlm",
            wake="free",
            dt=dt,
            solver_options={"uvlm_options": uvlm},
        )
    except (RuntimeError, FloatingPointError, np.linalg.LinAlgError) as exc:  # a run that blows up
        return {"failed": f"{type(exc).__name__}: {exc}"[:200], "wall_s": time.perf_counter() - t0}
    wall = time.perf_counter() - t0
    s = res.summary()
    u = cfg.freestream_speed_m_s
    speeds = np.asarray(conv.peak_speeds) / u
    per_period = int(round(res.period_s / res.dt))
    verts = res.wake_vertices
    lateral = near = math.nan
    if verts is not None and verts.size:
        z = np.abs(verts[..., 2])
        lateral = float(z.max())
        # the near wake, within 2 chords of the trailing edge (the far end of a truncated free sheet
        # carries the net shed circulation and rolls up on its own)
        near = float(z[verts[..., 0] < 3.0 * cfg.chord_m].max(initial=0.0))
    return {
        "failed": "",
        "wall_s": wall,
        "thrust_n": s["thrust_n"],
        "input_power_w": s["input_power_w"],
        "harvested_power_mw": 1e3 * s["harvested_power_w"],
        "tip_amplitude_ratio": s["tip_amplitude_ratio"],
        "energy_balance_residual": s["energy_balance_residual"],
        "periodicity_error": s["periodicity_error"],
        "peak_wake_speed_u_inf": float(speeds.max()),
        "last_period_peak_wake_speed_u_inf": float(speeds[-per_period:].max()),
        "wake_lateral_excursion_m": lateral,
        "near_wake_lateral_excursion_m": near,
        "te_excursion_m": 0.5
        * s["tip_amplitude_ratio"]
        * 2.0
        * cfg.chord_m
        * math.sin(math.radians(theta0_deg)),
    }


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        description=__doc__.split("\n\n")[0],
        formatter_class=argparse.RawDescriptionHelpFormatter,
        epilog="Cores are fractions of the chord; every combination of --core and --convection-core is run.",
    )
    p.add_argument("--k", type=float, default=6.0, help="reduced frequency k = omega c / U_inf (default 6)")
    p.add_argument("--theta0", type=float, default=8.0, help="pitch amplitude (deg, default 8)")
    p.add_argument("--resistance", type=float, default=2e4, help="load resistance (Ohm, default 2e4)")
    p.add_argument("--cycles", type=int, default=8, help="periods simulated, the last 2 averaged (default 8)")
    p.add_argument(
        "--core",
        type=float,
        nargs="+",
        default=[1e-2],
        help="body core radii (fractions of the chord, default 1e-2, the free wake's default)",
    )
    p.add_argument(
        "--convection-core",
        type=float,
        nargs="+",
        default=[1e-2, 3e-2, 1e-1],
        help="wake-convection core radii (fractions of the chord, default 1e-2 3e-2 1e-1)",
    )
    p.add_argument("--scheme", choices=FreeWake.SCHEMES, default="euler", help="wake convection scheme")
    p.add_argument(
        "--steps-per-period",
        type=int,
        default=None,
        help="time steps per period (default: the solver's default step, 96 per period at k = 6)",
    )
    p.add_argument(
        "--viscosity",
        type=float,
        default=None,
        help="grow each wake segment's convection core with its age as a Lamb-Oseen core with this "
        "kinematic viscosity (m^2/s; water at 20 C: 1e-6); default: no growth",
    )
    p.add_argument(
        "--wake-length",
        type=float,
        default=DEFAULT_WAKE_LENGTH_CHORDS,
        help=f"wake kept behind the trailing edge (chords, default {DEFAULT_WAKE_LENGTH_CHORDS:g})",
    )
    p.add_argument(
        "--free-length",
        type=float,
        default=None,
        help="free near wake (chords); the wake beyond it is frozen and moves with U_inf (FreeWake's "
        "free_rows). Default: the whole wake is free",
    )
    p.add_argument(
        "--lattice",
        type=int,
        nargs=2,
        metavar=("NX", "NY"),
        default=None,
        help="bound lattice N_x N_y (default: Table 1's 8 x 10)",
    )
    p.add_argument(
        "--float32",
        choices=("off", "convection", "all"),
        default="off",
        help="the far wake in float32: off (default), for the wake's convection only, or for the "
        "convection and the body (the default of wake='free')",
    )
    p.add_argument(
        "--stride",
        type=int,
        default=1,
        help="free lines per velocity evaluation (FreeWake's stride; default 1 = every line)",
    )
    p.add_argument("--out", type=Path, default=Path("free_wake_regularisation.csv"), help="CSV written")
    p.add_argument("--no-progress-bar", action="store_true", help="no progress bar")
    return p


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    from tqdm.auto import tqdm

    grid = [(c, cc) for c in args.core for cc in args.convection_core]
    rows = []
    for core, conv_core in tqdm(grid, desc="free-wake runs", disable=args.no_progress_bar):
        row = {
            "k": args.k,
            "theta0_deg": args.theta0,
            "resistance_ohm": args.resistance,
            "cycles": args.cycles,
            "scheme": args.scheme,
            "steps_per_period": args.steps_per_period or "default",
            "core_radius_chords": core,
            "convection_core_radius_chords": conv_core,
            "core_growth_viscosity_m2_s": args.viscosity or 0.0,
            "wake_length_chords": args.wake_length,
            "free_length_chords": args.free_length if args.free_length is not None else args.wake_length,
            "lattice": "x".join(map(str, args.lattice)) if args.lattice else "8x10",
            "float32": args.float32,
            "stride": args.stride,
        }
        row.update(
            run_case(
                pt.TailConfig().frequency_hz(args.k),
                args.theta0,
                args.resistance,
                args.cycles,
                core,
                conv_core,
                args.scheme,
                args.steps_per_period,
                args.viscosity,
                args.wake_length,
                args.free_length,
                lattice=tuple(args.lattice) if args.lattice else None,
                float32=args.float32,
                stride=args.stride,
            )
        )
        rows.append(row)
        fields = list(dict.fromkeys(key for r in rows for key in r))  # the union, in first-seen order
        with open(args.out, "w", newline="") as fh:
            writer = csv.DictWriter(fh, fieldnames=fields)
            writer.writeheader()
            writer.writerows(rows)
    cols = [
        "core_radius_chords",
        "convection_core_radius_chords",
        "thrust_n",
        "input_power_w",
        "harvested_power_mw",
        "peak_wake_speed_u_inf",
        "last_period_peak_wake_speed_u_inf",
        "near_wake_lateral_excursion_m",
        "wall_s",
    ]
    print(" | ".join(cols))
    for r in rows:
        print(
            " | ".join(
                f"{r[c]:.4g}" if isinstance(r.get(c), float) else str(r.get(c, r.get("failed"))) for c in cols
            )
        )
    print(f"wrote {args.out}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
