"""Speed of the online path: ContactMonitor.update, residuals_batch, controller step.

Run ``python benchmarks/bench_online.py`` (or ``contactlearn bench``). Targets (issue 3):
update median <= 20 us (3-mode cable model) and <= 30 us (3-mode rake model), a full
controller step <= 100 us, offline residuals >= 200k samples/s.

The models and sample streams are synthetic scenes with known geometry, built here in code;
the tests reuse them (``tests/test_monitor.py``, ``tests/test_control.py``).
"""

from __future__ import annotations

import json
import time
from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation, Slerp

from contactlearn.geometry import pose_from_rotation_translation, poses_from_positions
from contactlearn.model import Mode, TaskModel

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
    return Mode(name, kind, params, {"n_frames": len(poses)}, t, poses)


def _sphere_arc(center: np.ndarray, radius: float, start: np.ndarray, end: np.ndarray, n: int):
    """Positions (n, 3) on a sphere, along the great circle between two directions."""
    key = Rotation.align_vectors([end], [start])[0]
    steps = Slerp([0.0, 1.0], Rotation.concatenate([Rotation.identity(), key]))(
        np.linspace(0.0, 1.0, n)
    )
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


def rake_stream(
    *, seed: int = 0, press: float = 3.0, noise: float = 0.1, friction: float = 0.0
) -> Stream:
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


# --- timing ----------------------------------------------------------------------------------


def _median_us(function, arguments, repeats: int = 3) -> float:
    """Median wall time [us] of ``function(*a)`` over every ``a`` in ``arguments``."""
    samples = []
    clock = time.perf_counter_ns
    for _ in range(repeats):
        for args in arguments:
            start = clock()
            function(*args)
            samples.append(clock() - start)
    return float(np.median(samples)) / 1e3


def bench_update(model: TaskModel, stream: Stream, jacobian: str = "twist") -> float:
    from contactlearn.monitor import ContactMonitor

    monitor = ContactMonitor(model, jacobian=jacobian)
    pairs = list(zip(stream.poses, stream.wrenches, strict=True))
    return _median_us(monitor.update, pairs)


def bench_batch(model: TaskModel, stream: Stream, *, size: int = 200_000) -> float:
    """Samples per second of ``residuals_batch`` over ``size`` samples (median of 3)."""
    from contactlearn.monitor import ContactMonitor

    monitor = ContactMonitor(model)
    repeat = -(-size // len(stream.t))
    poses = np.tile(stream.poses, (repeat, 1, 1))[:size]
    wrenches = np.tile(stream.wrenches, (repeat, 1))[:size]
    monitor.residuals_batch(poses[:10], wrenches[:10])
    seconds = []
    for _ in range(3):
        start = time.perf_counter()
        monitor.residuals_batch(poses, wrenches)
        seconds.append(time.perf_counter() - start)
    return size / float(np.median(seconds))


def bench_controller(model: TaskModel, stream: Stream) -> float:
    from contactlearn.control import ConstraintAwareController
    from contactlearn.geometry import invert_pose, wrench_object_to_tcp

    T_object_in_tcp = pose_from_rotation_translation(np.eye(3), [0.0, 0.0, 0.1])
    T_tcp = stream.poses @ invert_pose(T_object_in_tcp)
    wrench_tcp = wrench_object_to_tcp(stream.wrenches, T_tcp, T_object_in_tcp)
    controller = ConstraintAwareController(model, T_object_in_tcp)
    steps = [(T, w, 1.0 / RATE) for T, w in zip(T_tcp, wrench_tcp, strict=True)]
    return _median_us(controller.step, steps)


def bench_online() -> dict[str, float]:
    """Medians on this machine: update [us] per model, controller step [us], batch [samples/s]."""
    cable, rake = cable_model(), rake_model()
    cable_samples, rake_samples = cable_stream(), rake_stream()
    return {
        "monitor_update_cable_us": bench_update(cable, cable_samples),
        "monitor_update_rake_us": bench_update(rake, rake_samples),
        "monitor_update_rake_euler_jacobian_us": bench_update(rake, rake_samples, "euler"),
        "controller_step_cable_us": bench_controller(cable, cable_samples),
        "controller_step_rake_us": bench_controller(rake, rake_samples),
        "residuals_batch_rake_samples_per_s": bench_batch(rake, rake_samples),
        "residuals_batch_cable_samples_per_s": bench_batch(cable, cable_samples),
    }


if __name__ == "__main__":
    print(json.dumps(bench_online(), indent=1))
