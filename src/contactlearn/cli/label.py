"""``contactlearn label``: keypoints marked in one or two views -> labels in every view."""

from __future__ import annotations

import argparse

from ._common import number, output_file, plot_file, result
from ._vision import add_recording, read_recording


def add(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("label", help="label every view from keypoints marked in one or two (a training set)")
    add_recording(p, help="views of the still object: an image folder or a bag, with depth and camera poses")
    p.add_argument(
        "--marks", required=True, metavar="MARKS.json", help="the marked pixels (contactlearn.marks)"
    )
    p.add_argument(
        "--camera", required=True, metavar="CAMERA.json", help="intrinsics, and T_camera_in_tcp for TCP poses"
    )
    p.add_argument("-o", "--output", required=True, metavar="SET.npz", help="the training set to write")
    p.add_argument(
        "--marker-radius", type=number, default=0.0, metavar="MM",
        help="keypoints at the centres of spherical markers this large (0: on the surface)",
    )  # fmt: skip
    p.add_argument(
        "--occlusion-margin", type=number, default=10.0, metavar="MM",
        help="hidden where the depth image sees a surface more than this in front",
    )  # fmt: skip
    p.add_argument("--plot", metavar="FILE", help="draw the labels on a few views (a folder gets labels.png)")
    p.set_defaults(run=_run_label)


def _run_label(args: argparse.Namespace) -> None:
    import numpy as np

    from ..camera import PinholeCamera
    from ..vision.labels import Marks, label_views

    output = output_file(args.output)
    plot = plot_file(args.plot, default_name="labels.png")
    camera = PinholeCamera.load(args.camera)
    marks = Marks.load(args.marks)
    recording = read_recording(args)
    data = label_views(recording, camera, marks, marker_radius=args.marker_radius * 1e-3,
                       occlusion_margin=args.occlusion_margin * 1e-3)  # fmt: skip
    data.save(output)
    if plot is not None:
        from ..plots import plot_labels

        plot_labels(plot, data, marked=sorted(marks.views))
    shown = np.count_nonzero(data.visible, axis=0)
    per_keypoint = ", ".join(f"{n} {c}/{data.n_views}" for n, c in zip(data.names, shown, strict=True))
    result(f"{args.recording}: {data.n_views} views labelled; visible per keypoint: {per_keypoint}")
