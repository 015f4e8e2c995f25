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

    def online(self, *, desired_wrench: bool = True) -> Any:
        """These settings as the online loop's (:class:`~contactlearn.online.OnlineSettings`)."""
        from ..online import OnlineSettings

        return OnlineSettings(
            force_threshold=self.force_threshold,
            window=self.window,
            alpha=self.alpha,
            alpha_next=self.alpha_next,
            hysteresis=self.hysteresis,
            desired_wrench=desired_wrench,
        )


#: Where these differ from the paper's (cable: 6 N, 8 samples, alpha 12 N, alpha_next 6 N;
#: rake: 1.4 N, 6 samples, 4 N, 6 N), each put back alone on seeds 100-101 (docs/closed-loop.md,
#: "Settings"; ``benchmarks/bench_closed_loop.py settings``):
#:
#: - cable alpha 20 N: at 12 N the task fails on both seeds (the approach term toward pivot 1
#:   pulls against the cable, and the tension must stay well above the 6 N threshold);
#: - cable hysteresis 0.03: at 0.1 detection falls to 0.96 / 0.87 and seed 101 fails (where the
#:   cable hooks the two taut modes load the plug alike; the monitor must follow as they part);
#: - cable window 50 samples (0.1 s): at 8 the unhooking takes 12.6-13.3 s to recover instead
#:   of 0.2 s (the near-rigid simulated cable bounces a robot reaching it taut for up to 0.1 s);
#: - cable alpha_next 8 N, rake threshold 2.5 N and window 25: the paper's values did as well on
#:   those seeds (kept: the seeds 100-109 benchmark was measured with them);
#: - rake alpha 10 N: at 4 N the task fails on both seeds (the edge lifts off where the stroke
#:   turns and rolls).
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
