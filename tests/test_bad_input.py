"""Bad input through the CLI, one case per kind a new user met (issue: 174 tried by hand): each is
a one-line ``error: ...`` naming the file and field, exit 1, and nothing written.

Output places, usage errors and ``--known`` are in test_cli_conventions and test_cli; every
field of the model and camera files in test_model and test_camera; fuzzing in test_fuzz.
"""

from __future__ import annotations

import json
import os
import re
from pathlib import Path

import numpy as np
import pytest
from test_bags import circle_content, write_bag
from test_replay import T_OBJECT_IN_TCP, model_dict

from contactlearn.cli import main
from contactlearn.demonstration import Demonstration
from contactlearn.synthetic import cable_demo


def _demo():
    return cable_demo(seed=0).demo


def _npz(path: Path, **arrays) -> Path:
    np.savez(path, **arrays)
    return path


def _model(path: Path, edit=None) -> Path:
    data = model_dict()
    if edit is not None:
        edit(data)
    path.write_text(json.dumps(data))
    return path


def _replay(tmp: Path, *, model=None, transform=None, bag=None) -> list[str]:
    model = model or _model(tmp / "model.json")
    if transform is None:
        transform = tmp / "tcp.json"
        transform.write_text(json.dumps({"plug": T_OBJECT_IN_TCP.tolist()}))
        transform = f"{transform}:plug"
    bag = bag or tmp / "missing.bag"
    return [
        "replay",
        str(bag),
        "-m",
        str(model),
        "--object-to-tcp",
        str(transform),
        "-o",
        str(tmp / "out.csv"),
    ]


def _damaged_bag(tmp: Path) -> Path:
    """A ROS 1 bag whose index is intact and a chunk in its middle is overwritten."""
    content = circle_content()
    bag = write_bag(tmp / "rec", "ros1", content[0] if isinstance(content, tuple) else content)
    data = bytearray(bag.read_bytes())
    data[len(data) // 2 : len(data) // 2 + 64] = b"\xff" * 64
    bag.write_bytes(bytes(data))
    return bag


def _lift(tmp: Path, **arrays) -> list[str]:
    camera = tmp / "camera.json"
    camera.write_text(json.dumps({"format": "contactlearn.camera", "version": 2, "fx": 500, "fy": 500,
                                  "cx": 320, "cy": 240, "T_camera_in_base": np.eye(4).tolist()}))  # fmt: skip
    keypoints = _npz(tmp / "kp.npz", **arrays)
    return ["lift", str(keypoints), "--camera", str(camera), "-o", str(tmp / "demo.csv")]


def _fit_demo(tmp: Path, scale=1.0, keypoints=None, *, text=None, command="fit") -> list[str]:
    demo = _demo()
    path = tmp / "demo.csv"
    if text is not None:
        path.write_text(text)
    elif keypoints is not None:
        path = _npz(tmp / "demo.npz", t=demo.t, keypoints=keypoints)
    else:
        Demonstration(demo.t, demo.keypoints * scale, demo.labels).to_csv(path)
    return [command, str(path), "-o", str(tmp / ("m.json" if command == "fit" else "labels.csv"))]


def _still(tmp: Path, command: str) -> list[str]:
    demo = _demo()
    rng = np.random.default_rng(3)
    still = np.broadcast_to(demo.keypoints[:1], demo.keypoints.shape) + 1e-4 * rng.standard_normal(
        demo.keypoints.shape
    )
    Demonstration(demo.t, still).to_csv(tmp / "still.csv")
    return [command, str(tmp / "still.csv"), "-o", str(tmp / "out")]


N = 30
T = np.arange(N) * 0.1


def _monitor(**settings):
    return lambda p: _replay(p, model=_model(p / "m.json", lambda d: d["monitor"].update(**settings)))


def _lift_depth(**arrays):
    return lambda p: _lift(p, **({"t": T, "pixels": np.zeros((N, 1, 2)), "depth": np.ones((N, 1))} | arrays))


CASES = {
    # tracebacks before
    "model window 0": (_monitor(window=0), r"field 'monitor.window': expected an integer >= 1, got 0"),
    "model window 2.5": (_monitor(window=2.5), r"field 'monitor.window': expected an integer >= 1, got 2.5"),
    "model threshold < 0": (_monitor(force_threshold=-1), r"'monitor.force_threshold': expected a positive"),
    "model 10**400": (_monitor(window=10**400), r"field 'monitor.window': expected a finite number"),
    "model nested": (lambda p: _replay(p, model=_write(p / "m.json", "[" * 50_000)),
                     r"m.json: not a JSON task model \(nested too deeply\)"),
    "camera nested": (lambda p: _with_camera(_lift_depth()(p), p, "[" * 50_000),
                      r"camera.json: not a camera JSON file \(nested"),
    "object-to-tcp nested": (lambda p: _replay(p, transform=_write(p / "t.json", '{"a": ' * 50_000)),
                             r"t.json: not an object-to-TCP JSON file \(nested too deeply\)"),
    "fit npz text": (lambda p: _fit_demo(p, keypoints=np.full((len(_demo().t), 1, 3), "0.1")),
                     r"demo.npz: field 'keypoints': expected real numbers, got text"),
    "lift npz text": (_lift_depth(pixels=np.full((N, 1, 2), "1")), r"kp.npz: field 'pixels': expected real"),
    "lift npz text t": (_lift_depth(t=T.astype(str)), r"kp.npz: field 't': expected real numbers, got text"),
    "damaged bag": (lambda p: _replay(p, bag=_damaged_bag(p)), r"rec.bag: damaged bag: cannot read"),
    # silent before
    "model radius < 0": (lambda p: _replay(p, model=_model(p / "m.json", _set_radius(-0.1))),
                         r"modes\[1\].constraint.params.radius': expected a length > 0, got -0.1"),
    "model zero poses": (lambda p: _replay(p, model=_model(p / "m.json", _zero_poses)),
                         r"modes\[0\].trajectory.poses': expected a rotation block"),
    "model version true": (lambda p: _replay(p, model=_model(p / "m.json", lambda d: d.update(version=True))),
                           r"field 'version': expected a positive integer, got True"),
    "csv -0_002": (lambda p: _fit_demo(p, text="t,kp0_x,kp0_y,kp0_z\n0,0.1,0.2,0.3\n0.1,-0_002,0.2,0.3\n"),
                   r"demo.csv: row 3: expected numbers, got '0.1,-0_002,0.2,0.3'"),
    "npz complex": (lambda p: _fit_demo(p, keypoints=_demo().keypoints * (1 + 1e-3j)),
                    r"demo.npz: field 'keypoints': expected real numbers, got complex numbers"),
    "never moves (fit)": (lambda p: _still(p, "fit"), r"still.csv: the object never moves: its"),
    "never moves (segment)": (lambda p: _still(p, "segment"), r"still.csv: the object never moves"),
    "x1e12": (lambda p: _fit_demo(p, scale=1e12), r"demo.csv: field 'keypoints': .* not plausibly metres"),
    "millimetres": (lambda p: _fit_demo(p, scale=1e3), r"median 691 m from the origin, .* not plausibly"),
    # found by the fuzzing
    "lift npz scalar t": (_lift_depth(t=np.array(1.0)), r"kp.npz: field 't': expected shape \(N,\) with N"),
    "model type a list": (lambda p: _replay(p, model=_model(p / "m.json", _type_list)),
                          r"'modes\[1\].constraint.type': expected one of"),
    "npz not a zip": (lambda p: ["fit", str(_write_bytes(p / "d.npz", b"PK\x03\x04")), "-o", str(p / "m")],
                      r"d.npz: cannot read NPZ demonstration \(File is not a zip file\)"),
    "lift reflection": (_lift_depth(T_tcp_in_base=np.diag([1.0, 1.0, -1.0, 1.0])),
                        r"kp.npz: field 'T_tcp_in_base': expected a rotation block"),
}  # fmt: skip


def _write(path: Path, text: str) -> Path:
    path.write_text(text)
    return path


def _with_camera(argv: list[str], tmp: Path, text: str) -> list[str]:
    (tmp / "camera.json").write_text(text)
    return argv


def _type_list(data):
    data["modes"][1]["constraint"]["type"] = ["radius"]


def _write_bytes(path: Path, data: bytes) -> Path:
    path.write_bytes(data)
    return path


def _set_radius(value):
    return lambda d: d["modes"][1]["constraint"]["params"].update(radius=value)


def _zero_poses(data):
    poses = data["modes"][0]["trajectory"]["poses"]
    data["modes"][0]["trajectory"]["poses"] = np.zeros((len(poses), 4, 4)).tolist()


@pytest.mark.parametrize("case", list(CASES))
def test_bad_input_is_one_line_error_and_writes_nothing(tmp_path, capsys, case):
    make, match = CASES[case]
    argv = make(tmp_path)
    before = sorted(os.listdir(tmp_path))
    code = main(argv)
    err = capsys.readouterr().err
    lines = [line for line in err.splitlines() if line.strip()]
    assert code == 1 and len(lines) == 1 and lines[0].startswith("error: ") and "Traceback" not in err, err
    assert re.search(match, lines[0]), lines[0]
    assert sorted(os.listdir(tmp_path)) == before


def test_segmentation_refuses_a_negative_tolerance():
    from contactlearn.keypoints import poses_from_keypoints
    from contactlearn.segmentation import segment

    demo = _demo()
    poses = poses_from_keypoints(demo.keypoints).poses
    with pytest.raises(ValueError, match="tolerance: expected a positive number, got -1"):
        segment(demo.t, poses, pose_kind="position", tolerance=-1)
