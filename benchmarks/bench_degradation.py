"""The learning stage on degraded copies of the shared demonstrations: counts and types.

Run: ``python benchmarks/bench_degradation.py [DATA_DIR] [--files NAME ...]``.

Each shared demonstration is degraded in the ways real recordings are
(:func:`contactlearn.evaluation.degradations`): its first contact cut to 3.5 s, 40 % of its
last stage's frames dropped, a hinge kept for half its rotation, 2 mm of smooth rigid scatter,
repeated and (0, 0, 0) frames and a 1e12 coordinate injected, resampled at 15 and 30 Hz. Each
copy is learned alone (``fit_task``, everything automatic, default settings) and compared with
the modes and types of the data's notes; agreement is with the degraded copy's labels.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

import numpy as np

from contactlearn.demonstration import load_demo
from contactlearn.errors import ContactLearnError
from contactlearn.evaluation import EXPECTED, degradations
from contactlearn.pipeline import fit_task

DEFAULT_DATA = Path(__file__).resolve().parents[1] / ".." / "shared" / "data"


def outcome(demo, expected) -> tuple[bool, str]:
    try:
        result = fit_task([demo])
    except ContactLearnError as error:
        return False, f"error: {error}"[:60]
    types = tuple(fit.type for fit in result.fits)
    d = result.demos[0]
    agreement = float(np.mean(d.segmentation.labels == d.demo.labels[d.poses.kept]))
    return types == tuple(expected), f"{','.join(types)} ({100 * agreement:.0f}%)"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("data", nargs="?", type=Path,
                        default=Path(os.environ.get("CONTACTLEARN_DATA", DEFAULT_DATA)))  # fmt: skip
    parser.add_argument("--files", nargs="*", default=list(EXPECTED), help="shared demonstrations to degrade")
    args = parser.parse_args(argv)
    if not (args.data / "demos").is_dir():
        print(f"no demonstrations under {args.data / 'demos'}", file=sys.stderr)
        return 1
    right: dict[str, list[bool]] = {}
    start = time.perf_counter()
    for name in args.files:
        demo, expected = load_demo(args.data / "demos" / f"{name}.csv"), EXPECTED[name]
        for kind, degrade in degradations(expected).items():
            ok, found = outcome(degrade(demo), expected)
            right.setdefault(kind, []).append(ok)
            print(f"{name:<20} {kind:<32} {'right' if ok else 'WRONG':<6} {found}")
    print("\ncounts and types right, per degradation:")
    for kind, oks in right.items():
        print(f"  {kind:<32} {sum(oks)}/{len(oks)}")
    total = [ok for oks in right.values() for ok in oks]
    print(f"  {'all':<32} {sum(total)}/{len(total)}  ({time.perf_counter() - start:.0f} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
