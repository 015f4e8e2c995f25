"""The segmenter: counts of modes, the paper's GMM, constraint refinement and boundaries."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike
from sklearn.base import BaseEstimator
from sklearn.mixture import GaussianMixture
from threadpoolctl import threadpool_limits

from ..checks import positive
from ..constraints import CONSTRAINT_TYPES, Constraint, get_constraint
from ..constraints.base import chi2_quantile
from ..errors import FitError
from ..geometry import check_poses
from ..keypoints import PoseKind
from ..segments import Array, Labels, Mask, Segmentation
from .changepoint import changepoint_labels
from .evidence import (
    Frames,
    best_fit,
    constraint_distances,
    frame_costs,
    motion_evidence,
    plausible,
    refit,
    robust_params,
    spread,
)
from .gmm import mixture_start, pose_features, projected_weights
from .labels import contiguous_labels, labels_from_boundaries, latest_starts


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
        Shortest mode, and the time of motion (in a third of the object's DOFs) an extra mode
        must explain to be worth it. A demonstrator holds each contact for several seconds so that it can be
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
        for name in ("tolerance", "min_duration", "noise_floor"):  # sklearn checks settings in fit
            positive(name, getattr(self, name))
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
        start = {} if init is None else mixture_start(features, init, n_modes)
        gmm = GaussianMixture(
            n_components=n_modes, covariance_type="full", random_state=self.random_state, **start
        ).fit(features)
        order = np.argsort(gmm.means_[:, 0])
        return _Mixture(gmm, order, projected_weights(gmm, features[:, 0])[:, order])

    def _frames(self, t: Array, poses: Array, pose_kind: PoseKind, keypoints) -> Frames:
        return Frames(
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

    def _refined(self, counts: list[int], frames: Frames, pose_kind: PoseKind) -> dict[int, _Result]:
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
        self, labels: Labels, frames: Frames, candidates: list[type[Constraint]], cell: int
    ) -> _Result:
        """Per-frame refinement of a coarse segmentation, each boundary within one grid cell.

        Each mode takes the candidate type that describes its motion best; then its robust fit
        and the exact dynamic program alternate. A refit starts from the frames the previous fit
        explained, so that a mode grows along its constraint instead of drifting to a
        compromise with its neighbours.
        """
        n_modes = int(labels.max()) + 1
        reachable = _near_modes(labels, cell)
        fits = [best_fit(candidates, labels == m, frames) for m in range(1, n_modes)]
        for _ in range(self.max_iter):
            cost = frame_costs(fits, frames)
            new_labels = contiguous_labels(
                np.where(reachable, cost, np.inf),
                self.min_frames,
                t=frames.t,
                min_duration=self.min_duration,
            )
            if np.array_equal(new_labels, labels):
                break
            labels = new_labels
            fits = [refit(fit, labels == m, frames) for m, fit in enumerate(fits, 1)]
        per_mode = mode_penalty(self.min_duration, frames.t, frames.n_dof)
        score = cost[np.arange(len(labels)), labels].sum() + (n_modes - 1) * per_mode
        if not plausible(fits, labels, frames, self.min_explained):
            score = np.inf
        return _Result(float(score), labels, ["free"] + [fit.constraint.type for fit in fits])

    def _place_boundaries(
        self, labels: Labels, types: list[str], mixture: _Mixture, frames: Frames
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
        if spread(frames, fitted) < self.min_motion:  # its constraint is hardly determined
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
        return labels_from_boundaries(_clip_starts(starts, labels, frames), len(labels))

    def _holds(self, cls: type[Constraint], start: int, end: int, frames: Frames) -> tuple[Mask, Mask]:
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
        params, _ = robust_params(cls, core, core, frames)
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


def mode_penalty(min_duration: float, t: Array, n_dof: int) -> float:
    """Cost [DOF x frames] an extra mode must save: ``min_duration`` of motion in a third of the
    object's DOFs (one for positions, two for poses; a frame's cost counts undescribed DOFs, so
    a pose frame carries twice a position frame's)."""
    return min_duration / float(np.median(np.diff(t))) * n_dof / 3.0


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


def _clip_starts(starts: list[int], labels: Labels, frames: Frames) -> list[int]:
    """Keep every mode at least ``min_frames`` and ``min_duration`` long; a start that cannot
    move so far keeps its place in ``labels``."""
    t, n = frames.t, len(labels)
    original = np.flatnonzero(np.diff(labels)) + 1
    bounds = [0] + list(starts) + [n]
    for k in range(1, len(bounds) - 1):
        earliest = _earliest_end(bounds[k - 1], t, frames)
        latest = latest_starts(np.array([bounds[k + 1]]), n, frames.min_frames, t, frames.min_duration)[0]
        bounds[k] = int(np.clip(bounds[k], earliest, latest)) if earliest <= latest else int(original[k - 1])
    return bounds[1:-1]


def _earliest_end(start: int, t: Array, frames: Frames) -> int:
    """Earliest frame index at which a mode starting at ``start`` may end (exclusive)."""
    by_time = int(np.searchsorted(t, t[start] + frames.min_duration, side="left")) + 1
    return max(start + frames.min_frames, by_time)


def _near_modes(labels: Labels, cell: int) -> Mask:
    """(N, M): which modes a frame may take when boundaries move at most ``cell`` frames."""
    n_modes = int(labels.max()) + 1
    reachable = np.zeros((len(labels), n_modes), dtype=bool)
    for mode in range(n_modes):
        index = np.flatnonzero(labels == mode)
        reachable[max(0, index[0] - cell) : index[-1] + 1 + cell, mode] = True
    return reachable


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
