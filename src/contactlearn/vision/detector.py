"""The keypoint detector: a small fully convolutional heatmap CNN (PyTorch, CPU), its sub-pixel
peaks and confidences, and its files.

The net (:func:`build_net`) maps a colour image (sides multiples of 8) to one heatmap per
keypoint at half the image's resolution (:data:`STRIDE` 2). A keypoint is where its heatmap
peaks, refined to a sub-pixel position (a parabola through the log-heatmap about the peak); its
confidence is the peak's value (a sigmoid, 0..1): trained to be 1 on a visible keypoint and 0
where none is seen. :meth:`KeypointDetector.detect` reports a keypoint whose confidence is below
the threshold as missed (NaN), which ``contactlearn lift`` drops.

Files: ``NAME.pt``, a PyTorch state dict (loaded with ``weights_only=True``: loading runs no code),
and ``NAME.json`` beside it (versioned)::

    {"format": "contactlearn.keypoint_detector", "version": 1, "weights": "detector.pt",
     "keypoints": ["kp0", "kp1"], "input_size": [320, 240], "channels": [32, 64],
     "stride": 2, "threshold": 0.5, "training": {...}, "metrics": {...}}
"""

from __future__ import annotations

import json
import math
import os
import sys
import warnings
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..errors import ContactLearnError, DetectorFormatError
from ..fileio import atomic_output, read_json, write_text_atomic

FORMAT = "contactlearn.keypoint_detector"
VERSION = 1
#: Image pixels per heatmap pixel.
STRIDE = 2
#: The net's input side lengths must be multiples of this (a fold by 4, one halving).
MULTIPLE = 8


def import_torch(purpose: str):
    """The ``torch`` module, or a one-line error saying what needs it and how to get it.

    On its first import, OpenMP's idle threads are told to sleep rather than spin
    (``OMP_WAIT_POLICY=PASSIVE``, unless set): on a CPU shared with other processes, spinning
    threads starve the ones doing work, and PyTorch on 2 threads ran 2.5-7x slower than on 1
    (``benchmarks/bench_vision.py``); passive, 2 threads are never slower than 1.
    """
    if "torch" not in sys.modules:
        os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")
    try:
        import torch
    except ImportError:
        msg = (f"{purpose} needs PyTorch: install contactlearn[vision] (CPU build: pip install "
               "torch --index-url https://download.pytorch.org/whl/cpu)")  # fmt: skip
        raise ContactLearnError(msg) from None
    return torch


def build_net(n_keypoints: int, channels: Sequence[int] = (32, 64)) -> Any:
    """The heatmap net, light enough for 30 frames/s at 320 x 240 on one CPU core.

    The image is folded into 48 channels at 1/4 resolution (pixel unshuffle: no pixel is lost),
    two convolutions work there (``channels[0]``), three more at 1/8 resolution with growing
    dilation for context (``channels[1]``), a decoder joins both at 1/4, and a 1 x 1 head gives
    four heatmap values per keypoint and cell, unfolded to 1/2 resolution (pixel shuffle).

    Input (B, 3, H, W) float in [0, 1], H and W multiples of 8; output (B, K, H/2, W/2) logits.
    """
    torch = import_torch("the keypoint detector")
    nn, F = torch.nn, torch.nn.functional
    c1, c2 = channels

    def block(cin: int, cout: int, *, stride: int = 1, dilation: int = 1) -> Any:
        return nn.Sequential(
            nn.Conv2d(cin, cout, 3, stride=stride, padding=dilation, dilation=dilation, bias=False),
            nn.BatchNorm2d(cout),
            nn.ReLU(inplace=True),
        )

    class HeatmapNet(nn.Module):
        def __init__(self) -> None:
            super().__init__()
            self.fine = nn.Sequential(block(48, c1), block(c1, c1))
            self.coarse = nn.Sequential(
                block(c1, c2, stride=2), block(c2, c2, dilation=2), block(c2, c2, dilation=4)
            )
            self.decode = block(c2 + c1, c1)
            self.head = nn.Conv2d(c1, 4 * n_keypoints, 1)
            nn.init.constant_(self.head.bias, -4.0)  # start near "nothing here" (sigmoid 0.018)

        def forward(self, x: Any) -> Any:
            fine = self.fine(F.pixel_unshuffle(x, 4))
            coarse = F.interpolate(
                self.coarse(fine), size=fine.shape[-2:], mode="bilinear", align_corners=False
            )
            return F.pixel_shuffle(self.head(self.decode(torch.cat([coarse, fine], 1))), 2)

    return HeatmapNet()


def heatmap_peaks(heatmaps: Any) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Sub-pixel peaks and confidences of heatmaps.

    The peak cell is refined per axis by the vertex of the parabola through the logarithms of
    it and its two neighbours (exact for a Gaussian peak, which the targets are).

    Parameters
    ----------
    heatmaps : (B, K, h, w) torch tensor of probabilities (after the sigmoid), heatmap cells

    Returns
    -------
    pixels : (B, K, 2) [px] in the image (heatmap cell (i, j) covers image pixels
        ``STRIDE i .. STRIDE i + STRIDE - 1``)
    confidence : (B, K) the peak value, 0..1
    """
    maps = heatmaps.detach().double().numpy()
    b, k, h, w = maps.shape
    flat = maps.reshape(b, k, -1)
    index = flat.argmax(axis=-1)
    confidence = np.take_along_axis(flat, index[..., None], -1)[..., 0]
    rows, cols = index // w, index % w
    logs = np.log(np.clip(np.pad(maps, ((0, 0), (0, 0), (1, 1), (1, 1)), mode="edge"), 1e-12, None))
    bi, ki = np.ogrid[:b, :k]

    def vertex(before: NDArray, at: NDArray, after: NDArray) -> NDArray:
        curvature = before - 2 * at + after
        with np.errstate(divide="ignore", invalid="ignore"):
            offset = np.where(curvature < 0, 0.5 * (before - after) / curvature, 0.0)
        return np.clip(offset, -0.5, 0.5)

    r, c = rows + 1, cols + 1
    dx = vertex(logs[bi, ki, r, c - 1], logs[bi, ki, r, c], logs[bi, ki, r, c + 1])
    dy = vertex(logs[bi, ki, r - 1, c], logs[bi, ki, r, c], logs[bi, ki, r + 1, c])
    u = STRIDE * (cols + dx) + (STRIDE - 1) / 2
    v = STRIDE * (rows + dy) + (STRIDE - 1) / 2
    return np.stack([u, v], axis=-1), confidence


def to_tensor(images: NDArray[np.uint8]) -> Any:
    """(N, H, W, 3) uint8 -> (N, 3, H, W) float32 tensor in [0, 1]."""
    torch = import_torch("the keypoint detector")
    return torch.from_numpy(np.ascontiguousarray(images)).permute(0, 3, 1, 2).float().div_(255.0)


@dataclass
class KeypointDetector:
    """A trained heatmap keypoint detector with what describes it.

    Attributes
    ----------
    net : the torch module (:func:`build_net`)
    keypoints : the keypoints' names, in heatmap order
    input_size : (width, height) [px] of the images it was trained on (others work if their
        sides are multiples of 8; pad them otherwise)
    channels : the net's widths
    threshold : a keypoint whose confidence is below this is reported missed (NaN)
    training : the settings it was trained with
    metrics : what training measured (held-out pixel errors, times)
    """

    net: Any
    keypoints: tuple[str, ...]
    input_size: tuple[int, int]
    channels: tuple[int, ...] = (32, 64)
    threshold: float = 0.5
    training: dict[str, Any] = field(default_factory=dict)
    metrics: dict[str, Any] = field(default_factory=dict)

    def detect(self, images: NDArray[np.uint8], *, batch_size: int = 16, threshold: float | None = None):
        """Keypoints in images.

        Parameters
        ----------
        images : (N, H, W, 3) uint8 RGB
        batch_size : images per forward pass
        threshold : confidence below which a keypoint is missed (default: the detector's)

        Returns
        -------
        pixels : (N, K, 2) [px]; NaN where missed
        confidence : (N, K) 0..1
        """
        torch = import_torch("detecting keypoints")
        images = np.asarray(images)
        if images.ndim != 4 or images.shape[-1] != 3 or images.dtype != np.uint8:
            msg = f"detect: expected images (N, H, W, 3) uint8, got {images.shape} {images.dtype}"
            raise ContactLearnError(msg)
        height, width = images.shape[1:3]
        pad_h, pad_w = -height % MULTIPLE, -width % MULTIPLE
        self.net.eval()
        pixels, confidence = [], []
        with torch.inference_mode():
            for start in range(0, len(images), batch_size):
                x = to_tensor(images[start : start + batch_size])
                if pad_h or pad_w:
                    x = torch.nn.functional.pad(x, (0, pad_w, 0, pad_h), mode="replicate")
                p, c = heatmap_peaks(torch.sigmoid(self.net(x)))
                pixels.append(p)
                confidence.append(c)
        pixels, confidence = np.concatenate(pixels), np.concatenate(confidence)
        limit = self.threshold if threshold is None else threshold
        pixels[confidence < limit] = np.nan
        return pixels, confidence

    # --- files -------------------------------------------------------------------------------

    def save(self, path: str | os.PathLike[str]) -> tuple[Path, Path]:
        """Write ``path`` (the JSON, ``.json``) and the weights beside it (``.pt``), atomically."""
        torch = import_torch("saving a detector")
        meta = Path(path).with_suffix(".json")
        weights = meta.with_suffix(".pt")
        with atomic_output(weights) as tmp:
            torch.save({k: v.detach().cpu() for k, v in self.net.state_dict().items()}, tmp)
        write_text_atomic(meta, json.dumps(self.to_dict(weights.name), indent=1) + "\n")
        return meta, weights

    def to_dict(self, weights: str) -> dict[str, Any]:
        return {"format": FORMAT, "version": VERSION, "weights": weights, "keypoints": list(self.keypoints),
                "input_size": list(self.input_size), "channels": list(self.channels), "stride": STRIDE,
                "threshold": self.threshold, "training": self.training, "metrics": self.metrics}  # fmt: skip

    @classmethod
    def load(cls, path: str | os.PathLike[str]) -> KeypointDetector:
        """Read a detector's JSON and the weights it names; another format is a one-line error."""
        torch = import_torch("loading a detector")
        meta = Path(path)
        if meta.suffix == ".pt":
            meta = meta.with_suffix(".json")
        data = _read_meta(meta)
        weights = meta.parent / data["weights"]
        try:
            with warnings.catch_warnings():  # torch warns about pickle protocols before refusing
                warnings.simplefilter("ignore")
                state = torch.load(weights, map_location="cpu", weights_only=True)
        except Exception as error:  # torch raises many kinds on a file of another format
            reason = str(error).strip().splitlines()[0][:120] if str(error).strip() else type(error).__name__
            msg = f"{weights}: not a PyTorch state dict of a keypoint detector ({reason})"
            raise DetectorFormatError(msg) from None
        net = build_net(len(data["keypoints"]), data["channels"])
        try:
            net.load_state_dict(state)
        except (RuntimeError, TypeError, AttributeError) as error:
            first = str(error).strip().splitlines()[0][:120]
            msg = f"{weights}: the weights do not fit the net {meta.name} describes ({first})"
            raise DetectorFormatError(msg) from None
        return cls(net, tuple(data["keypoints"]), tuple(data["input_size"]), tuple(data["channels"]),
                   float(data["threshold"]), data.get("training", {}), data.get("metrics", {}))  # fmt: skip


def _read_meta(path: Path) -> dict[str, Any]:
    data = read_json(path, DetectorFormatError, what="a detector JSON file")
    if not isinstance(data, dict) or data.get("format") != FORMAT:
        found = data.get("format") if isinstance(data, dict) else type(data).__name__
        msg = f"{path}: field 'format': expected {FORMAT!r}, got {found!r}"
        raise DetectorFormatError(msg)
    if not isinstance(data.get("version"), int) or not 1 <= data["version"] <= VERSION:
        msg = f"{path}: field 'version': expected an integer 1..{VERSION}, got {data.get('version')!r}"
        raise DetectorFormatError(msg)
    checks = {
        "weights": lambda v: isinstance(v, str) and v and "/" not in v and "\\" not in v,
        "keypoints": lambda v: isinstance(v, list) and v and all(isinstance(x, str) for x in v),
        "input_size": lambda v: (
            isinstance(v, list) and len(v) == 2 and all(isinstance(x, int) and x > 0 for x in v)
        ),
        "channels": lambda v: (
            isinstance(v, list) and len(v) == 2 and all(isinstance(x, int) and x > 0 for x in v)
        ),
        "threshold": lambda v: isinstance(v, (int, float)) and 0.0 <= v <= 1.0 and math.isfinite(v),
    }
    for key, ok in checks.items():
        if not ok(data.get(key)):
            msg = f"{path}: field {key!r}: missing or invalid, got {data.get(key)!r}"
            raise DetectorFormatError(msg)
    return data
