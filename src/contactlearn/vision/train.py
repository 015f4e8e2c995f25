"""Training the keypoint detector from scratch on the CPU (nothing is downloaded).

Each step draws a batch of square crops from the training views (most around a labelled
keypoint, some anywhere), each scaled, rotated and moved at random, recoloured (brightness,
contrast, saturation, white balance), blurred, given sensor noise and, with some chance, partly
covered by a hand-like blob (a forearm and a palm of a random skin-like colour); a keypoint
under the blob counts as hidden. The targets are Gaussian heatmaps at the keypoints' exact
(sub-pixel) places, zero where a keypoint is hidden or off the crop; the loss is a binary cross
entropy weighted toward the peaks (Adam, cosine-decayed learning rate). A share of the views
is held out: the pixel error on them, measured on whole frames without augmentation, is the
number that says how good the detector is.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..errors import ContactLearnError
from .detector import MULTIPLE, STRIDE, KeypointDetector, build_net, import_torch, to_tensor
from .labels import TrainingSet


@dataclass(frozen=True)
class TrainSettings:
    """How the detector is trained.

    Attributes
    ----------
    steps : optimisation steps
    batch_size : crops per step
    crop : [px] side of the square training crops (a multiple of 8)
    learning_rate : Adam's initial rate, decayed to 0 along a cosine
    sigma : [px] standard deviation of the target heatmaps' Gaussians, in image pixels
    scale : largest zoom factor (crops are zoomed by a factor in [1/scale, scale])
    rotation : [rad] largest rotation of a crop
    colour : largest relative change of brightness, contrast and saturation
    blur : [px] largest standard deviation of the Gaussian blur
    occlusion : chance that a crop is partly covered by a hand-like blob
    near_keypoint : share of crops centred near a labelled keypoint (the rest anywhere)
    held_out : share of the views kept out of training, to measure the pixel error on
    channels : the net's widths (:func:`~.detector.build_net`)
    threshold : the trained detector's confidence threshold
    seed : seeds the split, the net's initial weights and every augmentation draw
    threads : CPU threads for PyTorch (None: its default)
    """

    steps: int = 800
    batch_size: int = 16
    crop: int = 96
    learning_rate: float = 3e-3
    sigma: float = 2.0
    scale: float = 1.3
    rotation: float = 0.5
    colour: float = 0.3
    blur: float = 1.2
    occlusion: float = 0.4
    near_keypoint: float = 0.85
    held_out: float = 0.15
    channels: tuple[int, int] = (32, 64)
    threshold: float = 0.5
    seed: int = 0
    threads: int | None = None

    def __post_init__(self) -> None:
        if self.crop % MULTIPLE or self.crop < 2 * MULTIPLE:
            msg = f"training: crop {self.crop} px; expected a multiple of {MULTIPLE}, at least {2 * MULTIPLE}"
            raise ContactLearnError(msg)
        if not 0.0 <= self.held_out < 1.0 or self.steps < 1 or self.batch_size < 1:
            msg = "training: expected steps >= 1, batch_size >= 1 and 0 <= held_out < 1"
            raise ContactLearnError(msg)


@dataclass(frozen=True)
class TrainingResult:
    """A trained detector and how training went.

    Attributes
    ----------
    detector : the detector (its ``metrics`` hold the held-out numbers)
    loss : (steps,) the training loss per step
    held_out_views : indices of the views kept out of training
    held_out_error_px : (M,) pixel errors of the visible keypoints of the held-out views
    seconds : wall time of the training
    """

    detector: KeypointDetector
    loss: NDArray[np.float64]
    held_out_views: NDArray[np.int64]
    held_out_error_px: NDArray[np.float64]
    seconds: float


def train_detector(
    data: TrainingSet,
    *,
    settings: TrainSettings | None = None,
    on_step: Callable[[int, float], None] | None = None,
) -> TrainingResult:
    """Train a detector on ``data`` (views with labelled pixels and visibility).

    Parameters
    ----------
    data : the training set (:func:`~.labels.label_views`)
    settings : :class:`TrainSettings` (default: its defaults)
    on_step : called after each step with the step number (from 1) and its loss (progress)
    """
    settings = settings or TrainSettings()
    torch = import_torch("training the keypoint detector")
    if settings.threads is not None:
        torch.set_num_threads(settings.threads)
    start = time.perf_counter()
    rng = np.random.default_rng(settings.seed)
    torch.manual_seed(settings.seed)
    train_views, held_views = _split(data, settings.held_out, rng)
    net = build_net(data.n_keypoints, settings.channels)
    optimiser = torch.optim.Adam(net.parameters(), lr=settings.learning_rate)
    schedule = torch.optim.lr_scheduler.CosineAnnealingLR(optimiser, settings.steps)
    images = to_tensor(data.images[train_views])
    pixels, visible = data.pixels[train_views], data.visible[train_views]
    losses = np.zeros(settings.steps)
    net.train()
    for step in range(settings.steps):
        x, target = _batch(images, pixels, visible, settings, rng)
        logits = net(x)
        weight = 1.0 + 20.0 * target
        loss = torch.nn.functional.binary_cross_entropy_with_logits(logits, target, weight=weight)
        optimiser.zero_grad()
        loss.backward()
        optimiser.step()
        schedule.step()
        losses[step] = float(loss.detach())
        if on_step is not None:
            on_step(step + 1, losses[step])
    size = (data.images.shape[2], data.images.shape[1])
    detector = KeypointDetector(net, data.names, size, tuple(settings.channels), settings.threshold,
                                training={**asdict(settings), "views": len(train_views)})  # fmt: skip
    errors = keypoint_errors(detector, data, held_views)
    seconds = time.perf_counter() - start
    detector.metrics = {**_summary(errors, data.visible[held_views]), "train_seconds": round(seconds, 1)}
    return TrainingResult(detector, losses, held_views, errors["error_px"], seconds)


def keypoint_errors(
    detector: KeypointDetector, data: TrainingSet, views: NDArray[np.int64]
) -> dict[str, Any]:
    """Detections on ``views`` of ``data`` against their labels.

    Returns
    -------
    dict
        ``error_px`` (M,) [px] errors of the visible keypoints that were detected, ``missed``
        visible keypoints not detected, ``false`` hidden keypoints detected anyway.
    """
    if len(views) == 0:
        return {"error_px": np.zeros(0), "missed": 0, "false": 0}
    found, _ = detector.detect(data.images[views])
    visible = data.visible[views]
    detected = np.all(np.isfinite(found), axis=-1)
    error = np.linalg.norm(found - data.pixels[views], axis=-1)
    return {
        "error_px": error[visible & detected],
        "missed": int(np.count_nonzero(visible & ~detected)),
        "false": int(np.count_nonzero(~visible & detected)),
    }


def _summary(errors: dict[str, Any], visible: NDArray[np.bool_]) -> dict[str, Any]:
    e = errors["error_px"]
    return {
        "held_out_views": int(len(visible)),
        "held_out_keypoints": int(np.count_nonzero(visible)),
        "held_out_error_px_median": float(np.median(e)) if e.size else None,
        "held_out_error_px_p95": float(np.percentile(e, 95)) if e.size else None,
        "held_out_missed": errors["missed"],
        "held_out_false_detections": errors["false"],
    }


def _split(data: TrainingSet, share: float, rng: np.random.Generator):
    order = rng.permutation(data.n_views)
    n_held = int(round(share * data.n_views))
    if data.n_views - n_held < 1:
        msg = f"training: {data.n_views} views leave none to train on"
        raise ContactLearnError(msg)
    return np.sort(order[n_held:]), np.sort(order[:n_held])


# --- augmentation ----------------------------------------------------------------------------


def _batch(images: Any, pixels: NDArray, visible: NDArray, s: TrainSettings, rng: np.random.Generator):
    """(B, 3, crop, crop) augmented crops and (B, K, crop/2, crop/2) target heatmaps."""
    torch = import_torch("training the keypoint detector")
    n, _, height, width = images.shape
    b, crop = s.batch_size, s.crop
    view = rng.integers(0, n, b)
    centre = _crop_centres(pixels[view], visible[view], (width, height), crop, s.near_keypoint, rng)
    angle = rng.uniform(-s.rotation, s.rotation, b)
    zoom = np.exp(rng.uniform(-np.log(s.scale), np.log(s.scale), b))
    # out = mid + zoom R(angle) (src - centre): the crop pixel of each source pixel, and back.
    mid = (crop - 1) / 2
    c, si = np.cos(angle), np.sin(angle)
    R = np.stack([np.stack([c, -si], -1), np.stack([si, c], -1)], -2)  # (B, 2, 2)
    grid_out = np.stack(np.meshgrid(np.arange(crop), np.arange(crop), indexing="xy"), -1) - mid  # (c, c, 2)
    src = centre[:, None, None] + np.einsum("bji,hwj->bhwi", R, grid_out) / zoom[:, None, None, None]
    grid = np.stack([(2 * src[..., 0] + 1) / width - 1, (2 * src[..., 1] + 1) / height - 1], -1)
    x = torch.nn.functional.grid_sample(images[view], torch.from_numpy(grid).float(), mode="bilinear",
                                        padding_mode="reflection", align_corners=False)  # fmt: skip
    kp = mid + zoom[:, None, None] * np.einsum("bij,bkj->bki", R, pixels[view] - centre[:, None])
    shown = visible[view] & np.all((kp > -0.5) & (kp < crop - 0.5), axis=-1)
    x, covered = _occlude(x, kp, s.occlusion, rng)
    x = _recolour(x, s.colour, s.blur, rng)
    target = _heatmaps(kp, shown & ~covered, crop // STRIDE, s.sigma / STRIDE)
    return x, torch.from_numpy(target)


def _crop_centres(pixels, visible, size, crop, near, rng):
    """(B, 2) [px] crop centres: near a random visible keypoint, else anywhere on the image."""
    b = len(pixels)
    width, height = size
    anywhere = np.column_stack([rng.uniform(0, width - 1, b), rng.uniform(0, height - 1, b)])
    centres = anywhere.copy()
    for i in range(b):
        shown = np.flatnonzero(visible[i])
        if shown.size and rng.random() < near:
            centres[i] = pixels[i, rng.choice(shown)] + rng.uniform(-0.4, 0.4, 2) * crop
    return centres


def _occlude(x: Any, kp: NDArray, chance: float, rng: np.random.Generator):
    """Cover crops with a forearm (a thick segment) ending in a palm (a disc), skin-coloured;
    which keypoints (B, K) lie under it."""
    torch = import_torch("training the keypoint detector")
    b, _, h, w = x.shape
    covered = np.zeros(kp.shape[:2], dtype=bool)
    yy, xx = np.mgrid[0:h, 0:w].astype(np.float64)
    for i in np.flatnonzero(rng.random(b) < chance):
        palm = rng.uniform(0, [w, h])
        direction = rng.normal(size=2)
        direction /= np.linalg.norm(direction)
        arm_end = palm + direction * rng.uniform(0.5, 1.5) * max(w, h)
        radius, palm_radius = rng.uniform(0.08, 0.2) * w, rng.uniform(0.1, 0.25) * w
        mask = (_segment_distance(xx, yy, palm, arm_end) < radius) | (
            np.hypot(xx - palm[0], yy - palm[1]) < palm_radius
        )
        skin = np.array([0.9, 0.7, 0.55]) * rng.uniform(0.3, 1.1) + rng.normal(0, 0.05, 3)
        shade = 1.0 + 0.15 * np.cos((xx - palm[0]) / w * 6 + rng.uniform(0, 6))  # some shading
        patch = torch.from_numpy((np.clip(skin[:, None, None] * shade, 0, 1)).astype(np.float32))
        m = torch.from_numpy(mask)
        x[i] = torch.where(m, patch, x[i])
        u, v = np.clip(np.rint(kp[i]).astype(int), 0, [w - 1, h - 1]).T
        covered[i] = mask[v, u] & np.all((kp[i] > -0.5) & (kp[i] < [w - 0.5, h - 0.5]), axis=-1)
    return x, covered


def _segment_distance(xx, yy, a, b):
    ab = b - a
    t = np.clip(((xx - a[0]) * ab[0] + (yy - a[1]) * ab[1]) / (ab @ ab), 0.0, 1.0)
    return np.hypot(xx - a[0] - t * ab[0], yy - a[1] - t * ab[1])


def _recolour(x: Any, strength: float, blur: float, rng: np.random.Generator) -> Any:
    """Brightness, contrast, saturation, white balance per crop; blur; sensor noise."""
    torch = import_torch("training the keypoint detector")
    b = x.shape[0]

    def factor(spread: float, shape=(b, 1, 1, 1)):
        return torch.from_numpy(rng.uniform(1 - spread, 1 + spread, shape).astype(np.float32))

    grey = x.mean(dim=1, keepdim=True)
    x = grey + (x - grey) * factor(strength)  # saturation
    mean = x.mean(dim=(1, 2, 3), keepdim=True)
    x = mean + (x - mean) * factor(strength)  # contrast
    x = x * factor(strength) * factor(0.06, (b, 3, 1, 1))  # brightness, white balance
    sigma = rng.uniform(0.0, blur)
    if sigma > 0.3:
        radius = int(np.ceil(2.5 * sigma))
        g = np.exp(-0.5 * (np.arange(-radius, radius + 1) / sigma) ** 2)
        kernel = torch.from_numpy((g / g.sum()).astype(np.float32))
        x = torch.nn.functional.conv2d(
            x.reshape(-1, 1, *x.shape[-2:]), kernel.view(1, 1, 1, -1), padding=(0, radius)
        )
        x = torch.nn.functional.conv2d(x, kernel.view(1, 1, -1, 1), padding=(radius, 0)).reshape(
            b, 3, *x.shape[-2:]
        )
    noise = torch.from_numpy(rng.normal(0.0, rng.uniform(0.0, 0.02), x.shape).astype(np.float32))
    return (x + noise).clamp_(0.0, 1.0)


def _heatmaps(kp: NDArray, shown: NDArray, size: int, sigma: float) -> NDArray[np.float32]:
    """(B, K, size, size) Gaussians at the keypoints (crop pixels -> heatmap cells), 0 where hidden."""
    cells = (kp - (STRIDE - 1) / 2) / STRIDE  # (B, K, 2) in heatmap cells
    grid = np.arange(size)
    gx = np.exp(-0.5 * ((grid[None, None, :] - cells[..., 0:1]) / sigma) ** 2)
    gy = np.exp(-0.5 * ((grid[None, None, :] - cells[..., 1:2]) / sigma) ** 2)
    maps = gy[..., :, None] * gx[..., None, :]
    return (maps * shown[..., None, None]).astype(np.float32)
