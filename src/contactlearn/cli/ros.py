"""``contactlearn ros``: the contact monitor and the controller live, as a ROS 1 node."""

from __future__ import annotations

import argparse
from typing import Any

from ._common import positive_count, positive_number, result, say

#: The settings a flag or a private ROS parameter (``~name``) can give, with their flags' types.
SETTINGS = {
    "force_threshold": (positive_number, "N", "free-space force threshold [N]"),
    "window": (positive_count, "SAMPLES", "free-space window [samples]"),
    "alpha": (positive_number, "N", "desired force keeping the contact [N]"),
    "alpha_next": (positive_number, "N", "desired force approaching the next contact [N]"),
    "hysteresis": (positive_number, "FRACTION", "switch margin between contacts, a fraction of |F|"),
    "stale_timeout": (positive_number, "S", "a TCP pose or wrench older than this is stale [s]"),
}


def add(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "ros",
        help="run the contact monitor and the controller as a ROS 1 node",
        description="Each setting is taken from its flag, else from the node's private ROS "
        "parameter (~force_threshold, ...), else from --task's paper defaults, else from the "
        "model (its stored free-space rule, the paper's defaults for its kind of task).",
    )
    p.add_argument("-m", "--model", required=True, metavar="MODEL.json", help="the task model")
    p.add_argument(
        "--object-to-tcp", required=True, metavar="FILE.json[:KEY]", help="object pose in the TCP frame"
    )
    p.add_argument(
        "--wrench-topic",
        default="/wrench",
        metavar="T",
        help="geometry_msgs/WrenchStamped in",
    )
    p.add_argument("--base-frame", default="base", metavar="F", help="tf frame of the robot base")
    p.add_argument(
        "--tcp-frame",
        default="tool0_controller",
        metavar="F",
        help="tf frame of the TCP",
    )
    p.add_argument(
        "--pose-topic", metavar="T", help="geometry_msgs/PoseStamped TCP pose instead of tf (default: tf)"
    )
    p.add_argument(
        "--sensor-frame", metavar="F", help="tf frame of the F/T sensor if not the TCP (default: the TCP)"
    )
    p.add_argument(
        "--pose-wait",
        type=positive_number,
        default=0.001,
        metavar="S",
        help="wait this long [s, wall] for the TCP pose at the wrench's stamp before using the latest",
    )
    p.add_argument(
        "--task", choices=("cable", "rake"), help="the paper's settings of this task (default: the model's)"
    )
    for name, (kind, metavar, text) in SETTINGS.items():
        flag = "--" + name.replace("_", "-")
        p.add_argument(flag, type=kind, metavar=metavar, help=f"{text} (default: see above)")
    p.add_argument(
        "--no-desired-wrench",
        action="store_true",
        help="F_d = 0: plain admittance (the ablation; default: with F_d)",
    )
    p.add_argument(
        "--use-sim-time",
        action="store_true",
        help="set /use_sim_time (for rosbag play --clock; default: wall time)",
    )
    p.add_argument("--name", default="contactlearn", help="the node's name")
    p.add_argument(
        "--latency-log",
        metavar="FILE.json",
        help="at exit, write the receive-to-publish times there (default: none)",
    )
    p.add_argument(
        "remaps",
        nargs="*",
        metavar="FROM:=TO",
        help="ROS remappings, e.g. /contactlearn/target_pose:=/my_controller/target_frame",
    )
    p.set_defaults(run=_run_ros)


def _run_ros(args: argparse.Namespace) -> None:
    from ..bags import load_object_to_tcp
    from ..model import TaskModel
    from ..ros import import_rospy

    model = TaskModel.load(args.model)
    T_object_in_tcp = load_object_to_tcp(args.object_to_tcp)
    rospy = import_rospy()
    _connect(rospy, args)
    settings = _settings(rospy, model, args)
    from ..online import OnlineLoop
    from ..ros.node import ContactNode, Topics, latency_summary

    loop = OnlineLoop(model, T_object_in_tcp, settings)
    topics = Topics(
        args.wrench_topic, args.base_frame, args.tcp_frame, args.pose_topic, args.sensor_frame, args.pose_wait
    )
    node = ContactNode(loop, topics, record_latency=1_000_000 if args.latency_log else 0)
    rospy.loginfo(f"contactlearn: running on {args.model}, settings {settings.to_dict()}")
    rospy.spin()
    answered = f"answered {node.n_answered} wrench messages"
    if not args.latency_log:
        result(answered)
        return
    import json

    from ..fileio import write_text_atomic

    summary = latency_summary(node.latencies)
    document = {
        **summary,
        "answered": node.n_answered,
        "cpu": latency_summary(node.cpu_times),
        "latency_s": node.latencies.tolist(),
    }
    write_text_atomic(args.latency_log, json.dumps(document))
    result(
        f"{answered}; receive to publish median {summary['median_ms']:.3f} ms, "
        f"p99 {summary['p99_ms']:.3f} ms ({args.latency_log})"
    )


def _connect(rospy: Any, args: argparse.Namespace) -> None:
    """Set /use_sim_time if asked (before the node starts: rospy reads it once), start the node."""
    import rosgraph

    from ..errors import ContactLearnError

    if not rosgraph.is_master_online():
        msg = f"no ROS master at {rosgraph.get_master_uri()} (start roscore, or set ROS_MASTER_URI)"
        raise ContactLearnError(msg)
    bad = [item for item in args.remaps if ":=" not in item]
    if bad:
        msg = f"expected remappings FROM:=TO, got {' '.join(bad)!r}"
        raise ContactLearnError(msg)
    if args.use_sim_time:
        rosgraph.Master(f"/{args.name}").setParam("/use_sim_time", True)
    rospy.init_node(args.name, anonymous=False, argv=["contactlearn", *args.remaps])


def _settings(rospy: Any, model: Any, args: argparse.Namespace) -> Any:
    """Flag, else ``~param``, else ``--task``'s paper defaults, else the model's; written back
    to the private parameters so that ``rosparam get`` shows what the node runs with."""
    from ..online import OnlineSettings

    base = OnlineSettings.paper(args.task) if args.task else OnlineSettings.for_model(model)
    chosen: dict[str, Any] = {}
    for name, (kind, _, _) in SETTINGS.items():
        value = getattr(args, name)
        if value is None and rospy.has_param(f"~{name}"):
            value = _parameter(rospy, name, kind)
        chosen[name] = value
    desired = rospy.get_param("~desired_wrench", True) and not args.no_desired_wrench
    try:
        settings = base.replace(**chosen, desired_wrench=bool(desired))
    except ValueError as error:
        from ..errors import ContactLearnError

        raise ContactLearnError(f"ros settings: {error}") from None
    for name, value in settings.to_dict().items():
        rospy.set_param(f"~{name}", value)
    say(f"settings: {settings.to_dict()}")
    return settings


def _parameter(rospy: Any, name: str, kind: Any) -> Any:
    from ..errors import ContactLearnError

    raw = rospy.get_param(f"~{name}")
    try:
        return kind(str(int(raw) if isinstance(raw, float) and raw.is_integer() else raw))
    except (ValueError, argparse.ArgumentTypeError) as error:
        msg = f"ROS parameter ~{name}: {error}"
        raise ContactLearnError(msg) from None
