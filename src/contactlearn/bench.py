"""``contactlearn bench``: timings of the offline and online stages on this machine.

Every figure is a median over repeats. The real recordings are used when they are found
(``$CONTACTLEARN_DATA`` or ``../shared/data``); otherwise the synthetic ones.
"""

from __future__ import annotations

import os
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from scipy.spatial.transform import Rotation

from .geometry import pose_from_rotation_translation, poses_from_positions

if TYPE_CHECKING:
    from .model import TaskModel
    from .synthetic import Stream

Result = dict[str, Any]


def median_time(fn: Callable[[], object], *, repeats: int = 5, number: int = 1) -> float:
    """Median wall time [s] of one call of ``fn``, over ``repeats`` batches of ``number`` calls."""
    fn()  # warm-up: caches, lazily built CasADi functions
    samples = []
    for _ in range(repeats):
        start = time.perf_counter()
        for _ in range(number):
            fn()
        samples.append((time.perf_counter() - start) / number)
    return statistics.median(samples)


def data_dir() -> Path | None:
    """The real data folder if present: ``$CONTACTLEARN_DATA`` or ``../shared/data`` of the cwd."""
    for candidate in (os.environ.get("CONTACTLEARN_DATA"), "../shared/data"):
        if candidate and (Path(candidate) / "demos").is_dir():
            return Path(candidate)
    return None


def threading_demo_paths(tmp: Path) -> list[Path]:
    """The two plug_threading demos, or two synthetic 3-mode cable demos written to ``tmp``."""
    data = data_dir()
    if data is not None:
        return [data / "demos" / f"plug_threading_{i}.csv" for i in (1, 2)]
    from .synthetic import cable_demo

    paths = [tmp / f"synthetic_cable_{seed}.csv" for seed in (0, 1)]
    for seed, path in enumerate(paths):
        cable_demo(seed=seed).demo.to_csv(path)
    return paths


def bench_fit(*, repeats: int = 5) -> Result:
    """3-mode fit of two cable-threading demos: in process, and as a whole ``contactlearn fit``,
    segmented by the GMM (``--modes 3``) and on the files' labels (``--use-labels``)."""
    from .demonstration import load_demo
    from .pipeline import fit_task

    with tempfile.TemporaryDirectory() as tmp:
        paths = threading_demo_paths(Path(tmp))
        demos = [load_demo(p) for p in paths]
        in_process = median_time(lambda: fit_task(demos, modes=3), repeats=repeats)
        command = [sys.executable, "-m", "contactlearn", "fit", *map(str, paths),
                   "-o", str(Path(tmp) / "model.json")]  # fmt: skip

        def whole(*options: str) -> float:
            run = [*command, *options]
            return median_time(lambda: subprocess.run(run, check=True, capture_output=True),
                               repeats=repeats)  # fmt: skip

        segmented, labelled = whole("--modes", "3"), whole("--use-labels")
    return {
        "fit_3_modes_2_demos_in_process_s": in_process,
        "fit_3_modes_2_demos_whole_process_s": segmented,
        "fit_3_modes_2_demos_on_labels_whole_process_s": labelled,
        "data": "real" if data_dir() else "synthetic",
    }


# Fit time against frames: synthetic frames with known geometry and 1 mm noise.

SIZES = (100, 300, 1_000, 3_000, 10_000, 30_000, 100_000)


def sphere_frames(n: int, seed: int = 0) -> np.ndarray:
    """Positions on a +-0.5 rad patch of a 0.29 m sphere, 1 mm noise, as (n, 4, 4) poses."""
    rng = np.random.default_rng(seed)
    s = np.linspace(0, 1, n)
    az, el = -np.pi / 2 + 0.5 * np.sin(2 * np.pi * s), 0.6 + 0.25 * np.sin(4 * np.pi * s + 0.3)
    d = np.column_stack([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)])
    return poses_from_positions([-0.31, -0.36, -0.04] + 0.29 * d + rng.normal(0, 1e-3, (n, 3)))


def rake_frames(n: int, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """A rake edge (object x axis) sliding and tilting on a tilted plane; poses and keypoints."""
    rng = np.random.default_rng(seed)
    s = np.linspace(0, 1, n)
    normal = np.array([0.05, -0.03, 1.0]) / np.linalg.norm([0.05, -0.03, 1.0])
    frame = Rotation.align_vectors([normal], [[0, 0, 1]])[0]
    local = Rotation.from_euler("ZX", np.column_stack([0.4 * np.sin(2 * np.pi * s),
                                                      0.5 + 0.25 * np.sin(3 * np.pi * s)]))  # fmt: skip
    R = (frame * local).as_matrix()
    slide = np.column_stack([0.08 * np.sin(2 * np.pi * s), 0.15 * s, np.zeros(n)])
    p = 0.02 * normal + frame.apply(slide) + rng.normal(0, 1e-3, (n, 3))
    keypoints = np.array([[-0.04, 0, 0], [0.04, 0, 0], [0, 0.2, 0.05]])
    return pose_from_rotation_translation(R, p), keypoints


def _time(kind: str, poses: np.ndarray, repeats: int, **kwargs) -> float:
    """Median wall time [s] of ``fit_constraint(kind, poses, **kwargs)`` after one warm-up."""
    from .constraints.fit import fit_constraint

    return median_time(lambda: fit_constraint(kind, poses, **kwargs), repeats=repeats)


def fit_curve(sizes=SIZES) -> dict[str, dict[int, float]]:
    """Median fit time [s] per number of frames, for ``radius`` and ``line_on_plane``."""
    curve: dict[str, dict[int, float]] = {"radius": {}, "line_on_plane": {}}
    for n in sizes:
        repeats = 5 if n <= 10_000 else 1
        curve["radius"][n] = _time("radius", sphere_frames(n), repeats)
        poses, keypoints = rake_frames(n)
        curve["line_on_plane"][n] = _time("line_on_plane", poses, repeats, keypoints=keypoints)
    return curve


def threading_fit_time() -> dict[str, float] | None:
    """Fit-only time [s] of the 3-mode cable model from plug_threading_1+2 (stored labels)."""
    from .demonstration import load_demo
    from .keypoints import poses_from_keypoints

    data = data_dir()
    if data is None:
        return None
    paths = [data / "demos" / f"plug_threading_{k}.csv" for k in (1, 2)]
    modes = [[], [], []]
    for path in paths:
        demo = load_demo(path)
        recovered = poses_from_keypoints(demo.keypoints)
        labels = demo.labels[recovered.kept]
        for k in range(3):
            modes[k].append(recovered.poses[labels == k])
    from .constraints.fit import fit_constraint

    out = {}
    start = time.perf_counter()
    for k, kind in enumerate(["free", "radius", "radius"]):
        groups = np.concatenate([np.full(len(m), i) for i, m in enumerate(modes[k])])
        t0 = time.perf_counter()
        fit_constraint(kind, np.concatenate(modes[k]), groups=groups)
        out[f"mode_{k}_{kind}_s"] = time.perf_counter() - t0
    out["total_first_call_s"] = time.perf_counter() - start
    return out


# --- online: monitor, controller, offline residuals ------------------------------------------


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
    from .monitor import ContactMonitor

    monitor = ContactMonitor(model, jacobian=jacobian)
    pairs = list(zip(stream.poses, stream.wrenches, strict=True))
    return _median_us(monitor.update, pairs)


def bench_batch(model: TaskModel, stream: Stream, *, size: int = 200_000) -> float:
    """Samples per second of ``residuals_batch`` over ``size`` samples (median of 3)."""
    from .monitor import ContactMonitor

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
    from .control import ConstraintAwareController
    from .geometry import invert_pose, pose_from_rotation_translation, wrench_object_to_tcp
    from .synthetic import RATE

    T_object_in_tcp = pose_from_rotation_translation(np.eye(3), [0.0, 0.0, 0.1])
    T_tcp = stream.poses @ invert_pose(T_object_in_tcp)
    wrench_tcp = wrench_object_to_tcp(stream.wrenches, T_tcp, T_object_in_tcp)
    controller = ConstraintAwareController(model, T_object_in_tcp)
    steps = [(T, w, 1.0 / RATE) for T, w in zip(T_tcp, wrench_tcp, strict=True)]
    return _median_us(controller.step, steps)


def bench_online() -> dict[str, float]:
    """Medians on this machine: update [us] per model, controller step [us], batch [samples/s].

    Targets (issue 3): update <= 20 us (3-mode cable model) and <= 30 us (3-mode rake model), a
    controller step <= 100 us, offline residuals >= 200k samples/s.
    """
    from .synthetic import cable_model, cable_stream, rake_model, rake_stream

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


# --- replay of the shared recording ---------------------------------------------------------

BAG = "bags/cable_threading_online.bag"
RESIDUAL_SAMPLES = 200_000  # the recording tiled to this many samples for the throughput


def bench_replay(*, repeats: int = 5) -> dict[str, float | int | str]:
    """Median times over ``repeats`` runs on the shared cable bag (1774 wrench messages).

    Returns
    -------
    dict
        ``read_s`` (bag to aligned arrays), ``replay_s`` and ``replay_us_per_sample`` (monitor
        ``update`` per message, object pose and wrench transform included),
        ``residuals_samples_per_s`` (``ContactMonitor.residuals_batch`` over the recording tiled
        to 200k samples), ``n_samples``; or ``skipped`` with the reason.
    """
    from .bags import load_object_to_tcp, read_wrench_recording, replay_recording
    from .geometry import wrench_tcp_to_object
    from .monitor import ContactMonitor
    from .synthetic import cable_model

    data = data_dir()
    if data is None or not (data / BAG).exists():
        return {"skipped": f"shared data absent ({BAG})"}
    bag = data / BAG
    T_object_in_tcp = load_object_to_tcp(f"{data / 'object_to_tcp.json'}:cable")
    model = cable_model()  # free, the measured back pivot, a front pivot: speed is geometry-blind
    recording = read_wrench_recording(bag)
    read_s = median_time(lambda: read_wrench_recording(bag), repeats=repeats)
    replay_s = median_time(lambda: replay_recording(recording, model, T_object_in_tcp), repeats=repeats)

    tiles = -(-RESIDUAL_SAMPLES // len(recording))
    T_tcp = np.tile(recording.T_tcp_in_base, (tiles, 1, 1))[:RESIDUAL_SAMPLES]
    wrench_tcp = np.tile(recording.wrench_tcp, (tiles, 1))[:RESIDUAL_SAMPLES]
    poses = T_tcp @ T_object_in_tcp
    wrenches = wrench_tcp_to_object(wrench_tcp, T_tcp, T_object_in_tcp)
    monitor = ContactMonitor(model)
    residual_s = median_time(lambda: monitor.residuals_batch(poses, wrenches), repeats=repeats)
    return {
        "n_samples": len(recording),
        "read_s": read_s,
        "replay_s": replay_s,
        "replay_us_per_sample": replay_s / len(recording) * 1e6,
        "residuals_samples_per_s": RESIDUAL_SAMPLES / residual_s,
    }


# --- simulation ------------------------------------------------------------------------------

SIM_TASKS = ("cable", "rake")
ROBOT_STEPS = 2000  # 4 s of simulated time


def _robot_steps(task: str) -> Callable[[], None]:
    """A run of ``ROBOT_STEPS`` steps of the robot holding its start pose (observation included)."""
    from .sim import make_env

    env = make_env(task)

    def run() -> None:
        env.reset()
        target = env.T_tcp_home
        for _ in range(ROBOT_STEPS):
            env.step(target)

    return run


def bench_sim(*, repeats: int = 3) -> dict[str, float | str]:
    """Median times over ``repeats`` runs, per task.

    Returns
    -------
    dict
        ``<task>_steps_per_s`` (robot ``step`` with its observation: wrench, poses, ground
        truth), ``<task>_realtime_factor`` (simulated / wall time), ``<task>_demo_s`` (wall
        time of ``record_demonstration``) and ``<task>_demo_sim_s`` (its simulated length);
        or ``skipped`` with the reason.
    """
    try:
        import mujoco  # noqa: F401
    except ImportError:
        return {"skipped": "mujoco not installed (the [sim] extra)"}
    from .sim import TIMESTEP, make_env, record_demonstration

    result: dict[str, float | str] = {}
    for task in SIM_TASKS:
        step_s = median_time(_robot_steps(task), repeats=repeats)
        demo_s = median_time(lambda task=task: record_demonstration(make_env(task)), repeats=repeats)
        demo = record_demonstration(make_env(task))
        result[f"{task}_steps_per_s"] = ROBOT_STEPS / step_s
        result[f"{task}_realtime_factor"] = ROBOT_STEPS * TIMESTEP / step_s
        result[f"{task}_demo_s"] = demo_s
        result[f"{task}_demo_sim_s"] = float(demo.t[-1])
    return result


def bench_lift(*, repeats: int = 5) -> dict[str, float]:
    """Lifting the synthetic rake's views (450 frames, 4 keypoints) to 3-D: frames per second
    with a depth per keypoint, and with 640 x 480 depth images read in 5 x 5 windows."""
    from .camera import PinholeCamera, camera_looking_at
    from .demonstration import ImageKeypoints
    from .keypoints import lift_keypoints
    from .synthetic import image_keypoints, rake_demo

    pose = camera_looking_at([-0.2, -0.95, 0.75], [-0.2, -0.45, 0.02])
    camera = PinholeCamera(615.0, 612.0, 321.5, 238.0, 640, 480, pose)
    view = image_keypoints(rake_demo(seed=0).demo, camera, pixel_noise=0.3, depth_noise=0.001)
    images = np.full((10, 480, 640), 0.8)
    imaged = ImageKeypoints(view.t[:10], view.pixels[:10], None, images, source="bench")
    per_keypoint = median_time(lambda: lift_keypoints(view, camera), repeats=repeats)
    from_images = median_time(lambda: lift_keypoints(imaged, camera), repeats=repeats)
    return {"depth_per_keypoint_frames_per_s": view.n_frames / per_keypoint,
            "depth_images_frames_per_s": 10 / from_images}  # fmt: skip


def bench_detection(*, threads: int, frames: int = 96, repeats: int = 3, keypoints: int = 4) -> float:
    """Median frames/s of the default keypoint detector's net (untrained: the same arithmetic)
    on 320 x 240 frames, batches of 16, on ``threads`` CPU threads."""
    from .vision.detector import KeypointDetector, build_net, import_torch

    torch = import_torch("the detection benchmark")
    torch.set_num_threads(threads)
    torch.manual_seed(0)
    detector = KeypointDetector(build_net(keypoints), tuple(f"kp{i}" for i in range(keypoints)), (320, 240))
    images = np.random.default_rng(0).integers(0, 256, (frames, 240, 320, 3), dtype=np.uint8)
    return frames / median_time(lambda: detector.detect(images, batch_size=16), repeats=repeats)


def bench_vision() -> dict[str, float | str]:
    """Keypoint detection at 320 x 240 on 1 and 2 threads (the ``[vision]`` extra); training
    and the whole ``demo --camera rgbd`` take minutes: ``benchmarks/bench_vision.py``."""
    from .errors import ContactLearnError
    from .vision.detector import import_torch

    try:
        torch = import_torch("the detection benchmark")
    except ContactLearnError:
        return {"skipped": "PyTorch absent (the [vision] extra)"}
    threads = torch.get_num_threads()
    try:
        return {f"detect_frames_per_s_{n}_threads": bench_detection(threads=n) for n in (1, 2)}
    finally:
        torch.set_num_threads(threads)


def run_all(*, on_section: Callable[[str], None] | None = None) -> Result:
    """Every benchmark, by section (a section that cannot run says why).

    ``on_section`` is called with each section's name before it runs (progress).
    """
    sections: dict[str, Callable[[], Any]] = {
        "fit": bench_fit,
        "fit_time_vs_frames_s": fit_curve,
        "fit_only_plug_threading_3_modes": lambda: threading_fit_time() or {"skipped": "shared data absent"},
        "lift": bench_lift,
        "online": bench_online,
        "replay": bench_replay,
        "sim": bench_sim,
        "vision": bench_vision,
    }
    results = {}
    for name, run in sections.items():
        if on_section is not None:
            on_section(name)
        results[name] = run()
    return results


def format_results(results: Result, indent: str = "") -> str:
    lines = []
    for key, value in results.items():
        if isinstance(value, dict):
            lines.append(f"{indent}{key}:")
            lines.append(format_results(value, indent + "  "))
        elif isinstance(value, float):
            lines.append(f"{indent}{key}: {value:.6g}")
        else:
            lines.append(f"{indent}{key}: {value}")
    return "\n".join(lines)
