"""Scripted human demonstrator: a soft, trembling hand pulls the object along strokes into and
along the constraints; a camera sees keypoints at 25 Hz with noise and occasional misses.

The camera either adds isotropic noise to each 3-D keypoint (the default), or, with
``CameraSettings(view=...)``, is a pinhole RGB-D camera: the keypoints are projected to pixels
with pixel noise, given a depth whose noise grows with the squared distance (as a stereo
depth camera's), and lifted back to 3-D by :func:`contactlearn.keypoints.lift_keypoints`.

The hand (:class:`~.robot.HandGains`, 200 N/m) aims 4 cm past the taut cable and 1.5 cm into
table and border, so the contacts, not the hand, decide where the object is: the repeatability
comes from the constraints, as the paper assumes of a human. Strokes, in time order:

- cable: free space, wandering +-6 cm near the start (4 s) -> pull taut (1.2 s) -> sweep a
  patch of the sphere about pivot 0 (9 s, +-29 deg azimuth, 14-48 deg elevation) -> slide down
  along it until the cable lies over pivot 1 (2 s) -> hook it there and sweep the sphere about
  pivot 1 (9 s, +-34 deg azimuth, 0-34 deg elevation);
- rake: free space, coming down from 15 cm above the table, wandering +-6 cm and turning up to
  14 deg (5 s) -> set the head edge down, the wandering dying out (1.5 s) -> rake along the
  table, sliding +-6 cm sideways, up to 4 cm before the border, turning +-14 deg and rolling
  +-9 deg about the edge (9 s) -> push the edge into the table-border corner (1.5 s) -> roll
  the rake +-20 deg about the pressed edge (7 s).
"""

from __future__ import annotations

import os
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.interpolate import CubicSpline
from scipy.spatial.transform import Rotation

from ..camera import PinholeCamera, camera_looking_at
from ..demonstration import Demonstration, ImageKeypoints
from ..geometry import invert_pose, pose_from_rotation_translation, transform_points
from ..keypoints import lift_keypoints
from .robot import CableEnv, HandGains, Observation, SimEnv, make_env
from .scenes import RAKE_START_HEIGHT, TIMESTEP, TOOL_DOWN, CableSceneParams, RakeSceneParams

#: Hand target beyond a taut cable [m], and into table and border [m].
CABLE_PULL = 0.04
PRESS_DEPTH = 0.015


@dataclass(frozen=True)
class Stroke:
    """A piece of the hand's motion.

    Attributes
    ----------
    duration : [s]
    pose : maps the stroke's progress s in [0, 1] to the hand's (4, 4) object target in base
    hooked : cable only: route the cable over pivot 1 when the stroke starts (None: leave it)
    """

    duration: float
    pose: Callable[[float], np.ndarray]
    hooked: bool | None = None


@dataclass(frozen=True)
class CameraSettings:
    """How the demonstration is observed.

    Attributes
    ----------
    rate_hz : keypoint frame rate [Hz] (a whole divisor of the 500 Hz physics rate)
    keypoint_noise : [m] standard deviation of each keypoint coordinate (3-D RMS: x1.73);
        not used with a ``view``
    missing_probability : chance that a keypoint is missing in a frame; such frames are dropped
    tremor : [m] standard deviation of the hand's slow tremor per axis (knots at 4 Hz)
    view : a pinhole RGB-D camera with its pose (``T_camera_in_base``), or a function of the
        true object poses (N, 4, 4) that returns one (:func:`workspace_view` points a
        RealSense-like camera at the demonstration), or None for 3-D noise
    pixel_noise : [px] standard deviation of u and v, with a ``view``
    depth_noise : [m] standard deviation of the depth at 1 m, growing with its square
    """

    rate_hz: float = 25.0
    keypoint_noise: float = 0.0015
    missing_probability: float = 0.02
    tremor: float = 0.003
    view: PinholeCamera | Callable[[np.ndarray], PinholeCamera] | None = None
    pixel_noise: float = 0.5
    depth_noise: float = 0.002


@dataclass(frozen=True)
class SimDemonstration:
    """A recorded demonstration; only complete keypoint frames are kept.

    Attributes
    ----------
    t : (N,) [s] frame times, from 0
    keypoints : (N, K, 3) base [m] observed keypoints (with noise)
    labels : (N,) ground-truth mode index per frame (0, 1, 2 in time order)
    T_object_in_base : (N, 4, 4) true object pose at each frame
    n_dropped : frames dropped because a keypoint was missing (or, with a view, had no depth)
    image : with a camera view, what it saw in every frame (pixels, depth; NaN when missed),
        as ``contactlearn lift`` reads it; None otherwise
    view : the camera it was seen through (with its pose), or None
    """

    t: np.ndarray
    keypoints: np.ndarray
    labels: np.ndarray
    T_object_in_base: np.ndarray
    n_dropped: int
    image: ImageKeypoints | None = None
    view: PinholeCamera | None = None

    def to_demonstration(self, source: str = "<simulation>") -> Demonstration:
        """The :class:`~contactlearn.demonstration.Demonstration` the pipeline takes (labels kept)."""
        return Demonstration(t=self.t, keypoints=self.keypoints, labels=self.labels, source=source)


def record_demonstration(
    env_or_params: SimEnv | CableSceneParams | RakeSceneParams,
    *,
    seed: int = 0,
    camera: CameraSettings | None = None,
    hand: HandGains | None = None,
    on_frame: Callable[[Observation], None] | None = None,
) -> SimDemonstration:
    """Play the task's scripted demonstration in simulation and observe it with the camera.

    Parameters
    ----------
    env_or_params : an environment (reset first, left at the demonstration's end) or the
        parameters of a scene to build one for
    seed : seeds the hand's tremor, the keypoint noise and the missing keypoints
    camera, hand : observation and hand settings (default: :class:`CameraSettings`,
        :class:`~.robot.HandGains`)
    on_frame : called at every camera frame with its observation, while the environment is in
        that state (e.g. to render it)
    """
    camera, hand = camera or CameraSettings(), hand or HandGains()
    env = _as_env(env_or_params)
    rng = np.random.default_rng(seed)
    strokes = cable_strokes(env.params) if isinstance(env, CableEnv) else rake_strokes(env.params)
    env.reset()
    poses, labels, times = _play(env, strokes, _tremor(rng, strokes, camera.tremor), hand, camera, on_frame)
    keypoints = transform_points(poses[:, None], env.keypoints_in_object)
    if camera.view is not None:
        missing = rng.random(keypoints.shape[:2]) < camera.missing_probability
        return _seen_through(camera, keypoints, missing, poses, labels, times, rng)
    keypoints = keypoints + rng.normal(0.0, camera.keypoint_noise, keypoints.shape)
    complete = ~np.any(rng.random(keypoints.shape[:2]) < camera.missing_probability, axis=1)
    return SimDemonstration(
        t=times[complete],
        keypoints=keypoints[complete],
        labels=labels[complete],
        T_object_in_base=poses[complete],
        n_dropped=int(np.count_nonzero(~complete)),
    )


def workspace_view(T_object_in_base: np.ndarray) -> PinholeCamera:
    """A RealSense-like colour camera (640 x 480, 615 px focal length) 0.55 m behind and 0.6 m
    above the middle of the object's path, looking at it, as a wrist camera held still.

    Parameters
    ----------
    T_object_in_base : (N, 4, 4) object poses in the base frame [m]
    """
    centre = T_object_in_base[:, :3, 3].mean(axis=0)
    pose = camera_looking_at(centre + np.array([0.0, -0.55, 0.6]), centre)
    return PinholeCamera(615.0, 615.0, 319.5, 239.5, 640, 480, pose)


def _seen_through(camera: CameraSettings, keypoints: np.ndarray, missing: np.ndarray,
                  poses: np.ndarray, labels: np.ndarray, times: np.ndarray,
                  rng: np.random.Generator) -> SimDemonstration:  # fmt: skip
    """Keypoints (N, K, 3) base [m] through the pinhole ``camera.view``, lifted back to 3-D."""
    view = camera.view if isinstance(camera.view, PinholeCamera) else camera.view(poses)
    in_camera = transform_points(invert_pose(view.T_camera_in_base), keypoints)
    pixels, depth = view.project(in_camera)
    pixels = pixels + rng.normal(0.0, camera.pixel_noise, pixels.shape)
    depth = depth + rng.normal(0.0, 1.0, depth.shape) * camera.depth_noise * depth**2
    pixels[missing] = np.nan
    image = ImageKeypoints(times, pixels, depth, labels=labels, source="simulated camera")
    lifted = lift_keypoints(image, view)
    kept = lifted.kept
    return SimDemonstration(
        t=times[kept],
        keypoints=lifted.demo.keypoints,
        labels=labels[kept],
        T_object_in_base=poses[kept],
        n_dropped=lifted.n_dropped,
        image=image,
        view=view,
    )


def write_demo_csv(path: str | os.PathLike, demo: SimDemonstration) -> Path:
    """Write ``demo`` as a demonstration CSV (``t,label,kp0_x,kp0_y,kp0_z[,kp1_x,...]``).

    As the real data: one row per complete frame (no NaN), t to 0.1 ms, coordinates to 1 um.
    Written to a temporary file, then renamed.
    """
    path = Path(path)
    demo.to_demonstration().to_csv(path)
    return path


# --- playing strokes -------------------------------------------------------------------------


def _as_env(env_or_params) -> SimEnv:
    if isinstance(env_or_params, SimEnv):
        return env_or_params
    task = "cable" if isinstance(env_or_params, CableSceneParams) else "rake"
    return make_env(task, env_or_params)


def _tremor(rng: np.random.Generator, strokes: Sequence[Stroke], sigma: float) -> CubicSpline:
    """Smooth (3,) [m] hand tremor over the whole demonstration, knots at 4 Hz."""
    total = sum(stroke.duration for stroke in strokes)
    knots = np.arange(0.0, total + 0.5, 0.25)
    return CubicSpline(knots, rng.normal(0.0, sigma, (len(knots), 3)))


def _play(
    env: SimEnv,
    strokes: Sequence[Stroke],
    tremor: CubicSpline,
    hand: HandGains,
    camera: CameraSettings,
    on_frame: Callable[[Observation], None] | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Step the hand through the strokes; true object poses, labels and times per frame."""
    every = round(1.0 / (camera.rate_hz * TIMESTEP))
    poses, labels, times = [], [], []
    for stroke in strokes:
        if stroke.hooked is not None and isinstance(env, CableEnv):
            env.set_hooked(stroke.hooked)
        n_steps = round(stroke.duration / TIMESTEP)
        for i in range(n_steps):
            target = stroke.pose((i + 1) / n_steps).copy()
            target[:3, 3] += tremor(env.t)
            obs = env.step_hand(target, hand)
            step = round(obs.t / TIMESTEP)  # of the state observed
            if step > 0 and step % every == 0:
                poses.append(obs.T_object_in_base)
                labels.append(obs.truth.mode_index)
                times.append(obs.t)
                if on_frame is not None:
                    on_frame(obs)
    return np.array(poses), np.array(labels), np.array(times)


def _wander(s: float, amplitude: tuple[float, float, float]) -> np.ndarray:
    """(3,) free-space excursion at progress s: three incommensurate sines, 0 at both ends."""
    return np.asarray(amplitude) * np.sin(np.pi * s * np.array([2.0, 3.0, 5.0]))


def _smooth(s: float) -> float:
    """Minimum-jerk progress 0 -> 1."""
    return s**3 * (10 - 15 * s + 6 * s**2)


# --- cable -----------------------------------------------------------------------------------


def cable_strokes(params: CableSceneParams) -> list[Stroke]:
    """The cable demonstration's strokes (module docstring); object = plug, tool down."""
    p0, p1 = np.asarray(params.pivot0), np.asarray(params.pivot1)
    e1 = (p1 - p0) / np.linalg.norm(p1 - p0)  # horizontal, from pivot 0 to pivot 1
    e2 = np.cross([0.0, 0.0, 1.0], e1)

    def on_sphere(center, radius, azimuth, elevation) -> np.ndarray:
        direction = np.cos(elevation) * (np.cos(azimuth) * e1 + np.sin(azimuth) * e2)
        point = center + radius * (direction + [0.0, 0.0, np.sin(elevation)])
        return pose_from_rotation_translation(TOOL_DOWN, point)

    el0 = np.arctan(0.6)  # the home pose's elevation (see scenes.cable_home_tcp)
    r_start, r0, r1 = 0.6 * params.radius0, params.radius0 + CABLE_PULL, params.radius1 + CABLE_PULL

    def wander(s):
        T = on_sphere(p0, r_start, 0.0, el0)
        T[:3, 3] += _wander(s, (0.06, 0.05, 0.04))
        return T

    return [
        Stroke(4.0, wander),
        Stroke(1.2, lambda s: on_sphere(p0, r_start + (r0 - r_start) * _smooth(s), 0.0, el0)),
        Stroke(
            9.0,
            lambda s: on_sphere(p0, r0, 0.5 * np.sin(4 * np.pi * s), el0 + 0.3 * np.sin(6 * np.pi * s)),
        ),
        Stroke(2.0, lambda s: on_sphere(p0, r0, 0.0, el0 * (1 - _smooth(s)))),
        Stroke(
            9.0,
            lambda s: on_sphere(p1, r1, 0.6 * np.sin(4 * np.pi * s), 0.3 - 0.3 * np.cos(6 * np.pi * s)),
            hooked=True,
        ),
    ]


# --- rake ------------------------------------------------------------------------------------


def rake_strokes(params: RakeSceneParams) -> list[Stroke]:
    """The rake demonstration's strokes (module docstring); poses in the table frame."""
    T_table = params.T_table_in_base
    rest = params.edge_radius - PRESS_DEPTH  # edge axis height target: pressed into the table
    y_start, y_near = -0.1, params.border_offset - 0.04
    y_border = params.border_offset - params.edge_radius + PRESS_DEPTH

    def on_table(x, y, z, yaw=0.0, roll=0.0, tilt=0.0) -> np.ndarray:
        """Pose in the table frame: turned by yaw about z, rolled about the edge, tilted."""
        R = Rotation.from_euler("ZXY", [yaw, roll, tilt]).as_matrix()
        return T_table @ pose_from_rotation_translation(R, [x, y, z])

    def free(s, scale, height):
        """Free motion about a point ``height`` above the table, ``scale`` times the full one."""
        x, y, z = scale * _wander(s, (0.06, 0.04, 0.03))
        return on_table(x, y_start + y, height + z, *(scale * _wander(s, (0.25, 0.2, 0.15))))

    def rake_along(s):
        y = y_start + (y_near - y_start) * (0.5 - 0.5 * np.cos(3 * np.pi * s))
        return on_table(
            0.06 * np.sin(4 * np.pi * s),
            y,
            rest,
            yaw=0.25 * np.sin(3 * np.pi * s),
            roll=0.15 * np.sin(5 * np.pi * s),
        )

    return [
        Stroke(5.0, lambda s: free(s, 1.0, RAKE_START_HEIGHT - (RAKE_START_HEIGHT - 0.06) * _smooth(s))),
        Stroke(1.5, lambda s: free(s, 1.0 - _smooth(s), 0.06 + (rest - 0.06) * _smooth(s))),
        Stroke(9.0, rake_along),
        Stroke(1.5, lambda s: on_table(0.0, y_near + (y_border - y_near) * _smooth(s), rest)),
        Stroke(7.0, lambda s: on_table(0.0, y_border, rest, roll=0.35 * np.sin(4 * np.pi * s))),
    ]
