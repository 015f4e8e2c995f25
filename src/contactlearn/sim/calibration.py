"""Camera calibration in the simulator: a checkerboard on the scene's work surface, the robot
carrying the wrist camera through a set of poses, rendered images, and the calibration compared
with the scene's true intrinsics and hand-eye.

The wrist camera is placed by the robot's TCP pose and its true ``T_camera_in_tcp``; the robot
reports its TCP poses with noise (0.1 mm, 0.01° per axis by default, a good arm's repeatability),
and the calibration sees only those and the images. As in the demonstrations (the object is
held by the demonstrator there), the camera's carrier is the robot's reported pose, not the
scene's flange body, which stays where the task left it and may be seen in the images.

Examples
--------
>>> from contactlearn.sim import make_env
>>> from contactlearn.sim.calibration import simulate_calibration
>>> run = simulate_calibration(make_env("cable"), n_poses=20, seed=0)    # doctest: +SKIP
>>> run.errors["hand_eye_rotation_deg"], run.errors["hand_eye_translation_mm"]  # doctest: +SKIP
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
from numpy.typing import NDArray
from scipy.spatial.transform import Rotation

from ..calibration import (
    TCP_NOISE,
    Board,
    Calibration,
    calibrate_camera,
    find_boards,
    perturb_poses,
    viewing_poses,
)
from ..camera import PinholeCamera
from ..errors import CalibrationError
from ..geometry import invert_pose, pose_from_rotation_translation, transform_points
from .render import RGBDRenderer
from .robot import CableEnv, SimEnv
from .scenes import NO_COLLISION, _fmt, _pose_attrs
from .wrist_camera import WRIST_CAMERA

Array = NDArray[np.float64]

#: The board: 10 x 7 squares of 25 mm (one even, one odd count: its ends are told apart).
BOARD = Board("checkerboard", 10, 7, 0.025)
#: What the robot's reported TCP poses are off by: [m] per axis, [rad] per axis.
POSITION_NOISE = 1e-4
ROTATION_NOISE = np.radians(0.01)
#: The camera's distance from the board [m], and how far from its centre it aims [m]: the board
#: fills a third to a half of the image, and is seen in all parts of it.
DISTANCE = (0.35, 0.6)
AIM = 0.06
#: The largest tilt of the line of sight from the board's normal [rad]: tilted views pin the
#: focal length down, and with it the depth of every view (the hand-eye's translation).
MAX_TILT = np.radians(50.0)
#: The board's thickness [m]: its face lies this far above the work surface.
THICKNESS = 0.002


@dataclass(frozen=True)
class CalibrationViews:
    """What the robot recorded for a calibration.

    Attributes
    ----------
    images : (N, H, W, 3) uint8 rendered colour images
    T_tcp_in_base : (N, 4, 4) the true TCP poses [m] the camera was carried to
    T_tcp_reported : (N, 4, 4) the TCP poses the robot reported (with its noise) [m]
    T_board_in_base : (4, 4) [m]
    board : Board
    camera : PinholeCamera, the true intrinsics and ``T_camera_in_tcp``
    """

    images: NDArray[np.uint8]
    T_tcp_in_base: Array
    T_tcp_reported: Array
    T_board_in_base: Array
    board: Board
    camera: PinholeCamera


@dataclass(frozen=True)
class SimCalibration:
    """A calibration run in the simulator and how far it is from the truth.

    Attributes
    ----------
    views : CalibrationViews
    calibration : Calibration
    errors : dict[str, float]
        ``rms_px`` (reprojection), ``fx_px``, ``fy_px``, ``cx_px``, ``cy_px`` (calibrated minus
        true), ``lens_px`` (largest difference of the undistorted pixels over the image, the
        scene's lens having none), ``hand_eye_rotation_deg``, ``hand_eye_translation_mm``,
        ``centre_ray_deg`` (the angle between the calibrated and the true ray through the image's
        true centre, in the TCP frame: the principal point's and the hand-eye rotation's errors
        together), and
        ``board_position_mm`` (the board's origin in the base frame); with a refinement, the
        same of its start prefixed ``algebraic_``, and ``refined_rms_px``.
    """

    views: CalibrationViews
    calibration: Calibration
    errors: dict[str, float]


def board_pose(env: SimEnv, board: Board = BOARD) -> Array:
    """(4, 4) [m] where the board lies in a scene, face up on the work surface, clear of what the
    task holds: on the cable's bench in front of and beside the pivots, on the rake's table
    beside the rake."""
    p = env.params
    if isinstance(env, CableEnv):
        centre = (np.asarray(p.pivot0) + np.asarray(p.pivot1)) / 2 + [0.15, -0.3, 0.0]
        surface = pose_from_rotation_translation(np.eye(3), [centre[0], centre[1], p.bench_z])
    else:  # turned a quarter, its short side across the table, beside the rake's handle
        quarter = Rotation.from_euler("z", 90.0, degrees=True).as_matrix()
        surface = p.T_table_in_base @ pose_from_rotation_translation(quarter, [0.18, -0.25, 0.0])
    face_up = pose_from_rotation_translation(np.diag([1.0, -1.0, -1.0]), [0.0, 0.0, THICKNESS])
    T = surface @ face_up  # board z (into the board) down the surface's normal
    T[:3, 3] -= T[:3, :3] @ (board.corners.mean(axis=0) * [1.0, 1.0, 0.0])  # centred there
    return T


def board_xml(board: Board, T_board_in_base: Array) -> str:
    """MJCF of a checkerboard for the world body: one box per square and a one-square white margin,
    ``THICKNESS`` thick behind its face (board z from 0 to ``THICKNESS``); no collision."""
    s = board.square
    geoms = []
    for j in range(-1, board.rows + 1):
        for i in range(-1, board.columns + 1):
            on_board = 0 <= i < board.columns and 0 <= j < board.rows
            black = on_board and (i + j) % 2 == 1  # the first square is white, as Board.image
            centre = [(i - 0.5) * s, (j - 0.5) * s, THICKNESS / 2]  # origin: the first inner corner
            T = T_board_in_base @ pose_from_rotation_translation(np.eye(3), centre)
            rgba = "0.03 0.03 0.03 1" if black else "0.92 0.92 0.92 1"
            geoms.append(f'<geom type="box" size="{_fmt([s / 2, s / 2, THICKNESS / 2])}" {_pose_attrs(T)} '
                         f'rgba="{rgba}" {NO_COLLISION}/>')  # fmt: skip
    return "".join(geoms)


def record_calibration_views(
    env: SimEnv,
    *,
    board: Board = BOARD,
    camera: PinholeCamera = WRIST_CAMERA,
    n_poses: int = 20,
    position_noise: float = POSITION_NOISE,
    rotation_noise: float = ROTATION_NOISE,
    degenerate: bool = False,
    seed: int = 0,
) -> CalibrationViews:
    """Carry the wrist camera through ``n_poses`` poses that see the board and render each.

    The poses are drawn by :func:`~..calibration.viewing_poses`; those that would not see the
    whole board (with a square's width of room) are passed over, as an operator would.

    Parameters
    ----------
    env : the scene (its current state is what the camera sees around the board)
    camera : the true intrinsics and ``T_camera_in_tcp``
    position_noise, rotation_noise : [m], [rad] per axis, on the reported TCP poses
    degenerate : poses turned about parallel axes only (see :func:`~..calibration.viewing_poses`)
    seed : draws the poses and the noise
    """
    if board.kind != "checkerboard":
        msg = f"simulation: the scene draws a checkerboard, not a {board}"
        raise CalibrationError(msg)
    T_board = board_pose(env, board)
    candidates = viewing_poses(board, T_board, camera.T_camera_in_tcp, n=4 * n_poses, distance=DISTANCE,
                               max_tilt=MAX_TILT, aim=AIM, degenerate=degenerate, seed=seed)  # fmt: skip
    poses = candidates[_board_in_view(board, camera, candidates, T_board)][:n_poses]
    reported = perturb_poses(poses, position_std=position_noise, rotation_std=rotation_noise, seed=seed + 1)
    with RGBDRenderer(env, extra_world=board_xml(board, T_board), max_width=camera.width,
                      max_height=camera.height) as renderer:  # fmt: skip
        images = np.array([renderer.render(camera, T_tcp_in_base=T).rgb for T in poses])
    return CalibrationViews(images, poses, reported, T_board, board, camera)


def _board_in_view(board: Board, camera: PinholeCamera, T_tcp_in_base: Array, T_board_in_base: Array):
    """(N,) whether the camera sees all the board's corners at least a square's width inside the
    image, as an operator frames each view."""
    T = invert_pose(T_tcp_in_base @ camera.T_camera_in_tcp) @ T_board_in_base
    pixels, _ = camera.project(transform_points(T[:, None], board.corners))
    margin = camera.fx * board.square / np.linalg.norm(T[:, :3, 3], axis=1)
    inside = (pixels >= margin[:, None, None]) & (
        pixels <= np.array([camera.width, camera.height]) - 1 - margin[:, None, None]
    )
    return inside.all(axis=(1, 2))


def simulate_calibration(
    env: SimEnv, *, bootstrap: int = 0, refine: bool = True, tcp_noise: tuple[float, float] = TCP_NOISE,
    **options,
) -> SimCalibration:  # fmt: skip
    """Record calibration views in ``env`` (``options``: see :func:`record_calibration_views`),
    calibrate from the images and the reported poses (``refine``, ``tcp_noise``: the noise the
    calibration is told, see :func:`~..calibration.calibrate_camera`), and compare with the truth."""
    views = record_calibration_views(env, **options)
    detections, size = find_boards(list(views.images), views.board)
    calibration = calibrate_camera(detections, views.board, size, T_tcp_in_base=views.T_tcp_reported,
                                   refine=refine, tcp_noise=tcp_noise, bootstrap=bootstrap)  # fmt: skip
    return SimCalibration(views, calibration, calibration_errors(calibration, views))


def calibrated_camera(env: SimEnv, camera: PinholeCamera, *, n_poses: int = 20, seed: int = 0):
    """The camera as the robot knows it after calibrating it in ``env``: ``camera`` (the truth,
    which renders the images) with its intrinsics, distortion and ``T_camera_in_tcp`` replaced by
    the calibrated ones. Returns (that camera, the :class:`SimCalibration`)."""
    run = simulate_calibration(env, camera=camera, n_poses=n_poses, seed=seed)
    found = run.calibration.camera
    fields = ("fx", "fy", "cx", "cy", "distortion", "T_camera_in_tcp")
    believed = replace(camera, **{name: getattr(found, name) for name in fields})
    return believed, run


def calibration_errors(calibration: Calibration, views: CalibrationViews) -> dict[str, float]:
    """How far a calibration is from the scene's truth (see :class:`SimCalibration`); with a
    refinement, also where it started (OpenCV's intrinsics, the algebraic hand-eye), prefixed
    ``algebraic_``, and the refined reprojection error ``refined_rms_px``."""
    errors = {"rms_px": calibration.intrinsics.rms}
    board = None if calibration.hand_eye is None else calibration.hand_eye.T_board_in_base
    errors |= _camera_errors(calibration.camera, board, views)
    refined = calibration.refinement
    if refined is not None:
        initial = _camera_errors(refined.initial, refined.T_board_in_base_initial, views)
        errors |= {f"algebraic_{key}": value for key, value in initial.items()}
        errors["refined_rms_px"] = refined.rms
    return {key: float(value) for key, value in errors.items()}


def _camera_errors(found: PinholeCamera, T_board_in_base: Array | None, views: CalibrationViews):
    truth = views.camera
    u, v = np.meshgrid(np.linspace(0, truth.width - 1, 17), np.linspace(0, truth.height - 1, 13))
    pixels = np.stack([u, v], axis=-1)
    errors = {
        **{f"{k}_px": getattr(found, k) - getattr(truth, k) for k in ("fx", "fy", "cx", "cy")},
        "lens_px": float(np.abs(found.undistort(pixels) - truth.undistort(pixels)).max()),
    }
    if T_board_in_base is not None:
        X, X_true = found.T_camera_in_tcp, truth.T_camera_in_tcp
        turn = Rotation.from_matrix(X[:3, :3] @ X_true[:3, :3].T).magnitude()
        errors["hand_eye_rotation_deg"] = float(np.degrees(turn))
        errors["hand_eye_translation_mm"] = float(np.linalg.norm(X[:3, 3] - X_true[:3, 3]) * 1e3)
        centre = np.array([[truth.cx, truth.cy]])  # the true optical axis
        rays = [T[:3, :3] @ _rays(camera, centre) for T, camera in ((X, found), (X_true, truth))]
        cosine = np.clip(np.sum(rays[0] * rays[1]), -1.0, 1.0)
        errors["centre_ray_deg"] = float(np.degrees(np.arccos(cosine)))
        board = T_board_in_base[:3, 3] - views.T_board_in_base[:3, 3]
        errors["board_position_mm"] = float(np.linalg.norm(board) * 1e3)
    return errors


def _rays(camera: PinholeCamera, pixels: Array) -> Array:
    """(3, M) unit rays in the optical frame through (..., 2) [px] pixels."""
    points = camera.lift(pixels, np.ones(pixels.shape[:-1])).reshape(-1, 3).T  # it undistorts them
    return points / np.linalg.norm(points, axis=0)


def corners_seen(views: CalibrationViews, i: int) -> Array:
    """(M, 2) [px] where the true camera sees the board's corners in view ``i`` (the truth that
    detection is measured against)."""
    T = invert_pose(views.T_tcp_in_base[i] @ views.camera.T_camera_in_tcp) @ views.T_board_in_base
    return views.camera.project(transform_points(T, views.board.corners))[0]
