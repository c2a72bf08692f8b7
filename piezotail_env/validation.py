"""Argument checks shared by the environment and the tasks: each names the parameter and its range.

Real numbers are Python ints and floats and numpy integer and floating scalars; bools (Python or
numpy), strings, complex numbers and arrays are refused.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

__all__ = ["check_count", "check_nonnegative", "check_range", "check_real", "is_integer", "is_real"]


def is_real(value: Any) -> bool:
    """True for an int, float or numpy integer/floating scalar that is not a bool."""
    if isinstance(value, (bool, np.bool_)):
        return False
    return isinstance(value, (int, float, np.integer, np.floating))


def is_integer(value: Any) -> bool:
    """True for an int or numpy integer scalar that is not a bool."""
    return not isinstance(value, (bool, np.bool_)) and isinstance(value, (int, np.integer))


def check_real(name: str, value: Any, lo: float, hi: float, lo_open: bool = False) -> float:
    """A finite real number in [lo, hi] ((lo, hi] with ``lo_open``), as a float."""
    left = "(" if lo_open else "["
    if not is_real(value) or not math.isfinite(float(value)):
        raise ValueError(f"{name} must be a finite number in {left}{lo:g}, {hi:g}], got {value!r}")
    v = float(value)
    if not ((v > lo if lo_open else v >= lo) and v <= hi):
        raise ValueError(f"{name} must be a finite number in {left}{lo:g}, {hi:g}], got {value!r}")
    return v


def check_count(name: str, value: Any, lo: int, hi: int) -> int:
    """An integer in [lo, hi] (a numpy integer is accepted, a bool or a float is not), as an int."""
    if not is_integer(value) or not lo <= int(value) <= hi:
        raise ValueError(f"{name} must be an integer in [{lo}, {hi}], got {value!r}")
    return int(value)


def check_nonnegative(name: str, value: Any) -> float:
    """A finite real number >= 0 (not a bool), as a float."""
    if not is_real(value) or not math.isfinite(float(value)) or float(value) < 0:
        raise ValueError(f"{name} must be a finite number >= 0, got {value!r}")
    return float(value)


def check_range(name: str, rng: Any, lo: float, hi: float, allow_equal: bool = False) -> tuple[float, float]:
    """A pair low < high (low <= high with ``allow_equal``) of finite real numbers within [lo, hi], as
    floats."""
    if isinstance(rng, (str, bytes)) or not hasattr(rng, "__len__") or len(rng) != 2:
        raise ValueError(f"{name} must be a pair (low, high), got {rng!r}")
    if not (is_real(rng[0]) and is_real(rng[1])):
        raise ValueError(f"{name} must be a pair of real numbers (low, high), got {rng!r}")
    a, b = float(rng[0]), float(rng[1])
    ordered = a <= b if allow_equal else a < b
    if not (math.isfinite(a) and math.isfinite(b)) or not (lo <= a <= hi and lo <= b <= hi and ordered):
        rel = "<=" if allow_equal else "<"
        raise ValueError(f"{name} must be a pair low {rel} high within [{lo:g}, {hi:g}], got {rng!r}")
    return a, b
