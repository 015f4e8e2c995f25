"""contactlearn: contact-rich tasks from vision-only demonstrations.

Public API: see ``DESIGN.md``; heavy parts (simulation, plotting) are imported lazily.
"""

from __future__ import annotations

__version__ = "0.1.0"

from .errors import (
    BagFormatError,
    ContactLearnError,
    DemoFormatError,
    FitError,
    ModelFormatError,
)

__all__ = [
    "BagFormatError",
    "ContactLearnError",
    "DemoFormatError",
    "FitError",
    "ModelFormatError",
    "__version__",
]
