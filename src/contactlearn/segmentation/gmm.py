"""The paper's method: a Gaussian mixture over time and pose, weights projected on the time axis.

scikit-learn is imported here only: ``method="gmm"`` pays for it, the default method does not.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike
from sklearn.mixture import GaussianMixture
from threadpoolctl import threadpool_limits

from ..segments import Array, Labels, Segmentation
from .features import pose_features
from .labels import contiguous_labels
from .settings import Settings
from .track import PoseTrack, as_tracks, candidate_counts


class GMMSegmenter(Settings):
    """The paper's segmentation: a Gaussian mixture over ``[t, pose features]``.

    A scikit-learn ``GaussianMixture`` (full covariance, seeded) over :func:`pose_features`; its
    components are ordered by their mean time and their weights projected on the time axis,
    ``p(k | t) ∝ π_k N(t; μ_k,t, Σ_k,tt)`` (:func:`projected_weights`). Each frame goes to the
    mode of largest projected weight, with modes made contiguous and in time order by an exact
    dynamic program. ``n_modes="auto"`` takes the count of least BIC, summed over the
    demonstrations. Follows the scikit-learn estimator contract.

    Parameters
    ----------
    n_modes : int or "auto"
    max_modes : int
        Largest M tried by ``"auto"``.
    random_state : int
        Seed of the mixture.
    min_frames : int
        Fewest frames in a mode.

    Attributes
    ----------
    labels_ : list of (N_d,) int
    weights_ : list of (N_d, M) float, projected weights, components in time order
    n_modes_ : int
    scores_ : dict[int, float], BIC summed over the demonstrations
    gmms_ : list of GaussianMixture, per demonstration (components in sklearn's order)
    orders_ : list of (M,) int, component of each mode in time order, per demonstration
    constraint_types_ : list[str], empty: this method fits no constraint
    """

    def __init__(
        self,
        *,
        n_modes: int | Literal["auto"] = "auto",
        max_modes: int = 4,
        random_state: int = 0,
        min_frames: int = 10,
    ) -> None:
        self.n_modes = n_modes
        self.max_modes = max_modes
        self.random_state = random_state
        self.min_frames = min_frames

    def fit(self, X: PoseTrack | Sequence[PoseTrack], y: None = None) -> GMMSegmenter:
        """Fit a mixture per demonstration, one count for all; returns self."""
        tracks = as_tracks(X)
        n_frames = min(len(track.t) for track in tracks)
        counts = candidate_counts(self.n_modes, self.max_modes, n_frames, self.min_frames)
        features = [pose_features(track.t, track.poses, pose_kind=track.pose_kind) for track in tracks]
        with threadpool_limits(limits=1):  # tiny matrices: BLAS threads only add overhead
            mixtures = {m: [self._mixture(m, f) for f in features] for m in counts}
        self.scores_ = {m: float(sum(g.bic(f) for g, f in zip(mixtures[m], features, strict=True)))
                        for m in counts}  # fmt: skip
        self.n_modes_ = min(self.scores_, key=lambda m: (self.scores_[m], m))
        self.gmms_ = mixtures[self.n_modes_]
        self.orders_ = [np.argsort(g.means_[:, 0]) for g in self.gmms_]
        self.weights_ = [projected_weights(g, f[:, 0])[:, order]
                         for g, f, order in zip(self.gmms_, features, self.orders_, strict=True)]  # fmt: skip
        self.labels_ = [contiguous_labels(-np.log(np.maximum(w, 1e-300)), self.min_frames)
                        for w in self.weights_]  # fmt: skip
        self.constraint_types_: list[str] = []
        return self

    def fit_predict(self, X: PoseTrack | Sequence[PoseTrack], y: None = None) -> list[Labels]:
        """:meth:`fit`, returning ``labels_``."""
        return self.fit(X).labels_

    def segmentations(self) -> list[Segmentation]:
        """The fitted result as one :class:`Segmentation` per demonstration."""
        return [Segmentation(labels, weights, self.n_modes_, dict(self.scores_))
                for labels, weights in zip(self.labels_, self.weights_, strict=True)]  # fmt: skip

    def _mixture(self, n_modes: int, features: Array) -> GaussianMixture:
        return GaussianMixture(n_components=n_modes, covariance_type="full",
                               random_state=self.random_state).fit(features)  # fmt: skip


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
