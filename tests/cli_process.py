"""Waiting for a ``waypoint-mpc`` process to start its work before a test signals it."""

from __future__ import annotations

import signal
import subprocess
import time
from pathlib import Path


def catches_sigterm(pid: int) -> bool | None:
    """Whether process ``pid`` has a SIGTERM handler of its own (Linux: ``SigCgt`` in
    /proc/PID/status); None where that cannot be read."""
    try:
        status = Path(f"/proc/{pid}/status").read_text()
    except OSError:
        return None
    for line in status.splitlines():
        if line.startswith("SigCgt:"):
            return bool(int(line.split()[1], 16) >> (signal.SIGTERM - 1) & 1)
    return None


def wait_until_working(
    process: subprocess.Popen[str], then_s: float, otherwise_s: float, timeout: float = 60.0
) -> None:
    """Until the command has started its work, then ``then_s`` more: the CLI installs its
    SIGTERM handler once its imports are done, as the work begins (``cli._interruptible``),
    so a signal sent after that meets the work however long the imports took on a loaded
    machine. Where /proc cannot tell, ``otherwise_s`` from now."""
    deadline = time.monotonic() + timeout
    while (catches := catches_sigterm(process.pid)) is False and process.poll() is None:
        assert time.monotonic() < deadline, "the command never started its work"
        time.sleep(0.02)
    time.sleep(otherwise_s if catches is None else then_s)
