"""Benchmark: wall time of each task's whole ``contactlearn demo`` (as the command runs it).

Run ``python benchmarks/bench_demo.py`` (``--tasks cable,rake``, ``--seed N``, ``--repeats N``,
``--json``); ``bench_demo()`` returns the numbers as a dict for ``contactlearn bench``. Needs the
``[sim]`` extra (MuJoCo); without it the result says it was skipped. Slow: a run is tens of
seconds per task.

Target (issue 4): each task's demo <= 3 min wall on this machine (2 cores): demonstrating in
simulation, fitting, two closed-loop episodes (with F_d and the F_d = 0 ablation, each up to
120 s of simulated time at 500 Hz), metrics and the report with its figures.
"""

from __future__ import annotations

import argparse
import contextlib
import io
import json
import statistics
import tempfile
import time

TASKS = ("cable", "rake")
TARGET_S = 180.0


def _demo_seconds(task: str, seed: int) -> float:
    from contactlearn.cli import main

    with tempfile.TemporaryDirectory() as out, contextlib.redirect_stdout(io.StringIO()):
        start = time.perf_counter()
        status = main(["demo", "--task", task, "--seed", str(seed), "-o", out])
        elapsed = time.perf_counter() - start
    if status != 0:
        msg = f"contactlearn demo --task {task} --seed {seed} exited with {status}"
        raise RuntimeError(msg)
    return elapsed


def bench_demo(*, tasks: tuple[str, ...] = TASKS, seed: int = 0, repeats: int = 1) -> dict[str, float | str]:
    """Median wall time [s] over ``repeats`` runs of ``contactlearn demo`` per task.

    Returns
    -------
    dict
        ``<task>_demo_wall_s`` and ``target_s`` (180), or ``skipped`` with the reason.
    """
    try:
        import mujoco  # noqa: F401
    except ImportError:
        return {"skipped": "mujoco not installed (the [sim] extra)"}
    result: dict[str, float | str] = {"target_s": TARGET_S}
    for task in tasks:
        runs = [_demo_seconds(task, seed) for _ in range(repeats)]
        result[f"{task}_demo_wall_s"] = statistics.median(runs)
    return result


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--tasks", default=",".join(TASKS))
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--repeats", type=int, default=1)
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()
    tasks = tuple(args.tasks.split(","))
    result = bench_demo(tasks=tasks, seed=args.seed, repeats=args.repeats)
    if args.json or "skipped" in result:
        print(json.dumps(result, indent=1))
        return
    for task in tasks:
        wall = result[f"{task}_demo_wall_s"]
        verdict = "ok" if wall <= TARGET_S else "over"
        print(f"{task:5s} contactlearn demo: {wall:6.1f} s wall (target <= {TARGET_S:.0f} s: {verdict})")


if __name__ == "__main__":
    main()
