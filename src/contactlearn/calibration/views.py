"""Sets of robot poses that show a board to a wrist camera, and their exact views (for tests,
benchmarks and the simulator)."""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.spatial.transform import Rotation

from ..camera import PinholeCamera, camera_looking_at, import_cv2
from ..geometry import invert_pose, transform_points
from .board import MIN_CORNERS, Board, Detection

Array = NDArray[np.float64]


def viewing_poses(
    board: Board,
    T_board_in_base: ArrayLike,
    T_camera_in_tcp: ArrayLike,
    *,
    n: int,
    distance: tuple[float, float] = (0.3, 0.45),
    max_tilt: float = np.radians(40.0),
    max_roll: float = np.radians(90.0),
    aim: float = 0.01,
    degenerate: bool = False,
    seed: int = 0,
) -> Array:
    """(n, 4, 4) TCP poses in the base frame [m] whose wrist camera looks at the board.

    The camera sits at ``distance`` [m] from the board's centre, its line of sight up to
    ``max_tilt`` [rad] from the board's normal, turned about it by up to ``max_roll`` [rad], aimed
    at a point up to ``aim`` [m] from the centre in the board's plane (further moves the board
    about the image, up to its edges). ``degenerate`` poses swing the camera about the board's x
    axis only, by up to ``max_tilt``: rotations about parallel axes, which leave the hand-eye
    undetermined (not about its normal, which would leave the intrinsics undetermined too: every
    view would see the board's plane alike).
    """
    rng = np.random.default_rng(seed)
    T_board = np.asarray(T_board_in_base, dtype=np.float64)
    centre = transform_points(T_board, board.corners.mean(axis=0))
    normal = -T_board[:3, 2]  # towards the side the board is seen from
    across = T_board[:3, 0]
    poses = []
    for _ in range(n):
        d = rng.uniform(*distance)
        tilt, azimuth = max_tilt * np.sqrt(rng.uniform()), rng.uniform(0.0, 2 * np.pi)
        roll = rng.uniform(-max_roll, max_roll)
        if degenerate:  # swung about the board's x axis only
            tilt, azimuth, roll = rng.uniform(-max_tilt, max_tilt), 0.0, 0.0
        away = Rotation.from_rotvec(azimuth * normal) * Rotation.from_rotvec(tilt * across)
        eye = centre + d * away.apply(normal)
        target = centre + (0.0 if degenerate else T_board[:3, :2] @ rng.uniform(-aim, aim, 2))
        up = (Rotation.from_rotvec((azimuth + roll) * normal)).apply(T_board[:3, 1])
        poses.append(camera_looking_at(eye, target, up=-up) @ invert_pose(T_camera_in_tcp))
    return np.array(poses)


def perturb_poses(poses: ArrayLike, *, position_std: float, rotation_std: float, seed: int = 0) -> Array:
    """(N, 4, 4) poses with Gaussian noise: ``position_std`` [m] per axis, ``rotation_std`` [rad]
    per axis of a small rotation in the pose's own frame (a robot's reported pose)."""
    rng = np.random.default_rng(seed)
    out = np.array(poses, dtype=np.float64)
    turns = Rotation.from_rotvec(rng.normal(0.0, rotation_std, (len(out), 3))).as_matrix()
    out[:, :3, :3] = out[:, :3, :3] @ turns
    out[:, :3, 3] += rng.normal(0.0, position_std, (len(out), 3))
    return out


def board_views(
    board: Board,
    camera: PinholeCamera,
    T_camera_in_base: ArrayLike,
    T_board_in_base: ArrayLike,
    *,
    pixel_noise: float = 0.0,
    seed: int = 0,
) -> list[Detection | None]:
    """The corners each camera pose sees, as a detector would report them.

    Parameters
    ----------
    T_camera_in_base : (N, 4, 4) optical frame in base [m]
    T_board_in_base : (4, 4) [m]
    pixel_noise : [px] standard deviation of Gaussian noise per pixel coordinate

    Returns
    -------
    Per pose, a Detection, or None when not enough of the board is in view (a checkerboard must
    be whole; a ChArUco board may be seen in part).
    """
    rng = np.random.default_rng(seed)
    views: list[Detection | None] = []
    for T in np.asarray(T_camera_in_base, dtype=np.float64):
        in_camera = transform_points(invert_pose(T) @ T_board_in_base, board.corners)
        pixels, depth = camera.project(in_camera)
        seen = camera.inside(pixels) & (depth > 0.0)
        if (board.kind == "checkerboard" and not seen.all()) or seen.sum() < MIN_CORNERS:
            views.append(None)
            continue
        noisy = pixels[seen] + rng.normal(0.0, pixel_noise, (int(seen.sum()), 2))
        views.append(Detection(noisy, np.flatnonzero(seen)))
    return views


def board_picture(
    board: Board,
    camera: PinholeCamera,
    T_board_in_camera: ArrayLike,
    *,
    pixels_per_square: int = 40,
    supersample: int = 4,
) -> NDArray[np.uint8]:
    """(H, W) uint8 picture of the board (white margin, grey background) through a pinhole camera
    without distortion: the board's image warped by the plane's homography, ``supersample`` x
    ``supersample`` subpixels averaged per pixel.

    Parameters
    ----------
    T_board_in_camera : (4, 4) board pose in the optical frame [m]
    """
    cv2 = import_cv2("drawing a board picture")
    px, s = pixels_per_square, supersample
    texture = board.image(px)
    first = 1 if board.kind == "checkerboard" else 0  # squares from the picture's edge to the origin
    to_board = np.array([[board.square / px, 0.0, -(first + 1) * board.square + 0.5 * board.square / px],
                         [0.0, board.square / px, -(first + 1) * board.square + 0.5 * board.square / px],
                         [0.0, 0.0, 1.0]])  # fmt: skip
    T = np.asarray(T_board_in_camera, dtype=np.float64)
    H = camera.matrix @ np.column_stack([T[:3, 0], T[:3, 1], T[:3, 3]]) @ to_board
    fine = np.array([[s, 0.0, (s - 1) / 2], [0.0, s, (s - 1) / 2], [0.0, 0.0, 1.0]]) @ H
    size = (camera.width * s, camera.height * s)
    warped = cv2.warpPerspective(texture, fine, size, flags=cv2.INTER_LINEAR, borderValue=128)
    return cv2.resize(warped, (camera.width, camera.height), interpolation=cv2.INTER_AREA)
