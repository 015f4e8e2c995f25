"""Keypoints -> 3-D -> object poses.

Pixels and depth from an RGB-D camera are lifted to base-frame keypoints first
(:func:`lift_keypoints`; frames where a keypoint has no depth are dropped). One keypoint gives
a position (identity orientation); three or more rigid keypoints give an SE(3) pose by Kabsch
against a reference keypoint set, with the object origin at the keypoints' mean. Frames whose
keypoints deviate from the rigid fit by more than ``max_deviation`` are dropped.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .camera import PinholeCamera, depth_at
from .demonstration import Demonstration, ImageKeypoints
from .errors import CameraFormatError, DemoFormatError
from .geometry import check_poses, kabsch, poses_from_positions, transform_points

PoseKind = Literal["position", "pose"]

#: How many evenly spaced frames are tried as the reference keypoint set, scored on how many
#: of (at most) ``_SCORING_FRAMES`` evenly spaced frames they keep.
_REFERENCE_CANDIDATES = 60
_SCORING_FRAMES = 120


@dataclass(frozen=True)
class KeypointPoses:
    """Object poses recovered from keypoints.

    Attributes
    ----------
    poses : (M, 4, 4) ndarray
        Object pose in the base frame [m] of each kept frame.
    kept : (N,) bool ndarray
        Which input frames were kept (M of them).
    reference : (K, 3) ndarray [m]
        Keypoints in the object frame (centred at their mean).
    deviation : (N,) ndarray [m]
        Largest distance of a keypoint from its rigid fit, per input frame (0 for K = 1).
    pose_kind : "position" or "pose"
    """

    poses: NDArray[np.float64]
    kept: NDArray[np.bool_]
    reference: NDArray[np.float64]
    deviation: NDArray[np.float64]
    pose_kind: PoseKind

    @property
    def n_dropped(self) -> int:
        return int(np.count_nonzero(~self.kept))


@dataclass(frozen=True)
class LiftedKeypoints:
    """Keypoints lifted from pixels and depth into the base frame.

    Attributes
    ----------
    demo : Demonstration
        The frames where every keypoint has depth: keypoints (M, K, 3) in the base frame [m].
    kept : (N,) bool ndarray
        Which image frames those are (M of them).
    depth : (N, K) ndarray [m]
        The depth used per keypoint (z in the optical frame); NaN where there was none.
    """

    demo: Demonstration
    kept: NDArray[np.bool_]
    depth: NDArray[np.float64]

    @property
    def n_dropped(self) -> int:
        return int(np.count_nonzero(~self.kept))


def lift_keypoints(image: ImageKeypoints, camera: PinholeCamera, *, depth_radius: int = 2) -> LiftedKeypoints:
    """Lift image keypoints to 3-D in the robot base frame.

    Parameters
    ----------
    image : ImageKeypoints
        Pixels (N, K, 2) [px] with depth (N, K) [m] or depth images (N, H, W) [m].
    camera : PinholeCamera
        Intrinsics and, unless ``image`` gives the camera pose per frame, ``T_camera_in_base``.
        The camera pose comes from exactly one of: the camera's ``T_camera_in_base``, the
        image's ``T_camera_in_base``, or the image's ``T_tcp_in_base`` composed with the
        camera's ``T_camera_in_tcp`` (a wrist camera on a moving robot).
    depth_radius : int [px]
        Half-width of the window a keypoint's depth is read from in a depth image (its median,
        holes ignored; see :func:`camera.depth_at`).

    Returns
    -------
    LiftedKeypoints
        A frame is dropped when a keypoint has no depth, NaN pixels or lies off the image.
    """
    src = image.source
    T = camera_poses(image, camera)
    depth = image.depth
    if depth is None:
        depth = depth_at(image.depth_images, image.pixels, radius=depth_radius)
    depth = np.where(camera.inside(image.pixels), depth, np.nan)
    in_camera = camera.lift(image.pixels, depth)  # (N, K, 3) optical frame
    in_base = transform_points(T[:, None], in_camera)
    kept = np.all(np.isfinite(in_base), axis=(1, 2))
    if kept.sum() < 2:
        msg = (f"{src}: only {int(kept.sum())} of {image.n_frames} frames have depth for every "
               "keypoint; expected at least 2")  # fmt: skip
        raise DemoFormatError(msg)
    labels = None if image.labels is None else image.labels[kept]
    demo = Demonstration(image.t[kept], in_base[kept], labels, src)
    return LiftedKeypoints(demo, kept, in_camera[..., 2])  # the depth used: NaN where none


def camera_poses(image: ImageKeypoints, camera: PinholeCamera) -> NDArray[np.float64]:
    """(N, 4, 4) optical frame in base [m], from exactly one of the three sources.

    ``image`` is anything with ``source``, ``n_frames``, ``T_camera_in_base`` and ``T_tcp_in_base``
    (:class:`ImageKeypoints`, or a :class:`~contactlearn.vision.recordings.RGBDRecording`).
    """
    src = image.source
    sources = {}
    if camera.T_camera_in_base is not None:
        sources["the camera file's 'T_camera_in_base'"] = np.broadcast_to(camera.T_camera_in_base,
                                                                         (image.n_frames, 4, 4))  # fmt: skip
    if image.T_camera_in_base is not None:
        per_frame = _checked(image.T_camera_in_base, src, "T_camera_in_base")
        sources["the keypoints file's 'T_camera_in_base'"] = per_frame
    if image.T_tcp_in_base is not None:
        if camera.T_camera_in_tcp is None:
            msg = (f"{src}: field 'T_tcp_in_base': the camera file needs 'T_camera_in_tcp' (the "
                   "hand-eye calibration) to place the camera")  # fmt: skip
            raise CameraFormatError(msg)
        tcp = _checked(image.T_tcp_in_base, src, "T_tcp_in_base")
        sources["the keypoints file's 'T_tcp_in_base'"] = tcp @ camera.T_camera_in_tcp
    if len(sources) != 1:
        found = " and ".join(sources) or "none"
        msg = (f"{src}: camera pose: expected exactly one of 'T_camera_in_base' (camera or keypoints "
               f"file) or 'T_tcp_in_base' (keypoints file) with 'T_camera_in_tcp', got {found}")  # fmt: skip
        raise CameraFormatError(msg)
    return next(iter(sources.values()))


def _checked(poses: NDArray[np.float64], src: str, field: str) -> NDArray[np.float64]:
    try:
        return check_poses(poses, name=f"{src}: field '{field}'")
    except ValueError as error:
        raise DemoFormatError(str(error)) from None


def poses_from_keypoints(
    keypoints: ArrayLike,
    *,
    max_deviation: float = 0.003,
    reference: ArrayLike | None = None,
    source: str = "keypoints",
) -> KeypointPoses:
    """Turn keypoint trajectories into object poses.

    Parameters
    ----------
    keypoints : (N, K, 3) array_like [m], base frame
        K = 1 gives positions; K >= 3 rigid keypoints give full poses; K = 2 is an error.
    max_deviation : float [m]
        A frame is dropped when one of its keypoints lies farther than this from the rigid fit
        (the authors used 3 mm).
    reference : (K, 3) array_like [m], optional
        Keypoints in the object frame to fit against. Give the same reference to every
        demonstration of a task so that all their poses share one object frame. By default it
        is the frame (among evenly spaced candidates) whose shape keeps the most frames, then
        refined to the mean shape of the kept frames.
    source : str
        Named in error messages.
    """
    keypoints = np.asarray(keypoints, dtype=np.float64)
    if keypoints.ndim != 3 or keypoints.shape[2] != 3 or keypoints.shape[1] == 0:
        msg = f"{source}: expected keypoints with shape (N, K, 3), got {keypoints.shape}"
        raise DemoFormatError(msg)
    n, k = keypoints.shape[:2]
    if k == 1:
        return KeypointPoses(
            poses_from_positions(keypoints[:, 0]),
            np.ones(n, bool),
            np.zeros((1, 3)),
            np.zeros(n),
            "position",
        )
    if k == 2:
        msg = f"{source}: 2 keypoints give neither a position nor a pose, expected 1 or >= 3"
        raise DemoFormatError(msg)
    if reference is None:
        reference = _choose_reference(keypoints, max_deviation, source)
    reference = np.asarray(reference, dtype=np.float64)
    if reference.shape != (k, 3):
        msg = f"{source}: reference keypoints: expected shape ({k}, 3), got {reference.shape}"
        raise DemoFormatError(msg)
    poses, deviation = _fit(reference, keypoints)
    kept = deviation <= max_deviation
    _check_any_kept(kept, deviation, max_deviation, source)
    return KeypointPoses(poses[kept], kept, reference, deviation, "pose")


def _choose_reference(keypoints: NDArray[np.float64], max_deviation: float, source: str):
    """The candidate frame that keeps most frames, refined to the kept frames' mean shape."""
    reference = _best_reference(keypoints, max_deviation)
    poses, deviation = _fit(reference, keypoints)
    kept = deviation <= max_deviation
    _check_any_kept(kept, deviation, max_deviation, source)
    refined = _centred(
        np.einsum("nji,nkj->nki", poses[kept, :3, :3], keypoints[kept] - poses[kept, None, :3, 3]).mean(
            axis=0
        )
    )
    _, refined_deviation = _fit(refined, keypoints)
    if np.count_nonzero(refined_deviation <= max_deviation) >= np.count_nonzero(kept):
        return refined
    return reference


def _check_any_kept(kept, deviation, max_deviation: float, source: str) -> None:
    if not kept.any():
        msg = (
            f"{source}: no frame fits a rigid pose within {max_deviation * 1e3:.1f} mm "
            f"(smallest deviation {deviation.min() * 1e3:.1f} mm)"
        )
        raise DemoFormatError(msg)


def _centred(points: NDArray[np.float64]) -> NDArray[np.float64]:
    return points - points.mean(axis=0)


def _fit(reference: NDArray[np.float64], keypoints: NDArray[np.float64]):
    poses, residual = kabsch(reference, keypoints)
    return poses, residual.max(axis=1)


def _best_reference(keypoints: NDArray[np.float64], max_deviation: float) -> NDArray[np.float64]:
    n, k = keypoints.shape[:2]
    candidates = _centred_each(keypoints[_spaced(n, _REFERENCE_CANDIDATES)])
    scoring = keypoints[_spaced(n, _SCORING_FRAMES)]
    # All candidate x scoring-frame pairs in one batched Kabsch.
    sources = np.repeat(candidates, len(scoring), axis=0)
    targets = np.tile(scoring, (len(candidates), 1, 1))
    _, residual = kabsch(sources, targets)
    kept = (residual.max(axis=1) <= max_deviation).reshape(len(candidates), len(scoring))
    return candidates[int(np.argmax(kept.sum(axis=1)))]


def _spaced(n: int, count: int) -> NDArray[np.intp]:
    return np.unique(np.linspace(0, n - 1, min(n, count)).astype(int))


def _centred_each(points: NDArray[np.float64]) -> NDArray[np.float64]:
    return points - points.mean(axis=1, keepdims=True)
