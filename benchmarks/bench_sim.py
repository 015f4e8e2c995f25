"""Benchmark: MuJoCo simulation speed — robot steps per second and demonstration recording time.

Run ``python benchmarks/bench_sim.py`` (``--repeats N``, ``--json``); ``bench_sim()`` returns the
numbers as a dict for ``contactlearn bench``. Needs the ``[sim]`` extra (MuJoCo); without it the
result says it was skipped.

Budget (issue 4): each task's whole demo (recording, fitting, closed loop) <= 3 min wall on 2
cores; the simulation's share should be seconds. A control step runs at 500 Hz of sim time.
"""

from __future__ import annotations

import argparse
import json
import statistics
import time
from collections.abc import Callable

TASKS = ("cable", "rake")
ROBOT_STEPS = 2000  # 4 s of simulated time


def median_seconds(run: Callable[[], object], repeats: int) -> float:
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        run()
        times.append(time.perf_counter() - start)
    return statistics.median(times)


def _robot_steps(task: str) -> Callable[[], None]:
    """A run of ``ROBOT_STEPS`` steps of the robot holding its start pose (observation included)."""
    from contactlearn.sim import make_env

    env = make_env(task)

    def run() -> None:
        env.reset()
        target = env.T_tcp_home
        for _ in range(ROBOT_STEPS):
            env.step(target)

    return run


def bench_sim(*, repeats: int = 3) -> dict[str, float | str]:
    """Median times over ``repeats`` runs, per task.

    Returns
    -------
    dict
        ``<task>_steps_per_s`` (robot ``step`` with its observation: wrench, poses, ground
        truth), ``<task>_realtime_factor`` (simulated / wall time), ``<task>_demo_s`` (wall
        time of ``record_demonstration``) and ``<task>_demo_sim_s`` (its simulated length);
        or ``skipped`` with the reason.
    """
    try:
        import mujoco  # noqa: F401
    except ImportError:
        return {"skipped": "mujoco not installed (the [sim] extra)"}
    from contactlearn.sim import TIMESTEP, make_env, record_demonstration

    result: dict[str, float | str] = {}
    for task in TASKS:
        step_s = median_seconds(_robot_steps(task), repeats)
        demo_s = median_seconds(lambda task=task: record_demonstration(make_env(task)), repeats)
        demo = record_demonstration(make_env(task))
        result[f"{task}_steps_per_s"] = ROBOT_STEPS / step_s
        result[f"{task}_realtime_factor"] = ROBOT_STEPS * TIMESTEP / step_s
        result[f"{task}_demo_s"] = demo_s
        result[f"{task}_demo_sim_s"] = float(demo.t[-1])
    return result


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()
    result = bench_sim(repeats=args.repeats)
    if args.json or "skipped" in result:
        print(json.dumps(result, indent=1))
        return
    for task in TASKS:
        steps, factor = result[f"{task}_steps_per_s"], result[f"{task}_realtime_factor"]
        demo_s, demo_sim_s = result[f"{task}_demo_s"], result[f"{task}_demo_sim_s"]
        print(
            f"{task:5s} robot step: {steps:8.0f} steps/s ({factor:.1f}x real time); "
            f"demonstration ({demo_sim_s:.1f} s simulated): {demo_s:.2f} s wall"
        )


if __name__ == "__main__":
    main()
