"""The constraint segmenter: mode counts, types and boundaries from constraint fits."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Literal

import numpy as np
from numpy.typing import NDArray

from ..checks import positive
from ..constraints import CONSTRAINT_TYPES, Constraint, get_constraint
from ..constraints.base import chi2_quantile
from ..errors import FitError
from ..segments import Array, Labels, Segmentation
from .boundaries import BoundaryRules, place_boundaries
from .changepoint import changepoint_labels
from .evidence import Frames, ModeFit, best_fit, frame_costs, motion_evidence, plausible, refit, time_weights
from .labels import contiguous_labels
from .settings import Settings
from .track import PoseTrack, as_tracks, candidate_counts


class ConstraintSegmenter(Settings):
    """Segment demonstrations into contiguous contact modes by constraint fits.

    Mode 0 is free space, every later mode follows one constraint; the method is in the
    package docstring. Follows the scikit-learn estimator contract: settings in ``__init__``,
    ``fit(X)`` returns self, results in attributes ending in ``_``.

    Parameters
    ----------
    n_modes : int or "auto"
        Number of modes M including free space, or ``"auto"`` to choose it in ``1 .. max_modes``.
    max_modes : int
        Largest M tried by ``"auto"``.
    penalty : float
        Scale of the cost an extra mode must save (1: ``min_duration`` of motion in a third of
        the object's DOFs); the main setting of the mode count.
    tolerance : float [m]
        A constraint explains a frame when it misses it by less than this (rms over the
        constraint's rows). 3 mm is three times the ~1 mm noise of the camera keypoints, and the
        rigid-fit gate of the keypoints themselves.
    min_duration : float [s]
        Shortest mode, and the time of motion (in a third of the object's DOFs) an extra mode
        must explain to be worth it (times ``penalty``).
    min_motion : float [m]
        The object *moves* at a frame when its points travel this far within ``motion_window``
        around it (motion evidence 1; proportionally less below).
    motion_window : float [s]
        Time window of ``min_motion``.
    min_explained : float
        Least share of a constrained mode's motion its constraint must explain for the mode to
        count as a contact.
    min_frames : int
        Fewest frames in a mode whatever the frame rate (a constraint fit needs them).
    candidates : sequence of str or None
        Constraint types a constrained mode may follow; default every type the pose kind
        supports (``radius`` for positions; ``radius, point, line_on_plane, hinge`` for poses).
    max_iter : int
        Most fit / re-segment rounds of the per-frame refinement.
    approach_time : float [s]
        How long closing in on a contact takes (a cable pulled taut, a rake settling on the
        table): the first ``approach_time`` of a contact stays out of the fit that decides
        where it begins, and the end of the free-space motion may delay the start by at most
        this much.
    noise_factor : float
        A frame holds a constraint when it lies within this many noise levels of it.
    noise_floor : float [m]
        Least such threshold; the largest is ``tolerance``.
    break_time : float [s]
        A contact starts (walking back in time) or ends only where frames stop holding its
        constraint for this long; shorter lapses are vision glitches.
    max_gap : float [s]
        A constrained mode must be *seen* for ``min_duration``: a gap in the frames counts as
        at most this much.
    max_frames : int
        A longer demonstration is decided on one frame per ``1 / max_frames`` of its duration
        (the evidence is measured on every frame and averaged over the frames each decided one
        stands for, so thinning does not change it); every frame then
        takes the label of the nearest decided one. This keeps the cost linear in the frames.
    cable_wraps : bool
        A cable pivot after a cable pivot (``radius`` after ``radius``) must be a shorter cable,
        the cable caught on a further pivot; ``False`` for a task whose demonstrations unwrap a
        taut cable.

    Attributes
    ----------
    labels_ : list of (N_d,) int
        Mode of each frame of each demonstration, 0 .. M-1 in time order.
    weights_ : list of (N_d, M) float
        Mode of each frame as weights (0 or 1: this method gives no soft assignment).
    n_modes_ : int
        M, as chosen or given (the same for every demonstration).
    scores_ : dict[int, float]
        Model-selection score per candidate M, summed over the demonstrations (lower is
        better; ``inf``: rejected).
    constraint_types_ : list[str]
        Type whose closed-form fit explained each mode best (``"free"`` for mode 0).
    """

    def __init__(
        self,
        *,
        n_modes: int | Literal["auto"] = "auto",
        max_modes: int = 4,
        penalty: float = 1.0,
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
        max_frames: int = 4000,
        cable_wraps: bool = True,
    ) -> None:
        self.n_modes = n_modes
        self.max_modes = max_modes
        self.penalty = penalty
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
        self.max_frames = max_frames
        self.cable_wraps = cable_wraps

    def fit(self, X: PoseTrack | Sequence[PoseTrack], y: None = None) -> ConstraintSegmenter:
        """Segment the demonstrations of one task: one mode count for all of them.

        Parameters
        ----------
        X : PoseTrack or sequence of PoseTrack
        y : ignored

        Returns
        -------
        self
        """
        self._check_settings()
        full = as_tracks(X)
        kept = [_thinned(track.t, self.max_frames) for track in full]
        tracks = [_subset(track, index) for track, index in zip(full, kept, strict=True)]
        evidence = [self._evidence(track, index) for track, index in zip(full, kept, strict=True)]
        results, task = self._search(tracks, evidence, self.tolerance)
        error = _model_error(results)
        if self.noise_factor * error > self.tolerance:  # the data scatter more than the gate allows
            results, task = self._search(tracks, evidence, self.noise_factor * error)
        self.tolerance_ = task[0].tolerance
        self.scores_ = {m: result.score for m, result in results.items()}
        self.n_modes_ = min(self.scores_, key=lambda m: (self.scores_[m], m))
        best = results[self.n_modes_]
        rules = BoundaryRules(self.approach_time, self.noise_factor, self.noise_floor, self.break_time,
                              self.min_motion)  # fmt: skip
        decided = [place_boundaries(labels, best.types, frames, rules)
                   for labels, frames in zip(best.labels, task, strict=True)]  # fmt: skip
        self.labels_ = [_nearest(thin.t, labels, whole.t)
                        for thin, labels, whole in zip(tracks, decided, full, strict=True)]  # fmt: skip
        self.constraint_types_ = best.types
        self.weights_ = [np.eye(self.n_modes_)[labels] for labels in self.labels_]
        return self

    def _search(self, tracks: list[PoseTrack], evidence: list[Array],
                tolerance: float) -> tuple[dict[int, _Result], list[Frames]]:  # fmt: skip
        """The refined, scored segmentation for every common count, with this tolerance [m]."""
        task = [self._frames(track, e, tolerance) for track, e in zip(tracks, evidence, strict=True)]
        coarse = [self._coarse(frames, track) for frames, track in zip(task, tracks, strict=True)]
        counts = sorted(set.intersection(*(set(labels) for labels, _ in coarse)))
        if not counts:
            msg = "segment: the demonstrations hold no common number of modes"
            raise FitError(msg)
        types = self._candidate_types(tracks[0])
        cells = [cell for _, cell in coarse]
        results = {m: self._refine([labels[m] for labels, _ in coarse], task, types, cells) for m in counts}
        return results, task

    def fit_predict(self, X: PoseTrack | Sequence[PoseTrack], y: None = None) -> list[Labels]:
        """:meth:`fit`, returning ``labels_``."""
        return self.fit(X).labels_

    def segmentations(self) -> list[Segmentation]:
        """The fitted result as one :class:`Segmentation` per demonstration."""
        return [Segmentation(labels, weights, self.n_modes_, dict(self.scores_), self.tolerance_)
                for labels, weights in zip(self.labels_, self.weights_, strict=True)]  # fmt: skip

    # --- stages -------------------------------------------------------------------------------

    def _check_settings(self) -> None:
        for name in ("penalty", "tolerance", "min_duration", "noise_floor"):  # checked in fit, as sklearn
            positive(name, getattr(self, name))

    def _evidence(self, track: PoseTrack, kept: NDArray[np.int_]) -> Array:
        """(n,) motion evidence of each kept frame (:func:`_thinned`), measured on all the frames
        and averaged over the ones each kept frame stands for, times the time it stands for
        (:func:`time_weights`): thinning changes neither the evidence nor its noise. The window
        spans at least two kept frames, ``min_motion`` scaled with it (the same speed)."""
        spacing = (track.t[-1] - track.t[0]) / len(kept)
        window = max(self.motion_window, 2.0 * spacing)
        moving = motion_evidence(track.t, track.poses, keypoints=track.keypoints, window=window,
                                 scale=self.min_motion * window / self.motion_window)  # fmt: skip
        binned = np.add.reduceat(moving, kept) / np.diff(np.r_[kept, len(moving)])
        return binned * time_weights(track.t[kept], self.max_gap)

    def _frames(self, track: PoseTrack, evidence: Array, tolerance: float) -> Frames:
        return Frames(
            t=track.t,
            poses=track.poses,
            keypoints=track.keypoints,
            evidence=evidence,
            n_dof=track.n_dof,
            pose_kind=track.pose_kind,
            tolerance=tolerance,
            min_duration=self.min_duration,
            min_frames=self.min_frames,
            max_gap=self.max_gap,
        )

    def _coarse(self, frames: Frames, track: PoseTrack) -> tuple[dict[int, Labels], int]:
        """The global search's segmentation of one demonstration for every count that fits, and
        its grid cell [frames]."""
        counts = candidate_counts(self.n_modes, self.max_modes, len(track.t), self.min_frames)
        coarse, cell = changepoint_labels(
            frames.t, frames.poses, frames.evidence, max_modes=max(counts), pose_kind=track.pose_kind,
            keypoints=frames.keypoints, tolerance=frames.tolerance, min_duration=self.min_duration,
            min_frames=self.min_frames,
        )  # fmt: skip
        fitting = {m: coarse[m] for m in counts if m in coarse}
        if not fitting:
            t = frames.t
            msg = (f"segment: poses: {len(t)} frames over {t[-1] - t[0]:.1f} s cannot hold "
                   f"{counts[0]} mode(s) of at least {self.min_duration} s each")  # fmt: skip
            raise FitError(msg)
        return fitting, cell

    def _candidate_types(self, track: PoseTrack) -> list[type[Constraint]]:
        if self.candidates is not None:
            return [get_constraint(name) for name in self.candidates]
        return [cls for cls in CONSTRAINT_TYPES.values()
                if cls.n_rows and (track.pose_kind == "pose" or not cls.uses_orientation)]  # fmt: skip

    def _refine(self, labels: list[Labels], task: list[Frames], candidates: list[type[Constraint]],
                cells: list[int]) -> _Result:  # fmt: skip
        """Per-frame refinement of coarse segmentations of the demonstrations of a task, each
        boundary within one grid cell.

        Each mode takes the candidate type that describes its motion in all the demonstrations
        best, one geometry for all (the type's ``nuisance`` parameters per demonstration); then
        its robust fit and the exact dynamic program of each demonstration alternate. A refit
        starts from the frames the previous fit explained, so that a mode grows along its
        constraint instead of drifting to a compromise with its neighbours.
        """
        n_modes = int(labels[0].max()) + 1
        reachable = [_near_modes(lab, cell) for lab, cell in zip(labels, cells, strict=True)]
        fits = [best_fit(candidates, [lab == m for lab in labels], task) for m in range(1, n_modes)]
        costs = [frame_costs(fits, frames, d) for d, frames in enumerate(task)]
        for _ in range(self.max_iter):
            new_labels = [
                contiguous_labels(np.where(near, cost, np.inf), self.min_frames, t=frames.t,
                                  min_duration=self.min_duration)
                for near, cost, frames in zip(reachable, costs, task, strict=True)
            ]  # fmt: skip
            if all(np.array_equal(a, b) for a, b in zip(new_labels, labels, strict=True)):
                break
            labels = new_labels
            fits = [refit(fit, [lab == m for lab in labels], task) for m, fit in enumerate(fits, 1)]
            costs = [frame_costs(fits, frames, d) for d, frames in enumerate(task)]
        penalty = sum(self.penalty * mode_penalty(self.min_duration, f.t, f.n_dof) for f in task)
        cost = sum(c[np.arange(len(lab)), lab].sum() for c, lab in zip(costs, labels, strict=True))
        score = cost + (n_modes - 1) * penalty
        if not plausible(fits, labels, task, self.min_explained, cable_wraps=self.cable_wraps):
            score = np.inf
        errors = [_robust_rms(fit, [lab == m for lab in labels]) for m, fit in enumerate(fits, 1)]
        return _Result(float(score), labels, ["free"] + [fit.constraint.type for fit in fits], errors)


@dataclass(frozen=True)
class _Result:
    score: float
    labels: list[Labels]  # per demonstration
    types: list[str]
    errors: list[float]  # [m] each constrained mode's robust rms distance from its constraint


def _model_error(results: dict[int, _Result]) -> float:
    """[m] how far contacts scatter about their geometry in these demonstrations: the median of
    the constrained modes' robust rms distances from their constraints, for the plausible count
    that explains them best, or for any count when none is plausible (scatter can make every
    contact miss the gate too often); 0 if no count has a contact."""
    plausible = [r for r in results.values() if np.isfinite(r.score) and r.errors]
    medians = [float(np.median(r.errors)) for r in plausible or [r for r in results.values() if r.errors]]
    return min(medians, default=0.0)


def _robust_rms(fit: ModeFit, in_mode: list[np.ndarray]) -> float:
    """[m] rms distance of a mode's frames from its constraint, from their median (robust to
    the frames of a neighbouring mode): ``sqrt(median(d^2) rows / chi2_rows(0.5))``."""
    distances = np.concatenate([d[m] for d, m in zip(fit.distances, in_mode, strict=True)])
    rows = max(fit.constraint.n_rows, 1)
    return float(np.sqrt(np.median(distances**2) * rows / chi2_quantile(0.5, rows)))


def mode_penalty(min_duration: float, t: Array, n_dof: int) -> float:
    """Cost [DOF x frames] an extra mode must save: ``min_duration`` of motion in a third of the
    object's DOFs (one for positions, two for poses; a frame's cost counts undescribed DOFs, so
    a pose frame carries twice a position frame's)."""
    return min_duration / float(np.median(np.diff(t))) * n_dof / 3.0


def _thinned(t: Array, max_frames: int) -> NDArray[np.int_]:
    """Indices of the first frame in each of ``max_frames`` equal time bins (all if fewer)."""
    if len(t) <= max_frames:
        return np.arange(len(t))
    bins = np.floor((t - t[0]) / (t[-1] - t[0]) * (max_frames - 1e-9)).astype(int)
    return np.flatnonzero(np.r_[True, np.diff(bins) > 0])


def _subset(track: PoseTrack, index: NDArray[np.int_]) -> PoseTrack:
    if len(index) == len(track.t):
        return track
    return PoseTrack(track.t[index], track.poses[index], track.pose_kind, track.keypoints, track.source)


def _nearest(t_decided: Array, labels: Labels, t: Array) -> Labels:
    """(N,) the label of the nearest decided frame in time, for every frame at times ``t``."""
    if len(t_decided) == len(t):
        return labels
    after = np.clip(np.searchsorted(t_decided, t), 1, len(t_decided) - 1)
    nearest = np.where(t - t_decided[after - 1] <= t_decided[after] - t, after - 1, after)
    return labels[nearest]


def _near_modes(labels: Labels, cell: int) -> np.ndarray:
    """(N, M): which modes a frame may take when boundaries move at most ``cell`` frames."""
    n_modes = int(labels.max()) + 1
    reachable = np.zeros((len(labels), n_modes), dtype=bool)
    for mode in range(n_modes):
        index = np.flatnonzero(labels == mode)
        reachable[max(0, index[0] - cell) : index[-1] + 1 + cell, mode] = True
    return reachable
