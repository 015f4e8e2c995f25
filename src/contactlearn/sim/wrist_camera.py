"""The simulated robot's wrist camera: one camera (intrinsics and hand-eye) for every simulated
path that looks through it, the calibration (:mod:`.calibration`) and the demonstration's RGB-D
front end (:mod:`.rgbd_observer`)."""

from __future__ import annotations

from dataclasses import replace

from scipy.spatial.transform import Rotation

from ..camera import PinholeCamera
from ..geometry import pose_from_rotation_translation

#: The wrist camera's true hand-eye: on a bracket 6 cm beside the flange and 3 cm down the tool
#: axis, turned 90° about it and tilted 20° towards it.
T_CAMERA_IN_TCP = pose_from_rotation_translation(
    Rotation.from_euler("xyz", [-20.0, 0.0, 90.0], degrees=True).as_matrix(), [0.0, 0.06, 0.03]
)
#: A RealSense-like colour stream at 640 x 480 (55° horizontal field of view), its principal
#: point off the image centre, and the hand-eye.
WRIST_CAMERA = PinholeCamera(615.0, 613.0, 322.4, 241.7, 640, 480, T_camera_in_tcp=T_CAMERA_IN_TCP)


def wrist_camera(width: int = WRIST_CAMERA.width, height: int = WRIST_CAMERA.height) -> PinholeCamera:
    """:data:`WRIST_CAMERA` streaming ``width`` x ``height`` pixels."""
    return streaming(WRIST_CAMERA, width, height)


def streaming(camera: PinholeCamera, width: int, height: int) -> PinholeCamera:
    """``camera`` streaming ``width`` x ``height`` pixels of the same lens and field of view (a
    binned or resampled sensor mode): focal lengths and principal point scaled, pixel centres
    at integers; the distortion (in normalized coordinates) and the poses kept."""
    sx, sy = width / camera.width, height / camera.height
    cx, cy = (camera.cx + 0.5) * sx - 0.5, (camera.cy + 0.5) * sy - 0.5
    return replace(camera, fx=camera.fx * sx, fy=camera.fy * sy, cx=cx, cy=cy, width=width, height=height)
