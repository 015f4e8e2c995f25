"""Fit a constraint type to the frames of one mode: CasADi + IPOPT with the paper's H-infinity slack.

The problem, for the inlier frames t (weights w_t) and the fitted parameters theta::

    minimize  sum_t w_t |h_t / sigma|^2 / W  +  beta(theta) / sigma^2  +  SLACK_WEIGHT * s
    s.t.      -s <= h_tj / sigma <= s      (every row j of every inlier frame t)
              |n| = 1 for unit-norm parameters, gauge(theta) = 0,   s >= 0

with ``W = sum_t w_t``: the paper's ``sum |h|^2 + N beta + N s, |h| <= s`` in residuals whitened
by the robust residual scale ``sigma`` and divided by N (well scaled for IPOPT).

Steps: a closed-form start (the type's ``initial_guess``, on all frames, then on the better
half); trimmed Gauss-Newton rounds (frames beyond the chi(rows) ``TRIM_PROBABILITY`` quantile of
the robust scale are outliers; refit until the inlier set settles); then IPOPT solves the problem
above as SQP (:func:`_solver`, :func:`_polish`): the sum over frames enters each subproblem as
its exact value, gradient and Hessian, summed inside CasADi by ``Function.map`` with reduction
(no per-frame expression graph, a build that does not depend on N), and the slack rows are exact
on an active set of the worst frames, repeated until no other frame exceeds the slack.

Uncertainty: :func:`_covariance` -- a moving-block bootstrap over frames (and over demos when
``groups`` holds several), plus a systematic term for the part of the residual that is smooth in
time (model or calibration error), counted once per demonstration; a type with a chart
(``radius``: apex, normal, curvature) has it propagated through the chart (:func:`_through_chart`).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from functools import cache, lru_cache

import casadi as ca
import numpy as np
from numpy.typing import ArrayLike

from ..errors import FitError
from ..geometry import check_poses
from . import get_constraint
from .base import Array, Constraint, Params, chi2_quantile, chi_quantile, pose_columns, residual_rows
from .motion import moves_beyond_noise, spread_and_noise

MIN_FRAMES = 10
#: Weight of the slack s (in robust residual scales) against the mean squared whitened residual.
SLACK_WEIGHT = 0.01
#: Frames farther than this many robust scales (chi quantile for the row count) are outliers.
TRIM_PROBABILITY = 0.999
CONFIDENCE = 0.95
#: A fitted length is determined when its 95 % half-width is below this [m] ...
LENGTH_TOLERANCE = 0.01
#: ... and a unit direction when its 95 % half-width is below this [rad] (about 2 degrees).
DIRECTION_TOLERANCE = 0.035
BOOTSTRAP_REPLICATES = 64
CHART_SAMPLES = 4000
ACTIVE_SLOTS = 16
MAX_SQP_STEPS = 10
#: The SQP stops when no parameter moves more than this [m, or unitless for a normal].
STEP_TOLERANCE = 1e-7
IPOPT_OPTIONS = {
    "ipopt.print_level": 0,
    "print_time": 0,
    "ipopt.sb": "yes",
    "ipopt.max_iter": 200,
    "ipopt.tol": 1e-8,
    "ipopt.mu_strategy": "adaptive",
    "ipopt.mu_init": 1e-5,
    "expand": True,
}

#: What motion would pin each type down, for ``ConstraintFit.advice``.
MOTION_ADVICE = {
    "radius": "sweep the object over a wider patch of the sphere, in two directions",
    "point": "rotate the object further, about more than one axis, around the contact point",
    "line_on_plane": "tilt the object about its edge and slide and turn the edge over a wider area",
    "hinge": "rotate the object further about the hinge axis",
}


@dataclass(frozen=True)
class ConstraintFit:
    """The result of fitting one constraint type to the frames of one mode.

    ``params`` follows the type's Param layout (known parameters included, as given);
    ``covariance`` holds, per fitted (not known) parameter, its (size, size) covariance [m^2, or
    rad^2-like for a unit normal]. The 95 % region of a parameter of size k is the ellipsoid
    ``(x - x_fit)^T C^-1 (x - x_fit) <= chi2_k(0.95)`` (see :meth:`mahalanobis2`).
    """

    type: str
    params: dict[str, np.ndarray]
    n_frames: int
    rms: float
    max: float
    converged: bool
    solver: str
    iterations: int
    covariance: dict[str, np.ndarray]
    determined: bool
    advice: str
    inliers: np.ndarray = field(repr=False)
    #: Robust white-noise scale of the residual [m] (high-pass part), used by the selection.
    noise: float = 0.0
    #: Each demonstration's own value (G,) of the type's nuisance parameter, by name, when
    #: several were pooled (a cable's effective radius per take); ``params`` holds their mean.
    per_demo: dict[str, np.ndarray] = field(default_factory=dict)

    def residuals(self, poses: ArrayLike) -> Array:
        """Per-frame residual norm (N,) [m] for poses (N, 4, 4) object in base."""
        cls = get_constraint(self.type)
        return np.linalg.norm(cls.residuals(self.params, check_poses(poses)), axis=1)

    def mahalanobis2(self, name: str, value: ArrayLike) -> float:
        """Squared Mahalanobis distance of ``value`` from the fitted ``name``.

        Uses the pseudo-inverse on the covariance's range: a unit normal has no variance along
        itself, a gauge-fixed point none along its axis; a step outside the range is infinite.
        """
        diff = np.atleast_1d(np.asarray(value, dtype=np.float64) - self.params[name]).ravel()
        cov = np.atleast_2d(self.covariance[name])
        if not np.all(np.isfinite(cov)):
            return 0.0
        vals, vecs = np.linalg.eigh(cov)
        keep = vals > 1e-12 * max(vals.max(), 1e-300)
        coords = vecs.T @ diff
        if np.any(np.abs(coords[~keep]) > 1e-9 + 1e-6 * np.linalg.norm(diff)) and name not in (
            self._unit_params()
        ):
            return float("inf")
        return float(np.sum(coords[keep] ** 2 / vals[keep]))

    def in_region(self, name: str, value: ArrayLike) -> bool:
        """Whether ``value`` lies in the 95 % region of the fitted parameter ``name``.

        The region is the ellipsoid ``d^T C^+ d <= chi2_k(0.95)``, k = the rank of C (3 for a
        centre, 2 for a unit normal, whose step off the unit sphere is ignored).
        """
        cov = np.atleast_2d(self.covariance[name])
        rank = int(np.sum(np.linalg.eigvalsh(cov) > 1e-12 * max(np.abs(cov).max(), 1e-300)))
        return self.mahalanobis2(name, value) <= chi2_quantile(CONFIDENCE, max(rank, 1))

    def _unit_params(self) -> set[str]:
        return {p.name for p in get_constraint(self.type).params if p.unit_norm}

    def half_widths(self) -> dict[str, float]:
        """Largest 95 % half-width per fitted parameter (semi-axis of its region) [m]."""
        out = {}
        for name, cov in self.covariance.items():
            cov = np.atleast_2d(cov)
            largest = max(float(np.linalg.eigvalsh(cov)[-1]), 0.0)
            out[name] = float(np.sqrt(largest * chi2_quantile(CONFIDENCE, len(cov))))
        return out

    def to_dict(self) -> dict:
        """JSON-ready summary (parameters are written by the task model, not here)."""
        return {
            "n_frames": self.n_frames,
            "rms": self.rms,
            "max": self.max,
            "converged": self.converged,
            "solver": self.solver,
            "iterations": self.iterations,
            "covariance": {k: np.atleast_2d(v).tolist() for k, v in self.covariance.items()},
            "determined": self.determined,
            "advice": self.advice,
            **(
                {"per_demo": {k: np.asarray(v).tolist() for k, v in self.per_demo.items()}}
                if self.per_demo
                else {}
            ),
        }


def fit_constraint(
    kind: str,
    poses: ArrayLike,
    *,
    keypoints: ArrayLike | None = None,
    known: Mapping[str, ArrayLike] | None = None,
    groups: ArrayLike | None = None,
    random_state: int = 0,
    polish: bool = True,
    uncertainty: bool = True,
    per_demo: bool = True,
) -> ConstraintFit:
    """Fit constraint type ``kind`` to the frames of one mode.

    Parameters
    ----------
    kind : a registered type name (``free``, ``radius``, ``point``, ``line_on_plane``, ``hinge``)
    poses : (N, 4, 4) object in base frame [m], N >= 10
    keypoints : (K, 3) reference keypoints in the object frame [m], for the initial guess
    known : parameter values to hold fixed, e.g. ``{"radius": 0.28}`` [m]
    groups : (N,) int, the demonstration each frame comes from (for the bootstrap over demos)
    random_state : seed of the bootstrap
    polish : run the IPOPT problem (H-infinity slack) after the Gauss-Newton trimming rounds;
        False is a quick screening fit (the type selection uses it for every candidate)
    uncertainty : compute the covariance and ``determined`` (False: empty, not determined)
    per_demo : with several ``groups``, give each demonstration its own value of the type's
        ``nuisance`` parameter (a radius per take about one shared centre; Gauss-Newton only)

    Returns
    -------
    ConstraintFit

    Raises
    ------
    FitError
        Unknown type, fewer than 10 frames, a ``known`` name the type lacks, bad ``groups``.
    """
    cls = get_constraint(kind)
    poses = check_poses(poses)
    if len(poses) < MIN_FRAMES:
        msg = f"constraint '{kind}': expected at least {MIN_FRAMES} frames, got {len(poses)}"
        raise FitError(msg)
    known_values = check_known(cls, known)
    groups = _check_groups(groups, len(poses), kind)
    if cls.n_rows == 0:
        return _free_fit(kind, len(poses))
    kp = None if keypoints is None else np.asarray(keypoints, dtype=np.float64).reshape(-1, 3)
    model = _model(cls, tuple(sorted(known_values)))
    _check_motion(kind, poses, kp, groups)
    theta, inliers, stats, grouping = _trimmed_fit(model, poses, kp, known_values, polish, groups, per_demo)
    columns = pose_columns(poses)
    _check_regular(kind, model, theta, columns[:, inliers])
    per_demo, offsets = {}, None
    if grouping is not None:
        theta, offsets = _centred(model, theta, columns, inliers.astype(float), grouping)
        per_demo = {grouping.name: theta[model.free_index[grouping.index]] + offsets}
    params = cls.canonical(cls.unflatten(theta))
    theta = cls.flatten(params)
    rows = cls.residuals(params, poses)
    norms = np.linalg.norm(rows if grouping is None else grouping.shifted(rows, offsets), axis=1)
    if uncertainty:
        inside = None if grouping is None else grouping.subset(inliers)
        covariance, noise = _covariance(model, theta, poses[inliers], groups[inliers], random_state, inside,
                                        offsets)  # fmt: skip
        determined, advice = _judge(cls, covariance)
    else:
        covariance, noise, determined, advice = {}, 0.0, False, "uncertainty not computed"
    return ConstraintFit(
        type=kind,
        params=params,
        n_frames=int(inliers.sum()),
        rms=float(np.sqrt(np.mean(norms[inliers] ** 2))),
        max=float(norms[inliers].max()),
        converged=stats["success"],
        solver=stats["return_status"],
        iterations=stats["iter_count"],
        covariance=covariance,
        determined=determined,
        advice=advice,
        inliers=inliers,
        noise=noise,
        per_demo=per_demo,
    )


# --- input checks ---------------------------------------------------------------------------


def check_known(cls: type[Constraint], known: Mapping[str, ArrayLike] | None) -> Params:
    """``known`` as arrays of the type's parameter sizes; FitError naming a wrong name or size."""
    sizes = {p.name: p.size for p in cls.params}
    out: Params = {}
    for name, value in (known or {}).items():
        if name not in sizes:
            expected = ", ".join(sizes) or "none"
            msg = f"constraint '{cls.type}': known parameter {name!r} is not one of {expected}"
            raise FitError(msg)
        array = np.asarray(value, dtype=np.float64)
        if array.size != sizes[name] or not np.all(np.isfinite(array)):
            msg = (
                f"constraint '{cls.type}': known {name!r} must be {sizes[name]} finite "
                f"number(s), got {np.asarray(value).tolist()!r}"
            )
            raise FitError(msg)
        out[name] = array.reshape(()) if sizes[name] == 1 else array.reshape(sizes[name])
    return out


def _check_groups(groups: ArrayLike | None, n: int, kind: str) -> Array:
    if groups is None:
        return np.zeros(n, dtype=np.int64)
    groups = np.asarray(groups)
    if groups.shape != (n,):
        msg = f"constraint '{kind}': groups must have shape ({n},), got {groups.shape}"
        raise FitError(msg)
    return np.unique(groups, return_inverse=True)[1].astype(np.int64)


def _free_fit(kind: str, n: int) -> ConstraintFit:
    return ConstraintFit(
        type=kind, params={}, n_frames=n, rms=0.0, max=0.0, converged=True,
        solver="closed_form", iterations=0, covariance={}, determined=True, advice="",
        inliers=np.ones(n, dtype=bool),
    )  # fmt: skip


# --- the parameter model (no frames): index maps, equality rows, regularization ----------


@dataclass(frozen=True, eq=False)  # hashed by identity: one instance per (type, known)
class _Model:
    cls: type[Constraint]
    known: tuple[str, ...]
    free_index: Array  # positions of the fitted entries in the full theta vector
    known_index: Array
    n_eq: int
    #: theta -> (eq rows, d eq / d free, beta, d beta / d free, d2 beta / d free2)
    aux: ca.Function


def _param_index(cls: type[Constraint], names: tuple[str, ...]) -> Array:
    out, start = [], 0
    for param in cls.params:
        if param.name in names:
            out.extend(range(start, start + param.size))
        start += param.size
    return np.asarray(out, dtype=np.int64)


def _equality_rows(cls: type[Constraint], theta: dict, known: tuple[str, ...]) -> ca.SX:
    """Unit norm of fitted unit-norm parameters, and the gauge unless a gauge parameter is known."""
    rows = [ca.sumsqr(theta[p.name]) - 1 for p in cls.params if p.unit_norm and p.name not in known]
    if cls.gauge_params and not set(cls.gauge_params) & set(known):
        rows.append(cls.gauge(theta))
    return ca.vertcat(*rows) if rows else ca.SX(0, 1)


@cache
def _model(cls: type[Constraint], known: tuple[str, ...]) -> _Model:
    known_index = _param_index(cls, known)
    free_index = np.setdiff1d(np.arange(cls.n_params()), known_index)
    theta = ca.SX.sym("theta", cls.n_params())
    named = cls.symbolic_params(theta)
    free = theta[free_index.tolist()]
    eq = _equality_rows(cls, named, known)
    beta = cls.regularization(named)
    grad, hess = ca.jacobian(beta, free), ca.hessian(beta, free)[0]
    aux = ca.Function(f"aux_{cls.type}", [theta], [eq, ca.jacobian(eq, free), beta, grad, hess])
    return _Model(cls, known, free_index, known_index, eq.shape[0], aux)


def _linearize(model: _Model, theta: Array, columns: Array) -> tuple[Array, Array]:
    """Residual rows (N, m) and their Jacobian (N, m, n_free) w.r.t. the fitted parameters."""
    cls, n = model.cls, columns.shape[1]
    h, J = _theta_jacobian_map(cls, n)(theta, columns)
    h = np.asarray(h).T
    J = np.asarray(J).reshape(cls.n_rows, n, cls.n_params()).transpose(1, 0, 2)
    return h, J[:, :, model.free_index]


@lru_cache(maxsize=32)
def _theta_jacobian_map(cls: type[Constraint], n: int) -> ca.Function:
    return _theta_jacobian(cls).map(n)


@cache
def _theta_jacobian(cls: type[Constraint]) -> ca.Function:
    """(theta, pose) -> (h (n_rows,), dh/dtheta (n_rows, n_params)) for one frame."""
    theta = ca.SX.sym("theta", cls.n_params())
    pose = ca.SX.sym("pose", 12)
    h = cls.residual_function()(theta, pose)
    return ca.Function(f"dh_{cls.type}", [theta, pose], [h, ca.jacobian(h, theta)])


def _norms(cls: type[Constraint], theta: Array, columns: Array, grouping: _Grouping | None = None,
           weights: Array | None = None) -> Array:  # fmt: skip
    """Per-frame residual norms (N,) [m] for pose columns (12, N); with a ``grouping``, of the
    residuals with each demonstration's offset (:func:`_offsets` from the ``weights``)."""
    rows = residual_rows(cls, theta, columns)
    if grouping is not None:
        rows = grouping.shifted(
            rows, _offsets(rows, np.ones(len(rows)) if weights is None else weights, grouping)
        )
    return np.linalg.norm(rows, axis=1)


@dataclass(frozen=True)
class _Grouping:
    """One geometry for several demonstrations, one parameter offset per demonstration.

    The type's ``nuisance`` parameter enters every row of h additively (a radius, a plane
    offset), so a demonstration's own value shifts its residual rows by ``sign * offset``.
    """

    name: str
    index: int  # position of the parameter among the fitted ones
    sign: Array  # (m,) dh / d parameter, the same for every frame (offsets are in its unit)
    groups: Array  # (N,) int 0 .. n_groups - 1, the demonstration of each frame
    n_groups: int

    def shifted(self, rows: Array, offsets: Array) -> Array:
        """Residual rows (N, m) with each frame's demonstration offset added."""
        return rows + offsets[self.groups][:, None] * self.sign[None]

    def subset(self, mask: Array) -> _Grouping:
        return _Grouping(self.name, self.index, self.sign, self.groups[mask], self.n_groups)


def _grouping(model: _Model, theta: Array, columns: Array, groups: Array) -> _Grouping | None:
    """The per-demonstration offsets of the type's nuisance parameter, if it has one, it is
    fitted (not known) and there are several demonstrations."""
    cls, n_groups = model.cls, int(groups.max()) + 1
    names = [p.name for p in cls.params]
    if not cls.nuisance or n_groups < 2 or cls.nuisance[0] in model.known:
        return None
    start = sum(p.size for p in cls.params[: names.index(cls.nuisance[0])])
    index = int(np.flatnonzero(model.free_index == start)[0])
    _, J = _linearize(model, theta, columns[:, :1])
    return _Grouping(cls.nuisance[0], index, J[0, :, index], groups, n_groups)


def _offsets(rows: Array, weights: Array, grouping: _Grouping) -> Array:
    """(G,) the least-squares offset of each demonstration for residual rows (N, m) (0 for a
    demonstration without weighted frames)."""
    s = grouping.sign
    along = rows @ s / float(s @ s)  # each frame's residual along the offset direction
    total = np.bincount(grouping.groups, weights=weights, minlength=grouping.n_groups)
    mean = np.bincount(grouping.groups, weights=weights * along, minlength=grouping.n_groups)
    return -np.divide(mean, total, out=np.zeros(grouping.n_groups), where=total > 0)


def _centred(model: _Model, theta: Array, columns: Array, weights: Array, grouping: _Grouping
             ) -> tuple[Array, Array]:  # fmt: skip
    """theta with the nuisance parameter at the demonstrations' weighted mean, and each
    demonstration's offset from it (G,)."""
    rows = residual_rows(model.cls, theta, columns)
    offsets = _offsets(rows, weights, grouping)
    total = np.bincount(grouping.groups, weights=weights, minlength=grouping.n_groups)
    mean = float(np.sum(offsets * total) / max(total.sum(), 1e-300))
    theta = theta.copy()
    theta[model.free_index[grouping.index]] += mean
    return theta, offsets - mean


def _grouped_sums(model: _Model, theta: Array, columns: Array, weights: Array,
                  grouping: _Grouping) -> tuple[float, Array, Array]:  # fmt: skip
    """``sum w |r|^2``, ``sum w Jr^T r`` and ``sum w Jr^T Jr`` over the fitted parameters, for
    the residuals ``r`` with each demonstration's best offset (variable projection: the offsets
    are eliminated, their effect on the Jacobian ``Jr`` included)."""
    h, J = _linearize(model, theta, columns)
    s = grouping.sign
    r = grouping.shifted(h, _offsets(h, weights, grouping))
    along = np.einsum("m,nmf->nf", s, J) / float(s @ s)  # (N, F)
    total = np.bincount(grouping.groups, weights=weights, minlength=grouping.n_groups)
    mean = np.stack([np.bincount(grouping.groups, weights=weights * along[:, f], minlength=grouping.n_groups)
                     for f in range(J.shape[2])], axis=1)  # fmt: skip
    mean /= np.where(total > 0, total, 1.0)[:, None]
    Jr = J - s[None, :, None] * mean[grouping.groups][:, None, :]
    cost = float(np.sum(weights * np.sum(r**2, axis=1)))
    hessian = np.einsum("n,nmf,nmg->fg", weights, Jr, Jr)
    hessian[grouping.index, grouping.index] += weights.sum()  # the offsets hold the parameter's level
    return cost, np.einsum("n,nmf,nm->f", weights, Jr, r), hessian


def grouped_values(fit_params: Params, kind: str, poses: ArrayLike, groups: ArrayLike) -> Array | None:
    """(G,) each demonstration's own value of the type's nuisance parameter (radius per take),
    from the frames (N, 4, 4) and their demonstrations (N,); None if the type has none."""
    cls = get_constraint(kind)
    groups = np.unique(np.asarray(groups), return_inverse=True)[1]
    if not cls.nuisance or groups.max() < 1:
        return None
    model = _model(cls, ())
    theta = cls.flatten(fit_params)
    columns = pose_columns(check_poses(poses))
    grouping = _grouping(model, theta, columns, groups)
    rows = residual_rows(cls, theta, columns)
    return float(fit_params[grouping.name]) + _offsets(rows, np.ones(len(rows)), grouping)


def _check_motion(kind: str, poses: Array, keypoints: Array | None, groups: Array) -> None:
    """FitError unless the frames move by more than their own white noise (resting or repeated
    frames determine no geometry, whatever status a solver reports on them)."""
    spread, noise = spread_and_noise(poses, keypoints, groups)
    if not moves_beyond_noise(spread, noise, len(poses)):
        msg = (f"constraint '{kind}': the fit is singular on these {len(poses)} frames: they do not move "
               f"beyond their noise (spread {spread * 1e3:.3g} mm, noise {noise * 1e3:.3g} mm)")  # fmt: skip
        raise FitError(msg)


def _check_regular(kind: str, model: _Model, theta: Array, columns: Array) -> None:
    """FitError unless h and its Jacobian are finite on the fitted frames and the Jacobian,
    within the unit-norm and gauge rows, has full rank: every fitted direction of the
    parameters changes some residual (else the frames do not pin the geometry down at all)."""
    h, J = _linearize(model, theta, columns) if np.all(np.isfinite(theta)) else (None, None)
    if h is None or not (np.all(np.isfinite(h)) and np.all(np.isfinite(J))):
        rank, needed = 0, 1
    else:
        Z = _constraint_basis(model, theta)
        stacked = (J @ Z).reshape(-1, Z.shape[1])
        norms = np.linalg.norm(stacked, axis=0)
        rank = int(np.linalg.matrix_rank(stacked / np.where(norms > 0, norms, 1.0)))
        needed = Z.shape[1]
    if rank < needed:
        msg = (f"constraint '{kind}': the fit is singular on these {columns.shape[1]} frames: they "
               f"fix {rank} of its {needed} parameter directions (do they move at all?)")  # fmt: skip
        raise FitError(msg)


def _constraint_basis(model: _Model, theta: Array) -> Array:
    """Basis (n_free, k) of parameter steps that keep the equality rows (unit norm, gauge)."""
    n_free = len(model.free_index)
    if model.n_eq == 0:
        return np.eye(n_free)
    A = np.asarray(model.aux(theta)[1])
    _, s, Vt = np.linalg.svd(A)
    rank = int(np.sum(s > 1e-9 * max(s.max(), 1.0)))
    return Vt[rank:].T


# --- Gauss-Newton (trimming rounds, cross-validation) --------------------------------------


@cache
def _normal_equations(cls: type[Constraint], exact: bool) -> ca.Function:
    """(theta, pose, w) -> (w |h|^2, w J^T h, w M) for one frame, J = dh/dtheta.

    ``M = J^T J`` (Gauss-Newton), or with ``exact`` half the exact Hessian of |h|^2,
    ``J^T J + sum_j h_j d2h_j/dtheta2``.
    """
    theta = ca.SX.sym("theta", cls.n_params())
    pose = ca.SX.sym("pose", 12)
    weight = ca.SX.sym("weight")
    h = cls.residual_function()(theta, pose)
    J = ca.jacobian(h, theta)
    curvature = ca.hessian(ca.sumsqr(h), theta)[0] / 2 if exact else J.T @ J
    terms = [weight * ca.sumsqr(h), weight * (J.T @ h), weight * curvature]
    return ca.Function(f"normal_{cls.type}", [theta, pose, weight], terms)


@lru_cache(maxsize=32)
def _normal_map(cls: type[Constraint], n: int, exact: bool = False) -> ca.Function:
    """:func:`_normal_equations` summed over n frames inside CasADi (map with reduction)."""
    return _normal_equations(cls, exact).map(n, [True, False, False], [True, True, True])


def _gauss_newton(model: _Model, theta: Array, columns: Array, weights: Array,
                  steps: int = 30, grouping: _Grouping | None = None) -> Array:  # fmt: skip
    """Minimize ``sum w |h|^2 + W beta`` s.t. the equality rows, by Gauss-Newton SQP steps.

    Each step solves the KKT system of the linearized rows and equality constraints; a step
    that does not lower the merit (cost + squared equality violation) is halved. With a
    ``grouping``, each demonstration's residuals carry their own offset (eliminated, see
    :func:`_grouped_sums`).
    """
    total = weights.sum()
    normal = _normal_map(model.cls, columns.shape[1])
    free = model.free_index
    frames, frame_weights = ca.DM(columns), ca.DM(weights[None, :])  # converted once, not per step

    def sums(th: Array) -> tuple[float, Array, Array]:
        if grouping is not None:
            return _grouped_sums(model, th, columns, weights, grouping)
        cost, grad, hess = normal(th, frames, frame_weights)
        return float(cost), np.asarray(grad).ravel()[free], np.asarray(hess)[np.ix_(free, free)]

    def evaluate(th: Array):
        cost, grad, hess = sums(th)
        eq, A, beta, beta_grad, beta_hess = (np.asarray(x) for x in model.aux(th))
        value = cost + total * beta.item()
        merit = value + 1e-2 * total * float(np.sum(eq**2))
        g = 2.0 * grad + total * beta_grad.ravel()
        H = 2.0 * hess + total * beta_hess
        return merit, g, H, eq.ravel(), A

    current, g, H, eq, A = evaluate(theta)
    for _ in range(steps):
        if not (np.all(np.isfinite(H)) and np.all(np.isfinite(g))):
            break  # a singular point of h (e.g. a sphere of zero radius); the caller checks
        H = H + 1e-9 * np.trace(H) / len(H) * np.eye(len(H))
        kkt = np.block([[H, A.T], [A, np.zeros((len(A), len(A)))]])
        step = np.linalg.lstsq(kkt, -np.concatenate([g, eq]), rcond=None)[0][: len(H)]
        for _ in range(8):
            trial = theta.copy()
            trial[free] += step
            new = evaluate(trial)
            if np.isfinite(new[0]) and new[0] <= current:
                break
            step = 0.5 * step
        else:
            break
        done = current - new[0] <= 1e-10 * current or np.max(np.abs(step)) < 1e-9
        theta, (current, g, H, eq, A) = trial, new
        if done:
            break
    return theta


def held_out_residuals(fit: ConstraintFit, poses: ArrayLike, known: Mapping[str, ArrayLike] | None
                       = None, *, folds: int = 5, groups: ArrayLike | None = None) -> Array:  # fmt: skip
    """Per-frame residual norms (N,) [m] of all frames, each predicted by a refit without it.

    The frames are cut into ``folds`` contiguous blocks; for each block the parameters are
    refitted on the other blocks' inliers (Gauss-Newton from ``fit``, same known parameters and
    gauge; with ``groups``, each demonstration's own nuisance value, see :class:`_Grouping`) and
    the block's residuals are evaluated -- outliers included, so a type that fits only a
    minority of the frames predicts the rest badly. Used by the type selection.
    """
    cls = get_constraint(fit.type)
    model = _model(cls, tuple(sorted(check_known(cls, known))))
    columns = pose_columns(check_poses(poses))
    theta = cls.flatten(fit.params)
    grouping = _grouping(model, theta, columns, _check_groups(groups, columns.shape[1], fit.type))
    grouping = grouping if fit.per_demo else None  # as the fit was made
    edges = np.linspace(0, columns.shape[1], folds + 1).astype(int)
    out = []
    for start, stop in zip(edges[:-1], edges[1:], strict=True):
        weights = fit.inliers.astype(float)
        weights[start:stop] = 0.0
        refit = _gauss_newton(model, theta, columns, weights, steps=5, grouping=grouping)
        out.append(_norms(cls, refit, columns, grouping, weights)[start:stop])
    return np.concatenate(out)


# --- robust (trimmed) fitting ---------------------------------------------------------------


def _robust_scale(norms: Array, n_rows: int, quantile: float = 0.5) -> float:
    """Noise scale [m] from per-frame residual norms: a quantile / that quantile of chi(n_rows)."""
    return max(float(np.quantile(norms, quantile)) / chi_quantile(quantile, n_rows), 1e-7)


def _trimmed_fit(model: _Model, poses: Array, keypoints: Array | None, known: Params, polish: bool,
                 groups: Array, per_demo: bool = True
                 ) -> tuple[Array, Array, dict, _Grouping | None]:  # fmt: skip
    """Trimmed fit: best-half start, Gauss-Newton trimming rounds, then IPOPT if ``polish``.

    The first inlier set keeps frames within the cutoff of a scale from the 25 % quantile of the
    residuals (robust to up to 75 % outliers); later rounds use the inliers' median. With
    several demonstrations and a type with a ``nuisance`` parameter, each demonstration has its
    own value of it (:class:`_Grouping`), fitted by Gauss-Newton alone (no IPOPT polish).
    """
    cls = model.cls
    columns = pose_columns(poses)
    cutoff = chi_quantile(TRIM_PROBABILITY, cls.n_rows)
    theta = _guess(cls, poses, keypoints, known, groups)
    grouping = _grouping(model, theta, columns, groups) if per_demo else None
    norms = _norms(cls, theta, columns, grouping)
    half = norms <= np.median(norms)
    if half.sum() >= MIN_FRAMES:
        theta = _guess(cls, poses[half], keypoints, known, groups[half])
        norms = _norms(cls, theta, columns, grouping)
    inliers = norms <= cutoff * _robust_scale(norms, cls.n_rows, 0.25)
    status = "gauss_newton" if grouping is None else f"gauss_newton, {grouping.name} per demonstration"
    stats = {"success": True, "return_status": status, "iter_count": 0}
    for _ in range(2 if polish and grouping is None else 1):
        theta, inliers, norms = _trim_rounds(model, theta, columns, inliers, cutoff, grouping)
        if not polish or grouping is not None:
            break
        scale = _robust_scale(norms[inliers], cls.n_rows)
        theta, stats = _polish(model, theta, columns, inliers.astype(float), scale, stats)
        norms = _norms(cls, theta, columns)
        new = norms <= cutoff * _robust_scale(norms[inliers], cls.n_rows)
        if new.sum() < MIN_FRAMES or _settled(new, inliers):
            break
        inliers = new
    return theta, inliers, stats, grouping


def _trim_rounds(model: _Model, theta: Array, columns: Array, inliers: Array, cutoff: float,
                 grouping: _Grouping | None = None) -> tuple[Array, Array, Array]:  # fmt: skip
    """Gauss-Newton on the inliers, re-select inliers, until the set is stable (<= 6 rounds)."""
    for _ in range(6):
        weights = inliers.astype(float)
        theta = _gauss_newton(model, theta, columns, weights, grouping=grouping)
        norms = _norms(model.cls, theta, columns, grouping, weights)
        new = norms <= cutoff * _robust_scale(norms[inliers], model.cls.n_rows)
        if new.sum() < MIN_FRAMES or _settled(new, inliers):
            break
        inliers = new
    return theta, inliers, norms


def _settled(new: Array, old: Array) -> bool:
    """Whether an inlier set is stable: at most 0.2 % of the frames (or none) changed."""
    return int(np.sum(new != old)) <= 0.002 * len(new)


def _guess(cls: type[Constraint], poses: Array, keypoints: Array | None, known: Params,
           groups: Array) -> Array:  # fmt: skip
    """Closed-form start; with several demonstrations, their mean nuisance value."""
    n_groups = int(groups.max()) + 1
    guesses = cls.initial_guess_grouped(poses, groups, n_groups, keypoints)
    guess = dict(guesses[0])
    for name in cls.nuisance:
        guess[name] = np.mean([g[name] for g in guesses], axis=0)
    return cls.flatten({**guess, **known})


# --- the IPOPT problem ------------------------------------------------------------------------


@cache
def _solver(model: _Model) -> ca.Function:
    """The IPOPT subproblem at theta_k (built once per type and known names; see the docstring).

    ``sum_t w_t |h_t(theta_k + d)|^2`` enters through its exact value ``c``, gradient ``2 b``
    and Hessian ``2 A`` at theta_k (its second-order expansion), summed over all frames
    beforehand by the mapped, reduced :func:`_normal_equations`; the slack rows and the
    equality rows are exact. Repeated from the new theta (SQP), this is Newton's method.
    """
    cls = model.cls
    n_free, n_theta = len(model.free_index), cls.n_params()
    step = ca.MX.sym("step", n_free)
    slack = ca.MX.sym("slack")
    base = ca.MX.sym("theta_k", n_theta)
    A = ca.MX.sym("A", n_free, n_free)
    b = ca.MX.sym("b", n_free)
    c = ca.MX.sym("c")
    total = ca.MX.sym("W")
    active = ca.MX.sym("active", 12, ACTIVE_SLOTS)
    mask = ca.MX.sym("mask", 1, ACTIVE_SLOTS)
    scale = ca.MX.sym("scale")
    selector = np.zeros((n_theta, n_free))
    selector[model.free_index, np.arange(n_free)] = 1.0
    theta = base + ca.DM(selector) @ step
    sum_sq = c + 2 * ca.dot(b, step) + ca.bilin(A, step, step)
    eq, _, beta, _, _ = model.aux(theta)
    objective = sum_sq / (total * scale**2) + beta / scale**2 + SLACK_WEIGHT * slack
    rows = ca.repmat(mask, cls.n_rows, 1) * cls.residual_function().map(ACTIVE_SLOTS)(theta, active)
    rows = ca.vec(rows) / scale
    nlp = {
        "x": ca.vertcat(step, slack),
        "p": ca.vertcat(base, ca.vec(A), b, c, total, ca.vec(active), mask.T, scale),
        "f": objective,
        "g": ca.vertcat(rows - slack, rows + slack, eq),
    }
    return ca.nlpsol(f"fit_{cls.type}", "ipopt", nlp, IPOPT_OPTIONS)


def _polish(model: _Model, theta: Array, columns: Array, weights: Array, scale: float,
            previous: dict) -> tuple[Array, dict]:  # fmt: skip
    """SQP: IPOPT on the subproblem at theta_k, until the step vanishes and no frame outside
    the active set exceeds the slack.

    A step is taken only when it lowers the problem's objective (:func:`_objective`) and keeps
    the equality rows; otherwise the SQP stops at the last good iterate. A subproblem IPOPT
    could not solve (iteration limit, divergence) then leaves the fit marked not converged,
    its status saying which iterate was kept: a diverged step is never handed on.
    """
    cls, free = model.cls, model.free_index
    solver = _solver(model)
    normal = _normal_map(cls, columns.shape[1], exact=True)
    slots = cls.n_rows * ACTIVE_SLOTS
    lbg = np.concatenate([np.full(slots, -np.inf), np.zeros(slots + model.n_eq)])
    ubg = np.concatenate([np.zeros(slots), np.full(slots, np.inf), np.zeros(model.n_eq)])
    lbx = np.r_[np.full(len(free), -np.inf), 0.0]
    chosen = np.zeros(0, dtype=np.int64)
    iterations, stats = previous["iter_count"], dict(previous)
    current = _objective(model, theta, columns, weights, scale)
    for _ in range(MAX_SQP_STEPS):
        c, b, A = normal(theta, columns, weights[None, :])
        worst = _row_max(cls, theta, columns) * (weights > 0)
        chosen = _active_set(chosen, worst)
        act = np.repeat(columns[:, chosen[:1]], ACTIVE_SLOTS, axis=1)
        act[:, : len(chosen)] = columns[:, chosen]
        mask = np.zeros(ACTIVE_SLOTS)
        mask[: len(chosen)] = 1.0
        p = np.concatenate([theta, np.asarray(A)[np.ix_(free, free)].ravel(order="F"),
                            np.asarray(b).ravel()[free], [float(c), weights.sum()],
                            act.ravel(order="F"), mask, [scale]])  # fmt: skip
        x0 = np.r_[np.zeros(len(free)), worst.max() / scale]
        sol = solver(x0=x0, p=p, lbx=lbx, lbg=lbg, ubg=ubg)
        step_stats = solver.stats()
        iterations += step_stats["iter_count"]
        x = np.asarray(sol["x"]).ravel()
        trial = theta.copy()
        trial[free] += x[:-1]
        value = _objective(model, trial, columns, weights, scale)
        if not _better(value, current):  # NaN, divergence or no descent
            if step_stats["success"]:  # the quadratic model no longer predicts the objective
                status = f"{stats['return_status']}; next step did not lower the objective"
            else:
                status = f"{step_stats['return_status']}; kept the last good iterate"
            stats = dict(stats, success=stats["success"] and step_stats["success"], return_status=status)
            break
        theta, current, stats = trial, value, step_stats
        worst = _row_max(cls, theta, columns) * (weights > 0)
        small = np.max(np.abs(x[:-1]), initial=0.0) <= STEP_TOLERANCE
        if small and worst.max() <= x[-1] * scale * (1 + 1e-6) + 1e-12:
            break
    return theta, dict(stats, iter_count=iterations)


def _objective(model: _Model, theta: Array, columns: Array, weights: Array, scale: float
               ) -> tuple[float, float]:  # fmt: skip
    """The IPOPT problem's objective at ``theta`` with the slack at its least (the worst row of
    a weighted frame; see the module docstring), and the largest violation of its equality rows."""
    eq, _, beta, _, _ = (np.asarray(x) for x in model.aux(theta))
    violation = float(np.max(np.abs(eq), initial=0.0))
    rows = residual_rows(model.cls, theta, columns).T
    used = weights > 0
    mean_sq = float(np.sum(weights * np.sum(rows**2, axis=0)) / weights.sum())
    slack = float(np.abs(rows[:, used]).max(initial=0.0))
    value = mean_sq / scale**2 + beta.item() / scale**2 + SLACK_WEIGHT * slack / scale
    return (value, violation) if np.isfinite(value) else (float("inf"), violation)


def _better(trial: tuple[float, float], current: tuple[float, float]) -> bool:
    """Whether an SQP iterate improves on the current one: a lower objective (to rounding), the
    equality rows kept (within 1e-6, or no worse than now)."""
    (value, violation), (best, best_violation) = trial, current
    return value <= best * (1 + 1e-9) + 1e-15 and violation <= max(best_violation, 1e-6)


def _active_set(chosen: Array, worst: Array) -> Array:
    """The frames with the largest |h| (keeping earlier ones that are still large)."""
    before = set(chosen.tolist())
    new = [i for i in np.argsort(-worst)[:ACTIVE_SLOTS].tolist() if i not in before]
    keep = [i for i in before if worst[i] > 0.5 * worst.max()]
    return np.asarray((keep + new)[:ACTIVE_SLOTS], dtype=np.int64)


def _row_max(cls: type[Constraint], theta: Array, columns: Array) -> Array:
    """Per-frame largest |row| (N,) [m]."""
    return np.abs(residual_rows(cls, theta, columns)).max(axis=1)


# --- uncertainty ----------------------------------------------------------------------------


def _block_length(series: Array) -> int:
    """Integrated autocorrelation time (Sokal's window, c = 5), rounded up: block length."""
    x = series - series.mean()
    n = len(x)
    if n < 4 or not np.any(x):
        return 1
    spectrum = np.fft.rfft(x, 2 * n)
    acf = np.fft.irfft(spectrum * np.conj(spectrum))[:n]
    taus = 1.0 + 2.0 * np.cumsum(acf[1:] / acf[0])  # tau(window) for window = 1 .. n-1
    windows = np.arange(1, n)
    stop = np.flatnonzero(windows >= 5.0 * taus)
    tau = taus[stop[0]] if len(stop) else taus[-1]
    return int(np.clip(np.ceil(tau), 1, max(1, n // 4)))


def _bootstrap_weights(groups: Array, blocks: dict[int, int], rng: np.random.Generator,
                       replicates: int) -> Array:  # fmt: skip
    """Frame multiplicities (replicates, N) of moving-block bootstrap replicates.

    With several demos, each replicate first resamples the demos (with replacement), then
    blocks within each chosen demo.
    """
    ids = np.unique(groups)
    weights = np.zeros((replicates, len(groups)))
    chosen = rng.choice(ids, size=(replicates, len(ids))) if len(ids) > 1 else np.tile(ids, (replicates, 1))
    for g in ids:
        index = np.flatnonzero(groups == g)
        n, length = len(index), blocks[g]
        starts = rng.integers(0, n - length + 1, size=(replicates, -(-n // length)))
        copies = (chosen == g).sum(axis=1)  # how often each replicate drew demo g
        for r in range(replicates):  # one replicate at a time: no (R, N) index arrays (100 MB at 70k)
            picks = (starts[r, :, None] + np.arange(length)).ravel()[:n]
            weights[r] += copies[r] * np.bincount(index[picks], minlength=len(groups))
    return weights


def _white_and_smooth(h: Array, groups: Array) -> tuple[float, float]:
    """Split residual variance into white noise and a part smooth in time, [m^2] each.

    White: robust variance of the first differences / 2 within each demo. Smooth: the rest,
    counted only beyond four standard errors of the white estimate (else it is sampling noise).
    """
    diffs = [np.diff(h[groups == g], axis=0) for g in np.unique(groups)]
    diffs = np.concatenate([d for d in diffs if len(d)]).ravel()
    white = (1.4826 * np.median(np.abs(diffs - np.median(diffs)))) ** 2 / 2.0
    total = float(np.mean(h**2))
    margin = 4.0 * np.sqrt(2.0 / h.size)
    return white, max(total - white * (1.0 + margin), 0.0)


def _covariance(model: _Model, theta: Array, poses: Array, groups: Array, random_state: int,
                grouping: _Grouping | None = None, offsets: Array | None = None
                ) -> tuple[dict[str, Array], float]:  # fmt: skip
    """Covariance per fitted parameter, and the white-noise scale of the residual [m].

    ``C = C_boot + C_sys``. ``C_boot``: covariance of linearized (one Gauss-Newton step) refits
    on moving-block bootstrap replicates (block length = the residuals' integrated
    autocorrelation time; demos resampled as clusters when there are several). ``C_sys``: the
    residual's smooth-in-time part (variance ``s2``) may be model or calibration error that
    averaging frames does not remove, so it is propagated as ``s2 (J^T J)^-1 N / G`` -- one
    independent realization per demo (G demos). With a ``grouping``, the demonstrations'
    ``offsets`` (mean 0 over the frames) are fitted along: the covariance is that of the shared
    parameters, the nuisance one at the demonstrations' mean.
    """
    cls = model.cls
    columns = pose_columns(poses)
    Z = _constraint_basis(model, theta)
    h, J = _linearize(model, theta, columns)
    n_free = J.shape[2]
    if grouping is not None:
        h, J, Z = _with_offsets(h, J, Z, grouping, offsets)
    white, smooth = _white_and_smooth(h, groups)
    Jz = J @ Z
    info = np.einsum("nmi,nmj->ij", Jz, Jz)
    info_inv = Z @ np.linalg.pinv(info) @ Z.T
    n_groups = len(np.unique(groups))
    c_sys = smooth * info_inv * len(poses) / n_groups
    norms = np.linalg.norm(h, axis=1)
    blocks = {g: _block_length(norms[groups == g]) for g in np.unique(groups)}
    rng = np.random.default_rng(random_state)
    weights = _bootstrap_weights(groups, blocks, rng, BOOTSTRAP_REPLICATES)
    k = Jz.shape[2]
    H = (weights @ np.einsum("nmi,nmj->nij", Jz, Jz).reshape(len(h), k * k)).reshape(-1, k, k)
    g = weights @ np.einsum("nmi,nm->ni", Jz, h)
    steps = -np.einsum("bij,bj->bi", np.linalg.pinv(H), g) @ Z.T
    c_boot = np.atleast_2d(np.cov(steps.T))
    total = (c_boot + c_sys)[:n_free, :n_free]
    if not model.known and cls.to_chart(cls.unflatten(theta), poses) is not None:
        total = _through_chart(cls, theta, poses, total, rng)
    out: dict[str, Array] = {}
    start = 0
    for param in cls.params:
        if param.name in model.known:
            continue
        out[param.name] = total[start : start + param.size, start : start + param.size]
        start += param.size
    return out, float(np.sqrt(white))


def _with_offsets(h: Array, J: Array, Z: Array, grouping: _Grouping, offsets: Array
                  ) -> tuple[Array, Array, Array]:  # fmt: skip
    """Residuals with each demonstration's offset, the Jacobian (N, m, F + G) with a column per
    offset, and a basis of steps that keep the unit-norm and gauge rows and the offsets' mean
    over the frames at 0."""
    n, G = len(h), grouping.n_groups
    S = np.zeros((n, h.shape[1], G))
    S[np.arange(n), :, grouping.groups] = grouping.sign[None]
    count = np.bincount(grouping.groups, minlength=G).astype(np.float64)
    mean_free = np.linalg.svd(count[None])[2][1:].T  # (G, G - 1): offsets of weighted mean 0
    basis = np.block([[Z, np.zeros((Z.shape[0], G - 1))], [np.zeros((G, Z.shape[1])), mean_free]])
    return grouping.shifted(h, offsets), np.concatenate([J, S], axis=2), basis


def _through_chart(cls: type[Constraint], theta: Array, poses: Array, cov: Array,
                   rng: np.random.Generator) -> Array:  # fmt: skip
    """Covariance of the parameters when the chart coordinates, not theta, are Gaussian.

    The covariance is carried to the chart by its Jacobian (central differences), sampled there
    (``CHART_SAMPLES`` draws, seeded) and mapped back through the chart's exact inverse; the
    result is the draws' covariance. For ``radius`` a curvature interval that reaches 0 (a
    plane) makes the centre's covariance huge: the data do not bound the centre.
    """
    chart = cls.to_chart(cls.unflatten(theta), poses)
    columns = []
    for k in range(len(theta)):
        step = np.zeros(len(theta))
        step[k] = 1e-7 * max(1.0, abs(theta[k]))
        plus = cls.to_chart(cls.unflatten(theta + step), poses)
        minus = cls.to_chart(cls.unflatten(theta - step), poses)
        columns.append((plus - minus) / (2 * step[k]))
    G = np.column_stack(columns)
    draws = rng.multivariate_normal(chart, G @ cov @ G.T, size=CHART_SAMPLES, method="eigh")
    mapped = cls.from_chart(draws)
    samples = np.column_stack([mapped[p.name].reshape(CHART_SAMPLES, p.size) for p in cls.params])
    return np.atleast_2d(np.cov(samples.T))


def _judge(cls: type[Constraint], covariance: dict[str, Array]) -> tuple[bool, str]:
    """Determined when every fitted parameter's 95 % half-width is within its tolerance."""
    unit = {p.name for p in cls.params if p.unit_norm}
    loose = []
    for name, cov in covariance.items():
        cov = np.atleast_2d(cov)
        if not np.all(np.isfinite(cov)):
            loose.append(f"{name} (unbounded)")
            continue
        half = float(np.sqrt(max(np.linalg.eigvalsh(cov)[-1], 0.0) * chi2_quantile(CONFIDENCE, len(cov))))
        if name in unit and half > DIRECTION_TOLERANCE:
            loose.append(f"{name} (+-{np.degrees(half):.1f} deg)")
        elif name not in unit and half > LENGTH_TOLERANCE:
            loose.append(f"{name} (+-{1000 * half:.0f} mm)")
    if not loose:
        return True, ""
    advice = (
        f"the frames do not determine {', '.join(loose)} at 95 %: "
        f"{MOTION_ADVICE[cls.type]}, or give the parameter as known"
    )
    return False, advice
