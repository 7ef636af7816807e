"""Benchmark of the sweep engine (figures, never assertions): how well 200 quick point-mass
missions spread over two local Dask workers.

The missions are the study's A1 sequence on the point mass (``thesis-a1``), a grid of 5
speeds x 2 perception radii, 20 repeats each: about 0.03-0.05 s of work per run (building
the scenario, flying, judging, the row). They are flown twice, through the same batch
function (:func:`~waypoint_mpc.experiments.sweeps.tasks.run_batch`):

- **serially** in this process, after one warm-up run (the compiled kernels loaded);
- on a **LocalCluster** of 2 worker processes (one thread each), after every worker has
  flown one warm-up run, in batches as ``waypoint-mpc sweep`` makes them.

Parallel efficiency is ``serial / (workers x parallel)``; the overhead per run is
``(workers x parallel - serial) / runs`` (scheduling, serialisation, the results' trip back
and the idle tail, all together). Starting the cluster (the workers joined and warmed up,
worker_setup.py) is reported apart, and so is the wall time of an empty task. On a machine
whose cores are busy with other work the efficiency reads low: it measures this machine,
now.
"""

from __future__ import annotations

import time
from typing import Any

from waypoint_mpc.experiments.sweeps.engine import batch_size, fly_runs, make_batches
from waypoint_mpc.experiments.sweeps.executors import DaskExecutor, open_executor
from waypoint_mpc.experiments.sweeps.plan import SweepPlan, plan_sweep
from waypoint_mpc.experiments.sweeps.spec import spec_from_dict
from waypoint_mpc.experiments.sweeps.tasks import Batch, run_batch

BENCH_SPEC: dict[str, Any] = {
    "name": "bench-sweep",
    "base": "thesis-a1",
    "set": ["plant=point-mass"],
    "grid": {
        "mission.speed": [2.0, 2.5, 3.0, 3.5, 4.0],
        "controller.perception_radius": [0.5, 1.0],
    },
    "repeats": 20,
}
"""200 point-mass missions (5 speeds x 2 radii x 20 repeats)."""


def bench_plan() -> SweepPlan:
    return plan_sweep(spec_from_dict(BENCH_SPEC, "bench"), source="bench")


def _warm_up(plan: SweepPlan) -> None:
    """Fly one run in the calling process (loads the compiled kernels)."""
    run_batch(Batch(label="warm-up", runs=plan.runs[:1], starts=plan.starts))


def sweep_benchmarks(workers: int = 2) -> dict[str, Any]:
    """Parallel efficiency and overhead per run of 200 point-mass missions on ``workers``
    local Dask workers (module docstring). Times in seconds."""
    plan = bench_plan()
    runs = len(plan.runs)
    _warm_up(plan)
    started = time.perf_counter()
    for batch in make_batches(plan.runs, plan.starts, runs):
        run_batch(batch)
    serial = time.perf_counter() - started
    size = batch_size(runs, workers)
    started = time.perf_counter()
    with open_executor(workers=workers) as executor:
        joined = executor.workers  # waits until every worker has joined
        cluster_start = time.perf_counter() - started
        if isinstance(executor, DaskExecutor):
            executor.client.run(_warm_up, plan)  # on every worker (preloaded: instant)
        started = time.perf_counter()
        flown = sum(len(results) for results in fly_runs(executor, plan.runs, plan.starts))
        parallel = time.perf_counter() - started
        noop = [(f"noop-{i}", int, ()) for i in range(runs)]
        started = time.perf_counter()
        for _ in executor.submit(noop):
            pass
        roundtrip = (time.perf_counter() - started) / runs
    assert flown == runs and joined == workers
    overhead = (workers * parallel - serial) / runs
    mean_run = serial / runs
    return {
        "sweep_runs": runs,
        "sweep_workers": workers,
        "sweep_batch_size": size,
        "sweep_run_mean_s": mean_run,
        "sweep_serial_s": serial,
        "sweep_parallel_s": parallel,
        "sweep_parallel_efficiency": serial / (workers * parallel),
        "sweep_overhead_per_run_s": overhead,
        "sweep_overhead_fraction_of_run": overhead / mean_run,
        "sweep_empty_task_s": roundtrip,
        "sweep_cluster_start_s": cluster_start,
    }
