"""The numbers of a closed-loop episode: detection accuracy, transition latency, task success,
recovery after each perturbation, forces; and how far a fitted model is from the scene's truth.

Modes are compared by index in time order: ground-truth mode ``i`` of the scene is the task
model's mode ``i`` (0 = free space, then the contacts in the order they are made).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..model import TaskModel
from .ground_truth import geometry_errors
from .loop import EpisodeLog
from .perturbations import Perturbation

#: A recovery counts once the robot has been back in its mode, seen so by the monitor and on
#: the demonstrated path, for this long [s].
RECOVERY_HOLD = 0.1
#: Distance [m] to the demonstrated path within which the robot counts as back on it.
PATH_TOLERANCE = 0.02
#: The final mode must be held this long at the end of an episode [s].
FINAL_HOLD = 1.0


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
