"""``contactlearn replay``: the contact monitor over a recorded bag."""

from __future__ import annotations

import argparse

from ._common import positive_count, positive_number


def add(sub: argparse._SubParsersAction) -> None:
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
    p.add_argument("--force-threshold", type=positive_number, metavar="N", help="default: the model's")
    p.add_argument("--window", type=positive_count, metavar="SAMPLES", help="default: the model's")
    p.set_defaults(run=_run_replay)


def _run_replay(args: argparse.Namespace) -> None:
    from ..bags import load_object_to_tcp, read_wrench_recording, replay_recording, write_replay_csv
    from ..model import TaskModel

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
        from ..plots import plot_replay

        plot_replay(replay, args.plot)
        print(f"{args.plot}: figure")
