"""Rigid-body geometry: SE(3) matrices, pose vectors, twists, wrenches, Kabsch.

Conventions (used throughout contactlearn)
------------------------------------------
- A pose ``T_a_in_b`` is a (4, 4) homogeneous matrix mapping coordinates in frame a to frame b.
- A pose vector is ``[x, y, z, rx, ry, rz]``: translation [m] and extrinsic XYZ Euler angles
  [rad] (scipy's ``"xyz"``), as in the paper.
- A twist is ``[v, w]`` (linear [m/s or m], angular [rad/s or rad]); a wrench is ``[f, tau]``
  ([N], [N m]). A *spatial* twist/wrench of a body is taken at the body's origin with the
  axes of the base frame, so that ``wrench @ twist`` is mechanical power.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.spatial.transform import Rotation

Array = NDArray[np.float64]

_EULER = "xyz"  # extrinsic X, then Y, then Z


def _as_float_array(value: ArrayLike, name: str) -> Array:
    array = np.asarray(value, dtype=np.float64)
    if not np.all(np.isfinite(array)):
        msg = f"{name}: expected finite values, got NaN or Inf"
        raise ValueError(msg)
    return array


def check_pose(T: ArrayLike, *, name: str = "pose", tol: float = 1e-5) -> Array:
    """Validate one homogeneous transform.

    Parameters
    ----------
    T : (4, 4) array_like
        Homogeneous transform with a rotation block (orthonormal, det +1).
    name : str
        Used in the error message.
    tol : float
        Tolerance on orthonormality and on the last row.

    Returns
    -------
    (4, 4) float64 ndarray
    """
    array = _as_float_array(T, name)
    if array.shape != (4, 4):
        msg = f"{name}: expected a homogeneous transform with shape (4, 4), got {array.shape}"
        raise ValueError(msg)
    _check_rotations(array[None, :3, :3], name, tol)
    if not np.allclose(array[3], [0.0, 0.0, 0.0, 1.0], atol=tol):
        msg = f"{name}: expected last row [0, 0, 0, 1], got {array[3].tolist()}"
        raise ValueError(msg)
    return array


def check_poses(T: ArrayLike, *, name: str = "poses", tol: float = 1e-5) -> Array:
    """Validate a stack of homogeneous transforms, shape (N, 4, 4); see :func:`check_pose`."""
    array = _as_float_array(T, name)
    if array.ndim != 3 or array.shape[1:] != (4, 4):
        msg = f"{name}: expected homogeneous transforms with shape (N, 4, 4), got {array.shape}"
        raise ValueError(msg)
    _check_rotations(array[:, :3, :3], name, tol)
    if not np.allclose(array[:, 3], [0.0, 0.0, 0.0, 1.0], rtol=0.0, atol=tol):
        msg = f"{name}: expected last rows [0, 0, 0, 1]"
        raise ValueError(msg)
    return array


def _check_rotations(R: Array, name: str, tol: float) -> None:
    gram = np.einsum("nji,njk->nik", R, R)
    if not np.allclose(gram, np.eye(3), atol=tol) or np.any(np.linalg.det(R) < 0):
        msg = f"{name}: expected a rotation block (orthonormal, det +1)"
        raise ValueError(msg)


def pose_from_rotation_translation(R: ArrayLike, t: ArrayLike) -> Array:
    """Build homogeneous transforms.

    Parameters
    ----------
    R : (..., 3, 3) rotation matrices
    t : (..., 3) translations [m]

    Returns
    -------
    (..., 4, 4) homogeneous transforms
    """
    R = np.asarray(R, dtype=np.float64)
    t = np.asarray(t, dtype=np.float64)
    T = np.zeros(R.shape[:-2] + (4, 4))
    T[..., :3, :3] = R
    T[..., :3, 3] = t
    T[..., 3, 3] = 1.0
    return T


def poses_from_positions(positions: ArrayLike) -> Array:
    """Poses with identity rotation at the given positions: (N, 3) [m] -> (N, 4, 4)."""
    positions = np.asarray(positions, dtype=np.float64)
    R = np.broadcast_to(np.eye(3), positions.shape[:-1] + (3, 3))
    return pose_from_rotation_translation(R, positions)


def invert_pose(T: ArrayLike) -> Array:
    """Inverse of homogeneous transforms, shape (..., 4, 4) -> (..., 4, 4)."""
    T = np.asarray(T, dtype=np.float64)
    R_inv = np.swapaxes(T[..., :3, :3], -1, -2)
    t_inv = -np.einsum("...ij,...j->...i", R_inv, T[..., :3, 3])
    return pose_from_rotation_translation(R_inv, t_inv)


def transform_points(T: ArrayLike, points: ArrayLike) -> Array:
    """Map points by transforms: T (..., 4, 4), points (..., 3) -> (..., 3), broadcasting."""
    T = np.asarray(T, dtype=np.float64)
    points = np.asarray(points, dtype=np.float64)
    return np.einsum("...ij,...j->...i", T[..., :3, :3], points) + T[..., :3, 3]


def pose_to_vector(T: ArrayLike) -> Array:
    """Pose vectors [x, y, z, rx, ry, rz] ([m], extrinsic XYZ Euler [rad]) of (..., 4, 4) poses."""
    T = np.asarray(T, dtype=np.float64)
    flat = T.reshape(-1, 4, 4)
    euler = Rotation.from_matrix(flat[:, :3, :3]).as_euler(_EULER)
    out = np.concatenate([flat[:, :3, 3], euler], axis=1)
    return out.reshape(T.shape[:-2] + (6,))


def vector_to_pose(x: ArrayLike) -> Array:
    """Inverse of :func:`pose_to_vector`: (..., 6) -> (..., 4, 4)."""
    x = np.asarray(x, dtype=np.float64)
    flat = x.reshape(-1, 6)
    R = Rotation.from_euler(_EULER, flat[:, 3:]).as_matrix()
    return pose_from_rotation_translation(R, flat[:, :3]).reshape(x.shape[:-1] + (4, 4))


def skew(v: ArrayLike) -> Array:
    """Cross-product matrices: (..., 3) -> (..., 3, 3) with ``skew(a) @ b == cross(a, b)``."""
    v = np.asarray(v, dtype=np.float64)
    S = np.zeros(v.shape[:-1] + (3, 3))
    S[..., 0, 1], S[..., 0, 2] = -v[..., 2], v[..., 1]
    S[..., 1, 0], S[..., 1, 2] = v[..., 2], -v[..., 0]
    S[..., 2, 0], S[..., 2, 1] = -v[..., 1], v[..., 0]
    return S


def apply_spatial_twist(T: ArrayLike, twist: ArrayLike) -> Array:
    """Move a body by a small spatial twist taken at its origin in base axes.

    ``T' = [Exp(w) R, t + v]``: the origin translates by ``v`` [m] and the body rotates by
    the rotation vector ``w`` [rad] about its own origin, axes in the base frame. This is the
    perturbation by which constraint Jacobians are taken, so that ``J.T @ lam`` is a wrench at
    the object origin in base axes.

    Parameters
    ----------
    T : (4, 4) pose of the body in base
    twist : (6,) [v, w] in [m, rad], at the body origin, base axes
    """
    T = np.asarray(T, dtype=np.float64)
    twist = np.asarray(twist, dtype=np.float64)
    R = Rotation.from_rotvec(twist[3:]).as_matrix() @ T[:3, :3]
    return pose_from_rotation_translation(R, T[:3, 3] + twist[:3])


def exp_twist(twist: ArrayLike) -> Array:
    """SE(3) exponential of a body-fixed screw ``[v, w]`` (..., 6) -> (..., 4, 4)."""
    twist = np.asarray(twist, dtype=np.float64)
    flat = twist.reshape(-1, 6)
    v, w = flat[:, :3], flat[:, 3:]
    theta = np.linalg.norm(w, axis=1)
    R = Rotation.from_rotvec(w).as_matrix()
    W = skew(w)
    small = theta < 1e-9
    safe = np.where(small, 1.0, theta)
    a = np.where(small, 0.5, (1.0 - np.cos(safe)) / safe**2)
    b = np.where(small, 1.0 / 6.0, (safe - np.sin(safe)) / safe**3)
    V = np.eye(3) + a[:, None, None] * W + b[:, None, None] * (W @ W)
    t = np.einsum("nij,nj->ni", V, v)
    return pose_from_rotation_translation(R, t).reshape(twist.shape[:-1] + (4, 4))


def log_pose(T: ArrayLike) -> Array:
    """SE(3) logarithm, inverse of :func:`exp_twist`: (..., 4, 4) -> (..., 6) ``[v, w]``."""
    T = np.asarray(T, dtype=np.float64)
    flat = T.reshape(-1, 4, 4)
    w = Rotation.from_matrix(flat[:, :3, :3]).as_rotvec()
    theta = np.linalg.norm(w, axis=1)
    W = skew(w)
    small = theta < 1e-9
    safe = np.where(small, 1.0, theta)
    half = safe / 2.0
    c = np.where(small, 1.0 / 12.0, (1.0 - half * np.cos(half) / np.sin(half)) / safe**2)
    V_inv = np.eye(3) - 0.5 * W + c[:, None, None] * (W @ W)
    v = np.einsum("nij,nj->ni", V_inv, flat[:, :3, 3])
    return np.concatenate([v, w], axis=1).reshape(T.shape[:-2] + (6,))


def wrench_adjoint(T_a_in_b: ArrayLike) -> Array:
    """(6, 6) map of a wrench at frame a's origin in a's axes to b's origin in b's axes.

    ``f_b = R f_a``, ``tau_b = R tau_a + t x (R f_a)`` (the transpose of the inverse adjoint).
    """
    T = np.asarray(T_a_in_b, dtype=np.float64)
    R, t = T[:3, :3], T[:3, 3]
    A = np.zeros((6, 6))
    A[:3, :3] = R
    A[3:, 3:] = R
    A[3:, :3] = skew(t) @ R
    return A


def wrench_tcp_to_object(
    wrench_tcp: ArrayLike, T_tcp_in_base: ArrayLike, T_object_in_tcp: ArrayLike
) -> Array:
    """Express a wrench measured at the TCP at the object origin, in base axes.

    Parameters
    ----------
    wrench_tcp : (6,) or (N, 6) [N, N m]
        Wrench at the TCP origin, TCP axes (a wrist F/T sensor reading).
    T_tcp_in_base : (4, 4) or (N, 4, 4)
        TCP pose in the base frame [m].
    T_object_in_tcp : (4, 4)
        Object pose in the TCP frame (``T_object_to_tcp`` of ``object_to_tcp.json``).

    Returns
    -------
    (6,) or (N, 6) [N, N m] wrench at the object origin, base axes.
    """
    wrench_tcp = np.asarray(wrench_tcp, dtype=np.float64)
    T_tcp = np.asarray(T_tcp_in_base, dtype=np.float64)
    R = T_tcp[..., :3, :3]
    force = np.einsum("...ij,...j->...i", R, wrench_tcp[..., :3])
    torque_at_tcp = np.einsum("...ij,...j->...i", R, wrench_tcp[..., 3:])
    object_origin = transform_points(T_tcp, np.asarray(T_object_in_tcp)[:3, 3])
    lever = T_tcp[..., :3, 3] - object_origin  # from object origin to TCP origin
    torque = torque_at_tcp + np.cross(lever, force)
    return np.concatenate([force, torque], axis=-1)


def wrench_object_to_tcp(
    wrench_object: ArrayLike, T_tcp_in_base: ArrayLike, T_object_in_tcp: ArrayLike
) -> Array:
    """Inverse of :func:`wrench_tcp_to_object`: (6,) or (N, 6) [N, N m] -> TCP origin, TCP axes."""
    wrench_object = np.asarray(wrench_object, dtype=np.float64)
    T_tcp = np.asarray(T_tcp_in_base, dtype=np.float64)
    R = T_tcp[..., :3, :3]
    object_origin = transform_points(T_tcp, np.asarray(T_object_in_tcp)[:3, 3])
    lever = object_origin - T_tcp[..., :3, 3]
    torque_at_tcp = wrench_object[..., 3:] + np.cross(lever, wrench_object[..., :3])
    R_t = np.swapaxes(R, -1, -2)
    force = np.einsum("...ij,...j->...i", R_t, wrench_object[..., :3])
    torque = np.einsum("...ij,...j->...i", R_t, torque_at_tcp)
    return np.concatenate([force, torque], axis=-1)


def kabsch(source: ArrayLike, target: ArrayLike) -> tuple[Array, Array]:
    """Best rigid transforms mapping point sets ``source`` onto ``target`` (batched Kabsch).

    Minimizes ``sum_k ||R source_k + t - target_k||^2`` per frame, without scaling and
    without reflections (Umeyama's sign correction).

    Parameters
    ----------
    source : (K, 3) or (N, K, 3) points [m], e.g. keypoints in the object frame
    target : (N, K, 3) points [m], e.g. observed keypoints in the base frame

    Returns
    -------
    T : (N, 4, 4) transforms (source frame in target frame)
    residual : (N, K) [m] distance of each mapped source point to its target
    """
    target = np.asarray(target, dtype=np.float64)
    source = np.broadcast_to(np.asarray(source, dtype=np.float64), target.shape)
    mu_s = source.mean(axis=1, keepdims=True)
    mu_t = target.mean(axis=1, keepdims=True)
    H = np.einsum("nki,nkj->nij", source - mu_s, target - mu_t)
    U, _, Vt = np.linalg.svd(H)
    d = np.sign(np.linalg.det(np.einsum("nij,njk->nik", U, Vt)))
    D = np.zeros_like(H)
    D[:, 0, 0], D[:, 1, 1], D[:, 2, 2] = 1.0, 1.0, np.where(d == 0, 1.0, d)
    R = np.einsum("nji,njk,nlk->nil", Vt, D, U)  # V D U^T
    t = mu_t[:, 0] - np.einsum("nij,nj->ni", R, mu_s[:, 0])
    T = pose_from_rotation_translation(R, t)
    residual = np.linalg.norm(transform_points(T[:, None], source) - target, axis=2)
    return T, residual
