"""benchmarks/gait_modulation.py: the steady envelope a modulated gait is measured against is the lower
convex hull (checked against mixing every pair of points), and the steady mix weights each gait by the
time it takes in a period."""

import importlib.util
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
_spec = importlib.util.spec_from_file_location("gait_modulation", ROOT / "benchmarks" / "gait_modulation.py")
gm = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(gm)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_the_envelope_is_the_cheapest_mix_of_two_steady_gaits(seed):
    # time-sharing between steady gaits reaches exactly the lower convex hull of their points
    pts = np.random.default_rng(seed).random((25, 2))
    hull = gm.lower_hull(pts)
    for x in np.linspace(hull[0, 0], hull[-1, 0], 11):
        cheapest = min(
            ((q[0] - x) * p[1] + (x - p[0]) * q[1]) / (q[0] - p[0]) if q[0] > p[0] else p[1]
            for p in pts for q in pts if p[0] <= x <= q[0]
        )  # fmt: skip
        assert gm.hull_value(hull, x) == pytest.approx(cheapest, abs=1e-12)


def test_the_envelope_is_convex_and_lies_below_every_point():
    pts = np.random.default_rng(3).random((40, 2))
    hull = gm.lower_hull(pts)
    slopes = np.diff(hull[:, 1]) / np.diff(hull[:, 0])
    assert np.all(np.diff(slopes) > 0.0)
    assert all(gm.hull_value(hull, x) <= y + 1e-12 for x, y in pts)
    assert np.isnan(gm.hull_value(hull, hull[-1, 0] + 1.0))  # no extrapolation


def test_the_steady_mix_weights_each_gait_by_its_time_in_the_period():
    # A A B with A at 10 Hz and B at 5 Hz: A takes 0.2 s of the period, B 0.2 s; averaged over 2 cycles
    a = {"thrust_n": 1.0, "input_power_w": 2.0, "harvested_power_w": 0.1, "duration_s": 2 / 10}
    b = {"thrust_n": 3.0, "input_power_w": 4.0, "harvested_power_w": 0.3, "duration_s": 2 / 5}
    mix = gm.steady_mix("AAB", a, b)
    assert mix["thrust_n"] == pytest.approx(2.0)
    assert mix["harvested_power_w"] == pytest.approx(0.2)
    assert gm.steady_mix("AB", a, b)["input_power_w"] == pytest.approx((2.0 * 0.1 + 4.0 * 0.2) / 0.3)
    excess = gm.transient_excess({"thrust_n": 2.2, "input_power_w": 3.0, "harvested_power_w": 0.2}, mix)
    assert excess == pytest.approx({"thrust_n": 10.0, "input_power_w": 0.0, "harvested_power_w": 0.0})
