"""How ``contactlearn demo`` observes the demonstration: one stage, several observers.

An observer plays the scene's scripted demonstration and turns what it saw into keypoints in
the base frame: :func:`keypoint_observer` adds noise to the true 3-D keypoints or sees them
through a pinhole RGB-D camera (:class:`~.demonstrator.CameraSettings`); the rendered-camera
observer of :mod:`.rgbd_observer` renders images, trains a keypoint detector and
detects them. Each returns an :class:`Observed`: the recording (with the truth per frame), its
own metrics for ``metrics.json``, the files it writes beside the model and the figures it adds to
the report.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from .demonstrator import CameraSettings, SimDemonstration, record_demonstration
from .robot import SimEnv


@dataclass(frozen=True)
class Observed:
    """What an observer saw of a demonstration.

    Attributes
    ----------
    recording : the keypoints it gives (base frame), the true labels and poses per frame
    description : how it observed, for ``metrics.json`` (``observation``) and the report
    metrics : its own numbers, merged into ``metrics.json`` at the top level
    save : writes its own outputs into a folder, returns their file names (None: nothing)
    figures : draws its figures into a folder, returns (caption, PNG file name) pairs (None:
        none)
    """

    recording: SimDemonstration
    description: str
    metrics: Mapping[str, Any] = field(default_factory=dict)
    save: Callable[[Path], list[str]] | None = None
    figures: Callable[[Path], list[tuple[str, str]]] | None = None


#: An observer: ``observe(env, seed)`` plays the demonstration on ``env`` (a reset scene), its
#: noise drawn from ``seed``.
Observer = Callable[[SimEnv, int], Observed]


def keypoint_observer(camera: CameraSettings | None = None) -> Observer:
    """The observer of :func:`~.demonstrator.record_demonstration` with ``camera``: 3-D keypoint
    noise (the default) or a pinhole RGB-D camera's pixels and depth, lifted (``view`` set)."""

    def observe(env: SimEnv, seed: int) -> Observed:
        recording = record_demonstration(env, seed=seed, camera=camera)
        if recording.image is None:
            return Observed(recording, "3-D keypoints")
        description = "pinhole RGB-D camera, lifted"
        return Observed(recording, description, save=lambda out: _save_image(recording, out))

    return observe


def _save_image(recording: SimDemonstration, out: Path) -> list[str]:
    """What the camera saw, for ``contactlearn lift``: keypoints.npz and camera.json."""
    recording.image.to_npz(out / "keypoints.npz")
    recording.view.save(out / "camera.json")
    return ["keypoints.npz", "camera.json"]
