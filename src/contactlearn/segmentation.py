"""Segmentation of a demonstration into contact modes: free space first, then constraints.

1. **The paper's GMM** (``refine=False``). A Gaussian mixture (scikit-learn, full covariance,
   seeded) over ``[t, pose features]`` (:func:`pose_features`); its components are ordered by
   their mean time and their weights projected on the time axis,
   ``p(k | t) ∝ π_k N(t; μ_k,t, Σ_k,tt)`` (:func:`projected_weights`). Each frame goes to the
   mode of largest projected weight, with modes made contiguous and in time order by an exact
   dynamic program (:func:`contiguous_labels`). ``n_modes="auto"`` takes the count of least BIC.

2. **Constraint segmentation** (``refine=True``, the default). Mode 0 is free space, every later
   mode follows one constraint, and a frame belongs to the mode whose constraint explains it.
   Only motion is evidence (a resting object satisfies every constraint), so each frame is
   weighted by its motion evidence ``e`` in [0, 1] (:func:`motion_evidence`). The cost of a
   frame in a mode is the number of DOFs the mode leaves undescribed, weighted by ``e``::

       cost = e * (n_dof - d * explained),   explained = 1 - min((dist / tolerance)², 1)

   with ``n_dof`` 3 for positions and 6 for poses, ``d`` the DOFs the mode's constraint removes
   (0 for free space) and ``dist`` the frame's distance from it (:func:`constraint_distances`).
   A frame the constraint misses costs as much as in free space, and a more restrictive
   constraint that explains the motion (a hinge rather than a line on a plane) describes it
   better. Every mode lasts at least ``min_duration``. The least-cost labelling is searched
   globally first, with boundaries on a grid and closed-form fits of all candidate segments
   from prefix sums (:func:`changepoint_labels`), then per frame, each boundary within one grid
   cell: robust closed-form fits of each candidate constraint type per mode
   (``Constraint.initial_guess``) alternate with the exact dynamic program until the labels
   settle.

   ``n_modes="auto"`` scores each count M by its least cost plus ``M - 1`` times the cost of
   ``min_duration`` of motion in one DOF: an extra mode must explain at least that much motion
   that fewer modes cannot. A count is rejected (score ``inf``) when a constrained mode's
   constraint explains less than ``min_explained`` of that mode's motion or the mode is seen
   for less than ``min_duration`` (gaps in the frames counted as at most ``max_gap``), or when two
   neighbouring modes are one contact (each one's constraint explaining that much of the
   other's). The least score wins. The GMM's projected weights are reported alongside.

3. **Boundaries** (with ``refine``), placed the way a person labels: the first contact begins
   where its constraint, fitted without its first second (the approach), holds from then on;
   if the hand is still settling there (the paper's GMM, started from these modes, ends free
   space later), up to ``approach_time`` later; where the contact's frames move too little to
   determine its constraint (``min_motion``), where free space ends. A contact followed by
   another of as many DOFs (a sphere after a sphere) lasts while its constraint holds and
   until the next one's holds.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.spatial.transform import Rotation
from sklearn.base import BaseEstimator
from sklearn.mixture import GaussianMixture
from threadpoolctl import threadpool_limits

from .constraints import CONSTRAINT_TYPES, Constraint, Params, get_constraint
from .constraints.base import chi2_quantile
from .errors import FitError
from .geometry import check_poses
from .segments import Array, Labels, Segmentation

_FORBIDDEN = 1e15  # cost standing for "never": finite, so that prefix sums stay exact

Mask = NDArray[np.bool_]
PoseKind = Literal["position", "pose"]

__all__ = [
    "GMMSegmenter",
    "Segmentation",
    "changepoint_labels",
    "constraint_distances",
    "contiguous_labels",
    "motion_evidence",
    "observed_time",
    "pose_features",
    "projected_weights",
    "segment",
]


class GMMSegmenter(BaseEstimator):
    """Segment a demonstration into contiguous contact modes (scikit-learn estimator contract).

    The method is in the module docstring.

    Parameters
    ----------
    n_modes : int or "auto"
        Number of modes M including free space, or ``"auto"`` to choose it in ``1 .. max_modes``.
    max_modes : int
        Largest M tried by ``"auto"``.
    random_state : int
        Seed of the GMM.
    refine : bool
        Segment by constraint fits (the default) instead of the paper's GMM alone.
    tolerance : float [m]
        A constraint explains a frame when it misses it by less than this (rms over the
        constraint's rows). 3 mm is three times the ~1 mm noise of the camera keypoints, and the
        rigid-fit gate of the keypoints themselves.
    min_duration : float [s]
        Shortest mode, and the time of motion (in one DOF) an extra mode must explain to be
        worth it. A demonstrator holds each contact for several seconds so that it can be
        learned (5-15 s in the shared demonstrations), while free hand motion lines up with a
        sphere or a plane by chance for a second or two; 2.5 s lies between.
    min_motion : float [m]
        The object *moves* at a frame when its points travel this far within ``motion_window``
        around it (motion evidence 1; proportionally less below). 1 cm is ten times the keypoint
        noise.
    motion_window : float [s]
        Time window of ``min_motion``.
    min_explained : float
        Least share of a constrained mode's motion its constraint must explain for the mode to
        count as a contact; the rest allows for blurred boundaries and vision glitches.
    min_frames : int
        Fewest frames in a mode whatever the frame rate (a constraint fit needs them).
    candidates : sequence of str or None
        Constraint types a constrained mode may follow; default every type the pose kind
        supports (``radius`` for positions; ``radius, point, line_on_plane, hinge`` for poses).
    max_iter : int
        Most fit / re-segment rounds of the per-frame refinement.
    approach_time : float [s]
        How long closing in on a contact takes (a cable pulled taut, a rake settling on the
        table): about a second in the shared demonstrations. The first ``approach_time`` of a
        contact stays out of the fit that decides where it begins, and the end of the
        free-space motion may delay the start by at most this much.
    noise_factor : float
        A frame holds a constraint when it lies within this many noise levels of it, the noise
        level being the robust rms distance of the frames the constraint was fitted to;
        3 (three standard deviations) keeps 99.7 % of frames in contact.
    noise_floor : float [m]
        Least such threshold: the ~1 mm noise of the camera keypoints. The largest is
        ``tolerance``.
    break_time : float [s]
        A contact starts (walking back in time) or ends only where frames stop holding its
        constraint for this long; shorter lapses are vision glitches (a few camera frames).
    max_gap : float [s]
        A constrained mode must be *seen* for ``min_duration``: a gap in the frames (keypoints
        lost by the camera or dropped by the rigid-fit gate) counts as at most this much, the
        window over which motion is measured (``motion_window``).

    Attributes
    ----------
    labels_ : (N,) int
        Mode of each frame, 0 .. M-1 in time order.
    weights_ : (N, M) float
        Projected GMM weights, components in time order.
    n_modes_ : int
        M, as chosen or given.
    gmm_ : sklearn.mixture.GaussianMixture
        The mixture of the chosen M (components in sklearn's order; ``order_`` sorts them),
        started from the constraint segmentation's modes when ``refine``.
    order_ : (M,) int
        GMM component of each mode, in time order.
    scores_ : dict[int, float]
        Model-selection score per candidate M (lower is better; ``inf``: rejected).
    constraint_types_ : list[str]
        Type whose closed-form fit explained each mode best (``"free"`` for mode 0); empty
        without refinement.
    """

    def __init__(
        self,
        *,
        n_modes: int | Literal["auto"] = "auto",
        max_modes: int = 4,
        random_state: int = 0,
        refine: bool = True,
        tolerance: float = 0.003,
        min_duration: float = 2.5,
        min_motion: float = 0.01,
        motion_window: float = 0.5,
        min_explained: float = 0.7,
        min_frames: int = 10,
        candidates: tuple[str, ...] | None = None,
        max_iter: int = 10,
        approach_time: float = 1.0,
        noise_factor: float = 3.0,
        noise_floor: float = 0.001,
        break_time: float = 0.2,
        max_gap: float = 0.5,
    ) -> None:
        self.n_modes = n_modes
        self.max_modes = max_modes
        self.random_state = random_state
        self.refine = refine
        self.tolerance = tolerance
        self.min_duration = min_duration
        self.min_motion = min_motion
        self.motion_window = motion_window
        self.min_explained = min_explained
        self.min_frames = min_frames
        self.candidates = candidates
        self.max_iter = max_iter
        self.approach_time = approach_time
        self.noise_factor = noise_factor
        self.noise_floor = noise_floor
        self.break_time = break_time
        self.max_gap = max_gap

    def fit(
        self,
        t: ArrayLike,
        poses: ArrayLike,
        *,
        pose_kind: PoseKind,
        keypoints: ArrayLike | None = None,
    ) -> GMMSegmenter:
        """Segment one demonstration.

        Parameters
        ----------
        t : (N,) [s]
            Frame times, increasing.
        poses : (N, 4, 4) object in base [m]
            Object poses; with ``pose_kind="position"`` only their translation is used.
        pose_kind : "position" or "pose"
            Whether the rotations carry information (K >= 3 keypoints) or not (one keypoint).
        keypoints : (K, 3) object frame [m], optional
            The object's keypoints: points whose motion is evidence, and candidate contact
            points of ``line_on_plane``.

        Returns
        -------
        self
        """
        t, poses = _check_inputs(t, poses, pose_kind)
        keypoints = None if keypoints is None else np.asarray(keypoints, dtype=np.float64)
        features = pose_features(t, poses, pose_kind=pose_kind)
        mixtures: dict[int, _Mixture] = {}
        with threadpool_limits(limits=1):  # tiny matrices: BLAS threads only add overhead
            if self.refine:
                frames = self._frames(t, poses, pose_kind, keypoints)
                results = self._refined(self._counts(t), frames, pose_kind)
            else:
                mixtures = {m: self._mixture(m, features) for m in self._counts(t)}
                results = {m: mix.paper(features, self.min_frames) for m, mix in mixtures.items()}
            self.scores_ = {m: result.score for m, result in results.items()}
            self.n_modes_ = min(self.scores_, key=lambda m: (self.scores_[m], m))
            best = results[self.n_modes_]
            labels = best.labels
            if self.refine:
                mixture = self._mixture(self.n_modes_, features, init=labels)
                labels = self._place_boundaries(labels, best.types, mixture, frames)
            else:
                mixture = mixtures[self.n_modes_]
        self.labels_, self.constraint_types_ = labels, best.types
        self.weights_, self.gmm_, self.order_ = mixture.weights, mixture.gmm, mixture.order
        return self

    def segmentation(self) -> Segmentation:
        """The fitted result as a :class:`Segmentation`."""
        return Segmentation(self.labels_, self.weights_, self.n_modes_, dict(self.scores_))

    # --- stages -------------------------------------------------------------------------------

    def _counts(self, t: Array) -> list[int]:
        """Candidate numbers of modes that fit in the demonstration."""
        fits = len(t) // max(self.min_frames, 1)
        if self.n_modes == "auto":
            return list(range(1, max(1, min(self.max_modes, fits)) + 1))
        if not isinstance(self.n_modes, (int, np.integer)) or self.n_modes < 1:
            msg = f"segment: n_modes: expected 'auto' or a positive integer, got {self.n_modes!r}"
            raise FitError(msg)
        if self.n_modes > fits:
            msg = (
                f"segment: poses: {len(t)} frames cannot hold {self.n_modes} modes of at least "
                f"{self.min_frames} frames each"
            )
            raise FitError(msg)
        return [int(self.n_modes)]

    def _mixture(self, n_modes: int, features: Array, *, init: Labels | None = None) -> _Mixture:
        """The paper's mixture; with ``init`` (N,) labels, started from those modes' statistics."""
        start = {} if init is None else _mixture_start(features, init, n_modes)
        gmm = GaussianMixture(
            n_components=n_modes, covariance_type="full", random_state=self.random_state, **start
        ).fit(features)
        order = np.argsort(gmm.means_[:, 0])
        return _Mixture(gmm, order, projected_weights(gmm, features[:, 0])[:, order])

    def _frames(self, t: Array, poses: Array, pose_kind: PoseKind, keypoints) -> _Frames:
        return _Frames(
            t=t,
            poses=poses,
            keypoints=keypoints,
            evidence=motion_evidence(
                t, poses, keypoints=keypoints, window=self.motion_window, scale=self.min_motion
            ),
            n_dof=6 if pose_kind == "pose" else 3,
            tolerance=self.tolerance,
            min_duration=self.min_duration,
            min_frames=self.min_frames,
            max_gap=self.max_gap,
        )

    def _refined(self, counts: list[int], frames: _Frames, pose_kind: PoseKind) -> dict[int, _Result]:
        t = frames.t
        coarse, cell = changepoint_labels(
            t,
            frames.poses,
            frames.evidence,
            max_modes=max(counts),
            pose_kind=pose_kind,
            keypoints=frames.keypoints,
            tolerance=self.tolerance,
            min_duration=self.min_duration,
            min_frames=self.min_frames,
        )
        fitting = [m for m in counts if m in coarse]
        if not fitting:
            msg = (
                f"segment: poses: {len(t)} frames over {t[-1] - t[0]:.1f} s cannot hold "
                f"{counts[0]} mode(s) of at least {self.min_duration} s each"
            )
            raise FitError(msg)
        candidates = self._candidate_types(pose_kind)
        return {m: self._refine(coarse[m], frames, candidates, cell) for m in fitting}

    def _candidate_types(self, pose_kind: PoseKind) -> list[type[Constraint]]:
        if self.candidates is not None:
            return [get_constraint(name) for name in self.candidates]
        return [
            cls
            for cls in CONSTRAINT_TYPES.values()
            if cls.n_rows and (pose_kind == "pose" or not cls.uses_orientation)
        ]

    def _refine(
        self, labels: Labels, frames: _Frames, candidates: list[type[Constraint]], cell: int
    ) -> _Result:
        """Per-frame refinement of a coarse segmentation, each boundary within one grid cell.

        Each mode takes the candidate type that describes its motion best; then its robust fit
        and the exact dynamic program alternate. A refit starts from the frames the previous fit
        explained, so that a mode grows along its constraint instead of drifting to a
        compromise with its neighbours.
        """
        n_modes = int(labels.max()) + 1
        reachable = _near_modes(labels, cell)
        fits = [_best_fit(candidates, labels == m, frames) for m in range(1, n_modes)]
        for _ in range(self.max_iter):
            cost = _frame_costs(fits, frames)
            new_labels = contiguous_labels(
                np.where(reachable, cost, np.inf),
                self.min_frames,
                t=frames.t,
                min_duration=self.min_duration,
            )
            if np.array_equal(new_labels, labels):
                break
            labels = new_labels
            fits = [_refit(fit, labels == m, frames) for m, fit in enumerate(fits, 1)]
        per_mode = self.min_duration / np.median(np.diff(frames.t))
        score = cost[np.arange(len(labels)), labels].sum() + (n_modes - 1) * per_mode
        if not _plausible(fits, labels, frames, self.min_explained):
            score = np.inf
        return _Result(float(score), labels, ["free"] + [fit.constraint.type for fit in fits])

    def _place_boundaries(
        self, labels: Labels, types: list[str], mixture: _Mixture, frames: _Frames
    ) -> Labels:
        """Move the boundaries to where the contacts begin and end, the way a person labels.

        The first contact begins where its constraint, fitted away from its approach, starts
        holding (:meth:`_holds`) without a break, walking back in time; if the free-space
        motion has not ended there, it begins where it ends (the first boundary of the paper's
        mixture started from these modes), but at most ``approach_time`` later: the fit cannot
        tell the last of the approach from contact, the mixture sees the hand settle. When the
        contact's fitted frames move less than ``min_motion`` (rms), they hardly determine its
        constraint (any sphere fits a patch a few millimetres wide), so where it holds says
        nothing: the contact then begins where the free-space motion ends. A contact
        followed by one that removes as many DOFs (one sphere, then another) lasts while its
        constraint holds, and the next begins where its own constraint, fitted from there on
        without its approach, starts holding: the frames in between (the cable wrapping onto
        the next pivot) stay with the earlier contact, as where both hold. A tighter
        constraint (a hinge after a line on a plane) keeps its place.
        """
        starts = list(np.flatnonzero(np.diff(labels)) + 1)
        if not starts:
            return labels
        classes = [get_constraint(name) for name in types[1:]]
        ends = starts[1:] + [len(labels)]
        gmm_start = _first_boundary(mixture.weights, self.min_frames)
        holds, fitted = self._holds(classes[0], starts[0], ends[0], frames)
        if _spread(frames, fitted) < self.min_motion:  # its constraint is hardly determined
            starts[0] = gmm_start
        else:
            approach = _edge_of_run(holds, int(np.argmax(fitted)), -1, frames.t, self.break_time)
            latest = int(np.searchsorted(frames.t, frames.t[approach] + self.approach_time))
            starts[0] = int(np.clip(gmm_start, approach, latest))
        for k in range(1, len(starts)):
            if classes[k].dof_removed == classes[k - 1].dof_removed:
                holds, _ = self._holds(classes[k - 1], starts[k - 1], starts[k], frames)
                broken = _edge_of_run(holds, starts[k] - 1, +1, frames.t, self.break_time) + 1
                broken = min(broken, ends[k] - frames.min_frames)  # the next mode keeps its frames
                holds, fitted = self._holds(classes[k], max(broken, starts[k]), ends[k], frames)
                settled = _edge_of_run(holds, int(np.argmax(fitted)), -1, frames.t, self.break_time)
                starts[k] = max(broken, settled)
        return _labels_from_boundaries(_clip_starts(starts, labels, frames), len(labels))

    def _holds(self, cls: type[Constraint], start: int, end: int, frames: _Frames) -> tuple[Mask, Mask]:
        """(N,) frames within noise of a constraint fitted to frames [start, end) less its
        approach, and (N,) the frames it was fitted to.

        The fit leaves out the first ``approach_time`` of the mode; the noise scale is the
        robust rms distance of the fitted frames, a frame holds within ``noise_factor`` times
        that, clipped to [``noise_floor``, ``tolerance``].
        """
        core = np.zeros(len(frames.t), dtype=bool)
        core[start:end] = True
        settled = core & (frames.t >= frames.t[start] + self.approach_time)
        if settled.sum() >= frames.min_frames:
            core = settled
        params, _ = _robust_params(cls, core, core, frames)
        distances = constraint_distances(cls, params, frames.poses)
        rows = max(cls.n_rows, 1)
        noise = np.sqrt(np.median(distances[core] ** 2) * rows / chi2_quantile(0.5, rows))
        threshold = np.clip(self.noise_factor * noise, self.noise_floor, frames.tolerance)
        return distances <= threshold, core


@dataclass(frozen=True)
class _Mixture:
    """The paper's GMM for one number of modes."""

    gmm: GaussianMixture
    order: Labels  # (M,) component of each mode in time order
    weights: Array  # (N, M) projected weights in time order

    def paper(self, features: Array, min_frames: int) -> _Result:
        """The paper's segmentation, scored by the mixture's BIC."""
        labels = contiguous_labels(-np.log(np.maximum(self.weights, 1e-300)), min_frames)
        return _Result(float(self.gmm.bic(features)), labels, [])


@dataclass(frozen=True)
class _Result:
    score: float
    labels: Labels
    types: list[str]


@dataclass(frozen=True)
class _Frames:
    """What the refinement needs about one demonstration."""

    t: Array  # (N,) [s]
    poses: Array  # (N, 4, 4) object in base [m]
    keypoints: Array | None  # (K, 3) object frame [m]
    evidence: Array  # (N,) in [0, 1]: how much the object moves around each frame
    n_dof: int  # 3 for positions, 6 for poses
    tolerance: float  # [m]
    min_duration: float  # [s]
    min_frames: int
    max_gap: float  # [s]


@dataclass(frozen=True)
class _ModeFit:
    """Closed-form constraint fit of one constrained mode."""

    constraint: type[Constraint]
    params: Params
    distances: Array  # (N,) [m] distance of every frame of the demonstration from the constraint


def segment(
    t: ArrayLike,
    poses: ArrayLike,
    *,
    n_modes: int | Literal["auto"] = "auto",
    pose_kind: PoseKind,
    keypoints: ArrayLike | None = None,
    refine: bool = True,
    random_state: int = 0,
    **options,
) -> Segmentation:
    """Segment one demonstration into contact modes; see :class:`GMMSegmenter`.

    Parameters
    ----------
    t : (N,) [s]
    poses : (N, 4, 4) object in base [m]
    n_modes : int or "auto"
    pose_kind : "position" or "pose"
    keypoints : (K, 3) object frame [m], optional
    refine : bool
    random_state : int
    **options
        Further :class:`GMMSegmenter` settings (``max_modes``, ``tolerance``, ...).

    Returns
    -------
    Segmentation

    Examples
    --------
    >>> seg = segment(t, poses, pose_kind="position")           # doctest: +SKIP
    >>> seg.n_modes, seg.boundaries()                           # doctest: +SKIP
    (2, array([102]))
    """
    segmenter = GMMSegmenter(n_modes=n_modes, refine=refine, random_state=random_state, **options)
    return segmenter.fit(t, poses, pose_kind=pose_kind, keypoints=keypoints).segmentation()


# --- the paper's GMM --------------------------------------------------------------------------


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


def contiguous_labels(
    cost: ArrayLike, min_frames: int = 1, *, t: ArrayLike | None = None, min_duration: float = 0.0
) -> Labels:
    """Exact best labelling with contiguous modes 0, 1, ..., M-1 in time order.

    Minimizes ``sum_i cost[i, label_i]`` over non-decreasing labels that give every mode at
    least ``min_frames`` frames and, with ``t``, at least ``min_duration`` from its first to
    its last frame; a dynamic program in O(N M). Infinite costs forbid a frame a mode.

    Parameters
    ----------
    cost : (N, M) cost of giving frame i to mode m
    min_frames : fewest frames per mode
    t : (N,) [s], optional
    min_duration : [s]

    Returns
    -------
    (N,) int labels
    """
    cost = np.asarray(cost, dtype=np.float64)
    cost = np.where(np.isfinite(cost), cost, _FORBIDDEN)  # keeps the prefix sums finite
    n, m = cost.shape
    latest = _latest_starts(np.arange(n + 1), n, min_frames, t, min_duration)
    prefix = np.vstack([np.zeros(m), np.cumsum(cost, axis=0)])  # (N+1, M)
    # best[j]: least cost of frames [0, j) labelled 0..k with mode k ending at frame j.
    best = np.where(latest >= 0, prefix[:, 0], np.inf)
    starts = [np.zeros(n + 1, dtype=int)]
    for k in range(1, m):
        value = best - prefix[:, k]  # of mode k starting at i
        running, where = _running_argmin(value)
        ok = latest >= 0
        best = np.where(ok, prefix[:, k] + running[np.maximum(latest, 0)], np.inf)
        starts.append(where[np.maximum(latest, 0)])
    if not best[-1] < _FORBIDDEN:
        msg = (
            f"segment: {n} frames cannot hold {m} modes of at least {min_frames} frames and "
            f"{min_duration} s each"
        )
        raise FitError(msg)
    return _labels_from_starts(starts, np.arange(n + 1), n)


def _latest_starts(ends: Labels, n: int, min_frames: int, t: ArrayLike | None, min_duration: float) -> Labels:
    """For a mode ending before frame index ``ends[j]`` (exclusive), the latest frame index it
    may start at (-1: none), given ``min_frames`` and ``min_duration``."""
    latest = ends - max(min_frames, 1)
    if t is not None and min_duration > 0:
        t = np.asarray(t, dtype=np.float64)
        last_time = t[np.clip(ends - 1, 0, n - 1)]
        by_time = np.searchsorted(t, last_time - min_duration, side="right") - 1
        latest = np.minimum(latest, np.where(ends > 0, by_time, -1))
    return latest


def _running_argmin(values: Array) -> tuple[Array, Labels]:
    """Prefix minima of ``values`` and where they are attained (the latest on ties)."""
    running = np.minimum.accumulate(values)
    is_new_min = values <= np.concatenate([[np.inf], running[:-1]])
    where = np.maximum.accumulate(np.where(is_new_min, np.arange(len(values)), 0))
    return running, where


def _mixture_start(features: Array, labels: Labels, n_modes: int) -> dict[str, Array]:
    """GaussianMixture starting point (weights, means, precisions) from the modes of ``labels``."""
    ridge = 1e-6 * np.eye(features.shape[1])
    groups = [features[labels == mode] for mode in range(n_modes)]
    return {
        "weights_init": np.array([len(g) for g in groups], dtype=np.float64) / len(features),
        "means_init": np.array([g.mean(axis=0) for g in groups]),
        "precisions_init": np.array([np.linalg.inv(_covariance(g, features) + ridge) for g in groups]),
    }


def _spread(frames: _Frames, mask: Mask) -> float:
    """Rms distance [m] of the object's points (keypoints, or origin) from their mean over
    the frames of ``mask``."""
    tracks = _point_tracks(frames.poses[mask], frames.keypoints)
    return float(np.sqrt(np.mean(np.sum((tracks - tracks.mean(axis=1, keepdims=True)) ** 2, axis=2))))


def _covariance(group: Array, features: Array) -> Array:
    """A mode's feature covariance; all frames' when it has too few frames to define one."""
    return np.cov((group if len(group) > group.shape[1] else features).T)


def _first_boundary(weights: Array, min_frames: int) -> int:
    """First boundary of the paper's labelling from projected weights (N, M)."""
    labels = contiguous_labels(-np.log(np.maximum(weights, 1e-300)), min_frames)
    return int(np.flatnonzero(np.diff(labels))[0]) + 1


def _edge_of_run(holds: Mask, begin: int, step: int, t: Array, break_time: float) -> int:
    """Walking from frame ``begin`` by ``step`` (-1 or +1), the last frame that holds before
    frames stop holding for ``break_time`` [s] (shorter lapses are glitches)."""
    edge, lapse_from = begin, None
    for i in range(begin + step, -1 if step < 0 else len(holds), step):
        if holds[i]:
            edge, lapse_from = i, None
        elif lapse_from is None:
            lapse_from = i
        if lapse_from is not None and abs(t[i] - t[lapse_from]) >= break_time:
            break
    return edge


def _clip_starts(starts: list[int], labels: Labels, frames: _Frames) -> list[int]:
    """Keep every mode at least ``min_frames`` and ``min_duration`` long; a start that cannot
    move so far keeps its place in ``labels``."""
    t, n = frames.t, len(labels)
    original = np.flatnonzero(np.diff(labels)) + 1
    bounds = [0] + list(starts) + [n]
    for k in range(1, len(bounds) - 1):
        earliest = _earliest_end(bounds[k - 1], t, frames)
        latest = _latest_starts(np.array([bounds[k + 1]]), n, frames.min_frames, t, frames.min_duration)[0]
        bounds[k] = int(np.clip(bounds[k], earliest, latest)) if earliest <= latest else int(original[k - 1])
    return bounds[1:-1]


def _earliest_end(start: int, t: Array, frames: _Frames) -> int:
    """Earliest frame index at which a mode starting at ``start`` may end (exclusive)."""
    by_time = int(np.searchsorted(t, t[start] + frames.min_duration, side="left")) + 1
    return max(start + frames.min_frames, by_time)


def _labels_from_boundaries(starts: list[int], n: int) -> Labels:
    labels = np.zeros(n, dtype=int)
    for start in starts:
        labels[start:] += 1
    return labels


def _near_modes(labels: Labels, cell: int) -> Mask:
    """(N, M): which modes a frame may take when boundaries move at most ``cell`` frames."""
    n_modes = int(labels.max()) + 1
    reachable = np.zeros((len(labels), n_modes), dtype=bool)
    for mode in range(n_modes):
        index = np.flatnonzero(labels == mode)
        reachable[max(0, index[0] - cell) : index[-1] + 1 + cell, mode] = True
    return reachable


def _labels_from_starts(starts: list[Labels], grid: Labels, n: int) -> Labels:
    """Backtrack a segmentation DP: ``starts[k][j]`` is where mode k starts if it ends at j."""
    labels = np.zeros(n, dtype=int)
    end = len(grid) - 1
    for mode in range(len(starts) - 1, 0, -1):
        start = starts[mode][end]
        labels[grid[start] : grid[end]] = mode
        end = start
    return labels


# --- motion evidence and per-frame costs ------------------------------------------------------


def motion_evidence(
    t: ArrayLike,
    poses: ArrayLike,
    *,
    keypoints: ArrayLike | None = None,
    window: float = 0.5,
    scale: float = 0.01,
) -> Array:
    """How much each frame tells about constraints: ``min(1, travel / scale)``.

    ``travel`` is the rms displacement of the object's points (its keypoints, or its origin)
    between the first and the last frame within ``window`` centred on the frame.

    Parameters
    ----------
    t : (N,) [s]
    poses : (N, 4, 4) object in base [m]
    keypoints : (K, 3) object frame [m], optional
    window : [s]
    scale : [m]

    Returns
    -------
    (N,) in [0, 1]
    """
    t = np.asarray(t, dtype=np.float64)
    tracks = _point_tracks(np.asarray(poses, dtype=np.float64), keypoints)
    first = np.searchsorted(t, t - window / 2)
    last = np.searchsorted(t, t + window / 2, side="right") - 1
    travel = np.sqrt(np.mean(np.sum((tracks[:, last] - tracks[:, first]) ** 2, axis=2), axis=0))
    return np.minimum(travel / scale, 1.0)


def observed_time(t: ArrayLike, max_gap: float) -> float:
    """How long some frames show the object [s]: their time span, each gap between
    consecutive frames counted as at most ``max_gap`` [s] (nothing was seen in it).

    Parameters
    ----------
    t : (N,) [s], increasing
    max_gap : [s]
    """
    return float(np.sum(np.minimum(np.diff(np.asarray(t, dtype=np.float64)), max_gap)))


def constraint_distances(cls: type[Constraint], params: Params, poses: ArrayLike) -> Array:
    """How far each frame is from a constraint: rms over its rows [m], (N,).

    The rms (not the norm) keeps one noise scale for types with 1, 2 or 6 rows.
    """
    return np.sqrt(np.mean(cls.residuals(params, poses) ** 2, axis=1))


def _frame_costs(fits: list[_ModeFit], frames: _Frames) -> Array:
    """(N, M) motion-weighted DOFs each frame leaves undescribed in each mode; 0 is free space."""
    undescribed = [np.full(len(frames.poses), float(frames.n_dof))]
    undescribed += [_undescribed_dofs(fit.constraint, fit.distances, frames) for fit in fits]
    return frames.evidence[:, None] * np.column_stack(undescribed)


def _undescribed_dofs(constraint: type[Constraint], distances: Array, frames: _Frames) -> Array:
    """DOFs of each frame a constraint leaves undescribed, from the frames' distances [m]."""
    explained = 1.0 - np.minimum((distances / frames.tolerance) ** 2, 1.0)
    return frames.n_dof - constraint.dof_removed * explained


def _plausible(fits: list[_ModeFit], labels: Labels, frames: _Frames, share: float) -> bool:
    """Every constrained mode is seen for ``min_duration`` (:func:`observed_time`) and explained
    by its constraint, and no two neighbouring modes are one contact (each one's constraint
    explaining the other's frames)."""
    masks = [labels == mode for mode in range(1, len(fits) + 1)]
    if any(observed_time(frames.t[mask], frames.max_gap) < frames.min_duration for mask in masks):
        return False
    if not all(_explained_share(fit, mask, frames) >= share for fit, mask in zip(fits, masks, strict=True)):
        return False
    return not any(
        min(
            _explained_share(fits[k], masks[k + 1], frames),
            _explained_share(fits[k + 1], masks[k], frames),
        )
        >= share
        for k in range(len(fits) - 1)
    )


def _explained_share(fit: _ModeFit, in_mode: Mask, frames: _Frames) -> float:
    """Share of the motion of some frames that a constraint explains (within tolerance)."""
    moving = frames.evidence[in_mode]
    explained = fit.distances[in_mode] <= frames.tolerance
    return float(np.sum(moving * explained) / max(np.sum(moving), 1e-12))


# --- robust closed-form fits per mode ---------------------------------------------------------


def _best_fit(candidates: list[type[Constraint]], in_mode: Mask, frames: _Frames) -> _ModeFit:
    """The candidate type whose robust fit leaves the fewest moving DOFs of a mode undescribed."""
    moving = frames.evidence[in_mode]
    best = None
    for cls in candidates:
        params, inside = _robust_params(cls, in_mode, in_mode, frames)
        cost = np.sum(moving * _undescribed_dofs(cls, inside, frames))
        if best is None or cost < best[0]:
            best = (cost, cls, params)
    _, cls, params = best
    return _ModeFit(cls, params, constraint_distances(cls, params, frames.poses))


def _refit(previous: _ModeFit, in_mode: Mask, frames: _Frames) -> _ModeFit:
    """Refit after the mode moved, starting from the frames the previous fit explained."""
    seed = in_mode & (previous.distances <= frames.tolerance)
    if seed.sum() < frames.min_frames:
        seed = in_mode
    cls = previous.constraint
    params, _ = _robust_params(cls, in_mode, seed, frames)
    return _ModeFit(cls, params, constraint_distances(cls, params, frames.poses))


def _robust_params(
    cls: type[Constraint], in_mode: Mask, seed: Mask, frames: _Frames, n_rounds: int = 3
) -> tuple[Params, Array]:
    """Closed-form fit on ``seed``, refitted on the mode's frames it explains (the better half
    while it explains fewer than half), so that frames of a neighbouring mode don't drag it.

    Returns the parameters and the distances [m] of the mode's frames.
    """
    inside = frames.poses[in_mode]
    used = seed[in_mode]
    for _ in range(n_rounds):
        params = cls.initial_guess(inside[used], frames.keypoints)
        distances = constraint_distances(cls, params, inside)
        used = distances <= max(np.median(distances), frames.tolerance)
        if used.sum() < max(cls.n_params(), 3):
            break
    return params, distances


# --- global changepoint search on a grid of candidate boundaries -------------------------------


def changepoint_labels(
    t: ArrayLike,
    poses: ArrayLike,
    evidence: ArrayLike,
    *,
    max_modes: int,
    pose_kind: PoseKind,
    keypoints: ArrayLike | None = None,
    tolerance: float = 0.003,
    min_duration: float = 0.0,
    min_frames: int = 10,
    n_grid: int = 80,
) -> tuple[dict[int, Labels], int]:
    """Least-cost segmentations, free space then constraints, with boundaries on a grid.

    An exact dynamic program over every segmentation whose boundaries lie on ``n_grid`` evenly
    spaced frames. Each candidate segment is fitted in closed form, all segments at once from
    prefix sums: an algebraic sphere through the origin's track (``radius``) and, for poses, the
    flattest plane through two object points' tracks (``line_on_plane``) and a fixed object
    point (``point``, which a hinge also satisfies). The costs are the per-frame costs of the
    module docstring, with a segment's mean squared distance ``ms`` counted as the explained
    fraction ``tolerance² / (tolerance² + ms)`` of each of its frames.

    Parameters
    ----------
    t : (N,) [s]
    poses : (N, 4, 4) object in base [m]
    evidence : (N,) in [0, 1], see :func:`motion_evidence`
    max_modes : largest M
    pose_kind : "position" or "pose"
    keypoints : (K, 3) object frame [m], optional
    tolerance : [m]
    min_duration : shortest mode [s]
    min_frames : fewest frames per mode
    n_grid : number of grid cells

    Returns
    -------
    labels : {M: (N,) int labels 0 .. M-1} for every M in 1 .. max_modes that fits
    cell : frames per grid cell (the resolution of the boundaries)
    """
    t = np.asarray(t, dtype=np.float64)
    poses = np.asarray(poses, dtype=np.float64)
    evidence = np.asarray(evidence, dtype=np.float64)
    n = len(poses)
    n_dof = 6 if pose_kind == "pose" else 3
    grid = np.unique(np.linspace(0, n, min(n_grid, n) + 1).round().astype(int))
    explained = np.zeros((len(grid), len(grid)))
    for dof_removed, ms in _segment_fits(poses, grid, pose_kind, keypoints):
        explained = np.maximum(explained, dof_removed * tolerance**2 / (tolerance**2 + ms))
    # Judge a segment by its interior (one cell in from each end): a boundary off by less than a
    # cell must not spoil a least-squares fit; the per-frame refinement places it exactly.
    start, end = np.triu_indices(len(grid), k=3)
    explained[start, end] = explained[start + 1, end - 1]
    moving = _segment_sums(evidence[:, None], grid)[..., 0]
    latest = _latest_starts(grid, n, min_frames, t, min_duration)
    too_short = grid[:, None] > latest[None, :]  # (start i, end j)
    free = np.where(too_short, np.inf, n_dof * moving)
    constrained = np.where(too_short, np.inf, moving * (n_dof - explained))
    best, starts, out = free[0], [np.zeros(len(grid), dtype=int)], {}
    for n_modes in range(1, max_modes + 1):
        if n_modes > 1:
            total = best[:, None] + constrained
            starts.append(np.argmin(total, axis=0))
            best = np.min(total, axis=0)
        if np.isfinite(best[-1]):
            out[n_modes] = _labels_from_starts(starts, grid, n)
    return out, int(np.ceil(n / (len(grid) - 1)))


def _segment_sums(values: Array, grid: Labels) -> Array:
    """Sums of ``values`` (N, ...) over frames [grid[i], grid[j]): (G, G, ...)."""
    prefix = np.concatenate([np.zeros((1,) + values.shape[1:]), np.cumsum(values, axis=0)])
    at = prefix[grid]
    return at[None, :] - at[:, None]


def _segment_fits(poses: Array, grid: Labels, pose_kind: PoseKind, keypoints):
    """(DOFs removed, mean squared distance (G, G) [m²]) of each closed-form fit per segment."""
    origin = poses[:, :3, 3] - poses[:, :3, 3].mean(axis=0)
    yield 1, _sphere_ms(origin, grid)
    if pose_kind == "pose":
        centred = poses.copy()
        centred[:, :3, 3] = origin
        yield 2, _plane_pair_ms(_point_tracks(centred, keypoints), grid)
        yield 3, _fixed_point_ms(poses[:, :3, :3], origin, grid)


def _sphere_ms(p: Array, grid: Labels) -> Array:
    """Algebraic sphere ``|p|² = 2 c.p + k``; geometric ms ≈ algebraic ms / (2 r)²."""
    rows = np.column_stack([2.0 * p, np.ones(len(p))])[:, None]

    def four_r_squared(x: Array) -> Array:
        return 4.0 * (x[..., 3] + np.sum(x[..., :3] ** 2, axis=-1))

    return _least_squares_ms(rows, np.sum(p**2, axis=1)[:, None], grid, four_r_squared)


def _fixed_point_ms(R: Array, p: Array, grid: Labels) -> Array:
    """A fixed object point ``R q + p = c``: ms per row."""
    rows = np.concatenate([R, -np.broadcast_to(np.eye(3), R.shape)], axis=2)  # (N, 3, 6)

    def three_rows(x: Array) -> Array:
        return np.full(x.shape[:-1], 3.0)

    return _least_squares_ms(rows, -p, grid, three_rows)


def _least_squares_ms(rows: Array, target: Array, grid: Labels, scale) -> Array:
    """Mean squared residual of ``rows x = target`` (rows (N, R, P), target (N, R)) per segment,
    from prefix-summed normal equations, divided by ``scale(x)`` per frame [m²]."""
    ata = _segment_sums(np.einsum("nri,nrj->nij", rows, rows), grid)
    atb = _segment_sums(np.einsum("nri,nr->ni", rows, target), grid)
    btb = _segment_sums(np.sum(target**2, axis=1)[:, None], grid)[..., 0]
    count = np.maximum(grid[None, :] - grid[:, None], 1).astype(np.float64)
    ridge = 1e-9 * count[..., None, None] * np.eye(ata.shape[-1])
    x = np.linalg.solve(ata + ridge, atb[..., None])[..., 0]
    sse = np.maximum(btb - np.einsum("...i,...i->...", x, atb), 0.0)
    with np.errstate(divide="ignore", invalid="ignore"):
        ms = sse / (count * np.abs(scale(x)))
    return np.where(np.isfinite(ms), ms, np.inf)


def _plane_pair_ms(tracks: Array, grid: Labels) -> Array:
    """Mean squared distance to the flattest plane through two point tracks (K, N, 3)."""
    start, end = np.triu_indices(len(grid), k=1)
    sums = [_segment_sums(track, grid)[start, end] for track in tracks]
    scatters = [_segment_sums(np.einsum("ni,nj->nij", track, track), grid)[start, end] for track in tracks]
    n2 = 2.0 * (grid[end] - grid[start])
    flattest = np.full(len(start), np.inf)
    for i in range(len(tracks)):
        for j in range(i + 1, len(tracks)):
            mean = (sums[i] + sums[j]) / n2[:, None]
            scatter = scatters[i] + scatters[j] - n2[:, None, None] * (mean[:, :, None] * mean[:, None, :])
            flattest = np.minimum(flattest, _smallest_eigenvalue(scatter) / n2)
    out = np.full((len(grid), len(grid)), np.inf)
    out[start, end] = flattest
    return out


def _smallest_eigenvalue(A: Array) -> Array:
    """Smallest eigenvalue of symmetric 3x3 matrices (..., 3, 3), in closed form (Smith 1961);
    many times faster than a batched LAPACK call on thousands of tiny matrices."""
    q = np.trace(A, axis1=-2, axis2=-1) / 3.0
    off = A[..., 0, 1] ** 2 + A[..., 0, 2] ** 2 + A[..., 1, 2] ** 2
    diag = (A[..., 0, 0] - q) ** 2 + (A[..., 1, 1] - q) ** 2 + (A[..., 2, 2] - q) ** 2
    p = np.sqrt((diag + 2.0 * off) / 6.0)
    safe = np.where(p > 0, p, 1.0)
    b00, b11, b22 = ((A[..., i, i] - q) / safe for i in range(3))
    b01, b02, b12 = (A[..., 0, 1] / safe, A[..., 0, 2] / safe, A[..., 1, 2] / safe)
    det = b00 * (b11 * b22 - b12**2) - b01 * (b01 * b22 - b12 * b02) + b02 * (b01 * b12 - b11 * b02)
    r = np.clip(det / 2.0, -1.0, 1.0)
    return np.where(p > 0, q + 2.0 * p * np.cos(np.arccos(r) / 3.0 + 2.0 * np.pi / 3.0), q)


# --- helpers ------------------------------------------------------------------------------------


def _point_tracks(poses: Array, keypoints: ArrayLike | None) -> Array:
    """Base-frame tracks (K+1, N, 3) of the keypoints and the origin (the origin alone if none)."""
    points = np.zeros((1, 3))
    if keypoints is not None:
        points = np.vstack([np.asarray(keypoints, dtype=np.float64), points])
    return np.einsum("nij,kj->kni", poses[:, :3, :3], points) + poses[None, :, :3, 3]


def _unit_spread(values: Array) -> Array:
    centred = values - values.mean(axis=0)
    spread = np.sqrt(np.mean(np.sum(centred**2, axis=1)))
    return centred / spread if spread > 0 else centred


def _check_inputs(t: ArrayLike, poses: ArrayLike, pose_kind: str) -> tuple[Array, Array]:
    t = np.asarray(t, dtype=np.float64)
    if t.ndim != 1 or not np.all(np.isfinite(t)) or np.any(np.diff(t) <= 0):
        msg = f"segment: t: expected (N,) finite increasing times [s], got shape {t.shape}"
        raise FitError(msg)
    try:
        poses = check_poses(poses)
    except ValueError as error:
        msg = f"segment: {error}"
        raise FitError(msg) from None
    if len(poses) != len(t):
        msg = f"segment: poses: expected {len(t)} poses (one per time), got {len(poses)}"
        raise FitError(msg)
    if pose_kind not in ("position", "pose"):
        msg = f"segment: pose_kind: expected 'position' or 'pose', got {pose_kind!r}"
        raise FitError(msg)
    return t, poses
