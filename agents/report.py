"""Summarise evaluations (``summary.json`` of ``python -m agents.evaluate``) across training seeds.

    python -m agents.report runs/eval/tracking_seed*/summary.json --baseline runs/eval/constant/summary.json

Prints a Markdown table: one row per evaluation (mean episode return and physical means over its
episodes), then the mean over the policy evaluations with a 95 % confidence interval across seeds
(Student t with n - 1 degrees of freedom, from :mod:`scipy.stats`) and, with ``--baseline``, the ratio
to each baseline's mean return. Used for docs/results.md.
"""

from __future__ import annotations

import argparse
import json
import math
from collections.abc import Sequence
from pathlib import Path

__all__ = ["t_quantile_975", "summarise", "main"]

_COLUMNS = (
    ("mean_thrust_n", "thrust (N)", 1.0),
    ("mean_abs_thrust_error_n", "abs. thrust error (N)", 1.0),
    ("mean_abs_speed_error_m_s", "abs. speed error (m/s)", 1.0),
    ("mean_harvested_power_w", "P_harv (mW)", 1e3),
    ("mean_input_power_w", "P_in (W)", 1.0),
    ("mean_frequency_hz", "f (Hz)", 1.0),
    ("mean_pitch_amplitude_deg", "theta_0 (deg)", 1.0),
)


def t_quantile_975(dof: int) -> float:
    """The 97.5 % quantile of Student's t with ``dof`` >= 1 degrees of freedom (``scipy.stats.t``)."""
    from scipy import stats

    if dof < 1:
        raise ValueError(f"degrees of freedom must be >= 1, got {dof}")
    return float(stats.t.ppf(0.975, dof))


def summarise(paths: Sequence[Path]) -> tuple[list[dict], float, float]:
    """Rows (label, mean return, physical means) and the mean return and 95 % CI half-width
    across the evaluations (0 for a single one)."""
    rows = []
    for p in paths:
        d = json.loads(Path(p).read_text())
        agg = d["aggregate"]
        row = {"label": d.get("model") or d["policy"], "return": agg["return"]["mean"],
               **{k: agg[k]["mean"] for k, _, _ in _COLUMNS if k in agg}}  # fmt: skip
        if not agg.get("mean_thrust_demand_n", {}).get("mean"):  # no demand: the "error" is the thrust
            row.pop("mean_abs_thrust_error_n", None)
        if not agg.get("mean_speed_m_s", {}).get("mean"):  # no speed the task sets
            row.pop("mean_abs_speed_error_m_s", None)
        rows.append(row)
    n = len(rows)
    mean = sum(r["return"] for r in rows) / n
    if n < 2:
        return rows, mean, 0.0
    sd = math.sqrt(sum((r["return"] - mean) ** 2 for r in rows) / (n - 1))
    return rows, mean, t_quantile_975(n - 1) * sd / math.sqrt(n)


def _table(rows: list[dict]) -> list[str]:
    head = "| evaluation | return | " + " | ".join(name for _, name, _ in _COLUMNS) + " |"
    out = [head, "|" + "---|" * (2 + len(_COLUMNS))]
    for r in rows:
        cells = [f"{r[k] * s:.4g}" if k in r else "-" for k, _, s in _COLUMNS]
        out.append(f"| {r['label']} | {r['return']:.1f} | " + " | ".join(cells) + " |")
    return out


def main(argv: Sequence[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m agents.report", description=__doc__.splitlines()[0])
    p.add_argument("evaluations", nargs="+", type=Path, help="summary.json files of the policy's evaluations")
    p.add_argument("--baseline", action="append", type=Path, default=[],
                   help="summary.json of a baseline evaluation (repeatable)")  # fmt: skip
    args = p.parse_args(argv)
    for path in [*args.evaluations, *args.baseline]:
        if not path.is_file():
            p.error(f"no such evaluation file: {path}")
    rows, mean, half = summarise(args.evaluations)
    base_rows = [summarise([b])[0][0] for b in args.baseline]
    print("\n".join(_table(rows + base_rows)))
    print()
    print(f"policy over {len(rows)} evaluation(s): mean return {mean:.1f} +/- {half:.1f} "
          "(95 % CI across seeds)")  # fmt: skip
    for b in base_rows:
        ratio = mean / b["return"] if b["return"] else float("nan")
        print(f"  vs {b['label']}: {b['return']:.1f} "
              f"(policy / baseline = {ratio:.3f}, difference {mean - b['return']:+.1f})")  # fmt: skip
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
