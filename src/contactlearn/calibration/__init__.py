"""Camera calibration: intrinsics and lens distortion from views of a board, and a wrist
camera's hand-eye transform ``T_camera_in_tcp`` from the robot's TCP poses, with OpenCV (the
``[vision]`` extra; imported when a function runs, not with this package).

- :mod:`.board`: :class:`Board` (checkerboard, ChArUco) and its :meth:`~Board.detect`;
- :mod:`.intrinsics`: :func:`calibrate_intrinsics` (``cv2.calibrateCameraExtended``);
- :mod:`.hand_eye`: :func:`calibrate_hand_eye` (``cv2.calibrateHandEye``), :func:`rotation_spread`;
- :mod:`.refine`: :func:`refine_calibration`, the joint maximum-likelihood refinement of the
  intrinsics, distortion, hand-eye and board pose after OpenCV's solution;
- :mod:`.calibrate`: :func:`find_boards` in images, :func:`calibrate_camera` from them, with
  checks and a bootstrap;
- :mod:`.views`: pose sets that show a board to a wrist camera, and their exact views.
"""

from __future__ import annotations

from .board import Board, Detection
from .calibrate import Calibration, Uncertainty, calibrate_camera, find_boards
from .hand_eye import HAND_EYE_METHODS, HandEye, calibrate_hand_eye, rotation_spread
from .intrinsics import DISTORTION_MODELS, Intrinsics, calibrate_intrinsics, obliquity
from .refine import TCP_NOISE, Refinement, refine_calibration
from .views import board_picture, board_views, perturb_poses, viewing_poses

__all__ = [
    "DISTORTION_MODELS",
    "HAND_EYE_METHODS",
    "TCP_NOISE",
    "Board",
    "Calibration",
    "Detection",
    "HandEye",
    "Intrinsics",
    "Refinement",
    "Uncertainty",
    "board_picture",
    "board_views",
    "calibrate_camera",
    "calibrate_hand_eye",
    "calibrate_intrinsics",
    "find_boards",
    "obliquity",
    "perturb_poses",
    "refine_calibration",
    "rotation_spread",
    "viewing_poses",
]
