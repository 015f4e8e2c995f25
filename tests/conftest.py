"""Shared fixtures: where the real data lives (skip cleanly when it is absent)."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

# Offscreen rendering without a display: chosen before any test module imports MuJoCo.
if "DISPLAY" not in os.environ:
    os.environ.setdefault("MUJOCO_GL", "egl")

_DEFAULT_DATA = Path(__file__).resolve().parents[1] / ".." / "shared" / "data"


def shared_data_dir() -> Path | None:
    """``$CONTACTLEARN_DATA`` or ``../shared/data`` beside the checkout, if present."""
    path = Path(os.environ.get("CONTACTLEARN_DATA", _DEFAULT_DATA))
    return path if (path / "demos").is_dir() else None


@pytest.fixture
def data_dir() -> Path:
    path = shared_data_dir()
    if path is None:
        pytest.skip("real data (../shared/data) not present")
    return path
