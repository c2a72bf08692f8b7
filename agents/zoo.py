"""RL Baselines3 Zoo configurations of PiezoTail-v0, written from :data:`agents.hyperparams.HYPERPARAMS`.

The package ships one YAML per algorithm and task in ``agents/zoo/`` (``sac_tag.yml``, ...), each with the
single key ``PiezoTail-v0`` as RL Zoo expects, so that::

    pip install -e ".[zoo]"
    python -m rl_zoo3.train --algo sac --env PiezoTail-v0 --gym-packages piezotail_env \\
        -conf agents/zoo/sac_tag.yml

trains with the same settings as ``train.py --algo sac --task tag`` (the task goes in ``env_kwargs``;
RL Zoo's ``--env-kwargs`` overrides it). The residual policies of :data:`RESIDUAL` have their own
file, ``<algo>_<task>_residual.yml``, which wraps the env in
:class:`agents.residual.ResidualRuleWrapper` through RL Zoo's ``env_wrapper`` (as ``train.py
--residual-scale``). ``python -m agents.zoo`` rewrites the files from the data;
``tests/test_zoo.py`` checks that the shipped files equal what it writes, so they cannot drift.

Translations: ``action_noise`` becomes RL Zoo's ``noise_type`` / ``noise_std``; ``normalize`` stays a
dict (RL Zoo sets its ``gamma`` from the algorithm's, as ``train.py`` does); ``n_timesteps`` is
:data:`N_TIMESTEPS` of the task (docs/training.md: the budgets of the learning curves).
"""

from __future__ import annotations

import argparse
import copy
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from agents.hyperparams import HYPERPARAMS

__all__ = [
    "ENV_ID",
    "N_TIMESTEPS",
    "RESIDUAL",
    "ZOO_DIR",
    "main",
    "write_configs",
    "zoo_hyperparams",
    "zoo_yaml",
]

ENV_ID = "PiezoTail-v0"
#: Where the package keeps the files.
ZOO_DIR = Path(__file__).resolve().parent / "zoo"
#: Training budget of each task in env steps (flapping cycles), the same for every algorithm.
N_TIMESTEPS: dict[str, int] = {"tradeoff": 20_000, "thrust_tracking": 20_000, "tag": 20_000, "cruise": 20_000}
#: Residual policies on the rules with a file of their own: (algo, task) -> (residual scale, budget in
#: env steps); the runs of docs/results.md ("Residual SAC on the rules").
RESIDUAL: dict[tuple[str, str], tuple[float, int]] = {("sac", "thrust_tracking"): (0.3, 4_000)}


def zoo_hyperparams(algo: str, task: str, residual: bool = False) -> dict[str, Any]:
    """RL Zoo's hyperparameters for ``algo`` on ``task`` (the entry under :data:`ENV_ID`); with
    ``residual``, those of its residual policy (:data:`RESIDUAL`)."""
    hp = copy.deepcopy(HYPERPARAMS[algo][task])
    out: dict[str, Any] = {"n_timesteps": N_TIMESTEPS[task], "env_kwargs": {"task": task}}
    if residual:
        scale, budget = RESIDUAL[(algo, task)]
        out["n_timesteps"] = budget
        out["env_wrapper"] = [{"agents.residual.ResidualRuleWrapper": {"residual_scale": scale}}]
    noise = hp.pop("action_noise", None)
    if noise is not None:
        out["noise_type"] = noise["type"]
        out["noise_std"] = float(noise["sigma"])
    out.update(hp)
    return out


def zoo_yaml(algo: str, task: str, residual: bool = False) -> str:
    """The YAML text of :func:`zoo_hyperparams` (sorted keys, a header naming its source)."""
    import yaml

    body = yaml.safe_dump({ENV_ID: zoo_hyperparams(algo, task, residual)}, sort_keys=True,
                          default_flow_style=False)  # fmt: skip
    what = f"{algo} residual on the rule" if residual else algo
    return (f"# RL Baselines3 Zoo settings for {what} on PiezoTail-v0 task={task}; written by "
            f"`python -m agents.zoo` from agents/hyperparams.py (do not edit by hand)\n{body}")  # fmt: skip


def write_configs(folder: str | Path = ZOO_DIR) -> list[Path]:
    """Write ``<algo>_<task>.yml`` for every algorithm and task into ``folder``; returns the paths."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    paths = []
    for algo, per_task in HYPERPARAMS.items():
        for task in per_task:
            path = folder / f"{algo}_{task}.yml"
            path.write_text(zoo_yaml(algo, task))
            paths.append(path)
    for algo, task in RESIDUAL:
        path = folder / f"{algo}_{task}_residual.yml"
        path.write_text(zoo_yaml(algo, task, residual=True))
        paths.append(path)
    return paths


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m agents.zoo [--out DIR]``."""
    p = argparse.ArgumentParser(
        prog="python -m agents.zoo",
        description="Write the RL Baselines3 Zoo YAML files of every algorithm and task from "
        "agents/hyperparams.py.",
    )
    p.add_argument("--out", type=Path, default=ZOO_DIR, help=f"folder for the files (default: {ZOO_DIR})")
    args = p.parse_args(argv)
    for path in write_configs(args.out):
        print(path)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
