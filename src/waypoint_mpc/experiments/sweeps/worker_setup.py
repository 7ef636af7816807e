"""Preloaded by every worker of the local Dask cluster (``LocalCluster(preload=...)``).

- A Ctrl-C at the terminal sends SIGINT to the whole process group, the workers included.
  The parent handles it (it cancels the tasks and closes the cluster, which ends the
  workers); a worker that handled it too would die mid-task with a traceback on stderr.
  So the workers ignore SIGINT; the parent's ``LocalCluster.close()`` still ends them.
- Each worker then imports what a run needs and flies one controller period on each
  plant (``evaluation.runs.warm_up``: the compiled kernels are loaded from numba's cache),
  while the parent is still getting ready, so that no run pays for it. A failure here
  is ignored: the first run would then load them (or report the error itself).
"""

from __future__ import annotations

import contextlib
import signal
import threading
from typing import Any


def warm_up() -> None:
    """Import the run's modules and load the compiled kernels of both plants."""
    import waypoint_mpc.experiments.sweeps.tasks
    import waypoint_mpc.reports.run_figure  # noqa: F401  (run.png, with --keep-runs)
    from waypoint_mpc.evaluation.runs import warm_up as fly_one_period
    from waypoint_mpc.scenarios.loading import load_scenario
    from waypoint_mpc.scenarios.routes import flight_plan

    for plant in ("point-mass", "quadrotor"):
        scenario = load_scenario("thesis-a2", [f"plant={plant}"])
        fly_one_period(scenario, flight_plan(scenario))


def dask_setup(worker: Any) -> None:
    """Called by Dask in the worker process, in its main thread, before any task runs."""
    if threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGINT, signal.SIG_IGN)
    with contextlib.suppress(Exception):
        warm_up()
