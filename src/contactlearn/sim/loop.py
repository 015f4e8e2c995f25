"""The closed-loop run: a controller on the simulated robot at 500 Hz, disturbed as planned, logged.

:class:`EpisodeStepper` is the scene's side of an episode, one control step at a time: it
resets the scene, starts and ends perturbations, lets the cable hook, logs what the monitor
believed against the truth and says when the episode is over. Whatever computes the pose target
from the observation (the in-process controller of :func:`run_episode`, or a node across a
transport) drives it::

    stepper = EpisodeStepper(env, T_model_in_tcp, n_modes=3, plans=plans)
    obs = stepper.start()
    while obs is not None:
        target, estimate, finished = ...  # from obs.T_tcp_in_base, obs.wrench_tcp
        obs = stepper.step(target, estimate, finished=finished)
    log = stepper.log(path=path, end_target=end_target)
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..geometry import wrench_tcp_to_object
from .ground_truth import TAUT_TOLERANCE
from .perturbations import Perturbation, PerturbationPlan, Schedule
from .robot import CableEnv, Observation, SimEnv

#: The cable drops onto pivot 1 when the route over it is at most this much longer [m] (the
#: plug within about 12 mm of the line through the pivots).
HOOK_SLACK = 0.001


@dataclass(frozen=True)
class EpisodeLog:
    """What happened at every control step of an episode.

    Attributes
    ----------
    t : (N,) [s]
    mode : (N,) int
        The monitor's mode (index into the task model's modes).
    true_mode : (N,) int
        The scene's active constraint as a mode index (ground truth).
    poses : (N, 4, 4) object in base [m]
    wrench : (N, 6) [N, N m] measured at the object origin, base axes
    residuals : (N, M) [N] the monitor's residual per model mode (NaN for free space)
    perturbations : tuple of Perturbation
    path : (P, 3) base [m]
        The demonstrated object positions the robot should follow.
    end_target : (3,) base [m]
        The demonstration's final object position.
    """

    t: NDArray[np.float64]
    mode: NDArray[np.int64]
    true_mode: NDArray[np.int64]
    poses: NDArray[np.float64]
    wrench: NDArray[np.float64]
    residuals: NDArray[np.float64]
    perturbations: tuple[Perturbation, ...]
    path: NDArray[np.float64]
    end_target: NDArray[np.float64]

    @property
    def dt(self) -> float:
        return float(np.median(np.diff(self.t)))

    @property
    def positions(self) -> NDArray[np.float64]:
        """(N, 3) base [m] object origin."""
        return self.poses[:, :3, 3]


class EpisodeStepper:
    """The scene's side of a closed-loop episode, one control step at a time.

    Parameters
    ----------
    env : the scene with its robot (reset by :meth:`start`)
    T_model_in_tcp : (4, 4) the task model's object frame in the TCP frame
    n_modes : number of task modes; the last is the goal
    plans : perturbations, applied in order
    max_time : [s] the episode stops here at the latest
    settle : [s] the episode stops once, after the last perturbation, the robot has been in
        the final mode with the demonstration's last pose as its target for this long
    """

    def __init__(
        self,
        env: SimEnv,
        T_model_in_tcp: NDArray[np.float64],
        *,
        n_modes: int,
        plans: Sequence[PerturbationPlan] = (),
        max_time: float = 60.0,
        settle: float = 1.5,
    ) -> None:
        self.env, self.T_model_in_tcp = env, T_model_in_tcp
        self.n_modes, self.max_time, self.settle = n_modes, max_time, settle
        self.dt = env.model.opt.timestep
        self.schedule = Schedule(env, list(plans), self.dt)
        self.hook = _Hook(env) if isinstance(env, CableEnv) else None
        self.rows: list[tuple] = []
        self.obs: Observation | None = None
        self._finished_since = np.inf

    def start(self) -> Observation | None:
        """Reset the scene; the first observation (None if ``max_time`` leaves no step)."""
        self.obs = self.env.reset()
        return self._begin_step()

    def step(self, pose_target: ArrayLike, estimate: Any, *, finished: bool) -> Observation | None:
        """Log the current step, then move the robot toward ``pose_target``.

        Parameters
        ----------
        pose_target : (4, 4) TCP target in base [m]
        estimate : the monitor's belief at this step: ``mode_index`` and ``residuals`` (a dict
            of one value [N] per model mode)
        finished : the controller has the demonstration's last pose as its target

        Returns
        -------
        The next observation, or None when the episode is over.
        """
        row = _log_row(self.obs, estimate)
        self.rows.append(row)
        if self.hook is not None and not self.schedule.holds_unhooked:
            self.hook.update()
        done = self.schedule.done and finished and row[2] == self.n_modes - 1
        self._finished_since = min(self._finished_since, self.obs.t) if done else np.inf
        if self.obs.t - self._finished_since >= self.settle:
            return None
        self.obs = self.env.step(pose_target)
        return self._begin_step()

    def log(self, *, path: ArrayLike, end_target: ArrayLike) -> EpisodeLog:
        """The episode so far, against the demonstrated ``path`` (P, 3) and ``end_target`` (3,),
        base [m]."""
        return _as_log(self.rows, self.schedule.events, self.T_model_in_tcp, path, end_target)

    def _begin_step(self) -> Observation | None:
        if self.obs.t >= self.max_time:
            return None
        self.schedule.advance(self.obs)
        return self.obs


def run_episode(
    env: SimEnv,
    controller: Any,
    T_model_in_tcp: NDArray[np.float64],
    *,
    path: NDArray[np.float64],
    end_target: NDArray[np.float64],
    n_modes: int,
    plans: Sequence[PerturbationPlan] = (),
    max_time: float = 60.0,
    settle: float = 1.5,
    on_step: Callable[[int], None] | None = None,
) -> EpisodeLog:
    """Run ``controller`` on ``env`` from its home pose, disturbed by ``plans``, and log it.

    Parameters
    ----------
    env : the scene with its robot (reset here)
    controller : a ``ConstraintAwareController`` of the task model: ``step(T_tcp_in_base,
        wrench_tcp, dt)`` returns the pose target and the monitor's estimate
    T_model_in_tcp : (4, 4) the task model's object frame in the TCP frame
    path : (P, 3) base [m] demonstrated object positions (model frame)
    end_target : (3,) base [m] the demonstration's final object position (model frame)
    n_modes, plans, max_time, settle : as :class:`EpisodeStepper`
    on_step : called with the number of control steps done since the last call (progress)
    """
    stepper = EpisodeStepper(env, T_model_in_tcp, n_modes=n_modes, plans=plans, max_time=max_time,
                             settle=settle)  # fmt: skip
    obs = stepper.start()
    while obs is not None:
        out = controller.step(obs.T_tcp_in_base, obs.wrench_tcp, stepper.dt)
        obs = stepper.step(out.pose_target, out.estimate, finished=controller.follower.finished)
        if on_step is not None and len(stepper.rows) % 500 == 0:
            on_step(500)
    if on_step is not None:
        on_step(len(stepper.rows) % 500)
    return stepper.log(path=path, end_target=end_target)


class _Hook:
    """The cable drops onto pivot 1 once its straight run from pivot 0 passes over it.

    Over it: the route over pivot 1 is at most :data:`HOOK_SLACK` longer than the straight
    one (the route lengths are equal when the plug, pivot 1 and pivot 0 are in line), so that
    hooking never yanks the taut cable by more than that.
    """

    def __init__(self, env: CableEnv) -> None:
        mj = env.mujoco
        self.env = env
        self.routes = [mj.mj_name2id(env.model, mj.mjtObj.mjOBJ_TENDON, n) for n in ("cable0", "cable1")]

    def update(self) -> None:
        straight, over_pivot1 = self.env.data.ten_length[self.routes]
        fits = over_pivot1 - self.env.cable_limit < TAUT_TOLERANCE  # what set_hooked accepts
        if not self.env.hooked and fits and over_pivot1 - straight < HOOK_SLACK:
            self.env.set_hooked(True)


def _log_row(obs: Observation, estimate: Any) -> tuple:
    """What a step logs as measured: the TCP's pose and wrench (moved to the object at the end,
    all at once)."""
    residuals = list(estimate.residuals.values())
    return (obs.t, estimate.mode_index, obs.truth.mode_index, obs.T_tcp_in_base, obs.wrench_tcp, residuals)


def _as_log(
    rows: list[tuple],
    events: list[Perturbation],
    T_model_in_tcp: NDArray[np.float64],
    path: ArrayLike,
    end_target: ArrayLike,
) -> EpisodeLog:
    t, mode, true_mode, T_tcp, wrench_tcp, residuals = zip(*rows, strict=True)
    T_tcp, wrench_tcp = np.asarray(T_tcp), np.asarray(wrench_tcp)
    return EpisodeLog(
        t=np.asarray(t),
        mode=np.asarray(mode),
        true_mode=np.asarray(true_mode),
        poses=T_tcp @ T_model_in_tcp,
        wrench=wrench_tcp_to_object(wrench_tcp, T_tcp, T_model_in_tcp),
        residuals=np.asarray(residuals),
        perturbations=tuple(events),
        path=np.asarray(path),
        end_target=np.asarray(end_target),
    )
