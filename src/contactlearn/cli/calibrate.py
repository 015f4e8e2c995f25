"""``contactlearn calibrate``: a camera's intrinsics and distortion, and a wrist camera's hand-eye,
from images of a board (and the robot's TCP pose at each)."""

from __future__ import annotations

import argparse
import json
import math

import numpy as np

from ..errors import ContactLearnError
from ._common import count, output_file, plot_file, positive_count, positive_number, result, say

_METHODS = ("daniilidis", "tsai", "park", "horaud", "andreff")
_DISTORTIONS = ("plumb_bob", "plumb_bob_k3", "rational_polynomial", "none")


def add(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "calibrate", help="calibrate a camera and a wrist camera's hand-eye from images of a board"
    )
    p.add_argument(
        "images",
        nargs="+",
        metavar="IMAGE",
        help="images of the board (PNG, JPEG, ...), or with --image-topic one recording",
    )
    p.add_argument(
        "--image-topic",
        metavar="TOPIC",
        help="read the images from this topic of the recording given (sensor_msgs/Image or "
        "CompressedImage): one frame per spell the robot stands still, the TCP poses from its /tf",
    )
    p.add_argument(
        "--every",
        type=positive_count,
        default=1,
        metavar="N",
        help="with --image-topic: read every N-th frame only (a 640 x 480 frame takes 0.9 MB)",
    )
    board = p.add_argument_group("the board")
    board.add_argument(
        "--board", choices=("checkerboard", "charuco"), default="checkerboard", help="its kind"
    )
    board.add_argument(
        "--squares",
        required=True,
        type=_squares,
        metavar="COLSxROWS",
        help="squares across x down, e.g. 10x7 (squares, not inner corners)",
    )
    board.add_argument(
        "--square-size", required=True, type=positive_number, metavar="MM", help="side of a square [mm]"
    )
    board.add_argument(
        "--marker-size", type=positive_number, metavar="MM", help="side of a ChArUco marker [mm]"
    )
    board.add_argument(
        "--dictionary",
        default="DICT_5X5_100",
        help="ArUco dictionary of a ChArUco board",
    )
    board.add_argument("--legacy-charuco", action="store_true", help="a ChArUco board drawn by OpenCV < 4.6")
    p.add_argument(
        "--tcp-poses",
        metavar="POSES.csv|npz|BAG",
        help="the robot's TCP pose in the base frame at each image (CSV columns [image,]T00..T33, NPZ "
        "array T_tcp_in_base, or a recording's /tf at each image's stamp, its file name in ns): then "
        "the hand-eye T_camera_in_tcp is calibrated too",
    )
    p.add_argument("--base-frame", default="base", help="with a recording: the tf frame of the robot base")
    p.add_argument(
        "--tcp-frame", default="tool0_controller", help="with a recording: the tf frame of the TCP"
    )
    p.add_argument(
        "--method",
        choices=_METHODS,
        default="daniilidis",
        help="OpenCV's hand-eye method",
    )
    p.add_argument(
        "--no-refine",
        action="store_true",
        help="keep OpenCV's intrinsics and hand-eye (without it they are refined together by the "
        "reprojection error of every corner, the TCP poses weighed by --tcp-noise)",
    )
    p.add_argument(
        "--tcp-noise",
        type=_tcp_noise,
        default=(0.1, 0.01),
        metavar="MM,DEG",
        help="the robot's TCP pose noise per axis, for the refinement (default 0.1,0.01)",
    )
    p.add_argument(
        "--distortion",
        choices=_DISTORTIONS,
        default="plumb_bob",
        help="lens model: k1 k2 p1 p2 (plumb_bob, k3 = 0), with k3, 8 coefficients (wide angle), or none",
    )
    p.add_argument(
        "--max-obliquity",
        type=positive_number,
        default=60.0,
        metavar="DEG",
        help="images that see the board more obliquely are not used [deg]",
    )
    p.add_argument(
        "--bootstrap",
        type=count,
        default=100,
        metavar="N",
        help="resamples of the images for the uncertainty, 0 for none",
    )
    p.add_argument("--seed", type=count, default=0, help="seeds the bootstrap")
    p.add_argument("-o", "--output", required=True, metavar="CAMERA.json", help="the camera file to write")
    p.add_argument("--report", metavar="REPORT.json", help="also write the calibration report (per image)")
    p.add_argument(
        "--plot",
        metavar="FILE",
        help="draw corners on images, errors per image, camera poses (a folder gets "
        "calibration.png; a name without a figure suffix gets .png)",
    )
    p.set_defaults(run=_run)


def _squares(text: str) -> tuple[int, int]:
    columns, sep, rows = text.lower().partition("x")
    if not (sep and columns.isdigit() and rows.isdigit()):
        msg = f"expected COLSxROWS (squares), e.g. 10x7, got {text!r}"
        raise argparse.ArgumentTypeError(msg)
    return int(columns), int(rows)


def _tcp_noise(text: str) -> tuple[float, float]:
    position, sep, rotation = text.partition(",")
    try:
        values = (float(position), float(rotation)) if sep else ()
    except ValueError:
        values = ()
    if len(values) != 2 or not all(0.0 < v < math.inf for v in values):
        msg = f"expected MM,DEG (two positive numbers), e.g. 0.1,0.01, got {text!r}"
        raise argparse.ArgumentTypeError(msg)
    return values


def _run(args: argparse.Namespace) -> None:
    from ..calibration import Board, calibrate_camera, find_boards
    from ..calibration.inputs import read_images
    from ..fileio import write_text_atomic

    if args.board == "checkerboard" and args.marker_size is not None:
        raise ContactLearnError(
            "--marker-size: a checkerboard has no markers (did you mean --board charuco?)"
        )
    marker = None if args.marker_size is None else args.marker_size * 1e-3
    board = Board(
        args.board, *args.squares, args.square_size * 1e-3, marker, args.dictionary, args.legacy_charuco
    )
    output = output_file(args.output)
    report = None if args.report is None else output_file(args.report, flag="--report")
    plot = plot_file(args.plot, default_name="calibration.png")
    if args.image_topic is not None:
        names, images, poses = _frames(args, board)
    else:
        names, poses = _poses(args)
        if poses is not None:
            board.check_numbering()  # before the search of every image
        images = read_images(names)
    detections, size = find_boards(images, board, names=names)
    calibration = calibrate_camera(
        detections, board, size, T_tcp_in_base=poses, names=names, method=args.method,
        distortion=args.distortion, max_obliquity=math.radians(args.max_obliquity),
        refine=not args.no_refine, tcp_noise=(args.tcp_noise[0] * 1e-3, math.radians(args.tcp_noise[1])),
        bootstrap=args.bootstrap, random_state=args.seed,
    )  # fmt: skip
    for name, reason in calibration.rejected.items():
        say(f"{name}: not used: {reason}")
    if plot is not None:
        from ..calibration.figure import plot_calibration

        plot_calibration(plot, calibration, images)
    if report is not None:
        write_text_atomic(report, json.dumps(calibration.to_dict(), indent=1) + "\n")
    calibration.camera.save(output)
    for line in summary(calibration):
        result(line)


def _frames(args: argparse.Namespace, board) -> tuple[list[str], list[np.ndarray], np.ndarray | None]:
    """The frames of ``--image-topic`` to use, and their TCP poses (None without /tf)."""
    from ..calibration.inputs import read_board_frames_from_bag

    if len(args.images) != 1:
        raise ContactLearnError(f"--image-topic: expected one recording, got {len(args.images)} files")
    if args.tcp_poses is not None:
        raise ContactLearnError(
            "--image-topic: the TCP poses come from the recording's own /tf; drop --tcp-poses"
        )
    names, images, poses, summary = read_board_frames_from_bag(
        args.images[0],
        args.image_topic,
        base_frame=args.base_frame,
        tcp_frame=args.tcp_frame,
        every=args.every,
    )
    if poses is not None:
        board.check_numbering()
    say(summary)
    return names, images, poses


def _poses(args: argparse.Namespace) -> tuple[list[str], np.ndarray | None]:
    """The images to use and their TCP poses (None without --tcp-poses); images taken while the
    robot moved, or outside the recording, are left out (and said)."""
    from ..calibration.inputs import is_recording, read_tcp_poses, read_tcp_poses_from_bag

    if args.tcp_poses is None:
        return list(args.images), None
    if not is_recording(args.tcp_poses):
        return list(args.images), read_tcp_poses(args.tcp_poses, args.images)
    poses, left_out = read_tcp_poses_from_bag(args.tcp_poses, args.images, base_frame=args.base_frame,
                                              tcp_frame=args.tcp_frame)  # fmt: skip
    for name, reason in left_out.items():
        say(f"{name}: not used: {reason}")
    keep = [i for i, name in enumerate(args.images) if name not in left_out]
    return [args.images[i] for i in keep], poses[keep]


def summary(calibration) -> list[str]:
    """What the command prints on stdout: the errors, the camera, the hand-eye, with their spread."""
    camera, u = calibration.camera, calibration.uncertainty
    spread = {} if u is None else u.intrinsics
    lines = [
        f"reprojection error {calibration.intrinsics.rms:.3f} px rms over {calibration.used.sum()} of "
        f"{len(calibration.names)} images"
    ]
    values = {"fx": camera.fx, "fy": camera.fy, "cx": camera.cx, "cy": camera.cy}
    lines.append(
        "intrinsics [px]: " + ", ".join(f"{k} {v:.2f}{_pm(spread.get(k), '.2f')}" for k, v in values.items())
    )
    if camera.distortion is not None:
        names = list(calibration.intrinsics.std)[4:]
        lines.append(
            "distortion: "
            + ", ".join(
                f"{k} {v:.4g}{_pm(spread.get(k), '.2g')}"
                for k, v in zip(names, camera.distortion, strict=True)
            )
        )
    if calibration.hand_eye is not None:
        X = calibration.hand_eye.T_camera_in_tcp
        t_std = None if u is None or u.translation is None else u.translation * 1e3
        r_std = None if u is None or u.rotation is None else np.degrees(u.rotation)
        rotation = np.degrees(_rotation_vector(X))
        lines.append(
            f"T_camera_in_tcp: translation {_vector(X[:3, 3] * 1e3)}{_pm_vector(t_std)} mm, "
            f"rotation vector {_vector(rotation)}{_pm_vector(r_std, '.3f')} deg "
            f"({calibration.hand_eye.method}{', refined' if calibration.hand_eye.refined else ''})"
        )
        board = calibration.hand_eye
        lines.append(
            f"board in base: origin {_vector(board.T_board_in_base[:3, 3] * 1e3)} mm; "
            f"views agree to {np.sqrt(np.mean(board.translation_residual**2)) * 1e3:.2f} mm, "
            f"{np.degrees(np.sqrt(np.mean(board.rotation_residual**2))):.3f} deg rms"
        )
    if calibration.refinement is not None:
        lines.append(_refinement_line(calibration.refinement))
    return lines


def _refinement_line(refined) -> str:
    """Before and after the refinement: the error with the cameras placed by the robot, and how
    far the hand-eye and the principal point moved."""
    before, after = refined.initial, refined.camera
    turn = before.T_camera_in_tcp[:3, :3].T @ after.T_camera_in_tcp[:3, :3]
    moved = np.linalg.norm(after.T_camera_in_tcp[:3, 3] - before.T_camera_in_tcp[:3, 3]) * 1e3
    position, rotation = refined.tcp_correction
    return (
        f"refined (cameras placed by the robot): {refined.rms_initial:.3f} -> {refined.rms:.3f} px rms; "
        f"the hand-eye moved {np.degrees(np.linalg.norm(_rotation_vector(turn))):.3f} deg, {moved:.2f} mm, "
        f"the principal point {math.hypot(after.cx - before.cx, after.cy - before.cy):.2f} px; TCP poses "
        f"corrected by {position * 1e3:.3f} mm, {np.degrees(rotation):.4f} deg rms per axis"
    )


def _rotation_vector(T: np.ndarray) -> np.ndarray:
    from scipy.spatial.transform import Rotation

    return Rotation.from_matrix(T[:3, :3]).as_rotvec()


def _vector(values: np.ndarray, spec: str = ".2f") -> str:
    return "[" + ", ".join(f"{v:{spec}}" for v in values) + "]"


def _pm(value: float | None, spec: str) -> str:
    return "" if value is None else f" ± {value:{spec}}"


def _pm_vector(values: np.ndarray | None, spec: str = ".2f") -> str:
    return "" if values is None else f" ± {_vector(values, spec)}"
