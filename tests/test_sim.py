"""MuJoCo scenes, robot, F/T sensor, ground truth and scripted demonstrator.

References are independent of the code under test: MuJoCo's own constraint and contact forces
for the F/T sensor, the scene parameters (not the simulation) for the geometry, and the task
model's constraint residuals for the ground truth's parameter format.
"""

from __future__ import annotations

import os
import subprocess
import sys

import numpy as np
import pytest

pytest.importorskip("mujoco")

from contactlearn.constraints import (
    Radius,  # noqa: E402
    get_constraint,  # noqa: E402
)
from contactlearn.demonstration import Demonstration  # noqa: E402
from contactlearn.errors import ContactLearnError  # noqa: E402
from contactlearn.geometry import (  # noqa: E402
    invert_pose,
    poses_from_positions,
    transform_points,
    wrench_tcp_to_object,
)
from contactlearn.sim import (  # noqa: E402
    CableEnv,
    CableSceneParams,
    RakeEnv,
    RakeSceneParams,
    cable_constraints,
    geometry_errors,
    make_env,
    rake_constraints,
    record_demonstration,
    write_demo_csv,
)

QUIET = {"ft_noise_std": 0.0}


def hold(env, T_object, steps):
    """Drive the robot so the object goes to ``T_object`` and stays; the last observation."""
    T_tcp = env.tcp_pose_for_object(T_object)
    for _ in range(steps):
        obs = env.step(T_tcp)
    return obs


def move_plug(env, target, steps=600):
    """Robot moves the plug in a straight line from where it is to ``target`` (3,) and holds."""
    obs = env.observe()
    start = obs.T_object_in_base.copy()
    for k in range(steps):
        T = start.copy()
        T[:3, 3] = start[:3, 3] + (target - start[:3, 3]) * min(1.0, k / (0.7 * steps))
        obs = env.step(env.tcp_pose_for_object(T))
    return obs


def tendon_force(env) -> float:
    """[N] tension of the cable from MuJoCo's tendon-limit constraint force."""
    d, mj = env.data, env.mujoco
    limit_rows = d.efc_type[: d.nefc] == mj.mjtConstraint.mjCNSTR_LIMIT_TENDON
    return float(d.efc_force[: d.nefc][limit_rows].sum())


@pytest.fixture(scope="module")
def cable_demo():
    env = CableEnv(CableSceneParams(), seed=0)
    return env, record_demonstration(env, seed=0)


@pytest.fixture(scope="module")
def rake_demo():
    env = RakeEnv(RakeSceneParams(), seed=0)
    return env, record_demonstration(env, seed=0)


# --- packaging and parameters ----------------------------------------------------------------


def test_mujoco_is_imported_only_when_an_environment_is_built():
    code = (
        "import sys, contactlearn, contactlearn.sim; assert 'mujoco' not in sys.modules;"
        "contactlearn.sim.make_env('cable'); assert 'mujoco' in sys.modules"
    )
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(sys.path)}
    subprocess.run([sys.executable, "-c", code], check=True, env=env)


@pytest.mark.parametrize("params_class", [CableSceneParams, RakeSceneParams])
def test_sample_is_seeded_and_varies(params_class):
    assert params_class.sample(7) == params_class.sample(7)
    assert params_class.sample(7) != params_class.sample(8)


def test_cable_sample_stays_in_the_stated_ranges():
    for seed in range(20):
        p = CableSceneParams.sample(seed)
        lo, hi = CableSceneParams.RADIUS0_RANGE
        assert lo <= p.radius0 <= hi
        lo, hi = CableSceneParams.PIVOT_DISTANCE_RANGE
        assert lo <= p.pivot_distance <= hi
        offset = np.abs(np.subtract(p.pivot0, CableSceneParams().pivot0))
        assert np.all(offset <= CableSceneParams.PIVOT0_RANGE)
        assert np.isclose(p.radius1, p.radius0 - p.pivot_distance)


def test_rake_sample_stays_in_the_stated_ranges():
    for seed in range(20):
        p = RakeSceneParams.sample(seed)
        assert np.all(np.abs(p.tilt) <= RakeSceneParams.TILT_RANGE)
        lo, hi = RakeSceneParams.BORDER_RANGE
        assert lo <= p.border_offset <= hi
        lo, hi = RakeSceneParams.HEIGHT_RANGE
        assert lo <= p.table_centre[2] <= hi


def test_cable_shorter_than_the_pivot_distance_is_refused():
    with pytest.raises(ContactLearnError, match="radius0 - |pivot1 - pivot0|"):
        CableSceneParams(radius0=0.15)


def test_unknown_task_is_refused():
    with pytest.raises(ContactLearnError, match="task 'peg'"):
        make_env("peg")


def test_bad_pose_target_is_refused():
    env = make_env("cable")
    with pytest.raises(ContactLearnError, match=r"T_tcp_target .* shape \(4, 4\)"):
        env.step(np.eye(3))


# --- cable -----------------------------------------------------------------------------------


def test_cable_never_stretches_past_its_length_even_when_pulled_hard():
    env = make_env("cable", **QUIET)
    p = env.params
    start = env.observe().T_object_in_base[:3, 3]
    direction = (start - p.pivot0) / np.linalg.norm(start - p.pivot0)
    excess = []
    for overshoot in (0.002, 0.01, 0.05):  # the robot target beyond the sphere [m]
        env.reset()
        obs = move_plug(env, p.pivot0 + (p.radius0 + overshoot) * direction)
        excess.append(obs.truth.excess)
        assert env.data.ten_length[0] <= env.cable_limit + 1e-3
    assert obs.truth.mode == "taut_pivot0"
    assert max(excess) < 1e-3, excess
    assert tendon_force(env) > 100.0  # the last pull was hard


def test_cable_hooked_on_pivot1_holds_the_plug_on_the_small_sphere():
    env = make_env("cable", **QUIET)
    p = env.params
    toward_pivot1 = (np.subtract(p.pivot1, p.pivot0)) / p.pivot_distance
    move_plug(env, p.pivot0 + 0.9 * p.radius0 * toward_pivot1)
    env.set_hooked(True)
    c, s = np.cos(1.0), np.sin(1.0)  # swing the plug 57 deg around pivot 1, 20 deg up
    direction = np.array([[c, -s, 0], [s, c, 0], [0, 0, 0]]) @ toward_pivot1 + [0, 0, 0.35]
    direction /= np.linalg.norm(direction)
    obs = move_plug(env, p.pivot1 + (p.radius1 + 0.005) * direction)
    plug = obs.T_object_in_base[:3, 3]
    assert obs.truth.mode == "taut_pivot1"
    straight, over_pivot1 = env.route_lengths
    assert over_pivot1 == pytest.approx(env.cable_limit, abs=1e-3) and straight < over_pivot1
    assert np.linalg.norm(plug - p.pivot1) == pytest.approx(p.radius1, abs=1e-3)
    assert np.linalg.norm(plug - p.pivot0) < p.radius0 - 0.01  # pivot 0's sphere is slack


def test_hooking_or_shortening_needs_slack():
    env = make_env("cable", **QUIET)
    p = env.params
    away_from_pivot1 = np.subtract(p.pivot0, p.pivot1) / p.pivot_distance + [0, 0, 0.5]
    move_plug(env, p.pivot0 + p.radius0 * away_from_pivot1 / np.linalg.norm(away_from_pivot1))
    with pytest.raises(ContactLearnError, match="cannot hook onto pivot 1: the plug is .* mm too"):
        env.set_hooked(True)
    with pytest.raises(ContactLearnError, match="cannot shorten the cable"):
        env.slip_cable(-0.02)
    assert not env.hooked and env.slip == 0.0


def test_cable_reset_beyond_the_cable_length_is_refused():
    env = make_env("cable")
    T = env.T_tcp_home.copy()
    T[:3, 3] += [0.0, -0.5, 0.0]
    with pytest.raises(ContactLearnError, match="cannot start at this pose"):
        env.reset(T_tcp_in_base=T)


def test_slipping_cable_lengthens_the_true_radius():
    env = make_env("cable", **QUIET)
    env.slip_cable(0.03)
    assert env.true_constraints()[1]["params"]["radius"] == pytest.approx(env.params.radius0 + 0.03)
    env.reset()
    assert env.slip == 0.0


def test_ft_reading_of_a_taut_cable_equals_the_tendon_tension_toward_the_pivot():
    env = make_env("cable", **QUIET)
    p = env.params
    start = env.observe().T_object_in_base[:3, 3]
    direction = (start - p.pivot0) / np.linalg.norm(start - p.pivot0)
    obs = move_plug(env, p.pivot0 + (p.radius0 + 0.004) * direction, steps=1000)
    wrench = wrench_tcp_to_object(obs.wrench_tcp, obs.T_tcp_in_base, env.T_object_in_tcp)
    plug = obs.T_object_in_base[:3, 3]
    expected = tendon_force(env) * (p.pivot0 - plug) / np.linalg.norm(p.pivot0 - plug)
    assert np.linalg.norm(expected) > 5.0
    np.testing.assert_allclose(wrench[:3], expected, atol=0.05)
    np.testing.assert_allclose(wrench[3:], 0.0, atol=1e-3)  # the cable pulls at the origin


def test_ft_reading_in_free_space_is_zero_after_gravity_compensation():
    env = make_env("rake", **QUIET)
    obs = hold(env, env.observe().T_object_in_base, 300)
    assert obs.truth.mode == "free"
    np.testing.assert_allclose(obs.wrench_tcp, 0.0, atol=1e-3)


@pytest.mark.parametrize("task", ["cable", "rake"])
def test_ft_reading_is_unbiased_while_moving_at_constant_speed(task):
    env = make_env(task, **QUIET)
    T = env.T_tcp_home.copy()
    for _ in range(400):  # 0.1 m/s sideways and up, in free space
        T[:3, 3] += np.array([0.1, 0.0, 0.1]) * env.model.opt.timestep / np.sqrt(2)
        obs = env.step(T)
    assert obs.truth.mode_index == 0
    np.testing.assert_allclose(obs.wrench_tcp, 0.0, atol=0.01)


def test_robot_time_constant_sets_how_far_the_flange_yields():
    def deflection(time_constant):
        env = make_env("cable", robot_time_constant=time_constant, **QUIET)
        env.external_wrench[:3] = [10.0, 0.0, 0.0]
        target = env.T_tcp_home
        for _ in range(500):
            obs = env.step(target)
        return np.linalg.norm(obs.T_tcp_in_base[:3, 3] - target[:3, 3])

    stiff, soft = deflection(0.01), deflection(0.02)
    assert 1e-4 < stiff < 3e-4  # 10 N against the default robot
    assert soft / stiff == pytest.approx(4.0, rel=0.2)
    with pytest.raises(ContactLearnError, match="robot_time_constant 0.001 s"):
        make_env("cable", robot_time_constant=0.001)


def test_ft_noise_and_bias_are_seeded():
    bias = np.array([1.0, -2.0, 0.5, 0.01, 0.02, -0.03])
    env = make_env("cable", seed=4, ft_bias=bias)
    readings = np.array([env.step(env.T_tcp_home).wrench_tcp for _ in range(400)])[100:]
    np.testing.assert_allclose(readings.mean(axis=0), bias, atol=0.05)
    np.testing.assert_allclose(readings.std(axis=0), env.ft_noise_std, rtol=0.2)
    env.reset()
    again = np.array([env.step(env.T_tcp_home).wrench_tcp for _ in range(400)])[100:]
    np.testing.assert_array_equal(readings, again)


# --- rake ------------------------------------------------------------------------------------


def contact_wrench_at_object(env) -> np.ndarray:
    """(6,) [N, N m] sum of MuJoCo's contact forces on the rake, at its origin, base axes."""
    mj, m, d = env.mujoco, env.model, env.data
    origin = d.xpos[env.model.body("object").id]
    total = np.zeros(6)
    for i in range(d.ncon):
        local = np.zeros(6)
        mj.mj_contactForce(m, d, i, local)
        frame = d.contact.frame[i].reshape(3, 3)  # rows: normal, tangents (world)
        force = frame.T @ local[:3]  # on geom2 from geom1
        if d.contact.geom[i, 0] == env.model.geom("edge").id:
            force = -force
        total[:3] += force
        total[3:] += np.cross(d.contact.pos[i] - origin, force)
    return total


@pytest.mark.parametrize("seed", [0, 5])
def test_ft_reading_of_a_pressed_rake_equals_the_contact_forces(seed):
    env = make_env("rake", RakeSceneParams.sample(seed), **QUIET)
    T_table = env.params.T_table_in_base
    T = env.observe().T_object_in_base.copy()
    T[:3, 3] = transform_points(T_table, [0.02, -0.1, env.params.edge_radius - 0.004])
    obs = hold(env, T, 800)
    wrench = wrench_tcp_to_object(obs.wrench_tcp, obs.T_tcp_in_base, env.T_object_in_tcp)
    expected = contact_wrench_at_object(env)
    assert obs.truth.mode == "table"
    assert expected @ np.r_[T_table[:3, 2], 0, 0, 0] > 5.0  # pressed along the table normal
    np.testing.assert_allclose(wrench, expected, atol=0.02)


def test_rake_pressed_hard_stays_on_the_table_surface():
    env = make_env("rake", **QUIET)
    p = env.params
    T = env.observe().T_object_in_base.copy()
    T[:3, 3] = transform_points(p.T_table_in_base, [0.0, -0.1, p.edge_radius - 0.02])
    obs = hold(env, T, 800)
    edge_in_table = invert_pose(p.T_table_in_base) @ obs.T_object_in_base
    assert obs.truth.mode == "table"
    assert edge_in_table[2, 3] == pytest.approx(p.edge_radius, abs=1e-3)


# --- ground truth against the demonstrations -------------------------------------------------


def residual_by_mode(env, demo):
    """Max |h| of each mode's true constraint over that mode's frames (true poses)."""
    result = {}
    for index, constraint in enumerate(env.true_constraints()):
        poses = demo.T_object_in_base[demo.labels == index]
        assert len(poses) > 50, constraint["name"]
        rows = get_constraint(constraint["type"]).residuals(constraint["params"], poses)
        result[constraint["name"]] = float(np.max(np.abs(rows))) if rows.size else 0.0
    return result


def test_cable_ground_truth_matches_the_geometry(cable_demo):
    env, demo = cable_demo
    residuals = residual_by_mode(env, demo)
    assert residuals["taut_pivot0"] < 2e-3
    assert residuals["taut_pivot1"] < 2e-3
    slack = demo.T_object_in_base[demo.labels == 0, :3, 3]
    assert np.all(np.linalg.norm(slack - env.params.pivot0, axis=1) < env.params.radius0)


def test_rake_ground_truth_matches_the_geometry(rake_demo):
    env, demo = rake_demo
    residuals = residual_by_mode(env, demo)
    plane = env.true_constraints()[1]
    poses = demo.T_object_in_base[demo.labels == 1]
    rows = get_constraint("line_on_plane").residuals(plane["params"], poses)
    landed = demo.t[demo.labels == 1] > demo.t[demo.labels == 1][0] + 0.4  # one end lands first
    assert np.max(np.abs(rows[landed])) < 1e-3  # then the edge stays on the plane
    assert np.mean(landed) > 0.95
    hinge = env.true_constraints()[2]["params"]
    c0, c1 = hinge["c0"], hinge["c1"]
    axis = (c1 - c0) / np.linalg.norm(c1 - c0)
    poses = demo.T_object_in_base[demo.labels == 2]
    ends = transform_points(poses[:, None], [hinge["p0"], hinge["p1"]])
    off_axis = np.cross(ends - c0, axis)
    assert np.max(np.linalg.norm(off_axis, axis=-1)) < 2e-3  # on the hinge line
    assert residuals["border"] < 1e-2  # and within 1 cm of where it was pressed along it


def test_cable_demonstration_determines_the_pivots(cable_demo):
    env, demo = cable_demo
    for index, pivot in ((1, env.params.pivot0), (2, env.params.pivot1)):
        poses = poses_from_positions(demo.keypoints[demo.labels == index, 0])
        guess = Radius.initial_guess(poses)
        assert np.linalg.norm(guess["center"] - pivot) < 0.01


def test_rake_demonstration_determines_the_table_plane(rake_demo):
    env, demo = rake_demo
    head = demo.keypoints[demo.labels == 1][:, :3].reshape(-1, 3)
    centred = head - head.mean(axis=0)
    normal = np.linalg.svd(centred, full_matrices=False)[2][-1]
    true_normal = env.true_constraints()[1]["params"]["normal"]
    assert np.degrees(np.arccos(abs(normal @ true_normal))) < 1.0


# --- demonstration files ---------------------------------------------------------------------


@pytest.mark.parametrize("task, n_keypoints", [("cable", 1), ("rake", 4)])
def test_demo_csv_has_the_real_data_format(tmp_path, request, task, n_keypoints):
    env, demo = request.getfixturevalue(f"{task}_demo")
    path = write_demo_csv(tmp_path / f"{task}.csv", demo)
    header = path.read_text().splitlines()[0].split(",")
    assert header[:2] == ["t", "label"]
    assert header[2:] == [f"kp{i}_{a}" for i in range(n_keypoints) for a in "xyz"]
    table = np.loadtxt(path, delimiter=",", skiprows=1)
    assert np.all(np.isfinite(table)) and np.all(np.diff(table[:, 0]) > 0)
    labels = table[:, 1].astype(int)
    assert list(np.unique(labels)) == [0, 1, 2] and np.all(np.diff(labels) >= 0)
    np.testing.assert_allclose(table[:, 2:], demo.keypoints.reshape(len(demo.t), -1), atol=1e-6)
    rate = 1.0 / np.median(np.diff(table[:, 0]))
    assert 20.0 <= rate <= 30.0
    assert 0 < demo.n_dropped < 0.15 * len(demo.t)  # occasional missing keypoints


def test_simulated_demo_converts_to_a_pipeline_demonstration(tmp_path, rake_demo):
    _, demo = rake_demo
    from_csv = Demonstration.from_csv(write_demo_csv(tmp_path / "rake.csv", demo))
    direct = demo.to_demonstration()
    np.testing.assert_array_equal(direct.labels, from_csv.labels)
    np.testing.assert_allclose(direct.keypoints, from_csv.keypoints, atol=1e-6)
    np.testing.assert_allclose(direct.t, from_csv.t, atol=1e-4)


def test_demo_keypoint_noise_is_as_stated(cable_demo):
    env, demo = cable_demo
    truth = transform_points(demo.T_object_in_base[:, None], env.keypoints_in_object)
    error = demo.keypoints - truth
    assert np.std(error) == pytest.approx(0.0015, rel=0.15)


def test_a_pinhole_view_sees_pixels_and_depth_with_the_stated_noise():
    """Through the camera: lateral error from 0.5 px, depth error 2 mm x z^2 along the rays."""
    from contactlearn.sim.demonstrator import CameraSettings, workspace_view

    env = RakeEnv(RakeSceneParams(), seed=0)
    demo = record_demonstration(env, seed=0, camera=CameraSettings(view=workspace_view))
    truth = transform_points(demo.T_object_in_base[:, None], env.keypoints_in_object)
    view = demo.view
    in_camera = transform_points(np.linalg.inv(view.T_camera_in_base), truth)
    seen = transform_points(np.linalg.inv(view.T_camera_in_base), demo.keypoints)
    z = in_camera[..., 2]
    assert np.std((seen[..., 2] - z) / z**2) == pytest.approx(0.002, rel=0.15)  # [m at 1 m]
    pixels, _ = view.project(seen)
    assert np.std(pixels - view.project(in_camera)[0]) == pytest.approx(0.5, rel=0.15)
    assert demo.image.pixels.shape[0] == len(demo.t) + demo.n_dropped  # every frame the camera saw
    expected = 1.0 - (1.0 - 0.02) ** 4  # a frame is lost when any of its 4 keypoints is missed
    assert demo.n_dropped / demo.image.n_frames == pytest.approx(expected, abs=0.03)


def test_same_seed_gives_the_same_demonstration(tmp_path, cable_demo):
    _, demo = cable_demo
    again = record_demonstration(CableEnv(CableSceneParams(), seed=0), seed=0)
    other = record_demonstration(CableSceneParams(), seed=1)
    a = write_demo_csv(tmp_path / "a.csv", demo).read_bytes()
    assert write_demo_csv(tmp_path / "b.csv", again).read_bytes() == a
    assert write_demo_csv(tmp_path / "c.csv", other).read_bytes() != a


# --- comparing fitted geometry with the truth ------------------------------------------------


def test_geometry_errors_measure_known_offsets():
    truth = {c["name"]: c for c in rake_constraints(RakeSceneParams())}
    plane = truth["table"]["params"]
    tilt = np.radians(2.0)
    tilted = {**plane, "normal": -np.array([np.sin(tilt), 0.0, np.cos(tilt)]), "offset": -0.01}
    errors = geometry_errors("line_on_plane", tilted, plane)
    assert errors["normal_error_deg"] == pytest.approx(2.0)
    assert errors["offset_error_m"] == pytest.approx(0.01 - plane["offset"])

    hinge = truth["border"]["params"]
    shifted = {**hinge, "c0": hinge["c0"] + [0.0, 0.0, 0.003], "c1": hinge["c1"] + [0.5, 0, 0]}
    errors = geometry_errors("hinge", shifted, hinge)
    assert errors["axis_distance_m"] == pytest.approx(0.003)
    assert errors["axis_angle_deg"] == pytest.approx(np.degrees(np.arctan2(0.003, 0.62)), abs=1e-3)

    sphere = cable_constraints(CableSceneParams())[1]["params"]
    moved = {"center": sphere["center"] + [0.03, 0.04, 0.0], "radius": sphere["radius"] - 0.02}
    errors = geometry_errors("radius", moved, sphere)
    assert errors == pytest.approx({"center_error_m": 0.05, "radius_error_m": -0.02})
    assert geometry_errors("free", {}, {}) == {}
    with pytest.raises(ContactLearnError, match="constraint type 'point'"):
        geometry_errors("point", {}, {})


def test_render_draws_the_scene_offscreen():
    code = (
        "import numpy as np; from contactlearn.sim import make_env; "
        "from contactlearn.sim.render import render; "
        "image = render(make_env('rake'), width=160, height=120); "
        "assert image.shape == (120, 160, 3) and image.dtype == np.uint8; "
        "assert len(np.unique(image.reshape(-1, 3), axis=0)) > 50"
    )
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(sys.path), "MUJOCO_GL": "egl"}
    run = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True)
    if run.returncode and "AssertionError" not in run.stderr:
        pytest.skip(f"no offscreen OpenGL here: {run.stderr.strip().splitlines()[-1]}")
    assert run.returncode == 0, run.stderr
