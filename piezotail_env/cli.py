"""Command line: ``piezotail simulate ...``, ``piezotail modes ...``.

Run ``piezotail --help`` or ``piezotail simulate --help`` for every option.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from piezotail_env._version import __version__
from piezotail_env.config import TailConfig
from piezotail_env.simulate import MAX_FREQUENCY_HZ, simulate
from piezotail_env.solvers.base import SolverError
from piezotail_env.solvers.registry import FIDELITIES, FLUID_MODELS, WAKE_MODELS, fidelity_info

__all__ = ["main", "build_parser"]


def _tail_options(p: argparse.ArgumentParser) -> None:
    g = p.add_argument_group("tail (defaults: the paper's Table 1 unimorph)")
    g.add_argument(
        "--bare",
        action="store_true",
        help="bare substrate beam (no PZT layer, no circuit): the paper's 'bare beam'",
    )
    g.add_argument("--rigid", action="store_true", help="inextensible rigid plate (no deformation)")
    g.add_argument(
        "--ei",
        type=float,
        default=None,
        metavar="N_M2",
        help="override the bending stiffness EI in N m^2 (default: eq. 18, 0.0411; the "
        "paper's text quotes 0.044)",
    )
    g.add_argument(
        "--damping-ratio",
        type=float,
        default=0.0,
        help="Rayleigh structural damping ratio at the first two in-vacuo modes (default 0)",
    )
    g.add_argument("--n-elements", type=int, default=8, help="Hermite beam elements (default 8)")
    g.add_argument(
        "--speed",
        type=float,
        default=0.33,
        metavar="M_S",
        help="forward swimming speed U_inf in m/s (default 0.33)",
    )


def _config(args: argparse.Namespace) -> TailConfig:
    return TailConfig(
        piezo=not args.bare,
        rigid=args.rigid,
        bending_stiffness_override_n_m2=args.ei,
        damping_ratio=args.damping_ratio,
        n_elements=args.n_elements,
        freestream_speed_m_s=args.speed,
    )


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="piezotail",
        description="Flexible piezoelectric fish tail pitching in water: beam + circuit + UVLM.",
    )
    p.add_argument("--version", action="version", version=f"piezotail {__version__}")
    sub = p.add_subparsers(dest="command", required=True)

    s = sub.add_parser(
        "simulate",
        help="one run at a pitch frequency, amplitude and load; prints the steady-cycle summary",
        description="Simulate the tail pitching theta = theta0 sin(2 pi f t) at its root and print "
        "means over the last cycles. Writes time histories (CSV, units in the column "
        "names) and metadata (JSON) with --out.",
    )
    freq = s.add_mutually_exclusive_group(required=True)
    freq.add_argument(
        "--frequency", type=float, metavar="HZ", help=f"pitch frequency f in Hz, in (0, {MAX_FREQUENCY_HZ:g}]"
    )
    freq.add_argument(
        "--reduced-frequency",
        type=float,
        metavar="K",
        help="reduced frequency k = omega c / (2 U_inf) instead of --frequency",
    )
    s.add_argument(
        "--amplitude",
        type=float,
        default=8.0,
        metavar="DEG",
        help="pitch amplitude theta0 in degrees (default 8, the paper's)",
    )
    s.add_argument(
        "--resistance", type=float, default=2e4, metavar="OHM", help="load resistance R in Ohm (default 2e4)"
    )
    s.add_argument("--cycles", type=int, default=10, help="pitch periods simulated (default 10)")
    s.add_argument(
        "--average-cycles", type=int, default=2, help="final full cycles averaged in the summary (default 2)"
    )
    s.add_argument(
        "--ramp-cycles",
        type=float,
        default=None,
        help="smooth start over this many periods; 0 = the paper's impulsive start "
        "(default: min(2, cycles - average-cycles))",
    )
    s.add_argument(
        "--fluid",
        choices=FLUID_MODELS,
        default="uvlm",
        help="fluid model: 'uvlm' = 3D unsteady vortex lattice, strongly coupled (default); "
        "'none' = in vacuo",
    )
    s.add_argument(
        "--wake",
        choices=WAKE_MODELS,
        default="prescribed",
        help="UVLM wake: 'prescribed' = convected with the free stream (default), "
        "'free' = with the local velocity",
    )
    s.add_argument(
        "--fidelity",
        choices=FIDELITIES,
        default="reference",
        help="solver fidelity (default reference): "
        + "; ".join(f"'{n}' = {fidelity_info(n).summary}" for n in FIDELITIES).replace("%", "%%"),
    )
    s.add_argument(
        "--dt",
        type=float,
        default=None,
        metavar="S",
        help="time step in s (default: the paper's U dt/c = 1/(4Nx+1), at least 96 per period)",
    )
    s.add_argument(
        "--out",
        type=Path,
        default=None,
        metavar="FILE.csv",
        help="write time histories to FILE.csv and metadata + summary to FILE.json",
    )
    s.add_argument("--json", action="store_true", help="print the summary as JSON")
    s.add_argument("--progress", action="store_true", help="show a progress bar")
    _tail_options(s)

    w = sub.add_parser(
        "sweep",
        help="a grid of runs over frequency (or k) and R, in parallel, written to CSV + JSON",
        description="Run simulate over the Cartesian product of frequencies (or reduced frequencies) "
        "and load resistances, in parallel over the cores, with a progress bar. Writes one CSV row "
        "per run (case + steady-cycle summary, units in the column names) and a JSON sidecar.",
    )
    wf = w.add_mutually_exclusive_group(required=True)
    wf.add_argument("--frequencies", type=_floats, metavar="F1,F2,...", help="pitch frequencies in Hz")
    wf.add_argument("--reduced-frequencies", type=_floats, metavar="K1,K2,...", help="reduced frequencies k")
    w.add_argument("--resistances", type=_floats, default=[2e4], metavar="R1,R2,...",
                   help="load resistances in Ohm (default 2e4)")  # fmt: skip
    w.add_argument("--amplitude", type=float, default=8.0, metavar="DEG", help="pitch amplitude (default 8)")
    w.add_argument("--cycles", type=int, default=8, help="pitch periods per run (default 8)")
    w.add_argument("--fluid", choices=FLUID_MODELS, default="uvlm", help="fluid model (default uvlm)")
    w.add_argument("--wake", choices=WAKE_MODELS, default="prescribed", help="UVLM wake model")
    w.add_argument("--workers", type=int, default=None, help="worker processes (default: all cores)")
    w.add_argument("--out", type=Path, required=True, metavar="FILE.csv", help="output CSV (+ .json)")
    _tail_options(w)

    rp = sub.add_parser(
        "reproduce",
        help="regenerate the paper's figures 3, 5-11 and Table 2 (PNG + CSV)",
        description="One sweep over k (bare and unimorph) and R (unimorph) at theta0 = 8 deg, then "
        "every figure as PNG + CSV and reproduce.json (grids, run time) under --out.",
    )
    rp.add_argument("--out", type=Path, required=True, metavar="DIR", help="output directory")
    rp.add_argument("--quick", action="store_true", help="a reduced grid with fewer cycles (minutes)")
    rp.add_argument("--workers", type=int, default=None, help="worker processes (default: all cores)")

    m = sub.add_parser(
        "modes",
        help="in-vacuo natural frequencies of the clamped tail (short and open circuit)",
        description="Natural frequencies of the non-rotating clamped beam in vacuo, with the "
        "electrodes short-circuited (R -> 0) and open (R -> inf).",
    )
    m.add_argument("--count", type=int, default=4, help="number of modes (default 4)")
    _tail_options(m)
    return p


def _floats(text: str) -> list[float]:
    try:
        return [float(x) for x in text.split(",") if x.strip()]
    except ValueError as exc:
        raise argparse.ArgumentTypeError(f"expected comma-separated numbers, got {text!r}") from exc


def _print_table(rows: dict[str, float]) -> None:
    width = max(len(k) for k in rows)
    for k, v in rows.items():
        print(f"  {k:<{width}}  {v:.6g}")


def main(argv: list[str] | None = None) -> int:  # noqa: C901 - one branch per subcommand
    args = build_parser().parse_args(argv)
    try:
        cfg = _config(args) if hasattr(args, "bare") else TailConfig()
        if args.command == "simulate":
            f = args.frequency if args.frequency is not None else cfg.frequency_hz(args.reduced_frequency)
            res = simulate(
                cfg,
                f,
                args.amplitude,
                args.resistance,
                cycles=args.cycles,
                fluid=args.fluid,
                wake=args.wake,
                fidelity=args.fidelity,
                dt=args.dt,
                average_cycles=args.average_cycles,
                ramp_cycles=args.ramp_cycles,
                progress=args.progress,
            )
            summ = res.summary()
            if args.json:
                print(json.dumps(summ, indent=2))
            else:
                print(
                    f"piezotail {__version__}: f = {f:g} Hz (k = {cfg.reduced_frequency(f):.3f}), "
                    f"theta0 = {args.amplitude:g} deg, R = {args.resistance:g} Ohm, fluid = {args.fluid}"
                )
                _print_table(summ)
            if summ["periodicity_error"] > 1e-3:
                print(
                    "piezotail: warning: the last cycles are not yet periodic (periodicity_error "
                    f"{summ['periodicity_error']:.2g}); run more --cycles or a longer --ramp-cycles "
                    "(in vacuo nothing damps the first bending mode)",
                    file=sys.stderr,
                )
            if args.out is not None:
                path = res.to_csv(args.out)
                print(f"wrote {path} and {path.with_suffix('.json')}", file=sys.stderr)
        elif args.command == "sweep":
            from piezotail_env.sweep import run_sweep, write_rows

            if args.frequencies is not None:
                freqs = args.frequencies
            else:
                freqs = [cfg.frequency_hz(k) for k in args.reduced_frequencies]
            cases = [
                {
                    "frequency_hz": f,
                    "load_resistance_ohm": r,
                    "pitch_amplitude_deg": args.amplitude,
                    "cycles": args.cycles,
                    "fluid": args.fluid,
                    "wake": args.wake,
                }  # fmt: skip
                for f in freqs
                for r in args.resistances
            ]
            rows = write_rows(
                run_sweep(cases, base=cfg, workers=args.workers), args.out, {"config": cfg.to_dict()}
            )
            print(f"wrote {rows} and {rows.with_suffix('.json')}", file=sys.stderr)
        elif args.command == "reproduce":
            from piezotail_env.reproduce import reproduce

            meta = reproduce(args.out, quick=args.quick, workers=args.workers)
            print(f"wrote {len(meta['figures'])} figures to {args.out} in {meta['wall_s']:.0f} s "
                  f"({meta['runs']} runs, {meta['failed']} failed)")  # fmt: skip
        elif args.command == "modes":
            from piezotail_env.structure.beam import modal_analysis

            short = modal_analysis(cfg, "short", args.count).frequencies_hz
            opn = modal_analysis(cfg, "open", args.count).frequencies_hz
            print("mode  short_circuit_hz  open_circuit_hz")
            for i, (a, b) in enumerate(zip(short, opn, strict=True), 1):
                print(f"{i:>4}  {a:>16.4f}  {b:>15.4f}")
            if cfg.piezo:
                print(
                    f"EI = {cfg.bending_stiffness_n_m2:.5g} N m^2, m = {cfg.mass_per_length_kg_m:.5g} kg/m, "
                    f"Theta = {cfg.coupling_n_m_per_v:.4g} N m/V, Cp = {cfg.capacitance_f:.4g} F, "
                    f"mass ratio = {cfg.mass_ratio:.1f}"
                )
    except ValueError as exc:
        print(f"piezotail: error: {exc}", file=sys.stderr)
        return 2
    except SolverError as exc:
        print(f"piezotail: the solver failed: {exc}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
