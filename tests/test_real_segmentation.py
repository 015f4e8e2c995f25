"""Segmentation of the shared real demonstrations against the authors' stored labels.

The labels only grade the result; the segmentation never sees them. Target (issue 2): the right
number of modes and >= 90 % frame agreement on every file (measured: every count right, 92-100 %).
The aim of 95 % is missed by the files marked ``xfail(strict=True)`` with the measured numbers,
so that a fix shows up as an unexpected pass. Skips when the data are absent.
"""

from __future__ import annotations

import numpy as np
import pytest

from contactlearn.demo import Demonstration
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


BELOW_AIM = {
    "plug_threading_1": "93.9 %: the second sphere starts 0.9 s early (15.3 s, labels 16.2 s)",
    "plug_threading_2": "92.2 %: the second sphere starts 1.5 s early (15.5 s, labels 17.0 s), "
    "where the first, fitted to its mode, stops holding",
}


def _aim_cases():
    for name in FILES:
        marks = [pytest.mark.xfail(strict=True, reason=BELOW_AIM[name])] if name in BELOW_AIM else []
        yield pytest.param(name, marks=marks, id=name)


@pytest.mark.parametrize("name", list(_aim_cases()))
def test_agreement_meets_the_aim(data_dir, name):
    t, kp, reference = _load(data_dir, name)
    seg = segment(t, kp.poses, pose_kind=kp.pose_kind, keypoints=kp.reference)
    assert np.mean(seg.labels == reference) >= 0.95


@pytest.mark.parametrize("name", list(FILES))
def test_modes_and_agreement_meet_the_target(data_dir, name):
    t, kp, reference = _load(data_dir, name)
    seg = segment(t, kp.poses, pose_kind=kp.pose_kind, keypoints=kp.reference)
    assert seg.n_modes == FILES[name]
    assert np.mean(seg.labels == reference) >= 0.90


@pytest.mark.parametrize("name", list(FILES))
def test_given_the_count_every_file_meets_the_target(data_dir, name):
    """92-100 % measured (plug_threading_2 the least)."""
    t, kp, reference = _load(data_dir, name)
    seg = segment(t, kp.poses, n_modes=FILES[name], pose_kind=kp.pose_kind, keypoints=kp.reference)
    assert np.mean(seg.labels == reference) >= 0.90
