"""The RGB-D camera: pixels and depth to 3-D points and back, depth sampling, its JSON file.

Conventions (those of OpenCV, ROS ``*_optical_frame`` and the RealSense SDK): a pixel
``(u, v)`` [px] counts right and down from the centre of the top-left pixel; the camera's
optical frame has x right, y down and z forward along the optical axis; *depth* is a point's z
in that frame [m] (what a depth image aligned to the colour image stores), not its range along
the ray. Lens distortion is OpenCV's model: ``distortion`` holds its coefficients in OpenCV's
order ``(k1, k2, p1, p2[, k3[, k4, k5, k6[, s1, s2, s3, s4[, tx, ty]]]])`` (ROS ``plumb_bob`` is
the 5-vector, ``rational_polynomial`` the 8-vector); pixels are undistorted before they are
lifted and distorted when points are projected (with OpenCV, the ``[vision]`` extra, unless every
coefficient is 0, as a RealSense D435's colour stream reports).

Camera file (versioned JSON, ``save``/``load``)::

    {"format": "contactlearn.camera", "version": 2,
     "fx": 615.3, "fy": 615.1, "cx": 322.4, "cy": 241.7, "width": 640, "height": 480,
     "distortion": [0.1, -0.2, 0.0, 0.0, 0.05],
     "T_camera_in_base": [[...], [...], [...], [0, 0, 0, 1]]}

``width``/``height``, ``distortion`` (new in version 2; version 1 files, without it, still
load), ``T_camera_in_base`` (the optical frame in the robot base frame, 4x4) and
``T_camera_in_tcp`` (in the robot's TCP frame: the hand-eye calibration of a wrist camera) are
optional; a camera on a moving wrist gets its pose per frame from the keypoints file, as
``T_camera_in_base`` or as the robot's ``T_tcp_in_base`` (then composed with ``T_camera_in_tcp``).
"""

from __future__ import annotations

import json
import os
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from . import checks
from .errors import CameraFormatError, ContactLearnError
from .fileio import read_json, write_text_atomic
from .geometry import check_pose

Array = NDArray[np.float64]

FORMAT = "contactlearn.camera"
VERSION = 2
#: How many coefficients an OpenCV distortion vector may have.
DISTORTION_LENGTHS = (4, 5, 8, 12, 14)
#: The fields a camera file may have.
FIELDS = frozenset(
    {"format", "version", "fx", "fy", "cx", "cy", "width", "height", "distortion", "T_camera_in_base",
     "T_camera_in_tcp"}
)  # fmt: skip
#: Undistortion iterates OpenCV's inverse of the distortion to this change [normalized units]
#: (1e-12 of the focal length: far below a pixel), or 100 times (OpenCV's default stops at 5).
_UNDISTORT_CRITERIA = (3, 100, 1e-12)  # cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS


@dataclass(frozen=True)
class PinholeCamera:
    """A pinhole camera: focal lengths and principal point [px], optional image size and pose.

    Attributes
    ----------
    fx, fy : float [px]
        Focal lengths.
    cx, cy : float [px]
        Principal point.
    width, height : int or None [px]
        Image size; pixels outside it have no depth.
    distortion : (4,), (5,), (8,), (12,) or (14,) OpenCV distortion coefficients, or None (none).
    T_camera_in_base : (4, 4) optical frame in base frame [m], or None when given per frame.
    T_camera_in_tcp : (4, 4) optical frame in the TCP frame [m] (a wrist camera), or None.
    """

    fx: float
    fy: float
    cx: float
    cy: float
    width: int | None = None
    height: int | None = None
    T_camera_in_base: Array | None = None
    T_camera_in_tcp: Array | None = None
    distortion: Array | None = None

    def __post_init__(self) -> None:
        for name, check, what in (
            ("fx", checks.positive, "a positive focal length [px]"),
            ("fy", checks.positive, "a positive focal length [px]"),
            ("cx", checks.finite, "a finite principal point [px]"),
            ("cy", checks.finite, "a finite principal point [px]"),
        ):
            object.__setattr__(self, name, _checked(check, name, getattr(self, name), what))
        for name in ("width", "height"):
            if getattr(self, name) is not None:
                size = _checked(checks.positive_int, name, getattr(self, name), "a positive integer [px]")
                object.__setattr__(self, name, size)
        for name in ("T_camera_in_base", "T_camera_in_tcp"):
            if getattr(self, name) is not None:
                try:
                    pose = check_pose(checks.real_array(getattr(self, name)), name=name)
                except ValueError as error:
                    msg = f"camera: field '{name}': {str(error).removeprefix(name + ': ')}"
                    raise CameraFormatError(msg) from None
                object.__setattr__(self, name, pose)
        if self.distortion is not None:
            object.__setattr__(self, "distortion", _check_distortion(self.distortion))

    @property
    def matrix(self) -> Array:
        """(3, 3) the camera matrix K [px]."""
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    @property
    def distorted(self) -> bool:
        """Whether the lens distortion is other than none (some coefficient is not 0)."""
        return self.distortion is not None and bool(np.any(self.distortion != 0.0))

    def undistort(self, pixels: ArrayLike) -> Array:
        """The pixels an ideal pinhole camera with the same K would have seen.

        Parameters
        ----------
        pixels : (..., 2) [px] as the (distorting) camera saw them; NaN stays NaN

        Returns
        -------
        (..., 2) [px]
        """
        uv = np.asarray(pixels, dtype=np.float64)
        if not self.distorted:
            return uv
        cv2 = import_cv2("undistorting the pixels of a camera with lens distortion")
        flat = uv.reshape(-1, 2)
        ok = np.all(np.isfinite(flat), axis=1)
        out = np.full_like(flat, np.nan)
        if ok.any():
            src = np.ascontiguousarray(flat[ok]).reshape(-1, 1, 2)
            out[ok] = cv2.undistortImagePoints(src, self.matrix, self.distortion, None,
                                               _UNDISTORT_CRITERIA).reshape(-1, 2)  # fmt: skip
        return out.reshape(uv.shape)

    def lift(self, pixels: ArrayLike, depth: ArrayLike) -> Array:
        """Back-project pixels with their depth into the optical frame.

        Parameters
        ----------
        pixels : (..., 2) [px] as the camera saw them (undistorted here)
        depth : (...) [m], z in the optical frame; 0, negative or NaN: no depth

        Returns
        -------
        (..., 3) points in the optical frame [m]; NaN where there is no depth.
        """
        uv = self.undistort(pixels)
        z = np.asarray(depth, dtype=np.float64)
        with np.errstate(invalid="ignore"):
            z = np.where(z > 0.0, z, np.nan)
        x = (uv[..., 0] - self.cx) / self.fx * z
        y = (uv[..., 1] - self.cy) / self.fy * z
        return np.stack([x, y, z], axis=-1)

    def project(self, points: ArrayLike) -> tuple[Array, Array]:
        """Project points of the optical frame to pixels.

        Parameters
        ----------
        points : (..., 3) optical frame [m], in front of the camera (z > 0)

        Returns
        -------
        pixels : (..., 2) [px], with the lens distortion
        depth : (...) [m]
        """
        p = np.asarray(points, dtype=np.float64)
        z = p[..., 2]
        if not self.distorted:
            uv = np.stack([self.fx * p[..., 0] / z + self.cx, self.fy * p[..., 1] / z + self.cy], axis=-1)
            return uv, z
        cv2 = import_cv2("projecting through a camera with lens distortion")
        flat = p.reshape(-1, 3)
        normalized = np.column_stack([flat[:, :2] / flat[:, 2:], np.ones(len(flat))])  # at z = 1
        uv, _ = cv2.projectPoints(normalized, np.zeros(3), np.zeros(3), self.matrix, self.distortion)
        return uv.reshape(*p.shape[:-1], 2), z

    def inside(self, pixels: ArrayLike) -> NDArray[np.bool_]:
        """(...) True where a pixel (..., 2) [px] lies on the image (everywhere if no size)."""
        uv = np.asarray(pixels, dtype=np.float64)
        ok = np.all(np.isfinite(uv), axis=-1)
        if self.width is not None and self.height is not None:
            with np.errstate(invalid="ignore"):
                ok &= (uv[..., 0] > -0.5) & (uv[..., 0] < self.width - 0.5)
                ok &= (uv[..., 1] > -0.5) & (uv[..., 1] < self.height - 0.5)
        return ok

    def to_dict(self) -> dict[str, Any]:
        data: dict[str, Any] = {"format": FORMAT, "version": VERSION, "fx": self.fx, "fy": self.fy,
                                "cx": self.cx, "cy": self.cy}  # fmt: skip
        if self.width is not None:
            data["width"], data["height"] = self.width, self.height
        if self.distortion is not None:
            data["distortion"] = self.distortion.tolist()
        for name in ("T_camera_in_base", "T_camera_in_tcp"):
            if getattr(self, name) is not None:
                data[name] = getattr(self, name).tolist()
        return data

    def save(self, path: str | os.PathLike[str]) -> None:
        """Write the camera file (atomically)."""
        write_text_atomic(Path(path), json.dumps(self.to_dict(), indent=1) + "\n")

    @classmethod
    def load(cls, path: str | os.PathLike[str]) -> PinholeCamera:
        """Read a camera file; a wrong format, a newer version or a bad field names the field."""
        data = read_json(path, CameraFormatError, what="a camera JSON file")
        try:
            return cls.from_dict(data)
        except CameraFormatError as error:
            msg = f"{path}: {str(error).removeprefix('camera: ')}"
            raise CameraFormatError(msg) from None

    @classmethod
    def from_dict(cls, data: Any) -> PinholeCamera:
        if not isinstance(data, dict) or data.get("format") != FORMAT:
            found = data.get("format") if isinstance(data, dict) else type(data).__name__
            msg = f"camera: field 'format': expected {FORMAT!r}, got {found!r}"
            raise CameraFormatError(msg)
        version = data.get("version")
        if isinstance(version, bool) or not isinstance(version, int) or not 1 <= version <= VERSION:
            msg = f"camera: field 'version': expected an integer 1..{VERSION}, got {checks.short(version)}"
            raise CameraFormatError(msg)
        unknown = sorted(set(data) - FIELDS)
        if unknown:
            msg = f"camera: field '{unknown[0]}': unknown (expected some of {', '.join(sorted(FIELDS))})"
            raise CameraFormatError(msg)
        missing = [key for key in ("fx", "fy", "cx", "cy") if key not in data]
        if missing:
            msg = f"camera: field '{missing[0]}': missing (expected fx, fy, cx, cy [px])"
            raise CameraFormatError(msg)
        if ("width" in data) != ("height" in data):
            msg = "camera: field 'width'/'height': expected both or neither"
            raise CameraFormatError(msg)
        return cls(data["fx"], data["fy"], data["cx"], data["cy"], data.get("width"), data.get("height"),
                   data.get("T_camera_in_base"), data.get("T_camera_in_tcp"),
                   data.get("distortion"))  # fmt: skip


def import_cv2(purpose: str):
    """The ``cv2`` module (OpenCV), or a one-line error saying what needs it and how to get it."""
    try:
        import cv2
    except ImportError:
        msg = f"{purpose} needs OpenCV: install contactlearn[vision] (opencv-python-headless)"
        raise ContactLearnError(msg) from None
    return cv2


def _checked(check: Any, name: str, value: Any, what: str) -> Any:
    try:
        return check(name, value)
    except ValueError:
        msg = f"camera: field '{name}': expected {what}, got {checks.short(value)}"
        raise CameraFormatError(msg) from None


def _check_distortion(value: Any) -> Array:
    try:
        coefficients = checks.real_array(value)
    except ValueError:
        coefficients = np.full(1, np.nan)
    if (
        coefficients.ndim != 1
        or len(coefficients) not in DISTORTION_LENGTHS
        or not np.all(np.isfinite(coefficients))
    ):
        lengths = ", ".join(map(str, DISTORTION_LENGTHS[:-1])) + f" or {DISTORTION_LENGTHS[-1]}"
        msg = (f"camera: field 'distortion': expected {lengths} finite OpenCV coefficients "
               f"(k1, k2, p1, p2[, k3...]), got {checks.short(value)}")  # fmt: skip
        raise CameraFormatError(msg)
    return coefficients


def camera_looking_at(eye: ArrayLike, target: ArrayLike, *, up: ArrayLike = (0.0, 0.0, 1.0)) -> Array:
    """The optical frame of a camera at ``eye`` looking at ``target``, ``up`` up in the image.

    Parameters
    ----------
    eye, target : (3,) base frame [m]
    up : (3,) base-frame direction that appears upwards in the image (not along the view)

    Returns
    -------
    (4, 4) optical frame (x right, y down, z forward) in the base frame [m]
    """
    eye, target, up = (np.asarray(v, dtype=np.float64) for v in (eye, target, up))
    forward = target - eye
    forward /= np.linalg.norm(forward)
    down = (up @ forward) * forward - up
    if np.linalg.norm(down) < 1e-9:
        msg = "camera_looking_at: 'up' is along the view direction"
        raise ValueError(msg)
    down /= np.linalg.norm(down)
    T = np.eye(4)
    T[:3, :3] = np.column_stack([np.cross(down, forward), down, forward])
    T[:3, 3] = eye
    return T


def depth_at(
    depth_images: ArrayLike,
    pixels: ArrayLike,
    *,
    radius: int = 2,
    surface_tolerance: float | None = None,
    max_spread: float | None = None,
) -> Array:
    """Depth of keypoints read from depth images: the median of the valid depths in a window.

    The window of ``(2 radius + 1)²`` pixels around each keypoint's nearest pixel ignores holes
    (0, negative or NaN), so a keypoint on an edge or a speckle keeps the object's depth.

    Parameters
    ----------
    depth_images : (N, H, W) [m], aligned to the image the pixels come from
    pixels : (N, K, 2) [px]
    radius : int [px], >= 0
    surface_tolerance : [m] or None
        Only the depths within this of the keypoint's own pixel count, and that pixel must
        have one: a window on a small target straddles edges (a hand or handle in front, the
        background behind), and its median over both surfaces would be on neither.
    max_spread : [m] or None
        A window whose valid depths span more than this gives NaN: it straddles an edge, and
        where the target is partly hidden (a finger in front) its own pixel may be on either
        surface. For a target nothing else checks (a lone keypoint, no rigid fit to fail).

    Returns
    -------
    (N, K) [m]; NaN where the window holds no valid depth or the pixel is off the image.
    """
    images = np.asarray(depth_images, dtype=np.float64)
    uv = np.asarray(pixels, dtype=np.float64)
    n, height, width = images.shape
    offsets = np.arange(-radius, radius + 1)
    with np.errstate(invalid="ignore"):
        centre = np.where(np.isfinite(uv), np.rint(uv), -1e9).astype(np.int64)
    on_image = (centre[..., 0] >= 0) & (centre[..., 0] < width)
    on_image &= (centre[..., 1] >= 0) & (centre[..., 1] < height)
    cols = centre[..., 0, None, None] + offsets[None, :]  # (N, K, 1, S)
    rows = centre[..., 1, None, None] + offsets[:, None]  # (N, K, S, 1)
    inside = (cols >= 0) & (cols < width) & (rows >= 0) & (rows < height)
    frame = np.arange(n)[:, None, None, None]
    window = images[frame, np.clip(rows, 0, height - 1), np.clip(cols, 0, width - 1)]
    with np.errstate(invalid="ignore"):
        window = np.where(inside & (window > 0.0), window, np.nan)  # (N, K, S, S)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # an all-NaN window gives NaN, as documented
        spread = np.nanmax(window, axis=(-2, -1)) - np.nanmin(window, axis=(-2, -1))
        if surface_tolerance is not None:
            own = window[..., radius, radius]  # (N, K): the keypoint's pixel (NaN: a hole)
            window = np.where(np.abs(window - own[..., None, None]) <= surface_tolerance, window, np.nan)
        depth = np.nanmedian(window.reshape(*uv.shape[:2], -1), axis=-1)
        if max_spread is not None:
            depth[spread > max_spread] = np.nan
    return np.where(on_image, depth, np.nan)
