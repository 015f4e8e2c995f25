"""The constraint library: free space, radius, point, line on plane, hinge.

Each type states its rows h(theta, R, p) = 0 (object pose R, p in base [m]), its
regularization and a closed-form initial guess; the rest lives in :mod:`.base`.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from .base import Array, Constraint, Param, Params


class Free(Constraint):
    """Free space: no constraint rows."""

    type = "free"

    @staticmethod
    def h(theta, R, p):
        return ca.SX(0, 1)

    @classmethod
    def initial_guess(cls, poses: Array, keypoints: Array | None = None) -> Params:
        return {}


class Radius(Constraint):
    """Cable taut to a pivot: the object origin stays at distance ``radius`` from ``center``.

    ``h = radius - ||p - center||``; center (3,) base [m], radius [m].
    """

    type = "radius"
    params = (Param("center", 3, "base"), Param("radius", 1, "scalar"))
    n_rows = 1
    uses_orientation = False
    dof_removed = 1

    @staticmethod
    def h(theta, R, p):
        return theta["radius"] - ca.norm_2(p - theta["center"])

    @classmethod
    def initial_guess(cls, poses: Array, keypoints: Array | None = None) -> Params:
        """Algebraic sphere fit: ``|p|^2 = 2 c.p + (r^2 - |c|^2)``, linear least squares."""
        p = poses[:, :3, 3]
        A = np.column_stack([2.0 * p, np.ones(len(p))])
        b = np.sum(p**2, axis=1)
        sol, *_ = np.linalg.lstsq(A, b, rcond=None)
        center = sol[:3]
        radius = np.sqrt(max(sol[3] + center @ center, 1e-12))
        return {"center": center, "radius": np.asarray(radius)}


class Point(Constraint):
    """A point fixed in the object frame stays at a point fixed in the base frame.

    ``h = R point + p - center`` (3 rows; DESIGN.md writes its norm, whose derivative is
    undefined on the constraint). point (3,) object [m], center (3,) base [m].
    """

    type = "point"
    params = (Param("point", 3, "object"), Param("center", 3, "base"))
    n_rows = 3
    dof_removed = 3

    @staticmethod
    def h(theta, R, p):
        return R @ theta["point"] + p - theta["center"]

    @classmethod
    def initial_guess(cls, poses: Array, keypoints: Array | None = None) -> Params:
        """Linear least squares ``R_i point - center = -p_i`` over all frames."""
        point, center = _fixed_points_null_space(poses, count=1)[0]
        return {"point": point, "center": center}


class LineOnPlane(Constraint):
    """A straight edge (points p0, p1 of the object) lies on a plane ``n.x = offset``.

    ``h = [n.(R p0 + p) - offset, n.(R p1 + p) - offset]``; normal (3,) base, unit;
    offset [m]; p0, p1 (3,) object [m].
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

    @staticmethod
    def h(theta, R, p):
        n, d = theta["normal"], theta["offset"]
        return ca.vertcat(
            ca.dot(n, R @ theta["p0"] + p) - d, ca.dot(n, R @ theta["p1"] + p) - d
        )

    @classmethod
    def initial_guess(cls, poses: Array, keypoints: Array | None = None) -> Params:
        """PCA plane through the trajectory of each candidate point; keep the flattest.

        Candidates are the keypoints (object frame) and the object origin; the edge is the
        pair of candidates whose trajectories lie flattest on one common plane.
        """
        candidates = np.zeros((1, 3)) if keypoints is None else np.vstack([keypoints, [0, 0, 0]])
        tracks = np.einsum("nij,kj->kni", poses[:, :3, :3], candidates) + poses[None, :, :3, 3]
        best = None
        for i in range(len(candidates)):
            for j in range(i + 1 if len(candidates) > 1 else i, len(candidates)):
                cloud = np.vstack([tracks[i], tracks[j]])
                normal, offset, spread = _pca_plane(cloud)
                if best is None or spread < best[0]:
                    best = (spread, normal, offset, candidates[i], candidates[j])
        _, normal, offset, p0, p1 = best
        if np.allclose(p0, p1):
            p1 = p0 + np.array([0.05, 0.0, 0.0])
        return {"normal": normal, "offset": np.asarray(offset), "p0": p0, "p1": p1}


class Hinge(Constraint):
    """Two object points p0, p1 stay at base points c0, c1: rotation about the axis c0-c1.

    ``h = [R p0 + p - c0, R p1 + p - c1]`` (6 rows of rank 5; DESIGN.md writes their norms).
    p0, p1 (3,) object [m]; c0, c1 (3,) base [m].
    """

    type = "hinge"
    params = (
        Param("p0", 3, "object"),
        Param("p1", 3, "object"),
        Param("c0", 3, "base"),
        Param("c1", 3, "base"),
    )
    n_rows = 6
    dof_removed = 5

    @staticmethod
    def h(theta, R, p):
        return ca.vertcat(R @ theta["p0"] + p - theta["c0"], R @ theta["p1"] + p - theta["c1"])

    @classmethod
    def initial_guess(cls, poses: Array, keypoints: Array | None = None) -> Params:
        """The two best-fixed points of ``R_i q - c = -p_i`` span the axis; place them 5 cm apart."""
        (q0, c0), (q1, c1) = _fixed_points_null_space(poses, count=2)
        axis_obj = q1 - q0
        norm = np.linalg.norm(axis_obj)
        if norm < 1e-9:
            axis_obj, norm = np.array([1.0, 0.0, 0.0]), 1.0
        scale = 0.05 / norm
        return {"p0": q0, "p1": q0 + scale * (q1 - q0), "c0": c0, "c1": c0 + scale * (c1 - c0)}


def _pca_plane(cloud: Array) -> tuple[Array, float, float]:
    """Plane through points (M, 3): unit normal (its z >= 0), offset, rms distance [m]."""
    mean = cloud.mean(axis=0)
    _, s, Vt = np.linalg.svd(cloud - mean, full_matrices=False)
    normal = Vt[-1] * (1.0 if Vt[-1][2] >= 0 else -1.0)
    return normal, float(normal @ mean), float(s[-1] / np.sqrt(len(cloud)))


def _fixed_points_null_space(poses: Array, count: int) -> list[tuple[Array, Array]]:
    """Pairs (q object, c base) minimizing ``sum |R_i q + p_i - c|^2``.

    The best pair solves the affine least squares; for ``count=2`` a second pair is offset
    along the smallest right-singular direction of ``[R_i, -I]``, i.e. along the rotation axis.
    """
    n = len(poses)
    A = np.concatenate([poses[:, :3, :3], -np.broadcast_to(np.eye(3), (n, 3, 3))], axis=2)
    A = A.reshape(3 * n, 6)
    b = -poses[:, :3, 3].reshape(3 * n)
    sol, *_ = np.linalg.lstsq(A, b, rcond=None)
    pairs = [(sol[:3], sol[3:])]
    if count == 2:
        _, _, Vt = np.linalg.svd(A, full_matrices=False)
        direction = Vt[-1] / max(np.linalg.norm(Vt[-1][:3]), 1e-12)
        pairs.append((sol[:3] + direction[:3], sol[3:] + direction[3:]))
    return pairs
