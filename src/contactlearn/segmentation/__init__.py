"""Segmentation of demonstrations into contact modes: free space first, then constraints.

Two methods, each a segmenter with the scikit-learn estimator contract whose ``fit`` takes the
demonstrations of one task (:class:`PoseTrack` each) and gives them one mode count:

1. **Constraint segmentation** (:class:`ConstraintSegmenter`, ``method="constraint"``, the
   default). Mode 0 is free space, every later mode follows one constraint, and a frame belongs
   to the mode whose constraint explains it. Only motion is evidence (a resting object
   satisfies every constraint), so each frame is weighted by its motion evidence ``e`` in
   [0, 1] (:func:`motion_evidence`). The cost of a frame in a mode is the number of DOFs the
   mode leaves undescribed, weighted by ``e``::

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

   ``n_modes="auto"`` scores each count M by its least cost plus ``M - 1`` times ``penalty``
   times the cost of ``min_duration`` of motion in a third of the object's DOFs (one for
   positions, two for poses; :func:`~.constraint.mode_penalty`): an extra mode must explain at
   least that much motion that fewer modes cannot. A count is rejected (score ``inf``) when a
   constrained mode's constraint explains less than ``min_explained`` of that mode's motion or
   the mode is seen for less than ``min_duration`` (gaps in the frames counted as at most
   ``max_gap``), or when two neighbouring modes are one contact (each one's constraint
   explaining that much of the other's). The least score, summed over the demonstrations, wins.

   Boundaries (:func:`~.boundaries.place_boundaries`) are then placed the way a person labels:
   the first contact begins where its constraint, fitted without its first second (the
   approach), holds from then on; if the hand is still moving freely there (the change point of
   the motion, :func:`~.boundaries.free_motion_end`), up to ``approach_time`` later; where the
   contact's frames move too little to determine its constraint (``min_motion``), where the
   free-space motion ends. A contact followed by another of as many DOFs (a sphere after a
   sphere) lasts while its constraint holds and until the next one's holds.

2. **The paper's GMM** (:class:`~.gmm.GMMSegmenter`, ``method="gmm"``): a Gaussian mixture
   over time and pose features, weights projected on the time axis. It imports scikit-learn,
   which the default method does not.

Modules: :mod:`.constraint` (:class:`ConstraintSegmenter`), :mod:`.boundaries`, :mod:`.gmm`,
:mod:`.methods` (:func:`segment`, :func:`make_segmenter`), :mod:`.track` (:class:`PoseTrack`),
:mod:`.labels` (the contiguous-labelling dynamic program), :mod:`.evidence` (motion evidence,
frame costs, robust fits per mode), :mod:`.changepoint` (the global search on a grid) and
:mod:`.settings` (the estimator contract's parameter methods).
"""

from __future__ import annotations

from typing import Any

from ..segments import Segmentation
from .changepoint import changepoint_labels
from .constraint import ConstraintSegmenter
from .evidence import constraint_distances, motion_evidence, observed_time
from .features import pose_features
from .labels import contiguous_labels
from .methods import METHODS, make_segmenter, segment, segment_tracks
from .track import PoseTrack

_WITH_SKLEARN = {"GMMSegmenter", "projected_weights"}  # imported on first use


def __getattr__(name: str) -> Any:
    if name in _WITH_SKLEARN:
        from . import gmm

        return getattr(gmm, name)
    msg = f"module {__name__!r} has no attribute {name!r}"
    raise AttributeError(msg)


__all__ = [
    "METHODS",
    "ConstraintSegmenter",
    "GMMSegmenter",
    "PoseTrack",
    "Segmentation",
    "changepoint_labels",
    "constraint_distances",
    "contiguous_labels",
    "make_segmenter",
    "motion_evidence",
    "observed_time",
    "pose_features",
    "projected_weights",
    "segment",
    "segment_tracks",
]
