"""The ``contactlearn`` command: argument parsing, progress and exit codes — no algorithms.

Exit status: 0 on success, 1 with a one-line ``error: ...`` on bad input (any
:class:`~contactlearn.errors.ContactLearnError`), 2 on bad usage (argparse).
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np

from .errors import ContactLearnError

Command = Callable[[argparse.Namespace], None]


# --- fit / segment ---------------------------------------------------------------------------


def _add_fit(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("fit", help="learn a task model from demonstrations")
    p.add_argument("demos", nargs="+", metavar="DEMO", help="demonstration CSV or NPZ files")
    p.add_argument("-o", "--output", required=True, metavar="MODEL.json")
    p.add_argument("--modes", default="auto", help="'auto' or the number of modes")
    p.add_argument("--constraints", default="auto", help="'auto' or types, e.g. free,radius")
    p.add_argument("--known", action="append", default=[], metavar="I.PARAM=VALUE")
    p.add_argument("--use-labels", action="store_true", help="segment by the files' labels")
    p.add_argument("--plot", metavar="DIR", help="draw segmentation and fitted geometry")
    _add_max_deviation(p)
    p.add_argument("--force-threshold", type=_positive_number, default=6.0, metavar="N",
                   help="free-space force threshold stored for the monitor [N] (paper: 6 cable, 1.4 rake)")
    p.add_argument("--window", type=_positive_count, default=8, metavar="SAMPLES",
                   help="free-space window stored for the monitor (paper: 8 cable, 6 rake)")
    p.set_defaults(run=_run_fit)


def _run_fit(args: argparse.Namespace) -> None:
    from .demonstration import load_demo
    from .pipeline import learn_task

    demos = [load_demo(path) for path in args.demos]
    result = learn_task(
        demos, modes=_parse_modes(args.modes), constraints=_parse_constraints(args.constraints),
        known=_parse_known(args.known), use_labels=args.use_labels,
        max_deviation=args.max_deviation / 1e3, force_threshold=args.force_threshold, window=args.window,
    )
    for demo_result in result.demos:
        dropped = demo_result.poses.n_dropped
        if dropped:
            _say(f"{demo_result.demo.source}: dropped {dropped} of {demo_result.demo.n_frames} frames "
                 "whose keypoints don't fit a rigid pose")
    for mode, fit, scores in zip(result.model.modes, result.fits, result.scores, strict=True):
        _say(_describe_fit(mode.name, fit))
        for warning in _close_call_warnings(mode.name, fit.type, scores):
            _say(warning)
        if not fit.determined:
            _say(f"warning: mode {mode.name}: geometry not determined by the data: {fit.advice}")
    if args.plot:
        from .plots import plot_task_fit

        for path in plot_task_fit(args.plot, result):
            _say(f"wrote {path}")
    result.model.save(args.output)
    _say(f"wrote {args.output}")


def _add_max_deviation(p: argparse.ArgumentParser) -> None:
    p.add_argument("--max-deviation", type=_positive_number, default=3.0, metavar="MM",
                   help="drop frames whose keypoints miss a rigid pose by more than this; also the "
                        "model error segmentation and type selection tolerate [mm] (default 3)")


def _close_call_warnings(name: str, chosen: str, scores: dict[str, float]) -> list[str]:
    from .constraints.select import close_calls

    if chosen == "free":
        return [f"warning: mode {name}: free space chosen, but {other} nearly holds (held-out "
                f"residual {_percent(ratio - 1)} over the bar): if the object is in contact here, force "
                "the type with --constraints or loosen --max-deviation"
                for other, ratio in close_calls(scores, chosen)]  # fmt: skip
    return [f"warning: mode {name}: {chosen} holds by a narrow margin (held-out residual "
            f"{_percent(1 - ratio)} under the bar): if the object moves freely here, force free with "
            "--constraints" for _, ratio in close_calls(scores, chosen)]  # fmt: skip


def _percent(share: float) -> str:
    return f"{share:.0%}" if share >= 0.01 else f"{share:.1%}"


def _describe_fit(name: str, fit) -> str:
    from .constraints import get_constraint

    head = f"{name}: {fit.type}, {fit.n_frames} frames"
    if fit.type == "free":
        return head
    status = "converged" if fit.converged else f"NOT converged ({fit.solver})"
    lines = [f"{head}, rms {fit.rms * 1e3:.2f} mm, max {fit.max * 1e3:.2f} mm, {status}"]
    half_widths = fit.half_widths()
    unit = {p.name for p in get_constraint(fit.type).params if p.unit_norm}
    for key, value in fit.params.items():
        values = ", ".join(f"{v:.4f}" for v in np.atleast_1d(value))
        if key not in half_widths:
            spread = "known"
        elif key in unit:  # a unit direction: its region is an angle
            spread = f"95 % region {np.degrees(half_widths[key]):.2f} deg"
        else:
            spread = f"95 % region semi-axis {_length(half_widths[key])}"
        lines.append(f"    {key} = [{values}] ({spread})")
    return "\n".join(lines)


def _length(metres: float) -> str:
    """A length for people: mm below a metre, else metres (an undetermined radius can be km)."""
    return f"{metres * 1e3:.1f} mm" if metres < 1.0 else f"{metres:.1f} m"


def _parse_modes(text: str) -> int | str:
    if text == "auto":
        return "auto"
    try:
        count = int(text)
    except ValueError:
        count = 0
    if count < 1:
        msg = f"--modes: expected 'auto' or a positive integer, got {text!r}"
        raise ContactLearnError(msg)
    return count


def _parse_constraints(text: str) -> list[str] | str:
    return "auto" if text == "auto" else [name.strip() for name in text.split(",")]


def _parse_known(items: Sequence[str]) -> dict[int, dict[str, np.ndarray]]:
    known: dict[int, dict[str, np.ndarray]] = {}
    for item in items:
        target, _, value = item.partition("=")
        mode, _, param = target.partition(".")
        try:
            numbers = np.array([float(v) for v in value.split(",")])
            index = int(mode)
        except ValueError:
            index, numbers = -1, np.zeros(0)
        if index < 0 or not param or not numbers.size or not np.all(np.isfinite(numbers)):
            msg = f"--known {item!r}: expected MODE.PARAM=VALUE[,VALUE...], e.g. 1.radius=0.28"
            raise ContactLearnError(msg)
        known.setdefault(index, {})[param] = numbers[0] if numbers.size == 1 else numbers
    return known


def _say(text: str) -> None:
    print(text, file=sys.stderr)


def _add_segment(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("segment", help="segment one demonstration into contact modes")
    p.add_argument("demo", metavar="DEMO")
    p.add_argument("-o", "--output", required=True, metavar="LABELS.csv")
    p.add_argument("--modes", default="auto", help="'auto' or the number of modes")
    p.add_argument("--plot", metavar="FILE", help="draw the segmentation (PNG)")
    _add_max_deviation(p)
    p.set_defaults(run=_run_segment)


def _run_segment(args: argparse.Namespace) -> None:
    from .demonstration import load_demo
    from .fileio import write_text_atomic
    from .pipeline import learn_segmentation

    demo = load_demo(args.demo)
    result = learn_segmentation(demo, modes=_parse_modes(args.modes), max_deviation=args.max_deviation / 1e3)
    labels = result.labels_per_input_frame()
    rows = ["t,label", *(f"{t:.4f},{label}" for t, label in zip(demo.t, labels, strict=True))]
    if args.plot:
        from .plots import plot_segmentation

        plot_segmentation(args.plot, result.t, result.poses.poses, result.segmentation,
                          reference_labels=None if demo.labels is None else demo.labels[result.poses.kept])
        _say(f"wrote {args.plot}")
    write_text_atomic(Path(args.output), "\n".join(rows) + "\n")
    counts = np.bincount(labels)
    _say(f"{args.demo}: {result.segmentation.n_modes} modes, frames per mode {counts.tolist()}; "
         f"wrote {args.output}")


# --- lift ------------------------------------------------------------------------------------


def _add_lift(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("lift", help="lift image keypoints (pixels + depth) to a 3-D demonstration")
    p.add_argument("keypoints", metavar="KEYPOINTS.npz", help="t, pixels, depth or depth_images")
    p.add_argument("--camera", required=True, metavar="CAMERA.json", help="intrinsics [and pose]")
    p.add_argument("-o", "--output", required=True, metavar="DEMO.csv", help=".csv or .npz")
    p.add_argument("--depth-radius", type=_count, default=2, metavar="PX",
                   help="half-width of the window a depth image is read in (median, holes ignored)")
    p.add_argument("--plot", metavar="FILE", help="draw the keypoints on the image and in 3-D (PNG)")
    p.set_defaults(run=_run_lift)


def _run_lift(args: argparse.Namespace) -> None:
    from .camera import PinholeCamera
    from .demonstration import ImageKeypoints, save_demo
    from .keypoints import lift_keypoints

    camera = PinholeCamera.load(args.camera)
    image = ImageKeypoints.from_npz(args.keypoints)
    lifted = lift_keypoints(image, camera, depth_radius=args.depth_radius)
    if args.plot:
        from .plots import plot_lift

        _say(f"wrote {plot_lift(args.plot, image, lifted, camera)}")
    save_demo(lifted.demo, args.output)
    _say(f"{args.keypoints}: lifted {lifted.demo.n_frames} of {image.n_frames} frames of "
         f"{lifted.demo.n_keypoints} keypoints ({lifted.n_dropped} dropped: a keypoint without "
         f"depth or off the image); wrote {args.output}")


# --- replay ----------------------------------------------------------------------------------


def _add_replay(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("replay", help="run the contact monitor over a recorded bag")
    p.add_argument("bag", metavar="BAG", help="ROS 1 .bag, ROS 2 bag folder, .db3 or .mcap")
    p.add_argument("-m", "--model", required=True, metavar="MODEL.json")
    p.add_argument("--object-to-tcp", required=True, metavar="FILE.json[:KEY]")
    p.add_argument("-o", "--output", required=True, metavar="OUT.csv")
    p.add_argument("--plot", metavar="FILE", help="forces and residuals over time (PNG)")
    p.add_argument("--wrench-topic", default="/wrench", metavar="T")
    p.add_argument("--base-frame", default="base", metavar="F")
    p.add_argument("--tcp-frame", default="tool0_controller", metavar="F")
    p.add_argument("--sensor-frame", metavar="F", help="tf frame of the F/T sensor if not the TCP")
    p.add_argument("--force-threshold", type=_positive_number, metavar="N", help="default: the model's")
    p.add_argument("--window", type=_positive_count, metavar="SAMPLES", help="default: the model's")
    p.set_defaults(run=_run_replay)


def _positive_number(text: str) -> float:
    value = float(text)
    if not 0.0 < value < float("inf"):
        msg = f"expected a positive number, got {text!r}"
        raise argparse.ArgumentTypeError(msg)
    return value


def _integer_at_least(minimum: int) -> Callable[[str], int]:
    """An argparse type: an integer >= ``minimum``."""

    def parse(text: str) -> int:
        value = int(text)
        if value < minimum:
            msg = f"expected an integer >= {minimum}, got {text!r}"
            raise argparse.ArgumentTypeError(msg)
        return value

    parse.__name__ = "integer"  # argparse names the type in "invalid integer value: ..."
    return parse


_count = _integer_at_least(0)
_positive_count = _integer_at_least(1)


def _run_replay(args: argparse.Namespace) -> None:
    from .bags import load_object_to_tcp, read_wrench_recording, replay_recording, write_replay_csv
    from .model import TaskModel

    model = TaskModel.load(args.model)
    T_object_in_tcp = load_object_to_tcp(args.object_to_tcp)
    recording = read_wrench_recording(
        args.bag,
        wrench_topic=args.wrench_topic,
        base_frame=args.base_frame,
        tcp_frame=args.tcp_frame,
        sensor_frame=args.sensor_frame,
    )
    replay = replay_recording(
        recording, model, T_object_in_tcp, force_threshold=args.force_threshold, window=args.window
    )
    write_replay_csv(args.output, replay)
    shares = ", ".join(f"{name} {share:.0%}" for name, share in replay.mode_shares.items())
    print(
        f"{args.output}: {len(recording)} samples over {recording.t[-1]:.2f} s "
        f"({recording.n_dropped} outside the tf span dropped); modes: {shares}"
    )
    if args.plot:
        from .plots import plot_replay

        plot_replay(replay, args.plot)
        print(f"{args.plot}: figure")


# --- demo ------------------------------------------------------------------------------------


def _add_demo(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("demo", help="the built-in default, end to end, in simulation")
    p.add_argument("--task", choices=["cable", "rake"], default="cable")
    p.add_argument("--seed", type=_count, default=0, help="draws the scene and the noise (>= 0)")
    p.add_argument("-o", "--output", default="out", metavar="DIR")
    p.add_argument("--quick", action="store_true",
                   help="constraint-aware controller only, no perturbations (a smoke test)")
    p.add_argument("--pinhole", action="store_true",
                   help="observe the demonstration through a simulated RGB-D camera (pixels and "
                        "depth, lifted to 3-D) instead of adding noise to 3-D keypoints")
    p.set_defaults(run=_run_demo)


def _run_demo(args: argparse.Namespace) -> None:
    import json
    import time

    from tqdm import tqdm

    from .fileio import write_text_atomic
    from .report import write_demo_report
    from .sim.demonstrator import CameraSettings, workspace_view, write_demo_csv
    from .sim.episode import metrics_document, progress_total, run_demo
    from .sim.robot import import_mujoco

    import_mujoco()  # a missing [sim] extra is said before the progress bar starts
    out = Path(args.output)
    start = time.perf_counter()
    camera = CameraSettings(view=workspace_view) if args.pinhole else None
    with tqdm(total=progress_total(quick=args.quick), unit="step", file=sys.stderr,
              desc=f"demo {args.task}", leave=False, mininterval=1.0) as bar:
        run = run_demo(args.task, seed=args.seed, quick=args.quick, camera=camera, on_step=bar.update)
    out.mkdir(parents=True, exist_ok=True)
    names = {"demo": "demo.csv", "model": "model.json", "metrics": "metrics.json"}
    if run.recording.image is not None:  # what the camera saw, for `contactlearn lift`
        names |= {"keypoints": "keypoints.npz", "camera": "camera.json"}
        run.recording.image.to_npz(out / names["keypoints"])
        run.recording.view.save(out / names["camera"])
    write_demo_csv(out / names["demo"], run.recording)
    run.model.save(out / names["model"])
    document = metrics_document(run, wall_s=round(time.perf_counter() - start, 1))
    write_text_atomic(out / names["metrics"], json.dumps(document, indent=1) + "\n")
    report = write_demo_report(out, run, files=list(names.values()))
    print(_demo_summary(document))
    print(f"wrote {report} and {', '.join(str(out / n) for n in names.values())}")


def _demo_summary(document: dict) -> str:
    keys = ("detection_accuracy", "transition_latency_ms", "task_success", "pivot_error_cm",
            "plane_normal_error_deg", "max_force_n")
    parts = [f"{k}={document[k]:.3g}" if isinstance(document[k], float) else f"{k}={document[k]}"
             for k in keys if k in document]
    recoveries = [p["recovery_s"] for p in document.get("perturbations", [])]
    if recoveries:
        parts.append("recovery_s=" + ",".join("none" if r is None else f"{r:.2f}" for r in recoveries))
    return f"{document['task']} seed {document['seed']}: " + " ".join(parts)


# --- bench -----------------------------------------------------------------------------------


def _add_bench(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("bench", help="time the offline and online stages")
    p.add_argument("--json", action="store_true", help="print machine-readable results")
    p.set_defaults(run=_run_bench)


def _run_bench(args: argparse.Namespace) -> None:
    import json

    from .bench import format_results, run_all

    results = run_all()
    print(json.dumps(results, indent=1, default=str) if args.json else format_results(results))


# --- entry point -----------------------------------------------------------------------------

#: Kept out of the module docstring, which ``python -OO`` strips.
DESCRIPTION = "Teach a robot contact-rich tasks from vision-only demonstrations."


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="contactlearn", description=DESCRIPTION)
    sub = parser.add_subparsers(dest="command", required=True)
    for add in (_add_lift, _add_fit, _add_segment, _add_replay, _add_demo, _add_bench):
        add(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        args.run(args)
    except ContactLearnError as error:
        print(f"error: {error}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print("error: interrupted", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
