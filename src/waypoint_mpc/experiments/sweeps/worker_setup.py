"""Preloaded by every worker of the local Dask cluster (``LocalCluster(preload=...)``).

- A Ctrl-C at the terminal sends SIGINT to the whole process group, the workers included.
  The parent handles it (it cancels the tasks and closes the cluster, which ends the
  workers); a worker that handled it too would die mid-task with a traceback on stderr.
  So the workers ignore SIGINT; the parent's ``LocalCluster.close()`` still ends them.
- Each worker then imports what a run needs, flies one controller period on each plant
  (``evaluation.runs.warm_up``: the compiled kernels are loaded from numba's cache) and
  draws a small 3-D figure (matplotlib's fonts and 3-D axes loaded for ``run.png``), while
  the parent is still getting ready, so that no run pays for it. The workers of a local
  cluster are forked from a process that did all this once (worker_server.py), so in
  them it finds everything loaded and takes milliseconds. A failure here is ignored: the
  first run would then load them (or report the error itself).
"""

from __future__ import annotations

import contextlib
import signal
import threading
from typing import Any

_WARM: list[bool] = []
"""Set once :func:`warm_up` has run in this process (a forked worker inherits it)."""


def warm_up() -> None:
    """Import the run's modules, load the compiled kernels of both plants and matplotlib's
    fonts and 3-D axes (once per process)."""
    if _WARM:
        return
    import waypoint_mpc.experiments.sweeps.tasks
    import waypoint_mpc.reports.run_figure  # noqa: F401  (run.png, with --keep-runs)
    from waypoint_mpc.evaluation.runs import warm_up as fly_one_period
    from waypoint_mpc.scenarios.loading import load_scenario
    from waypoint_mpc.scenarios.routes import flight_plan

    for plant in ("point-mass", "quadrotor"):
        scenario = load_scenario("thesis-a2", [f"plant={plant}"])
        fly_one_period(scenario, flight_plan(scenario))
    _draw_a_figure()
    _WARM.append(True)


def _draw_a_figure() -> None:
    """A small figure with 2-D and 3-D axes and text, drawn to memory: what the first
    ``run.png`` of a process would otherwise load (fonts, glyph caches, mplot3d)."""
    import io

    from matplotlib.figure import Figure

    fig = Figure(figsize=(3.0, 2.0))
    fig.add_subplot(1, 2, 1, projection="3d").set_title("warm-up [m]")
    fig.add_subplot(1, 2, 2).plot([0.0, 1.0], [0.0, 1.0], label="u_x [m/s²]")
    fig.suptitle("FAILED: warm-up", fontweight="bold")
    fig.savefig(io.BytesIO(), format="png", dpi=20)


def dask_setup(worker: Any) -> None:
    """Called by Dask in the worker process, in its main thread, before any task runs."""
    if threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGINT, signal.SIG_IGN)
    with contextlib.suppress(Exception):
        warm_up()
