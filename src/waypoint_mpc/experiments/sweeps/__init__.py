"""Parameter sweeps and Monte Carlo studies on Dask (docs/sweeps.md), one role per module:

    spec          the sweep spec's schema (pydantic) and loading; the shipped specs
    plan          the spec expanded into runs (ids, seeds, draws, overrides), checked first
    worlds        a random world as scenario data (also campaign's)
    rows          a run's row: identity, parameters, summary.json flattened
    tasks         what a worker does: fly a batch of runs, one row each
    executors     where tasks run: a LocalCluster, a running scheduler, or this process
    engine        runs cut into batches and flown on an executor
    store         the sweep folder: part files, resume, the merge into results.parquet
    report        REPORT.md and its figures
    progress      progress reporting (a rich bar)
    runner        run_sweep: all of the above, resumable
    worker_setup  preloaded by the local workers (they leave SIGINT to the parent)
    worker_server imported by the fork server the local workers come from (the warm-up)

``waypoint-mpc sweep`` runs :func:`runner.run_sweep` on :func:`plan.load_plan`'s plan;
``waypoint-mpc reproduce`` flies the study's spec (``specs/study.yaml``) on the same engine.
"""
