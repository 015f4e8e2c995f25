"""Constraint fitting on synthetic frames with known geometry (seeded noise, stated tolerances)."""

from __future__ import annotations

import json

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from contactlearn.constraints.fit import fit_constraint
from contactlearn.errors import FitError
from contactlearn.geometry import pose_from_rotation_translation, poses_from_positions
from contactlearn.keypoints import poses_from_keypoints
from contactlearn.synthetic import rake_demo

CENTER = np.array([-0.31, -0.36, -0.04])


def sphere_poses(*, n=300, radius=0.29, sweep=0.5, noise=0.001, seed=0, center=CENTER):
    """Positions (as poses) on a patch of half-width ``sweep`` [rad] of a sphere, white noise."""
    rng = np.random.default_rng(seed)
    s = np.linspace(0.0, 1.0, n)
    azimuth = -np.pi / 2 + sweep * np.sin(2 * np.pi * s)
    elevation = 0.6 + 0.5 * sweep * np.sin(4 * np.pi * s + 0.3)
    d = np.column_stack([np.cos(elevation) * np.cos(azimuth), np.cos(elevation) * np.sin(azimuth),
                         np.sin(elevation)])  # fmt: skip
    return poses_from_positions(center + radius * d + rng.normal(scale=noise, size=(n, 3)))


def wander_positions(*, n=200, scale=0.04, seed=0):
    """A free-space path: a smoothed 3-D random walk of about ``scale`` [m]."""
    rng = np.random.default_rng(seed)
    walk = np.cumsum(rng.normal(size=(n + 20, 3)), axis=0)
    smooth = np.stack([np.convolve(walk[:, k], np.ones(20) / 20, mode="valid")[:n] for k in range(3)], 1)
    smooth -= smooth.mean(axis=0)
    return np.array([-0.2, -0.5, 0.1]) + scale * smooth / smooth.std(axis=0)


def wander_poses(*, n=200, seed=0):
    """Free-space SE(3) poses: a random path with a smoothly wandering orientation."""
    rng = np.random.default_rng(seed + 100)
    angles = np.cumsum(rng.normal(scale=0.03, size=(n, 3)), axis=0)
    return pose_from_rotation_translation(Rotation.from_rotvec(angles).as_matrix(),
                                          wander_positions(n=n, seed=seed))  # fmt: skip


def rake_modes(seed=0):
    """Poses recovered from the synthetic rake's keypoints, split by its true modes."""
    demo = rake_demo(seed=seed)
    recovered = poses_from_keypoints(demo.demo.keypoints)
    labels = demo.demo.labels[recovered.kept]
    modes = [recovered.poses[labels == k] for k in range(len(demo.types))]
    return modes, recovered.reference, demo.truth


def pivot_poses(*, n=200, noise=0.0005, seed=0):
    """SE(3) poses rotating about an object point q held at a base point c (a fixed point)."""
    rng = np.random.default_rng(seed)
    q, c = np.array([0.02, -0.05, 0.1]), np.array([-0.3, -0.4, 0.05])
    s = np.linspace(0, 1, n)
    rotvec = np.column_stack([0.5 * np.sin(2 * np.pi * s), 0.4 * np.cos(3 * np.pi * s), 0.3 * s])
    R = Rotation.from_rotvec(rotvec).as_matrix()
    p = c - np.einsum("nij,j->ni", R, q) + rng.normal(scale=noise, size=(n, 3))
    return pose_from_rotation_translation(R, p), q, c


def test_sphere_recovered_within_tolerance_and_region():
    fit = fit_constraint("radius", sphere_poses())
    assert np.linalg.norm(fit.params["center"] - CENTER) < 0.005
    assert float(fit.params["radius"]) == pytest.approx(0.29, abs=0.003)
    assert fit.converged and fit.solver == "Solve_Succeeded" and fit.iterations > 0
    assert fit.rms == pytest.approx(0.001, rel=0.25)
    assert fit.in_region("center", CENTER) and fit.in_region("radius", 0.29)
    assert fit.determined and fit.advice == ""
    assert set(fit.covariance) == {"center", "radius"}
    assert fit.covariance["center"].shape == (3, 3) and fit.covariance["radius"].shape == (1, 1)


def test_small_patch_is_not_determined_and_says_what_to_do():
    fit = fit_constraint("radius", sphere_poses(sweep=0.02, n=200))
    assert not fit.determined
    assert "sweep the object over a wider patch" in fit.advice and "center" in fit.advice
    assert fit.in_region("center", CENTER)


def test_known_radius_is_honoured_and_pins_the_centre():
    poses = sphere_poses(sweep=0.1)
    free = fit_constraint("radius", poses)
    known = fit_constraint("radius", poses, known={"radius": 0.29})
    assert float(known.params["radius"]) == 0.29
    assert set(known.covariance) == {"center"}
    assert np.linalg.norm(known.params["center"] - CENTER) < 0.005
    assert known.half_widths()["center"] < free.half_widths()["center"]


def test_outlier_frames_do_not_drag_the_fit():
    poses = sphere_poses()
    wrong = poses_from_positions(wander_positions(n=60) + np.array([0.0, 0.0, 0.1]))
    fit = fit_constraint("radius", np.concatenate([wrong, poses]))
    assert np.linalg.norm(fit.params["center"] - CENTER) < 0.005
    assert fit.inliers[:60].mean() < 0.2 and fit.inliers[60:].mean() > 0.95
    assert fit.n_frames == int(fit.inliers.sum())


def test_rake_edge_on_tilted_plane():
    modes, reference, truth = rake_modes()
    fit = fit_constraint("line_on_plane", modes[1], keypoints=reference)
    normal = truth[1]["normal"]
    angle = np.degrees(np.arccos(min(1.0, fit.params["normal"] @ normal)))
    assert angle < 0.5
    # The offset trades with the edge's height in the object frame (the rake tilts only
    # +-0.25 rad): weakly determined, within its region and 6 mm.
    assert float(fit.params["offset"]) == pytest.approx(float(truth[1]["offset"]), abs=0.006)
    assert fit.in_region("offset", truth[1]["offset"])
    assert np.linalg.norm(fit.params["normal"]) == pytest.approx(1.0)
    assert fit.rms < 0.002 and fit.converged


def test_hinge_axis_recovered():
    modes, reference, truth = rake_modes()
    fit = fit_constraint("hinge", modes[2], keypoints=reference)
    c0, c1 = fit.params["c0"], fit.params["c1"]
    axis = (c1 - c0) / np.linalg.norm(c1 - c0)
    true_axis = truth[2]["c1"] - truth[2]["c0"]
    true_axis /= np.linalg.norm(true_axis)
    assert np.degrees(np.arccos(min(1.0, abs(axis @ true_axis)))) < 1.5
    offset = truth[2]["c0"] - c0
    assert np.linalg.norm(offset - (offset @ axis) * axis) < 0.002
    assert np.linalg.norm(fit.params["p1"] - fit.params["p0"]) == pytest.approx(0.1)


def test_fixed_point_recovered():
    poses, q, c = pivot_poses()
    fit = fit_constraint("point", poses)
    assert np.linalg.norm(fit.params["point"] - q) < 0.002
    assert np.linalg.norm(fit.params["center"] - c) < 0.002
    assert fit.in_region("center", c)


def test_pooled_demos_use_groups():
    a, b = sphere_poses(seed=1, sweep=0.3), sphere_poses(seed=2, sweep=0.3)
    groups = np.r_[np.zeros(len(a), int), np.ones(len(b), int)]
    fit = fit_constraint("radius", np.concatenate([a, b]), groups=groups, random_state=3)
    assert np.linalg.norm(fit.params["center"] - CENTER) < 0.005 and fit.in_region("center", CENTER)


def test_free_fit_and_json():
    fit = fit_constraint("free", wander_poses())
    assert fit.params == {} and fit.rms == 0.0 and fit.determined and fit.inliers.all()
    out = fit_constraint("radius", sphere_poses()).to_dict()
    assert set(out) == {"n_frames", "rms", "max", "converged", "solver", "iterations", "covariance",
                        "determined", "advice"}  # fmt: skip
    assert np.asarray(json.loads(json.dumps(out))["covariance"]["center"]).shape == (3, 3)


def test_residuals_per_frame():
    poses = sphere_poses(noise=0.0)
    fit = fit_constraint("radius", poses)
    assert fit.residuals(poses).shape == (len(poses),)
    assert fit.residuals(poses).max() < 1e-6


def test_seeded_bootstrap_is_reproducible():
    poses = sphere_poses(sweep=0.2)
    a = fit_constraint("radius", poses, random_state=7).covariance["center"]
    b = fit_constraint("radius", poses, random_state=7).covariance["center"]
    np.testing.assert_array_equal(a, b)


@pytest.mark.parametrize("kind", ["radius", "point"])
def test_frames_that_do_not_move_are_a_fit_error(kind):
    """Issue 9, item 7: with casadi 3.8.2 IPOPT reported 50 identical frames 'converged' on a
    sphere of radius 9e-17 m; the fit checks the frames' spread itself."""
    resting = poses_from_positions(np.tile([0.1, 0.2, 0.3], (50, 1)))
    with pytest.raises(FitError, match="singular on these 50 frames: they do not move beyond their noise"):
        fit_constraint(kind, resting)


@pytest.mark.parametrize("kind", ["radius", "line_on_plane", "hinge"])
def test_frames_that_only_jitter_are_a_fit_error(kind):
    """1 mm of white noise about one pose: the spread is the noise's, no geometry is in it."""
    rng = np.random.default_rng(3)
    rotations = Rotation.from_rotvec(rng.normal(scale=1e-3, size=(80, 3))).as_matrix()
    jitter = pose_from_rotation_translation(rotations, [0.1, 0.2, 0.3] + rng.normal(scale=1e-3, size=(80, 3)))
    with pytest.raises(FitError, match="do not move beyond their noise"):
        fit_constraint(kind, jitter, keypoints=np.eye(3) * 0.05)


def test_frames_that_leave_parameters_free_are_a_fit_error():
    """A pure translation does not turn the object: no point of it stays fixed, and the rank
    of the fit's Jacobian (3 of 6) says so whatever the solver reports."""
    moving = poses_from_positions(wander_positions())
    with pytest.raises(FitError, match="singular on these .* frames: they fix 3 of its 6 parameter"):
        fit_constraint("point", moving)


@pytest.mark.parametrize(("seed", "frames"), [(1, 60), (4, 150)])
def test_a_line_fitted_to_a_hinge_never_diverges(seed, frames):
    """Issue 9, item 6: these hinge stages sent IPOPT's polish of a line_on_plane to an rms of
    2.6e12 m and 2.4e9 m (Restoration_Failed, Maximum_Iterations_Exceeded) and the result was
    handed on; a step that does not lower the objective is now never taken."""
    demo = rake_demo(seed=seed, frames_per_mode=frames)
    recovered = poses_from_keypoints(demo.demo.keypoints)
    hinge = recovered.poses[demo.demo.labels[recovered.kept] == 2]
    fit = fit_constraint("line_on_plane", hinge, keypoints=recovered.reference)
    assert fit.rms < 0.003 and fit.max < 0.01


def test_a_failed_polish_keeps_the_last_good_iterate(monkeypatch):
    """An IPOPT subproblem that fails and proposes a wild step: the Gauss-Newton iterate is kept,
    the fit says it did not converge and why."""
    import contactlearn.constraints.fit as fit_module

    class Diverging:
        def __call__(self, *, x0, **_):
            return {"x": np.full(len(x0), 1e6)}

        def stats(self):
            return {"success": False, "return_status": "Maximum_Iterations_Exceeded", "iter_count": 200}

    monkeypatch.setattr(fit_module, "_solver", lambda model: Diverging())
    fit = fit_constraint("radius", sphere_poses())
    assert np.linalg.norm(fit.params["center"] - CENTER) < 0.005 and fit.rms < 0.0015
    assert not fit.converged and fit.solver == "Maximum_Iterations_Exceeded; kept the last good iterate"


def test_known_hinge_point_keeps_the_fit_exact():
    modes, reference, truth = rake_modes()
    free = fit_constraint("hinge", modes[2], keypoints=reference)
    known = fit_constraint("hinge", modes[2], keypoints=reference, known={"c0": truth[2]["c0"]})
    np.testing.assert_array_equal(known.params["c0"], truth[2]["c0"])
    assert known.rms < 1.2 * free.rms and "c0" not in known.covariance


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"kind": "sphere"}, "unknown constraint type 'sphere'"),
        ({"poses": sphere_poses(n=9)}, "expected at least 10 frames, got 9"),
        ({"known": {"length": 0.3}}, "known parameter 'length' is not one of center, radius"),
        ({"known": {"center": [0.0, 1.0]}}, "known 'center' must be 3 finite number"),
        ({"groups": np.zeros(5)}, r"groups must have shape \(300,\)"),
    ],
)
def test_bad_input_is_a_fit_error(kwargs, message):
    args = {"kind": "radius", "poses": sphere_poses(), **kwargs}
    kind, poses = args.pop("kind"), args.pop("poses")
    with pytest.raises(FitError, match=message):
        fit_constraint(kind, poses, **args)


def test_pooled_takes_each_keep_their_radius_about_one_centre():
    """Issue 9, item 5: the keypoint sits on the plug's surface and the grasp changes, so takes
    of one task have radii a centimetre apart about one pivot."""
    radii = (0.28, 0.29, 0.27)
    poses = np.concatenate([sphere_poses(radius=r, seed=k, n=200) for k, r in enumerate(radii)])
    groups = np.repeat([0, 1, 2], 200)
    fit = fit_constraint("radius", poses, groups=groups)
    np.testing.assert_allclose(fit.per_demo["radius"], radii, atol=0.002)
    assert float(fit.params["radius"]) == pytest.approx(np.mean(radii), abs=0.002)
    assert np.linalg.norm(fit.params["center"] - CENTER) < 0.005 and fit.in_region("center", CENTER)
    assert fit.rms < 0.0012 and "radius per demonstration" in fit.solver
    assert fit.to_dict()["per_demo"]["radius"] == pytest.approx(fit.per_demo["radius"].tolist())
    one = fit_constraint("radius", poses, groups=groups, per_demo=False)
    assert one.per_demo == {} and one.rms > 0.005
