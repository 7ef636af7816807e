"""Imported, once, by the process the local Dask workers are forked from (the fork server,
``executors.start_worker_server``): the run's modules, the compiled kernels of both plants
and matplotlib's fonts are loaded there (``worker_setup.warm_up``), so that every worker
forked from it starts with them loaded instead of importing and loading them itself.

Importing this module is what does it (a fork server's preload is a list of modules to
import); nothing else imports it. A failure is ignored: the workers then load what they
need themselves (``worker_setup.dask_setup``), as spawned workers do.
"""

from __future__ import annotations

import contextlib

from waypoint_mpc.experiments.sweeps.worker_setup import warm_up

with contextlib.suppress(Exception):
    warm_up()
