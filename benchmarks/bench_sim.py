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

from contactlearn.bench import SIM_TASKS, bench_sim


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()
    result = bench_sim(repeats=args.repeats)
    if args.json or "skipped" in result:
        print(json.dumps(result, indent=1))
        return
    for task in SIM_TASKS:
        steps, factor = result[f"{task}_steps_per_s"], result[f"{task}_realtime_factor"]
        demo_s, demo_sim_s = result[f"{task}_demo_s"], result[f"{task}_demo_sim_s"]
        print(
            f"{task:5s} robot step: {steps:8.0f} steps/s ({factor:.1f}x real time); "
            f"demonstration ({demo_sim_s:.1f} s simulated): {demo_s:.2f} s wall"
        )


if __name__ == "__main__":
    main()
