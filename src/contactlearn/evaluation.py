"""An honest evaluation of the learning stage on recordings it was not tuned on.

What the benchmarks (``benchmarks/bench_heldout.py``, ``bench_degradation.py``) and the
real-data tests share:

- :data:`SESSIONS`: the shared recordings by session (the takes recorded together), and
  :data:`EXPECTED`, the modes and types the data's notes give for each file.
- :func:`candidates`: one file segmented for every mode count at once (the segmentation for a
  count does not depend on the penalty, only the choice between counts does), so that any
  penalty scale can be evaluated without segmenting again.
- :func:`choose_penalty`: the penalty scale chosen on training files only: the geometric centre
  of the scales for which every training count is right (of those right on most files, if none
  is right on all).
- :func:`held_out`: leave-one-recording-out or leave-one-session-out; each held-out file is
  judged with the scale chosen without it: mode count, types, agreement with the labels.
- :func:`held_out_geometry`: the geometry learned from the held-out segmentations against the
  measured truth of the data's notes (the cable's back pivot inside the reported 95 % region,
  the table's normal from vertical), per file and pooled over each held-out session.
- Degradations of a demonstration (:func:`cut_stage`, :func:`drop_frames`, :func:`keep_first_part`,
  :func:`add_scatter`, :func:`with_glitches`, :func:`resample`), built from its labelled stages.

The authors' labels are a reference, not the truth: :func:`geometric_start` says where the
geometry shows a contact begin (frames already on the contact's constraint), to show beside them.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal

import numpy as np
from numpy.typing import NDArray

from .constraints.base import chi2_quantile
from .constraints.fit import fit_constraint
from .constraints.select import CANDIDATES, select_constraint
from .demonstration import Demonstration, load_demo
from .errors import ContactLearnError
from .keypoints import KeypointPoses, poses_from_keypoints
from .segmentation import ConstraintSegmenter, PoseTrack
from .segmentation.boundaries import edge_of_run
from .segmentation.constraint import mode_penalty
from .segmentation.evidence import constraint_distances, robust_params

Array = NDArray[np.float64]

SESSIONS: dict[str, tuple[str, ...]] = {
    "plug": ("plug_1", "plug_2", "plug_3"),
    "plug_less": ("plug_less_1", "plug_less_2", "plug_less_3"),
    "plug_threading": ("plug_threading_1", "plug_threading_2"),
    "rake_1-5": ("rake_1", "rake_2", "rake_3", "rake_4", "rake_5"),
    "rake_take2": (
        "rake_take2_1",
        "rake_take2_2",
        "rake_take2_3",
        "rake_take2_hinge_1",
        "rake_take2_hinge_2",
    ),
}
_TYPES = {
    "plug": ("free", "radius"),
    "plug_less": ("free", "radius"),
    "plug_threading": ("free", "radius", "radius"),
    "rake_1-5": ("free", "line_on_plane"),
}
#: file -> the modes (their types, in time order) the data's notes give.
EXPECTED: dict[str, tuple[str, ...]] = {
    name: _TYPES.get(
        session, ("free", "line_on_plane", "hinge") if "hinge" in name else ("free", "line_on_plane")
    )
    for session, names in SESSIONS.items()
    for name in names
}
#: The measured back pivot of the cable (the data's notes) [m], base frame: only to judge.
BACK_PIVOT = np.array([-0.31187662, -0.36479221, -0.03707742])
#: The table is level: its normal is vertical within about this [deg] (the issue's target).
TABLE_NORMAL_DEG = 2.0
#: Penalty scales tried when no scale gets every training count right.
SCALES = np.geomspace(0.1, 10.0, 81)


@dataclass
class FileCandidates:
    """One demonstration segmented for every candidate mode count."""

    name: str
    demo: Demonstration
    poses: KeypointPoses
    t: Array  # (N,) [s] of the kept frames
    reference: NDArray[np.int_] | None  # (N,) the stored labels of the kept frames
    costs: dict[int, float]  # count -> least cost, without the penalty
    labels: dict[int, NDArray[np.int_]]  # count -> (N,) labels
    unit: float  # the per-mode penalty at scale 1
    _types: dict[int, tuple[str, ...]] = field(default_factory=dict)

    def count_at(self, scale: float) -> int:
        """The count chosen with the per-mode penalty times ``scale``."""
        return min(self.costs, key=lambda m: (self.costs[m] + (m - 1) * scale * self.unit, m))

    def right_scales(self, right: int) -> tuple[float, float]:
        """The range of penalty scales over which ``right`` is the chosen count (empty: lo > hi)."""
        if right not in self.costs or not np.isfinite(self.costs[right]):
            return (np.inf, 0.0)
        c = self.costs[right]
        low = max(
            [(c - v) / ((m - right) * self.unit) for m, v in self.costs.items() if m > right], default=0.0
        )
        high = min([(v - c) / ((right - m) * self.unit) for m, v in self.costs.items() if m < right],
                   default=np.inf)  # fmt: skip
        return (max(low, 0.0), high)

    def types(self, count: int) -> tuple[str, ...]:
        """The types of the ``count`` segmentation's modes, as ``fit_task`` gives them: free space
        first, then the constraint :func:`select_constraint` chooses for each contact."""
        if count not in self._types:
            kind, labels, keypoints = self.poses.pose_kind, self.labels[count], self.poses.reference
            candidates = [name for name in CANDIDATES[kind] if name != "free"]
            chosen = [select_constraint(self.poses.poses[labels == mode], candidates=candidates,
                                        pose_kind=kind, keypoints=keypoints)[0].type
                      for mode in range(1, count)]  # fmt: skip
            self._types[count] = ("free", *chosen)
        return self._types[count]

    def agreement(self, count: int) -> float:
        """Share of kept frames whose label matches the stored one (NaN without stored labels)."""
        if self.reference is None:
            return float("nan")
        return float(np.mean(self.labels[count] == self.reference))


def candidates(demo: Demonstration, *, name: str | None = None, max_modes: int = 4,
               **settings) -> FileCandidates:  # fmt: skip
    """Poses and segmentations of one demonstration for every count 1 .. ``max_modes`` that fits.

    ``settings`` go to :class:`~contactlearn.segmentation.ConstraintSegmenter` (not ``penalty``
    nor ``n_modes``: every count is kept).
    """
    kp = poses_from_keypoints(demo.keypoints, source=demo.source)
    t = demo.t[kp.kept]
    track = PoseTrack(t, kp.poses, kp.pose_kind, kp.reference, demo.source)
    auto = ConstraintSegmenter(max_modes=max_modes, **settings).fit(track)
    unit = mode_penalty(auto.min_duration, t, track.n_dof)
    costs = {m: s - (m - 1) * unit for m, s in auto.scores_.items()}
    labels = {}
    for m, cost in costs.items():
        if np.isfinite(cost):
            same = {**settings, "tolerance": auto.tolerance_}
            labels[m] = ConstraintSegmenter(n_modes=m, **same).fit(track).labels_[0]
    costs = {m: c for m, c in costs.items() if m in labels}
    reference = None if demo.labels is None else demo.labels[kp.kept]
    return FileCandidates(name or Path(demo.source).stem, demo, kp, t, reference, costs, labels, unit)


def choose_penalty(train: Sequence[FileCandidates], expected: Mapping[str, Sequence[str]]) -> float:
    """The penalty scale chosen on ``train`` alone (see the module docstring)."""
    ranges = [f.right_scales(len(expected[f.name])) for f in train]
    low, high = max(r[0] for r in ranges), min(r[1] for r in ranges)
    if low < high:
        return _centre(low, high)
    right = np.array([[lo <= s < hi for lo, hi in ranges] for s in SCALES]).sum(axis=1)
    best = SCALES[right == right.max()]
    return _centre(best.min(), best.max())


def _centre(low: float, high: float) -> float:
    """Geometric centre of a range of scales (ranges open at 0 or infinity: one decade in)."""
    low, high = max(low, SCALES[0]), min(high, SCALES[-1])
    return float(np.sqrt(low * high))


@dataclass(frozen=True)
class HeldOut:
    """One held-out file judged with the penalty chosen without it."""

    name: str
    fold: str
    scale: float
    count: int
    expected: int
    types: tuple[str, ...]
    expected_types: tuple[str, ...]
    agreement: float

    @property
    def right(self) -> bool:
        return self.count == self.expected and self.types == self.expected_types


def held_out(files: Mapping[str, FileCandidates], folds: Mapping[str, Sequence[str]],
             expected: Mapping[str, Sequence[str]] = EXPECTED) -> list[HeldOut]:  # fmt: skip
    """Each fold held out in turn; its files judged with the scale chosen on the others."""
    rows = []
    for fold, names in folds.items():
        train = [f for name, f in files.items() if name not in names]
        scale = choose_penalty(train, expected)
        for name in names:
            f = files[name]
            count = f.count_at(scale)
            rows.append(HeldOut(name, fold, scale, count, len(expected[name]), f.types(count),
                                tuple(expected[name]), f.agreement(count)))  # fmt: skip
    return rows


def degraded_copies(data_dir: Path, names: Sequence[str] | None = None,
                    **settings) -> tuple[dict[str, FileCandidates], dict[str, tuple[str, ...]]]:  # fmt: skip
    """:func:`candidates` of every shared demonstration and each of its :func:`degradations`,
    keyed ``"name"`` and ``"name | degradation"``, and each copy's expected modes (a copy that
    cannot be segmented at all is left out: it is judged wrong by the caller)."""
    files, expected = {}, {}
    for name in EXPECTED if names is None else names:
        demo = load_demo(data_dir / "demos" / f"{name}.csv")
        copies = {name: demo} | {f"{name} | {kind}": degrade(demo)
                                 for kind, degrade in degradations(EXPECTED[name]).items()}  # fmt: skip
        for key, copy in copies.items():
            expected[key] = EXPECTED[name]
            try:
                files[key] = candidates(copy, name=name, **settings)
            except ContactLearnError:
                continue
    return files, expected


def copy_folds(keys: Sequence[str],
               sessions: Mapping[str, Sequence[str]] = SESSIONS) -> dict[str, tuple[str, ...]]:  # fmt: skip
    """Leave-one-session-out folds over copies keyed ``"name"`` or ``"name | degradation"``."""
    return {session: tuple(k for k in keys if k.split(" | ")[0] in names)
            for session, names in sessions.items()}  # fmt: skip


def recording_folds(names: Sequence[str]) -> dict[str, tuple[str, ...]]:
    """Leave-one-recording-out folds."""
    return {name: (name,) for name in names}


def load_shared(data_dir: Path, names: Sequence[str] | None = None, **settings) -> dict[str, FileCandidates]:
    """:func:`candidates` of the shared demonstrations (all of :data:`EXPECTED` by default)."""
    names = list(EXPECTED if names is None else names)
    return {name: candidates(load_demo(data_dir / "demos" / f"{name}.csv"), name=name, **settings)
            for name in names}  # fmt: skip


# --- the geometry of the held-out segmentations against the measured truth ---------------------


@dataclass(frozen=True)
class HeldOutGeometry:
    """The first contact's geometry, fitted to held-out segmentations, against the truth."""

    name: str  # a file, or a fold's files pooled
    quantity: Literal["back pivot", "table normal"]
    error: float  # [m] centre from the measured pivot, or [deg] normal from vertical
    half_width: float  # [m] or [deg]: the largest 95 % semi-axis reported for it
    right: bool  # pivot inside the 95 % region; normal within TABLE_NORMAL_DEG


def held_out_geometry(files: Mapping[str, FileCandidates], rows: Sequence[HeldOut]) -> list[HeldOutGeometry]:
    """The first contact of each held-out file, alone and pooled over its fold, fitted
    (:func:`~.constraints.fit.fit_constraint`: a sphere for the cable, a line on a plane for
    the rake) to the frames its held-out segmentation gives it, judged against the data's
    notes. Files whose held-out count has no contact are left out."""
    out = []
    folds: dict[str, list[HeldOut]] = {}
    for row in rows:
        if row.count > 1:
            folds.setdefault(row.fold, []).append(row)
    for fold, members in folds.items():
        for group in [[row] for row in members] + ([members] if len(members) > 1 else []):
            name = group[0].name if len(group) == 1 else f"{fold} pooled"
            out.append(_first_contact(name, [files[row.name] for row in group], [row.count for row in group]))
    return out


def _first_contact(name: str, group: Sequence[FileCandidates], counts: Sequence[int]) -> HeldOutGeometry:
    frames = [f.poses.poses[f.labels[m] == 1] for f, m in zip(group, counts, strict=True)]
    groups = np.concatenate([np.full(len(p), k) for k, p in enumerate(frames)])
    if group[0].poses.pose_kind == "position":
        fit = fit_constraint("radius", np.concatenate(frames), groups=groups)
        error = float(np.linalg.norm(fit.params["center"] - BACK_PIVOT))
        return HeldOutGeometry(name, "back pivot", error, fit.half_widths()["center"],
                               fit.in_region("center", BACK_PIVOT))  # fmt: skip
    fit = fit_constraint("line_on_plane", np.concatenate(frames), keypoints=group[0].poses.reference,
                         groups=groups)  # fmt: skip
    angle = float(np.degrees(np.arccos(min(abs(fit.params["normal"][2]), 1.0))))
    return HeldOutGeometry(name, "table normal", angle, float(np.degrees(fit.half_widths()["normal"])),
                           angle <= TABLE_NORMAL_DEG)  # fmt: skip


# --- where the geometry says a contact begins ----------------------------------------------------


def geometric_start(f: FileCandidates, stage: int, *, probability: float = 0.997,
                    break_time: float = 0.2) -> tuple[float, float]:  # fmt: skip
    """Where the frames before a labelled contact already lie on its constraint.

    The stage's constraint (the type :func:`select_constraint` gives its labelled frames,
    fitted robustly to them) is followed back from the label's start while frames stay within
    the ``probability`` quantile of its residual noise (lapses shorter than ``break_time`` [s]
    being glitches, as in the segmentation's boundaries); returns (the time that reaches [s,
    from the recording's start], how far the object's origin travels meanwhile [m]).
    """
    from .constraints import get_constraint
    from .segmentation.evidence import Frames

    kind, keypoints = f.poses.pose_kind, f.poses.reference
    in_stage = f.reference == stage
    cls = get_constraint(
        select_constraint(f.poses.poses[in_stage], pose_kind=kind, keypoints=keypoints)[0].type
    )
    first = int(np.argmax(in_stage))
    if not cls.n_rows:  # its frames hold no constraint to follow back
        return float(f.t[first] - f.t[0]), 0.0
    frames = Frames(f.t, f.poses.poses, keypoints, np.ones(len(f.t)), 6 if kind == "pose" else 3, kind,
                    0.003, 0.0, 10, 0.5)  # fmt: skip
    (params,), _ = robust_params(cls, [in_stage], [in_stage], [frames])
    distances = constraint_distances(cls, params, f.poses.poses)
    rows = max(cls.n_rows, 1)
    noise = np.sqrt(np.median(distances[in_stage] ** 2) * rows / chi2_quantile(0.5, rows))
    on = distances <= noise * np.sqrt(chi2_quantile(probability, rows) / rows)
    start = edge_of_run(on, first, -1, f.t, break_time)
    origin = f.poses.poses[:, :3, 3]
    travel = float(np.sum(np.linalg.norm(np.diff(origin[start : first + 1], axis=0), axis=1)))
    return float(f.t[start] - f.t[0]), travel


# --- degradations of a labelled demonstration ------------------------------------------------------


def _stage(demo: Demonstration, stage: int) -> NDArray[np.bool_]:
    return demo.labels == stage


def cut_stage(demo: Demonstration, stage: int, seconds: float) -> Demonstration:
    """The demonstration with a stage shortened to its first ``seconds`` [s]; later frames come
    earlier by the time taken out."""
    in_stage = _stage(demo, stage)
    start, end = demo.t[in_stage][0], demo.t[in_stage][-1]
    keep = ~in_stage | (demo.t < start + seconds)
    t = np.where(demo.t > end, demo.t - (end - start - seconds), demo.t)
    return Demonstration(t[keep], demo.keypoints[keep], demo.labels[keep], demo.source)


def drop_frames(demo: Demonstration, stage: int, share: float, seed: int = 0) -> Demonstration:
    """The demonstration without a random ``share`` of a stage's frames (seeded)."""
    rng = np.random.default_rng(seed)
    index = np.flatnonzero(_stage(demo, stage))
    keep = np.ones(demo.n_frames, dtype=bool)
    keep[rng.choice(index, size=int(round(share * len(index))), replace=False)] = False
    return Demonstration(demo.t[keep], demo.keypoints[keep], demo.labels[keep], demo.source)


def keep_first_part(demo: Demonstration, stage: int, share: float = 0.5) -> Demonstration:
    """The demonstration with only the first ``share`` of a stage's time (half a hinge's
    rotation); later frames come earlier by the time taken out."""
    in_stage = _stage(demo, stage)
    start, end = demo.t[in_stage][0], demo.t[in_stage][-1]
    return cut_stage(demo, stage, share * (end - start))


def add_scatter(demo: Demonstration, rms: float, *, seed: int = 0, correlation: float = 0.3) -> Demonstration:
    """The demonstration with the object shifted rigidly by a smooth random offset of ``rms``
    [m] per axis (correlated over about ``correlation`` [s]): scatter about every constraint
    that the rigidity gate does not see."""
    rng = np.random.default_rng(seed)
    dt = float(np.median(np.diff(demo.t)))
    width = max(1, int(round(correlation / dt)))
    white = rng.normal(size=(demo.n_frames + width, 3))
    smooth = np.stack([np.convolve(white[:, k], np.ones(width), mode="valid")[: demo.n_frames]
                       for k in range(3)], axis=1)  # fmt: skip
    smooth *= rms / smooth.std(axis=0)
    return Demonstration(demo.t, demo.keypoints + smooth[:, None], demo.labels, demo.source)


def with_glitches(
    demo: Demonstration, *, seed: int = 0, repeats: float = 0.1, zeros: int = 3
) -> Demonstration:
    """The demonstration's rows with a ``repeats`` share of frames sent twice, ``zeros`` frames
    with a keypoint at (0, 0, 0) and one coordinate of 1e12, read back through the hygiene step."""
    rng = np.random.default_rng(seed)
    n = demo.n_frames
    rows = np.sort(np.concatenate([np.arange(n), rng.choice(n, size=int(repeats * n), replace=False)]))
    keypoints = demo.keypoints[rows].copy()
    single = np.flatnonzero(np.bincount(rows, minlength=n)[rows] == 1)  # frames sent once
    bad = rng.choice(single, size=zeros + 1, replace=False)
    keypoints[bad[:zeros], 0] = 0.0
    keypoints[bad[zeros], 0, 2] = 1e12
    return Demonstration.from_rows(demo.t[rows], keypoints, demo.labels[rows], source=demo.source)


def resample(demo: Demonstration, rate: float) -> Demonstration:
    """The demonstration seen at ``rate`` [Hz]: keypoints interpolated linearly at evenly spaced
    times, labels of the nearest frame; times inside a gap of the recording (over three frame
    intervals without a frame) are left out, not invented."""
    t = np.arange(demo.t[0], demo.t[-1], 1.0 / rate)
    after = np.clip(np.searchsorted(demo.t, t), 1, demo.n_frames - 1)
    before = after - 1
    gap = demo.t[after] - demo.t[before]
    keep = gap <= 3.0 * float(np.median(np.diff(demo.t)))
    w = ((t - demo.t[before]) / np.where(gap > 0, gap, 1.0))[:, None, None]
    keypoints = (1 - w) * demo.keypoints[before] + w * demo.keypoints[after]
    nearest = np.where(w[:, 0, 0] < 0.5, before, after)
    return Demonstration(t[keep], keypoints[keep], demo.labels[nearest][keep], demo.source)


#: The degradations of the benchmark, by name: (applies to the expected types?, transform).
def degradations(expected: Sequence[str]) -> dict[str, Callable[[Demonstration], Demonstration]]:
    """The degradations that apply to a demonstration with these expected types."""
    last = len(expected) - 1
    out: dict[str, Callable[[Demonstration], Demonstration]] = {
        "contact cut to 3.5 s": lambda d: cut_stage(d, 1, 3.5),
        "40 % of the last stage dropped": lambda d: drop_frames(d, last, 0.4),
        "2 mm scatter": lambda d: add_scatter(d, 0.002),
        "repeats, zeros, 1e12": with_glitches,
        "15 Hz": lambda d: resample(d, 15.0),
        "30 Hz": lambda d: resample(d, 30.0),
    }
    if "hinge" in expected:
        out["hinge half its rotation"] = lambda d: keep_first_part(d, last, 0.5)
    return out
