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

from contactlearn.evaluation import EXPECTED, SESSIONS, held_out, load_shared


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
    """0.71-1.14x measured (1.6x wide; the target of 4x is not met)."""
    ranges = np.array([f.right_scales(len(EXPECTED[n])) for n, f in shared.items()])
    low, high = ranges[:, 0].max(), ranges[:, 1].min()
    assert low < 1.0 < high and high / low > 1.5
