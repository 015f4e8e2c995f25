"""Bag reading: ROS 1 and ROS 2 (sqlite3, MCAP) bags written here, with known wrench and tf."""

from __future__ import annotations

import json
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pytest
from conftest import shared_data_dir
from rosbags.rosbag1 import Writer as Writer1
from rosbags.rosbag2 import StoragePlugin
from rosbags.rosbag2 import Writer as Writer2
from rosbags.typesys import Stores, get_types_from_msg, get_typestore
from scipy.spatial.transform import Rotation

from contactlearn.bags import load_object_to_tcp, read_wrench_recording
from contactlearn.errors import BagFormatError, ContactLearnError
from contactlearn.geometry import pose_from_rotation_translation

KINDS = ("ros1", "sqlite3", "mcap")
WRENCH, TF = "geometry_msgs/msg/WrenchStamped", "tf2_msgs/msg/TFMessage"
S = 1_000_000_000  # ns per second
T0 = 1_700_000_000 * S  # an absolute ROS time


# --- writing bags ----------------------------------------------------------------------------


@dataclass
class BagContent:
    """Messages to write: wrench rows (stamp, receive time, frame, wrench (6,)), tf messages
    (receive time, [(stamp, parent, child, T (4, 4))]) on /tf and on /tf_static."""

    wrenches: list[tuple[int, int, str, np.ndarray]] = field(default_factory=list)
    tf: list[tuple[int, list[tuple[int, str, str, np.ndarray]]]] = field(default_factory=list)
    tf_static: list[tuple[int, list[tuple[int, str, str, np.ndarray]]]] = field(default_factory=list)
    wrench_topic: str = "/wrench"
    #: More messages: (receive time, topic, message type, message built with the bag's store).
    extra: list[tuple[int, str, str, object]] = field(default_factory=list)


def bag_store(kind: str):
    """The type store the bags of ``kind`` are written with."""
    store = get_typestore(Stores.ROS1_NOETIC if kind == "ros1" else Stores.ROS2_HUMBLE)
    if TF not in store.types:  # the ROS 1 store lacks tf2_msgs
        store.register(get_types_from_msg("geometry_msgs/TransformStamped[] transforms", TF))
    return store


def write_bag(path: Path, kind: str, content: BagContent) -> Path:
    """Write ``content`` as a ROS 1 bag (``kind='ros1'``) or a ROS 2 bag (sqlite3 or mcap)."""
    ros1 = kind == "ros1"
    store = bag_store(kind)
    serialize = store.serialize_ros1 if ros1 else store.serialize_cdr
    if ros1:
        path = path.with_suffix(".bag")
        writer = Writer1(path)
    else:
        plugin = StoragePlugin.SQLITE3 if kind == "sqlite3" else StoragePlugin.MCAP
        writer = Writer2(path, version=9, storage_plugin=plugin)
    rows = [
        (log, content.wrench_topic, WRENCH, _wrench_msg(store, stamp, frame, w))
        for stamp, log, frame, w in content.wrenches
    ]
    rows += [(log, "/tf", TF, _tf_msg(store, trs)) for log, trs in content.tf]
    rows += [(log, "/tf_static", TF, _tf_msg(store, trs)) for log, trs in content.tf_static]
    rows += content.extra
    with writer:
        conns: dict[str, object] = {}
        for log, topic, msgtype, msg in sorted(rows, key=lambda row: row[0]):
            if topic not in conns:
                conns[topic] = writer.add_connection(topic, msgtype, typestore=store)
            writer.write(conns[topic], log, serialize(msg, msgtype))
    return path


def _time(store, stamp: int):
    return store.types["builtin_interfaces/msg/Time"](sec=stamp // S, nanosec=stamp % S)


def _header(store, stamp: int, frame: str):
    Header = store.types["std_msgs/msg/Header"]
    if "seq" in Header.__dataclass_fields__:
        return Header(seq=0, stamp=_time(store, stamp), frame_id=frame)
    return Header(stamp=_time(store, stamp), frame_id=frame)


def _wrench_msg(store, stamp: int, frame: str, w: np.ndarray):
    t = store.types
    V = t["geometry_msgs/msg/Vector3"]
    wrench = t["geometry_msgs/msg/Wrench"](force=V(*w[:3]), torque=V(*w[3:]))
    return t["geometry_msgs/msg/WrenchStamped"](header=_header(store, stamp, frame), wrench=wrench)


def _tf_msg(store, transforms: Sequence[tuple[int, str, str, np.ndarray]]):
    t = store.types
    msgs = []
    for stamp, parent, child, T in transforms:
        x, y, z, w = Rotation.from_matrix(T[:3, :3]).as_quat()
        transform = t["geometry_msgs/msg/Transform"](
            translation=t["geometry_msgs/msg/Vector3"](*T[:3, 3]),
            rotation=t["geometry_msgs/msg/Quaternion"](x=x, y=y, z=z, w=w),
        )
        msgs.append(
            t["geometry_msgs/msg/TransformStamped"](
                header=_header(store, stamp, parent), child_frame_id=child, transform=transform
            )
        )
    return t["tf2_msgs/msg/TFMessage"](transforms=msgs)


# --- known truth: a TCP on a circle, a wrench at another rate ---------------------------------

CENTER, RADIUS, OMEGA = np.array([0.4, -0.2, 0.3]), 0.1, 1.0  # [m], [m], [rad/s]
R0 = Rotation.from_euler("xyz", [np.pi, 0.0, 0.3])  # tool pointing down


def tcp_on_circle(t: np.ndarray) -> np.ndarray:
    """(N, 4, 4) TCP pose in base at times t [s]: on a horizontal circle, yawing with it."""
    angle = OMEGA * np.asarray(t)
    p = CENTER + RADIUS * np.column_stack([np.cos(angle), np.sin(angle), np.zeros_like(angle)])
    R = (Rotation.from_euler("z", angle[:, None]) * R0).as_matrix()
    return pose_from_rotation_translation(R, p)


def known_wrench(t: np.ndarray) -> np.ndarray:
    """(N, 6) [N, N m] a distinct wrench per sample."""
    t = np.asarray(t)[:, None]
    return np.hstack([np.sin(3 * t + k) * (k + 1) for k in range(6)])


TF_T = np.arange(0.0, 2.0 + 1e-9, 0.01)  # 100 Hz tf from 0 to 2 s
WRENCH_T = np.arange(-0.0993, 2.05, 0.002)  # 500 Hz wrench, starts before and ends after tf
N_INSIDE = int(np.count_nonzero((WRENCH_T >= 0.0) & (WRENCH_T <= 2.0)))


def ns(t: float) -> int:
    return T0 + round(t * S)


def circle_content(
    *, parent: str = "base", child: str = "tool0_controller", zero_stamps: Sequence[int] = ()
) -> BagContent:
    """Wrench at 500 Hz (in frame ``child``) and the TCP on the circle at 100 Hz on /tf.

    The wrench messages with indices ``zero_stamps`` have a zero header stamp; their receive time
    is their true time. All other receive times lag 3 ms behind the stamps.
    """
    content = BagContent()
    for i, (t, w) in enumerate(zip(WRENCH_T, known_wrench(WRENCH_T), strict=True)):
        stamp = 0 if i in zero_stamps else ns(t)
        log = ns(t) if i in zero_stamps else ns(t) + 3_000_000
        content.wrenches.append((stamp, log, child, w))
    for t, T in zip(TF_T, tcp_on_circle(TF_T), strict=True):
        content.tf.append((ns(t) + 1_000_000, [(ns(t), parent, child, T)]))
    return content


@pytest.fixture(params=KINDS)
def kind(request: pytest.FixtureRequest) -> str:
    return request.param


# --- reading ---------------------------------------------------------------------------------


def test_reads_wrench_and_drops_samples_outside_tf(tmp_path: Path, kind: str) -> None:
    bag = write_bag(tmp_path / "rec", kind, circle_content())
    rec = read_wrench_recording(bag)
    inside = (WRENCH_T >= 0.0) & (WRENCH_T <= 2.0)
    assert len(rec) == N_INSIDE and rec.n_dropped == len(WRENCH_T) - N_INSIDE > 0
    np.testing.assert_allclose(rec.wrench_tcp, known_wrench(WRENCH_T[inside]), atol=1e-12)
    assert rec.t0_ns == ns(WRENCH_T[inside][0])
    np.testing.assert_allclose(rec.t, WRENCH_T[inside] - WRENCH_T[inside][0], atol=1e-9)
    assert (rec.base_frame, rec.tcp_frame, rec.wrench_frame) == (
        "base",
        "tool0_controller",
        "tool0_controller",
    )


def assert_poses_close(actual: np.ndarray, truth: np.ndarray, *, pos_tol: float) -> None:
    """Rotations within 1e-7 rad, positions within ``pos_tol`` [m] (and not exactly equal)."""
    R_err = truth[:, :3, :3] @ actual[:, :3, :3].transpose(0, 2, 1)
    assert np.max(Rotation.from_matrix(R_err).magnitude()) < 1e-7
    error = np.linalg.norm(actual[:, :3, 3] - truth[:, :3, 3], axis=1)
    assert 1e-8 < np.max(error) <= pos_tol


# linear interpolation between 10 ms samples on the circle: chord error <= r (omega dt)^2 / 8
CHORD_ERROR = RADIUS * (OMEGA * 0.01) ** 2 / 8 + 1e-9


def test_tcp_pose_is_interpolated_to_wrench_stamps(tmp_path: Path, kind: str) -> None:
    bag = write_bag(tmp_path / "rec", kind, circle_content())
    rec = read_wrench_recording(bag)
    t_abs = rec.t + (rec.t0_ns - T0) / S
    # rotation: constant-rate yaw about a fixed axis, which SLERP reproduces exactly
    assert_poses_close(rec.T_tcp_in_base, tcp_on_circle(t_abs), pos_tol=CHORD_ERROR)
    # against an independent reference: np.interp between the bracketing tf samples
    positions = tcp_on_circle(TF_T)[:, :3, 3]
    reference = np.column_stack([np.interp(t_abs, TF_T, positions[:, k]) for k in range(3)])
    np.testing.assert_allclose(rec.T_tcp_in_base[:, :3, 3], reference, atol=1e-9)


def test_zero_header_stamp_falls_back_to_receive_time(tmp_path: Path) -> None:
    first_inside = int(np.argmax(WRENCH_T >= 0.0))
    zeroed = (first_inside + 10, first_inside + 11)
    bag = write_bag(tmp_path / "rec", "ros1", circle_content(zero_stamps=zeroed))
    rec = read_wrench_recording(bag)
    np.testing.assert_allclose(rec.t[10:12], WRENCH_T[list(zeroed)] - WRENCH_T[first_inside], atol=1e-9)
    np.testing.assert_allclose(rec.wrench_tcp[10:12], known_wrench(WRENCH_T[list(zeroed)]))


def _chain_content() -> tuple[BagContent, np.ndarray]:
    """tf like a UR: base_link -> base static, base_link -> tool0 dynamic; and the pose of base
    in base_link, whose inverse the chain base -> tool0 needs."""
    T_base_in_base_link = pose_from_rotation_translation(
        Rotation.from_euler("z", np.pi).as_matrix(), [0.0, 0.0, 0.05]
    )
    content = circle_content(parent="base_link", child="tool0")
    content.tf_static.append((T0, [(T0 - 5 * S, "base_link", "base", T_base_in_base_link)]))
    return content, T_base_in_base_link


def test_composes_a_tf_chain_through_static_links(tmp_path: Path, kind: str) -> None:
    content, T_base_in_base_link = _chain_content()
    bag = write_bag(tmp_path / "rec", kind, content)
    rec = read_wrench_recording(bag, base_frame="base", tcp_frame="tool0")
    assert len(rec) == N_INSIDE
    truth = np.linalg.inv(T_base_in_base_link) @ tcp_on_circle(rec.t + (rec.t0_ns - T0) / S)
    assert_poses_close(rec.T_tcp_in_base, truth, pos_tol=CHORD_ERROR)


def test_sensor_frame_moves_the_wrench_to_the_tcp(tmp_path: Path) -> None:
    content = circle_content()
    R_sensor = Rotation.from_euler("z", np.pi / 2).as_matrix()
    d = np.array([0.0, 0.0, -0.05])  # sensor origin 5 cm behind the TCP, in TCP axes
    T_sensor_in_tcp = pose_from_rotation_translation(R_sensor, d)
    content.tf_static.append((T0, [(T0, "tool0_controller", "ft_sensor", T_sensor_in_tcp)]))
    bag = write_bag(tmp_path / "rec", "mcap", content)
    rec = read_wrench_recording(bag, sensor_frame="ft_sensor")
    w = known_wrench(WRENCH_T[(WRENCH_T >= 0.0) & (WRENCH_T <= 2.0)])
    force = w[:, :3] @ R_sensor.T
    torque = w[:, 3:] @ R_sensor.T + np.cross(d, force)
    np.testing.assert_allclose(rec.wrench_tcp, np.hstack([force, torque]), atol=1e-12)
    assert rec.sensor_frame == "ft_sensor"


def test_wrench_in_another_frame_warns_without_sensor_frame(tmp_path: Path) -> None:
    content = circle_content()
    content.wrenches = [(stamp, log, "ft_sensor", w) for stamp, log, _, w in content.wrenches]
    bag = write_bag(tmp_path / "rec", "ros1", content)
    with pytest.warns(UserWarning, match=r"/wrench says frame 'ft_sensor', taken as the TCP frame"):
        rec = read_wrench_recording(bag)
    assert rec.wrench_frame == "ft_sensor" and rec.sensor_frame == "tool0_controller"


# --- errors ----------------------------------------------------------------------------------


def test_missing_wrench_topic_lists_the_topics(tmp_path: Path, kind: str) -> None:
    content = circle_content()
    content.wrench_topic = "/ft_sensor/wrench"
    bag = write_bag(tmp_path / "rec", kind, content)
    match = r"rec.*topic /wrench \(geometry_msgs/msg/WrenchStamped\) missing; topics in the bag: "
    with pytest.raises(BagFormatError, match=match + r".*/ft_sensor/wrench \(geometry_msgs"):
        read_wrench_recording(bag)
    rec = read_wrench_recording(bag, wrench_topic="/ft_sensor/wrench")
    assert len(rec) == N_INSIDE


def test_wrench_topic_of_another_type(tmp_path: Path) -> None:
    bag = write_bag(tmp_path / "rec", "ros1", circle_content())
    with pytest.raises(
        BagFormatError,
        match=r"topic /tf \(geometry_msgs/msg/WrenchStamped\) "
        r"of type tf2_msgs/msg/TFMessage",
    ):
        read_wrench_recording(bag, wrench_topic="/tf")


def test_missing_tf_topic(tmp_path: Path) -> None:
    content = circle_content()
    content.tf = []
    bag = write_bag(tmp_path / "rec", "sqlite3", content)
    with pytest.raises(
        BagFormatError,
        match=r"no tf topic \(/tf or /tf_static\); topics in the "
        r"bag: /wrench \(geometry_msgs/msg/WrenchStamped\)$",
    ):
        read_wrench_recording(bag)


def test_missing_frame_lists_the_frames(tmp_path: Path, kind: str) -> None:
    content, _ = _chain_content()
    bag = write_bag(tmp_path / "rec", kind, content)
    with pytest.raises(
        BagFormatError,
        match=r"no tf chain from 'base' to 'tool0_controller'; "
        r"tf frames in the bag: base, base_link, tool0$",
    ):
        read_wrench_recording(bag)


def test_no_wrench_within_tf_span(tmp_path: Path) -> None:
    content = circle_content()
    content.tf = [(ns(t), [(ns(t), "base", "tool0_controller", np.eye(4))]) for t in (5.0, 5.1)]
    bag = write_bag(tmp_path / "rec", "ros1", content)
    with pytest.raises(BagFormatError, match=r"no /wrench message within the tf time span"):
        read_wrench_recording(bag)


@pytest.mark.parametrize(
    ("name", "text", "match"),
    [
        ("missing.bag", None, r"missing\.bag: no such bag"),
        ("garbage.bag", "not a bag", r"garbage\.bag: cannot read as a ROS 1 or ROS 2 bag"),
    ],
)
def test_unreadable_bag(tmp_path: Path, name: str, text: str | None, match: str) -> None:
    if text is not None:
        (tmp_path / name).write_text(text)
    with pytest.raises(BagFormatError, match=match):
        read_wrench_recording(tmp_path / name)


# --- object-to-TCP transforms ----------------------------------------------------------------

T_CABLE = [
    [0.0, 1.0, 0.0, -0.015],
    [1.0, 0.0, 0.0, 0.0137],
    [0.0, 0.0, -1.0, 0.16],
    [0.0, 0.0, 0.0, 1.0],
]


@pytest.fixture
def transforms_file(tmp_path: Path) -> Path:
    path = tmp_path / "object_to_tcp.json"
    path.write_text(json.dumps({"cable": T_CABLE, "rake": np.eye(4).tolist()}))
    return path


def test_object_to_tcp_by_key_and_single(transforms_file: Path, tmp_path: Path) -> None:
    np.testing.assert_array_equal(load_object_to_tcp(f"{transforms_file}:cable"), T_CABLE)
    single = tmp_path / "single.json"
    single.write_text(json.dumps(T_CABLE))
    np.testing.assert_array_equal(load_object_to_tcp(single), T_CABLE)


@pytest.mark.parametrize(
    ("suffix", "match"),
    [
        (
            ":plug",
            r"object_to_tcp\.json: expected key 'plug', the file has keys \['cable', 'rake'\]",
        ),
        ("", r"object_to_tcp\.json: expected a key \(FILE\.json:KEY\), the file has keys"),
    ],
)
def test_object_to_tcp_key_errors(transforms_file: Path, suffix: str, match: str) -> None:
    with pytest.raises(ContactLearnError, match=match):
        load_object_to_tcp(f"{transforms_file}{suffix}")


@pytest.mark.parametrize(
    ("content", "match"),
    [
        (
            json.dumps(np.eye(3).tolist()),
            r"bad\.json: expected a homogeneous transform with shape "
            r"\(4, 4\), got \(3, 3\)",
        ),
        (json.dumps((2 * np.eye(4)).tolist()), r"bad\.json: expected a rotation block"),
        ("{", r"bad\.json: not an object-to-TCP JSON file"),
    ],
)
def test_object_to_tcp_bad_content(tmp_path: Path, content: str, match: str) -> None:
    (tmp_path / "bad.json").write_text(content)
    with pytest.raises(ContactLearnError, match=match):
        load_object_to_tcp(tmp_path / "bad.json")


def test_object_to_tcp_key_on_a_single_transform(tmp_path: Path) -> None:
    (tmp_path / "single.json").write_text(json.dumps(T_CABLE))
    with pytest.raises(
        ContactLearnError,
        match=r"single\.json: key 'cable' given, but the file "
        "holds a single transform",
    ):
        load_object_to_tcp(f"{tmp_path / 'single.json'}:cable")


# --- the shared recording --------------------------------------------------------------------


def shared_file(relative: str) -> Path:
    data = shared_data_dir()
    path = Path("/nonexistent") if data is None else data / relative
    if not path.exists():
        pytest.skip(f"shared data absent: {relative}")
    return path


def test_shared_cable_bag() -> None:
    rec = read_wrench_recording(shared_file("bags/cable_threading_online.bag"))
    assert len(rec) + rec.n_dropped == 1774
    assert np.median(np.diff(rec.t)) == pytest.approx(0.002, abs=1e-4)  # 500 Hz
    force = np.linalg.norm(rec.wrench_tcp[:, :3], axis=1)
    assert np.median(force[rec.t < 3.1]) == pytest.approx(27.0, abs=2.0)
    assert np.max(force[rec.t > 3.2]) < 1.0
    # the tool barely moves: TCP within 3 mm over the whole recording
    assert np.max(np.ptp(rec.T_tcp_in_base[:, :3, 3], axis=0)) < 3e-3


def test_shared_object_to_tcp() -> None:
    T = load_object_to_tcp(f"{shared_file('object_to_tcp.json')}:cable")
    assert T[2, 3] == pytest.approx(0.160849)
