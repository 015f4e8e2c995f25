"""``contactlearn fit`` and ``contactlearn segment``."""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from ..hygiene import MAX_SPEED
from ._common import (
    add_max_deviation,
    parse_constraints,
    parse_known,
    parse_modes,
    positive_count,
    positive_number,
    say,
    warn,
)


def add_fit(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("fit", help="learn a task model from demonstrations")
    p.add_argument("demos", nargs="+", metavar="DEMO", help="demonstration CSV or NPZ files")
    p.add_argument("-o", "--output", required=True, metavar="MODEL.json")
    p.add_argument("--modes", default="auto", help="'auto' or the number of modes")
    p.add_argument("--constraints", default="auto", help="'auto' or types, e.g. free,radius")
    p.add_argument("--known", action="append", default=[], metavar="I.PARAM=VALUE")
    p.add_argument("--use-labels", action="store_true", help="segment by the files' labels")
    p.add_argument("--plot", metavar="DIR", help="draw segmentation and fitted geometry")
    add_max_deviation(p)
    add_max_speed(p)
    p.add_argument(
        "--force-threshold",
        type=positive_number,
        default=6.0,
        metavar="N",
        help="free-space force threshold stored for the monitor [N] (paper: 6 cable, 1.4 rake)",
    )
    p.add_argument(
        "--window",
        type=positive_count,
        default=8,
        metavar="SAMPLES",
        help="free-space window stored for the monitor (paper: 8 cable, 6 rake)",
    )
    p.set_defaults(run=_run_fit)


def _run_fit(args: argparse.Namespace) -> None:
    from ..demonstration import load_demo
    from ..pipeline import learn_task

    demos = [load_demo(path, max_speed=args.max_speed) for path in args.demos]
    result = learn_task(
        demos,
        modes=parse_modes(args.modes),
        constraints=parse_constraints(args.constraints),
        known=parse_known(args.known),
        use_labels=args.use_labels,
        max_deviation=args.max_deviation / 1e3,
        force_threshold=args.force_threshold,
        window=args.window,
    )
    for demo_result in result.demos:
        _report_drops(demo_result)
    for mode, fit, scores in zip(result.model.modes, result.fits, result.scores, strict=True):
        say(_describe_fit(mode.name, fit))
        for warning in _close_call_warnings(mode.name, fit.type, scores):
            say(warning)
        if not fit.determined:
            warn(f"mode {mode.name}: geometry not determined by the data: {fit.advice}")
    if args.plot:
        from ..plots import plot_task_fit

        for path in plot_task_fit(args.plot, result):
            say(f"wrote {path}")
    result.model.save(args.output)
    say(f"wrote {args.output}")


def add_max_speed(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--max-speed",
        type=positive_number,
        default=MAX_SPEED,
        metavar="M/S",
        help="drop frames a keypoint could only reach faster than this, as tracking glitches "
        f"[m/s] (default {MAX_SPEED:g})",
    )


def _report_drops(result) -> None:
    """Say what hygiene and the rigidity gate dropped from one demonstration."""
    demo, source = result.demo, result.demo.source
    if demo.hygiene is not None and demo.hygiene.summary():
        say(f"{source}: {demo.hygiene.summary()} (of {len(demo.hygiene.t_input)} rows)")
    if result.poses.n_dropped:
        say(f"{source}: dropped {result.poses.n_dropped} of {demo.n_frames} frames whose keypoints don't "
            "fit a rigid pose")  # fmt: skip


def _close_call_warnings(name: str, chosen: str, scores: dict[str, float]) -> list[str]:
    from ..constraints.select import close_calls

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
    from ..constraints import get_constraint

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


def add_segment(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("segment", help="segment one demonstration into contact modes")
    p.add_argument("demo", metavar="DEMO")
    p.add_argument("-o", "--output", required=True, metavar="LABELS.csv")
    p.add_argument("--modes", default="auto", help="'auto' or the number of modes")
    p.add_argument("--plot", metavar="FILE", help="draw the segmentation (PNG)")
    add_max_deviation(p)
    add_max_speed(p)
    p.set_defaults(run=_run_segment)


def _run_segment(args: argparse.Namespace) -> None:
    from ..demonstration import load_demo
    from ..fileio import write_text_atomic
    from ..pipeline import learn_segmentation

    demo = load_demo(args.demo, max_speed=args.max_speed)
    result = learn_segmentation(demo, modes=parse_modes(args.modes), max_deviation=args.max_deviation / 1e3)
    _report_drops(result)
    labels = result.labels_per_input_frame()
    rows = ["t,label", *(f"{t:.4f},{label}" for t, label in zip(result.t_input, labels, strict=True))]
    if args.plot:
        from ..plots import plot_segmentation

        plot_segmentation(
            args.plot,
            result.t,
            result.poses.poses,
            result.segmentation,
            reference_labels=None if demo.labels is None else demo.labels[result.poses.kept],
        )
        say(f"wrote {args.plot}")
    write_text_atomic(Path(args.output), "\n".join(rows) + "\n")
    counts = np.bincount(labels)
    say(
        f"{args.demo}: {result.segmentation.n_modes} modes, frames per mode {counts.tolist()}; "
        f"wrote {args.output}"
    )
