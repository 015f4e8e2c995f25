"""Speed of the online path: ContactMonitor.update, residuals_batch, controller step.

Run ``python benchmarks/bench_online.py`` (or ``contactlearn bench``). Targets (issue 3):
update median <= 20 us (3-mode cable model) and <= 30 us (3-mode rake model), a full
controller step <= 100 us, offline residuals >= 200k samples/s. The models and streams are the
synthetic ones of ``contactlearn.synthetic`` (known geometry, built in code).
"""

from __future__ import annotations

import json

from contactlearn.bench import bench_online

if __name__ == "__main__":
    print(json.dumps(bench_online(), indent=1))
