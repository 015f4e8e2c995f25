"""The whole ``contactlearn demo``, as stages: scene -> observed demonstration -> task model ->
closed-loop episodes (each controller variant) -> metrics.

Each stage is a module of its own: the observer (:mod:`.observe`), the fit
(:func:`contactlearn.pipeline.fit_task`), the run loop (:mod:`.loop`) with its perturbations
(:mod:`.perturbations`) and the task's settings (:mod:`.tasks`), the metrics (:mod:`.metrics`);
this module only strings them together.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np
from numpy.typing import NDArray

from ..model import TaskModel
from .loop import EpisodeLog, run_episode
from .metrics import episode_metrics, model_geometry_errors
from .observe import Observed, Observer, keypoint_observer
from .tasks import TASKS, VARIANTS, make_controller

#: An episode stops here at the latest [s] of simulated time.
MAX_EPISODE_TIME = 120.0


@dataclass(frozen=True)
class DemoRun:
    """Everything ``contactlearn demo`` did for one task and seed.

    Attributes
    ----------
    task, seed : what was run
    params : the scene parameters drawn for ``seed``
    observed : what the observer saw (:class:`~.observe.Observed`): the recording (observed
        keypoints, true labels and poses), its metrics, files and figures
    demonstration : the recording as a :class:`~contactlearn.demonstration.Demonstration`
        (labels kept as reference only; the fit does not read them)
    fit : the :class:`~contactlearn.pipeline.TaskFit` (model, segmentation, constraint fits)
    truth : per true mode, the scene's constraint (``SimEnv.true_constraints``)
    T_model_in_tcp : (4, 4) the model's object frame in the TCP frame
    logs : per controller variant (keys of :data:`~.tasks.VARIANTS` that were run), the log
    metrics : per variant, :func:`~.metrics.episode_metrics`; plus ``geometry``:
        :func:`~.metrics.model_geometry_errors`
    """

    task: str
    seed: int
    params: Any
    observed: Observed
    demonstration: Any
    fit: Any
    truth: list[dict[str, Any]]
    T_model_in_tcp: NDArray[np.float64]
    logs: dict[str, EpisodeLog]
    metrics: dict[str, Any]

    @property
    def model(self) -> TaskModel:
        return self.fit.model

    @property
    def recording(self) -> Any:
        """The simulated demonstration (:class:`~.demonstrator.SimDemonstration`)."""
        return self.observed.recording


def run_demo(
    task: Literal["cable", "rake"],
    *,
    seed: int = 0,
    quick: bool = False,
    observe: Observer | None = None,
    on_step: Callable[[int], None] | None = None,
    controller: Callable[..., Any] = make_controller,
    variants: Sequence[str] | None = None,
    max_time: float = MAX_EPISODE_TIME,
) -> DemoRun:
    """Demonstrate ``task`` in a scene drawn by ``seed``, fit it, run it closed loop, measure.

    Parameters
    ----------
    task : "cable" or "rake"
    seed : draws the scene (``<Task>SceneParams.sample``), the demonstrator's tremor and the
        camera and F/T noise
    quick : run only the constraint-aware controller, without perturbations (for smoke tests)
    observe : how the demonstration is observed (default: :func:`~.observe.keypoint_observer`,
        3-D keypoint noise)
    on_step : progress callback, called with numbers of control steps; the total is
        :func:`progress_total`
    controller : builds the controller of a variant, ``(model, T_model_in_tcp, settings, *,
        desired_force)`` (default :func:`~.tasks.make_controller`, in process; the ROS robot of
        ``contactlearn sim --ros`` gives one that goes through a node)
    variants : the controllers run (keys of :data:`~.tasks.VARIANTS`); None: both, or the
        constraint-aware one only when ``quick``
    max_time : [s] of simulated time per episode at most

    Returns
    -------
    DemoRun
    """
    from ..pipeline import fit_task
    from .robot import make_env
    from .scenes import CableSceneParams, RakeSceneParams

    settings = TASKS[task]
    params = (CableSceneParams if task == "cable" else RakeSceneParams).sample(seed)
    env = make_env(task, params, seed=seed)
    truth = env.true_constraints()
    observed = (observe or keypoint_observer())(env, seed)
    demonstration = observed.recording.to_demonstration(source=f"{task}_demo_seed{seed}.csv")
    fit = fit_task(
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
    if variants is None:
        variants = ["constraint_aware"] if quick else list(VARIANTS)
    logs, metrics = {}, {}
    budget = int(round(max_time / env.model.opt.timestep))
    for name in variants:
        log = run_episode(
            env,
            controller(model, T_model_in_tcp, settings, desired_force=VARIANTS[name]),
            T_model_in_tcp,
            path=path,
            end_target=end_target,
            n_modes=len(truth),
            plans=() if quick else settings.perturbations,
            max_time=max_time,
            on_step=on_step,
        )
        if on_step is not None:
            on_step(max(budget - len(log.t), 0))
        logs[name], metrics[name] = log, episode_metrics(log, n_modes=len(truth))
    metrics["geometry"] = model_geometry_errors(model, truth)
    return DemoRun(task, seed, params, observed, demonstration, fit, truth, T_model_in_tcp, logs, metrics)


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
