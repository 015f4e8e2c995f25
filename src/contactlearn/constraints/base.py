"""The constraint interface and the machinery every constraint type shares.

A holonomic constraint ``h(x, theta) = 0`` ties the object pose ``x = (R, p)`` (object in base:
rotation R, origin p [m]) to geometric parameters ``theta``. A type defines only:

- ``params``: its parameter layout (name, size, frame, whether unit-norm);
- ``h(theta, R, p)``: the constraint rows, in CasADi symbols (SX), one call per frame;
- ``regularization(theta)``: beta(theta), a scalar added N times to the fit cost;
- ``initial_guess(poses, keypoints)``: a closed-form start for the solver.

Everything else — numeric residuals over many frames (vectorized with ``Function.map``),
Jacobians with respect to a spatial twist or to the paper's xyz+Euler vector, parameter
(un)flattening — is derived here, once, for all types.
"""

from __future__ import annotations

import threading
from abc import ABC, abstractmethod
from collections.abc import Mapping
from dataclasses import dataclass
from functools import cache
from typing import ClassVar, Literal

import casadi as ca
import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.special import gammaincinv

from ..errors import FitError

Array = NDArray[np.float64]
Params = dict[str, Array]
Frame = Literal["base", "object", "scalar"]


@dataclass(frozen=True)
class Param:
    """One geometric parameter of a constraint type.

    ``frame`` says where a point or direction lives: ``"base"`` (world), ``"object"`` (fixed in
    the object frame) or ``"scalar"`` (a length such as a radius or a plane offset) [m].
    """

    name: str
    size: int
    frame: Frame
    unit_norm: bool = False
    #: A length that must be > 0 (a radius).
    positive: bool = False


class Constraint(ABC):
    """A constraint type. Subclasses are stateless: parameters are passed in."""

    type: ClassVar[str]
    params: ClassVar[tuple[Param, ...]] = ()
    n_rows: ClassVar[int] = 0
    #: False when h depends on the object position only (then only forces load it).
    uses_orientation: ClassVar[bool] = True
    #: Number of independent directions the constraint removes (the rank of its Jacobian).
    dof_removed: ClassVar[int] = 0
    #: Parameters that can slide without changing h (a gauge freedom) and that :meth:`gauge` pins.
    gauge_params: ClassVar[tuple[str, ...]] = ()
    #: Scalar parameters that may differ between demonstrations of one task while the rest of
    #: the geometry is shared (a cable's effective length changes with the grasp).
    nuisance: ClassVar[tuple[str, ...]] = ()
    #: Pairs of points that must differ (two points of one line or axis).
    distinct_pairs: ClassVar[tuple[tuple[str, str], ...]] = ()

    @staticmethod
    @abstractmethod
    def h(theta: dict[str, ca.SX], R: ca.SX, p: ca.SX) -> ca.SX:
        """Constraint rows (n_rows, 1) for one frame: R (3, 3), p (3, 1) object in base [m]."""

    @staticmethod
    def regularization(theta: dict[str, ca.SX]) -> ca.SX:
        """beta(theta): a scalar [m^2] that the fit adds N times to its cost."""
        return ca.SX(0)

    @staticmethod
    def gauge(theta: dict[str, ca.SX]) -> ca.SX:
        """Equality rows (k, 1) = 0 that fix the gauge freedoms of ``gauge_params`` (none here)."""
        return ca.SX(0, 1)

    @classmethod
    def to_chart(cls, params: Params, poses: Array) -> Array | None:
        """Coordinates in which the fit's uncertainty is close to Gaussian, or None (use params).

        ``poses`` (N, 4, 4) are the fitted frames. A type that defines a chart also defines
        :meth:`from_chart`; the fit propagates its covariance through the chart by sampling.
        """
        return None

    @classmethod
    def from_chart(cls, charts: Array) -> Params:
        """Chart coordinates (S, k) -> parameters, each (S, size); see :meth:`to_chart`."""
        raise NotImplementedError

    @classmethod
    def canonical(cls, params: Params) -> Params:
        """The same geometry in a unique form (e.g. a plane normal's sign); identity here."""
        return params

    @classmethod
    @abstractmethod
    def initial_guess(cls, poses: Array, keypoints: Array | None = None) -> Params:
        """Closed-form start: poses (N, 4, 4) object in base [m]; keypoints (K, 3) object frame."""

    @classmethod
    def initial_guess_grouped(cls, poses: Array, groups: Array, n_groups: int,
                              keypoints: Array | None = None) -> list[Params]:  # fmt: skip
        """Closed-form start for several demonstrations, one parameter set per group 0 ..
        ``n_groups - 1``: the ``nuisance`` parameters per group, the rest shared (here all
        shared: :meth:`initial_guess` of all the frames).

        poses (N, 4, 4) object in base [m]; groups (N,) int, the demonstration of each frame.
        """
        params = cls.initial_guess(poses, keypoints)
        return [dict(params) for _ in range(n_groups)]

    # --- derived, shared by all types -------------------------------------------------------

    @classmethod
    def n_params(cls) -> int:
        return sum(param.size for param in cls.params)

    @classmethod
    def flatten(cls, params: Params) -> Array:
        """Parameter dict -> (n_params,) vector in the order of ``params``."""
        missing = [p.name for p in cls.params if p.name not in params]
        if missing:
            msg = f"constraint '{cls.type}': missing parameter(s) {', '.join(missing)}"
            raise FitError(msg)
        parts = [np.asarray(params[p.name], dtype=np.float64).reshape(p.size) for p in cls.params]
        return np.concatenate(parts) if parts else np.zeros(0)

    @classmethod
    def unflatten(cls, vector: ArrayLike) -> Params:
        """(n_params,) vector -> parameter dict; scalars come back as 0-d arrays."""
        vector = np.asarray(vector, dtype=np.float64).reshape(-1)
        out: Params = {}
        start = 0
        for param in cls.params:
            chunk = vector[start : start + param.size].copy()
            out[param.name] = chunk.reshape(()) if param.size == 1 else chunk
            start += param.size
        return out

    @classmethod
    def symbolic_params(cls, vector: ca.SX) -> dict[str, ca.SX]:
        """Split a symbolic (n_params, 1) vector into named parameter symbols."""
        out: dict[str, ca.SX] = {}
        start = 0
        for param in cls.params:
            out[param.name] = vector[start : start + param.size]
            start += param.size
        return out

    @classmethod
    def residual_function(cls) -> ca.Function:
        """CasADi Function ``(theta (n_params,), pose (12,)) -> h (n_rows,)`` for one frame.

        ``pose`` is ``[R.flatten(order="F"), p]``: see :func:`pose_columns`.
        """
        return _residual_function(cls)

    @classmethod
    def residuals(cls, params: Params, poses: ArrayLike) -> Array:
        """Constraint rows for many frames: poses (N, 4, 4) object in base -> (N, n_rows) [m]."""
        return residual_rows(cls, cls.flatten(params), pose_columns(poses))

    @classmethod
    def jacobian_function(cls, kind: Literal["twist", "euler"] = "twist") -> ca.Function:
        """CasADi Function ``(theta, pose (12,)) -> J (n_rows, 6)``.

        ``kind="twist"``: derivative with respect to a spatial twist ``[v, w]`` at the object
        origin, base axes (see :func:`contactlearn.geometry.apply_spatial_twist`), so ``J.T @ lam``
        is a wrench [N, N m] at the object origin in base axes. ``kind="euler"``: derivative with
        respect to the paper's pose vector ``[x, y, z, rx, ry, rz]`` (extrinsic XYZ Euler), whose
        last three generalized forces are not torques. For position-only types the angular
        columns are zero.
        """
        return _jacobian_function(cls, kind)

    @classmethod
    def jacobian(cls, params: Params, pose: ArrayLike, kind: Literal["twist", "euler"] = "twist") -> Array:
        """Jacobian (n_rows, 6) at one pose (4, 4) object in base; see :meth:`jacobian_function`."""
        columns = pose_columns(np.asarray(pose)[None])[:, 0]
        return np.asarray(cls.jacobian_function(kind)(cls.flatten(params), columns)).reshape(cls.n_rows, 6)


#: How far from 1 a stored unit vector's norm may be (rounding), and how close two points of one
#: line may come [m], before the parameters are refused as impossible.
UNIT_NORM_TOLERANCE = 1e-6
MIN_POINT_SEPARATION = 1e-6


def check_params(cls: type[Constraint], params: Mapping[str, ArrayLike]) -> Params:
    """``params`` of type ``cls`` as float arrays, if geometrically possible; else ValueError.

    Each parameter must have its size and be finite; a unit direction a norm of 1 (within
    :data:`UNIT_NORM_TOLERANCE`; it is renormalized), a radius > 0, the two points of a line or
    axis apart. The error starts with the parameter's name.
    """
    out: Params = {}
    for param in cls.params:
        if param.name not in params:
            msg = f"{param.name}: missing"
            raise ValueError(msg)
        value = np.asarray(params[param.name], dtype=np.float64)
        if value.size != param.size or not np.all(np.isfinite(value)):
            msg = f"{param.name}: expected {param.size} finite number(s), got {value.tolist()!r}"
            raise ValueError(msg)
        value = value.reshape(()) if param.size == 1 else value.reshape(param.size)
        if param.unit_norm:
            norm = float(np.linalg.norm(value))
            if abs(norm - 1.0) > UNIT_NORM_TOLERANCE:
                msg = f"{param.name}: expected a unit vector, got norm {norm:.6g}"
                raise ValueError(msg)
            value = value / norm
        if param.positive and not value > 0:
            msg = f"{param.name}: expected a length > 0, got {float(value)!r}"
            raise ValueError(msg)
        out[param.name] = value
    for a, b in cls.distinct_pairs:
        if np.linalg.norm(out[a] - out[b]) < MIN_POINT_SEPARATION:
            msg = f"{a}, {b}: expected two distinct points, got {out[a].tolist()} for both"
            raise ValueError(msg)
    return out


#: Frames per evaluation of a type's residual map (its buffers are allocated once per type).
CHUNK = 2048


def residual_rows(cls: type[Constraint], theta: ArrayLike, columns: Array) -> Array:
    """h (N, n_rows) [m] of pose columns (12, N) at the flat parameters ``theta``.

    Evaluated in chunks of :data:`CHUNK` frames through a CasADi map's buffers, which read and
    write NumPy memory in place: handing CasADi a (12, N) array costs ~0.3 us per number (0.2 s
    for 70k frames, ten times the evaluation), so the loops that call this on long
    demonstrations (segmentation, trimming, held-out scores) spent most of their time there.
    """
    frames = np.ascontiguousarray(np.asarray(columns, dtype=np.float64).T)  # (N, 12) = CasADi's (12, N)
    if cls.n_rows == 0:
        return np.zeros((len(frames), 0))
    return _ResidualChunks.of(cls)(np.asarray(theta, dtype=np.float64).ravel(), frames)


class _ResidualChunks:
    """One type's residual map over :data:`CHUNK` frames with its input and output buffers."""

    def __init__(self, cls: type[Constraint]) -> None:
        self.n_rows = cls.n_rows
        self._map = cls.residual_function().map(f"h_{cls.type}_chunk", "serial", CHUNK, [0], [])
        self._buffer, self._run = self._map.buffer()
        self._theta = np.zeros(cls.n_params())
        self._frames = np.zeros((CHUNK, 12))
        self._rows = np.zeros((CHUNK, cls.n_rows))
        self._buffer.set_arg(0, memoryview(self._theta))
        self._buffer.set_arg(1, memoryview(self._frames))
        self._buffer.set_res(0, memoryview(self._rows))
        self._lock = threading.Lock()

    @classmethod
    @cache
    def of(cls, constraint: type[Constraint]) -> _ResidualChunks:
        return cls(constraint)

    def __call__(self, theta: Array, frames: Array) -> Array:
        out = np.empty((len(frames), self.n_rows))
        with self._lock:
            self._theta[:] = theta
            for start in range(0, len(frames), CHUNK):
                chunk = frames[start : start + CHUNK]
                self._frames[: len(chunk)] = chunk
                self._run()
                out[start : start + len(chunk)] = self._rows[: len(chunk)]
        return out


def pose_columns(poses: ArrayLike) -> Array:
    """Poses (N, 4, 4) -> (12, N) columns ``[R.flatten(order="F"), p]`` for the CasADi maps."""
    poses = np.asarray(poses, dtype=np.float64)
    R_colmajor = np.swapaxes(poses[:, :3, :3], 1, 2).reshape(len(poses), 9)
    return np.concatenate([R_colmajor, poses[:, :3, 3]], axis=1).T


def split_pose_symbol(pose: ca.SX) -> tuple[ca.SX, ca.SX]:
    """(12, 1) pose symbol -> R (3, 3), p (3, 1); the inverse of :func:`pose_columns`."""
    return ca.reshape(pose[:9], 3, 3), pose[9:12]


def skew_symbol(w: ca.SX) -> ca.SX:
    return ca.vertcat(ca.horzcat(0, -w[2], w[1]), ca.horzcat(w[2], 0, -w[0]), ca.horzcat(-w[1], w[0], 0))


def euler_xyz_symbol(angles: ca.SX) -> ca.SX:
    """Rotation matrix of extrinsic XYZ Euler angles (3,) [rad]: Rz(c) Ry(b) Rx(a)."""
    a, b, c = angles[0], angles[1], angles[2]
    Rx = ca.vertcat(
        ca.horzcat(1, 0, 0), ca.horzcat(0, ca.cos(a), -ca.sin(a)), ca.horzcat(0, ca.sin(a), ca.cos(a))
    )
    Ry = ca.vertcat(
        ca.horzcat(ca.cos(b), 0, ca.sin(b)), ca.horzcat(0, 1, 0), ca.horzcat(-ca.sin(b), 0, ca.cos(b))
    )
    Rz = ca.vertcat(
        ca.horzcat(ca.cos(c), -ca.sin(c), 0), ca.horzcat(ca.sin(c), ca.cos(c), 0), ca.horzcat(0, 0, 1)
    )
    return Rz @ Ry @ Rx


@cache
def _residual_function(cls: type[Constraint]) -> ca.Function:
    theta = ca.SX.sym("theta", cls.n_params())
    pose = ca.SX.sym("pose", 12)
    R, p = split_pose_symbol(pose)
    rows = cls.h(cls.symbolic_params(theta), R, p) if cls.n_rows else ca.SX(0, 1)
    return ca.Function(f"h_{cls.type}", [theta, pose], [rows], ["theta", "pose"], ["h"])


@cache
def _jacobian_function(cls: type[Constraint], kind: str) -> ca.Function:
    theta = ca.SX.sym("theta", cls.n_params())
    pose = ca.SX.sym("pose", 12)
    R, p = split_pose_symbol(pose)
    params = cls.symbolic_params(theta)
    if cls.n_rows == 0:
        J = ca.SX(0, 6)
    elif kind == "twist":
        xi = ca.SX.sym("xi", 6)
        moved = cls.h(params, (ca.SX.eye(3) + skew_symbol(xi[3:])) @ R, p + xi[:3])
        J = ca.substitute(ca.jacobian(moved, xi), xi, ca.SX.zeros(6))
    elif kind == "euler":
        # Differentiate through R(euler) at the current angles, recovered from R numerically.
        x = ca.SX.sym("x", 6)
        J_x = ca.jacobian(cls.h(params, euler_xyz_symbol(x[3:]), x[:3]), x)
        euler = _euler_from_matrix_symbol(R)
        J = ca.substitute(J_x, x, ca.vertcat(p, euler))
    else:
        msg = f"jacobian kind: expected 'twist' or 'euler', got {kind!r}"
        raise ValueError(msg)
    if not cls.uses_orientation:
        J = ca.horzcat(J[:, :3], ca.SX.zeros(cls.n_rows, 3))
    return ca.Function(f"J_{kind}_{cls.type}", [theta, pose], [J], ["theta", "pose"], ["J"])


def _euler_from_matrix_symbol(R: ca.SX) -> ca.SX:
    """Extrinsic XYZ angles of R = Rz(c) Ry(b) Rx(a), away from the gimbal lock |b| = pi/2."""
    a = ca.atan2(R[2, 1], R[2, 2])
    b = ca.asin(-ca.fmin(ca.fmax(R[2, 0], -1), 1))
    c = ca.atan2(R[1, 0], R[0, 0])
    return ca.vertcat(a, b, c)


def chi2_quantile(probability: float, dof: int) -> float:
    """Quantile of the chi-squared distribution with ``dof`` degrees of freedom.

    ``scipy.stats.chi2.ppf`` through the incomplete gamma function it wraps: importing
    scipy.stats costs about 0.4 s, more than a whole fit on given labels.
    """
    return float(2.0 * gammaincinv(dof / 2.0, probability))


def chi_quantile(probability: float, dof: int) -> float:
    """Quantile of the chi distribution (the norm of ``dof`` unit normals), ``scipy.stats.chi.ppf``."""
    return float(np.sqrt(chi2_quantile(probability, dof)))


# --- what several types share ---------------------------------------------------------------

#: Distance [m] between the two points that represent a contact line or a hinge axis. The model
#: only fixes the line, so this is a representation (a gauge choice), not a measured length.
AXIS_POINT_SPACING = 0.1
#: Weight [1/m^2] of the ridge that keeps lengths the data leave flat finite (see ``Radius``).
RIDGE = 1e-10
#: A contact's object-frame points (edge, hinge or contact point) lie within OBJECT_REACH times
#: the keypoints' extent (their largest distance from their mean, the object origin) plus
#: OBJECT_MARGIN [m] of the origin: keypoints may sit an object's size away from the contact.
OBJECT_REACH = 2.0
OBJECT_MARGIN = 0.1


def on_object(cls: type[Constraint], params: Params, keypoints: Array | None) -> bool:
    """Whether a contact's object-frame points are on the object (see ``OBJECT_REACH``).

    A smooth stretch of motion can be explained by an edge or a pivot a metre from the object,
    or by points at infinity, which it never touched. With one tracked point (``keypoints``
    None) there is no extent and no object-frame contact point: always True.

    Parameters
    ----------
    params : the fit's parameters; those of ``frame="object"`` are points [m]
    keypoints : (K, 3) object frame [m], centred at the object origin, or None
    """
    if keypoints is None:
        return True
    reach = OBJECT_REACH * float(np.linalg.norm(keypoints, axis=1).max()) + OBJECT_MARGIN
    points = [np.asarray(params[p.name]) for p in cls.params if p.frame == "object" and not p.unit_norm]
    return all(float(np.linalg.norm(point)) <= reach for point in points)


def axis_gauge(p0: ca.SX, p1: ca.SX) -> ca.SX:
    """Rows = 0 when p0, p1 are AXIS_POINT_SPACING apart, midpoint nearest the origin."""
    return ca.vertcat(ca.sumsqr(p1 - p0) - AXIS_POINT_SPACING**2, ca.sumsqr(p1) - ca.sumsqr(p0))


def axis_points(point: Array, direction: Array) -> tuple[Array, Array]:
    """The two gauge points of the line through ``point`` along ``direction`` (object frame)."""
    norm = np.linalg.norm(direction)
    u = direction / norm if norm > 1e-12 else np.array([1.0, 0.0, 0.0])
    foot = point - (point @ u) * u
    return foot - 0.5 * AXIS_POINT_SPACING * u, foot + 0.5 * AXIS_POINT_SPACING * u


def pca_plane(cloud: Array) -> tuple[Array, float, float]:
    """Plane through points (M, 3): unit normal (its z >= 0), offset, rms distance [m]."""
    mean = cloud.mean(axis=0)
    _, s, Vt = np.linalg.svd(cloud - mean, full_matrices=False)
    normal = Vt[-1] * (1.0 if Vt[-1][2] >= 0 else -1.0)
    return normal, float(normal @ mean), float(s[-1] / np.sqrt(len(cloud)))


def fixed_points(poses: Array, count: int) -> list[tuple[Array, Array]]:
    """Pairs (q object, c base) minimizing ``sum |R_i q + p_i - c|^2``.

    The best pair solves the affine least squares; for ``count=2`` a second pair is offset
    along the smallest right-singular direction of ``[R_i, -I]``, i.e. along the rotation axis.
    """
    n = len(poses)
    A = np.concatenate([poses[:, :3, :3], -np.broadcast_to(np.eye(3), (n, 3, 3))], axis=2)
    A = A.reshape(3 * n, 6)
    b = -poses[:, :3, 3].reshape(3 * n)
    sol, *_ = np.linalg.lstsq(A, b, rcond=None)
    pairs = [(sol[:3], sol[3:])]
    if count == 2:
        _, _, Vt = np.linalg.svd(A, full_matrices=False)
        direction = Vt[-1] / max(np.linalg.norm(Vt[-1][:3]), 1e-12)
        pairs.append((sol[:3] + direction[:3], sol[3:] + direction[3:]))
    return pairs
