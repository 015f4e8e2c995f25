"""The keypoint detector: sub-pixel peaks of known heatmaps, a tiny net learning tiny images
within a stated error in seconds, its files round-tripping, and files of another format
refused in one line."""

from __future__ import annotations

import json

import numpy as np
import pytest

from contactlearn.errors import DetectorFormatError

torch = pytest.importorskip("torch")

from contactlearn.vision.detector import STRIDE, KeypointDetector, build_net, heatmap_peaks  # noqa: E402
from contactlearn.vision.labels import TrainingSet  # noqa: E402
from contactlearn.vision.train import TrainSettings, train_detector  # noqa: E402

W, H = 64, 48
COLOURS = np.array([[230, 30, 30], [30, 200, 40]], dtype=float)


def drawn_views(n: int, seed: int = 0) -> TrainingSet:
    """Views of two coloured discs (3 px radius, anti-aliased) on a noisy grey background, at
    known sub-pixel places; the second disc is off the picture in a tenth of the views."""
    rng = np.random.default_rng(seed)
    v, u = np.mgrid[0:H, 0:W].astype(float)
    images, pixels = [], []
    for i in range(n):
        image = rng.normal(110, 25, (H, W, 1)) + rng.normal(0, 8, (H, W, 3))
        centres = rng.uniform([6, 6], [W - 6, H - 6], (2, 2))
        for colour, (cu, cv) in zip(COLOURS[: 1 if i < n // 10 else 2], centres, strict=False):
            cover = np.clip(3.5 - np.hypot(u - cu, v - cv), 0, 1)[..., None]
            image = image * (1 - cover) + colour * cover
        images.append(np.clip(image, 0, 255).astype(np.uint8))
        pixels.append(centres)
    pixels = np.array(pixels)
    visible = np.ones((n, 2), bool)
    visible[: n // 10, 1] = False
    pixels[: n // 10, 1] = [-50.0, -50.0]  # off the picture
    return TrainingSet(np.stack(images), pixels, visible, ("red", "green"), np.zeros((2, 3)))


def test_peaks_of_gaussian_heatmaps_are_found_to_a_hundredth_of_a_pixel():
    rng = np.random.default_rng(3)
    cells = rng.uniform(3, 20, (5, 2, 2))  # (B, K, 2) heatmap cells
    grid = np.arange(24.0)
    gx = np.exp(-0.5 * (grid - cells[..., 0:1]) ** 2)
    gy = np.exp(-0.5 * (grid - cells[..., 1:2]) ** 2)
    maps = 0.9 * gy[..., :, None] * gx[..., None, :]
    pixels, confidence = heatmap_peaks(torch.from_numpy(maps))
    np.testing.assert_allclose(pixels, STRIDE * cells + (STRIDE - 1) / 2, atol=0.01)
    assert np.all(confidence > 0.5) and np.all(confidence <= 0.9)


@pytest.fixture(scope="module")
def trained():
    data = drawn_views(60)
    settings = TrainSettings(steps=250, batch_size=16, crop=32, channels=(16, 32), held_out=0.2, seed=1,
                             threads=1, occlusion=0.0, rotation=0.3)  # fmt: skip
    return data, train_detector(data, settings=settings)


def test_a_tiny_net_learns_tiny_images_to_within_a_pixel(trained):
    data, result = trained
    metrics = result.detector.metrics
    # 250 steps, a few seconds on one core: median within 0.7 px, and no disc missed or invented.
    assert metrics["held_out_error_px_median"] < 0.7
    assert metrics["held_out_error_px_p95"] < 2.0
    assert metrics["held_out_missed"] == 0 and metrics["held_out_false_detections"] == 0
    assert result.loss[-20:].mean() < 0.5 * result.loss[:20].mean()


def test_the_detector_files_round_trip_and_load_without_running_code(trained, tmp_path):
    data, result = trained
    meta, weights = result.detector.save(tmp_path / "detector.json")
    assert weights.name == "detector.pt" and json.loads(meta.read_text())["keypoints"] == ["red", "green"]
    loaded = KeypointDetector.load(meta)
    a, _ = result.detector.detect(data.images[:5])
    b, _ = loaded.detect(data.images[:5])
    np.testing.assert_allclose(a, b, atol=1e-9)
    pixels, confidence = loaded.detect(data.images[:5], threshold=1.01)  # nothing is that sure
    assert np.isnan(pixels).all() and confidence.shape == (5, 2)


def test_files_of_another_format_are_one_line_errors(trained, tmp_path):
    _, result = trained
    meta, weights = result.detector.save(tmp_path / "detector.json")
    weights.write_bytes(b"PK\x03\x04 not a state dict")
    with pytest.raises(
        DetectorFormatError, match=r"detector.pt: not a PyTorch state dict of a keypoint detector"
    ):
        KeypointDetector.load(meta)
    torch.save(build_net(3, (16, 32)).state_dict(), weights)  # three keypoints, the JSON says two
    with pytest.raises(DetectorFormatError, match="the weights do not fit the net detector.json describes"):
        KeypointDetector.load(meta)
    import pickle

    weights.write_bytes(pickle.dumps({"a": object()}))  # a pickle that is not a state dict of tensors
    with pytest.raises(DetectorFormatError, match="not a PyTorch state dict"):
        KeypointDetector.load(meta)
    (tmp_path / "model.json").write_text(json.dumps({"format": "contactlearn.task", "version": 1}))
    with pytest.raises(
        DetectorFormatError, match="field 'format': expected 'contactlearn.keypoint_detector'"
    ):
        KeypointDetector.load(tmp_path / "model.json")
    document = json.loads(meta.read_text())
    document["weights"] = "../elsewhere.pt"
    meta.write_text(json.dumps(document))
    with pytest.raises(DetectorFormatError, match="field 'weights': missing or invalid"):
        KeypointDetector.load(meta)
