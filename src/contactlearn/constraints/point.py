"""Point: an object point stays at a base point (the object turns about it)."""

from __future__ import annotations

import casadi as ca

from .base import RIDGE, Array, Constraint, Param, Params, fixed_points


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
        point, center = fixed_points(poses, count=1)[0]
        return {"point": point, "center": center}
