"""What a calibration reads: the board images, and the TCP pose at each (CSV or NPZ).

Pose files, one 4x4 ``T_tcp_in_base`` [m] per image, in the images' order:

- CSV: a header ``T00,T01,...,T33`` (the matrix row by row), optionally with an ``image`` column
  first naming each row's image file (then rows are matched to images by file name);
- NPZ: an array ``T_tcp_in_base`` (N, 4, 4), optionally ``images`` (N,) file names.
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


def read_tcp_poses(path: str | os.PathLike[str], images: Sequence[str | os.PathLike[str]]) -> Array:
    """(N, 4, 4) TCP pose in the base frame [m] for each of the N images, from a CSV or NPZ file.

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
