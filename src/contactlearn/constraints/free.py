"""Free space: no constraint."""

from __future__ import annotations

import casadi as ca

from .base import Array, Constraint, Params


class Free(Constraint):
    """Free space: no constraint rows."""

    type = "free"

    @staticmethod
    def h(theta, R, p):
        return ca.SX(0, 1)

    @classmethod
    def initial_guess(cls, poses: Array, keypoints: Array | None = None) -> Params:
        return {}
