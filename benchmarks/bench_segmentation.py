"""Segmentation on the shared demonstrations: modes found, agreement with the stored labels, time.

Run: ``python benchmarks/bench_segmentation.py [DATA_DIR] [--repeat N]``. DATA_DIR defaults to
``$CONTACTLEARN_DATA`` or ``../shared/data`` beside the checkout. The stored labels serve only
to evaluate; the segmentation never sees them. Times are medians of N runs of
``segment(..., n_modes="auto")`` on one demonstration (poses already recovered).
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

import numpy as np

from contactlearn.demo import Demonstration
from contactlearn.keypoints import poses_from_keypoints
from contactlearn.segmentation import segment

DEFAULT_DATA = Path(__file__).resolve().parents[1] / ".." / "shared" / "data"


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
        refine=False,
    )
    return {
        "file": path.stem,
        "modes": seg.n_modes,
        "expected": int(reference.max()) + 1,
        "agreement": float(np.mean(seg.labels == reference)),
        "paper_agreement": float(np.mean(paper.labels == reference)),
        "time_ms": 1e3 * float(np.median(times)),
    }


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
    print(f"{'file':<24} {'modes':>7} {'agreement':>10} {'paper GMM':>10} {'time':>9}")
    for r in rows:
        print(
            f"{r['file']:<24} {r['modes']:>3} / {r['expected']:<2} {100 * r['agreement']:>9.1f}%"
            f" {100 * r['paper_agreement']:>9.1f}% {r['time_ms']:>6.0f} ms"
        )
    right = sum(r["modes"] == r["expected"] for r in rows)
    print(
        f"modes right on {right}/{len(rows)}; agreement min "
        f"{100 * min(r['agreement'] for r in rows):.1f}%, median "
        f"{100 * np.median([r['agreement'] for r in rows]):.1f}%; time median "
        f"{np.median([r['time_ms'] for r in rows]):.0f} ms"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
