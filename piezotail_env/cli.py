"""Command line: ``piezotail simulate ...``, ``piezotail modes ...``.

Run ``piezotail --help`` or ``piezotail simulate --help`` for every option.

Every option is checked before any work: a value out of range, an empty list or an ``--out`` that
cannot be written is a one-line error naming the option and its valid range, exit status 2 (as
argparse's own usage errors). Missing parent folders of ``--out`` are created.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import tempfile
from pathlib import Path
from typing import Any

from piezotail_env._version import __version__
from piezotail_env.cluster import EXTRA_HINT
from piezotail_env.config import TailConfig
from piezotail_env.simulate import MAX_FREQUENCY_HZ, default_time_step, simulate
from piezotail_env.solvers.base import SolverError
from piezotail_env.solvers.registry import FIDELITIES, FLUID_MODELS, WAKE_MODELS, fidelity_info

__all__ = ["main", "build_parser", "MAX_TIME_STEPS"]

#: Ranges that :func:`piezotail_env.simulate.simulate` accepts (checked here first, by option name).
_MAX_AMPLITUDE_DEG = 30.0
_MAX_RESISTANCE_OHM = 1e15
_MAX_CYCLES = 100_000
#: Most time steps of one run: beyond this the histories alone need gigabytes (and days to compute).
MAX_TIME_STEPS = 10_000_000
#: Most worker processes (far above the cores of one machine; a huge count overflowed the pool).
_MAX_WORKERS = 1024
#: Cycles a sweep run averages (simulate's default average_cycles).
_SWEEP_AVERAGE_CYCLES = 2
#: TailConfig fields set by the tail options, so that its errors name the option.
_CONFIG_OPTIONS = {
    "bending_stiffness_override_n_m2": "--ei",
    "damping_ratio": "--damping-ratio",
    "n_elements": "--n-elements",
    "freestream_speed_m_s": "--speed",
}


class _Parser(argparse.ArgumentParser):
    """argparse that reads ``-1e4``, ``-inf`` or ``-1,2`` as a value, not as an unknown option.

    (argparse alone takes only ``-3`` or ``-0.5`` for numbers, and ``--resistance -1e4`` fails with
    "expected one argument"; read as a value, it is refused by the range check with its range.)
    """

    def _parse_optional(self, arg_string: str) -> Any:
        if _is_negative_number_list(arg_string):
            return None  # a positional-like value
        return super()._parse_optional(arg_string)


def _is_negative_number_list(text: str) -> bool:
    if not text.startswith("-") or len(text) < 2:
        return False
    parts = [x for x in text.split(",") if x.strip()]
    try:
        [float(x) for x in parts]
    except ValueError:
        return False
    return bool(parts)


def _fidelity_option(p: argparse.ArgumentParser, what: str) -> None:
    """--fidelity, its choices and their summaries from the solver registry."""
    p.add_argument(
        "--fidelity",
        choices=FIDELITIES,
        default="reference",
        help=f"{what} (default reference): "
        + "; ".join(f"'{n}' = {fidelity_info(n).summary}" for n in FIDELITIES).replace("%", "%%"),
    )


def _engine_options(p: argparse.ArgumentParser) -> None:
    """--workers and --scheduler: where the runs go (piezotail_env.cluster)."""
    g = p.add_mutually_exclusive_group()
    g.add_argument(
        "--workers",
        type=int,
        default=None,
        help=f"worker processes on this machine, in [1, {_MAX_WORKERS}] (default: all cores); more than "
        f"one runs a Dask LocalCluster (needs the cluster extra: {EXTRA_HINT}), one runs here in order",
    )
    g.add_argument(
        "--scheduler",
        default=None,
        metavar="ADDRESS",
        help="run on an existing Dask cluster: its scheduler's tcp://HOST:PORT, or the JSON file of "
        "'dask scheduler --scheduler-file FILE' (docs/cluster.md); checked by connecting before any run",
    )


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
        help="override the bending stiffness EI in N m^2, > 0 within TailConfig's range (default: eq. 18, "
        "0.0411; the paper's text quotes 0.044)",
    )
    g.add_argument(
        "--damping-ratio",
        type=float,
        default=0.0,
        help="Rayleigh structural damping ratio at the first two in-vacuo modes, in [0, 1) (default 0)",
    )
    g.add_argument("--n-elements", type=int, default=8, help="Hermite beam elements, in [1, 200] (default 8)")
    g.add_argument(
        "--speed",
        type=float,
        default=0.33,
        metavar="M_S",
        help="forward swimming speed U_inf in m/s, > 0 within TailConfig's range (default 0.33)",
    )


def _config(args: argparse.Namespace) -> TailConfig:
    """The TailConfig of the tail options; its ValueError names the option (e.g. ``--n-elements``)."""
    try:
        return TailConfig(
            piezo=not args.bare,
            rigid=args.rigid,
            bending_stiffness_override_n_m2=args.ei,
            damping_ratio=args.damping_ratio,
            n_elements=args.n_elements,
            freestream_speed_m_s=args.speed,
        )
    except ValueError as exc:
        msg = str(exc)
        for field, option in _CONFIG_OPTIONS.items():
            if msg.startswith(field + " "):
                raise ValueError(option + msg[len(field) :]) from exc
        raise


def _out_help(what: str) -> str:
    return (
        f"{what}; a .json name is refused (the JSON sidecar has the same stem); missing parent "
        "folders are created; checked for writing before the run"
    )


def build_parser() -> argparse.ArgumentParser:
    p = _Parser(
        prog="piezotail",
        description="Flexible piezoelectric fish tail pitching in water: beam + circuit + UVLM. "
        "Options are checked before any work: a bad value is a one-line error (exit status 2).",
    )
    p.add_argument("--version", action="version", version=f"piezotail {__version__}")
    sub = p.add_subparsers(dest="command", required=True)

    s = sub.add_parser(
        "simulate",
        help="one run at a pitch frequency, amplitude and load; prints the steady-cycle summary",
        description="Simulate the tail pitching theta = theta0 sin(2 pi f t) at its root and print "
        "means over the last cycles. Writes time histories (CSV, units in the column "
        f"names) and metadata (JSON) with --out. A run takes at most {MAX_TIME_STEPS:,} time steps.",
    )
    freq = s.add_mutually_exclusive_group(required=True)
    freq.add_argument(
        "--frequency", type=float, metavar="HZ", help=f"pitch frequency f in Hz, in (0, {MAX_FREQUENCY_HZ:g}]"
    )
    freq.add_argument(
        "--reduced-frequency",
        type=float,
        metavar="K",
        help="reduced frequency k = omega c / (2 U_inf) instead of --frequency, in (0, the k of "
        f"{MAX_FREQUENCY_HZ:g} Hz] ({_max_k(TailConfig()):.1f} at the default --speed)",
    )
    s.add_argument(
        "--amplitude",
        type=float,
        default=8.0,
        metavar="DEG",
        help=f"pitch amplitude theta0 in degrees, in (0, {_MAX_AMPLITUDE_DEG:g}] (default 8, the paper's)",
    )
    s.add_argument(
        "--resistance",
        type=float,
        default=2e4,
        metavar="OHM",
        help=f"load resistance R in Ohm, in (0, {_MAX_RESISTANCE_OHM:g}] (default 2e4)",
    )
    s.add_argument(
        "--cycles", type=int, default=10, help=f"pitch periods simulated, in [1, {_MAX_CYCLES}] (default 10)"
    )
    s.add_argument(
        "--average-cycles",
        type=int,
        default=2,
        help="final full cycles averaged in the summary, in [1, --cycles] (default 2)",
    )
    s.add_argument(
        "--ramp-cycles",
        type=float,
        default=None,
        help="smooth start over this many periods, in [0, cycles - average-cycles]; 0 = the paper's "
        "impulsive start (default: min(2, cycles - average-cycles))",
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
    _fidelity_option(s, "solver fidelity")
    s.add_argument(
        "--dt",
        type=float,
        default=None,
        metavar="S",
        help="time step in s, in (0, period / 4] (default: the paper's U dt/c = 1/(4Nx+1), at least "
        "96 per period)",
    )
    s.add_argument(
        "--out",
        type=Path,
        default=None,
        metavar="FILE.csv",
        help=_out_help("write time histories to FILE.csv and metadata + summary to FILE.json"),
    )
    s.add_argument("--json", action="store_true", help="print the summary as JSON")
    s.add_argument("--progress", action="store_true", help="show a progress bar")
    _tail_options(s)

    w = sub.add_parser(
        "sweep",
        help="a grid of runs over frequency (or k) and R, in parallel, written to CSV + JSON",
        description="Run simulate over the Cartesian product of frequencies (or reduced frequencies) "
        "and load resistances, in parallel over the cores (a Dask LocalCluster) or on a Dask cluster "
        "(--scheduler), with a progress bar. Writes one CSV row "
        "per run (case + steady-cycle summary, units in the column names; a failed run has its "
        "error in the 'error' column) and a JSON sidecar. Every finished run is journalled at once "
        "(FILE.csv.partial.jsonl), so Ctrl-C (exit 130) loses only the runs in flight and --resume "
        "does the rest. Prints how many runs failed; the exit status is 1 when every run failed.",
    )
    wf = w.add_mutually_exclusive_group(required=True)
    wf.add_argument(
        "--frequencies",
        type=_floats,
        metavar="F1,F2,...",
        help=f"pitch frequencies in Hz, each in (0, {MAX_FREQUENCY_HZ:g}]; at least one",
    )
    wf.add_argument(
        "--reduced-frequencies",
        type=_floats,
        metavar="K1,K2,...",
        help=f"reduced frequencies k, each in (0, the k of {MAX_FREQUENCY_HZ:g} Hz]; at least one",
    )
    w.add_argument(
        "--resistances",
        type=_floats,
        default=[2e4],
        metavar="R1,R2,...",
        help=f"load resistances in Ohm, each in (0, {_MAX_RESISTANCE_OHM:g}] (default 2e4)",
    )
    w.add_argument(
        "--amplitude",
        type=float,
        default=8.0,
        metavar="DEG",
        help=f"pitch amplitude in degrees, in (0, {_MAX_AMPLITUDE_DEG:g}] (default 8)",
    )
    w.add_argument(
        "--cycles",
        type=int,
        default=8,
        help=f"pitch periods per run, in [{_SWEEP_AVERAGE_CYCLES}, {_MAX_CYCLES}] (default 8; the "
        f"summary averages the last {_SWEEP_AVERAGE_CYCLES})",
    )
    w.add_argument("--fluid", choices=FLUID_MODELS, default="uvlm", help="fluid model (default uvlm)")
    w.add_argument("--wake", choices=WAKE_MODELS, default="prescribed", help="UVLM wake model")
    _fidelity_option(w, "solver fidelity of every run")
    _engine_options(w)
    w.add_argument(
        "--out", type=Path, required=True, metavar="FILE.csv", help=_out_help("output CSV (+ FILE.json)")
    )
    w.add_argument(
        "--resume",
        action="store_true",
        help="take the runs an interrupted sweep with the same --out finished (FILE.csv.partial.jsonl, "
        "where every run is journalled as it ends) and run only the rest",
    )
    _tail_options(w)

    rp = sub.add_parser(
        "reproduce",
        help="regenerate the paper's figures 3-11 and Table 2 (PNG + CSV)",
        description="One sweep over k (bare and unimorph) and R (unimorph) at theta0 = 8 deg, then "
        "every figure as PNG + CSV and reproduce.json (grids, run time) under --out. The exit "
        "status is 1 when every run failed.",
    )
    rp.add_argument(
        "--out",
        type=Path,
        required=True,
        metavar="DIR",
        help="output directory (created with its parents if missing; checked for writing first)",
    )
    rp.add_argument("--quick", action="store_true", help="a reduced grid with fewer cycles (minutes)")
    rp.add_argument(
        "--wake",
        choices=WAKE_MODELS,
        default="prescribed",
        help="UVLM wake of every run: 'prescribed' = convected with the free stream (default), 'free' = "
        "the converged free wake (docs/validation.md; about 1.4x the prescribed run time)",
    )
    rp.add_argument(
        "--resume",
        action="store_true",
        help="take the runs an interrupted reproduce into the same --out finished (journalled there as "
        "*.partial.jsonl as they end) and run only the rest",
    )
    _engine_options(rp)

    m = sub.add_parser(
        "modes",
        help="in-vacuo natural frequencies of the clamped tail (short and open circuit)",
        description="Natural frequencies of the non-rotating clamped beam in vacuo, with the "
        "electrodes short-circuited (R -> 0) and open (R -> inf).",
    )
    m.add_argument(
        "--count",
        type=int,
        default=None,
        help="number of modes, in [1, 2 x --n-elements] (default 4, or all when fewer)",
    )
    _tail_options(m)
    return p


def _floats(text: str) -> list[float]:
    try:
        return [float(x) for x in text.split(",") if x.strip()]
    except ValueError as exc:
        raise argparse.ArgumentTypeError(f"expected comma-separated numbers, got {text!r}") from exc


# ---------------------------------------------------------------------- checks (before any work)
def _check_number(
    option: str,
    value: Any,
    lo: float,
    hi: float,
    lo_open: bool = False,
    note: str = "",
) -> float:
    """A finite number in the interval; else ``ValueError("<option> must be in [lo, hi], got v")``."""
    v = float(value)
    ok = math.isfinite(v) and (v > lo if lo_open else v >= lo) and v <= hi
    if not ok:
        left = "(" if lo_open else "["
        raise ValueError(f"{option} must be in {left}{lo:g}, {hi:g}]{note}, got {value!r}")
    return v


def _check_count(option: str, value: int, lo: int, hi: int, note: str = "") -> int:
    """An integer in [lo, hi], in the style of simulate's checks."""
    if not lo <= value <= hi:
        raise ValueError(f"{option} must be an integer in [{lo}, {hi}]{note}, got {value!r}")
    return value


def _check_list(option: str, values: list[float], lo: float, hi: float, note: str = "") -> None:
    if not values:
        raise ValueError(f"{option} must list at least one number in ({lo:g}, {hi:g}]{note}, got none")
    for v in values:
        _check_number(option, v, lo, hi, lo_open=True, note=note)


def _check_steps(n_steps: float, options: str) -> None:
    if n_steps > MAX_TIME_STEPS:
        raise ValueError(
            f"a run must take at most {MAX_TIME_STEPS} time steps (cycles x period / time step), "
            f"got {n_steps:.3g}: use {options}"
        )


def _n_steps(cfg: TailConfig, frequency_hz: float, cycles: int, dt: float | None) -> float:
    """Time steps of a run, as simulate() counts them (inf when that overflows, e.g. f = 1e-320 Hz)."""
    try:
        step = default_time_step(cfg, frequency_hz) if dt is None else dt
        return math.ceil(cycles / frequency_hz / step - 1e-9)
    except (OverflowError, ZeroDivisionError):
        return math.inf


def _nearest_existing(path: Path) -> Path:
    for p in (path, *path.parents):
        if os.path.lexists(p):
            return p
    return Path(".")  # pragma: no cover - a relative path ends at "."


def _make_dir(option: str, folder: Path, target: Path) -> None:
    """Create ``folder`` and its parents; ValueError naming the option when that is impossible."""
    base = _nearest_existing(folder)
    if base.exists() and not base.is_dir():
        raise ValueError(
            f"{option} must be a writable path, got {str(target)!r} "
            f"({str(base)!r} is a file, not a directory)"
        )
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ValueError(
            f"{option} must be a writable path, got {str(target)!r} (cannot create the directory "
            f"{str(folder)!r}: {exc.strerror or exc})"
        ) from exc


def _check_out_file(option: str, path: Path) -> None:
    """``path`` and its JSON sidecar can be written: not a .json name, not a directory, the parent a
    writable directory (created when missing). Probes by opening for appending (no data changes)."""
    if path.suffix.lower() == ".json":
        raise ValueError(
            f"{option} must be a FILE.csv path, not .json (FILE.json is the sidecar written next to "
            f"it), got {str(path)!r}"
        )
    for target in (path, path.with_suffix(".json") if path.name else path):
        if target.is_dir():
            raise ValueError(f"{option} must be a writable file path, got {str(target)!r} (a directory)")
        _make_dir(option, target.parent, target)
        existed = os.path.lexists(target)
        try:
            with target.open("a"):
                pass
        except OSError as exc:
            raise ValueError(
                f"{option} must be a writable file path, got {str(target)!r} "
                f"(cannot open it for writing: {exc.strerror or exc})"
            ) from exc
        if not existed:
            target.unlink(missing_ok=True)


def _check_out_dir(option: str, path: Path) -> None:
    if os.path.lexists(path) and not path.is_dir():
        raise ValueError(f"{option} must be a writable directory, got {str(path)!r} (a file)")
    _make_dir(option, path, path)
    try:
        with tempfile.NamedTemporaryFile(dir=path, prefix=".piezotail-probe-"):
            pass
    except OSError as exc:
        raise ValueError(
            f"{option} must be a writable directory, got {str(path)!r} ({exc.strerror or exc})"
        ) from exc


def _max_k(cfg: TailConfig) -> float:
    return cfg.reduced_frequency(MAX_FREQUENCY_HZ)


def _k_note(cfg: TailConfig) -> str:
    return f" (f <= {MAX_FREQUENCY_HZ:g} Hz at --speed {cfg.freestream_speed_m_s:g})"


def _check_simulate(args: argparse.Namespace) -> TailConfig:
    cfg = _config(args)
    if args.frequency is not None:
        args.frequency_hz = _check_number("--frequency", args.frequency, 0.0, MAX_FREQUENCY_HZ, lo_open=True)
    else:
        k = _check_number(
            "--reduced-frequency", args.reduced_frequency, 0.0, _max_k(cfg), lo_open=True, note=_k_note(cfg)
        )
        args.frequency_hz = cfg.frequency_hz(k)
    _check_number("--amplitude", args.amplitude, 0.0, _MAX_AMPLITUDE_DEG, lo_open=True)
    _check_number("--resistance", args.resistance, 0.0, _MAX_RESISTANCE_OHM, lo_open=True)
    _check_count("--cycles", args.cycles, 1, _MAX_CYCLES)
    _check_count("--average-cycles", args.average_cycles, 1, args.cycles, note=" (at most --cycles)")
    if args.ramp_cycles is not None:
        _check_number("--ramp-cycles", args.ramp_cycles, 0.0, float(args.cycles - args.average_cycles),
                      note=" (at most --cycles - --average-cycles)")  # fmt: skip
    if args.dt is not None:
        _check_number("--dt", args.dt, 0.0, 0.25 / args.frequency_hz, lo_open=True,
                      note=" (a quarter of the pitch period)")  # fmt: skip
    _check_steps(_n_steps(cfg, args.frequency_hz, args.cycles, args.dt),
                 "fewer --cycles, a larger --dt or a higher frequency")  # fmt: skip
    if args.out is not None:
        _check_out_file("--out", args.out)
    return cfg


def _check_sweep(args: argparse.Namespace) -> TailConfig:
    cfg = _config(args)
    if args.frequencies is not None:
        _check_list("--frequencies", args.frequencies, 0.0, MAX_FREQUENCY_HZ)
        args.frequencies_hz = list(args.frequencies)
    else:
        _check_list("--reduced-frequencies", args.reduced_frequencies, 0.0, _max_k(cfg), note=_k_note(cfg))
        args.frequencies_hz = [cfg.frequency_hz(k) for k in args.reduced_frequencies]
    _check_list("--resistances", args.resistances, 0.0, _MAX_RESISTANCE_OHM)
    _check_number("--amplitude", args.amplitude, 0.0, _MAX_AMPLITUDE_DEG, lo_open=True)
    _check_count("--cycles", args.cycles, _SWEEP_AVERAGE_CYCLES, _MAX_CYCLES,
                 note=f" (the summary averages the last {_SWEEP_AVERAGE_CYCLES})")  # fmt: skip
    _check_engine(args)
    _check_steps(max(_n_steps(cfg, f, args.cycles, None) for f in args.frequencies_hz),
                 "fewer --cycles or higher frequencies")  # fmt: skip
    _check_out_file("--out", args.out)
    _connect(args)
    return cfg


def _check_reproduce(args: argparse.Namespace) -> TailConfig:
    _check_engine(args)
    _check_out_dir("--out", args.out)
    _connect(args)
    return TailConfig()


def _connect(args: argparse.Namespace) -> None:
    """The client of --scheduler in ``args.client`` (None without it); the last check (it connects)."""
    from piezotail_env.cluster import connect

    args.client = None
    if args.scheduler is not None:
        try:
            args.client = connect(args.scheduler)
        except ValueError as exc:
            raise ValueError(f"--scheduler: {exc}") from None
        if not args.client.nthreads():
            print(f"piezotail: note: the scheduler {args.scheduler} has no worker yet: the runs wait for "
                  f"'dask worker {args.scheduler}'", file=sys.stderr)  # fmt: skip


def _check_engine(args: argparse.Namespace) -> None:
    """--workers in range and Dask there when it is needed (--workers > 1, --scheduler). The default
    (all cores) falls back to one worker, with a note, when Dask is missing."""
    from piezotail_env.cluster import distributed_available
    from piezotail_env.sweep import default_workers

    args.client = None
    if args.workers is not None:
        _check_count("--workers", args.workers, 1, _MAX_WORKERS)
    if args.scheduler is not None:
        if not distributed_available():
            raise ValueError(f"--scheduler needs Dask distributed, which is not installed: {EXTRA_HINT}")
    elif not distributed_available():
        if args.workers is not None and args.workers > 1:
            raise ValueError(f"--workers {args.workers} needs Dask distributed, which is not installed: "
                             f"{EXTRA_HINT} (or --workers 1)")  # fmt: skip
        if args.workers is None and default_workers() > 1:
            print(f"piezotail: note: Dask is not installed ({EXTRA_HINT}): running on 1 worker, not the "
                  f"{default_workers()} cores", file=sys.stderr)  # fmt: skip
        args.workers = 1


def _check_modes(args: argparse.Namespace) -> TailConfig:
    from piezotail_env.structure.beam import build_beam

    cfg = _config(args)
    if cfg.rigid:
        raise ValueError("--rigid cannot be used with modes (a rigid plate has no structural modes)")
    available = build_beam(cfg).n_dof
    if args.count is None:
        args.count = min(4, available)
    _check_count("--count", args.count, 1, available, note=" (2 x --n-elements modes)")
    return cfg


# ---------------------------------------------------------------------- the subcommands
def _print_table(rows: dict[str, float]) -> None:
    width = max(len(k) for k in rows)
    for k, v in rows.items():
        print(f"  {k:<{width}}  {v:.6g}")


def _run_simulate(args: argparse.Namespace, cfg: TailConfig) -> int:
    f = args.frequency_hz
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
    return 0


def _first_line(text: str) -> str:
    lines = str(text).strip().splitlines()
    return lines[0] if lines else ""


def _journal_path(out: Path) -> Path:
    """Where a sweep journals its finished runs until the CSV is written (``<out>.partial.jsonl``)."""
    return out.with_name(out.name + ".partial.jsonl")


def _run_sweep(args: argparse.Namespace, cfg: TailConfig) -> int:
    from piezotail_env.sweep import run_sweep, write_rows

    cases = [
        {
            "frequency_hz": f,
            "load_resistance_ohm": r,
            "pitch_amplitude_deg": args.amplitude,
            "cycles": args.cycles,
            "fluid": args.fluid,
            "wake": args.wake,
            "fidelity": args.fidelity,
        }  # fmt: skip
        for f in args.frequencies_hz
        for r in args.resistances
    ]
    journal = _journal_path(args.out)
    try:
        rows = run_sweep(cases, base=cfg, workers=args.workers, journal=journal, resume=args.resume,
                         client=args.client)  # fmt: skip
    except KeyboardInterrupt:
        print(f"piezotail: interrupted; the finished runs are in {journal}: run the same command with "
              "--resume to do the rest", file=sys.stderr)  # fmt: skip
        return 130
    path = write_rows(rows, args.out, {"config": cfg.to_dict()})
    journal.unlink(missing_ok=True)
    print(f"wrote {path} and {path.with_suffix('.json')}", file=sys.stderr)
    failed = [r for r in rows if "error" in r]
    if failed:
        what = f"{len(failed)} of {len(rows)} sweep runs failed (see the 'error' column of {path})"
        first = _first_line(failed[0]["error"])
        if len(failed) == len(rows):
            print(f"piezotail: error: all {what}; the first: {first}", file=sys.stderr)
            return 1
        print(f"piezotail: warning: {what}; the first: {first}", file=sys.stderr)
    return 0


def _run_reproduce(args: argparse.Namespace, cfg: TailConfig) -> int:
    from piezotail_env.reproduce import reproduce

    try:
        meta = reproduce(args.out, quick=args.quick, workers=args.workers, resume=args.resume,
                         client=args.client, wake=args.wake)  # fmt: skip
    except KeyboardInterrupt:
        print(f"piezotail: interrupted; the finished runs are journalled in {args.out}: run the same "
              "command with --resume to do the rest", file=sys.stderr)  # fmt: skip
        return 130
    print(f"wrote {len(meta['figures'])} figures to {args.out} in {meta['wall_s']:.0f} s "
          f"({meta['runs']} runs, {meta['failed']} failed)")  # fmt: skip
    if meta["runs"] and meta["failed"] == meta["runs"]:
        print(
            f"piezotail: error: all {meta['runs']} runs failed (see {args.out / 'sweep.csv'})",
            file=sys.stderr,
        )
        return 1
    return 0


def _run_modes(args: argparse.Namespace, cfg: TailConfig) -> int:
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
    return 0


_COMMANDS = {
    "simulate": (_check_simulate, _run_simulate),
    "sweep": (_check_sweep, _run_sweep),
    "reproduce": (_check_reproduce, _run_reproduce),
    "modes": (_check_modes, _run_modes),
}


def main(argv: list[str] | None = None) -> int:
    """Run the command line; returns the exit status (2: a bad option, 1: the run failed)."""
    args = build_parser().parse_args(argv)
    check, run = _COMMANDS[args.command]
    try:
        cfg = check(args)
    except ValueError as exc:
        print(f"piezotail {args.command}: error: {_first_line(exc)}", file=sys.stderr)
        return 2
    try:
        return run(args, cfg)
    except ValueError as exc:
        print(f"piezotail: error: {_first_line(exc)}", file=sys.stderr)
        return 2
    except SolverError as exc:
        print(f"piezotail: the solver failed: {_first_line(exc)}", file=sys.stderr)
        return 1
    except OSError as exc:
        print(f"piezotail: error: {exc}", file=sys.stderr)
        return 1
    except MemoryError as exc:
        print(f"piezotail: error: out of memory ({_first_line(exc)}); use fewer --cycles", file=sys.stderr)
        return 1
    finally:
        if getattr(args, "client", None) is not None:  # --scheduler: the cluster stays, the client goes
            args.client.close()


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
