"""contactlearn: contact-rich tasks from vision-only demonstrations.

The public names are imported lazily, so ``import contactlearn`` stays light (no CasADi,
scikit-learn, MuJoCo or matplotlib until a stage that needs them is used).
"""

from __future__ import annotations

import importlib
from typing import Any

__version__ = "0.1.0"

from .errors import (
    BagFormatError,
    CameraFormatError,
    ContactLearnError,
    DemoFormatError,
    FitError,
    ModelFormatError,
    OutputError,
)

_LAZY = {
    "Demonstration": "demonstration",
    "load_demo": "demonstration",
    "ImageKeypoints": "demonstration",
    "PinholeCamera": "camera",
    "lift_keypoints": "keypoints",
    "poses_from_keypoints": "keypoints",
    "TaskModel": "model",
    "Mode": "model",
    "fit_task": "pipeline",
    "segment": "segmentation",
    "ContactMonitor": "monitor",
    "AdmittanceController": "control",
    "ConstraintAwareController": "control",
}


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        return getattr(importlib.import_module(f".{_LAZY[name]}", __name__), name)
    msg = f"module 'contactlearn' has no attribute {name!r}"
    raise AttributeError(msg)


__all__ = [
    "BagFormatError",
    "CameraFormatError",
    "ContactLearnError",
    "DemoFormatError",
    "FitError",
    "ModelFormatError",
    "OutputError",
    "__version__",
    *_LAZY,
]
