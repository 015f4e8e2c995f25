"""Hinge: the object turns about an axis fixed in the base frame."""

from __future__ import annotations

import casadi as ca
import numpy as np

from .base import Array, Constraint, Param, Params, axis_gauge, axis_points, fixed_points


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
    distinct_pairs = (("p0", "p1"), ("c0", "c1"))

    @staticmethod
    def h(theta, R, p):
        return ca.vertcat(R @ theta["p0"] + p - theta["c0"], R @ theta["p1"] + p - theta["c1"])

    @staticmethod
    def gauge(theta):
        return axis_gauge(theta["p0"], theta["p1"])

    @classmethod
    def initial_guess(cls, poses: Array, keypoints: Array | None = None) -> Params:
        """The best-fixed point of ``R_i q - c = -p_i`` and the axis along which it can slide."""
        (q0, _), (q1, _) = fixed_points(poses, count=2)
        p0, p1 = axis_points(q0, q1 - q0)
        c0, c1 = (np.mean(poses[:, :3, :3] @ q + poses[:, :3, 3], axis=0) for q in (p0, p1))
        return {"p0": p0, "p1": p1, "c0": c0, "c1": c1}
