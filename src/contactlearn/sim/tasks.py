"""Each task's online settings and perturbations, and the controller built from them."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..model import TaskModel
from .perturbations import CABLE_PERTURBATIONS, RAKE_PERTURBATIONS, PerturbationPlan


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


def make_controller(
    model: TaskModel, T_model_in_tcp: NDArray[np.float64], settings: TaskSettings, *, desired_force: bool
) -> Any:
    """The ``ConstraintAwareController`` of ``model`` with the task's ``settings``.

    Parameters
    ----------
    model : the task model
    T_model_in_tcp : (4, 4) the model's object frame in the TCP frame
    settings : the task's online settings
    desired_force : with the desired force F_d (False: plain admittance, F_d = 0)
    """
    from ..control import ConstraintAwareController
    from ..monitor import ContactMonitor

    return ConstraintAwareController(
        model,
        T_model_in_tcp,
        alpha=settings.alpha,
        alpha_next=settings.alpha_next,
        desired_wrench=desired_force,
        monitor=ContactMonitor(model, hysteresis=settings.hysteresis),
    )
