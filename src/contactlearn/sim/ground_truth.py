"""Ground truth of the simulated scenes: the active constraint per step and the true geometry.

Modes are numbered as a demonstration visits them, so ``mode_index`` is directly comparable
with the labels of a segmentation (0, 1, 2 in time order):

- cable: 0 ``slack``, 1 ``taut_pivot0`` (cable at its length, running straight from pivot 0),
  2 ``taut_pivot1`` (hooked onto pivot 1 and at its length);
- rake: 0 ``free``, 1 ``table`` (head edge touching the table only), 2 ``border`` (head edge
  touching the border, normally also the table: pressed into the corner, a hinge).

The geometry comes as a list, one entry per mode, in the task model's constraint format
(``{"name", "type", "params"}``, vectors as (3,) base arrays [m]); :func:`geometry_errors`
compares a fitted constraint with it.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike

from ..errors import ContactLearnError
from ..geometry import transform_points
from .scenes import CableSceneParams, RakeSceneParams

CableMode = Literal["slack", "taut_pivot0", "taut_pivot1"]
RakeMode = Literal["free", "table", "border"]
CABLE_MODES: tuple[CableMode, ...] = ("slack", "taut_pivot0", "taut_pivot1")
RAKE_MODES: tuple[RakeMode, ...] = ("free", "table", "border")

#: A cable within this of its length counts as taut [m].
TAUT_TOLERANCE = 1e-3
#: The rake's edge within this of the table or border counts as touching it [m].
CONTACT_TOLERANCE = 5e-4


@dataclass(frozen=True)
class CableTruth:
    """Cable state at one step.

    Attributes
    ----------
    mode, mode_index : the active constraint (see module docstring)
    hooked : whether the cable runs over pivot 1
    excess : [m] length of the cable's active route minus the cable length (<= 0 slack,
        > 0 the few tenths of a mm the limit's softness lets it stretch under tension)
    """

    mode: CableMode
    mode_index: int
    hooked: bool
    excess: float


@dataclass(frozen=True)
class RakeTruth:
    """Rake contact state at one step.

    Attributes
    ----------
    mode, mode_index : the active constraint (see module docstring)
    table_contact, border_contact : whether the head edge touches the table / the border
    """

    mode: RakeMode
    mode_index: int
    table_contact: bool
    border_contact: bool


def cable_truth(route_lengths: np.ndarray, limit: float, *, hooked: bool) -> CableTruth:
    """Mode of the cable from its route lengths.

    Parameters
    ----------
    route_lengths : (2,) [m] length of the route over pivot 0 only and over pivots 0 and 1
    limit : [m] cable length
    hooked : whether the route over pivot 1 is the active one
    """
    excess = float(route_lengths[1 if hooked else 0] - limit)
    taut = excess > -TAUT_TOLERANCE
    index = (2 if hooked else 1) if taut else 0
    return CableTruth(CABLE_MODES[index], index, hooked, excess)


def rake_truth(*, table_contact: bool, border_contact: bool) -> RakeTruth:
    """Mode of the rake from the head edge's contacts."""
    index = 2 if border_contact else (1 if table_contact else 0)
    return RakeTruth(RAKE_MODES[index], index, table_contact, border_contact)


def cable_constraints(params: CableSceneParams, *, slip: float = 0.0) -> list[dict]:
    """True constraint per cable mode; ``slip`` [m] lengthens the cable (a perturbation)."""
    return [
        {"name": "slack", "type": "free", "params": {}},
        {
            "name": "taut_pivot0",
            "type": "radius",
            "params": {"center": np.asarray(params.pivot0), "radius": params.radius0 + slip},
        },
        {
            "name": "taut_pivot1",
            "type": "radius",
            "params": {"center": np.asarray(params.pivot1), "radius": params.radius1 + slip},
        },
    ]


def rake_constraints(params: RakeSceneParams) -> list[dict]:
    """True constraint per rake mode.

    ``line_on_plane``: table normal (3, base, unit) and the offset ``d`` of the head edge's
    axis (the line the head keypoints lie on), ``n . x = d``; ``p0``, ``p1`` (3, object) are
    the outer head keypoints. ``hinge``: ``c0``, ``c1`` (3, base) are where those keypoints sit
    when the edge is pressed into the table-border corner at the table centre's x; the line
    through them is the hinge axis (a rake pressed elsewhere along the border stays on it).
    """
    T_table = params.T_table_in_base
    normal = T_table[:3, 2]
    offset = float(normal @ T_table[:3, 3]) + params.edge_radius
    p0, p1 = params.keypoints_in_object[[0, 2]]
    corner = [0.0, params.border_offset - params.edge_radius, params.edge_radius]
    c0, c1 = transform_points(T_table, np.array([corner, corner]) + [[p0[0], 0, 0], [p1[0], 0, 0]])
    return [
        {"name": "free", "type": "free", "params": {}},
        {
            "name": "table",
            "type": "line_on_plane",
            "params": {"normal": normal, "offset": offset, "p0": p0, "p1": p1},
        },
        {"name": "border", "type": "hinge", "params": {"p0": p0, "p1": p1, "c0": c0, "c1": c1}},
    ]


def geometry_errors(
    constraint_type: str, fitted: Mapping[str, ArrayLike], true: Mapping[str, ArrayLike]
) -> dict[str, float]:
    """How far fitted constraint parameters are from the true ones, in physical terms.

    Parameters
    ----------
    constraint_type : 'free', 'radius', 'line_on_plane' or 'hinge'
    fitted, true : parameters in the task model's layout (base-frame vectors [m])

    Returns
    -------
    dict
        radius: ``center_error_m`` (distance of the centres), ``radius_error_m`` (signed);
        line_on_plane: ``normal_error_deg`` (angle between the normals, sign-free) and
        ``offset_error_m`` (signed, with the fitted normal turned to the true one's side);
        hinge: ``axis_angle_deg`` (between the axes c0-c1, sign-free) and ``axis_distance_m``
        (the larger distance of fitted c0, c1 from the true axis line); free: nothing.
    """
    f = {key: np.asarray(value, dtype=float) for key, value in fitted.items()}
    t = {key: np.asarray(value, dtype=float) for key, value in true.items()}
    if constraint_type == "free":
        return {}
    if constraint_type == "radius":
        return {
            "center_error_m": float(np.linalg.norm(f["center"] - t["center"])),
            "radius_error_m": float(f["radius"] - t["radius"]),
        }
    if constraint_type == "line_on_plane":
        normal = f["normal"] / np.linalg.norm(f["normal"])
        side = 1.0 if normal @ t["normal"] >= 0 else -1.0
        return {
            "normal_error_deg": _angle_deg(normal, t["normal"]),
            "offset_error_m": float(side * f["offset"] - t["offset"]),
        }
    if constraint_type == "hinge":
        axis = (t["c1"] - t["c0"]) / np.linalg.norm(t["c1"] - t["c0"])
        off_axis = np.cross(np.array([f["c0"], f["c1"]]) - t["c0"], axis)
        return {
            "axis_angle_deg": _angle_deg(f["c1"] - f["c0"], axis),
            "axis_distance_m": float(np.max(np.linalg.norm(off_axis, axis=1))),
        }
    msg = f"geometry_errors: constraint type {constraint_type!r}; expected one of {CONSTRAINT_TYPES}"
    raise ContactLearnError(msg)


CONSTRAINT_TYPES = ("free", "radius", "line_on_plane", "hinge")


def _angle_deg(a: np.ndarray, b: np.ndarray) -> float:
    """Angle between the lines along ``a`` and ``b`` [deg], 0-90."""
    cosine = abs(a @ b) / (np.linalg.norm(a) * np.linalg.norm(b))
    return float(np.degrees(np.arccos(min(cosine, 1.0))))
