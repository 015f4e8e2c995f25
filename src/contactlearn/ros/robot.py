"""``contactlearn sim --ros``: the MuJoCo robot as a ROS 1 robot, in simulated time.

Each control step (2 ms of simulated time) the robot publishes ``/clock``, its TCP in ``/tf``
(``base`` -> ``tool0_controller``) and its flange F/T wrench on ``/wrench``, all stamped with
the simulated time, then waits (lock-step: simulated time stands still meanwhile) for the
node's answer to that wrench: ``/contactlearn/target_pose`` and ``/contactlearn/target_wrench``
(and the mode and residuals, which it logs). It follows them as the paper's cell's Cartesian
compliance controller would: the admittance ``M e'' + D e' + K e = F_d - F`` toward the target
pose ``x_d`` with the desired wrench ``F_d = -target_wrench`` (FZI's convention: the target
wrench is what the robot exerts), the same admittance (gains and limits) that the in-process
controller integrates, so that the two runs differ only by the transport.
"""

from __future__ import annotations

import threading
import time
from collections import deque
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import NDArray

from ..control import AdmittanceController
from ..errors import ContactLearnError
from ..model import TaskModel
from . import import_rospy, publisher
from .convert import fill_transform, fill_wrench, pose_from_transform, wrench_from_msg
from .node import OUTPUT_TOPICS

Array = NDArray[np.float64]

#: Simulated time 0 is published as this ROS time [s] (ROS reads a zero stamp as "latest").
CLOCK_OFFSET = 100.0
#: How long [s, wall] the robot waits for the node's answer to one wrench before giving up.
ANSWER_TIMEOUT = 30.0
#: ... and to the very first one, before publishing it again.
FIRST_ANSWER_TIMEOUT = 5.0


class _Estimate(NamedTuple):
    """What the episode log takes from the node's answer."""

    mode_index: int
    residuals: dict[str, float]


class _Follower(NamedTuple):
    finished: bool


class _Step(NamedTuple):
    pose_target: Array
    estimate: _Estimate


class RosRobot:
    """The robot's side of the loop through ROS; drives an episode as a controller would
    (``step(T_tcp_in_base, wrench_tcp, dt)``, ``follower.finished``).

    Parameters
    ----------
    model : the task model the node runs (mode names, the demonstration's last pose)
    T_model_in_tcp : (4, 4) the model's object frame in the TCP frame
    base_frame, tcp_frame : the tf frames published
    """

    def __init__(
        self,
        model: TaskModel,
        T_model_in_tcp: Array,
        *,
        base_frame: str = "base",
        tcp_frame: str = "tool0_controller",
    ) -> None:
        self.rospy = rospy = import_rospy()
        from geometry_msgs.msg import PoseStamped, TransformStamped, WrenchStamped
        from rosgraph_msgs.msg import Clock
        from std_msgs.msg import Float64MultiArray, String
        from tf2_msgs.msg import TFMessage

        self.names = model.mode_names
        self.T_model_in_tcp = np.asarray(T_model_in_tcp, dtype=np.float64)
        self._end = model.modes[-1].trajectory_poses[-1, :3, 3]
        self.admittance = AdmittanceController()
        self.follower = _Follower(False)
        self._t = 0.0
        self._clock_msg, self._wrench_msg = Clock(), WrenchStamped()
        self._tf_msg = TFMessage([TransformStamped()])
        self._tf_msg.transforms[0].header.frame_id = base_frame
        self._tf_msg.transforms[0].child_frame_id = tcp_frame
        self._wrench_msg.header.frame_id = tcp_frame
        self._clock = publisher("/clock", Clock)
        self._tf = publisher("/tf", TFMessage)
        self._wrench = publisher("/wrench", WrenchStamped)
        self._answers: dict[str, deque] = {name: deque() for name in OUTPUT_TOPICS}
        self._arrived = threading.Condition()
        self._subscribers = [
            rospy.Subscriber(
                OUTPUT_TOPICS[name],
                cls,
                self._on_answer,
                callback_args=name,
                queue_size=100,
                tcp_nodelay=True,
            )
            for name, cls in (
                ("mode", String),
                ("residuals", Float64MultiArray),
                ("target_pose", PoseStamped),
                ("target_wrench", WrenchStamped),
            )
        ]
        self._hold: Array | None = None

    def wait_for_node(self, timeout: float) -> None:
        """Until a node subscribes to ``/clock``, ``/tf`` and ``/wrench`` and its answers reach
        us (a message published before a connection is up is lost, and the lock-step with it)."""
        deadline = time.monotonic() + timeout
        ends = (self._wrench, self._tf, self._clock, *self._subscribers)
        while not all(end.get_num_connections() > 0 for end in ends):
            if time.monotonic() > deadline:
                msg = f"no contactlearn node answered on {OUTPUT_TOPICS['mode']} within {timeout:.0f} s"
                raise ContactLearnError(msg)
            time.sleep(0.05)

    # --- one control step ------------------------------------------------------------------

    def step(self, T_tcp_in_base: Array, wrench_tcp: Array, dt: float) -> _Step:
        """Publish the sample at the current simulated time, wait for the node's answer, and
        integrate the admittance toward it; the commanded TCP pose and the node's estimate."""
        if self.admittance.pose is None:
            self.admittance.reset(T_tcp_in_base)
        stamp = self.rospy.Time.from_sec(CLOCK_OFFSET + self._t)
        self._publish(stamp, T_tcp_in_base, wrench_tcp)
        first = self._t == 0.0
        answer = self._answer(stamp, timeout=FIRST_ANSWER_TIMEOUT if first else ANSWER_TIMEOUT)
        if answer is None and first:  # the very first message can be lost as connections settle
            self._publish(stamp, T_tcp_in_base, wrench_tcp)
            answer = self._answer(stamp, timeout=ANSWER_TIMEOUT)
        if answer is None:
            msg = f"the contactlearn node did not answer the wrench at t={stamp.to_sec():.3f} s"
            raise ContactLearnError(msg)
        mode, residuals, target, wrench_target = answer
        self._t += dt
        if target is None:  # the node holds nothing yet (no pose seen): stay
            target = self._hold if self._hold is not None else np.asarray(T_tcp_in_base, dtype=np.float64)
        self._hold = target
        pose = self.admittance.step(target, wrench_tcp, dt, -wrench_target)
        object_target = (target @ self.T_model_in_tcp)[:3, 3]
        self.follower = _Follower(bool(np.allclose(object_target, self._end, atol=1e-6)))
        index = self.names.index(mode) if mode in self.names else -1
        return _Step(pose, _Estimate(index, dict(zip(self.names, residuals, strict=False))))

    def _publish(self, stamp: Any, T_tcp: Array, wrench_tcp: Array) -> None:
        self._clock_msg.clock = stamp
        self._clock.publish(self._clock_msg)
        transform = self._tf_msg.transforms[0]
        transform.header.stamp = stamp
        fill_transform(transform.transform, T_tcp)
        self._tf.publish(self._tf_msg)
        self._wrench_msg.header.stamp = stamp
        fill_wrench(self._wrench_msg.wrench, wrench_tcp)
        self._wrench.publish(self._wrench_msg)

    def _on_answer(self, msg: Any, name: str) -> None:
        with self._arrived:
            self._answers[name].append(msg)
            self._arrived.notify_all()

    def _answer(self, stamp: Any, *, timeout: float) -> tuple[str, list[float], Array | None, Array] | None:
        """The node's mode, residuals, target pose (None when it sent none) and target wrench
        for the wrench stamped ``stamp``; None if none came within ``timeout`` [s, wall].
        Answers to earlier stamps (a repeated first message) are dropped."""
        answers = self._answers
        deadline = time.monotonic() + timeout
        with self._arrived:
            while True:
                while not (answers["target_wrench"] and answers["mode"] and answers["residuals"]):
                    if not self._arrived.wait(timeout=max(deadline - time.monotonic(), 0.0)):
                        return None
                wrench = answers["target_wrench"].popleft()
                mode, residuals = answers["mode"].popleft().data, list(answers["residuals"].popleft().data)
                if wrench.header.stamp == stamp:
                    break
                if wrench.header.stamp > stamp:
                    answered = wrench.header.stamp.to_sec()
                    msg = f"the node answered t={answered:.3f} s to t={stamp.to_sec():.3f} s"
                    raise ContactLearnError(msg)
            pose_deadline = time.monotonic() + 0.2  # published before the wrench; rarely later
            while not any(m.header.stamp == stamp for m in answers["target_pose"]):
                if time.monotonic() > pose_deadline:
                    break
                self._arrived.wait(timeout=0.01)
            target = None
            while answers["target_pose"] and answers["target_pose"][0].header.stamp <= stamp:
                message = answers["target_pose"].popleft()
                if message.header.stamp == stamp:
                    target = pose_from_transform(message.pose.position, message.pose.orientation)
        return mode, residuals, target, wrench_from_msg(wrench.wrench)
