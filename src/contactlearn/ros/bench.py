"""Driving and watching the node from another ROS node: a wrench + TCP pose publisher at a
fixed rate and a recorder of the node's outputs, for the latency benchmark and the tests.

:func:`bench_ros_latency` starts a private master, the node (``contactlearn ros`` in its own
process) on the synthetic cable model, streams the synthetic cable recording at 500 Hz and
measures the latency twice: inside the node (wrench callback entered -> its four outputs
published) and at a subscriber (wrench stamp, taken just before publishing -> target wrench
received: two hops through the loopback and the node's work).
"""

from __future__ import annotations

import json
import subprocess
import sys
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from . import import_rospy, publisher
from .convert import fill_pose, fill_wrench
from .node import OUTPUT_TOPICS, latency_summary


@dataclass
class Recorder:
    """The node's outputs as they arrive: modes, and target-wrench stamps with arrival times."""

    modes: list[str] = field(default_factory=list)
    mode_times: list[float] = field(default_factory=list)
    wrench_stamps: list[float] = field(default_factory=list)
    wrench_arrivals: list[float] = field(default_factory=list)
    wrench_targets: list[tuple[float, ...]] = field(default_factory=list)

    def subscribe(self) -> list[Any]:
        rospy = import_rospy()
        from geometry_msgs.msg import WrenchStamped
        from std_msgs.msg import String

        return [
            rospy.Subscriber(
                OUTPUT_TOPICS["mode"], String, self._on_mode, queue_size=10000, tcp_nodelay=True
            ),
            rospy.Subscriber(
                OUTPUT_TOPICS["target_wrench"],
                WrenchStamped,
                self._on_wrench,
                queue_size=10000,
                tcp_nodelay=True,
            ),
        ]

    def _on_mode(self, msg: Any) -> None:
        self.mode_times.append(time.time())
        self.modes.append(msg.data)

    def _on_wrench(self, msg: Any) -> None:
        self.wrench_arrivals.append(time.time())
        self.wrench_stamps.append(msg.header.stamp.to_sec())
        w = msg.wrench
        self.wrench_targets.append((w.force.x, w.force.y, w.force.z, w.torque.x, w.torque.y, w.torque.z))


class StreamPublisher:
    """Publishes ``geometry_msgs/WrenchStamped`` on ``/wrench`` and the TCP pose as
    ``geometry_msgs/PoseStamped`` on ``/tcp_pose`` at ``rate`` [Hz], stamped with the wall
    clock just before publishing (pose first)."""

    def __init__(self, *, wrench_topic: str = "/wrench", pose_topic: str = "/tcp_pose") -> None:
        self.rospy = import_rospy()
        from geometry_msgs.msg import PoseStamped, WrenchStamped

        self.wrench_pub = publisher(wrench_topic, WrenchStamped)
        self.pose_pub = publisher(pose_topic, PoseStamped)
        self._wrench, self._pose = WrenchStamped(), PoseStamped()
        self._wrench.header.frame_id = "tool0_controller"
        self._pose.header.frame_id = "base"
        self.stamps: list[float] = []

    def wait_for_node(self, timeout: float = 30.0) -> None:
        """Until the node subscribes to both topics."""
        deadline = time.monotonic() + timeout
        while self.wrench_pub.get_num_connections() < 1 or self.pose_pub.get_num_connections() < 1:
            if time.monotonic() > deadline:
                msg = "the node did not subscribe within the timeout"
                raise TimeoutError(msg)
            time.sleep(0.05)

    def publish(self, T_tcp: np.ndarray, wrench_tcp: np.ndarray) -> float:
        now = self.rospy.Time.now()
        self._pose.header.stamp = self._wrench.header.stamp = now
        fill_pose(self._pose.pose, T_tcp)
        fill_wrench(self._wrench.wrench, wrench_tcp)
        self.pose_pub.publish(self._pose)
        self.wrench_pub.publish(self._wrench)
        stamp = now.to_sec()
        self.stamps.append(stamp)
        return stamp

    def stream(
        self, T_tcp: np.ndarray, wrench_tcp: np.ndarray, rate: float, stop: threading.Event | None = None
    ) -> None:
        """Publish the samples (N, 4, 4) and (N, 6) at ``rate`` [Hz] on a fixed schedule."""
        period = 1.0 / rate
        start = time.perf_counter()
        for k in range(len(T_tcp)):
            if stop is not None and stop.is_set():
                return
            delay = start + k * period - time.perf_counter()
            if delay > 0:
                time.sleep(delay)
            self.publish(T_tcp[k], wrench_tcp[k])


def write_synthetic_task(folder: Path) -> tuple[Path, str, np.ndarray, np.ndarray]:
    """The synthetic cable model and its 500 Hz recording as the node sees it.

    Returns
    -------
    (model file, object-to-TCP spec FILE:KEY, TCP poses (N, 4, 4) in base, wrenches (N, 6) at
    the TCP)
    """
    from ..geometry import invert_pose, pose_from_rotation_translation, wrench_object_to_tcp
    from ..synthetic import cable_model, cable_stream

    folder.mkdir(parents=True, exist_ok=True)
    model_path = folder / "cable_synthetic.json"
    cable_model().save(model_path)
    T_object_in_tcp = pose_from_rotation_translation(np.diag([1.0, -1.0, -1.0]), [0.0, 0.0, 0.16])
    (folder / "object_to_tcp.json").write_text(json.dumps({"plug": T_object_in_tcp.tolist()}))
    stream = cable_stream()
    T_tcp = stream.poses @ invert_pose(T_object_in_tcp)
    wrench_tcp = wrench_object_to_tcp(stream.wrenches, T_tcp, T_object_in_tcp)
    return model_path, f"{folder / 'object_to_tcp.json'}:plug", T_tcp, wrench_tcp


def start_node(
    model: Path, object_to_tcp: str, env: dict[str, str], log: Path, *extra: str
) -> subprocess.Popen:
    """``contactlearn ros`` in its own process (stdout and stderr to ``log``)."""
    command = [
        sys.executable,
        "-m",
        "contactlearn",
        "ros",
        "-m",
        str(model),
        "--object-to-tcp",
        object_to_tcp,
    ]
    with log.open("wb") as out:  # the child keeps its own copy of the descriptor
        return subprocess.Popen(
            [*command, *extra], env=env, stdin=subprocess.DEVNULL, stdout=out, stderr=subprocess.STDOUT
        )


def stop_node(process: subprocess.Popen, timeout: float = 20.0) -> int:
    """SIGINT (rospy shuts down and the node writes its latency log), then wait."""
    import signal

    if process.poll() is None:
        process.send_signal(signal.SIGINT)
        try:
            process.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            process.kill()
            process.wait()
    return process.returncode


def bench_ros_latency(folder: Path, *, rate: float = 500.0, seconds: float = 10.0) -> dict[str, Any]:
    """Latency [ms] of the node at ``rate`` [Hz] over ``seconds`` of the synthetic cable stream
    (median, p99, max: inside the node and at a subscriber), and the messages answered."""
    import os

    from .master import start_master

    folder = Path(folder)
    model, spec, T_tcp, wrench_tcp = write_synthetic_task(folder)
    count = int(rate * seconds)
    reps = -(-count // len(T_tcp))
    T_tcp, wrench_tcp = np.concatenate([T_tcp] * reps)[:count], np.concatenate([wrench_tcp] * reps)[:count]
    with start_master(folder / "ros_log") as master:
        os.environ.update(master.env)
        log = folder / "latency.json"
        node = start_node(
            model,
            spec,
            master.env,
            folder / "node.out",
            "--pose-topic",
            "/tcp_pose",
            "--latency-log",
            str(log),
        )
        rospy = import_rospy()
        rospy.init_node("contactlearn_bench", anonymous=True, disable_signals=True)
        recorder = Recorder()
        recorder.subscribe()
        publisher = StreamPublisher()
        publisher.wait_for_node()
        time.sleep(1.0)  # the node's publishers connect to the recorder
        publisher.stream(T_tcp, wrench_tcp, rate)
        time.sleep(1.0)
        stop_node(node)
        rospy.signal_shutdown("benchmark done")
    inside = json.loads(log.read_text())
    lag = np.asarray(recorder.wrench_arrivals) - np.asarray(recorder.wrench_stamps)
    return {
        "rate_hz": rate,
        "published": count,
        "answered": inside["answered"],
        "received": len(recorder.wrench_stamps),
        "in_node": {k: inside[k] for k in ("n", "median_ms", "p99_ms", "max_ms")},
        "in_node_cpu": inside["cpu"],
        "end_to_end": latency_summary(lag),
    }
