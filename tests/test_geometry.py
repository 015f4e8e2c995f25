"""Geometry round trips and checks against independent references."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays
from scipy.spatial.transform import Rotation

from contactlearn import geometry as g

finite = st.floats(-1.0, 1.0, allow_nan=False)
vec3 = arrays(np.float64, 3, elements=finite)


def random_poses(n, seed=0):
    rng = np.random.default_rng(seed)
    R = Rotation.random(n, random_state=seed).as_matrix()
    return g.pose_from_rotation_translation(R, rng.normal(size=(n, 3)))


@settings(max_examples=50, deadline=None)
@given(arrays(np.float64, 6, elements=st.floats(-1.2, 1.2)))
def test_pose_vector_round_trip(x):
    T = g.vector_to_pose(x)
    assert np.allclose(g.vector_to_pose(g.pose_to_vector(T)), T, atol=1e-9)


@settings(max_examples=50, deadline=None)
@given(vec3, vec3)
def test_exp_log_round_trip(v, w):
    twist = np.concatenate([v, 1.5 * w])  # |w| < pi, where log is unique
    assert np.allclose(g.log_pose(g.exp_twist(twist)), twist, atol=1e-8)


def test_exp_matches_matrix_exponential():
    from scipy.linalg import expm

    twist = np.array([0.1, -0.2, 0.3, 0.4, -0.5, 0.6])
    hat = np.zeros((4, 4))
    hat[:3, :3] = g.skew(twist[3:])
    hat[:3, 3] = twist[:3]
    assert np.allclose(g.exp_twist(twist), expm(hat), atol=1e-12)


def test_invert_pose():
    T = random_poses(5)
    assert np.allclose(g.invert_pose(T) @ T, np.eye(4), atol=1e-12)


@settings(max_examples=50, deadline=None)
@given(arrays(np.float64, 6, elements=st.floats(-50, 50)), st.integers(0, 1000))
def test_wrench_tcp_object_round_trip(wrench, seed):
    T_tcp, T_obj = random_poses(2, seed)
    there = g.wrench_tcp_to_object(wrench, T_tcp, T_obj)
    assert np.allclose(g.wrench_object_to_tcp(there, T_tcp, T_obj), wrench, atol=1e-9)


def test_wrench_transform_preserves_power():
    """Power of a wrench on a rigid motion is frame independent (independent reference)."""
    T_tcp, T_obj = random_poses(2, seed=3)
    wrench_tcp = np.array([3.0, -2.0, 5.0, 0.3, 0.1, -0.4])
    twist_obj = np.array([0.01, 0.02, -0.03, 0.05, -0.02, 0.04])  # at object origin, base axes
    # Velocity of the TCP origin (base axes) for the same rigid motion; angular velocity shared.
    lever = T_tcp[:3, 3] - g.transform_points(T_tcp, T_obj[:3, 3])
    v_tcp = twist_obj[:3] + np.cross(twist_obj[3:], lever)
    R = T_tcp[:3, :3]
    twist_tcp = np.concatenate([R.T @ v_tcp, R.T @ twist_obj[3:]])
    wrench_obj = g.wrench_tcp_to_object(wrench_tcp, T_tcp, T_obj)
    assert wrench_obj @ twist_obj == pytest.approx(wrench_tcp @ twist_tcp, rel=1e-12)


def test_wrench_adjoint_matches_tcp_to_object():
    T_tcp, T_obj = random_poses(2, seed=4)
    wrench = np.array([1.0, 2.0, 3.0, 0.4, 0.5, 0.6])
    # Wrench at TCP -> base origin, then shift the reference point to the object origin.
    at_base = g.wrench_adjoint(T_tcp) @ wrench
    p = g.transform_points(T_tcp, T_obj[:3, 3])
    shifted = np.concatenate([at_base[:3], at_base[3:] - np.cross(p, at_base[:3])])
    assert np.allclose(shifted, g.wrench_tcp_to_object(wrench, T_tcp, T_obj), atol=1e-12)


def test_kabsch_recovers_transform_and_reports_residual():
    rng = np.random.default_rng(7)
    source = rng.normal(size=(4, 3)) * 0.1
    T_true = random_poses(6, seed=7)
    target = g.transform_points(T_true[:, None], source)
    target[2, 1] += [0.0, 0.0, 0.01]
    T, residual = g.kabsch(source, target)
    clean = [0, 1, 3, 4, 5]
    assert np.allclose(T[clean], T_true[clean], atol=1e-10)
    assert residual[clean].max() < 1e-10
    assert residual[2].max() > 0.004


def test_kabsch_never_returns_a_reflection():
    source = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1.0]])
    mirrored = source * [1, 1, -1]
    T, _ = g.kabsch(source, mirrored[None])
    assert np.linalg.det(T[0, :3, :3]) == pytest.approx(1.0)


def test_apply_spatial_twist_rotates_about_origin():
    T = random_poses(1, seed=2)[0]
    moved = g.apply_spatial_twist(T, [0, 0, 0, 0, 0, 0.1])
    assert np.allclose(moved[:3, 3], T[:3, 3])
    assert np.allclose(moved[:3, :3], Rotation.from_rotvec([0, 0, 0.1]).as_matrix() @ T[:3, :3])


def test_check_pose_errors_name_shape():
    with pytest.raises(ValueError, match=r"shape \(4, 4\), got \(3, 4\)"):
        g.check_pose(np.zeros((3, 4)))
    with pytest.raises(ValueError, match="rotation block"):
        g.check_pose(np.diag([1.0, 1.0, -1.0, 1.0]))
    with pytest.raises(ValueError, match="NaN or Inf"):
        g.check_pose(np.full((4, 4), np.nan))
    with pytest.raises(ValueError, match=r"shape \(N, 4, 4\)"):
        g.check_poses(np.eye(4))
