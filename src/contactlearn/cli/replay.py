"""``contactlearn replay``: the contact monitor over a recorded bag."""

from __future__ import annotations

import argparse

from ._common import output_file, plot_file, positive_count, positive_number, result


def add(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("replay", help="run the contact monitor over a recorded bag")
    p.add_argument("bag", metavar="BAG", help="ROS 1 .bag, ROS 2 bag folder, .db3 or .mcap")
    p.add_argument("-m", "--model", required=True, metavar="MODEL.json", help="the task model (JSON)")
    p.add_argument(
        "--object-to-tcp",
        required=True,
        metavar="FILE.json[:KEY]",
        help="the object's pose in the TCP frame: a JSON 4x4 matrix, or the entry KEY of a JSON object",
    )
    p.add_argument(
        "-o", "--output", required=True, metavar="OUT.csv", help="t, mode, residual_<mode>... per sample"
    )
    p.add_argument(
        "--plot",
        metavar="FILE",
        help="forces and residuals over time (a folder gets replay.png; a name without a "
        "figure suffix gets .png)",
    )
    p.add_argument("--wrench-topic", default="/wrench", metavar="T", help="the F/T sensor's topic")
    p.add_argument("--base-frame", default="base", metavar="F", help="tf frame of the robot's base")
    p.add_argument("--tcp-frame", default="tool0_controller", metavar="F", help="tf frame of the TCP")
    p.add_argument("--sensor-frame", metavar="F", help="tf frame of the F/T sensor if not the TCP")
    p.add_argument(
        "--force-threshold",
        type=positive_number,
        metavar="N",
        help="free-space force threshold [N]; default: the model's",
    )
    p.add_argument(
        "--window", type=positive_count, metavar="SAMPLES", help="free-space window; default: the model's"
    )
    p.set_defaults(run=_run_replay)


def _run_replay(args: argparse.Namespace) -> None:
    from ..bags import load_object_to_tcp, read_wrench_recording, replay_recording, write_replay_csv
    from ..model import TaskModel

    output = output_file(args.output)
    plot = plot_file(args.plot, default_name="replay.png")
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
    write_replay_csv(output, replay)
    if plot is not None:
        from ..plots import plot_replay

        plot_replay(replay, plot)
    shares = ", ".join(f"{name} {share:.0%}" for name, share in replay.mode_shares.items())
    result(
        f"{args.bag}: {len(recording)} samples over {recording.t[-1]:.2f} s "
        f"({recording.n_dropped} outside the tf span dropped); modes: {shares}"
    )
