"""Replay: a bag with known contact phases through the monitor, as a function and via the CLI."""

from __future__ import annotations

import csv
import json
import re
from pathlib import Path

import numpy as np
import pytest
from test_bags import (
    KINDS,
    T0,
    BagContent,
    ns,
    shared_file,
    write_bag,
)

from contactlearn.bags import read_wrench_recording, replay_recording
from contactlearn.cli import main
from contactlearn.geometry import pose_from_rotation_translation, wrench_object_to_tcp
from contactlearn.model import TaskModel

# The object (a cable plug) held 16 cm below the TCP; the TCP circles slowly (1 cm radius).
T_OBJECT_IN_TCP = pose_from_rotation_translation(np.diag([1.0, -1.0, -1.0]), [0.01, -0.02, 0.16])
TCP_CENTER = np.array([0.3, 0.0, 0.36])
P_OBJECT = TCP_CENTER + np.array([0.01, 0.02, -0.16])  # object centre of the circle
# two pivots seen from the object in perpendicular directions: -x and -y
PIVOTS = {"radius_1": P_OBJECT + [-0.28, 0.0, 0.0], "radius_2": P_OBJECT + [0.0, -0.25, 0.0]}
PHASES = (("free_space", 0.0, 1.0), ("radius_1", 1.0, 2.0), ("radius_2", 2.0, 3.0))
TENSION, NOISE = 20.0, 0.2  # [N]
MARGIN = 0.02  # [s] (10 samples) around a phase change where the monitor may still be switching


def tcp_pose(t: np.ndarray) -> np.ndarray:
    """(N, 4, 4) TCP in base: tool down, circling 1 cm around TCP_CENTER at 1 rad/s."""
    offset = 0.01 * np.column_stack([np.cos(t), np.sin(t), np.zeros_like(t)])
    R = np.broadcast_to(np.diag([1.0, -1.0, -1.0]), (len(t), 3, 3))
    return pose_from_rotation_translation(R, TCP_CENTER + offset)


def phase_of(t: np.ndarray) -> np.ndarray:
    return np.select([t < 1.0, t < 2.0], ["free_space", "radius_1"], "radius_2")


def force_at_object(t: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """(N, 3) [N] base axes: small noise in free space, cable tension towards the phase's pivot."""
    p = (tcp_pose(t) @ T_OBJECT_IN_TCP)[:, :3, 3]
    force = NOISE * rng.standard_normal((len(t), 3))
    for name in ("radius_1", "radius_2"):
        on = phase_of(t) == name
        towards = PIVOTS[name] - p[on]
        force[on] += TENSION * towards / np.linalg.norm(towards, axis=1, keepdims=True)
    return force


def model_dict() -> dict:
    def mode(name: str, kind: str, params: dict) -> dict:
        t = np.linspace(0.0, 1.0, 12)
        poses = tcp_pose(t) @ T_OBJECT_IN_TCP
        fit = {"n_frames": 12, "rms": 0.0, "max": 0.0, "converged": True}
        return {
            "name": name,
            "constraint": {"type": kind, "params": params},
            "fit": fit,
            "trajectory": {"t": t.tolist(), "poses": poses.tolist()},
        }

    modes = [mode("free_space", "free", {})]
    modes += [
        mode(name, "radius", {"center": c.tolist(), "radius": float(np.linalg.norm(P_OBJECT - c))})
        for name, c in PIVOTS.items()
    ]
    return {
        "format": "contactlearn.task",
        "version": 1,
        "pose_kind": "position",
        "monitor": {"force_threshold": 6.0, "window": 8},
        "modes": modes,
    }


def phased_content() -> tuple[BagContent, np.ndarray]:
    """Wrench at 500 Hz over three phases, tf at 250 Hz; and the true force at the object."""
    rng = np.random.default_rng(7)
    t_wrench = np.arange(0.0, 3.0, 0.002) + 0.0013
    force = force_at_object(t_wrench, rng)
    wrench_object = np.hstack([force, np.zeros_like(force)])
    wrench_tcp = wrench_object_to_tcp(wrench_object, tcp_pose(t_wrench), T_OBJECT_IN_TCP)
    content = BagContent()
    content.wrenches = [
        (ns(t), ns(t), "tool0_controller", w) for t, w in zip(t_wrench, wrench_tcp, strict=True)
    ]
    t_tf = np.arange(0.0, 3.004, 0.004)
    content.tf = [
        (ns(t), [(ns(t), "base", "tool0_controller", T)]) for t, T in zip(t_tf, tcp_pose(t_tf), strict=True)
    ]
    return content, force


@pytest.fixture
def model() -> TaskModel:
    return TaskModel.from_dict(model_dict())


@pytest.mark.parametrize("kind", KINDS)
def test_replay_finds_the_phases(tmp_path: Path, kind: str, model: TaskModel) -> None:
    content, force = phased_content()
    recording = read_wrench_recording(write_bag(tmp_path / "rec", kind, content))
    replay = replay_recording(recording, model, T_OBJECT_IN_TCP)
    t = recording.t + (recording.t0_ns - T0) / 1e9
    settled = np.all([np.abs(t - edge) > MARGIN for edge in (1.0, 2.0)], axis=0)
    np.testing.assert_array_equal(replay.mode[settled], phase_of(t)[settled])
    assert replay.mode_names == ("free_space", "radius_1", "radius_2")
    assert np.all(replay.valid) and len(replay.mode) == len(t)
    # residuals against a NumPy reference: the force off the pivot direction
    p = (tcp_pose(t) @ T_OBJECT_IN_TCP)[:, :3, 3]
    np.testing.assert_allclose(replay.residuals[:, 0], np.linalg.norm(force, axis=1), atol=1e-3)
    for j, name in enumerate(replay.mode_names[1:], start=1):
        n = p - PIVOTS[name]
        n /= np.linalg.norm(n, axis=1, keepdims=True)
        off_axis = force - np.sum(force * n, axis=1, keepdims=True) * n
        np.testing.assert_allclose(replay.residuals[:, j], np.linalg.norm(off_axis, axis=1), atol=1e-3)
    np.testing.assert_allclose(replay.wrench_object[:, :3], force, atol=1e-6)


# --- the CLI ---------------------------------------------------------------------------------


@pytest.fixture
def files(tmp_path: Path) -> dict[str, Path]:
    content, _ = phased_content()
    bag = write_bag(tmp_path / "rec", "ros1", content)
    model_path = tmp_path / "model.json"
    model_path.write_text(json.dumps(model_dict()))
    transforms = tmp_path / "object_to_tcp.json"
    transforms.write_text(json.dumps({"plug": T_OBJECT_IN_TCP.tolist()}))
    return {"bag": bag, "model": model_path, "transforms": transforms, "out": tmp_path / "out.csv"}


def replay_args(files: dict[str, Path], *extra: str) -> list[str]:
    return [
        "replay",
        str(files["bag"]),
        "-m",
        str(files["model"]),
        "--object-to-tcp",
        f"{files['transforms']}:plug",
        "-o",
        str(files["out"]),
        *extra,
    ]


def test_cli_writes_one_row_per_wrench_message(files: dict[str, Path], capsys) -> None:
    plot = files["out"].with_suffix(".png")
    assert main(replay_args(files, "--plot", str(plot))) == 0
    with files["out"].open() as handle:
        rows = list(csv.DictReader(handle))
    residuals = ["residual_free_space", "residual_radius_1", "residual_radius_2"]
    assert list(rows[0]) == ["t", "mode", *residuals, "valid", "ambiguous", "angle_deg"]
    assert len(rows) == 1500
    t = np.array([float(row["t"]) for row in rows])
    assert t[0] == 0.0 and np.all(np.diff(t) > 0)
    modes = [row["mode"] for row in rows]
    assert modes[100] == "free_space" and modes[700] == "radius_1" and modes[1300] == "radius_2"
    assert plot.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert "1500 samples" in capsys.readouterr().out


@pytest.mark.parametrize(
    ("extra", "match"),
    [
        (("--wrench-topic", "/ft"), r"topic /ft \(geometry_msgs/msg/WrenchStamped\) missing"),
        (("--tcp-frame", "tool0"), r"no tf chain from 'base' to 'tool0'"),
    ],
)
def test_cli_bad_bag_input_writes_nothing(files: dict[str, Path], capsys, extra, match) -> None:
    assert main(replay_args(files, *extra)) == 1
    err = capsys.readouterr().err
    assert err.startswith("error: ") and err.count("\n") == 1
    assert re.search(match, err)
    assert not files["out"].exists()


def test_cli_missing_key_writes_nothing(files: dict[str, Path], capsys) -> None:
    args = replay_args(files)
    args[args.index("--object-to-tcp") + 1] = f"{files['transforms']}:rake"
    assert main(args) == 1
    assert "expected key 'rake', the file has keys ['plug']" in capsys.readouterr().err
    assert not files["out"].exists()


def test_cli_replays_the_shared_bag(tmp_path: Path, files: dict[str, Path]) -> None:
    files["bag"] = shared_file("bags/cable_threading_online.bag")
    files["transforms"] = shared_file("object_to_tcp.json")
    args = replay_args(files)
    args[args.index("--object-to-tcp") + 1] = f"{files['transforms']}:cable"
    assert main(args) == 0
    with files["out"].open() as handle:
        rows = list(csv.DictReader(handle))
    assert len(rows) == 1774
    late = [row["mode"] for row in rows if float(row["t"]) > 3.3]
    assert set(late) == {"free_space"}  # the sensor reads ~0.4 N there, below the 6 N threshold


@pytest.mark.parametrize(
    "extra", [("--window", "0"), ("--force-threshold", "-1"), ("--force-threshold", "nan")]
)
def test_cli_bad_monitor_settings_are_usage_errors(files: dict[str, Path], capsys, extra) -> None:
    with pytest.raises(SystemExit) as stop:
        main(replay_args(files, *extra))
    assert stop.value.code == 2 and "expected a" in capsys.readouterr().err
    assert not files["out"].exists()
