"""The synthetic generators satisfy the constraints they claim, exactly (before noise)."""

import numpy as np
import pytest

from contactlearn.constraints import get_constraint
from contactlearn.synthetic import cable_demo, rake_demo


@pytest.mark.parametrize("make", [cable_demo, rake_demo])
def test_truth_satisfies_constraints(make):
    synthetic = make(seed=3)
    for index, (kind, params) in enumerate(zip(synthetic.types, synthetic.truth, strict=True)):
        frames = synthetic.poses[synthetic.demo.labels == index]
        residual = get_constraint(kind).residuals(params, frames)
        assert np.abs(residual).max(initial=0.0) < 1e-12
        assert len(frames) == 150


def test_noise_is_seeded():
    a, b = cable_demo(seed=1).demo.keypoints, cable_demo(seed=1).demo.keypoints
    assert np.array_equal(a, b)
    assert not np.array_equal(a, cable_demo(seed=2).demo.keypoints)


def test_cable_pivots_are_the_same_for_every_seed():
    first, other = cable_demo(seed=0).truth, cable_demo(seed=5).truth
    for a, b in zip(first[1:], other[1:], strict=True):
        assert np.allclose(a["center"], b["center"]) and a["radius"] == b["radius"]
