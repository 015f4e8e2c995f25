"""``contactlearn detect``: keypoints in images or a recording -> keypoints.npz for ``lift``."""

from __future__ import annotations

import argparse

from ._common import number, output_file, plot_file, positive_count, result
from ._vision import add_recording, read_recording


def add(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("detect", help="detect keypoints in a recording (keypoints.npz for lift)")
    add_recording(p, help="an image folder or a bag")
    p.add_argument("-m", "--detector", required=True, metavar="DETECTOR.json", help="a trained detector")
    p.add_argument(
        "-o", "--output", required=True, metavar="KEYPOINTS.npz", help="pixels, confidence, depth, poses"
    )
    p.add_argument(
        "--camera", metavar="CAMERA.json",
        help="with a marker radius: the intrinsics to move depth along the rays",
    )  # fmt: skip
    p.add_argument(
        "--threshold",
        type=number,
        default=None,
        help="confidence below which a keypoint is missed (default: the detector's)",
    )
    p.add_argument(
        "--marker-radius",
        type=number,
        default=0.0,
        metavar="MM",
        help="keypoints at the centres of spherical markers this large",
    )
    p.add_argument(
        "--max-depth-spread", type=number, default=None, metavar="MM",
        help="no depth where the 5 x 5 window's depths span more than this (an edge in front)",
    )  # fmt: skip
    p.add_argument("--batch-size", type=positive_count, default=16, help="images per forward pass")
    p.add_argument(
        "--plot", metavar="FILE", help="draw the detections on a few frames (a folder gets detections.png)"
    )
    p.set_defaults(run=_run_detect)


def _run_detect(args: argparse.Namespace) -> None:
    import numpy as np

    from ..camera import PinholeCamera
    from ..errors import ContactLearnError
    from ..fileio import atomic_output
    from ..vision.detector import KeypointDetector
    from ..vision.labels import detected_depth

    output = output_file(args.output)
    plot = plot_file(args.plot, default_name="detections.png")
    detector = KeypointDetector.load(args.detector)
    recording = read_recording(args)
    pixels, confidence = detector.detect(recording.rgb, batch_size=args.batch_size, threshold=args.threshold)
    arrays = {"t": recording.t, "pixels": pixels, "confidence": confidence}
    if recording.depth is not None:
        if args.marker_radius and args.camera is None:
            msg = "--marker-radius needs --camera (the intrinsics give each keypoint's ray)"
            raise ContactLearnError(msg)
        camera = PinholeCamera.load(args.camera) if args.camera else PinholeCamera(1.0, 1.0, 0.0, 0.0)
        arrays["depth"] = detected_depth(
            camera, pixels, recording.depth, marker_radius=args.marker_radius * 1e-3
        )
    for name in ("T_camera_in_base", "T_tcp_in_base"):
        if getattr(recording, name) is not None:
            arrays[name] = getattr(recording, name)
    with atomic_output(output) as tmp:
        np.savez_compressed(tmp, **arrays)
    if plot is not None:
        from ..plots import plot_detections

        shown = np.linspace(0, recording.n_frames - 1, min(8, recording.n_frames)).astype(int)
        plot_detections(plot, recording.rgb[shown], pixels[shown], times=recording.t[shown])
    found = np.all(np.isfinite(pixels), axis=-1)
    result(
        f"{args.recording}: {recording.n_frames} frames; keypoints found in {found.mean():.1%} "
        f"(all of them in {found.all(axis=1).mean():.1%} of the frames)"
    )
