"""Simulated robot in a MuJoCo scene: pose-target stepping, wrist F/T sensor, ground truth.

Two ways to move the held object, one per step:

- :meth:`SimEnv.step` — the robot: the TCP target (e.g. an admittance controller's output) moves
  a mocap body to which the flange is welded (stiff, 10 ms time constant);
- :meth:`SimEnv.step_hand` — a human hand for demonstrations: the weld is released and a soft
  spring-damper pulls the object origin toward a target pose, carrying the object's weight.

The wrench reported is what a wrist F/T sensor between flange and object reads after gravity
compensation: the wrench the environment (cable, table, border, perturbation) exerts on the
object, at the TCP origin in TCP axes, [N, N m]. Exactly, it is that wrench minus the object's
inertial wrench (m a, below 0.1 N in these slow tasks), plus the sensor's bias and noise.
``geometry.wrench_tcp_to_object(wrench_tcp, T_tcp_in_base, env.T_object_in_tcp)`` moves it to
the object origin in base axes, the input of ``ContactMonitor.update``.
"""

from __future__ import annotations

import os
from abc import ABC, abstractmethod
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from ..errors import ContactLearnError
from ..geometry import check_pose, invert_pose
from .ground_truth import (
    CABLE_MODES,
    CONTACT_TOLERANCE,
    RAKE_MODES,
    TAUT_TOLERANCE,
    CableTruth,
    RakeTruth,
    cable_constraints,
    cable_truth,
    rake_constraints,
    rake_truth,
)
from .scenes import (
    ROBOT_TIME_CONSTANT,
    TIMESTEP,
    CableSceneParams,
    RakeSceneParams,
    cable_home_tcp,
    rake_home_tcp,
)

#: Default F/T sensor noise: standard deviation of force [N] and torque [N m] per axis.
FT_NOISE_STD = (0.2, 0.2, 0.2, 0.005, 0.005, 0.005)


def import_mujoco():
    """The ``mujoco`` module, or a clear error when the ``[sim]`` extra is not installed.

    Without a display, offscreen rendering goes through EGL (``MUJOCO_GL=egl``) unless
    ``MUJOCO_GL`` says otherwise.
    """
    if "DISPLAY" not in os.environ and "WAYLAND_DISPLAY" not in os.environ:
        os.environ.setdefault("MUJOCO_GL", "egl")
    try:
        import mujoco
    except ImportError as error:
        msg = "simulation: the 'mujoco' package is missing; install contactlearn[sim]"
        raise ContactLearnError(msg) from error
    return mujoco


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Cross product of two (3,) vectors (``np.cross`` costs 10 us a call here)."""
    return np.array([a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]])


def _finite_pose(T: ArrayLike, name: str) -> np.ndarray:
    """(4, 4) float pose, cheaply checked (shape and finiteness) for use at every step."""
    T = np.asarray(T, dtype=float)
    if T.shape != (4, 4) or not np.isfinite(T).all():
        msg = f"simulation: {name} expected a finite pose with shape (4, 4), got {T.shape}"
        raise ContactLearnError(msg)
    return T


@dataclass(frozen=True)
class Observation:
    """What one step shows.

    Attributes
    ----------
    t : [s] simulation time
    T_tcp_in_base : (4, 4) TCP (flange) pose in base [m]
    wrench_tcp : (6,) [N, N m] F/T reading at the TCP origin, TCP axes, gravity-compensated
    T_object_in_base : (4, 4) true pose of the held object in base [m]
    truth : :class:`CableTruth` or :class:`RakeTruth`, the active constraint
    """

    t: float
    T_tcp_in_base: np.ndarray
    wrench_tcp: np.ndarray
    T_object_in_base: np.ndarray
    truth: CableTruth | RakeTruth


@dataclass(frozen=True)
class HandGains:
    """A soft human hand: spring-damper from the object origin to the hand's target pose.

    stiffness [N/m], damping [N s/m], rot_stiffness [N m/rad], rot_damping [N m s/rad].
    """

    stiffness: float = 200.0
    damping: float = 12.0
    rot_stiffness: float = 1.0
    rot_damping: float = 0.15


class SimEnv(ABC):
    """A scene with the robot holding its object; subclasses add the task's ground truth.

    Parameters
    ----------
    params : scene parameters (:class:`CableSceneParams` or :class:`RakeSceneParams`)
    seed : seeds the F/T noise
    ft_noise_std : float or (6,) [N, N m] standard deviation of the F/T noise per axis
    ft_bias : (6,) [N, N m] constant F/T offset
    robot_time_constant : [s] of the weld that makes the flange follow its target (>= 4 ms);
        its stiffness goes as 1 / time constant^2 (10 ms: the flange yields 0.16 mm to 10 N)
    """

    modes: tuple[str, ...] = ()

    def __init__(
        self,
        params: CableSceneParams | RakeSceneParams,
        *,
        seed: int = 0,
        ft_noise_std: float | ArrayLike = FT_NOISE_STD,
        ft_bias: ArrayLike = (0.0,) * 6,
        robot_time_constant: float = ROBOT_TIME_CONSTANT,
    ) -> None:
        if not robot_time_constant >= 2 * TIMESTEP:
            msg = f"simulation: robot_time_constant {robot_time_constant} s; expected >= {2 * TIMESTEP} s"
            raise ContactLearnError(msg)
        self.mujoco = import_mujoco()
        self.params = params
        self.ft_noise_std = np.broadcast_to(np.asarray(ft_noise_std, dtype=float), (6,)).copy()
        self.ft_bias = np.asarray(ft_bias, dtype=float).reshape(6)
        self.seed = seed
        self.model = self.mujoco.MjModel.from_xml_string(params.to_xml())
        self.data = self.mujoco.MjData(self.model)
        self.T_object_in_tcp = params.T_object_in_tcp
        self.keypoints_in_object = params.keypoints_in_object
        #: (6,) [N, N m] perturbation wrench on the object origin, base axes; set it freely.
        self.external_wrench = np.zeros(6)
        self._ids()
        self.model.eq_solref[self._weld, 0] = robot_time_constant
        self.reset()

    def _ids(self) -> None:
        mj, m = self.mujoco, self.model
        self._tcp = mj.mj_name2id(m, mj.mjtObj.mjOBJ_BODY, "tcp")
        self._object = mj.mj_name2id(m, mj.mjtObj.mjOBJ_BODY, "object")
        self._object_site = mj.mj_name2id(m, mj.mjtObj.mjOBJ_SITE, "object")
        self._weld = mj.mj_name2id(m, mj.mjtObj.mjOBJ_EQUALITY, "robot")
        self._gravity_force = -m.opt.gravity * m.body_mass[[self._tcp, self._object]][:, None]

    # --- public API --------------------------------------------------------------------------

    @property
    @abstractmethod
    def T_tcp_home(self) -> np.ndarray:
        """(4, 4) TCP in base of the scene's start pose (object in free space)."""

    @property
    def t(self) -> float:
        return float(self.data.time)

    def reset(self, *, T_tcp_in_base: ArrayLike | None = None) -> Observation:
        """Restart at rest at ``T_tcp_in_base`` ((4, 4), default :attr:`T_tcp_home`), t = 0.

        Clears the perturbation wrench and the noise generator (seeded again by ``seed``).
        """
        T = self.T_tcp_home if T_tcp_in_base is None else check_pose(T_tcp_in_base)
        self.mujoco.mj_resetData(self.model, self.data)
        self.data.qpos[:3] = T[:3, 3]
        self.mujoco.mju_mat2Quat(self.data.qpos[3:7], T[:3, :3].ravel())
        self._set_target(T)
        self.external_wrench = np.zeros(6)
        self._rng = np.random.default_rng(self.seed)
        self.mujoco.mj_forward(self.model, self.data)
        self._reset_task()
        self.mujoco.mj_forward(self.model, self.data)
        return self.observe()

    def step(self, T_tcp_target: ArrayLike) -> Observation:
        """Advance one control step (2 ms) with the robot driving the TCP to ``T_tcp_target``.

        Parameters
        ----------
        T_tcp_target : (4, 4) TCP target pose in base [m]
        """
        self._set_target(_finite_pose(T_tcp_target, "T_tcp_target"))
        self.data.eq_active[self._weld] = 1
        self.data.xfrc_applied[:] = 0.0
        self._apply_external()
        return self._advance()

    def step_hand(self, T_object_target: ArrayLike, gains: HandGains) -> Observation:
        """Advance one step (2 ms) with a soft hand pulling the object, the robot released.

        Parameters
        ----------
        T_object_target : (4, 4) the hand's target for the object pose in base [m]
        gains : the hand's spring-damper
        """
        T_target = _finite_pose(T_object_target, "T_object_target")
        self.data.eq_active[self._weld] = 0
        xfrc = self.data.xfrc_applied
        xfrc[:] = 0.0
        xfrc[[self._tcp, self._object], :3] = self._gravity_force
        xfrc[self._object] += self._hand_wrench_at_com(T_target, gains)
        self._apply_external()
        return self._advance()

    def observe(self) -> Observation:
        """The current :class:`Observation` (draws new sensor noise)."""
        return self._observation(self.t)

    def _observation(self, t: float) -> Observation:
        return Observation(
            t=t,
            T_tcp_in_base=self._body_pose(self._tcp),
            wrench_tcp=self._wrench_tcp(),
            T_object_in_base=self._body_pose(self._object),
            truth=self._truth(),
        )

    @abstractmethod
    def true_constraints(self) -> list[dict]:
        """True constraint per mode (see :mod:`.ground_truth`), in mode-index order."""

    def tcp_pose_for_object(self, T_object_in_base: ArrayLike) -> np.ndarray:
        """(4, 4) TCP pose in base that puts the object at ``T_object_in_base`` ((4, 4))."""
        return np.asarray(T_object_in_base, dtype=float) @ invert_pose(self.T_object_in_tcp)

    # --- internals ---------------------------------------------------------------------------

    def _advance(self) -> Observation:
        """One physics step; observed is the state it started from, with the forces the new
        target and hand caused in it.

        ``mj_step`` leaves positions, contacts and sensors at the step's start, consistent with
        each other and with the accelerations it integrated. (A fresh ``mj_forward`` at the
        step's end would read the weld as braking the flange, since a mocap body has no
        velocity: a wrench bias of m a, 0.3 N at 5 cm/s for the rake.)
        """
        self.mujoco.mj_step(self.model, self.data)
        return self._observation(self.t - self.model.opt.timestep)

    def _reset_task(self) -> None:  # noqa: B027 (optional hook, empty by default)
        """Hook for task state (hooked cable, ...) at reset, after positions are computed."""

    @abstractmethod
    def _truth(self) -> CableTruth | RakeTruth:
        """The active constraint now."""

    def _set_target(self, T: np.ndarray) -> None:
        self.data.mocap_pos[0] = T[:3, 3]
        self.mujoco.mju_mat2Quat(self.data.mocap_quat[0], T[:3, :3].ravel())

    def _body_pose(self, body: int) -> np.ndarray:
        T = np.eye(4)
        T[:3, :3] = self.data.xmat[body].reshape(3, 3)
        T[:3, 3] = self.data.xpos[body]
        return T

    def _apply_external(self) -> None:
        """Add the perturbation wrench (given at the object origin) at the object's COM."""
        if not self.external_wrench.any():
            return
        force, torque = self.external_wrench[:3], self.external_wrench[3:]
        lever = self.data.xpos[self._object] - self.data.xipos[self._object]
        self.data.xfrc_applied[self._object, :3] += force
        self.data.xfrc_applied[self._object, 3:] += torque + _cross(lever, force)

    def _hand_wrench_at_com(self, T_target: np.ndarray, gains: HandGains) -> np.ndarray:
        """(6,) spring-damper wrench of the hand, moved from the object origin to its COM."""
        mj, d = self.mujoco, self.data
        velocity = np.zeros(6)  # (angular, linear) at the object origin, world axes
        mj.mj_objectVelocity(self.model, d, mj.mjtObj.mjOBJ_SITE, self._object_site, velocity, 0)
        R = d.xmat[self._object].reshape(3, 3)
        q_now, q_target, err_local = np.zeros(4), np.zeros(4), np.zeros(3)
        mj.mju_mat2Quat(q_now, R.ravel())
        mj.mju_mat2Quat(q_target, T_target[:3, :3].ravel())
        mj.mju_subQuat(err_local, q_target, q_now)
        force = gains.stiffness * (T_target[:3, 3] - d.xpos[self._object])
        force -= gains.damping * velocity[3:]
        torque = gains.rot_stiffness * (R @ err_local) - gains.rot_damping * velocity[:3]
        lever = d.xpos[self._object] - d.xipos[self._object]
        return np.concatenate([force, torque + _cross(lever, force)])

    def _wrench_tcp(self) -> np.ndarray:
        """(6,) [N, N m] environment wrench on the object at the TCP, TCP axes, with noise."""
        d = self.data
        flange_on_object = d.sensordata[:6]  # at the ft site (TCP origin, TCP axes)
        R = d.xmat[self._tcp].reshape(3, 3)
        weight = self.model.body_mass[self._object] * self.model.opt.gravity
        lever = d.xipos[self._object] - d.xpos[self._tcp]
        weight_wrench = np.concatenate([R.T @ weight, R.T @ _cross(lever, weight)])
        noise = self._rng.normal(0.0, 1.0, 6) * self.ft_noise_std
        return -flange_on_object - weight_wrench + self.ft_bias + noise


class CableEnv(SimEnv):
    """The cable scene (:class:`CableSceneParams`): the robot holds the plug.

    Starts unhooked. :meth:`set_hooked` puts the cable over pivot 1 (or takes it off, the
    paper's perturbation); :meth:`slip_cable` lets extra cable through the clamp.
    """

    modes = CABLE_MODES
    params: CableSceneParams

    def _ids(self) -> None:
        super()._ids()
        mj = self.mujoco
        self._cables = [
            mj.mj_name2id(self.model, mj.mjtObj.mjOBJ_TENDON, name) for name in ("cable0", "cable1")
        ]

    @property
    def T_tcp_home(self) -> np.ndarray:
        return cable_home_tcp(self.params)

    @property
    def hooked(self) -> bool:
        return self._hooked

    @property
    def slip(self) -> float:
        """[m] cable let through the clamp since reset."""
        return self._slip

    @property
    def route_lengths(self) -> np.ndarray:
        """(2,) [m] current length of the route past pivot 0 and of the route over pivot 1.

        They are equal when plug, pivot 1 and pivot 0 are in line: the cable's straight run
        then lies over the hook, where hooking it changes nothing.
        """
        return self.data.ten_length[self._cables].copy()

    @property
    def cable_limit(self) -> float:
        """[m] current cable length (the tendons' maximum)."""
        return self.params.cable_length + self._slip

    def set_hooked(self, hooked: bool) -> None:
        """Route the cable over pivot 1 (``True``) or take it off (``False``).

        Hooking needs slack: the plug within ``radius1`` of pivot 1 (a taut cable lying over
        the hook also counts), else :class:`ContactLearnError`.
        """
        action = "hook onto pivot 1" if hooked else "take the cable off pivot 1"
        self._check_route_fits(1 if hooked else 0, self.cable_limit, action)
        self._route(hooked=bool(hooked))

    def _route(self, *, hooked: bool) -> None:
        """Make the route over pivot 1 (or the one past it) the limited one."""
        self._hooked = hooked
        cable0, cable1 = self._cables
        self.model.tendon_limited[cable0] = not self._hooked
        self.model.tendon_limited[cable1] = self._hooked
        self.model.tendon_rgba[cable0, 3] = 0.0 if self._hooked else 1.0
        self.model.tendon_rgba[cable1, 3] = 1.0 if self._hooked else 0.0

    def slip_cable(self, extra_length: float) -> None:
        """Lengthen the cable by ``extra_length`` [m]; a negative value shortens it back, as far
        as the plug's position allows: pulling a taut cable in by more than 1 mm at once raises
        :class:`ContactLearnError` (shorten it in small steps to reel the plug in)."""
        limit = self.cable_limit + float(extra_length)
        self._check_route_fits(1 if self._hooked else 0, limit, "shorten the cable")
        self._slip += float(extra_length)
        self.model.tendon_range[self._cables, 1] = limit

    def _check_route_fits(self, route: int, limit: float, action: str) -> None:
        excess = self.data.ten_length[self._cables[route]] - limit
        if excess > TAUT_TOLERANCE:
            msg = (
                f"cable: cannot {action}: the plug is {excess * 1e3:.0f} mm too far for a cable "
                f"of {limit:.3f} m on that route; move it closer first"
            )
            raise ContactLearnError(msg)

    def true_constraints(self) -> list[dict]:
        return cable_constraints(self.params, slip=self._slip)

    def _reset_task(self) -> None:
        self._slip = 0.0
        self.model.tendon_range[self._cables, 1] = self.cable_limit
        self._check_route_fits(0, self.cable_limit, "start at this pose")
        self._route(hooked=False)

    def _truth(self) -> CableTruth:
        return cable_truth(self.route_lengths, self.cable_limit, hooked=self._hooked)


class RakeEnv(SimEnv):
    """The rake scene (:class:`RakeSceneParams`): the robot holds the rake by its handle."""

    modes = RAKE_MODES
    params: RakeSceneParams

    def _ids(self) -> None:
        super()._ids()
        mj = self.mujoco
        names = ("edge", "table", "border")
        self._edge, self._table, self._border = (
            mj.mj_name2id(self.model, mj.mjtObj.mjOBJ_GEOM, name) for name in names
        )

    @property
    def T_tcp_home(self) -> np.ndarray:
        return rake_home_tcp(self.params)

    def true_constraints(self) -> list[dict]:
        return rake_constraints(self.params)

    def edge_contacts(self) -> tuple[bool, bool]:
        """Whether the head edge is within ``CONTACT_TOLERANCE`` of the table, the border.

        From MuJoCo's signed geom distance rather than its contact list: pressed with a few
        newtons, the edge micro-bounces by hundredths of a millimetre in and out of penetration.
        """
        distance = self.mujoco.mj_geomDistance
        m, d, edge, reach = self.model, self.data, self._edge, 10 * CONTACT_TOLERANCE
        table = distance(m, d, edge, self._table, reach, None) < CONTACT_TOLERANCE
        border = distance(m, d, edge, self._border, reach, None) < CONTACT_TOLERANCE
        return bool(table), bool(border)

    def _truth(self) -> RakeTruth:
        table, border = self.edge_contacts()
        return rake_truth(table_contact=table, border_contact=border)


def make_env(
    task: str,
    params: CableSceneParams | RakeSceneParams | None = None,
    *,
    seed: int = 0,
    **kwargs,
) -> SimEnv:
    """The environment of ``task`` ('cable' or 'rake') on ``params`` (default scene if None).

    ``kwargs`` go to :class:`SimEnv` (``ft_noise_std``, ``ft_bias``).
    """
    envs = {"cable": (CableEnv, CableSceneParams), "rake": (RakeEnv, RakeSceneParams)}
    if task not in envs:
        msg = f"simulation: task {task!r}; expected one of {sorted(envs)}"
        raise ContactLearnError(msg)
    env_class, params_class = envs[task]
    return env_class(params_class() if params is None else params, seed=seed, **kwargs)
