"""``contactlearn sim``: one closed-loop episode of the simulated robot, in process or as a ROS
robot driven by the ``contactlearn ros`` node."""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from pathlib import Path
from typing import Any

from ..errors import ContactLearnError
from ._common import count, plot_file, positive_number, result, say


def add(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "sim",
        help="one closed-loop episode of the simulated robot, in process or through ROS (--ros)",
        description="Demonstrate the task in simulation, learn its model, then run the "
        "constraint-aware controller on the simulated robot for one episode (with the task's "
        "perturbations unless --quick). With --ros the robot is a ROS robot in simulated "
        "time (/clock, /tf, /wrench out; the node's target pose and wrench in), and the node "
        "is started on the learned model unless --external-node.",
    )
    p.add_argument("--task", choices=["cable", "rake"], default="cable", help="the simulated task")
    p.add_argument("--seed", type=count, default=0, help="draws the scene and the noise (>= 0)")
    p.add_argument("--ros", action="store_true", help="through a ROS master and the contactlearn node")
    p.add_argument("-o", "--output", default="out_sim", metavar="DIR", help="folder of metrics and model")
    p.add_argument("--quick", action="store_true", help="no perturbations")
    p.add_argument(
        "--plot",
        metavar="FILE",
        help="forces, residuals and modes over the episode (a folder gets episode.png; a name "
        "without a figure suffix gets .png)",
    )
    p.add_argument(
        "--max-time", type=positive_number, default=120.0, metavar="S", help="simulated seconds at most"
    )
    p.add_argument(
        "--external-node",
        action="store_true",
        help="with --ros: do not start the node, wait for one (the command to start it is printed)",
    )
    p.add_argument(
        "--roscore", action="store_true", help="with --ros: start a private roscore if no master runs"
    )
    p.set_defaults(run=_run_sim)


def _run_sim(args: argparse.Namespace) -> None:
    from ..fileio import check_output_folder, write_text_atomic
    from ..sim.demo_run import run_demo
    from ..sim.results import metrics_document
    from ..sim.robot import import_mujoco

    import_mujoco()
    out = check_output_folder(args.output, flag="-o")
    plot = plot_file(args.plot, default_name="episode.png")
    if (args.external_node or args.roscore) and not args.ros:
        msg = "--external-node and --roscore need --ros"
        raise ContactLearnError(msg)
    start = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix="contactlearn-sim-") as work:
        session = _RosSession(Path(work), args) if args.ros else None
        try:
            controller = session.controller if session else _in_process
            say(f"sim {args.task} seed {args.seed}: demonstrating, learning, then the episode")
            run = run_demo(
                args.task,
                seed=args.seed,
                quick=args.quick,
                controller=controller,
                variants=["constraint_aware"],
                max_time=args.max_time,
            )
        except ContactLearnError as problem:
            raise ContactLearnError(f"{problem}{session._node_tail() if session else ''}") from None
        finally:
            if session is not None:
                session.close()
    document = metrics_document(run, wall_s=round(time.perf_counter() - start, 1))
    document["transport"] = "ros" if args.ros else "in-process"
    run.model.save(out / "model.json")
    write_text_atomic(out / "metrics.json", json.dumps(document, indent=1) + "\n")
    if plot is not None:
        from ..plots import plot_episode

        title = f"{args.task} seed {args.seed}, {document['transport']}"
        plot_episode(plot, run.logs["constraint_aware"], run.model, title=title)
    keys = ("detection_accuracy", "task_success", "end_error_cm", "episode_s")
    summary = " ".join(
        f"{k}={document[k]:.4g}" if isinstance(document[k], float) else f"{k}={document[k]}" for k in keys
    )
    result(f"{args.task} seed {args.seed} ({document['transport']}): {summary}")


def _in_process(model: Any, T_model_in_tcp: Any, settings: Any, *, desired_force: bool) -> Any:
    from ..sim.tasks import make_controller

    return make_controller(model, T_model_in_tcp, settings, desired_force=desired_force)


class _RosSession:
    """The master (ours if asked), this process as the robot's ROS node, the contactlearn node
    (ours unless external); closed in reverse order."""

    def __init__(self, work: Path, args: argparse.Namespace) -> None:
        import os

        from ..ros import import_rospy
        from ..ros.master import start_master

        self.work, self.args = work, args
        self.master = self.node = None
        rospy = import_rospy()
        import rosgraph

        if not rosgraph.is_master_online():
            if not args.roscore:
                msg = f"no ROS master at {rosgraph.get_master_uri()} (start roscore, or give --roscore)"
                raise ContactLearnError(msg)
            self.master = start_master(work / "ros_log")
            os.environ.update(self.master.env)
        rospy.init_node("contactlearn_sim", anonymous=True, disable_signals=True)
        self.rospy = rospy

    def controller(self, model: Any, T_model_in_tcp: Any, settings: Any, *, desired_force: bool) -> Any:
        from ..ros.robot import RosRobot

        model_path, spec = self.work / "model.json", f"{self.work / 'object_to_tcp.json'}:{self.args.task}"
        model_path.write_text(json.dumps(model.to_dict()))  # now, for the node: not an output
        (self.work / "object_to_tcp.json").write_text(json.dumps({self.args.task: T_model_in_tcp.tolist()}))
        flags = _node_flags(settings.online(desired_wrench=desired_force))
        command = ["contactlearn", "ros", "-m", str(model_path), "--object-to-tcp", spec, *flags]
        robot = RosRobot(model, T_model_in_tcp)
        if self.args.external_node:
            say("waiting for the node: " + " ".join(command))
        else:
            from ..ros.bench import start_node

            self.node = start_node(model_path, spec, _environment(), self.work / "node.out", *flags)
        robot.wait_for_node(timeout=600.0 if self.args.external_node else 60.0)
        say("the node answers; running the episode through ROS")
        return robot

    def _node_tail(self) -> str:
        log = self.work / "node.out"
        lines = log.read_text(errors="replace").strip().splitlines() if log.exists() else []
        return f" (node: {lines[-1]})" if lines else ""

    def close(self) -> None:
        from ..ros.bench import stop_node

        if self.node is not None:
            stop_node(self.node)
        self.rospy.signal_shutdown("sim done")
        if self.master is not None:
            self.master.stop()


def _node_flags(settings: Any) -> list[str]:
    """The node's flags for the episode's online settings, and simulated time."""
    flags = ["--use-sim-time", "--pose-wait", "0.05"]  # lock-step: the pose of this very step
    for name in ("force_threshold", "window", "alpha", "alpha_next", "hysteresis", "stale_timeout"):
        flags += ["--" + name.replace("_", "-"), repr(getattr(settings, name))]
    return flags + ([] if settings.desired_wrench else ["--no-desired-wrench"])


def _environment() -> dict[str, str]:
    import os

    return dict(os.environ)
