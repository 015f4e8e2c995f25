"""The online loop: the contact monitor and the constraint-aware controller with their settings,
fed one timestamped sample at a time under the rules a robot needs. No transport: ``replay``
(a recorded bag), the simulator and the ROS node (:mod:`contactlearn.ros`) all drive this.

Safety
------
A sample is refused (``valid=False``, the reason said) when its wrench or TCP pose is NaN,
Inf, complex or absurd (see :class:`~contactlearn.monitor.ContactMonitor`), when the TCP pose
is older than ``stale_timeout`` at the wrench stamp, or at a clock jump (time going back, or a
gap above ``stale_timeout``: the monitor's history is reset). When no sample arrives for
``stale_timeout``, :meth:`OnlineLoop.check_stale` says so. In every such case the loop **falls
back**: free space, the target pose held at the last good TCP pose, a zero target wrench. The
change is reported once (``event``), not per sample; the first good sample recovers, the
admittance restarting from the measured TCP pose so that the command does not jump.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, replace
from typing import Any, Literal, NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .checks import non_negative, positive, positive_int
from .control import TENSION_TYPES, ConstraintAwareController
from .model import TaskModel
from .monitor import FREE_SPACE, ContactMonitor, Estimate

Array = NDArray[np.float64]
Task = Literal["cable", "rake"]


@dataclass(frozen=True)
class OnlineSettings:
    """What the online loop is tuned by.

    Attributes
    ----------
    force_threshold : float
        Free-space force threshold [N]: ``||f||`` below it for ``window`` samples is free space.
    window : int
        Samples of the free-space rule.
    alpha, alpha_next : float
        Desired-wrench magnitudes [N] keeping the current contact and approaching the next.
    hysteresis : float
        The monitor's switching margin between constrained modes, a fraction of ``||F||``.
    stale_timeout : float
        [s] a TCP pose older than this at the wrench stamp is stale, a gap between samples
        longer than this is a clock jump, and no sample for this long is a lost stream.
    desired_wrench : bool
        False: ``F_d = 0``, plain admittance along the demonstrations (the ablation).
    """

    force_threshold: float
    window: int
    alpha: float
    alpha_next: float
    hysteresis: float = 0.1
    stale_timeout: float = 0.05
    desired_wrench: bool = True

    def __post_init__(self) -> None:
        positive("force_threshold", self.force_threshold)
        positive_int("window", self.window)
        non_negative("alpha", self.alpha)
        non_negative("alpha_next", self.alpha_next)
        non_negative("hysteresis", self.hysteresis)
        positive("stale_timeout", self.stale_timeout)

    @classmethod
    def paper(cls, task: Task) -> OnlineSettings:
        """The paper's settings for ``task`` (:data:`PAPER_SETTINGS`)."""
        if task not in PAPER_SETTINGS:
            msg = f"task: expected one of {', '.join(PAPER_SETTINGS)}, got {task!r}"
            raise ValueError(msg)
        return PAPER_SETTINGS[task]

    @classmethod
    def for_model(cls, model: TaskModel) -> OnlineSettings:
        """The paper's settings of the model's kind of task (:func:`task_kind`), with the free-
        space rule the model stores."""
        settings = cls.paper(task_kind(model.modes))
        stored = model.monitor
        return settings.replace(
            force_threshold=float(stored.get("force_threshold", settings.force_threshold)),
            window=int(stored.get("window", settings.window)),
        )

    def replace(self, **changes: Any) -> OnlineSettings:
        """A copy with ``changes`` (None values ignored)."""
        return replace(self, **{k: v for k, v in changes.items() if v is not None})

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


#: The paper's online settings (its table of parameters): cable F̄ 6 N, w 8, α 12 N, α⁺ 6 N;
#: rake F̄ 1.4 N, w 6, α 4 N, α⁺ 6 N.
PAPER_SETTINGS: dict[str, OnlineSettings] = {
    "cable": OnlineSettings(force_threshold=6.0, window=8, alpha=12.0, alpha_next=6.0),
    "rake": OnlineSettings(force_threshold=1.4, window=6, alpha=4.0, alpha_next=6.0),
}


def task_kind(modes: Any) -> Task:
    """``"cable"`` when every contact of ``modes`` is a tension (:data:`TENSION_TYPES`), else
    ``"rake"``.

    The free-space threshold must lie below the contact force the controller holds: a cable is
    held taut with α = 12 N, which 6 N tells from free space; a surface contact is held with
    α = 4 N, which a 6 N threshold would never see. So a model with a surface contact gets
    the rake's 1.4 N, and only a model of cables the cable's 6 N.

    Parameters
    ----------
    modes : sequence of :class:`~contactlearn.model.Mode`, or of constraint type names
    """
    types = [m if isinstance(m, str) else m.constraint_type for m in modes]
    contacts = [t for t in types if t != "free"]
    return "cable" if all(t in TENSION_TYPES for t in contacts) else "rake"


class OnlineOutput(NamedTuple):
    """The loop's answer for one sample (or for a lost stream).

    Attributes
    ----------
    t : float
        The sample's time [s] (for a lost stream, the time it was noticed).
    mode : str
        The mode name; the free-space name on a fallback.
    mode_index : int
        Its index in ``model.modes`` (-1 for a free space the model does not list).
    residuals : (M,) [N] per mode in model order; NaN when the monitor gave none.
    pose_target : (4, 4) or None
        Target TCP pose x_d in base [m], for a compliance controller's target frame; the held
        pose on a fallback; None before any good pose (and without control).
    wrench_target : (6,) [N, N m]
        Desired external wrench F_d at the TCP, TCP axes (what the environment is to exert on
        the tool); zeros on a fallback.
    valid : bool
        False on a fallback.
    reason : str
        Why the sample was refused (empty when valid).
    event : str
        Non-empty once per change: entering a fallback (with its reason), or recovering.
    estimate : Estimate or None
        The monitor's own answer for the sample (None for a lost stream).
    """

    t: float
    mode: str
    mode_index: int
    residuals: Array
    pose_target: Array | None
    wrench_target: Array
    valid: bool
    reason: str
    event: str
    estimate: Estimate | None = None


class OnlineLoop:
    """Monitor + controller + settings, with stale, clock and fallback handling.

    Parameters
    ----------
    model : TaskModel
    T_object_in_tcp : (4, 4)
        Object pose in the TCP frame (a rigid transform).
    settings : OnlineSettings, optional
        None: :meth:`OnlineSettings.for_model`.
    control : bool
        False: the monitor only (``pose_target`` None, ``wrench_target`` zeros), as ``replay``.
    """

    def __init__(
        self,
        model: TaskModel,
        T_object_in_tcp: ArrayLike,
        settings: OnlineSettings | None = None,
        *,
        control: bool = True,
    ) -> None:
        from .control import check_rigid_transform

        self.model = model
        self.settings = OnlineSettings.for_model(model) if settings is None else settings
        s = self.settings
        self.T_object_in_tcp = check_rigid_transform(T_object_in_tcp, "T_object_in_tcp")
        self.monitor = ContactMonitor(
            model,
            force_threshold=s.force_threshold,
            window=s.window,
            hysteresis=s.hysteresis,
            hold_time=s.stale_timeout,
            max_gap=s.stale_timeout,
        )
        self.controller = (
            ConstraintAwareController(
                model,
                self.T_object_in_tcp,
                alpha=s.alpha,
                alpha_next=s.alpha_next,
                desired_wrench=s.desired_wrench,
                monitor=self.monitor,
            )
            if control
            else None
        )
        free = [i for i, mode in enumerate(model.modes) if mode.constraint.n_rows == 0]
        self._free = free[0] if free else -1
        self._free_name = model.mode_names[self._free] if free else FREE_SPACE
        self._zero_wrench = np.zeros(6)
        self._nan_pose = np.full((4, 4), np.nan)
        self._nan_residuals = np.full(len(model.modes), np.nan)
        self.reset()

    def reset(self) -> None:
        """Forget everything: the monitor's history, the follower, the command, the clock."""
        if self.controller is not None:
            self.controller.reset()
        self.monitor.reset()
        self._last_t = -math.inf
        self._hold: Array | None = None
        self._fallback = False
        self._fallback_reason = ""

    @property
    def in_fallback(self) -> bool:
        return self._fallback

    def step(
        self,
        t: float,
        T_tcp_in_base: ArrayLike | None,
        wrench_tcp: ArrayLike,
        *,
        pose_t: float | None = None,
    ) -> OnlineOutput:
        """One wrench sample; never raises on a bad sample.

        Parameters
        ----------
        t : float
            The wrench's stamp [s].
        T_tcp_in_base : (4, 4) measured TCP pose in base [m], or None when there is none yet
        wrench_tcp : (6,) [N, N m] measured external wrench at the TCP, TCP axes
        pose_t : float, optional
            The TCP pose's own stamp [s]; older than ``t - stale_timeout``: stale.
        """
        reason = "no TCP pose yet" if T_tcp_in_base is None else self._pose_staleness(t, pose_t)
        pose = self._nan_pose if reason else T_tcp_in_base
        estimate, pose_target, wrench_target = self._evaluate(t, pose, wrench_tcp)
        reason = reason or estimate.reason
        if reason:
            return self._fall_back(estimate.t, reason, estimate)
        self._hold = np.asarray(T_tcp_in_base, dtype=np.float64).copy()
        event = ""
        if self._fallback:
            self._fallback = False
            event = f"recovered at t={estimate.t:.3f} s (after: {self._fallback_reason})"
        residuals = np.fromiter(estimate.residuals.values(), float, len(estimate.residuals))
        mode, index = estimate.mode, estimate.mode_index
        return OnlineOutput(
            estimate.t, mode, index, residuals, pose_target, wrench_target, True, "", event, estimate
        )

    def check_stale(self, now: float, *, last_seen: float | None = None) -> OnlineOutput | None:
        """The fallback output if no sample came for ``stale_timeout`` before ``now`` [s] and the
        loop is not in a fallback yet; else None (call it from a timer).

        ``last_seen`` [s]: when the last sample arrived, on the clock of ``now`` (a transport
        whose queue lags must not count as lost); None: the last sample's stamp.
        """
        last = self._last_t if last_seen is None else last_seen
        if self._fallback or last == -math.inf or not now - last > self.settings.stale_timeout:
            return None
        silence = f"no wrench sample for {1e3 * (now - last):.0f} ms (stale timeout)"
        return self._fall_back(now, silence, None)

    def refuse(self, t: float, reason: str) -> OnlineOutput:
        """The fallback output for a sample the transport could not even read (at ``t`` [s])."""
        return self._fall_back(t, reason, None)

    # --- internals ---------------------------------------------------------------------------

    def _pose_staleness(self, t: float, pose_t: float | None) -> str:
        if pose_t is None:
            return ""
        try:
            age = float(t) - float(pose_t)
        except (TypeError, ValueError):
            age = math.nan
        if not age > self.settings.stale_timeout:  # a NaN stamp is the monitor's to refuse
            return ""
        return f"TCP pose {1e3 * age:.0f} ms older than the wrench (stale timeout)"

    def _evaluate(self, t: float, pose: ArrayLike, wrench: ArrayLike) -> tuple[Estimate, Array | None, Array]:
        try:
            t = float(t)
        except (TypeError, ValueError):
            t = math.nan
        dt = t - self._last_t if math.isfinite(t) and self._last_t != -math.inf else 0.0
        if math.isfinite(t):
            self._last_t = t
        if self.controller is None:
            estimate = self.monitor.update_tcp(pose, wrench, self.T_object_in_tcp, t=t)
            return estimate, None, self._zero_wrench
        out = self.controller.step(pose, wrench, dt, t=t)
        return out.estimate, out.trajectory_target, out.wrench_target

    def _fall_back(self, t: float, reason: str, estimate: Estimate | None) -> OnlineOutput:
        event = ""
        if not self._fallback:
            self._fallback, self._fallback_reason = True, reason
            event = f"falling back to free space, holding position: {reason}"
            if self.controller is not None:
                self.controller.admittance.reset(None)  # restarts from the measured pose
        return OnlineOutput(
            t,
            self._free_name,
            self._free,
            self._nan_residuals.copy(),
            None if self._hold is None else self._hold.copy(),
            self._zero_wrench.copy(),
            False,
            reason,
            event,
            estimate,
        )
