"""Learning curves across seeds: the mean evaluation return of each algorithm at each evaluation point,
with a 95 % confidence interval over the seeds (Student t from :mod:`scipy.stats`).

    python -m agents.curves runs/sac_tag_s* runs/td3_tag_s* --out docs/data/learning_curves_tag.csv \\
        --figure docs/figures/learning_curves_tag.png --reference rule=6.39 --reference "best constant=0.30"

Each run folder's evaluations (``EvalCallback``, deterministic, every ``--eval-freq`` steps) are read with
:func:`agents.evaluate.learning_curve`; runs are grouped by the algorithm and task of their
``run_config.json``. At each evaluation step that every run of a group reached, the CSV has the number of
seeds, the mean return and the interval; the figure draws the means, the intervals as bands and the
``--reference`` returns (baselines evaluated elsewhere) as horizontal lines.

Each seed of ``train.py`` has validation episodes of its own (the run's seed + 10,000), so raw
curves mix the seeds' episode luck. With ``--minus-rule`` every evaluation return is taken less the
task's hand-written rule's return on that run's own validation episodes (run here, once per run,
from the ``validation_seed`` its ``run_config.json`` records): the curve is then what the learned
policy adds to the rule, comparable across seeds, and 0 is the rule.
"""

from __future__ import annotations

import argparse
import csv
import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from agents.checkpoints import load_run_config

__all__ = ["confidence_interval", "group_curves", "main", "plot_curves", "write_csv"]


def confidence_interval(values: Sequence[float], level: float = 0.95) -> tuple[float, float, float]:
    """``(mean, low, high)`` of the mean of ``values``: Student t with n - 1 degrees of freedom
    (``scipy.stats.t``); low = high = mean for a single value."""
    from scipy import stats

    x = np.asarray(values, dtype=float)
    if x.size == 0:
        raise ValueError("confidence_interval needs at least one value")
    mean = float(x.mean())
    if x.size < 2:
        return mean, mean, mean
    half = float(stats.t.ppf(0.5 + level / 2.0, x.size - 1) * x.std(ddof=1) / math.sqrt(x.size))
    return mean, mean - half, mean + half


def run_label(cfg: dict[str, Any]) -> str:
    """The algorithm of a run config, with ``+rule(S)`` for a residual policy on the rule (scale S) and
    ``+stack(K)`` for a policy that sees the latest K observations."""
    from agents.residual import format_residual_scale

    label = str(cfg.get("algo", "ppo"))
    scale = cfg.get("residual_scale")
    if scale is not None:
        label += f"+rule({format_residual_scale(scale)})"
    frames = cfg.get("frame_stack", 1)
    if frames not in (None, 1):
        label += f"+stack({int(frames)})"
    return label


def rule_validation_return(cfg: dict[str, Any]) -> float:
    """The mean return of the task's rule (:mod:`agents.rules`) on a run's validation episodes: the
    first from the ``validation_seed`` its sessions record, the next ones from the env's generator
    after it, ``eval_episodes`` in all, as ``train.py``'s evaluation callback runs them.

    :raises ValueError: for a run that does not record one validation seed (trained before
        ``train.py`` recorded it, or resumed with another seed), or a task without a rule.
    """
    from agents.envs import make_env, run_env_args
    from agents.rules import RULES, rule_for

    seeds = {session.get("validation_seed") for session in cfg.get("sessions", [])}
    if len(seeds) != 1 or None in seeds:
        raise ValueError(f"--minus-rule needs a run whose sessions record one validation seed, got "
                         f"{sorted(map(str, seeds))} (runs trained before train.py recorded it, or resumed "
                         "with another --seed)")  # fmt: skip
    if cfg["task"] not in RULES:
        raise ValueError(f"--minus-rule: the task {cfg['task']!r} has no rule (the rules: {sorted(RULES)})")
    (seed,) = seeds
    env = make_env(**run_env_args(cfg, policy=False))  # the rule acts on the plain env
    try:
        rule, total = rule_for(env, cfg.get("residual_rule")), 0.0  # the rule the run corrected
        episodes = int(cfg["eval_episodes"])
        for i in range(episodes):
            first = int(seed) if i == 0 else None
            obs, _ = env.reset(seed=first)
            rule.reset(0 if first is None else first)  # as the residual wrapper resets its rule
            done = False
            while not done:
                obs, reward, terminated, truncated, _ = env.step(rule.predict(obs))
                total += float(reward)
                done = terminated or truncated
    finally:
        env.close()
    return total / episodes


def group_curves(
    run_dirs: Sequence[str | Path], minus_rule: bool = False
) -> dict[tuple[str, str], list[dict[str, Any]]]:
    """``{(algo, task): [{"run": path, "seed": s, "timesteps": array, "returns": array}, ...]}``; with
    ``minus_rule`` the returns less :func:`rule_validation_return` (also under ``"rule_return"``)."""
    from agents.evaluate import learning_curve

    groups: dict[tuple[str, str], list[dict[str, Any]]] = {}
    for run in run_dirs:
        cfg = load_run_config(run)
        if not cfg:
            raise ValueError(f"{run} is not a run folder of train.py (no run_config.json)")
        curve = learning_curve(run)
        if curve["eval_returns"].size == 0:
            raise ValueError(f"{run} has no evaluations (train with --eval-freq > 0)")
        key = (run_label(cfg), str(cfg["task"]))
        entry = {"run": Path(run), "seed": cfg.get("seed"), "timesteps": curve["eval_timesteps"],
                 "returns": curve["eval_returns"]}  # fmt: skip
        if minus_rule:
            entry["rule_return"] = rule_validation_return(cfg)
            entry["returns"] = entry["returns"] - entry["rule_return"]
        groups.setdefault(key, []).append(entry)
    return groups


def _pretty(label: str) -> str:
    """``sac`` -> ``SAC``; ``sac+rule(0.3)`` -> ``SAC residual on the rule (0.3)``."""
    algo, _, rest = label.partition("+rule")
    return algo.upper() if not rest else f"{algo.upper()} residual on the rule {rest}"


def _rows(groups: dict[tuple[str, str], list[dict[str, Any]]]) -> list[dict[str, Any]]:
    rows = []
    for (algo, task), runs in sorted(groups.items()):
        common = sorted(set.intersection(*(set(r["timesteps"].tolist()) for r in runs)))
        for t in common:
            vals = [float(r["returns"][np.flatnonzero(r["timesteps"] == t)[-1]]) for r in runs]
            mean, lo, hi = confidence_interval(vals)
            rows.append({"algo": algo, "task": task, "timesteps": int(t), "n_seeds": len(vals),
                         "mean_return": mean, "ci95_low": lo, "ci95_high": hi,
                         "returns": " ".join(f"{v:.4g}" for v in vals)})  # fmt: skip
    return rows


def write_csv(groups: dict[tuple[str, str], list[dict[str, Any]]], path: str | Path) -> list[dict[str, Any]]:
    """Write the per-step means and intervals of :func:`group_curves` to ``path``; returns the rows."""
    rows = _rows(groups)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with path.open("w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=["algo", "task", "timesteps", "n_seeds", "mean_return", "ci95_low",
                                           "ci95_high", "returns"])  # fmt: skip
        w.writeheader()
        w.writerows(rows)
    return rows


def plot_curves(groups: dict[tuple[str, str], list[dict[str, Any]]], path: str | Path,
                references: dict[str, float] | None = None, title: str = "",
                minus_rule: bool = False) -> None:  # fmt: skip
    """The mean evaluation return per algorithm with its 95 % band, and reference lines."""
    import matplotlib

    matplotlib.use("Agg", force=False)
    from matplotlib.figure import Figure

    rows = _rows(groups)
    fig = Figure(figsize=(7, 4))
    ax = fig.subplots()
    for i, (algo, task) in enumerate(sorted(groups)):
        sel = [r for r in rows if r["algo"] == algo and r["task"] == task]
        x = np.array([r["timesteps"] for r in sel])
        ax.plot(x, [r["mean_return"] for r in sel], "o-", color=f"C{i}", ms=3,
                label=f"{_pretty(algo)} {task} ({sel[0]['n_seeds'] if sel else 0} seeds)")  # fmt: skip
        ax.fill_between(
            x, [r["ci95_low"] for r in sel], [r["ci95_high"] for r in sel], color=f"C{i}", alpha=0.2
        )
    for j, (name, value) in enumerate((references or {}).items()):
        ax.axhline(value, color=f"C{len(groups) + j}", ls="--", lw=1, label=f"{name} ({value:.3g})")
    ax.set_xlabel("environment steps (flapping cycles)")
    if minus_rule:
        ax.axhline(0.0, color="k", lw=1, label="the rule (0)")
        ax.set_ylabel("evaluation return − the rule's, same episodes")
    else:
        ax.set_ylabel("evaluation return (deterministic)")
    ax.set_title(title or "learning curves: mean and 95 % interval over seeds")
    ax.legend(loc="best", fontsize=8)
    fig.tight_layout()
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)


def _reference(text: str) -> tuple[str, float]:
    name, sep, value = text.rpartition("=")
    try:
        if not sep or not name:
            raise ValueError
        return name, float(value)
    except ValueError:
        raise argparse.ArgumentTypeError(f"--reference must be NAME=RETURN, got {text!r}") from None


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m agents.curves RUN_DIR ... --out CSV [--figure PNG] [--reference NAME=RETURN ...]``."""
    p = argparse.ArgumentParser(prog="python -m agents.curves", description=__doc__.splitlines()[0])
    p.add_argument("runs", nargs="+", type=Path, help="run folders of train.py (any algorithms and tasks)")
    p.add_argument("--out", type=Path, required=True, help="CSV of the means and intervals per step")
    p.add_argument("--figure", type=Path, default=None, help="PNG of the curves (optional)")
    p.add_argument("--reference", type=_reference, action="append", default=[], metavar="NAME=RETURN",
                   help="a baseline's return drawn as a horizontal line (repeatable)")  # fmt: skip
    p.add_argument("--minus-rule", action="store_true",
                   help="each return less the task rule's on the run's own validation episodes (the "
                   "rule is run here once per run); the CSV's returns and the figure are then relative "
                   "to the rule")  # fmt: skip
    p.add_argument("--title", default="", help="figure title")
    args = p.parse_args(argv)
    try:
        groups = group_curves(args.runs, minus_rule=args.minus_rule)
    except ValueError as exc:
        p.error(str(exc))
    rows = write_csv(groups, args.out)
    if args.minus_rule:
        for (algo, task), runs in sorted(groups.items()):
            rules = ", ".join(f"seed {r['seed']}: {r['rule_return']:.3f}" for r in runs)
            print(f"{algo} {task}: the rule on each run's validation episodes: {rules}")
    if args.figure is not None:
        plot_curves(groups, args.figure, dict(args.reference), args.title, minus_rule=args.minus_rule)
    for algo, task in sorted(groups):
        last = [r for r in rows if r["algo"] == algo and r["task"] == task]
        if last:
            r = last[-1]
            print(f"{algo} {task}: {r['n_seeds']} seeds, at {r['timesteps']} steps mean "
                  f"{r['mean_return']:.2f} [{r['ci95_low']:.2f}, {r['ci95_high']:.2f}]")  # fmt: skip
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
