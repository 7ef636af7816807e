"""Benchmark of ``waypoint-mpc reproduce`` (figures, never assertions), each in a fresh
process, as a user meets them:

- ``reproduce_s``: the wall time of ``waypoint-mpc reproduce --out DIR`` (the study's 26
  runs on one worker per core, their folders, the five figures, the table, REPORT.md),
  the interpreter's start and every import included. The goal is at most 5 s on the
  2-core development machine (docs/results.md, "How long a reproduction takes").
- ``cluster_start_s``: from asking for a local cluster of 2 workers
  (``executors.open_executor``) to both workers joined and warmed up: the fork server
  started, its imports and warm-up, the two forks, the join (docs/sweeps.md §5).

On a machine whose cores are busy with other work both read high: they measure this
machine, now.
"""

from __future__ import annotations

import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

CLUSTER_START = """
import json, time
started = time.perf_counter()
from waypoint_mpc.experiments.sweeps.executors import open_executor
if __name__ == "__main__":
    with open_executor(workers=2) as executor:
        joined = executor.workers  # waits until both have joined (and warmed up)
        print(json.dumps({"cluster_start_s": time.perf_counter() - started, "n": joined}))
"""

COMMAND = "from waypoint_mpc.cli import app; app(prog_name='waypoint-mpc')"
"""``waypoint-mpc`` as its console script runs it."""


def _python(code: str, *args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-c", code, *args],
        capture_output=True,
        text=True,
        check=True,
        timeout=600,
    )


def reproduce_benchmarks() -> dict[str, Any]:
    """``reproduce_s`` and ``cluster_start_s`` [s] (module docstring)."""
    cluster = json.loads(_python(CLUSTER_START).stdout.strip().splitlines()[-1])
    with tempfile.TemporaryDirectory(prefix="bench-reproduce-") as tmp:
        out = Path(tmp) / "study"
        started = time.perf_counter()
        _python(COMMAND, "reproduce", "--out", str(out))
        wall = time.perf_counter() - started
        runs = len(list((out / "runs").iterdir()))
    return {
        "reproduce_s": wall,
        "reproduce_runs": runs,
        "cluster_start_s": float(cluster["cluster_start_s"]),
        "cluster_start_workers": int(cluster["n"]),
    }
