"""The wrist camera's hand-eye transform from robot poses and board views (``calibrateHandEye``).

With the TCP poses ``T_tcp_in_base`` (the robot) and the board's poses in the camera
``T_board_in_camera`` (from the views), the unknown ``X = T_camera_in_tcp`` satisfies, for the
fixed board pose ``Z = T_board_in_base``, ``T_tcp_in_base[i] @ X @ T_board_in_camera[i] = Z`` in
every view. OpenCV solves ``X`` from the motions between views (Daniilidis' dual quaternions by
default, as in the paper); ``Z`` is the mean of its per-view estimates, whose spread measures how
well the views and robot poses agree.

The chosen method solves in a tool frame close to the camera's: the TCP poses are first carried
by Park's solution (``T_tcp_in_base @ X_park``, a rotation-vector least squares, robust), then
the method's answer ``X'`` (near the identity) gives ``X = X_park @ X'``. The problem is the same
(the motions are conjugated by a fixed transform), but OpenCV's quaternions of the robot's and
the camera's motions then take the same signs: in the TCP frame as given, its Daniilidis solution
was 1.7-7° off in 2 of 80 noisy sets of 20 views with turns beyond 120° between views (Park,
Tsai, Horaud, Andreff 0.15-0.19° at worst), and after this never worse than they.

The motions must turn about at least two non-parallel axes: turning about one axis only (a robot
that only yaws its wrist) leaves the translation along that axis, and the rotation about it,
undetermined (:func:`rotation_spread`).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np
from numpy.typing import NDArray
from scipy.spatial.transform import Rotation

from ..camera import import_cv2
from ..errors import CalibrationError
from ..geometry import invert_pose, pose_from_rotation_translation

Array = NDArray[np.float64]
HandEyeMethod = Literal["daniilidis", "tsai", "park", "horaud", "andreff"]
HAND_EYE_METHODS: tuple[HandEyeMethod, ...] = ("daniilidis", "tsai", "park", "horaud", "andreff")
#: Two motions (three poses) about non-parallel axes determine the hand-eye transform.
MIN_POSES = 3


@dataclass(frozen=True)
class HandEye:
    """A hand-eye calibration.

    Attributes
    ----------
    T_camera_in_tcp : (4, 4) the optical frame in the TCP frame [m]
    T_board_in_base : (4, 4) the board in the robot base frame [m] (the mean over the views)
    rotation_residual : (N,) [rad] angle between each view's estimate of the board's pose and the mean
    translation_residual : (N,) [m] distance between each view's estimate of the board's origin and the mean
    method : the OpenCV method used
    refined : whether it was refined by the reprojection error after it (:mod:`.refine`)
    """

    T_camera_in_tcp: Array
    T_board_in_base: Array
    rotation_residual: Array
    translation_residual: Array
    method: HandEyeMethod
    refined: bool = False


def calibrate_hand_eye(
    T_tcp_in_base: Array, T_board_in_camera: Array, *, method: HandEyeMethod = "daniilidis"
) -> HandEye:
    """Solve ``T_camera_in_tcp`` with ``cv2.calibrateHandEye``, and the board's pose in the base.

    Parameters
    ----------
    T_tcp_in_base : (N, 4, 4) TCP pose in the base frame [m] at each view, N >= 3
    T_board_in_camera : (N, 4, 4) board pose in the optical frame [m] in each view
    method : "daniilidis" (dual quaternions, the paper's), "tsai", "park", "horaud" or "andreff"
    """
    cv2 = import_cv2("hand-eye calibration")
    if method not in HAND_EYE_METHODS:
        msg = f"calibration: hand-eye method: expected one of {', '.join(HAND_EYE_METHODS)}, got {method!r}"
        raise CalibrationError(msg)
    if len(T_tcp_in_base) < MIN_POSES:
        msg = f"calibration: {len(T_tcp_in_base)} robot poses; the hand-eye needs at least {MIN_POSES}"
        raise CalibrationError(msg)
    X_park = _opencv_hand_eye(cv2, "park", T_tcp_in_base, T_board_in_camera)
    X = X_park @ _opencv_hand_eye(cv2, method, T_tcp_in_base @ X_park, T_board_in_camera)
    if not np.all(np.isfinite(X)):
        msg = f"calibration: OpenCV's {method} hand-eye gave no solution (are the robot poses all alike?)"
        raise CalibrationError(msg)
    boards = T_tcp_in_base @ X @ T_board_in_camera
    rotations = Rotation.from_matrix(boards[:, :3, :3])
    Z = pose_from_rotation_translation(rotations.mean().as_matrix(), boards[:, :3, 3].mean(axis=0))
    return hand_eye_with_residuals(X, Z, T_tcp_in_base, T_board_in_camera, method=method)


def hand_eye_with_residuals(
    X: Array, Z: Array, T_tcp_in_base: Array, T_board_in_camera: Array, *, method: HandEyeMethod,
    refined: bool = False,
) -> HandEye:  # fmt: skip
    """The :class:`HandEye` of ``X = T_camera_in_tcp`` and ``Z = T_board_in_base`` (4, 4) [m], with
    each view's board (``T_tcp_in_base[i] @ X @ T_board_in_camera[i]``, (N, 4, 4) [m]) against ``Z``."""
    deviation = invert_pose(Z) @ T_tcp_in_base @ X @ T_board_in_camera
    return HandEye(
        T_camera_in_tcp=X,
        T_board_in_base=Z,
        rotation_residual=Rotation.from_matrix(deviation[:, :3, :3]).magnitude(),
        translation_residual=np.linalg.norm(deviation[:, :3, 3], axis=1),
        method=method,
        refined=refined,
    )


def _opencv_hand_eye(cv2, method: HandEyeMethod, T_tcp_in_base: Array, T_board_in_camera: Array) -> Array:
    """``cv2.calibrateHandEye`` on (N, 4, 4) poses: (4, 4) camera in TCP [m] (NaN if it fails)."""
    tcp, board = T_tcp_in_base, T_board_in_camera
    flag = getattr(cv2, f"CALIB_HAND_EYE_{method.upper()}")
    R, t = cv2.calibrateHandEye(tcp[:, :3, :3], tcp[:, :3, 3], board[:, :3, :3], board[:, :3, 3], method=flag)
    return pose_from_rotation_translation(R, t.ravel())


def rotation_spread(T_tcp_in_base: Array) -> Array:
    """(3,) [rad] how far the TCP turns about each principal axis, largest first (RMS over poses).

    The rotations of the poses from their mean, as rotation vectors, are split into principal
    axes (SVD). Poses that all turn about one axis (parallel axes: the hand-eye's degeneracy)
    give a second value near 0.

    Parameters
    ----------
    T_tcp_in_base : (N, 4, 4) TCP poses in the base frame [m]
    """
    rotations = Rotation.from_matrix(T_tcp_in_base[:, :3, :3])
    vectors = (rotations.mean().inv() * rotations).as_rotvec()
    vectors -= vectors.mean(axis=0)
    return np.linalg.svd(vectors, compute_uv=False) / np.sqrt(len(vectors))
