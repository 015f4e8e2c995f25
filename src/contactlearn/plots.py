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
    written = []
    for demo in result.demos:
        path = out / f"segmentation_{Path(demo.demo.source).stem}.png"
        labels = demo.demo.labels
        plot_segmentation(
            path,
            demo.t,
            demo.poses.poses,
            demo.segmentation,
            reference_labels=None if labels is None else labels[demo.poses.kept],
        )
        written.append(path)
    for index, (mode, fit) in enumerate(zip(result.model.modes, result.fits, strict=True)):
        frames = np.concatenate([d.poses.poses[d.segmentation.labels == index] for d in result.demos])
        path = out / f"mode_{index}_{mode.name}.png"
        plot_constraint_fit(path, frames, fit, title=f"mode {index}: {mode.name}")
        written.append(path)
    return written


# --- lifting (contactlearn lift --plot) -----------------------------------------------------


def plot_lift(path: str | os.PathLike[str], image: Any, lifted: Any, camera: Any) -> Path:
    """Draw a lifting: the keypoints on the image plane, and in 3-D with the camera.

    Parameters
    ----------
    path : image file (PNG by suffix); written via a temp file, then renamed
    image : contactlearn.demonstration.ImageKeypoints
    lifted : contactlearn.keypoints.LiftedKeypoints of ``image``
    camera : contactlearn.camera.PinholeCamera

    Returns
    -------
    Path of the written file
    """
    import numpy as np

    plt = _pyplot()
    fig = plt.figure(figsize=(12, 5.5))
    flat = fig.add_subplot(1, 2, 1)
    space = fig.add_subplot(1, 2, 2, projection="3d")
    keypoints = lifted.demo.keypoints
    for k in range(image.pixels.shape[1]):
        colour = plt.get_cmap("tab10")(k % 10)
        uv = image.pixels[:, k]
        flat.plot(uv[lifted.kept, 0], uv[lifted.kept, 1], ".", ms=2, color=colour, label=f"kp{k}")
        flat.plot(uv[~lifted.kept, 0], uv[~lifted.kept, 1], "x", ms=4, color=colour)
        space.plot(*keypoints[:, k].T, ".", ms=2, color=colour)
    if camera.width is not None:
        flat.set_xlim(-0.5, camera.width - 0.5)
        flat.set_ylim(camera.height - 0.5, -0.5)
    else:
        flat.invert_yaxis()
    flat.set_aspect("equal")
    flat.set(xlabel="u [px]", ylabel="v [px]",
             title=f"image: {lifted.n_dropped} of {image.n_frames} frames dropped (x)")  # fmt: skip
    flat.legend(loc="upper right", fontsize=8)
    from .keypoints import camera_poses

    T = camera_poses(image, camera)[0]
    reach = np.linalg.norm(keypoints[0, 0] - T[:3, 3])  # the optical axis is drawn to 30 % of it
    space.plot(*T[:3, 3], "k^", ms=8, label="camera")
    space.plot(*np.stack([T[:3, 3], T[:3, 3] + 0.3 * reach * T[:3, 2]]).T, "k-", lw=1)
    space.set(xlabel="x [m]", ylabel="y [m]", zlabel="z [m]", title="keypoints in the base frame")
    space.legend(loc="upper right", fontsize=8)
    _equal_3d(space)
    fig.tight_layout()
    return _save(fig, path)


# --- segmentation (contactlearn segment --plot, fit --plot) ---------------------------------


def plot_segmentation(
    path: str | os.PathLike[str],
    t: Any,
    poses: Any,
    segmentation: Any,
    *,
    reference_labels: Any = None,
) -> Path:
    """Draw a segmentation: position over time coloured by mode, projected weights beneath.

    Parameters
    ----------
    path : image file (PNG by suffix); written via a temp file, then renamed
    t : (N,) [s]
    poses : (N, 4, 4) object in base [m]
    segmentation : contactlearn.segmentation.Segmentation of these frames
    reference_labels : (N,) int, optional
        Labels to compare with (a file's stored labels), drawn as a strip with the agreement.

    Returns
    -------
    Path of the written file
    """
    import numpy as np

    plt = _pyplot()
    t = np.asarray(t, dtype=np.float64)
    positions = np.asarray(poses, dtype=np.float64)[:, :3, 3]
    labels = np.asarray(segmentation.labels)
    colour = plt.get_cmap("tab10")
    rows = 2 if reference_labels is None else 3
    fig, axes = plt.subplots(
        rows, 1, sharex=True, figsize=(9, 2.2 * rows + 1), height_ratios=[3, 2, 0.6][:rows]
    )
    for axis, name in enumerate("xyz"):
        axes[0].plot(t, positions[:, axis], color="0.75", lw=0.8, zorder=1)
        axes[0].scatter(t, positions[:, axis], c=colour(labels % 10), s=5, zorder=2)
        axes[0].annotate(
            name, (t[-1], positions[-1, axis]), xytext=(4, 0), textcoords="offset points", va="center"
        )
    axes[0].set_ylabel("object position [m]")
    axes[0].set_title(f"segmentation: {segmentation.n_modes} modes (colour: mode)")
    for mode in range(segmentation.weights.shape[1]):
        axes[1].plot(t, segmentation.weights[:, mode], color=colour(mode % 10), label=f"mode {mode}")
    axes[1].set_ylabel("projected GMM weight")
    axes[1].set_ylim(-0.05, 1.05)
    axes[1].legend(loc="center right", fontsize="small")
    if reference_labels is not None:
        reference = np.asarray(reference_labels)
        axes[2].scatter(t, np.zeros_like(t), c=colour(reference % 10), s=12, marker="s")
        axes[2].set_yticks([])
        axes[2].set_ylabel("reference", rotation=0, ha="right", va="center")
        agreement = 100 * np.mean(reference == labels)
        axes[2].set_title(f"agreement with the reference labels: {agreement:.1f} %", fontsize=9)
    for start in segmentation.boundaries():
        for ax in axes:
            ax.axvline(t[start], color="k", lw=0.8, ls="--")
    axes[-1].set_xlabel("t [s]")
    fig.tight_layout()
    path = Path(path)
    _save_figure(fig, path)
    plt.close(fig)
    return path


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

    _save_figure(fig, Path(path))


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


# --- constraint fits (contactlearn fit --plot) ------------------------------------------------


def plot_constraint_fit(ax_or_path: Any, poses: Any, fit: Any, *, title: str | None = None) -> None:
    """Draw one mode's frames in 3-D with its fitted geometry.

    The object origin's path (inliers dark, rejected frames grey); ``radius``: the centre and the
    patch of the sphere the frames cover; ``point``: the centre and the point's path;
    ``line_on_plane``: a patch of the plane and the paths of the edge points p0, p1; ``hinge``:
    the axis c0-c1 and the paths of p0, p1. Axes are equal [m], base frame.

    Parameters
    ----------
    ax_or_path : a matplotlib 3-D Axes to draw into, or an image path (PNG by suffix), written via
        a temp file in the same folder and renamed
    poses : (N, 4, 4) object in base frame [m], the frames the fit was made on
    fit : contactlearn.constraints.fit.ConstraintFit
    title : default: the type and its rms
    """
    import numpy as np
    from matplotlib.figure import Figure

    poses = np.asarray(poses, dtype=np.float64)
    if isinstance(ax_or_path, (str, os.PathLike)):
        fig = Figure(figsize=(6.5, 5.5), layout="constrained")
        ax = fig.add_subplot(projection="3d")
    else:
        fig, ax = None, ax_or_path
    origin = poses[:, :3, 3]
    inliers = np.asarray(fit.inliers, dtype=bool) if len(fit.inliers) == len(poses) else None
    if inliers is None:
        ax.plot(*origin.T, ".", ms=2, color="k", label="frames")
    else:
        ax.plot(*origin[inliers].T, ".", ms=2, color="k", label="frames")
        if (~inliers).any():
            ax.plot(*origin[~inliers].T, "x", ms=3, color="0.6", label="rejected")
    drawn = _draw_geometry(ax, poses, fit)
    _equal_axes(ax, np.vstack([origin, drawn]))
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_zlabel("z [m]")
    ax.legend(loc="upper left", fontsize="small")
    rms = "" if fit.type == "free" else f", rms {fit.rms * 1e3:.2f} mm"
    ax.set_title(title or f"{fit.type}{rms}")
    if fig is not None:
        _save_figure(fig, Path(ax_or_path))


def _draw_geometry(ax: Any, poses: Any, fit: Any) -> Any:
    """Draw the fitted geometry; return the points (M, 3) the axes must show."""
    import numpy as np

    params = fit.params
    if fit.type == "radius":
        center, radius = params["center"], float(params["radius"])
        directions = poses[:, :3, 3] - center
        directions /= np.linalg.norm(directions, axis=1, keepdims=True)
        mean = directions.mean(axis=0)
        mean /= np.linalg.norm(mean)
        spread = np.arccos(np.clip(directions @ mean, -1, 1)).max() * 1.3 + 0.02
        u, v = _orthonormal(mean)
        polar, azimuth = np.meshgrid(np.linspace(0, spread, 8), np.linspace(0, 2 * np.pi, 25))
        patch = (np.cos(polar)[..., None] * mean + np.sin(polar)[..., None]
                 * (np.cos(azimuth)[..., None] * u + np.sin(azimuth)[..., None] * v))  # fmt: skip
        surface = center + radius * patch
        ax.plot_wireframe(*np.moveaxis(surface, -1, 0), color="C0", lw=0.4, alpha=0.6)
        ax.plot(*center[:, None], "o", color="C3", label=f"centre, r = {radius:.3f} m")
        return center[None]
    elif fit.type == "point":
        track = np.einsum("nij,j->ni", poses[:, :3, :3], params["point"]) + poses[:, :3, 3]
        ax.plot(*track.T, "-", color="C1", lw=0.8, label="point (object)")
        ax.plot(*params["center"][:, None], "o", color="C3", label="centre (base)")
        return track
    elif fit.type == "line_on_plane":
        tracks = [np.einsum("nij,j->ni", poses[:, :3, :3], params[k]) + poses[:, :3, 3]
                  for k in ("p0", "p1")]  # fmt: skip
        points = np.vstack(tracks)
        normal, offset = params["normal"], float(params["offset"])
        u, v = _orthonormal(normal)
        mean = points.mean(axis=0)
        mean = mean - (normal @ mean - offset) * normal
        half = 0.5 * np.ptp(points @ np.column_stack([u, v]), axis=0).max() + 0.01
        a, b = np.meshgrid(np.linspace(-half, half, 2), np.linspace(-half, half, 2))
        plane = mean + a[..., None] * u + b[..., None] * v
        ax.plot_surface(*np.moveaxis(plane, -1, 0), color="C0", alpha=0.25)
        for k, track in enumerate(tracks):
            ax.plot(*track.T, "-", color=f"C{k + 1}", lw=0.8, label=f"edge point p{k}")
        return points
    elif fit.type == "hinge":
        tracks = []
        for k in (0, 1):
            tracks.append(np.einsum("nij,j->ni", poses[:, :3, :3], params[f"p{k}"]) + poses[:, :3, 3])
            ax.plot(*tracks[-1].T, "-", color=f"C{k + 1}", lw=0.8, label=f"hinge point p{k}")
        c0, c1 = params["c0"], params["c1"]
        axis = np.vstack([c0 - 0.5 * (c1 - c0), c1 + 0.5 * (c1 - c0)])
        ax.plot(*axis.T, "-", color="C3", lw=2, label="hinge axis c0-c1")
        return np.vstack([axis, *tracks])
    return np.zeros((0, 3))


def _orthonormal(n: Any) -> tuple[Any, Any]:
    """Two unit vectors completing ``n`` to an orthonormal basis."""
    import numpy as np

    helper = np.eye(3)[np.argmin(np.abs(n))]
    u = np.cross(n, helper)
    u /= np.linalg.norm(u)
    return u, np.cross(n, u)


def _equal_axes(ax: Any, points: Any) -> None:
    import numpy as np

    centre = (points.max(axis=0) + points.min(axis=0)) / 2
    half = max(np.ptp(points, axis=0).max() / 2, 0.01)
    ax.set_xlim(centre[0] - half, centre[0] + half)
    ax.set_ylim(centre[1] - half, centre[1] + half)
    ax.set_zlim(centre[2] - half, centre[2] + half)


def _save_figure(fig: Any, path: Path) -> None:
    """Write through :func:`contactlearn.fileio.atomic_output` (missing folders are created)."""
    from .fileio import atomic_output

    with atomic_output(path) as tmp:
        fig.savefig(tmp, dpi=120)


# --- closed loop in simulation (contactlearn demo) -------------------------------------------


def _shade_true_modes(ax, t, modes, colours) -> None:
    """Shade the time axis by mode: one translucent band per contiguous run."""
    import numpy as np

    starts = np.flatnonzero(np.diff(modes)) + 1
    bounds = [0, *starts, len(t) - 1]
    for a, b in zip(bounds[:-1], bounds[1:], strict=True):
        ax.axvspan(t[a], t[b], color=colours(int(modes[a]) % 10), alpha=0.12, lw=0)


def _mark_perturbations(ax, perturbations, *, label: bool) -> None:
    for p in perturbations:
        ax.axvspan(p.start, p.end, facecolor="none", edgecolor="0.2", hatch="//", lw=0.6)
        if label:
            ax.annotate(
                p.kind,
                (p.start, 0.0),
                xycoords=("data", "axes fraction"),
                xytext=(2, 3),
                textcoords="offset points",
                fontsize=8,
            )


def plot_episode(path: str | os.PathLike[str], log: Any, model: Any, *, title: str) -> Path:
    """Forces, residuals and modes over time of one closed-loop episode.

    Ground-truth modes are shaded in every panel, perturbations hatched and named, the
    monitor's free-space force threshold dashed.

    Parameters
    ----------
    path : output PNG
    log : contactlearn.sim.loop.EpisodeLog
    model : contactlearn.model.TaskModel the monitor ran on
    title : figure title
    """
    import numpy as np

    plt = _pyplot()
    colours = plt.get_cmap("tab10")
    t = log.t
    fig, (ax_f, ax_r, ax_m) = plt.subplots(3, 1, sharex=True, figsize=(10, 7.5), height_ratios=[3, 3, 1.4])
    force = log.wrench[:, :3]
    for axis, name in enumerate("xyz"):
        ax_f.plot(t, force[:, axis], lw=0.6, label=f"$F_{name}$")
    ax_f.plot(t, np.linalg.norm(force, axis=1), color="k", lw=0.9, label="|F|")
    ax_f.axhline(model.monitor["force_threshold"], color="k", ls="--", lw=0.7, label="free-space threshold")
    ax_f.set_ylabel("force at object [N]\n(base axes)")
    ax_f.legend(loc="upper left", ncol=5, fontsize=8)
    mode_names = model.mode_names
    for index, mode in enumerate(model.modes):
        if mode.constraint_type != "free":
            ax_r.plot(
                t, log.residuals[:, index], color=colours(index % 10), lw=0.8, label=f"residual {mode.name}"
            )
    ax_r.set_ylabel("residual $\\|F - J^+ J F\\|$ [N]")
    ax_r.legend(loc="upper left", fontsize=8)
    ax_m.step(t, log.true_mode, where="post", color="k", lw=1.6, label="true")
    ax_m.step(t, log.mode, where="post", color="tab:red", lw=0.9, ls="--", label="monitor")
    ax_m.set_yticks(range(len(mode_names)), mode_names, fontsize=8)
    ax_m.set_ylim(-0.5, len(mode_names) - 0.5)
    ax_m.legend(loc="lower right", fontsize=8, ncol=2)
    ax_m.set_xlabel("t [s]")
    for ax in (ax_f, ax_r, ax_m):
        _shade_true_modes(ax, t, log.true_mode, colours)
        _mark_perturbations(ax, log.perturbations, label=ax is ax_f)
    ax_f.set_title(title)
    fig.tight_layout()
    return _save(fig, path)


def plot_geometry_vs_truth(
    path: str | os.PathLike[str], frames: list[Any], model: Any, truth: list[dict[str, Any]], *, title: str
) -> Path:
    """The demonstrated frames of each mode with the fitted geometry against the true one, 3-D.

    Parameters
    ----------
    path : output PNG
    frames : per model mode, (N_i, 4, 4) object in base [m] of its demonstrated frames
    model : contactlearn.model.TaskModel
    truth : per mode in time order, the true constraint as ``{"type": ..., **params}`` in the
        parameter layout of the constraint types (``radius``: center, radius; ``line_on_plane``:
        normal, offset; ``hinge``: c0, c1), or ``{"type": "free"}``
    title : figure title
    """
    import numpy as np

    plt = _pyplot()
    colours = plt.get_cmap("tab10")
    fig = plt.figure(figsize=(8, 7))
    ax = fig.add_subplot(projection="3d")
    for index, (mode, poses) in enumerate(zip(model.modes, frames, strict=True)):
        p = np.asarray(poses)[:, :3, 3]
        ax.scatter(*p.T, s=3, color=colours(index % 10), alpha=0.6, label=f"demo: {mode.name}")
        centre = p.mean(axis=0)
        _draw_constraint(
            ax,
            {"type": mode.constraint_type, **mode.params},
            centre,
            colour=colours(index % 10),
            style="-",
            label=f"fitted {mode.name}",
        )
        if index < len(truth):
            _draw_constraint(
                ax,
                truth[index],
                centre,
                colour="k",
                style=":",
                label=f"true, mode {index}" if truth[index]["type"] != "free" else None,
            )
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_zlabel("z [m]")
    _equal_3d(ax)
    ax.legend(loc="upper left", fontsize=7)
    ax.set_title(title)
    fig.tight_layout()
    return _save(fig, path)


def _draw_constraint(ax, constraint: dict[str, Any], near, *, colour, style: str, label) -> None:
    """Sphere cap (radius), plane patch (line_on_plane) or hinge axis (hinge) near ``near``."""
    import numpy as np

    kind = constraint["type"]
    if kind == "radius":
        c, r = np.asarray(constraint["center"]), float(constraint["radius"])
        ax.scatter(*c, marker="x" if style == "-" else "+", s=60, color=colour)
        u = (np.asarray(near) - c) / max(np.linalg.norm(np.asarray(near) - c), 1e-9)
        for circle in _great_circles(c, r, u):
            ax.plot(*circle.T, color=colour, ls=style, lw=0.9, label=label)
            label = None
    elif kind == "line_on_plane":
        n, d = np.asarray(constraint["normal"]), float(constraint["offset"])
        corners = _plane_patch(n, d, near, half=0.12)
        ax.plot(*corners.T, color=colour, ls=style, lw=1.0, label=label)
    elif kind == "hinge":
        axis = np.vstack([constraint["c0"], constraint["c1"]])
        ax.plot(*axis.T, color=colour, ls=style, lw=2.0, marker="o", ms=3, label=label)


def _great_circles(c, r, u, span: float = 0.9):
    """Two arcs (each (60, 3)) of the sphere (c, r) through the point c + r u, ``span`` rad long."""
    import numpy as np

    s = np.linspace(-span, span, 60)[:, None]
    return [c + r * (np.cos(s) * u + np.sin(s) * w) for w in _orthonormal(u)]


def _plane_patch(n, d, near, *, half: float):
    """Closed outline (5, 3) of a square patch of the plane n.x = d centred under ``near``."""
    import numpy as np

    n = n / np.linalg.norm(n)
    centre = near - (n @ near - d) * n
    a, b = _orthonormal(n)
    corners = [centre + half * (sa * a + sb * b) for sa, sb in ((1, 1), (1, -1), (-1, -1), (-1, 1))]
    return np.vstack([*corners, corners[0]])


def _equal_3d(ax) -> None:
    import numpy as np

    limits = np.array([ax.get_xlim3d(), ax.get_ylim3d(), ax.get_zlim3d()])
    centre, radius = limits.mean(axis=1), (limits[:, 1] - limits[:, 0]).max() / 2
    ax.set_xlim3d(centre[0] - radius, centre[0] + radius)
    ax.set_ylim3d(centre[1] - radius, centre[1] + radius)
    ax.set_zlim3d(centre[2] - radius, centre[2] + radius)


def _save(fig, path: str | os.PathLike[str]) -> Path:
    path = Path(path)
    _save_figure(fig, path)
    _pyplot().close(fig)
    return path


# --- vision ----------------------------------------------------------------------------------


def _image_grid(n: int, *, width: float = 3.2) -> tuple[Any, Any]:
    import numpy as np

    plt = _pyplot()
    cols = min(n, 4)
    rows = int(np.ceil(n / cols))
    fig, axes = plt.subplots(rows, cols, figsize=(width * cols, 0.8 * width * rows), squeeze=False)
    for ax in axes.ravel():
        ax.set_axis_off()
    return fig, axes.ravel()


def plot_labels(path: str | os.PathLike[str], data: Any, *, marked: list[int] = (), count: int = 8) -> Path:
    """Labels projected into training views: filled where visible, x where hidden.

    Parameters
    ----------
    path : image file (PNG)
    data : contactlearn.vision.labels.TrainingSet
    marked : the views marked by hand (shown first)
    count : views shown
    """
    import numpy as np

    plt = _pyplot()
    rest = [i for i in np.linspace(0, data.n_views - 1, count).astype(int) if i not in marked]
    views = [*marked, *rest][:count]
    fig, axes = _image_grid(len(views))
    for ax, view in zip(axes, views, strict=False):
        ax.imshow(data.images[view])
        for k in range(data.n_keypoints):
            colour = plt.get_cmap("tab10")(k % 10)
            u, v = data.pixels[view, k]
            shown = data.visible[view, k]
            ax.plot(u, v, "o" if shown else "x", ms=7, mfc=colour if shown else "none", mec="white", mew=1.0,
                    color=colour)  # fmt: skip
        ax.set_title(("marked " if view in marked else "") + f"view {view}", fontsize=9)
    fig.tight_layout()
    _save_figure(fig, Path(path))
    return Path(path)


def plot_training_loss(path: str | os.PathLike[str], loss: Any, metrics: dict[str, Any]) -> Path:
    """The training loss per step (and its running mean), with the held-out pixel error.

    Parameters
    ----------
    path : image file (PNG)
    loss : (S,) loss per step
    metrics : the detector's metrics (``held_out_error_px_median``, ``train_seconds``)
    """
    import numpy as np

    plt = _pyplot()
    loss = np.asarray(loss)
    fig, ax = plt.subplots(figsize=(7, 3.5))
    steps = np.arange(1, len(loss) + 1)
    ax.semilogy(steps, loss, color="0.75", lw=0.8, label="per step")
    window = max(len(loss) // 50, 1)
    ax.semilogy(steps[window - 1 :], np.convolve(loss, np.ones(window) / window, mode="valid"), color="C0",
                label=f"mean of {window}")  # fmt: skip
    median = metrics.get("held_out_error_px_median")
    held = "" if median is None else f"; held-out views: median error {median:.2f} px"
    ax.set(xlabel="step", ylabel="weighted cross entropy",
           title=f"training, {metrics.get('train_seconds', float('nan')):.0f} s{held}")  # fmt: skip
    ax.legend(fontsize=8)
    fig.tight_layout()
    _save_figure(fig, Path(path))
    return Path(path)


def plot_detections(
    path: str | os.PathLike[str], images: Any, pixels: Any, truth: Any = None, *, times: Any = None
) -> Path:
    """Detected keypoints (+) on images, and the true ones (o) when known.

    Parameters
    ----------
    path : image file (PNG)
    images : (N, H, W, 3) uint8
    pixels : (N, K, 2) [px] detections (NaN: missed)
    truth : (N, K, 2) [px] or None
    times : (N,) [s] shown in the titles, or None
    """
    import numpy as np

    plt = _pyplot()
    fig, axes = _image_grid(len(images))
    for i, ax in enumerate(axes[: len(images)]):
        ax.imshow(images[i])
        for k in range(pixels.shape[1]):
            colour = plt.get_cmap("tab10")(k % 10)
            if truth is not None:
                ax.plot(*truth[i, k], "o", ms=9, mfc="none", mec=colour, mew=1.2)
            ax.plot(*pixels[i, k], "+", ms=9, color="white", mew=2.5)
            ax.plot(*pixels[i, k], "+", ms=9, color=colour, mew=1.2)
        missed = int(np.count_nonzero(~np.all(np.isfinite(pixels[i]), axis=-1)))
        title = f"t = {times[i]:.1f} s" if times is not None else f"frame {i}"
        ax.set_title(title + (f", {missed} missed" if missed else ""), fontsize=9)
    fig.tight_layout()
    _save_figure(fig, Path(path))
    return Path(path)
