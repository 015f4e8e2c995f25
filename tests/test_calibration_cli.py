"""``contactlearn calibrate`` on pictures of a board with known camera, board and hand-eye: the
files it writes, what it prints, and the one-line errors of bad input."""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from contactlearn.camera import PinholeCamera
from contactlearn.cli import main

cv2 = pytest.importorskip("cv2")

from contactlearn.calibration import (  # noqa: E402
    DISTORTION_MODELS,
    HAND_EYE_METHODS,
    Board,
    board_picture,
    viewing_poses,
)
from contactlearn.calibration.inputs import read_tcp_poses, write_tcp_poses_csv  # noqa: E402
from contactlearn.cli import calibrate as calibrate_command  # noqa: E402
from contactlearn.geometry import invert_pose, pose_from_rotation_translation  # noqa: E402

BOARD = Board("checkerboard", 10, 7, 0.025)
CAMERA = PinholeCamera(600.0, 602.0, 321.3, 238.7, 640, 480)
T_CAMERA_IN_TCP = pose_from_rotation_translation(
    Rotation.from_euler("xyz", [2.0, -3.0, 91.0], degrees=True).as_matrix(), [0.05, -0.03, 0.04]
)
T_BOARD_IN_BASE = pose_from_rotation_translation(
    Rotation.from_euler("xz", [180.0, 20.0], degrees=True).as_matrix(), [0.5, 0.0, 0.0]
)
BOARD_ARGS = ["--squares", "10x7", "--square-size", "25"]


@pytest.fixture(scope="module")
def pictures(tmp_path_factory) -> tuple[list[str], Path]:
    """12 pictures of the board from a wrist camera, and the TCP poses CSV (image names, shuffled)."""
    folder = tmp_path_factory.mktemp("board")
    poses = viewing_poses(BOARD, T_BOARD_IN_BASE, T_CAMERA_IN_TCP, n=12, seed=5)
    names = []
    for i, T in enumerate(poses):
        names.append(str(folder / f"view{i:02d}.png"))
        cv2.imwrite(
            names[-1], board_picture(BOARD, CAMERA, invert_pose(T @ T_CAMERA_IN_TCP) @ T_BOARD_IN_BASE)
        )
    order = np.random.default_rng(0).permutation(len(names))  # rows matched to images by name
    write_tcp_poses_csv(folder / "poses.csv", poses[order], [names[i] for i in order])
    np.savez(folder / "poses.npz", T_tcp_in_base=poses)
    return names, folder


def _run(capsys, *argv):
    code = main([str(a) for a in argv])
    captured = capsys.readouterr()
    return code, captured.out, captured.err


def test_calibrate_writes_the_camera_report_and_figure(pictures, capsys, tmp_path):
    names, folder = pictures
    out, report, plot = tmp_path / "camera.json", tmp_path / "report.json", tmp_path / "calibration.png"
    code, stdout, err = _run(capsys, "calibrate", *names, *BOARD_ARGS, "--tcp-poses", folder / "poses.csv",
                             "-o", out, "--report", report, "--plot", plot, "--bootstrap", 10)  # fmt: skip
    assert code == 0, err
    camera = PinholeCamera.load(out)
    assert abs(camera.fx - CAMERA.fx) < 1.0 and abs(camera.cy - CAMERA.cy) < 1.0
    X = camera.T_camera_in_tcp
    assert np.degrees(Rotation.from_matrix(X[:3, :3] @ T_CAMERA_IN_TCP[:3, :3].T).magnitude()) < 0.1
    assert np.linalg.norm(X[:3, 3] - T_CAMERA_IN_TCP[:3, 3]) < 1e-3
    assert stdout.startswith("reprojection error 0.") and "T_camera_in_tcp: translation [50.0" in stdout
    data = json.loads(report.read_text())
    assert data["format"] == "contactlearn.calibration" and data["version"] == 1
    assert [row["name"] for row in data["images"]] == names and data["bootstrap"]["n_samples"] == 10
    assert all(row["rms_px"] < 0.3 for row in data["images"] if row["used"])
    assert plot.stat().st_size > 50_000
    assert "(daniilidis, refined)" in stdout and "\nrefined (cameras placed by the robot): 0." in stdout
    assert data["hand_eye"]["refined"] and data["refinement"]["converged"]


def test_no_refine_keeps_opencvs_result_and_tcp_noise_is_checked(pictures, capsys, tmp_path):
    names, folder = pictures
    out, report = tmp_path / "camera.json", tmp_path / "report.json"
    argv = [
        "calibrate",
        *names,
        *BOARD_ARGS,
        "--tcp-poses",
        folder / "poses.csv",
        "-o",
        out,
        "--bootstrap",
        0,
    ]
    code, stdout, err = _run(capsys, *argv, "--no-refine", "--report", report)
    assert code == 0, err
    assert "(daniilidis)" in stdout and "refined" not in stdout
    assert "refinement" not in json.loads(report.read_text())
    code, stdout, err = _run(capsys, *argv, "--tcp-noise", "0.2,0.02")
    assert code == 0 and "(daniilidis, refined)" in stdout, err
    with pytest.raises(SystemExit) as exit_:
        main([str(a) for a in argv] + ["--tcp-noise", "0.1"])
    assert exit_.value.code == 2 and "expected MM,DEG (two positive numbers)" in capsys.readouterr().err


def test_pose_files_in_csv_and_npz_give_the_same_poses(pictures):
    names, folder = pictures
    assert np.allclose(
        read_tcp_poses(folder / "poses.csv", names), read_tcp_poses(folder / "poses.npz", names)
    )


def test_help_names_the_defaults_and_the_choices_match_the_library(capsys):
    with pytest.raises(SystemExit):
        main(["calibrate", "--help"])
    text = " ".join(capsys.readouterr().out.split())
    assert "(default: daniilidis)" in text and "(default: 60.0)" in text and "(default: 100)" in text
    assert (
        calibrate_command._METHODS == HAND_EYE_METHODS and calibrate_command._DISTORTIONS == DISTORTION_MODELS
    )


def _short_csv(folder: Path) -> Path:
    path = folder / "short.csv"
    write_tcp_poses_csv(path, np.broadcast_to(np.eye(4), (3, 4, 4)))
    return path


BAD = {
    "fewer poses than images": (
        ["{images}", *BOARD_ARGS, "--tcp-poses", "{short}"],
        r"short.csv: 3 TCP poses for 12 images; expected one pose per image$",
    ),
    "no pose file": (
        ["{images}", *BOARD_ARGS, "--tcp-poses", "{folder}/missing.csv"],
        r"missing.csv: cannot read as a CSV",
    ),
    "a board of other size": (
        ["{three}", "--squares", "9x6", "--square-size", "25"],
        r"no checkerboard of 9x6 squares of 25 mm found in any of the 3 images \(is the board spec right\?",
    ),
    "a board alike both ways up": (
        ["{images}", "--squares", "9x7", "--square-size", "25", "--tcp-poses", "{folder}/poses.npz"],
        r"looks the same turned by 180 degrees",
    ),
    "ChArUco without markers": (
        ["{images}", "--board", "charuco", *BOARD_ARGS],
        r"board: expected a ChArUco marker \[m\] smaller than its square, got None$",
    ),
    "not an image": (["{three}", "{folder}/poses.csv", *BOARD_ARGS], r"poses.csv: cannot read as an image"),
}


@pytest.mark.parametrize(("args", "match"), BAD.values(), ids=BAD.keys())
def test_bad_input_is_a_one_line_error_and_writes_nothing(pictures, capsys, tmp_path, args, match):
    names, folder = pictures
    lists, short = {"{images}": names, "{three}": names[:3]}, _short_csv(tmp_path)
    argv = [
        item for a in args for item in (lists[a] if a in lists else [a.format(folder=folder, short=short)])
    ]
    out = tmp_path / "camera.json"
    code, _, err = _run(capsys, "calibrate", *argv, "-o", out, "--bootstrap", 0)
    lines = err.strip().splitlines()
    assert code == 1 and len(lines) == 1 and lines[0].startswith("error: "), err
    assert re.search(match, lines[0]) and not out.exists()


def test_tcp_poses_from_a_recordings_tf_at_each_images_stamp(pictures, capsys, tmp_path):
    """The robot stands 0.4 s at each of the 12 poses and moves 0.2 s between them, tf at 100 Hz;
    each image is named by its stamp, one taken while the robot moves."""
    from test_bags import T0, BagContent, S, write_bag  # the bag writer of the bag tests

    names, _ = pictures
    poses = viewing_poses(BOARD, T_BOARD_IN_BASE, T_CAMERA_IN_TCP, n=12, seed=5)
    content, stamps = BagContent(), []
    for i, T in enumerate(poses):
        start = T0 + i * 6 * S // 10
        for k in range(40):  # standing still
            content.tf.append((start + k * S // 100, [(start + k * S // 100, "base", "tool0_controller", T)]))
        stamps.append(start + 2 * S // 10)
        if i + 1 < len(poses):  # moving on: halfway for 0.2 s
            halfway = pose_from_rotation_translation(T[:3, :3], (T[:3, 3] + poses[i + 1][:3, 3]) / 2)
            for k in range(40, 60):
                content.tf.append(
                    (start + k * S // 100, [(start + k * S // 100, "base", "tool0_controller", halfway)])
                )
    bag = write_bag(tmp_path / "recording", "mcap", content)
    images = []
    for stamp, name in zip([*stamps, stamps[0] + 4 * S // 10], [*names, names[0]], strict=True):
        images.append(tmp_path / f"{stamp}.png")
        images[-1].write_bytes(Path(name).read_bytes())
    out = tmp_path / "camera.json"
    code, stdout, err = _run(
        capsys, "calibrate", *images, *BOARD_ARGS, "--tcp-poses", bag, "-o", out, "--bootstrap", 0
    )
    assert code == 0, err
    assert f"{images[-1]}: not used: the robot moves" in err and "T_camera_in_tcp" in stdout
    X = PinholeCamera.load(out).T_camera_in_tcp
    assert np.linalg.norm(X[:3, 3] - T_CAMERA_IN_TCP[:3, 3]) < 1e-3
    code, _, err = _run(capsys, "calibrate", *names[:3], *BOARD_ARGS, "--tcp-poses", bag, "-o", out)
    assert code == 1 and "an image's file name is its ROS time in nanoseconds" in err


def _board_frames_bag(tmp_path: Path, names: list[str], *, tf: bool = True) -> Path:
    """A recording of the 12 views: the robot stands 0.4 s at each pose and moves on for 0.2 s to
    the next (tf at 100 Hz); the camera streams PNG frames at 10 Hz, those while it moves showing
    the next view (used, they would spoil the calibration)."""
    from test_bags import T0, BagContent, S, bag_store, write_bag
    from test_recordings import compressed_msg

    store = bag_store("mcap")
    poses = viewing_poses(BOARD, T_BOARD_IN_BASE, T_CAMERA_IN_TCP, n=12, seed=5)
    pictures = [cv2.imread(name)[..., ::-1] for name in names]  # RGB
    content = BagContent()
    for i, T in enumerate(poses):
        start, following = T0 + i * 6 * S // 10, (i + 1) % len(poses)
        for k in range(60 if tf else 0):  # still for 0.4 s, then on towards the next pose
            moved = pose_from_rotation_translation(
                T[:3, :3], T[:3, 3] + max(k - 39, 0) / 20 * (poses[following][:3, 3] - T[:3, 3])
            )
            content.tf.append(
                (start + k * S // 100, [(start + k * S // 100, "base", "tool0_controller", moved)])
            )
        for k in range(6):
            stamp = start + k * S // 10 + S // 1000  # 1 ms after a tf message
            picture = pictures[(i if k < 4 else following) % len(pictures)]
            content.extra.append(
                (
                    stamp,
                    "/cam/color",
                    "sensor_msgs/msg/CompressedImage",
                    compressed_msg(store, stamp, picture, "png"),
                )
            )
    return write_bag(tmp_path / "frames", "mcap", content)


def test_board_frames_from_a_recordings_image_topic_one_per_spell_standing_still(pictures, capsys, tmp_path):
    names, _ = pictures
    bag = _board_frames_bag(tmp_path, names)
    out, report = tmp_path / "camera.json", tmp_path / "report.json"
    argv = ["calibrate", bag, "--image-topic", "/cam/color", *BOARD_ARGS, "-o", out, "--report", report]
    code, stdout, err = _run(capsys, *argv, "--bootstrap", 0)
    assert code == 0, err
    said = "/cam/color: 72 frames; 12 spells standing still, the middle frame of each used; 35 frames taken"
    assert said in err  # each move's 3 frames, but the first, 1 ms into the recording, with nothing before it
    camera = PinholeCamera.load(out)
    X = camera.T_camera_in_tcp
    assert np.degrees(Rotation.from_matrix(X[:3, :3] @ T_CAMERA_IN_TCP[:3, :3].T).magnitude()) < 0.1
    assert np.linalg.norm(X[:3, 3] - T_CAMERA_IN_TCP[:3, 3]) < 1e-3 and abs(camera.fx - CAMERA.fx) < 1.0
    rows = json.loads(report.read_text())["images"]
    T0 = int(rows[0]["name"]) - 2 * 10**8 - 10**6  # the middle of 0.1, 0.2 and 0.3 s into each spell
    assert [int(row["name"]) for row in rows] == [T0 + i * 6 * 10**8 + 2 * 10**8 + 10**6 for i in range(12)]
    code, _, err = _run(capsys, *argv, "--every", 2, "--bootstrap", 0)
    assert code == 0 and ": 36 frames; 12 spells standing still" in err


def test_image_topic_bad_input_is_a_one_line_error_and_without_tf_the_intrinsics_alone(
    pictures, capsys, tmp_path
):
    names, folder = pictures
    bag = _board_frames_bag(tmp_path, names[:4], tf=False)
    out = tmp_path / "camera.json"
    cases = [
        (
            [bag, "--image-topic", "/cam/depth"],
            r"topic /cam/depth \(sensor_msgs/Image or CompressedImage\) missing",
        ),
        ([bag, bag, "--image-topic", "/cam/color"], r"--image-topic: expected one recording, got 2 files$"),
        ([bag, "--image-topic", "/cam/color", "--tcp-poses", folder / "poses.csv"], r"drop --tcp-poses$"),
    ]
    for argv, match in cases:
        code, _, err = _run(capsys, "calibrate", *argv, *BOARD_ARGS, "-o", out, "--bootstrap", 0)
        lines = err.strip().splitlines()
        assert code == 1 and len(lines) == 1 and re.search(match, lines[0]), err
    assert not out.exists()
    argv = ["calibrate", bag, "--image-topic", "/cam/color", "--every", 6, *BOARD_ARGS, "-o", out]
    code, stdout, err = _run(
        capsys, *argv, "--bootstrap", 0
    )  # no tf: the intrinsics alone, from every frame read
    assert code == 0 and "/cam/color: 12 frames, all used (no /tf: no TCP poses)" in err, err
    assert PinholeCamera.load(out).T_camera_in_tcp is None and "T_camera_in_tcp" not in stdout
