"""Demonstration files: round trips and one-line errors that name file and field."""

import numpy as np
import pytest

from contactlearn.demonstration import Demonstration, load_demo
from contactlearn.errors import DemoFormatError

HEADER = "t,label,kp0_x,kp0_y,kp0_z"


def write(tmp_path, text, name="d.csv"):
    path = tmp_path / name
    path.write_text(text)
    return path


def test_csv_round_trip(tmp_path):
    rng = np.random.default_rng(0)
    demo = Demonstration(np.arange(20) * 0.05, rng.normal(size=(20, 4, 3)) * 0.01, np.repeat([0, 1], 10))
    demo.to_csv(tmp_path / "r.csv")
    back = load_demo(tmp_path / "r.csv")
    assert np.allclose(back.keypoints, demo.keypoints, atol=1e-6)
    assert np.array_equal(back.labels, demo.labels)
    assert back.n_keypoints == 4


def test_csv_without_label_column(tmp_path):
    demo = load_demo(write(tmp_path, "t,kp0_x,kp0_y,kp0_z\n0,1,2,3\n1,1,2,3\n"))
    assert demo.labels is None and demo.keypoints.shape == (2, 1, 3)


def test_npz_round_trip(tmp_path):
    t = np.arange(5) * 0.1
    keypoints = np.ones((5, 1, 3))
    np.savez(tmp_path / "d.npz", t=t, keypoints=keypoints, labels=np.zeros(5, int))
    demo = load_demo(tmp_path / "d.npz")
    assert np.array_equal(demo.t, t) and np.array_equal(demo.labels, np.zeros(5))


@pytest.mark.parametrize(
    ("text", "match"),
    [
        ("", r"d.csv: empty file"),
        (HEADER + "\n", r"d.csv: no data rows"),
        ("t,label,kp0_x,kp0_y\n0,0,1,2\n", r"d.csv: header column 'end of header', expected 'kp0_z'"),
        (HEADER + ",kp1_x\n0,0,1,2,3,4\n", r"header column 'kp1_x', expected 'end of header'"),
        ("time,label,kp0_x,kp0_y,kp0_z\n", r"column 1 is 'time', expected 't'"),
        (HEADER + "\n0,0,1,2,3\n1,0,1,2\n", r"row 3 has 4 fields, expected 5"),
        (HEADER + "\nnan,0,1,2,3\n1,0,1,2,3\n", r"row 2, field 't': expected a finite number"),
        (HEADER + "\n0,0,1,nan,3\n1,0,1,2,3\n", r"only 1 of 2 rows .* 1 with a missing keypoint"),
        (HEADER + "\n0,0,1,2,3\n0,0,1,2,3\n", r"only 1 of 2 rows .* dropping 1 repeated"),
        (HEADER + "\n0,0,1,2,3\n0,0,1,2,4\n", r"frames 0 and 1 .* share t=0.0 but differ"),
        (HEADER + "\n1,0,1,2,3\n0,0,1,2,3\n", r"field 't': expected increasing times, t\[1\]=0.0 after 1.0"),
        (HEADER + "\n0,0,1,2,x\n", r"row 2: expected numbers"),
        (
            "t,label,kp0_x,kp0_y,kp0_z,kp1_x,kp1_y,kp1_z\n0,0,1,2,3,4,5,6\n1,0,1,2,3,4,5,6\n",
            r"2 keypoints give neither",
        ),
        (HEADER + "\n0,0.5,1,2,3\n1,0,1,2,3\n", r"field 'label': expected non-negative integers"),
    ],
)
def test_csv_errors(tmp_path, text, match):
    with pytest.raises(DemoFormatError, match=match):
        load_demo(write(tmp_path, text))


def test_npz_errors(tmp_path):
    np.savez(tmp_path / "d.npz", t=np.arange(3.0))
    with pytest.raises(DemoFormatError, match=r"d.npz: missing array 'keypoints'"):
        load_demo(tmp_path / "d.npz")
    with pytest.raises(DemoFormatError, match=r"unknown demonstration format '.txt'"):
        load_demo(tmp_path / "d.txt")
    with pytest.raises(DemoFormatError, match=r"cannot read"):
        load_demo(tmp_path / "missing.csv")


def test_real_demos_load(data_dir):
    for path in sorted((data_dir / "demos").glob("*.csv")):
        demo = load_demo(path)
        assert demo.n_keypoints in (1, 4)
        assert set(np.unique(demo.labels)) <= {0, 1, 2}
