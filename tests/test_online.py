"""The online loop and the online contract: settings per task, the same answers as the monitor,
fallback and recovery, and property tests that no sequence of bad samples (NaN, Inf, complex,
reflections, clock jumps, stale stamps, huge steps) keeps the monitor or the controller from
recovering within one window of good samples, with their commands within their limits."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from contactlearn import geometry as g
from contactlearn.control import ConstraintAwareController
from contactlearn.monitor import ContactMonitor
from contactlearn.online import PAPER_SETTINGS, OnlineLoop, OnlineSettings, task_kind
from contactlearn.synthetic import cable_model, cable_stream, rake_model, rake_stream

T_OBJECT_IN_TCP = g.pose_from_rotation_translation(
    Rotation.from_rotvec([0.0, 0.2, 0.0]).as_matrix(), [0.0, 0.01, 0.12]
)
T_TCP_IN_OBJECT = g.invert_pose(T_OBJECT_IN_TCP)
STREAM = cable_stream()
TCP_POSES = STREAM.poses @ T_TCP_IN_OBJECT
WRENCH_TCP = g.wrench_object_to_tcp(STREAM.wrenches, TCP_POSES, T_OBJECT_IN_TCP)
CONTACT = 700  # a sample taut around pivot 0 (true mode 1), 400 samples after it began
FREE = 100  # a sample in free space


# --- settings --------------------------------------------------------------------------------


def test_paper_settings_per_task_and_the_models_free_space_rule():
    assert PAPER_SETTINGS["cable"].to_dict() == {
        "force_threshold": 6.0,
        "window": 8,
        "alpha": 12.0,
        "alpha_next": 6.0,
        "hysteresis": 0.1,
        "stale_timeout": 0.05,
        "desired_wrench": True,
    }
    rake = OnlineSettings.paper("rake")
    assert (rake.force_threshold, rake.window, rake.alpha, rake.alpha_next) == (1.4, 6, 4.0, 6.0)
    assert task_kind(cable_model().modes) == "cable" and task_kind(rake_model().modes) == "rake"
    assert task_kind(["free", "radius", "line_on_plane"]) == "rake"  # one surface is enough
    model = cable_model()
    stored = OnlineSettings.for_model(model)
    assert (stored.force_threshold, stored.window, stored.alpha) == (6.0, 8, 12.0)
    assert OnlineSettings.paper("cable").replace(window=20, alpha=None).window == 20
    with pytest.raises(ValueError, match="task: expected one of cable, rake, got 'plug'"):
        OnlineSettings.paper("plug")
    with pytest.raises(ValueError, match="stale_timeout: expected a positive number"):
        OnlineSettings.paper("cable").replace(stale_timeout=0.0)


# --- the loop --------------------------------------------------------------------------------


@pytest.mark.parametrize("control", [False, True])
def test_the_loop_answers_as_the_monitor_on_a_clean_stream(control):
    loop = OnlineLoop(cable_model(), T_OBJECT_IN_TCP, control=control)
    monitor = ContactMonitor(cable_model())
    for i in range(0, len(STREAM.t), 5):  # 100 Hz: every sample 10 ms after the last
        out = loop.step(STREAM.t[i], TCP_POSES[i], WRENCH_TCP[i])
        est = monitor.update(STREAM.poses[i], STREAM.wrenches[i], t=STREAM.t[i])
        assert out.valid and out.mode == est.mode and not out.event
        assert np.allclose(out.residuals, list(est.residuals.values()), atol=1e-9)
        assert (out.pose_target is not None) == control
    assert out.mode == "radius_2"


def test_a_stale_pose_falls_back_once_holds_position_then_recovers():
    loop = OnlineLoop(cable_model(), T_OBJECT_IN_TCP)
    for i in range(CONTACT - 20, CONTACT):
        out = loop.step(STREAM.t[i], TCP_POSES[i], WRENCH_TCP[i], pose_t=STREAM.t[i])
    assert out.mode == "radius_1" and np.linalg.norm(out.wrench_target) > 1.0
    held = TCP_POSES[CONTACT - 1]
    outs = [
        loop.step(STREAM.t[i], TCP_POSES[i], WRENCH_TCP[i], pose_t=STREAM.t[CONTACT - 1] - 0.06)
        for i in range(CONTACT, CONTACT + 5)
    ]
    assert [o.mode for o in outs] == ["free_space"] * 5 and not any(o.valid for o in outs)
    assert "stale timeout" in outs[0].reason and outs[0].event.startswith("falling back")
    assert not any(o.event for o in outs[1:])  # said once
    assert all(np.array_equal(o.pose_target, held) and not o.wrench_target.any() for o in outs)
    back = loop.step(STREAM.t[CONTACT + 5], TCP_POSES[CONTACT + 5], WRENCH_TCP[CONTACT + 5])
    assert back.valid and back.mode == "radius_1" and back.event.startswith("recovered")
    command = loop.controller.admittance.pose  # restarted from the measured pose
    step = np.linalg.norm(command[:3, 3] - TCP_POSES[CONTACT + 5][:3, 3])
    assert step <= np.linalg.norm(loop.controller.admittance.velocity_limit[:3]) * 0.002 + 1e-12


def test_a_lost_stream_falls_back_within_the_timeout_and_a_restarted_one_recovers():
    loop = OnlineLoop(cable_model(), T_OBJECT_IN_TCP)
    for i in range(CONTACT - 20, CONTACT):
        loop.step(STREAM.t[i], TCP_POSES[i], WRENCH_TCP[i])
    last = STREAM.t[CONTACT - 1]
    assert loop.check_stale(last + 0.04) is None
    lost = loop.check_stale(last + 0.051)
    assert lost is not None and lost.mode == "free_space" and "no wrench sample for 51 ms" in lost.event
    assert loop.check_stale(last + 0.2) is None  # said once
    first = loop.step(last + 1.0, TCP_POSES[CONTACT], WRENCH_TCP[CONTACT])
    assert not first.valid and "clock jump" in first.reason
    second = loop.step(last + 1.002, TCP_POSES[CONTACT + 1], WRENCH_TCP[CONTACT + 1])
    assert second.valid and second.mode == "radius_1" and second.event.startswith("recovered")


def test_one_absurd_stamp_costs_two_samples_not_every_later_one():
    for component in (ContactMonitor(cable_model()), OnlineLoop(cable_model(), T_OBJECT_IN_TCP)):
        valid = []
        for k, i in enumerate(range(CONTACT - 10, CONTACT + 10)):
            t = 1e20 if k == 10 else STREAM.t[i]
            if isinstance(component, ContactMonitor):
                out = component.update(STREAM.poses[i], STREAM.wrenches[i], t=t)
            else:
                out = component.step(t, TCP_POSES[i], WRENCH_TCP[i])
            valid.append(out.valid)
            assert k not in (10, 11) or "clock jump" in out.reason
        assert valid == [True] * 10 + [False, False] + [True] * 8
        assert out.mode == "radius_1"


def test_a_huge_dt_restarts_the_controllers_monitor_once():
    controller = ConstraintAwareController(cable_model(), T_OBJECT_IN_TCP)
    for i in range(CONTACT - 10, CONTACT):
        controller.step(TCP_POSES[i], WRENCH_TCP[i], 0.002)
    jump = controller.step(TCP_POSES[CONTACT], WRENCH_TCP[CONTACT], 1e20)
    assert not jump.estimate.valid and "clock jump" in jump.estimate.reason
    later = [controller.step(TCP_POSES[i], WRENCH_TCP[i], 0.002) for i in range(CONTACT + 1, CONTACT + 4)]
    assert all(o.estimate.valid and o.mode == "radius_1" for o in later)


def test_reflections_and_complex_poses_are_refused_as_poses():
    monitor = ContactMonitor(cable_model())
    pose = STREAM.poses[CONTACT].copy()
    reflected = pose.copy()
    reflected[:3, 2] *= -1.0  # R.T R = I, det -1
    out = monitor.update(reflected, STREAM.wrenches[CONTACT], t=0.0)
    assert not out.valid and "not a rigid motion" in out.reason
    out = monitor.update(pose + 1e-9j, STREAM.wrenches[CONTACT], t=0.002)
    assert not out.valid and "expected real numbers, got complex128" in out.reason
    out = monitor.update(pose.tolist(), (STREAM.wrenches[CONTACT] + 1j).tolist(), t=0.004)
    assert not out.valid and "expected numbers" in out.reason
    assert monitor.update(pose, STREAM.wrenches[CONTACT], t=0.006).valid


# --- property tests of the online contract ---------------------------------------------------

BAD_KINDS = ("nan", "inf", "reflection", "complex", "scaled", "jump", "back", "repeat", "huge", "shape")


def bad_sample(kind: str, i: int, t: float, last: float) -> tuple[np.ndarray, np.ndarray, float]:
    """(object pose, wrench at the object, t) of one bad sample of ``kind`` at stream index i,
    due at ``t``, the last stamp given being ``last``."""
    pose, wrench = STREAM.poses[i].copy(), STREAM.wrenches[i].copy()
    if kind == "nan":
        wrench[2] = math.nan
    elif kind == "inf":
        pose[0, 3] = math.inf
    elif kind == "reflection":
        pose[:3, 0] *= -1.0
    elif kind == "complex":
        pose = pose + 1e-3j
    elif kind == "scaled":
        pose[:3, :3] *= 1.5
    elif kind == "jump":
        t = 1e20
    elif kind == "back":
        t = -1e3
    elif kind == "repeat":
        t = last
    elif kind == "huge":
        wrench[0] = 1e7
    elif kind == "shape":
        wrench = wrench[:5]
    return pose, wrench, t


def good_samples(start: int, t0: float, count: int):
    for k in range(count):
        yield STREAM.poses[start + k], STREAM.wrenches[start + k], t0 + 0.002 * k


CABLE_MONITOR = ContactMonitor(cable_model())
bad_sequences = st.lists(st.sampled_from(BAD_KINDS), min_size=1, max_size=12)


@settings(max_examples=60, deadline=None)
@given(bad=bad_sequences, where=st.sampled_from([FREE, CONTACT]))
def test_the_monitor_recovers_within_one_window_of_good_samples(bad, where):
    monitor = CABLE_MONITOR
    monitor.reset()
    t = 0.0
    for pose, wrench, t in good_samples(where - 30, 0.0, 30):
        monitor.update(pose, wrench, t=t)
    last = t
    for k, kind in enumerate(bad):
        pose, wrench, last = bad_sample(kind, where, t + 0.002 * (k + 1), last)
        assert not monitor.update(pose, wrench, t=last).valid
    truth = STREAM.modes[where]
    answers = [
        monitor.update(pose, wrench, t=t_good)
        for pose, wrench, t_good in good_samples(where, t + 0.002 * (len(bad) + 1), 3 * monitor.window)
    ]
    # one window (plus the sample that shows a stamp jumping back from a glitch)
    first = next(k for k, e in enumerate(answers) if e.valid and e.mode_index == truth)
    assert first <= monitor.window
    assert all(e.valid and e.mode_index == truth for e in answers[first:])


RAKE = rake_stream()
RAKE_INDEX = 600
RAKE_TCP = RAKE.poses @ T_TCP_IN_OBJECT
RAKE_WRENCH_TCP = g.wrench_object_to_tcp(RAKE.wrenches, RAKE_TCP, T_OBJECT_IN_TCP)
RAKE_CONTROLLER = ConstraintAwareController(rake_model(), T_OBJECT_IN_TCP, alpha=4.0, alpha_next=6.0)
DTS = st.sampled_from([0.002, 0.0, -0.002, math.nan, math.inf, 1e20, 5.0])


@settings(max_examples=60, deadline=None)
@given(bad=bad_sequences, dts=st.lists(DTS, min_size=12, max_size=12))
def test_the_controller_recovers_with_its_commands_within_their_limits(bad, dts):
    controller = RAKE_CONTROLLER
    controller.reset()
    admittance = controller.admittance
    limit = admittance.velocity_limit
    samples = [(RAKE_TCP[i], RAKE_WRENCH_TCP[i], 0.002) for i in range(RAKE_INDEX - 30, RAKE_INDEX)]
    for kind, dt in zip(bad, dts, strict=False):
        pose, wrench, _ = bad_sample(kind, CONTACT, 0.0, 0.0)
        with np.errstate(invalid="ignore"):
            samples.append((pose @ T_TCP_IN_OBJECT, wrench, dt))
    n_before = len(samples)
    samples += [(RAKE_TCP[i], RAKE_WRENCH_TCP[i], 0.002) for i in range(RAKE_INDEX, RAKE_INDEX + 20)]
    previous = None
    outs = []
    for T_tcp, wrench, dt in samples:
        out = controller.step(T_tcp, wrench, dt)
        outs.append(out)
        assert np.all(np.abs(out.wrench_target) <= controller.wrench_limit)
        if out.pose_target is None:
            continue
        assert np.all(np.isfinite(out.pose_target))
        if previous is not None:
            step = np.abs(previous[:3, :3].T @ (out.pose_target[:3, 3] - previous[:3, 3]))
            assert np.all(step <= limit[:3] * admittance.max_dt + 1e-12)
            turn = Rotation.from_matrix(previous[:3, :3].T @ out.pose_target[:3, :3]).magnitude()
            assert turn <= np.linalg.norm(limit[3:]) * admittance.max_dt + 1e-9
        previous = out.pose_target
    good = outs[n_before:]
    truth = RAKE.modes[RAKE_INDEX]
    first = next(k for k, o in enumerate(good) if o.estimate.valid and o.estimate.mode_index == truth)
    assert first <= controller.monitor.window
    assert all(o.estimate.valid and o.estimate.mode_index == truth for o in good[first:])
