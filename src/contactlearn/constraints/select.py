"""Which constraint type explains the frames of one mode best for its complexity.

Criterion (no threshold depends on a file; all scales come from the frames themselves):

1. For each candidate type, fit it (:func:`~.fit.fit_constraint`) and compute its *held-out*
   residual: split the frames into ``FOLDS`` contiguous blocks, refit on the others (Gauss-Newton
   from the full fit), and evaluate the block left out. A real contact keeps predicting frames
   it has not seen; a surface that merely passes through a free-space path does not. Its
   *scale* is read per row at the 80 % quantile of the per-frame norms (as a chi quantile): a
   type must explain 80 % of the frames.
2. ``noise``: the white tracking noise, from second differences within each demo
   (``1.4826 MAD / sqrt(6)``, rms over components) of the tracked points and of each type's
   residual rows. Smooth motion adds to second differences, so each is an upper bound of the
   noise; the smallest is used. (The keypoints' own tracks overstate it for a rigid body whose
   pose averages them; a wrong type's rows can follow fast motion.)
3. ``score = scale / sigma`` with ``sigma = max(noise, tolerance / HOLD_SCORE)``: real contacts
   carry mm-level slow model error (cable stretch, tracking bias) that white noise does not
   capture, so an error below ``tolerance`` -- by default the 3 mm rigidity gate of the pose
   recovery, the error the tracking itself is trusted to -- cannot condemn a constraint.
4. A type *holds* when its score is at most ``HOLD_SCORE``, i.e. its held-out scale is at most
   ``max(HOLD_SCORE noise, tolerance)``. A holding type is *resolved* (rejected) when its
   score exceeds ``RESOLVE_RATIO`` times the best holding type's: a specialization
   that predicts the same frames several times worse than a looser type is wrong (a resting
   cable contact also lies within the tolerance of a fixed point). The choice is the remaining
   type that removes the most degrees of freedom (ties: the lower score); ``free`` when none
   holds. ``free`` is reported with the score ``HOLD_SCORE`` (it "explains" anything at that
   cost).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike

from ..errors import FitError
from ..geometry import check_poses
from . import get_constraint
from .base import Array, chi_quantile, on_object
from .fit import ConstraintFit, _check_groups, check_known, fit_constraint, held_out_residuals
from .motion import point_tracks, white_noise

#: Held-out residual (per row, in noise scales) up to which a constraint is taken to hold.
HOLD_SCORE = 4.0
FOLDS = 5
#: Default model-error tolerance [m]: the keypoint rigidity gate of the pose recovery.
TOLERANCE = 0.003
#: A holding type whose held-out residual is this many times the best holding type's is rejected.
RESOLVE_RATIO = 3.0
#: The held-out residual's scale is read at this quantile: a type must explain 80 % of the frames
#: (a median would accept a type that fits only half of them; a maximum, no segmentation slip).
SCORE_QUANTILE = 0.8
#: A verdict is a close call when the held-out residual lies within this factor of the bar.
CLOSE_CALL = 1.25
#: The candidates are screened on at most about this many frames (every k-th of each demo); the
#: chosen type is then fitted to all of them. A choice needs no more; the cost stays linear.
SCREEN_FRAMES = 4000
#: Candidate types per pose kind: a single tracked point has no orientation.
CANDIDATES = {
    "position": ("free", "radius", "point"),
    "pose": ("free", "radius", "point", "line_on_plane", "hinge"),
}


def select_constraint(
    poses: ArrayLike,
    *,
    candidates: Sequence[str] | None = None,
    pose_kind: Literal["position", "pose"],
    keypoints: ArrayLike | None = None,
    known: Mapping[str, ArrayLike] | None = None,
    groups: ArrayLike | None = None,
    tolerance: float = TOLERANCE,
    random_state: int = 0,
) -> tuple[ConstraintFit, dict[str, float]]:
    """Fit every candidate type and return the chosen fit with a score per candidate.

    Parameters
    ----------
    poses : (N, 4, 4) object in base frame [m]
    candidates : type names to consider; default ``CANDIDATES[pose_kind]``
    pose_kind : "position" (one keypoint: orientation unknown) or "pose" (SE(3))
    keypoints : (K, 3) reference keypoints in the object frame [m]
    known : parameter values to hold fixed, applied to the types that have them
    groups : (N,) int, the demonstration each frame comes from
    tolerance : [m] held-out residual below which model error is not held against a type
    random_state : seed of the bootstrap

    Returns
    -------
    fit : ConstraintFit of the chosen type
    scores : {type: score}; see the module docstring (lower is better, ``free`` = HOLD_SCORE)
    """
    if pose_kind not in CANDIDATES:
        msg = f"pose_kind: expected 'position' or 'pose', got {pose_kind!r}"
        raise FitError(msg)
    names = list(CANDIDATES[pose_kind] if candidates is None else candidates)
    for name in names:
        _check_candidate(name, pose_kind)
    poses = check_poses(poses)
    kp = None if keypoints is None else np.asarray(keypoints, dtype=np.float64).reshape(-1, 3)
    _check_known_used(names, known)
    for name in names:  # a wrong size must be said, not make the types that have it fail
        check_known(get_constraint(name), _known_for(name, known, pose_kind))
    demo_of = _check_groups(groups, len(poses), "selection")
    thin = _thinned(demo_of, SCREEN_FRAMES)
    held = {name: _held_out(name, poses[thin], kp, _known_for(name, known, pose_kind), demo_of[thin])
            for name in names if get_constraint(name).n_rows}  # fmt: skip
    track_noise = white_noise(point_tracks(poses, kp), demo_of)
    noise = min([track_noise] + [n for _, n, _ in held.values()])
    sigma = max(noise, tolerance / HOLD_SCORE)
    scores = {name: held[name][0] / sigma if name in held else HOLD_SCORE for name in names}
    chosen = _choose(names, scores, floor=track_noise / sigma)
    per_demo = chosen in held and held[chosen][2]
    fit = fit_constraint(chosen, poses, keypoints=kp, known=_known_for(chosen, known, pose_kind),
                         groups=groups, random_state=random_state, per_demo=per_demo)  # fmt: skip
    return fit, scores


def close_calls(scores: Mapping[str, float], chosen: str) -> list[tuple[str, float]]:
    """Types whose verdict hinged on a small margin, as ``(type, score / HOLD_SCORE)``.

    The ratio is the held-out residual over the largest a holding type may have (the bar).
    With ``free`` chosen: the constrained types that missed the bar by less than ``CLOSE_CALL``
    (a contact the data nearly confirm); otherwise the chosen type, if it passed by less than
    that (free motion that may merely line up with the constraint), or if it missed the bar
    (the best of the constrained candidates when ``free`` was not one, ratio > 1).
    """
    if chosen == "free":
        return [(name, score / HOLD_SCORE) for name, score in scores.items()
                if name != "free" and HOLD_SCORE < score <= CLOSE_CALL * HOLD_SCORE]  # fmt: skip
    ratio = scores.get(chosen, 0.0) / HOLD_SCORE
    return [(chosen, ratio)] if ratio > 1.0 / CLOSE_CALL else []


def _choose(names: list[str], scores: dict[str, float], floor: float = 0.0) -> str:
    """The holding, unresolved type that removes the most degrees of freedom; else ``free``.

    Scores below ``floor`` (the tracked points' own white noise, in score units) rank nothing
    when resolving: no type predicts better than the points are measured, and one that seems
    to (a sphere whose normal lies across the depth noise) must not reject the others.
    """
    holding = [n for n in names if get_constraint(n).n_rows and scores[n] <= HOLD_SCORE]
    if holding:
        best = max(min(scores[n] for n in holding), floor)
        kept = [n for n in holding if max(scores[n], floor) <= RESOLVE_RATIO * best]
        return max(kept, key=lambda n: (get_constraint(n).dof_removed, -scores[n]))
    return "free" if "free" in names else min(scores, key=scores.__getitem__)


def _held_out(name: str, poses: Array, keypoints: Array | None, known: dict,
              groups: Array) -> tuple[float, float, bool]:  # fmt: skip
    """Held-out residual scale per row and the white noise of the residual rows, [m] each, and
    whether each demonstration's own nuisance value (a radius per take) predicts better.

    With several demonstrations, a type with a ``nuisance`` parameter is tried both with one
    value for all and with one per demonstration; the one that predicts its held-out frames
    better is kept (extra parameters that the data do not need predict worse). A fit singular
    on these frames, or whose contact is off the object (:func:`~.base.on_object`), gets an
    infinite scale: it explains nothing.
    """
    cls = get_constraint(name)
    variants = [False, True] if cls.nuisance and len(np.unique(groups)) > 1 else [False]
    best = (float("inf"), 1.0, False)
    for per_demo in variants:
        try:
            screen = fit_constraint(name, poses, keypoints=keypoints, known=known, groups=groups,
                                    polish=False, uncertainty=False, per_demo=per_demo)  # fmt: skip
        except FitError:
            continue
        if not on_object(cls, screen.params, keypoints):  # a contact the object never touched
            continue
        held_out = held_out_residuals(screen, poses, known, folds=FOLDS, groups=groups)
        quantile = np.quantile(held_out, SCORE_QUANTILE)
        scale = float(quantile / chi_quantile(SCORE_QUANTILE, cls.n_rows) / np.sqrt(cls.n_rows))
        if scale < best[0]:
            best = (scale, white_noise(cls.residuals(screen.params, poses), groups), bool(screen.per_demo))
    return best


def _thinned(groups: Array, count: int) -> Array:
    """Indices of every k-th frame of each demonstration, k such that about ``count`` remain."""
    step = max(1, int(np.ceil(len(groups) / count)))
    return np.concatenate([np.flatnonzero(groups == g)[::step] for g in np.unique(groups)])


def _check_candidate(name: str, pose_kind: str) -> None:
    cls = get_constraint(name)
    if pose_kind == "position" and cls.n_rows and cls.uses_orientation and cls.type != "point":
        msg = f"candidates: {name!r} needs orientations, but pose_kind is 'position'"
        raise FitError(msg)


def _check_known_used(names: list[str], known: Mapping[str, ArrayLike] | None) -> None:
    params = {p.name for name in names for p in get_constraint(name).params}
    unused = sorted(set(known or {}) - params)
    if unused:
        msg = f"known: no candidate type has parameter(s) {', '.join(unused)}"
        raise FitError(msg)


def _known_for(name: str, known: Mapping[str, ArrayLike] | None, pose_kind: str) -> dict:
    """The ``known`` entries this type has; a position-only ``point`` is the tracked point."""
    cls = get_constraint(name)
    names = {p.name for p in cls.params}
    out = {k: v for k, v in (known or {}).items() if k in names}
    if pose_kind == "position" and cls.type == "point":
        out.setdefault("point", np.zeros(3))
    return out
