"""``contactlearn demo``: the built-in default, end to end, in simulation."""

from __future__ import annotations

import argparse

from ..fileio import check_output_folder
from ._common import count, positive_count, progress, result, say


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
    p.add_argument(
        "--camera",
        choices=["rgbd"],
        help="rgbd: render the demonstration in colour and depth, train a keypoint detector on "
        "views the robot collects, detect and lift the keypoints (the [vision] extra; minutes)",
    )
    p.add_argument(
        "--train-steps",
        type=positive_count,
        default=None,
        metavar="N",
        help="with --camera rgbd: the detector's training steps (default: the training's default)",
    )
    p.add_argument(
        "--views",
        type=positive_count,
        default=None,
        metavar="N",
        help="with --camera rgbd: training views the robot collects (default: 240)",
    )
    p.add_argument(
        "--calibrate",
        action="store_true",
        help="with --camera rgbd: calibrate the wrist camera first (intrinsics and hand-eye from "
        "rendered board images) and label and lift with the calibrated camera, not the true one",
    )
    p.set_defaults(run=_run_demo)


def _run_demo(args: argparse.Namespace) -> None:
    import contextlib
    import json
    import time

    from ..errors import ContactLearnError
    from ..fileio import write_text_atomic
    from ..report import write_demo_report
    from ..sim.demo_run import progress_total, run_demo
    from ..sim.demonstrator import CameraSettings, workspace_view, write_demo_csv
    from ..sim.observe import keypoint_observer
    from ..sim.results import metrics_document
    from ..sim.robot import import_mujoco
    from ..sim.scenes import TIMESTEP

    if args.calibrate and args.camera != "rgbd":
        msg = "--calibrate needs --camera rgbd: only the rendered camera is calibrated"
        raise ContactLearnError(msg)
    import_mujoco()  # a missing [sim] extra is said before the progress bar starts
    out = check_output_folder(args.output, flag="-o")
    start = time.perf_counter()
    observe = (
        _observer(args)
        if args.camera == "rgbd"
        else keypoint_observer(CameraSettings(view=workspace_view) if args.pinhole else None)
    )
    with contextlib.ExitStack() as stack:
        bar = None

        def on_step(steps: int) -> None:  # the bar starts with the closed loop, after the observer
            nonlocal bar
            if bar is None:
                bar = stack.enter_context(
                    progress(
                        total=round(progress_total(quick=args.quick) * TIMESTEP),
                        unit="sim s",
                        desc=f"demo {args.task}",
                        bar_format="{desc}: {percentage:3.0f}%|{bar}| {n:.0f}/{total:.0f} simulated s at "
                        "most [{elapsed}<{remaining}, {rate_fmt}]",
                    )
                )
            bar.update(steps * TIMESTEP)

        run = run_demo(args.task, seed=args.seed, quick=args.quick, observe=observe, on_step=on_step)
    observed_files = run.observed.save(out) if run.observed.save is not None else []
    write_demo_csv(out / "demo.csv", run.recording)
    run.model.save(out / "model.json")
    document = metrics_document(run, wall_s=round(time.perf_counter() - start, 1))
    write_text_atomic(out / "metrics.json", json.dumps(document, indent=1) + "\n")
    files = ["demo.csv", "model.json", "metrics.json", *observed_files]
    write_demo_report(out, run, files=files)
    result(_demo_summary(document))


def _observer(args: argparse.Namespace):
    """The rendered RGB-D camera with a trained detector (issue: the vision front end)."""
    from dataclasses import replace

    from ..errors import ContactLearnError
    from ..sim.rgbd_observer import RGBDSettings, rgbd_observer
    from ..vision.detector import import_torch
    from ..vision.train import TrainSettings

    if args.pinhole:
        msg = "--camera rgbd and --pinhole: choose one way to observe the demonstration"
        raise ContactLearnError(msg)
    import_torch("demo --camera rgbd")
    train = TrainSettings(seed=args.seed)
    if args.train_steps is not None:
        train = replace(train, steps=args.train_steps)
    settings = RGBDSettings(train=train, calibrate=args.calibrate, on_progress=say)
    if args.views is not None:
        settings = replace(settings, views=args.views)
    return rgbd_observer(settings)


def _demo_summary(document: dict) -> str:
    """One line of the headline metrics, lengths in mm (metrics.json keeps its keys)."""
    keys = (
        "detection_accuracy",
        "transition_latency_ms",
        "task_success",
        "pivot_error_cm",
        "plane_normal_error_deg",
        "max_force_n",
        "keypoint_error_px_median",
        "keypoint_error_mm_median",
        "frames_dropped_fraction",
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
