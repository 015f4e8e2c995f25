"""Benchmark: reading the shared cable bag, replaying it through the monitor, offline residuals.

Run ``python benchmarks/bench_bags.py`` (``--repeats N``); ``bench_replay()`` returns the numbers
as a dict for ``contactlearn bench``. Needs ``../shared/data`` (or ``CONTACTLEARN_DATA``); without
it the result says it was skipped.

Targets (issue 3): offline residuals for a whole recording, vectorized, >= 200k samples/s.
"""

from __future__ import annotations

import argparse
import json

import numpy as np

from contactlearn.bags import load_object_to_tcp, read_wrench_recording, replay_recording
from contactlearn.bench import data_dir, median_time
from contactlearn.geometry import wrench_tcp_to_object
from contactlearn.model import TaskModel

BAG = "bags/cable_threading_online.bag"
RESIDUAL_SAMPLES = 200_000  # the recording tiled to this many samples for the throughput


def cable_model() -> TaskModel:
    """Three modes as in the cable task: free space, taut around the measured back pivot, taut
    around a front pivot (placed by hand; the speed does not depend on where)."""

    def mode(name: str, kind: str, params: dict) -> dict:
        fit = {"n_frames": 1, "rms": 0.0, "max": 0.0, "converged": True}
        trajectory = {"t": [0.0], "poses": [np.eye(4).tolist()]}
        return {
            "name": name,
            "constraint": {"type": kind, "params": params},
            "fit": fit,
            "trajectory": trajectory,
        }

    back = {"center": [-0.31187662, -0.36479221, -0.03707742], "radius": 0.28}
    front = {"center": [0.05, -0.40, -0.04], "radius": 0.25}
    return TaskModel.from_dict(
        {
            "format": "contactlearn.task",
            "version": 1,
            "pose_kind": "position",
            "monitor": {"force_threshold": 6.0, "window": 8},
            "modes": [
                mode("free_space", "free", {}),
                mode("radius_1", "radius", back),
                mode("radius_2", "radius", front),
            ],
        }
    )


def bench_replay(*, repeats: int = 5) -> dict[str, float | int | str]:
    """Median times over ``repeats`` runs on the shared cable bag (1774 wrench messages).

    Returns
    -------
    dict
        ``read_s`` (bag to aligned arrays), ``replay_s`` and ``replay_us_per_sample`` (monitor
        ``update`` per message, object pose and wrench transform included),
        ``residuals_samples_per_s`` (``ContactMonitor.residuals_batch`` over the recording tiled
        to 200k samples), ``n_samples``; or ``skipped`` with the reason.
    """
    from contactlearn.monitor import ContactMonitor

    data = data_dir()
    if data is None or not (data / BAG).exists():
        return {"skipped": f"shared data absent ({BAG})"}
    bag = data / BAG
    T_object_in_tcp = load_object_to_tcp(f"{data / 'object_to_tcp.json'}:cable")
    model = cable_model()
    recording = read_wrench_recording(bag)
    read_s = median_time(lambda: read_wrench_recording(bag), repeats=repeats)
    replay_s = median_time(lambda: replay_recording(recording, model, T_object_in_tcp), repeats=repeats)

    tiles = -(-RESIDUAL_SAMPLES // len(recording))
    T_tcp = np.tile(recording.T_tcp_in_base, (tiles, 1, 1))[:RESIDUAL_SAMPLES]
    wrench_tcp = np.tile(recording.wrench_tcp, (tiles, 1))[:RESIDUAL_SAMPLES]
    poses = T_tcp @ T_object_in_tcp
    wrenches = wrench_tcp_to_object(wrench_tcp, T_tcp, T_object_in_tcp)
    monitor = ContactMonitor(model)
    residual_s = median_time(lambda: monitor.residuals_batch(poses, wrenches), repeats=repeats)
    return {
        "n_samples": len(recording),
        "read_s": read_s,
        "replay_s": replay_s,
        "replay_us_per_sample": replay_s / len(recording) * 1e6,
        "residuals_samples_per_s": RESIDUAL_SAMPLES / residual_s,
    }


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
