"""``contactlearn camera --from-bag``: the camera file from a recording's CameraInfo."""

from __future__ import annotations

import argparse

from ._common import output_file, result


def add(sub: argparse._SubParsersAction) -> None:
    from ..vision.recordings import REALSENSE_TOPICS

    p = sub.add_parser("camera", help="write the camera file from a bag's sensor_msgs/CameraInfo")
    p.add_argument(
        "--from-bag", required=True, metavar="BAG", help="ROS 1 bag, ROS 2 bag folder, .db3 or .mcap"
    )
    p.add_argument(
        "--info-topic", default=REALSENSE_TOPICS["info"], help="the colour camera's CameraInfo topic"
    )
    p.add_argument("-o", "--output", required=True, metavar="CAMERA.json", help="the camera file to write")
    p.set_defaults(run=_run_camera)


def _run_camera(args: argparse.Namespace) -> None:
    from ..vision.recordings import camera_from_bag

    output = output_file(args.output)
    camera = camera_from_bag(args.from_bag, info_topic=args.info_topic)
    camera.save(output)
    distortion = "none" if not camera.distorted else ", ".join(f"{d:.4g}" for d in camera.distortion)
    result(
        f"{args.from_bag}: fx {camera.fx:.2f}, fy {camera.fy:.2f}, cx {camera.cx:.2f}, "
        f"cy {camera.cy:.2f} px, "
        f"{camera.width} x {camera.height} px, distortion {distortion}; add T_camera_in_tcp (hand-eye) "
        "for a wrist camera"
    )
