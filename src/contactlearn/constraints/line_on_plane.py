"""Line on plane: a straight edge of the object slides and turns on a plane."""

from __future__ import annotations

import casadi as ca
import numpy as np

from .base import Array, Constraint, Param, Params, axis_gauge, axis_points, pca_plane


class LineOnPlane(Constraint):
    """A straight edge (points p0, p1 of the object) lies on a plane ``n.x = offset``.

    ``h = [n.(R p0 + p) - offset, n.(R p1 + p) - offset]``; normal (3,) base, unit;
    offset [m]; p0, p1 (3,) object [m]. Any two points of the edge give the same h: the gauge
    puts them ``AXIS_POINT_SPACING`` apart, centred on the edge point nearest the object origin.
    """

    type = "line_on_plane"
    params = (
        Param("normal", 3, "base", unit_norm=True),
        Param("offset", 1, "scalar"),
        Param("p0", 3, "object"),
        Param("p1", 3, "object"),
    )
    n_rows = 2
    dof_removed = 2
    gauge_params = ("p0", "p1")
    distinct_pairs = (("p0", "p1"),)

    @staticmethod
    def h(theta, R, p):
        n, d = theta["normal"], theta["offset"]
        return ca.vertcat(ca.dot(n, R @ theta["p0"] + p) - d, ca.dot(n, R @ theta["p1"] + p) - d)

    @staticmethod
    def gauge(theta):
        return axis_gauge(theta["p0"], theta["p1"])

    @classmethod
    def canonical(cls, params: Params) -> Params:
        """Normal pointing up (its largest-|.| component positive if it is horizontal)."""
        n = np.asarray(params["normal"], dtype=np.float64)
        key = n[2] if abs(n[2]) > 1e-6 else n[np.argmax(np.abs(n))]
        if key >= 0:
            return params
        return {**params, "normal": -n, "offset": -np.asarray(params["offset"])}

    @classmethod
    def initial_guess(cls, poses: Array, keypoints: Array | None = None) -> Params:
        """A plane normal from PCA of one tracked point, then the edge by linear least squares.

        For a normal n, an object point q stays on the plane when ``(R_i^T n).q - d = -n.p_i``:
        linear in (q, d). The edge direction is the object direction that stays parallel to the
        plane, the smallest right-singular vector of the stacked ``R_i^T n``. Each tracked point
        (keypoints and the origin) proposes a normal; the one with the smallest residual wins.
        """
        candidates = np.zeros((1, 3)) if keypoints is None else np.vstack([keypoints, [0, 0, 0]])
        size = 0.1 if keypoints is None else max(float(np.linalg.norm(keypoints, axis=1).max()), 1e-3)
        best = None
        for q in candidates:
            track = np.einsum("nij,j->ni", poses[:, :3, :3], q) + poses[:, :3, 3]
            normal, _, _ = pca_plane(track)
            a = np.einsum("nji,j->ni", poses[:, :3, :3], normal)  # R_i^T n, object frame
            A = np.column_stack([a, -np.ones(len(a))])
            sol = _edge_point(A, -poses[:, :3, 3] @ normal, q, track @ normal, size)
            rms = np.sqrt(np.mean((A @ sol + poses[:, :3, 3] @ normal) ** 2))
            if best is None or rms < best[0]:
                direction = np.linalg.svd(a, full_matrices=False)[2][-1]
                best = (rms, normal, sol[3], sol[:3], direction)
        _, normal, offset, point, direction = best
        p0, p1 = axis_points(point, direction)
        return cls.canonical({"normal": normal, "offset": np.asarray(offset), "p0": p0, "p1": p1})


def _edge_point(A: Array, b: Array, q: Array, heights: Array, size: float) -> Array:
    """(4,) the edge point (3,) [object frame, m] and the plane offset [m] solving ``A x = b``,
    with a prior that the point lies on the object: within ``size`` [m] of the tracked point
    ``q`` whose track (heights (N,) [m] above the origin along the normal) spans the plane.
    Where the object hardly turns the rows leave the point undetermined, and least squares
    alone puts it metres away on the noise; the prior weighs a ``size`` away from ``q`` as much
    as one frame off the plane by the track's own scatter about it."""
    scatter = max(float(np.std(heights)), 1e-6)
    weight = scatter / size
    rows = np.vstack([A, np.column_stack([weight * np.eye(3), np.zeros(3)])])
    target = np.concatenate([b, weight * q])
    return np.linalg.lstsq(rows, target, rcond=None)[0]
