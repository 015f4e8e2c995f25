"""Labels from marks: with known camera poses the projected labels land on the true pixels, a
keypoint is hidden where the depth image sees something in front, bad marks are one line."""

from __future__ import annotations

import json

import numpy as np
import pytest

from contactlearn.camera import PinholeCamera, camera_looking_at
from contactlearn.errors import DemoFormatError
from contactlearn.geometry import invert_pose, transform_points
from contactlearn.vision.labels import Marks, TrainingSet, label_views, marker_depth, off_track
from contactlearn.vision.recordings import RGBDRecording

W, H = 160, 120
POINTS = np.array([[0.02, 0.01, 0.0], [-0.03, 0.02, 0.015], [0.0, -0.04, 0.03]])  # base [m]
T_CAMERA_IN_TCP = np.array([[1.0, 0, 0, 0.01], [0, 1, 0, -0.06], [0, 0, 1, -0.03], [0, 0, 0, 1]])


def views(n: int = 6, *, seed: int = 0):
    """A wrist camera around the points: (camera, recording with TCP poses, true pixels, depth)."""
    rng = np.random.default_rng(seed)
    camera = PinholeCamera(150.0, 152.0, 81.0, 58.0, W, H, T_camera_in_tcp=T_CAMERA_IN_TCP)
    poses = np.stack([camera_looking_at([0.6 * np.cos(a), 0.6 * np.sin(a), 0.4], rng.normal(0, 0.02, 3))
                      for a in np.linspace(-1.0, 1.0, n)])  # fmt: skip
    in_camera = transform_points(invert_pose(poses)[:, None], POINTS[None])
    pixels, z = camera.project(in_camera)
    depth = np.full((n, H, W), 2.0, dtype=np.float32)  # a far wall ...
    u, v = np.rint(pixels).astype(int).transpose(2, 0, 1)
    for i in range(n):
        for k in range(len(POINTS)):
            depth[i, v[i, k] - 3 : v[i, k] + 4, u[i, k] - 3 : u[i, k] + 4] = z[i, k]  # ... and the keypoints
    recording = RGBDRecording(np.arange(n) * 1.0, np.zeros((n, H, W, 3), np.uint8), depth, camera,
                              T_tcp_in_base=poses @ invert_pose(T_CAMERA_IN_TCP))  # fmt: skip
    return camera, recording, pixels, z


def test_two_marked_views_triangulate_and_land_on_the_true_pixels_everywhere():
    camera, recording, pixels, _ = views()
    marks = Marks(("a", "b", "c"), {1: pixels[1], 4: pixels[4]})
    data = label_views(recording, camera, marks)
    np.testing.assert_allclose(data.points, POINTS, atol=1e-9)
    assert np.abs(data.pixels - pixels).max() < 0.1
    assert data.visible.all()


def test_one_marked_view_is_lifted_with_its_depth():
    camera, recording, pixels, _ = views()
    data = label_views(recording, camera, Marks(("a", "b", "c"), {2: pixels[2]}))
    assert np.abs(data.pixels - pixels).max() < 0.1


def test_a_spherical_marker_is_lifted_by_its_radius_along_the_ray():
    camera, recording, pixels, z = views()
    radius = 0.01
    front = z - (marker_depth(camera, pixels, np.zeros_like(z), radius))  # the sphere's front along the ray
    depth = recording.depth.copy()
    u, v = np.rint(pixels[3]).astype(int).T
    for k in range(3):
        depth[3, v[k] - 3 : v[k] + 4, u[k] - 3 : u[k] + 4] = front[3, k]
    seen = RGBDRecording(recording.t, recording.rgb, depth, camera, T_tcp_in_base=recording.T_tcp_in_base)
    data = label_views(seen, camera, Marks(("a", "b", "c"), {3: pixels[3]}), marker_radius=radius)
    np.testing.assert_allclose(data.points, POINTS, atol=1e-6)


def test_a_keypoint_is_hidden_where_the_depth_image_sees_something_in_front():
    camera, recording, pixels, z = views()
    depth = recording.depth.copy()
    u, v = np.rint(pixels[5, 1]).astype(int)
    depth[5, v - 1 : v + 2, u - 1 : u + 2] = z[5, 1] - 0.05  # a hand 5 cm in front of keypoint b
    u, v = np.rint(pixels[0, 2]).astype(int)
    depth[0, v - 1 : v + 2, u - 1 : u + 2] = z[0, 2] - 0.005  # depth noise within the margin
    seen = RGBDRecording(recording.t, recording.rgb, depth, camera, T_tcp_in_base=recording.T_tcp_in_base)
    data = label_views(seen, camera, Marks(("a", "b", "c"), {1: pixels[1], 4: pixels[4]}))
    hidden = np.argwhere(~data.visible)
    np.testing.assert_array_equal(hidden, [[5, 1]])


def test_a_keypoint_off_the_image_is_not_visible_and_the_set_round_trips(tmp_path):
    _, recording, pixels, _ = views()
    shifted = PinholeCamera(150.0, 152.0, 81.0 - 70, 58.0, W, H, T_camera_in_tcp=T_CAMERA_IN_TCP)
    moved = RGBDRecording(recording.t, recording.rgb, None, shifted, T_tcp_in_base=recording.T_tcp_in_base)
    data = label_views(
        moved, shifted, Marks(("a", "b", "c"), {1: pixels[1] - [70, 0], 4: pixels[4] - [70, 0]})
    )
    np.testing.assert_array_equal(data.visible, pixels[..., 0] - 70 > -0.5)
    assert not data.visible.all() and data.visible.any()
    data.save(tmp_path / "set.npz")
    back = TrainingSet.load(tmp_path / "set.npz")
    np.testing.assert_array_equal(back.visible, data.visible)
    np.testing.assert_array_equal(back.pixels, data.pixels)
    assert back.names == ("a", "b", "c")


def test_marks_round_trip_and_bad_marks_are_one_line(tmp_path):
    marks = Marks(("a", "b"), {3: np.array([[10.5, 20.25], [np.nan, np.nan]])})
    marks.save(tmp_path / "marks.json")
    back = Marks.load(tmp_path / "marks.json")
    np.testing.assert_array_equal(back.views[3], marks.views[3])
    bad = {
        "format": "contactlearn.marks",
        "version": 1,
        "keypoints": ["a", "b"],
        "views": [{"frame": 0, "pixels": [[1, 2]]}],
    }
    (tmp_path / "bad.json").write_text(json.dumps(bad))
    with pytest.raises(DemoFormatError, match=r"views\[0\].pixels: expected 2 entries"):
        Marks.load(tmp_path / "bad.json")
    (tmp_path / "other.json").write_text(json.dumps({"format": "contactlearn.task"}))
    with pytest.raises(DemoFormatError, match="field 'format': expected 'contactlearn.marks'"):
        Marks.load(tmp_path / "other.json")
    camera, recording, pixels, _ = views()
    with pytest.raises(DemoFormatError, match="marked frame 9, but the recording has 6 frames"):
        label_views(recording, camera, Marks(("a", "b", "c"), {9: pixels[0]}))
    with pytest.raises(DemoFormatError, match="keypoint 'c' is not marked in any view"):
        label_views(
            recording, camera, Marks(("a", "b", "c"), {1: np.vstack([pixels[1, :2], [np.nan, np.nan]])})
        )


def test_detections_fooled_far_off_the_path_are_told_from_a_fast_path():
    """A keypoint swept at up to 1.2 m/s (25 Hz, with 3 mm noise); a burst of 5 frames fooled
    1 m off (a corner of the image) and one 0.6 m off: those, and only those, are off the track;
    one 0.3 m off is within 2 m/s x 0.25 s. Each keypoint has its own path; a frame without a
    detection (NaN) is none."""
    rng = np.random.default_rng(4)
    t = np.arange(200) / 25.0
    path = np.column_stack([0.3 * np.sin(4 * t), 0.1 * t, 0.6 + 0.02 * np.cos(t)])  # <= 1.2 m/s
    points = np.stack([path, path[::-1] + [0.2, 0.0, 0.0]], axis=1) + rng.normal(0, 0.003, (200, 2, 3))
    fooled = np.zeros((200, 2), dtype=bool)
    fooled[60:65, 0] = fooled[150, 1] = True
    points[60:65, 0] += [1.0, 0.0, 0.0]
    points[150, 1] += [0.0, 0.0, 0.6]
    points[30, 1] += [0.0, 0.0, 0.3]
    points[100, 0] = np.nan
    assert np.array_equal(off_track(t, points), fooled)
    assert not off_track(t, points, max_speed=10.0).any()  # 10 m/s: 2.5 m in 0.25 s
