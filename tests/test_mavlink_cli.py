"""``waypoint-mpc serve`` and ``offboard`` as commands: bad options, a missing extra, the
offboard client flying roof-inspection on a served vehicle in another process, and the
signals that stop the server (one line, exit 130 / 143)."""

from __future__ import annotations

import queue
import shutil
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
from typer.testing import CliRunner

from waypoint_mpc.cli import app
from waypoint_mpc.mavlink.endpoint import EndpointAddress
from waypoint_mpc.mavlink.offboard import fly_offboard
from waypoint_mpc.scenarios.loading import load_scenario

runner = CliRunner()
START_WAIT_S = 60.0
"""The served process is up (kernels loaded from numba's cache) well within this [s]."""


def _console_script() -> str:
    here = Path(sys.executable).parent / "waypoint-mpc"
    found = str(here) if here.exists() else shutil.which("waypoint-mpc")
    if found is None:
        pytest.fail("the waypoint-mpc console script is not installed")
    return found


def _free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


@pytest.mark.parametrize(
    ("link", "reason"),
    [
        ("bogus", "SCHEME:HOST:PORT"),
        ("udpout:127.0.0.1:0", "the port must be in [1, 65535]"),
        ("tcpin:0.0.0.0:http", "whole number"),
    ],
)
def test_serve_refuses_a_bad_link_with_exit_2(link: str, reason: str) -> None:
    result = runner.invoke(app, ["serve", "roof-inspection", "--mavlink", link])
    output = " ".join(result.output.split())
    assert result.exit_code == 2, output
    assert "--mavlink" in output and reason in output


def test_serve_without_the_extra_names_it() -> None:
    code = (
        "import sys; sys.modules['pymavlink'] = None\n"  # as if it were not installed
        "from waypoint_mpc.cli import app\n"
        "app(['serve', 'roof-inspection'])\n"
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert done.returncode == 2
    assert "pip install 'waypoint-mpc[mavlink]'" in " ".join(done.stderr.split())


def _serve(port: int, speed_up: float) -> tuple[subprocess.Popen[str], queue.Queue[str]]:
    process = subprocess.Popen(
        [
            _console_script(),
            "serve",
            "roof-inspection",
            "--mavlink",
            f"udpin:127.0.0.1:{port}",
            "--speed-up",
            str(speed_up),
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    lines: queue.Queue[str] = queue.Queue()

    def read() -> None:
        assert process.stderr is not None
        for line in process.stderr:
            lines.put(line)

    threading.Thread(target=read, daemon=True).start()
    deadline = time.monotonic() + START_WAIT_S
    while True:
        try:
            line = lines.get(timeout=max(deadline - time.monotonic(), 0.01))
        except queue.Empty:
            process.kill()
            pytest.fail("serve did not start")
        if line.startswith("serving"):
            return process, lines


def _stop(process: subprocess.Popen[str], signum: int, lines: queue.Queue[str]) -> list[str]:
    # Not in the very instant the "serving" line appears: a signal inside rich's print of a
    # line (written, its buffer not yet cleared) has rich write that line a second time.
    time.sleep(0.3)
    process.send_signal(signum)
    try:
        process.wait(timeout=20)
    except subprocess.TimeoutExpired:
        process.kill()
        process.wait(timeout=5)
        pytest.fail("serve did not stop on the signal")
    time.sleep(0.1)  # the reader thread has the last lines
    said = []
    while not lines.empty():
        said.append(lines.get())
    return [line for line in said if line.strip()]


@pytest.mark.slow
def test_offboard_client_completes_roof_inspection_on_a_served_vehicle() -> None:
    port, speed_up = _free_udp_port(), 20.0
    process, lines = _serve(port, speed_up)
    try:
        scenario = load_scenario("roof-inspection")
        link = EndpointAddress.parse(f"udpout:127.0.0.1:{port}")
        result = fly_offboard(scenario, link, speed_up)
    finally:
        said = _stop(process, signal.SIGINT, lines)
    assert result.completed, result.message
    assert result.waypoints_reached == result.waypoints_total == 15
    # it flew the mission: the measured path ends settled at the last waypoint
    last = scenario.mission.waypoints[-1]
    assert sum((a - b) ** 2 for a, b in zip(result.positions[-1], last, strict=True)) ** 0.5 < 0.5
    assert process.returncode == 130
    _one_signal_line(said, "interrupted (Ctrl-C)")


@pytest.mark.slow
def test_sigterm_stops_serve_with_143_and_one_line() -> None:
    process, lines = _serve(_free_udp_port(), 1.0)
    said = _stop(process, signal.SIGTERM, lines)
    assert process.returncode == 143
    _one_signal_line(said, "terminated (SIGTERM)")


def _one_signal_line(said: list[str], words: str) -> None:
    """The signal gets one line and no traceback; anything else is the server's reports."""
    assert [line for line in said if words in line] == [said[-1]], said
    assert all(line.startswith("serve: ") for line in said[:-1]), said
    assert not any("Traceback" in line for line in said), said


def test_serve_refuses_an_out_folder_that_holds_something(tmp_path: Path) -> None:
    (tmp_path / "old").mkdir()
    (tmp_path / "old" / "summary.json").write_text("{}")
    result = runner.invoke(app, ["serve", "roof-inspection", "--out", str(tmp_path / "old")])
    output = " ".join(result.output.split())
    assert result.exit_code == 2 and "--out" in output and "choose a new folder" in output
