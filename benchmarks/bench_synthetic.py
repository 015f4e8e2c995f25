"""The whole learning pipeline on synthetic demonstrations over many seeds: how often is it right?

Run: ``python benchmarks/bench_synthetic.py [--seeds N] [--noise M]``. For each generator
(:func:`contactlearn.synthetic.cable_demo`, :func:`~contactlearn.synthetic.rake_demo` with and
without its hinge) and seeds 0..N-1, ``fit_task`` with ``--modes auto --constraints auto``
is *right* when it finds the true number of modes and types and its labels agree with the true
ones on >= 90 % of the kept frames. ``--noise`` sets the keypoint noise [mm] of the rake (the
cable generator keeps its own). The real data are benchmarked by ``bench_segmentation.py``.
"""

from __future__ import annotations

import argparse
from collections.abc import Callable

import numpy as np

from contactlearn.pipeline import fit_task
from contactlearn.synthetic import SyntheticDemo, cable_demo, rake_demo


def outcome(synthetic: SyntheticDemo) -> tuple[bool, str]:
    """(right, what was found) for one synthetic demonstration."""
    result = fit_task([synthetic.demo])
    types = [fit.type for fit in result.fits]
    found = ",".join(types)
    if types != synthetic.types:
        return False, found
    demo = result.demos[0]
    agreement = float(np.mean(demo.segmentation.labels == synthetic.demo.labels[demo.poses.kept]))
    return agreement >= 0.9, f"{found} ({agreement:.0%})"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=12)
    parser.add_argument("--noise", type=float, default=1.0, help="rake keypoint noise [mm]")
    args = parser.parse_args()
    noise = args.noise / 1e3
    generators: dict[str, Callable[[int], SyntheticDemo]] = {
        "cable (free, radius, radius)": lambda seed: cable_demo(seed=seed),
        "rake (free, line_on_plane)": lambda seed: rake_demo(seed=seed, noise=noise, hinge=False),
        "rake (free, line_on_plane, hinge)": lambda seed: rake_demo(seed=seed, noise=noise),
    }
    for name, generate in generators.items():
        results = [outcome(generate(seed)) for seed in range(args.seeds)]
        right = sum(ok for ok, _ in results)
        print(f"{name}: right on {right}/{args.seeds} seeds")
        for seed, (ok, found) in enumerate(results):
            if not ok:
                print(f"    seed {seed}: {found}")


if __name__ == "__main__":
    main()
