"""Synthetic demonstrations with known geometry, for tests, benchmarks and a first try.

Each generator returns the demonstration (keypoints with seeded noise, labels = the true
segment) and the true constraint parameters per mode, in the layout of
:mod:`contactlearn.constraints.types`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy.spatial.transform import Rotation

from .demo import Demonstration
from .geometry import pose_from_rotation_translation, transform_points

Array = NDArray[np.float64]

#: Rake keypoints in the object frame [m]: three on the head edge, one up the handle.
RAKE_KEYPOINTS = np.array([[-0.04, 0.0, 0.0], [0.0, 0.0, 0.0], [0.04, 0.0, 0.0], [0.0, 0.23, 0.05]])


@dataclass(frozen=True)
class SyntheticDemo:
    """A demonstration and the truth it was drawn from."""

    demo: Demonstration
    truth: list[dict[str, Array]]  # per mode: constraint params (empty for free space)
    types: list[str]  # per mode: constraint type
    poses: Array  # (N, 4, 4) true object poses in base [m]


def cable_demo(
    *,
    pivot: tuple[float, float, float] = (-0.31, -0.36, -0.04),
    radii: tuple[float, ...] = (0.28, 0.14),
    frames_per_mode: int = 150,
    sweep: float = 0.5,
    noise: float = 0.001,
    rate: float = 20.0,
    seed: int = 0,
) -> SyntheticDemo:
    """A plug (one keypoint) in free space, then taut on a sphere around each pivot in turn.

    The first pivot is ``pivot``; each next pivot is placed so that the plug, back where its
    sweep around the previous pivot began, is exactly taut around it: the path is continuous.

    Parameters
    ----------
    pivot : centre (3,) of the first pivot in base [m]
    radii : cable length to each pivot [m]
    sweep : half-width [rad] of the patch swept on each sphere
    noise : keypoint noise standard deviation [m]
    rate : camera rate [Hz]
    """
    rng = np.random.default_rng(seed)
    s = np.linspace(0.0, 1.0, frames_per_mode)
    centre = np.asarray(pivot, dtype=np.float64)
    segments, truth, types = [], [{}], ["free"]
    for k, radius in enumerate(radii):
        # Every seed starts each sweep at the same point (so the pivots are the same for all
        # seeds and demos can be pooled); the patch swept differs with the seed.
        stretch = rng.uniform(0.8, 1.2, size=2)
        azimuth = -np.pi / 2 + 0.6 * k + stretch[0] * sweep * np.sin(2 * np.pi * s)
        elevation = 0.5 + 0.4 * k + stretch[1] * 0.5 * sweep * np.sin(4 * np.pi * s)
        if k:  # the new pivot sits so that the current plug position is taut around it
            centre = segments[-1][-1] - radius * _direction(azimuth[0], elevation[0])
        segments.append(centre + radius * _direction(azimuth, elevation))
        truth.append({"center": centre, "radius": np.asarray(radius)})
        types.append("radius")
    start = segments[0][0] + np.array([0.12, -0.08, 0.15])
    free = _free_path(start, segments[0][0], frames_per_mode, rng)
    positions = np.vstack([free, *segments])
    labels = np.repeat(np.arange(len(types)), frames_per_mode)
    keypoints = positions[:, None, :] + rng.normal(scale=noise, size=(len(positions), 1, 3))
    t = np.arange(len(positions)) / rate
    poses = pose_from_rotation_translation(np.broadcast_to(np.eye(3), (len(positions), 3, 3)), positions)
    return SyntheticDemo(Demonstration(t, keypoints, labels, "synthetic-cable"), truth, types, poses)


def _direction(azimuth, elevation) -> Array:
    """Unit vectors (..., 3) of azimuth and elevation angles [rad]."""
    azimuth, elevation = np.asarray(azimuth), np.asarray(elevation)
    return np.stack([np.cos(elevation) * np.cos(azimuth), np.cos(elevation) * np.sin(azimuth),
                     np.sin(elevation)], axis=-1)


def rake_demo(
    *,
    normal: tuple[float, float, float] = (0.05, -0.03, 1.0),
    offset: float = 0.02,
    hinge: bool = True,
    frames_per_mode: int = 150,
    noise: float = 0.001,
    rate: float = 20.0,
    seed: int = 0,
) -> SyntheticDemo:
    """A rake (four keypoints) in free space, its head edge on a plane, then pressed into a hinge.

    The edge is the object's x axis through the origin; the plane is ``normal . x = offset``
    (normal normalized, base frame); in the hinge mode the edge stays on a fixed line of the
    plane while the rake rotates about it. Object-frame truths (``p0``, ``p1``) are in this
    generator's object frame; poses recovered from keypoints have another origin and axes, so
    compare base-frame quantities (``normal``, ``offset``, ``c0``, ``c1``).
    """
    rng = np.random.default_rng(seed)
    n = np.asarray(normal, dtype=np.float64)
    n /= np.linalg.norm(n)
    # A frame on the plane: e1, e2 span it, n is its normal.
    e1 = np.cross(n, [0.0, 1.0, 0.0])
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(n, e1)
    base_point = offset * n + np.array([-0.2, -0.45, 0.0]) - (n @ np.array([-0.2, -0.45, 0.0])) * n
    s = np.linspace(0.0, 1.0, frames_per_mode)

    def on_plane(yaw, tilt, u, v):
        # Object x = edge along the plane; rotate about n (yaw), then about the edge (tilt).
        plane_frame = np.column_stack([e1, e2, n])
        R = plane_frame @ Rotation.from_euler("ZX", np.column_stack([yaw, tilt])).as_matrix()
        return pose_from_rotation_translation(R, base_point + u[:, None] * e1 + v[:, None] * e2)

    contact = on_plane(0.4 * np.sin(2 * np.pi * s), 0.5 + 0.25 * np.sin(3 * np.pi * s),
                       0.08 * np.sin(2 * np.pi * s), 0.15 * s)
    edge = [np.array([-0.04, 0.0, 0.0]), np.array([0.04, 0.0, 0.0])]
    truth = [{}, {"normal": n, "offset": np.asarray(offset), "p0": edge[0], "p1": edge[1]}]
    types = ["free", "line_on_plane"]
    parts = [contact]
    if hinge:
        last_v = 0.15
        tilt = 0.5 + 0.5 * np.sin(np.pi * s)
        pressed = on_plane(np.zeros_like(s), tilt, np.zeros_like(s), np.full_like(s, last_v))
        c = [transform_points(pressed[0], p) for p in edge]
        truth.append({"p0": edge[0], "p1": edge[1], "c0": c[0], "c1": c[1]})
        types.append("hinge")
        parts.append(pressed)
    free = _free_poses(contact[0], frames_per_mode, rng)
    poses = np.concatenate([free, *parts])
    keypoints = transform_points(poses[:, None], RAKE_KEYPOINTS)
    keypoints += rng.normal(scale=noise, size=keypoints.shape)
    labels = np.repeat(np.arange(len(types)), frames_per_mode)
    t = np.arange(len(poses)) / rate
    return SyntheticDemo(Demonstration(t, keypoints, labels, "synthetic-rake"), truth, types, poses)


def _free_path(start: Array, end: Array, count: int, rng: np.random.Generator) -> Array:
    """A hand wandering in 3-D from ``start`` to ``end`` [m]: no surface explains it.

    A smooth approach plus, in each axis, two random sinusoids (several cm, 1-3 turns) that
    vanish at both ends.
    """
    s = np.linspace(0.0, 1.0, count)[:, None]
    envelope = np.sin(np.pi * s)
    wander = np.zeros((count, 3))
    for _ in range(2):
        amplitude = rng.uniform(0.02, 0.05, size=3)
        frequency = rng.uniform(1.0, 3.0, size=3)
        phase = rng.uniform(0, 2 * np.pi, size=3)
        wander += amplitude * np.sin(2 * np.pi * frequency * s + phase)
    return start + (end - start) * (3 * s**2 - 2 * s**3) + envelope * wander


def _free_poses(end: Array, count: int, rng: np.random.Generator) -> Array:
    """Poses moving through the air into the pose ``end`` (4, 4), turning on the way."""
    s = np.linspace(0.0, 1.0, count)
    start = end[:3, 3] + np.array([0.1, 0.05, 0.15])
    positions = _free_path(start, end[:3, 3], count, rng)
    # Turning about an axis that itself changes on the way, as a hand does.
    rotvec = np.outer(1.0 - s, rng.normal(scale=0.4, size=3))
    rotvec += np.outer(np.sin(np.pi * s), rng.normal(scale=0.4, size=3))
    turn = Rotation.from_rotvec(rotvec)
    R = (turn * Rotation.from_matrix(end[:3, :3])).as_matrix()
    return pose_from_rotation_translation(R, positions)
