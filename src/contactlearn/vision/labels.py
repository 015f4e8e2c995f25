"""Semi-automatic labels: keypoints marked in one or two views become labels in every view.

The robot collects views of the still object (colour, depth, the camera pose of each view from
its TCP and the hand-eye calibration). A person marks the keypoints' pixels in one view (or two):
a keypoint marked once is lifted to 3-D with that view's depth, one marked twice or more is
triangulated from its rays; the 3-D keypoints are projected into every view, and a keypoint is
hidden in a view where the depth image shows something in front of it.

Keypoints on spherical markers (the simulator's, or a real object's) have their centre
``marker_radius`` behind the surface the depth camera sees; lifting adds it along the ray, and
the visibility test allows for it.

Marks file (versioned JSON; a keypoint not marked in a view is ``null``)::

    {"format": "contactlearn.marks", "version": 1, "keypoints": ["kp0", "kp1"],
     "views": [{"frame": 12, "pixels": [[211.5, 140.2], null]}]}

A training set (NPZ, no pickles): ``images`` (N, H, W, 3) uint8, ``pixels`` (N, K, 2) [px],
``visible`` (N, K) bool, ``keypoints`` (K,) names, ``points`` (K, 3) base [m].
"""

from __future__ import annotations

import json
import os
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..camera import PinholeCamera, depth_at
from ..errors import DemoFormatError, ImageFormatError
from ..fileio import atomic_output, read_json, write_text_atomic
from ..geometry import invert_pose, transform_points
from ..keypoints import camera_poses
from .recordings import RGBDRecording

MARKS_FORMAT = "contactlearn.marks"
MARKS_VERSION = 1


@dataclass(frozen=True)
class Marks:
    """Keypoints marked by hand: per marked frame, (K, 2) pixels [px], NaN where not marked."""

    keypoints: tuple[str, ...]
    views: dict[int, NDArray[np.float64]]

    def save(self, path: str | os.PathLike[str]) -> None:
        views = [{"frame": int(f), "pixels": [None if np.isnan(p).any() else [float(p[0]), float(p[1])]
                                              for p in pixels]}
                 for f, pixels in sorted(self.views.items())]  # fmt: skip
        document = {"format": MARKS_FORMAT, "version": MARKS_VERSION, "keypoints": list(self.keypoints),
                    "views": views}  # fmt: skip
        write_text_atomic(Path(path), json.dumps(document, indent=1) + "\n")

    @classmethod
    def load(cls, path: str | os.PathLike[str]) -> Marks:
        """Read a marks file; a wrong format, version or field is a one-line error naming it."""
        data = read_json(path, DemoFormatError, what="a marks JSON file")
        if not isinstance(data, dict) or data.get("format") != MARKS_FORMAT:
            found = data.get("format") if isinstance(data, dict) else type(data).__name__
            msg = f"{path}: field 'format': expected {MARKS_FORMAT!r}, got {found!r}"
            raise DemoFormatError(msg)
        if data.get("version") != MARKS_VERSION:
            msg = f"{path}: field 'version': expected {MARKS_VERSION}, got {data.get('version')!r}"
            raise DemoFormatError(msg)
        names = data.get("keypoints")
        if not isinstance(names, list) or not names or not all(isinstance(n, str) for n in names):
            msg = f"{path}: field 'keypoints': expected a list of names"
            raise DemoFormatError(msg)
        views: dict[int, NDArray[np.float64]] = {}
        for i, view in enumerate(data.get("views") or []):
            views[_frame_of(view, i, path)] = _pixels_of(view, i, len(names), path)
        if not views:
            msg = f"{path}: field 'views': expected at least one marked view"
            raise DemoFormatError(msg)
        return cls(tuple(names), views)


def _frame_of(view: Any, i: int, path: Any) -> int:
    frame = view.get("frame") if isinstance(view, dict) else None
    if not isinstance(frame, int) or isinstance(frame, bool) or frame < 0:
        msg = f"{path}: views[{i}].frame: expected a frame index >= 0, got {frame!r}"
        raise DemoFormatError(msg)
    return frame


def _pixels_of(view: dict, i: int, k: int, path: Any) -> NDArray[np.float64]:
    pixels = view.get("pixels")
    if not isinstance(pixels, list) or len(pixels) != k:
        msg = f"{path}: views[{i}].pixels: expected {k} entries ([u, v] or null), one per keypoint"
        raise DemoFormatError(msg)
    out = np.full((k, 2), np.nan)
    for j, p in enumerate(pixels):
        if p is None:
            continue
        if not (isinstance(p, list) and len(p) == 2 and all(isinstance(x, (int, float)) for x in p)):
            msg = f"{path}: views[{i}].pixels[{j}]: expected [u, v] [px] or null, got {p!r}"
            raise DemoFormatError(msg)
        out[j] = p
    return out


@dataclass(frozen=True)
class TrainingSet:
    """Views with their keypoints' pixels and visibility.

    Attributes
    ----------
    images : (N, H, W, 3) uint8
    pixels : (N, K, 2) [px] the keypoints projected into each view
    visible : (N, K) bool: on the image, and nothing in front of it
    names : (K,) keypoint names
    points : (K, 3) base [m] the keypoints in 3-D (from the marks)
    source : where the views came from
    """

    images: NDArray[np.uint8]
    pixels: NDArray[np.float64]
    visible: NDArray[np.bool_]
    names: tuple[str, ...]
    points: NDArray[np.float64]
    source: str = "<array>"

    @property
    def n_views(self) -> int:
        return len(self.images)

    @property
    def n_keypoints(self) -> int:
        return len(self.names)

    def save(self, path: str | os.PathLike[str]) -> None:
        """Write as NPZ (atomically)."""
        with atomic_output(path) as tmp:
            np.savez_compressed(tmp, images=self.images, pixels=self.pixels, visible=self.visible,
                                keypoints=np.array(self.names), points=self.points)  # fmt: skip

    @classmethod
    def load(cls, path: str | os.PathLike[str]) -> TrainingSet:
        try:
            with np.load(path, allow_pickle=False) as npz:
                arrays = {key: npz[key] for key in ("images", "pixels", "visible", "keypoints", "points")}
        except (OSError, ValueError, KeyError) as error:
            msg = f"{path}: cannot read a training set (an NPZ of images, pixels, visible, ...: {error})"
            raise ImageFormatError(msg) from None
        images, pixels = arrays["images"], arrays["pixels"]
        n, k = len(images), len(arrays["keypoints"])
        if (
            images.ndim != 4
            or images.dtype != np.uint8
            or pixels.shape != (n, k, 2)
            or arrays["visible"].shape != (n, k)
        ):
            msg = (f"{path}: expected images (N, H, W, 3) uint8, pixels (N, K, 2), visible (N, K); got "
                   f"{images.shape}, {pixels.shape}")  # fmt: skip
            raise ImageFormatError(msg)
        return cls(images, pixels.astype(np.float64), arrays["visible"].astype(bool),
                   tuple(str(x) for x in arrays["keypoints"]), arrays["points"].astype(np.float64),
                   str(path))  # fmt: skip


def marker_depth(camera: PinholeCamera, pixels: NDArray, surface: NDArray, radius: float) -> NDArray:
    """(...) [m] depth of a spherical marker's centre from the surface depth at its pixel.

    Parameters
    ----------
    pixels : (..., 2) [px] where the marker's centre is seen
    surface : (...) [m] the depth image's depth there (z of the sphere's front on that ray)
    radius : [m] the marker's radius (0: the keypoint is on the surface)
    """
    ray = camera.lift(pixels, np.ones(np.shape(pixels)[:-1]))  # z = 1
    return surface + radius / np.linalg.norm(ray, axis=-1)


def detected_depth(
    camera: PinholeCamera,
    pixels: NDArray,
    depth_images: NDArray,
    *,
    marker_radius: float = 0.0,
    depth_radius: int = 2,
    surface_tolerance: float | None = None,
    max_spread: float | None = None,
) -> NDArray[np.float64]:
    """(N, K) [m] depth of detected keypoints (N, K, 2) [px] from depth images (N, H, W) [m]:
    the window median (:func:`~contactlearn.camera.depth_at`; with ``surface_tolerance`` [m],
    of the depths on the detection's own surface; NaN where the window spans more than
    ``max_spread`` [m]), plus ``marker_radius`` along the ray; NaN where there is none."""
    surface = depth_at(depth_images, pixels, radius=depth_radius, surface_tolerance=surface_tolerance,
                       max_spread=max_spread)  # fmt: skip
    return marker_depth(camera, pixels, surface, marker_radius)


def off_track(
    t: NDArray[np.float64], points: NDArray[np.float64], *, max_speed: float = 2.0, window: float = 0.25
) -> NDArray[np.bool_]:
    """(N, K) which detections lie where the keypoint cannot be: farther than ``max_speed``
    [m/s] x ``window`` [s] from the median of its own positions within ``window`` of the frame.

    A detector fooled by something else while the keypoint is hidden (a corner of the image, a
    patch of the same colour) puts it far off its path for a few frames; the median over
    ``2 window`` holds the path as long as fewer than half its frames are fooled.

    Parameters
    ----------
    t : (N,) [s] increasing
    points : (N, K, 3) [m] the lifted detections, any one frame (NaN: none)
    max_speed : [m/s] faster than a demonstrator moves an object (hand speeds in careful
        manipulation stay below ~1.5 m/s)
    window : [s] half the window
    """
    t = np.asarray(t, dtype=float)
    points = np.asarray(points, dtype=float)
    start, stop = np.searchsorted(t, t - window), np.searchsorted(t, t + window, side="right")
    median = np.full_like(points, np.nan)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # a window without a detection: NaN
        for i, (a, b) in enumerate(zip(start, stop, strict=True)):
            median[i] = np.nanmedian(points[a:b], axis=0)
    with np.errstate(invalid="ignore"):
        return np.linalg.norm(points - median, axis=-1) > max_speed * window


def keypoints_from_marks(
    recording: RGBDRecording,
    camera: PinholeCamera,
    marks: Marks,
    *,
    marker_radius: float = 0.0,
    depth_radius: int = 2,
) -> NDArray[np.float64]:
    """(K, 3) base [m] the marked keypoints in 3-D.

    A keypoint marked in one view is lifted with that view's depth (median of the valid depths
    in a ``2 depth_radius + 1`` window, plus ``marker_radius`` along the ray); one marked in two
    or more views is the point nearest all their rays (least squares), no depth needed.
    """
    src = recording.source
    poses = camera_poses(recording, camera)
    frames = sorted(marks.views)
    bad = [f for f in frames if f >= recording.n_frames]
    if bad:
        msg = f"{src}: marked frame {bad[0]}, but the recording has {recording.n_frames} frames"
        raise DemoFormatError(msg)
    if len(marks.keypoints) == 0:
        msg = "marks: no keypoints"
        raise DemoFormatError(msg)
    pixels = np.stack([marks.views[f] for f in frames])  # (M, K, 2)
    points = np.full((len(marks.keypoints), 3), np.nan)
    for j, name in enumerate(marks.keypoints):
        marked = np.flatnonzero(np.all(np.isfinite(pixels[:, j]), axis=-1))
        if len(marked) == 0:
            msg = f"marks: keypoint {name!r} is not marked in any view"
            raise DemoFormatError(msg)
        if len(marked) >= 2:
            points[j] = _triangulate(camera, pixels[marked, j], poses[[frames[m] for m in marked]])
            continue
        frame, uv = frames[marked[0]], pixels[marked[0], j]
        if recording.depth is None:
            msg = f"{src}: keypoint {name!r} is marked in one view and there is no depth; mark it in two"
            raise DemoFormatError(msg)
        surface = depth_at(recording.depth[frame][None], uv[None, None], radius=depth_radius)[0, 0]
        if not np.isfinite(surface):
            msg = f"{src}: frame {frame}: no depth at keypoint {name!r} ({uv[0]:.1f}, {uv[1]:.1f} px)"
            raise DemoFormatError(msg)
        z = marker_depth(camera, uv, surface, marker_radius)
        points[j] = transform_points(poses[frame], camera.lift(uv, z))
    return points


def _triangulate(camera: PinholeCamera, pixels: NDArray, poses: NDArray) -> NDArray[np.float64]:
    """(3,) base [m] nearest the rays through ``pixels`` (M, 2) of cameras at ``poses`` (M, 4, 4)."""
    directions = camera.lift(pixels, np.ones(len(pixels)))
    directions = np.einsum("mij,mj->mi", poses[:, :3, :3], directions)
    directions /= np.linalg.norm(directions, axis=-1, keepdims=True)
    projector = np.eye(3)[None] - directions[:, :, None] * directions[:, None, :]
    A, b = projector.sum(axis=0), np.einsum("mij,mj->i", projector, poses[:, :3, 3])
    return np.linalg.solve(A, b)


def label_views(
    recording: RGBDRecording,
    camera: PinholeCamera,
    marks: Marks,
    *,
    marker_radius: float = 0.0,
    occlusion_margin: float = 0.01,
    depth_radius: int = 2,
) -> TrainingSet:
    """Project the marked keypoints into every view of ``recording``: a training set.

    Parameters
    ----------
    recording : views of the still object, with their camera poses (``T_camera_in_base``, or
        ``T_tcp_in_base`` and the camera's ``T_camera_in_tcp``) and, for the visibility test and
        single-view marks, depth
    camera : the intrinsics (and the camera pose or hand-eye transform)
    marks : the marked pixels (:class:`Marks`)
    marker_radius : [m] keypoints sit at the centres of spherical markers this large (0: on the
        surface)
    occlusion_margin : [m] a keypoint is hidden where the depth image sees a surface more than
        this in front of it (allow for the depth noise); a hole in the depth image hides nothing
    depth_radius : [px] half-width of the window depths are read in (:func:`~contactlearn.camera.depth_at`)
    """
    points = keypoints_from_marks(
        recording, camera, marks, marker_radius=marker_radius, depth_radius=depth_radius
    )
    poses = camera_poses(recording, camera)
    in_camera = transform_points(invert_pose(poses)[:, None], points[None])  # (N, K, 3)
    pixels, z = camera.project(in_camera)
    visible = camera.inside(pixels) & (z > 0)
    if recording.depth is not None:
        seen = depth_at(
            recording.depth, np.where(visible[..., None], pixels, np.nan), radius=min(depth_radius, 1)
        )
        front = marker_depth(camera, pixels, np.zeros_like(z), -marker_radius) + z  # the marker's front
        with np.errstate(invalid="ignore"):
            visible &= ~(seen < front - occlusion_margin)
    return TrainingSet(recording.rgb, pixels, visible, marks.keypoints, points, recording.source)
