"""benchmarks/task_headroom.py: the tag oracle's dynamic programme finds the best gait sequence of a
known load schedule (checked against enumerating every sequence), and the optimum is never below the
rules on the surrogate."""

import importlib.util
import itertools
from pathlib import Path

import numpy as np
import pytest

from piezotail_env.tasks import TagTask

ROOT = Path(__file__).resolve().parents[1]
_spec = importlib.util.spec_from_file_location("task_headroom", ROOT / "benchmarks" / "task_headroom.py")
th = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(th)

#: three gaits: the efficient swim (little harvest), a middle one, the harvesting one (W, N, Hz)
GAITS = {
    "pitch_amplitude_deg": np.array([4.0, 8.0, 12.0]),
    "frequency_hz": np.array([7.0, 13.0, 13.0]),
    "thrust_n": np.array([0.10, 0.39, 0.75]),
    "input_power_w": np.array([0.12, 0.60, 1.60]),
    "harvested_power_w": np.array([0.004, 0.025, 0.051]),
}


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_the_tag_oracle_equals_the_best_of_every_gait_sequence(seed):
    rng = np.random.default_rng(seed)
    task, s = TagTask(), th.scales()
    loads = rng.uniform(0.005, 0.03, 5)
    e0 = float(rng.uniform(0.0, 0.3)) * task.store_capacity_j  # a low store: the flat penalty matters
    oracle = th.TagOracle(loads, GAITS, task, s)
    planned = th.replay_tag(e0, loads, GAITS, s, oracle.gait)
    best = max(th.replay_tag(e0, loads, GAITS, s, lambda n, t, seq=seq: seq[n])
               for seq in itertools.product(range(3), repeat=len(loads)))  # fmt: skip
    assert planned == pytest.approx(best, abs=2e-3)  # the 801-level energy grid's interpolation
    assert planned <= best + 1e-12


def test_on_the_surrogate_the_optima_are_never_below_the_rules():
    gaits, s = th.load_gaits(ROOT / "docs" / "data" / "tag_landscape.csv"), th.scales()
    for res in (th.tradeoff_episodes(gaits, 3, s), th.tag_episodes(gaits, 2, s)):
        assert np.all(res["optimal"] >= res["rule"] - 1e-9)
        assert np.all(res["optimal"] >= res["best constant"] - 1e-9)
