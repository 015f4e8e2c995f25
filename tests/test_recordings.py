"""Reading what an RGB-D camera records: image folders and bags written here with known colour,
depth, intrinsics and poses read back; bad encodings, sizes and missing topics are one line."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from test_bags import KINDS, T0, BagContent, S, _header, bag_store, write_bag

from contactlearn.camera import PinholeCamera
from contactlearn.errors import BagFormatError, ImageFormatError
from contactlearn.geometry import pose_from_rotation_translation

cv2 = pytest.importorskip("cv2")

from contactlearn.vision.recordings import (  # noqa: E402
    RGBDRecording,
    camera_from_bag,
    read_bag_images,
    read_image_folder,
    write_image_folder,
)

N, H, W = 4, 24, 32
CAMERA = PinholeCamera(40.0, 41.0, 15.2, 11.7, W, H)


def known_frames(seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """(N, H, W, 3) colour with structure and (N, H, W) depth [m] on a 1 mm grid."""
    rng = np.random.default_rng(seed)
    rgb = rng.integers(0, 256, (N, H, W, 3), dtype=np.uint8)
    depth = (rng.integers(300, 2000, (N, H, W)) * 0.001).astype(np.float32)
    depth[:, :3, :3] = 0.0  # holes
    return rgb, depth


def tcp_poses(t: np.ndarray) -> np.ndarray:
    return np.stack([pose_from_rotation_translation(np.eye(3), [0.1 * s, 0.2, 0.3 + 0.01 * s]) for s in t])


def test_an_image_folder_round_trips(tmp_path: Path):
    rgb, depth = known_frames()
    t = np.array([0.0, 0.04, 0.08, 0.125])
    recording = RGBDRecording(t, rgb, depth, CAMERA, T_tcp_in_base=tcp_poses(t), names=("a", "b", "c", "d"))
    write_image_folder(tmp_path / "rec", recording)
    back = read_image_folder(tmp_path / "rec")
    np.testing.assert_array_equal(back.rgb, rgb)
    np.testing.assert_allclose(back.depth, depth, atol=1e-6)
    np.testing.assert_allclose(back.t, t)
    np.testing.assert_allclose(back.T_tcp_in_base, recording.T_tcp_in_base)
    assert back.camera == CAMERA and back.names == ("a", "b", "c", "d") and back.T_camera_in_base is None


def test_jpeg_folders_without_times_or_depth_read_at_the_frame_rate(tmp_path: Path):
    rgb, _ = known_frames()
    v, u = np.mgrid[0:H, 0:W]
    smooth = np.stack([np.stack([8 * u, 10 * v, 40 * i + 3 * (u + v)], -1) for i in range(N)]).astype(
        np.uint8
    )
    write_image_folder(tmp_path, RGBDRecording(np.arange(N) * 1.0, smooth), colour=".jpg")
    (tmp_path / "frames.csv").unlink()
    back = read_image_folder(tmp_path, fps=25.0)
    assert back.depth is None and back.camera is None
    np.testing.assert_allclose(back.t, np.arange(N) / 25.0)
    assert np.abs(back.rgb.astype(int) - smooth).mean() < 6  # lossy


def test_bad_folders_are_one_line_errors(tmp_path: Path):
    rgb, depth = known_frames()
    write_image_folder(tmp_path, RGBDRecording(np.arange(N) * 1.0, rgb, depth))
    cv2.imwrite(str(tmp_path / "depth" / "000001.png"), (depth[1] * 1000).astype(np.uint8))
    with pytest.raises(ImageFormatError, match=r"000001.png: expected a 16-bit single-channel PNG depth"):
        read_image_folder(tmp_path)
    cv2.imwrite(str(tmp_path / "depth" / "000001.png"), np.zeros((H + 1, W), np.uint16))
    with pytest.raises(
        ImageFormatError, match="000001.png: 32 x 25 px, the colour images 32 x 24 px: expected depth aligned"
    ):
        read_image_folder(tmp_path)
    (tmp_path / "depth" / "000001.png").unlink()
    with pytest.raises(ImageFormatError, match="no depth image 000001.png"):
        read_image_folder(tmp_path)
    cv2.imwrite(str(tmp_path / "color" / "000002.png"), np.zeros((H, W + 2, 3), np.uint8))
    with pytest.raises(ImageFormatError, match="image 2 is 34 x 24 px, image 0 32 x 24 px"):
        read_image_folder(tmp_path)
    (tmp_path / "color" / "000003.png").write_bytes(b"not a png")
    with pytest.raises(ImageFormatError, match="000003.png: cannot read as an image"):
        read_image_folder(tmp_path)
    with pytest.raises(ImageFormatError, match="no 'color' folder"):
        read_image_folder(tmp_path / "depth")


# --- bags ------------------------------------------------------------------------------------


def image_msg(store, stamp: int, pixels: np.ndarray, encoding: str):
    data = np.ascontiguousarray(pixels).view(np.uint8).ravel()
    h, w = pixels.shape[:2]
    Image = store.types["sensor_msgs/msg/Image"]
    return Image(header=_header(store, stamp, "camera_color_optical_frame"), height=h, width=w,
                 encoding=encoding, is_bigendian=0, step=data.size // h, data=data)  # fmt: skip


def compressed_msg(store, stamp: int, rgb: np.ndarray, fmt: str):
    ok, data = cv2.imencode(".png", rgb[..., ::-1])
    Compressed = store.types["sensor_msgs/msg/CompressedImage"]
    return Compressed(header=_header(store, stamp, "cam"), format=fmt, data=data.ravel())


def info_msg(store, stamp: int, camera: PinholeCamera, kind: str):
    Info = store.types["sensor_msgs/msg/CameraInfo"]
    ROI = store.types["sensor_msgs/msg/RegionOfInterest"]
    K = np.array([camera.fx, 0, camera.cx, 0, camera.fy, camera.cy, 0, 0, 1.0])
    fields = dict(header=_header(store, stamp, "cam"), height=camera.height, width=camera.width,
                  distortion_model="plumb_bob", binning_x=0, binning_y=0,
                  roi=ROI(x_offset=0, y_offset=0, height=0, width=0, do_rectify=False))  # fmt: skip
    names = ("D", "K", "R", "P") if kind == "ros1" else ("d", "k", "r", "p")
    values = (np.array([0.1, -0.05, 0.0, 0.0, 0.01]), K, np.eye(3).ravel(), np.zeros(12))
    return Info(**fields, **dict(zip(names, values, strict=True)))


def camera_bag(tmp_path: Path, kind: str, *, colour: str = "bgr8", depth_encoding: str = "16UC1") -> Path:
    store = bag_store(kind)
    rgb, depth = known_frames()
    stamps = [T0 + i * S // 25 for i in range(N)]
    extra = []
    for i, stamp in enumerate(stamps):
        if colour == "compressed":
            extra.append(
                (
                    stamp,
                    "/cam/color",
                    "sensor_msgs/msg/CompressedImage",
                    compressed_msg(store, stamp, rgb[i], "png"),
                )
            )
        else:
            pixels = rgb[i][..., ::-1] if colour == "bgr8" else rgb[i]
            extra.append(
                (stamp, "/cam/color", "sensor_msgs/msg/Image", image_msg(store, stamp, pixels, colour))
            )
        units = np.rint(depth[i] * 1000).astype(np.uint16)
        pixels = units if depth_encoding == "16UC1" else units.astype(np.float32) * 0.001
        extra.append(
            (
                stamp + 1000,
                "/cam/depth",
                "sensor_msgs/msg/Image",
                image_msg(store, stamp + 3_000_000, pixels, depth_encoding),
            )
        )
    extra.append(
        (stamps[0], "/cam/info", "sensor_msgs/msg/CameraInfo", info_msg(store, stamps[0], CAMERA, kind))
    )
    t = (np.array(stamps) - stamps[0]) / S
    tf = [
        (stamp, [(stamp, "base", "tool0_controller", T)])
        for stamp, T in zip(stamps, tcp_poses(t), strict=True)
    ]
    return write_bag(tmp_path / f"cam_{kind}", kind, BagContent(tf=tf, extra=extra))


TOPICS = {"image_topic": "/cam/color", "depth_topic": "/cam/depth", "info_topic": "/cam/info"}


@pytest.mark.parametrize("kind", KINDS)
@pytest.mark.parametrize(
    ("colour", "depth_encoding"), [("bgr8", "16UC1"), ("rgb8", "32FC1"), ("compressed", "16UC1")]
)
def test_bags_round_trip_colour_depth_camera_info_and_tcp(
    tmp_path: Path, kind: str, colour: str, depth_encoding: str
):
    rgb, depth = known_frames()
    recording = read_bag_images(
        camera_bag(tmp_path, kind, colour=colour, depth_encoding=depth_encoding), **TOPICS
    )
    np.testing.assert_array_equal(recording.rgb, rgb)
    np.testing.assert_allclose(recording.depth, depth, atol=1e-6)
    np.testing.assert_allclose(recording.t, np.arange(N) / 25)
    np.testing.assert_allclose(recording.T_tcp_in_base, tcp_poses(recording.t), atol=1e-12)
    camera = recording.camera
    assert (camera.fx, camera.fy, camera.cx, camera.cy, camera.width, camera.height) == (
        40.0,
        41.0,
        15.2,
        11.7,
        W,
        H,
    )
    np.testing.assert_allclose(camera.distortion, [0.1, -0.05, 0.0, 0.0, 0.01])
    assert recording.n_unmatched_depth == 0


def test_the_camera_file_comes_from_camera_info(tmp_path: Path):
    camera = camera_from_bag(camera_bag(tmp_path, "ros1"), info_topic="/cam/info")
    assert (camera.fx, camera.cy, camera.width) == (40.0, 11.7, W)


def test_bad_bags_are_one_line_errors(tmp_path: Path):
    bag = camera_bag(tmp_path, "mcap")
    with pytest.raises(
        BagFormatError, match=r"topic /camera/color/camera_info \(sensor_msgs/msg/CameraInfo\) missing"
    ):
        read_bag_images(bag, image_topic="/cam/color", depth_topic="/cam/depth")
    with pytest.raises(
        BagFormatError, match=r"topic /tf \(sensor_msgs/Image or CompressedImage\) of type tf2_msgs"
    ):
        read_bag_images(bag, image_topic="/tf", depth_topic=None, info_topic=None)
    with pytest.raises(ImageFormatError, match=r"depth image encoding 'bgr8'; expected 16UC1"):
        read_bag_images(bag, image_topic="/cam/color", depth_topic="/cam/color", info_topic=None)
    odd = camera_bag(tmp_path / "odd", "sqlite3", colour="mono16")
    with pytest.raises(ImageFormatError, match=r"colour image encoding 'mono16'; expected one of rgb8"):
        read_bag_images(odd, **TOPICS)
