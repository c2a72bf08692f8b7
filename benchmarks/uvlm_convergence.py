"""Convergence study of the UVLM on the paper's AR = 1 tail (rigid, pitching 8 deg about the
leading edge) at k = 2, 6, 11: time step, lattice, wake length, core radius, free vs prescribed
wake. Prints markdown tables (used in docs/validation.md). Takes several minutes on one core.

    python benchmarks/uvlm_convergence.py [--quick]
"""

from __future__ import annotations

import argparse
import math
import time

import numpy as np

from piezotail_env.fluid.uvlm.cases import pitching_means, plate

AMP = math.radians(8.0)
KS = (2.0, 6.0, 11.0)


def row(label, res):
    return f"| {label} | {res['C_T']:.4f} | {res['C_P']:.4f} | {res['eta']:.4f} |"


def table(title, header, rows):
    print(f"\n#### {title}\n")
    print(f"| {header} | mean C_T | mean C_P | eta |")
    print("|---|---|---|---|")
    for r in rows:
        print(r)


BASE = dict(wake_length_chords=3.0)


def study_dt(k: float) -> None:
    for variant, kw in [("BDF2 (default)", {}), ("backward Euler", {"circulation_rate": "euler"})]:
        rows, ct = [], []
        for spp in (32, 64, 128, 256):
            r = pitching_means(plate(1.0), k, AMP, spp, **BASE, **kw)
            ct.append(r["C_T"])
            rows.append(row(f"{spp}", r))
        d = np.abs(np.diff(ct))
        order = [math.log2(d[i] / d[i + 1]) if d[i + 1] > 0 else float("nan") for i in range(2)]
        table(
            f"time step, {variant}, wake 3 c (observed order of C_T: {order[0]:.2f}, {order[1]:.2f})",
            "steps / period",
            rows,
        )


def study_lattice(k: float) -> None:
    rows = []
    for nx, ny in [(4, 10), (8, 10), (16, 10), (8, 5), (8, 20), (16, 20)]:
        rows.append(row(f"{nx} x {ny}", pitching_means(plate(1.0, nx, ny), k, AMP, 64, **BASE)))
    table("lattice Nx x Ny, 64 steps / period, wake 3 c", "Nx x Ny", rows)


def study_wake(k: float) -> None:
    rows = []
    for L in (1.0, 2.0, 4.0, 6.0, 10.0):
        r = pitching_means(plate(1.0), k, AMP, 64, wake_length_chords=L)
        rows.append(row(f"{L:g} c ({r['solver'].wake_capacity} rows)", r))
    table("wake length, 64 steps / period", "wake length", rows)


def study_core(k: float) -> None:
    rows = []
    for rc in (0.0, 1e-3, 1e-2, 3e-2):
        r = pitching_means(plate(1.0), k, AMP, 64, core_radius=rc, **BASE)
        rows.append(row(f"{rc:g} c", r))
    table("vortex core radius, 64 steps / period, wake 3 c", "r_c", rows)


def study_free(k: float) -> None:
    rows = []
    for wk in ("prescribed", "free"):
        r = pitching_means(
            plate(1.0), k, AMP, 64, periods=3, wake=wk, wake_length_chords=2.0, core_radius=1e-2
        )
        rows.append(row(wk, r) + f" max wake Gamma {r['max_wake_gamma']:.3e} m^2/s")
    table("wake model, 64 steps / period, wake 2 c, r_c = 0.01 c", "wake", rows)


#: The studies by name, in the order they are printed (``--only``).
STUDIES = {
    "dt": study_dt,
    "lattice": study_lattice,
    "wake": study_wake,
    "core": study_core,
    "free": study_free,
}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true", help="k = 6 only (the default runs k = 2, 6 and 11)")
    ap.add_argument(
        "--only",
        default="dt,lattice,wake,core,free",
        help="comma-separated studies to run (default %(default)s)",
    )
    args = ap.parse_args()
    only = args.only.split(",")
    t0 = time.time()
    for k in (6.0,) if args.quick else KS:
        print(f"\n### k = {k:g}")
        for name, study in STUDIES.items():
            if name in only:
                study(k)
        print(f"\n(elapsed {time.time() - t0:.0f} s)", flush=True)


if __name__ == "__main__":
    main()
