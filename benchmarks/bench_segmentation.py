"""Segmentation on the shared demonstrations: modes found, agreement with the stored labels, time.

Run: ``python benchmarks/bench_segmentation.py [DATA_DIR] [--repeat N]``. DATA_DIR defaults to
``$CONTACTLEARN_DATA`` or ``../shared/data`` beside the checkout. The stored labels serve only
to evaluate; the segmentation never sees them. Times are medians of N runs of
``segment(..., n_modes="auto")`` on one demonstration (poses already recovered).

``penalty x`` is how robust the count is: the range of factors on the per-mode penalty
(``min_duration`` of motion in a third of the object's DOFs) over which the stored count
still wins.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

import numpy as np

from contactlearn.demonstration import Demonstration
from contactlearn.keypoints import poses_from_keypoints
from contactlearn.segmentation import ConstraintSegmenter, segment
from contactlearn.segmentation.constraint import mode_penalty

DEFAULT_DATA = Path(__file__).resolve().parents[1] / ".." / "shared" / "data"
MIN_DURATION = ConstraintSegmenter().min_duration  # [s] the per-mode penalty's motion time
N_DOF = {"position": 3, "pose": 6}


def bench_file(path: Path, repeat: int) -> dict:
    """Segment one demonstration ``repeat`` times; its modes, agreement and median time."""
    demo = Demonstration.from_csv(path)
    kp = poses_from_keypoints(demo.keypoints)
    t, reference = demo.t[kp.kept], demo.labels[kp.kept]
    times, seg = [], None
    for _ in range(repeat):
        start = time.perf_counter()
        seg = segment(t, kp.poses, pose_kind=kp.pose_kind, keypoints=kp.reference)
        times.append(time.perf_counter() - start)
    paper = segment(
        t,
        kp.poses,
        n_modes=int(reference.max()) + 1,
        pose_kind=kp.pose_kind,
        keypoints=kp.reference,
        method="gmm",
    )
    expected = int(reference.max()) + 1
    penalty = mode_penalty(MIN_DURATION, t, N_DOF[kp.pose_kind])
    return {
        "file": path.stem,
        "modes": seg.n_modes,
        "expected": expected,
        "penalty_range": penalty_range(seg.scores, expected, penalty),
        "agreement": float(np.mean(seg.labels == reference)),
        "paper_agreement": float(np.mean(paper.labels == reference)),
        "time_ms": 1e3 * float(np.median(times)),
    }


def penalty_range(scores: dict[int, float], right: int, penalty: float) -> tuple[float, float]:
    """Factors f on the per-mode ``penalty`` (score = cost + (M - 1) f penalty) for which the
    ``right`` count keeps the least score; rejected counts (inf) never win."""
    cost = {m: s - (m - 1) * penalty for m, s in scores.items() if np.isfinite(s)}
    if right not in cost:
        return (np.nan, np.nan)
    low = max(
        [(cost[right] - c) / ((m - right) * penalty) for m, c in cost.items() if m > right], default=0.0
    )
    high = min(
        [(c - cost[right]) / ((right - m) * penalty) for m, c in cost.items() if m < right], default=np.inf
    )
    return (max(low, 0.0), high)


def run(data_dir: Path, repeat: int = 5) -> list[dict]:
    return [bench_file(path, repeat) for path in sorted((data_dir / "demos").glob("*.csv"))]


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "data", nargs="?", type=Path, default=Path(os.environ.get("CONTACTLEARN_DATA", DEFAULT_DATA))
    )
    parser.add_argument("--repeat", type=int, default=5)
    args = parser.parse_args(argv)
    if not (args.data / "demos").is_dir():
        print(f"no demonstrations under {args.data / 'demos'}", file=sys.stderr)
        return 1
    rows = run(args.data, args.repeat)
    print(f"{'file':<24} {'modes':>7} {'agreement':>10} {'paper GMM':>10} {'time':>9} {'penalty x':>13}")
    for r in rows:
        low, high = r["penalty_range"]
        print(
            f"{r['file']:<24} {r['modes']:>3} / {r['expected']:<2} {100 * r['agreement']:>9.1f}%"
            f" {100 * r['paper_agreement']:>9.1f}% {r['time_ms']:>6.0f} ms {low:>6.2f}-{high:<5.2f}"
        )
    right = sum(r["modes"] == r["expected"] for r in rows)
    print(
        f"modes right on {right}/{len(rows)}; agreement min "
        f"{100 * min(r['agreement'] for r in rows):.1f}%, median "
        f"{100 * np.median([r['agreement'] for r in rows]):.1f}%; time median "
        f"{np.median([r['time_ms'] for r in rows]):.0f} ms; every count right for penalty x "
        f"{max(r['penalty_range'][0] for r in rows):.2f}-{min(r['penalty_range'][1] for r in rows):.2f}"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
