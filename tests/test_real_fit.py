"""Accuracy on the real demonstrations, with the authors' stored labels as the segmentation.

The measured ground truth (data README) is used here only to check results, never in a fit.
Targets the fit does not reach yet are strict xfails that state the measured number.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from contactlearn.constraints.fit import fit_constraint
from contactlearn.constraints.select import select_constraint
from contactlearn.demonstration import load_demo
from contactlearn.geometry import transform_points
from contactlearn.keypoints import poses_from_keypoints
from contactlearn.pipeline import fit_task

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
@_xfail(
    "measured 1.02-1.94 deg; the tilt is in the data, not the fit: each session's demos "
    "agree within 0.4 deg (rake_1-5 1.7-1.9, take2 1.0-1.1) and the same motions on a known "
    "plane are recovered within 0.4 deg (test_rake_table_normal_recovered_on_the_real_motion)"
)
def test_rake_table_normal_within_one_degree(data_dir, name):
    assert _normal_angle(data_dir, name) < 1.0


def _onto_plane(poses, edge, normal, offset):
    """Poses (N, 4, 4) moved so the object edge (p0, p1 object [m]) lies exactly on
    ``normal . x = offset``: each frame turned about the edge midpoint until the edge is parallel
    to the plane, then shifted along the normal. The motion on the plane is kept."""
    rotations, origins = poses[:, :3, :3], poses[:, :3, 3]
    ends = [np.einsum("nij,j->ni", rotations, q) + origins for q in edge]
    mid, along = (ends[0] + ends[1]) / 2, ends[1] - ends[0]
    flat = along - np.outer(along @ normal, normal)
    axis = np.cross(along, flat)
    sin = np.linalg.norm(axis, axis=1) / np.linalg.norm(along, axis=1) / np.linalg.norm(flat, axis=1)
    turn = Rotation.from_rotvec(axis / np.linalg.norm(axis, axis=1)[:, None]
                                * np.arcsin(sin)[:, None]).as_matrix()  # fmt: skip
    out = poses.copy()
    out[:, :3, :3] = turn @ rotations
    out[:, :3, 3] = np.einsum("nij,nj->ni", turn, origins - mid) + mid
    out[:, :3, 3] -= np.outer(mid @ normal - offset, normal)
    return out


@pytest.mark.parametrize("name", [*RAKE, "rake_take2_hinge_1", "rake_take2_hinge_2"])
def test_rake_table_normal_recovered_on_the_real_motion(data_dir, name):
    """The demo's own contact motion, put exactly on a known tilted plane and observed through
    its four keypoints with 1 mm noise, gives back the plane: the fit is not what tilts."""
    poses, labels, reference, _ = _modes(data_dir, name)
    contact = poses[labels == 1]
    fit = fit_constraint("line_on_plane", contact, keypoints=reference, uncertainty=False)
    truth = np.array([0.03, -0.02, 1.0]) / np.linalg.norm([0.03, -0.02, 1.0])
    tilt = Rotation.align_vectors([truth], [fit.params["normal"]])[0].as_matrix()
    turned = contact.copy()
    turned[:, :3] = tilt @ contact[:, :3]
    moved = _onto_plane(turned, (fit.params["p0"], fit.params["p1"]), truth, 0.02)
    rng = np.random.default_rng(7)
    keypoints = transform_points(moved[:, None], reference)
    recovered = poses_from_keypoints(keypoints + rng.normal(scale=0.001, size=keypoints.shape))
    refit = fit_constraint("line_on_plane", recovered.poses, keypoints=recovered.reference,
                           uncertainty=False)  # fmt: skip
    assert np.degrees(np.arccos(min(abs(refit.params["normal"] @ truth), 1.0))) < 0.5


SELECTION = [
    *[pytest.param(n, ["free", "radius"], id=n) for n in ["plug_1", "plug_2", "plug_3"]],
    *[pytest.param(n, ["free", "radius"], id=n) for n in ["plug_less_1", "plug_less_2"]],
    pytest.param(
        "plug_less_3",
        ["free", "radius"],
        id="plug_less_3",
        marks=_xfail("free space on a sphere: held-out 1.4 mm < 3 mm"),
    ),  # fmt: skip
    pytest.param("plug_threading_1", ["free", "radius", "radius"], id="plug_threading_1"),
    pytest.param(
        "plug_threading_2",
        ["free", "radius", "radius"],
        id="plug_threading_2",
        marks=_xfail("back-pivot contact held-out 7.4 mm > 3 mm"),
    ),  # fmt: skip
    *[pytest.param(n, ["free", "line_on_plane"], id=n) for n in RAKE],
    *[
        pytest.param(n, ["free", "line_on_plane", "hinge"], id=n)
        for n in ["rake_take2_hinge_1", "rake_take2_hinge_2"]
    ],  # fmt: skip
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
    pytest.param(THREADING, ["free", "radius", "radius"], id="plug_threading_1-2"),
    pytest.param(RAKE[:5], ["free", "line_on_plane"], id="rake_1-5"),
    pytest.param(RAKE[5:], ["free", "line_on_plane"], id="rake_take2_1-3"),
    pytest.param(
        ["rake_take2_hinge_1", "rake_take2_hinge_2"],
        ["free", "line_on_plane", "hinge"],
        id="rake_take2_hinge_1-2",
    ),  # fmt: skip
]


@pytest.mark.parametrize(("names", "expected"), POOLED_SELECTION)
def test_selection_on_pooled_stored_labels(data_dir, names, expected):
    demos = [load_demo(data_dir / "demos" / f"{name}.csv") for name in names]
    result = fit_task(demos, use_labels=True)
    assert [fit.type for fit in result.fits] == expected


@pytest.mark.parametrize(("names", "expected"), [pytest.param(*p.values, id=p.id) for p in POOLED_SELECTION])
def test_selection_on_pooled_automatic_segmentation(data_dir, names, expected):
    demos = [load_demo(data_dir / "demos" / f"{name}.csv") for name in names]
    assert [fit.type for fit in fit_task(demos).fits] == expected


@pytest.mark.parametrize(("name", "expected"), [pytest.param(*p.values, id=p.id) for p in SELECTION])
def test_selection_on_automatic_segmentation(data_dir, name, expected):
    result = fit_task([load_demo(data_dir / "demos" / f"{name}.csv")])
    assert [fit.type for fit in result.fits] == expected
