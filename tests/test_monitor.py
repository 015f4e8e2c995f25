"""ContactMonitor against known truth: residuals by construction, Jacobians by finite
differences, modes on synthetic cable and rake streams, and safe handling of bad input."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.linalg import null_space
from scipy.spatial.transform import Rotation

from contactlearn import geometry as g
from contactlearn.constraints import get_constraint
from contactlearn.errors import ModelFormatError
from contactlearn.model import Mode, TaskModel
from contactlearn.monitor import ContactMonitor
from contactlearn.synthetic import (
    CABLE_PIVOT_0,
    CABLE_PIVOT_1,
    cable_model,
    cable_stream,
    rake_model,
    rake_stream,
)

PARAMS = {
    "radius": {"center": [0.1, -0.2, 0.05], "radius": 0.3},
    "point": {"point": [0.05, 0.0, -0.1], "center": [0.2, 0.1, 0.0]},
    "line_on_plane": {"normal": [0.0, 0.6, 0.8], "offset": 0.05, "p0": [-0.1, 0, 0], "p1": [0.1, 0.02, 0]},
    "hinge": {"p0": [0, 0, -0.05], "p1": [0.1, 0, -0.05], "c0": [0.3, 0, 0], "c1": [0.4, 0, 0]},
}
TYPES = list(PARAMS)


def single_mode_model(kind, pose_kind="pose"):
    params = {k: np.asarray(v, dtype=float) for k, v in PARAMS[kind].items()}
    pose = np.eye(4)[None]
    modes = (
        Mode("free_space", "free", {}, {}, np.zeros(1), pose),
        Mode(f"{kind}_1", kind, params, {}, np.zeros(1), pose),
    )
    return TaskModel(modes, pose_kind=pose_kind)


def random_pose(seed):
    rng = np.random.default_rng(seed)
    R = Rotation.random(random_state=seed).as_matrix()
    return g.pose_from_rotation_translation(R, rng.normal(scale=0.3, size=3))


def force_columns(kind):
    return 3 if not get_constraint(kind).uses_orientation else 6


# --- residuals and Jacobians -----------------------------------------------------------------


@pytest.mark.parametrize("jacobian", ["twist", "euler"])
@pytest.mark.parametrize("kind", TYPES)
def test_residual_zero_in_force_subspace_and_norm_when_orthogonal(kind, jacobian):
    cls = get_constraint(kind)
    monitor = ContactMonitor(single_mode_model(kind), jacobian=jacobian, pose_tolerance=None)
    rng = np.random.default_rng(1)
    for seed in range(5):
        pose = random_pose(seed)
        J = cls.jacobian(PARAMS[kind], pose, jacobian)[:, : force_columns(kind)]
        inside = J.T @ rng.normal(scale=5.0, size=cls.n_rows)
        outside = null_space(J) @ rng.normal(scale=5.0, size=null_space(J).shape[1])
        for force, expected in ((inside, 0.0), (outside, np.linalg.norm(outside))):
            wrench = np.zeros(6)
            wrench[: len(force)] = force
            if len(force) == 3:
                wrench[3:] = rng.normal(size=3)  # torques: ignored by position-only types
            residual = monitor.update(pose, wrench).residuals[f"{kind}_1"]
            assert residual == pytest.approx(expected, abs=1e-9)


def test_hinge_jacobian_has_rank_five_and_subspace_is_handled():
    pose = random_pose(3)
    J = get_constraint("hinge").jacobian(PARAMS["hinge"], pose)
    assert np.linalg.matrix_rank(J, tol=1e-9) == 5
    monitor = ContactMonitor(single_mode_model("hinge"), pose_tolerance=None)
    free_twist = null_space(J)[:, 0]  # rotation about the hinge axis
    torque_about_axis = free_twist / np.linalg.norm(free_twist)  # a wrench doing work on it
    estimate = monitor.update(pose, 7.0 * torque_about_axis)
    assert estimate.residuals["hinge_1"] == pytest.approx(7.0, abs=1e-9)


def finite_difference_jacobian(kind, pose, jacobian, step=1e-6):
    cls = get_constraint(kind)
    columns = []
    for i in range(6):
        delta = np.zeros(6)
        delta[i] = step
        if jacobian == "twist":
            plus, minus = g.apply_spatial_twist(pose, delta), g.apply_spatial_twist(pose, -delta)
        else:
            x = g.pose_to_vector(pose)
            plus, minus = g.vector_to_pose(x + delta), g.vector_to_pose(x - delta)
        h = cls.residuals(PARAMS[kind], np.stack([plus, minus]))
        columns.append((h[0] - h[1]) / (2 * step))
    J = np.column_stack(columns)
    if not cls.uses_orientation:
        J[:, 3:] = 0.0
    return J


@pytest.mark.parametrize("jacobian", ["twist", "euler"])
@pytest.mark.parametrize("kind", TYPES)
def test_jacobians_match_finite_differences(kind, jacobian):
    cls = get_constraint(kind)
    monitor = ContactMonitor(single_mode_model(kind), jacobian=jacobian, pose_tolerance=None)
    for seed in range(3):
        pose = random_pose(10 + seed)
        expected = finite_difference_jacobian(kind, pose, jacobian)
        assert np.allclose(cls.jacobian(PARAMS[kind], pose, jacobian), expected, atol=1e-7)
        monitor.update(pose, np.zeros(6))
        rows = expected / np.linalg.norm(expected, axis=1, keepdims=True)
        assert np.allclose(monitor.jacobians()[1], rows, atol=1e-6)
        assert monitor.jacobians()[0].shape == (0, 6)


def test_twist_jacobian_gives_physical_wrench():
    """A force f at an object point x is J.T lam for the point constraint: torque (x - p) x f."""
    pose = random_pose(4)
    J = get_constraint("point").jacobian(PARAMS["point"], pose)
    f = np.array([1.0, -2.0, 0.5])
    lever = pose[:3, :3] @ np.asarray(PARAMS["point"]["point"])
    assert np.allclose(J.T @ f, np.concatenate([f, np.cross(lever, f)]), atol=1e-12)


def test_residuals_batch_matches_update_and_checks_shapes():
    model, stream = rake_model(), rake_stream()
    monitor = ContactMonitor(model)
    batch = monitor.residuals_batch(stream.poses, stream.wrenches)
    assert batch.shape == (len(stream.t), 3)
    for i in range(0, len(stream.t), 97):
        online = monitor.update(stream.poses[i], stream.wrenches[i]).residuals
        assert np.allclose(batch[i], list(online.values()), atol=1e-12)
    bad = stream.wrenches[:5].copy()
    bad[2, 0] = np.nan
    assert np.isnan(monitor.residuals_batch(stream.poses[:5], bad)[2]).all()
    with pytest.raises(ValueError, match=r"wrenches: expected shape \(5, 6\)"):
        monitor.residuals_batch(stream.poses[:5], stream.wrenches[:4])
    with pytest.raises(ValueError, match=r"poses: expected shape \(N, 4, 4\)"):
        monitor.residuals_batch(stream.poses[:5, :3], stream.wrenches[:5])


# --- wrench transforms -----------------------------------------------------------------------


def test_update_tcp_equals_update_with_geometry_transform():
    model, stream = rake_model(), rake_stream()
    T_object_in_tcp = g.pose_from_rotation_translation(
        Rotation.from_rotvec([0.1, -0.3, 0.2]).as_matrix(), [0.02, -0.01, 0.15]
    )
    by_object, by_tcp = ContactMonitor(model), ContactMonitor(model)
    for i in range(0, len(stream.t), 50):
        T_tcp = stream.poses[i] @ g.invert_pose(T_object_in_tcp)
        wrench_tcp = g.wrench_object_to_tcp(stream.wrenches[i], T_tcp, T_object_in_tcp)
        round_trip = g.wrench_tcp_to_object(wrench_tcp, T_tcp, T_object_in_tcp)
        assert np.allclose(round_trip, stream.wrenches[i], atol=1e-12)
        a = by_object.update(stream.poses[i], round_trip)
        b = by_tcp.update_tcp(T_tcp, wrench_tcp, T_object_in_tcp)
        assert a.mode == b.mode
        assert np.allclose(list(a.residuals.values()), list(b.residuals.values()), atol=1e-10)


# --- modes on synthetic streams --------------------------------------------------------------


def run(monitor, stream):
    estimates = [
        monitor.update(p, w, t=t) for p, w, t in zip(stream.poses, stream.wrenches, stream.t, strict=True)
    ]
    return estimates, np.array([e.mode_index for e in estimates])


def switch_latencies(truth, estimated):
    """Samples from each true change to the estimate's first agreement with it."""
    changes = np.flatnonzero(np.diff(truth)) + 1
    return [int(np.argmax(estimated[c:] == truth[c])) for c in changes]


def test_cable_stream_modes_latency_and_ambiguity():
    stream = cable_stream(seed=1)
    estimates, estimated = run(ContactMonitor(cable_model()), stream)
    latencies = switch_latencies(stream.modes, estimated)
    print(f"cable switch latency [samples]: free->radius_1 {latencies[0]}, radius_1->radius_2 {latencies[1]}")
    assert latencies[0] <= 1
    # At the hook point the two cables pull the same way; the residuals can only separate
    # once the plug has swung far enough around the front pivot (~12 deg at 35 deg/s).
    assert latencies[1] <= 250
    assert np.count_nonzero(np.diff(estimated)) == 2  # no chattering
    hook = np.flatnonzero(stream.modes == 2)[0]
    assert estimates[hook].ambiguous and estimates[-1].angle > math.radians(20)
    p = stream.poses[-1, :3, 3]
    a, b = p - CABLE_PIVOT_0, p - CABLE_PIVOT_1
    expected = math.acos(a @ b / np.linalg.norm(a) / np.linalg.norm(b))
    assert estimates[-1].angle == pytest.approx(expected, abs=1e-9)


@pytest.mark.parametrize("friction", [0.0, 0.3])
def test_rake_stream_modes_and_latency(friction):
    stream = rake_stream(seed=2, friction=friction)
    estimates, estimated = run(ContactMonitor(rake_model()), stream)
    latencies = switch_latencies(stream.modes, estimated)
    print(f"rake (friction {friction}) switch latency [samples]: {latencies}")
    assert latencies[0] <= 1 and latencies[1] <= 3
    wrong = np.flatnonzero(estimated != stream.modes)
    # With friction the hinge explains the drag as well; the pose gate keeps that to the last
    # 3 cm before the border (0.3 m slid in 800 samples: 80 samples).
    assert len(wrong) <= (4 if friction == 0.0 else 85)
    on_line = np.flatnonzero(stream.modes == 1)[400]
    assert math.isnan(estimates[on_line].angle)  # the pose gate leaves a single candidate
    ungated = ContactMonitor(rake_model(), pose_tolerance=None)
    nested = ungated.update(stream.poses[on_line], stream.wrenches[on_line])
    assert nested.angle < 1e-3  # the line contact's forces all lie in the hinge's subspace


def test_rake_without_gate_or_occam_prefers_the_larger_subspace():
    """The reason for the pose gate and the Occam tie-break: nested subspaces."""
    stream = rake_stream(seed=2, friction=0.3)
    _, gated = run(ContactMonitor(rake_model()), stream)
    _, ungated = run(ContactMonitor(rake_model(), pose_tolerance=None), stream)
    line = stream.modes == 1
    assert np.mean(ungated[line] == 2) > 0.9 > np.mean(gated[line] == 2)


@pytest.mark.parametrize("lift", [0.02, 0.05])
def test_rake_lifted_off_every_constraint_by_a_hand_is_free_space(lift):
    """A hand pulling the rake up loads it like the table (force along the plane normal):
    once the pose is off every constraint by more than the gate, no contact can carry it."""
    stream = rake_stream(seed=2)
    on_line = np.flatnonzero(stream.modes == 1)[400]
    pose = stream.poses[on_line].copy()
    pose[2, 3] += lift  # the table is z = 0: |h| of the edge = lift
    pull = np.array([0.0, 0.0, 27.5, 0.0, 0.0, 0.0])
    monitor = ContactMonitor(rake_model(), pose_tolerance=0.03)
    estimates = [monitor.update(pose, pull, t=0.002 * i) for i in range(10)]
    expected = "line_on_plane_1" if lift < monitor.pose_tolerance else "free_space"
    assert {e.mode for e in estimates} == {expected}
    assert all(e.force_norm == pytest.approx(27.5) for e in estimates)


def test_free_space_after_window_and_hysteresis_against_chattering():
    stream = cable_stream(seed=3, noise=0.3)
    monitor = ContactMonitor(cable_model())
    back = np.vstack([stream.wrenches[:1300], np.zeros((50, 6))])
    poses = np.concatenate([stream.poses[:1300], np.repeat(stream.poses[1299:1300], 50, 0)])
    modes = [monitor.update(p, w).mode for p, w in zip(poses, back, strict=True)]
    assert modes[1299 + 7] == "radius_1" and modes[1299 + 8] == "free_space"  # window = 8
    # Two modes with the same force direction: noise alone would flip them every sample.
    same = TaskModel(
        cable_model().modes[:2]
        + (
            cable_model()
            .modes[1]
            .__class__(
                "radius_2",
                "radius",
                {"center": CABLE_PIVOT_0 + 1e-4, "radius": np.asarray(0.28)},
                {},
                np.zeros(1),
                np.eye(4)[None],
            ),
        ),
        pose_kind="position",
    )
    sl = slice(300, 1300)
    for hysteresis, most in ((0.1, 0), (0.0, 20)):
        monitor = ContactMonitor(same, hysteresis=hysteresis, switch_samples=1)
        modes = [
            monitor.update(p, w).mode_index
            for p, w in zip(stream.poses[sl], stream.wrenches[sl], strict=True)
        ]
        flips = np.count_nonzero(np.diff(modes))
        assert (flips == most) if most == 0 else (flips > most)


def test_defaults_come_from_the_model_and_can_be_overridden():
    assert ContactMonitor(cable_model()).force_threshold == 6.0
    assert ContactMonitor(rake_model()).window == 6
    assert ContactMonitor(rake_model(), force_threshold=2.0, window=3).window == 3


# --- bad samples -----------------------------------------------------------------------------

bad_values = st.one_of(st.just(np.nan), st.just(np.inf), st.just(-np.inf), st.floats(1e4, 1e300))


@settings(max_examples=60, deadline=None)
@given(
    st.sampled_from(["pose_nan", "wrench_bad", "pose_shape", "wrench_shape", "junk", "rigid"]),
    bad_values,
    st.integers(0, 5),
)
def test_bad_samples_never_raise_and_are_flagged(kind, value, where):
    monitor = ContactMonitor(rake_model())
    pose, wrench = rake_stream().poses[500].copy(), rake_stream().wrenches[500].copy()
    if kind == "pose_nan":
        pose[where % 3, where % 4] = value if not np.isfinite(value) else np.nan
    elif kind == "wrench_bad":
        wrench[where] = value
    elif kind == "pose_shape":
        pose = pose[:3]
    elif kind == "wrench_shape":
        wrench = wrench[:where]
    elif kind == "junk":
        pose, wrench = "pose", None
    else:
        pose[:3, :3] *= 1.1
    estimate = monitor.update(pose, wrench)
    assert not estimate.valid and estimate.reason
    assert all(math.isnan(v) for v in estimate.residuals.values())


def test_bad_samples_hold_the_last_mode_then_fall_back_to_free_space():
    stream = cable_stream()
    monitor = ContactMonitor(cable_model(), hold_time=0.011)  # 5 samples at 500 Hz
    for i in range(1000):
        estimate = monitor.update(stream.poses[i], stream.wrenches[i], t=stream.t[i])
    assert estimate.mode == "radius_1"
    nan_wrench = np.full(6, np.nan)
    held = [
        monitor.update(stream.poses[1000], nan_wrench, t=stream.t[999] + 0.002 * (k + 1)) for k in range(8)
    ]
    assert [e.mode for e in held] == ["radius_1"] * 5 + ["free_space"] * 3
    assert all(not e.valid for e in held)
    last = held[-1].t
    stale = monitor.update(stream.poses[1000], stream.wrenches[1000], t=last)
    assert not stale.valid and "stale" in stale.reason
    jump = monitor.update(stream.poses[1000], stream.wrenches[1000], t=0.0)
    assert not jump.valid and "clock jump" in jump.reason and "history reset" in jump.reason
    absurd = monitor.update(stream.poses[1000], np.array([5e3, 0, 0, 0, 0, 0]), t=0.002)
    assert not absurd.valid and "max_force" in absurd.reason
    recovered = monitor.update(stream.poses[1000], stream.wrenches[1000], t=0.004)
    assert recovered.valid and recovered.mode == "radius_1"


# --- construction errors ---------------------------------------------------------------------


def test_construction_errors_are_clear():
    with pytest.raises(ModelFormatError, match="expected a TaskModel, got dict"):
        ContactMonitor({})
    model = cable_model()
    broken = model.modes[1].__class__(
        "radius_1",
        "radius",
        {"center": np.array([0.0, np.nan, 0.0]), "radius": np.asarray(0.2)},
        {},
        np.zeros(1),
        np.eye(4)[None],
    )
    with pytest.raises(ModelFormatError, match=r"modes\[1\]\.constraint\.params\.center"):
        ContactMonitor(TaskModel((model.modes[0], broken)))
    unknown = model.modes[1].__class__("x", "spring", {}, {}, np.zeros(1), np.eye(4)[None])
    with pytest.raises(ModelFormatError, match=r"modes\[0\]\.constraint\.type.*'spring'"):
        ContactMonitor(TaskModel((unknown,)))
    with pytest.raises(ValueError, match="jacobian: expected 'twist' or 'euler', got 'quat'"):
        ContactMonitor(model, jacobian="quat")
    with pytest.raises(ValueError, match="window: expected an integer >= 1, got 2.5"):
        ContactMonitor(model, window=2.5)
    with pytest.raises(ValueError, match="force_threshold: expected a positive number, got -1"):
        ContactMonitor(model, force_threshold=-1)
    with pytest.raises(ValueError, match="hold_time: expected a number >= 0, got nan"):
        ContactMonitor(model, hold_time=float("nan"))
