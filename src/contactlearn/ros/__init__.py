"""ROS 1 adapters over the transport-free online loop (:mod:`contactlearn.online`).

- :mod:`.node`: ``contactlearn ros``, the monitor and the controller as a ROS node;
- :mod:`.robot`: ``contactlearn sim --ros``, the MuJoCo robot as a ROS robot.

rospy is imported here only, and lazily. It comes with Debian's ROS 1 packages (``apt-get
install ros-core python3-rospy python3-tf2-ros python3-geometry-msgs python3-std-msgs``), which
install into the system Python's ``/usr/lib/python3/dist-packages``; from a virtual environment
that folder is appended to ``sys.path`` (after the environment's own packages, so its numpy is
kept) when ``import rospy`` alone fails. ``CONTACTLEARN_ROS_PYTHONPATH`` names another folder.
"""

from __future__ import annotations

import importlib
import os
import sys
from types import ModuleType
from typing import Any

from ..errors import ContactLearnError

DEBIAN_ROS_PYTHONPATH = "/usr/lib/python3/dist-packages"
INSTALL_HINT = (
    "apt-get install ros-core python3-rospy python3-rosbag python3-tf2-ros "
    "python3-geometry-msgs python3-std-msgs"
)


def import_rospy() -> ModuleType:
    """``rospy``, finding Debian's ROS 1 from a virtual environment; a one-line
    :class:`~contactlearn.errors.ContactLearnError` naming the packages when absent."""
    import warnings

    # Debian's rospy calls threading's notifyAll (deprecated since Python 3.10): not ours to say
    warnings.filterwarnings("ignore", category=DeprecationWarning, module="rospy|rosgraph|tf2_ros|genpy")
    warnings.filterwarnings("ignore", category=ResourceWarning)  # rospy leaves sockets to the GC
    try:
        return importlib.import_module("rospy")
    except ImportError:
        pass
    folder = os.environ.get("CONTACTLEARN_ROS_PYTHONPATH", DEBIAN_ROS_PYTHONPATH)
    if folder not in sys.path:
        sys.path.append(folder)
    try:
        return importlib.import_module("rospy")
    except ImportError as error:
        msg = f"ROS 1 (rospy) not found ({error}); install it with: {INSTALL_HINT}"
        raise ContactLearnError(msg) from None


def publisher(topic: str, message_class: type) -> Any:
    """A ``rospy.Publisher`` that publishes synchronously (``queue_size=None``, no Nagle): the
    caller writes to the subscribers' sockets itself. rospy's queued publishing hands every
    message to a writer thread per subscriber, whose wake-ups compete with the publishing
    thread for the interpreter: synchronous, the node's latency is 0.14 ms lower at the median
    and its p99 lower in most runs (measured in ``docs/ros.md``). A subscriber that stops
    reading blocks the publisher once its socket buffer is full; one that dies is dropped."""
    import warnings

    rospy = import_rospy()
    with warnings.catch_warnings():  # rospy warns that publishing is synchronous: meant
        warnings.simplefilter("ignore", SyntaxWarning)
        return rospy.Publisher(topic, message_class, queue_size=None, tcp_nodelay=True)


def ros_available() -> bool:
    """Whether rospy, tf2_ros and the message packages import, and ``roscore`` is on PATH."""
    import shutil

    try:
        import_rospy()
        for name in ("tf2_ros", "geometry_msgs.msg", "std_msgs.msg", "rosgraph_msgs.msg"):
            importlib.import_module(name)
    except (ContactLearnError, ImportError):
        return False
    return shutil.which("roscore") is not None
