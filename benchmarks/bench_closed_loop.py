"""The closed loop over seeds never used for tuning, and the demo's settings against the paper's.

``python benchmarks/bench_closed_loop.py seeds [--seeds 100-109]``: per task and seed, the whole
``contactlearn demo`` (demonstrate, fit, the constraint-aware episode with the task's
perturbations, the F_d = 0 ablation): detection accuracy, task success, recoveries, the fitted
geometry's error; a table per task and the raw numbers as JSON.

``python benchmarks/bench_closed_loop.py settings [--seeds 100-104]``: the constraint-aware
episode with each of the demo's settings (:data:`contactlearn.sim.tasks.TASKS`) put back to the
paper's value, one at a time, to compare with ``seeds`` on the same seeds: why the demo departs
from the paper.

Seeds 0-23 were looked at while building the simulation; 100 and up never were.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
import time

from contactlearn.sim.demo_run import run_demo
from contactlearn.sim.tasks import TASKS

#: Each departure of the demo's settings from the paper's, as the paper's value.
PAPER_VALUES = {
    "cable": {"window": 8, "alpha": 12.0, "alpha_next": 6.0, "hysteresis": 0.1},
    "rake": {"force_threshold": 1.4, "window": 6, "alpha": 4.0},
}


def seed_range(text: str) -> list[int]:
    first, _, last = text.partition("-")
    return list(range(int(first), int(last or first) + 1))


def one_run(task: str, seed: int, *, variants: list[str] | None = None, **changes) -> dict:
    """The metrics of one demo run (``changes`` replace the task's settings)."""
    saved = TASKS[task]
    TASKS[task] = dataclasses.replace(saved, **changes)
    try:
        start = time.perf_counter()
        run = run_demo(task, seed=seed, variants=variants)
    finally:
        TASKS[task] = saved
    out = {"task": task, "seed": seed, "changes": changes, "wall_s": round(time.perf_counter() - start, 1)}
    for name, metrics in run.metrics.items():
        if name == "geometry":
            out["geometry"] = {
                k: v for k, v in metrics.items() if k.endswith(("_cm", "_deg")) or k == "types"
            }
        else:
            keep = ("detection_accuracy", "detection_accuracy_unperturbed", "task_success", "end_error_cm")
            out[name] = {k: metrics[k] for k in keep}
            out[name]["recovery_s"] = [p["recovery_s"] for p in metrics["perturbations"]]
    return out


def seeds_table(rows: list[dict]) -> str:
    lines = [
        "| task | seed | detection | unperturbed | success | recoveries [s] | geometry error "
        "| ablation success |",
        "| --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    for r in rows:
        ca, ab, geo = r["constraint_aware"], r.get("plain_admittance", {}), r["geometry"]
        error = (
            f"pivot {geo['pivot_error_cm']:.2f} cm"
            if geo.get("pivot_error_cm") is not None
            else f"normal {geo.get('plane_normal_error_deg') or float('nan'):.2f} deg"
        )
        rec = ", ".join("-" if x is None else f"{x:.2f}" for x in ca["recovery_s"])
        lines.append(
            f"| {r['task']} | {r['seed']} | {ca['detection_accuracy']:.3f} | "
            f"{ca['detection_accuracy_unperturbed']:.3f} | {ca['task_success']} | {rec} | {error} | "
            f"{ab.get('task_success', '-')} |"
        )
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("what", choices=["seeds", "settings"])
    parser.add_argument("--seeds", default=None, help="e.g. 100-109")
    parser.add_argument("--task", choices=["cable", "rake"], action="append")
    args = parser.parse_args()
    tasks = args.task or ["cable", "rake"]
    rows = []
    if args.what == "seeds":
        for task in tasks:
            for seed in seed_range(args.seeds or "100-109"):
                rows.append(one_run(task, seed))
                print(json.dumps(rows[-1]), file=sys.stderr, flush=True)
        print(seeds_table(rows))
    else:
        for task in tasks:
            configs = [{k: v} for k, v in PAPER_VALUES[task].items()]  # the demo's: see "seeds"
            for changes in configs:
                for seed in seed_range(args.seeds or "100-104"):
                    rows.append(one_run(task, seed, variants=["constraint_aware"], **changes))
                    print(json.dumps(rows[-1]), file=sys.stderr, flush=True)
    print(json.dumps(rows))


if __name__ == "__main__":
    main()
