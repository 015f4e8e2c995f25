"""Checks of scalar settings, shared by the online classes and the file loaders: a clear
``ValueError`` naming the setting, or the value as a plain Python number.

Numbers are Python or NumPy numbers (``np.int64(8)`` is an integer); bools are not numbers here.
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Callable

import numpy as np


def _real(name: str, value: object, expected: str, accept: Callable[[float], bool]) -> float:
    """``value`` as a finite float that ``accept`` s, else ValueError saying ``expected``."""
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, numbers.Real):
        msg = f"{name}: expected {expected}, got {short(value)}"
        raise ValueError(msg)
    try:
        number = float(value)
    except OverflowError:  # an int beyond the float range, e.g. 10**400
        number = math.inf
    if not accept(number):
        msg = f"{name}: expected {expected}, got {short(value)}"
        raise ValueError(msg)
    if not math.isfinite(number):
        msg = f"{name}: expected a finite number, got {short(value)}"
        raise ValueError(msg)
    return number


def positive(name: str, value: float) -> float:
    """``value`` as a float if it is a finite number > 0."""
    return _real(name, value, "a positive number", lambda x: x > 0)


def non_negative(name: str, value: float) -> float:
    """``value`` as a float if it is a finite number >= 0."""
    return _real(name, value, "a number >= 0", lambda x: x >= 0)


def finite(name: str, value: float) -> float:
    """``value`` as a float if it is a finite number."""
    return _real(name, value, "a finite number", lambda x: True)


def positive_int(name: str, value: int) -> int:
    """``value`` as an int if it is a whole number >= 1 (``8.0`` is; ``8.5`` is not)."""
    return int(_real(name, value, "an integer >= 1", lambda x: x >= 1 and (math.isinf(x) or x == int(x))))


def count(name: str, value: int) -> int:
    """``value`` as an int if it is a whole number >= 0."""
    return int(_real(name, value, "an integer >= 0", lambda x: x >= 0 and (math.isinf(x) or x == int(x))))


#: What a NumPy dtype kind that is not a real number holds, for messages.
_NOT_REAL = {"b": "true/false values", "U": "text", "S": "bytes", "c": "complex numbers", "O": "mixed values"}


def real_array(value: object, *, dtype: type = np.float64, finite: bool = True) -> np.ndarray:
    """``value`` as an array of ``dtype``; ValueError (no name: the caller adds it) if it holds
    text, bools, complex or mixed values (an integer beyond int64 is mixed), is ragged, or
    (``finite``) holds NaN or Inf."""
    try:
        array = np.asarray(value)
    except (TypeError, ValueError, OverflowError):
        msg = "expected numbers in rows of one length"
        raise ValueError(msg) from None
    if array.dtype.kind not in "iuf":
        got = _NOT_REAL.get(array.dtype.kind, f"dtype {array.dtype}")
        msg = f"expected real numbers, got {got}"
        raise ValueError(msg)
    with np.errstate(over="ignore"):
        array = array.astype(dtype)
    if finite and not np.all(np.isfinite(array)):
        msg = "expected finite numbers, got NaN or Inf"
        raise ValueError(msg)
    return array


def short(value: object) -> str:
    """``repr(value)``, cut to a readable length (a 400-digit integer is not)."""
    text = repr(value)
    return text if len(text) <= 40 else f"{text[:20]}...{text[-8:]} ({len(text)} characters)"
