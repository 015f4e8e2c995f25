"""Pose features: what the paper's mixture clusters, and the boundary placement splits."""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike
from scipy.spatial.transform import Rotation

from ..keypoints import PoseKind
from ..segments import Array


def pose_features(t: ArrayLike, poses: ArrayLike, *, pose_kind: PoseKind) -> Array:
    """GMM features ``[t, position, (rotation)]``, each group scaled to unit rms spread.

    Time is standardized; positions are divided by one scalar (their rms distance from their
    mean) so that the geometry keeps its shape; for ``"pose"`` the rotation vectors relative to
    the mean rotation are appended, scaled the same way.

    Parameters
    ----------
    t : (N,) [s]
    poses : (N, 4, 4) object in base [m]
    pose_kind : "position" or "pose"

    Returns
    -------
    (N, 4) or (N, 7) dimensionless
    """
    t = np.asarray(t, dtype=np.float64)
    poses = np.asarray(poses, dtype=np.float64)
    groups = [t[:, None], poses[:, :3, 3]]
    if pose_kind == "pose":
        rotations = Rotation.from_matrix(poses[:, :3, :3])
        groups.append((rotations.mean().inv() * rotations).as_rotvec())
    return np.column_stack([_unit_spread(group) for group in groups])


def _unit_spread(values: Array) -> Array:
    centred = values - values.mean(axis=0)
    spread = np.sqrt(np.mean(np.sum(centred**2, axis=1)))
    return centred / spread if spread > 0 else centred
