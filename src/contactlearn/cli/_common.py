"""What the subcommands share: argument types, option groups, parsing of option values, messages."""

from __future__ import annotations

import argparse
import logging
import math
import re
import sys
import warnings
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import numpy as np

from ..fileio import check_output_path

#: The CLI's logger: ``-v`` shows its debug lines, ``-q`` hides information, ``-qq`` warnings too.
log = logging.getLogger("contactlearn.cli")


def say(text: str) -> None:
    """Progress and information, for people: stderr (hidden by ``-q``)."""
    log.info(text)


def warn(text: str) -> None:
    """One line ``warning: ...`` on stderr (hidden by ``-qq``)."""
    log.warning(text)


def error(text: str) -> None:
    """One line ``error: ...`` on stderr, always shown."""
    log.error(text)


def result(text: str) -> None:
    """What the command computed (a summary a script may read): stdout, whatever ``-q`` says."""
    print(text)


class _Stderr(logging.Handler):
    """Writes to the ``sys.stderr`` of the moment (tests swap it), ``warning: `` or ``error: `` first."""

    def emit(self, record: logging.LogRecord) -> None:
        level = "" if record.levelno < logging.WARNING else f"{record.levelname.lower()}: "
        try:
            print(level + record.getMessage().replace("\n", "\n    " if level else "\n"), file=sys.stderr)
        except Exception:  # a closed stderr must not turn a message into a traceback
            self.handleError(record)


def _show_warning(message, category, filename, lineno, file=None, line=None) -> None:
    """A Python warning (ours, numpy's, a library's) as one ``warning: ...`` line, no source line."""
    text = str(message).strip().splitlines()[0] if str(message).strip() else category.__name__
    log.warning(text)


@contextmanager
def speaking(verbosity: int) -> Iterator[None]:
    """Messages of the block through :data:`log`: ``verbosity`` 0 shows information, 1 debug,
    -1 warnings and errors only, -2 errors only. Python warnings become one line each."""
    level = {-2: logging.ERROR, -1: logging.WARNING, 0: logging.INFO}.get(verbosity, logging.DEBUG)
    if verbosity < -2:
        level = logging.ERROR
    package = logging.getLogger("contactlearn")
    handler = _Stderr()
    saved = package.level, package.propagate
    package.addHandler(handler)
    package.setLevel(level)
    package.propagate = False
    with warnings.catch_warnings():
        warnings.simplefilter("default")
        warnings.showwarning = _show_warning
        try:
            yield
        finally:
            package.removeHandler(handler)
            package.setLevel(saved[0])
            package.propagate = saved[1]


def showing_progress() -> bool:
    """Whether progress bars are wanted (not under ``-q``)."""
    return log.isEnabledFor(logging.INFO)


def progress(**options: Any):
    """A tqdm progress bar on stderr, hidden under ``-q``; ``options`` go to ``tqdm``."""
    from tqdm import tqdm

    return tqdm(file=sys.stderr, disable=not showing_progress(), leave=False, mininterval=1.0, **options)


class HelpFormatter(argparse.HelpFormatter):
    """``--help`` with each flag's default, where it has one (not for switches or optional values)."""

    def _get_help_string(self, action: argparse.Action) -> str:
        text = action.help or ""
        shown = action.default not in (None, False, argparse.SUPPRESS) and action.default != []
        if shown and "%(default)" not in text and (action.option_strings or action.nargs == "?"):
            text += " (default: %(default)s)"
        return text


#: A plain decimal number, as people write one: no ``_`` separators, no ``inf``/``nan``, no spaces.
_NUMBER = re.compile(r"[+-]?(\d+(\.\d*)?|\.\d+)([eE][+-]?\d+)?")
_INTEGER = re.compile(r"[+-]?\d+")


def number(text: str) -> float:
    """``text`` as a finite float if it is a plain decimal number (``-0_002`` is not), else ValueError."""
    value = float(text) if _NUMBER.fullmatch(text) else math.nan
    if not math.isfinite(value):
        msg = f"expected a number, got {text!r}"
        raise ValueError(msg)
    return value


def positive_number(text: str) -> float:
    """An argparse type: a finite number > 0."""
    try:
        value = number(text)
    except ValueError:
        value = 0.0
    if not value > 0.0:
        msg = f"expected a positive number, got {text!r}"
        raise argparse.ArgumentTypeError(msg)
    return value


def integer_at_least(minimum: int) -> Callable[[str], int]:
    """An argparse type: an integer >= ``minimum``, written as digits."""

    def parse(text: str) -> int:
        if not _INTEGER.fullmatch(text) or int(text) < minimum:
            msg = f"expected an integer >= {minimum}, got {text!r}"
            raise argparse.ArgumentTypeError(msg)
        return int(text)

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
        "model error segmentation and type selection tolerate [mm]",
    )


def mode_count(text: str) -> int | str:
    """An argparse type: ``auto`` or a number of modes >= 1."""
    if text == "auto":
        return "auto"
    if not _INTEGER.fullmatch(text) or int(text) < 1:
        msg = f"expected 'auto' or a positive integer, got {text!r}"
        raise argparse.ArgumentTypeError(msg)
    return int(text)


def constraint_types(text: str) -> list[str] | str:
    """An argparse type: ``auto`` or comma-separated constraint types (``free,radius``)."""
    if text == "auto":
        return "auto"
    from ..constraints import CONSTRAINT_TYPES

    names = [name.strip() for name in text.split(",")]
    for name in names:
        if name not in CONSTRAINT_TYPES:
            known = ", ".join(CONSTRAINT_TYPES)
            msg = f"unknown constraint type {name!r}: expected 'auto' or some of {known}"
            raise argparse.ArgumentTypeError(msg)
    return names


def known_value(text: str) -> tuple[int, str, np.ndarray]:
    """An argparse type: ``MODE.PARAM=VALUE[,VALUE...]`` (a known parameter, metres)."""
    target, _, value = text.partition("=")
    mode, _, param = target.partition(".")
    try:
        numbers = np.array([number(v) for v in value.split(",")])
    except ValueError:
        numbers = np.zeros(0)
    if not _INTEGER.fullmatch(mode) or int(mode) < 0 or not param.isidentifier() or not numbers.size:
        msg = f"expected MODE.PARAM=VALUE[,VALUE...] in metres, e.g. 1.radius=0.28, got {text!r}"
        raise argparse.ArgumentTypeError(msg)
    return int(mode), param, numbers


def known_params(items: Sequence[tuple[int, str, np.ndarray]]) -> dict[int, dict[str, np.ndarray]]:
    """``--known`` values by mode, each parameter as given (sizes are checked by the fit)."""
    known: dict[int, dict[str, np.ndarray]] = {}
    for index, param, numbers in items:
        known.setdefault(index, {})[param] = numbers
    return known


def output_file(text: str, *, flag: str = "-o") -> Path:
    """``text`` if a file can be written there, else a one-line OutputError (exit 1)."""
    return check_output_path(text, flag=flag)


def plot_file(text: str | None, *, default_name: str) -> Path | None:
    """Where ``--plot`` draws: in a folder, ``default_name``; a name without a figure suffix
    gets ``.png``. None when no figure was asked for."""
    if text is None:
        return None
    path = Path(text)
    if path.is_dir():
        path = path / default_name
    elif path.suffix[1:].lower() not in _figure_formats():
        path = path.with_name(path.name + ".png")
    return check_output_path(path, flag="--plot")


def _figure_formats() -> set[str]:
    from matplotlib.backend_bases import FigureCanvasBase

    return set(FigureCanvasBase.get_supported_filetypes())
