"""The HTML report of ``contactlearn demo``: PNG figures, the metrics table and the files used.

Figures are drawn by :mod:`contactlearn.plots` (matplotlib is imported there, inside the
functions); this module writes the page. Everything lands in one folder and the page refers to
its neighbours by relative links, so the folder can be moved or zipped as it is.
"""

from __future__ import annotations

import html
import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from .fileio import write_text_atomic

#: Metric rows of the table: key in ``metrics.json``, label, format, target (text).
METRIC_ROWS = (
    ("detection_accuracy", "detection accuracy", "{:.3f}", ">= 0.95 (aim 0.98)"),
    ("detection_accuracy_unperturbed", "detection accuracy outside perturbations", "{:.3f}", ""),
    ("transition_latency_ms", "transition latency, median [ms]", "{:.0f}", ""),
    ("missed_transitions", "transitions not caught", "{:d}", "0"),
    ("task_success", "task success", "{}", "true"),
    ("final_mode_held_s", "final mode held at the end [s]", "{:.1f}", ">= 1"),
    ("end_error_cm", "end pose error [cm]", "{:.1f}", "<= 2"),
    ("max_force_n", "max force [N]", "{:.1f}", ""),
    ("force_p99_n", "force, 99th percentile [N]", "{:.1f}", ""),
    ("episode_s", "episode length [s]", "{:.1f}", ""),
)
#: Geometry rows: key, label, format, target.
GEOMETRY_ROWS = (
    ("pivot_error_cm", "pivot error, worst pivot [cm]", "{:.2f}", "<= 1"),
    ("radius_error_cm", "cable radius error, worst pivot [cm]", "{:.2f}", ""),
    ("plane_normal_error_deg", "table normal error [deg]", "{:.2f}", "<= 1"),
    ("hinge_axis_error_cm", "hinge axis error [cm]", "{:.2f}", ""),
    ("modes_found", "modes found / true", "{}", ""),
)

_STYLE = """
body { font-family: sans-serif; max-width: 1100px; margin: 2em auto; color: #222; }
table { border-collapse: collapse; margin: 0.5em 0 1.5em; }
th, td { border: 1px solid #bbb; padding: 0.25em 0.7em; text-align: right; }
th:first-child, td:first-child { text-align: left; }
td.miss { background: #fbdada; } td.hit { background: #dcf3dc; }
img { max-width: 100%; border: 1px solid #ddd; margin: 0.3em 0 1.2em; }
code { background: #f3f3f3; padding: 0 0.2em; }
"""


def write_report(
    path: str | os.PathLike[str],
    *,
    title: str,
    summary: Mapping[str, Any],
    metrics: Mapping[str, Mapping[str, Any]],
    geometry: Mapping[str, Any],
    figures: Sequence[tuple[str, str]],
    files: Sequence[str],
) -> Path:
    """Write the report page (atomically).

    Parameters
    ----------
    path : the HTML file; figures and files are linked relative to its folder
    title : page title
    summary : scene and run facts, shown as a two-column table
    metrics : per controller variant (column), its episode metrics (see
        :func:`contactlearn.sim.metrics.episode_metrics`)
    geometry : fitted-against-true geometry errors (rows of :data:`GEOMETRY_ROWS`)
    figures : (caption, PNG file name) pairs
    files : names of the other outputs (demo CSV, model JSON, metrics JSON)
    """
    parts = [
        f"<!doctype html><html><head><meta charset='utf-8'><title>{_e(title)}</title>",
        f"<style>{_STYLE}</style></head><body><h1>{_e(title)}</h1>",
        _facts_table(summary),
        "<h2>Metrics</h2>",
        _metrics_table(metrics),
        "<h2>Recovery after each perturbation</h2>",
        _perturbation_table(metrics),
        "<h2>Fitted geometry against the truth</h2>",
        _geometry_table(geometry),
        "<h2>Figures</h2>",
        *(f"<h3>{_e(caption)}</h3><img src='{_e(name)}' alt='{_e(caption)}'>" for caption, name in figures),
        "<h2>Files</h2><ul>",
        *(f"<li><a href='{_e(name)}'><code>{_e(name)}</code></a></li>" for name in files),
        "</ul></body></html>",
    ]
    path = Path(path)
    write_text_atomic(path, "\n".join(parts) + "\n")
    return path


def _e(value: Any) -> str:
    return html.escape(str(value), quote=True)


def _format(value: Any, fmt: str) -> str:
    if value is None:
        return "—"
    try:
        return fmt.format(value)
    except (TypeError, ValueError):
        return str(value)


def _facts_table(summary: Mapping[str, Any]) -> str:
    rows = "".join(f"<tr><td>{_e(k)}</td><td>{_e(v)}</td></tr>" for k, v in summary.items())
    return f"<table>{rows}</table>"


def _metrics_table(metrics: Mapping[str, Mapping[str, Any]]) -> str:
    head = "".join(f"<th>{_e(name)}</th>" for name in metrics)
    body = []
    for key, label, fmt, target in METRIC_ROWS:
        cells = "".join(f"<td>{_e(_format(m.get(key), fmt))}</td>" for m in metrics.values())
        body.append(f"<tr><td>{_e(label)}</td>{cells}<td>{_e(target)}</td></tr>")
    return f"<table><tr><th>metric</th>{head}<th>target</th></tr>{''.join(body)}</table>"


def _perturbation_table(metrics: Mapping[str, Mapping[str, Any]]) -> str:
    names = list(metrics)
    head = "".join(
        f"<th>{_e(name)}: recovery [s]</th><th>moved [cm]</th><th>off path [cm]</th>" for name in names
    )
    rows = []
    count = max((len(m.get("perturbations", [])) for m in metrics.values()), default=0)
    for i in range(count):
        first = next(m["perturbations"][i] for m in metrics.values() if len(m["perturbations"]) > i)
        cells = []
        for m in metrics.values():
            p = m["perturbations"][i] if len(m["perturbations"]) > i else {}
            recovery = p.get("recovery_s")
            css = "hit" if recovery is not None else "miss"
            text = _format(recovery, "{:.2f}") if p else "not reached"
            cells.append(f"<td class='{css}'>{_e(text)}</td>")
            cells.append(f"<td>{_e(_format(p.get('displacement_cm'), '{:.1f}'))}</td>")
            cells.append(f"<td>{_e(_format(p.get('max_offset_cm'), '{:.1f}'))}</td>")
        label = f"{first['kind']} ({first['duration_s']:.1f} s)"
        rows.append(f"<tr><td>{_e(label)}</td>{''.join(cells)}</tr>")
    if not rows:
        return "<p>No perturbations in this run.</p>"
    return f"<table><tr><th>perturbation</th>{head}</tr>{''.join(rows)}</table>"


def _geometry_table(geometry: Mapping[str, Any]) -> str:
    rows = "".join(
        f"<tr><td>{_e(label)}</td><td>{_e(_format(geometry[key], fmt))}</td><td>{_e(target)}</td></tr>"
        for key, label, fmt, target in GEOMETRY_ROWS
        if key in geometry
    )
    return f"<table><tr><th>quantity</th><th>value</th><th>target</th></tr>{rows}</table>"


#: Column titles of the two controller variants.
VARIANT_TITLES = {
    "constraint_aware": "constraint-aware (F_d)",
    "plain_admittance": "plain admittance (F_d = 0)",
}


def write_demo_report(directory: str | os.PathLike[str], run: Any, *, files: Sequence[str]) -> Path:
    """Draw the figures of a ``contactlearn demo`` run and write ``report.html`` beside them.

    Parameters
    ----------
    directory : output folder (created)
    run : contactlearn.sim.demo_run.DemoRun
    files : names of the other outputs already written there, linked from the page
    """
    import numpy as np

    from . import plots

    out = Path(directory)
    model, demo_fit = run.model, run.fit.demos[0]
    kept = demo_fit.poses.kept
    figures = [
        (
            "Segmentation of the demonstration (reference strip: true modes)",
            plots.plot_segmentation(
                out / "segmentation.png",
                demo_fit.t,
                demo_fit.poses.poses,
                demo_fit.segmentation,
                reference_labels=run.demonstration.labels[kept],
            ).name,
        )
    ]
    frames = [demo_fit.poses.poses[demo_fit.segmentation.labels == i] for i in range(len(model.modes))]
    truth = [{"type": c["type"], **c["params"]} for c in run.truth]
    figures.append(
        (
            "Fitted geometry (solid) against the true one (dotted)",
            plots.plot_geometry_vs_truth(
                out / "geometry.png", frames, model, truth, title=f"{run.task}: fitted vs true"
            ).name,
        )
    )
    if run.recording.image is not None:
        figures.append(
            (
                "What the simulated RGB-D camera saw, and the keypoints lifted to 3-D",
                plots.plot_lift(out / "lift.png", run.recording.image, _lifted(run), run.recording.view).name,
            )
        )
    if run.observed.figures is not None:
        figures.extend(run.observed.figures(out))
    for name, log in run.logs.items():
        title = f"{run.task}, {VARIANT_TITLES[name]}: true modes shaded, perturbations hatched"
        figures.append((title, plots.plot_episode(out / f"episode_{name}.png", log, model, title=title).name))
    summary = {
        "task": run.task,
        "seed": run.seed,
        "scene": _scene_text(run.params),
        "demonstration": f"{run.demonstration.n_frames} frames, "
        f"{run.demonstration.t[-1]:.1f} s, {run.recording.n_dropped} dropped",
        "model": ", ".join(f"{m.name} ({m.constraint_type})" for m in model.modes),
        "frames dropped by the rigid-fit gate": int(np.count_nonzero(~kept)),
        "observation": run.observed.description,
        **_observer_facts(run.observed.metrics),
    }
    return write_report(
        out / "report.html",
        title=f"contactlearn demo: {run.task}, seed {run.seed}",
        summary=summary,
        metrics={VARIANT_TITLES[k]: v for k, v in run.metrics.items() if k in VARIANT_TITLES},
        geometry=run.metrics["geometry"],
        figures=figures,
        files=files,
    )


#: The observer's numbers shown among the facts: key, label, format.
OBSERVER_ROWS = (
    ("keypoint_error_px_median", "keypoint error on unseen frames, median [px]", "{:.2f}"),
    ("keypoint_error_px_p95", "keypoint error on unseen frames, 95th percentile [px]", "{:.2f}"),
    ("keypoint_error_mm_median", "lifted keypoint error, median [mm]", "{:.1f}"),
    ("frames_dropped_fraction", "frames dropped (a keypoint missed or without depth)", "{:.1%}"),
    ("train_seconds", "detector training [s]", "{:.0f}"),
    ("detection_frames_per_s", "detection [frames/s]", "{:.0f}"),
)


def _observer_facts(metrics: Any) -> dict[str, str]:
    return {
        label: fmt.format(metrics[key]) for key, label, fmt in OBSERVER_ROWS if metrics.get(key) is not None
    }


def _lifted(run: Any) -> Any:
    from .keypoints import lift_keypoints

    return lift_keypoints(run.recording.image, run.recording.view)


def _scene_text(params: Any) -> str:
    from dataclasses import asdict

    def fmt(value: Any) -> str:
        if isinstance(value, (tuple, list)):
            return "(" + ", ".join(f"{v:.3f}" for v in value) + ")"
        return f"{value:.3f}" if isinstance(value, float) else str(value)

    return "; ".join(f"{k} = {fmt(v)}" for k, v in asdict(params).items())
