"""Speed of constraint fitting: fit time against the number of frames, and the cable demo fit.

Run ``python benchmarks/bench_fit.py [--out curve.png]`` (or ``contactlearn bench``). Targets
(issue 2): fit time grows at most linearly with frames up to 100k; the 3-mode fit of the two
plug_threading demos as fast as possible, the whole CLI run <= 1 s.

The frames are synthetic with known geometry (a sphere patch, a rake edge on a tilted plane),
with 1 mm noise; each size is timed after one warm-up fit of the same size, median of repeats.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from contactlearn.bench import bench_fit, fit_curve, threading_fit_time


def plot_curve(result: dict, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    from matplotlib.figure import Figure

    fig = Figure(figsize=(6, 4), layout="constrained")
    ax = fig.add_subplot()
    for kind, points in result["fit_time_vs_frames_s"].items():
        n = np.array([int(k) for k in points])
        t = np.array(list(points.values()))
        ax.loglog(n, t, "o-", label=kind)
    ref = np.array([100, 100_000])
    t0 = result["fit_time_vs_frames_s"]["radius"]["100000"]
    ax.loglog(ref, t0 * ref / ref[-1], "k--", lw=0.8, label="linear")
    ax.set_xlabel("frames")
    ax.set_ylabel("fit time [s] (median)")
    ax.set_title("fit_constraint time against frames")
    ax.legend()
    fig.savefig(path, dpi=120)


def _table(result: dict) -> str:
    curve = result["fit_time_vs_frames_s"]
    lines = ["frames   radius [s]   line_on_plane [s]"]
    for n in curve["radius"]:
        lines.append(f"{int(n):>7}   {curve['radius'][n]:>10.4f}   {curve['line_on_plane'][n]:>17.4f}")
    return "\n".join(lines)


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("bench_fit.png"), help="curve image")
    parser.add_argument("--json", action="store_true", help="print JSON instead of a table")
    args = parser.parse_args()
    result = {"fit_time_vs_frames_s": {k: {str(n): t for n, t in v.items()} for k, v in fit_curve().items()}}
    threading = threading_fit_time()
    if threading is not None:
        result["plug_threading_3_modes"] = threading
    result["pipeline"] = bench_fit(repeats=3)
    plot_curve(result, args.out)
    print(json.dumps(result, indent=1) if args.json else _table(result))
    if not args.json:
        print(json.dumps({k: v for k, v in result.items() if k != "fit_time_vs_frames_s"}, indent=1))
    print(f"wrote {args.out}")
