"""Where the fast fidelity can be trusted: fast / reference ratios over the env's action range.

    python benchmarks/fast_envelope.py [--amplitudes 2,5,8,12] [--frequencies 3,6.7,10,13] [--r 2e4]

For each (theta_0, f) the paper's unimorph tail is simulated with ``simulate(..., fluid="uvlm")``
at both fidelities (8 cycles, 2-cycle ramp, means over the last 2; default time step) and the
script prints the ratios fast / reference of mean thrust, mean input power and harvested power as
a Markdown table (recorded in docs/fast.md, "Trust map"). About 20 s per point on one core.
"""

from __future__ import annotations

import argparse

import piezotail_env as pt


def _floats(text: str) -> list[float]:
    return [float(x) for x in text.split(",") if x.strip()]


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--amplitudes", type=_floats, default=[2.0, 5.0, 8.0, 12.0], help="theta_0 values (deg)")
    p.add_argument("--frequencies", type=_floats, default=[3.0, 6.7, 10.0, 13.0], help="frequencies (Hz)")
    p.add_argument("--r", type=float, default=2e4, help="load resistance (Ohm), default 2e4")
    p.add_argument("--cycles", type=int, default=8, help="cycles per run (default 8)")
    args = p.parse_args()
    cfg = pt.TailConfig()
    keys = (("thrust_n", "T"), ("input_power_w", "P_in"), ("harvested_power_w", "P_h"))
    cols = " | ".join(f"{n} fast/ref" for _, n in keys)
    print(f"| θ₀ (deg) | f (Hz) | k | {cols} | ref T (mN) | ref P_h (mW) |")
    print("|---|---|---|" + "---|" * (len(keys) + 2))
    for amp in args.amplitudes:
        for f in args.frequencies:
            run = {"cycles": args.cycles, "fluid": "uvlm"}
            ref = pt.simulate(cfg, f, amp, args.r, **run).summary()
            fast = pt.simulate(cfg, f, amp, args.r, fidelity="fast", **run).summary()
            ratios = " | ".join(f"{fast[k] / ref[k]:.2f}" if ref[k] else "-" for k, _ in keys)
            k = cfg.reduced_frequency(f)
            t_ref, p_ref = 1e3 * ref["thrust_n"], 1e3 * ref["harvested_power_w"]
            print(f"| {amp:g} | {f:g} | {k:.2f} | {ratios} | {t_ref:.1f} | {p_ref:.2f} |", flush=True)


if __name__ == "__main__":
    main()
