"""``contactlearn demo``: the built-in default, end to end, in simulation."""

from __future__ import annotations

import argparse

from ..fileio import check_output_folder
from ._common import count, progress, result


def add(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("demo", help="the built-in default, end to end, in simulation")
    p.add_argument(
        "--task", choices=["cable", "rake"], default="cable", help="cable threading or raking along a table"
    )
    p.add_argument("--seed", type=count, default=0, help="draws the scene and the noise (>= 0)")
    p.add_argument(
        "-o",
        "--output",
        default="out",
        metavar="DIR",
        help="folder of the report, figures, demo, model and metrics (appears whole when new)",
    )
    p.add_argument(
        "--quick",
        action="store_true",
        help="constraint-aware controller only, no perturbations (a smoke test)",
    )
    p.add_argument(
        "--pinhole",
        action="store_true",
        help="observe the demonstration through a simulated RGB-D camera (pixels and "
        "depth, lifted to 3-D) instead of adding noise to 3-D keypoints",
    )
    p.set_defaults(run=_run_demo)


def _run_demo(args: argparse.Namespace) -> None:
    import json
    import time

    from ..fileio import write_text_atomic
    from ..report import write_demo_report
    from ..sim.demo_run import progress_total, run_demo
    from ..sim.demonstrator import CameraSettings, workspace_view, write_demo_csv
    from ..sim.observe import keypoint_observer
    from ..sim.results import metrics_document
    from ..sim.robot import import_mujoco
    from ..sim.scenes import TIMESTEP

    import_mujoco()  # a missing [sim] extra is said before the progress bar starts
    out = check_output_folder(args.output, flag="-o")
    start = time.perf_counter()
    observe = keypoint_observer(CameraSettings(view=workspace_view) if args.pinhole else None)
    with progress(
        total=round(progress_total(quick=args.quick) * TIMESTEP),
        unit="sim s",
        desc=f"demo {args.task}",
        bar_format="{desc}: {percentage:3.0f}%|{bar}| {n:.0f}/{total:.0f} simulated s at most "
        "[{elapsed}<{remaining}, {rate_fmt}]",
    ) as bar:
        run = run_demo(
            args.task,
            seed=args.seed,
            quick=args.quick,
            observe=observe,
            on_step=lambda steps: bar.update(steps * TIMESTEP),
        )
    observed_files = run.observed.save(out) if run.observed.save is not None else []
    write_demo_csv(out / "demo.csv", run.recording)
    run.model.save(out / "model.json")
    document = metrics_document(run, wall_s=round(time.perf_counter() - start, 1))
    write_text_atomic(out / "metrics.json", json.dumps(document, indent=1) + "\n")
    files = ["demo.csv", "model.json", "metrics.json", *observed_files]
    write_demo_report(out, run, files=files)
    result(_demo_summary(document))


def _demo_summary(document: dict) -> str:
    """One line of the headline metrics, lengths in mm (metrics.json keeps its keys)."""
    keys = (
        "detection_accuracy",
        "transition_latency_ms",
        "task_success",
        "pivot_error_cm",
        "plane_normal_error_deg",
        "max_force_n",
    )
    parts = []
    for key in (k for k in keys if k in document):
        value = document[key]
        if key.endswith("_cm") and isinstance(value, float):
            key, value = key.removesuffix("_cm") + "_mm", 10.0 * value
        parts.append(f"{key}={value:.3g}" if isinstance(value, float) else f"{key}={value}")
    recoveries = [p["recovery_s"] for p in document.get("perturbations", [])]
    if recoveries:
        parts.append("recovery_s=" + ",".join("none" if r is None else f"{r:.2f}" for r in recoveries))
    return f"{document['task']} seed {document['seed']}: " + " ".join(parts)
