"""Contiguous, time-ordered labellings: the exact dynamic program and its helpers."""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from ..errors import FitError
from ..segments import Array, Labels

FORBIDDEN = 1e15  # cost standing for "never": finite, so that prefix sums stay exact


def contiguous_labels(
    cost: ArrayLike, min_frames: int = 1, *, t: ArrayLike | None = None, min_duration: float = 0.0
) -> Labels:
    """Exact best labelling with contiguous modes 0, 1, ..., M-1 in time order.

    Minimizes ``sum_i cost[i, label_i]`` over non-decreasing labels that give every mode at
    least ``min_frames`` frames and, with ``t``, at least ``min_duration`` from its first to
    its last frame; a dynamic program in O(N M). Infinite costs forbid a frame a mode.

    Parameters
    ----------
    cost : (N, M) cost of giving frame i to mode m
    min_frames : fewest frames per mode
    t : (N,) [s], optional
    min_duration : [s]

    Returns
    -------
    (N,) int labels
    """
    cost = np.asarray(cost, dtype=np.float64)
    cost = np.where(np.isfinite(cost), cost, FORBIDDEN)  # keeps the prefix sums finite
    n, m = cost.shape
    latest = latest_starts(np.arange(n + 1), n, min_frames, t, min_duration)
    prefix = np.vstack([np.zeros(m), np.cumsum(cost, axis=0)])  # (N+1, M)
    # best[j]: least cost of frames [0, j) labelled 0..k with mode k ending at frame j.
    best = np.where(latest >= 0, prefix[:, 0], np.inf)
    starts = [np.zeros(n + 1, dtype=int)]
    for k in range(1, m):
        value = best - prefix[:, k]  # of mode k starting at i
        running, where = _running_argmin(value)
        ok = latest >= 0
        best = np.where(ok, prefix[:, k] + running[np.maximum(latest, 0)], np.inf)
        starts.append(where[np.maximum(latest, 0)])
    if not best[-1] < FORBIDDEN:
        msg = (
            f"segment: {n} frames cannot hold {m} modes of at least {min_frames} frames and "
            f"{min_duration} s each"
        )
        raise FitError(msg)
    return labels_from_starts(starts, np.arange(n + 1), n)


def latest_starts(ends: Labels, n: int, min_frames: int, t: ArrayLike | None, min_duration: float) -> Labels:
    """For a mode ending before frame index ``ends[j]`` (exclusive), the latest frame index it
    may start at (-1: none), given ``min_frames`` and ``min_duration``."""
    latest = ends - max(min_frames, 1)
    if t is not None and min_duration > 0:
        t = np.asarray(t, dtype=np.float64)
        last_time = t[np.clip(ends - 1, 0, n - 1)]
        by_time = np.searchsorted(t, last_time - min_duration, side="right") - 1
        latest = np.minimum(latest, np.where(ends > 0, by_time, -1))
    return latest


def _running_argmin(values: Array) -> tuple[Array, Labels]:
    """Prefix minima of ``values`` and where they are attained (the latest on ties)."""
    running = np.minimum.accumulate(values)
    is_new_min = values <= np.concatenate([[np.inf], running[:-1]])
    where = np.maximum.accumulate(np.where(is_new_min, np.arange(len(values)), 0))
    return running, where


def labels_from_starts(starts: list[Labels], grid: Labels, n: int) -> Labels:
    """Backtrack a segmentation DP: ``starts[k][j]`` is where mode k starts if it ends at j."""
    labels = np.zeros(n, dtype=int)
    end = len(grid) - 1
    for mode in range(len(starts) - 1, 0, -1):
        start = starts[mode][end]
        labels[grid[start] : grid[end]] = mode
        end = start
    return labels


def labels_from_boundaries(starts: list[int], n: int) -> Labels:
    labels = np.zeros(n, dtype=int)
    for start in starts:
        labels[start:] += 1
    return labels
