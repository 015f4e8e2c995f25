"""Data hygiene: repeats, missing keypoints, impossible jumps and gaps, dropped and counted."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from contactlearn.demonstration import Demonstration, load_demo
from contactlearn.errors import DemoFormatError
from contactlearn.hygiene import MAX_SPEED, clean_rows
from contactlearn.keypoints import poses_from_keypoints
from contactlearn.synthetic import cable_demo


def smooth_rows(n=200, rate=25.0, keypoints=1, seed=0):
    """A hand path at about 0.2 m/s, (n,) times and (n, K, 3) keypoints [m]."""
    rng = np.random.default_rng(seed)
    t = np.arange(n) / rate
    path = np.column_stack([0.1 * np.sin(t), 0.1 * np.cos(0.7 * t), 0.05 * t]) + [-0.3, -0.4, 0.1]
    offsets = rng.normal(scale=0.05, size=(keypoints, 3))
    return t, path[:, None] + offsets[None] + rng.normal(scale=0.001, size=(n, keypoints, 3))


def test_clean_rows_are_kept_as_they_are():
    t, keypoints = smooth_rows(keypoints=4)
    demo = Demonstration.from_rows(t, keypoints)
    assert np.array_equal(demo.t, t) and np.array_equal(demo.keypoints, keypoints)
    assert demo.hygiene.n_dropped == 0 and demo.hygiene.summary() == ""


def test_repeated_frames_are_dropped_and_counted():
    t, keypoints = smooth_rows()
    twice = np.sort(np.r_[np.arange(len(t)), [3, 50, 50, 199]])
    demo = Demonstration.from_rows(t[twice], keypoints[twice], np.zeros(len(twice), int))
    assert np.array_equal(demo.t, t) and np.array_equal(demo.keypoints, keypoints)
    assert demo.hygiene.repeats == 4 and demo.hygiene.summary() == "dropped 4 repeated frame(s)"
    assert demo.hygiene.kept.shape == (204,) and demo.hygiene.kept.sum() == 200


def test_a_time_with_two_different_frames_is_an_error():
    t, keypoints = smooth_rows()
    t[11] = t[10]
    with pytest.raises(
        DemoFormatError, match=r"demo.csv: field 't': frames 10 and 11 .* share t=0.4 but differ"
    ):
        clean_rows(t, keypoints, source="demo.csv")


def test_a_repeat_with_another_label_is_an_error():
    t, keypoints = smooth_rows()
    labels = np.zeros(len(t) + 1, int)
    labels[6] = 1
    rows = np.r_[np.arange(6), 5, np.arange(6, len(t))]
    with pytest.raises(DemoFormatError, match="frames 5 and 6 .* differ"):
        clean_rows(t[rows], keypoints[rows], labels)


@pytest.mark.parametrize("value", [0.0, np.nan, np.inf])
def test_missing_keypoints_are_dropped_and_counted(value):
    t, keypoints = smooth_rows(keypoints=4)
    keypoints[[0, 17, 18], 2] = value
    report = clean_rows(t, keypoints)
    assert report.missing == 3 and report.jumps == 0 and not report.kept[[0, 17, 18]].any()
    assert "dropped 3 frame(s) with a missing keypoint (zero or not finite)" in report.summary()


@pytest.mark.parametrize("where", [0, 1, 100, 198, 199])
def test_a_huge_coordinate_is_an_impossible_jump(where):
    """Issue 9: one 1e12 coordinate in plug_1 turned its two modes into one, silently."""
    t, keypoints = smooth_rows()
    keypoints[where, 0, 1] = 1e12
    report = clean_rows(t, keypoints)
    assert report.jumps == 1 and np.flatnonzero(~report.kept).tolist() == [where]


@pytest.mark.parametrize("length", [1, 3, 8, 30])
def test_a_glitch_of_several_frames_is_dropped_whole(length):
    """A keypoint 10 m off for ``length`` frames (at most 1.2 s, in which 6 m can be covered)."""
    t, keypoints = smooth_rows(keypoints=4)
    keypoints[60 : 60 + length, 1] += [0.0, 0.0, 10.0]
    report = clean_rows(t, keypoints)
    assert np.flatnonzero(~report.kept).tolist() == list(range(60, 60 + length))


def test_a_glitch_that_could_be_motion_is_kept():
    """30 cm off for three frames: reachable within two frame intervals at the speed bound, so
    only the frames that would need a faster move are dropped; the rigidity gate sees the rest."""
    t, keypoints = smooth_rows(keypoints=4)
    keypoints[60:63, 1] += [0.0, 0.0, 0.3]
    report = clean_rows(t, keypoints)
    assert report.jumps == 2
    rigid = np.zeros(len(t), dtype=bool)
    rigid[report.kept] = poses_from_keypoints(keypoints[report.kept]).kept
    assert not rigid[60:63].any()


def test_a_glitch_just_after_a_gap_is_dropped_alone():
    """As in the real rake_3: a gap, then a glitched frame that the gap makes look reachable."""
    t, keypoints = smooth_rows(keypoints=4)
    t[100:] += 1.5
    keypoints[100, 3] += [0.5, 0.0, 0.0]
    report = clean_rows(t, keypoints)
    assert np.flatnonzero(~report.kept).tolist() == [100]
    assert report.gaps == ((pytest.approx(t[99]), pytest.approx(1.5 + 2 / 25)),)


def test_a_depth_miss_then_a_gap_leaves_the_motion():
    """Issue 9: a recording that begins with a (0, 0, 0) keypoint, then 4.5 s of nothing."""
    t, keypoints = smooth_rows()
    t = np.r_[0.0, t + 4.5]
    keypoints = np.concatenate([np.zeros((1, 1, 3)), keypoints])
    report = clean_rows(t, keypoints)
    assert report.missing == 1 and report.kept[1:].all() and report.gaps == ()


def test_motion_at_the_speed_bound_is_kept():
    t = np.arange(50) / 20.0
    keypoints = np.column_stack([0.95 * MAX_SPEED * t, np.zeros(50), np.full(50, 0.2)])[:, None]
    assert clean_rows(t, keypoints).n_dropped == 0
    with pytest.raises(DemoFormatError, match="only 1 of 50 rows .* and 49 impossible"):
        clean_rows(t, keypoints, max_speed=0.5 * MAX_SPEED)


def test_decreasing_time_and_too_few_frames_are_errors():
    t, keypoints = smooth_rows(n=5)
    with pytest.raises(DemoFormatError, match=r"x: field 't': expected increasing times, t\[3\]=0.0 after"):
        clean_rows(np.r_[t[:3], 0.0, t[4]], keypoints, source="x")
    keypoints[1:] = 0.0
    with pytest.raises(DemoFormatError, match="only 1 of 5 rows are frames of the motion"):
        clean_rows(t, keypoints)


def test_the_loaders_clean_and_report(tmp_path):
    t, keypoints = smooth_rows()
    rows = np.r_[np.arange(10), 9, np.arange(10, len(t))]
    keypoints[20] = np.nan
    lines = ["t,kp0_x,kp0_y,kp0_z"] + [",".join(f"{v:.6f}" for v in [t[i], *keypoints[i, 0]]) for i in rows]
    (tmp_path / "x.csv").write_text("\n".join(lines) + "\n")
    demo = load_demo(tmp_path / "x.csv")
    assert demo.hygiene.repeats == 1 and demo.hygiene.missing == 1 and demo.n_frames == len(t) - 1
    np.savez(tmp_path / "x.npz", t=t[rows], keypoints=keypoints[rows])
    assert load_demo(tmp_path / "x.npz").hygiene.summary() == load_demo(tmp_path / "x.csv").hygiene.summary()


@settings(max_examples=60, deadline=None)
@given(st.lists(st.integers(0, 199), max_size=30))
def test_repeats_anywhere_never_change_the_demonstration(positions):
    t, keypoints = smooth_rows(keypoints=4)
    keypoints[[40, 41]] = np.nan
    keypoints[120, 2] += 0.5
    rows = np.sort(np.r_[np.arange(len(t)), np.asarray(positions, dtype=int)])
    clean = Demonstration.from_rows(t, keypoints)
    repeated = Demonstration.from_rows(t[rows], keypoints[rows])
    assert np.array_equal(clean.t, repeated.t) and np.array_equal(clean.keypoints, repeated.keypoints)
    assert repeated.hygiene.repeats == len(positions)
    assert (repeated.hygiene.missing, repeated.hygiene.jumps) == (clean.hygiene.missing, clean.hygiene.jumps)


def test_the_shared_demos_lose_only_glitches_the_rigidity_gate_drops_too(data_dir):
    for path in sorted((data_dir / "demos").glob("*.csv")):
        demo = load_demo(path, max_speed=np.inf)
        report = load_demo(path).hygiene
        assert report.repeats == report.missing == 0
        dropped = ~report.kept
        assert dropped.sum() <= 1
        assert not poses_from_keypoints(demo.keypoints).kept[dropped].any()


def test_cable_demo_is_clean():
    assert cable_demo(seed=0).demo.hygiene is None
    demo = cable_demo(seed=0).demo
    assert Demonstration.from_rows(demo.t, demo.keypoints).hygiene.n_dropped == 0
