"""The CLI: exit codes, one-line errors naming file and field, nothing half-written."""

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from contactlearn.cli import main
from contactlearn.synthetic import cable_demo, rake_demo


def run(capsys, *argv):
    code = main(list(argv))
    captured = capsys.readouterr()
    return code, captured.err


def one_line_error(err):
    lines = [line for line in err.splitlines() if line.strip()]
    assert len(lines) == 1 and lines[0].startswith("error: "), err
    assert "Traceback" not in err
    return lines[0]


@pytest.fixture
def cable_csv(tmp_path):
    path = tmp_path / "cable.csv"
    cable_demo(seed=0).demo.to_csv(path)
    return path


@pytest.mark.parametrize(
    ("content", "match"),
    [
        ("", "empty file"),
        ("t,label,kp0_x,kp0_y\n0,0,1,2\n", "header column"),
        ("t,label,kp0_x,kp0_y,kp0_z\n0,0,1,2,nan\n1,0,1,2,3\n", "1 with a missing keypoint"),
        ("t,label,kp0_x,kp0_y,kp0_z\n0,0,1,2,3\n0,0,1,2,4\n", "field 't': frames 0 and 1"),
        ("t,label,kp0_x,kp0_y,kp0_z\n1,0,1,2,3\n0,0,1,2,3\n", "field 't'"),
    ],
)
def test_fit_bad_demo_exits_1_and_writes_nothing(tmp_path, capsys, content, match):
    demo = tmp_path / "bad.csv"
    demo.write_text(content)
    out = tmp_path / "model.json"
    code, err = run(capsys, "fit", str(demo), "-o", str(out))
    line = one_line_error(err)
    assert code == 1 and "bad.csv" in line and match in line
    assert not out.exists() and list(tmp_path.iterdir()) == [demo]


def usage_error(capsys, *argv):
    """The last stderr line of a usage error (exit 2)."""
    with pytest.raises(SystemExit) as exit_info:
        main(list(argv))
    assert exit_info.value.code == 2
    return capsys.readouterr().err.strip().splitlines()[-1]


def test_fit_unknown_constraint_type_is_bad_usage(tmp_path, capsys, cable_csv):
    line = usage_error(
        capsys, "fit", str(cable_csv), "-o", str(tmp_path / "m.json"), "--constraints", "free,spring"
    )
    assert "--constraints: unknown constraint type 'spring'" in line


BAD_KNOWN = ["1radius=0.28", "x.radius=1", "1.radius=abc", "1.radius=", "1.radius=-0_002", "1.radius=inf",
             "x1.radius=1", "1.=2"]  # fmt: skip


@pytest.mark.parametrize("known", BAD_KNOWN)
def test_fit_bad_known_syntax_is_bad_usage(tmp_path, capsys, cable_csv, known):
    line = usage_error(capsys, "fit", str(cable_csv), "-o", str(tmp_path / "m.json"), "--known", known)
    assert "--known: expected MODE.PARAM=VALUE" in line and repr(known) in line


def test_fit_wrong_size_of_a_known_parameter_is_an_error(tmp_path, capsys, cable_csv):
    out = tmp_path / "m.json"
    code, err = run(capsys, "fit", str(cable_csv), "-o", str(out), "--known", "1.center=1,2")
    assert code == 1 and "known 'center' must be 3 finite number(s), got [1.0, 2.0]" in one_line_error(err)
    assert not out.exists()


def test_fewer_constraint_types_than_labelled_modes_is_an_error(tmp_path, capsys, cable_csv):
    args = ("fit", str(cable_csv), "-o", str(tmp_path / "m.json"), "--constraints", "free", "--use-labels")
    code, err = run(capsys, *args)
    assert code == 1 and "constraints: 1 type given for 3 modes" in one_line_error(err)


@pytest.mark.parametrize("modes", ["0", "-1", "1_0", "two", " 2"])
def test_fit_bad_modes_is_bad_usage(tmp_path, capsys, cable_csv, modes):
    line = usage_error(capsys, "fit", str(cable_csv), "-o", str(tmp_path / "m.json"), "--modes", modes)
    assert "--modes: expected 'auto' or a positive integer" in line


def test_bad_usage_exits_2(capsys):
    with pytest.raises(SystemExit) as exit_info:
        main(["fit"])
    assert exit_info.value.code == 2


@pytest.mark.parametrize("flags", [[], ["-OO"]], ids=["plain", "docstrings-stripped"])
def test_module_entry_point_runs(flags):
    env = {**os.environ, "PYTHONPATH": str(Path(__file__).parents[1] / "src")}
    result = subprocess.run([sys.executable, *flags, "-m", "contactlearn", "--help"],
                            capture_output=True, text=True, check=False, env=env)  # fmt: skip
    assert result.returncode == 0 and "fit" in result.stdout and "replay" in result.stdout


def test_lengths_are_printed_in_mm_to_a_tenth_below_ten_metres():
    from contactlearn.cli.learn import _length

    assert (_length(0.0123), _length(19.3549)) == ("12.3 mm", "19355 mm")


def test_fit_writes_a_model_with_the_true_pivots(tmp_path, capsys, cable_csv):
    out = tmp_path / "model.json"
    code, err = run(capsys, "fit", str(cable_csv), "-o", str(out), "--plot", str(tmp_path / "fig"))
    assert code == 0, err
    data = json.loads(out.read_text())
    assert [m["constraint"]["type"] for m in data["modes"]] == ["free", "radius", "radius"]
    truth = cable_demo(seed=0).truth
    for mode, true in zip(data["modes"][1:], truth[1:], strict=True):
        assert np.linalg.norm(np.subtract(mode["constraint"]["params"]["center"], true["center"])) < 0.01
    assert len(list((tmp_path / "fig").glob("*.png"))) == 1 + 3  # segmentation + a 3-D figure per mode


def test_segment_writes_one_label_per_input_frame(tmp_path, capsys, cable_csv):
    out = tmp_path / "labels.csv"
    code, err = run(capsys, "segment", str(cable_csv), "-o", str(out), "--plot", str(tmp_path / "s.png"))
    assert code == 0, err
    rows = out.read_text().splitlines()
    assert rows[0] == "t,label" and len(rows) == 1 + 450
    labels = np.array([int(r.split(",")[1]) for r in rows[1:]])
    truth = cable_demo(seed=0).demo.labels
    assert np.mean(labels == truth) > 0.9  # the agreement target
    assert (tmp_path / "s.png").stat().st_size > 10_000


def test_segment_cleans_the_recording_and_says_what_it_dropped(tmp_path, capsys):
    """Issue 9: repeats, a (0, 0, 0) first frame before a 4.5 s gap and a 1e12 coordinate."""
    demo = cable_demo(seed=0).demo
    rows = np.sort(np.r_[np.arange(demo.n_frames), np.arange(5, 400, 20)])  # 20 frames sent twice
    t, keypoints = np.r_[-4.5, demo.t[rows]], np.concatenate([np.zeros((1, 1, 3)), demo.keypoints[rows]])
    keypoints[200, 0, 2] = 1e12
    lines = ["t,kp0_x,kp0_y,kp0_z"] + [f"{a:.4f},{x:.6f},{y:.6f},{z:.6f}" for a, (x, y, z) in
                                        zip(t, keypoints[:, 0], strict=True)]  # fmt: skip
    path = tmp_path / "glitchy.csv"
    path.write_text("\n".join(lines) + "\n")
    out = tmp_path / "labels.csv"
    code, err = run(capsys, "segment", str(path), "-o", str(out))
    assert code == 0, err
    assert (
        "glitchy.csv: dropped 20 repeated frame(s); dropped 1 frame(s) with a missing keypoint (zero "
        "or not finite); dropped 1 frame(s) of impossible jumps (> 5 m/s) (of 471 rows)"
    ) in err
    written = out.read_text().splitlines()[1:]
    assert len(written) == 471 and [float(r.split(",")[0]) for r in written] == pytest.approx(t, abs=1e-4)
    labels = np.array([int(r.split(",")[1]) for r in written])
    keep = np.r_[False, np.diff(t) > 0]  # one row per frame, the depth miss left out
    assert np.mean(labels[keep] == demo.labels) > 0.9


def _dropped(err: str) -> int:
    lines = [line for line in err.splitlines() if "dropped" in line]
    return int(lines[0].split("dropped ")[1].split()[0]) if lines else 0


def test_max_deviation_sets_the_rigidity_gate(tmp_path, capsys):
    path = tmp_path / "rake.csv"
    rake_demo(seed=0, noise=0.001).demo.to_csv(path)
    counts = []
    for gate in ("3", "2"):
        code, err = run(capsys, "fit", str(path), "-o", str(tmp_path / "m.json"), "--modes", "3",
                        "--constraints", "free,line_on_plane,hinge", "--max-deviation", gate)  # fmt: skip
        assert code == 0, err
        counts.append(_dropped(err))
    assert counts[0] < 10 and counts[1] > 50  # 1 mm keypoint noise: a 2 mm gate drops a fifth


@pytest.mark.parametrize("value", ["0", "-1", "nan"])
def test_max_deviation_must_be_positive(capsys, cable_csv, value):
    with pytest.raises(SystemExit) as exit_info:
        main(["fit", str(cable_csv), "-o", "m.json", "--max-deviation", value])
    assert exit_info.value.code == 2 and "expected a positive number" in capsys.readouterr().err


def test_fit_warns_of_a_close_call(data_dir, tmp_path, capsys):
    """The pooled threading labels: the back pivot's slack take holds radius by a narrow margin."""
    demos = [str(data_dir / "demos" / f"plug_threading_{i}.csv") for i in (1, 2)]
    out = tmp_path / "m.json"
    code, err = run(capsys, "fit", *demos, "--use-labels", "-o", str(out))
    assert code == 0, err
    assert "warning: mode radius_1: radius holds by a narrow margin" in err
    types = [m["constraint"]["type"] for m in json.loads(out.read_text())["modes"]]
    assert types == ["free", "radius", "radius"]


def test_demo_without_the_sim_extra_is_one_line_error_before_any_progress(tmp_path, capsys, monkeypatch):
    monkeypatch.setitem(sys.modules, "mujoco", None)  # import mujoco now raises ImportError
    code, err = run(capsys, "demo", "-o", str(tmp_path / "out"))
    assert code == 1 and "install contactlearn[sim]" in one_line_error(err)
    assert not (tmp_path / "out").exists()
