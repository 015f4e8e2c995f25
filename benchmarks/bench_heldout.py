"""Learning judged on recordings it was not tuned on: leave one recording / one session out.

Run: ``python benchmarks/bench_heldout.py [DATA_DIR]`` (DATA_DIR defaults to
``$CONTACTLEARN_DATA`` or ``../shared/data`` beside the checkout).

The one constant of the mode count chosen from data, the scale of the per-mode penalty, is
chosen on the training folds only (:func:`contactlearn.evaluation.choose_penalty`); each
held-out file is then judged alone: the mode count, the types :func:`select_constraint` gives
its modes, and agreement with the authors' labels. Sessions are the takes recorded together
(plug | plug_less | plug_threading; rake_1-5 | rake_take2_*). Also printed: the range of
penalty scales over which all 18 counts are right, and where the geometry shows a contact
begin before the label.
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

import numpy as np

from contactlearn.evaluation import (
    EXPECTED,
    SESSIONS,
    geometric_start,
    held_out,
    held_out_geometry,
    load_shared,
    recording_folds,
)

DEFAULT_DATA = Path(__file__).resolve().parents[1] / ".." / "shared" / "data"


def print_table(title: str, rows) -> None:
    print(f"\n{title}")
    print(f"{'held out':<20} {'fold':<18} {'scale':>6} {'modes':>7} {'types':<32} {'agreement':>9}")
    for r in rows:
        types = ",".join(r.types) + ("" if r.types == r.expected_types else " (wrong)")
        print(f"{r.name:<20} {r.fold:<18} {r.scale:>6.2f} {r.count:>3} / {r.expected:<2} {types:<32} "
              f"{100 * r.agreement:>8.1f}%")  # fmt: skip
    counts = sum(r.count == r.expected for r in rows)
    types = sum(r.right for r in rows)
    agreement = [r.agreement for r in rows]
    print(f"counts right {counts}/{len(rows)}, counts and types {types}/{len(rows)}, agreement min "
          f"{100 * min(agreement):.1f}% median {100 * np.median(agreement):.1f}%")  # fmt: skip


def print_geometry(rows) -> None:
    print("\nthe first contact's geometry from the leave-one-session-out segmentations, against the "
          "data's notes (the back pivot inside the 95 % region; the table normal within 2 deg)")  # fmt: skip
    for r in rows:
        unit, scale = ("cm", 100.0) if r.quantity == "back pivot" else ("deg", 1.0)
        verdict = "right" if r.right else "MISSED"
        print(f"  {r.name:<22} {r.quantity:<12} error {scale * r.error:6.2f} {unit:<3} "
              f"95 % semi-axis {scale * r.half_width:8.2f} {unit:<3} {verdict}")  # fmt: skip
    for quantity in ("back pivot", "table normal"):
        chosen = [r for r in rows if r.quantity == quantity]
        print(f"{quantity}: {sum(r.right for r in chosen)}/{len(chosen)} right")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("data", nargs="?", type=Path,
                        default=Path(os.environ.get("CONTACTLEARN_DATA", DEFAULT_DATA)))  # fmt: skip
    args = parser.parse_args(argv)
    if not (args.data / "demos").is_dir():
        print(f"no demonstrations under {args.data / 'demos'}", file=sys.stderr)
        return 1
    files = load_shared(args.data)
    print_table("leave one recording out", held_out(files, recording_folds(list(files))))
    by_session = held_out(files, SESSIONS)
    print_table("leave one session out", by_session)
    print_geometry(held_out_geometry(files, by_session))
    ranges = {name: f.right_scales(len(EXPECTED[name])) for name, f in files.items()}
    low, high = max(r[0] for r in ranges.values()), min(r[1] for r in ranges.values())
    print("\npenalty scales with the file's count right (all files: "
          f"{low:.2f}-{high:.2f}, {high / low if low > 0 else np.inf:.2f}x wide)")  # fmt: skip
    for name, (lo, hi) in ranges.items():
        print(f"  {name:<20} {lo:.2f}-{hi:.2f}")
    print(
        "\nwhere a contact begins: the label, the geometry (frames already on the contact's "
        "constraint), the travel in between"
    )
    for name, f in files.items():
        for stage in range(1, len(EXPECTED[name])):
            label = float(f.t[np.argmax(f.reference == stage)] - f.t[0])
            start, travel = geometric_start(f, stage)
            print(f"  {name:<20} contact {stage}: label {label:5.1f} s, geometry {start:5.1f} s "
                  f"({label - start:.1f} s, {100 * travel:.1f} cm earlier)")  # fmt: skip
    return 0


if __name__ == "__main__":
    sys.exit(main())
