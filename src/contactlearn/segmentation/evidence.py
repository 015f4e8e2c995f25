"""Motion evidence, per-frame costs and robust closed-form fits of a mode's constraint."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from ..constraints import Constraint, Params
from ..constraints.base import chi2_quantile, on_object
from ..keypoints import PoseKind
from ..segments import Array, Labels, Mask


@dataclass(frozen=True)
class Frames:
    """What the refinement needs about one demonstration."""

    t: Array  # (N,) [s]
    poses: Array  # (N, 4, 4) object in base [m]
    keypoints: Array | None  # (K, 3) object frame [m]
    evidence: Array  # (N,) in [0, 1]: how much the object moves around each frame
    n_dof: int  # 3 for positions, 6 for poses
    pose_kind: PoseKind
    tolerance: float  # [m]
    min_duration: float  # [s]
    min_frames: int
    max_gap: float  # [s]


@dataclass(frozen=True)
class ModeFit:
    """Closed-form constraint fit of one constrained mode of the demonstrations of a task: one
    geometry, but each demonstration its own value of the type's ``nuisance`` parameters."""

    constraint: type[Constraint]
    params: list[Params]  # per demonstration
    distances: list[Array]  # per demonstration, (N_d,) [m] of every frame from the constraint


def motion_evidence(
    t: ArrayLike,
    poses: ArrayLike,
    *,
    keypoints: ArrayLike | None = None,
    window: float = 0.5,
    scale: float = 0.01,
) -> Array:
    """How much each frame tells about constraints: ``min(1, travel / scale)``.

    ``travel`` is how far the object's points (its keypoints, or its origin) move, rms, over
    ``window`` centred on the frame: the displacement from the mean of the window's first half
    of frames to the mean of its second half, scaled by the window's span over the time between
    the halves (two frames: their displacement), less what the frames' noise
    (:func:`noise_level`) adds to it. Noise is no motion: a slow demonstration would otherwise
    gather evidence in proportion to its length, and the means let a high frame rate resolve
    motion below the noise of one frame.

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
    tracks = point_tracks(np.asarray(poses, dtype=np.float64), keypoints)
    first = np.searchsorted(t, t - window / 2)
    last = np.searchsorted(t, t + window / 2, side="right") - 1
    split = (first + last) // 2  # the first half is first..split, the second split+1..last
    end = np.maximum(last, split + 1)  # a window of one frame has no second half (travel 0)
    times = t[None, :, None]
    time_apart = (_means(times, split + 1, end) - _means(times, first, split))[0, :, 0]
    stretch = np.where(last > first, (t[last] - t[first]) / np.maximum(time_apart, 1e-12), 0.0)
    moved = _means(tracks, split + 1, end) - _means(tracks, first, split)
    squared = np.mean(np.sum(moved**2, axis=2), axis=0)
    noise = 3.0 * noise_level(tracks) ** 2 * (1.0 / (split - first + 1) + 1.0 / np.maximum(last - split, 1))
    travel = stretch * np.sqrt(np.maximum(squared - noise, 0.0))
    return np.minimum(travel / scale, 1.0)


def _means(values: Array, start: Array, stop: Array) -> Array:
    """(K, N, D) means of ``values`` (K, N, D) over the frames ``start[i] .. stop[i]``
    (inclusive; ``stop`` is clipped to the last frame)."""
    total = np.concatenate([np.zeros_like(values[:, :1]), np.cumsum(values, axis=1)], axis=1)
    stop = np.minimum(stop, values.shape[1] - 1)
    count = np.maximum(stop - start + 1, 1)[None, :, None]
    return (total[:, stop + 1] - total[:, start]) / count


def noise_level(tracks: Array) -> float:
    """[m] standard deviation per axis of the frame-to-frame noise of point tracks (K, N, 3),
    from their second differences (``6 sigma^2`` each axis where the motion is smooth), by
    the median so that fast, accelerating stretches don't count; 0 with fewer than 3 frames."""
    if tracks.shape[1] < 3:
        return 0.0
    second = tracks[:, 2:] - 2.0 * tracks[:, 1:-1] + tracks[:, :-2]
    squared = np.sum(second**2, axis=2)
    return float(np.sqrt(np.median(squared) / (6.0 * chi2_quantile(0.5, 3))))


def time_weights(t: ArrayLike, max_gap: float) -> Array:
    """(N,) the time each frame stands for, in median frame intervals: half of each interval to
    its neighbours, an interval counted as at most ``max_gap`` [s]. Evidence weighted so does
    not depend on the frame rate, nor on how many frames a gate dropped from a stretch."""
    steps = np.minimum(np.diff(np.asarray(t, dtype=np.float64)), max_gap)
    share = np.concatenate([[0.0], steps / 2]) + np.concatenate([steps / 2, [0.0]])
    share[[0, -1]] *= 2.0
    return share / float(np.median(steps))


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


def frame_costs(fits: list[ModeFit], frames: Frames, demo: int = 0) -> Array:
    """(N, M) motion-weighted DOFs each frame of demonstration ``demo`` leaves undescribed in
    each mode; 0 is free space."""
    undescribed = [np.full(len(frames.poses), float(frames.n_dof))]
    undescribed += [_undescribed_dofs(fit.constraint, fit.distances[demo], frames) for fit in fits]
    return frames.evidence[:, None] * np.column_stack(undescribed)


def _undescribed_dofs(constraint: type[Constraint], distances: Array, frames: Frames) -> Array:
    """DOFs of each frame a constraint leaves undescribed, from the frames' distances [m]."""
    explained = 1.0 - np.minimum((distances / frames.tolerance) ** 2, 1.0)
    return frames.n_dof - constraint.dof_removed * explained


def plausible(fits: list[ModeFit], labels: list[Labels], task: list[Frames], share: float, *,
              cable_wraps: bool = True) -> bool:  # fmt: skip
    """Every constrained mode is seen for ``min_duration`` in every demonstration
    (:func:`observed_time`), touches the object (:func:`on_object`) and is explained by its
    constraint (over all the demonstrations), and no two neighbouring modes are one contact
    (each one's constraint explaining the other's frames), and (``cable_wraps``) a cable pivot
    after a cable pivot is a wrap (:func:`_wraps`)."""
    masks = [[lab == mode for lab in labels] for mode in range(1, len(fits) + 1)]
    keypoints = task[0].keypoints
    if not all(on_object(fit.constraint, params, keypoints) for fit in fits for params in fit.params):
        return False
    if any(
        observed_time(f.t[m], f.max_gap) < f.min_duration
        for mode in masks
        for f, m in zip(task, mode, strict=True)
    ):
        return False
    if any(_own_time(fits, k, masks[k][d], f, d) < f.min_duration
           for k in range(len(fits)) for d, f in enumerate(task)):  # fmt: skip
        return False
    if not all(_explained_share(fit, mask, task) >= share for fit, mask in zip(fits, masks, strict=True)):
        return False
    if cable_wraps and not all(_wraps(before, after) for before, after in zip(fits, fits[1:], strict=False)):
        return False
    return not any(
        min(_explained_share(fits[k], masks[k + 1], task), _explained_share(fits[k + 1], masks[k], task))
        >= share
        for k in range(len(fits) - 1)
    )


def _own_time(fits: list[ModeFit], k: int, mask: Mask, frames: Frames, demo: int) -> float:
    """[s] how long constrained mode ``k + 1`` is seen in demonstration ``demo`` where no
    neighbouring contact's constraint explains its frames as well (holds there, removing as many
    DOFs: a hinge about a line on the plane keeps the line on it): a contact must be the only
    explanation of its frames for ``min_duration``, or a sphere through the end of the free
    approach and the start of the real contact counts the contact's time as its own."""
    own = mask.copy()
    for j in (k - 1, k + 1):
        if 0 <= j < len(fits) and fits[j].constraint.dof_removed >= fits[k].constraint.dof_removed:
            own &= fits[j].distances[demo] > frames.tolerance
    share = time_weights(frames.t, frames.max_gap) * float(np.median(np.diff(frames.t)))
    return float(np.sum(share[own]))


def _wraps(before: ModeFit, after: ModeFit) -> bool:
    """Whether a contact after a contact is physically one: a cable taut to a pivot (``radius``)
    that catches on a further pivot is shorter from then on, in every demonstration (a longer
    one would be the cable unwrapping while it stays taut, which a demonstration of a task does
    not show; a smooth free approach fitted a small sphere before the real one does)."""
    if not before.constraint.type == after.constraint.type == "radius":
        return True
    return all(float(np.ravel(b["radius"])[0]) > float(np.ravel(a["radius"])[0])
               for b, a in zip(before.params, after.params, strict=True))  # fmt: skip


def _explained_share(fit: ModeFit, in_mode: list[Mask], task: list[Frames]) -> float:
    """Share of the motion of some frames that a constraint explains (within tolerance)."""
    moving = np.concatenate([f.evidence[m] for f, m in zip(task, in_mode, strict=True)])
    explained = np.concatenate(
        [d[m] <= f.tolerance for f, d, m in zip(task, fit.distances, in_mode, strict=True)]
    )
    return float(np.sum(moving * explained) / max(np.sum(moving), 1e-12))


def spread(frames: Frames, mask: Mask) -> float:
    """Rms distance [m] of the object's points (keypoints, or origin) from their mean over
    the frames of ``mask``."""
    tracks = point_tracks(frames.poses[mask], frames.keypoints)
    return float(np.sqrt(np.mean(np.sum((tracks - tracks.mean(axis=1, keepdims=True)) ** 2, axis=2))))


def best_fit(candidates: list[type[Constraint]], in_mode: list[Mask], task: list[Frames]) -> ModeFit:
    """The candidate type whose robust fit leaves the fewest moving DOFs of a mode undescribed."""
    best = None
    for cls in candidates:
        params, inside = robust_params(cls, in_mode, in_mode, task)
        cost = sum(np.sum(f.evidence[m] * _undescribed_dofs(cls, d, f))
                   for f, m, d in zip(task, in_mode, inside, strict=True))  # fmt: skip
        if best is None or cost < best[0]:
            best = (cost, cls, params)
    _, cls, params = best
    return _mode_fit(cls, params, task)


def refit(previous: ModeFit, in_mode: list[Mask], task: list[Frames]) -> ModeFit:
    """Refit after the mode moved, starting from the frames the previous fit explained."""
    seed = [m & (d <= f.tolerance) for m, d, f in zip(in_mode, previous.distances, task, strict=True)]
    if sum(int(s.sum()) for s in seed) < task[0].min_frames:
        seed = in_mode
    params, _ = robust_params(previous.constraint, in_mode, seed, task, other_starts=False)
    return _mode_fit(previous.constraint, params, task)


def _mode_fit(cls: type[Constraint], params: list[Params], task: list[Frames]) -> ModeFit:
    distances = [constraint_distances(cls, p, f.poses) for p, f in zip(params, task, strict=True)]
    return ModeFit(cls, params, distances)


def robust_params(
    cls: type[Constraint],
    in_mode: list[Mask],
    seed: list[Mask],
    task: list[Frames],
    n_rounds: int = 3,
    *,
    other_starts: bool = True,
) -> tuple[list[Params], list[Array]]:
    """Closed-form fit on ``seed``, refitted on the mode's frames it explains (the better half
    while it explains fewer than half), so that frames of a neighbouring mode don't drag it.
    One geometry for all the demonstrations, each with its own ``nuisance`` parameters
    (:meth:`~contactlearn.constraints.Constraint.initial_guess_grouped`). The same is started
    from the middle half, the first and the last half of the mode's frames as well (a mode
    whose ends hold a neighbour's frames), and the start whose fit leaves the fewest moving
    DOFs undescribed wins (unless not ``other_starts``).

    Returns the parameters and the distances [m] of the mode's frames, per demonstration.
    """
    inside = np.concatenate([f.poses[m] for f, m in zip(task, in_mode, strict=True)])
    groups = np.concatenate([np.full(int(m.sum()), d) for d, m in enumerate(in_mode)])
    moving = np.concatenate([f.evidence[m] for f, m in zip(task, in_mode, strict=True)])
    given = np.concatenate([s[m] for s, m in zip(seed, in_mode, strict=True)])
    best = None
    for used in [given, *(_parts(groups) if other_starts else [])]:
        params, distances = _trimmed_closed_form(cls, inside, groups, used, task, n_rounds)
        cost = float(np.sum(moving * _undescribed_dofs(cls, distances, task[0])))
        if best is None or cost < best[0]:
            best = (cost, params, distances)
    _, params, distances = best
    return params, [distances[groups == d] for d in range(len(task))]


def _parts(groups: Array) -> list[Mask]:
    """The middle half, the first half and the last half of each demonstration's frames."""
    position = np.zeros(len(groups))
    for g in np.unique(groups):
        index = np.flatnonzero(groups == g)
        position[index] = np.linspace(0.0, 1.0, len(index))
    return [(position >= 0.25) & (position <= 0.75), position <= 0.5, position >= 0.5]


def _trimmed_closed_form(cls: type[Constraint], inside: Array, groups: Array, used: Mask, task: list[Frames],
                         n_rounds: int) -> tuple[list[Params], Array]:  # fmt: skip
    tolerance, keypoints = task[0].tolerance, task[0].keypoints
    distances = np.zeros(len(inside))
    params = cls.initial_guess_grouped(inside, groups, len(task), keypoints)
    for _ in range(n_rounds):
        if used.sum() < max(cls.n_params(), 3):
            break
        params = cls.initial_guess_grouped(inside[used], groups[used], len(task), keypoints)
        for d, p in enumerate(params):
            distances[groups == d] = constraint_distances(cls, p, inside[groups == d])
        used = distances <= max(np.median(distances), tolerance)
    else:
        return params, distances
    for d, p in enumerate(params):
        distances[groups == d] = constraint_distances(cls, p, inside[groups == d])
    return params, distances


def point_tracks(poses: Array, keypoints: ArrayLike | None) -> Array:
    """Base-frame tracks (K+1, N, 3) of the keypoints and the origin (the origin alone if none)."""
    points = np.zeros((1, 3))
    if keypoints is not None:
        points = np.vstack([np.asarray(keypoints, dtype=np.float64), points])
    return np.einsum("nij,kj->kni", poses[:, :3, :3], points) + poses[None, :, :3, 3]
