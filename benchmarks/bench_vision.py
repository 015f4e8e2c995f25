"""Benchmark: the vision front end — detection speed, training time, and the whole
``contactlearn demo --camera rgbd`` with its keypoint errors and closed-loop numbers.

Run ``python benchmarks/bench_vision.py`` (detection speed only), ``--train`` (also the default
training on a rendered set), ``--demo cable,rake --seeds 11,12`` (also the whole demo per task and
seed), ``--json``. Needs the ``[sim,vision]`` extras.

Targets (issue 11): detection >= 30 frames/s at 320 x 240 on the CPU; training the default
detector <= 10 min on 2 cores; the whole demo --camera rgbd <= 15 min; on rendered held-out frames
median keypoint error <= 2 px, p95 <= 5 px; lifted median <= 5 mm; closed loop: detection accuracy
>= 0.95, task success, pivot error <= 1 cm, table normal <= 1 deg.
"""

from __future__ import annotations

import argparse
import contextlib
import io
import json
import tempfile
from pathlib import Path

import numpy as np

from contactlearn.bench import bench_detection

KEYS = (
    "keypoint_error_px_median",
    "keypoint_error_px_p95",
    "keypoint_error_mm_median",
    "frames_dropped_fraction",
    "train_seconds",
    "detection_frames_per_s",
    "detection_accuracy",
    "task_success",
    "pivot_error_cm",
    "plane_normal_error_deg",
    "wall_s",
)


def bench_training(*, threads: int | None) -> dict[str, float]:
    """The default training on the rake's rendered views (seed 0), its time and held-out error."""
    from contactlearn.sim import RakeSceneParams, make_env
    from contactlearn.sim.appearance import Appearance
    from contactlearn.sim.render import RGBDRenderer
    from contactlearn.sim.rgbd_observer import RGBDSettings, collect_training_set
    from contactlearn.vision.train import TrainSettings, train_detector

    settings = RGBDSettings()
    env = make_env("rake", RakeSceneParams.sample(0), seed=0)
    camera = settings.camera()
    with RGBDRenderer(env, appearance=Appearance.sample(0)) as renderer:
        data, _ = collect_training_set(env, renderer, camera, settings, np.random.default_rng(0))
    result = train_detector(data, settings=TrainSettings(threads=threads))
    return {"train_s": result.seconds, **{k: v for k, v in result.detector.metrics.items() if "error" in k}}


def bench_demo(task: str, seed: int) -> dict[str, object]:
    """The whole ``contactlearn demo --camera rgbd`` for one task and seed: its metrics."""
    from contactlearn.cli import main

    with tempfile.TemporaryDirectory() as out, contextlib.redirect_stdout(io.StringIO()):
        status = main(["-q", "demo", "--task", task, "--seed", str(seed), "--camera", "rgbd", "-o", out])
        if status != 0:
            msg = f"contactlearn demo --task {task} --seed {seed} --camera rgbd exited with {status}"
            raise RuntimeError(msg)
        document = json.loads((Path(out) / "metrics.json").read_text())
    return {key: document.get(key) for key in KEYS if key in document}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--train", action="store_true", help="also time the default training")
    parser.add_argument("--demo", default="", help="tasks to run the whole demo for, e.g. cable,rake")
    parser.add_argument("--seeds", default="11", help="seeds of the demo runs, e.g. 11,12")
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()
    result: dict[str, object] = {
        f"detect_fps_{n}_threads": round(bench_detection(threads=n), 1) for n in (1, 2)
    }
    if args.train:
        result["training"] = bench_training(threads=None)
    for task in filter(None, args.demo.split(",")):
        for seed in (int(s) for s in args.seeds.split(",")):
            result[f"demo_{task}_seed{seed}"] = bench_demo(task, seed)
    print(json.dumps(result, indent=1))


if __name__ == "__main__":
    main()
