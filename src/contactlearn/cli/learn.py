"""``contactlearn fit`` and ``contactlearn segment``."""

from __future__ import annotations

import argparse

import numpy as np

from ..fileio import check_output_folder
from ..hygiene import MAX_SPEED
from ._common import (
    add_max_deviation,
    constraint_types,
    known_params,
    known_value,
    mode_count,
    output_file,
    plot_file,
    positive_count,
    positive_number,
    result,
    say,
    warn,
)


def add_fit(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("fit", help="learn a task model from demonstrations")
    p.add_argument("demos", nargs="+", metavar="DEMO", help="demonstration CSV or NPZ files")
    p.add_argument("-o", "--output", required=True, metavar="MODEL.json", help="the task model (JSON)")
    p.add_argument("--modes", type=mode_count, default="auto", help="'auto' or the number of modes")
    p.add_argument(
        "--constraints",
        type=constraint_types,
        default="auto",
        metavar="auto|T,T,...",
        help="'auto' or one type per mode, e.g. free,radius,radius",
    )
    p.add_argument(
        "--known",
        type=known_value,
        action="append",
        default=[],
        metavar="I.PARAM=VALUE",
        help="hold a parameter of mode I fixed [m], e.g. 1.radius=0.28 or 1.center=0.1,0.2,0.3 (repeatable)",
    )
    p.add_argument("--use-labels", action="store_true", help="segment by the files' labels")
    p.add_argument(
        "--plot",
        metavar="DIR",
        help="draw the segmentation of each demo and each mode's fitted geometry into this folder",
    )
    add_method(p)
    add_max_deviation(p)
    add_max_speed(p)
    p.add_argument(
        "--force-threshold",
        type=positive_number,
        metavar="N",
        help="free-space force threshold stored for the monitor [N]; default: the paper's for the "
        "model's kind of task, 6 when every contact is a cable's tension, else 1.4 (the rake's)",
    )
    p.add_argument(
        "--window",
        type=positive_count,
        metavar="SAMPLES",
        help="free-space window stored for the monitor; default: the paper's, 8 cable, 6 rake",
    )
    p.set_defaults(run=_run_fit)


def _run_fit(args: argparse.Namespace) -> None:
    from ..demonstration import load_demo
    from ..pipeline import fit_task

    output = output_file(args.output)
    plot_folder = None if args.plot is None else check_output_folder(args.plot, flag="--plot")
    demos = [load_demo(path, max_speed=args.max_speed) for path in args.demos]
    fitted = fit_task(
        demos,
        modes=args.modes,
        constraints=args.constraints,
        known=known_params(args.known),
        method=args.method,
        use_labels=args.use_labels,
        max_deviation=args.max_deviation / 1e3,
        force_threshold=args.force_threshold,
        window=args.window,
        cable_wraps=not args.cable_unwraps,
    )
    for demo_result in fitted.demos:
        _report_drops(demo_result)
    for mode, fit, scores in zip(fitted.model.modes, fitted.fits, fitted.scores, strict=True):
        result(_describe_fit(mode.name, fit))
        for warning in _close_call_warnings(mode.name, fit.type, scores):
            warn(warning)
        if not fit.determined:
            warn(f"mode {mode.name}: geometry not determined by the data: {fit.advice}")
    if plot_folder is not None:
        from ..plots import plot_task_fit

        plot_task_fit(plot_folder, fitted)
    fitted.model.save(output)


def add_method(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--method",
        choices=("constraint", "gmm"),
        default="constraint",
        help="segmentation: 'constraint' (modes from constraint fits) or 'gmm' (the paper's "
        "Gaussian mixture over time and pose)",
    )
    p.add_argument(
        "--cable-unwraps",
        action="store_true",
        help="the demonstrations may unwrap a taut cable: a cable pivot after a cable pivot may be "
        "a longer cable (by default it must be a wrap, a shorter one; constraint method)",
    )


def add_max_speed(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--max-speed",
        type=positive_number,
        default=MAX_SPEED,
        metavar="M/S",
        help="drop frames a keypoint could only reach faster than this, as tracking glitches [m/s]",
    )


def _report_drops(demo_result) -> None:
    """Say what hygiene and the rigidity gate dropped from one demonstration."""
    demo, source = demo_result.demo, demo_result.demo.source
    if demo.hygiene is not None and demo.hygiene.summary():
        say(f"{source}: {demo.hygiene.summary()} (of {len(demo.hygiene.t_input)} rows)")
    if demo_result.poses.n_dropped:
        say(f"{source}: dropped {demo_result.poses.n_dropped} of {demo.n_frames} frames whose keypoints "
            "don't fit a rigid pose")  # fmt: skip


def _close_call_warnings(name: str, chosen: str, scores: dict[str, float]) -> list[str]:
    from ..constraints.select import close_calls

    if chosen == "free":
        return [f"mode {name}: free space chosen, but {other} nearly holds (held-out "
                f"residual {_percent(ratio - 1)} over the bar): if the object is in contact here, force "
                "the type with --constraints or loosen --max-deviation"
                for other, ratio in close_calls(scores, chosen)]  # fmt: skip
    out = []
    for _, ratio in close_calls(scores, chosen):
        if ratio > 1.0:  # the best constraint of a contact the segmentation found, yet off the bar
            out.append(f"mode {name}: {chosen} fits this contact best but misses the bar (held-out residual "
                       f"{_percent(ratio - 1)} over it): the object scatters about it here (a slack "
                       "cable, tracking); check the fit, or force the types with --constraints")  # fmt: skip
        else:
            out.append(f"mode {name}: {chosen} holds by a narrow margin (held-out residual "
                       f"{_percent(1 - ratio)} under the bar): if the object moves freely here, force free "
                       "with --constraints")  # fmt: skip
    return out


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
        if key in unit:
            values = "[" + ", ".join(f"{v:.4f}" for v in np.atleast_1d(value)) + "]"
        else:
            values = "[" + ", ".join(f"{v * 1e3:.1f}" for v in np.atleast_1d(value)) + "] mm"
        if key not in half_widths:
            spread = "known"
        elif key in unit:  # a unit direction: its region is an angle
            spread = f"95 % region {np.degrees(half_widths[key]):.2f} deg"
        else:
            spread = f"95 % region semi-axis {_length(half_widths[key])}"
        lines.append(f"    {key} = {values} ({spread})")
    return "\n".join(lines)


def _length(metres: float) -> str:
    """A length for people, in mm: to 0.1 mm below 10 m, whole mm above (an undetermined radius
    can be km)."""
    return f"{metres * 1e3:.1f} mm" if metres < 10.0 else f"{metres * 1e3:.0f} mm"


def add_segment(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("segment", help="segment one demonstration into contact modes")
    p.add_argument("demo", metavar="DEMO", help="demonstration CSV or NPZ file")
    p.add_argument(
        "-o", "--output", required=True, metavar="LABELS.csv", help="t,label: one row per input frame"
    )
    p.add_argument("--modes", type=mode_count, default="auto", help="'auto' or the number of modes")
    p.add_argument(
        "--plot",
        metavar="FILE",
        help="draw the segmentation (a folder gets segmentation.png; a name without a figure "
        "suffix gets .png)",
    )
    add_method(p)
    add_max_deviation(p)
    add_max_speed(p)
    p.set_defaults(run=_run_segment)


def _run_segment(args: argparse.Namespace) -> None:
    from ..demonstration import load_demo
    from ..fileio import write_text_atomic
    from ..pipeline import learn_segmentation

    output = output_file(args.output)
    plot = plot_file(args.plot, default_name="segmentation.png")
    demo = load_demo(args.demo, max_speed=args.max_speed)
    segmented = learn_segmentation(demo, modes=args.modes, method=args.method,
                                   max_deviation=args.max_deviation / 1e3,
                                   cable_wraps=not args.cable_unwraps)  # fmt: skip
    _report_drops(segmented)
    labels = segmented.labels_per_input_frame()
    rows = ["t,label", *(f"{t:.4f},{label}" for t, label in zip(segmented.t_input, labels, strict=True))]
    if plot is not None:
        from ..plots import plot_segmentation

        plot_segmentation(
            plot,
            segmented.t,
            segmented.poses.poses,
            segmented.segmentation,
            reference_labels=None if demo.labels is None else demo.labels[segmented.poses.kept],
        )
    write_text_atomic(output, "\n".join(rows) + "\n")
    counts = np.bincount(labels)
    result(f"{args.demo}: {segmented.segmentation.n_modes} modes, frames per mode {counts.tolist()}")
