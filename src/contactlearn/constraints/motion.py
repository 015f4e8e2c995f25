"""How much frames move, and how noisy they are: what decides whether a fit is possible at all."""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from .base import Array, chi2_quantile


def point_tracks(poses: ArrayLike, keypoints: ArrayLike | None = None) -> Array:
    """Base-frame tracks of the object's points implied by its poses.

    Parameters
    ----------
    poses : (N, 4, 4) object in base [m]
    keypoints : (K, 3) object frame [m], optional

    Returns
    -------
    (N, K, 3) [m] the keypoints' tracks, or (N, 1, 3) the origin's when ``keypoints`` is None
    """
    poses = np.asarray(poses, dtype=np.float64)
    points = np.zeros((1, 3)) if keypoints is None else np.asarray(keypoints, dtype=np.float64)
    return np.einsum("nij,kj->nki", poses[:, :3, :3], points) + poses[:, None, :3, 3]


def white_noise(series: ArrayLike, groups: ArrayLike | None = None) -> float:
    """White-noise scale [m] of a smooth series plus noise, from its second differences.

    Parameters
    ----------
    series : (N, ...) samples in time order [m], e.g. residual rows or tracked points
    groups : (N,) int, the demonstration each sample comes from (differences stay within one)

    Returns
    -------
    ``1.4826 MAD / sqrt(6)`` per component, rms over components (at least 1e-7).
    """
    x = np.asarray(series, dtype=np.float64)
    x = x.reshape(len(x), -1)
    groups = np.zeros(len(x), dtype=int) if groups is None else np.asarray(groups)
    parts = [x[groups == g] for g in np.unique(groups)]
    second = [p[2:] - 2.0 * p[1:-1] + p[:-2] for p in parts if len(p) > 2]
    if not second:
        return 1e-7
    second = np.concatenate(second)
    mad = np.median(np.abs(second - np.median(second, axis=0)), axis=0)
    return max(float(np.sqrt(np.mean((1.4826 * mad) ** 2 / 6.0))), 1e-7)


def spread_and_noise(
    poses: ArrayLike, keypoints: ArrayLike | None = None, groups: ArrayLike | None = None
) -> tuple[float, float]:
    """Rms distance of the tracked points from their mean, and their white noise, [m] each.

    Parameters
    ----------
    poses : (N, 4, 4) object in base [m]
    keypoints : (K, 3) object frame [m], optional
    groups : (N,) int, the demonstration each frame comes from
    """
    tracks = point_tracks(poses, keypoints)
    centred = tracks - tracks.mean(axis=0)
    spread = float(np.sqrt(np.mean(np.sum(centred**2, axis=2))))
    return spread, white_noise(tracks, groups)


def moves_beyond_noise(spread: float, noise: float, n_frames: int, *, probability: float = 0.95) -> bool:
    """Whether frames spread further than white noise alone would scatter them.

    The squared spread per coordinate ``spread² / 3`` is compared with the ``probability``
    quantile of ``noise² chi²(dof) / dof``, ``dof = 3 (n_frames - 1)``: frames that rest (or
    repeat one value) do not pass, frames that move by more than their noise do.

    Parameters
    ----------
    spread : [m] rms distance of the tracked points from their mean (:func:`spread_and_noise`)
    noise : [m] their white-noise scale per coordinate
    n_frames : N
    """
    dof = 3 * max(n_frames - 1, 1)
    return spread**2 / 3.0 > noise**2 * chi2_quantile(probability, dof) / dof
