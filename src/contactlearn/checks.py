"""Checks of scalar settings, shared by the online classes: a clear ``ValueError`` naming the
setting, or the value as a plain Python number."""

from __future__ import annotations

import math


def positive(name: str, value: float) -> float:
    """``value`` as a float if it is a finite number > 0 (not a bool)."""
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not value > 0:
        msg = f"{name}: expected a positive number, got {value!r}"
        raise ValueError(msg)
    if not math.isfinite(value):
        msg = f"{name}: expected a finite number, got {value!r}"
        raise ValueError(msg)
    return float(value)


def non_negative(name: str, value: float) -> float:
    """``value`` as a float if it is a finite number >= 0 (not a bool)."""
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not value >= 0:
        msg = f"{name}: expected a number >= 0, got {value!r}"
        raise ValueError(msg)
    if not math.isfinite(value):
        msg = f"{name}: expected a finite number, got {value!r}"
        raise ValueError(msg)
    return float(value)


def positive_int(name: str, value: int) -> int:
    """``value`` as an int if it is a whole number >= 1 (not a bool)."""
    integral = isinstance(value, (int, float)) and math.isfinite(value) and value == int(value)
    if isinstance(value, bool) or not integral or value < 1:
        msg = f"{name}: expected an integer >= 1, got {value!r}"
        raise ValueError(msg)
    return int(value)
