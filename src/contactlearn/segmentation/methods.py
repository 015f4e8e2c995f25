"""The segmentation methods by name, and one-call segmentation of arrays."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any, Literal

from numpy.typing import ArrayLike

from ..checks import positive
from ..errors import FitError
from ..keypoints import PoseKind
from ..segments import Segmentation
from .constraint import ConstraintSegmenter
from .track import PoseTrack

Method = Literal["constraint", "gmm"]
METHODS: tuple[str, ...] = ("constraint", "gmm")


def make_segmenter(method: Method = "constraint", **settings: Any) -> Any:
    """The segmenter of a method: ``"constraint"`` (:class:`ConstraintSegmenter`, the default) or
    ``"gmm"`` (the paper's :class:`~.gmm.GMMSegmenter`; imports scikit-learn)."""
    if "tolerance" in settings:  # a model error the tracking is trusted to: a length > 0
        positive("tolerance", settings["tolerance"])
    if method == "constraint":
        return ConstraintSegmenter(**settings)
    if method == "gmm":
        from .gmm import GMMSegmenter

        return GMMSegmenter(**settings)
    msg = f"segment: method: expected one of {', '.join(METHODS)}, got {method!r}"
    raise FitError(msg)


def segment_tracks(tracks: Sequence[PoseTrack], *, method: Method = "constraint", **settings: Any
                   ) -> list[Segmentation]:  # fmt: skip
    """Segment the demonstrations of one task together (one mode count); one result each."""
    return make_segmenter(method, **settings).fit(tracks).segmentations()


def segment(
    t: ArrayLike,
    poses: ArrayLike,
    *,
    pose_kind: PoseKind,
    keypoints: ArrayLike | None = None,
    n_modes: int | Literal["auto"] = "auto",
    method: Method = "constraint",
    **settings: Any,
) -> Segmentation:
    """Segment one demonstration into contact modes.

    Parameters
    ----------
    t : (N,) [s]
    poses : (N, 4, 4) object in base [m]
    pose_kind : "position" or "pose"
    keypoints : (K, 3) object frame [m], optional
    n_modes : int or "auto"
    method : "constraint" or "gmm"
    **settings
        Further settings of the method's segmenter (``max_modes``, ``penalty``, ...).

    Returns
    -------
    Segmentation

    Examples
    --------
    >>> seg = segment(t, poses, pose_kind="position")           # doctest: +SKIP
    >>> seg.n_modes, seg.boundaries()                           # doctest: +SKIP
    (2, array([102]))
    """
    track = PoseTrack(t, poses, pose_kind, keypoints)
    return segment_tracks([track], method=method, n_modes=n_modes, **settings)[0]
