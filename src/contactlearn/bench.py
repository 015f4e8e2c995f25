"""``contactlearn bench``: timings of the offline and online stages on this machine.

Every figure is a median over repeats. The real recordings are used when they are found
(``$CONTACTLEARN_DATA`` or ``../shared/data``); otherwise the synthetic ones.
"""

from __future__ import annotations

import os
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

Result = dict[str, Any]


def median_time(fn: Callable[[], object], *, repeats: int = 5, number: int = 1) -> float:
    """Median wall time [s] of one call of ``fn``, over ``repeats`` batches of ``number`` calls."""
    fn()  # warm-up: caches, lazily built CasADi functions
    samples = []
    for _ in range(repeats):
        start = time.perf_counter()
        for _ in range(number):
            fn()
        samples.append((time.perf_counter() - start) / number)
    return statistics.median(samples)


def data_dir() -> Path | None:
    """The real data folder if present: ``$CONTACTLEARN_DATA`` or ``../shared/data`` of the cwd."""
    for candidate in (os.environ.get("CONTACTLEARN_DATA"), "../shared/data"):
        if candidate and (Path(candidate) / "demos").is_dir():
            return Path(candidate)
    return None


def threading_demo_paths(tmp: Path) -> list[Path]:
    """The two plug_threading demos, or two synthetic 3-mode cable demos written to ``tmp``."""
    data = data_dir()
    if data is not None:
        return [data / "demos" / f"plug_threading_{i}.csv" for i in (1, 2)]
    from .synthetic import cable_demo

    paths = [tmp / f"synthetic_cable_{seed}.csv" for seed in (0, 1)]
    for seed, path in enumerate(paths):
        cable_demo(seed=seed).demo.to_csv(path)
    return paths


def bench_fit(*, repeats: int = 5) -> Result:
    """3-mode fit of two cable-threading demos: in process, and as a whole ``contactlearn fit``."""
    from .demo import load_demo
    from .pipeline import learn_task

    with tempfile.TemporaryDirectory() as tmp:
        paths = threading_demo_paths(Path(tmp))
        demos = [load_demo(p) for p in paths]
        in_process = median_time(lambda: learn_task(demos, modes=3), repeats=repeats)
        command = [sys.executable, "-m", "contactlearn", "fit", *map(str, paths), "--modes", "3",
                   "-o", str(Path(tmp) / "model.json")]
        whole = median_time(lambda: subprocess.run(command, check=True, capture_output=True),
                            repeats=repeats)
    return {
        "fit_3_modes_2_demos_in_process_s": in_process,
        "fit_3_modes_2_demos_whole_process_s": whole,
        "data": "real" if data_dir() else "synthetic",
    }


def bench_fit_scaling(sizes: tuple[int, ...] = (1_000, 10_000, 100_000), *, repeats: int = 3) -> Result:
    """Radius fit time [s] against the number of frames (should grow at most linearly)."""
    from .constraints.fit import fit_constraint
    from .geometry import poses_from_positions

    rng = np.random.default_rng(0)
    out = {}
    for n in sizes:
        azimuth = rng.uniform(-2.0, -1.2, n)
        elevation = rng.uniform(0.3, 0.8, n)
        direction = np.column_stack([np.cos(elevation) * np.cos(azimuth),
                                     np.cos(elevation) * np.sin(azimuth), np.sin(elevation)])
        positions = np.array([-0.31, -0.36, -0.04]) + 0.28 * direction
        poses = poses_from_positions(positions + rng.normal(scale=0.001, size=(n, 3)))
        out[n] = median_time(lambda poses=poses: fit_constraint("radius", poses), repeats=repeats)
    return {"radius_fit_s_by_frames": out}


def run_all() -> Result:
    """Every benchmark that exists, by section."""
    results: Result = {"fit": bench_fit(), "fit_scaling": bench_fit_scaling()}
    return results


def format_results(results: Result, indent: str = "") -> str:
    lines = []
    for key, value in results.items():
        if isinstance(value, dict):
            lines.append(f"{indent}{key}:")
            lines.append(format_results(value, indent + "  "))
        elif isinstance(value, float):
            lines.append(f"{indent}{key}: {value:.6g}")
        else:
            lines.append(f"{indent}{key}: {value}")
    return "\n".join(lines)
