"""The vision commands end to end on a small folder: camera, label, train-keypoints, detect (a
few training steps: this checks the plumbing, test_detector checks the learning); bad input
exits 1 with one line."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from test_labels import POINTS, views

from contactlearn.cli import main

pytest.importorskip("cv2")
pytest.importorskip("torch")

from contactlearn.vision.labels import Marks  # noqa: E402
from contactlearn.vision.recordings import RGBDRecording, write_image_folder  # noqa: E402


@pytest.fixture
def folder(tmp_path: Path) -> Path:
    camera, recording, pixels, _ = views(8)
    v, u = np.mgrid[0 : recording.size[1], 0 : recording.size[0]]
    rgb = np.full(recording.rgb.shape, 90, np.uint8)
    for i in range(recording.n_frames):
        for k, colour in enumerate(([220, 30, 30], [30, 200, 30], [30, 30, 220])):
            rgb[i][np.hypot(u - pixels[i, k, 0], v - pixels[i, k, 1]) < 3] = colour
    drawn = RGBDRecording(recording.t, rgb, recording.depth, None, T_tcp_in_base=recording.T_tcp_in_base)
    write_image_folder(tmp_path / "views", drawn)
    camera.save(tmp_path / "camera.json")
    Marks(("a", "b", "c"), {1: pixels[1], 5: pixels[5]}).save(tmp_path / "marks.json")
    return tmp_path


def test_label_train_detect_on_a_folder(folder: Path, capsys):
    marks, camera = str(folder / "marks.json"), str(folder / "camera.json")
    labelled = [
        "label",
        str(folder / "views"),
        "--marks",
        marks,
        "--camera",
        camera,
        "-o",
        str(folder / "set.npz"),
    ]
    assert main([*labelled, "--plot", str(folder)]) == 0
    assert "8 views labelled; visible per keypoint: a 8/8, b 8/8, c 8/8" in capsys.readouterr().out
    with np.load(folder / "set.npz") as npz:
        np.testing.assert_allclose(npz["points"], POINTS, atol=1e-9)
    assert (folder / "labels.png").is_file()
    options = ["--steps", "5", "--crop", "32", "--held-out", "0.25", "--threads", "1", "--plot", str(folder)]
    assert (
        main(["train-keypoints", str(folder / "set.npz"), "-o", str(folder / "detector.json"), *options]) == 0
    )
    assert "trained on 6 views" in capsys.readouterr().out
    assert json.loads((folder / "detector.json").read_text())["training"]["steps"] == 5
    assert (folder / "detector.pt").is_file() and (folder / "training_loss.png").is_file()
    assert main(["detect", str(folder / "views"), "-m", str(folder / "detector.json"), "-o",
                 str(folder / "keypoints.npz"), "--threshold", "0"]) == 0  # fmt: skip
    with np.load(folder / "keypoints.npz") as npz:
        assert npz["pixels"].shape == (8, 3, 2) and npz["confidence"].shape == (8, 3)
        assert npz["depth"].shape == (8, 3) and npz["T_tcp_in_base"].shape == (8, 4, 4)
        assert np.isfinite(npz["pixels"]).all()  # threshold 0: everything counts as found


def test_bad_vision_input_is_one_line(folder: Path, capsys):
    (folder / "other.json").write_text(json.dumps({"format": "contactlearn.task", "version": 1}))
    assert (
        main(["detect", str(folder / "views"), "-m", str(folder / "other.json"), "-o", str(folder / "k.npz")])
        == 1
    )
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "field 'format': expected 'contactlearn.keypoint_detector'" in err[0]
    assert main(["camera", "--from-bag", str(folder / "missing.bag"), "-o", str(folder / "c.json")]) == 1
    assert "no such bag" in capsys.readouterr().err
    assert main(["label", str(folder / "views"), "--marks", str(folder / "other.json"), "--camera",
                 str(folder / "camera.json"), "-o", str(folder / "set.npz")]) == 1  # fmt: skip
    assert "expected 'contactlearn.marks'" in capsys.readouterr().err
    assert not (folder / "set.npz").exists() and not (folder / "k.npz").exists()


def test_calibrate_without_the_rendered_camera_is_one_line(tmp_path: Path, capsys):
    out = tmp_path / "out"
    assert main(["demo", "--task", "cable", "--calibrate", "-o", str(out)]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert err == ["error: --calibrate needs --camera rgbd: only the rendered camera is calibrated"]
    assert not out.exists()
