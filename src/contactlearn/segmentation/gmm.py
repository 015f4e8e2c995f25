"""The paper's GMM: pose features, weights projected on the time axis, starts from labels."""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike
from scipy.spatial.transform import Rotation
from sklearn.mixture import GaussianMixture

from ..keypoints import PoseKind
from ..segments import Array, Labels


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


def projected_weights(gmm: GaussianMixture, time_feature: ArrayLike) -> Array:
    """Responsibilities of the mixture's marginal over its first feature (time).

    ``p(k | t) ∝ π_k N(t; μ_k,t, Σ_k,tt)``, computed in log space.

    Parameters
    ----------
    gmm : fitted GaussianMixture with full covariances
    time_feature : (N,) the first feature as given to the mixture

    Returns
    -------
    (N, K) rows summing to 1, components in the mixture's order
    """
    time_feature = np.asarray(time_feature, dtype=np.float64)[:, None]
    mean = gmm.means_[:, 0][None]
    var = gmm.covariances_[:, 0, 0][None]
    log_p = np.log(gmm.weights_)[None] - 0.5 * (np.log(2 * np.pi * var) + (time_feature - mean) ** 2 / var)
    p = np.exp(log_p - log_p.max(axis=1, keepdims=True))
    return p / p.sum(axis=1, keepdims=True)


def mixture_start(features: Array, labels: Labels, n_modes: int) -> dict[str, Array]:
    """GaussianMixture starting point (weights, means, precisions) from the modes of ``labels``."""
    ridge = 1e-6 * np.eye(features.shape[1])
    groups = [features[labels == mode] for mode in range(n_modes)]
    return {
        "weights_init": np.array([len(g) for g in groups], dtype=np.float64) / len(features),
        "means_init": np.array([g.mean(axis=0) for g in groups]),
        "precisions_init": np.array([np.linalg.inv(_covariance(g, features) + ridge) for g in groups]),
    }


def _covariance(group: Array, features: Array) -> Array:
    """A mode's feature covariance; all frames' when it has too few frames to define one."""
    return np.cov((group if len(group) > group.shape[1] else features).T)


def _unit_spread(values: Array) -> Array:
    centred = values - values.mean(axis=0)
    spread = np.sqrt(np.mean(np.sum(centred**2, axis=1)))
    return centred / spread if spread > 0 else centred
