"""Where contacts begin and end: boundary placement after the mode count and types are known."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..constraints import Constraint, get_constraint
from ..constraints.base import chi2_quantile
from ..segments import Array, Labels, Mask
from .evidence import Frames, constraint_distances, robust_params, spread
from .features import pose_features
from .labels import labels_from_boundaries, latest_starts


@dataclass(frozen=True)
class BoundaryRules:
    """The settings of :func:`place_boundaries` (see ``ConstraintSegmenter``)."""

    approach_time: float
    noise_factor: float
    noise_floor: float
    break_time: float
    min_motion: float


def place_boundaries(labels: Labels, types: list[str], frames: Frames, rules: BoundaryRules) -> Labels:
    """Move the boundaries to where the contacts begin and end, the way a person labels.

    The first contact begins where its constraint, fitted away from its approach, starts
    holding (:func:`holds`) without a break, walking back in time; if the free-space motion has
    not ended there (:func:`free_motion_end`), it begins where it ends, but at most
    ``approach_time`` later: the fit cannot tell the last of the approach from contact, the
    motion shows the hand settle. When the contact's fitted frames move less than
    ``min_motion`` (rms), they hardly determine its constraint (any sphere fits a patch a few
    millimetres wide), so where it holds says nothing: the contact then begins where the
    free-space motion ends. A contact followed by one that removes as many DOFs (one sphere,
    then another) lasts while its constraint holds, and the next begins where its own
    constraint, fitted from there on without its approach, starts holding: the frames in
    between (the cable wrapping onto the next pivot) stay with the earlier contact, as where
    both hold. A tighter constraint (a hinge after a line on a plane) keeps its place.
    """
    starts = list(np.flatnonzero(np.diff(labels)) + 1)
    if not starts:
        return labels
    classes = [get_constraint(name) for name in types[1:]]
    ends = starts[1:] + [len(labels)]
    settled = free_motion_end(frames, starts[0], ends[0])
    holding, fitted = holds(classes[0], starts[0], ends[0], frames, rules)
    approach = edge_of_run(holding, int(np.argmax(fitted)), -1, frames.t, rules.break_time)
    if spread(frames, fitted) < rules.min_motion:  # its constraint is hardly determined
        starts[0] = settled
    else:
        latest = int(np.searchsorted(frames.t, frames.t[approach] + rules.approach_time))
        starts[0] = int(np.clip(settled, approach, latest))
    for k in range(1, len(starts)):
        if classes[k].dof_removed == classes[k - 1].dof_removed:
            holding, _ = holds(classes[k - 1], starts[k - 1], starts[k], frames, rules)
            broken = edge_of_run(holding, starts[k] - 1, +1, frames.t, rules.break_time) + 1
            broken = min(broken, ends[k] - frames.min_frames)  # the next mode keeps its frames
            holding, fitted = holds(classes[k], max(broken, starts[k]), ends[k], frames, rules)
            begun = edge_of_run(holding, int(np.argmax(fitted)), -1, frames.t, rules.break_time)
            starts[k] = max(broken, begun)
    return labels_from_boundaries(_clip_starts(starts, labels, frames), len(labels))


def free_motion_end(frames: Frames, start: int, end: int, rounds: int = 50) -> int:
    """Where free space ends among frames [0, end), from a first guess ``start``.

    Free space and the contact are each described by a Gaussian over the pose features with
    time (:func:`~.features.pose_features`, the paper's features), fitted to the frames before
    and after the split; the split moves to where the two describe the frames best (the most
    likely contiguous labelling), and the Gaussians are refitted, until the split settles (at
    most ``rounds`` times): the
    contiguous, hard-assignment version of the paper's mixture started from these modes, which
    sees the hand arrive where the contact happens and settle there.
    """
    x = pose_features(frames.t[:end], frames.poses[:end], pose_kind=frames.pose_kind)
    lo, hi = frames.min_frames, end - frames.min_frames
    split = int(np.clip(start, lo, hi))
    for _ in range(rounds):
        before, after = _gaussian_log_likelihood(x, x[:split]), _gaussian_log_likelihood(x, x[split:])
        gain = np.concatenate([[0.0], np.cumsum(before - after)])  # labelling [0, j) free
        new = lo + int(np.argmax(gain[lo : hi + 1]))
        if new == split:
            break
        split = new
    return split


def _gaussian_log_likelihood(x: Array, sample: Array) -> Array:
    """(N,) log density of rows of ``x`` under the Gaussian of ``sample`` (ridged covariance)."""
    mean = sample.mean(axis=0)
    covariance = np.cov(sample.T) + 1e-6 * np.eye(x.shape[1])
    sign, logdet = np.linalg.slogdet(covariance)
    d = x - mean
    return -0.5 * (np.einsum("ni,ij,nj->n", d, np.linalg.inv(covariance), d) + logdet)


def holds(cls: type[Constraint], start: int, end: int, frames: Frames, rules: BoundaryRules
          ) -> tuple[Mask, Mask]:  # fmt: skip
    """(N,) frames within noise of a constraint fitted to frames [start, end) less its
    approach, and (N,) the frames it was fitted to.

    The fit leaves out the first ``approach_time`` of the mode; the noise scale is the robust
    rms distance of the fitted frames, a frame holds within ``noise_factor`` times that,
    clipped to [``noise_floor``, ``tolerance``].
    """
    core = np.zeros(len(frames.t), dtype=bool)
    core[start:end] = True
    settled = core & (frames.t >= frames.t[start] + rules.approach_time)
    if settled.sum() >= frames.min_frames:
        core = settled
    (params,), _ = robust_params(cls, [core], [core], [frames], other_starts=False)
    distances = constraint_distances(cls, params, frames.poses)
    rows = max(cls.n_rows, 1)
    noise = np.sqrt(np.median(distances[core] ** 2) * rows / chi2_quantile(0.5, rows))
    threshold = np.clip(rules.noise_factor * noise, rules.noise_floor, frames.tolerance)
    return distances <= threshold, core


def edge_of_run(holding: Mask, begin: int, step: int, t: Array, break_time: float) -> int:
    """Walking from frame ``begin`` by ``step`` (-1 or +1), the last frame that holds before
    frames stop holding for ``break_time`` [s] (shorter lapses are glitches)."""
    edge, lapse_from = begin, None
    for i in range(begin + step, -1 if step < 0 else len(holding), step):
        if holding[i]:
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
