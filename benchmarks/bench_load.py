"""Load: ``contactlearn fit`` on long demonstrations — wall time, peak memory, model size.

Run ``python benchmarks/bench_load.py [--frames 10000 50000 100000 200000] [--out load.png]``
(under ``flock`` when other timed runs share the machine).
Each size is a synthetic cable demonstration (``synthetic.cable_demo``: free space, then taut
around two pivots, 1 mm keypoint noise) at 100 Hz (``--rate``) with ``frames / 3`` frames per
mode, the same motion at any size (a longer demonstration is a slower one), written
as CSV and fitted by the CLI in a fresh process, as a user runs it: the times include Python's
start and the imports (~1.5 s). Peak memory is the process's maximum resident set
(``wait4``). Targets (issue 10): 200k frames in <= 10 s and <= 300 MB, and a model file that
stays small (the model stores a pose each time a keypoint has moved ``model.TRAJECTORY_SPACING``
from the last one stored: its size grows with the frames only as the keypoint noise crosses it).
Each row also says whether the fit is right: the
modes' types against the truth (free, radius, radius) and each pivot's distance from the true
one [mm]; ``--fit labels`` fits on the file's true labels instead (``--use-labels``: no
segmentation), ``--fit both`` (the default) does both.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from contactlearn.synthetic import cable_demo

RATE = 100.0  # [Hz]


def fit_once(frames: int, folder: Path, *, use_labels: bool = False, rate: float = RATE) -> dict:
    synthetic = cable_demo(frames_per_mode=frames // 3, rate=rate, seed=0)
    demo = synthetic.demo
    csv, model = folder / f"demo_{frames}.csv", folder / f"model_{frames}.json"
    demo.to_csv(csv)
    command = [sys.executable, "-m", "contactlearn", "-q", "fit", str(csv), "-o", str(model)]
    start = time.perf_counter()
    child = subprocess.Popen([*command, *(["--use-labels"] if use_labels else [])],
                             stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)  # fmt: skip
    _, status, usage = os.wait4(child.pid, 0)
    seconds = time.perf_counter() - start
    error = child.stderr.read().decode().strip() if child.stderr else ""
    if os.waitstatus_to_exitcode(status) != 0:
        return {"frames": demo.n_frames, "error": error}
    modes = json.loads(model.read_text())["modes"]
    return {
        "frames": demo.n_frames,
        "seconds": round(seconds, 2),
        "peak_mb": round(usage.ru_maxrss / 1024, 1),
        "model_mb": round(model.stat().st_size / 1e6, 3),
        "csv_mb": round(csv.stat().st_size / 1e6, 1),
        "stored_poses": sum(len(m["trajectory"]["t"]) for m in modes),
        "types": [m["constraint"]["type"] for m in modes],
        "right_types": [m["constraint"]["type"] for m in modes] == synthetic.types,
        "pivot_error_mm": _pivot_errors(modes, synthetic.truth),
    }


def _pivot_errors(modes: list[dict], truth: list[dict]) -> list[float] | None:
    """Each true pivot's distance [mm] from the fitted one of the same order; None if the count
    of pivots differs."""
    fitted = [m["constraint"]["params"]["center"] for m in modes if m["constraint"]["type"] == "radius"]
    true = [t["center"] for t in truth if "center" in t]
    if len(fitted) != len(true):
        return None
    distances = np.linalg.norm(np.subtract(fitted, true), axis=1)
    return [round(1e3 * float(d), 1) for d in distances]


def plot(rows: list[dict], path: Path, *, rate: float) -> None:
    import matplotlib

    matplotlib.use("Agg")
    from matplotlib.figure import Figure

    fig = Figure(figsize=(10, 3.4), layout="constrained")
    axes = fig.subplots(1, 3)
    for i, fit in enumerate(("automatic", "labels")):
        done = [r for r in rows if "seconds" in r and r["fit"] == fit]
        n = np.array([r["frames"] for r in done])
        wrong = np.array([not r["right_types"] for r in done], dtype=bool)
        for ax, key in zip(axes, ("seconds", "peak_mb", "model_mb"), strict=True):
            y = np.array([r[key] for r in done])
            ax.plot(n, y, "o-", color=f"C{i}", label="fit" if fit == "automatic" else "fit --use-labels")
            ax.plot(n[wrong], y[wrong], "x", color="C3", ms=10, mew=2,
                    label="wrong modes" if fit == "automatic" and wrong.any() else None)  # fmt: skip
    for ax, label, target in zip(axes, ("wall time [s]", "peak memory [MB]", "model file [MB]"),
                                 (10.0, 300.0, None), strict=True):  # fmt: skip
        if target is not None:
            ax.axhline(target, color="C3", ls="--", lw=0.8, label="target at 200k")
        ax.set_xlabel("frames")
        ax.set_ylabel(label)
        ax.set_ylim(bottom=0)
    axes[0].legend(fontsize=8)
    fig.suptitle(f"contactlearn fit on a synthetic cable demonstration at {rate:g} Hz (whole process)")
    fig.savefig(path, dpi=120)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, nargs="+", default=[10_000, 50_000, 100_000, 200_000])
    parser.add_argument("--out", type=Path, help="draw the curve into this PNG")
    parser.add_argument("--json", type=Path, help="write the rows as JSON")
    parser.add_argument("--fit", choices=["automatic", "labels", "both"], default="both",
                        help="segment, fit on the true labels (--use-labels), or both")  # fmt: skip
    parser.add_argument("--rate", type=float, default=RATE, help=f"frame rate [Hz] (default {RATE:g})")
    args = parser.parse_args()
    fits = ["automatic", "labels"] if args.fit == "both" else [args.fit]
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for frames in args.frames:
            for fit in fits:
                row = fit_once(frames, Path(tmp), use_labels=fit == "labels", rate=args.rate)
                rows.append({"fit": fit, **row})
                print(json.dumps(rows[-1]), flush=True)
    if args.json:
        args.json.write_text(json.dumps(rows, indent=1) + "\n")
    if args.out:
        plot(rows, args.out, rate=args.rate)


if __name__ == "__main__":
    main()
