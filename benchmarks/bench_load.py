"""Load: ``contactlearn fit`` on long demonstrations — wall time, peak memory, model size.

Run ``python benchmarks/bench_load.py [--frames 10000 50000 100000 200000] [--out load.png]``.
Each size is a synthetic cable demonstration (``synthetic.cable_demo``: free space, then taut
around two pivots, 1 mm keypoint noise) at 100 Hz with ``frames / 3`` frames per mode, written
as CSV and fitted by the CLI in a fresh process, as a user runs it: the times include Python's
start and the imports (~1.5 s). Peak memory is the process's maximum resident set
(``wait4``). Targets (issue 10): 200k frames in <= 10 s and <= 300 MB, and a model file that
stays small (the model stores a pose each ``model.TRAJECTORY_SPACING`` of motion, so its size
follows the path, not the frame count).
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

from contactlearn.synthetic import cable_demo

RATE = 100.0  # [Hz]


def fit_once(frames: int, folder: Path) -> dict:
    demo = cable_demo(frames_per_mode=frames // 3, rate=RATE, seed=0).demo
    csv, model = folder / f"demo_{frames}.csv", folder / f"model_{frames}.json"
    demo.to_csv(csv)
    start = time.perf_counter()
    child = subprocess.Popen([sys.executable, "-m", "contactlearn", "-q", "fit", str(csv), "-o", str(model)],
                             stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)  # fmt: skip
    _, status, usage = os.wait4(child.pid, 0)
    seconds = time.perf_counter() - start
    error = child.stderr.read().decode().strip() if child.stderr else ""
    if os.waitstatus_to_exitcode(status) != 0:
        return {"frames": demo.n_frames, "error": error}
    return {
        "frames": demo.n_frames,
        "seconds": round(seconds, 2),
        "peak_mb": round(usage.ru_maxrss / 1024, 1),
        "model_mb": round(model.stat().st_size / 1e6, 3),
        "csv_mb": round(csv.stat().st_size / 1e6, 1),
        "stored_poses": sum(len(m["trajectory"]["t"]) for m in json.loads(model.read_text())["modes"]),
    }


def plot(rows: list[dict], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    from matplotlib.figure import Figure

    rows = [r for r in rows if "seconds" in r]
    fig = Figure(figsize=(9, 3.2), layout="constrained")
    n = [r["frames"] for r in rows]
    for ax, key, label, target in zip(fig.subplots(1, 3), ("seconds", "peak_mb", "model_mb"),
                                      ("wall time [s]", "peak memory [MB]", "model file [MB]"),
                                      (10.0, 300.0, None), strict=True):  # fmt: skip
        ax.plot(n, [r[key] for r in rows], "o-")
        if target is not None:
            ax.axhline(target, color="C3", ls="--", lw=0.8, label="target at 200k")
            ax.legend()
        ax.set_xlabel("frames")
        ax.set_ylabel(label)
        ax.set_ylim(bottom=0)
    fig.suptitle("contactlearn fit on a synthetic cable demonstration at 100 Hz")
    fig.savefig(path, dpi=120)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, nargs="+", default=[10_000, 50_000, 100_000, 200_000])
    parser.add_argument("--out", type=Path, help="draw the curve into this PNG")
    parser.add_argument("--json", type=Path, help="write the rows as JSON")
    args = parser.parse_args()
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for frames in args.frames:
            rows.append(fit_once(frames, Path(tmp)))
            print(json.dumps(rows[-1]), flush=True)
    if args.json:
        args.json.write_text(json.dumps(rows, indent=1) + "\n")
    if args.out:
        plot(rows, args.out)


if __name__ == "__main__":
    main()
