"""Constraint types: Jacobians against finite differences, gauges, canonical forms, guesses."""

from __future__ import annotations

from concurrent.futures import ThreadPoolExecutor

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from contactlearn.constraints import CONSTRAINT_TYPES, Hinge, LineOnPlane, Radius, get_constraint
from contactlearn.constraints.base import (
    AXIS_POINT_SPACING,
    CHUNK,
    OBJECT_MARGIN,
    OBJECT_REACH,
    chi2_quantile,
    chi_quantile,
    on_object,
    pose_columns,
    residual_rows,
)
from contactlearn.errors import FitError
from contactlearn.geometry import (
    apply_spatial_twist,
    pose_from_rotation_translation,
    pose_to_vector,
    vector_to_pose,
)

CONSTRAINED = [name for name, cls in CONSTRAINT_TYPES.items() if cls.n_rows]


def _random_params(cls, rng):
    params = {}
    for p in cls.params:
        value = rng.normal(scale=0.2, size=p.size)
        if p.unit_norm:
            value /= np.linalg.norm(value)
        params[p.name] = value.reshape(()) if p.size == 1 else value
    return params


def _random_pose(rng):
    R = Rotation.from_rotvec(rng.normal(scale=0.6, size=3)).as_matrix()
    return pose_from_rotation_translation(R, rng.normal(scale=0.3, size=3))


@pytest.mark.parametrize("name", CONSTRAINED)
def test_twist_jacobian_matches_finite_differences(name):
    cls = get_constraint(name)
    rng = np.random.default_rng(1)
    for _ in range(3):
        params, T = _random_params(cls, rng), _random_pose(rng)
        J = cls.jacobian(params, T, kind="twist")
        eps = 1e-6
        fd = np.column_stack([
            (cls.residuals(params, apply_spatial_twist(T, eps * e)[None])[0]
             - cls.residuals(params, apply_spatial_twist(T, -eps * e)[None])[0]) / (2 * eps)
            for e in np.eye(6)
        ])  # fmt: skip
        np.testing.assert_allclose(J, fd, atol=1e-6)


@pytest.mark.parametrize("name", CONSTRAINED)
def test_euler_jacobian_matches_finite_differences(name):
    cls = get_constraint(name)
    rng = np.random.default_rng(2)
    params, T = _random_params(cls, rng), _random_pose(rng)
    x = pose_to_vector(T)
    eps = 1e-6
    fd = np.column_stack([
        (cls.residuals(params, vector_to_pose(x + eps * e)[None])[0]
         - cls.residuals(params, vector_to_pose(x - eps * e)[None])[0]) / (2 * eps)
        for e in np.eye(6)
    ])  # fmt: skip
    np.testing.assert_allclose(cls.jacobian(params, T, kind="euler"), fd, atol=1e-6)


@pytest.mark.parametrize("cls", [LineOnPlane, Hinge])
def test_initial_guess_satisfies_the_gauge(cls):
    rng = np.random.default_rng(3)
    poses = np.stack([_random_pose(rng) for _ in range(30)])
    guess = cls.initial_guess(poses, rng.normal(scale=0.05, size=(4, 3)))
    p0, p1 = guess["p0"], guess["p1"]
    assert np.linalg.norm(p1 - p0) == pytest.approx(AXIS_POINT_SPACING)
    assert np.linalg.norm(p0) == pytest.approx(np.linalg.norm(p1))


def test_line_on_plane_canonical_normal_points_up():
    params = {"normal": np.array([0.0, 0.1, -1.0]) / np.sqrt(1.01), "offset": np.asarray(-0.02),
              "p0": np.zeros(3), "p1": np.array([0.1, 0, 0])}  # fmt: skip
    out = LineOnPlane.canonical(params)
    assert out["normal"][2] > 0 and float(out["offset"]) == pytest.approx(0.02)
    rng = np.random.default_rng(4)
    poses = np.stack([_random_pose(rng) for _ in range(5)])
    np.testing.assert_allclose(np.abs(LineOnPlane.residuals(out, poses)),
                               np.abs(LineOnPlane.residuals(params, poses)))  # fmt: skip


def test_radius_guess_is_exact_on_a_noise_free_sphere():
    rng = np.random.default_rng(5)
    d = rng.normal(size=(50, 3))
    points = np.array([0.1, -0.2, 0.3]) + 0.25 * d / np.linalg.norm(d, axis=1, keepdims=True)
    poses = pose_from_rotation_translation(np.broadcast_to(np.eye(3), (50, 3, 3)), points)
    guess = Radius.initial_guess(poses)
    np.testing.assert_allclose(guess["center"], [0.1, -0.2, 0.3], atol=1e-9)
    assert float(guess["radius"]) == pytest.approx(0.25)


def test_unknown_type_lists_the_known_ones():
    with pytest.raises(FitError, match="unknown constraint type 'sphere': expected one of free"):
        get_constraint("sphere")


@pytest.mark.parametrize("dof", [1, 2, 3, 6])
@pytest.mark.parametrize("probability", [0.25, 0.5, 0.95])
def test_chi_quantiles_match_scipy_stats(probability, dof):
    from scipy.stats import chi, chi2

    assert chi2_quantile(probability, dof) == pytest.approx(chi2.ppf(probability, dof), rel=1e-10)
    assert chi_quantile(probability, dof) == pytest.approx(chi.ppf(probability, dof), rel=1e-10)


def test_learning_on_given_labels_does_not_import_scikit_learn():
    import os
    import subprocess
    import sys
    from pathlib import Path

    import contactlearn

    code = (
        "import sys; "
        "from contactlearn.pipeline import fit_task; "
        "from contactlearn.synthetic import cable_demo; "
        "fit_task([cable_demo(seed=0).demo], use_labels=True); "
        "print(sorted(m for m in ('sklearn', 'scipy.stats') if m in sys.modules))"
    )
    env = {**os.environ, "PYTHONPATH": str(Path(contactlearn.__file__).parents[1])}
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True,
                         env=env)  # fmt: skip
    assert out.stdout.strip() == "[]"


def test_a_contact_is_on_the_object_within_twice_its_keypoint_extent_and_a_margin():
    cls = get_constraint("line_on_plane")
    keypoints = np.array([[0.1, 0.0, 0.0], [-0.1, 0.0, 0.0], [0.0, 0.05, 0.0]])  # extent 0.1 m
    edge = {"normal": np.array([0.0, 0.0, 1.0]), "offset": np.asarray(0.0)}
    near = {**edge, "p0": np.array([0.1, 0.0, -0.05]), "p1": np.array([-0.1, 0.0, -0.05])}
    far = {**edge, "p0": np.array([0.1, 0.0, -0.35]), "p1": np.array([-0.1, 0.0, -0.35])}
    assert OBJECT_REACH * 0.1 + OBJECT_MARGIN < np.linalg.norm(far["p0"])
    assert on_object(cls, near, keypoints) and not on_object(cls, far, keypoints)
    assert on_object(cls, far, None)  # one tracked point: no extent to hold it to


@pytest.mark.parametrize("name", CONSTRAINED)
@pytest.mark.parametrize("n_frames", [1, CHUNK, 2 * CHUNK + 5])
def test_chunked_residuals_equal_casadi_evaluating_all_frames_at_once(name, n_frames):
    cls = get_constraint(name)
    rng = np.random.default_rng(n_frames)
    theta = cls.flatten(_random_params(cls, rng))
    columns = pose_columns(np.stack([_random_pose(rng) for _ in range(n_frames)]))
    whole = np.asarray(cls.residual_function().map(n_frames)(theta, columns)).T
    np.testing.assert_allclose(residual_rows(cls, theta, columns), whole, rtol=1e-15, atol=1e-15)


def test_chunked_residuals_from_many_threads_are_each_threads_own():
    cls = get_constraint("radius")
    rng = np.random.default_rng(7)
    columns = pose_columns(np.stack([_random_pose(rng) for _ in range(3 * CHUNK)]))
    thetas = [cls.flatten(_random_params(cls, rng)) for _ in range(8)]
    expected = [residual_rows(cls, theta, columns) for theta in thetas]
    with ThreadPoolExecutor(max_workers=4) as pool:
        for _ in range(5):
            got = list(pool.map(lambda theta: residual_rows(cls, theta, columns), thetas))
            for a, b in zip(got, expected, strict=True):
                np.testing.assert_array_equal(a, b)


@pytest.mark.parametrize("name", CONSTRAINED)
@pytest.mark.parametrize("exact", [False, True])
def test_chunked_normal_equations_equal_casadi_summing_all_frames_at_once(name, exact):
    from contactlearn.constraints.fit import _normal_equations, _NormalSums

    cls = get_constraint(name)
    rng = np.random.default_rng(3)
    n = 2 * CHUNK + 5
    theta = cls.flatten(_random_params(cls, rng))
    columns = pose_columns(np.stack([_random_pose(rng) for _ in range(n)]))
    weights = rng.uniform(0.0, 2.0, size=n)
    whole = _normal_equations(cls, exact).map(n, [True, False, False], [True, True, True])
    for got, expected in zip(_NormalSums(cls, columns, weights, exact=exact)(theta),
                             whole(theta, columns, weights[None, :]), strict=True):  # fmt: skip
        np.testing.assert_allclose(got, np.asarray(expected), rtol=1e-11, atol=1e-12)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_a_line_on_plane_guess_stays_on_the_object_when_the_object_hardly_turns(seed):
    """A rake sliding 4 s on a table turning by 0.3 degrees of noise only: the rows leave the
    edge point undetermined, and least squares alone put it metres off on the noise."""
    from contactlearn.constraints.base import on_object

    rng = np.random.default_rng(seed)
    keypoints = np.array([[0.15, 0.0, 0.0], [-0.15, 0.0, 0.0], [0.0, 0.2, 0.05]])  # [m] object frame
    n = 80
    rotations = Rotation.from_rotvec(rng.normal(scale=np.radians(0.3), size=(n, 3))).as_matrix()
    positions = np.column_stack([np.linspace(0.4, 0.6, n), 0.1 * np.sin(np.linspace(0, 3, n)), np.zeros(n)])
    poses = pose_from_rotation_translation(rotations, positions + rng.normal(scale=0.001, size=(n, 3)))
    guess = get_constraint("line_on_plane").initial_guess(poses, keypoints)
    assert on_object(get_constraint("line_on_plane"), guess, keypoints)
    assert np.degrees(np.arccos(abs(guess["normal"][2]))) < 2.0
