"""Imported, once, by the process the local Dask workers are forked from (the fork server,
``executors.start_worker_server``): the run's modules, the compiled kernels of both plants
and matplotlib's fonts are loaded there (``worker_setup.warm_up``), so that every worker
forked from it starts with them loaded instead of importing and loading them itself.

Dask's worker modules are imported here too: a forked worker would otherwise import them
after the fork, each worker its own copy (about 0.3 s of CPU each, on the path to its
first task); Dask's own preload list (which imports pandas and lz4, and no run needs) is
not used (``executors._local_cluster``).

Importing this module is what does it (a fork server's preload is a list of modules to
import); nothing else imports it. A failure is ignored: the workers then load what they
need themselves (``worker_setup.dask_setup``), as spawned workers do.
"""

from __future__ import annotations

import contextlib
import importlib

from waypoint_mpc.experiments.sweeps.worker_setup import warm_up

with contextlib.suppress(Exception):
    warm_up()
with contextlib.suppress(Exception):
    importlib.import_module("distributed.nanny")  # the worker process' entry point
    importlib.import_module("distributed.worker")
