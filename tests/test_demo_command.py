"""``contactlearn demo``: the files it writes and what they hold (a quick run)."""

from __future__ import annotations

import json
import re

import numpy as np
import pytest

pytest.importorskip("mujoco")

from contactlearn.cli import main  # noqa: E402
from contactlearn.demonstration import Demonstration  # noqa: E402
from contactlearn.model import TaskModel  # noqa: E402

REQUIRED = (
    "detection_accuracy",
    "transition_latency_ms",
    "task_success",
    "max_force_n",
    "perturbations",
    "pivot_error_cm",
)


def test_quick_demo_writes_metrics_report_figures_demo_and_model(tmp_path, capsys):
    assert main(["demo", "--task", "cable", "--seed", "1", "--quick", "-o", str(tmp_path)]) == 0
    metrics = json.loads((tmp_path / "metrics.json").read_text())
    assert all(key in metrics for key in REQUIRED)
    assert metrics["task"] == "cable" and metrics["seed"] == 1
    assert 0.0 <= metrics["detection_accuracy"] <= 1.0
    model = TaskModel.load(tmp_path / "model.json")
    demo = Demonstration.from_csv(tmp_path / "demo.csv")
    assert demo.n_keypoints == 1 and model.pose_kind == "position"
    np.testing.assert_array_equal(np.unique(demo.labels), [0, 1, 2])  # true modes, as reference
    page = (tmp_path / "report.html").read_text()
    figures = re.findall(r"src='([^']+\.png)'", page)
    assert len(figures) >= 3 and all((tmp_path / name).stat().st_size > 10_000 for name in figures)
    assert "detection accuracy" in page
    assert "cable seed 1: detection_accuracy=" in capsys.readouterr().out


def test_pinhole_demo_also_writes_what_the_camera_saw_and_lift_reproduces_it(tmp_path, capsys):
    assert main(["demo", "--task", "rake", "--quick", "--pinhole", "-o", str(tmp_path)]) == 0
    metrics = json.loads((tmp_path / "metrics.json").read_text())
    assert metrics["observation"] == "pinhole RGB-D camera, lifted"
    assert metrics["plane_normal_error_deg"] < 1.0
    assert (tmp_path / "lift.png").stat().st_size > 10_000
    capsys.readouterr()
    lifted = tmp_path / "lifted.csv"
    assert main(["lift", str(tmp_path / "keypoints.npz"), "--camera", str(tmp_path / "camera.json"),
                 "-o", str(lifted)]) == 0  # fmt: skip
    again, written = Demonstration.from_csv(lifted), Demonstration.from_csv(tmp_path / "demo.csv")
    np.testing.assert_allclose(again.keypoints, written.keypoints, atol=2e-6)  # 1 um CSV rounding


def test_demo_rejects_a_negative_seed_as_bad_usage(tmp_path):
    with pytest.raises(SystemExit) as exit_info:
        main(["demo", "--seed", "-3", "-o", str(tmp_path)])
    assert exit_info.value.code == 2
    assert not any(tmp_path.iterdir())
