"""``contactlearn ros``: the online loop (:class:`~contactlearn.online.OnlineLoop`) as a ROS 1
node.

It subscribes ``geometry_msgs/WrenchStamped`` (the F/T sensor) and takes the TCP pose from
``/tf`` at the wrench's stamp (or from a ``geometry_msgs/PoseStamped`` topic). For every wrench
message it publishes :data:`OUTPUT_TOPICS` in their order, the stamped ones with the wrench's
stamp; the target wrench in FZI ``cartesian_controllers``' convention (what the robot exerts:
``-F_d``, TCP axes). A watchdog thread falls back when no wrench comes for the stale timeout.
The wrench callback never raises; what goes wrong is logged once.

The outputs are published synchronously (:func:`~contactlearn.ros.publisher`).
"""

from __future__ import annotations

import math
import threading
import time
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..geometry import wrench_adjoint
from ..online import OnlineLoop, OnlineOutput
from . import import_rospy, publisher
from .convert import fill_pose, fill_wrench, pose_from_transform, wrench_from_msg

Array = NDArray[np.float64]

#: The node's output topics (``std_msgs/String``, ``std_msgs/Float64MultiArray``,
#: ``geometry_msgs/PoseStamped``, ``geometry_msgs/WrenchStamped``), published in this order.
OUTPUT_TOPICS = {
    "mode": "/contactlearn/mode",
    "residuals": "/contactlearn/residuals",
    "target_pose": "/contactlearn/target_pose",
    "target_wrench": "/contactlearn/target_wrench",
}


@dataclass(frozen=True)
class Topics:
    """Where the node listens: the wrench topic, the tf frames or a pose topic."""

    wrench: str = "/wrench"
    base_frame: str = "base"
    tcp_frame: str = "tool0_controller"
    pose: str | None = None
    sensor_frame: str | None = None
    #: [s, wall] how long to wait for the TCP pose at the wrench's stamp before taking the latest
    pose_wait: float = 0.001


class ContactNode:
    """The monitor and the controller on ROS topics (see the module docstring).

    Parameters
    ----------
    loop : OnlineLoop
    topics : Topics
    record_latency : int
        Keep the receive-to-published time [s] of this many wrench messages (0: none).
    """

    def __init__(self, loop: OnlineLoop, topics: Topics, *, record_latency: int = 0) -> None:
        self.rospy = rospy = import_rospy()
        from geometry_msgs.msg import PoseStamped, WrenchStamped
        from std_msgs.msg import Float64MultiArray, String

        self.loop, self.topics = loop, topics
        self._lock = threading.Lock()
        self._mode_msg, self._residuals_msg = String(), Float64MultiArray()
        self._pose_msg, self._wrench_msg = PoseStamped(), WrenchStamped()
        self._pose_msg.header.frame_id = topics.base_frame
        self._wrench_msg.header.frame_id = topics.tcp_frame
        self._publishers = [
            publisher(OUTPUT_TOPICS[name], cls)
            for name, cls in (
                ("mode", String),
                ("residuals", Float64MultiArray),
                ("target_pose", PoseStamped),
                ("target_wrench", WrenchStamped),
            )
        ]
        self._latency = np.full(record_latency, np.nan)
        self._cpu = np.full(record_latency, np.nan)
        self.n_answered = 0
        self._warned: set[str] = set()
        self._sensor_adjoint: Array | None = None
        self._pose: tuple[Array, float] | None = None
        self._last_arrival = -math.inf  # ROS time [s] the last wrench message came in
        if topics.pose is None or topics.sensor_frame is not None:
            import tf2_ros

            self._tf = tf2_ros.Buffer(cache_time=rospy.Duration(10.0))
            self._tf_listener = tf2_ros.TransformListener(self._tf)
        if topics.pose is not None:
            rospy.Subscriber(topics.pose, PoseStamped, self._on_pose, queue_size=10, tcp_nodelay=True)
        rospy.Subscriber(topics.wrench, WrenchStamped, self._on_wrench, queue_size=1000, tcp_nodelay=True)
        self._watchdog = threading.Thread(target=self._watch, name="contactlearn-stale", daemon=True)
        self._watchdog.start()

    # --- callbacks ---------------------------------------------------------------------------

    def _on_wrench(self, msg: Any) -> None:
        received, cpu = time.perf_counter(), time.thread_time()
        self._last_arrival = self.rospy.get_rostime().to_sec()
        try:
            with self._lock:
                stamp = msg.header.stamp
                wrench = self._wrench_at_tcp(msg)
                T_tcp, pose_t = self._tcp_pose(stamp)
                out = self.loop.step(stamp.to_sec(), T_tcp, wrench, pose_t=pose_t)
                self._publish(out, stamp)
                self._log_event(out)
        except Exception as error:  # the callback must never raise: fall back, say it once
            self._warn_once(type(error).__name__, f"wrench callback failed ({type(error).__name__}: {error})")
            self._answer_refused(msg, f"unreadable sample ({type(error).__name__}: {error})")
        if self.n_answered < len(self._latency):
            self._latency[self.n_answered] = time.perf_counter() - received
            self._cpu[self.n_answered] = time.thread_time() - cpu
        self.n_answered += 1

    def _answer_refused(self, msg: Any, reason: str) -> None:
        try:
            with self._lock:
                stamp = msg.header.stamp
                out = self.loop.refuse(stamp.to_sec(), reason)
                self._publish(out, stamp)
                self._log_event(out)
        except Exception as error:  # not even a stamp: nothing to answer
            self._warn_once("refused", f"could not answer a wrench message ({error})")

    def _on_pose(self, msg: Any) -> None:
        self._pose = (pose_from_transform(msg.pose.position, msg.pose.orientation), msg.header.stamp.to_sec())

    def _watch(self) -> None:
        """Every quarter stale timeout (wall time): fall back when the wrench stream is lost."""
        rospy = self.rospy
        period = self.loop.settings.stale_timeout / 4.0
        while not rospy.is_shutdown():
            time.sleep(period)
            try:
                with self._lock:
                    now = rospy.get_rostime()
                    out = self.loop.check_stale(now.to_sec(), last_seen=self._last_arrival)
                    if out is not None:
                        self._publish(out, now)
                        self._log_event(out)
            except Exception as error:  # e.g. during shutdown
                self._warn_once("watchdog", f"stale check failed ({error})")

    # --- inputs ------------------------------------------------------------------------------

    def _wrench_at_tcp(self, msg: Any) -> Array:
        wrench = wrench_from_msg(msg.wrench)
        topics = self.topics
        if topics.sensor_frame is None:
            if msg.header.frame_id and msg.header.frame_id.lstrip("/") != topics.tcp_frame:
                self._warn_once(
                    "frame",
                    f"wrench frame_id {msg.header.frame_id!r} is not the TCP frame {topics.tcp_frame!r}; "
                    "taken as measured at the TCP (give --sensor-frame to move it)",
                )
            return wrench
        if self._sensor_adjoint is None:
            import rospy

            t = self._tf.lookup_transform(topics.tcp_frame, topics.sensor_frame, rospy.Time(0))
            T = pose_from_transform(t.transform.translation, t.transform.rotation)
            self._sensor_adjoint = wrench_adjoint(T)  # rigid: looked up once
        return self._sensor_adjoint @ wrench

    def _tcp_pose(self, stamp: Any) -> tuple[Array | None, float | None]:
        """(T_tcp_in_base, its stamp [s]): from the pose topic, or tf at the wrench stamp (the
        latest when tf has not reached it yet); (None, None) before any."""
        topics = self.topics
        if topics.pose is not None:
            self._wait(lambda: self._pose is not None and self._pose[1] >= stamp.to_sec())
            return self._pose if self._pose is not None else (None, None)
        import tf2_ros

        self._wait(lambda: self._tf.can_transform(topics.base_frame, topics.tcp_frame, stamp))
        try:
            t = self._tf.lookup_transform(topics.base_frame, topics.tcp_frame, stamp)
        except tf2_ros.ExtrapolationException:
            try:
                t = self._tf.lookup_transform(topics.base_frame, topics.tcp_frame, self.rospy.Time(0))
            except tf2_ros.TransformException as error:
                self._warn_once("tf", f"no TCP pose yet ({error})")
                return None, None
        except tf2_ros.TransformException as error:
            self._warn_once("tf", f"no TCP pose yet ({error})")
            return None, None
        pose = pose_from_transform(t.transform.translation, t.transform.rotation)
        return pose, t.header.stamp.to_sec()

    def _wait(self, ready: Any) -> None:
        """Poll ``ready()`` for up to ``pose_wait`` (wall time: simulated time may stand still)."""
        if ready():
            return
        deadline = time.perf_counter() + self.topics.pose_wait
        while time.perf_counter() < deadline:
            time.sleep(0.0001)
            if ready():
                return

    # --- outputs -----------------------------------------------------------------------------

    def _publish(self, out: OnlineOutput, stamp: Any) -> None:
        mode, residuals, pose, wrench = self._publishers
        self._mode_msg.data = out.mode
        self._residuals_msg.data = out.residuals.tolist()
        self._pose_msg.header.stamp = stamp
        self._wrench_msg.header.stamp = stamp
        if out.pose_target is not None:
            fill_pose(self._pose_msg.pose, out.pose_target)
        fill_wrench(self._wrench_msg.wrench, -out.wrench_target)  # FZI: what the robot exerts
        mode.publish(self._mode_msg)
        residuals.publish(self._residuals_msg)
        if out.pose_target is not None:
            pose.publish(self._pose_msg)
        wrench.publish(self._wrench_msg)

    def _log_event(self, out: OnlineOutput) -> None:
        if out.event:
            (self.rospy.loginfo if out.valid else self.rospy.logwarn)(f"contactlearn: {out.event}")

    def _warn_once(self, key: str, text: str) -> None:
        if key not in self._warned:
            self._warned.add(key)
            self.rospy.logwarn(f"contactlearn: {text}")

    @property
    def latencies(self) -> Array:
        """[s] receive-to-published time of the recorded wrench messages."""
        return self._latency[: min(self.n_answered, len(self._latency))].copy()

    @property
    def cpu_times(self) -> Array:
        """[s] CPU time of the wrench callback's thread over the same span (waiting excluded)."""
        return self._cpu[: min(self.n_answered, len(self._cpu))].copy()


def latency_summary(latencies: Array) -> dict[str, float]:
    """Median, p99 and max [ms] and the count of a latency sample [s]."""
    values = np.asarray(latencies, dtype=np.float64)
    values = values[np.isfinite(values)]
    if not len(values):
        return {"n": 0, "median_ms": math.nan, "p99_ms": math.nan, "max_ms": math.nan}
    ms = 1e3 * values
    return {
        "n": int(len(ms)),
        "median_ms": float(np.median(ms)),
        "p99_ms": float(np.percentile(ms, 99)),
        "max_ms": float(ms.max()),
    }
