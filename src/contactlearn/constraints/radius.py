"""Radius: a cable taut to a pivot keeps the object origin on a sphere."""

from __future__ import annotations

import casadi as ca
import numpy as np

from .base import RIDGE, Array, Constraint, Param, Params


class Radius(Constraint):
    """Cable taut to a pivot: the object origin stays at distance ``radius`` from ``center``.

    ``h = radius - ||p - center||``; center (3,) base [m], radius [m].
    """

    type = "radius"
    params = (Param("center", 3, "base"), Param("radius", 1, "scalar", positive=True))
    n_rows = 1
    uses_orientation = False
    dof_removed = 1
    nuisance = ("radius",)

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
        return cls.initial_guess_grouped(poses, np.zeros(len(poses), dtype=int), 1)[0]

    @classmethod
    def initial_guess_grouped(cls, poses: Array, groups: Array, n_groups: int,
                              keypoints: Array | None = None) -> list[Params]:  # fmt: skip
        """Algebraic spheres about one centre, a radius per group:
        ``|p|^2 = 2 c.p + (r_g^2 - |c|^2)``, linear least squares (a group without frames gets
        the mean of the others' ``r_g^2 - |c|^2``)."""
        p = poses[:, :3, 3]
        present = np.unique(groups)
        A = np.column_stack([2.0 * p, (groups[:, None] == present[None]).astype(np.float64)])
        sol, *_ = np.linalg.lstsq(A, np.sum(p**2, axis=1), rcond=None)
        center = sol[:3]
        offsets = np.full(n_groups, float(np.mean(sol[3:])))
        offsets[present] = sol[3:]
        radii = np.sqrt(np.maximum(offsets + center @ center, 1e-12))
        return [{"center": center, "radius": np.asarray(r)} for r in radii]
