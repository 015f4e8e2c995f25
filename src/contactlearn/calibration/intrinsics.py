"""Intrinsics and lens distortion from views of a board, with OpenCV's ``calibrateCamera``."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Literal

import numpy as np
from numpy.typing import NDArray

from ..camera import PinholeCamera, import_cv2
from ..errors import CalibrationError
from ..geometry import pose_from_rotation_translation
from .board import Board, Detection

Array = NDArray[np.float64]
DistortionModel = Literal["plumb_bob", "plumb_bob_k3", "rational_polynomial", "none"]
DISTORTION_MODELS: tuple[DistortionModel, ...] = ("plumb_bob", "plumb_bob_k3", "rational_polynomial", "none")

#: Zhang's method needs 3 views of a planar board for the 4 intrinsics with distortion.
MIN_VIEWS = 3
#: The names of OpenCV's standard deviations of the intrinsics, in its order.
_STD_NAMES = ("fx", "fy", "cx", "cy", "k1", "k2", "p1", "p2", "k3", "k4", "k5", "k6")
_COEFFICIENTS = {"plumb_bob": 5, "plumb_bob_k3": 5, "rational_polynomial": 8, "none": 0}


@dataclass(frozen=True)
class Intrinsics:
    """What ``calibrateCamera`` found.

    Attributes
    ----------
    camera : PinholeCamera
        fx, fy, cx, cy [px], the image size and the distortion (None for the model "none").
    rms : float [px]
        Reprojection error over all corners of all views (root mean square).
    view_rms : (N,) [px]
        Reprojection error per view.
    T_board_in_camera : (N, 4, 4)
        The board's pose in the optical frame of each view [m].
    std : dict[str, float]
        OpenCV's standard deviations of the estimated intrinsics [px] and distortion coefficients.
    """

    camera: PinholeCamera
    rms: float
    view_rms: Array
    T_board_in_camera: Array
    std: dict[str, float]


def calibrate_intrinsics(
    detections: Sequence[Detection],
    board: Board,
    image_size: tuple[int, int],
    *,
    distortion: DistortionModel = "plumb_bob",
) -> Intrinsics:
    """Intrinsics, distortion and the board's pose per view, by ``cv2.calibrateCameraExtended``.

    Parameters
    ----------
    detections : the board's corners in each of N >= 3 views
    board : the board they show
    image_size : (width, height) [px]
    distortion : the lens model, as OpenCV's coefficients:
        "plumb_bob": k1, k2, p1, p2 (k3 held at 0: ROS camera_calibration's default; a free k3 is
        poorly held by views that leave the image's corners bare, and runs wild there),
        "plumb_bob_k3": k1, k2, p1, p2, k3 (OpenCV's default), "rational_polynomial": 8
        coefficients (wide-angle lenses), or "none".
    """
    cv2 = import_cv2("camera calibration")
    if len(detections) < MIN_VIEWS:
        msg = f"calibration: {len(detections)} views of the board; expected at least {MIN_VIEWS}"
        raise CalibrationError(msg)
    if distortion not in DISTORTION_MODELS:
        msg = f"calibration: distortion: expected one of {', '.join(DISTORTION_MODELS)}, got {distortion!r}"
        raise CalibrationError(msg)
    corners = board.corners.astype(np.float32)
    objects = [corners[d.ids] for d in detections]
    pixels = [d.pixels.astype(np.float32) for d in detections]
    no_lens = cv2.CALIB_FIX_K1 | cv2.CALIB_FIX_K2 | cv2.CALIB_FIX_K3 | cv2.CALIB_ZERO_TANGENT_DIST
    flags = {
        "plumb_bob": cv2.CALIB_FIX_K3,
        "plumb_bob_k3": 0,
        "rational_polynomial": cv2.CALIB_RATIONAL_MODEL,
    }
    flag = flags.get(distortion, no_lens)
    criteria = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 100, 1e-12)
    try:
        rms, K, D, rvecs, tvecs, std, _, view_rms = cv2.calibrateCameraExtended(
            objects, pixels, image_size, None, None, flags=flag, criteria=criteria
        )
    except cv2.error as error:
        msg = f"calibration: OpenCV's calibrateCamera failed ({str(error).strip().splitlines()[-1]})"
        raise CalibrationError(msg) from None
    n = _COEFFICIENTS[distortion]
    camera = PinholeCamera(float(K[0, 0]), float(K[1, 1]), float(K[0, 2]), float(K[1, 2]), int(image_size[0]),
                           int(image_size[1]), distortion=D.ravel()[:n] if n else None)  # fmt: skip
    rotations = np.array([cv2.Rodrigues(r)[0] for r in rvecs])
    T = pose_from_rotation_translation(rotations, np.reshape(tvecs, (-1, 3)))
    stds = dict(zip(_STD_NAMES[: 4 + n], std.ravel()[: 4 + n].tolist(), strict=True))
    return Intrinsics(camera, float(rms), np.asarray(view_rms, dtype=np.float64).ravel(), T, stds)


def obliquity(T_board_in_camera: Array, board: Board) -> Array:
    """(N,) [rad] angle between the board's normal and the line of sight to its centre.

    Parameters
    ----------
    T_board_in_camera : (N, 4, 4) board pose in the optical frame [m]
    """
    centre = T_board_in_camera[:, :3, :3] @ board.corners.mean(axis=0) + T_board_in_camera[:, :3, 3]
    sight = centre / np.linalg.norm(centre, axis=1, keepdims=True)
    cosine = np.abs(np.einsum("ni,ni->n", sight, T_board_in_camera[:, :3, 2]))
    return np.arccos(np.clip(cosine, 0.0, 1.0))
