"""Data hygiene: what a recording's rows hold that is not the object's motion, dropped and counted.

Applied by the demonstration loaders before anything else, in this order:

1. **Repeated frames.** A row whose time and values all equal the row before it (a frame the
   camera pipeline sent twice) is dropped. Rows that share a time but differ are an error:
   which of them is right cannot be told.
2. **Missing keypoints.** A frame with a keypoint that is not finite, or exactly (0, 0, 0) (the
   value a depth miss leaves; the base-frame origin lies inside the robot's base, where no
   object can be), is dropped.
3. **Impossible jumps.** Frames an object cannot have reached are dropped: two frames are
   *compatible* when no keypoint moved farther between them than ``max_speed`` times the time
   between them plus ``jitter``. Consecutive compatible frames form runs (a gap, below, ends a
   run: across it anything is compatible; frames next to a break are runs of one); the kept runs
   are the
   chain of mutually compatible runs (each compatible with the kept one before it) that keeps
   the most frames, so a glitch is dropped however many frames it lasts, first and last
   frames included, and the rest of the motion is kept. The default speed bound, 5 m/s, is
   above any speed at which a person's hand carries an object (fast reaching peaks near
   2 m/s); the jitter, 2 cm, above a depth camera's error at arm's length (about 1 cm).
4. **Gaps.** Intervals of at least ``GAP`` [s] without a kept frame are reported; the stages
   after this one measure time in seconds, so a gap is no error.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from .errors import DemoFormatError

Array = NDArray[np.float64]

#: [m/s] no keypoint of a demonstrated object moves faster (see the module docstring).
MAX_SPEED = 5.0
#: [m] measurement error allowed on top of ``MAX_SPEED`` between two frames.
JITTER = 0.02
#: [s] a gap between kept frames at least this long is reported.
GAP = 1.0
#: How many runs back a run may connect to in the search for impossible jumps (bounds the cost),
#: and how many frames on each side of a break are runs of their own (the longest glitch
#: that may sit at the end or start of a run).
_LOOKBACK = 64
_EDGE = 8


@dataclass(frozen=True)
class Hygiene:
    """What cleaning dropped from a recording's rows.

    Attributes
    ----------
    t_input : (R,) [s] time of every input row
    kept : (R,) bool, which rows are the demonstration's frames
    repeats, missing, jumps : rows dropped as repeats, with a missing keypoint, as impossible jumps
    gaps : ((start [s], duration [s]), ...) intervals of at least ``GAP`` without a kept frame
    max_speed : [m/s] the speed bound used
    """

    t_input: Array
    kept: NDArray[np.bool_]
    repeats: int
    missing: int
    jumps: int
    gaps: tuple[tuple[float, float], ...]
    max_speed: float

    @property
    def n_dropped(self) -> int:
        return self.repeats + self.missing + self.jumps

    def summary(self) -> str:
        """One line for people, '' when nothing was dropped and there is no gap."""
        parts = []
        if self.repeats:
            parts.append(f"dropped {self.repeats} repeated frame(s)")
        if self.missing:
            parts.append(f"dropped {self.missing} frame(s) with a missing keypoint (zero or not finite)")
        if self.jumps:
            parts.append(f"dropped {self.jumps} frame(s) of impossible jumps (> {self.max_speed:g} m/s)")
        if self.gaps:
            longest = max(duration for _, duration in self.gaps)
            parts.append(
                f"{len(self.gaps)} gap(s) of {GAP:g} s or more without frames (longest {longest:.1f} s)"
            )
        return "; ".join(parts)


def clean_rows(
    t: Array,
    keypoints: Array,
    labels: NDArray[np.int64] | None = None,
    *,
    source: str = "<array>",
    max_speed: float = MAX_SPEED,
    jitter: float = JITTER,
) -> Hygiene:
    """Which rows of a recording are frames of the object's motion (see the module docstring).

    Parameters
    ----------
    t : (R,) [s] non-decreasing, finite
    keypoints : (R, K, 3) [m] base frame; NaN, inf or (0, 0, 0) where a keypoint is missing
    labels : (R,) int, optional
    source : named in messages
    max_speed : [m/s], ``inf`` for no bound
    jitter : [m]

    Returns
    -------
    Hygiene

    Raises
    ------
    DemoFormatError
        Decreasing times, rows that share a time but differ, fewer than 2 frames left.
    """
    if not max_speed > 0 or not (jitter >= 0 and np.isfinite(jitter)):  # inf: no speed bound
        msg = f"{source}: expected max_speed > 0 and jitter >= 0, got {max_speed!r} and {jitter!r}"
        raise DemoFormatError(msg)
    kept = ~_repeats(t, keypoints, labels, source)
    repeats = int(np.count_nonzero(~kept))
    present = np.all(np.isfinite(keypoints), axis=(1, 2)) & ~np.any(np.all(keypoints == 0, axis=2), axis=1)
    missing = int(np.count_nonzero(kept & ~present))
    kept &= present
    index = np.flatnonzero(kept)
    possible = _possible(t[index], keypoints[index], max_speed, jitter)
    kept[index[~possible]] = False
    if kept.sum() < 2:
        msg = (f"{source}: only {int(kept.sum())} of {len(t)} rows are frames of the motion after "
               f"dropping {repeats} repeated, {missing} with a missing keypoint and "
               f"{int(np.count_nonzero(~possible))} impossible; expected at least 2")  # fmt: skip
        raise DemoFormatError(msg)
    return Hygiene(t, kept, repeats, missing, int(np.count_nonzero(~possible)), _gaps(t[kept]), max_speed)


def _repeats(t: Array, keypoints: Array, labels: NDArray | None, source: str) -> NDArray[np.bool_]:
    """(R,) rows equal to the row before them; DemoFormatError for decreasing or clashing times."""
    steps = np.diff(t)
    if np.any(steps < 0):
        i = int(np.argmax(steps < 0))
        msg = f"{source}: field 't': expected increasing times, t[{i + 1}]={t[i + 1]} after {t[i]}"
        raise DemoFormatError(msg)
    flat = keypoints.reshape(len(t), -1)
    same_values = np.all((flat[1:] == flat[:-1]) | (np.isnan(flat[1:]) & np.isnan(flat[:-1])), axis=1)
    if labels is not None:
        same_values &= labels[1:] == labels[:-1]
    clash = (steps == 0) & ~same_values
    if np.any(clash):
        i = int(np.argmax(clash))
        msg = (f"{source}: field 't': frames {i} and {i + 1} (from 0) share t={t[i]} but "
               "differ in their values; expected one frame per time")  # fmt: skip
        raise DemoFormatError(msg)
    return np.concatenate([[False], steps == 0])


def _possible(t: Array, keypoints: Array, max_speed: float, jitter: float) -> NDArray[np.bool_]:
    """(N,) frames on the heaviest chain of mutually reachable runs (module docstring, step 3)."""
    n = len(t)
    if n < 2:
        return np.ones(n, dtype=bool)
    # Across a gap anything is reachable, so a gap ends a run too; and the frames next to a
    # break are runs of their own, so that a glitch at the end or start of a run (before a gap,
    # say) can be left out without the rest of the run.
    linked = _reachable(t[:-1], keypoints[:-1], t[1:], keypoints[1:], max_speed, jitter)
    linked &= np.diff(t) < GAP
    near_break = np.zeros(n - 1, dtype=bool)
    around = (np.flatnonzero(~linked)[:, None] + np.arange(-_EDGE, _EDGE + 1)).ravel()
    near_break[around[(around >= 0) & (around < n - 1)]] = True
    starts = np.flatnonzero(np.concatenate([[True], near_break]))
    ends = np.concatenate([starts[1:], [n]]) - 1  # inclusive
    size = (ends - starts + 1).astype(np.float64)
    best = size.copy()  # frames on the best chain ending with run r
    previous = np.full(len(starts), -1)
    for r in range(1, len(starts)):
        back = np.arange(max(0, r - _LOOKBACK), r)
        ok = _reachable(t[ends[back]], keypoints[ends[back]], t[starts[r]], keypoints[starts[r]][None],
                        max_speed, jitter)  # fmt: skip
        if np.any(ok):
            j = back[ok][np.argmax(best[back[ok]])]
            best[r], previous[r] = best[j] + size[r], j
    chain, r = np.zeros(n, dtype=bool), int(np.argmax(best))
    while r >= 0:
        chain[starts[r] : ends[r] + 1] = True
        r = int(previous[r])
    return chain


def _reachable(t0: Array, k0: Array, t1: Array, k1: Array, max_speed: float, jitter: float):
    """Whether frames (t0, keypoints k0 (..., K, 3)) and (t1, k1) are compatible."""
    moved = np.max(np.linalg.norm(k1 - k0, axis=-1), axis=-1)
    with np.errstate(invalid="ignore", over="ignore"):
        return moved <= max_speed * np.abs(t1 - t0) + jitter


def _gaps(t: Array) -> tuple[tuple[float, float], ...]:
    steps = np.diff(t)
    return tuple((float(t[i]), float(steps[i])) for i in np.flatnonzero(steps >= GAP))
