"""Benchmark: camera calibration in the simulator against the scene's truth.

Run ``python benchmarks/bench_calibration.py [--seeds 8] [--poses 20] [--json]``. For each task's
scene (drawn by seed) a wrist camera is carried through ``--poses`` poses around the board on the
work surface (0.1 mm / 0.01° of noise on the reported TCP poses), the rendered images are
calibrated (intrinsics, distortion, Daniilidis hand-eye), and the result is compared with the
true intrinsics and ``T_camera_in_tcp``. Then a degenerate pose set (turns about one axis) per
task must be refused or warned about. Needs the ``[sim]`` and ``[vision]`` extras.

Targets (issue 13): rendered images, >= 15 poses: reprojection RMS <= 0.3 px, hand-eye rotation
within 0.1° and translation within 1 mm of the truth; the degenerate pose set detected and
reported.
"""

from __future__ import annotations

import argparse
import json
import time
import warnings

import numpy as np

from contactlearn.errors import CalibrationError
from contactlearn.sim import CableSceneParams, RakeSceneParams, make_env
from contactlearn.sim.calibration import simulate_calibration

SCENES = {"cable": CableSceneParams, "rake": RakeSceneParams}
TARGETS = {"rms_px": 0.3, "hand_eye_rotation_deg": 0.1, "hand_eye_translation_mm": 1.0}


def run(task: str, seed: int, poses: int) -> dict[str, float]:
    env = make_env(task, SCENES[task].sample(seed), seed=seed)
    start = time.perf_counter()
    result = simulate_calibration(env, n_poses=poses, seed=seed)
    seconds = time.perf_counter() - start
    return result.errors | {"used": int(result.calibration.used.sum()), "seconds": seconds}


def degenerate(task: str, seed: int, poses: int) -> str:
    env = make_env(task, SCENES[task].sample(seed), seed=seed)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            simulate_calibration(env, n_poses=poses, seed=seed, degenerate=True)
        except CalibrationError as error:
            return f"refused: {error}"
    said = [str(w.message) for w in caught if "parallel axes" in str(w.message)]
    return f"warned: {said[0]}" if said else "NOT DETECTED"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=8)
    parser.add_argument("--poses", type=int, default=20)
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()
    report: dict[str, object] = {"poses": args.poses}
    for task in SCENES:
        rows = [run(task, seed, args.poses) for seed in range(args.seeds)]
        report[task] = {"runs": rows, "degenerate": degenerate(task, 100, args.poses)}
        if args.json:
            continue
        print(f"{task}: {args.poses} poses, seeds 0-{args.seeds - 1}")
        for seed, row in enumerate(rows):
            print(f"  seed {seed}: {row['used']} images used, rms {row['rms_px']:.3f} px, "
                  f"fx {row['fx_px']:+.2f} cx {row['cx_px']:+.2f} cy {row['cy_px']:+.2f} px, "
                  f"hand-eye {row['hand_eye_rotation_deg']:.3f} deg {row['hand_eye_translation_mm']:.2f} mm, "
                  f"{row['seconds']:.1f} s")  # fmt: skip
        for key, target in TARGETS.items():
            values = np.array([row[key] for row in rows])
            met = int(np.sum(values <= target))
            print(f"  {key}: median {np.median(values):.3f}, max {values.max():.3f} "
                  f"(target <= {target:g}: met on {met}/{len(values)})")  # fmt: skip
        print(f"  degenerate pose set: {report[task]['degenerate']}")
    if args.json:
        print(json.dumps(report, indent=1))


if __name__ == "__main__":
    main()
