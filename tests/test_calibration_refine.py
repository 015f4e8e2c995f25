"""The joint refinement of a calibration against known truth: its derivatives against finite
differences, exact corners stay exact, noisy corners and robot poses come closer to the truth
than OpenCV's algebraic solution, and bad settings are one-line errors."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from contactlearn.errors import CalibrationError

cv2 = pytest.importorskip("cv2")

from test_calibration import (  # noqa: E402 (after the skip without OpenCV)
    CAMERA,
    CHARUCO,
    CHECKERBOARD,
    T_BOARD_IN_BASE,
    T_CAMERA_IN_TCP,
    _errors,
)

from contactlearn.calibration import (  # noqa: E402
    board_views,
    calibrate_camera,
    perturb_poses,
    refine_calibration,
    viewing_poses,
)
from contactlearn.calibration.refine import _Problem  # noqa: E402

#: The simulator's robot: 0.1 mm and 0.01 degrees per axis on the reported TCP poses.
TCP_NOISE = (1e-4, np.radians(0.01))


def _noisy_views(seed: int, *, n: int = 15, board=CHECKERBOARD, pixel_noise: float = 0.05, tcp=TCP_NOISE):
    poses = viewing_poses(board, T_BOARD_IN_BASE, T_CAMERA_IN_TCP, n=n, seed=seed)
    views = board_views(
        board, CAMERA, poses @ T_CAMERA_IN_TCP, T_BOARD_IN_BASE, pixel_noise=pixel_noise, seed=seed
    )
    reported = perturb_poses(poses, position_std=tcp[0], rotation_std=tcp[1], seed=seed + 100)
    return views, reported


@pytest.mark.parametrize(("board", "free"), [(CHECKERBOARD, 4), (CHARUCO, 8), (CHECKERBOARD, -1)],
                         ids=["plumb_bob", "charuco-rational", "poses-only"])  # fmt: skip
def test_the_jacobian_is_the_derivative_of_the_residuals(board, free):
    views, reported = _noisy_views(1, n=6, board=board)
    seen = np.array([v is not None for v in views])
    views, reported = [v for v in views if v is not None], reported[seen]
    with pytest.warns(UserWarning, match="only 6 usable views"):
        start = calibrate_camera(
            views, board, (640, 480), T_tcp_in_base=reported, bootstrap=0, refine=False
        ).camera
    camera = replace(start, distortion=np.full(8, 1e-3)) if free == 8 else start
    problem = _Problem(views, board, camera, reported, T_BOARD_IN_BASE, free, 0.05, TCP_NOISE)
    rng = np.random.default_rng(0)
    p = problem.start()
    p[:12] += rng.normal(0.0, 0.02, 12)  # away from the identity, where J_r is not I
    p[problem.n_global :] += rng.normal(0.0, 0.02, len(p) - problem.n_global)
    J = problem.jacobian(cv2, p)
    numeric = np.zeros_like(J)
    for k in range(len(p)):  # central differences, an independent reference
        step = np.zeros_like(p)
        step[k] = 1e-7 if k < 12 or k >= problem.n_global else 1e-6 * max(1.0, abs(p[k]))
        numeric[:, k] = (problem.residuals(cv2, p + step) - problem.residuals(cv2, p - step)) / (2 * step[k])
    scale = np.abs(numeric).max(axis=0)
    assert np.all(np.abs(J - numeric).max(axis=0) <= 1e-5 * scale + 1e-9)


def test_exact_corners_and_poses_stay_exact():
    poses = viewing_poses(CHECKERBOARD, T_BOARD_IN_BASE, T_CAMERA_IN_TCP, n=15, seed=4)
    views = board_views(CHECKERBOARD, CAMERA, poses @ T_CAMERA_IN_TCP, T_BOARD_IN_BASE)
    result = calibrate_camera(views, CHECKERBOARD, (640, 480), T_tcp_in_base=poses, bootstrap=0)
    refined = result.refinement
    assert refined is not None and refined.converged and result.hand_eye.refined
    before, after = _errors(refined.initial), _errors(result.camera)
    assert after[0] < 1e-4 and after[1] < 1e-3  # [deg], [mm]
    assert after[0] <= before[0] + 1e-5 and after[1] <= before[1] + 1e-4  # never worse
    camera = result.camera
    truth = [CAMERA.fx, CAMERA.fy, CAMERA.cx, CAMERA.cy]
    assert np.allclose([camera.fx, camera.fy, camera.cx, camera.cy], truth, atol=1e-3)
    assert np.allclose(result.hand_eye.T_board_in_base, T_BOARD_IN_BASE, atol=1e-6)
    assert refined.rms < 1e-3 and refined.rms <= refined.rms_initial + 1e-6
    assert np.all(refined.tcp_correction < [1e-6, 1e-7]) and not result.warnings


def test_noisy_corners_and_poses_come_closer_to_the_truth_than_the_algebraic_solution():
    """8 seeded sets of 15 views, 0.05 px of corner noise (a rendered corner's), the robot's noise:
    the refinement cuts the hand-eye's translation error and keeps its rotation's (measured:
    translation median 0.18 -> 0.10 mm, max 0.64 -> 0.21 mm; rotation max 0.049 -> 0.043 deg)."""
    before, after = [], []
    for seed in range(8):
        views, reported = _noisy_views(seed)
        result = calibrate_camera(views, CHECKERBOARD, (640, 480), T_tcp_in_base=reported, bootstrap=0)
        before.append(_errors(result.refinement.initial))
        after.append(_errors(result.camera))
        assert not result.warnings and result.refinement.converged
    before, after = np.array(before), np.array(after)
    assert np.median(after[:, 1]) < 0.7 * np.median(before[:, 1]) and after[:, 1].max() < 0.25  # [mm]
    assert after[:, 0].max() < 0.05 and np.median(after[:, 0]) <= np.median(before[:, 0]) + 0.005  # [deg]


def test_without_refinement_the_result_is_opencvs_where_the_refinement_starts():
    views, reported = _noisy_views(2)
    refined = calibrate_camera(views, CHECKERBOARD, (640, 480), T_tcp_in_base=reported, bootstrap=0)
    plain = calibrate_camera(
        views, CHECKERBOARD, (640, 480), T_tcp_in_base=reported, bootstrap=0, refine=False
    )
    assert plain.refinement is None and not plain.hand_eye.refined and "refinement" not in plain.to_dict()
    assert np.allclose(plain.camera.T_camera_in_tcp, refined.refinement.initial.T_camera_in_tcp)
    assert plain.camera.cx == refined.refinement.initial.cx
    report = refined.to_dict()["refinement"]
    assert report["rms_px"] < report["rms_px_before"] and report["converged"]
    assert report["tcp_noise"] == pytest.approx({"mm": 0.1, "deg": 0.01})
    assert all("refined_rms_px" in row for row in refined.to_dict()["images"] if row["used"])


def test_robot_poses_far_noisier_than_said_get_a_warning():
    views, reported = _noisy_views(3, tcp=(1e-3, np.radians(0.1)))  # 10 times the noise given
    with pytest.warns(UserWarning, match=r"more than 2 times the noise given \(0.1 mm, 0.01 degrees\)"):
        result = calibrate_camera(views, CHECKERBOARD, (640, 480), T_tcp_in_base=reported, bootstrap=0)
    assert len(result.warnings) == 1 and "--tcp-noise" in result.warnings[0]
    quiet = calibrate_camera(views, CHECKERBOARD, (640, 480), T_tcp_in_base=reported, bootstrap=0,
                             tcp_noise=(1e-3, np.radians(0.1)))  # fmt: skip
    assert not quiet.warnings


def test_refining_the_poses_alone_keeps_the_intrinsics():
    views, reported = _noisy_views(5)
    start = calibrate_camera(
        views, CHECKERBOARD, (640, 480), T_tcp_in_base=reported, bootstrap=0, refine=False
    )
    used = [v for v in views if v is not None]
    board, poses = start.hand_eye.T_board_in_base, reported[start.used]
    refined = refine_calibration(
        used, CHECKERBOARD, start.camera, poses, board, pixel_noise=0.05, intrinsics=False
    )
    assert (refined.camera.fx, refined.camera.cx) == (start.camera.fx, start.camera.cx)
    assert np.array_equal(refined.camera.distortion, start.camera.distortion) and not refined.intrinsics
    assert refined.rms < refined.rms_initial
    with pytest.raises(CalibrationError, match=r"^calibration: refinement: expected positive noises"):
        refine_calibration(used, CHECKERBOARD, start.camera, poses, board, pixel_noise=0.0)


@pytest.mark.parametrize("noise", [(0.0, 1e-4), (1e-4,), (1e-4, np.inf), "0.1,0.01", (-1e-4, 1e-4)])
def test_a_bad_tcp_noise_is_a_one_line_error(noise):
    views, reported = _noisy_views(0, n=5)
    with pytest.raises(CalibrationError, match=r"^calibration: TCP noise: expected two positive numbers"):
        calibrate_camera(views, CHECKERBOARD, (640, 480), T_tcp_in_base=reported, tcp_noise=noise)
