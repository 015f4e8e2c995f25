"""The result of segmentation: contact modes over time.

Kept apart from :mod:`contactlearn.segmentation` so that a fit on given labels
(``--use-labels``) does not pay for importing scikit-learn, which only the GMM needs.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

Array = NDArray[np.float64]
Labels = NDArray[np.int_]
Mask = NDArray[np.bool_]

__all__ = ["Segmentation"]


@dataclass(frozen=True)
class Segmentation:
    """Contact modes of one demonstration.

    Attributes
    ----------
    labels : (N,) int
        Mode of each frame: contiguous modes numbered 0, 1, ..., M-1 in time order; 0 is free space.
    weights : (N, M) float
        The GMM's weights projected on the time axis, components in time order (rows sum to 1).
    n_modes : int
        M.
    scores : dict[int, float]
        Model-selection score of each candidate number of modes (lower is better; ``inf`` for a
        rejected count); only the given count when one was given.
    tolerance : float [m] or None
        The model error the segmentation allowed a constraint (the given one, or larger where
        the contacts scatter more about their geometry); None when not segmented by constraints.
    """

    labels: Labels
    weights: Array
    n_modes: int
    scores: dict[int, float] = field(default_factory=dict)
    tolerance: float | None = None

    def boundaries(self) -> Labels:
        """Frame indices where a new mode starts, (M - 1,)."""
        return np.flatnonzero(np.diff(self.labels)) + 1
