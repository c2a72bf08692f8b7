"""Convergence study of the in-vacuo beam + circuit: mesh (n_elements) and time step.

Run by hand:  python benchmarks/convergence_structure.py > docs/_convergence_structure.md
Prints Markdown tables (used in docs/model.md, section "Numerical settings").
"""

from __future__ import annotations

import math

import numpy as np

import piezotail_env as pt
from piezotail_env.structure.beam import modal_analysis

BETA_L = np.array([1.87510406871, 4.69409113297, 7.85475743824])


def mesh_study() -> None:
    print("### Mesh: in-vacuo short-circuit frequencies vs Euler-Bernoulli (relative error)\n")
    print("| n_elements | mode 1 | mode 2 | mode 3 |")
    print("|---|---|---|---|")
    cfg0 = pt.TailConfig()
    exact = (
        (BETA_L / cfg0.chord_m) ** 2
        * math.sqrt(cfg0.bending_stiffness_n_m2 / cfg0.mass_per_length_kg_m)
        / (2 * math.pi)
    )
    for ne in (2, 4, 8, 16, 32):
        f = modal_analysis(cfg0.replace(n_elements=ne)).frequencies_hz[:3]
        err = f / exact[: f.size] - 1
        cells = " | ".join(f"{e:+.2e}" for e in err) + " |" * (3 - f.size)
        print(f"| {ne} | {cells}")
    print()
    print(
        "### Mesh: harmonic response at 13 Hz, theta0 = 8 deg, R = 20 kOhm (relative change vs 32 elements)\n"
    )
    print("| n_elements | voltage amplitude | TE slope amplitude |")
    print("|---|---|---|")
    runs = {}
    for ne in (2, 4, 8, 16, 32):
        r = pt.simulate(pt.TailConfig(n_elements=ne), 13.0, 8.0, 2e4, cycles=150, ramp_cycles=20)
        runs[ne] = r.summary()
    ref = runs[32]
    for ne, s in runs.items():
        dv = s["voltage_amplitude_v"] / ref["voltage_amplitude_v"] - 1
        ds = s["te_slope_amplitude_rad"] / ref["te_slope_amplitude_rad"] - 1
        print(f"| {ne} | {dv:+.2e} | {ds:+.2e} |")
    print()


def dt_study() -> None:
    print("### Time step: steps per period vs the 768-step reference (relative error), R = 20 kOhm\n")
    ns = (16, 32, 48, 64, 96, 128, 192)
    print("| f (Hz) | quantity | " + " | ".join(str(n) for n in ns) + " |")
    print("|---|---|" + "---|" * len(ns))
    cfg = pt.TailConfig()
    for f in (2.0, 6.7, 13.0, 20.0, 25.0):
        res = {}
        for n in ns + (768,):
            r = pt.simulate(cfg, f, 8.0, 2e4, cycles=150, ramp_cycles=20, dt=1.0 / (f * n))
            res[n] = r.summary()
        for key, label in (
            ("voltage_amplitude_v", "V amplitude"),
            ("te_slope_amplitude_rad", "slope amplitude"),
            ("harvested_power_w", "mean power"),
        ):
            ref = res[768][key]
            cells = " | ".join(f"{res[n][key] / ref - 1:+.1e}" for n in ns)
            print(f"| {f:g} | {label} | {cells} |")
    print()


if __name__ == "__main__":
    mesh_study()
    dt_study()
