"""What the segmenters take: the object poses of one demonstration."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from ..errors import FitError
from ..geometry import check_poses
from ..keypoints import PoseKind
from ..segments import Array


@dataclass(frozen=True)
class PoseTrack:
    """Object poses of one demonstration over time, checked.

    Attributes
    ----------
    t : (N,) [s], strictly increasing
    poses : (N, 4, 4) object in base [m]; with ``pose_kind="position"`` only translations count
    pose_kind : "position" (one keypoint: orientation unobserved) or "pose" (K >= 3 keypoints)
    keypoints : (K, 3) object frame [m] or None
        The object's keypoints: points whose motion is evidence, candidate contact points.
    source : str, named in messages
    """

    t: Array
    poses: Array
    pose_kind: PoseKind
    keypoints: Array | None = None
    source: str = "<array>"

    def __post_init__(self) -> None:
        t = np.asarray(self.t, dtype=np.float64)
        if t.ndim != 1 or not np.all(np.isfinite(t)) or np.any(np.diff(t) <= 0):
            msg = f"segment: t: expected (N,) finite increasing times [s], got shape {t.shape}"
            raise FitError(msg)
        try:
            poses = check_poses(self.poses)
        except ValueError as error:
            msg = f"segment: {error}"
            raise FitError(msg) from None
        if len(poses) != len(t):
            msg = f"segment: poses: expected {len(t)} poses (one per time), got {len(poses)}"
            raise FitError(msg)
        if self.pose_kind not in ("position", "pose"):
            msg = f"segment: pose_kind: expected 'position' or 'pose', got {self.pose_kind!r}"
            raise FitError(msg)
        keypoints = None if self.keypoints is None else np.asarray(self.keypoints, dtype=np.float64)
        object.__setattr__(self, "t", t)
        object.__setattr__(self, "poses", poses)
        object.__setattr__(self, "keypoints", keypoints)

    @property
    def n_dof(self) -> int:
        """Degrees of freedom of the object as observed: 3 for positions, 6 for poses."""
        return 6 if self.pose_kind == "pose" else 3


def as_tracks(X: PoseTrack | Sequence[PoseTrack]) -> list[PoseTrack]:
    """One track or a sequence of tracks of one task (same pose kind) as a list."""
    tracks = [X] if isinstance(X, PoseTrack) else list(X)
    if not tracks or not all(isinstance(track, PoseTrack) for track in tracks):
        msg = "segment: expected a PoseTrack or a non-empty sequence of PoseTracks"
        raise FitError(msg)
    if len({track.pose_kind for track in tracks}) > 1:
        msg = "segment: the demonstrations of one task need the same pose kind"
        raise FitError(msg)
    return tracks


def candidate_counts(n_modes: object, max_modes: int, n_frames: int, min_frames: int) -> list[int]:
    """The numbers of modes to try: ``1 .. max_modes`` for ``"auto"`` (as many as fit in
    ``n_frames`` of ``min_frames`` each), else the given count; FitError if it cannot be."""
    fits = n_frames // max(min_frames, 1)
    if n_modes == "auto":
        return list(range(1, max(1, min(max_modes, fits)) + 1))
    if not isinstance(n_modes, (int, np.integer)) or isinstance(n_modes, bool) or n_modes < 1:
        msg = f"segment: n_modes: expected 'auto' or a positive integer, got {n_modes!r}"
        raise FitError(msg)
    if n_modes > fits:
        msg = (f"segment: poses: {n_frames} frames cannot hold {n_modes} modes of at least "
               f"{min_frames} frames each")  # fmt: skip
        raise FitError(msg)
    return [int(n_modes)]
