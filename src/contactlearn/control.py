"""Constraint-aware admittance control: monitor -> trajectory follower -> desired wrench ->
admittance, one ``step`` per control cycle.

Sign conventions
----------------
Wrenches ``F`` are *external*: what the environment exerts on the object/tool, as a wrist F/T
sensor reads it (a taut cable pulls the plug toward its pivot). The desired wrench ``F_d`` is
the external wrench the controller wants to feel. The admittance, per TCP axis,

    M e'' + D e' + K e = F_d - F,    e = x_d - x,

is, for a constant target x_d, ``M x'' + D x' = K (x_d - x) + (F - F_d)``: in free space the
command settles at ``x_d - K^-1 F_d``, and in contact it pushes until ``F = F_d``.

Desired wrench: ``F_d = T_w (J_m^T lam_m alpha + J_next^T lam_next alpha_next)``, with J rows
normalized, each term scaled to the magnitude alpha [N] (alpha_next for the next mode), and
``T_w`` mapping from the object origin / base axes to the TCP. ``lam`` is the direction of the
mode's contact force in its constraint rows, so the robot moves against it (by ``-K^-1 F_d``)
and holds the contact, or makes it before it is there:

- a cable (:data:`TENSION_TYPES`) always pulls toward its pivot: for ``h = r - ||p - c||``
  (slack side h >= 0), ``lam = +1``: the robot pulls outward, keeping the cable taut around the
  current pivot and pre-tensioning it for the next one, as in the paper;
- a surface pushes the object back to the side it came from: ``lam`` is the mean of ``h`` over
  the previous mode's demonstrated poses, normalized (``+1`` rows when there is none): the
  robot presses down onto the table, and toward the border.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import casadi as ca
import numpy as np
from numpy.typing import ArrayLike, NDArray

from .checks import non_negative, positive
from .geometry import check_pose, invert_pose, wrench_adjoint
from .model import Mode, TaskModel
from .monitor import ContactMonitor, Estimate, MonitorBuffers

Array = NDArray[np.float64]

#: The paper's Cartesian stiffness [N/m x3, N m/rad x3].
PAPER_STIFFNESS = (250.0, 250.0, 550.0, 20.0, 20.0, 20.0)
#: The paper's desired-wrench magnitudes [N]: (alpha, alpha_next).
PAPER_ALPHA = {"cable": (12.0, 6.0), "rake": (4.0, 6.0)}
#: Constraint types whose contact force is a tension toward the feasible side h >= 0 by
#: definition (the radius: a cable, slack inside its sphere), however it was approached; the
#: others push back toward the side they were approached from.
TENSION_TYPES = frozenset({"radius"})
_INPUT_BOUND = 1e6  # inputs are clipped to this before integration, so the state stays finite
_ADMITTANCE_INPUTS = 51
#: A longer step advances the monitor's clock by this much only [s]: the monitor sees a gap
#: (above its ``max_gap``) and restarts its history, and the clock stays exact afterwards
#: (1e20 + 0.002 == 1e20 in floating point would make every later sample stale).
_MAX_CLOCK_STEP = 1.0


class AdmittanceController:
    """Diagonal 6-axis admittance in the TCP frame, exactly discretized at any loop rate.

    Parameters
    ----------
    stiffness : (6,) [N/m, N/m, N/m, N m/rad x3]
        K; the paper's ``[250, 250, 550, 20, 20, 20]`` by default.
    mass : (6,) [kg x3, kg m^2 x3]
        M, the virtual inertia.
    damping : (6,) [N s/m x3, N m s/rad x3], optional
        D; None: ``2 damping_ratio sqrt(K M)``.
    damping_ratio : float
        zeta for the default D; 1.5 (overdamped) by default: in contact the environment
        stiffens the loop, and damping that is critical for the free-space K leaves it
        underdamped — with a robot's lag, a limit cycle (seen in the MuJoCo rake scene).
    velocity_limit : (6,) [m/s x3, rad/s x3]
        Never exceeded by the commanded twist, whatever the input.
    max_dt : float
        Longer steps [s] are integrated as ``max_dt``.

    Notes
    -----
    Each axis is the linear system ``M x'' + D x' + K x = K x_d + u`` with ``u = F - F_d`` held
    over the step (zero-order hold), advanced by its exact transition matrix ``expm(A dt)``
    (in closed form, so any ``dt`` costs the same). The pose error is taken in the command frame: translation
    ``R^T (p_d - p)`` and rotation ``vee(skew part of R^T R_d)`` (the rotation vector for small
    errors, saturating at 90 degrees). The step itself is one CasADi function evaluated in
    preallocated buffers.
    """

    def __init__(
        self,
        *,
        stiffness: ArrayLike = PAPER_STIFFNESS,
        mass: ArrayLike = (10.0, 10.0, 10.0, 0.5, 0.5, 0.5),
        damping: ArrayLike | None = None,
        damping_ratio: float = 1.5,
        velocity_limit: ArrayLike = (0.25, 0.25, 0.25, 1.0, 1.0, 1.0),
        max_dt: float = 0.05,
    ) -> None:
        self.stiffness = _positive_vector("stiffness", stiffness)
        self.mass = _positive_vector("mass", mass)
        self.damping = (
            2.0 * positive("damping_ratio", damping_ratio) * np.sqrt(self.stiffness * self.mass)
            if damping is None
            else _positive_vector("damping", damping, allow_zero=True)
        )
        self.velocity_limit = _positive_vector("velocity_limit", velocity_limit)
        self.max_dt = positive("max_dt", max_dt)
        self._inputs = np.zeros(_ADMITTANCE_INPUTS)
        self._outputs = np.zeros(22)
        z = self._inputs
        self._pose, self._target = z[0:16].reshape(4, 4), z[16:32].reshape(4, 4)
        self._force, self._force_desired = z[32:38], z[38:44]
        self._velocity, self._dt = z[44:50], z[50:51]
        function = _admittance_function(self.stiffness, self.mass, self.damping, self.velocity_limit)
        self._buffer, self._evaluate = function.buffer()
        self._buffer.set_arg(0, memoryview(self._inputs))
        self._buffer.set_res(0, memoryview(self._outputs))
        self._started = False

    @property
    def pose(self) -> Array | None:
        """Commanded TCP pose (4, 4) in base (a copy), None before :meth:`reset`."""
        return self._pose.copy() if self._started else None

    @property
    def velocity(self) -> Array:
        """Commanded twist (6,) [m/s, rad/s], TCP axes (a copy)."""
        return self._velocity.copy()

    def reset(self, T_tcp_in_base: ArrayLike | None) -> None:
        """Start at a pose (4, 4) TCP in base, at rest; None: not started."""
        self._velocity[:] = 0.0
        self._started = T_tcp_in_base is not None
        if self._started:
            self._pose[...] = np.asarray(T_tcp_in_base, dtype=np.float64)

    def step(
        self,
        T_target: ArrayLike,
        wrench: ArrayLike,
        dt: float,
        wrench_desired: ArrayLike | None = None,
    ) -> Array:
        """Advance by ``dt`` and return the commanded pose.

        Parameters
        ----------
        T_target : (4, 4) x_d, TCP in base frame [m]
        wrench : (6,) [N, N m] F, external wrench at the TCP, TCP axes
        dt : float
            Step [s]; non-finite or <= 0: no motion; above ``max_dt``: ``max_dt``.
        wrench_desired : (6,) [N, N m], optional
            F_d at the TCP, TCP axes (default 0).

        Returns
        -------
        (4, 4) commanded TCP pose in base (a copy). A non-finite or malformed target holds
        the pose; a non-finite or malformed wrench counts as zero.
        """
        if not self._started:
            msg = "AdmittanceController.step: call reset(T_tcp_in_base) first"
            raise RuntimeError(msg)
        dt = _usable_dt(dt)
        if dt == 0.0:
            return self._pose.copy()
        self._dt[0] = min(dt, self.max_dt)
        with np.errstate(all="ignore"):  # overflowing sums just mark the input non-finite
            _assign(self._target, T_target, self._pose)
            _assign(self._force, wrench, 0.0)
            _assign(self._force_desired, 0.0 if wrench_desired is None else wrench_desired, 0.0)
        self._evaluate()
        out = self._outputs
        self._pose.flat[:] = out[:16]
        self._velocity[:] = out[16:]
        return self._pose.copy()


class TrajectoryFollower:
    """Target the demonstrated poses of the current mode, one after another.

    After a change to the furthest mode reached so far, or to free space, the target is the
    mode's demonstrated pose closest to the object (the earliest one within
    ``advance_distance`` of it), unless the follower was already going on along that mode's
    demonstration, where it stays. A change to an earlier contact (directly, or through free
    space) means a perturbation undid a contact the follower had gone on past while the earlier
    one's geometry still holds (a cable lifted off a pivot it runs over, slack for a moment),
    and the demonstration is not replayed from where it passes the object: the target
    is the pose where that mode's demonstration made the next contact (:attr:`handoffs`), and
    the follower goes on from there; not being a demonstrated step, that target is aimed at
    for ``advance_timeout`` per ``advance_distance`` of the way to it. (Keeping the place on
    a fall back to free space instead recovered a lifted rake faster but detected worse over
    seeds 100-109: ``docs/closed-loop.md``.) It advances to the next pose when the
    object is within ``advance_distance`` [m] of it, or once it has aimed at it as long as the
    demonstrator took to get there from the pose before (``trajectory_t``; at most
    ``advance_timeout`` [s]): the demonstration's pace, however finely its poses are stored,
    even where the desired force holds the object off the path. Past the mode's last pose it
    goes on along the next mode's demonstration (one mode ahead at most, then the last pose is
    held): the demonstration is
    the plan, and moving on is what ends an ambiguous contact (two cables pulling the same way
    at the hook point can only be told apart once the plug swings around the new pivot). The
    distance leaves out the error along :attr:`along`, which the controller sets each step to
    the direction of the admittance's force offset (``x = x_d - K^-1 F_d`` in free space: the
    position it trades for force by design).

    Attributes
    ----------
    along : (3,) ndarray or None
        Unit direction in base left out of the distance (None: the full distance).
    mode : int
        The mode the targets were chosen for (-1 before the first).
    segment : int
        Whose demonstration the target is on: ``mode`` or ``mode + 1``.
    index : int
        The target's index in that demonstration.
    handoffs : list of int
        Per mode, the index of its demonstrated pose where the next contact was made: in the
        demonstration's final approach to the next mode's constraint (its last stretch within
        ``approach_distance`` of it, ``max |h|``), the first pose on which that constraint
        holds as closely as on the next mode's own demonstration (its fit's ``max`` residual).
        The segmentation marks the change a little later, once the forces tell; an earlier
        pass near the place (a cable sweeping by the in-line point without hooking) is not
        the final approach. The last pose when the next mode is free space, has no fit, or is
        not approached.
    """

    def __init__(
        self,
        modes: tuple[Mode, ...],
        *,
        advance_distance: float = 0.01,
        advance_timeout: float = 1.0,
        approach_distance: float = 0.03,
    ) -> None:
        self._positions = [m.trajectory_poses[:, :3, 3].copy() for m in modes]
        self._poses = [m.trajectory_poses for m in modes]
        self._free = [m.constraint.n_rows == 0 for m in modes]
        reach = positive("approach_distance", approach_distance)
        self.handoffs = [
            _handoff(m, following, reach) for m, following in zip(modes, [*modes[1:], None], strict=True)
        ]
        self._intervals = [np.diff(m.trajectory_t, prepend=-np.inf) for m in modes]
        self.advance_distance = positive("advance_distance", advance_distance)
        self.advance_timeout = positive("advance_timeout", advance_timeout)
        self.along: Array | None = None
        self.reset()

    def reset(self) -> None:
        """Forget the place: the next target is chosen as for a first mode."""
        self.mode = self.segment = self._furthest = -1
        self.index = 0
        self._elapsed = 0.0
        self._wait = 0.0  # [s] > 0: the target is a handoff pose, aimed at this long at most

    def target(self, mode: int, position: Array, dt: float) -> Array | None:
        """Object target pose (4, 4) in base for ``mode`` given the object position (3,) [m]
        after ``dt`` [s]; None for a mode without a demonstrated trajectory."""
        if mode < 0 or len(self._positions[mode]) == 0:
            return None
        if mode != self.mode:
            self._enter(mode, position)
        self._elapsed += dt
        while self._has_next() and (
            self._elapsed > self._patience()
            or _distance(self._positions[self.segment][self.index], position, self.along)
            < self.advance_distance
        ):
            self._step()
        return self._poses[self.segment][self.index]

    @property
    def finished(self) -> bool:
        """Whether the target is the last demonstrated pose of the last mode."""
        last = len(self._positions) - 1
        return self.segment == last and self.index == len(self._positions[last]) - 1

    def _enter(self, mode: int, position: Array) -> None:
        self.mode, self._elapsed = mode, 0.0
        if mode == self.segment:  # already going on along this mode's demonstration
            return
        self._furthest = max(self._furthest, self.segment, mode)
        if mode == self._furthest or self._free[mode]:
            self.segment, self.index = mode, self._entry(mode, position)
        else:  # back in an earlier contact: where it made the next one
            self.segment, self.index = mode, self.handoffs[mode]
            way = float(np.linalg.norm(self._positions[mode][self.index] - position))
            self._wait = self.advance_timeout * max(way / self.advance_distance, 1.0)

    def _patience(self) -> float:
        """[s] how long the current target is aimed at before moving on without reaching it."""
        if self._wait:
            return self._wait
        return min(self.advance_timeout, self._intervals[self.segment][self.index])

    def _entry(self, mode: int, position: Array) -> int:
        """The earliest demonstrated pose within ``advance_distance`` of the closest one.

        Where a demonstration passes the same place twice (the cable's second sweep ends where
        it began), the closest pose can be its end: entering at the earliest one nearby
        replays the demonstration instead of skipping it.
        """
        distance = np.linalg.norm(self._positions[mode] - position, axis=1)
        return int(np.argmax(distance <= distance.min() + self.advance_distance))

    def _has_next(self) -> bool:
        if self.index + 1 < len(self._positions[self.segment]):
            return True
        following = self.segment + 1
        return (
            following <= self.mode + 1
            and following < len(self._positions)
            and (len(self._positions[following]) > 0)
        )

    def _step(self) -> None:
        self._elapsed = self._wait = 0.0
        if self.index + 1 < len(self._positions[self.segment]):
            self.index += 1
        else:
            self.segment, self.index = self.segment + 1, 0


class ControlOutput(NamedTuple):
    """One control cycle's result.

    Attributes
    ----------
    pose_target : (4, 4) ndarray or None
        Commanded TCP pose in base [m]; None until a valid TCP pose has been seen.
    wrench_target : (6,) ndarray
        Desired external wrench F_d at the TCP, TCP axes [N, N m], within the wrench limit.
    mode : str
        The monitor's mode.
    estimate : Estimate
        The monitor's full answer.
    trajectory_target : (4, 4) ndarray or None
        The admittance's target x_d, TCP in base [m]: the demonstration's pose the follower
        chose. It and ``wrench_target`` are what an external compliance controller takes
        (it then closes the admittance itself); ``pose_target`` is for a robot that follows
        poses only.
    """

    pose_target: Array | None
    wrench_target: Array
    mode: str
    estimate: Estimate
    trajectory_target: Array | None = None


class ConstraintAwareController:
    """Monitor, trajectory follower, desired wrench and admittance, tied together.

    Parameters
    ----------
    model : TaskModel
    T_object_in_tcp : (4, 4)
        Object pose in the TCP frame (``T_object_in_base = T_tcp_in_base @ T_object_in_tcp``).
    alpha, alpha_next : float
        Magnitudes [N] of the keep-contact and approach-next terms (paper: 12 and 6 for the
        cable, 4 and 6 for the rake; see :data:`PAPER_ALPHA`).
    desired_wrench : bool
        False: ``F_d = 0`` (plain admittance along the demonstrations; the ablation).
    wrench_limit : (6,) [N x3, N m x3]
        Bound on every component of the commanded wrench.
    admittance : AdmittanceController, optional
        Default: the paper's stiffness, critically damped.
    monitor : ContactMonitor, optional
        Default: ``ContactMonitor(model)``.
    advance_distance, advance_timeout : float
        Trajectory following, see :class:`TrajectoryFollower`.
    approach_distance : float or None
        The approach term acts in full while the next mode's constraint is within this
        distance [m] (``max |h_next|``), fading to 0 at twice it, so that it does not fight the
        trajectory far from the next contact. None: always in full, as in the paper.
    """

    def __init__(
        self,
        model: TaskModel,
        T_object_in_tcp: ArrayLike,
        *,
        alpha: float = 12.0,
        alpha_next: float = 6.0,
        desired_wrench: bool = True,
        wrench_limit: ArrayLike = (40.0, 40.0, 40.0, 4.0, 4.0, 4.0),
        admittance: AdmittanceController | None = None,
        monitor: ContactMonitor | None = None,
        advance_distance: float = 0.01,
        advance_timeout: float = 1.0,
        approach_distance: float | None = 0.03,
    ) -> None:
        self.monitor = ContactMonitor(model) if monitor is None else monitor
        if self.monitor.model is not model:
            msg = "monitor: expected a ContactMonitor built on the same model"
            raise ValueError(msg)
        if desired_wrench and self.monitor.jacobian != "twist":
            msg = "monitor: the desired wrench needs jacobian='twist' (J.T lam a physical wrench)"
            raise ValueError(msg)
        self.model = model
        T = check_rigid_transform(T_object_in_tcp, "T_object_in_tcp")
        self.T_object_in_tcp = T
        self._T_tcp_in_object = invert_pose(T)
        self.alpha = non_negative("alpha", alpha)
        self.alpha_next = non_negative("alpha_next", alpha_next)
        self.desired_wrench = bool(desired_wrench)
        self.approach_distance = (
            None if approach_distance is None else positive("approach_distance", approach_distance)
        )
        self.wrench_limit = _positive_vector("wrench_limit", wrench_limit)
        self.admittance = AdmittanceController() if admittance is None else admittance
        self.follower = TrajectoryFollower(
            model.modes,
            advance_distance=advance_distance,
            advance_timeout=advance_timeout,
            approach_distance=0.03 if approach_distance is None else approach_distance,
        )
        n = len(model.modes)
        directions = [_contact_direction(model.modes, i) for i in range(n)]
        self._magnitudes = np.zeros(2 * n)
        self.kept_contacts = [_kept_contacts(model.modes, m) for m in range(n)]
        self._magnitude_rows = _magnitude_rows(self.kept_contacts, self.alpha, self.alpha_next)
        self._wrench_desired = np.zeros(9)  # F_d (6,), offset direction (3,)
        buffers = self.monitor.sample_buffers
        function = _desired_wrench_function(
            buffers,
            directions,
            T,
            self.wrench_limit,
            self.approach_distance,
            self.admittance.stiffness,
        )
        self._buffer, self._evaluate_wrench = function.buffer()
        for i, array in enumerate((buffers.output, buffers.input, self._magnitudes)):
            self._buffer.set_arg(i, memoryview(array))
        self._buffer.set_res(0, memoryview(self._wrench_desired))
        self._zero_wrench = np.zeros(6)
        self._time = 0.0
        self._last_target = np.eye(4)  # set from the first valid TCP pose

    def reset(self) -> None:
        """Forget the monitor's history, the follower's target and the command."""
        self.monitor.reset()
        self.follower.reset()
        self.admittance.reset(None)
        self._time = 0.0

    def step(
        self, T_tcp_in_base: ArrayLike, wrench_tcp: ArrayLike, dt: float, *, t: float | None = None
    ) -> ControlOutput:
        """One control cycle; never raises on a bad sample.

        Parameters
        ----------
        T_tcp_in_base : (4, 4) measured TCP pose in base [m]
        wrench_tcp : (6,) [N, N m] measured external wrench at the TCP, TCP axes
        dt : float
            Time since the previous step [s] (the admittance integrates at most its
            ``max_dt``; a non-finite or negative one: no motion).
        t : float, optional
            The sample's stamp [s], for the monitor's clock (see
            :class:`~contactlearn.monitor.ContactMonitor`: a step back or a gap restarts its
            history); None: the sum of the ``dt`` so far.

        Returns
        -------
        ControlOutput
            On a bad sample (see :class:`ContactMonitor`) the force terms are dropped for
            that cycle: the command springs toward the current target, within the limits.
        """
        dt_used = _usable_dt(dt)
        if t is None:
            self._time += min(dt_used, _MAX_CLOCK_STEP)
            t = self._time if dt_used else None
        estimate = self.monitor.update_tcp(T_tcp_in_base, wrench_tcp, self.T_object_in_tcp, t=t)
        admittance = self.admittance
        if admittance.pose is None:
            if not estimate.valid:
                return ControlOutput(None, self._zero_wrench.copy(), estimate.mode, estimate)
            admittance.reset(T_tcp_in_base)
            self._last_target = admittance.pose
        T_tcp = np.asarray(T_tcp_in_base, dtype=np.float64) if estimate.valid else admittance.pose
        T_object = T_tcp @ self.T_object_in_tcp
        along = None
        if estimate.valid:
            wrench_d, along = self._desired_wrench(estimate.mode_index)
            wrench = wrench_tcp
        else:
            wrench_d = wrench = self._zero_wrench
        target = self._tcp_target(estimate.mode_index, T_object, dt_used, along)
        pose = admittance.step(target, wrench, dt, wrench_d)
        return ControlOutput(pose, wrench_d, estimate.mode, estimate, target.copy())

    def _tcp_target(self, mode: int, T_object: Array, dt: float, along: Array | None) -> Array:
        """TCP target (4, 4) in base: the follower's object target (for a position-only model
        with the orientation the TCP started with), or the last target."""
        self.follower.along = along
        object_target = self.follower.target(mode, T_object[:3, 3], dt)
        if object_target is None:  # no demonstration for this mode: hold the last target
            return self._last_target
        target = object_target @ self._T_tcp_in_object
        if self.model.pose_kind == "position":  # orientation not demonstrated: the initial one
            R = self._last_target[:3, :3]
            target[:3, :3] = R
            target[:3, 3] = object_target[:3, 3] - R @ self.T_object_in_tcp[:3, 3]
        self._last_target = target
        return target

    def _desired_wrench(self, mode: int) -> tuple[Array, Array | None]:
        """F_d (6,) at the TCP, TCP axes [N, N m], within ``wrench_limit``, for the sample the
        monitor evaluated last; and the unit direction (3,) in base of the object's free-space
        offset ``-K^-1 F_d`` (None without one), for the follower."""
        if not self.desired_wrench:
            return self._zero_wrench.copy(), None
        self._magnitudes[:] = self._magnitude_rows[mode]
        self._evaluate_wrench()
        out = self._wrench_desired
        along = out[6:]
        return out[:6].copy(), (along.copy() if along.any() else None)


# --- helpers ---------------------------------------------------------------------------------


def _handoff(mode: Mode, following: Mode | None, reach: float) -> int:
    """The index of ``mode``'s demonstrated pose where ``following``'s contact was made, its
    constraint approached within ``reach`` [m] (see :attr:`TrajectoryFollower.handoffs`)."""
    last = len(mode.trajectory_poses) - 1
    tolerance = None if following is None else following.fit.get("max")
    if last < 0 or tolerance is None or following.constraint.n_rows == 0:
        return max(last, 0)
    h = np.max(np.abs(following.constraint.residuals(following.params, mode.trajectory_poses)), axis=1)
    away = np.flatnonzero(h > reach)
    approach = int(away[-1]) + 1 if len(away) else 0
    holds = np.flatnonzero(h[approach:] <= float(tolerance))
    return approach + int(holds[0]) if len(holds) else last


def _transition(stiffness: Array, mass: Array, damping: Array, dt: ca.SX) -> list[ca.SX]:
    """Per-axis exact transition matrices ``expm(A dt)`` as expressions of ``dt``: the entries
    [p0, p1, p2, p3] of [[p0, p1], [p2, p3]], each (6,).

    For ``A = [[0, 1], [a, b]]`` (``a = -K/M``, ``b = -D/M``), ``s = b / 2`` and ``disc = s^2 +
    a``: ``expm(A dt) = e^(s dt) ((c - s r) I + r A)`` with ``c = cosh(q dt)``, ``r = sinh(q dt)
    / q`` for ``q = sqrt(disc)`` (overdamped), ``cos`` and ``sin`` of ``sqrt(-disc)``
    (underdamped), ``c = 1``, ``r = dt`` (critical). Exact at every dt, in the step's own
    function: a live stream's dt changes every sample, and ``scipy.linalg.expm`` per sample
    would cost milliseconds.
    """
    entries: list[list[ca.SX]] = [[], [], [], []]
    for k, m, d in zip(stiffness, mass, damping, strict=True):
        a, b = -k / m, -d / m
        s = 0.5 * b
        disc = s * s + a
        if disc > 0.0:
            q = math.sqrt(disc)
            c, r = ca.cosh(q * dt), ca.sinh(q * dt) / q
        elif disc < 0.0:
            w = math.sqrt(-disc)
            c, r = ca.cos(w * dt), ca.sin(w * dt) / w
        else:
            c, r = ca.SX(1.0), dt
        decay = ca.exp(s * dt)
        for slot, value in zip(entries, (c - s * r, r, a * r, c - s * r + b * r), strict=True):
            slot.append(decay * value)
    return [ca.vertcat(*slot) for slot in entries]


def _assign(slot: Array, value: ArrayLike, fallback: ArrayLike) -> None:
    """Copy ``value`` into ``slot``; ``fallback`` when it has another shape or is not finite."""
    try:
        slot[...] = value
        if slot.shape == np.shape(value) and math.isfinite(float(slot.sum())):
            return
    except (TypeError, ValueError):
        pass
    slot[...] = fallback


def _admittance_function(stiffness: Array, mass: Array, damping: Array, velocity_limit: Array) -> ca.Function:
    """``z (51,) -> [pose (16,), velocity (6,)]``: one exact admittance step (see the class).

    z = [pose (16, row-major), target (16), F (6), F_d (6), velocity (6), dt].
    """
    z = ca.SX.sym("z", _ADMITTANCE_INPUTS)
    T, T_d = ca.reshape(z[0:16], 4, 4).T, ca.reshape(z[16:32], 4, 4).T
    force, force_d, velocity, dt = z[32:38], z[38:44], z[44:50], z[50]
    phi = _transition(stiffness, mass, damping, dt)
    R, p = T[:3, :3], T[:3, 3]
    R_e = R.T @ T_d[:3, :3]
    rotation = 0.5 * ca.vertcat(R_e[2, 1] - R_e[1, 2], R_e[0, 2] - R_e[2, 0], R_e[1, 0] - R_e[0, 1])
    error = _clip(ca.vertcat(R.T @ (T_d[:3, 3] - p), rotation), 1e3)
    u = _clip(force - force_d, _INPUT_BOUND)
    y0 = -error - u / ca.DM(stiffness)  # deviation from this step's equilibrium, x = 0 now
    y1 = phi[0] * y0 + phi[1] * velocity
    limit = ca.DM(velocity_limit)
    velocity_next = ca.fmin(ca.fmax(phi[2] * y0 + phi[3] * velocity, -limit), limit)
    delta = ca.fmin(ca.fmax(y1 - y0, -limit * dt), limit * dt)
    T_next = ca.vertcat(ca.horzcat(R @ _exp_rotation(delta[3:]), p + R @ delta[:3]), ca.DM([[0, 0, 0, 1]]))
    out = ca.vertcat(ca.reshape(T_next.T, 16, 1), velocity_next)
    return ca.Function("admittance_step", [z], [out], ["z"], ["out"])


def _exp_rotation(w: ca.SX) -> ca.SX:
    """Rodrigues: the rotation matrix of a rotation vector w (3,) [rad]."""
    angle2 = ca.sumsqr(w)
    angle = ca.sqrt(angle2)
    small = angle < 1e-6
    a = ca.if_else(small, 1.0 - angle2 / 6.0, ca.sin(angle) / angle)
    b = ca.if_else(small, 0.5 - angle2 / 24.0, (1.0 - ca.cos(angle)) / angle2)
    W = ca.vertcat(ca.horzcat(0, -w[2], w[1]), ca.horzcat(w[2], 0, -w[0]), ca.horzcat(-w[1], w[0], 0))
    return ca.SX.eye(3) + a * W + b * (W @ W)


def _clip(x: ca.SX, bound: float) -> ca.SX:
    return ca.fmin(ca.fmax(x, -bound), bound)


def _magnitude_rows(kept: list[list[int]], alpha: float, alpha_next: float) -> list[Array]:
    """Per current mode m (index -1, the model's missing free space, as the last row): the
    magnitudes [N] of the 2n terms [keep_0..keep_n-1, approach_0..approach_n-1]: alpha for
    keeping m and the contacts it keeps, alpha_next for approaching m + 1, 0 elsewhere."""
    n = len(kept)
    rows = []
    for mode in [*range(n), -1]:
        row = np.zeros(2 * n)
        if mode >= 0:
            row[[mode, *kept[mode]]] = alpha
        if mode + 1 < n:
            row[n + mode + 1] = alpha_next
        rows.append(row)
    return rows


def _kept_contacts(modes: tuple[Mode, ...], index: int, tolerance: float = 0.01) -> list[int]:
    """Earlier surface contacts whose constraint still holds (median ``max |h|`` below
    ``tolerance`` [m]) along mode ``index``'s demonstration: contacts the demonstrator kept,
    like the table while the rake is pressed into the border. Never a cable
    (:data:`TENSION_TYPES`): one cable is taut around one pivot at a time."""
    poses = modes[index].trajectory_poses
    if modes[index].constraint.n_rows == 0 or len(poses) == 0:
        return []
    kept = []
    for k in range(index):
        cls = modes[k].constraint
        if cls.n_rows == 0 or modes[k].constraint_type in TENSION_TYPES:
            continue
        gaps = np.abs(cls.residuals(modes[k].params, poses)).max(axis=1)
        if np.median(gaps) < tolerance:
            kept.append(k)
    return kept


def _desired_wrench_function(
    buffers: MonitorBuffers,
    directions: list[Array | None],
    T_object_in_tcp: Array,
    wrench_limit: Array,
    approach_distance: float | None,
    stiffness: Array,
) -> ca.Function:
    """``(monitor output, monitor input (22,), magnitudes (2M,)) -> [F_d (6,), u (3,)]``.

    Each mode's unit term is ``J^T lam`` (normalized rows from the monitor) scaled to unit
    norm. It enters with its keep magnitude, and with its approach magnitude faded by the
    mode's distance ``max |h|``: 1 within ``approach_distance``, 0 beyond twice that (no fade
    for None). The sum, at the object origin in base axes, is rotated into object axes and
    moved to the TCP by the constant wrench adjoint, then clipped. ``u`` is the unit direction
    in base of the object's free-space offset ``-K^-1 F_d`` (its translation plus the lever
    effect of its rotation; zeros when there is none).
    """
    out = ca.SX.sym("monitor_out", buffers.output.size)
    x = ca.SX.sym("monitor_in", 22)
    n = len(directions)
    magnitudes = ca.SX.sym("magnitudes", 2 * n)
    gaps = out[buffers.gaps]
    total = ca.SX.zeros(6, 1)
    for index, (rows, direction) in enumerate(zip(buffers.jacobian_slices, directions, strict=True)):
        if direction is None:
            continue
        J = ca.reshape(out[rows], 6, len(direction))  # columns = normalized rows of J
        wrench = J @ ca.DM(direction)
        norm = ca.norm_2(wrench)
        unit = ca.if_else(norm > 1e-9, wrench / norm, ca.SX.zeros(6, 1))
        fade = 1.0
        if approach_distance is not None:
            fade = ca.fmin(ca.fmax(2.0 - gaps[index] / approach_distance, 0.0), 1.0)
        total += (magnitudes[index] + fade * magnitudes[n + index]) * unit
    R = ca.reshape(x[:16], 4, 4).T[:3, :3]
    local = ca.vertcat(R.T @ total[:3], R.T @ total[3:])
    wrench_tcp = ca.DM(wrench_adjoint(T_object_in_tcp)) @ local
    limit = ca.DM(wrench_limit)
    clipped = ca.fmin(ca.fmax(wrench_tcp, -limit), limit)
    K = ca.DM(stiffness)
    lever = ca.DM(T_object_in_tcp[:3, 3])
    offset_tcp = clipped[:3] / K[:3] + ca.cross(clipped[3:] / K[3:], lever)
    offset = R @ ca.DM(T_object_in_tcp[:3, :3]).T @ offset_tcp  # TCP axes -> base
    norm = ca.norm_2(offset)
    direction = ca.if_else(norm > 1e-12, offset / norm, ca.SX.zeros(3, 1))
    outputs = ca.vertcat(clipped, direction)
    return ca.Function("desired_wrench", [out, x, magnitudes], [outputs])


def _contact_direction(modes: tuple[Mode, ...], index: int) -> Array | None:
    """lam (n_rows,): unit direction of the mode's contact force in its constraint rows.

    A cable (:data:`TENSION_TYPES`) pulls toward its pivot: +1, its slack side being h >= 0.
    A surface pushes the object back to the side it came from: the mean of h over the previous
    mode's demonstrated poses, normalized (+1 rows when there is none).
    """
    cls = modes[index].constraint
    if cls.n_rows == 0:
        return None
    direction = np.ones(cls.n_rows)
    if modes[index].constraint_type not in TENSION_TYPES and index > 0:
        previous = modes[index - 1].trajectory_poses
        mean = cls.residuals(modes[index].params, previous).mean(axis=0) if len(previous) else None
        if mean is not None and np.all(np.isfinite(mean)) and np.linalg.norm(mean) > 1e-9:
            direction = mean
    return direction / np.linalg.norm(direction)


def _usable_dt(dt: float) -> float:
    """``dt`` as a float [s], or 0.0 when it is not a finite positive number."""
    try:
        dt = float(dt)
    except (TypeError, ValueError):
        return 0.0
    return dt if math.isfinite(dt) and dt > 0.0 else 0.0


def _distance(a: Array, b: Array, along: Array | None = None) -> float:
    """|a - b| [m], leaving out the component along the unit vector ``along``."""
    d = a - b
    if along is not None:
        d = d - float(d @ along) * along
    return math.sqrt(float(d @ d))


def _positive_vector(name: str, value: ArrayLike, *, allow_zero: bool = False) -> Array:
    try:
        array = np.array(value, dtype=np.float64).reshape(-1)
    except (TypeError, ValueError):
        array = np.full(0, np.nan)
    low_ok = np.all(array >= 0) if allow_zero else np.all(array > 0)
    if array.shape != (6,) or not np.all(np.isfinite(array)) or not low_ok:
        bound = ">= 0" if allow_zero else "> 0"
        msg = f"{name}: expected 6 finite numbers {bound}, got {value!r}"
        raise ValueError(msg)
    return array


def check_rigid_transform(value: ArrayLike, name: str) -> Array:
    """``value`` as a (4, 4) float64 rigid transform (rotation block with det +1, last row
    [0, 0, 0, 1]); ``ValueError`` naming ``name`` for anything else, complex numbers included
    (whose imaginary part a float conversion would silently drop)."""
    if np.iscomplexobj(value):
        msg = f"{name}: expected real numbers, got complex"
        raise ValueError(msg)
    try:
        return check_pose(value, name=name)
    except TypeError as error:
        msg = f"{name}: expected a (4, 4) rigid transform of numbers ({error})"
        raise ValueError(msg) from None
