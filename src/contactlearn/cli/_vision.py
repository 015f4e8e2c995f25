"""What the vision commands share: reading a recording (image folder or bag) from the arguments."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from ._common import positive_count, positive_number


def add_recording(p: argparse.ArgumentParser, *, help: str) -> None:
    """The RECORDING argument and the options that say how to read it."""
    from ..vision.recordings import REALSENSE_TOPICS

    p.add_argument("recording", metavar="RECORDING", help=help)
    group = p.add_argument_group("reading a bag (a folder holding color/ is read as an image folder)")
    group.add_argument(
        "--image-topic", default=REALSENSE_TOPICS["image"], help="colour Image or CompressedImage topic"
    )
    group.add_argument(
        "--depth-topic", default=REALSENSE_TOPICS["depth"], help="depth aligned to colour ('none': no depth)"
    )
    group.add_argument("--base-frame", default="base", help="tf frame of the robot base")
    group.add_argument(
        "--tcp-frame", default="tool0_controller", help="tf frame of the TCP (the camera's carrier)"
    )
    group.add_argument(
        "--every", type=positive_count, default=1, metavar="N", help="keep every N-th colour frame"
    )
    p.add_argument(
        "--depth-scale",
        type=positive_number,
        default=1.0,
        metavar="MM",
        help="millimetres per unit of 16-bit depth",
    )


def read_recording(args: argparse.Namespace) -> Any:
    """The recording the arguments name: an image folder, or a ROS 1/2 bag or MCAP."""
    from ..vision.recordings import read_bag_images, read_image_folder

    path = Path(args.recording)
    scale = args.depth_scale * 1e-3
    if path.is_dir() and (path / "color").is_dir():
        recording = read_image_folder(path, depth_scale=scale)
        return recording.select(slice(None, None, args.every))
    depth = None if args.depth_topic == "none" else args.depth_topic
    return read_bag_images(path, image_topic=args.image_topic, depth_topic=depth, info_topic=None,
                           base_frame=args.base_frame, tcp_frame=args.tcp_frame, depth_scale=scale,
                           every=args.every)  # fmt: skip
