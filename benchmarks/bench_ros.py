"""Latency of ``contactlearn ros`` at 500 Hz through a real ROS master.

Run ``python benchmarks/bench_ros.py [SECONDS]`` (Debian's ROS 1 installed). It starts a
private ``roscore`` on a free port, the node in its own process on the synthetic 3-mode cable
model, streams the synthetic cable recording (wrench + TCP pose topics) at 500 Hz, and reports
the receive-to-publish time taken inside the node and the stamp-to-arrival time of the target
wrench at a subscriber (median, p99, max [ms]). Target (issue 12): in the node, median <= 1 ms
and p99 <= 3 ms.
"""

from __future__ import annotations

import json
import sys
import tempfile
from pathlib import Path

from contactlearn.ros.bench import bench_ros_latency

if __name__ == "__main__":
    seconds = float(sys.argv[1]) if len(sys.argv) > 1 else 10.0
    with tempfile.TemporaryDirectory() as folder:
        print(json.dumps(bench_ros_latency(Path(folder), seconds=seconds), indent=1))
