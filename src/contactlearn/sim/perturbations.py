"""The scene's disturbances during an episode: what they are, when they start, how they push.

A :class:`PerturbationPlan` says when to disturb (after how long in which true mode); the
:class:`Schedule` starts and ends the planned perturbations as an episode runs, and records each
as a :class:`Perturbation` (what happened, when).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np
from numpy.typing import NDArray

from .robot import CableEnv, Observation, SimEnv

PerturbationKind = Literal["unhook", "push", "slip", "lift"]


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


class Schedule:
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
