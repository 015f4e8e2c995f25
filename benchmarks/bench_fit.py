"""Speed of constraint fitting: fit time against the number of frames, and the cable demo fit.

Run ``python benchmarks/bench_fit.py [--out curve.png]`` (or ``contactlearn bench``). Targets
(issue 2): fit time grows at most linearly with frames up to 100k; the 3-mode fit of the two
plug_threading demos (stored labels; the modes' fit only, process start excluded) as fast as
possible, the whole CLI run <= 1 s.

The frames are synthetic with known geometry (a sphere patch, a rake edge on a tilted plane),
with 1 mm noise; each size is timed in a fresh cache-free state after one warm-up fit of the
same size, median of ``repeats``.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from contactlearn.constraints.fit import fit_constraint
from contactlearn.geometry import pose_from_rotation_translation, poses_from_positions

SIZES = (100, 300, 1_000, 3_000, 10_000, 30_000, 100_000)
DATA = Path(__file__).resolve().parents[1] / ".." / "shared" / "data" / "demos"


def sphere_frames(n: int, seed: int = 0) -> np.ndarray:
    """Positions on a +-0.5 rad patch of a 0.29 m sphere, 1 mm noise, as (n, 4, 4) poses."""
    rng = np.random.default_rng(seed)
    s = np.linspace(0, 1, n)
    az, el = -np.pi / 2 + 0.5 * np.sin(2 * np.pi * s), 0.6 + 0.25 * np.sin(4 * np.pi * s + 0.3)
    d = np.column_stack([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)])
    return poses_from_positions([-0.31, -0.36, -0.04] + 0.29 * d + rng.normal(0, 1e-3, (n, 3)))


def rake_frames(n: int, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """A rake edge (object x axis) sliding and tilting on a tilted plane; poses and keypoints."""
    rng = np.random.default_rng(seed)
    s = np.linspace(0, 1, n)
    normal = np.array([0.05, -0.03, 1.0]) / np.linalg.norm([0.05, -0.03, 1.0])
    frame = Rotation.align_vectors([normal], [[0, 0, 1]])[0]
    local = Rotation.from_euler("ZX", np.column_stack([0.4 * np.sin(2 * np.pi * s),
                                                      0.5 + 0.25 * np.sin(3 * np.pi * s)]))  # fmt: skip
    R = (frame * local).as_matrix()
    slide = np.column_stack([0.08 * np.sin(2 * np.pi * s), 0.15 * s, np.zeros(n)])
    p = 0.02 * normal + frame.apply(slide) + rng.normal(0, 1e-3, (n, 3))
    keypoints = np.array([[-0.04, 0, 0], [0.04, 0, 0], [0, 0.2, 0.05]])
    return pose_from_rotation_translation(R, p), keypoints


def _time(kind: str, poses: np.ndarray, repeats: int, **kwargs) -> float:
    """Median wall time [s] of ``fit_constraint(kind, poses, **kwargs)`` after one warm-up."""
    fit_constraint(kind, poses, **kwargs)
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        fit_constraint(kind, poses, **kwargs)
        times.append(time.perf_counter() - start)
    return float(np.median(times))


def fit_curve(sizes=SIZES) -> dict[str, dict[int, float]]:
    """Median fit time [s] per number of frames, for ``radius`` and ``line_on_plane``."""
    curve: dict[str, dict[int, float]] = {"radius": {}, "line_on_plane": {}}
    for n in sizes:
        repeats = 5 if n <= 10_000 else 1
        curve["radius"][n] = _time("radius", sphere_frames(n), repeats)
        poses, keypoints = rake_frames(n)
        curve["line_on_plane"][n] = _time("line_on_plane", poses, repeats, keypoints=keypoints)
    return curve


def threading_fit_time() -> dict[str, float] | None:
    """Fit-only time [s] of the 3-mode cable model from plug_threading_1+2 (stored labels)."""
    from contactlearn.demo import load_demo
    from contactlearn.keypoints import poses_from_keypoints

    paths = [DATA / f"plug_threading_{k}.csv" for k in (1, 2)]
    if not all(p.is_file() for p in paths):
        return None
    modes = [[], [], []]
    for path in paths:
        demo = load_demo(path)
        recovered = poses_from_keypoints(demo.keypoints)
        labels = demo.labels[recovered.kept]
        for k in range(3):
            modes[k].append(recovered.poses[labels == k])
    out = {}
    start = time.perf_counter()
    for k, kind in enumerate(["free", "radius", "radius"]):
        groups = np.concatenate([np.full(len(m), i) for i, m in enumerate(modes[k])])
        t0 = time.perf_counter()
        fit_constraint(kind, np.concatenate(modes[k]), groups=groups)
        out[f"mode_{k}_{kind}_s"] = time.perf_counter() - t0
    out["total_first_call_s"] = time.perf_counter() - start
    return out


def bench_fit(sizes=SIZES) -> dict:
    """Everything this benchmark measures, JSON-ready (``contactlearn bench`` prints it)."""
    out: dict = {"fit_time_vs_frames_s": {k: {str(n): t for n, t in v.items()}
                                          for k, v in fit_curve(sizes).items()}}  # fmt: skip
    threading = threading_fit_time()
    if threading is not None:
        out["plug_threading_3_modes"] = threading
    return out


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
    result = bench_fit()
    plot_curve(result, args.out)
    print(json.dumps(result, indent=1) if args.json else _table(result))
    if "plug_threading_3_modes" in result:
        print(json.dumps(result["plug_threading_3_modes"], indent=1))
    print(f"wrote {args.out}")
