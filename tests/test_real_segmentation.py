"""Segmentation of the shared real demonstrations against the authors' stored labels.

The labels only grade the result; the segmentation never sees them. The counts, types and
agreement of each file held out (the penalty chosen on the other sessions) are asserted by
``test_real_heldout.py``; here, the aim and the agreement given the count. Target (issue 2): the right
number of modes and >= 90 % frame agreement on every file, aim 95 % (measured: every count right,
92.9-100 %). Skips when the data are absent.
"""

from __future__ import annotations

import numpy as np
import pytest

from contactlearn.demonstration import Demonstration
from contactlearn.keypoints import poses_from_keypoints
from contactlearn.segmentation import segment

FILES = {  # file: number of modes in the authors' notes (data README)
    **{f"plug_{i}": 2 for i in (1, 2, 3)},
    **{f"plug_less_{i}": 2 for i in (1, 2, 3)},
    **{f"plug_threading_{i}": 3 for i in (1, 2)},
    **{f"rake_{i}": 2 for i in (1, 2, 3, 4, 5)},
    **{f"rake_take2_{i}": 2 for i in (1, 2, 3)},
    **{f"rake_take2_hinge_{i}": 3 for i in (1, 2)},
}


def _load(data_dir, name):
    demo = Demonstration.from_csv(data_dir / "demos" / f"{name}.csv")
    kp = poses_from_keypoints(demo.keypoints)
    return demo.t[kp.kept], kp, demo.labels[kp.kept]


AIM_MISSES = {  # without the paper's mixture in the boundary rule (scikit-learn left out)
    "rake_take2_2": "92.9 %: contact begins 0.7 s before the label (0.4 s before the old rule's)",
}


@pytest.mark.parametrize(
    "name",
    [pytest.param(n, marks=[pytest.mark.xfail(strict=True, reason=AIM_MISSES[n])] if n in AIM_MISSES else [])
     for n in FILES],
)  # fmt: skip
def test_agreement_meets_the_aim(data_dir, name):
    t, kp, reference = _load(data_dir, name)
    seg = segment(t, kp.poses, pose_kind=kp.pose_kind, keypoints=kp.reference)
    assert np.mean(seg.labels == reference) >= 0.95


@pytest.mark.parametrize("name", list(FILES))
def test_given_the_count_every_file_meets_the_target(data_dir, name):
    """92.9-100 % measured."""
    t, kp, reference = _load(data_dir, name)
    seg = segment(t, kp.poses, n_modes=FILES[name], pose_kind=kp.pose_kind, keypoints=kp.reference)
    assert np.mean(seg.labels == reference) >= 0.90
