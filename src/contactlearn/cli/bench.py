"""``contactlearn bench``: time the offline and online stages."""

from __future__ import annotations

import argparse

from ._common import progress, result


def add(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("bench", help="time the offline and online stages")
    p.add_argument("--json", action="store_true", help="print machine-readable results")
    p.set_defaults(run=_run_bench)


def _run_bench(args: argparse.Namespace) -> None:
    import json

    from ..bench import format_results, run_all

    with progress(total=8, unit="section", desc="bench") as bar:

        def next_section(name: str) -> None:
            if bar.n or name != "fit":
                bar.update(1)
            bar.set_postfix_str(name)

        results = run_all(on_section=next_section)
        bar.update(1)
    result(json.dumps(results, indent=1, default=str) if args.json else format_results(results))
