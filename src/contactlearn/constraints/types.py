"""The constraint library: free space, radius, point, line on plane, hinge.

Each type states its rows h(theta, R, p) = 0 (object pose R, p in base [m]), its
regularization and a closed-form initial guess; the rest lives in :mod:`.base`.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from .base import Array, Constraint, Param, Params

#: Distance [m] between the two points that represent a contact line or a hinge axis. The model
#: only fixes the line, so this is a representation (a gauge choice), not a measured length.
AXIS_POINT_SPACING = 0.1
#: Weight [1/m^2] of the ridge that keeps lengths the data leave flat finite (see ``Radius``).
RIDGE = 1e-10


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

    @staticmethod
    def regularization(theta):
        """The paper's pull towards a small radius, as a ridge ``RIDGE * radius^2`` [m^2].

        It is 1e-11 m^2 at r = 0.3 m, a thousandth of a (0.1 mm)^2 residual, so it only matters
        when the data leave the radius flat (a nearly flat patch), where it keeps r finite.
        """
        return RIDGE * theta["radius"] ** 2

    @classmethod
    def to_chart(cls, params: Params, poses: Array) -> Array:
        """(apex a (3), normal u (3), curvature k = 1/r) of the patch the frames cover.

        a is the sphere's point towards the frames' centroid, u the unit normal there. The
        residual is nearly linear in k for a small patch and k = 0 is a plane, so a patch that
        cannot tell a sphere from a plane gets an unbounded centre instead of a false ellipsoid.
        """
        center, radius = params["center"], float(params["radius"])
        u = poses[:, :3, 3].mean(axis=0) - center
        u = u / np.linalg.norm(u)
        return np.concatenate([center + radius * u, u, [1.0 / radius]])

    @classmethod
    def from_chart(cls, charts: Array) -> Params:
        u = charts[:, 3:6] / np.linalg.norm(charts[:, 3:6], axis=1, keepdims=True)
        k = charts[:, 6]
        k = np.where(np.abs(k) < 1e-9, np.copysign(1e-9, k), k)
        return {"center": charts[:, :3] - u / k[:, None], "radius": np.abs(1.0 / k)}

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

    @staticmethod
    def regularization(theta):
        """``RIDGE * |point|^2``: without rotation, point and center trade off; take the least."""
        return RIDGE * ca.sumsqr(theta["point"])

    @classmethod
    def initial_guess(cls, poses: Array, keypoints: Array | None = None) -> Params:
        """Linear least squares ``R_i point - center = -p_i`` over all frames."""
        point, center = _fixed_points_null_space(poses, count=1)[0]
        return {"point": point, "center": center}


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

    @staticmethod
    def h(theta, R, p):
        n, d = theta["normal"], theta["offset"]
        return ca.vertcat(
            ca.dot(n, R @ theta["p0"] + p) - d, ca.dot(n, R @ theta["p1"] + p) - d
        )

    @staticmethod
    def gauge(theta):
        return _axis_gauge(theta["p0"], theta["p1"])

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
        best = None
        for q in candidates:
            track = np.einsum("nij,j->ni", poses[:, :3, :3], q) + poses[:, :3, 3]
            normal, _, _ = _pca_plane(track)
            a = np.einsum("nji,j->ni", poses[:, :3, :3], normal)  # R_i^T n, object frame
            A = np.column_stack([a, -np.ones(len(a))])
            sol, *_ = np.linalg.lstsq(A, -poses[:, :3, 3] @ normal, rcond=None)
            rms = np.sqrt(np.mean((A @ sol + poses[:, :3, 3] @ normal) ** 2))
            if best is None or rms < best[0]:
                direction = np.linalg.svd(a, full_matrices=False)[2][-1]
                best = (rms, normal, sol[3], sol[:3], direction)
        _, normal, offset, point, direction = best
        p0, p1 = _axis_points(point, direction)
        return cls.canonical({"normal": normal, "offset": np.asarray(offset), "p0": p0, "p1": p1})


class Hinge(Constraint):
    """Two object points p0, p1 stay at base points c0, c1: rotation about the axis c0-c1.

    ``h = [R p0 + p - c0, R p1 + p - c1]`` (6 rows of rank 5; DESIGN.md writes their norms).
    p0, p1 (3,) object [m]; c0, c1 (3,) base [m]. The points may slide along the axis: the gauge
    puts p0, p1 ``AXIS_POINT_SPACING`` apart, centred on the axis point nearest the object origin.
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
    gauge_params = ("p0", "p1", "c0", "c1")  # sliding moves the c with the p

    @staticmethod
    def h(theta, R, p):
        return ca.vertcat(R @ theta["p0"] + p - theta["c0"], R @ theta["p1"] + p - theta["c1"])

    @staticmethod
    def gauge(theta):
        return _axis_gauge(theta["p0"], theta["p1"])

    @classmethod
    def initial_guess(cls, poses: Array, keypoints: Array | None = None) -> Params:
        """The best-fixed point of ``R_i q - c = -p_i`` and the axis along which it can slide."""
        (q0, _), (q1, _) = _fixed_points_null_space(poses, count=2)
        p0, p1 = _axis_points(q0, q1 - q0)
        c0, c1 = (np.mean(poses[:, :3, :3] @ q + poses[:, :3, 3], axis=0) for q in (p0, p1))
        return {"p0": p0, "p1": p1, "c0": c0, "c1": c1}


def _axis_gauge(p0: ca.SX, p1: ca.SX) -> ca.SX:
    """Rows = 0 when p0, p1 are AXIS_POINT_SPACING apart, midpoint nearest the origin."""
    return ca.vertcat(
        ca.sumsqr(p1 - p0) - AXIS_POINT_SPACING**2, ca.sumsqr(p1) - ca.sumsqr(p0)
    )


def _axis_points(point: Array, direction: Array) -> tuple[Array, Array]:
    """The two gauge points of the line through ``point`` along ``direction`` (object frame)."""
    norm = np.linalg.norm(direction)
    u = direction / norm if norm > 1e-12 else np.array([1.0, 0.0, 0.0])
    foot = point - (point @ u) * u
    return foot - 0.5 * AXIS_POINT_SPACING * u, foot + 0.5 * AXIS_POINT_SPACING * u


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
