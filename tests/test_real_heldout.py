"""The shared recordings through the held-out protocol (skips without the data).

Each session is held out in turn; the penalty scale of the mode count is chosen on the other
sessions alone and each held-out file is judged alone (``contactlearn.evaluation``; the
benchmark ``benchmarks/bench_heldout.py`` prints the tables). Measured: 18/18 counts and types,
agreement 92.9-100 %.
"""

from __future__ import annotations

import numpy as np
import pytest
from conftest import shared_data_dir

from contactlearn.evaluation import EXPECTED, SESSIONS, held_out, held_out_geometry, load_shared


@pytest.fixture(scope="module")
def shared():
    path = shared_data_dir()
    if path is None:
        pytest.skip("real data (../shared/data) not present")
    return load_shared(path)


@pytest.fixture(scope="module")
def leave_one_session_out(shared):
    return {row.name: row for row in held_out(shared, SESSIONS)}


@pytest.mark.parametrize("name", list(EXPECTED))
def test_held_out_session_counts_types_and_agreement(leave_one_session_out, name):
    row = leave_one_session_out[name]
    assert row.count == row.expected and row.types == row.expected_types
    assert row.agreement >= 0.90


def test_the_penalty_is_chosen_without_the_held_out_session(shared, leave_one_session_out):
    for session, names in SESSIONS.items():
        others = {n: f for n, f in shared.items() if n not in names}
        ranges = [f.right_scales(len(EXPECTED[n])) for n, f in others.items()]
        scale = leave_one_session_out[names[0]].scale
        assert all(low <= scale < high for low, high in ranges), session


def test_every_count_is_right_over_a_range_of_penalties(shared):
    """Issue 9's target: at least 4x wide (0.24-1.13x measured, 4.8x)."""
    ranges = np.array([f.right_scales(len(EXPECTED[n])) for n, f in shared.items()])
    low, high = ranges[:, 0].max(), ranges[:, 1].min()
    assert low < 1.0 < high and high / low >= 4.0


@pytest.fixture(scope="module")
def held_out_geometry_rows(shared, leave_one_session_out):
    return held_out_geometry(shared, list(leave_one_session_out.values()))


def test_held_out_pivots_lie_in_their_95_percent_regions(held_out_geometry_rows):
    """Each cable file alone and each cable session pooled, segmented with the penalty chosen
    without its session: the measured back pivot is inside the reported region (11 fits)."""
    pivots = [r for r in held_out_geometry_rows if r.quantity == "back pivot"]
    assert len(pivots) == 11 and all(r.right for r in pivots), [r for r in pivots if not r.right]


def test_held_out_table_normals_are_within_two_degrees(held_out_geometry_rows):
    """Measured 1.0-1.9 deg alone, 0.5-1.3 deg pooled: the recordings' frame is tilted per
    session (tests/test_real_fit.py), the target is 2 deg (12 fits)."""
    normals = [r for r in held_out_geometry_rows if r.quantity == "table normal"]
    assert len(normals) == 12 and max(r.error for r in normals) < 2.0


def test_copies_are_held_out_with_their_session():
    from contactlearn.evaluation import copy_folds

    folds = copy_folds(["plug_1", "plug_1 | 15 Hz", "rake_2 | 30 Hz"])
    assert folds["plug"] == ("plug_1", "plug_1 | 15 Hz") and folds["rake_1-5"] == ("rake_2 | 30 Hz",)
    assert folds["plug_less"] == ()


def test_every_degraded_copy_of_a_threading_take_is_learned_right():
    """The degradation benchmark's copies of plug_threading_1 (all 7 right at the default scale)."""
    from contactlearn.evaluation import degraded_copies

    path = shared_data_dir()
    if path is None:
        pytest.skip("real data (../shared/data) not present")
    files, expected = degraded_copies(path, ["plug_threading_1"])
    assert len(files) == len(expected) == 7
    for key, f in files.items():
        count = f.count_at(1.0)
        assert f.types(count) == tuple(expected[key]), key
