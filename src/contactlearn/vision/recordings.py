"""What an RGB-D camera records: colour and aligned depth per frame, the intrinsics, the poses.

Two sources, read into one :class:`RGBDRecording`:

- **an image folder**: ``color/NAME.png`` (or ``.jpg``/``.jpeg``) per frame, ``depth/NAME.png``
  beside it (16-bit, ``depth_scale`` metres per unit, 0 = no depth; RealSense: 1 mm), and
  optionally ``frames.csv`` (``name,t``: the time of each frame [s]; without it frame i is at
  ``i / fps``), ``poses.npz`` (``T_tcp_in_base`` and/or ``T_camera_in_base``, (N, 4, 4), in the
  frames' sorted order) and ``camera.json`` (the intrinsics);
- **a ROS 1 bag, a ROS 2 bag (sqlite3 or MCAP)**, RealSense ``.bag`` files included (ROS 1
  bags), read with ``rosbags``: ``sensor_msgs/Image`` or ``CompressedImage`` colour, aligned depth
  (``16UC1`` [mm] or ``32FC1`` [m], or ``compressedDepth``), ``CameraInfo``, and the TCP pose from
  ``/tf`` at each colour stamp (as :mod:`contactlearn.bags` reads it).

OpenCV decodes and encodes the images (imported here only).
"""

from __future__ import annotations

import csv
import os
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..camera import PinholeCamera, import_cv2
from ..errors import BagFormatError, CameraFormatError, ImageFormatError
from ..fileio import atomic_output, write_text_atomic

COLOUR_SUFFIXES = (".png", ".jpg", ".jpeg")
IMAGE_TYPE = "sensor_msgs/msg/Image"
COMPRESSED_TYPE = "sensor_msgs/msg/CompressedImage"
INFO_TYPE = "sensor_msgs/msg/CameraInfo"
#: realsense-ros topic names (the defaults of :func:`read_bag_images`).
REALSENSE_TOPICS = {
    "image": "/camera/color/image_raw",
    "depth": "/camera/aligned_depth_to_color/image_raw",
    "info": "/camera/color/camera_info",
}


@dataclass(frozen=True)
class RGBDRecording:
    """Colour frames with aligned depth, their times, and where the camera was.

    Attributes
    ----------
    t : (N,) [s], increasing
    rgb : (N, H, W, 3) uint8
    depth : (N, H, W) float32 [m] (z in the optical frame, 0 = none), or None
    camera : the intrinsics (from ``CameraInfo`` or ``camera.json``), or None
    T_camera_in_base : (N, 4, 4) optical frame in base [m], or None
    T_tcp_in_base : (N, 4, 4) robot TCP in base [m] (place a wrist camera with its
        ``T_camera_in_tcp``), or None
    names : (N,) frame names (file stems, or stamps [ns] for bags)
    source : what was read
    n_unmatched_depth : colour frames with no depth frame near their stamp (depth all 0)
    """

    t: NDArray[np.float64]
    rgb: NDArray[np.uint8]
    depth: NDArray[np.float32] | None = None
    camera: PinholeCamera | None = None
    T_camera_in_base: NDArray[np.float64] | None = None
    T_tcp_in_base: NDArray[np.float64] | None = None
    names: tuple[str, ...] = field(default=())
    source: str = "<array>"
    n_unmatched_depth: int = 0

    def __post_init__(self) -> None:
        rgb = self.rgb
        if rgb.ndim != 4 or rgb.shape[-1] != 3 or rgb.dtype != np.uint8:
            msg = f"{self.source}: expected colour frames (N, H, W, 3) uint8, got {rgb.shape} {rgb.dtype}"
            raise ImageFormatError(msg)
        n, height, width = rgb.shape[:3]
        if self.depth is not None and self.depth.shape != (n, height, width):
            msg = (f"{self.source}: depth frames are {_size(self.depth.shape[1:])}, the colour frames "
                   f"{_size(rgb.shape[1:])}: expected depth aligned to colour, one per frame")  # fmt: skip
            raise ImageFormatError(msg)
        if self.camera is not None and self.camera.width is not None:
            if (self.camera.width, self.camera.height) != (width, height):
                msg = (f"{self.source}: the camera is {self.camera.width} x {self.camera.height} px, "
                       f"the frames {width} x {height}")  # fmt: skip
                raise ImageFormatError(msg)
        if len(self.t) != n or (n > 1 and not np.all(np.diff(self.t) > 0)):
            msg = f"{self.source}: expected {n} increasing frame times, got {len(self.t)}"
            raise ImageFormatError(msg)
        if not self.names:
            object.__setattr__(self, "names", tuple(f"{i:06d}" for i in range(n)))

    @property
    def n_frames(self) -> int:
        return len(self.t)

    @property
    def size(self) -> tuple[int, int]:
        """(width, height) [px]."""
        return self.rgb.shape[2], self.rgb.shape[1]

    def select(self, index: Any) -> RGBDRecording:
        """The frames ``index`` picks (a slice, indices or a mask), the rest as it is."""
        pick = np.arange(self.n_frames)[index]
        return RGBDRecording(
            self.t[pick],
            self.rgb[pick],
            None if self.depth is None else self.depth[pick],
            self.camera,
            None if self.T_camera_in_base is None else self.T_camera_in_base[pick],
            None if self.T_tcp_in_base is None else self.T_tcp_in_base[pick],
            tuple(self.names[i] for i in pick),
            self.source,
        )


def _size(shape: Sequence[int]) -> str:
    """'W x H px' of an image's shape (H, W) or (H, W, C)."""
    return f"{shape[1]} x {shape[0]} px"


# --- image folders ---------------------------------------------------------------------------


def read_image_folder(
    path: str | os.PathLike[str], *, depth_scale: float = 0.001, fps: float = 30.0
) -> RGBDRecording:
    """Read an image folder (module docstring).

    Parameters
    ----------
    path : the folder, holding ``color/`` and optionally ``depth/``, ``frames.csv``,
        ``poses.npz``, ``camera.json``
    depth_scale : [m] per unit of the 16-bit depth PNGs
    fps : [Hz] frame rate giving the times when there is no ``frames.csv``
    """
    root = Path(path)
    colour_files = _colour_files(root)
    names = tuple(f.stem for f in colour_files)
    rgb = np.stack(_same_size([read_colour(f) for f in colour_files], root / "color"))
    depth = None
    if (root / "depth").is_dir():
        depth_files = [root / "depth" / f"{name}.png" for name in names]
        missing = [f.name for f in depth_files if not f.is_file()]
        if missing:
            msg = f"{root / 'depth'}: no depth image {missing[0]} for colour image {missing[0]}"
            raise ImageFormatError(msg)
        depth_images = [read_depth(f, depth_scale=depth_scale) for f in depth_files]
        for f, image in zip(depth_files, depth_images, strict=True):
            if image.shape != rgb.shape[1:3]:
                msg = (f"{f}: {image.shape[1]} x {image.shape[0]} px, the colour images "
                       f"{_size(rgb.shape[1:])}: expected depth aligned to colour")  # fmt: skip
                raise ImageFormatError(msg)
        depth = np.stack(depth_images)
    t = _frame_times(root, names, fps)
    poses = _folder_poses(root, len(names))
    camera = PinholeCamera.load(root / "camera.json") if (root / "camera.json").is_file() else None
    return RGBDRecording(t, rgb, depth, camera, poses.get("T_camera_in_base"), poses.get("T_tcp_in_base"),
                         names, str(root))  # fmt: skip


def write_image_folder(
    path: str | os.PathLike[str],
    recording: RGBDRecording,
    *,
    depth_scale: float = 0.001,
    colour: str = ".png",
) -> Path:
    """Write ``recording`` as an image folder that :func:`read_image_folder` reads back.

    Depth is rounded to ``depth_scale`` [m] (16-bit PNG: up to 65.5 m at 1 mm); colour as PNG
    (lossless) or ``.jpg``. Every file is written atomically.
    """
    cv2 = import_cv2("writing images")
    root = Path(path)
    for name, rgb in zip(recording.names, recording.rgb, strict=True):
        _encode_to(cv2, root / "color" / f"{name}{colour}", rgb[..., ::-1])
    if recording.depth is not None:
        for name, depth in zip(recording.names, recording.depth, strict=True):
            units = np.clip(np.rint(np.nan_to_num(depth) / depth_scale), 0, 65535).astype(np.uint16)
            _encode_to(cv2, root / "depth" / f"{name}.png", units)
    rows = "".join(f"{name},{t:.6f}\n" for name, t in zip(recording.names, recording.t, strict=True))
    write_text_atomic(root / "frames.csv", "name,t\n" + rows)
    poses = {k: v for k, v in (("T_camera_in_base", recording.T_camera_in_base),
                               ("T_tcp_in_base", recording.T_tcp_in_base)) if v is not None}  # fmt: skip
    if poses:
        with atomic_output(root / "poses.npz") as tmp:
            np.savez(tmp, **poses)
    if recording.camera is not None:
        recording.camera.save(root / "camera.json")
    return root


def read_colour(path: Path) -> NDArray[np.uint8]:
    """(H, W, 3) uint8 RGB of a PNG or JPEG file (grey images as three equal channels)."""
    cv2 = import_cv2("reading images")
    image = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    if image is None:
        msg = f"{path}: cannot read as an image (expected a PNG or JPEG colour image)"
        raise ImageFormatError(msg)
    return _as_rgb(image, str(path), bgr=True)


def read_depth(path: Path, *, depth_scale: float) -> NDArray[np.float32]:
    """(H, W) float32 [m] of a 16-bit PNG depth image (``depth_scale`` [m] per unit)."""
    cv2 = import_cv2("reading images")
    image = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    if image is None or image.ndim != 2 or image.dtype != np.uint16:
        found = "unreadable" if image is None else f"{image.dtype} with shape {image.shape}"
        msg = f"{path}: expected a 16-bit single-channel PNG depth image, got {found}"
        raise ImageFormatError(msg)
    return (image.astype(np.float32) * np.float32(depth_scale)).astype(np.float32)


def _encode_to(cv2: Any, path: Path, image: np.ndarray) -> None:
    ok, data = cv2.imencode(path.suffix, np.ascontiguousarray(image))
    if not ok:
        msg = f"{path}: cannot encode the image as {path.suffix}"
        raise ImageFormatError(msg)
    with atomic_output(path) as tmp:
        tmp.write_bytes(data.tobytes())


def _colour_files(root: Path) -> list[Path]:
    folder = root / "color"
    if not folder.is_dir():
        msg = f"{root}: no 'color' folder (expected color/NAME.png|jpg and optionally depth/NAME.png)"
        raise ImageFormatError(msg)
    files = sorted(f for f in folder.iterdir() if f.suffix.lower() in COLOUR_SUFFIXES)
    if not files:
        msg = f"{folder}: no PNG or JPEG images"
        raise ImageFormatError(msg)
    return files


def _same_size(images: list[np.ndarray], where: Path) -> list[np.ndarray]:
    first = images[0].shape
    for i, image in enumerate(images):
        if image.shape != first:
            msg = f"{where}: image {i} is {_size(image.shape)}, image 0 {_size(first)}; expected one size"
            raise ImageFormatError(msg)
    return images


def _frame_times(root: Path, names: tuple[str, ...], fps: float) -> NDArray[np.float64]:
    table = root / "frames.csv"
    if not table.is_file():
        return np.arange(len(names)) / fps
    with table.open(newline="") as f:
        rows = {row.get("name"): row.get("t") for row in csv.DictReader(f)}
    try:
        return np.array([float(rows[name]) for name in names])
    except (KeyError, TypeError, ValueError):
        msg = f"{table}: expected a row 'name,t' with a time [s] for every colour image"
        raise ImageFormatError(msg) from None


def _folder_poses(root: Path, n: int) -> dict[str, NDArray[np.float64]]:
    path = root / "poses.npz"
    if not path.is_file():
        return {}
    try:
        with np.load(path, allow_pickle=False) as npz:
            poses = {key: np.asarray(npz[key], dtype=np.float64) for key in npz.files}
    except (OSError, ValueError) as error:
        msg = f"{path}: cannot read as NPZ ({error})"
        raise ImageFormatError(msg) from None
    allowed = {"T_camera_in_base", "T_tcp_in_base"}
    for key, value in poses.items():
        if key not in allowed or value.shape != (n, 4, 4):
            msg = f"{path}: field {key!r}: expected one of {sorted(allowed)} with shape ({n}, 4, 4)"
            raise ImageFormatError(msg)
    return poses


# --- decoding --------------------------------------------------------------------------------


def _as_rgb(image: np.ndarray, where: str, *, bgr: bool) -> NDArray[np.uint8]:
    """Colour (H, W, 3) uint8 RGB from a decoded grey, BGR(A) or RGB(A) image."""
    if image.dtype != np.uint8:
        msg = f"{where}: expected an 8-bit colour image, got {image.dtype}"
        raise ImageFormatError(msg)
    if image.ndim == 2:
        return np.repeat(image[..., None], 3, axis=-1)
    if image.ndim != 3 or image.shape[-1] not in (3, 4):
        msg = f"{where}: expected a grey, RGB or RGBA image, got shape {image.shape}"
        raise ImageFormatError(msg)
    image = image[..., :3]
    return np.ascontiguousarray(image[..., ::-1] if bgr else image)


#: sensor_msgs/Image colour encodings: channels and whether they are in BGR order.
_COLOUR_ENCODINGS = {"rgb8": (3, False), "bgr8": (3, True), "rgba8": (4, False), "bgra8": (4, True),
                     "mono8": (1, False), "8UC3": (3, True), "8UC1": (1, False)}  # fmt: skip


def decode_image(msg: Any, *, where: str) -> NDArray[np.uint8]:
    """(H, W, 3) uint8 RGB of a ``sensor_msgs/Image`` or ``CompressedImage`` colour message."""
    if hasattr(msg, "format"):  # CompressedImage
        cv2 = import_cv2("decoding compressed images")
        image = cv2.imdecode(np.frombuffer(bytes(msg.data), np.uint8), cv2.IMREAD_UNCHANGED)
        if image is None:
            msg_ = f"{where}: cannot decode a CompressedImage of format {msg.format!r}"
            raise ImageFormatError(msg_)
        return _as_rgb(image, where, bgr=True)
    if msg.encoding not in _COLOUR_ENCODINGS:
        known = ", ".join(_COLOUR_ENCODINGS)
        text = f"{where}: colour image encoding {msg.encoding!r}; expected one of {known}"
        raise ImageFormatError(text)
    channels, bgr = _COLOUR_ENCODINGS[msg.encoding]
    pixels = _raw_pixels(msg, np.dtype(np.uint8), channels, where)
    return _as_rgb(pixels if channels > 1 else pixels[..., 0], where, bgr=bgr)


def decode_depth(msg: Any, *, where: str, depth_scale: float = 0.001) -> NDArray[np.float32]:
    """(H, W) float32 [m] of a depth ``Image`` (``16UC1``/``mono16`` in ``depth_scale`` [m],
    ``32FC1`` in metres) or ``CompressedImage`` (``compressedDepth``, or a 16-bit PNG)."""
    if hasattr(msg, "format"):
        return _decode_compressed_depth(msg, where=where, depth_scale=depth_scale)
    if msg.encoding in ("16UC1", "mono16"):
        units = _raw_pixels(msg, np.dtype(">u2" if msg.is_bigendian else "<u2"), 1, where)[..., 0]
        return (units.astype(np.float32) * np.float32(depth_scale)).astype(np.float32)
    if msg.encoding == "32FC1":
        metres = _raw_pixels(msg, np.dtype(">f4" if msg.is_bigendian else "<f4"), 1, where)[..., 0]
        return np.nan_to_num(metres.astype(np.float32), nan=0.0, posinf=0.0, neginf=0.0)
    text = f"{where}: depth image encoding {msg.encoding!r}; expected 16UC1, mono16 or 32FC1"
    raise ImageFormatError(text)


def _raw_pixels(msg: Any, dtype: np.dtype, channels: int, where: str) -> np.ndarray:
    row = msg.width * channels * dtype.itemsize
    data = np.asarray(msg.data, dtype=np.uint8)
    if msg.step < row or data.size < msg.step * msg.height:
        text = (f"{where}: a {msg.width} x {msg.height} {msg.encoding} image needs {row * msg.height} "
                f"bytes, got {data.size} (step {msg.step})")  # fmt: skip
        raise ImageFormatError(text)
    rows = data[: msg.step * msg.height].reshape(msg.height, msg.step)[:, :row]
    return np.ascontiguousarray(rows).view(dtype).reshape(msg.height, msg.width, channels)


def _decode_compressed_depth(msg: Any, *, where: str, depth_scale: float) -> NDArray[np.float32]:
    """compressed_depth_image_transport: a 12-byte header (format, quantization A, B), then a
    PNG of 16-bit units (``16UC1``) or of quantized inverse depth (``32FC1``)."""
    cv2 = import_cv2("decoding compressed depth images")
    data = bytes(msg.data)
    header = np.frombuffer(data[:12], dtype="<f4") if len(data) > 12 else np.zeros(3, "<f4")
    payload = data[12:] if "compressedDepth" in msg.format else data
    image = cv2.imdecode(np.frombuffer(payload, np.uint8), cv2.IMREAD_UNCHANGED)
    if image is None or image.ndim != 2 or image.dtype != np.uint16:
        text = (
            f"{where}: cannot decode a depth CompressedImage of format {msg.format!r} (expected 16-bit PNG)"
        )
        raise ImageFormatError(text)
    if msg.format.startswith("32FC1"):
        a, b = float(header[1]), float(header[2])
        with np.errstate(divide="ignore"):
            metres = np.where(image > 0, a / (image.astype(np.float32) - b), 0.0)
        return np.nan_to_num(metres.astype(np.float32), nan=0.0, posinf=0.0, neginf=0.0)
    return (image.astype(np.float32) * np.float32(depth_scale)).astype(np.float32)


# --- bags ------------------------------------------------------------------------------------


def read_bag_images(
    path: str | os.PathLike[str],
    *,
    image_topic: str = REALSENSE_TOPICS["image"],
    depth_topic: str | None = REALSENSE_TOPICS["depth"],
    info_topic: str | None = REALSENSE_TOPICS["info"],
    tf_topic: str = "/tf",
    tf_static_topic: str = "/tf_static",
    base_frame: str = "base",
    tcp_frame: str = "tool0_controller",
    depth_scale: float = 0.001,
    every: int = 1,
) -> RGBDRecording:
    """Read colour frames, aligned depth, the intrinsics and the TCP poses from a bag.

    Parameters
    ----------
    path : a ROS 1 ``.bag`` (RealSense recordings too), a ROS 2 bag folder or ``.db3``/``.mcap``
    image_topic : ``sensor_msgs/Image`` or ``CompressedImage`` colour frames
    depth_topic : depth aligned to the colour frames (None: no depth); each colour frame takes the
        depth frame nearest its stamp within half a colour frame period (else no depth, counted)
    info_topic : ``sensor_msgs/CameraInfo`` of the colour camera (None: no intrinsics)
    tf_topic, tf_static_topic, base_frame, tcp_frame : the TCP pose at each colour stamp, as
        :func:`contactlearn.bags.read_wrench_recording` reads it, when the bag has tf; frames
        outside the tf time span are dropped
    depth_scale : [m] per unit of 16-bit depth (RealSense: 0.001)
    every : keep every ``every``-th colour frame (long recordings take memory: 1.2 MB per
        640 x 480 frame with depth)
    """
    from ..bags import TF_TYPE, _connections, _deserialized, _open_bag, _TfTree

    path = Path(path)
    with _open_bag(path) as reader:
        colour_type = _image_type(reader, path, image_topic)
        stamps, rgb = _read_frames(reader, _connections(reader, path, [image_topic], colour_type), path,
                                   image_topic, lambda m, w: decode_image(m, where=w), every)  # fmt: skip
        depth, unmatched = None, 0
        if depth_topic is not None:
            depth_conns = _connections(reader, path, [depth_topic], _image_type(reader, path, depth_topic))
            decode = lambda m, w: decode_depth(m, where=w, depth_scale=depth_scale)  # noqa: E731
            depth_stamps, depth_frames = _read_frames(reader, depth_conns, path, depth_topic, decode, 1)
            depth, unmatched = _match_depth(stamps, depth_stamps, depth_frames)
        camera = None
        if info_topic is not None:
            info = _first(reader, _connections(reader, path, [info_topic], INFO_TYPE), path)
            camera = _camera_from_info(info, where=f"{path}: {info_topic}")
        tf_topics = [topic for topic in (tf_topic, tf_static_topic) if topic in reader.topics]
        tf = None
        if tf_topics:
            messages = _deserialized(reader, _connections(reader, path, tf_topics, TF_TYPE), path)
            tf = _TfTree.from_messages(messages, static_topic=tf_static_topic)
    T_tcp, inside = None, np.ones(len(stamps), bool)
    if tf is not None:
        T_tcp, inside = tf.lookup(base_frame, tcp_frame, stamps, where=path)
    if not inside.any():
        msg = f"{path}: no {image_topic} frame within the tf time span of {base_frame} -> {tcp_frame}"
        raise BagFormatError(msg)
    keep = np.flatnonzero(inside)
    t = (stamps[keep] - stamps[keep[0]]) * 1e-9
    return RGBDRecording(
        t,
        rgb[keep],
        None if depth is None else depth[keep],
        camera,
        None,
        None if T_tcp is None else np.ascontiguousarray(T_tcp[keep]),
        tuple(str(s) for s in stamps[keep]),
        str(path),
        unmatched,
    )


def camera_from_bag(
    path: str | os.PathLike[str], *, info_topic: str = REALSENSE_TOPICS["info"]
) -> PinholeCamera:
    """The camera of the first ``sensor_msgs/CameraInfo`` on ``info_topic``: ``fx, fy, cx, cy``
    from K, the image size, and the distortion (``plumb_bob``/``rational_polynomial``: OpenCV's
    coefficients)."""
    from ..bags import _connections, _open_bag

    path = Path(path)
    with _open_bag(path) as reader:
        return _camera_from_info(_first(reader, _connections(reader, path, [info_topic], INFO_TYPE), path),
                                 where=f"{path}: {info_topic}")  # fmt: skip


def _image_type(reader: Any, path: Path, topic: str) -> str:
    info = reader.topics.get(topic)
    if info is not None and info.msgtype in (IMAGE_TYPE, COMPRESSED_TYPE):
        return info.msgtype
    from ..bags import _topic_listing

    found = "missing" if info is None else f"of type {info.msgtype}"
    msg = f"{path}: topic {topic} (sensor_msgs/Image or CompressedImage) {found}; topics in the bag: "
    raise BagFormatError(msg + _topic_listing(reader))


def _read_frames(reader: Any, connections: Any, path: Path, topic: str, decode: Any, every: int):
    from ..bags import _deserialized, _stamp_ns

    stamps, frames = [], []
    for i, (_, log_time, msg) in enumerate(_deserialized(reader, connections, path)):
        if i % every == 0:
            stamps.append(_stamp_ns(msg.header, log_time))
            frames.append(decode(msg, f"{path}: {topic} message {i}"))
    if not frames:
        text = f"{path}: topic {topic} has no messages"
        raise BagFormatError(text)
    sizes = {frame.shape[:2] for frame in frames}
    if len(sizes) > 1:
        text = f"{path}: {topic}: images of sizes {sorted(sizes)}; expected one size"
        raise ImageFormatError(text)
    order = np.argsort(stamps, kind="stable")
    stamps_array = np.asarray(stamps, dtype=np.int64)[order]
    keep = np.concatenate([[True], np.diff(stamps_array) > 0])  # a repeated stamp keeps the first
    return stamps_array[keep], np.stack(frames)[order][keep]


def _match_depth(stamps: NDArray[np.int64], depth_stamps: NDArray[np.int64], depth: np.ndarray):
    """Per colour stamp the nearest depth frame within half a colour period, else zeros."""
    period = float(np.median(np.diff(stamps))) if len(stamps) > 1 else np.inf
    right = np.clip(np.searchsorted(depth_stamps, stamps), 0, len(depth_stamps) - 1)
    left = np.clip(right - 1, 0, len(depth_stamps) - 1)
    nearest = np.where(
        np.abs(depth_stamps[left] - stamps) <= np.abs(depth_stamps[right] - stamps), left, right
    )
    matched = np.abs(depth_stamps[nearest] - stamps) <= 0.5 * period
    out = np.zeros((len(stamps), *depth.shape[1:]), dtype=np.float32)
    out[matched] = depth[nearest[matched]]
    return out, int(np.count_nonzero(~matched))


def _first(reader: Any, connections: Any, path: Path) -> Any:
    from ..bags import _deserialized

    for _, _, msg in _deserialized(reader, connections, path):
        return msg
    return None


def _camera_from_info(msg: Any, *, where: str) -> PinholeCamera:
    if msg is None:
        text = f"{where}: no CameraInfo message"
        raise BagFormatError(text)
    K = np.asarray(getattr(msg, "k", getattr(msg, "K", ())), dtype=float)
    D = np.asarray(getattr(msg, "d", getattr(msg, "D", ())), dtype=float)
    model = getattr(msg, "distortion_model", "")
    if K.shape != (9,) or not np.all(np.isfinite(K)) or K[0] <= 0 or K[4] <= 0:
        text = f"{where}: CameraInfo K: expected 9 finite numbers with fx, fy > 0, got {K.tolist()}"
        raise CameraFormatError(text)
    distortion = None
    if D.size and np.any(D != 0):
        if model not in ("plumb_bob", "rational_polynomial"):
            text = f"{where}: distortion model {model!r}; expected plumb_bob or rational_polynomial"
            raise CameraFormatError(text)
        distortion = D
    size = (int(msg.width), int(msg.height)) if msg.width and msg.height else (None, None)
    return PinholeCamera(float(K[0]), float(K[4]), float(K[2]), float(K[5]), *size, distortion=distortion)
