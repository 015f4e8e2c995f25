"""Figures. matplotlib is imported inside each function only (Agg backend, no screen)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from numpy.typing import ArrayLike


def plot_segmentation(
    path: str | Path,
    t: ArrayLike,
    poses: ArrayLike,
    segmentation,
    *,
    reference_labels: ArrayLike | None = None,
) -> Path:
    """Draw a segmentation: position over time coloured by mode, projected weights beneath.

    Parameters
    ----------
    path : output image file (PNG, or any format matplotlib writes)
    t : (N,) [s]
    poses : (N, 4, 4) object in base [m]
    segmentation : contactlearn.segmentation.Segmentation of these frames
    reference_labels : (N,) int, optional
        Labels to compare with (e.g. a file's stored labels), drawn as a strip.

    Returns
    -------
    Path of the written file
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    t = np.asarray(t, dtype=np.float64)
    positions = np.asarray(poses, dtype=np.float64)[:, :3, 3]
    labels = np.asarray(segmentation.labels)
    colours = plt.get_cmap("tab10")
    rows = 3 if reference_labels is not None else 2
    fig, axes = plt.subplots(
        rows, 1, sharex=True, figsize=(9, 2.2 * rows + 1), height_ratios=[3, 2, 0.6][:rows]
    )
    ax_pose, ax_weights = axes[0], axes[1]
    for axis, name in enumerate("xyz"):
        ax_pose.plot(t, positions[:, axis], color="0.75", lw=0.8, zorder=1)
        ax_pose.scatter(t, positions[:, axis], c=colours(labels % 10), s=5, zorder=2)
        ax_pose.annotate(
            name,
            (t[-1], positions[-1, axis]),
            xytext=(4, 0),
            textcoords="offset points",
            va="center",
        )
    for start in segmentation.boundaries():
        for ax in axes:
            ax.axvline(t[start], color="k", lw=0.8, ls="--")
    ax_pose.set_ylabel("position [m]")
    ax_pose.set_title(f"segmentation: {segmentation.n_modes} modes")
    for mode in range(segmentation.weights.shape[1]):
        ax_weights.plot(
            t, segmentation.weights[:, mode], color=colours(mode % 10), label=f"mode {mode}"
        )
    ax_weights.set_ylabel("projected weight")
    ax_weights.set_ylim(-0.05, 1.05)
    ax_weights.legend(loc="center right", fontsize=8)
    if reference_labels is not None:
        reference = np.asarray(reference_labels)
        axes[2].scatter(t, np.zeros_like(t), c=colours(reference % 10), s=12, marker="s")
        agreement = np.mean(reference == labels)
        axes[2].set_yticks([])
        axes[2].set_ylabel("reference", rotation=0, ha="right", va="center")
        axes[2].set_title(f"agreement with reference: {100 * agreement:.1f} %", fontsize=9)
    axes[-1].set_xlabel("t [s]")
    fig.tight_layout()
    path = Path(path)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
