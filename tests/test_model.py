"""Task-model JSON: round trip and field-naming errors."""

import json

import numpy as np
import pytest

from contactlearn.errors import ModelFormatError
from contactlearn.geometry import poses_from_positions
from contactlearn.model import Mode, TaskModel


def small_model():
    poses = poses_from_positions(np.linspace([0, 0, 0], [0.1, 0, 0], 12))
    free = Mode(
        "free_space",
        "free",
        {},
        {"n_frames": 12, "rms": 0.0, "max": 0.0, "converged": True},
        np.arange(12) * 0.05,
        poses,
    )
    radius = Mode(
        "radius_1",
        "radius",
        {"center": np.array([-0.31, -0.36, -0.04]), "radius": np.array(0.28)},
        {
            "n_frames": 12,
            "rms": 0.002,
            "max": 0.008,
            "converged": True,
            "covariance": {"center": np.eye(3) * 1e-4, "radius": [[1e-5]]},
            "determined": True,
        },
        np.arange(12) * 0.05,
        poses,
    )
    return TaskModel((free, radius), pose_kind="position", monitor={"force_threshold": 6.0, "window": 8})


def test_round_trip(tmp_path):
    model = small_model()
    model.save(tmp_path / "m.json")
    loaded = TaskModel.load(tmp_path / "m.json")
    assert loaded.mode_names == ["free_space", "radius_1"]
    assert loaded.pose_kind == "position"
    assert np.allclose(loaded.modes[1].params["center"], [-0.31, -0.36, -0.04])
    assert float(loaded.modes[1].params["radius"]) == pytest.approx(0.28)
    assert np.allclose(loaded.modes[0].trajectory_poses, model.modes[0].trajectory_poses)
    assert loaded.modes[1].fit["covariance"]["center"][0][0] == pytest.approx(1e-4)
    assert loaded.monitor == {"force_threshold": 6.0, "window": 8}
    assert not list(tmp_path.glob(".*tmp"))


def write(tmp_path, data):
    path = tmp_path / "bad.json"
    path.write_text(json.dumps(data))
    return path


@pytest.mark.parametrize(
    ("edit", "match"),
    [
        (lambda d: d.update(format="other"), r"bad.json: field 'format': expected 'contactlearn.task'"),
        (lambda d: d.update(version=2), r"field 'version': 2 is newer"),
        (
            lambda d: d["modes"][1]["constraint"].update(type="spring"),
            r"field 'modes\[1\].constraint.type': expected one of",
        ),
        (
            lambda d: d["modes"][1]["constraint"]["params"].update(radius=float("nan")),
            r"field 'modes\[1\].constraint.params.radius': expected finite",
        ),
        (
            lambda d: d["modes"][1]["constraint"]["params"].pop("center"),
            r"field 'modes\[1\].constraint.params.center': missing",
        ),
        (
            lambda d: d["modes"][0]["trajectory"].update(poses=[[0.0]]),
            r"field 'modes\[0\].trajectory.poses': expected shape \(12, 4, 4\)",
        ),
        (lambda d: d.pop("modes"), r"field 'modes': expected a list"),
    ],
)
def test_bad_fields_are_named(tmp_path, edit, match):
    data = small_model().to_dict()
    edit(data)
    with pytest.raises(ModelFormatError, match=match):
        TaskModel.load(write(tmp_path, data))


def test_not_json(tmp_path):
    path = tmp_path / "x.json"
    path.write_text("not json")
    with pytest.raises(ModelFormatError, match="x.json: not a JSON task model"):
        TaskModel.load(path)
