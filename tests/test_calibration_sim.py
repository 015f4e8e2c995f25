"""Calibration in the simulator: rendered views of the scene's board from a wrist camera carried
through a pose set, calibrated, against the scene's true intrinsics and hand-eye."""

from __future__ import annotations

import numpy as np
import pytest

from contactlearn.errors import CalibrationError

pytest.importorskip("mujoco")
pytest.importorskip("cv2")

from contactlearn.sim import CableSceneParams, RakeSceneParams, make_env  # noqa: E402
from contactlearn.sim.calibration import (  # noqa: E402
    BOARD,
    corners_seen,
    record_calibration_views,
    simulate_calibration,
)


def _rendering_or_skip(run):
    try:
        return run()
    except Exception as error:
        if "calibration" in str(error):
            raise
        pytest.skip(f"no offscreen rendering here: {error}")


@pytest.fixture(scope="module")
def cable_run():
    env = make_env("cable", CableSceneParams.sample(11), seed=11)
    return _rendering_or_skip(lambda: simulate_calibration(env, n_poses=20, seed=11, bootstrap=20))


def test_rendered_views_calibrate_to_the_scenes_truth(cable_run):
    errors, calibration = cable_run.errors, cable_run.calibration
    assert calibration.used.sum() >= 18 and errors["rms_px"] < 0.3
    assert errors["hand_eye_rotation_deg"] < 0.1 and errors["hand_eye_translation_mm"] < 1.0
    assert max(abs(errors[k]) for k in ("fx_px", "fy_px", "cx_px", "cy_px")) < 1.5
    assert errors["board_position_mm"] < 1.0 and not calibration.warnings
    u = calibration.uncertainty  # the bootstrap says how far off it may be, the right size
    assert np.all(u.translation * 1e3 < 1.5) and np.degrees(u.rotation).max() < 0.1


def test_corners_are_found_where_the_true_camera_projects_them(cable_run):
    views, calibration = cable_run.views, cable_run.calibration
    errors = [np.linalg.norm(found.pixels - corners_seen(views, i)[found.ids], axis=1)
              for i, found in enumerate(calibration.detections) if found is not None]  # fmt: skip
    errors = np.concatenate(errors)
    assert np.median(errors) < 0.1 and np.percentile(errors, 99) < 0.3


def test_the_degenerate_pose_set_is_refused_in_the_simulator():
    env = make_env("rake", RakeSceneParams.sample(3), seed=3)
    with pytest.raises(
        CalibrationError, match="rotations about parallel axes leave the hand-eye undetermined"
    ):
        _rendering_or_skip(lambda: simulate_calibration(env, n_poses=12, seed=3, degenerate=True))


def test_the_reported_poses_carry_the_robots_noise():
    env = make_env("cable")
    views = _rendering_or_skip(lambda: record_calibration_views(env, n_poses=3, seed=0))
    offsets = np.linalg.norm(views.T_tcp_reported[:, :3, 3] - views.T_tcp_in_base[:, :3, 3], axis=1)
    assert views.images.shape == (3, 480, 640, 3) and views.board == BOARD
    assert 0.0 < offsets.max() < 1e-3  # 0.1 mm per axis
