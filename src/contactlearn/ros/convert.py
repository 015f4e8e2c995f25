"""Between ROS messages and the online loop's arrays: poses (4, 4), wrenches (6,), stamps [s].

The message classes are passed in or imported by the caller (rospy's, from
:func:`contactlearn.ros.import_rospy`); nothing here imports ROS.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.spatial.transform import Rotation

Array = NDArray[np.float64]


def pose_from_transform(translation: Any, rotation: Any) -> Array:
    """(4, 4) from ``geometry_msgs`` Vector3/Point and Quaternion (x, y, z, w)."""
    T = np.eye(4)
    T[:3, :3] = Rotation.from_quat([rotation.x, rotation.y, rotation.z, rotation.w]).as_matrix()
    T[:3, 3] = (translation.x, translation.y, translation.z)
    return T


def wrench_from_msg(wrench: Any) -> Array:
    """(6,) [N, N m] from a ``geometry_msgs/Wrench``."""
    f, tau = wrench.force, wrench.torque
    return np.array([f.x, f.y, f.z, tau.x, tau.y, tau.z], dtype=np.float64)


def fill_wrench(wrench: Any, values: Array) -> None:
    """Write (6,) [N, N m] into a ``geometry_msgs/Wrench``."""
    f, tau = wrench.force, wrench.torque
    f.x, f.y, f.z, tau.x, tau.y, tau.z = (float(v) for v in values)


def fill_pose(pose: Any, T: Array) -> None:
    """Write (4, 4) into a ``geometry_msgs/Pose`` (position, orientation as x, y, z, w)."""
    _fill(pose.position, pose.orientation, T)


def fill_transform(transform: Any, T: Array) -> None:
    """Write (4, 4) into a ``geometry_msgs/Transform``."""
    _fill(transform.translation, transform.rotation, T)


def _fill(point: Any, quaternion: Any, T: Array) -> None:
    q = Rotation.from_matrix(T[:3, :3]).as_quat()
    point.x, point.y, point.z = (float(v) for v in T[:3, 3])
    quaternion.x, quaternion.y, quaternion.z, quaternion.w = (float(v) for v in q)
