"""``contactlearn ros`` against a real ROS master: the real bag played with ``rosbag play
--clock`` gives the modes ``replay`` gives; a lost wrench stream falls back within the stale
timeout and a restarted one recovers; settings come from flags, ROS parameters, the task or the
model. Skipped, saying why, where Debian's ROS 1 is not installed."""

from __future__ import annotations

import os
import re
import subprocess
import time
from pathlib import Path

import numpy as np
import pytest

from contactlearn.cli import build_parser, main
from contactlearn.ros import INSTALL_HINT, ros_available

pytestmark = pytest.mark.skipif(not ros_available(), reason=f"ROS 1 not installed ({INSTALL_HINT})")

BAG = "bags/cable_threading_online.bag"


@pytest.fixture(scope="module")
def ros(tmp_path_factory):
    """A private roscore on a free port, and this process as a ROS node (to watch the node)."""
    from contactlearn.ros import import_rospy
    from contactlearn.ros.master import start_master

    folder = tmp_path_factory.mktemp("ros")
    saved = dict(os.environ)
    master = start_master(folder / "log")
    os.environ.update(master.env)
    rospy = import_rospy()
    rospy.init_node("contactlearn_test", anonymous=True, disable_signals=True)
    yield master, folder
    rospy.signal_shutdown("tests done")
    master.stop()
    os.environ.clear()
    os.environ.update(saved)


def wait_until(condition, timeout: float, what: str) -> None:
    deadline = time.monotonic() + timeout
    while not condition():
        if time.monotonic() > deadline:
            pytest.fail(f"timed out waiting for {what}")
        time.sleep(0.05)


def connected(recorder_subscribers) -> bool:
    return all(s.get_num_connections() > 0 for s in recorder_subscribers)


def test_the_bag_played_with_its_clock_through_the_node_gives_the_replays_modes(ros, data_dir: Path):
    import rosgraph

    from contactlearn.bags import load_object_to_tcp, read_wrench_recording, replay_recording
    from contactlearn.demonstration import load_demo
    from contactlearn.pipeline import fit_task
    from contactlearn.ros.bench import Recorder, start_node, stop_node

    master, folder = ros
    model = fit_task([load_demo(data_dir / "demos" / "plug_threading_1.csv")]).model
    model_path = folder / "plug_threading_1.json"
    model.save(model_path)
    spec = f"{data_dir / 'object_to_tcp.json'}:cable"
    recording = read_wrench_recording(data_dir / BAG)
    expected = replay_recording(recording, model, load_object_to_tcp(spec)).mode
    recorder = Recorder()
    subscribers = recorder.subscribe()
    node = start_node(model_path, spec, master.env, folder / "bag_node.out", "--use-sim-time")
    try:
        wait_until(lambda: connected(subscribers), 60, "the node's outputs")
        play = ["rosbag", "play", "--clock", "-q", "-d", "1", str(data_dir / BAG)]
        subprocess.run(
            play, env=master.env, check=True, timeout=60, stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL
        )
        wait_until(lambda: len(recorder.modes) >= len(expected), 20, "an answer to every wrench")
    finally:
        stop_node(node)
        rosgraph.Master("/contactlearn_test").deleteParam("/use_sim_time")
    bag_stamps = recording.t + recording.t0_ns * 1e-9
    stamps, modes = np.asarray(recorder.wrench_stamps), np.asarray(recorder.modes)
    assert len(modes) == len(stamps)  # the outputs of each answer, in order
    nearest = np.clip(np.searchsorted(bag_stamps, stamps), 1, len(bag_stamps) - 1)
    gap = np.minimum(abs(stamps - bag_stamps[nearest]), abs(stamps - bag_stamps[nearest - 1]))
    answer = gap < 1e-6
    # every wrench answered once, stamped with its stamp; anything else can only be the watchdog
    # saying the stream went silent for the stale timeout, which a machine that starves the
    # node of a core for that long makes true (a fallback, free space)
    assert answer.sum() == len(expected) == 1774
    assert np.allclose(stamps[answer], bag_stamps, atol=1e-6)
    assert (~answer).sum() <= 2 and set(modes[~answer]) <= {"free_space"}
    agreement = np.mean(modes[answer] == expected)
    assert agreement >= 0.99, f"{agreement:.4f} of the modes as replay"
    assert set(expected) == {"free_space", "radius_2"}  # both outcomes occur: the check can fail


def test_a_lost_wrench_stream_falls_back_within_the_stale_timeout_and_recovers(ros):
    from contactlearn.bags import load_object_to_tcp
    from contactlearn.model import TaskModel
    from contactlearn.online import OnlineLoop
    from contactlearn.ros.bench import Recorder, StreamPublisher, start_node, stop_node, write_synthetic_task
    from contactlearn.synthetic import cable_stream

    master, folder = ros
    model, spec, T_tcp, wrench_tcp = write_synthetic_task(folder / "stale")
    truth = cable_stream().modes
    recorder = Recorder()
    subscribers = recorder.subscribe()
    publisher = StreamPublisher()
    log = folder / "stale_node.out"
    node = start_node(model, spec, master.env, log, "--pose-topic", "/tcp_pose", "--stale-timeout", "0.05")
    try:
        publisher.wait_for_node(60)
        wait_until(lambda: connected(subscribers), 60, "the node's outputs")
        # 200 Hz: on a loaded machine a 500 Hz stream can queue up in the node for longer
        # than the pause, which then never looks like one (the latency is the benchmark's)
        first, second = slice(300, 1300, 2), slice(1300, 1800, 2)  # taut around pivot 0, 1
        publisher.stream(T_tcp[first], wrench_tcp[first], 200.0)
        last = publisher.stamps[-1]
        time.sleep(0.5)  # the publisher is gone
        publisher.stream(T_tcp[second], wrench_tcp[second], 200.0)
        n = len(publisher.stamps) + 1
        wait_until(lambda: min(len(recorder.modes), len(recorder.wrench_stamps)) >= n, 20, "every answer")
    finally:
        stop_node(node)
    stamps = np.asarray(recorder.wrench_stamps)
    targets = np.asarray(recorder.wrench_targets)
    assert len(recorder.modes) == len(stamps)  # nothing lost on one topic only
    during_pause = np.flatnonzero((stamps > last) & (stamps < publisher.stamps[500]))
    assert len(during_pause) == 1  # fell back once, said once
    fallback = during_pause[0]
    assert stamps[fallback] - last < 0.5  # in the pause
    assert recorder.modes[fallback] == "free_space" and not targets[fallback].any()
    assert recorder.modes[fallback - 1] in ("radius_1", "radius_2")  # in contact until then
    after = recorder.modes[fallback + 1 :]
    assert after[0] == "free_space"  # the first sample after the gap: a clock jump, refused
    # the answers are the online loop's on the same stamps (the pose topic may lag by a sample)
    loop = OnlineLoop(TaskModel.load(model), load_object_to_tcp(spec))
    samples = zip(publisher.stamps, T_tcp[300:1800:2], wrench_tcp[300:1800:2], strict=True)
    expected = [loop.step(t, T, w).mode for t, T, w in samples]
    published = set(publisher.stamps)
    answers = [mode for mode, stamp in zip(recorder.modes, stamps, strict=True) if stamp in published]
    agreement = np.mean(np.asarray(answers) == expected)
    assert agreement >= 0.99, f"{agreement:.4f} of the answers as the loop's"
    assert expected[-1] == answers[-1] == "radius_2" and truth[1799] == 2
    text = log.read_text()
    # said once in the pause, then recovered (a first wrench that beats the first pose, or a
    # pose that lags on a loaded machine, also falls back, saying why, and recovers)
    events = [line for line in text.splitlines() if "falling back" in line or "recovered" in line]
    lost = next(line for line in events if "no wrench sample for" in line)
    assert "recovered" in events[events.index(lost) + 1]
    silence = float(re.search(r"no wrench sample for (\d+) ms", lost).group(1))
    assert 50 <= silence <= 50 + 100, f"fell back {silence:.0f} ms after the last wrench came in"


def test_poses_and_transforms_go_through_messages_unchanged():
    from geometry_msgs.msg import PoseStamped, TransformStamped, WrenchStamped
    from scipy.spatial.transform import Rotation

    from contactlearn.ros.convert import (
        fill_pose,
        fill_transform,
        fill_wrench,
        pose_from_transform,
        wrench_from_msg,
    )

    T = np.eye(4)
    T[:3, :3] = Rotation.from_rotvec([0.4, -0.2, 1.3]).as_matrix()
    T[:3, 3] = [0.3, -0.1, 0.7]
    pose, transform, wrench = PoseStamped(), TransformStamped(), WrenchStamped()
    fill_pose(pose.pose, T)
    fill_transform(transform.transform, T)
    fill_wrench(wrench.wrench, np.arange(6.0))
    assert np.allclose(pose_from_transform(pose.pose.position, pose.pose.orientation), T, atol=1e-12)
    t = transform.transform
    assert np.allclose(pose_from_transform(t.translation, t.rotation), T, atol=1e-12)
    assert np.array_equal(wrench_from_msg(wrench.wrench), np.arange(6.0))


class FakeRospy:
    """has_param / get_param / set_param over a dict, as rospy's private parameters."""

    def __init__(self, params):
        self.params = dict(params)

    def has_param(self, name):
        return name in self.params

    def get_param(self, name, default=None):
        return self.params.get(name, default)

    def set_param(self, name, value):
        self.params[name] = value


def test_settings_come_from_the_flag_else_the_parameter_else_the_task_else_the_model():
    from contactlearn.cli.ros import _settings
    from contactlearn.synthetic import rake_model

    model = rake_model()  # stores 1.4 N / 6
    args = build_parser().parse_args(["ros", "-m", "m.json", "--object-to-tcp", "t.json", "--window", "12"])
    fake = FakeRospy({"~window": 30, "~alpha": 7.5, "~force_threshold": 2})
    settings = _settings(fake, model, args)
    assert (settings.window, settings.alpha, settings.force_threshold) == (12, 7.5, 2.0)
    assert settings.alpha_next == 6.0 and fake.params["~window"] == 12  # written back
    settings = _settings(FakeRospy({}), model.__class__(model.modes, monitor={"force_threshold": 3.0}), args)
    assert (settings.force_threshold, settings.window, settings.alpha) == (3.0, 12, 4.0)  # the model's
    args = build_parser().parse_args(["ros", "-m", "m.json", "--object-to-tcp", "t.json", "--task", "rake"])
    settings = _settings(FakeRospy({}), model, args)
    assert (settings.force_threshold, settings.window, settings.alpha) == (1.4, 6, 4.0)
    from contactlearn.errors import ContactLearnError

    with pytest.raises(ContactLearnError, match=r"ROS parameter ~window: expected an integer >= 1"):
        _settings(FakeRospy({"~window": 0}), model, args)


def test_without_a_master_the_node_says_so(tmp_path, capsys, monkeypatch):
    from contactlearn.ros.bench import write_synthetic_task
    from contactlearn.ros.master import free_port

    model, spec, _, _ = write_synthetic_task(tmp_path)
    monkeypatch.setenv("ROS_MASTER_URI", f"http://127.0.0.1:{free_port()}/")
    assert main(["ros", "-m", str(model), "--object-to-tcp", spec]) == 1
    err = capsys.readouterr().err
    assert err.startswith("error: no ROS master at http://127.0.0.1:") and err.count("\n") == 1


@pytest.mark.parametrize("task", ["cable", "rake"])
def test_the_simulated_robot_through_ros_does_what_it_does_in_process(ros, tmp_path, task):
    """A short episode (no perturbations) of ``contactlearn sim --ros`` (the robot in its own
    process, the node in another, through the master) against the same episode in process:
    6.5 s, to half a second after the first contact (at 5.6 s for the cable, 6.0 s for the
    rake), one lock-step round trip through ROS per 2 ms control step."""
    max_time = 6.5
    import json
    import sys

    from contactlearn.sim.demo_run import run_demo

    master, _ = ros
    out = tmp_path / "ros"
    command = [sys.executable, "-m", "contactlearn", "sim", "--ros", "--task", task, "--quick"]
    command += ["--max-time", str(max_time), "-o", str(out), "--plot", str(tmp_path / "episode.png")]
    done = subprocess.run(command, env=master.env, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr[-2000:]
    through_ros = json.loads((out / "metrics.json").read_text())
    in_process = run_demo(task, quick=True, max_time=max_time).metrics["constraint_aware"]
    assert through_ros["transport"] == "ros" and (tmp_path / "episode.png").stat().st_size > 10_000
    assert abs(through_ros["episode_s"] - in_process["episode_s"]) < 0.01
    assert abs(through_ros["detection_accuracy"] - in_process["detection_accuracy"]) <= 0.02
    assert through_ros["detection_accuracy"] > 0.9  # and it detects: the comparison has teeth
    assert through_ros["missed_transitions"] == 0 and through_ros["transition_latency_ms"] <= 50.0
    assert abs(through_ros["end_error_cm"] - in_process["end_error_cm"]) <= 1.0
