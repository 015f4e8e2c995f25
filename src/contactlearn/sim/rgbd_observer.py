"""The demonstration seen by a rendered RGB-D camera, through a keypoint detector the robot
trained itself (the paper's vision front end, in simulation).

1. The scene gets its look for ``seed`` (:class:`~.appearance.Appearance`: lights, floor,
   sky, a coloured marker on each keypoint, the demonstrator's hand).
2. **Collection**: with the object held still at its start pose, the robot's wrist camera is
   carried through views around it (directions, distances 0.5-1 m, aim points and rolls drawn
   by ``seed``); each view is rendered in colour and depth (with depth noise), and its TCP pose
   is what ``/tf`` would say. In the simulator the camera's carrier is kinematic: the scene's
   robot is the one holding the object.
3. **Marking**: one view is "marked" by hand (the nearest that shows every keypoint): the true
   pixels of the keypoints plus 1 px noise.
4. **Labels** (:func:`contactlearn.vision.labels.label_views`), **training**
   (:func:`contactlearn.vision.train.train_detector`).
5. **The demonstration**, rendered at 25 Hz by the wrist camera held still where it sees the
   whole task (:func:`~.demonstrator.workspace_view`), the hand holding the object; the
   detector finds the keypoints in every frame (low confidence: missed), their depth is read
   from the depth images, and ``lift`` turns them into the 3-D demonstration.

Its metrics: the pixel error of the detections on the demonstration's frames (which the
detector never saw) against the renderer's truth, the lifted 3-D error, the frames dropped and
the training time.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..camera import PinholeCamera, camera_looking_at, depth_at
from ..demonstration import ImageKeypoints
from ..geometry import invert_pose, pose_from_rotation_translation, transform_points
from ..keypoints import lift_keypoints
from .appearance import Appearance, hand_pose
from .calibration import calibrated_camera
from .demonstrator import SimDemonstration, record_demonstration, workspace_view
from .observe import Observed, Observer
from .render import RGBDRenderer
from .robot import SimEnv
from .wrist_camera import streaming, wrist_camera


@dataclass(frozen=True)
class RGBDSettings:
    """The simulated camera and the vision front end's settings.

    Attributes
    ----------
    width, height : [px] the images: the wrist camera (:data:`~.wrist_camera.WRIST_CAMERA`)
        streaming at 320 x 240
    views : training views the robot collects
    distance : [m] range of the camera's distance to the object in the collected views
    depth_noise : [m] standard deviation of the depth at 1 m, growing with its square; depth
        is then rounded to 1 mm (a 16-bit depth image)
    colour_noise : standard deviation of the sensor noise per colour channel [0..255 levels]
    mark_noise : [px] standard deviation of the marked pixels per axis
    marker_radius : [m] of the keypoint markers
    depth_radius : [px] a detection's depth is the median of a ``2 r + 1`` square window: 1,
        so that the window stays on the marker (4-7 px in radius at 0.5-1 m) even 1-2 px off
    surface_tolerance : [m] only the window's depths within this of the detection's own
        pixel count (the marker's surface, not the handle or hand beside it): 1 cm, well
        above a marker's own relief in the window (< 1 mm) and the spread of the depth noise
        (< 5 mm at 1 m), below the marker's radius
    depth_spread : [m] a lone keypoint (an object with fewer than 3, which no rigid fit checks)
        whose depth window spans more than this gets no depth: the marker partly behind a
        finger, whose own pixel may be on the finger (8 cm in front); 1 cm, as above. Three or
        more keypoints keep it: a wrong depth fails the rigid fit (3 mm), and the window on a
        marker at the rake head's edge spans the table behind on most frames
    max_speed : [m/s] a detection farther off its keypoint's path than an object moves at this
        speed in 0.25 s gets no depth (:func:`~contactlearn.vision.labels.off_track`)
    train : the detector's training settings (``contactlearn.vision.train.TrainSettings``;
        None: its defaults)
    calibrate : calibrate the wrist camera first (:func:`~.calibration.calibrated_camera`, at
        the sensor's full 640 x 480, then streaming ``width`` x ``height``) and label and lift
        with the calibrated camera (the true one renders); off: the true one
    """

    width: int = 320
    height: int = 240
    views: int = 240
    distance: tuple[float, float] = (0.5, 1.0)
    depth_noise: float = 0.002
    colour_noise: float = 2.0
    mark_noise: float = 1.0
    marker_radius: float = 0.012
    depth_radius: int = 1
    surface_tolerance: float = 0.01
    depth_spread: float = 0.01
    max_speed: float = 2.0
    train: Any = None
    calibrate: bool = False
    on_progress: Callable[[str], None] | None = field(default=None, compare=False)

    def camera(self) -> PinholeCamera:
        """The wrist camera streaming at ``width`` x ``height``, with its hand-eye."""
        return wrist_camera(self.width, self.height)


def rgbd_observer(settings: RGBDSettings | None = None) -> Observer:
    """The observer of the module docstring, with ``settings``."""
    settings = settings or RGBDSettings()

    def observe(env: SimEnv, seed: int) -> Observed:
        return _observe(env, seed, settings)

    return observe


@dataclass(frozen=True)
class _Frames:
    """Rendered frames with their truth."""

    rgb: NDArray[np.uint8]
    depth: NDArray[np.float32]  # with noise
    clean_depth: NDArray[np.float32]
    T_tcp_in_base: NDArray[np.float64]
    T_object_in_base: NDArray[np.float64]


def _observe(env: SimEnv, seed: int, s: RGBDSettings) -> Observed:
    from ..vision.train import TrainSettings, train_detector

    say = s.on_progress or (lambda text: None)
    rng = np.random.default_rng([seed, 11])
    truth_camera = s.camera()
    camera, calibration = truth_camera, None
    if s.calibrate:
        say("calibrating the wrist camera")
        full, calibration = calibrated_camera(env, wrist_camera(), seed=seed)
        camera = streaming(full, s.width, s.height)
    plain = record_demonstration(env, seed=seed)
    T_view = demonstration_view(env, plain.T_object_in_base, plain.t)
    with RGBDRenderer(env, appearance=Appearance.sample(seed, marker_radius=s.marker_radius)) as renderer:
        say(f"collecting {s.views} training views")
        data, marks = collect_training_set(
            env, renderer, truth_camera, s, rng, facing=T_view[:3, 3], known=camera
        )
        say("rendering the demonstration")
        demo = _render_demonstration(env, renderer, truth_camera, T_view, seed, s, rng)
    say(f"training the detector on {data.n_views} views")
    training = train_detector(data, settings=s.train or TrainSettings(seed=seed))
    say(f"detecting the keypoints in {len(demo.t)} frames")
    start = time.perf_counter()
    pixels, confidence = training.detector.detect(demo.frames.rgb)
    detect_seconds = time.perf_counter() - start
    image, lifted = _lift(camera, demo, pixels, s)
    truth, visible = _truth(env, truth_camera, demo.frames, s.marker_radius)
    metrics = _metrics(env, demo, pixels, truth, visible, lifted, training, detect_seconds)
    if calibration is not None:
        metrics["calibration"] = calibration.errors
    kept = lifted.kept
    recording_3d = SimDemonstration(
        t=demo.t[kept],
        keypoints=lifted.demo.keypoints,
        labels=demo.labels[kept],
        T_object_in_base=demo.frames.T_object_in_base[kept],
        n_dropped=lifted.n_dropped,
        image=image,
        view=camera,  # the wrist camera: image.T_tcp_in_base places it
    )
    artefacts = {"training": training, "data": data, "marks": marks, "demo": demo, "pixels": pixels,
                 "confidence": confidence, "truth": truth, "visible": visible, "camera": camera}  # fmt: skip
    return Observed(
        recording_3d,
        "rendered RGB-D camera, keypoints detected by the trained CNN, lifted",
        metrics=metrics,
        save=lambda out: _save(out, artefacts, image),
        figures=lambda out: _figures(out, artefacts),
    )


def collect_training_set(
    env: SimEnv, renderer: RGBDRenderer, camera: PinholeCamera, s: RGBDSettings, rng: np.random.Generator,
    *, facing: ArrayLike = (0.0, -1.0, 0.0), known: PinholeCamera | None = None,
):  # fmt: skip
    """The robot's collection views, one of them marked, labelled: (training set, marks).

    The views look at the object from directions about the one to ``facing``, (3,) base [m]
    (the camera that will watch the demonstration; default: the bench's front, -y).
    ``camera`` is the true one, which renders the views; ``known`` the camera as the robot
    knows it (calibrated), which labels them (default: the true one)."""
    from ..vision.labels import label_views
    from ..vision.recordings import RGBDRecording

    known = known or camera
    views = _collect(env, renderer, camera, s, rng, facing)
    recording = RGBDRecording(np.arange(s.views) * 0.5, views.rgb, views.depth, known,
                              T_tcp_in_base=views.T_tcp_in_base, source="simulated wrist camera")  # fmt: skip
    marks = _mark(env, camera, views, s, rng)
    return label_views(recording, known, marks, marker_radius=s.marker_radius), marks


def _collect(env: SimEnv, renderer: RGBDRenderer, camera: PinholeCamera, s: RGBDSettings, rng,
             facing: ArrayLike) -> _Frames:  # fmt: skip
    """The robot's collection views of the object held still at its start pose."""
    obs = env.reset()
    renderer.set_hand(None)
    centre = transform_points(obs.T_object_in_base, env.keypoints_in_object).mean(axis=0)
    toward = np.asarray(facing, dtype=float) - centre
    base_azimuth = np.arctan2(toward[1], toward[0])
    rgb, depth, clean, tcp = [], [], [], []
    for _ in range(s.views):
        azimuth = base_azimuth + rng.uniform(-1.0, 1.0)
        elevation = rng.uniform(0.45, 1.2)
        distance = rng.uniform(*s.distance)
        direction = [
            np.cos(elevation) * np.cos(azimuth),
            np.cos(elevation) * np.sin(azimuth),
            np.sin(elevation),
        ]
        aim = centre + rng.uniform(-1, 1, 3) * [0.08, 0.08, 0.04]
        T_camera = camera_looking_at(centre + distance * np.array(direction), aim)
        T_camera = T_camera @ pose_from_rotation_translation(_roll(rng.uniform(-0.35, 0.35)), np.zeros(3))
        T_tcp = T_camera @ invert_pose(camera.T_camera_in_tcp)
        frame = renderer.render(camera, T_tcp_in_base=T_tcp)
        rgb.append(_colour_noise(frame.rgb, s.colour_noise, rng))
        depth.append(_depth_noise(frame.depth, s.depth_noise, rng))
        clean.append(frame.depth)
        tcp.append(T_tcp)
    objects = np.broadcast_to(obs.T_object_in_base, (s.views, 4, 4))
    return _Frames(np.stack(rgb), np.stack(depth), np.stack(clean), np.stack(tcp), objects)


def _roll(angle: float) -> NDArray[np.float64]:
    c, si = np.cos(angle), np.sin(angle)
    return np.array([[c, -si, 0.0], [si, c, 0.0], [0.0, 0.0, 1.0]])


def _mark(env: SimEnv, camera: PinholeCamera, views: _Frames, s: RGBDSettings, rng):
    """The nearest view showing every keypoint (as a person picks the one where the object looks
    largest), marked with the true pixels + ``mark_noise``: a pixel's error there is the fewest
    millimetres."""
    from ..vision.labels import Marks

    truth, visible = _truth(env, camera, views, s.marker_radius)
    every = np.flatnonzero(visible.all(axis=1))
    if len(every) == 0:
        every = np.array([int(np.argmax(visible.sum(axis=1)))])
    eyes = (views.T_tcp_in_base[every] @ camera.T_camera_in_tcp)[:, :3, 3]
    centre = transform_points(views.T_object_in_base[0], env.keypoints_in_object).mean(axis=0)
    frame = int(every[np.argmin(np.linalg.norm(eyes - centre, axis=1))])
    pixels = truth[frame] + rng.normal(0.0, s.mark_noise, truth[frame].shape)
    names = tuple(f"kp{i}" for i in range(len(env.keypoints_in_object)))
    return Marks(names, {frame: pixels})


def _truth(env: SimEnv, camera: PinholeCamera, frames: _Frames, radius: float):
    """True pixels (N, K, 2) of the keypoints and whether each is seen: on the image, and the
    clean depth about it (the median of 3 x 3 pixels, so a cable's thin strand in front does not
    hide a marker) within half a marker radius of the marker's front."""
    poses = frames.T_tcp_in_base @ camera.T_camera_in_tcp
    points = transform_points(frames.T_object_in_base[:, None], env.keypoints_in_object[None])
    in_camera = transform_points(invert_pose(poses)[:, None], points)
    pixels, z = camera.project(in_camera)
    front = z - radius * in_camera[..., 2] / np.linalg.norm(in_camera, axis=-1)
    inside = camera.inside(pixels)
    seen = depth_at(frames.clean_depth, np.where(inside[..., None], pixels, np.nan), radius=1)
    with np.errstate(invalid="ignore"):
        visible = inside & (np.abs(seen - front) < 0.5 * radius)
    return pixels, visible


@dataclass(frozen=True)
class _Demonstration:
    """Every frame of the rendered demonstration: times, true labels, frames."""

    t: NDArray[np.float64]
    labels: NDArray[np.int64]
    frames: _Frames


def _render_demonstration(
    env: SimEnv, renderer: RGBDRenderer, camera: PinholeCamera, T_camera_in_base: NDArray, seed: int,
    s: RGBDSettings, rng: np.random.Generator,
) -> _Demonstration:  # fmt: skip
    """The scripted demonstration (as ``record_demonstration`` plays it for ``seed``), rendered
    at each frame by the wrist camera held still at ``T_camera_in_base`` (4, 4) [m]."""
    T_tcp = T_camera_in_base @ invert_pose(camera.T_camera_in_tcp)
    rgb, depth, clean, objects, times, labels = [], [], [], [], [], []

    def capture(obs: Any) -> None:
        renderer.set_hand(hand_pose(env.params, obs.T_object_in_base, obs.t))
        frame = renderer.render(camera, T_tcp_in_base=T_tcp)
        rgb.append(_colour_noise(frame.rgb, s.colour_noise, rng))
        depth.append(_depth_noise(frame.depth, s.depth_noise, rng))
        clean.append(frame.depth)
        objects.append(obs.T_object_in_base)
        times.append(obs.t)
        labels.append(obs.truth.mode_index)

    record_demonstration(env, seed=seed, on_frame=capture)
    renderer.set_hand(None)
    n = len(rgb)
    frames = _Frames(np.stack(rgb), np.stack(depth), np.stack(clean), np.broadcast_to(T_tcp, (n, 4, 4)),
                     np.stack(objects))  # fmt: skip
    return _Demonstration(np.asarray(times), np.asarray(labels), frames)


def demonstration_view(env: SimEnv, T_object_in_base: NDArray[np.float64], t: NDArray[np.float64]):
    """(4, 4) base [m] the wrist camera's pose while it watches the demonstration, held still.

    It is as far from the middle of the object's path, and as high, as
    :func:`~.demonstrator.workspace_view` (0.81 m, 47.5 deg up), but turned 45 deg about the
    vertical from the bench's front (-y), away from the side the demonstrator's forearm
    reaches in from: seen from the front, the rake's handle points at the camera and the hand
    at its end hides the handle, and the handle the head's middle.

    Parameters
    ----------
    env : the scene
    T_object_in_base : (N, 4, 4) the object's poses during the demonstration [m]
    t : (N,) [s] their times
    """
    forearm = [-hand_pose(env.params, T, time)[0, 0] for T, time in zip(T_object_in_base, t, strict=True)]
    azimuth = -np.pi / 2 - np.pi / 4 * np.sign(np.mean(forearm))
    front = workspace_view(T_object_in_base).T_camera_in_base
    centre = T_object_in_base[:, :3, 3].mean(axis=0)
    offset = front[:3, 3] - centre
    reach = np.hypot(offset[0], offset[1])
    eye = centre + [reach * np.cos(azimuth), reach * np.sin(azimuth), offset[2]]
    return camera_looking_at(eye, centre)


def _lift(camera: PinholeCamera, demo: _Demonstration, pixels: NDArray, s: RGBDSettings):
    """Detections + depth images -> what ``lift`` reads, and the lifted keypoints."""
    from ..vision.labels import detected_depth, off_track

    lone = pixels.shape[1] < 3
    depth = detected_depth(camera, pixels, demo.frames.depth, marker_radius=s.marker_radius,
                           depth_radius=s.depth_radius, surface_tolerance=s.surface_tolerance,
                           max_spread=s.depth_spread if lone else None)  # fmt: skip
    T_camera = demo.frames.T_tcp_in_base @ camera.T_camera_in_tcp
    points = transform_points(T_camera[:, None], camera.lift(pixels, depth))
    depth[off_track(demo.t, points, max_speed=s.max_speed)] = np.nan
    image = ImageKeypoints(demo.t, pixels, depth, labels=demo.labels, T_tcp_in_base=demo.frames.T_tcp_in_base,
                           source="rendered demonstration")  # fmt: skip
    return image, lift_keypoints(image, camera)


def _metrics(env, demo, pixels, truth, visible, lifted, training, detect_seconds) -> dict[str, Any]:
    detected = np.all(np.isfinite(pixels), axis=-1)
    error = np.linalg.norm(pixels - truth, axis=-1)[visible & detected]
    kept = lifted.kept
    points = transform_points(demo.frames.T_object_in_base[kept][:, None], env.keypoints_in_object[None])
    error_3d = np.linalg.norm(lifted.demo.keypoints - points, axis=-1)
    n = len(demo.t)
    return {
        "keypoint_error_px_median": float(np.median(error)),
        "keypoint_error_px_p95": float(np.percentile(error, 95)),
        "keypoint_error_mm_median": 1e3 * float(np.median(error_3d)),
        "keypoint_error_mm_p95": 1e3 * float(np.percentile(error_3d, 95)),
        "keypoints_missed_fraction": float(
            np.count_nonzero(visible & ~detected) / max(np.count_nonzero(visible), 1)
        ),
        "keypoints_hidden_fraction": float(np.count_nonzero(~visible) / visible.size),
        "false_detections": int(np.count_nonzero(~visible & detected)),
        "frames_dropped_fraction": float(lifted.n_dropped / n),
        "train_seconds": round(training.seconds, 1),
        "detection_frames_per_s": round(n / detect_seconds, 1),
        "training_views": int(training.detector.training.get("views", 0)),
        "held_out_error_px_median": training.detector.metrics.get("held_out_error_px_median"),
    }


def _save(out: Path, artefacts: dict, image: ImageKeypoints) -> list[str]:
    """keypoints.npz and camera.json (for ``contactlearn lift``), the detector, the marks."""
    image.to_npz(out / "keypoints.npz")
    artefacts["camera"].save(out / "camera.json")
    artefacts["training"].detector.save(out / "detector.json")
    artefacts["marks"].save(out / "marks.json")
    return ["keypoints.npz", "camera.json", "detector.json", "detector.pt", "marks.json"]


def _figures(out: Path, artefacts: dict) -> list[tuple[str, str]]:
    from .. import plots

    demo, training = artefacts["demo"], artefacts["training"]
    shown = np.linspace(0, len(demo.t) - 1, 8).astype(int)
    return [
        ("Labels projected into training views from the one marked view (filled: visible, x: hidden)",
         plots.plot_labels(out / "labels.png", artefacts["data"],
                           marked=sorted(artefacts["marks"].views)).name),
        ("Training loss of the keypoint detector",
         plots.plot_training_loss(out / "training_loss.png", training.loss, training.detector.metrics).name),
        ("Detections on frames of the demonstration the detector never saw (+: detected, o: true)",
         plots.plot_detections(out / "detections.png", demo.frames.rgb[shown], artefacts["pixels"][shown],
                               artefacts["truth"][shown], times=demo.t[shown]).name),
    ]  # fmt: skip


def _colour_noise(rgb: NDArray[np.uint8], sigma: float, rng) -> NDArray[np.uint8]:
    noisy = rgb.astype(np.float32) + rng.normal(0.0, sigma, rgb.shape).astype(np.float32)
    return np.clip(np.rint(noisy), 0, 255).astype(np.uint8)


def _depth_noise(depth: NDArray[np.float32], sigma_at_1m: float, rng) -> NDArray[np.float32]:
    """Gaussian noise growing with depth squared, then 1 mm steps (a 16-bit depth image)."""
    noisy = depth + rng.normal(0.0, 1.0, depth.shape).astype(np.float32) * sigma_at_1m * depth**2
    return np.where(depth > 0, np.round(noisy * 1000) / 1000, 0.0).astype(np.float32)
