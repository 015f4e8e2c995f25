"""``contactlearn lift``: image keypoints (pixels + depth) to a 3-D demonstration."""

from __future__ import annotations

import argparse

from ._common import count, output_file, plot_file, result


def add(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("lift", help="lift image keypoints (pixels + depth) to a 3-D demonstration")
    p.add_argument(
        "keypoints", metavar="KEYPOINTS.npz", help="image keypoints: t, pixels, and depth or depth_images"
    )
    p.add_argument(
        "--camera", required=True, metavar="CAMERA.json", help="the camera's intrinsics [and pose]"
    )
    p.add_argument(
        "-o", "--output", required=True, metavar="DEMO.csv", help="the 3-D demonstration, .csv or .npz"
    )
    p.add_argument(
        "--depth-radius",
        type=count,
        default=2,
        metavar="PX",
        help="half-width of the window a depth image is read in (median, holes ignored)",
    )
    p.add_argument(
        "--plot",
        metavar="FILE",
        help="draw the keypoints on the image and in 3-D (a folder gets lift.png; a name "
        "without a figure suffix gets .png)",
    )
    p.set_defaults(run=_run_lift)


def _run_lift(args: argparse.Namespace) -> None:
    from ..camera import PinholeCamera
    from ..demonstration import ImageKeypoints, save_demo
    from ..keypoints import lift_keypoints

    output = output_file(args.output)
    plot = plot_file(args.plot, default_name="lift.png")
    camera = PinholeCamera.load(args.camera)
    image = ImageKeypoints.from_npz(args.keypoints)
    lifted = lift_keypoints(image, camera, depth_radius=args.depth_radius)
    if plot is not None:
        from ..plots import plot_lift

        plot_lift(plot, image, lifted, camera)
    save_demo(lifted.demo, output)
    result(
        f"{args.keypoints}: lifted {lifted.demo.n_frames} of {image.n_frames} frames of "
        f"{lifted.demo.n_keypoints} keypoints ({lifted.n_dropped} dropped: a keypoint without "
        "depth or off the image)"
    )
