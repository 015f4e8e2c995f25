"""``demo --camera rgbd --calibrate`` end to end, small: the wrist camera calibrated from rendered
board views, 160 x 120 images, 40 views, a short training and the quick closed loop (the
full-size numbers are benchmarks/bench_vision.py's)."""

from __future__ import annotations

import json

import numpy as np
import pytest

pytest.importorskip("mujoco")
pytest.importorskip("torch")
pytest.importorskip("cv2")

from contactlearn.camera import PinholeCamera  # noqa: E402
from contactlearn.sim.demo_run import run_demo  # noqa: E402
from contactlearn.sim.results import metrics_document  # noqa: E402
from contactlearn.sim.rgbd_observer import RGBDSettings, rgbd_observer  # noqa: E402
from contactlearn.vision.train import TrainSettings  # noqa: E402


@pytest.mark.slow
def test_a_small_rgbd_demo_calibrates_detects_lifts_learns_and_runs(tmp_path):
    # At half the resolution a marker is 2-3 px in radius: its depth is read at the detection's
    # pixel alone (depth_radius 0) so that the window stays on it.
    settings = RGBDSettings(width=160, height=120, views=40, depth_radius=0, calibrate=True,
                            train=TrainSettings(steps=250, crop=48, seed=2, threads=1))  # fmt: skip
    try:
        run = run_demo("cable", seed=2, quick=True, observe=rgbd_observer(settings))
    except Exception as error:  # no offscreen OpenGL here
        if "OpenGL" not in str(error) and "EGL" not in str(error):
            raise
        pytest.skip(f"no offscreen rendering here: {error}")
    document = metrics_document(run)
    for key in ("keypoint_error_px_median", "keypoint_error_px_p95", "keypoint_error_mm_median",
                "frames_dropped_fraction", "train_seconds"):  # fmt: skip
        assert key in document and np.isfinite(document[key])
    # A short training at half the resolution still finds the plug to a few pixels.
    assert document["keypoint_error_px_median"] < 3.0
    assert document["frames_dropped_fraction"] < 0.6
    assert document["observation"].startswith("rendered RGB-D camera")
    # The robot labels and lifts through the camera as it calibrated it at the sensor's 640 x 480
    # (the truth only renders); 20 views: 0.03-0.10 deg and 0.2-0.9 mm in benchmarks.
    calibration = document["calibration"]
    assert calibration["rms_px"] < 0.3
    assert calibration["hand_eye_rotation_deg"] < 0.2 and calibration["hand_eye_translation_mm"] < 2.0
    files = run.observed.save(tmp_path)
    saved, truth = PinholeCamera.load(tmp_path / "camera.json"), settings.camera()
    assert (saved.width, saved.height) == (160, 120)
    assert saved.fx - truth.fx == pytest.approx(calibration["fx_px"] / 4)  # 640 -> 160 px
    moved = np.linalg.norm(saved.T_camera_in_tcp[:3, 3] - truth.T_camera_in_tcp[:3, 3])
    assert 1e3 * moved == pytest.approx(calibration["hand_eye_translation_mm"])
    assert json.loads((tmp_path / "detector.json").read_text())["input_size"] == [160, 120]
    assert {"keypoints.npz", "camera.json", "detector.pt", "marks.json"} <= set(files)
    captions = [caption for caption, _ in run.observed.figures(tmp_path)]
    assert len(captions) == 3 and (tmp_path / "detections.png").is_file()
