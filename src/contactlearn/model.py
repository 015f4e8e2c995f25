"""The task model: one fitted constraint and one demonstrated trajectory per contact mode.

Stored as versioned JSON (``"format": "contactlearn.task"``, ``"version": 2``), never pickle.
Version 2 adds ``fit.per_demo`` (each pooled demonstration's own value of a nuisance parameter,
a radius per take); version 1 files load as they are.
Loading checks every field and raises :class:`~contactlearn.errors.ModelFormatError` naming the
file and the field.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from . import checks
from .constraints import CONSTRAINT_TYPES, Constraint
from .constraints.base import check_params
from .errors import ModelFormatError
from .fileio import read_json, write_text_atomic
from .geometry import check_poses
from .keypoints import PoseKind

FORMAT = "contactlearn.task"
VERSION = 2

#: Spacing [m] of the demonstrated poses a model stores: a pose is kept when a keypoint has
#: moved this far from the last kept one. The trajectory follower takes a pose as reached within
#: its advance distance (1 cm by default), so its target then lies 1 to 1.5 cm ahead instead of
#: 1 cm plus one frame's travel; finer steps only hold the tracking noise (1 mm here), which in
#: a still stretch makes every frame differ from the last by ~1.4 mm but rarely (0.2 %) by 5 mm.
TRAJECTORY_SPACING = 0.005

#: The paper's online settings for the cable task, used when a model states none.
DEFAULT_MONITOR = {"force_threshold": 6.0, "window": 8}
#: The monitor settings a model may state, with their checks (:mod:`contactlearn.checks`).
MONITOR_SETTINGS = {"force_threshold": checks.positive, "window": checks.positive_int}
#: Fit diagnostics a model may state, with what each must be; others are kept as they are.
FIT_FIELDS = {
    "n_frames": ("count", True),
    "rms": ("length", True),
    "max": ("length", True),
    "converged": ("bool", True),
    "determined": ("bool", False),
    "solver": ("str", False),
    "advice": ("str", False),
    "iterations": ("count", False),
}


@dataclass(frozen=True)
class Mode:
    """One contact mode.

    Attributes
    ----------
    name : str
        ``free_space`` or ``<type>_<index>`` (index = position in time order).
    constraint_type : str
        A key of :data:`contactlearn.constraints.CONSTRAINT_TYPES`.
    params : dict of str to ndarray
        The constraint's parameters [m] in the frames its type documents.
    fit : dict
        Fit diagnostics: ``n_frames``, ``rms``, ``max`` [m], ``converged``, and optionally
        ``solver``, ``iterations``, ``covariance`` (per parameter, [m^2]), ``determined``,
        ``advice``.
    trajectory_t : (N,) ndarray [s]
        Time of each demonstrated frame, from the mode's start.
    trajectory_poses : (N, 4, 4) ndarray
        Demonstrated object poses in the base frame [m].
    """

    name: str
    constraint_type: str
    params: dict[str, NDArray[np.float64]]
    fit: dict[str, Any]
    trajectory_t: NDArray[np.float64]
    trajectory_poses: NDArray[np.float64]

    @property
    def constraint(self) -> type[Constraint]:
        return CONSTRAINT_TYPES[self.constraint_type]


@dataclass(frozen=True)
class TaskModel:
    """A task: its modes in time order, the kind of pose observed and the monitor settings."""

    modes: tuple[Mode, ...]
    pose_kind: PoseKind = "pose"
    monitor: dict[str, float] = field(default_factory=lambda: dict(DEFAULT_MONITOR))

    @property
    def mode_names(self) -> list[str]:
        return [mode.name for mode in self.modes]

    def to_dict(self) -> dict[str, Any]:
        return {
            "format": FORMAT,
            "version": VERSION,
            "pose_kind": self.pose_kind,
            "monitor": dict(self.monitor),
            "modes": [_mode_to_dict(mode) for mode in self.modes],
        }

    def save(self, path: str | os.PathLike[str]) -> None:
        """Write the model as JSON, atomically (:mod:`contactlearn.fileio`).

        What is written is checked as :meth:`load` checks it, so a model that saves also loads.
        """
        data = self.to_dict()
        TaskModel.from_dict(data, source=f"{path} (to be written)")
        write_text_atomic(Path(path), json.dumps(data, indent=1, allow_nan=False) + "\n")

    @classmethod
    def load(cls, path: str | os.PathLike[str]) -> TaskModel:
        path = Path(path)
        data = read_json(path, ModelFormatError, what="a JSON task model")
        return cls.from_dict(data, source=str(path))

    @classmethod
    def from_dict(cls, data: Any, *, source: str = "model") -> TaskModel:
        reader = _Reader(source)
        if not isinstance(data, dict):
            reader.fail("", "expected a JSON object")
        if data.get("format") != FORMAT:
            reader.fail("format", f"expected {FORMAT!r}, got {data.get('format')!r}")
        version = data.get("version")
        if isinstance(version, bool) or not isinstance(version, int) or version < 1:
            reader.fail("version", f"expected a positive integer, got {checks.short(version)}")
        if version > VERSION:
            reader.fail(
                "version", f"{checks.short(version)} is newer than this contactlearn reads ({VERSION})"
            )
        pose_kind = data.get("pose_kind")
        if pose_kind not in ("position", "pose"):
            reader.fail("pose_kind", f"expected 'position' or 'pose', got {pose_kind!r}")
        monitor = {**DEFAULT_MONITOR, **reader.mapping(data, "monitor", required=False)}
        for key, value in monitor.items():
            if key not in MONITOR_SETTINGS:
                reader.fail(
                    f"monitor.{key}", f"unknown setting: expected one of {', '.join(MONITOR_SETTINGS)}"
                )
            monitor[key] = reader.checked(MONITOR_SETTINGS[key], value, f"monitor.{key}")
        modes = reader.list(data, "modes")
        if not modes:
            reader.fail("modes", "expected at least one mode")
        modes = tuple(_mode_from_dict(m, reader, f"modes[{i}]") for i, m in enumerate(modes))
        names = [mode.name for mode in modes]
        for index, name in enumerate(names):
            if name in names[:index]:
                reader.fail(f"modes[{index}].name", f"{name!r} is the name of an earlier mode too")
        return cls(modes=modes, pose_kind=pose_kind, monitor=monitor)


def trajectory_at_spacing(
    poses: NDArray[np.float64], keypoints: NDArray[np.float64], *, spacing: float = TRAJECTORY_SPACING
) -> NDArray[np.intp]:
    """Indices of the demonstrated poses to store: the first, then each one where a keypoint has
    moved ``spacing`` [m] from the last kept pose, and the last.

    Parameters
    ----------
    poses : (N, 4, 4) object in base frame [m]
    keypoints : (K, 3) object frame [m] (the origin alone for a position-only object)
    spacing : [m]

    Returns
    -------
    (M,) increasing indices into ``poses``, M <= N
    """
    if len(poses) <= 2:
        return np.arange(len(poses))
    points = np.einsum("nij,kj->nki", poses[:, :3, :3], keypoints) + poses[:, None, :3, 3]
    kept, last, n = [0], 0, len(points)
    start, block = 1, 64
    while start < n:  # the next pose far enough from the last kept one, in growing blocks
        stop = min(n, start + block)
        moved = np.linalg.norm(points[start:stop] - points[last], axis=-1).max(axis=-1)
        far = np.flatnonzero(moved >= spacing)
        if far.size:
            last = start + int(far[0])
            kept.append(last)
            start, block = last + 1, 64
        else:
            start, block = stop, 2 * block
    if kept[-1] != n - 1:
        kept.append(n - 1)
    return np.asarray(kept)


def _mode_to_dict(mode: Mode) -> dict[str, Any]:
    return {
        "name": mode.name,
        "constraint": {
            "type": mode.constraint_type,
            "params": {k: np.asarray(v).tolist() for k, v in mode.params.items()},
        },
        "fit": _jsonable(mode.fit),
        "trajectory": {
            "t": np.asarray(mode.trajectory_t).tolist(),
            "poses": np.round(np.asarray(mode.trajectory_poses), 9).tolist(),
        },
    }


def _jsonable(value: Any) -> Any:
    if isinstance(value, dict):
        return {k: _jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple, np.ndarray)):
        return np.asarray(value).tolist()
    if isinstance(value, (np.floating, np.integer, np.bool_)):
        return value.item()
    return value


def _mode_from_dict(data: Any, reader: _Reader, where: str) -> Mode:
    if not isinstance(data, dict):
        reader.fail(where, "expected an object")
    name = data.get("name")
    if not isinstance(name, str) or not name:
        reader.fail(f"{where}.name", "expected a non-empty string")
    constraint = reader.mapping(data, "constraint", where=where)
    kind = constraint.get("type")
    if not isinstance(kind, str) or kind not in CONSTRAINT_TYPES:
        known = ", ".join(CONSTRAINT_TYPES)
        reader.fail(f"{where}.constraint.type", f"expected one of {known}, got {kind!r}")
    cls = CONSTRAINT_TYPES[kind]
    raw = reader.mapping(constraint, "params", where=f"{where}.constraint")
    for key in raw:
        if key not in {p.name for p in cls.params}:
            reader.fail(f"{where}.constraint.params.{key}", f"a '{kind}' constraint has no such parameter")
    arrays = {
        p.name: reader.array(raw.get(p.name), f"{where}.constraint.params.{p.name}", (p.size,))
        for p in cls.params
    }
    try:
        params = check_params(cls, arrays)
    except ValueError as error:
        field_name, _, what = str(error).partition(": ")
        reader.fail(f"{where}.constraint.params.{field_name}", what)
    fit = _fit_from_dict(reader.mapping(data, "fit", where=where), cls, reader, f"{where}.fit")
    trajectory = reader.mapping(data, "trajectory", where=where)
    t = reader.array(trajectory.get("t"), f"{where}.trajectory.t", (-1,))
    if len(t) and np.any(np.diff(t) < 0):
        reader.fail(f"{where}.trajectory.t", "expected times in increasing order")
    poses = reader.array(trajectory.get("poses"), f"{where}.trajectory.poses", (len(t), 4, 4))
    try:
        poses = check_poses(poses, name="poses", tol=1e-6)
    except ValueError as error:
        reader.fail(f"{where}.trajectory.poses", str(error).partition(": ")[2])
    return Mode(name, kind, params, fit, t, poses)


def _fit_from_dict(fit: dict[str, Any], cls: type[Constraint], reader: _Reader, where: str) -> dict[str, Any]:
    out = dict(fit)
    for key, (kind, required) in FIT_FIELDS.items():
        if key not in fit:
            if required:
                reader.fail(f"{where}.{key}", "missing")
            continue
        value = fit[key]
        if kind == "bool" and not isinstance(value, bool):
            reader.fail(f"{where}.{key}", f"expected true or false, got {checks.short(value)}")
        elif kind == "str" and not isinstance(value, str):
            reader.fail(f"{where}.{key}", f"expected a string, got {checks.short(value)}")
        elif kind == "count":
            out[key] = reader.checked(checks.count, value, f"{where}.{key}")
        elif kind == "length":
            out[key] = reader.checked(checks.non_negative, value, f"{where}.{key}")
    per_demo = reader.mapping(fit, "per_demo", where=where, required=False)
    for key, value in per_demo.items():
        if key not in cls.nuisance:
            has = ", ".join(cls.nuisance) or "none"
            reader.fail(
                f"{where}.per_demo.{key}", f"no per-demonstration '{key}' in a '{cls.type}' (has {has})"
            )
        values = reader.array(value, f"{where}.per_demo.{key}", (-1,))
        if len(values) < 2 or np.any(values < 0):
            reader.fail(
                f"{where}.per_demo.{key}", "expected two or more lengths >= 0 [m], one per demonstration"
            )
        out["per_demo"] = {**out.get("per_demo", {}), key: values.tolist()}
    covariance = reader.mapping(fit, "covariance", where=where, required=False)
    sizes = {p.name: p.size for p in cls.params}
    for key, value in covariance.items():
        if key not in sizes:
            reader.fail(f"{where}.covariance.{key}", f"a '{cls.type}' constraint has no such parameter")
        matrix = reader.array(value, f"{where}.covariance.{key}", (sizes[key], sizes[key]))
        if not np.allclose(matrix, matrix.T, rtol=1e-6, atol=0.0) or np.any(np.diag(matrix) < 0):
            reader.fail(f"{where}.covariance.{key}", "expected a symmetric matrix with a diagonal >= 0")
    return out


@dataclass(frozen=True)
class _Reader:
    """Field checks that name the file and the field in their error."""

    source: str

    def fail(self, where: str, what: str) -> None:
        location = f"{self.source}: field '{where}'" if where else self.source
        msg = f"{location}: {what}"
        raise ModelFormatError(msg)

    def mapping(
        self, data: dict[str, Any], key: str, *, where: str = "", required: bool = True
    ) -> dict[str, Any]:
        name = f"{where}.{key}" if where else key
        if key not in data:
            if required:
                self.fail(name, "missing")
            return {}
        if not isinstance(data[key], dict):
            self.fail(name, "expected an object")
        return data[key]

    def list(self, data: dict[str, Any], key: str) -> list[Any]:
        if not isinstance(data.get(key), list):
            self.fail(key, "expected a list")
        return data[key]

    def checked(self, check: Any, value: Any, where: str) -> Any:
        """``check(where, value)`` from :mod:`contactlearn.checks`, its ValueError as this file's."""
        try:
            return check(where, value)
        except ValueError as error:
            self.fail(where, str(error).partition(": ")[2])

    def array(self, value: Any, where: str, shape: tuple[int, ...]) -> NDArray[np.float64]:
        if value is None:
            self.fail(where, "missing")
        try:
            array = checks.real_array(value)
        except ValueError as error:
            self.fail(where, str(error))
        if shape == (1,) and array.shape == ():
            array = array.reshape(1)
        matches = array.ndim == len(shape) and all(
            s in (-1, n) for s, n in zip(shape, array.shape, strict=True)
        )
        if not matches:
            wanted = str(shape).replace("-1", "N")
            self.fail(where, f"expected shape {wanted}, got {array.shape}")
        if not np.all(np.isfinite(array)):
            self.fail(where, "expected finite numbers, got NaN or Inf")
        return array
