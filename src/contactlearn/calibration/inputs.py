"""What a calibration reads: the board images, and the TCP pose at each (CSV or NPZ).

Pose files, one 4x4 ``T_tcp_in_base`` [m] per image, in the images' order:

- CSV: a header ``T00,T01,...,T33`` (the matrix row by row), optionally with an ``image`` column
  first naming each row's image file (then rows are matched to images by file name);
- NPZ: an array ``T_tcp_in_base`` (N, 4, 4), optionally ``images`` (N,) file names;
- a ROS 1 / ROS 2 / MCAP recording with ``/tf``: the TCP pose at each image's stamp, the image
  files being named by their ROS time in nanoseconds (``1702912345123456789.png``, as frames
  exported from a bag are named). The robot must stand still for its images: an image where
  the TCP moves by more than :data:`STILL_MOTION` within :data:`STILL_WINDOW` of its stamp is
  left out (motion blur, and a few ms between the image's and tf's clocks, would spoil it).

The images themselves may come from a recording's image topic (:func:`read_board_frames_from_bag`),
one frame per spell the robot stands still.
"""

from __future__ import annotations

import csv
import io
import os
import zipfile
from collections.abc import Sequence
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from ..camera import import_cv2
from ..errors import CalibrationError
from ..fileio import write_text_atomic
from ..geometry import check_poses

Array = NDArray[np.float64]
POSE_COLUMNS = tuple(f"T{i}{j}" for i in range(4) for j in range(4))
#: An image is taken standing still when the TCP moves less than 0.5 mm and 0.05° within 50 ms
#: either side of its stamp (0.6 px at 0.5 m with a 615 px focal length; 5 mm/s, 0.5°/s).
STILL_WINDOW = 0.05
STILL_MOTION = (5e-4, np.radians(0.05))


def read_images(paths: Sequence[str | os.PathLike[str]]) -> list[NDArray[np.uint8]]:
    """(H, W) grey uint8 images read with OpenCV (PNG, JPEG, ...), in the given order."""
    cv2 = import_cv2("reading calibration images")
    images = []
    for path in paths:
        image = cv2.imread(str(path), cv2.IMREAD_GRAYSCALE) if Path(path).is_file() else None
        if image is None:
            msg = f"{path}: cannot read as an image (expected a PNG, JPEG, ... file)"
            raise CalibrationError(msg)
        images.append(image)
    return images


def is_recording(path: str | os.PathLike[str]) -> bool:
    """Whether a pose source is a ROS recording (a ``.bag``, ``.db3``, ``.mcap`` file or a folder)."""
    return Path(path).is_dir() or Path(path).suffix.lower() in (".bag", ".db3", ".mcap")


def read_tcp_poses(path: str | os.PathLike[str], images: Sequence[str | os.PathLike[str]]) -> Array:
    """(N, 4, 4) TCP pose in the base frame [m] for each of the N images, from a CSV or NPZ file
    (for a recording, see :func:`read_tcp_poses_from_bag`).

    Raises
    ------
    CalibrationError
        An unreadable file, a bad header or array, a count that differs from the images', a
        named image missing from the file; the message names the file and what was expected.
    """
    path = Path(path)
    if path.suffix.lower() == ".npz":
        poses, names = _read_npz(path)
    elif path.suffix.lower() == ".csv":
        poses, names = _read_csv(path)
    else:
        msg = f"{path}: expected TCP poses in a .csv or .npz file"
        raise CalibrationError(msg)
    try:
        poses = check_poses(poses, name=f"{path}: 'T_tcp_in_base'")
    except ValueError as error:
        raise CalibrationError(str(error)) from None
    if names is not None:
        poses = _matched(path, poses, names, images)
    if len(poses) != len(images):
        msg = f"{path}: {len(poses)} TCP poses for {len(images)} images; expected one pose per image"
        raise CalibrationError(msg)
    return poses


def read_tcp_poses_from_bag(
    path: str | os.PathLike[str],
    images: Sequence[str | os.PathLike[str]],
    *,
    base_frame: str = "base",
    tcp_frame: str = "tool0_controller",
) -> tuple[Array, dict[str, str]]:
    """The TCP pose in the base frame [m] at each image's stamp (its file name [ns]), from ``/tf``.

    Returns
    -------
    T_tcp_in_base : (N, 4, 4), for every image (those left out included)
    left_out : image -> why it cannot be used (outside the recording's tf, the robot moving)
    """
    from ..bags import read_tcp_poses as tf_at

    stamps = np.array([_stamp(path, image) for image in images], dtype=np.int64)
    window = int(STILL_WINDOW * 1e9)
    T, inside = tf_at(path, np.concatenate([stamps, stamps - window, stamps + window]),
                      base_frame=base_frame, tcp_frame=tcp_frame)  # fmt: skip
    at, before, after = np.split(T, 3)
    moved = np.maximum(_motion(at, before), _motion(at, after))
    left_out = {}
    for i, image in enumerate(images):
        if not inside[i]:
            left_out[str(image)] = f"its stamp lies outside the tf of {path}"
        elif np.any(moved[i] > STILL_MOTION):
            motion = f"{moved[i, 0] * 1e3:.1f} mm, {np.degrees(moved[i, 1]):.2f} deg"
            left_out[str(image)] = f"the robot moves {motion} within {STILL_WINDOW * 1e3:.0f} ms of it"
    return at, left_out


def read_board_frames_from_bag(
    path: str | os.PathLike[str],
    image_topic: str,
    *,
    base_frame: str = "base",
    tcp_frame: str = "tool0_controller",
    every: int = 1,
) -> tuple[list[str], list[NDArray[np.uint8]], Array | None, str]:
    """The board images of a recording's image topic: one frame per spell the robot stands still,
    and the TCP pose at it from the recording's ``/tf``.

    A frame is still when the TCP moves less than :data:`STILL_MOTION` within
    :data:`STILL_WINDOW` of its stamp (:func:`read_tcp_poses_from_bag`); a spell is a run of
    still frames whose TCP poses lie within :data:`STILL_MOTION` of its first one, and gives its
    middle frame. Without ``/tf`` in the recording, every frame read is used (no poses).

    Parameters
    ----------
    path : a ROS 1 ``.bag``, a ROS 2 bag folder or ``.db3``/``.mcap``
    image_topic : ``sensor_msgs/Image`` or ``CompressedImage`` frames of the board
    base_frame, tcp_frame : the tf frames of the robot base and the TCP
    every : read every ``every``-th frame only (each 640 x 480 frame read takes 0.9 MB)

    Returns
    -------
    names : the frames chosen, by stamp [ns]
    images : (H, W, 3) uint8 each
    T_tcp_in_base : (K, 4, 4) [m] at each, or None without ``/tf``
    summary : how many frames were read, and how they were chosen (one line)
    """
    from ..vision.recordings import read_bag_images

    recording = read_bag_images(path, image_topic=image_topic, depth_topic=None, info_topic=None,
                                base_frame=base_frame, tcp_frame=tcp_frame, every=every)  # fmt: skip
    names, read = list(recording.names), f"{path}: {image_topic}: {recording.n_frames} frames"
    if recording.T_tcp_in_base is None:
        return names, list(recording.rgb), None, f"{read}, all used (no /tf: no TCP poses)"
    poses, left_out = read_tcp_poses_from_bag(path, names, base_frame=base_frame, tcp_frame=tcp_frame)
    spells: list[list[int]] = []
    for i, name in enumerate(names):
        if name in left_out:
            spells.append([])  # moving: the next still frame starts a spell
        elif spells and spells[-1] and np.all(_motion(poses[[spells[-1][0]]], poses[[i]])[0] <= STILL_MOTION):
            spells[-1].append(i)
        else:
            spells.append([i])
    chosen = [spell[len(spell) // 2] for spell in spells if spell]
    if not chosen:
        msg = f"{read}; the robot stands still at none of them ({len(left_out)} taken while it moved)"
        raise CalibrationError(msg)
    summary = (f"{read}; {len(chosen)} spells standing still, the middle frame of each used; "
               f"{len(left_out)} frames taken while the robot moved")  # fmt: skip
    return [names[i] for i in chosen], [recording.rgb[i] for i in chosen], poses[chosen], summary


def _stamp(path: str | os.PathLike[str], image: str | os.PathLike[str]) -> int:
    stem = Path(image).stem
    if not stem.isdigit():
        msg = (f"{image}: with TCP poses from the recording {path}, an image's file name is its ROS "
               f"time in nanoseconds (e.g. 1702912345123456789.png), got {stem!r}")  # fmt: skip
        raise CalibrationError(msg)
    return int(stem)


def _motion(a: Array, b: Array) -> Array:
    """(N, 2) [m, rad] how far poses b are from poses a (N, 4, 4): distance, angle."""
    from scipy.spatial.transform import Rotation

    turn = Rotation.from_matrix(np.einsum("nji,njk->nik", a[:, :3, :3], b[:, :3, :3])).magnitude()
    return np.column_stack([np.linalg.norm(a[:, :3, 3] - b[:, :3, 3], axis=1), turn])


def _matched(
    path: Path, poses: Array, names: Sequence[str], images: Sequence[str | os.PathLike[str]]
) -> Array:
    by_name = {Path(name).name: i for i, name in enumerate(names)}
    missing = [str(image) for image in images if Path(image).name not in by_name]
    if missing:
        msg = f"{path}: no TCP pose for image {missing[0]} (the file names {len(names)} images)"
        raise CalibrationError(msg)
    return poses[[by_name[Path(image).name] for image in images]]


def _read_npz(path: Path) -> tuple[Array, list[str] | None]:
    try:
        with np.load(path, allow_pickle=False) as data:
            arrays = {key: data[key] for key in data.files}
    except (OSError, ValueError, zipfile.BadZipFile) as error:
        msg = f"{path}: cannot read as NPZ ({error})"
        raise CalibrationError(msg) from None
    if "T_tcp_in_base" not in arrays:
        msg = f"{path}: missing array 'T_tcp_in_base' (N, 4, 4) (has {', '.join(arrays) or 'none'})"
        raise CalibrationError(msg)
    names = arrays.get("images")
    return arrays["T_tcp_in_base"], None if names is None else [str(name) for name in names]


def _read_csv(path: Path) -> tuple[Array, list[str] | None]:
    try:
        rows = list(csv.reader(io.StringIO(path.read_text())))
    except (OSError, UnicodeDecodeError) as error:
        msg = f"{path}: cannot read as a CSV file ({error})"
        raise CalibrationError(msg) from None
    if not rows:
        msg = f"{path}: empty; expected a header {','.join(POSE_COLUMNS[:2])},...,T33"
        raise CalibrationError(msg)
    header = [name.strip() for name in rows[0]]
    named = header[:1] == ["image"]
    if header[int(named) :] != list(POSE_COLUMNS):
        msg = (
            f"{path}: header {','.join(header)!r}; expected [image,]T00,T01,...,T33 (the 4x4 pose row by row)"
        )
        raise CalibrationError(msg)
    values, names = [], []
    for line, row in enumerate(rows[1:], 2):
        if not row:
            continue
        try:
            numbers = [float(cell) for cell in row[int(named) :]]
        except ValueError:
            numbers = []
        if len(row) != len(header) or len(numbers) != 16:
            msg = f"{path}: line {line}: expected {len(header)} columns, the last 16 numbers"
            raise CalibrationError(msg)
        values.append(numbers)
        names.append(row[0])
    return np.reshape(values, (-1, 4, 4)), names if named else None


def write_tcp_poses_csv(
    path: str | os.PathLike[str], poses: Array, images: Sequence[str] | None = None
) -> None:
    """Write TCP poses (N, 4, 4) [m] as a pose CSV (with an ``image`` column when names are given)."""
    header = (["image"] if images is not None else []) + list(POSE_COLUMNS)
    lines = [",".join(header)]
    for i, T in enumerate(np.asarray(poses, dtype=np.float64)):
        cells = ([Path(images[i]).name] if images is not None else []) + [f"{v:.9g}" for v in T.ravel()]
        lines.append(",".join(cells))
    write_text_atomic(Path(path), "\n".join(lines) + "\n")
