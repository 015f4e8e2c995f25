"""Fuzzing at scale: thousands of generated cases per entry point, and how each ended.

Run ``python benchmarks/bench_fuzz.py [--cases 2000] [--json out.json]``. Every entry point of
``tests/fuzz_inputs.py`` (demonstration CSV and NPZ, image-keypoint NPZ, task-model JSON,
camera JSON, object-to-TCP JSON, damaged bags, CLI command lines) gets ``--cases`` generated
cases (hypothesis, derandomized: the same cases every run). Each case ends ``accepted`` (and the
accepted input was usable), ``refused`` (a one-line ContactLearnError), ``usage`` (exit status
2) or as a **failure**: any other exception, which is printed with its case and makes the exit
status 1. ``tests/test_fuzz.py`` runs the same checks on 40 cases each.
"""

from __future__ import annotations

import argparse
import collections
import json
import sys
import tempfile
import time
from pathlib import Path

from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))

import fuzz_inputs as fz  # noqa: E402


def entry_points(folder: Path) -> dict:
    """Name -> (strategy, check of one case returning its outcome)."""
    (folder / "bags").mkdir()
    bases = fz.write_base_bags(folder / "bags")
    files = fz.cli_files(folder)
    transforms = st.tuples(fz.mutated(fz.valid_transforms()).map(fz._json_text),
                           st.sampled_from([None, "cable", "", "x:y"]))  # fmt: skip
    return {
        "demo CSV": (fz.csv_texts(), lambda case: fz.check_csv(case, folder)),
        "demo NPZ": (fz.demo_npz(), lambda case: fz.check_demo_npz(case, folder)),
        "image keypoints NPZ": (fz.image_npz(), lambda case: fz.check_image_npz(case, folder)),
        "task model JSON": (fz.model_texts(fz.valid_model()), lambda case: fz.check_model(case, folder)),
        "camera JSON": (fz.model_texts(fz.valid_camera()), lambda case: fz.check_camera(case, folder)),
        "object-to-TCP JSON": (transforms, lambda case: fz.check_transforms(*case, folder)),
        "bag": (fz.bag_damage(), lambda case: fz.check_bag(case, bases, folder)),
        "CLI arguments": (fz.command_lines(files), fz.check_command_line),
    }


def run(name: str, strategy, check, cases: int) -> dict:
    counts: collections.Counter[str] = collections.Counter()
    failures: list[str] = []

    @settings(max_examples=cases, derandomize=True, database=None, deadline=None,
              suppress_health_check=list(HealthCheck), report_multiple_bugs=False)  # fmt: skip
    @given(strategy)
    def fuzz(case):
        try:
            counts[check(case)] += 1
        except Exception as error:  # the bugs this benchmark looks for
            counts["failure"] += 1
            if len(failures) < 5:
                failures.append(f"{type(error).__name__}: {error} <- {str(case)[:300]!r}")

    start = time.perf_counter()
    fuzz()
    return {"cases": sum(counts.values()), **dict(counts), "seconds": round(time.perf_counter() - start, 1),
            "failures": failures}  # fmt: skip


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--cases", type=int, default=2000, help="generated cases per entry point (default 2000)"
    )
    parser.add_argument("--only", help="run only the entry points whose name contains this")
    parser.add_argument("--json", type=Path, help="also write the results here")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        results = {}
        for name, (strategy, check) in entry_points(Path(tmp)).items():
            if args.only and args.only.lower() not in name.lower():
                continue
            results[name] = run(name, strategy, check, args.cases)
            row = results[name]
            counts = ", ".join(
                f"{k} {v}" for k, v in row.items() if k not in ("cases", "seconds", "failures")
            )
            print(f"{name:22s} {row['cases']:5d} cases in {row['seconds']:6.1f} s: {counts}", flush=True)
            for failure in row["failures"]:
                print(f"    FAILURE {failure}")
    if args.json:
        args.json.write_text(json.dumps(results, indent=1) + "\n")
    return 1 if any(row.get("failure") for row in results.values()) else 0


if __name__ == "__main__":
    sys.exit(main())
