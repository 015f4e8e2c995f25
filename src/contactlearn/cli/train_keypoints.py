"""``contactlearn train-keypoints``: train the heatmap keypoint detector on a training set."""

from __future__ import annotations

import argparse

from ._common import count, output_file, plot_file, positive_count, progress, result


def add(sub: argparse._SubParsersAction) -> None:
    from ..vision.train import TrainSettings

    d = TrainSettings()
    p = sub.add_parser("train-keypoints", help="train the keypoint detector (CPU, from scratch)")
    p.add_argument("training_set", metavar="SET.npz", help="views with labels (contactlearn label)")
    p.add_argument(
        "-o",
        "--output",
        required=True,
        metavar="DETECTOR.json",
        help="the detector's JSON (its .pt beside it)",
    )
    p.add_argument("--steps", type=positive_count, default=d.steps, help="optimisation steps")
    p.add_argument("--batch-size", type=positive_count, default=d.batch_size, help="crops per step")
    p.add_argument(
        "--crop", type=positive_count, default=d.crop, metavar="PX", help="training crop side (multiple of 8)"
    )
    p.add_argument(
        "--held-out", type=float, default=d.held_out, metavar="SHARE", help="share of views held out"
    )
    p.add_argument(
        "--seed", type=count, default=d.seed, help="seeds the split, the weights and the augmentation"
    )
    p.add_argument("--threads", type=positive_count, default=None, help="CPU threads (default: PyTorch's)")
    p.add_argument("--plot", metavar="FILE", help="draw the loss curve (a folder gets training_loss.png)")
    p.set_defaults(run=_run_train)


def _run_train(args: argparse.Namespace) -> None:
    from ..vision.labels import TrainingSet
    from ..vision.train import TrainSettings, train_detector

    output = output_file(args.output)
    plot = plot_file(args.plot, default_name="training_loss.png")
    data = TrainingSet.load(args.training_set)
    settings = TrainSettings(steps=args.steps, batch_size=args.batch_size, crop=args.crop,
                             held_out=args.held_out,
                             seed=args.seed, threads=args.threads)  # fmt: skip
    with progress(total=settings.steps, unit="step", desc="training") as bar:
        trained = train_detector(data, settings=settings, on_step=lambda step, loss: bar.update(1))
    trained.detector.save(output)
    if plot is not None:
        from ..plots import plot_training_loss

        plot_training_loss(plot, trained.loss, trained.detector.metrics)
    m = trained.detector.metrics
    median, p95 = m["held_out_error_px_median"], m["held_out_error_px_p95"]
    held = (
        "no held-out views" if median is None else f"held-out error median {median:.2f} px, p95 {p95:.2f} px"
    )
    result(
        f"{args.training_set}: trained on {trained.detector.training['views']} views in "
        f"{trained.seconds:.0f} s; {held}"
    )
