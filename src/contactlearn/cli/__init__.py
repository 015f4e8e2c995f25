"""The ``contactlearn`` command: argument parsing, progress and exit codes — no algorithms.

One module per subcommand (or pair of close subcommands), each with an ``add`` that registers it;
what they share is in ``_common``. Exit status: 0 on success, 1 with a one-line ``error: ...`` on
bad input (any :class:`~contactlearn.errors.ContactLearnError`), 2 on bad usage (argparse).
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence

from ..errors import ContactLearnError
from . import bench, demo, learn, lift, replay, ros

#: Kept out of the module docstring, which ``python -OO`` strips.
DESCRIPTION = "Teach a robot contact-rich tasks from vision-only demonstrations."

#: The subcommands, in the order ``--help`` lists them.
COMMANDS = (lift.add, learn.add_fit, learn.add_segment, replay.add, ros.add, demo.add, bench.add)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="contactlearn", description=DESCRIPTION)
    sub = parser.add_subparsers(dest="command", required=True)
    for add in COMMANDS:
        add(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        args.run(args)
    except ContactLearnError as error:
        print(f"error: {error}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print("error: interrupted", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
