"""The ``contactlearn`` command: argument parsing, progress and exit codes — no algorithms.

One module per subcommand (or pair of close subcommands), each with an ``add`` that registers it;
what they share is in ``_common``. Exit status: 0 on success, 1 with a one-line ``error: ...`` on
bad input (any :class:`~contactlearn.errors.ContactLearnError`), 2 on bad usage (argparse).
Every command runs in one :func:`~contactlearn.fileio.output_transaction`: its output files
appear together when it succeeds, and none of them when it fails or is interrupted.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path

from .. import __version__
from ..errors import ContactLearnError
from ..fileio import output_transaction
from . import bench, calibrate, camera, demo, detect, label, learn, lift, replay, ros, sim, train_keypoints
from ._common import HelpFormatter, error, say, speaking

#: Kept out of the module docstring, which ``python -OO`` strips.
DESCRIPTION = "Teach a robot contact-rich tasks from vision-only demonstrations."

#: The subcommands, in the order ``--help`` lists them.
COMMANDS = (
    lift.add,
    learn.add_fit,
    learn.add_segment,
    replay.add,
    ros.add,
    sim.add,
    calibrate.add,
    camera.add,
    label.add,
    train_keypoints.add,
    detect.add,
    demo.add,
    bench.add,
)


def _add_verbosity(p: argparse.ArgumentParser, *, default: object) -> None:
    p.add_argument("-v", "--verbose", action="count", default=default, help="say more (debug lines)")
    p.add_argument(
        "-q", "--quiet", action="count", default=default, help="no progress; -qq: no warnings either"
    )


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="contactlearn", description=DESCRIPTION, formatter_class=HelpFormatter
    )
    parser.add_argument("--version", action="version", version=f"contactlearn {__version__}")
    _add_verbosity(parser, default=0)
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for add in COMMANDS:
        add(sub)
    for command in sub.choices.values():  # -v/-q also after the subcommand, without resetting
        _add_verbosity(command, default=argparse.SUPPRESS)
        command.formatter_class = HelpFormatter
    return parser


def _listing(path: Path) -> str:
    """A written file, or a new folder with the files in it."""
    if not path.is_dir():
        return str(path)
    inside = sorted(str(p.relative_to(path)) for p in path.rglob("*") if p.is_file())
    return f"{path}/: {', '.join(inside)}"


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    transaction = None
    with speaking(args.verbose - args.quiet):
        try:
            with output_transaction() as transaction:
                args.run(args)
            for path in transaction.committed:
                say(f"wrote {_listing(path)}")
        except ContactLearnError as problem:
            error(str(problem))
            return 1
        except KeyboardInterrupt:
            written = transaction.committed if transaction is not None else []
            if written:
                error(f"interrupted after writing {', '.join(map(str, written))}")
            else:
                error("interrupted, nothing written")
            return 130
    return 0


if __name__ == "__main__":
    sys.exit(main())
