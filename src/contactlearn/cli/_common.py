"""What the subcommands share: argument types, option groups, parsing of option values, messages."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable, Sequence

import numpy as np

from ..errors import ContactLearnError


def say(text: str) -> None:
    """Progress and information, for people: stderr."""
    print(text, file=sys.stderr)


def warn(text: str) -> None:
    """One line ``warning: ...`` on stderr."""
    print(f"warning: {text}", file=sys.stderr)


def result(text: str) -> None:
    """What the command computed (a summary a script may read): stdout."""
    print(text)


def positive_number(text: str) -> float:
    value = float(text)
    if not 0.0 < value < float("inf"):
        msg = f"expected a positive number, got {text!r}"
        raise argparse.ArgumentTypeError(msg)
    return value


def integer_at_least(minimum: int) -> Callable[[str], int]:
    """An argparse type: an integer >= ``minimum``."""

    def parse(text: str) -> int:
        value = int(text)
        if value < minimum:
            msg = f"expected an integer >= {minimum}, got {text!r}"
            raise argparse.ArgumentTypeError(msg)
        return value

    parse.__name__ = "integer"  # argparse names the type in "invalid integer value: ..."
    return parse


count = integer_at_least(0)
positive_count = integer_at_least(1)


def add_max_deviation(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--max-deviation",
        type=positive_number,
        default=3.0,
        metavar="MM",
        help="drop frames whose keypoints miss a rigid pose by more than this; also the "
        "model error segmentation and type selection tolerate [mm] (default 3)",
    )


def parse_modes(text: str) -> int | str:
    if text == "auto":
        return "auto"
    try:
        count = int(text)
    except ValueError:
        count = 0
    if count < 1:
        msg = f"--modes: expected 'auto' or a positive integer, got {text!r}"
        raise ContactLearnError(msg)
    return count


def parse_constraints(text: str) -> list[str] | str:
    return "auto" if text == "auto" else [name.strip() for name in text.split(",")]


def parse_known(items: Sequence[str]) -> dict[int, dict[str, np.ndarray]]:
    known: dict[int, dict[str, np.ndarray]] = {}
    for item in items:
        target, _, value = item.partition("=")
        mode, _, param = target.partition(".")
        try:
            numbers = np.array([float(v) for v in value.split(",")])
            index = int(mode)
        except ValueError:
            index, numbers = -1, np.zeros(0)
        if index < 0 or not param or not numbers.size or not np.all(np.isfinite(numbers)):
            msg = f"--known {item!r}: expected MODE.PARAM=VALUE[,VALUE...], e.g. 1.radius=0.28"
            raise ContactLearnError(msg)
        known.setdefault(index, {})[param] = numbers[0] if numbers.size == 1 else numbers
    return known
