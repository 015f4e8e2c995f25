"""The learning stage on degraded copies of the shared demonstrations: counts and types.

Run: ``python benchmarks/bench_degradation.py [DATA_DIR] [--files NAME ...] [--held-out]``.

Each shared demonstration is degraded in the ways real recordings are
(:func:`contactlearn.evaluation.degradations`): its first contact cut to 3.5 s, 40 % of its
last stage's frames dropped, a hinge kept for half its rotation, 2 mm of smooth rigid scatter,
repeated and (0, 0, 0) frames and a 1e12 coordinate injected, resampled at 15 and 30 Hz. Each
copy is learned alone (``fit_task``, everything automatic, default settings) and compared with
the modes and types of the data's notes; agreement is with the degraded copy's labels.

``--held-out``: leave one session out instead of the default penalty: the scale is chosen on
the other sessions' copies, clean and degraded (:func:`contactlearn.evaluation.choose_penalty`:
the centre of the scales that get the most training counts right), and each held-out copy is
judged at it (count and the types the selection gives its modes). Also printed: the scale this
procedure chooses on every session, the default of ``ConstraintSegmenter.penalty``.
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
from contactlearn.evaluation import (
    EXPECTED,
    choose_penalty,
    copy_folds,
    degradations,
    degraded_copies,
    held_out,
)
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


def held_out_table(data: Path, names: list[str]) -> int:
    start = time.perf_counter()
    files, expected = degraded_copies(data, names)
    rows = held_out(files, copy_folds(list(files)), expected)
    right: dict[str, list[bool]] = {}
    for r in rows:
        kind = r.name.split(" | ")[1] if " | " in r.name else "none"
        right.setdefault(kind, []).append(r.right)
        print(f"{r.name:<52} scale {r.scale:4.2f}  {'right' if r.right else 'WRONG':<6} "
              f"{','.join(r.types)} ({100 * r.agreement:.0f}%)")  # fmt: skip
    for key in set(expected) - set(files):
        right.setdefault(key.split(" | ")[1] if " | " in key else "none", []).append(False)
        print(f"{key:<52} WRONG  cannot be segmented")
    print("\nleave one session out, counts and types right, per degradation:")
    for kind, oks in right.items():
        print(f"  {kind:<32} {sum(oks)}/{len(oks)}")
    total = [ok for oks in right.values() for ok in oks]
    scales = sorted({r.scale for r in rows})
    print(f"  {'all':<32} {sum(total)}/{len(total)}  (scales chosen {scales[0]:.2f}-{scales[-1]:.2f}; "
          f"{time.perf_counter() - start:.0f} s)")  # fmt: skip
    print(f"the scale chosen on every session's copies: {choose_penalty(list(files.values()), expected):.2f}")
    return 0


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("data", nargs="?", type=Path,
                        default=Path(os.environ.get("CONTACTLEARN_DATA", DEFAULT_DATA)))  # fmt: skip
    parser.add_argument("--files", nargs="*", default=list(EXPECTED), help="shared demonstrations to degrade")
    parser.add_argument("--held-out", action="store_true",
                        help="leave one session out: the penalty chosen on the other sessions")  # fmt: skip
    args = parser.parse_args(argv)
    if not (args.data / "demos").is_dir():
        print(f"no demonstrations under {args.data / 'demos'}", file=sys.stderr)
        return 1
    if args.held_out:
        return held_out_table(args.data, args.files)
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
