"""The constraint library (one module per type) and its registry."""

from __future__ import annotations

from ..errors import FitError
from .base import Constraint, Param, Params
from .free import Free
from .hinge import Hinge
from .line_on_plane import LineOnPlane
from .point import Point
from .radius import Radius

CONSTRAINT_TYPES: dict[str, type[Constraint]] = {
    cls.type: cls for cls in (Free, Radius, Point, LineOnPlane, Hinge)
}


def get_constraint(name: str) -> type[Constraint]:
    """The constraint class registered as ``name``; FitError listing the known types if none."""
    try:
        return CONSTRAINT_TYPES[name]
    except KeyError:
        known = ", ".join(CONSTRAINT_TYPES)
        msg = f"unknown constraint type {name!r}: expected one of {known}"
        raise FitError(msg) from None


__all__ = [
    "CONSTRAINT_TYPES",
    "Constraint",
    "Free",
    "Hinge",
    "LineOnPlane",
    "Param",
    "Params",
    "Point",
    "Radius",
    "get_constraint",
]
