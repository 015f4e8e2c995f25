"""Figures. matplotlib is imported inside the functions only (Agg backend), never by the core.

Each stage owns its figure functions here; a CLI command that produces a result can draw it.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def plot_task_fit(directory: str | os.PathLike[str], result: Any) -> list[Path]:
    """Draw what ``contactlearn fit`` learned into ``directory``.

    One segmentation figure per demonstration (``segmentation_<demo>.png``) and one 3-D figure
    per constrained mode with its pooled frames and fitted geometry (``mode_<i>_<name>.png``).

    Parameters
    ----------
    result : contactlearn.pipeline.TaskFit
    """
    import numpy as np

    out = Path(directory)
    out.mkdir(parents=True, exist_ok=True)
    written = []
    for demo in result.demos:
        path = out / f"segmentation_{Path(demo.demo.source).stem}.png"
        labels = demo.demo.labels
        plot_segmentation(path, demo.t, demo.poses.poses, demo.segmentation,
                          reference_labels=None if labels is None else labels[demo.poses.kept])
        written.append(path)
    for index, (mode, fit) in enumerate(zip(result.model.modes, result.fits, strict=True)):
        frames = np.concatenate([d.poses.poses[d.segmentation.labels == index] for d in result.demos])
        path = out / f"mode_{index}_{mode.name}.png"
        plot_constraint_fit(path, frames, fit, title=f"mode {index}: {mode.name}")
        written.append(path)
    return written
