"""Preloaded by every worker of the sweep's local Dask cluster (``LocalCluster(preload=...)``).

A Ctrl-C at the terminal sends SIGINT to the whole process group, the workers included.
The parent handles it (it cancels the tasks and closes the cluster, which ends the
workers); a worker that handled it too would die mid-task with a traceback on stderr. So
the workers ignore SIGINT; the parent's ``LocalCluster.close()`` still ends them.
"""

from __future__ import annotations

import signal
import threading
from typing import Any


def dask_setup(worker: Any) -> None:
    """Called by Dask in the worker process, in its main thread, before any task runs."""
    if threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGINT, signal.SIG_IGN)
