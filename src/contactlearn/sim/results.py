"""``metrics.json`` of ``contactlearn demo``: a run's numbers as one JSON document."""

from __future__ import annotations

from typing import Any

import numpy as np

from .demo_run import DemoRun


def metrics_document(run: DemoRun, *, wall_s: float | None = None) -> dict[str, Any]:
    """The content of ``metrics.json``: the constraint-aware episode's metrics at the top level
    with the observer's numbers and the fitted geometry's errors, the F_d = 0 ablation under
    ``ablation_fd_zero``."""
    from dataclasses import asdict

    main = run.metrics.get("constraint_aware", {})
    document: dict[str, Any] = {
        "task": run.task,
        "seed": run.seed,
        "scene": _jsonable(asdict(run.params)),
        "observation": run.observed.description,
        **_jsonable(dict(run.observed.metrics)),
        **main,
        **run.metrics["geometry"],
    }
    if "plain_admittance" in run.metrics:
        document["ablation_fd_zero"] = run.metrics["plain_admittance"]
    if wall_s is not None:
        document["wall_s"] = wall_s
    return document


def _jsonable(value: Any) -> Any:
    if isinstance(value, dict):
        return {k: _jsonable(v) for k, v in value.items()}
    if isinstance(value, (tuple, list, np.ndarray)):
        return [_jsonable(v) for v in value]
    if isinstance(value, np.generic):
        return value.item()
    return value
