"""Lifting image keypoints to 3-D: the camera model, depth sampling, the file formats, the CLI."""

from __future__ import annotations

import json
import sys

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from contactlearn.camera import PinholeCamera, camera_looking_at, depth_at
from contactlearn.cli import main
from contactlearn.demonstration import ImageKeypoints, load_demo
from contactlearn.errors import CameraFormatError, ContactLearnError, DemoFormatError
from contactlearn.keypoints import lift_keypoints
from contactlearn.pipeline import fit_task
from contactlearn.synthetic import image_keypoints, rake_demo

#: A D435-like colour camera 0.8 m above the rake's table, looking down at it from the side.
EYE, TARGET = np.array([-0.2, -0.95, 0.75]), np.array([-0.2, -0.45, 0.02])


def _camera(**changes) -> PinholeCamera:
    fields = {"fx": 615.0, "fy": 612.0, "cx": 321.5, "cy": 238.0, "width": 640, "height": 480,
              "T_camera_in_base": camera_looking_at(EYE, TARGET)} | changes  # fmt: skip
    return PinholeCamera(**fields)


finite = st.floats(-1.0, 1.0)


@settings(max_examples=60, deadline=None)
@given(st.floats(200.0, 2000.0), st.floats(200.0, 2000.0), finite, finite, st.floats(0.1, 5.0),
       finite, finite)  # fmt: skip
def test_lift_inverts_project(fx, fy, x, y, z, cx_shift, cy_shift):
    camera = PinholeCamera(fx, fy, 320.0 + 100 * cx_shift, 240.0 + 100 * cy_shift)
    point = np.array([x, y, z])
    pixels, depth = camera.project(point)
    assert np.allclose(camera.lift(pixels, depth), point, atol=1e-9)


def test_camera_looking_at_sees_its_target_at_the_principal_point_upright():
    camera = _camera()
    T = camera.T_camera_in_base
    assert np.allclose(T[:3, :3].T @ T[:3, :3], np.eye(3)) and np.isclose(np.linalg.det(T[:3, :3]), 1.0)
    in_camera = np.linalg.inv(T) @ np.append(TARGET, 1.0)
    pixels, depth = camera.project(in_camera[:3])
    assert np.allclose(pixels, [camera.cx, camera.cy]) and np.isclose(depth, np.linalg.norm(TARGET - EYE))
    above = np.linalg.inv(T) @ np.append(TARGET + [0.0, 0.0, 0.05], 1.0)
    assert camera.project(above[:3])[0][1] < camera.cy  # base "up" is up in the image (smaller v)


def test_depth_at_takes_the_median_of_valid_depths_in_the_window():
    image = np.full((1, 9, 9), 0.8)
    image[0, 4, 4] = 0.0  # a hole under the keypoint
    image[0, 3, 3] = 2.0  # a speckle
    image[0, 0:3, 6:9] = 0.0  # a region without depth
    pixels = np.array([[[4.2, 3.8], [7.0, 1.0], [-3.0, 4.0], [np.nan, 4.0]]])
    depth = depth_at(image, pixels, radius=1)
    assert depth[0, 0] == pytest.approx(0.8)  # hole ignored, speckle outvoted
    assert np.isnan(depth[0, 1])  # nothing valid in the window
    assert np.isnan(depth[0, 2]) and np.isnan(depth[0, 3])  # off the image, no pixel
    assert np.isnan(depth_at(image, pixels[:, :1], radius=0)[0, 0])  # radius 0: the hole itself


def test_depth_at_on_a_small_target_keeps_to_the_target_s_own_surface():
    """A marker (0.80 m) with a handle in front (0.76 m) over most of the window and the board
    behind (0.83 m): the median of the window would be the handle's; the marker's is asked."""
    image = np.full((1, 7, 7), 0.83)
    image[0, 2:5, 3:5] = 0.80  # the marker, 2 x 3 px, under the keypoint at (3, 3)
    image[0, 2:5, 2] = 0.76  # the handle's edge, left of it
    image[0, 4, 3] = 0.0  # a hole
    pixels = np.array([[[3.0, 3.0], [2.0, 3.0], [3.0, 4.0]]])
    assert depth_at(image, pixels, radius=1)[0, 0] == pytest.approx(0.80)  # 5 of 8 on the marker
    depth = depth_at(image, pixels, radius=1, surface_tolerance=0.01)
    assert depth[0, 0] == pytest.approx(0.80) and depth[0, 1] == pytest.approx(0.76)
    assert np.isnan(depth[0, 2])  # the keypoint's own pixel has no depth
    image[0, 2:5, 4] = 0.76  # the handle covers the marker but for its middle column
    assert depth_at(image, pixels[:, :1], radius=1)[0, 0] == pytest.approx(0.76)
    assert depth_at(image, pixels[:, :1], radius=1, surface_tolerance=0.01)[0, 0] == pytest.approx(0.80)


def test_depth_at_gives_none_where_the_window_straddles_two_surfaces():
    """A marker (0.80 m) with a finger in front (0.72 m) over part of the window and the bench
    behind (0.83 m): whether the window's median or its middle pixel lands on the finger or on
    the marker is chance, so a window spanning more than max_spread gives none."""
    image = np.full((1, 9, 9), 0.83)
    image[0, 2:7, 2:7] = 0.80  # the marker, 5 x 5 px
    image[0, 1:4, 1:5] = 0.72  # a finger over its upper left
    image[0, 5, 5] = 0.0  # a hole, ignored
    pixels = np.array([[[4.0, 4.0], [3.0, 3.0], [5.0, 5.0], [2.0, 2.0]]])
    assert depth_at(image, pixels, radius=1)[0, 1] == pytest.approx(0.72)  # the finger's
    gated = depth_at(image, pixels, radius=1, max_spread=0.01)
    assert gated[0, 2] == pytest.approx(0.80)  # on the marker alone (the hole ignored)
    assert np.isnan(gated[0, [0, 1]]).all() and gated[0, 3] == pytest.approx(0.72)  # all finger
    both = depth_at(image, pixels, radius=1, surface_tolerance=0.01, max_spread=0.01)
    assert np.isnan(both[0, :3]).all() and both[0, 3] == pytest.approx(0.72)  # (5, 5): a hole
    assert depth_at(image, pixels, radius=1, max_spread=0.1)[0, 1] == pytest.approx(0.72)


def test_lifting_exact_views_gives_back_the_keypoints():
    truth = rake_demo(seed=0, noise=0.0).demo
    lifted = lift_keypoints(image_keypoints(truth, _camera()), _camera())
    assert lifted.n_dropped == 0
    assert np.allclose(lifted.demo.keypoints, truth.keypoints, atol=1e-9)
    assert np.array_equal(lifted.demo.labels, truth.labels)


def test_a_moving_wrist_camera_gives_its_pose_per_frame():
    truth = rake_demo(seed=0, noise=0.0).demo
    n = truth.n_frames
    eyes = EYE + np.outer(np.linspace(0.0, 0.2, n), [1.0, 0.0, 0.0])
    T = np.stack([camera_looking_at(eye, TARGET) for eye in eyes])
    view = image_keypoints(truth, _camera(), T)
    lifted = lift_keypoints(view, _camera(T_camera_in_base=None))
    assert np.allclose(lifted.demo.keypoints, truth.keypoints, atol=1e-9)


def test_frames_with_a_keypoint_without_depth_are_dropped():
    truth = rake_demo(seed=0, noise=0.0).demo
    view = image_keypoints(truth, _camera())
    depth = view.depth.copy()
    depth[10:20, 2] = 0.0  # the sensor saw nothing there
    depth[30, 0] = np.nan
    pixels = view.pixels.copy()
    pixels[40, 3] = [700.0, 100.0]  # off the 640 x 480 image
    holed = ImageKeypoints(view.t, pixels, depth, labels=view.labels, source="holes")
    lifted = lift_keypoints(holed, _camera())
    assert np.flatnonzero(~lifted.kept).tolist() == [*range(10, 20), 30, 40]
    assert lifted.demo.n_frames == truth.n_frames - 12
    assert np.allclose(lifted.demo.keypoints, truth.keypoints[lifted.kept], atol=1e-9)


def test_depth_images_are_read_around_each_keypoint():
    truth = rake_demo(seed=0, noise=0.0).demo
    camera = _camera()
    view = image_keypoints(truth, camera)
    frames = slice(0, 12)
    images = np.zeros((12, camera.height, camera.width), dtype=np.uint16)  # mm, as a RealSense
    centre = np.rint(view.pixels[frames]).astype(int)
    for i in range(12):
        for k in range(4):
            u, v = centre[i, k]
            images[i, v - 3 : v + 4, u - 3 : u + 4] = np.rint(view.depth[i, k] * 1000)
    image = ImageKeypoints(view.t[frames], view.pixels[frames], None, images * 1e-3, source="imgs")
    lifted = lift_keypoints(image, camera, depth_radius=2)
    assert np.abs(lifted.demo.keypoints - truth.keypoints[frames]).max() < 0.0008  # mm depth steps


@pytest.mark.parametrize("seed", [0, 1, 3])
def test_lifted_noisy_views_learn_the_rake_task(seed):
    """Pixels (0.3 px) and depth (1 mm) noise, lifted: the task is learned as from 3-D keypoints."""
    synthetic = rake_demo(seed=seed, noise=0.0)
    view = image_keypoints(synthetic.demo, _camera(), pixel_noise=0.3, depth_noise=0.001, seed=2)
    result = fit_task([lift_keypoints(view, _camera()).demo])
    assert [fit.type for fit in result.fits] == ["free", "line_on_plane", "hinge"]
    normal = result.fits[1].params["normal"]
    true_normal = synthetic.truth[1]["normal"]
    assert np.degrees(np.arccos(min(abs(normal @ true_normal), 1.0))) < 0.5


# --- files and the CLI ---------------------------------------------------------------------------


def _write_inputs(tmp_path, view: ImageKeypoints, camera: PinholeCamera):
    keypoints, camera_file = tmp_path / "kp.npz", tmp_path / "camera.json"
    view.to_npz(keypoints)
    camera.save(camera_file)
    return keypoints, camera_file


def test_camera_file_round_trip(tmp_path):
    camera = _camera(T_camera_in_tcp=camera_looking_at([0.0, 0.0, 0.1], [0.0, 0.2, 0.5]))
    camera.save(tmp_path / "c.json")
    loaded = PinholeCamera.load(tmp_path / "c.json")
    assert loaded.to_dict() == camera.to_dict()
    assert json.loads((tmp_path / "c.json").read_text())["format"] == "contactlearn.camera"


def test_a_version_1_camera_file_still_loads(tmp_path):
    old = {key: value for key, value in _camera().to_dict().items()} | {"version": 1}
    (tmp_path / "c.json").write_text(json.dumps(old))
    loaded = PinholeCamera.load(tmp_path / "c.json")
    assert loaded.distortion is None and loaded.to_dict() == _camera().to_dict()


#: A wide-angle lens (k1 < 0: barrel) with tangential terms, and an 8-coefficient rational one.
PLUMB_BOB = (-0.28, 0.09, 0.0012, -0.0008, -0.012)
RATIONAL = (0.35, -0.1, 0.001, 0.002, 0.01, 0.6, -0.05, 0.02)


def _brown_conrady(camera: PinholeCamera, points: np.ndarray) -> np.ndarray:
    """Pixels of points through k1, k2, p1, p2, k3, written out (the reference for OpenCV's)."""
    k1, k2, p1, p2, k3 = camera.distortion
    x, y = points[:, 0] / points[:, 2], points[:, 1] / points[:, 2]
    r2 = x * x + y * y
    radial = 1 + k1 * r2 + k2 * r2**2 + k3 * r2**3
    xd = x * radial + 2 * p1 * x * y + p2 * (r2 + 2 * x * x)
    yd = y * radial + p1 * (r2 + 2 * y * y) + 2 * p2 * x * y
    return np.column_stack([camera.fx * xd + camera.cx, camera.fy * yd + camera.cy])


def _points_in_view(seed: int, n: int = 200) -> np.ndarray:
    """Points over a 640x480 view (about 55 x 43 degrees) at 0.3-2 m."""
    rng = np.random.default_rng(seed)
    z = rng.uniform(0.3, 2.0, n)
    return np.column_stack([rng.uniform(-0.5, 0.5, n) * z, rng.uniform(-0.38, 0.38, n) * z, z])


def test_projection_with_lens_distortion_is_the_brown_conrady_model():
    pytest.importorskip("cv2")
    camera, points = _camera(distortion=PLUMB_BOB), _points_in_view(0)
    pixels, depth = camera.project(points)
    assert np.allclose(pixels, _brown_conrady(camera, points), atol=1e-9) and np.allclose(depth, points[:, 2])
    assert np.abs(pixels - _camera().project(points)[0]).max() > 20.0  # the distortion is no small one


@pytest.mark.parametrize("coefficients", [PLUMB_BOB, RATIONAL])
def test_lift_undistorts_what_project_distorted(coefficients):
    pytest.importorskip("cv2")
    camera, points = _camera(distortion=coefficients), _points_in_view(1)
    pixels, depth = camera.project(points)
    pixels[3] = np.nan
    lifted = camera.lift(pixels, depth)
    assert np.all(np.isnan(lifted[3, :2]))
    rest = np.arange(len(points)) != 3
    assert np.allclose(lifted[rest], points[rest], atol=1e-9)
    assert np.allclose(camera.undistort(pixels)[rest], _camera().project(points[rest])[0], atol=1e-7)


def test_lifting_views_through_a_distorting_lens_gives_back_the_keypoints():
    pytest.importorskip("cv2")
    truth = rake_demo(seed=0, noise=0.0).demo
    camera = _camera(distortion=PLUMB_BOB)
    lifted = lift_keypoints(image_keypoints(truth, camera), camera)
    assert lifted.n_dropped == 0 and np.abs(lifted.demo.keypoints - truth.keypoints).max() < 1e-9


def test_zero_distortion_needs_no_opencv_and_nonzero_says_how_to_get_it(monkeypatch):
    monkeypatch.setitem(sys.modules, "cv2", None)  # import cv2 now fails
    pixels = np.array([[100.0, 50.0]])
    zero = _camera(distortion=np.zeros(5))
    assert not zero.distorted and np.array_equal(zero.undistort(pixels), pixels)
    with pytest.raises(ContactLearnError, match=r"undistorting .* needs OpenCV: .*contactlearn\[vision\]"):
        _camera(distortion=PLUMB_BOB).lift(pixels, [1.0])


def test_image_keypoints_file_round_trip(tmp_path):
    view = image_keypoints(rake_demo(seed=0).demo, _camera(), pixel_noise=0.3)
    wrist = ImageKeypoints(view.t, view.pixels, view.depth, labels=view.labels,
                           T_tcp_in_base=np.broadcast_to(np.eye(4), (view.n_frames, 4, 4)))  # fmt: skip
    wrist.to_npz(tmp_path / "kp.npz")
    loaded = ImageKeypoints.from_npz(tmp_path / "kp.npz")
    for field in ("t", "pixels", "depth", "labels", "T_tcp_in_base"):
        assert np.array_equal(getattr(loaded, field), getattr(wrist, field))
    assert loaded.depth_images is None and loaded.T_camera_in_base is None


def test_cli_lift_writes_the_demonstration_and_its_figure(tmp_path, capsys):
    truth = rake_demo(seed=0, noise=0.0).demo
    keypoints, camera_file = _write_inputs(tmp_path, image_keypoints(truth, _camera()), _camera())
    out = tmp_path / "demo.csv"
    code = main(["lift", str(keypoints), "--camera", str(camera_file), "-o", str(out),
                 "--plot", str(tmp_path / "lift.png")])  # fmt: skip
    captured = capsys.readouterr()
    assert code == 0, captured.err
    assert f"lifted {truth.n_frames} of {truth.n_frames} frames of 4 keypoints" in captured.out
    assert np.abs(load_demo(out).keypoints - truth.keypoints).max() < 1e-6  # CSV keeps 1 um
    assert (tmp_path / "lift.png").stat().st_size > 10_000


BAD_CAMERAS = [
    ({"format": "other"}, "field 'format': expected 'contactlearn.camera'"),
    ({"version": 3}, "field 'version': expected an integer 1..2"),
    ({"distortion": [0.1, 0.2, 0.0]}, "field 'distortion': expected 4, 5, 8, 12 or 14 finite"),
    ({"distortion": [0.1, None, 0.0, 0.0]}, "field 'distortion': expected 4, 5, 8, 12 or 14 finite"),
    ({"fx": -1.0}, "field 'fx': expected a positive focal length"),
    ({"cy": None}, "field 'cy': expected a finite principal point"),
    ({"T_camera_in_base": [[1, 0], [0, 1]]}, "field 'T_camera_in_base': expected a homogeneous"),
    ({"version": True}, "field 'version': expected an integer 1..2, got True"),
    ({"fx": 10**400}, "field 'fx': expected a positive focal length [px], got 1000"),
    ({"fx": "500"}, "field 'fx': expected a positive focal length [px], got '500'"),
    ({"width": 640.5}, "field 'width': expected a positive integer [px], got 640.5"),
    (
        {"T_camera_in_base": np.diag([1.0, 1.0, -1.0, 1.0]).tolist()},
        "field 'T_camera_in_base': expected a rotation",
    ),
    (
        {"T_camera_in_base": np.eye(4).astype(str).tolist()},
        "field 'T_camera_in_base': expected real numbers, got text",
    ),
    ({"distortion": ["0.1", "0", "0", "0"]}, "field 'distortion': expected 4, 5, 8, 12 or 14 finite"),
    ({"T_camera_in_TCP": np.eye(4).tolist()}, "field 'T_camera_in_TCP': unknown (expected some of"),
]


@pytest.mark.parametrize(("change", "match"), BAD_CAMERAS)
def test_bad_camera_file_is_one_line_error_naming_the_field(tmp_path, capsys, change, match):
    truth = rake_demo(seed=0, noise=0.0).demo
    keypoints, camera_file = _write_inputs(tmp_path, image_keypoints(truth, _camera()), _camera())
    camera_file.write_text(json.dumps(_camera().to_dict() | change))
    out = tmp_path / "demo.csv"
    code = main(["lift", str(keypoints), "--camera", str(camera_file), "-o", str(out)])
    err = capsys.readouterr().err.strip()
    assert code == 1 and err.startswith(f"error: {camera_file}: ") and match in err
    assert "\n" not in err and not out.exists()


@pytest.mark.parametrize("text", ["[" * 100_000, '{"fx": ' + "1" * 5000 + "}"], ids=["deep", "long integer"])
def test_unreadable_camera_json_is_one_line(tmp_path, text):
    path = tmp_path / "c.json"
    path.write_text(text)
    with pytest.raises(CameraFormatError, match=r"c.json: not a camera JSON file \("):
        PinholeCamera.load(path)


def _npz(tmp_path, **arrays):
    path = tmp_path / "bad.npz"
    np.savez(path, **arrays)
    return path


@pytest.mark.parametrize(
    ("arrays", "match"),
    [
        ({"t": np.arange(3.0)}, "missing array 'pixels'"),
        ({"t": np.arange(3.0), "pixels": np.zeros((3, 1, 2))}, "exactly one of 'depth'"),
        (
            {
                "t": np.arange(3.0),
                "pixels": np.zeros((3, 1, 2)),
                "depth": np.ones((3, 1)),
                "depth_images": np.ones((3, 4, 4)),
            },
            "exactly one of 'depth'",
        ),  # fmt: skip
        (
            {
                "t": np.arange(3.0),
                "pixels": np.zeros((3, 1, 2)),
                "depth_images": np.ones((3, 4, 4), np.uint16),
            },
            "integer depths need 'depth_scale'",
        ),  # fmt: skip
        ({"t": np.arange(3.0), "pixels": np.zeros((3, 2, 2)), "depth": np.ones((3, 2))}, "2 keypoints"),
        (
            {"t": np.arange(3.0), "pixels": np.zeros((3, 1, 2)), "depth": np.ones((3, 2))},
            "field 'depth': expected shape (3, 1)",
        ),  # fmt: skip
        (
            {"t": np.array([0.0, 2.0, 1.0]), "pixels": np.zeros((3, 1, 2)), "depth": np.ones((3, 1))},
            "field 't': expected strictly increasing",
        ),  # fmt: skip
    ],
)
def test_bad_keypoints_file_is_a_clear_error(tmp_path, arrays, match):
    with pytest.raises(DemoFormatError, match=match.replace("(", r"\(").replace(")", r"\)")):
        ImageKeypoints.from_npz(_npz(tmp_path, **arrays))


def test_a_wrist_camera_is_placed_by_the_tcp_poses_and_the_hand_eye_calibration():
    truth = rake_demo(seed=0, noise=0.0).demo
    n = truth.n_frames
    eyes = EYE + np.outer(np.linspace(0.0, 0.2, n), [-1.0, 0.0, 0.0])
    T_camera = np.stack([camera_looking_at(eye, TARGET) for eye in eyes])
    hand_eye = np.eye(4)
    hand_eye[:3, :3] = Rotation.from_rotvec([0.1, -0.2, 1.5]).as_matrix()  # optical frame in the TCP
    hand_eye[:3, 3] = [0.03, -0.06, 0.05]
    T_tcp = T_camera @ np.linalg.inv(hand_eye)
    view = image_keypoints(truth, _camera(), T_camera)
    wrist = ImageKeypoints(view.t, view.pixels, view.depth, T_tcp_in_base=T_tcp, source="wrist")
    lifted = lift_keypoints(wrist, _camera(T_camera_in_base=None, T_camera_in_tcp=hand_eye))
    assert lifted.n_dropped == 0 and np.allclose(lifted.demo.keypoints, truth.keypoints, atol=1e-9)
    with pytest.raises(CameraFormatError, match="wrist: field 'T_tcp_in_base': the camera file needs"):
        lift_keypoints(wrist, _camera(T_camera_in_base=None))


def test_the_camera_pose_must_come_from_exactly_one_source():
    view = image_keypoints(rake_demo(seed=0, noise=0.0).demo, _camera())
    with pytest.raises(CameraFormatError, match="camera pose: expected exactly one of .* got none"):
        lift_keypoints(view, _camera(T_camera_in_base=None))
    identity = np.broadcast_to(np.eye(4), (view.n_frames, 4, 4))
    per_frame = ImageKeypoints(view.t, view.pixels, view.depth, T_camera_in_base=identity)
    with pytest.raises(CameraFormatError, match="got the camera file's 'T_camera_in_base' and the keypoints"):
        lift_keypoints(per_frame, _camera())


def test_a_view_without_depth_anywhere_is_an_error():
    view = image_keypoints(rake_demo(seed=0, noise=0.0).demo, _camera())
    blind = ImageKeypoints(view.t, view.pixels, np.zeros_like(view.depth), source="blind")
    with pytest.raises(DemoFormatError, match="blind: only 0 of 450 frames have depth for every keypoint"):
        lift_keypoints(blind, _camera())


@pytest.mark.parametrize(("pixel_noise", "depth_noise"), [(0.3, 0.0), (0.0, 0.001)], ids=["pixels", "depth"])
def test_noise_along_some_directions_only_does_not_hide_the_hinge(pixel_noise, depth_noise):
    """Noise lying in some directions only (across or along the rays) lets a sphere about the
    hinge predict its frames far below the noise; that must not reject the hinge."""
    synthetic = rake_demo(seed=0, noise=0.0)
    view = image_keypoints(synthetic.demo, _camera(), pixel_noise=pixel_noise, depth_noise=depth_noise,
                           seed=2)  # fmt: skip
    result = fit_task([lift_keypoints(view, _camera()).demo])
    assert [fit.type for fit in result.fits] == ["free", "line_on_plane", "hinge"]
