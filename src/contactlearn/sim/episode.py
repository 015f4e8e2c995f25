"""Closed-loop episodes in simulation: demonstrate, fit, control, perturb, and measure.

An episode runs the :class:`~contactlearn.control.ConstraintAwareController` on the simulated
robot at 500 Hz and logs, per control step, what the monitor believed (its mode) and what was
true (the scene's active constraint). :func:`episode_metrics` turns a log into the numbers of
``contactlearn demo``: detection accuracy, transition latency, task success, the recovery
time after each perturbation and the largest contact force.

Modes are compared by index in time order: ground-truth mode ``i`` of the scene is the task
model's mode ``i`` (0 = free space, then the contacts in the order they are made).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np
from numpy.typing import NDArray

from ..geometry import wrench_tcp_to_object
from ..model import TaskModel
from .ground_truth import TAUT_TOLERANCE, geometry_errors
from .robot import CableEnv, Observation, SimEnv

PerturbationKind = Literal["unhook", "push", "slip", "lift"]

#: A recovery counts once the robot has been back in its mode, seen so by the monitor and on
#: the demonstrated path, for this long [s].
RECOVERY_HOLD = 0.1
#: Distance [m] to the demonstrated path within which the robot counts as back on it.
PATH_TOLERANCE = 0.02
#: The final mode must be held this long at the end of an episode [s].
FINAL_HOLD = 1.0


@dataclass(frozen=True)
class Perturbation:
    """A disturbance of the scene during an episode.

    Attributes
    ----------
    kind : "unhook", "push", "slip" or "lift"
        ``unhook``: the cable is lifted off pivot 1 (runs around pivot 0 only) for the duration.
        ``push``: an external force on the object displaces the compliant robot by about
        ``size`` [m] horizontally, off its path, for the duration. ``slip``: the cable slips
        through its clamp, ``size`` [m] longer from then on. ``lift``: the rake is lifted by
        about ``size`` [m] off the table for the duration.
    start : [s] from the episode start
    duration : [s]
    size : [m]
    """

    kind: PerturbationKind
    start: float
    duration: float
    size: float = 0.0

    @property
    def end(self) -> float:
        return self.start + self.duration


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


@dataclass(frozen=True)
class PerturbationPlan:
    """When and how to disturb an episode.

    ``kind`` (see :class:`Perturbation`) starts once the true mode has been ``mode`` for
    ``delay`` [s] without a break, counted from the end of the previous perturbation, and the
    object is at least ``travel`` [m] from where it was when that stretch began; it lasts
    ``duration`` [s]; ``size`` [m] as in :class:`Perturbation`.
    """

    kind: PerturbationKind
    mode: int
    delay: float
    duration: float
    size: float = 0.0
    travel: float = 0.0


#: The paper's disturbances of the cable task: pushed 20 cm off the path while taut around
#: pivot 0, unhooked from pivot 1 for a second while working around it, the cable slipping
#: 1.5 cm through its clamp. The unhooking waits until the plug is 5 cm from where the cable
#: hooked: there pivot 0, pivot 1 and the plug are in line, and the two taut modes load the
#: plug alike (the paper's ambiguous case), so no monitor can tell them apart.
CABLE_PERTURBATIONS = (
    PerturbationPlan("push", mode=1, delay=2.0, duration=2.0, size=0.20),
    PerturbationPlan("unhook", mode=2, delay=1.0, duration=1.0, travel=0.05),
    PerturbationPlan("slip", mode=2, delay=1.0, duration=0.3, size=0.015),
)
#: The rake task: pushed 20 cm sideways along the table, then (once back) lifted 5 cm off it.
RAKE_PERTURBATIONS = (
    PerturbationPlan("push", mode=1, delay=2.0, duration=2.0, size=0.20),
    PerturbationPlan("lift", mode=1, delay=4.0, duration=1.0, size=0.05),
)
#: Stiffness [N/m] the pushes work against (the paper's admittance stiffness in x, y and z):
#: a push of ``size`` pulls with ``size`` times it.
PUSH_STIFFNESS = (250.0, 250.0, 550.0)
#: Pushes rise and fall over this time [s] (a hand, not a hammer).
PUSH_RAMP = 0.15
#: The cable drops onto pivot 1 when the route over it is at most this much longer [m] (the
#: plug within about 12 mm of the line through the pivots).
HOOK_SLACK = 0.001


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
    n_modes : number of task modes; the last is the goal
    plans : perturbations, applied in order
    max_time : [s] the episode stops here at the latest
    settle : [s] the episode stops once, after the last perturbation, the robot has been in
        the final mode with the demonstration's last pose as its target for this long
    on_step : called with the number of control steps done since the last call (progress)
    """
    obs = env.reset()
    dt = env.model.opt.timestep
    schedule = _Schedule(env, list(plans), dt)
    hook = _Hook(env) if isinstance(env, CableEnv) else None
    rows: list[tuple] = []
    finished_since = np.inf
    while obs.t < max_time:
        schedule.advance(obs)
        out = controller.step(obs.T_tcp_in_base, obs.wrench_tcp, dt)
        row = _log_row(obs, out.estimate, T_model_in_tcp)
        rows.append(row)
        if hook is not None and not schedule.holds_unhooked:
            hook.update()
        if on_step is not None and len(rows) % 500 == 0:
            on_step(500)
        finished = schedule.done and controller.follower.finished and row[2] == n_modes - 1
        finished_since = min(finished_since, obs.t) if finished else np.inf
        if obs.t - finished_since >= settle:
            break
        obs = env.step(out.pose_target)
    if on_step is not None:
        on_step(len(rows) % 500)
    return _as_log(rows, schedule.events, path, end_target)


class _Schedule:
    """Starts and ends the planned perturbations as the episode goes."""

    def __init__(self, env: SimEnv, plans: list[PerturbationPlan], dt: float) -> None:
        self.env, self.plans, self.dt = env, plans, dt
        self.events: list[Perturbation] = []
        self._active: PerturbationPlan | None = None
        self._since: float | None = None  # when the awaited mode began
        self._origin = np.zeros(3)  # where the object was then
        self._push = np.zeros(3)

    @property
    def done(self) -> bool:
        return not self.plans and self._active is None

    @property
    def holds_unhooked(self) -> bool:
        return self._active is not None and self._active.kind == "unhook"

    def advance(self, obs: Observation) -> None:
        if self._active is not None:
            self._continue(obs)
        elif self.plans:
            self._await(obs)

    def _await(self, obs: Observation) -> None:
        plan = self.plans[0]
        position = obs.T_object_in_base[:3, 3]
        if obs.truth.mode_index != plan.mode:
            self._since = None
            return
        if self._since is None:
            self._since, self._origin = obs.t, position.copy()
        moved = np.linalg.norm(position - self._origin) >= plan.travel
        if obs.t - self._since >= plan.delay and moved:
            self.plans.pop(0)
            self._active, self._since = plan, None
            self.events.append(Perturbation(plan.kind, obs.t, plan.duration, plan.size))
            self._start(plan, obs)

    def _start(self, plan: PerturbationPlan, obs: Observation) -> None:
        if plan.kind == "unhook":
            self.env.set_hooked(False)
        elif plan.kind in ("push", "lift"):
            self._push = _push_force(self.env, obs, plan)

    def _continue(self, obs: Observation) -> None:
        plan, event = self._active, self.events[-1]
        elapsed = obs.t - event.start
        if plan.kind == "slip":
            self.env.slip_cable(plan.size * self.dt / plan.duration)
        elif plan.kind in ("push", "lift"):
            self.env.external_wrench[:3] = self._push * _ramp(elapsed, plan.duration)
        if elapsed >= plan.duration - 0.5 * self.dt:
            self.env.external_wrench[:] = 0.0
            self._active = None


def _ramp(elapsed: float, duration: float) -> float:
    """Push profile 0 -> 1 -> 0 over ``duration`` [s], rising and falling in :data:`PUSH_RAMP`."""
    rise = min(elapsed, duration - elapsed) / PUSH_RAMP
    return float(np.clip(rise, 0.0, 1.0))


def _push_force(env: SimEnv, obs: Observation, plan: PerturbationPlan) -> NDArray[np.float64]:
    """(3,) base [N]: ``lift`` straight up, ``push`` horizontally across the task's motion.

    Across the motion: for the cable, tangent to the sphere about the pivot it is taut around
    (pivot 0 when slack); for the rake, along its head edge (sideways on the table).
    """
    if plan.kind == "lift":
        direction = np.array([0.0, 0.0, 1.0])
    elif isinstance(env, CableEnv):
        truth = env.true_constraints()
        centre = truth[max(obs.truth.mode_index, 1)]["params"]["center"]
        radial = obs.T_object_in_base[:3, 3] - centre
        direction = np.cross([0.0, 0.0, 1.0], radial)
    else:
        direction = obs.T_object_in_base[:3, 0] * [1.0, 1.0, 0.0]
    direction = direction / np.linalg.norm(direction)
    return plan.size * np.asarray(PUSH_STIFFNESS) * direction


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


def _log_row(obs: Observation, estimate: Any, T_model_in_tcp: NDArray[np.float64]) -> tuple:
    pose = obs.T_tcp_in_base @ T_model_in_tcp
    wrench = wrench_tcp_to_object(obs.wrench_tcp, obs.T_tcp_in_base, T_model_in_tcp)
    return (obs.t, estimate.mode_index, obs.truth.mode_index, pose, wrench, list(estimate.residuals.values()))


def _as_log(
    rows: list[tuple], events: list[Perturbation], path: NDArray[np.float64], end_target: NDArray[np.float64]
) -> EpisodeLog:
    t, mode, true_mode, poses, wrench, residuals = zip(*rows, strict=True)
    return EpisodeLog(
        t=np.asarray(t),
        mode=np.asarray(mode),
        true_mode=np.asarray(true_mode),
        poses=np.asarray(poses),
        wrench=np.asarray(wrench),
        residuals=np.asarray(residuals),
        perturbations=tuple(events),
        path=np.asarray(path),
        end_target=np.asarray(end_target),
    )


# --- metrics ---------------------------------------------------------------------------------


def episode_metrics(log: EpisodeLog, *, n_modes: int) -> dict[str, object]:
    """The numbers of an episode.

    Parameters
    ----------
    log : EpisodeLog
    n_modes : int
        Modes of the task in time order (the final one is the goal).

    Returns
    -------
    dict
        ``detection_accuracy`` (fraction of steps where the monitor's mode is the true one),
        ``detection_accuracy_unperturbed`` (the same outside perturbations: a hand pushing or
        lifting the object loads the wrist sensor like a contact, which no force-based monitor
        can tell apart),
        ``transition_latency_ms`` (median delay from a true mode change to the monitor's, over
        the changes it caught), ``missed_transitions``, ``task_success`` (final mode held
        :data:`FINAL_HOLD`, see :func:`final_mode_held`; end within :data:`PATH_TOLERANCE` of
        the demonstration's; every perturbation recovered), ``final_mode_held_s``,
        ``end_error_cm``, ``max_force_n``, ``force_p99_n`` (the 99th percentile of the force
        norm, which a single impact does not move), ``episode_s``, and per perturbation its
        ``max_offset_cm`` from the path, ``displacement_cm`` from where it began and
        ``recovery_s`` (``None``: never recovered).
    """
    latencies = transition_latencies(log.t, log.true_mode, log.mode)
    recoveries = [recovery_time(log, p) for p in log.perturbations]
    held = final_mode_held(log.t, log.true_mode, log.mode, n_modes - 1)
    end_error = float(np.linalg.norm(log.positions[-1] - log.end_target))
    success = held >= FINAL_HOLD and end_error <= PATH_TOLERANCE and None not in recoveries
    caught = [x for x in latencies if x is not None]
    force = np.linalg.norm(log.wrench[:, :3], axis=1)
    disturbed = np.zeros(len(log.t), dtype=bool)
    for p in log.perturbations:
        disturbed |= (log.t >= p.start) & (log.t <= p.end)
    return {
        "detection_accuracy": float(np.mean(log.mode == log.true_mode)),
        "detection_accuracy_unperturbed": float(np.mean((log.mode == log.true_mode)[~disturbed])),
        "transition_latency_ms": float(np.median(caught) * 1e3) if caught else None,
        "missed_transitions": latencies.count(None),
        "task_success": bool(success),
        "final_mode_held_s": held,
        "end_error_cm": 100.0 * end_error,
        "max_force_n": float(np.max(force)),
        "force_p99_n": float(np.percentile(force, 99)),
        "episode_s": float(log.t[-1] - log.t[0]),
        "perturbations": [
            {
                "kind": p.kind,
                "start_s": p.start,
                "duration_s": p.duration,
                "size_m": p.size,
                "max_offset_cm": 100.0 * max_offset(log, p),
                "displacement_cm": 100.0 * displacement(log, p),
                "recovery_s": r,
            }
            for p, r in zip(log.perturbations, recoveries, strict=True)
        ],
    }


def displacement(log: EpisodeLog, perturbation: Perturbation) -> float:
    """Largest distance [m] of the object from where it was when ``perturbation`` began."""
    during = (log.t >= perturbation.start) & (log.t <= perturbation.end)
    if not during.any():
        return 0.0
    positions = log.positions[during]
    return float(np.linalg.norm(positions - positions[0], axis=1).max())


def max_offset(log: EpisodeLog, perturbation: Perturbation) -> float:
    """Largest distance [m] of the object from the demonstrated path during ``perturbation``."""
    during = (log.t >= perturbation.start) & (log.t <= perturbation.end)
    if not during.any():
        return 0.0
    return float(path_distance(log.positions[during], log.path).max())


def transition_latencies(
    t: NDArray[np.float64], true_mode: NDArray[np.int64], mode: NDArray[np.int64]
) -> list[float | None]:
    """Per change of the true mode, the delay [s] until the monitor reports the new mode.

    ``None`` when the true mode changes again before the monitor catches up. A change the
    monitor had anticipated (already reporting the new mode) counts as 0.
    """
    changes = np.flatnonzero(np.diff(true_mode)) + 1
    ends = [*changes[1:], len(t)][: len(changes)]
    out: list[float | None] = []
    for start, end in zip(changes, ends, strict=True):
        hit = np.flatnonzero(mode[start:end] == true_mode[start])
        out.append(float(t[start + hit[0]] - t[start]) if len(hit) else None)
    return out


def final_mode_held(
    t: NDArray[np.float64], true_mode: NDArray[np.int64], mode: NDArray[np.int64], final: int
) -> float:
    """How long [s] the episode ends in mode ``final``, truly and as the monitor sees it.

    Both count: a robot that sits where the last mode's geometry holds without knowing it
    (e.g. a cable lying taut over its pivot with no tension) has not done the task.
    """
    there = (true_mode == final) & (mode == final)
    if not there[-1]:
        return 0.0
    left = np.flatnonzero(~there)
    start = left[-1] + 1 if len(left) else 0
    return float(t[-1] - t[start])


def recovery_time(log: EpisodeLog, perturbation: Perturbation) -> float | None:
    """Time [s] from the end of ``perturbation`` until the robot is back on task.

    Back on task: the true mode is again the one before the perturbation (or a later one), the
    monitor reports it, and the object is within :data:`PATH_TOLERANCE` of the demonstrated
    path, all held for :data:`RECOVERY_HOLD`. ``None`` if that never happens before the next
    perturbation or the end of the episode.
    """
    t = log.t
    before = int(log.true_mode[max(np.searchsorted(t, perturbation.start) - 1, 0)])
    later = [p.start for p in log.perturbations if p.start > perturbation.start]
    window = (t >= perturbation.end) & (t < (min(later) if later else np.inf))
    on_path = path_distance(log.positions, log.path) <= PATH_TOLERANCE
    good = window & (log.true_mode >= before) & (log.mode == log.true_mode) & on_path
    hold = max(int(round(RECOVERY_HOLD / log.dt)), 1)
    run = np.convolve(good.astype(int), np.ones(hold, int), mode="full")[: len(good)]
    done = np.flatnonzero(run >= hold)
    if not len(done):
        return None
    return max(float(t[done[0] - hold + 1] - perturbation.end), 0.0)


def path_distance(points: NDArray[np.float64], path: NDArray[np.float64]) -> NDArray[np.float64]:
    """(N,) [m] distance of each point (N, 3) to the nearest vertex of a dense path (P, 3)."""
    from scipy.spatial import cKDTree

    distance, _ = cKDTree(path).query(points)
    return distance


def model_geometry_errors(model: TaskModel, truth: list[dict[str, Any]]) -> dict[str, Any]:
    """How far the fitted constraints are from the scene's true ones, summed up per quantity.

    Parameters
    ----------
    model : the fitted task model
    truth : per true mode, ``{"type": ..., "params": {...}}`` (``SimEnv.true_constraints``)

    Returns
    -------
    dict
        ``modes_found`` ("fitted/true") and ``types`` (fitted type per mode); over the modes
        fitted with their true type (:func:`.ground_truth.geometry_errors`):
        ``pivot_error_cm`` and ``radius_error_cm`` (worst radius mode; ``pivot_errors_cm``
        per pivot), ``plane_normal_error_deg``, ``hinge_axis_error_cm``. A true mode not
        fitted with its type makes its entries ``None``.
    """
    out: dict[str, Any] = {
        "modes_found": f"{len(model.modes)}/{len(truth)}",
        "types": [m.constraint_type for m in model.modes],
    }
    pivots: list[float | None] = []
    radii: list[float | None] = []
    for index, true in enumerate(truth):
        fitted = model.modes[index] if index < len(model.modes) else None
        same = fitted is not None and fitted.constraint_type == true["type"]
        errors = geometry_errors(true["type"], fitted.params, true["params"]) if same else None
        if true["type"] == "radius":
            pivots.append(100 * errors["center_error_m"] if same else None)
            radii.append(100 * abs(errors["radius_error_m"]) if same else None)
        elif true["type"] == "line_on_plane":
            out["plane_normal_error_deg"] = errors["normal_error_deg"] if same else None
        elif true["type"] == "hinge":
            out["hinge_axis_error_cm"] = 100 * errors["axis_distance_m"] if same else None
    if pivots:
        out["pivot_error_cm"] = _worst(pivots)
        out["pivot_errors_cm"] = pivots
        out["radius_error_cm"] = _worst(radii)
    return out


def _worst(values: list[float | None]) -> float | None:
    return None if None in values else float(max(values))


# --- the whole demo: demonstrate, fit, control, measure --------------------------------------


@dataclass(frozen=True)
class TaskSettings:
    """The paper's online settings of a task and the perturbations it is tested with.

    force_threshold [N] and window [samples]: the monitor's free-space rule; alpha and
    alpha_next [N]: the desired force keeping the contact and approaching the next one;
    hysteresis: the monitor's switching margin between constrained modes (a fraction of |F|).
    """

    force_threshold: float
    window: int
    alpha: float
    alpha_next: float
    perturbations: tuple[PerturbationPlan, ...]
    hysteresis: float = 0.1


#: Where these differ from the paper's (cable: 6 N, 8 samples, alpha 12 N, alpha_next 6 N;
#: rake: 1.4 N, 6 samples, 4 N, 6 N), the simulation needs it:
#:
#: - cable window 50 samples (0.1 s): the simulated cable is near-rigid (0.5 mm at 600 N), so a
#:   robot reaching it taut bounces off for up to 0.1 s; with 8 samples every bounce reads as
#:   free space and sends the follower back to the free-space demonstration;
#: - cable alpha_next 8 N: the approach term must beat the 6 N free-space threshold to make the
#:   contact it approaches; alpha 20 N: in the taut mode the approach term toward pivot 1
#:   (8 N) pulls against the cable, and the tension must stay well above 6 N;
#: - cable hysteresis 0.03: where the cable hooks, the two taut modes load the plug almost alike,
#:   and the monitor should follow the plug as soon as their residuals part;
#: - rake threshold 2.5 N, window 25 samples (50 ms): replaying the demonstration the robot
#:   accelerates the rake so that the sensor reads up to 2 N of inertia in free space, and the
#:   edge bounces on touching down; alpha 10 N: at 4 N the edge lifts off the table where the
#:   stroke turns and rolls.
TASKS: dict[str, TaskSettings] = {
    "cable": TaskSettings(6.0, 50, 20.0, 8.0, CABLE_PERTURBATIONS, hysteresis=0.03),
    "rake": TaskSettings(2.5, 25, 10.0, 6.0, RAKE_PERTURBATIONS),
}
#: The controller variants compared: with the desired force F_d, and plain admittance (F_d = 0).
VARIANTS = {"constraint_aware": True, "plain_admittance": False}
#: An episode stops here at the latest [s] of simulated time.
MAX_EPISODE_TIME = 120.0


@dataclass(frozen=True)
class DemoRun:
    """Everything ``contactlearn demo`` did for one task and seed.

    Attributes
    ----------
    task, seed : what was run
    params : the scene parameters drawn for ``seed``
    recording : the simulated demonstration (observed keypoints, true labels and poses)
    demonstration : the same as a :class:`~contactlearn.demonstration.Demonstration` (labels kept as
        reference only; the fit does not read them)
    fit : the :class:`~contactlearn.pipeline.TaskFit` (model, segmentation, constraint fits)
    truth : per true mode, the scene's constraint (``SimEnv.true_constraints``)
    T_model_in_tcp : (4, 4) the model's object frame in the TCP frame
    logs : per controller variant (keys of :data:`VARIANTS` that were run), the episode log
    metrics : per variant, :func:`episode_metrics`; plus ``geometry``:
        :func:`model_geometry_errors`
    """

    task: str
    seed: int
    params: Any
    recording: Any
    demonstration: Any
    fit: Any
    truth: list[dict[str, Any]]
    T_model_in_tcp: NDArray[np.float64]
    logs: dict[str, EpisodeLog]
    metrics: dict[str, Any]

    @property
    def model(self) -> TaskModel:
        return self.fit.model


def run_demo(
    task: Literal["cable", "rake"],
    *,
    seed: int = 0,
    quick: bool = False,
    camera: Any = None,
    on_step: Callable[[int], None] | None = None,
) -> DemoRun:
    """Demonstrate ``task`` in a scene drawn by ``seed``, fit it, run it closed loop, measure.

    Parameters
    ----------
    task : "cable" or "rake"
    seed : draws the scene (``<Task>SceneParams.sample``), the demonstrator's tremor and the
        camera and F/T noise
    quick : run only the constraint-aware controller, without perturbations (for smoke tests)
    camera : how the demonstration is observed, a :class:`~.demonstrator.CameraSettings`
        (default: 3-D keypoint noise; ``CameraSettings(view=workspace_view)``: a pinhole RGB-D
        camera whose pixels and depth are lifted back to 3-D)
    on_step : progress callback, called with numbers of control steps; the total is
        :func:`progress_total`

    Returns
    -------
    DemoRun
    """
    from ..pipeline import learn_task
    from .demonstrator import record_demonstration
    from .robot import make_env
    from .scenes import CableSceneParams, RakeSceneParams

    settings = TASKS[task]
    params = (CableSceneParams if task == "cable" else RakeSceneParams).sample(seed)
    env = make_env(task, params, seed=seed)
    truth = env.true_constraints()
    recording = record_demonstration(env, seed=seed, camera=camera)
    demonstration = recording.to_demonstration(source=f"{task}_demo_seed{seed}.csv")
    fit = learn_task(
        [demonstration],
        modes="auto",
        constraints="auto",
        force_threshold=settings.force_threshold,
        window=settings.window,
    )
    model = fit.model
    T_model_in_tcp = env.T_object_in_tcp @ model_frame_in_object(
        fit.demos[0].poses.reference,
        env.keypoints_in_object,
        model.pose_kind,
        R_object_home=(env.T_tcp_home @ env.T_object_in_tcp)[:3, :3],
    )
    path = fit.demos[0].poses.poses[:, :3, 3]
    end_target = model.modes[-1].trajectory_poses[-1, :3, 3]
    variants = ["constraint_aware"] if quick else list(VARIANTS)
    logs, metrics = {}, {}
    budget = int(round(MAX_EPISODE_TIME / env.model.opt.timestep))
    for name in variants:
        controller = _controller(model, T_model_in_tcp, settings, desired_force=VARIANTS[name])
        log = run_episode(
            env,
            controller,
            T_model_in_tcp,
            path=path,
            end_target=end_target,
            n_modes=len(truth),
            plans=() if quick else settings.perturbations,
            max_time=MAX_EPISODE_TIME,
            on_step=on_step,
        )
        if on_step is not None:
            on_step(max(budget - len(log.t), 0))
        logs[name], metrics[name] = log, episode_metrics(log, n_modes=len(truth))
    metrics["geometry"] = model_geometry_errors(model, truth)
    return DemoRun(task, seed, params, recording, demonstration, fit, truth, T_model_in_tcp, logs, metrics)


def progress_total(*, quick: bool = False) -> int:
    """Control steps :func:`run_demo` reports through ``on_step`` in all."""
    from .scenes import TIMESTEP

    return (1 if quick else len(VARIANTS)) * int(round(MAX_EPISODE_TIME / TIMESTEP))


def model_frame_in_object(
    reference: NDArray[np.float64],
    keypoints_in_object: NDArray[np.float64],
    pose_kind: str,
    *,
    R_object_home: NDArray[np.float64],
) -> NDArray[np.float64]:
    """(4, 4) the task model's object frame in the simulated object's frame.

    The model's frame is whatever the keypoints define: for full poses the reference keypoint
    set (centred at its mean), placed on the object's known keypoints by Kabsch; for positions
    the keypoint, with the axes of the base at the home pose (the model's poses carry identity
    rotations).

    Parameters
    ----------
    reference : (K, 3) model object frame [m], the fit's reference keypoints
    keypoints_in_object : (K, 3) simulated object frame [m], the same keypoints
    pose_kind : "pose" or "position"
    R_object_home : (3, 3) the simulated object's orientation in base at the home pose
    """
    from ..geometry import kabsch, pose_from_rotation_translation

    if pose_kind == "position":
        return pose_from_rotation_translation(R_object_home.T, keypoints_in_object[0])
    T, _ = kabsch(reference, keypoints_in_object[None])
    return T[0]


def _controller(
    model: TaskModel, T_model_in_tcp: NDArray[np.float64], settings: TaskSettings, *, desired_force: bool
) -> Any:
    from ..control import ConstraintAwareController
    from ..monitor import ContactMonitor

    controller = ConstraintAwareController(
        model,
        T_model_in_tcp,
        alpha=settings.alpha,
        alpha_next=settings.alpha_next,
        desired_wrench=desired_force,
        advance_timeout=demonstrated_frame_interval(model),
        monitor=ContactMonitor(model, hysteresis=settings.hysteresis),
    )
    return controller


def demonstrated_frame_interval(model: TaskModel) -> float:
    """[s] the median time between demonstrated poses.

    The follower advances to the next demonstrated pose at the latest after this long, so the
    robot replays a demonstration no slower than it was shown even where the desired force
    holds it off the path by more than the 1 cm advance distance (F_d / K: 2.4 cm at 6 N and
    250 N/m).
    """
    steps = np.concatenate([np.diff(mode.trajectory_t) for mode in model.modes])
    return float(np.median(steps[steps > 0]))


def metrics_document(run: DemoRun, *, wall_s: float | None = None) -> dict[str, Any]:
    """The content of ``metrics.json``: the constraint-aware episode's metrics at the top level
    with the fitted geometry's errors, the F_d = 0 ablation under ``ablation_fd_zero``."""
    from dataclasses import asdict

    main = run.metrics.get("constraint_aware", {})
    document: dict[str, Any] = {
        "task": run.task,
        "seed": run.seed,
        "scene": _jsonable(asdict(run.params)),
        "observation": "3-D keypoints" if run.recording.view is None else "pinhole RGB-D camera, lifted",
        **main,
        **run.metrics["geometry"],
    }
    if "plain_admittance" in run.metrics:
        document["ablation_fd_zero"] = run.metrics["plain_admittance"]
    if wall_s is not None:
        document["wall_s"] = wall_s
    return document


def _jsonable(value: Any) -> Any:
    if isinstance(value, dict):
        return {k: _jsonable(v) for k, v in value.items()}
    if isinstance(value, (tuple, list, np.ndarray)):
        return [_jsonable(v) for v in value]
    if isinstance(value, np.generic):
        return value.item()
    return value
