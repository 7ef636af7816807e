"""SIGINT and SIGTERM during a flight: exit 130 and 143 with one line, no traceback, and
nothing half-written (no results folder, no staging folder). Real signals, real process."""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from conftest import SHORT_SCENARIO_YAML as SHORT

# A mission that never settles: the flight goes on for minutes unless interrupted.
ENDLESS = ["--set", "simulation.settle_time=100000", "--set", "simulation.max_time=200000"]


def _console_script() -> str:
    here = Path(sys.executable).parent / "waypoint-mpc"
    found = str(here) if here.exists() else shutil.which("waypoint-mpc")
    if found is None:
        pytest.fail("the waypoint-mpc console script is not installed")
    return found


@pytest.mark.parametrize(
    ("signum", "code", "word"),
    [(signal.SIGINT, 130, "interrupted"), (signal.SIGTERM, 143, "terminated")],
    ids=["SIGINT", "SIGTERM"],
)
@pytest.mark.parametrize("plant", ["point-mass", "quadrotor"])
def test_a_signal_mid_flight_exits_cleanly_and_leaves_nothing(
    tmp_path: Path, signum: int, code: int, word: str, plant: str
) -> None:
    scenario = tmp_path / "short.yaml"
    scenario.write_text(SHORT)
    out = tmp_path / "results" / "run"
    process = subprocess.Popen(
        [_console_script(), "run", str(scenario), "--plant", plant, "--out", str(out), *ENDLESS],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=dict(os.environ, MPLBACKEND="Agg"),
    )
    time.sleep(4.0)  # imports, the pre-flight check and the warm-up are done by then
    assert process.poll() is None, process.communicate()
    process.send_signal(signum)
    _, stderr = process.communicate(timeout=60)
    assert process.returncode == code, stderr
    assert "Traceback" not in stderr
    assert word in stderr
    assert not out.exists()
    # The parent created for --out is gone again, staging folder and all.
    assert not (tmp_path / "results").exists()
