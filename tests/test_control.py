"""Admittance against its analytic response, limits under arbitrary input, desired-wrench signs,
trajectory following, and a closed loop against a simulated cable."""

import math
from dataclasses import replace

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays
from scipy.spatial.transform import Rotation

from contactlearn import geometry as g
from contactlearn.control import (
    PAPER_ALPHA,
    AdmittanceController,
    ConstraintAwareController,
    TrajectoryFollower,
)
from contactlearn.monitor import ContactMonitor
from contactlearn.synthetic import (
    CABLE_PIVOT_0,
    CABLE_PIVOT_1,
    CABLE_RADIUS_0,
    cable_model,
    rake_model,
    rake_stream,
)

T_OBJECT_IN_TCP = g.pose_from_rotation_translation(
    Rotation.from_rotvec([0.0, 0.2, 0.0]).as_matrix(), [0.0, 0.01, 0.12]
)


def critically_damped_step(amplitude, omega, t):
    return amplitude * (1.0 - (1.0 + omega * t) * np.exp(-omega * t))


def run_admittance(controller, start, target, wrench, dt, steps):
    controller.reset(start)
    return np.array([controller.step(target, wrench, dt) for _ in range(steps)])


# --- admittance ------------------------------------------------------------------------------


def overdamped_step(amplitude, omega, zeta, t):
    root = math.sqrt(zeta**2 - 1.0)
    r1, r2 = omega * (-zeta + root), omega * (-zeta - root)
    return amplitude * (1.0 - (r2 * np.exp(r1 * t) - r1 * np.exp(r2 * t)) / (r2 - r1))


@pytest.mark.parametrize("dt", [0.001, 0.002, 0.004])
def test_admittance_matches_critically_damped_step_response_at_any_rate(dt):
    adm = AdmittanceController(mass=[5, 5, 5, 0.05, 0.05, 0.05], damping_ratio=1.0)
    start = g.pose_from_rotation_translation(Rotation.from_rotvec([0.3, 0, 0.5]).as_matrix(), [0.1, 0.2, 0.3])
    offset = np.array([0.05, 0.0, 0.0])  # along the TCP's own x axis
    target = start.copy()
    target[:3, 3] += start[:3, :3] @ offset
    poses = run_admittance(adm, start, target, np.zeros(6), dt, int(1.0 / dt))
    t = dt * np.arange(1, len(poses) + 1)
    local = np.einsum("ji,nj->ni", start[:3, :3], poses[:, :3, 3] - start[:3, 3])
    omega = math.sqrt(250.0 / 5.0)
    assert np.allclose(local[:, 0], critically_damped_step(0.05, omega, t), atol=1e-9)
    assert np.allclose(local[:, 1:], 0.0, atol=1e-12)


def test_default_admittance_is_overdamped_with_the_analytic_response():
    target = g.pose_from_rotation_translation(np.eye(3), [0.0, 0.0, 0.03])
    z = run_admittance(AdmittanceController(), np.eye(4), target, np.zeros(6), 0.002, 1500)
    t = 0.002 * np.arange(1, 1501)
    expected = overdamped_step(0.03, math.sqrt(550.0 / 10.0), 1.5, t)  # z: K = 550, M = 10
    assert np.allclose(z[:, 2, 3], expected, atol=1e-9)
    assert np.all(np.diff(z[:, 2, 3]) >= 0)  # no overshoot


def test_admittance_underdamped_and_force_responses():
    zeta, K, M = 0.2, 250.0, 5.0
    D = 2 * zeta * math.sqrt(K * M)
    adm = AdmittanceController(mass=[M, M, M, 0.05, 0.05, 0.05], damping=[D, D, D, 1, 1, 1])
    target = g.pose_from_rotation_translation(np.eye(3), [0.02, 0.0, 0.0])
    x = run_admittance(adm, np.eye(4), target, np.zeros(6), 0.002, 500)[:, 0, 3]
    t = 0.002 * np.arange(1, 501)
    w = math.sqrt(K / M)
    wd = w * math.sqrt(1 - zeta**2)
    decay = np.exp(-zeta * w * t)
    analytic = 0.02 * (1 - decay * (np.cos(wd * t) + zeta * w / wd * np.sin(wd * t)))
    assert np.allclose(x, analytic, atol=1e-9)
    # An external push of 5 N along y gives way by F/K = 2 cm, critically damped.
    critical = AdmittanceController(mass=[5, 5, 5, 0.05, 0.05, 0.05], damping_ratio=1.0)
    y = run_admittance(critical, np.eye(4), np.eye(4), [0, 5.0, 0, 0, 0, 0], 0.002, 1000)[:, 1, 3]
    assert np.allclose(y, critically_damped_step(5.0 / 250.0, w, 0.002 * np.arange(1, 1001)), atol=1e-9)


def test_admittance_rotation_follows_analytic_response_for_small_angles():
    target = g.pose_from_rotation_translation(Rotation.from_rotvec([0, 0, 0.01]).as_matrix(), np.zeros(3))
    critical = AdmittanceController(mass=[5, 5, 5, 0.05, 0.05, 0.05], damping_ratio=1.0)
    poses = run_admittance(critical, np.eye(4), target, np.zeros(6), 0.002, 300)
    angle = Rotation.from_matrix(poses[:, :3, :3]).as_rotvec()[:, 2]
    t = 0.002 * np.arange(1, 301)
    assert np.allclose(angle, critically_damped_step(0.01, math.sqrt(20 / 0.05), t), atol=1e-7)


def test_admittance_desired_wrench_offsets_the_equilibrium():
    F_d = np.array([0.0, 0.0, -11.0, 0.0, 0.0, 0.0])
    adm = AdmittanceController(mass=[5, 5, 5, 0.05, 0.05, 0.05], damping_ratio=1.0)
    adm.reset(np.eye(4))
    for _ in range(2000):
        z = adm.step(np.eye(4), np.zeros(6), 0.002, F_d)
    assert z[2, 3] == pytest.approx(11.0 / 550.0, abs=1e-9)  # x = x_d - K^-1 F_d


def test_admittance_construction_errors():
    with pytest.raises(ValueError, match=r"stiffness: expected 6 finite numbers > 0"):
        AdmittanceController(stiffness=[1, 2, 3])
    with pytest.raises(ValueError, match=r"mass: expected 6 finite numbers > 0"):
        AdmittanceController(mass=[1, 1, 1, 1, 1, 0])
    with pytest.raises(RuntimeError, match=r"call reset"):
        AdmittanceController().step(np.eye(4), np.zeros(6), 0.002)


# --- limits under arbitrary input ------------------------------------------------------------

anything = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True),
    st.floats(-1e3, 1e3),
)
wrenches = arrays(np.float64, 6, elements=anything)
dts = st.one_of(st.floats(allow_nan=True, allow_infinity=True), st.floats(1e-4, 0.1))


@st.composite
def targets(draw):
    kind = draw(st.sampled_from(["pose", "junk", "shape"]))
    if kind == "shape":
        return np.eye(3)
    offset = draw(arrays(np.float64, 3, elements=anything))
    rotvec = draw(arrays(np.float64, 3, elements=st.floats(-4, 4)))
    T = g.pose_from_rotation_translation(Rotation.from_rotvec(rotvec).as_matrix(), offset)
    if kind == "junk":
        T[draw(st.integers(0, 3)), draw(st.integers(0, 3))] = draw(anything)
    return T


ADMITTANCE = AdmittanceController()


@settings(max_examples=60, deadline=None)
@given(st.lists(st.tuples(targets(), wrenches, wrenches, dts), min_size=1, max_size=6))
def test_admittance_limits_hold_whatever_the_input(steps):
    adm = ADMITTANCE
    adm.reset(np.eye(4))
    limit = adm.velocity_limit
    for target, wrench, wrench_d, dt in steps:
        before = adm.pose
        after = adm.step(target, wrench, dt, wrench_d)
        assert np.all(np.isfinite(after))
        assert np.allclose(after[:3, :3].T @ after[:3, :3], np.eye(3), atol=1e-9)
        assert np.all(np.abs(adm.velocity) <= limit + 1e-12)
        used = min(dt, adm.max_dt) if np.isfinite(dt) and dt > 0 else 0.0
        step = np.abs(before[:3, :3].T @ (after[:3, 3] - before[:3, 3]))
        assert np.all(step <= limit[:3] * used + 1e-12)
        turn = Rotation.from_matrix(before[:3, :3].T @ after[:3, :3]).magnitude()
        assert turn <= np.linalg.norm(limit[3:]) * used + 1e-9


RAKE_CONTROLLER = ConstraintAwareController(rake_model(), T_OBJECT_IN_TCP, alpha=4.0, alpha_next=6.0)
RAKE_POSE = rake_stream().poses[600]


@settings(max_examples=50, deadline=None)
@given(st.lists(st.tuples(targets(), wrenches, dts), min_size=1, max_size=6))
def test_controller_never_raises_and_keeps_its_limits(samples):
    controller = RAKE_CONTROLLER
    controller.reset()
    good = RAKE_POSE @ g.invert_pose(T_OBJECT_IN_TCP)
    controller.step(good, np.array([0, 0, 6.0, 0, 0, 0]), 0.002)
    for T_tcp, wrench, dt in samples:
        out = controller.step(T_tcp, wrench, dt)
        assert np.all(np.abs(out.wrench_target) <= controller.wrench_limit)
        assert out.pose_target is not None and np.all(np.isfinite(out.pose_target))
        admittance = controller.admittance
        assert np.all(np.abs(admittance.velocity) <= admittance.velocity_limit)


def test_controller_construction_errors():
    model = cable_model()
    with pytest.raises(ValueError, match="same model"):
        ConstraintAwareController(model, T_OBJECT_IN_TCP, monitor=ContactMonitor(cable_model()))
    euler = ContactMonitor(model, jacobian="euler")
    with pytest.raises(ValueError, match="desired wrench needs jacobian='twist'"):
        ConstraintAwareController(model, T_OBJECT_IN_TCP, monitor=euler)
    ConstraintAwareController(model, T_OBJECT_IN_TCP, monitor=euler, desired_wrench=False)
    with pytest.raises(ValueError, match=r"T_object_in_tcp: expected a homogeneous transform with shape"):
        ConstraintAwareController(model, np.eye(3))
    rotation_block = "T_object_in_tcp: expected a rotation block"
    with pytest.raises(ValueError, match=rotation_block):
        ConstraintAwareController(model, np.zeros((4, 4)))
    with pytest.raises(ValueError, match=rotation_block):
        ConstraintAwareController(model, np.diag([2.0, 2.0, 2.0, 1.0]))  # scaled
    with pytest.raises(ValueError, match=rotation_block):
        ConstraintAwareController(model, np.diag([1.0, 1.0, -1.0, 1.0]))  # a reflection
    with pytest.raises(ValueError, match="T_object_in_tcp: expected real numbers, got complex"):
        ConstraintAwareController(model, np.eye(4) + 1e-3j)
    with pytest.raises(ValueError, match="T_object_in_tcp: expected finite values"):
        ConstraintAwareController(model, np.full((4, 4), np.nan))
    with pytest.raises(ValueError, match="approach_distance: expected a positive number"):
        ConstraintAwareController(model, T_OBJECT_IN_TCP, approach_distance=0.0)


def test_controller_waits_for_a_valid_pose_before_commanding():
    controller = ConstraintAwareController(cable_model(), T_OBJECT_IN_TCP)
    out = controller.step(np.full((4, 4), np.nan), np.zeros(6), 0.002)
    assert out.pose_target is None and not out.estimate.valid
    assert np.array_equal(out.wrench_target, np.zeros(6))


# --- desired wrench --------------------------------------------------------------------------


def tcp_sample(T_object, wrench_object):
    T_tcp = T_object @ g.invert_pose(T_OBJECT_IN_TCP)
    return T_tcp, g.wrench_object_to_tcp(wrench_object, T_tcp, T_OBJECT_IN_TCP)


def unit(v):
    return v / np.linalg.norm(v)


def test_cable_desired_wrench_keeps_the_cable_taut_and_approaches_the_front_pivot():
    model = cable_model()
    controller = ConstraintAwareController(model, T_OBJECT_IN_TCP, alpha=12.0, alpha_next=6.0)
    plug = model.modes[1].trajectory_poses[20]
    tension = 12.0 * unit(CABLE_PIVOT_0 - plug[:3, 3])
    T_tcp, wrench_tcp = tcp_sample(plug, np.concatenate([tension, np.zeros(3)]))
    out = controller.step(T_tcp, wrench_tcp, 0.002)
    assert out.mode == "radius_1"
    desired = g.wrench_tcp_to_object(out.wrench_target, T_tcp, T_OBJECT_IN_TCP)
    # The cable should pull toward pivot 0 with 12 N (so the robot pulls outward), and toward
    # pivot 1 with 6 N: pre-tension for when it hooks there.
    expected = 12.0 * unit(CABLE_PIVOT_0 - plug[:3, 3]) + 6.0 * unit(CABLE_PIVOT_1 - plug[:3, 3])
    assert np.allclose(desired[:3], expected, atol=1e-9)
    assert np.allclose(desired[3:], 0.0, atol=1e-9)  # position-only: no torque at the plug
    ablation = ConstraintAwareController(model, T_OBJECT_IN_TCP, desired_wrench=False)
    assert np.array_equal(ablation.step(T_tcp, wrench_tcp, 0.002).wrench_target, np.zeros(6))


def rake_desired_wrench(sample, **options):
    model, stream = rake_model(), rake_stream()
    controller = ConstraintAwareController(model, T_OBJECT_IN_TCP, alpha=4.0, alpha_next=6.0, **options)
    i = np.flatnonzero(stream.modes == 1)[sample]
    T_tcp, wrench_tcp = tcp_sample(stream.poses[i], stream.wrenches[i])
    out = controller.step(T_tcp, wrench_tcp, 0.002)
    assert out.mode == "line_on_plane_1"
    return g.wrench_tcp_to_object(out.wrench_target, T_tcp, T_OBJECT_IN_TCP)


def test_rake_desired_wrench_presses_down_and_near_the_border_toward_it():
    # External wrench wanted: the table pushing up (keep), near the border also the border
    # pushing back (-y, approach); far from it (30 cm) the approach term is off.
    near, far = rake_desired_wrench(-10), rake_desired_wrench(100)
    assert near[2] > 3.0 and near[1] < -3.0
    assert far[:2] == pytest.approx([0.0, 0.0], abs=1e-9) and far[2] == pytest.approx(4.0, rel=1e-3)
    always = rake_desired_wrench(100, approach_distance=None)  # the paper: no fading
    assert always[1] < -3.0


def test_contacts_the_demonstration_keeps_are_kept():
    rake = ConstraintAwareController(rake_model(), T_OBJECT_IN_TCP)
    cable = ConstraintAwareController(cable_model(), T_OBJECT_IN_TCP)
    assert rake.kept_contacts == [[], [], [1]]  # pressed into the border, still on the table
    assert cable.kept_contacts == [[], [], []]  # over pivot 1, the cable leaves pivot 0's sphere


def test_wrench_limit_clips_the_desired_wrench():
    controller = ConstraintAwareController(
        cable_model(), T_OBJECT_IN_TCP, alpha=500.0, wrench_limit=[10, 10, 10, 1, 1, 1]
    )
    plug = cable_model().modes[1].trajectory_poses[5]
    T_tcp, wrench_tcp = tcp_sample(plug, np.array([*(12.0 * unit(CABLE_PIVOT_0 - plug[:3, 3])), 0, 0, 0]))
    out = controller.step(T_tcp, wrench_tcp, 0.002)
    assert np.max(np.abs(out.wrench_target[:3])) == pytest.approx(10.0)
    assert np.all(np.abs(out.wrench_target[3:]) <= 1.0)


# --- trajectory following --------------------------------------------------------------------


def test_follower_enters_at_the_earliest_nearby_pose_then_advances_by_distance_and_timeout():
    model = cable_model()
    follower = TrajectoryFollower(model.modes, advance_distance=0.01, advance_timeout=0.5)
    positions = model.modes[1].trajectory_poses[:, :3, 3]
    near = positions[17] + 0.03 * (positions[17] - CABLE_PIVOT_0) / CABLE_RADIUS_0  # outward
    distance = np.linalg.norm(positions - near, axis=1)
    assert np.argmin(distance) == 17
    entry = int(np.argmax(distance <= distance[17] + 0.01))  # earliest within 1 cm of the closest
    assert entry < 17
    target = follower.target(1, near, 0.002)
    assert follower.index == entry and np.array_equal(target, model.modes[1].trajectory_poses[entry])
    follower.target(1, positions[entry], 0.002)  # within 1 cm: on to the first pose beyond it
    ahead = entry + 1 + np.argmax(np.linalg.norm(positions[entry + 1 :] - positions[entry], axis=1) >= 0.01)
    assert follower.index == ahead
    shown = model.modes[1].trajectory_t[ahead] - model.modes[1].trajectory_t[ahead - 1]
    assert shown < 0.5  # the demonstrator's time to the target, under the timeout
    for _ in range(int(shown / 0.002) + 1):  # far away and stuck: after that time it moves on
        follower.target(1, near + 1.0, 0.002)
    assert follower.index == ahead + 1
    follower.target(2, positions[-1], 0.002)  # mode change: closest pose of the new mode (0),
    second = model.modes[2].trajectory_poses[:, :3, 3]  # then on beyond 1 cm
    assert follower.index == np.argmax(np.linalg.norm(second - positions[-1], axis=1) >= 0.01)


def test_follower_waits_for_a_thinned_pose_as_long_as_the_demonstrator_took_at_most_the_timeout():
    model = cable_model()
    mode = model.modes[1]
    sparse = replace(mode, trajectory_t=mode.trajectory_t[::4], trajectory_poses=mode.trajectory_poses[::4])
    follower = TrajectoryFollower((model.modes[0], sparse), advance_distance=0.01, advance_timeout=0.5)
    follower.target(1, sparse.trajectory_poses[0, :3, 3], 0.002)
    index = follower.index
    waits = []
    for cap in (0.5, 0.01):
        follower = TrajectoryFollower((model.modes[0], sparse), advance_distance=0.01, advance_timeout=cap)
        follower.target(1, sparse.trajectory_poses[0, :3, 3], 0.002)
        steps = 0
        while follower.index == index:
            follower.target(1, sparse.trajectory_poses[0, :3, 3] + 1.0, 0.002)
            steps += 1
        waits.append(steps * 0.002)
    shown = sparse.trajectory_t[index] - sparse.trajectory_t[index - 1]
    assert waits[0] == pytest.approx(shown, abs=0.003) and waits[1] == pytest.approx(0.01, abs=0.003)


def test_follower_keeps_its_place_when_the_mode_it_went_on_into_is_detected():
    model = cable_model()
    follower = TrajectoryFollower(model.modes, advance_distance=0.01, advance_timeout=0.5)
    first, second = (m.trajectory_poses[:, :3, 3] for m in model.modes[1:])
    follower.target(1, first[-1], 0.002)
    for position in second[:20]:
        follower.target(1, position, 0.002)
    index = follower.index
    follower.target(2, second[19], 0.002)  # the monitor now sees radius_2: no jump back
    assert (follower.mode, follower.segment) == (2, 2) and follower.index >= index


def late_cable_model(lag=10, fit_max=0.001, early_pass=0):
    """The cable model as a segmentation gives it: radius_1's demonstration goes on for ``lag``
    poses after the cable hooked onto pivot 1 (they are radius_2's first ones), and radius_2's
    fit says how closely its constraint holds (``fit_max`` [m]). ``early_pass``: it starts with
    that many poses by the hook point (a sweep that passed by without hooking)."""
    model = cable_model()
    first, second = model.modes[1:]
    poses = [first.trajectory_poses[-early_pass - 1 : -1]] if early_pass else []
    poses += [first.trajectory_poses, second.trajectory_poses[1 : lag + 1]]
    poses = np.concatenate(poses)
    late = replace(first, trajectory_poses=poses, trajectory_t=0.05 * np.arange(len(poses)))
    return replace(model, modes=(model.modes[0], late, replace(second, fit={**second.fit, "max": fit_max})))


def test_the_handoff_is_where_the_next_constraint_began_to_hold_on_the_final_approach():
    model = late_cable_model(early_pass=5)
    hooked = 5 + len(cable_model().modes[1].trajectory_poses) - 1  # the hook point
    follower = TrajectoryFollower(model.modes)
    second = model.modes[2]
    h = np.abs(second.constraint.residuals(second.params, model.modes[1].trajectory_poses)).max(axis=1)
    assert (h[:5] <= 0.001).all() and h[5] > 0.03  # passed by the hook point, then went away
    expected = 5 + int(np.argmax(h[5:] <= 0.001))
    assert hooked - 10 <= expected <= hooked  # within 1 mm of pivot 1's sphere (tangent there)
    assert follower.handoffs == [
        len(model.modes[0].trajectory_poses) - 1,
        expected,
        len(second.trajectory_poses) - 1,
    ]
    exact = TrajectoryFollower(replace(model, modes=(*model.modes[:2], replace(second, fit={}))).modes)
    assert exact.handoffs[1] == len(model.modes[1].trajectory_poses) - 1  # no fit: its last pose


@pytest.mark.parametrize("slack", [False, True])
def test_follower_back_in_an_earlier_contact_aims_where_it_made_the_next_not_at_a_replay(slack):
    """A cable lifted off pivot 1 while working around it: taut around pivot 0 again (``slack``:
    after a moment of free space), where the first sweep passes close by. The target is where
    the cable hooked, aimed at for the timeout per centimetre of the way, then on along the
    demonstration; not the sweep replayed."""
    model = late_cable_model()
    follower = TrajectoryFollower(model.modes, advance_distance=0.01, advance_timeout=0.5)
    first, second = (m.trajectory_poses[:, :3, 3] for m in model.modes[1:])
    follower.target(1, first[-1], 0.002)
    for position in second[10:40]:
        follower.target(2, position, 0.002)
    assert (follower.mode, follower.segment) == (2, 2)
    passing = first[len(first) // 3]  # on the first sweep, far from where it hooked
    handoff = follower.handoffs[1]
    way = np.linalg.norm(passing - first[handoff])
    assert way > 0.05
    if slack:
        follower.target(0, passing, 0.002)
    target = follower.target(1, passing, 0.002)
    assert (follower.mode, follower.segment, follower.index) == (1, 1, handoff)
    assert np.array_equal(target, model.modes[1].trajectory_poses[handoff])
    steps = 0
    while follower.index == handoff:  # not reached: the timeout per cm of the way
        follower.target(1, passing, 0.002)
        steps += 1
    assert steps * 0.002 == pytest.approx(0.5 * way / 0.01, abs=0.003)
    assert (follower.segment, follower.index) == (1, handoff + 1)
    for position in first[handoff + 1 :]:  # there: on along the demonstration, into radius_2's
        follower.target(1, position, 0.002)
    assert follower.segment == 2
    fresh = TrajectoryFollower(model.modes, advance_distance=0.01, advance_timeout=0.5)
    fresh.target(1, passing, 0.002)  # entering the mode for the first time: where it passes
    assert np.linalg.norm(first[fresh.index] - passing) < 0.02


def test_follower_back_in_free_space_enters_the_approach_where_the_object_is():
    """Lifted off the table mid-stroke: the target is the approach's demonstrated pose closest
    to the object (not a handoff: free space has no contact to make again but the next one),
    and touching down again enters the stroke where the object is."""
    model = rake_model()
    follower = TrajectoryFollower(model.modes, advance_distance=0.01, advance_timeout=0.5)
    approach = model.modes[0].trajectory_poses[:, :3, 3]
    stroke = model.modes[1].trajectory_poses[:, :3, 3]
    middle = len(stroke) // 2
    for position in stroke[: middle + 1]:
        follower.target(1, position, 0.002)
    assert follower.segment == 1 and abs(follower.index - middle) <= 3
    lifted = stroke[middle] + [0.0, 0.0, 0.05]
    target = follower.target(0, lifted, 0.002)
    closest = np.linalg.norm(approach - lifted, axis=1).min()
    assert (follower.mode, follower.segment) == (0, 0)
    assert np.linalg.norm(target[:3, 3] - lifted) <= closest + 0.01
    follower.target(1, stroke[middle + 5], 0.002)
    assert (follower.mode, follower.segment) == (1, 1) and abs(follower.index - (middle + 5)) <= 3


def test_follower_goes_on_along_the_next_modes_demonstration_then_holds():
    model = cable_model()
    follower = TrajectoryFollower(model.modes, advance_distance=0.01, advance_timeout=0.5)
    first, second = (m.trajectory_poses[:, :3, 3] for m in model.modes[1:])
    follower.target(1, first[-1], 0.002)  # at the end of radius_1's demonstration: on along
    ahead = np.argmax(np.linalg.norm(second - first[-1], axis=1) >= 0.01)  # radius_2's
    assert (follower.mode, follower.segment, follower.index) == (1, 2, ahead)
    for position in second:
        follower.target(1, position, 0.002)
    assert (follower.mode, follower.segment, follower.index) == (1, 2, len(second) - 1)


# --- closed loop -----------------------------------------------------------------------------


def cable_force(plug, stiffness=3000.0):
    """A cable around pivot 0: pulls the plug back when stretched past its length."""
    offset = plug - CABLE_PIVOT_0
    stretch = np.linalg.norm(offset) - CABLE_RADIUS_0
    return -stiffness * max(stretch, 0.0) * unit(offset)


def run_cable_loop(*, stretch, alpha_next=6.0, desired_wrench=True, steps=1000, dt=0.002):
    """The controller on an ideal position-controlled robot (it goes where commanded) holding
    the plug on the cable; the plug starts on the demonstrated arc, stretched by ``stretch``."""
    model = cable_model()
    controller = ConstraintAwareController(
        model,
        T_OBJECT_IN_TCP,
        alpha=PAPER_ALPHA["cable"][0],
        alpha_next=alpha_next,
        desired_wrench=desired_wrench,
    )
    start = model.modes[1].trajectory_poses[5].copy()
    start[:3, 3] = CABLE_PIVOT_0 + (CABLE_RADIUS_0 + stretch) * unit(start[:3, 3] - CABLE_PIVOT_0)
    T_tcp = start @ g.invert_pose(T_OBJECT_IN_TCP)
    tensions, modes = [], []
    for _ in range(steps):
        force = cable_force((T_tcp @ T_OBJECT_IN_TCP)[:3, 3])
        wrench_tcp = g.wrench_object_to_tcp(np.concatenate([force, np.zeros(3)]), T_tcp, T_OBJECT_IN_TCP)
        out = controller.step(T_tcp, wrench_tcp, dt)
        T_tcp = out.pose_target
        tensions.append(np.linalg.norm(force))
        modes.append(out.mode)
    return np.array(tensions), modes, controller


def test_closed_loop_keeps_the_cable_taut_along_the_arc_and_the_ablation_does_not():
    tensions, modes, controller = run_cable_loop(stretch=0.004)  # starts taut, 12 N
    assert modes.count("radius_1") == len(modes)
    # alpha = 12 N, plus the pre-tension toward the front pivot (6 N, partly along the cable)
    assert 12.0 < np.median(tensions[250:]) < 18.5
    # It moves along the demonstrated arc, slowly: the front pivot's pre-tension has a
    # tangential part (6 N sin(angle)) that the 1 cm look-ahead (250 N/m: 2.5 N) must beat.
    assert controller.follower.index >= 10
    slack, slack_modes, _ = run_cable_loop(stretch=0.004, desired_wrench=False)
    assert np.median(slack[250:]) < 3.0 and slack_modes[-1] == "free_space"


def test_closed_loop_pulls_a_slack_cable_taut():
    """The approach term makes the contact; it must beat the free-space threshold (6 N)
    against the environment's compliance, so alpha_next = 8 N here."""
    tensions, modes, _ = run_cable_loop(stretch=-0.008, alpha_next=8.0)
    assert modes[0] == "free_space" and modes[-1] == "radius_1"
    assert 12.0 < np.median(tensions[500:]) < 20.5
