"""Accuracy on the real demonstrations, with the authors' stored labels as the segmentation.

The measured ground truth (data README) is used here only to check results, never in a fit.
Targets the fit does not reach yet are strict xfails that state the measured number.
"""

from __future__ import annotations

import numpy as np
import pytest

from contactlearn.constraints.fit import fit_constraint
from contactlearn.constraints.select import select_constraint
from contactlearn.demo import load_demo
from contactlearn.keypoints import poses_from_keypoints
from contactlearn.pipeline import learn_task

BACK_PIVOT = np.array([-0.31187662, -0.36479221, -0.03707742])
PLUG = ["plug_1", "plug_2", "plug_3"]
PLUG_LESS = ["plug_less_1", "plug_less_2", "plug_less_3"]
THREADING = ["plug_threading_1", "plug_threading_2"]
RAKE = ["rake_1", "rake_2", "rake_3", "rake_4", "rake_5", "rake_take2_1", "rake_take2_2", "rake_take2_3"]


def _modes(data_dir, name):
    demo = load_demo(data_dir / "demos" / f"{name}.csv")
    recovered = poses_from_keypoints(demo.keypoints)
    labels = demo.labels[recovered.kept]
    reference = None if recovered.pose_kind == "position" else recovered.reference
    return recovered.poses, labels, reference, recovered.pose_kind


def _pooled(data_dir, names, label):
    frames, groups = [], []
    for index, name in enumerate(names):
        poses, labels, _, _ = _modes(data_dir, name)
        frames.append(poses[labels == label])
        groups.append(np.full(int(np.sum(labels == label)), index))
    return np.concatenate(frames), np.concatenate(groups)


def _xfail(reason):
    return pytest.mark.xfail(strict=True, reason=reason)


COVERAGE = [
    *[pytest.param([n], id=n) for n in PLUG + PLUG_LESS + THREADING],
    pytest.param(PLUG, id="plug_1-3"),
    pytest.param(PLUG_LESS, id="plug_less_1-3"),
    pytest.param(THREADING, id="plug_threading_1-2"),
]


@pytest.mark.parametrize("names", COVERAGE)
def test_back_pivot_inside_the_95_percent_region(data_dir, names):
    frames, groups = _pooled(data_dir, names, 1)
    fit = fit_constraint("radius", frames, groups=groups)
    assert fit.in_region("center", BACK_PIVOT)


@pytest.mark.parametrize("names", [PLUG, PLUG_LESS], ids=["plug_1-3", "plug_less_1-3"])
def test_known_radius_pins_the_pooled_back_pivot(data_dir, names):
    frames, groups = _pooled(data_dir, names, 1)
    fit = fit_constraint("radius", frames, groups=groups, known={"radius": 0.28})
    assert np.linalg.norm(fit.params["center"] - BACK_PIVOT) < 0.025
    assert float(fit.params["radius"]) == 0.28 and "radius" not in fit.covariance


@pytest.mark.parametrize("name", PLUG + PLUG_LESS)
def test_single_demos_do_not_determine_the_pivot(data_dir, name):
    frames, groups = _pooled(data_dir, [name], 1)
    fit = fit_constraint("radius", frames)
    assert not fit.determined and "wider patch" in fit.advice


def _normal_angle(data_dir, name):
    poses, labels, reference, _ = _modes(data_dir, name)
    fit = fit_constraint("line_on_plane", poses[labels == 1], keypoints=reference)
    return np.degrees(np.arccos(abs(fit.params["normal"][2])))


@pytest.mark.parametrize("name", RAKE)
def test_rake_table_normal_near_vertical(data_dir, name):
    assert _normal_angle(data_dir, name) < 2.0


@pytest.mark.parametrize("name", RAKE)
@_xfail("measured 1.0-1.9 degrees: the head keypoints' own tracks tilt 1-2 degrees")
def test_rake_table_normal_within_one_degree(data_dir, name):
    assert _normal_angle(data_dir, name) < 1.0


SELECTION = [
    *[pytest.param(n, ["free", "radius"], id=n) for n in ["plug_1", "plug_2", "plug_3"]],
    *[pytest.param(n, ["free", "radius"], id=n) for n in ["plug_less_1", "plug_less_2"]],
    pytest.param("plug_less_3", ["free", "radius"], id="plug_less_3",
                 marks=_xfail("free space on a sphere: held-out 1.4 mm < 3 mm")),  # fmt: skip
    pytest.param("plug_threading_1", ["free", "radius", "radius"], id="plug_threading_1"),
    pytest.param("plug_threading_2", ["free", "radius", "radius"], id="plug_threading_2",
                 marks=_xfail("back-pivot contact held-out 7.4 mm > 3 mm")),  # fmt: skip
    *[pytest.param(n, ["free", "line_on_plane"], id=n) for n in RAKE],
    *[pytest.param(n, ["free", "line_on_plane", "hinge"], id=n)
      for n in ["rake_take2_hinge_1", "rake_take2_hinge_2"]],  # fmt: skip
]


@pytest.mark.parametrize(("name", "expected"), SELECTION)
def test_selection_on_stored_labels(data_dir, name, expected):
    poses, labels, reference, kind = _modes(data_dir, name)
    chosen = []
    for label in range(len(expected)):
        fit, _ = select_constraint(poses[labels == label], pose_kind=kind, keypoints=reference)
        chosen.append(fit.type)
    assert chosen == expected


POOLED_SELECTION = [
    pytest.param(PLUG, ["free", "radius"], id="plug_1-3"),
    pytest.param(PLUG_LESS, ["free", "radius"], id="plug_less_1-3"),
    pytest.param(THREADING, ["free", "radius", "radius"], id="plug_threading_1-2",
                 marks=_xfail("pooled front-pivot contact held-out 3.2 mm > 3 mm")),  # fmt: skip
    pytest.param(["rake_take2_hinge_1", "rake_take2_hinge_2"], ["free", "line_on_plane", "hinge"],
                 id="rake_take2_hinge_1-2"),  # fmt: skip
]


@pytest.mark.parametrize(("names", "expected"), POOLED_SELECTION)
def test_selection_on_pooled_stored_labels(data_dir, names, expected):
    demos = [load_demo(data_dir / "demos" / f"{name}.csv") for name in names]
    result = learn_task(demos, use_labels=True)
    assert [fit.type for fit in result.fits] == expected
