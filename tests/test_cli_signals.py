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

import psutil
import pytest

from conftest import SHORT_SCENARIO_YAML as SHORT
from conftest import wait_for_sigterm_handler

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
    [
        pytest.param(signal.SIGINT, 130, "interrupted", id="SIGINT"),
        pytest.param(signal.SIGTERM, 143, "terminated", id="SIGTERM", marks=pytest.mark.slow),
    ],
)
@pytest.mark.parametrize("plant", ["point-mass", pytest.param("quadrotor", marks=pytest.mark.slow)])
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
    wait_for_sigterm_handler(process.pid)  # the command's own handling is in place
    time.sleep(4.0)  # the pre-flight check and the warm-up are done by then
    assert process.poll() is None, process.communicate()
    process.send_signal(signum)
    _, stderr = process.communicate(timeout=60)
    assert process.returncode == code, stderr
    assert "Traceback" not in stderr
    assert word in stderr
    assert not out.exists()
    # The parent created for --out is gone again, staging folder and all.
    assert not (tmp_path / "results").exists()


def _children(pid: int) -> set[int]:
    try:
        return {c.pid for c in psutil.Process(pid).children(recursive=True)}
    except psutil.NoSuchProcess:
        return set()


def _gone(pid: int) -> bool:
    try:
        return psutil.Process(pid).status() == psutil.STATUS_ZOMBIE
    except psutil.NoSuchProcess:
        return True


def _all_gone(pids: set[int], grace_s: float = 10.0) -> bool:
    """Every process in ``pids`` has exited, allowing ``grace_s`` for workers that were
    told to stop and are still on their way out (a loaded machine takes a while)."""
    deadline = time.monotonic() + grace_s
    while not all(_gone(pid) for pid in pids):
        if time.monotonic() > deadline:
            return False
        time.sleep(0.1)
    return True


@pytest.mark.slow  # the fast selection keeps one real signal: SIGINT mid-flight
def test_sigterm_while_writing_leaves_no_hidden_folder(tmp_path: Path) -> None:
    """run.html (about 5 MB) makes the write long enough to be caught in the middle."""
    pytest.importorskip("plotly")
    scenario = tmp_path / "short.yaml"
    scenario.write_text(SHORT)
    out = tmp_path / "results" / "run"
    process = subprocess.Popen(
        [_console_script(), "run", str(scenario), "--out", str(out), "--html"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=dict(os.environ, MPLBACKEND="Agg"),
    )
    deadline = time.monotonic() + 60
    while not (
        out.is_dir() and any(p.name.startswith(".waypoint-mpc-staging") for p in out.iterdir())
    ):
        assert process.poll() is None and time.monotonic() < deadline, process.communicate()
        time.sleep(0.005)
    # At once: the staging folder is there, so run.png and run.html (about a second on a
    # quiet machine, less than a wait of any fixed length would be safe against) are
    # being written.
    process.send_signal(signal.SIGTERM)
    _, stderr = process.communicate(timeout=60)
    assert process.returncode == 143, stderr
    assert "Traceback" not in stderr
    assert stderr.count("\n") == 1 and "terminated" in stderr
    assert not (tmp_path / "results").exists()  # no results, no staging, no claim
    assert [p.name for p in tmp_path.iterdir()] == ["short.yaml"]


@pytest.mark.slow  # a campaign on 2 workers; the fast selection keeps SIGINT mid-flight
def test_ctrl_c_on_campaign_leaves_no_worker_process(tmp_path: Path) -> None:
    """Ctrl-C signals the whole process group: workers ignore it, the parent ends them."""
    out = tmp_path / "campaign"
    process = subprocess.Popen(
        [
            _console_script(),
            "campaign",
            "--missions",
            "40",
            "--plant",
            "point-mass",
            "--legs",
            "clear",
            "--workers",
            "2",
            "--out",
            str(out),
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,
    )
    deadline = time.monotonic() + 30
    workers: set[int] = set()
    while len(workers) < 2:
        assert process.poll() is None and time.monotonic() < deadline, process.communicate()
        workers |= _children(process.pid)
        time.sleep(0.02)
    time.sleep(0.5)  # flying
    os.killpg(process.pid, signal.SIGINT)
    _, stderr = process.communicate(timeout=30)
    assert process.returncode == 130, stderr
    assert "Traceback" not in stderr and "interrupted" in stderr
    assert _all_gone(workers), [p for p in workers if not _gone(p)]
    assert not out.exists()


@pytest.mark.slow
def test_ctrl_c_on_reproduce_leaves_no_worker_process(tmp_path: Path) -> None:
    out = tmp_path / "study"
    only = [a for run in ("a1-v3-beta0", "a1-v4-beta0", "a1-v5-beta0") for a in ("--only", run)]
    process = subprocess.Popen(
        [
            _console_script(),
            "reproduce",
            "--plant",
            "point-mass",
            *only,
            "--workers",
            "2",
            "--out",
            str(out),
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,
    )
    deadline = time.monotonic() + 30
    workers: set[int] = set()
    while not (out.is_dir() and len(workers) >= 2):
        assert process.poll() is None and time.monotonic() < deadline, process.communicate()
        workers |= _children(process.pid)
        time.sleep(0.02)
    time.sleep(1.0)
    os.killpg(process.pid, signal.SIGINT)
    try:
        _, stderr = process.communicate(timeout=20)
    finally:
        if process.poll() is None:
            process.kill()
    assert process.returncode == 130, stderr
    assert "Traceback" not in stderr
    assert _all_gone(workers)
    assert not out.exists()


def test_a_signal_while_numba_holds_its_compiler_lock_waits_until_it_is_released() -> None:
    """The race behind a SIGTERM test that once hung under load: the signal arrived while
    the warm-up loaded kernels from numba's cache, and the exception its handler raised in
    the middle of llvmlite was lost (the run flew on) or left the exit hanging. Inside a
    command, a signal that arrives while numba holds its compiler lock (as it does for
    every kernel it compiles or loads) is handled the moment the lock is released."""
    import typer
    from numba.core.compiler_lock import global_compiler_lock

    from waypoint_mpc import cli

    before = signal.getsignal(signal.SIGTERM)
    reached: list[str] = []
    with pytest.raises(typer.Exit) as stopped, cli._interruptible():
        with global_compiler_lock:
            with global_compiler_lock:  # re-entered, as numba does: held until the outer
                os.kill(os.getpid(), signal.SIGTERM)
                time.sleep(0.05)  # the handler has run by now: nothing was raised here
                reached.append("inside")
            reached.append("still held")
        reached.append("released")  # never: raised as the lock was let go
    assert reached == ["inside", "still held"]
    assert stopped.value.exit_code == 143
    # Outside a command the handlers are as they were.
    assert signal.getsignal(signal.SIGTERM) == before


def test_a_signal_that_native_code_turned_into_another_error_still_exits_as_the_signal() -> None:
    """A SIGTERM that interrupts an extension module's import comes out as ``ImportError:
    initialization failed`` (pybind11), with no trace of the signal (seen under load in the
    pre-flight check's first import of scipy.optimize): still exit 143, one line."""
    import typer

    from waypoint_mpc import cli

    interrupted = False
    with pytest.raises(typer.Exit) as stopped, cli._interruptible():
        try:
            os.kill(os.getpid(), signal.SIGTERM)
            time.sleep(0.05)
        except cli.Terminated:
            interrupted = True
        if interrupted:  # outside the except block: no __context__, as from native code
            raise ImportError("initialization failed")
    assert interrupted and stopped.value.exit_code == 143
    # A plain error, with no signal behind it, is the command's own.
    with pytest.raises(ImportError), cli._interruptible():
        raise ImportError("no module named nothing")
