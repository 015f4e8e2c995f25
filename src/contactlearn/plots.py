"""Figures. matplotlib is imported inside the functions only (Agg backend), never by the core.

Each stage owns its figure functions here; a CLI command that produces a result can draw it.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from .bags import Replay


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


# --- replay (contactlearn replay --plot) -----------------------------------------------------

def plot_replay(replay: Replay, path: str | Path, *, title: str | None = None) -> None:
    """Draw a replay like the paper's Fig. 6 and save it as an image (PNG by suffix).

    Top: force components at the object (base axes) and their norm, with the free-space
    threshold. Bottom: residual per constrained mode. Both panels are shaded by the detected mode; samples the
    monitor flagged invalid are marked along the bottom edge of the residual panel.

    Parameters
    ----------
    replay : Replay
        Output of :func:`contactlearn.bags.replay_recording`.
    path : str or Path
        Image file; written via a temp file in the same folder, then renamed.
    title : str, optional
        Default: the bag's file name.
    """
    import tempfile

    import numpy as np
    from matplotlib.figure import Figure

    fig = Figure(figsize=(9, 5.5), layout="constrained")
    ax_force, ax_res = fig.subplots(2, 1, sharex=True)
    force = replay.wrench_object[:, :3]
    for k, axis in enumerate("xyz"):
        ax_force.plot(replay.t, force[:, k], lw=0.8, label=f"$F_{axis}$")
    ax_force.plot(replay.t, np.linalg.norm(force, axis=1), "k", lw=1.2, label=r"$\|F\|$")
    ax_force.axhline(replay.force_threshold, color="k", ls=":", lw=0.8, label="free-space threshold")
    ax_force.set_ylabel("force at object [N]")
    ax_force.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize="small")
    colours = _mode_colours(replay)
    for j, (name, kind) in enumerate(zip(replay.mode_names, replay.mode_types, strict=True)):
        if kind != "free":  # the free mode's residual is ||f||, drawn above
            ax_res.plot(replay.t, replay.residuals[:, j], color=colours[name], lw=1.0, label=name)
    invalid = ~replay.valid
    if np.any(invalid):
        ax_res.plot(
            replay.t[invalid], np.zeros(np.count_nonzero(invalid)), "rx", ms=3, label="invalid sample"
        )
    ax_res.set_ylabel("residual [N]")
    ax_res.set_xlabel("time [s]")
    _shade_modes(replay, (ax_force, ax_res), colours)
    ax_res.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize="small")
    ax_force.set_title(title or f"Replay of {Path(replay.source).name}: detected mode shaded")

    path = Path(path)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.stem}.", suffix=path.suffix)
    os.close(fd)
    try:
        fig.savefig(tmp, dpi=120)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def _mode_colours(replay: Replay) -> dict[str, str]:
    """One colour per mode: modes with residuals first (their line and shading match)."""
    names = dict.fromkeys([*replay.mode_names, *replay.mode.tolist()])
    return {name: f"C{i % 10}" for i, name in enumerate(names)}


def _shade_modes(replay: Replay, axes: tuple, colours: dict[str, str]) -> None:
    """Shade each run of one detected mode in its colour, with a legend entry per mode seen."""
    import numpy as np
    from matplotlib.patches import Patch

    change = np.flatnonzero(replay.mode[1:] != replay.mode[:-1]) + 1
    starts = np.concatenate([[0], change])
    ends = np.concatenate([change, [len(replay.t)]])
    t_edges = np.concatenate([replay.t, [replay.t[-1]]])
    for start, end in zip(starts, ends, strict=True):
        colour = colours[replay.mode[start]]
        for ax in axes:
            ax.axvspan(t_edges[start], t_edges[end], color=colour, alpha=0.12, lw=0)
    seen = [name for name in colours if name in set(replay.mode.tolist())]
    handles = [Patch(color=colours[name], alpha=0.3, label=f"mode: {name}") for name in seen]
    axes[0].figure.legend(handles=handles, loc="outside lower center", ncols=len(handles), fontsize="small")
