"""From demonstrations to a task model: the glue between the stages, and nothing else.

``poses_from_keypoints`` -> ``segment_tracks`` (all demos together) -> modes matched by order and pooled ->
``select_constraint`` / ``fit_constraint`` per mode -> :class:`~contactlearn.model.TaskModel`.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, replace
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .constraints import get_constraint
from .constraints.fit import ConstraintFit, fit_constraint
from .constraints.select import CANDIDATES, select_constraint
from .demonstration import Demonstration
from .errors import FitError
from .geometry import kabsch
from .keypoints import KeypointPoses, poses_from_keypoints
from .model import Mode, TaskModel, trajectory_at_spacing
from .segmentation.methods import Method
from .segments import Segmentation

#: A mode needs at least this many frames (pooled over demos) to be fitted.
MIN_FRAMES = 10

Known = Mapping[int, Mapping[str, ArrayLike]]


@dataclass(frozen=True)
class DemoResult:
    """One demonstration after pose recovery and segmentation (labels over the kept frames)."""

    demo: Demonstration
    poses: KeypointPoses
    segmentation: Segmentation

    @property
    def t(self) -> NDArray[np.float64]:
        """(M,) [s] time of the kept frames."""
        return self.demo.t[self.poses.kept]

    @property
    def t_input(self) -> NDArray[np.float64]:
        """(R,) [s] time of every row of the recording (before hygiene and the rigidity gate)."""
        return self.demo.t if self.demo.hygiene is None else self.demo.hygiene.t_input

    def labels_per_input_frame(self) -> NDArray[np.int64]:
        """(R,) mode of every row of the recording; a dropped row takes the label of the nearest
        kept frame in time (the earlier one on a tie)."""
        kept_t, rows = self.t, self.t_input
        after = np.clip(np.searchsorted(kept_t, rows), 1, len(kept_t) - 1)
        nearest = np.where(rows - kept_t[after - 1] <= kept_t[after] - rows, after - 1, after)
        return self.segmentation.labels[nearest]


@dataclass(frozen=True)
class TaskFit:
    """Everything learned: the model plus the per-demo and per-mode intermediate results."""

    model: TaskModel
    demos: tuple[DemoResult, ...]
    fits: tuple[ConstraintFit, ...]
    scores: tuple[dict[str, float], ...]


def fit_task(
    demos: Sequence[Demonstration],
    *,
    modes: int | Literal["auto"] = "auto",
    constraints: Sequence[str] | Literal["auto"] = "auto",
    known: Known | None = None,
    method: Method = "constraint",
    use_labels: bool = False,
    max_deviation: float = 0.003,
    force_threshold: float | None = None,
    window: int | None = None,
    random_state: int = 0,
    cable_wraps: bool = True,
) -> TaskFit:
    """Learn a task model from demonstrations of one task.

    Parameters
    ----------
    demos : sequence of Demonstration
        Keypoints in the base frame [m]; all of one task, with the same keypoints.
    modes : int or "auto"
        Number of contact modes (free space included), or chosen automatically (one count for
        all the demonstrations, which are segmented together).
    constraints : "auto" or sequence of str
        Constraint type per mode in time order (e.g. ``["free", "radius", "radius"]``), or
        the best-fitting type per mode.
    known : mapping of int to mapping of str to array_like, optional
        Known geometry per mode index, e.g. ``{1: {"radius": 0.28}}`` [m].
    method : "constraint" or "gmm"
        Segmentation method (:mod:`contactlearn.segmentation`); ``"gmm"`` is the paper's.
    use_labels : bool
        Segment by the files' stored labels instead.
    max_deviation : float [m]
        Gates frames whose keypoints don't fit a rigid pose; also the model error the
        segmentation and the constraint selection tolerate (the same trust in the tracking).
    force_threshold : float [N], window : int [samples]
        Stored for the online monitor; None: the paper's for the fitted model's kind of task
        (:func:`contactlearn.online.task_kind`: 6 N / 8 when every contact is a cable's
        tension, 1.4 N / 6 with a surface contact, whose held force a 6 N threshold would miss).
    random_state : int
        Seed of the bootstrap (and of the GMM).
    cable_wraps : bool
        Segmentation: a cable pivot after a cable pivot must be a shorter cable (a wrap);
        ``False`` for demonstrations that unwrap a taut cable
        (:class:`~contactlearn.segmentation.ConstraintSegmenter`).

    Returns
    -------
    TaskFit
        ``.model`` is the :class:`~contactlearn.model.TaskModel`; the rest are the per-demo and
        per-mode intermediate results (for figures and messages).

    Examples
    --------
    >>> model = fit_task([demo], modes=2, constraints=["free", "radius"]).model  # doctest: +SKIP
    """
    if not demos:
        msg = "fit: expected at least one demonstration"
        raise FitError(msg)
    types = None if constraints == "auto" else [get_constraint(name).type for name in constraints]
    n_modes = _mode_count(modes, types)
    known = dict(known or {})
    for demo in demos:
        _check_moves(demo, max_deviation)
    poses = _poses_in_one_object_frame(demos, max_deviation)
    pose_kind = poses[0].pose_kind
    if use_labels:
        results = _segmented_by_labels(demos, poses)
    else:
        results = _segment_all(demos, poses, n_modes, method, random_state, max_deviation, cable_wraps)
    count = results[0].segmentation.n_modes
    if types is not None and len(types) != count:
        given = f"{len(types)} type" + ("s" if len(types) > 1 else "")
        msg = f"constraints: {given} given for {count} modes (the labels of {demos[0].source})"
        raise FitError(msg)
    _check_known(known, count, types)
    fits, scores = [], []
    for index in range(count):
        frames, groups = _pooled_mode(results, index)
        if types is None and index == 0:  # free space, as the segmentation's model has it
            fit, score = fit_constraint("free", frames), {}
        elif types is None:  # a contact, as the segmentation found it: which constraint
            fit, score = select_constraint(
                frames,
                candidates=[name for name in CANDIDATES[pose_kind] if name != "free"],
                pose_kind=pose_kind,
                keypoints=poses[0].reference,
                known=known.get(index),
                groups=groups,
                random_state=random_state,
                tolerance=max_deviation,  # the error the tracking itself is trusted to
            )
        else:
            fit = fit_constraint(
                types[index],
                frames,
                keypoints=poses[0].reference,
                known=known.get(index),
                groups=groups,
                random_state=random_state,
            )
            score = {}
        fits.append(fit)
        scores.append(score)
    modes_out = tuple(_mode(index, fit, results[0]) for index, fit in enumerate(fits))
    monitor = _monitor_settings(tuple(fit.type for fit in fits), force_threshold, window)
    model = TaskModel(modes_out, pose_kind=pose_kind, monitor=monitor)
    return TaskFit(model, tuple(results), tuple(fits), tuple(scores))


def _monitor_settings(types: tuple[str, ...], force_threshold: float | None, window: int | None) -> dict:
    """The free-space rule stored in the model: as given, else the paper's for its kind of task."""
    from .online import PAPER_SETTINGS, task_kind

    paper = PAPER_SETTINGS[task_kind(types)]
    return {
        "force_threshold": float(paper.force_threshold if force_threshold is None else force_threshold),
        "window": int(paper.window if window is None else window),
    }


def _check_moves(demo: Demonstration, max_deviation: float) -> None:
    """FitError if no keypoint moves farther from where it mostly is than the tracking is trusted
    to (``max_deviation`` [m]): such a demonstration shows no motion to learn from."""
    spread = np.linalg.norm(demo.keypoints - np.median(demo.keypoints, axis=0), axis=-1).max()
    if spread < max_deviation:
        msg = (f"{demo.source}: the object never moves: its keypoints stay within {spread * 1e3:.1f} mm "
               f"of where they are, under the {max_deviation * 1e3:g} mm the tracking is trusted to "
               "(--max-deviation)")  # fmt: skip
        raise FitError(msg)


def _mode_count(modes: int | str, types: list[str] | None) -> int | Literal["auto"]:
    if modes == "auto":
        return len(types) if types is not None else "auto"
    if isinstance(modes, bool) or not isinstance(modes, (int, np.integer)) or modes < 1:
        msg = f"modes: expected 'auto' or a positive integer, got {modes!r}"
        raise FitError(msg)
    if types is not None and len(types) != modes:
        msg = f"constraints: {len(types)} types given for {modes} modes"
        raise FitError(msg)
    return int(modes)


def _poses_in_one_object_frame(demos: Sequence[Demonstration], max_deviation: float) -> list[KeypointPoses]:
    """Poses of every demo, each gated against its own reference, expressed in the first's frame.

    Each demo keeps the frames its own best reference keeps (as when fitted alone); its poses
    are then moved to the first demo's object frame by the rigid map between the two reference
    keypoint sets (the keypoints correspond), so pooled modes share one object frame.
    """
    results = [poses_from_keypoints(d.keypoints, max_deviation=max_deviation, source=d.source) for d in demos]
    _common_pose_kind(demos, results)
    first = results[0]
    if first.pose_kind == "position":
        return results
    aligned = [first]
    for result in results[1:]:
        first_in_this, _ = kabsch(first.reference, result.reference[None])
        aligned.append(replace(result, poses=result.poses @ first_in_this[0], reference=first.reference))
    return aligned


def _common_pose_kind(demos: Sequence[Demonstration], poses: Sequence[KeypointPoses]) -> str:
    kinds = {p.pose_kind for p in poses}
    counts = {d.n_keypoints for d in demos}
    if len(kinds) > 1 or len(counts) > 1:
        listing = ", ".join(f"{d.source} ({d.n_keypoints})" for d in demos)
        msg = f"demonstrations of one task need the same keypoints; got {listing}"
        raise FitError(msg)
    return kinds.pop()


def _segment_all(
    demos: Sequence[Demonstration],
    poses: Sequence[KeypointPoses],
    n_modes: int | Literal["auto"],
    method: Method,
    random_state: int,
    tolerance: float,
    cable_wraps: bool = True,
) -> list[DemoResult]:
    """Segment the demonstrations together: one mode count, modes matched by order."""
    from .segmentation import PoseTrack, segment_tracks

    tracks = [PoseTrack(d.t[kp.kept], kp.poses, kp.pose_kind, kp.reference, d.source)
              for d, kp in zip(demos, poses, strict=True)]  # fmt: skip
    settings = ({"random_state": random_state} if method == "gmm"
                else {"tolerance": tolerance, "cable_wraps": cable_wraps})  # fmt: skip
    segmentations = segment_tracks(tracks, method=method, n_modes=n_modes, **settings)
    return [DemoResult(d, kp, seg) for d, kp, seg in zip(demos, poses, segmentations, strict=True)]


def _segmented_by_labels(demos: Sequence[Demonstration], poses: Sequence[KeypointPoses]) -> list[DemoResult]:
    results = [DemoResult(d, kp, _segmentation_from_labels(d, kp))
               for d, kp in zip(demos, poses, strict=True)]  # fmt: skip
    counts = [r.segmentation.n_modes for r in results]
    if len(set(counts)) > 1:
        listing = ", ".join(f"{r.demo.source}: {c}" for r, c in zip(results, counts, strict=True))
        msg = f"--use-labels: the demonstrations' labels have different numbers of modes ({listing})"
        raise FitError(msg)
    return results


def _segmentation_from_labels(demo: Demonstration, kp: KeypointPoses) -> Segmentation:
    if demo.labels is None:
        msg = f"{demo.source}: --use-labels needs a 'label' column"
        raise FitError(msg)
    raw = demo.labels[kp.kept]
    values = list(dict.fromkeys(raw.tolist()))  # in order of first appearance
    labels = np.array([values.index(v) for v in raw])
    if np.any(np.diff(labels) < 0):
        msg = f"{demo.source}: field 'label': expected contiguous modes in time order"
        raise FitError(msg)
    weights = np.eye(len(values))[labels]
    return Segmentation(labels=labels, weights=weights, n_modes=len(values), scores={})


def _check_known(known: dict[int, Mapping[str, ArrayLike]], count: int, types: list[str] | None) -> None:
    for index, params in known.items():
        if index == 0 and types is None and params:
            name = next(iter(params))
            msg = (f"--known 0.{name}: mode 0 is free space (a demonstration starts in free motion); "
                   "give its type with --constraints to hold one of its parameters")  # fmt: skip
            raise FitError(msg)
        if not 0 <= index < count:
            name = next(iter(params), "?")
            msg = f"--known {index}.{name}: mode {index} does not exist (modes 0..{count - 1})"
            raise FitError(msg)
        if types is not None:
            cls = get_constraint(types[index])
            names = {p.name for p in cls.params}
            for name in params:
                if name not in names:
                    msg = (
                        f"--known {index}.{name}: a '{cls.type}' constraint has no parameter "
                        f"'{name}' (has {', '.join(sorted(names)) or 'none'})"
                    )
                    raise FitError(msg)


def _pooled_mode(results: Sequence[DemoResult], index: int) -> tuple[NDArray, NDArray]:
    frames, groups = [], []
    for number, result in enumerate(results):
        mask = result.segmentation.labels == index
        frames.append(result.poses.poses[mask])
        groups.append(np.full(int(mask.sum()), number))
    pooled = np.concatenate(frames)
    if len(pooled) < MIN_FRAMES:
        sizes = ", ".join(f"{r.demo.source}: {len(f)}" for r, f in zip(results, frames, strict=True))
        msg = f"mode {index} has {len(pooled)} frames ({sizes}), expected at least {MIN_FRAMES}"
        raise FitError(msg)
    return pooled, np.concatenate(groups)


def _mode(index: int, fit: ConstraintFit, first: DemoResult) -> Mode:
    mask = first.segmentation.labels == index
    t, poses = first.t[mask], first.poses.poses[mask]
    stored = trajectory_at_spacing(poses, first.poses.reference)  # what the follower needs
    name = "free_space" if fit.type == "free" and index == 0 else f"{fit.type}_{index}"
    return Mode(
        name=name,
        constraint_type=fit.type,
        params=dict(fit.params),
        fit=fit.to_dict(),
        trajectory_t=t[stored] - t[0] if len(t) else t,
        trajectory_poses=poses[stored],
    )


def learn_segmentation(
    demo: Demonstration,
    *,
    modes: int | Literal["auto"] = "auto",
    method: Method = "constraint",
    max_deviation: float = 0.003,
    random_state: int = 0,
    cable_wraps: bool = True,
) -> DemoResult:
    """Poses and segmentation of one demonstration (what ``contactlearn segment`` runs).

    ``max_deviation`` [m] gates frames whose keypoints don't fit a rigid pose and is the
    model error the segmentation tolerates, and ``cable_wraps`` as in :func:`fit_task`.
    """
    _check_moves(demo, max_deviation)
    kp = poses_from_keypoints(demo.keypoints, max_deviation=max_deviation, source=demo.source)
    return _segment_all([demo], [kp], _mode_count(modes, None), method, random_state, max_deviation,
                        cable_wraps)[0]  # fmt: skip
