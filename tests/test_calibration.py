"""Camera calibration against known truth: corners projected through known cameras and robot
poses come back to the camera, distortion and hand-eye; bad inputs get one-line errors."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from contactlearn.camera import PinholeCamera, camera_looking_at
from contactlearn.errors import CalibrationError

cv2 = pytest.importorskip("cv2")

from contactlearn.calibration import (  # noqa: E402 (after the skip without OpenCV)
    Board,
    board_picture,
    board_views,
    calibrate_camera,
    obliquity,
    perturb_poses,
    rotation_spread,
    viewing_poses,
)
from contactlearn.geometry import invert_pose, pose_from_rotation_translation, transform_points  # noqa: E402

CHECKERBOARD = Board("checkerboard", 10, 7, 0.025)
CHARUCO = Board("charuco", 11, 8, 0.02, 0.015, dictionary="DICT_5X5_100")


def _pose(axes: str, degrees, translation) -> np.ndarray:
    return pose_from_rotation_translation(
        Rotation.from_euler(axes, degrees, degrees=True).as_matrix(), translation
    )


#: A wrist camera 5 cm off the flange, turned 91 degrees about the tool axis and tilted a little.
T_CAMERA_IN_TCP = _pose("xyz", [2.0, -3.0, 91.0], [0.05, -0.03, 0.04])
#: The board on the table, 0.5 m in front of the robot, face up (its z axis, into it, down).
T_BOARD_IN_BASE = _pose("xz", [180.0, 20.0], [0.5, 0.0, 0.0])
CAMERA = PinholeCamera(600.0, 602.0, 321.3, 238.7, 640, 480, distortion=[-0.1, 0.05, 0.001, -0.0005, 0.0])


def _errors(camera: PinholeCamera) -> tuple[float, float]:
    """Hand-eye rotation [deg] and translation [mm] errors against the truth."""
    X = camera.T_camera_in_tcp
    angle = Rotation.from_matrix(X[:3, :3] @ T_CAMERA_IN_TCP[:3, :3].T).magnitude()
    return float(np.degrees(angle)), float(np.linalg.norm(X[:3, 3] - T_CAMERA_IN_TCP[:3, 3]) * 1e3)


def _lens_difference(a: PinholeCamera, b: PinholeCamera) -> float:
    """[px] the largest difference of the two lenses' undistortion over the image."""
    u, v = np.meshgrid(np.linspace(0, 639, 17), np.linspace(0, 479, 13))
    pixels = np.stack([u, v], axis=-1)
    return float(np.abs(a.undistort(pixels) - b.undistort(pixels)).max())


def _views(board, *, n=20, seed=0, pixel_noise=0.0, degenerate=False):
    poses = viewing_poses(board, T_BOARD_IN_BASE, T_CAMERA_IN_TCP, n=n, seed=seed, degenerate=degenerate)
    views = board_views(
        board, CAMERA, poses @ T_CAMERA_IN_TCP, T_BOARD_IN_BASE, pixel_noise=pixel_noise, seed=seed
    )
    return poses, views


@pytest.mark.parametrize(
    ("board", "distortion", "k3"), [(CHECKERBOARD, "plumb_bob", 0.0), (CHARUCO, "plumb_bob_k3", 0.02)],
    ids=["checkerboard", "charuco-k3"],
)  # fmt: skip
def test_exact_corners_give_back_the_camera_and_the_hand_eye(board, distortion, k3):
    truth = replace(CAMERA, distortion=np.append(CAMERA.distortion[:4], k3))
    poses = viewing_poses(board, T_BOARD_IN_BASE, T_CAMERA_IN_TCP, n=20, seed=0)
    views = board_views(board, truth, poses @ T_CAMERA_IN_TCP, T_BOARD_IN_BASE)
    result = calibrate_camera(
        views, board, (640, 480), T_tcp_in_base=poses, distortion=distortion, bootstrap=0
    )
    camera = result.camera
    assert result.intrinsics.rms < 1e-3 and result.used.sum() >= 18
    intrinsics = [camera.fx, camera.fy, camera.cx, camera.cy]
    assert np.allclose(intrinsics, [CAMERA.fx, CAMERA.fy, CAMERA.cx, CAMERA.cy], atol=1e-3)
    assert _lens_difference(camera, truth) < 1e-2  # k3 is the loosest: 1e-2 px at the image's corners
    rotation, translation = _errors(camera)
    assert rotation < 1e-4 and translation < 1e-3
    assert np.allclose(result.hand_eye.T_board_in_base, T_BOARD_IN_BASE, atol=1e-6)
    assert result.hand_eye.translation_residual.max() < 1e-6 and not result.warnings


def test_noisy_corners_and_robot_poses_stay_within_tolerance_and_the_bootstrap_covers_the_error():
    poses, views = _views(CHECKERBOARD, pixel_noise=0.1, seed=3)
    reported = perturb_poses(
        poses, position_std=1e-4, rotation_std=np.radians(0.01), seed=3
    )  # 0.1 mm, 0.01 deg
    result = calibrate_camera(views, CHECKERBOARD, (640, 480), T_tcp_in_base=reported, bootstrap=30)
    assert 0.12 < result.intrinsics.rms < 0.16  # 0.1 px per coordinate: sqrt(2) x 0.1 px
    rotation, translation = _errors(result.camera)
    assert rotation < 0.1 and translation < 1.0  # the targets, on 20 views
    assert abs(result.camera.fx - CAMERA.fx) < 1.0 and abs(result.camera.cx - CAMERA.cx) < 1.0
    u = result.uncertainty
    assert u.n_samples == 30 and 0.0 < u.intrinsics["fx"] < 1.0
    error = Rotation.from_matrix(
        result.camera.T_camera_in_tcp[:3, :3] @ T_CAMERA_IN_TCP[:3, :3].T
    ).as_rotvec()
    assert np.all(np.abs(error) < 5 * u.rotation)
    assert np.all(np.abs(result.camera.T_camera_in_tcp[:3, 3] - T_CAMERA_IN_TCP[:3, 3]) < 5 * u.translation)


def test_intrinsics_alone_without_robot_poses():
    _, views = _views(CHARUCO, pixel_noise=0.05, seed=1)
    result = calibrate_camera(views, CHARUCO, (640, 480), distortion="rational_polynomial", bootstrap=0)
    assert result.hand_eye is None and result.camera.T_camera_in_tcp is None
    assert len(result.camera.distortion) == 8 and result.intrinsics.rms < 0.1
    assert _lens_difference(result.camera, CAMERA) < 1.0  # another lens model: alike but at the bare corners


@pytest.mark.parametrize("pixel_noise", [0.0, 0.1])
def test_rotations_about_parallel_axes_are_refused_and_said_why(pixel_noise):
    poses, views = _views(CHECKERBOARD, degenerate=True, pixel_noise=pixel_noise)
    assert np.degrees(rotation_spread(poses)[1]) < 1e-6
    with pytest.raises(
        CalibrationError, match="rotations about parallel axes leave the hand-eye undetermined"
    ):
        calibrate_camera(views, CHECKERBOARD, (640, 480), T_tcp_in_base=poses, bootstrap=0)


def test_poses_that_turn_little_about_a_second_axis_get_a_warning():
    degenerate = viewing_poses(CHECKERBOARD, T_BOARD_IN_BASE, T_CAMERA_IN_TCP, n=20, degenerate=True)
    poses = perturb_poses(degenerate, position_std=0.0, rotation_std=np.radians(2.0))  # 2 deg: below 5
    views = board_views(CHECKERBOARD, CAMERA, poses @ T_CAMERA_IN_TCP, T_BOARD_IN_BASE, pixel_noise=0.1)
    spread = np.degrees(rotation_spread(poses))
    assert spread[0] > 15.0 and 1.0 < spread[1] < 5.0
    with pytest.warns(UserWarning, match=r"turn the wrist about a second axis \(> 5 degrees\)"):
        result = calibrate_camera(views, CHECKERBOARD, (640, 480), T_tcp_in_base=poses, bootstrap=0)
    assert len(result.warnings) == 1 and "parallel axes" in result.warnings[0]
    good_poses, good_views = _views(CHECKERBOARD, pixel_noise=0.1)
    good = calibrate_camera(good_views, CHECKERBOARD, (640, 480), T_tcp_in_base=good_poses, bootstrap=0)
    assert not good.warnings and np.degrees(good.rotation_spread[1]) > 10.0


def test_rotation_spread_of_turns_about_two_axes():
    poses = np.array([_pose(axis, degrees, [0.1, 0.0, 0.0]) for axis, degrees in
                      [("x", 30.0), ("x", -30.0), ("y", 10.0), ("y", -10.0)]])  # fmt: skip
    assert np.allclose(np.degrees(rotation_spread(poses)), [30 / np.sqrt(2), 10 / np.sqrt(2), 0.0], atol=1e-9)


def test_obliquity_is_the_angle_between_the_line_of_sight_and_the_normal():
    tilted = _pose("y", 50.0, [0.0, 0.0, 0.5])
    tilted[:3, 3] -= tilted[:3, :3] @ CHECKERBOARD.corners.mean(axis=0)  # its centre on the optical axis
    assert np.isclose(np.degrees(obliquity(tilted[None], CHECKERBOARD)[0]), 50.0)


def test_views_seen_too_obliquely_and_views_without_the_board_are_rejected_by_name():
    poses, views = _views(CHECKERBOARD, n=12, seed=2)
    centre = transform_points(T_BOARD_IN_BASE, CHECKERBOARD.corners.mean(axis=0))
    eye = centre + 0.5 * np.array([np.sin(np.radians(70.0)), 0.0, np.cos(np.radians(70.0))])  # 70 deg
    steep = (camera_looking_at(eye, centre, up=[0.0, 1.0, 0.0]) @ invert_pose(T_CAMERA_IN_TCP))[None]
    views += board_views(CHECKERBOARD, CAMERA, steep @ T_CAMERA_IN_TCP, T_BOARD_IN_BASE) + [None]
    poses = np.concatenate([poses, steep, np.eye(4)[None]])
    names = [f"view{i}.png" for i in range(len(views))]
    seen = sum(view is not None for view in views[:12])
    assert seen >= 10 and views[12] is not None
    result = calibrate_camera(views, CHECKERBOARD, (640, 480), T_tcp_in_base=poses, names=names, bootstrap=0)
    assert {
        "view12.png": "board seen 70 degrees obliquely (at most 60)",
        "view13.png": "board not found",
    }.items() <= result.rejected.items()
    assert (
        len(result.rejected) == 14 - seen
        and result.used.sum() == seen
        and np.isnan(result.view_rms[12:]).all()
    )
    assert np.isclose(np.degrees(result.obliquity[12]), 70.0, atol=0.1) and np.isnan(result.obliquity[13])


def test_detection_in_pictures_finds_the_corners_where_the_camera_projects_them():
    pinhole = PinholeCamera(600.0, 602.0, 321.3, 238.7, 640, 480)
    for board in (CHECKERBOARD, CHARUCO):
        for angles in ([15.0, -10.0, 5.0], [-20.0, 25.0, 185.0]):  # the second upside down
            T = _pose("xyz", angles, [0.0, 0.0, 0.0])
            T[:3, 3] = [0.01, -0.02, 0.45] - T[:3, :3] @ board.corners.mean(axis=0)
            found = board.detect(board_picture(board, pinhole, T))
            truth, _ = pinhole.project(transform_points(T, board.corners[found.ids]))
            error = np.linalg.norm(found.pixels - truth, axis=1)  # corners numbered alike both ways up
            assert len(found.ids) >= 0.9 * len(board.corners) and np.median(error) < 0.15


def test_a_checkerboard_alike_both_ways_up_is_refused_for_the_hand_eye():
    board = Board("checkerboard", 9, 7, 0.025)
    assert board.symmetric and not CHECKERBOARD.symmetric
    poses, views = _views(board, n=5)
    with pytest.raises(CalibrationError, match="looks the same turned by 180 degrees"):
        calibrate_camera(views, board, (640, 480), T_tcp_in_base=poses)


@pytest.mark.parametrize(
    ("change", "match"),
    [
        ({"poses": 4}, r"^calibration: 5 images but 4 TCP poses; expected one \(4, 4\) pose per image$"),
        (
            {"found": 0},
            r"^calibration: no checkerboard of 10x7 squares of 25 mm found in any of the 5 images",
        ),
        ({"found": 2}, r"^calibration: the board is found in only 2 of the 5 images; expected at least 3$"),
    ],
)
def test_bad_inputs_are_one_line_errors(change, match):
    poses, views = _views(CHECKERBOARD, n=5)
    views = [v if i < change.get("found", 5) else None for i, v in enumerate(views)]
    with pytest.raises(CalibrationError, match=match):
        calibrate_camera(views, CHECKERBOARD, (640, 480), T_tcp_in_base=poses[: change.get("poses", 5)])


@pytest.mark.parametrize(
    ("spec", "match"),
    [
        (("checkerboard", 3, 7, 0.025), "expected at least 4 x 4 squares, got 3 x 7"),
        (("checkerboard", 10, 7, -0.025), "expected a positive square size"),
        (("charuco", 10, 7, 0.025), "expected a ChArUco marker"),
        (("charuco", 10, 7, 0.025, 0.03), "expected a ChArUco marker"),
        (("hexagons", 10, 7, 0.025), "expected kind 'checkerboard' or 'charuco'"),
    ],
)
def test_wrong_board_specs_are_one_line_errors(spec, match):
    with pytest.raises(CalibrationError, match=match):
        Board(*spec)


def test_a_charuco_board_needs_a_known_dictionary_with_enough_markers():
    picture = np.full((480, 640), 255, np.uint8)
    with pytest.raises(CalibrationError, match="unknown ArUco dictionary 'DICT_7X7'"):
        Board("charuco", 10, 7, 0.025, 0.018, dictionary="DICT_7X7").detect(picture)
    with pytest.raises(
        CalibrationError, match="DICT_4X4_50 has 50 markers, a board of 12x9 squares needs 54"
    ):
        Board("charuco", 12, 9, 0.025, 0.018, dictionary="DICT_4X4_50").detect(picture)
