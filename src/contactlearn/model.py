"""The task model: one fitted constraint and one demonstrated trajectory per contact mode.

Stored as versioned JSON (``"format": "contactlearn.task"``, ``"version": 1``), never pickle.
Loading checks every field and raises :class:`~contactlearn.errors.ModelFormatError` naming the
file and the field.
"""

from __future__ import annotations

import json
import math
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .constraints import CONSTRAINT_TYPES, Constraint
from .errors import ModelFormatError
from .fileio import write_text_atomic
from .keypoints import PoseKind

FORMAT = "contactlearn.task"
VERSION = 1

#: The paper's online settings for the cable task, used when a model states none.
DEFAULT_MONITOR = {"force_threshold": 6.0, "window": 8}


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
        """Write the model as JSON, atomically (temp file in the same folder, then rename)."""
        write_text_atomic(Path(path), json.dumps(self.to_dict(), indent=1) + "\n")

    @classmethod
    def load(cls, path: str | os.PathLike[str]) -> TaskModel:
        path = Path(path)
        try:
            data = json.loads(path.read_text())
        except OSError as error:
            msg = f"{path}: cannot read model file ({error.strerror})"
            raise ModelFormatError(msg) from None
        except (json.JSONDecodeError, UnicodeDecodeError) as error:
            msg = f"{path}: not a JSON task model ({error})"
            raise ModelFormatError(msg) from None
        return cls.from_dict(data, source=str(path))

    @classmethod
    def from_dict(cls, data: Any, *, source: str = "model") -> TaskModel:
        reader = _Reader(source)
        if not isinstance(data, dict):
            reader.fail("", "expected a JSON object")
        if data.get("format") != FORMAT:
            reader.fail("format", f"expected {FORMAT!r}, got {data.get('format')!r}")
        version = data.get("version")
        if not isinstance(version, int) or version < 1:
            reader.fail("version", f"expected a positive integer, got {version!r}")
        if version > VERSION:
            reader.fail("version", f"{version} is newer than this contactlearn reads ({VERSION})")
        pose_kind = data.get("pose_kind")
        if pose_kind not in ("position", "pose"):
            reader.fail("pose_kind", f"expected 'position' or 'pose', got {pose_kind!r}")
        monitor = {**DEFAULT_MONITOR, **reader.mapping(data, "monitor", required=False)}
        for key, value in monitor.items():
            reader.number(value, f"monitor.{key}")
        modes = reader.list(data, "modes")
        if not modes:
            reader.fail("modes", "expected at least one mode")
        return cls(
            modes=tuple(_mode_from_dict(m, reader, f"modes[{i}]") for i, m in enumerate(modes)),
            pose_kind=pose_kind,
            monitor=monitor,
        )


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
    if kind not in CONSTRAINT_TYPES:
        known = ", ".join(CONSTRAINT_TYPES)
        reader.fail(f"{where}.constraint.type", f"expected one of {known}, got {kind!r}")
    cls = CONSTRAINT_TYPES[kind]
    raw = reader.mapping(constraint, "params", where=f"{where}.constraint")
    params = {
        p.name: reader.array(raw.get(p.name), f"{where}.constraint.params.{p.name}", (p.size,))
        for p in cls.params
    }
    params = {k: (v.reshape(()) if v.size == 1 else v) for k, v in params.items()}
    fit = reader.mapping(data, "fit", where=where)
    trajectory = reader.mapping(data, "trajectory", where=where)
    t = reader.array(trajectory.get("t"), f"{where}.trajectory.t", (-1,))
    poses = reader.array(trajectory.get("poses"), f"{where}.trajectory.poses", (len(t), 4, 4))
    return Mode(name, kind, params, fit, t, poses)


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

    def number(self, value: Any, where: str) -> float:
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
            self.fail(where, f"expected a finite number, got {value!r}")
        return float(value)

    def array(self, value: Any, where: str, shape: tuple[int, ...]) -> NDArray[np.float64]:
        if value is None:
            self.fail(where, "missing")
        try:
            array = np.asarray(value, dtype=np.float64)
        except (TypeError, ValueError):
            self.fail(where, "expected numbers")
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
