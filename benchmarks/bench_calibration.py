"""Benchmark: camera calibration in the simulator against the scene's truth.

Run ``python benchmarks/bench_calibration.py [--seeds 8] [--first-seed 0] [--poses 20]
[--no-refine] [--tcp-noise MM,DEG] [--json]``. For each task's scene (drawn by seed) a wrist
camera is carried through ``--poses`` poses around the board on the work surface (0.1 mm /
0.01° of noise on the reported TCP poses), the rendered images are calibrated (intrinsics,
distortion, Daniilidis hand-eye, then the joint refinement unless ``--no-refine``, told the
TCP noise ``--tcp-noise``), and the result is compared with the true intrinsics
and ``T_camera_in_tcp``: after the refinement, and before it (OpenCV's intrinsics, the algebraic
hand-eye, from the same images). Then a degenerate pose set (turns about one axis) per task must
be refused or warned about. Needs the ``[sim]`` and ``[vision]`` extras.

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


def run(task: str, seed: int, poses: int, refine: bool, tcp_noise: tuple[float, float]) -> dict[str, float]:
    env = make_env(task, SCENES[task].sample(seed), seed=seed)
    start = time.perf_counter()
    result = simulate_calibration(env, n_poses=poses, seed=seed, refine=refine, tcp_noise=tcp_noise)
    seconds = time.perf_counter() - start
    errors = result.errors
    for prefix in ("", "algebraic_"):
        if f"{prefix}cx_px" in errors:
            errors[f"{prefix}principal_point_px"] = float(
                np.hypot(errors[f"{prefix}cx_px"], errors[f"{prefix}cy_px"])
            )
    return errors | {"used": int(result.calibration.used.sum()), "seconds": seconds}


def _row(row: dict[str, float], prefix: str) -> str:
    value = {key[len(prefix) :]: v for key, v in row.items() if key.startswith(prefix)}
    return (f"hand-eye {value['hand_eye_rotation_deg']:.3f} deg {value['hand_eye_translation_mm']:.2f} mm, "
            f"principal point {value['principal_point_px']:.2f} px (cx {value['cx_px']:+.2f} cy "
            f"{value['cy_px']:+.2f}), fx {value['fx_px']:+.2f} px, "
            f"centre ray {value['centre_ray_deg']:.3f} deg")  # fmt: skip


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
    parser.add_argument("--first-seed", type=int, default=0)
    parser.add_argument("--poses", type=int, default=20)
    parser.add_argument(
        "--no-refine", action="store_true", help="OpenCV's solution only (no joint refinement)"
    )
    parser.add_argument("--tcp-noise", default="0.1,0.01", metavar="MM,DEG",
                        help="the TCP noise the refinement is told (the robot's: 0.1,0.01)")  # fmt: skip
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()
    refine = not args.no_refine
    mm, deg = (float(v) for v in args.tcp_noise.split(","))
    tcp_noise = (mm * 1e-3, float(np.radians(deg)))
    report: dict[str, object] = {"poses": args.poses, "refine": refine, "tcp_noise": [mm, deg]}
    seeds = range(args.first_seed, args.first_seed + args.seeds)
    for task in SCENES:
        rows = [run(task, seed, args.poses, refine, tcp_noise) for seed in seeds]
        report[task] = {"seeds": list(seeds), "runs": rows, "degenerate": degenerate(task, 100, args.poses)}
        if args.json:
            continue
        print(
            f"{task}: {args.poses} poses, seeds {seeds[0]}-{seeds[-1]}, "
            + (f"refined (told {mm:g} mm, {deg:g} deg)" if refine else "not refined")
        )
        for seed, row in zip(seeds, rows, strict=True):
            rms = f"rms {row['rms_px']:.3f} px" + (
                f" (refined {row['refined_rms_px']:.3f})" if refine else ""
            )
            print(f"  seed {seed}: {row['used']} images used, {rms}, {row['seconds']:.1f} s")
            if refine:
                print(f"    before: {_row(row, 'algebraic_')}")
            print(f"    {'after: ' if refine else ''} {_row(row, '')}")
        stages = [("algebraic_", "before"), ("", "after")] if refine else [("", "")]
        for key, target in TARGETS.items():
            for prefix, stage in stages if key != "rms_px" else [("", "")]:
                values = np.array([row[prefix + key] for row in rows])
                met = int(np.sum(values <= target))
                print(f"  {key}{' ' + stage if stage else ''}: median {np.median(values):.3f}, max "
                      f"{values.max():.3f} (target <= {target:g}: met on {met}/{len(values)})")  # fmt: skip
        for prefix, stage in stages:
            values = np.array([row[prefix + "principal_point_px"] for row in rows])
            print(f"  principal point error{' ' + stage if stage else ''}: median {np.median(values):.2f}, "
                  f"max {values.max():.2f} px")  # fmt: skip
        print(f"  degenerate pose set: {report[task]['degenerate']}")
    if args.json:
        print(json.dumps(report, indent=1))


if __name__ == "__main__":
    main()
