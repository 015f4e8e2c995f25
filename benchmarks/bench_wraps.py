"""What the cable-wrap rule of the mode count costs where the cable shortens by little.

Run: ``python benchmarks/bench_wraps.py [DATA_DIR]``.

A threading take whose back-pivot stage is short and scattered (cut to 3.5 s or 4 s, 2 mm of
smooth scatter, several scatter draws) is segmented with the default penalty, with and without
the rule that a cable pivot after a cable pivot must be a shorter cable
(``ConstraintSegmenter(cable_wraps=...)``): the real plug_threading takes (skipped without the
data) and ``synthetic.cable_demo`` with pivots far apart and close together. Printed: how often
the count and the types are right (free, radius, radius).
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

from contactlearn.demonstration import Demonstration, load_demo
from contactlearn.evaluation import add_scatter, candidates, cut_stage
from contactlearn.synthetic import cable_demo

DEFAULT_DATA = Path(__file__).resolve().parents[1] / ".." / "shared" / "data"
RIGHT = ("free", "radius", "radius")


def right(demo: Demonstration, cable_wraps: bool) -> bool:
    f = candidates(demo, cable_wraps=cable_wraps)
    count = f.count_at(1.0)
    return count == 3 and f.types(count) == RIGHT


def row(title: str, demos: list[Demonstration]) -> None:
    counts = [sum(right(d, wraps) for d in demos) for wraps in (True, False)]
    print(f"{title:<58} {counts[0]:>3}/{len(demos):<3} {counts[1]:>6}/{len(demos)}", flush=True)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("data", nargs="?", type=Path,
                        default=Path(os.environ.get("CONTACTLEARN_DATA", DEFAULT_DATA)))  # fmt: skip
    args = parser.parse_args(argv)
    print(f"{'back-pivot stage short and scattered':<58} {'rule':>7} {'no rule':>9}")
    if (args.data / "demos").is_dir():
        takes = [load_demo(args.data / "demos" / f"plug_threading_{k}.csv") for k in (1, 2)]
        row("plug_threading_1, _2: cut to 3.5 / 4 s, 2 mm, draws 0-5",
            [add_scatter(cut_stage(d, 1, cut), 0.002, seed=s) for d in takes for cut in (3.5, 4.0)
             for s in range(6)])  # fmt: skip
    row(
        "synthetic radii 0.28 / 0.14 m: cut to 4 s, 2 mm, seeds 0-11",
        [add_scatter(cut_stage(cable_demo(seed=s).demo, 1, 4.0), 0.002, seed=s) for s in range(12)],
    )
    for radii in ((0.28, 0.24), (0.20, 0.17), (0.28, 0.26)):
        row(f"synthetic radii {radii[0]:.2f} / {radii[1]:.2f} m: cut to 4 s, 2 mm, seeds 0-7",
            [add_scatter(cut_stage(cable_demo(seed=s, radii=radii).demo, 1, 4.0), 0.002, seed=s)
             for s in range(8)])  # fmt: skip
    return 0


if __name__ == "__main__":
    sys.exit(main())
