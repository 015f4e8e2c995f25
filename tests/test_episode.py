"""Closed-loop episodes: the metrics against hand-made logs with known answers, the scene's
perturbations and cable hooking against the scene geometry, and short episodes in MuJoCo.
"""

from __future__ import annotations

import numpy as np
import pytest

from contactlearn.geometry import pose_from_rotation_translation, poses_from_positions
from contactlearn.model import Mode, TaskModel
from contactlearn.sim.demo_run import model_frame_in_object
from contactlearn.sim.loop import EpisodeLog
from contactlearn.sim.metrics import (
    episode_metrics,
    model_geometry_errors,
    recovery_time,
    transition_latencies,
)
from contactlearn.sim.perturbations import Perturbation

DT = 0.002


def straight_log(true_mode, mode, *, offsets=None, perturbations=(), end_error=0.0) -> EpisodeLog:
    """An episode along the x axis at 0.1 m/s, the path being that line."""
    n = len(true_mode)
    t = np.arange(n) * DT
    positions = np.column_stack([0.1 * t, np.zeros(n), np.zeros(n)])
    if offsets is not None:
        positions[:, 1] += offsets
    path = np.column_stack([np.linspace(-0.1, 0.1 * t[-1] + 0.1, 5000), np.zeros(5000), np.zeros(5000)])
    return EpisodeLog(
        t=t,
        mode=np.asarray(mode),
        true_mode=np.asarray(true_mode),
        poses=poses_from_positions(positions),
        wrench=np.zeros((n, 6)),
        residuals=np.zeros((n, 3)),
        perturbations=tuple(perturbations),
        path=path,
        end_target=positions[-1] + [end_error, 0.0, 0.0],
    )


def steps(*runs: tuple[int, float]) -> np.ndarray:
    """Mode per control step from (mode, duration [s]) runs."""
    return np.concatenate([np.full(int(round(d / DT)), m) for m, d in runs])


# --- metrics ---------------------------------------------------------------------------------


def test_latency_is_the_delay_until_the_monitor_reports_the_new_true_mode():
    true = steps((0, 1.0), (1, 1.0), (2, 0.5), (1, 1.0))
    mode = steps((0, 1.03), (1, 0.97), (1, 0.5), (1, 1.0))  # 30 ms late, then misses mode 2
    latencies = transition_latencies(np.arange(len(true)) * DT, true, mode)
    assert latencies[0] == pytest.approx(0.030, abs=1e-9)
    assert latencies[1] is None  # never saw mode 2 before it ended
    assert latencies[2] == 0.0  # already reporting mode 1 when the truth came back to it


def test_detection_accuracy_success_and_end_error():
    true = steps((0, 1.0), (1, 1.0), (2, 2.0))
    mode = steps((0, 1.1), (1, 0.9), (2, 2.0))  # 100 ms of 4 s wrong
    metrics = episode_metrics(straight_log(true, mode, end_error=0.01), n_modes=3)
    assert metrics["detection_accuracy"] == pytest.approx(1 - 0.1 / 4.0)
    assert metrics["transition_latency_ms"] == pytest.approx(50.0)  # median of 100 and 0
    assert metrics["final_mode_held_s"] == pytest.approx(2.0 - DT)
    assert metrics["end_error_cm"] == pytest.approx(1.0)
    assert metrics["task_success"]
    assert not episode_metrics(straight_log(true, mode, end_error=0.03), n_modes=3)["task_success"]
    short = steps((0, 1.0), (1, 2.5), (2, 0.5))  # final mode held only 0.5 s
    assert not episode_metrics(straight_log(short, short), n_modes=3)["task_success"]


def test_recovery_waits_for_mode_monitor_and_path_and_fails_when_never_back():
    # Pushed 0.1 m off the path from 1.0 to 1.5 s; back on the path (2 cm) at 1.8 s; the true
    # mode drops to 0 during the push and is back at 1.6 s; the monitor agrees from 1.7 s.
    true = steps((1, 1.0), (0, 0.6), (1, 2.4))
    mode = steps((1, 1.0), (0, 0.7), (1, 2.3))
    t = np.arange(len(true)) * DT
    offsets = np.interp(t, [1.0, 1.2, 1.5, 1.8, 2.0], [0.0, 0.1, 0.1, 0.02, 0.0])
    push = Perturbation("push", start=1.0, duration=0.5, size=0.1)
    log = straight_log(true, mode, offsets=offsets, perturbations=[push])
    assert recovery_time(log, push) == pytest.approx(0.3, abs=2 * DT)
    lost = straight_log(steps((1, 1.0), (0, 3.0)), steps((1, 1.0), (0, 3.0)), perturbations=[push])
    assert recovery_time(lost, push) is None
    metrics = episode_metrics(lost, n_modes=2)
    assert metrics["perturbations"][0]["recovery_s"] is None and not metrics["task_success"]


# --- geometry --------------------------------------------------------------------------------


def radius_mode(index: int, center, radius: float) -> Mode:
    return Mode(
        f"radius_{index}",
        "radius",
        {"center": np.asarray(center), "radius": np.asarray(radius)},
        {},
        np.zeros(2),
        np.stack([np.eye(4)] * 2),
    )


def test_geometry_errors_per_pivot_and_for_a_wrong_type():
    truth = [
        {"type": "free", "params": {}},
        {"type": "radius", "params": {"center": np.array([0.0, 0.0, 0.0]), "radius": 0.28}},
        {"type": "radius", "params": {"center": np.array([0.1, 0.0, 0.0]), "radius": 0.18}},
    ]
    free = Mode("free_space", "free", {}, {}, np.zeros(2), np.stack([np.eye(4)] * 2))
    model = TaskModel(
        (free, radius_mode(1, [0.003, 0.004, 0.0], 0.282), radius_mode(2, [0.1, 0.0, 0.006], 0.18)),
        pose_kind="position",
    )
    errors = model_geometry_errors(model, truth)
    assert errors["pivot_errors_cm"] == pytest.approx([0.5, 0.6])
    assert errors["pivot_error_cm"] == pytest.approx(0.6)
    assert errors["radius_error_cm"] == pytest.approx(0.2)
    two = model_geometry_errors(TaskModel(model.modes[:2], pose_kind="position"), truth)
    assert two["modes_found"] == "2/3" and two["pivot_error_cm"] is None


def test_model_frame_is_placed_on_the_object_by_its_keypoints():
    rng = np.random.default_rng(3)
    keypoints_in_object = rng.normal(0.0, 0.05, (4, 3))
    T_true = pose_from_rotation_translation(_rotation(rng), [0.01, -0.02, 0.03])
    # The fit's reference: the same keypoints in a frame T_true^-1 away, centred.
    reference = (keypoints_in_object - T_true[:3, 3]) @ T_true[:3, :3]
    found = model_frame_in_object(reference, keypoints_in_object, "pose", R_object_home=np.eye(3))
    np.testing.assert_allclose(found, T_true, atol=1e-9)
    R_home = _rotation(rng)
    point = model_frame_in_object(
        np.zeros((1, 3)), np.array([[0.0, 0.0, 0.1]]), "position", R_object_home=R_home
    )
    np.testing.assert_allclose(R_home @ point[:3, :3], np.eye(3), atol=1e-12)  # base axes at home
    np.testing.assert_allclose(point[:3, 3], [0.0, 0.0, 0.1])


def _rotation(rng) -> np.ndarray:
    from scipy.spatial.transform import Rotation

    return Rotation.random(random_state=rng.integers(1 << 30)).as_matrix()


# --- in MuJoCo -------------------------------------------------------------------------------

mujoco = pytest.importorskip("mujoco")

from contactlearn.pipeline import fit_task  # noqa: E402
from contactlearn.sim import (  # noqa: E402
    CableSceneParams,
    HandGains,
    RakeSceneParams,
    make_env,
    record_demonstration,
)
from contactlearn.sim.loop import _Hook, run_episode  # noqa: E402
from contactlearn.sim.perturbations import PerturbationPlan  # noqa: E402
from contactlearn.sim.tasks import TASKS, make_controller  # noqa: E402


class HoldStill:
    """A stand-in controller: commands the start pose, reports the free mode."""

    class follower:  # noqa: N801 - the attribute run_episode reads
        finished = False

    def __init__(self):
        self.pose = None

    def step(self, T_tcp_in_base, wrench_tcp, dt):
        from types import SimpleNamespace

        self.pose = T_tcp_in_base.copy() if self.pose is None else self.pose
        return SimpleNamespace(pose_target=self.pose, estimate=SimpleNamespace(mode_index=0, residuals={}))


def test_a_push_pulls_across_the_cable_with_its_size_times_the_stiffness_after_its_delay():
    env = make_env("cable", CableSceneParams(), seed=1)
    plan = PerturbationPlan("push", mode=0, delay=0.2, duration=0.6, size=0.2)
    log = run_episode(
        env,
        HoldStill(),
        env.T_object_in_tcp,
        path=np.zeros((1, 3)),
        end_target=np.zeros(3),
        n_modes=3,
        plans=[plan],
        max_time=1.2,
    )
    (push,) = log.perturbations
    assert push.start == pytest.approx(0.2, abs=2 * DT) and push.duration == 0.6
    # The robot holds still, so its wrist sensor reads the whole push: 0.2 m x 250 N/m.
    full = (log.t > push.start + 0.2) & (log.t < push.end - 0.2)
    force = log.wrench[full, :3].mean(axis=0)
    assert np.linalg.norm(force) == pytest.approx(50.0, rel=0.02)
    assert abs(force[2]) < 1.0  # horizontal
    radial = log.positions[full].mean(axis=0) - np.asarray(env.params.pivot0)
    assert abs(force @ radial) / np.linalg.norm(radial) < 5.0  # across the cable (< 6 deg)
    after = log.t > push.end + 0.05
    assert np.linalg.norm(log.wrench[after, :3], axis=1).max() < 2.0  # and it ends


def test_the_cable_hooks_onto_pivot_1_only_where_it_runs_over_it():
    params = CableSceneParams()
    p0, p1 = np.asarray(params.pivot0), np.asarray(params.pivot1)
    towards = (p1 - p0) / np.linalg.norm(p1 - p0)
    env = make_env("cable", params, seed=0)
    hook = _Hook(env)
    for elevation, hooks in ((0.3, False), (0.0, True)):
        env.reset()
        direction = np.cos(elevation) * towards + [0.0, 0.0, np.sin(elevation)]
        target = pose_from_rotation_translation(
            np.diag([1.0, -1.0, -1.0]), p0 + (params.radius0 + 0.02) * direction
        )
        for _ in range(600):
            obs = env.step_hand(target, HandGains())
            hook.update()
        assert env.hooked == hooks
        assert obs.truth.mode_index == (2 if hooks else 1)


@pytest.fixture(scope="module")
def cable_setup():
    """A fitted cable model (the pipeline on a simulated demonstration) and its scene."""
    env = make_env("cable", CableSceneParams.sample(5), seed=5)
    settings = TASKS["cable"]
    fit = fit_task(
        [record_demonstration(env, seed=5).to_demonstration()],
        force_threshold=settings.force_threshold,
        window=settings.window,
    )
    T = env.T_object_in_tcp @ model_frame_in_object(
        fit.demos[0].poses.reference,
        env.keypoints_in_object,
        fit.model.pose_kind,
        R_object_home=(env.T_tcp_home @ env.T_object_in_tcp)[:3, :3],
    )
    return env, fit.model, T


@pytest.mark.parametrize(("task", "seed"), [("cable", 5), ("cable", 6), ("rake", 5), ("rake", 6)])
def test_a_model_fitted_to_a_simulated_demo_recovers_the_scene_geometry(task, seed):
    env = make_env(task, (CableSceneParams if task == "cable" else RakeSceneParams).sample(seed), seed=seed)
    model = fit_task(
        [record_demonstration(env, seed=seed).to_demonstration()], modes="auto", constraints="auto"
    ).model
    errors = model_geometry_errors(model, env.true_constraints())
    assert errors["modes_found"] == "3/3"
    if task == "cable":
        assert errors["types"] == ["free", "radius", "radius"]
        assert errors["pivot_error_cm"] <= 1.0  # both pivots
    else:
        assert errors["types"] == ["free", "line_on_plane", "hinge"]
        assert errors["plane_normal_error_deg"] <= 1.0
        assert errors["hinge_axis_error_cm"] <= 1.0


def cable_episode(setup, max_time: float, *, desired_force: bool = True) -> EpisodeLog:
    env, model, T = setup
    controller = make_controller(model, T, TASKS["cable"], desired_force=desired_force)
    path = np.concatenate([m.trajectory_poses[:, :3, 3] for m in model.modes])
    return run_episode(env, controller, T, path=path, end_target=path[-1], n_modes=3, max_time=max_time)


def test_closed_loop_pulls_the_cable_taut_around_pivot_0_and_the_monitor_follows(cable_setup):
    log = cable_episode(cable_setup, 9.0)
    visited = [int(m) for i, m in enumerate(log.true_mode) if i == 0 or m != log.true_mode[i - 1]]
    assert visited[:2] == [0, 1]
    assert log.true_mode[-1] == 1 and np.all(log.true_mode[-500:] == 1)  # stays taut 1 s
    assert np.mean(log.mode[-500:] == 1) > 0.98
    assert episode_metrics(log, n_modes=3)["detection_accuracy"] > 0.9


def test_episode_metrics_are_the_same_for_the_same_seed(cable_setup):
    first = episode_metrics(cable_episode(cable_setup, 3.0), n_modes=3)
    second = episode_metrics(cable_episode(cable_setup, 3.0), n_modes=3)
    assert first == second
