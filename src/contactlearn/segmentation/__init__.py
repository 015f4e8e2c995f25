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
   ``min_duration`` of motion in a third of the object's DOFs (one for positions, two for
   poses; :func:`~.segmenter.mode_penalty`): an extra mode must explain at least that much
   motion that fewer modes cannot. A count is rejected (score ``inf``) when a constrained mode's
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

Modules: :mod:`.segmenter` (:class:`GMMSegmenter`, :func:`segment`, boundary placement),
:mod:`.gmm` (features and projected weights), :mod:`.labels` (the contiguous-labelling dynamic
program), :mod:`.evidence` (motion evidence, frame costs, robust fits per mode) and
:mod:`.changepoint` (the global search on a grid).
"""

from ..segments import Segmentation
from .changepoint import changepoint_labels
from .evidence import constraint_distances, motion_evidence, observed_time
from .gmm import pose_features, projected_weights
from .labels import contiguous_labels
from .segmenter import GMMSegmenter, segment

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
