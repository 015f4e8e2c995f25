"""Online contact detection: which mode of a task model is the robot in, sample by sample.

For every constrained mode m the monitor takes the constraint Jacobian J_m at the measured
object pose (rows normalized), and the residual of the measured wrench F outside the
constraint's force subspace,

    eps_m = || F - J_m^+ J_m F ||,

where J_m^+ J_m is the orthogonal projector onto the row space of J_m (computed by a
rank-revealing Gram-Schmidt, so the 6-row, rank-5 hinge is handled). Position-only constraints
(``uses_orientation = False``, or every mode of a ``pose_kind="position"`` model) use the three
forces only. The free-space mode has ``eps = ||f||``.

Decision rule
-------------
- **Free space** when the force norm ``||f||`` stayed below ``force_threshold`` over the last
  ``window`` samples.
- Otherwise the constrained mode of least residual, among the **candidates**: the modes whose
  constraint the measured pose satisfies within ``pose_tolerance`` (``max |h| <= tol``; all
  constrained modes when the gate is off with ``pose_tolerance=None``).
- **Free space** also when the pose is off every constraint by more than ``pose_tolerance``,
  whatever the force: a contact can only load the object where it touches, so a force there
  comes from something else (a hand lifting the rake off the table pulls along the plane
  normal, exactly like the table's own reaction, and no force test can tell them apart).
- Coming from free space (or when the current mode leaves the candidates) the new mode is taken
  at once, with an **Occam tie-break**: of the candidates whose residual is within the margin
  of the best, the one removing the fewest degrees of freedom. Nested force subspaces make this
  necessary: the hinge's 5-D subspace contains the line-on-plane's 2-D one, so the hinge always
  has the lower residual under noise or friction.
- Between constrained modes a **hysteresis** holds the current mode: a switch to mode b needs
  ``eps_b + hysteresis * ||F|| < eps_current`` on ``switch_samples`` consecutive samples (the
  margin is a fraction of the wrench norm, so the rule is scale-free).
- **Ambiguity**: the largest principal angle between the force subspace of the lower-dimensional
  of the two best candidates and that of the other (0 when one contains the other, so that every
  force explained by one is explained by both; for two 1-D subspaces it is the angle between the
  force directions — the paper's failure case). ``ambiguous`` is set in contact when it is below
  ``ambiguity_angle``.
- **Bad samples** (wrong shape, complex, NaN/Inf, a repeated timestamp, force norm above
  ``max_force``, torque norm above ``max_torque``, pose not a rigid motion — a reflection
  included — or farther than ``max_distance``) never raise: the estimate is flagged invalid
  with a reason, the last valid mode is held for ``hold_time`` seconds, then the estimate falls
  back to free space.
- **Clock jumps** (time going back, or forward by more than ``max_gap``): the history is reset
  and the sample flagged with a reason that says so; the next sample counts from the new time.

Speed: all Jacobians, projections, residuals and subspace angles of a model are one fused
CasADi ``Function`` built at construction from the types' own ``h`` (nothing re-derived by
hand), evaluated through preallocated buffers (``Function.buffer``), so a Python-level call
costs well under a microsecond and the per-sample work is a few float comparisons.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal, NamedTuple

import casadi as ca
import numpy as np
from numpy.typing import ArrayLike, NDArray

from .checks import non_negative, positive, positive_int
from .constraints import CONSTRAINT_TYPES
from .errors import ModelFormatError
from .geometry import invert_pose, wrench_adjoint
from .model import DEFAULT_MONITOR, TaskModel

Array = NDArray[np.float64]
JacobianKind = Literal["twist", "euler"]

FREE_SPACE = "free_space"
_INPUT_SIZE = 22  # pose (4, 4) row-major, then wrench (6,)
_RANK_TOL = 1e-6  # a normalized row closer than this to the span of the others is dependent
_THREADS = 2  # residuals_batch: threads and samples per mapped call
_CHUNK = 2048
_POWER_STEPS = 5  # repeated squarings for the largest eigenvalue (weights lambda_i ** 32)
_REAL_KINDS = "fiub"  # numpy dtype kinds that convert to float64 without loss of meaning


class Estimate(NamedTuple):
    """The monitor's answer for one sample.

    Attributes
    ----------
    mode : str
        Name of the estimated mode (``free_space`` when the model has no free mode).
    mode_index : int
        Index of ``mode`` in ``model.modes`` (-1 for a free space the model does not list).
    residuals : dict of str to float
        eps_m per mode name [N, N m mixed as in the paper]; NaN on an invalid sample.
    valid : bool
        False when the sample was rejected; ``reason`` then says why.
    reason : str
        Empty when valid.
    ambiguous : bool
        In contact, the two best candidates' force subspaces are nearly parallel.
    angle : float
        Largest principal angle [rad] between those subspaces; NaN with fewer than two
        candidates (see the pose gate) or on an invalid sample.
    force_norm : float
        ``||f||`` [N]; NaN on an invalid sample.
    t : float
        The sample's time [s] (its own ``t``, or the monitor's clock at ``sample_period``).
    """

    mode: str
    mode_index: int
    residuals: dict[str, float]
    valid: bool
    reason: str
    ambiguous: bool
    angle: float
    force_norm: float
    t: float


class MonitorBuffers(NamedTuple):
    """The monitor's evaluation buffers (see :attr:`ContactMonitor.sample_buffers`).

    Attributes
    ----------
    input : (22,) the last sample: pose (4, 4) row-major, then wrench (6,)
    output : the fused function's output
    jacobian_slices : per mode, where its normalized Jacobian rows (n_rows x 6) sit in output
    gaps : where ``max |h|`` [m] of each mode at the last pose sits in output
    """

    input: Array
    output: Array
    jacobian_slices: tuple[slice, ...]
    gaps: slice


@dataclass(frozen=True)
class _Layout:
    """Where each quantity sits in the fused function's output vector."""

    n_modes: int
    pairs: tuple[tuple[int, int], ...]
    jacobian_slices: tuple[slice, ...]

    @property
    def first_gap(self) -> int:
        return self.n_modes

    @property
    def force_norm(self) -> int:
        return 2 * self.n_modes

    @property
    def torque_norm(self) -> int:
        return 2 * self.n_modes + 1

    @property
    def rigidity(self) -> int:
        return 2 * self.n_modes + 2

    @property
    def position_norm(self) -> int:
        return 2 * self.n_modes + 3

    @property
    def checksum(self) -> int:
        return 2 * self.n_modes + 4

    @property
    def first_pair(self) -> int:
        return 2 * self.n_modes + 5


class ContactMonitor:
    """Estimate the active contact mode from the object pose and the wrench on it.

    Parameters
    ----------
    model : TaskModel
        Modes with their fitted constraints; ``model.monitor`` gives the default
        ``force_threshold`` and ``window``.
    force_threshold : float, optional
        Free-space force threshold [N] (paper: 6 N cable, 1.4 N rake). None: from the model.
    window : int, optional
        Samples ``||f||`` must stay below the threshold to declare free space (paper: 8 / 6).
    jacobian : {"twist", "euler"}
        ``"twist"`` (default): derivative with respect to a spatial twist, so J.T @ lam is a
        physical wrench. ``"euler"``: the paper's xyz + extrinsic-XYZ-Euler variant.
    hysteresis : float
        Switch margin between constrained modes, as a fraction of ``||F||``.
    switch_samples : int
        Consecutive samples the margin must hold before a switch.
    pose_tolerance : float or None
        Pose gate [m]: a constrained mode is a candidate only while ``max |h| <=
        pose_tolerance`` at the measured pose; off every constraint by more, the estimate is
        free space. It must exceed the fitted geometry's error. None: forces only, as in the
        paper.
    ambiguity_angle : float
        Principal angle [rad] below which two candidates are flagged ambiguous.
    hold_time : float
        After a bad sample, how long [s] the last valid mode is held before free space.
    max_gap : float
        Longest step [s] between the times of consecutive samples. A longer step forward, or
        any step back, is a **clock jump** (a restarted bag or simulation, a glitched stamp,
        a sensor that came back): the history is reset (free space, the window emptied) and
        the sample flagged, so one absurd stamp costs one sample, not every later one.
    max_force, max_torque : float
        Force norm [N] and torque norm [N m] above which a sample is rejected as absurd.
    max_distance : float
        Distance [m] of the object from the base above which a pose is rejected as absurd.
    rigid_tol : float
        Tolerance on ``R.T R - I`` and the last row of the pose.
    sample_period : float
        Clock step [s] for samples given without ``t`` (500 Hz by default).
    """

    def __init__(
        self,
        model: TaskModel,
        *,
        force_threshold: float | None = None,
        window: int | None = None,
        jacobian: JacobianKind = "twist",
        hysteresis: float = 0.1,
        switch_samples: int = 3,
        pose_tolerance: float | None = 0.03,
        ambiguity_angle: float = math.radians(10.0),
        hold_time: float = 0.05,
        max_gap: float = 0.05,
        max_force: float = 1000.0,
        max_torque: float = 200.0,
        max_distance: float = 100.0,
        rigid_tol: float = 1e-3,
        sample_period: float = 0.002,
    ) -> None:
        _check_model(model)
        monitor_defaults = {**DEFAULT_MONITOR, **model.monitor}
        self.model = model
        self.force_threshold = positive(
            "force_threshold",
            monitor_defaults["force_threshold"] if force_threshold is None else force_threshold,
        )
        self.window = positive_int("window", monitor_defaults["window"] if window is None else window)
        if jacobian not in ("twist", "euler"):
            msg = f"jacobian: expected 'twist' or 'euler', got {jacobian!r}"
            raise ValueError(msg)
        self.jacobian = jacobian
        self.hysteresis = non_negative("hysteresis", hysteresis)
        self.switch_samples = positive_int("switch_samples", switch_samples)
        self.pose_tolerance = None if pose_tolerance is None else positive("pose_tolerance", pose_tolerance)
        self.ambiguity_angle = non_negative("ambiguity_angle", ambiguity_angle)
        self.hold_time = non_negative("hold_time", hold_time)
        self.max_gap = positive("max_gap", max_gap)
        self.max_force = positive("max_force", max_force)
        self.max_torque = positive("max_torque", max_torque)
        self.max_distance = positive("max_distance", max_distance)
        self.rigid_tol = positive("rigid_tol", rigid_tol)
        self.sample_period = positive("sample_period", sample_period)

        self.mode_names = model.mode_names
        self._constrained = [i for i, m in enumerate(model.modes) if m.constraint.n_rows > 0]
        free = [i for i, m in enumerate(model.modes) if m.constraint.n_rows == 0]
        self._free_index = free[0] if free else -1
        self._free_name = self.mode_names[free[0]] if free else FREE_SPACE
        self._dof = [_force_dimension(model, m.constraint) for m in model.modes]
        self._function, self._residual_function, self._layout = _fused_function(model, jacobian)
        self._input = np.zeros(_INPUT_SIZE)
        self._output = np.zeros(self._function.size1_out(0))
        self._input_pose = self._input[:16].reshape(4, 4)
        self._input_wrench = self._input[16:]
        buffer, self._evaluate = self._function.buffer()
        buffer.set_arg(0, memoryview(self._input))
        buffer.set_res(0, memoryview(self._output))
        self._buffer = buffer  # keeps the buffer alive
        self._chunk = None
        self._jacobian_views = [self._output[s].reshape(-1, 6) for s in self._layout.jacobian_slices]
        self._nan_residuals = dict.fromkeys(self.mode_names, math.nan)
        self.reset()

    # --- state -------------------------------------------------------------------------------

    def reset(self) -> None:
        """Forget the history: back to free space, empty window, clock at 0."""
        self._restart()
        self._clock = -math.inf
        self._last_t = -math.inf
        self._tcp_cache: tuple[int, Array, Array] | None = None

    def _restart(self) -> None:
        """Back to free space with an empty window and no held mode (the clock kept)."""
        self._current = self._free_index
        self._below = self.window
        self._pending = -1
        self._pending_count = 0
        self._last_valid_clock = -math.inf

    # --- online ------------------------------------------------------------------------------

    def update(self, pose: ArrayLike, wrench: ArrayLike, *, t: float | None = None) -> Estimate:
        """One sample.

        Parameters
        ----------
        pose : (4, 4) object in base frame [m]
        wrench : (6,) [N, N m] external wrench on the object, at its origin, base axes
        t : float, optional
            Sample time [s], strictly increasing; None: the previous time plus
            ``sample_period``.

        Returns
        -------
        Estimate
            Never raises on a bad sample: it comes back with ``valid=False`` and a reason.
        """
        now, reason = self._advance_clock(t)
        if not reason:
            reason = self._load(pose, wrench)
        if not reason:
            self._evaluate()
            reason = self._check_output()
        if reason:
            return self._invalid(now, reason)
        return self._decide(now)

    def update_tcp(
        self,
        T_tcp_in_base: ArrayLike,
        wrench_tcp: ArrayLike,
        T_object_in_tcp: ArrayLike,
        *,
        t: float | None = None,
    ) -> Estimate:
        """One sample from a wrist F/T sensor; the same as :func:`geometry.wrench_tcp_to_object`.

        Parameters
        ----------
        T_tcp_in_base : (4, 4) TCP pose in the base frame [m]
        wrench_tcp : (6,) [N, N m] at the TCP origin, TCP axes
        T_object_in_tcp : (4, 4) object pose in the TCP frame
        t : float, optional
            Sample time [s]; see :meth:`update`.
        """
        if np.iscomplexobj(T_tcp_in_base) or np.iscomplexobj(wrench_tcp):
            reason = "TCP pose or wrench: expected real numbers, got complex"
            return self._invalid(self._advance_clock(t)[0], reason)
        try:
            T_tcp = np.asarray(T_tcp_in_base, dtype=np.float64)
            wrench = np.asarray(wrench_tcp, dtype=np.float64)
            T_object, adjoint = self._object_transform(T_object_in_tcp)
            with np.errstate(all="ignore"):  # overflow and NaN are caught by update
                pose = T_tcp @ T_object
                local = adjoint @ wrench  # at the object origin, object axes
                R = pose[:3, :3]
                wrench_object = np.concatenate([R @ local[:3], R @ local[3:]])
        except (TypeError, ValueError) as error:
            return self._invalid(self._advance_clock(t)[0], f"bad TCP sample ({error})")
        return self.update(pose, wrench_object, t=t)

    def _object_transform(self, T_object_in_tcp: ArrayLike) -> tuple[Array, Array]:
        """(T_object_in_tcp, wrench adjoint TCP -> object axes), cached per transform object."""
        cache = self._tcp_cache
        if cache is not None and cache[0] is T_object_in_tcp:
            return cache[1], cache[2]
        T = np.array(T_object_in_tcp, dtype=np.float64)
        if T.shape != (4, 4) or not np.all(np.isfinite(T)):
            msg = f"T_object_in_tcp: expected a finite (4, 4) transform, got shape {T.shape}"
            raise ValueError(msg)
        adjoint = wrench_adjoint(invert_pose(T))
        self._tcp_cache = (T_object_in_tcp, T, adjoint)  # type: ignore[assignment]
        return T, adjoint

    def jacobians(self) -> list[Array]:
        """Normalized constraint Jacobians (n_rows, 6) per mode at the last evaluated sample.

        Rows are unit vectors in wrench space (zero angular part for position-only modes);
        the free mode has shape (0, 6). Copies, safe to keep.
        """
        return [view.copy() for view in self._jacobian_views]

    def jacobian_views(self) -> list[Array]:
        """As :meth:`jacobians`, but views into the monitor's buffer: no copy, overwritten by
        the next update (for the control loop)."""
        return self._jacobian_views

    @property
    def sample_buffers(self) -> MonitorBuffers:
        """The fused function's buffers and where things sit in them, for code that chains its
        own CasADi function after the monitor's (the controller); read only."""
        layout = self._layout
        gaps = slice(layout.first_gap, layout.first_gap + layout.n_modes)
        return MonitorBuffers(self._input, self._output, layout.jacobian_slices, gaps)

    def _advance_clock(self, t: float | None) -> tuple[float, str]:
        if t is None:
            self._clock = 0.0 if self._clock == -math.inf else self._clock + self.sample_period
            return self._clock, ""
        try:
            t = float(t)
        except (TypeError, ValueError):
            t = math.nan
        last = self._last_t
        if not math.isfinite(t) or t == last:
            self._clock = 0.0 if self._clock == -math.inf else self._clock + self.sample_period
            return self._clock, f"stale or non-finite timestamp t={t!r} (last {last!r})"
        self._last_t = self._clock = t
        if last != -math.inf and not 0.0 < t - last <= self.max_gap:
            self._restart()
            return t, f"clock jump from t={last!r} to t={t!r} s: history reset"
        return t, ""

    def _load(self, pose: ArrayLike, wrench: ArrayLike) -> str:
        try:
            if type(pose) is not np.ndarray:
                pose = np.asarray(pose, dtype=np.float64)
            if type(wrench) is not np.ndarray:
                wrench = np.asarray(wrench, dtype=np.float64)
            if pose.dtype.kind not in _REAL_KINDS or wrench.dtype.kind not in _REAL_KINDS:
                return f"pose or wrench: expected real numbers, got {pose.dtype} and {wrench.dtype}"
            if pose.shape != (4, 4):
                return f"pose: expected shape (4, 4), got {pose.shape}"
            if wrench.shape != (6,):
                return f"wrench: expected shape (6,), got {wrench.shape}"
            self._input_pose[...] = pose
            self._input_wrench[...] = wrench
        except (TypeError, ValueError) as error:
            return f"pose or wrench: expected numbers ({error})"
        return ""

    def _check_output(self) -> str:
        out, layout = self._output, self._layout
        if not math.isfinite(out[layout.checksum]):
            return "pose or wrench: NaN or Inf"
        force_norm = out[layout.force_norm]
        if force_norm > self.max_force:
            return f"force {force_norm:.4g} N above max_force {self.max_force:.4g} N"
        torque_norm = out[layout.torque_norm]
        if torque_norm > self.max_torque:
            return f"torque {torque_norm:.4g} N m above max_torque {self.max_torque:.4g} N m"
        if out[layout.position_norm] > self.max_distance:
            distance = out[layout.position_norm]
            return f"pose: {distance:.4g} m from the base, above max_distance {self.max_distance} m"
        if out[layout.rigidity] > self.rigid_tol:
            error = out[layout.rigidity]
            return f"pose: not a rigid motion (|R.T R - I| + |last row| + |det R - 1| = {error:.3g})"
        return ""

    def _decide(self, now: float) -> Estimate:
        values = self._output.tolist()
        layout = self._layout
        force_norm = values[layout.force_norm]
        self._below = self._below + 1 if force_norm < self.force_threshold else 0
        candidates = self._candidates(values)
        best, second = _two_best(values, candidates)
        margin = self.hysteresis * force_norm
        if self._below >= self.window or best < 0:
            self._current, self._pending = self._free_index, -1
        elif self._current not in candidates:  # from free space, or left the current contact
            self._current, self._pending = self._simplest(values, candidates, best, margin), -1
        else:
            self._apply_hysteresis(values, best, margin)
        self._last_valid_clock = now
        angle = self._angle(values, best, second)
        in_contact = self._current != self._free_index
        return Estimate(
            mode=self.mode_names[self._current] if self._current >= 0 else self._free_name,
            mode_index=self._current,
            residuals=dict(zip(self.mode_names, values[: layout.n_modes], strict=True)),
            valid=True,
            reason="",
            ambiguous=in_contact and angle < self.ambiguity_angle,
            angle=angle,
            force_norm=force_norm,
            t=now,
        )

    def _candidates(self, values: list[float]) -> list[int]:
        """Constrained modes whose constraint the pose satisfies within ``pose_tolerance``
        (all constrained modes when the gate is off); none when the pose is off every one."""
        if self.pose_tolerance is None:
            return self._constrained
        first_gap, tolerance = self._layout.first_gap, self.pose_tolerance
        return [i for i in self._constrained if values[first_gap + i] <= tolerance]

    def _simplest(self, values: list[float], candidates: list[int], best: int, margin: float) -> int:
        """Occam: of the candidates within ``margin`` of the best residual, the one that
        removes the fewest degrees of freedom (a larger force subspace always fits better)."""
        limit = values[best] + margin
        near = [i for i in candidates if values[i] <= limit]
        return min(near, key=lambda i: (self._dof[i], values[i]))

    def _apply_hysteresis(self, values: list[float], best: int, margin: float) -> None:
        current = self._current
        if best == current or values[best] + margin >= values[current]:
            self._pending, self._pending_count = -1, 0
            return
        if best != self._pending:
            self._pending, self._pending_count = best, 0
        self._pending_count += 1
        if self._pending_count >= self.switch_samples:
            self._current, self._pending = best, -1

    def _angle(self, values: list[float], a: int, b: int) -> float:
        if a < 0 or b < 0:
            return math.nan
        key = (a, b) if a < b else (b, a)
        sin2 = values[self._layout.first_pair + self._layout.pairs.index(key)]
        return math.asin(math.sqrt(min(max(sin2, 0.0), 1.0)))

    def _invalid(self, now: float, reason: str) -> Estimate:
        if now - self._last_valid_clock > self.hold_time:
            self._current, self._pending = self._free_index, -1
            self._below = self.window
        index = self._current
        return Estimate(
            mode=self.mode_names[index] if index >= 0 else self._free_name,
            mode_index=index,
            residuals=dict(self._nan_residuals),
            valid=False,
            reason=reason,
            ambiguous=False,
            angle=math.nan,
            force_norm=math.nan,
            t=now,
        )

    # --- offline -----------------------------------------------------------------------------

    def residuals_batch(self, poses: ArrayLike, wrenches: ArrayLike) -> Array:
        """Residuals of every mode for a whole recording, vectorized (no state, no hysteresis).

        Parameters
        ----------
        poses : (N, 4, 4) object in base frame [m]
        wrenches : (N, 6) [N, N m] at the object origin, base axes

        Returns
        -------
        (N, M) eps per sample and mode, columns in ``model.modes`` order; rows with NaN/Inf
        input come back NaN.
        """
        poses = np.asarray(poses, dtype=np.float64)
        wrenches = np.asarray(wrenches, dtype=np.float64)
        if poses.ndim != 3 or poses.shape[1:] != (4, 4):
            msg = f"poses: expected shape (N, 4, 4), got {poses.shape}"
            raise ValueError(msg)
        if wrenches.shape != (len(poses), 6):
            msg = f"wrenches: expected shape ({len(poses)}, 6), got {wrenches.shape}"
            raise ValueError(msg)
        if len(poses) == 0:
            return np.zeros((0, self._layout.n_modes))
        n = len(poses)
        chunks = -(-n // _CHUNK)
        # (rows, 22) in C order is CasADi's (22, rows) column-major input: no conversion.
        inputs = np.zeros((chunks * _CHUNK, _INPUT_SIZE))
        inputs[:n, :16] = poses.reshape(n, 16)
        inputs[:n, 16:] = wrenches
        outputs = np.zeros((chunks * _CHUNK, self._layout.n_modes))
        buffer, evaluate = self._chunk_buffer()
        for start in range(0, chunks * _CHUNK, _CHUNK):
            buffer.set_arg(0, memoryview(inputs[start : start + _CHUNK]))
            buffer.set_res(0, memoryview(outputs[start : start + _CHUNK]))
            evaluate()
        return outputs[:n].copy()

    def _chunk_buffer(self):
        """The fused function mapped over ``_CHUNK`` samples (built once: mapping is slow)."""
        if self._chunk is None:
            self._chunk = self._residual_function.map(_CHUNK, "thread", _THREADS).buffer()
        return self._chunk


def _two_best(values: list[float], candidates: list[int]) -> tuple[int, int]:
    """Indices of the least and second-least residual among ``candidates`` (-1 if none)."""
    best = second = -1
    for i in candidates:
        if best < 0 or values[i] < values[best]:
            best, second = i, best
        elif second < 0 or values[i] < values[second]:
            second = i
    return best, second


# --- the fused CasADi function ---------------------------------------------------------------


def _fused_function(model: TaskModel, kind: JacobianKind) -> tuple[ca.Function, ca.Function, _Layout]:
    """One Function ``x (22,) -> out``: residuals, pose gaps, force norm, rigidity, checksum,
    pair sin^2, normalized Jacobian rows, for every mode of ``model``; and the same restricted
    to the residuals (for :meth:`ContactMonitor.residuals_batch`)."""
    x = ca.SX.sym("x", _INPUT_SIZE)
    T = ca.reshape(x[:16], 4, 4).T  # row-major input
    R, p, wrench = T[:3, :3], T[:3, 3], x[16:]
    R_used = ca.SX.eye(3) if model.pose_kind == "position" else R
    pose12 = ca.vertcat(ca.reshape(R_used, 9, 1), p)  # [R.flatten(order="F"), p]
    residuals, gaps, bases, dims, jacobian_rows = [], [], [], [], []
    for mode in model.modes:
        cls = mode.constraint
        gaps.append(_largest_row(mode, pose12))
        forces_only = model.pose_kind == "position" or not cls.uses_orientation
        columns = 3 if forces_only else 6
        rows = _normalized_rows(_mode_jacobian(mode, kind, pose12), columns)
        basis = _orthonormal_basis(rows)
        force = wrench[:columns]
        projected = sum((ca.dot(q, force) * q for q in basis), ca.SX.zeros(columns, 1))
        residuals.append(ca.norm_2(force - projected))
        bases.append([_pad(q, columns) for q in basis])
        dims.append(_force_dimension(model, cls))
        jacobian_rows.extend(_pad(r, columns) for r in rows)
    pairs = tuple(
        (a, b) for a in range(len(bases)) for b in range(a + 1, len(bases)) if bases[a] and bases[b]
    )
    pair_sin2 = [_largest_sin2(bases[a], bases[b], dims[a], dims[b]) for a, b in pairs]
    rigidity = (
        ca.sumsqr(R.T @ R - ca.SX.eye(3))
        + ca.sumsqr(T[3, :] - ca.horzcat(0, 0, 0, 1))
        + (ca.det(R) - 1.0) ** 2  # 4 for a reflection, whose R.T R is I too
    )
    out = ca.vertcat(
        *residuals,
        *gaps,
        ca.norm_2(wrench[:3]),
        ca.norm_2(wrench[3:]),
        ca.sqrt(rigidity),
        ca.norm_2(p),
        ca.sum1(x) + sum(residuals),
        *pair_sin2,
        *jacobian_rows,
    )
    slices, start = [], 2 * len(residuals) + 5 + len(pairs)
    for mode in model.modes:
        size = 6 * mode.constraint.n_rows
        slices.append(slice(start, start + size))
        start += size
    function = ca.Function("contact_monitor", [x], [out], ["x"], ["out"])
    residuals_only = ca.Function("residuals", [x], [ca.vertcat(*residuals)], ["x"], ["eps"])
    return function, residuals_only, _Layout(len(residuals), pairs, tuple(slices))


def _force_dimension(model: TaskModel, cls) -> int:
    """Dimension of a constraint's force subspace (3 at most for forces-only modes)."""
    forces_only = model.pose_kind == "position" or not cls.uses_orientation
    return min(cls.dof_removed, 3) if forces_only else cls.dof_removed


def _largest_row(mode, pose12: ca.SX) -> ca.SX:
    """max |h_i| [m]: how far the pose is from satisfying the mode's constraint."""
    cls = mode.constraint
    if cls.n_rows == 0:
        return ca.SX(0)
    h = cls.residual_function()(ca.DM(cls.flatten(mode.params)), pose12)
    return ca.mmax(ca.fabs(h))


def _mode_jacobian(mode, kind: JacobianKind, pose12: ca.SX) -> ca.SX:
    cls = mode.constraint
    if cls.n_rows == 0:
        return ca.SX(0, 6)
    theta = ca.DM(cls.flatten(mode.params))
    return cls.jacobian_function(kind)(theta, pose12)


def _normalized_rows(J: ca.SX, columns: int) -> list[ca.SX]:
    rows = []
    for i in range(J.shape[0]):
        row = J[i, :columns].T
        norm = ca.norm_2(row)
        rows.append(ca.if_else(norm > 1e-12, row / norm, ca.SX.zeros(columns, 1)))
    return rows


def _orthonormal_basis(rows: list[ca.SX]) -> list[ca.SX]:
    """Modified Gram-Schmidt; a row within ``_RANK_TOL`` of the span so far contributes 0."""
    basis: list[ca.SX] = []
    for row in rows:
        v = row
        for q in basis:
            v = v - (q.T @ v) * q
        norm = ca.norm_2(v)
        basis.append(ca.if_else(norm > _RANK_TOL, v / norm, ca.SX.zeros(v.shape[0], 1)))
    return basis


def _pad(v: ca.SX, columns: int) -> ca.SX:
    """A force-only (3,) vector as a (6,) wrench with zero torque."""
    return v if columns == 6 else ca.vertcat(v, ca.SX.zeros(3, 1))


def _largest_sin2(Qa: list[ca.SX], Qb: list[ca.SX], dim_a: int, dim_b: int) -> ca.SX:
    """sin^2 of the largest principal angle of the smaller subspace against the larger.

    The eigenvalues of ``S = Q_s (I - P_l) Q_s^T`` are the sin^2 of the principal angles; its
    largest one comes from repeated normalized squaring and a Rayleigh quotient, which stays
    exact for a 1x1 S and within about 2 % of sin^2 otherwise.
    """
    small, large = (Qa, Qb) if dim_a <= dim_b else (Qb, Qa)
    Qs, Ql = ca.horzcat(*small).T, ca.horzcat(*large).T
    S = Qs @ (ca.SX.eye(6) - Ql.T @ Ql) @ Qs.T
    if S.shape == (1, 1):
        return S[0, 0]
    B = S
    for _ in range(_POWER_STEPS):
        B = B @ B
        B = B / (ca.trace(B) + 1e-300)
    return ca.trace(S @ B) / (ca.trace(B) + 1e-300)


# --- construction checks ---------------------------------------------------------------------


def _check_model(model: TaskModel) -> None:
    if not isinstance(model, TaskModel):
        msg = f"model: expected a TaskModel, got {type(model).__name__}"
        raise ModelFormatError(msg)
    if not model.modes:
        msg = "model: field 'modes': expected at least one mode"
        raise ModelFormatError(msg)
    for i, mode in enumerate(model.modes):
        if mode.constraint_type not in CONSTRAINT_TYPES:
            known = ", ".join(CONSTRAINT_TYPES)
            msg = (
                f"model: field 'modes[{i}].constraint.type': expected one of {known}, "
                f"got {mode.constraint_type!r}"
            )
            raise ModelFormatError(msg)
        for param in mode.constraint.params:
            value = np.asarray(mode.params.get(param.name, np.nan), dtype=np.float64)
            if value.size != param.size or not np.all(np.isfinite(value)):
                msg = (
                    f"model: field 'modes[{i}].constraint.params.{param.name}': expected "
                    f"{param.size} finite number(s), got {value.tolist()!r}"
                )
                raise ModelFormatError(msg)
