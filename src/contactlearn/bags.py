"""Recordings: ROS 1 bags and ROS 2 bags (sqlite3, MCAP) read with ``rosbags``, no ROS install.

:func:`read_wrench_recording` returns the F/T sensor's wrench stream together with the TCP pose
from ``/tf`` (and ``/tf_static``), interpolated to the wrench stamps, as a
:class:`WrenchRecording`; :func:`read_tcp_poses` the TCP pose alone at given stamps (a camera's
images); :func:`load_object_to_tcp` reads the object-to-TCP transform that turns
the TCP pose into the object pose; :func:`replay_recording` runs the contact monitor over a
recording, sample by sample, as it would have run online.

Frames and times
----------------
- The TCP pose ``T_tcp_in_base`` is the tf transform from ``base_frame`` to ``tcp_frame``
  (default ``base`` -> ``tool0_controller``, what the UR driver publishes). When no direct
  transform exists, the chain through the tf tree is composed (e.g. base -> base_link -> tool0),
  each dynamic link interpolated on its own: position linearly, rotation by SLERP.
- The wrench is taken as measured at the TCP origin in TCP axes, the paper's assumption (a flange
  F/T sensor whose frame is the TCP; in the UR recordings the ``WrenchStamped`` header says
  ``tool0_controller``). If the sensor frame differs and is in tf, pass it as ``sensor_frame``:
  the wrench is then moved to the TCP with the sensor-to-TCP transform, taken as rigid (looked up
  at the first wrench stamp).
- Times are header stamps; a zero stamp falls back to the time the message was recorded. Wrench
  samples outside the time span of the tf chain are dropped and counted (``n_dropped``).
"""

from __future__ import annotations

import warnings
from collections import deque
from collections.abc import Iterable, Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray
from rosbags.highlevel import AnyReader
from rosbags.interfaces import Connection
from rosbags.typesys import Stores, get_typestore
from scipy.spatial.transform import Rotation, Slerp

from . import checks
from .errors import BagFormatError, ContactLearnError
from .fileio import read_json, write_text_atomic
from .geometry import (
    check_pose,
    invert_pose,
    pose_from_rotation_translation,
    wrench_adjoint,
    wrench_tcp_to_object,
)
from .model import TaskModel

Array = NDArray[np.float64]

WRENCH_TYPE = "geometry_msgs/msg/WrenchStamped"
TF_TYPE = "tf2_msgs/msg/TFMessage"
_NS = 1e-9


@dataclass(frozen=True)
class WrenchRecording:
    """A wrench stream with the TCP pose at each wrench stamp.

    Attributes
    ----------
    path : str
        The bag read.
    t : (N,) [s]
        Wrench stamps relative to ``t0_ns``, increasing.
    t0_ns : int
        ROS time [ns] of the first kept wrench sample.
    wrench_tcp : (N, 6) [N, N m]
        Wrench at the TCP origin, TCP axes.
    T_tcp_in_base : (N, 4, 4)
        TCP pose in the base frame [m], interpolated to ``t``.
    base_frame, tcp_frame : str
        The tf frames of ``T_tcp_in_base``.
    wrench_frame : str
        ``frame_id`` of the first wrench message header (what the sensor driver said).
    sensor_frame : str
        The frame the wrench was taken to be measured in (``tcp_frame`` unless asked otherwise).
    n_dropped : int
        Wrench messages outside the tf time span, not in the arrays.
    """

    path: str
    t: Array
    t0_ns: int
    wrench_tcp: Array
    T_tcp_in_base: Array
    base_frame: str
    tcp_frame: str
    wrench_frame: str
    sensor_frame: str
    n_dropped: int

    def __len__(self) -> int:
        return len(self.t)


# --- public entry points ---------------------------------------------------------------------


def read_wrench_recording(
    path: str | Path,
    *,
    wrench_topic: str = "/wrench",
    tf_topic: str = "/tf",
    tf_static_topic: str = "/tf_static",
    base_frame: str = "base",
    tcp_frame: str = "tool0_controller",
    sensor_frame: str | None = None,
) -> WrenchRecording:
    """Read a wrench topic and the TCP pose from tf, aligned at the wrench stamps.

    Parameters
    ----------
    path : str or Path
        A ROS 1 ``.bag`` file, a ROS 2 bag directory (sqlite3 or MCAP storage), or a single
        ``.db3`` / ``.mcap`` file.
    wrench_topic : str
        Topic of ``geometry_msgs/WrenchStamped`` messages.
    tf_topic, tf_static_topic : str
        Topics of ``tf2_msgs/TFMessage``: sampled transforms, and constant ones. Either may be
        absent from the bag, not both.
    base_frame, tcp_frame : str
        tf frames of the TCP pose: ``T_tcp_in_base`` maps TCP coordinates to base coordinates.
    sensor_frame : str, optional
        tf frame in which the wrench is measured, if it is not ``tcp_frame``. Without it, a
        wrench header naming another frame gives a warning (the wrench is still taken as at the
        TCP, the paper's assumption).

    Returns
    -------
    WrenchRecording

    Raises
    ------
    BagFormatError
        The bag cannot be read, lacks the topics or frames, or has no wrench sample within the
        time span of the tf chain. The message names the bag and lists what it has.
    """
    path = Path(path)
    with _open_bag(path) as reader:
        wrench_conns = _connections(reader, path, [wrench_topic], WRENCH_TYPE)
        tf_topics = _present(reader, path, [tf_topic, tf_static_topic])
        tf_conns = _connections(reader, path, tf_topics, TF_TYPE)
        stamps, wrench, wrench_frame = _read_wrenches(reader, wrench_conns, path, wrench_topic)
        tf = _TfTree.from_messages(_deserialized(reader, tf_conns, path), static_topic=tf_static_topic)
    T_tcp, inside = tf.lookup(base_frame, tcp_frame, stamps, where=path)
    stamps, wrench, T_tcp = stamps[inside], wrench[inside], T_tcp[inside]
    if len(stamps) == 0:
        span = f"the tf time span of {base_frame} -> {tcp_frame}"
        msg = f"{path}: no {wrench_topic} message within {span}"
        raise BagFormatError(msg)
    if sensor_frame is not None and sensor_frame != tcp_frame:
        T_sensor_in_tcp, _ = tf.lookup(tcp_frame, sensor_frame, stamps[:1], where=path)
        wrench = wrench @ wrench_adjoint(T_sensor_in_tcp[0]).T
    elif wrench_frame not in ("", _frame(tcp_frame)):
        msg = (
            f"{path}: {wrench_topic} says frame {wrench_frame!r}, taken as the TCP frame "
            f"{_frame(tcp_frame)!r}; give sensor_frame to move the wrench from it to the TCP"
        )
        warnings.warn(msg, stacklevel=2)
    return WrenchRecording(
        path=str(path),
        t=(stamps - stamps[0]) * _NS,
        t0_ns=int(stamps[0]),
        wrench_tcp=wrench,
        T_tcp_in_base=T_tcp,
        base_frame=_frame(base_frame),
        tcp_frame=_frame(tcp_frame),
        wrench_frame=wrench_frame,
        sensor_frame=_frame(sensor_frame or tcp_frame),
        n_dropped=int(np.count_nonzero(~inside)),
    )


def read_tcp_poses(
    path: str | Path,
    stamps_ns: Sequence[int],
    *,
    tf_topic: str = "/tf",
    tf_static_topic: str = "/tf_static",
    base_frame: str = "base",
    tcp_frame: str = "tool0_controller",
) -> tuple[Array, NDArray[np.bool_]]:
    """The TCP pose from a recording's tf at given times (e.g. the stamps of camera images).

    Parameters
    ----------
    path : a ROS 1 ``.bag``, a ROS 2 bag directory, or a ``.db3`` / ``.mcap`` file
    stamps_ns : (N,) ROS times [ns]
    tf_topic, tf_static_topic, base_frame, tcp_frame : as :func:`read_wrench_recording`

    Returns
    -------
    T_tcp_in_base : (N, 4, 4) [m], interpolated (position linearly, rotation by SLERP)
    inside : (N,) bool, whether each stamp lies within the tf chain's time span
    """
    path = Path(path)
    stamps = np.asarray(stamps_ns, dtype=np.int64)
    with _open_bag(path) as reader:
        topics = _present(reader, path, [tf_topic, tf_static_topic])
        connections = _connections(reader, path, topics, TF_TYPE)
        tf = _TfTree.from_messages(_deserialized(reader, connections, path), static_topic=tf_static_topic)
    return tf.lookup(base_frame, tcp_frame, stamps, where=path)


def load_object_to_tcp(spec: str | Path) -> Array:
    """Load ``T_object_in_tcp`` from ``FILE.json`` or ``FILE.json:KEY``.

    The file holds either one 4x4 nested list, or a dict of them by object name (the format of
    ``object_to_tcp.json``: ``T_object_in_base = T_tcp_in_base @ T``); a dict needs a KEY.

    Parameters
    ----------
    spec : str or Path
        ``path`` or ``path:key``. A path that exists as given is never split at a colon.

    Returns
    -------
    (4, 4) object pose in the TCP frame [m]

    Raises
    ------
    ContactLearnError
        Unreadable file, missing key (the message lists the keys), or not a valid transform.
    """
    path, key = _split_spec(str(spec))
    content = read_json(path, ContactLearnError, what="an object-to-TCP JSON file")
    name = f"{path}:{key}" if key is not None else path
    if isinstance(content, dict):
        if key not in content:
            wanted = "a key (FILE.json:KEY)" if key is None else f"key {key!r}"
            keys = sorted(content)
            listing = ", ".join(map(repr, keys[:20]))
            listing += f", ... ({len(keys)} keys)" if len(keys) > 20 else ""
            msg = f"{path}: expected {wanted}, the file has keys [{listing}]"
            raise ContactLearnError(msg)
        content = content[key]
    elif key is not None:
        msg = f"{path}: key {key!r} given, but the file holds a single transform, not a dict"
        raise ContactLearnError(msg)
    try:
        return check_pose(checks.real_array(content), name=name)
    except ValueError as error:
        msg = f"{name}: {str(error).removeprefix(name + ': ')}"
        raise ContactLearnError(msg) from None


# --- opening and topics ----------------------------------------------------------------------


@contextmanager
def _open_bag(path: Path) -> Iterator[AnyReader]:
    if not path.exists():
        msg = f"{path}: no such bag"
        raise BagFormatError(msg)
    try:
        reader = AnyReader([path], default_typestore=get_typestore(Stores.LATEST))
        reader.open()
    except Exception as error:  # rosbags raises what its parsers meet in a damaged file
        msg = f"{path}: cannot read as a ROS 1 or ROS 2 bag ({_reason(error)})"
        raise BagFormatError(msg) from None
    try:
        yield reader
    finally:
        try:
            reader.close()
        except Exception:  # closing a damaged bag must not hide why reading it failed
            pass


def _reason(error: Exception) -> str:
    text = str(error).strip().splitlines()[0] if str(error).strip() else ""
    return f"{type(error).__name__}: {text}" if text else type(error).__name__


def _topic_listing(reader: AnyReader) -> str:
    return ", ".join(f"{name} ({info.msgtype})" for name, info in reader.topics.items())


def _present(reader: AnyReader, path: Path, topics: Sequence[str]) -> list[str]:
    present = [topic for topic in topics if topic in reader.topics]
    if not present:
        msg = f"{path}: no tf topic ({' or '.join(topics)}); topics in the bag: "
        raise BagFormatError(msg + _topic_listing(reader))
    return present


def _connections(reader: AnyReader, path: Path, topics: Sequence[str], msgtype: str) -> list[Connection]:
    for topic in topics:
        info = reader.topics.get(topic)
        if info is None or info.msgtype != msgtype:
            found = "missing" if info is None else f"of type {info.msgtype}"
            msg = f"{path}: topic {topic} ({msgtype}) {found}; topics in the bag: "
            raise BagFormatError(msg + _topic_listing(reader))
    return [conn for conn in reader.connections if conn.topic in topics]


def _deserialized(
    reader: AnyReader, connections: Sequence[Connection], path: Path
) -> Iterable[tuple[str, int, Any]]:
    """(topic, receive time [ns], message) of the connections, in receive order.

    A damaged body (the index intact) is a BagFormatError: rosbags meets it as any of
    ReaderError, AssertionError, KeyError, struct or sqlite errors, so all are caught here,
    around the library's calls only.
    """
    messages = reader.messages(connections=connections)
    while True:
        try:
            item = next(messages, None)
            if item is None:
                return
            conn, log_time, raw = item
            message = reader.deserialize(raw, conn.msgtype)
        except Exception as error:
            msg = f"{path}: damaged bag: cannot read its messages ({_reason(error)})"
            raise BagFormatError(msg) from None
        yield conn.topic, log_time, message


def _stamp_ns(header: Any, log_time: int) -> int:
    stamp = header.stamp.sec * 1_000_000_000 + header.stamp.nanosec
    return stamp if stamp != 0 else log_time


def _frame(name: str) -> str:
    return name.lstrip("/")


def _read_wrenches(
    reader: AnyReader, connections: Sequence[Connection], path: Path, topic: str
) -> tuple[NDArray[np.int64], Array, str]:
    stamps, rows, frames = [], [], []
    for _, log_time, msg in _deserialized(reader, connections, path):
        f, tau = msg.wrench.force, msg.wrench.torque
        stamps.append(_stamp_ns(msg.header, log_time))
        rows.append((f.x, f.y, f.z, tau.x, tau.y, tau.z))
        frames.append(msg.header.frame_id)
    if not rows:
        msg = f"{path}: topic {topic} has no messages"
        raise BagFormatError(msg)
    order = np.argsort(stamps, kind="stable")
    return np.asarray(stamps, dtype=np.int64)[order], np.asarray(rows)[order], _frame(frames[0])


def _split_spec(spec: str) -> tuple[str, str | None]:
    path, sep, key = spec.rpartition(":")
    if not sep or Path(spec).exists() or not path:
        return spec, None
    return path, key


# --- tf tree ---------------------------------------------------------------------------------


@dataclass(frozen=True)
class _Link:
    """One parent -> child transform: constant (static) or sampled over time."""

    stamps: NDArray[np.int64]  # (K,) [ns]; empty for a static link
    translations: Array  # (K, 3) [m], or (1, 3) for a static link
    rotations: Rotation  # K rotations, or 1 for a static link

    @property
    def static(self) -> bool:
        return len(self.stamps) == 0

    def at(self, stamps: NDArray[np.int64]) -> tuple[Array, NDArray[np.bool_]]:
        """Child pose in parent (N, 4, 4) at the stamps, and which stamps lie in the span."""
        n = len(stamps)
        if self.static:
            T = pose_from_rotation_translation(self.rotations.as_matrix()[0], self.translations[0])
            return np.broadcast_to(T, (n, 4, 4)), np.ones(n, dtype=bool)
        inside = (stamps >= self.stamps[0]) & (stamps <= self.stamps[-1])
        if len(self.stamps) == 1:
            R, p = self.rotations.as_matrix()[[0] * n], np.repeat(self.translations, n, axis=0)
            return pose_from_rotation_translation(R, p), inside
        times = (self.stamps - self.stamps[0]) * _NS
        query = np.clip((stamps - self.stamps[0]) * _NS, times[0], times[-1])
        p = np.column_stack([np.interp(query, times, self.translations[:, k]) for k in range(3)])
        R = Slerp(times, self.rotations)(query).as_matrix()
        return pose_from_rotation_translation(R, p), inside


class _TfTree:
    """The tf graph of a recording: links by (parent, child), looked up along chains."""

    def __init__(self, links: dict[tuple[str, str], _Link]) -> None:
        self.links = links
        self.neighbours: dict[str, set[str]] = {}
        for parent, child in links:
            self.neighbours.setdefault(parent, set()).add(child)
            self.neighbours.setdefault(child, set()).add(parent)

    @classmethod
    def from_messages(cls, messages: Iterable[tuple[str, int, Any]], *, static_topic: str) -> _TfTree:
        """Links from (topic, receive time [ns], TFMessage); those on ``static_topic`` constant."""
        samples: dict[tuple[str, str], list[tuple[int, tuple[float, ...], tuple[float, ...]]]]
        samples, static, bad = {}, set(), {}
        for topic, log_time, msg in messages:
            for tr in msg.transforms:
                key = (_frame(tr.header.frame_id), _frame(tr.child_frame_id))
                p, q = tr.transform.translation, tr.transform.rotation
                translation, quat = (p.x, p.y, p.z), (q.x, q.y, q.z, q.w)
                norm = float(np.linalg.norm(quat))
                if not (np.all(np.isfinite(translation)) and np.isfinite(norm) and norm > 1e-6):
                    bad[key] = bad.get(key, 0) + 1
                    continue
                stamp = _stamp_ns(tr.header, log_time)
                samples.setdefault(key, []).append((stamp, translation, quat))
                if topic == static_topic:
                    static.add(key)
        for (parent, child), count in bad.items():
            msg = (
                f"dropped {count} tf samples {parent} -> {child}: zero or non-finite rotation or translation"
            )
            warnings.warn(msg, stacklevel=3)
        return cls({key: _make_link(rows, key in static) for key, rows in samples.items()})

    def chain(self, parent: str, child: str) -> list[tuple[str, str]] | None:
        """Frames from parent to child, as (from, to) steps; None when not connected."""
        previous: dict[str, str] = {parent: parent}
        queue = deque([parent])
        while queue:
            frame = queue.popleft()
            if frame == child:
                steps, node = [], child
                while node != parent:
                    steps.append((previous[node], node))
                    node = previous[node]
                return steps[::-1]
            for nxt in sorted(self.neighbours.get(frame, ())):
                if nxt not in previous:
                    previous[nxt] = frame
                    queue.append(nxt)
        return None

    def lookup(
        self, parent: str, child: str, stamps: NDArray[np.int64], *, where: Path
    ) -> tuple[Array, NDArray[np.bool_]]:
        """Child pose in parent (N, 4, 4) at the stamps [ns], and which stamps the chain spans."""
        parent, child = _frame(parent), _frame(child)
        steps = self.chain(parent, child)
        if steps is None:
            frames = ", ".join(sorted(self.neighbours)) or "none"
            msg = f"{where}: no tf chain from {parent!r} to {child!r}; tf frames in the bag: "
            raise BagFormatError(msg + frames)
        T = np.broadcast_to(np.eye(4), (len(stamps), 4, 4))
        inside = np.ones(len(stamps), dtype=bool)
        for a, b in steps:
            if (a, b) in self.links:
                step, ok = self.links[(a, b)].at(stamps)
            else:
                step, ok = self.links[(b, a)].at(stamps)
                step = invert_pose(step)
            T, inside = T @ step, inside & ok
        return T, inside


def _make_link(rows: list[tuple[int, tuple[float, ...], tuple[float, ...]]], static: bool) -> _Link:
    stamps = np.asarray([row[0] for row in rows], dtype=np.int64)
    translations = np.asarray([row[1] for row in rows])
    quats = np.asarray([row[2] for row in rows])
    if static:
        return _Link(np.zeros(0, dtype=np.int64), translations[-1:], Rotation.from_quat(quats[-1:]))
    stamps, first = np.unique(stamps, return_index=True)  # sorted; duplicates keep the first
    return _Link(stamps, translations[first], Rotation.from_quat(quats[first]))


# --- replay through the contact monitor ------------------------------------------------------


@dataclass(frozen=True)
class Replay:
    """The contact monitor's output over a recording, one entry per wrench sample.

    Attributes
    ----------
    t : (N,) [s]
        Wrench stamps from the first kept sample.
    mode_names : tuple of str
        The modes that have a residual, in model order (columns of ``residuals``); the monitor
        gives the free-space mode the residual ``||f||``.
    mode_types : tuple of str
        Their constraint types (``free``, ``radius``, ...).
    mode : (N,) str ndarray
        Detected mode per sample.
    residuals : (N, M) [N]
        Residual per mode in ``mode_names``.
    valid, ambiguous : (N,) bool
        Sample accepted by the monitor; two candidate force subspaces nearly parallel.
    angle_deg : (N,) [deg]
        The monitor's angle between the candidates' force subspaces (NaN where it gives none).
    wrench_object : (N, 6) [N, N m]
        Wrench at the object origin, base axes, as fed to the monitor.
    force_threshold : float [N]
        Free-space threshold the monitor used.
    source : str
        The bag replayed.
    """

    t: Array
    mode_names: tuple[str, ...]
    mode_types: tuple[str, ...]
    mode: NDArray[np.str_]
    residuals: Array
    valid: NDArray[np.bool_]
    ambiguous: NDArray[np.bool_]
    angle_deg: Array
    wrench_object: Array
    force_threshold: float
    source: str

    @property
    def mode_shares(self) -> dict[str, float]:
        """Fraction of samples per detected mode, in order of first detection."""
        return {name: float(np.mean(self.mode == name)) for name in dict.fromkeys(self.mode)}

    @property
    def columns(self) -> list[str]:
        """CSV header: ``t, mode, residual_<mode>..., valid, ambiguous, angle_deg``."""
        residuals = [f"residual_{name}" for name in self.mode_names]
        return ["t", "mode", *residuals, "valid", "ambiguous", "angle_deg"]


def replay_recording(
    recording: WrenchRecording,
    model: TaskModel,
    T_object_in_tcp: Array,
    *,
    force_threshold: float | None = None,
    window: int | None = None,
) -> Replay:
    """Run the online loop's monitor (:class:`~contactlearn.online.OnlineLoop`, as the ROS node
    runs it) over a recording, sample by sample, with its stamps.

    Parameters
    ----------
    recording : WrenchRecording
    model : TaskModel
    T_object_in_tcp : (4, 4)
        Object pose in the TCP frame [m]: ``T_object_in_base = T_tcp_in_base @ T_object_in_tcp``.
    force_threshold : float, optional [N]
        Free-space threshold; the model's when None.
    window : int, optional
        Free-space window [samples]; the model's when None.

    Returns
    -------
    Replay
        A refused sample (NaN, a clock jump, ...) reads as free space, as the node falls back.
    """
    from .online import OnlineLoop, OnlineSettings

    settings = OnlineSettings.for_model(model).replace(force_threshold=force_threshold, window=window)
    loop = OnlineLoop(model, T_object_in_tcp, settings, control=False)
    samples = zip(recording.t.tolist(), recording.T_tcp_in_base, recording.wrench_tcp, strict=True)
    outputs = [loop.step(t, T_tcp, wrench) for t, T_tcp, wrench in samples]
    estimates = [out.estimate for out in outputs]
    types = {mode.name: mode.constraint_type for mode in model.modes}
    return Replay(
        t=recording.t,
        mode_names=tuple(model.mode_names),
        mode_types=tuple(types[name] for name in model.mode_names),
        mode=np.array([out.mode for out in outputs], dtype=str),
        residuals=np.array([out.residuals for out in outputs]),
        valid=np.array([out.valid for out in outputs], dtype=bool),
        ambiguous=np.array(
            [est.ambiguous and out.valid for out, est in zip(outputs, estimates, strict=True)], dtype=bool
        ),
        angle_deg=np.degrees([est.angle for est in estimates]),
        wrench_object=wrench_tcp_to_object(recording.wrench_tcp, recording.T_tcp_in_base, T_object_in_tcp),
        force_threshold=settings.force_threshold,
        source=recording.path,
    )


def write_replay_csv(path: str | Path, replay: Replay) -> None:
    """Write one row per wrench sample (columns :attr:`Replay.columns`), via a temp file."""
    lines = [",".join(replay.columns)]
    for i, t in enumerate(replay.t):
        fields = [f"{t:.6f}", str(replay.mode[i]), *(f"{r:.6g}" for r in replay.residuals[i])]
        fields += [str(int(replay.valid[i])), str(int(replay.ambiguous[i]))]
        fields.append(f"{replay.angle_deg[i]:.3f}")
        lines.append(",".join(fields))
    write_text_atomic(Path(path), "\n".join(lines) + "\n")
