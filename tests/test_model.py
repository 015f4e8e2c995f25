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


def test_version_1_files_load_and_per_demo_radii_round_trip(tmp_path):
    model = small_model()
    model.save(tmp_path / "m.json")
    data = json.loads((tmp_path / "m.json").read_text())
    assert data["version"] == 2
    data["version"] = 1
    (tmp_path / "v1.json").write_text(json.dumps(data))
    assert TaskModel.load(tmp_path / "v1.json").mode_names == ["free_space", "radius_1"]
    data["version"] = 2
    data["modes"][1]["fit"]["per_demo"] = {"radius": [0.27, 0.29]}
    (tmp_path / "v2.json").write_text(json.dumps(data))
    assert TaskModel.load(tmp_path / "v2.json").modes[1].fit["per_demo"] == {"radius": [0.27, 0.29]}


def write(tmp_path, data):
    path = tmp_path / "bad.json"
    path.write_text(json.dumps(data))
    return path


@pytest.mark.parametrize(
    ("edit", "match"),
    [
        (lambda d: d.update(format="other"), r"bad.json: field 'format': expected 'contactlearn.task'"),
        (lambda d: d.update(version=3), r"field 'version': 3 is newer"),
        (
            lambda d: d["modes"][1]["fit"].update(per_demo={"center": [0.1, 0.2]}),
            r"'modes\[1\].fit.per_demo.center': no per-demonstration 'center' in a 'radius' \(has radius\)",
        ),
        (
            lambda d: d["modes"][1]["fit"].update(per_demo={"radius": [0.28]}),
            r"'modes\[1\].fit.per_demo.radius': expected two or more lengths >= 0",
        ),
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
        (lambda d: d.update(version=True), r"field 'version': expected a positive integer, got True"),
        (lambda d: d.update(version=10**400), r"field 'version': 1000.*\(401 characters\) is newer"),
        (lambda d: d["monitor"].update(window=0), r"field 'monitor.window': expected an integer >= 1, got 0"),
        (lambda d: d["monitor"].update(window=2.5), r"field 'monitor.window': expected an integer >= 1"),
        (lambda d: d["monitor"].update(window=10**400), r"field 'monitor.window': expected a finite number"),
        (
            lambda d: d["monitor"].update(force_threshold=-1),
            r"'monitor.force_threshold': expected a positive",
        ),
        (
            lambda d: d["monitor"].update(force_threshold="6"),
            r"'monitor.force_threshold': expected a positive",
        ),
        (lambda d: d["monitor"].update(windw=8), r"field 'monitor.windw': unknown setting"),
        (
            lambda d: d["modes"][1]["constraint"]["params"].update(radius=-0.28),
            r"field 'modes\[1\].constraint.params.radius': expected a length > 0, got -0.28",
        ),
        (
            lambda d: d["modes"][1]["constraint"]["params"].update(radius="0.28"),
            r"field 'modes\[1\].constraint.params.radius': expected real numbers, got text",
        ),
        (
            lambda d: d["modes"][1]["constraint"]["params"].update(radius=10**400),
            r"field 'modes\[1\].constraint.params.radius': expected real numbers, got mixed values",
        ),
        (
            lambda d: d["modes"][1]["constraint"]["params"].update(spring=1.0),
            r"field 'modes\[1\].constraint.params.spring': a 'radius' constraint has no such parameter",
        ),
        (
            lambda d: d["modes"][0]["trajectory"].update(poses=np.zeros((12, 4, 4)).tolist()),
            r"field 'modes\[0\].trajectory.poses': expected a rotation block \(orthonormal, det \+1\)",
        ),
        (
            lambda d: d["modes"][0]["trajectory"]["poses"][3][3].__setitem__(0, 1.0),
            r"field 'modes\[0\].trajectory.poses': expected last rows \[0, 0, 0, 1\]",
        ),
        (
            lambda d: d["modes"][0]["trajectory"].update(t=list(range(12))[::-1]),
            r"field 'modes\[0\].trajectory.t': expected times in increasing order",
        ),
        (
            lambda d: d["modes"][1].update(name="free_space"),
            r"'modes\[1\].name': 'free_space' is the name of",
        ),
        (
            lambda d: d["modes"][1]["fit"].update(converged="yes"),
            r"'modes\[1\].fit.converged': expected true",
        ),
        (
            lambda d: d["modes"][1]["fit"].update(n_frames=-3),
            r"'modes\[1\].fit.n_frames': expected an integer",
        ),
        (lambda d: d["modes"][1]["fit"].update(rms=-1e-3), r"'modes\[1\].fit.rms': expected a number >= 0"),
        (lambda d: d["modes"][1]["fit"].pop("max"), r"'modes\[1\].fit.max': missing"),
        (
            lambda d: d["modes"][1]["fit"]["covariance"].update(radius=[[-1.0]]),
            r"'modes\[1\].fit.covariance.radius': expected a symmetric matrix with a diagonal >= 0",
        ),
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


def _plane_model_dict(normal):
    poses = poses_from_positions(np.zeros((12, 3)))
    params = {
        "normal": np.asarray(normal, float),
        "offset": np.array(0.0),
        "p0": np.zeros(3),
        "p1": np.ones(3),
    }
    fit = {"n_frames": 12, "rms": 0.0, "max": 0.0, "converged": True}
    mode = Mode("line_on_plane_0", "line_on_plane", params, fit, np.arange(12) * 0.1, poses)
    return TaskModel((mode,)).to_dict()


@pytest.mark.parametrize(
    ("normal", "match"),
    [([0.0, 0.0, 0.0], "got norm 0"), ([0.0, 0.0, 2.0], "got norm 2")],
)
def test_a_normal_must_be_a_unit_vector(tmp_path, normal, match):
    with pytest.raises(
        ModelFormatError, match=r"'modes\[0\].constraint.params.normal': expected a unit vector, " + match
    ):
        TaskModel.load(write(tmp_path, _plane_model_dict(normal)))


def test_a_rounded_normal_is_renormalized(tmp_path):
    loaded = TaskModel.load(write(tmp_path, _plane_model_dict([0.0, 0.0, 1.0 + 1e-7])))
    assert np.linalg.norm(loaded.modes[0].params["normal"]) == pytest.approx(1.0, abs=1e-15)


def test_the_two_points_of_a_line_must_differ(tmp_path):
    data = _plane_model_dict([0.0, 0.0, 1.0])
    data["modes"][0]["constraint"]["params"]["p1"] = [0.0, 0.0, 0.0]
    with pytest.raises(ModelFormatError, match=r"params.p0, p1': expected two distinct points"):
        TaskModel.load(write(tmp_path, data))


@pytest.mark.parametrize(
    ("text", "match"),
    [
        ("[" * 100_000 + "]" * 100_000, r"not a JSON task model \(nested too deeply\)"),
        ('{"version": ' + "9" * 5000 + "}", r"not a JSON task model \(Exceeds the limit"),
        (b"\xff\xfe{}", r"not a JSON task model \(not UTF-8 text"),
    ],
    ids=["deep", "long integer", "not utf-8"],
)
def test_unreadable_json_is_one_line(tmp_path, text, match):
    path = tmp_path / "x.json"
    path.write_bytes(text if isinstance(text, bytes) else text.encode())
    with pytest.raises(ModelFormatError, match="x.json: " + match):
        TaskModel.load(path)
