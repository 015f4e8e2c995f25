"""The calibration figure (``contactlearn calibrate --plot``): reprojected corners on a few
images, the reprojection error per image, and the camera poses in 3-D. matplotlib is imported
inside the function only."""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from ..geometry import invert_pose, transform_points
from ..plots import _equal_3d, _pyplot, _save
from .calibrate import Calibration

#: Residual arrows are drawn this many times longer than they are, to be seen.
ARROW_GAIN = 20.0


def plot_calibration(path: str | os.PathLike[str], result: Calibration, images: Sequence[NDArray]) -> Path:
    """Draw a calibration: the worst, median and best used images with their corners found (o)
    and reprojected (+, residuals x20), the error per image, and the cameras around the board.

    Parameters
    ----------
    path : PNG file
    result : the calibration
    images : the N images it was computed from, (H, W) or (H, W, 3)

    Returns
    -------
    Path of the written file
    """
    plt = _pyplot()
    fig = plt.figure(figsize=(15, 9))
    shown = _images_to_show(result)
    for k, i in enumerate(shown):
        _draw_image(fig.add_subplot(2, 3, k + 1), result, images[i], i)
    _draw_errors(fig.add_subplot(2, 3, 4 if len(shown) else 1), result)
    space = fig.add_subplot(2, 3, (5, 6), projection="3d")
    _draw_poses(space, result)
    fig.tight_layout()
    return _save(fig, path)


def _images_to_show(result: Calibration) -> list[int]:
    """The worst, median and best used images by reprojection error."""
    used = np.flatnonzero(result.used)
    order = used[np.argsort(result.view_rms[used])[::-1]]
    return list(dict.fromkeys([order[0], order[len(order) // 2], order[-1]]))


def _draw_image(ax, result: Calibration, image: NDArray, i: int) -> None:
    found = result.detections[i]
    j = int(np.count_nonzero(result.used[:i]))
    poses = result.intrinsics if result.refinement is None else result.refinement  # alike the camera
    T = poses.T_board_in_camera[j]
    projected, _ = result.camera.project(transform_points(T, result.board.corners[found.ids]))
    ax.imshow(image, cmap="gray", vmin=0, vmax=255)
    ax.plot(*found.pixels.T, "o", mfc="none", mec="tab:blue", ms=5, label="found")
    ax.plot(*projected.T, "+", color="tab:red", ms=6, label="reprojected")
    tips = found.pixels + ARROW_GAIN * (projected - found.pixels)
    ax.plot(*_segments(found.pixels, tips).T, "-", color="tab:red", lw=0.8)
    ax.set_title(
        f"{result.names[i]}: {result.view_rms[i]:.3f} px rms (residuals x{ARROW_GAIN:g})", fontsize=9
    )
    ax.set_axis_off()
    ax.legend(loc="lower right", fontsize=7)


def _draw_errors(ax, result: Calibration) -> None:
    n = len(result.names)
    rms = np.nan_to_num(result.view_rms)
    ax.bar(np.arange(n), rms, color=np.where(result.used, "tab:blue", "lightgrey"))
    ax.axhline(result.intrinsics.rms, color="k", lw=1, ls="--", label=f"all: {result.intrinsics.rms:.3f} px")
    for i in np.flatnonzero(~result.used):
        ax.text(
            i, 0.0, " " + result.rejected[result.names[i]], rotation=90, fontsize=7, va="bottom", ha="center"
        )
    ax.set(xlabel="image", ylabel="reprojection error [px rms]", title="error per image (grey: rejected)")
    if result.hand_eye is not None:
        twin = ax.twinx()
        residual = np.full(n, np.nan)
        residual[result.used] = result.hand_eye.translation_residual * 1e3
        twin.plot(np.arange(n), residual, "o", color="tab:orange", ms=4, label="board via robot")
        twin.set_ylabel("board position via robot - mean [mm]", color="tab:orange")
        twin.legend(loc="upper right", fontsize=8)
    ax.legend(loc="upper left", fontsize=8)


def _draw_poses(ax, result: Calibration) -> None:
    """Cameras (and TCPs) around the board, in the base frame with a hand-eye, else in the board's."""
    corners = result.board.corners
    outline = corners[[0, result.board.pattern_size[0] - 1, -1, -result.board.pattern_size[0], 0]]
    if result.hand_eye is not None:
        frame, board = "base", result.hand_eye.T_board_in_base
        cameras = result.T_tcp_in_base[result.used] @ result.camera.T_camera_in_tcp
        tcps = result.T_tcp_in_base[result.used]
    else:
        frame, board = "board", np.eye(4)
        cameras, tcps = invert_pose(result.intrinsics.T_board_in_camera), None
    ax.plot(*transform_points(board, outline).T, "k-", lw=1.5, label="board")
    reach = 0.3 * np.median(np.linalg.norm(cameras[:, :3, 3] - board[:3, 3], axis=1))
    ax.plot(*cameras[:, :3, 3].T, "^", color="tab:blue", ms=4)
    ax.plot(
        *_segments(cameras[:, :3, 3], cameras[:, :3, 3] + reach * cameras[:, :3, 2]).T,
        "-",
        color="tab:blue",
        lw=0.8,
    )
    if tcps is not None:
        ax.plot(*tcps[:, :3, 3].T, ".", color="tab:orange", ms=5, label="TCP")
        ax.plot(*_segments(tcps[:, :3, 3], cameras[:, :3, 3]).T, "-", color="grey", lw=0.8)
    ax.plot([], [], "^-", color="tab:blue", label="camera (optical axis)")
    ax.set(xlabel="x [m]", ylabel="y [m]", zlabel="z [m]", title=f"camera poses in the {frame} frame")
    ax.legend(loc="upper right", fontsize=8)
    _equal_3d(ax)


def _segments(starts: NDArray, ends: NDArray) -> NDArray:
    """(3 M, D) one polyline of the M segments start -> end, NaN between them."""
    return np.stack([starts, ends, np.full_like(starts, np.nan)], axis=1).reshape(-1, starts.shape[1])
