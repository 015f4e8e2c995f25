"""Global changepoint search: boundaries on a grid, closed-form fits of every candidate
segment from prefix sums."""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from ..constraints.base import AXIS_POINT_SPACING
from ..keypoints import PoseKind
from ..segments import Array, Labels
from .evidence import point_tracks
from .labels import labels_from_starts, latest_starts


def changepoint_labels(
    t: ArrayLike,
    poses: ArrayLike,
    evidence: ArrayLike,
    *,
    max_modes: int,
    pose_kind: PoseKind,
    keypoints: ArrayLike | None = None,
    tolerance: float = 0.003,
    min_duration: float = 0.0,
    min_frames: int = 10,
    n_grid: int = 80,
) -> tuple[dict[int, Labels], int]:
    """Least-cost segmentations, free space then constraints, with boundaries on a grid.

    An exact dynamic program over every segmentation whose boundaries lie on ``n_grid`` evenly
    spaced frames. Each candidate segment is fitted in closed form, all segments at once from
    prefix sums: an algebraic sphere through the origin's track (``radius``) and, for poses, the
    flattest plane through two object points' tracks (``line_on_plane``) and a fixed object
    point (``point``, which a hinge also satisfies). The costs are the per-frame costs of the
    module docstring, with a segment's mean squared distance ``ms`` counted as the explained
    fraction ``tolerance² / (tolerance² + ms)`` of each of its frames.

    Parameters
    ----------
    t : (N,) [s]
    poses : (N, 4, 4) object in base [m]
    evidence : (N,) in [0, 1], see :func:`motion_evidence`
    max_modes : largest M
    pose_kind : "position" or "pose"
    keypoints : (K, 3) object frame [m], optional
    tolerance : [m]
    min_duration : shortest mode [s]
    min_frames : fewest frames per mode
    n_grid : number of grid cells

    Returns
    -------
    labels : {M: (N,) int labels 0 .. M-1} for every M in 1 .. max_modes that fits
    cell : frames per grid cell (the resolution of the boundaries)
    """
    t = np.asarray(t, dtype=np.float64)
    poses = np.asarray(poses, dtype=np.float64)
    evidence = np.asarray(evidence, dtype=np.float64)
    n = len(poses)
    n_dof = 6 if pose_kind == "pose" else 3
    grid = np.unique(np.linspace(0, n, min(n_grid, n) + 1).round().astype(int))
    explained = np.zeros((len(grid), len(grid)))
    for dof_removed, ms in _segment_fits(poses, grid, pose_kind, keypoints):
        explained = np.maximum(explained, dof_removed * tolerance**2 / (tolerance**2 + ms))
    # Judge a segment by its interior (one cell in from each end): a boundary off by less than a
    # cell must not spoil a least-squares fit; the per-frame refinement places it exactly.
    start, end = np.triu_indices(len(grid), k=3)
    explained[start, end] = explained[start + 1, end - 1]
    moving = _segment_sums(evidence[:, None], grid)[..., 0]
    latest = latest_starts(grid, n, min_frames, t, min_duration)
    too_short = grid[:, None] > latest[None, :]  # (start i, end j)
    free = np.where(too_short, np.inf, n_dof * moving)
    constrained = np.where(too_short, np.inf, moving * (n_dof - explained))
    best, starts, out = free[0], [np.zeros(len(grid), dtype=int)], {}
    for n_modes in range(1, max_modes + 1):
        if n_modes > 1:
            total = best[:, None] + constrained
            starts.append(np.argmin(total, axis=0))
            best = np.min(total, axis=0)
        if np.isfinite(best[-1]):
            out[n_modes] = labels_from_starts(starts, grid, n)
    return out, int(np.ceil(n / (len(grid) - 1)))


def _segment_sums(values: Array, grid: Labels) -> Array:
    """Sums of ``values`` (N, ...) over frames [grid[i], grid[j]): (G, G, ...)."""
    prefix = np.concatenate([np.zeros((1,) + values.shape[1:]), np.cumsum(values, axis=0)])
    at = prefix[grid]
    return at[None, :] - at[:, None]


def _segment_fits(poses: Array, grid: Labels, pose_kind: PoseKind, keypoints):
    """(DOFs removed, mean squared distance (G, G) [m²]) of each closed-form fit per segment."""
    origin = poses[:, :3, 3] - poses[:, :3, 3].mean(axis=0)
    yield 1, _sphere_ms(origin, grid)
    if pose_kind == "pose":
        centred = poses.copy()
        centred[:, :3, 3] = origin
        yield 2, _plane_pair_ms(point_tracks(centred, keypoints), grid)
        yield 3, _fixed_point_ms(poses[:, :3, :3], origin, grid)
        yield 5, _fixed_axis_ms(poses[:, :3, :3], origin, grid)


def _sphere_ms(p: Array, grid: Labels) -> Array:
    """Algebraic sphere ``|p|² = 2 c.p + k``; geometric ms ≈ algebraic ms / (2 r)²."""
    rows = np.column_stack([2.0 * p, np.ones(len(p))])[:, None]

    def four_r_squared(x: Array) -> Array:
        return 4.0 * (x[..., 3] + np.sum(x[..., :3] ** 2, axis=-1))

    return _least_squares_ms(rows, np.sum(p**2, axis=1)[:, None], grid, four_r_squared)


def _fixed_point_ms(R: Array, p: Array, grid: Labels) -> Array:
    """A fixed object point ``R q + p = c``: ms per row."""
    rows = np.concatenate([R, -np.broadcast_to(np.eye(3), R.shape)], axis=2)  # (N, 3, 6)

    def three_rows(x: Array) -> Array:
        return np.full(x.shape[:-1], 3.0)

    return _least_squares_ms(rows, -p, grid, three_rows)


def _fixed_axis_ms(R: Array, p: Array, grid: Labels) -> Array:
    """A fixed object axis (a hinge: every point of a line stays put): ms per row of its points.

    The fixed points ``(q, c)`` solve ``[R, -I, p] (q, c, 1) = 0``; along a hinge's axis a whole
    line does, so the stacked system has two near-null directions: the fixed point (the
    smallest eigenvalue of its Gram matrix per segment, over its rows) and the axis direction
    ``(u, R u)`` (the second smallest, per unit step along it), which moves the hinge's second
    point ``AXIS_POINT_SPACING`` away; the mean of the two points' squared residuals.
    """
    rows = np.concatenate([R, -np.broadcast_to(np.eye(3), R.shape), p[:, :, None]], axis=2)  # (N, 3, 7)
    gram = _segment_sums(np.einsum("nri,nrj->nij", rows, rows), grid)
    count = np.maximum(grid[None, :] - grid[:, None], 1).astype(np.float64)
    start, end = np.triu_indices(len(grid), k=1)
    out = np.full((len(grid), len(grid)), np.inf)
    smallest = np.linalg.eigvalsh(gram[start, end])[:, :2] / (3.0 * count[start, end, None])
    out[start, end] = smallest[:, 0] + AXIS_POINT_SPACING**2 * smallest[:, 1]
    return out


def _least_squares_ms(rows: Array, target: Array, grid: Labels, scale) -> Array:
    """Mean squared residual of ``rows x = target`` (rows (N, R, P), target (N, R)) per segment,
    from prefix-summed normal equations, divided by ``scale(x)`` per frame [m²]."""
    ata = _segment_sums(np.einsum("nri,nrj->nij", rows, rows), grid)
    atb = _segment_sums(np.einsum("nri,nr->ni", rows, target), grid)
    btb = _segment_sums(np.sum(target**2, axis=1)[:, None], grid)[..., 0]
    count = np.maximum(grid[None, :] - grid[:, None], 1).astype(np.float64)
    ridge = 1e-9 * count[..., None, None] * np.eye(ata.shape[-1])
    x = np.linalg.solve(ata + ridge, atb[..., None])[..., 0]
    sse = np.maximum(btb - np.einsum("...i,...i->...", x, atb), 0.0)
    with np.errstate(divide="ignore", invalid="ignore"):
        ms = sse / (count * np.abs(scale(x)))
    return np.where(np.isfinite(ms), ms, np.inf)


def _plane_pair_ms(tracks: Array, grid: Labels) -> Array:
    """Mean squared distance to the flattest plane through two point tracks (K, N, 3)."""
    start, end = np.triu_indices(len(grid), k=1)
    sums = [_segment_sums(track, grid)[start, end] for track in tracks]
    scatters = [_segment_sums(np.einsum("ni,nj->nij", track, track), grid)[start, end] for track in tracks]
    n2 = 2.0 * (grid[end] - grid[start])
    flattest = np.full(len(start), np.inf)
    for i in range(len(tracks)):
        for j in range(i + 1, len(tracks)):
            mean = (sums[i] + sums[j]) / n2[:, None]
            scatter = scatters[i] + scatters[j] - n2[:, None, None] * (mean[:, :, None] * mean[:, None, :])
            flattest = np.minimum(flattest, _smallest_eigenvalue(scatter) / n2)
    out = np.full((len(grid), len(grid)), np.inf)
    out[start, end] = flattest
    return out


def _smallest_eigenvalue(A: Array) -> Array:
    """Smallest eigenvalue of symmetric 3x3 matrices (..., 3, 3), in closed form (Smith 1961);
    many times faster than a batched LAPACK call on thousands of tiny matrices."""
    q = np.trace(A, axis1=-2, axis2=-1) / 3.0
    off = A[..., 0, 1] ** 2 + A[..., 0, 2] ** 2 + A[..., 1, 2] ** 2
    diag = (A[..., 0, 0] - q) ** 2 + (A[..., 1, 1] - q) ** 2 + (A[..., 2, 2] - q) ** 2
    p = np.sqrt((diag + 2.0 * off) / 6.0)
    safe = np.where(p > 0, p, 1.0)
    b00, b11, b22 = ((A[..., i, i] - q) / safe for i in range(3))
    b01, b02, b12 = (A[..., 0, 1] / safe, A[..., 0, 2] / safe, A[..., 1, 2] / safe)
    det = b00 * (b11 * b22 - b12**2) - b01 * (b01 * b22 - b12 * b02) + b02 * (b01 * b12 - b11 * b02)
    r = np.clip(det / 2.0, -1.0, 1.0)
    return np.where(p > 0, q + 2.0 * p * np.cos(np.arccos(r) / 3.0 + 2.0 * np.pi / 3.0), q)
