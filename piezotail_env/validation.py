"""Argument checks shared by the environment and the tasks: each names the parameter and its range."""

from __future__ import annotations

import math
from typing import Any

__all__ = ["check_nonnegative", "check_range"]


def check_nonnegative(name: str, value: Any) -> float:
    """A finite real number >= 0 (not a bool), as a float."""
    if (
        isinstance(value, bool)
        or not isinstance(value, (int, float))
        or not math.isfinite(value)
        or value < 0
    ):
        raise ValueError(f"{name} must be a finite number >= 0, got {value!r}")
    return float(value)


def check_range(name: str, rng: Any, lo: float, hi: float) -> tuple[float, float]:
    """A pair low < high of finite numbers within [lo, hi], as floats."""
    try:
        a, b = (float(rng[0]), float(rng[1]))
    except (TypeError, ValueError, IndexError) as exc:
        raise ValueError(f"{name} must be a pair (low, high), got {rng!r}") from exc
    if len(rng) != 2 or not (math.isfinite(a) and math.isfinite(b)) or not (lo <= a < b <= hi):
        raise ValueError(f"{name} must be a pair low < high within [{lo:g}, {hi:g}], got {rng!r}")
    return a, b
