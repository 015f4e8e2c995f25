"""Demonstrations: keypoint trajectories of a person showing the task, and their file formats.

CSV (the format of the shared real data): header ``t[,label],kp0_x,kp0_y,kp0_z[,kp1_x,...]``,
one row per camera frame, metres and seconds in the robot base frame, strictly increasing ``t``.
NPZ: arrays ``t`` (N,), ``keypoints`` (N, K, 3) and optionally ``labels`` (N,).
A ``label`` column is kept as a reference only; segmentation never reads it unless asked.

Image keypoints (NPZ, before lifting to 3-D; :class:`ImageKeypoints`): ``t`` (N,), ``pixels``
(N, K, 2) [px], and either ``depth`` (N, K) [m] per keypoint or ``depth_images`` (N, H, W)
aligned to the pixels (metres, or integers with ``depth_scale`` [m per unit], 0.001 for a
RealSense); optionally ``labels`` (N,), and the camera pose per frame for a camera on a moving
wrist: ``T_camera_in_base`` (4, 4) or (N, 4, 4), the optical frame in the base frame, or the
robot's ``T_tcp_in_base`` (4, 4) or (N, 4, 4), composed with the camera file's ``T_camera_in_tcp``. Missing
depth is 0 or NaN; a keypoint the detector missed has NaN pixels.
"""

from __future__ import annotations

import csv
import io
import os
import zipfile
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from numpy.typing import ArrayLike, NDArray

from . import checks
from .errors import DemoFormatError
from .fileio import atomic_output, write_text_atomic
from .geometry import check_poses
from .hygiene import MAX_SPEED, Hygiene, clean_rows


@dataclass(frozen=True)
class Demonstration:
    """One recorded demonstration.

    Attributes
    ----------
    t : (N,) ndarray [s], strictly increasing
    keypoints : (N, K, 3) ndarray [m], base frame
    labels : (N,) int ndarray or None
        Reference contact-mode labels stored with the file (0 = free space, then 1, 2, ...).
    source : str
        Where it came from (file path), used in messages.
    """

    t: NDArray[np.float64]
    keypoints: NDArray[np.float64]
    labels: NDArray[np.int64] | None = None
    source: str = "<array>"
    #: What cleaning the recorded rows dropped (:mod:`contactlearn.hygiene`); None if not cleaned.
    hygiene: Hygiene | None = field(default=None, repr=False, compare=False)

    def __post_init__(self) -> None:
        _validate(self)

    @classmethod
    def from_rows(
        cls,
        t: ArrayLike,
        keypoints: ArrayLike,
        labels: ArrayLike | None = None,
        *,
        source: str = "<array>",
        max_speed: float = MAX_SPEED,
    ) -> Demonstration:
        """A demonstration from recorded rows, cleaned first (:func:`~contactlearn.hygiene.clean_rows`).

        Parameters
        ----------
        t : (R,) [s] non-decreasing
        keypoints : (R, K, 3) [m] base frame; NaN or (0, 0, 0) where a keypoint is missing
        labels : (R,) int, optional
        source : named in messages
        max_speed : [m/s] the speed no keypoint exceeds (faster jumps are glitches)

        Returns
        -------
        Demonstration
            The kept frames, with ``hygiene`` saying what was dropped.
        """
        t = _real(source, "t", t)
        keypoints = _real(source, "keypoints", keypoints, finite=False)
        labels = None if labels is None else np.asarray(labels)
        _check_shapes(source, t, keypoints, labels)
        _check_metres(source, keypoints)
        report = clean_rows(t, keypoints, labels, source=source, max_speed=max_speed)
        kept = report.kept
        return cls(t[kept], keypoints[kept], None if labels is None else labels[kept], source, report)

    @property
    def n_frames(self) -> int:
        return len(self.t)

    @property
    def n_keypoints(self) -> int:
        return self.keypoints.shape[1]

    @classmethod
    def from_csv(cls, path: str | os.PathLike[str], *, max_speed: float = MAX_SPEED) -> Demonstration:
        """Read and clean (:meth:`from_rows`) a CSV demonstration."""
        path = Path(path)
        text = _read_text(path)
        first = next(csv.reader(io.StringIO(text)), [])
        if not any(cell.strip() for cell in first):
            msg = f"{path}: empty file, expected a header 't,label,kp0_x,kp0_y,kp0_z,...'"
            raise DemoFormatError(msg)
        header = [cell.strip() for cell in first]
        has_label, n_keypoints = _check_header(path, header)
        values = _plain_rows(text, header)
        if values is None:  # read again, row by row, to say where and what is wrong
            body = [row for row in list(csv.reader(io.StringIO(text)))[1:] if row]
            if not body:
                msg = f"{path}: no data rows after the header"
                raise DemoFormatError(msg)
            values = _parse_rows(path, header, body)
        start = 2 if has_label else 1
        labels = None
        if has_label:
            labels = _labels(path, values[:, 1])
        keypoints = values[:, start:].reshape(len(values), n_keypoints, 3)
        return cls.from_rows(values[:, 0], keypoints, labels, source=str(path), max_speed=max_speed)

    @classmethod
    def from_npz(cls, path: str | os.PathLike[str], *, max_speed: float = MAX_SPEED) -> Demonstration:
        """Read and clean (:meth:`from_rows`) an NPZ demonstration."""
        path = Path(path)
        arrays = _read_npz(path, required=("t", "keypoints"), allowed={"t", "keypoints", "labels"})
        labels = arrays.get("labels")
        return cls.from_rows(
            arrays["t"],
            arrays["keypoints"],
            None if labels is None else _labels(path, labels),
            source=str(path),
            max_speed=max_speed,
        )

    def to_csv(self, path: str | os.PathLike[str]) -> None:
        """Write in the CSV format above (atomically), 1 µm / 0.1 ms resolution."""
        names = [f"kp{k}_{axis}" for k in range(self.n_keypoints) for axis in "xyz"]
        header = ["t", *(["label"] if self.labels is not None else []), *names]
        lines = [",".join(header)]
        flat = self.keypoints.reshape(self.n_frames, -1)
        for i in range(self.n_frames):
            label = [str(int(self.labels[i]))] if self.labels is not None else []
            lines.append(",".join([f"{self.t[i]:.4f}", *label, *(f"{v:.6f}" for v in flat[i])]))
        write_text_atomic(Path(path), "\n".join(lines) + "\n")

    def to_npz(self, path: str | os.PathLike[str]) -> None:
        """Write in the NPZ format above (atomically), at full precision."""
        arrays = {"t": self.t, "keypoints": self.keypoints}
        if self.labels is not None:
            arrays["labels"] = self.labels
        with atomic_output(path) as tmp:
            np.savez_compressed(tmp, **arrays)


@dataclass(frozen=True)
class ImageKeypoints:
    """Keypoints of a demonstration as an RGB-D camera saw them, before lifting to 3-D.

    Attributes
    ----------
    t : (N,) [s], strictly increasing
    pixels : (N, K, 2) [px]; NaN where the detector missed a keypoint
    depth : (N, K) [m] or None
        Depth per keypoint (z in the optical frame); 0 or NaN: none. None when ``depth_images``.
    depth_images : (N, H, W) [m] or None
    labels : (N,) int or None
    T_camera_in_base : (N, 4, 4) optical frame in base frame [m], or None (from the camera file)
    T_tcp_in_base : (N, 4, 4) robot TCP in base frame [m], or None
    source : str
    """

    t: NDArray[np.float64]
    pixels: NDArray[np.float64]
    depth: NDArray[np.float64] | None = None
    depth_images: NDArray[np.float64] | None = None
    labels: NDArray[np.int64] | None = None
    T_camera_in_base: NDArray[np.float64] | None = None
    T_tcp_in_base: NDArray[np.float64] | None = None
    source: str = "<array>"

    def __post_init__(self) -> None:
        _validate_image_keypoints(self)

    @property
    def n_frames(self) -> int:
        return len(self.t)

    @classmethod
    def from_npz(cls, path: str | os.PathLike[str]) -> ImageKeypoints:
        path = Path(path)
        arrays = _read_npz(path, required=("t", "pixels"),
                           allowed={"t", "pixels", "depth", "depth_images", "depth_scale", "labels",
                                    "T_camera_in_base", "T_tcp_in_base", "confidence"})  # fmt: skip
        if ("depth" in arrays) == ("depth_images" in arrays):
            msg = f"{path}: expected exactly one of 'depth' (N, K) or 'depth_images' (N, H, W)"
            raise DemoFormatError(msg)
        images = arrays.get("depth_images")
        if images is not None:
            images = _depth_in_metres(path, images, arrays.get("depth_scale"))
        elif "depth_scale" in arrays:
            msg = f"{path}: field 'depth_scale': only for integer 'depth_images'; 'depth' is in metres"
            raise DemoFormatError(msg)
        labels = arrays.get("labels")
        t = _real(path, "t", arrays["t"])
        n = len(t) if t.ndim == 1 else 0  # a t of another shape is said by the validation
        camera_poses = _per_frame(path, "T_camera_in_base", arrays.get("T_camera_in_base"), n)
        tcp_poses = _per_frame(path, "T_tcp_in_base", arrays.get("T_tcp_in_base"), n)
        return cls(
            t,
            _real(path, "pixels", arrays["pixels"], finite=False),
            None if "depth" not in arrays else _real(path, "depth", arrays["depth"], finite=False),
            images,
            None if labels is None else _labels(path, labels),
            camera_poses,
            tcp_poses,
            str(path),
        )

    def to_npz(self, path: str | os.PathLike[str]) -> None:
        """Write in the NPZ format above (atomically)."""
        arrays = {"t": self.t, "pixels": self.pixels}
        optional = {"depth": self.depth, "depth_images": self.depth_images, "labels": self.labels,
                    "T_camera_in_base": self.T_camera_in_base,
                    "T_tcp_in_base": self.T_tcp_in_base}  # fmt: skip
        arrays.update({key: value for key, value in optional.items() if value is not None})
        with atomic_output(path) as tmp:
            np.savez_compressed(tmp, **arrays)


def _per_frame(path: Path, name: str, poses: NDArray | None, n: int) -> NDArray[np.float64] | None:
    """(N, 4, 4) rigid transforms from one (4, 4) or a stack (a wrong count is left to the validation)."""
    if poses is None:
        return None
    poses = _real(path, name, poses)
    try:
        stack = check_poses(poses.reshape(-1, 4, 4) if poses.shape == (4, 4) else poses, name=name)
    except ValueError as error:
        msg = f"{path}: field '{name}': {str(error).removeprefix(name + ': ')}"
        raise DemoFormatError(msg) from None
    return np.broadcast_to(stack[0], (n, 4, 4)) if poses.shape == (4, 4) else stack


def _real(source: str | Path, name: str, value: ArrayLike, *, finite: bool = True) -> NDArray[np.float64]:
    """``value`` as float64 if it holds real numbers (not text, bools or complex); else the
    one-line error naming the field. ``finite=False`` lets NaN and Inf through (missing points)."""
    try:
        return checks.real_array(value, finite=finite)
    except ValueError as error:
        msg = f"{source}: field '{name}': {error}"
        raise DemoFormatError(msg) from None


#: The median distance of the keypoints from the origin above which they are not plausibly in
#: metres [m]: the largest arms reach ~4 m, and a cell's base frame is within a few metres of it.
MAX_PLAUSIBLE_DISTANCE = 10.0


def _check_metres(source: str, keypoints: NDArray[np.float64]) -> None:
    """Refuse keypoints that are not plausibly metres in a robot's frame (mm, or x1e12)."""
    distance = np.linalg.norm(keypoints, axis=-1)
    present = distance[np.isfinite(distance) & (distance > 0)]
    typical = float(np.median(present)) if present.size else 0.0
    if typical > MAX_PLAUSIBLE_DISTANCE:
        msg = (f"{source}: field 'keypoints': the keypoints lie a median {typical:.3g} m from the "
               f"origin, more than a robot cell's {MAX_PLAUSIBLE_DISTANCE:g} m: not plausibly metres "
               "(convert millimetres to metres, or express them in the robot's base frame)")  # fmt: skip
        raise DemoFormatError(msg)


def _depth_in_metres(path: Path, images: NDArray, scale: NDArray | None) -> NDArray[np.float64]:
    if scale is None:
        if not np.issubdtype(images.dtype, np.floating):
            msg = (f"{path}: field 'depth_images': integer depths need 'depth_scale' [m per unit] "
                   "(0.001 for a RealSense)")  # fmt: skip
            raise DemoFormatError(msg)
        return _real(path, "depth_images", images, finite=False)
    try:
        value = checks.real_array(scale)
    except ValueError:
        value = np.zeros(0)
    if value.shape != () or not 0.0 < float(value) < np.inf:
        msg = f"{path}: field 'depth_scale': expected one positive number [m per unit], got {scale!r}"
        raise DemoFormatError(msg)
    return _real(path, "depth_images", images, finite=False) * float(value)


def _validate_image_keypoints(image: ImageKeypoints) -> None:
    src, t, pixels = image.source, image.t, image.pixels
    _check_times(src, t)
    n = len(t)
    if pixels.ndim != 3 or pixels.shape[0] != n or pixels.shape[2] != 2:
        msg = f"{src}: field 'pixels': expected shape ({n}, K, 2), got {pixels.shape}"
        raise DemoFormatError(msg)
    k = pixels.shape[1]
    if k == 2:
        msg = f"{src}: field 'pixels': 2 keypoints give neither a position nor a pose, expected 1 or >= 3"
        raise DemoFormatError(msg)
    expected = {"depth": (n, k), "T_camera_in_base": (n, 4, 4), "T_tcp_in_base": (n, 4, 4), "labels": (n,)}
    for name, shape in expected.items():
        value = getattr(image, name)
        if value is not None and value.shape != shape:
            msg = f"{src}: field '{name}': expected shape {shape}, got {value.shape}"
            raise DemoFormatError(msg)
    images = image.depth_images
    if images is not None and (images.ndim != 3 or images.shape[0] != n):
        msg = f"{src}: field 'depth_images': expected shape ({n}, H, W), got {images.shape}"
        raise DemoFormatError(msg)
    if (image.depth is None) == (images is None):
        msg = f"{src}: expected exactly one of 'depth' (N, K) or 'depth_images' (N, H, W)"
        raise DemoFormatError(msg)


def save_demo(demo: Demonstration, path: str | os.PathLike[str]) -> None:
    """Write a demonstration by its suffix: ``.csv`` or ``.npz`` (atomically)."""
    suffix = Path(path).suffix.lower()
    if suffix == ".csv":
        demo.to_csv(path)
    elif suffix == ".npz":
        demo.to_npz(path)
    else:
        msg = f"{path}: unknown demonstration format '{suffix}', expected .csv or .npz"
        raise DemoFormatError(msg)


def load_demo(path: str | os.PathLike[str], *, max_speed: float = MAX_SPEED) -> Demonstration:
    """Load a demonstration by its suffix, ``.csv`` or ``.npz``, cleaned (:meth:`Demonstration.from_rows`)."""
    suffix = Path(path).suffix.lower()
    if suffix == ".csv":
        return Demonstration.from_csv(path, max_speed=max_speed)
    if suffix == ".npz":
        return Demonstration.from_npz(path, max_speed=max_speed)
    msg = f"{path}: unknown demonstration format '{suffix}', expected .csv or .npz"
    raise DemoFormatError(msg)


def _read_npz(path: Path, *, required: tuple[str, ...], allowed: set[str]) -> dict[str, NDArray]:
    try:  # opened here, so that it is closed when np.load fails (it leaves its own file open)
        with path.open("rb") as file, np.load(file, allow_pickle=False) as data:
            arrays = {key: data[key] for key in data.files}
    except (OSError, ValueError, zipfile.BadZipFile) as error:
        msg = f"{path}: cannot read NPZ demonstration ({error})"
        raise DemoFormatError(msg) from None
    for key in required:
        if key not in arrays:
            msg = f"{path}: missing array '{key}' (has {', '.join(arrays) or 'none'})"
            raise DemoFormatError(msg)
    extra = set(arrays) - allowed
    if extra:
        msg = f"{path}: unexpected array(s) {', '.join(sorted(extra))}"
        raise DemoFormatError(msg)
    return arrays


def _read_text(path: Path) -> str:
    try:
        return path.read_text()
    except OSError as error:
        msg = f"{path}: cannot read ({error.strerror})"
        raise DemoFormatError(msg) from None
    except UnicodeDecodeError:
        msg = f"{path}: not a text CSV file"
        raise DemoFormatError(msg) from None


def _check_header(path: Path, header: list[str]) -> tuple[bool, int]:
    if header[0] != "t":
        msg = f"{path}: column 1 is '{header[0]}', expected 't'"
        raise DemoFormatError(msg)
    has_label = len(header) > 1 and header[1] == "label"
    coords = header[2 if has_label else 1 :]
    n_keypoints = len(coords) // 3
    expected = [f"kp{k}_{axis}" for k in range(max(n_keypoints, 1)) for axis in "xyz"]
    if coords != expected:
        mismatch = next(
            (i for i, (a, b) in enumerate(zip(coords, expected, strict=False)) if a != b),
            min(len(coords), len(expected)),
        )
        got = coords[mismatch] if mismatch < len(coords) else "end of header"
        want = expected[mismatch] if mismatch < len(expected) else "end of header"
        msg = f"{path}: header column '{got}', expected '{want}' (kpI_x, kpI_y, kpI_z per keypoint)"
        raise DemoFormatError(msg)
    return has_label, n_keypoints


def _plain_rows(text: str, header: list[str]) -> NDArray[np.float64] | None:
    """The rows of a well-formed CSV body, read by NumPy's C reader (200k rows in 0.5 s, without
    a Python string per cell); None when anything is off, for :func:`_parse_rows` to name it."""
    if not text.partition("\n")[2].strip():
        return None
    try:
        values = np.loadtxt(io.StringIO(text), delimiter=",", skiprows=1, comments=None, ndmin=2)
    except ValueError:  # a bad cell (NumPy's reader refuses '-0_002', as it should), a ragged row
        return None
    ok = values.shape[0] > 0 and values.shape[1] == len(header)
    return values if ok and np.all(np.isfinite(values[:, : _first_keypoint_column(header)])) else None


def _parse_rows(path: Path, header: list[str], body: list[list[str]]) -> NDArray[np.float64]:
    values = np.empty((len(body), len(header)))
    for i, row in enumerate(body):
        if len(row) != len(header):
            msg = f"{path}: row {i + 2} has {len(row)} fields, expected {len(header)}"
            raise DemoFormatError(msg)
        try:
            values[i] = [float(cell) for cell in row]
            if any("_" in cell for cell in row):  # float() reads -0_002 as -2
                raise ValueError
        except ValueError:
            msg = f"{path}: row {i + 2}: expected numbers, got {','.join(row)[:60]!r}"
            raise DemoFormatError(msg) from None
    bad = np.argwhere(~np.isfinite(values[:, : _first_keypoint_column(header)]))
    if len(bad):  # a keypoint that is not finite is missing: the hygiene step drops its frame
        row, col = bad[0]
        msg = f"{path}: row {row + 2}, field '{header[col]}': expected a finite number, got NaN/Inf"
        raise DemoFormatError(msg)
    return values


def _first_keypoint_column(header: list[str]) -> int:
    return 2 if len(header) > 1 and header[1] == "label" else 1


def _labels(path: Path | str, raw: NDArray) -> NDArray[np.int64]:
    raw = _real(path, "label", raw)
    if np.any(raw != np.round(raw)) or np.any(raw < 0):
        msg = f"{path}: field 'label': expected non-negative integers"
        raise DemoFormatError(msg)
    return raw.astype(np.int64)


def _validate(demo: Demonstration) -> None:
    src = demo.source
    t, keypoints = demo.t, demo.keypoints
    _check_shapes(src, t, keypoints, demo.labels)
    _check_times(src, t)  # a cleaned demonstration: one frame per time
    if not np.all(np.isfinite(keypoints)):
        msg = f"{src}: field 'keypoints': expected finite numbers, got NaN/Inf"
        raise DemoFormatError(msg)


def _check_shapes(src: str, t: NDArray, keypoints: NDArray, labels: NDArray | None) -> None:
    _check_times(src, t, strictly_increasing=False)
    if keypoints.ndim != 3 or keypoints.shape[0] != len(t) or keypoints.shape[2] != 3:
        msg = f"{src}: field 'keypoints': expected shape ({len(t)}, K, 3), got {keypoints.shape}"
        raise DemoFormatError(msg)
    if keypoints.shape[1] == 2:
        msg = f"{src}: field 'keypoints': 2 keypoints give neither a position nor a pose, expected 1 or >= 3"
        raise DemoFormatError(msg)
    if labels is not None and labels.shape != t.shape:
        msg = f"{src}: field 'labels': expected shape {t.shape}, got {labels.shape}"
        raise DemoFormatError(msg)


def _check_times(src: str, t: NDArray[np.float64], *, strictly_increasing: bool = True) -> None:
    if t.ndim != 1 or len(t) < 2:
        msg = f"{src}: field 't': expected shape (N,) with N >= 2, got {t.shape}"
        raise DemoFormatError(msg)
    if not np.all(np.isfinite(t)):
        msg = f"{src}: field 't': expected finite numbers, got NaN/Inf"
        raise DemoFormatError(msg)
    steps = np.diff(t)
    if strictly_increasing and np.any(steps <= 0):
        i = int(np.argmax(steps <= 0))
        msg = f"{src}: field 't': expected strictly increasing times, t[{i + 1}]={t[i + 1]} after {t[i]}"
        raise DemoFormatError(msg)
