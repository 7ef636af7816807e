"""Two runs at once, real processes: the results folder is claimed (exclusive mkdir and a
locked .waypoint-mpc.lock) before anything flies, so that one run never replaces another,
and any problem with the folder is found before the flight (exit 2)."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from conftest import SHORT_SCENARIO_YAML as SHORT
from test_cli_signals import ENDLESS, _console_script

# Most of a second of flight on the point mass (time limit, all waypoints reached: exit 0).
SLOW = ["--set", "simulation.settle_time=100000", "--set", "simulation.max_time=600"]
RESULTS = {"summary.json", "timeseries.csv", "path.csv", "scenario.yaml"}
LOCK = ".waypoint-mpc.lock"


@pytest.fixture
def scenario(tmp_path: Path) -> Path:
    path = tmp_path / "short.yaml"
    path.write_text(SHORT)
    return path


def _start(scenario: Path, *args: str, cwd: Path | None = None) -> subprocess.Popen[str]:
    return subprocess.Popen(
        [_console_script(), "run", str(scenario), "--no-figure", *args],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        cwd=cwd,
        env=dict(os.environ, MPLBACKEND="Agg", COLUMNS="400"),
    )


def _finish(process: subprocess.Popen[str], timeout: float = 60) -> tuple[int, str, str]:
    out, err = process.communicate(timeout=timeout)
    return process.returncode, out, err


def _wait_for(path: Path, process: subprocess.Popen[str], timeout: float = 30) -> None:
    deadline = time.monotonic() + timeout
    while not path.exists():
        assert process.poll() is None, process.communicate()
        assert time.monotonic() < deadline, f"{path} never appeared"
        time.sleep(0.02)


@pytest.mark.slow
def test_two_runs_into_the_same_out_at_once_one_flies_the_other_exits_2(
    tmp_path: Path, scenario: Path
) -> None:
    out = tmp_path / "same"
    first, second = (_start(scenario, "--out", str(out), *SLOW) for _ in range(2))
    results = sorted([_finish(first), _finish(second)])
    (ok, ok_out, _), (refused, _, refused_err) = results
    assert (ok, refused) == (0, 2), results
    assert "results in" in ok_out
    assert str(out) in refused_err and "in use by another waypoint-mpc run" in refused_err
    assert {p.name for p in out.iterdir()} == RESULTS  # one run's results, nothing hidden
    assert json.loads((out / "summary.json").read_text())["scenario"] == "short"
    assert [p.name for p in tmp_path.iterdir() if p.name.startswith(".")] == []


@pytest.mark.slow
def test_two_runs_with_the_same_default_name_get_name_and_name_2(
    tmp_path: Path, scenario: Path
) -> None:
    processes = [_start(scenario, cwd=tmp_path) for _ in range(2)]
    codes = [_finish(p)[0] for p in processes]
    assert codes == [0, 0]
    runs = tmp_path / "runs"
    assert sorted(p.name for p in runs.iterdir()) == ["short", "short-2"]
    for folder in runs.iterdir():
        assert {p.name for p in folder.iterdir()} == RESULTS


@pytest.mark.slow
def test_overwrite_is_refused_for_a_folder_a_live_run_holds(tmp_path: Path, scenario: Path) -> None:
    out = tmp_path / "held"
    live = _start(scenario, "--out", str(out), *ENDLESS)
    try:
        _wait_for(out / LOCK, live)
        code, _, err = _finish(_start(scenario, "--out", str(out), "--overwrite", *ENDLESS))
        assert code == 2, err
        assert "in use by another waypoint-mpc run" in err and f"pid {live.pid}" in err
        assert str(out) in err
    finally:
        live.send_signal(signal.SIGTERM)
    code, _, err = _finish(live)
    assert code == 143, err
    assert not out.exists()  # the live run made it, and took it away again


def test_a_lock_left_by_a_dead_run_is_stale_and_taken_over(tmp_path: Path, scenario: Path) -> None:
    dead = subprocess.run(
        [sys.executable, "-c", "import os; print(os.getpid())"],
        check=True,
        capture_output=True,
        text=True,
    )
    out = tmp_path / "stale"
    out.mkdir()
    (out / LOCK).write_text(json.dumps({"pid": int(dead.stdout), "started": "earlier"}))
    (out / ".waypoint-mpc-staging-dead").mkdir()  # what a killed run leaves
    code, _, err = _finish(_start(scenario, "--out", str(out)))
    assert code == 0, err
    assert {p.name for p in out.iterdir()} == RESULTS


@pytest.mark.parametrize("case", ["under-a-file", "read-only"])
def test_an_unusable_out_exits_2_before_flying(tmp_path: Path, scenario: Path, case: str) -> None:
    if case == "read-only":
        if os.geteuid() == 0:
            pytest.skip("root writes into a read-only folder; the under-a-file case covers it")
        parent = tmp_path / "ro"
        parent.mkdir()
        parent.chmod(0o555)
        out = parent / "run"
    else:
        (tmp_path / "a-file").write_text("keep me")
        out = tmp_path / "a-file" / "run"
    try:
        # An endless flight: were it flown, this would time out.
        code, stdout, err = _finish(_start(scenario, "--out", str(out), *ENDLESS), timeout=30)
    finally:
        if case == "read-only":
            (tmp_path / "ro").chmod(0o755)
    assert code == 2, err
    assert str(out) in err and "Traceback" not in err
    assert "results in" not in stdout
    if case == "under-a-file":
        assert (tmp_path / "a-file").read_text() == "keep me"
