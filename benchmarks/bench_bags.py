"""Benchmark: reading the shared cable bag, replaying it through the monitor, offline residuals.

Run ``python benchmarks/bench_bags.py`` (``--repeats N``); ``bench_replay()`` returns the numbers
as a dict for ``contactlearn bench``. Needs ``../shared/data`` (or ``CONTACTLEARN_DATA``); without
it the result says it was skipped.

Targets (issue 3): offline residuals for a whole recording, vectorized, >= 200k samples/s.
"""

from __future__ import annotations

import argparse
import json

from contactlearn.bench import bench_replay


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()
    result = bench_replay(repeats=args.repeats)
    if args.json or "skipped" in result:
        print(json.dumps(result, indent=1))
        return
    print(f"read bag ({result['n_samples']} wrench msgs): {result['read_s'] * 1e3:8.1f} ms")
    print(
        f"replay through the monitor:          {result['replay_s'] * 1e3:8.1f} ms "
        f"({result['replay_us_per_sample']:.1f} us/sample)"
    )
    print(
        f"offline residuals (vectorized):      {result['residuals_samples_per_s']:8.0f} "
        "samples/s (target >= 200000)"
    )


if __name__ == "__main__":
    main()
