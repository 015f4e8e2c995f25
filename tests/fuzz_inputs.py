"""Generated bad and odd input for every entry point, and what counts as handling it.

Each entry point has a hypothesis strategy and a ``check_*`` function that feeds one generated
case to contactlearn and returns ``"accepted"`` or ``"refused"`` (a
:class:`~contactlearn.errors.ContactLearnError`); anything else it raises is a bug. Accepted
input must also be usable: a model that loads builds a monitor and a controller that answer a
sample, a camera that loads projects and lifts, a demonstration that loads gives poses.
``tests/test_fuzz.py`` runs a fast subset; ``benchmarks/bench_fuzz.py`` runs thousands of cases.
"""

from __future__ import annotations

import contextlib
import copy
import io
import json
import warnings
from pathlib import Path
from typing import Any

import numpy as np
from hypothesis import strategies as st

from contactlearn.errors import ContactLearnError

# --- values that break naive readers ---------------------------------------------------------

TRICKY_NUMBERS = ["nan", "NaN", "inf", "-inf", "1e400", "-0_002", "1_000", "0x10", "", " ", "abc", "1.5.2",
                  "+", "-", "1e", "٣", "1,5", '"1.0"', "true", "None", str(10**30), "9" * 400, "-0",
                  "1e-320"]  # fmt: skip
JSON_SCALARS = st.one_of(
    st.none(),
    st.booleans(),
    st.integers(),
    st.sampled_from([0, -1, 1, 2.5, 10**400, -(10**400), 1e308, -1e-320]),
    st.floats(allow_nan=True, allow_infinity=True),
    st.text(max_size=8),
)
JSON_VALUES = st.recursive(
    JSON_SCALARS,
    lambda inner: st.one_of(
        st.lists(inner, max_size=5), st.dictionaries(st.text(max_size=6), inner, max_size=4)
    ),
    max_leaves=12,
)


def outcome(call) -> str:
    """``call()``: "accepted", or "refused" on a ContactLearnError; anything else propagates."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # warnings are allowed; only exceptions are judged
        try:
            call()
        except ContactLearnError as error:
            assert "\n" not in str(error).strip(), f"a multi-line error: {error}"
            return "refused"
    return "accepted"


def _json_text(value: Any) -> str:
    try:
        return json.dumps(value, allow_nan=True)
    except ValueError:  # an integer too long for json to write: write it as Python would
        return repr(value)


# --- mutating a valid JSON document ----------------------------------------------------------


def _paths(value: Any, prefix: tuple = ()) -> list[tuple]:
    paths = [prefix]
    if isinstance(value, dict):
        for key, item in value.items():
            paths += _paths(item, (*prefix, key))
    elif isinstance(value, list):
        for index, item in enumerate(value[:6]):  # the first few of long lists are enough
            paths += _paths(item, (*prefix, index))
    return paths


@st.composite
def mutated(draw, document: dict, *, max_edits: int = 3) -> Any:
    """``document`` with a few nodes replaced, deleted, emptied or deeply nested."""
    doc = copy.deepcopy(document)
    for _ in range(draw(st.integers(1, max_edits))):
        paths = _paths(doc)
        path = draw(st.sampled_from(paths))
        how = draw(st.sampled_from(["replace", "replace", "delete", "empty", "nest", "scale"]))
        if not path:
            if how == "nest":
                doc = [doc]
            continue
        parent = doc
        for key in path[:-1]:
            parent = parent[key]
        key = path[-1]
        if how == "replace":
            parent[key] = draw(JSON_VALUES)
        elif how == "delete":
            del parent[key]
        elif how == "empty":
            parent[key] = type(parent[key])() if isinstance(parent[key], (list, dict, str)) else None
        elif how == "nest":
            parent[key] = [parent[key]]
        else:
            parent[key] = _scaled(parent[key], draw(st.sampled_from([-1.0, 0.0, 1e-12, 1e12, 1000.0])))
    return doc


def _scaled(value: Any, factor: float) -> Any:
    if isinstance(value, bool) or value is None:
        return value
    if isinstance(value, (int, float)):
        try:
            return value * factor
        except OverflowError:  # an integer beyond the float range stays as it is
            return value
    if isinstance(value, list):
        return [_scaled(v, factor) for v in value]
    if isinstance(value, dict):
        return {k: _scaled(v, factor) for k, v in value.items()}
    return value


# --- task model JSON -------------------------------------------------------------------------


def valid_model() -> dict:
    """A small model of every constraint type, as a JSON document."""
    from contactlearn.geometry import poses_from_positions
    from contactlearn.model import Mode, TaskModel

    poses = poses_from_positions(np.linspace([0.3, 0.0, 0.2], [0.35, 0.05, 0.2], 5))
    t = np.arange(5) * 0.1
    fit = {"n_frames": 5, "rms": 0.001, "max": 0.002, "converged": True, "covariance": {}}
    params = {
        "free": {},
        "radius": {"center": np.array([0.0, 0.0, 0.2]), "radius": np.array(0.3)},
        "line_on_plane": {"normal": np.array([0.0, 0.0, 1.0]), "offset": np.array(0.2),
                          "p0": np.array([0.0, 0.0, 0.0]), "p1": np.array([0.1, 0.0, 0.0])},
        "hinge": {"p0": np.zeros(3), "p1": np.array([0.0, 0.1, 0.0]), "c0": np.array([0.3, 0.0, 0.2]),
                  "c1": np.array([0.3, 0.1, 0.2])},
    }  # fmt: skip
    modes = tuple(Mode(f"{kind}_{i}", kind, p, fit, t, poses) for i, (kind, p) in enumerate(params.items()))
    return TaskModel(modes, pose_kind="pose").to_dict()


def check_model(text: str, folder: Path) -> str:
    """Load a model file; if it loads, the online classes must take it and answer a sample."""
    from contactlearn.control import ConstraintAwareController
    from contactlearn.model import TaskModel
    from contactlearn.monitor import ContactMonitor

    path = folder / "model.json"
    path.write_text(text)

    def use() -> None:
        model = TaskModel.load(path)
        pose = model.modes[0].trajectory_poses[0] if len(model.modes[0].trajectory_poses) else np.eye(4)
        ContactMonitor(model).update(pose, np.array([1.0, 2.0, 3.0, 0.0, 0.0, 0.0]), t=0.0)
        ConstraintAwareController(model, np.eye(4)).step(pose, np.zeros(6), 0.002)

    return outcome(use)


def model_texts(document: dict) -> st.SearchStrategy[str]:
    plain = mutated(document).map(_json_text)
    broken = st.sampled_from(["", "{", "[" * 10_000, '{"a": ' * 10_000, "\x00", "null", "[]", '"model"'])
    return st.one_of(plain, plain, plain, broken, st.text(max_size=30))


# --- camera JSON -----------------------------------------------------------------------------


def valid_camera() -> dict:
    from contactlearn.camera import PinholeCamera, camera_looking_at

    camera = PinholeCamera(615.0, 612.0, 321.5, 238.0, 640, 480,
                           T_camera_in_base=camera_looking_at([-0.2, -0.95, 0.75], [-0.2, -0.45, 0.02]),
                           distortion=np.zeros(5))  # fmt: skip
    return camera.to_dict()


def check_camera(text: str, folder: Path) -> str:
    """Load a camera file; if it loads, it must project and lift points."""
    from contactlearn.camera import PinholeCamera

    path = folder / "camera.json"
    path.write_text(text)

    def use() -> None:
        camera = PinholeCamera.load(path)
        camera.project(np.array([[0.1, 0.0, 1.0]]))
        camera.lift(np.array([[320.0, 240.0]]), np.array([1.0]))

    return outcome(use)


# --- object-to-TCP JSON ----------------------------------------------------------------------


def valid_transforms() -> dict:
    return {"cable": np.eye(4).tolist(), "rake": np.diag([1.0, -1.0, -1.0, 1.0]).tolist()}


def check_transforms(text: str, key: str | None, folder: Path) -> str:
    from contactlearn.bags import load_object_to_tcp

    path = folder / "object_to_tcp.json"
    path.write_text(text)
    return outcome(lambda: load_object_to_tcp(str(path) if key is None else f"{path}:{key}"))


# --- demonstration CSV -----------------------------------------------------------------------


@st.composite
def csv_texts(draw) -> str:
    """Demonstration CSVs: mostly well formed, with bad cells, rows, headers and values."""
    k = draw(st.sampled_from([1, 1, 3, 4, 2]))
    label = draw(st.booleans())
    header = ["t", *(["label"] if label else []), *(f"kp{i}_{a}" for i in range(k) for a in "xyz")]
    if draw(st.integers(0, 9)) == 0:
        header = draw(st.lists(st.sampled_from(["t", "label", "kp0_x", "kp1_y", "x", " t", ""]), max_size=6))
    n = draw(st.integers(0, 40))
    speed = draw(st.sampled_from([0.0, 0.01, 0.1, 10.0]))
    scale = draw(st.sampled_from([1.0, 1.0, 1.0, 1000.0, 1e12, 1e-9]))
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    rows = []
    for i in range(n):
        t = (
            i * 0.05
            if draw(st.integers(0, 19))
            else draw(st.sampled_from([0.0, -1.0, 1e300, (i - 2) * 0.05]))
        )
        cells = [f"{t:.4f}"] + ([str(min(i // 15, 3))] if label else [])
        base = np.array([0.3, -0.4, 0.2]) + speed * t * np.array([1.0, 0.5, 0.0])
        with np.errstate(over="ignore"):
            points = (base + 0.05 * np.arange(k)[:, None] + rng.normal(0, 0.001, (k, 3))) * scale
        cells += [f"{v:.6f}" for v in points.ravel()]
        if draw(st.integers(0, 24)) == 0 and len(cells) > 1:
            cells[draw(st.integers(0, len(cells) - 1))] = draw(st.sampled_from(TRICKY_NUMBERS))
        if draw(st.integers(0, 39)) == 0:
            cells = cells[: draw(st.integers(0, len(cells)))]
        rows.append(",".join(cells))
    newline = draw(st.sampled_from(["\n", "\n", "\r\n"]))
    return newline.join([",".join(header), *rows]) + draw(st.sampled_from(["", newline, newline * 3]))


def check_demo_file(path: Path) -> str:
    """Load a demonstration; if it loads, its poses must be had (or refused) too."""
    from contactlearn.demonstration import load_demo
    from contactlearn.keypoints import poses_from_keypoints

    def use() -> None:
        demo = load_demo(path)
        poses_from_keypoints(demo.keypoints, source=demo.source)

    return outcome(use)


def check_csv(text: str, folder: Path) -> str:
    path = folder / "demo.csv"
    path.write_bytes(text.encode("utf-8", "surrogatepass"))
    return check_demo_file(path)


# --- NPZ (demonstrations and image keypoints) -----------------------------------------------


def _array(draw, shape: tuple[int, ...]) -> np.ndarray:
    kind = draw(st.sampled_from(["float", "float", "float", "int", "bool", "str", "complex", "nan", "empty",
                                 "scalar", "wrong-shape", "uint8", "float16"]))  # fmt: skip
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    values = rng.uniform(-1.0, 1.0, shape)
    if kind == "float":
        return values
    if kind == "int":
        return (values * 10).astype(np.int64)
    if kind == "bool":
        return values > 0
    if kind == "str":
        return values.astype(str)
    if kind == "complex":
        return values * (1 + 1j)
    if kind == "nan":
        values.ravel()[:: max(1, values.size // 3)] = np.nan
        return values
    if kind == "empty":
        return np.zeros((0, *shape[1:]))
    if kind == "scalar":
        return np.array(1.0)
    if kind == "uint8":
        return (values * 100).astype(np.uint8)
    if kind == "float16":
        return values.astype(np.float16)
    return rng.uniform(-1.0, 1.0, tuple(s + 1 for s in shape))


@st.composite
def demo_npz(draw) -> dict[str, np.ndarray]:
    n, k = draw(st.integers(0, 30)), draw(st.sampled_from([1, 3, 2]))
    arrays = {
        "t": np.arange(n) * 0.05,
        "keypoints": 0.3 + 0.01 * np.random.default_rng(n).normal(size=(n, k, 3)),
    }
    for key in draw(st.lists(st.sampled_from(["t", "keypoints", "labels", "extra"]), max_size=3)):
        arrays[key] = _array(draw, {"t": (n,), "keypoints": (n, k, 3), "labels": (n,)}.get(key, (n,)))
    for key in draw(st.lists(st.sampled_from(["t", "keypoints"]), max_size=1)):
        del arrays[key]
    return arrays


@st.composite
def image_npz(draw) -> dict[str, np.ndarray]:
    n, k = draw(st.integers(0, 20)), draw(st.sampled_from([1, 3]))
    arrays = {"t": np.arange(n) * 0.05, "pixels": np.full((n, k, 2), 300.0), "depth": np.full((n, k), 1.0),
              "T_camera_in_base": np.eye(4)}  # fmt: skip
    keys = [
        "t",
        "pixels",
        "depth",
        "depth_images",
        "depth_scale",
        "labels",
        "T_camera_in_base",
        "T_tcp_in_base",
    ]
    shapes = {"t": (n,), "pixels": (n, k, 2), "depth": (n, k), "depth_images": (n, 8, 8), "depth_scale": (),
              "labels": (n,), "T_camera_in_base": (4, 4), "T_tcp_in_base": (n, 4, 4)}  # fmt: skip
    for key in draw(st.lists(st.sampled_from(keys), max_size=3)):
        arrays[key] = _array(draw, shapes[key])
    for key in draw(st.lists(st.sampled_from(keys), max_size=1)):
        arrays.pop(key, None)
    return arrays


def check_demo_npz(arrays: dict[str, np.ndarray], folder: Path) -> str:
    path = folder / "demo.npz"
    np.savez(path, **arrays)
    return check_demo_file(path)


def check_image_npz(arrays: dict[str, np.ndarray], folder: Path) -> str:
    """Load image keypoints; if they load, lifting them through a camera must work or refuse."""
    from contactlearn.camera import PinholeCamera
    from contactlearn.demonstration import ImageKeypoints
    from contactlearn.keypoints import lift_keypoints

    path = folder / "keypoints.npz"
    np.savez(path, **arrays)
    camera = PinholeCamera(615.0, 612.0, 321.5, 238.0, 640, 480)

    def use() -> None:
        image = ImageKeypoints.from_npz(path)
        lift_keypoints(image, camera)

    return outcome(use)


# --- bags ------------------------------------------------------------------------------------


def write_base_bags(folder: Path) -> dict[str, Path]:
    """One small valid bag per storage (ROS 1, sqlite3, MCAP), as files to corrupt."""
    from test_bags import circle_content, write_bag

    content = circle_content()
    content = content[0] if isinstance(content, tuple) else content
    files = {}
    for kind in ("ros1", "sqlite3", "mcap"):
        bag = write_bag(folder / f"base_{kind}", kind, content)
        files[kind] = (
            bag if bag.is_file() else next(p for p in bag.iterdir() if p.suffix in (".db3", ".mcap"))
        )
    return files


@st.composite
def bag_damage(draw) -> tuple[str, list[tuple[float, int]], float | None]:
    """Which bag, byte edits at relative offsets, and where to truncate (None: not)."""
    kind = draw(st.sampled_from(["ros1", "sqlite3", "mcap"]))
    edits = draw(st.lists(st.tuples(st.floats(0.0, 1.0), st.integers(0, 255)), min_size=1, max_size=24))
    cut = draw(st.one_of(st.none(), st.none(), st.floats(0.0, 1.0)))
    return kind, edits, cut


def check_bag(damage, bases: dict[str, Path], folder: Path) -> str:
    from contactlearn.bags import read_wrench_recording

    kind, edits, cut = damage
    data = bytearray(bases[kind].read_bytes())
    for where, byte in edits:
        data[min(int(where * len(data)), len(data) - 1)] = byte
    if cut is not None:
        data = data[: int(cut * len(data))]
    path = folder / f"damaged{bases[kind].suffix}"
    path.write_bytes(bytes(data))
    return outcome(lambda: read_wrench_recording(path))


# --- CLI arguments ---------------------------------------------------------------------------

#: Commands whose runs are cheap when their inputs are bad; the others are only parsed.
RUN = ("lift", "fit", "segment", "replay")
#: Their command lines with every required flag; each FILE is drawn from :func:`cli_files`.
TEMPLATES = {
    "lift": ["lift", "FILE", "--camera", "FILE", "-o", "FILE"],
    "fit": ["fit", "FILE", "-o", "FILE"],
    "segment": ["segment", "FILE", "-o", "FILE"],
    "replay": ["replay", "FILE", "-m", "FILE", "--object-to-tcp", "FILE", "-o", "FILE"],
}


def cli_files(folder: Path) -> list[str]:
    """Paths a fuzzed command line may name: missing, a folder, empty, bad and odd files."""
    (folder / "empty.csv").write_text("")
    (folder / "bad.csv").write_text("t,kp0_x,kp0_y,kp0_z\n0,1,2\n")
    (folder / "m.json").write_text('{"format": "contactlearn.task", "version": 1}')
    (folder / "t.json").write_text(json.dumps(valid_transforms()))
    (folder / "k.npz").write_bytes(b"PK\x03\x04 not a zip")
    (folder / "a_file").write_text("x")
    names = ["missing.csv", "empty.csv", "bad.csv", "m.json", "t.json", "t.json:cable", "k.npz", ".",
             "a_file", "a_file/sub.csv", "out.csv", "fig", "-", ""]  # fmt: skip
    return [str(folder / name) if name and name != "-" else name for name in names]


def _options(command: str) -> dict[str, Any]:
    import argparse

    from contactlearn.cli import build_parser

    (sub,) = [a for a in build_parser()._actions if isinstance(a, argparse._SubParsersAction)]
    parser = sub.choices[command]
    return {opt: action for action in parser._actions for opt in action.option_strings}


@st.composite
def command_lines(draw, files: list[str]) -> list[str]:
    command = draw(st.sampled_from([*RUN, *RUN, "demo", "bench", "calibrate", "ros", "sim", "nope"]))
    argv = [command]
    if command in TEMPLATES and draw(st.integers(0, 3)):  # mostly whole command lines, bad inputs
        argv = [part if part.startswith("-") or part == command else draw(st.sampled_from(files))
                for part in TEMPLATES[command]]  # fmt: skip
    options = _options(command) if command != "nope" else {}
    words = st.sampled_from(["auto", "0", "3", "free,radius", "1.radius=0.28", "cable", "-1"])
    values = st.one_of(st.sampled_from(files), st.sampled_from(TRICKY_NUMBERS), words)
    for _ in range(draw(st.integers(0, 6))):
        pick = draw(st.integers(0, 3))
        if pick == 0 or not options:
            argv.append(draw(values))
        else:
            option = draw(st.sampled_from(sorted(options)))
            argv.append(option)
            if options[option].nargs != 0:
                argv.append(draw(values))
    if draw(st.integers(0, 3)) == 0:
        argv.insert(0, draw(st.sampled_from(["-v", "-q", "-qq", "--version", "-x"])))
    return argv


def check_command_line(argv: list[str]) -> str:
    """A command line: parsed; run when cheap. Exit 0, 1 with one ``error:`` line, 2 or 130."""
    from contactlearn.cli import build_parser, main

    stdout, stderr = io.StringIO(), io.StringIO()
    command = next((a for a in argv if not a.startswith("-")), "")
    with contextlib.redirect_stdout(stdout), contextlib.redirect_stderr(stderr), warnings.catch_warnings():
        warnings.simplefilter("ignore")
        try:
            if command in RUN:
                code = main(argv)
            else:
                build_parser().parse_args(argv)
                code = 0
        except SystemExit as exit_:
            code = exit_.code if isinstance(exit_.code, int) else 2
            assert code in (0, 2), f"{argv}: SystemExit({exit_.code!r})"
            return "usage" if code == 2 else "accepted"
    err = stderr.getvalue()
    assert "Traceback" not in err, f"{argv}: {err}"
    if code == 1:
        lines = [line for line in err.splitlines() if line.strip()]
        assert lines and lines[-1].startswith("error: "), f"{argv}: {err}"
        return "refused"
    assert code in (0, 130), f"{argv}: exit {code}"
    return "accepted"
