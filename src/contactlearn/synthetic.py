"""Synthetic data with known geometry, for tests, benchmarks and a first try.

- Demonstrations (:func:`cable_demo`, :func:`rake_demo`): keypoints with seeded noise, labels =
  the true segment, and the true constraint parameters per mode, in the layout of
  :mod:`contactlearn.constraints`.
- Camera views (:func:`image_keypoints`): a demonstration's keypoints as an RGB-D camera sees
  them (pixels and depth, with seeded noise), for the lifting to 3-D.
- Online streams (:func:`cable_model` / :func:`cable_stream`, :func:`rake_model` /
  :func:`rake_stream`): a task model built from known geometry and a 500 Hz stream of object
  poses and external wrenches generated from it, for the monitor and the controller.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy.spatial.transform import Rotation, Slerp

from .camera import PinholeCamera
from .demonstration import Demonstration, ImageKeypoints
from .geometry import invert_pose, pose_from_rotation_translation, poses_from_positions, transform_points
from .model import Mode, TaskModel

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
    return np.stack(
        [np.cos(elevation) * np.cos(azimuth), np.cos(elevation) * np.sin(azimuth), np.sin(elevation)], axis=-1
    )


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

    contact = on_plane(
        0.4 * np.sin(2 * np.pi * s),
        0.5 + 0.25 * np.sin(3 * np.pi * s),
        0.08 * np.sin(2 * np.pi * s),
        0.15 * s,
    )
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


# --- online streams: models with poses and wrenches at the loop rate -------------------------

RATE = 500.0  # [Hz] control loop
CABLE_PIVOT_0 = np.array([-0.31187662, -0.36479221, -0.03707742])  # the paper's back pivot
CABLE_RADIUS_0, CABLE_RADIUS_1 = 0.28, 0.14
CABLE_HOOK_DIRECTION = np.array([0.55, 0.55, 0.63]) / np.linalg.norm([0.55, 0.55, 0.63])
#: The front pivot sits on the taut cable, 0.14 m from the back one: at the hook point the two
#: force directions coincide (the paper's ambiguous case).
CABLE_PIVOT_1 = CABLE_PIVOT_0 + (CABLE_RADIUS_0 - CABLE_RADIUS_1) * CABLE_HOOK_DIRECTION
RAKE_EDGE = np.array([[-0.15, 0.0, -0.05], [0.15, 0.0, -0.05]])  # head edge, object frame [m]
RAKE_BORDER_Y = 0.4  # [m] the raised border's face, base frame; table at z = 0


@dataclass(frozen=True)
class Stream:
    """A synthetic recording: time, object poses, external wrench on the object, true mode."""

    t: np.ndarray  # (N,) [s]
    poses: np.ndarray  # (N, 4, 4) object in base
    wrenches: np.ndarray  # (N, 6) [N, N m] at the object origin, base axes
    modes: np.ndarray  # (N,) true mode index


def _mode(name: str, kind: str, params: dict, poses: np.ndarray) -> Mode:
    t = np.arange(len(poses)) / 20.0  # demonstrations at 20 Hz
    params = {k: np.asarray(v, dtype=np.float64) for k, v in params.items()}
    fit = {"n_frames": len(poses), "rms": 0.0, "max": 0.0, "converged": True}  # exact geometry
    return Mode(name, kind, params, fit, t, poses)


def _sphere_arc(center: np.ndarray, radius: float, start: np.ndarray, end: np.ndarray, n: int):
    """Positions (n, 3) on a sphere, along the great circle between two directions."""
    key = Rotation.align_vectors([end], [start])[0]
    steps = Slerp([0.0, 1.0], Rotation.concatenate([Rotation.identity(), key]))(np.linspace(0.0, 1.0, n))
    return center + radius * steps.apply(start)


def _cable_paths(n_free: int, n_first: int, n_second: int) -> list[np.ndarray]:
    """Positions of the plug: free approach, taut around pivot 0, taut around pivot 1."""
    landing = np.array([0.2, 0.9, 0.35]) / np.linalg.norm([0.2, 0.9, 0.35])
    second_end = Rotation.from_rotvec([0.0, 0.0, 1.2]).apply(CABLE_HOOK_DIRECTION)
    first = _sphere_arc(CABLE_PIVOT_0, CABLE_RADIUS_0, landing, CABLE_HOOK_DIRECTION, n_first)
    second = _sphere_arc(CABLE_PIVOT_1, CABLE_RADIUS_1, CABLE_HOOK_DIRECTION, second_end, n_second)
    start = CABLE_PIVOT_0 + 0.8 * CABLE_RADIUS_0 * landing + np.array([0.0, 0.0, 0.05])
    free = np.linspace(start, first[0], n_free)
    return [free, first, second]


def cable_model() -> TaskModel:
    """Free space, radius around the back pivot (0.28 m), radius around the front (0.14 m)."""
    free, first, second = (poses_from_positions(p) for p in _cable_paths(30, 60, 40))
    modes = (
        _mode("free_space", "free", {}, free),
        _mode("radius_1", "radius", {"center": CABLE_PIVOT_0, "radius": CABLE_RADIUS_0}, first),
        _mode("radius_2", "radius", {"center": CABLE_PIVOT_1, "radius": CABLE_RADIUS_1}, second),
    )
    return TaskModel(modes, pose_kind="position", monitor={"force_threshold": 6.0, "window": 8})


def cable_stream(*, seed: int = 0, tension: float = 12.0, noise: float = 0.3) -> Stream:
    """500 Hz samples: free space, then the taut cable pulling toward pivot 0, then pivot 1.

    The cable's pull on the plug points from the plug to the pivot it wraps around.
    """
    rng = np.random.default_rng(seed)
    paths = _cable_paths(300, 1000, 800)
    wrenches, labels = [], []
    pivots = [None, CABLE_PIVOT_0, CABLE_PIVOT_1]
    for index, (path, pivot) in enumerate(zip(paths, pivots, strict=True)):
        force = np.zeros_like(path)
        if pivot is not None:
            inward = pivot - path
            force = tension * inward / np.linalg.norm(inward, axis=1, keepdims=True)
        wrenches.append(np.hstack([force, np.zeros_like(force)]))
        labels.append(np.full(len(path), index))
    wrenches = np.vstack(wrenches)
    wrenches[:, :3] += rng.normal(0.0, noise, (len(wrenches), 3))
    poses = poses_from_positions(np.vstack(paths))
    return Stream(np.arange(len(poses)) / RATE, poses, wrenches, np.concatenate(labels))


def _rake_poses(midpoints: np.ndarray, yaw: np.ndarray, tilt: np.ndarray) -> np.ndarray:
    """Rake poses with the head edge's midpoint at ``midpoints`` (N, 3), edge along Rz(yaw) x,
    head tilted by ``tilt`` [rad] about the edge."""
    rotation = Rotation.from_euler("z", yaw[:, None]) * Rotation.from_euler("x", tilt[:, None])
    R = rotation.as_matrix()
    edge_mid = RAKE_EDGE.mean(axis=0)
    return pose_from_rotation_translation(R, midpoints - R @ edge_mid)


def _rake_paths(n_free: int, n_line: int, n_hinge: int) -> list[np.ndarray]:
    """Poses: free approach, edge sliding on the table to the border, tilting about the edge."""
    y_touch = 0.1
    free_mid = np.linspace([0.0, 0.0, 0.15], [0.0, y_touch, 0.0], n_free)
    line_mid = np.linspace([0.0, y_touch, 0.0], [0.0, RAKE_BORDER_Y, 0.0], n_line)
    hinge_mid = np.tile([0.0, RAKE_BORDER_Y, 0.0], (n_hinge, 1))
    return [
        _rake_poses(free_mid, np.full(n_free, 0.3), np.linspace(0.0, 0.1, n_free)),
        _rake_poses(line_mid, np.linspace(0.3, 0.0, n_line), np.linspace(0.1, 0.2, n_line)),
        _rake_poses(hinge_mid, np.zeros(n_hinge), np.linspace(0.2, 0.8, n_hinge)),
    ]


def rake_model() -> TaskModel:
    """Free space, head edge on the table (line on plane z = 0), edge at the border (hinge)."""
    free, line, hinge = _rake_paths(30, 60, 40)
    border = RAKE_EDGE + np.array([0.0, RAKE_BORDER_Y, 0.05])  # edge points at the border
    modes = (
        _mode("free_space", "free", {}, free),
        _mode(
            "line_on_plane_1",
            "line_on_plane",
            {"normal": [0, 0, 1], "offset": 0.0, "p0": RAKE_EDGE[0], "p1": RAKE_EDGE[1]},
            line,
        ),
        _mode(
            "hinge_2",
            "hinge",
            {"p0": RAKE_EDGE[0], "p1": RAKE_EDGE[1], "c0": border[0], "c1": border[1]},
            hinge,
        ),
    )
    return TaskModel(modes, pose_kind="pose", monitor={"force_threshold": 1.4, "window": 6})


def rake_stream(*, seed: int = 0, press: float = 3.0, noise: float = 0.1, friction: float = 0.0) -> Stream:
    """500 Hz samples of the rake: contact forces applied at the head edge's two end points.

    On the table each end point is pushed up by ``press`` [N] (and dragged by ``friction``
    times that against the sliding direction, -y); at the border it is also pushed back (-y)
    by ``press``. Wrench = sum of the point forces, torques about the object origin.
    """
    rng = np.random.default_rng(seed)
    paths = _rake_paths(300, 800, 800)
    up, back = np.array([0.0, 0.0, press]), np.array([0.0, -press, 0.0])
    point_forces = [np.zeros(3), up + friction * back, up + back]
    wrenches, labels = [], []
    for index, (poses, force) in enumerate(zip(paths, point_forces, strict=True)):
        levers = np.einsum("nij,kj->nki", poses[:, :3, :3], RAKE_EDGE)  # (N, 2, 3)
        torque = np.cross(levers, force).sum(axis=1)
        wrenches.append(np.hstack([np.tile(2 * force, (len(poses), 1)), torque]))
        labels.append(np.full(len(poses), index))
    wrenches = np.vstack(wrenches)
    wrenches[:, :3] += rng.normal(0.0, noise, (len(wrenches), 3))
    wrenches[:, 3:] += rng.normal(0.0, 0.1 * noise, (len(wrenches), 3))
    poses = np.vstack(paths)
    return Stream(np.arange(len(poses)) / RATE, poses, wrenches, np.concatenate(labels))


def image_keypoints(
    demo: Demonstration,
    camera: PinholeCamera,
    T_camera_in_base: Array | None = None,
    *,
    pixel_noise: float = 0.0,
    depth_noise: float = 0.0,
    seed: int = 0,
) -> ImageKeypoints:
    """A demonstration's keypoints seen by a camera: pixels and depth per keypoint.

    Parameters
    ----------
    demo : Demonstration, keypoints (N, K, 3) in the base frame [m]
    camera : PinholeCamera; its ``T_camera_in_base`` unless one is given per frame
    T_camera_in_base : (N, 4, 4) optical frame in base [m] per frame (a camera on a moving
        wrist), stored with the keypoints; None: the camera's own pose
    pixel_noise : [px] standard deviation added to u and v
    depth_noise : [m] standard deviation added to the depth
    seed : seeds the noise

    Returns
    -------
    ImageKeypoints with the demo's times and labels
    """
    rng = np.random.default_rng(seed)
    n, k = demo.keypoints.shape[:2]
    T = np.broadcast_to(camera.T_camera_in_base if T_camera_in_base is None else T_camera_in_base, (n, 4, 4))
    in_camera = transform_points(invert_pose(T)[:, None], demo.keypoints)
    pixels, depth = camera.project(in_camera)
    pixels = pixels + rng.normal(scale=pixel_noise, size=pixels.shape)
    depth = depth + rng.normal(scale=depth_noise, size=depth.shape)
    per_frame = None if T_camera_in_base is None else np.array(T)
    return ImageKeypoints(demo.t, pixels, depth, labels=demo.labels, T_camera_in_base=per_frame,
                          source=f"{demo.source} (camera view)")  # fmt: skip
