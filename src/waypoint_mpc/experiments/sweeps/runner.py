"""``run_sweep``: a checked plan flown on Dask into a sweep folder (store.py), resumable.

Order of events:

1. The folder is checked (store.check_sweep_dir): nothing is flown into a folder that
   holds anything else.
2. With ``resume``, the runs whose latest stored row (in ``results.parquet`` or a part
   file) has the same run id and fingerprint and no error are finished: they are not flown
   again. Runs that raised are flown again.
3. The executor starts (a LocalCluster, or a connection to ``scheduler``): an unreachable
   scheduler is refused here, before anything is written.
4. The remaining runs are flown in batches; each finished batch is written at once as a
   part file (so an interruption loses at most the batches in flight).
5. The parts (and the earlier results) are merged into ``results.parquet`` in spec order,
   ``REPORT.md``, its figures and ``spec.yaml`` are written, ``parts/`` is removed.

If anything fails or is interrupted before step 5, the executor is closed (no worker is
left), the part files written so far stay for ``--resume``, and a folder this call created
that holds no part file is removed again (with the parents it created), so a sweep that
finished no batch leaves nothing behind.
"""

from __future__ import annotations

import contextlib
import shutil
import time
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

from waypoint_mpc.experiments.sweeps.engine import fly_runs
from waypoint_mpc.experiments.sweeps.executors import Executor, SerialExecutor, open_executor
from waypoint_mpc.experiments.sweeps.plan import SweepPlan
from waypoint_mpc.experiments.sweeps.progress import SweepProgress
from waypoint_mpc.experiments.sweeps.report import ReportInfo, write_report
from waypoint_mpc.experiments.sweeps.store import (
    RESULTS,
    PartWriter,
    check_sweep_dir,
    finish,
    finished_runs,
    merge,
    remove_scratch,
    stored_tables,
    write_parquet,
    write_text,
)
from waypoint_mpc.reports.run_folder import (
    LOCK_FILE,
    folder_lock,
    missing_parents,
    package_version,
    remove_empty_folders,
)


@dataclass(frozen=True, slots=True)
class SweepSummary:
    """A finished sweep.

    Attributes:
        out_dir: its folder.
        runs: runs in the spec (rows of ``results.parquet``).
        flown: runs flown by this call; ``reused``: taken from earlier results.
        dropped: earlier runs not in the spec, left out.
        passed: runs whose verdict is ``complete``; ``errors``: runs that raised.
        failed: runs flown whose mission failed (collided, waypoints missed, ...).
        wall_time_s: wall time [s], the report included.
        where: where the runs were flown.
    """

    out_dir: Path
    runs: int
    flown: int
    reused: int
    dropped: int
    passed: int
    failed: int
    errors: int
    wall_time_s: float
    where: str


@contextlib.contextmanager
def _given(executor: Executor) -> Iterator[Executor]:
    yield executor


def run_sweep(
    plan: SweepPlan,
    out_dir: Path,
    *,
    scheduler: str | None = None,
    workers: int | None = None,
    executor: Executor | None = None,
    resume: bool = False,
    keep_runs: bool = False,
    batch: int | None = None,
    progress: SweepProgress | None = None,
) -> SweepSummary:
    """Fly ``plan``'s runs and write the sweep folder ``out_dir`` (module docstring).

    Args:
        scheduler: a Dask scheduler's address; None: a local cluster of ``workers``
            processes (default one per core).
        executor: an executor already open (then ``scheduler`` and ``workers`` are unused).
        resume: continue the sweep in ``out_dir``: its finished runs are not flown again.
        keep_runs: write each flown run's results folder to ``out_dir/runs/RUN/`` (the
            workers write it: with a remote cluster, ``out_dir`` must be on a file system
            they share).
        batch: runs per task (default: engine.batch_size).
        progress: receives progress (e.g. progress.RichSweepProgress).
    """
    started = time.perf_counter()
    out_dir = Path(out_dir)
    check_sweep_dir(out_dir, resume)
    existed = out_dir.exists()
    parents = missing_parents(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    try:
        # Held for the whole sweep: a second sweep (or --resume) on this folder is refused.
        with folder_lock(out_dir):
            return _sweep(plan, out_dir, started, existed, resume, scheduler, workers,
                          executor, keep_runs, batch, progress)  # fmt: skip
    except BaseException:
        # A new folder that received nothing goes again (with the parents made for it).
        if not existed and (not out_dir.exists() or not any(out_dir.iterdir())):
            shutil.rmtree(out_dir, ignore_errors=True)
            remove_empty_folders(parents)
        raise


def _lock_file_of(path: Path) -> bool:
    return path.name == LOCK_FILE


def _sweep(
    plan: SweepPlan,
    out_dir: Path,
    started: float,
    existed: bool,
    resume: bool,
    scheduler: str | None,
    workers: int | None,
    executor: Executor | None,
    keep_runs: bool,
    batch: int | None,
    progress: SweepProgress | None,
) -> SweepSummary:
    """:func:`run_sweep` once the folder is held."""
    if resume and existed:
        remove_scratch(out_dir)
    done = finished_runs(out_dir) if resume and existed else {}
    todo = [r for r in plan.runs if done.get(r.run) != r.fingerprint]
    wrote = False
    try:
        if executor is not None:
            opened = _given(executor)
        elif todo:
            opened = open_executor(scheduler, workers)
        else:  # every run is done: no cluster to start
            opened = _given(SerialExecutor())
        with opened as ex:
            where = ex.where if todo else "no cluster (nothing left to fly)"
            if progress is not None:
                progress.start(len(plan.runs), len(plan.runs) - len(todo), where)
            if todo:
                out_dir.mkdir(parents=True, exist_ok=True)
                runs_dir = out_dir / "runs" if keep_runs else None
                if runs_dir is not None:
                    runs_dir.mkdir(exist_ok=True)
                writer = PartWriter(out_dir)
                for results in fly_runs(ex, todo, plan.starts, size=batch, runs_dir=runs_dir):
                    writer.write([r.row for r in results], min(r.index for r in results))
                    wrote = True
                    if progress is not None:
                        errors = sum(1 for r in results if r.row.get("error") is not None)
                        progress.advance(len(results), errors)
        out_dir.mkdir(parents=True, exist_ok=True)
        table, dropped = merge(plan, stored_tables(out_dir))
        write_parquet(table, out_dir / RESULTS)
        rows = table.to_pylist()
        info = ReportInfo(
            flown=len(todo),
            reused=len(plan.runs) - len(todo),
            dropped=dropped,
            wall_time_s=time.perf_counter() - started,
            where=where,
            version=package_version(),
            kept_runs=keep_runs,
        )
        write_report(out_dir, plan, rows, info)
        write_text(out_dir / "spec.yaml", plan.resolved_yaml())
        finish(out_dir)
    except BaseException:
        if not existed and not wrote:  # (the lock is still held: run_sweep tidies up)
            for entry in out_dir.iterdir():
                if _lock_file_of(entry):
                    continue
                if entry.is_dir() and not entry.is_symlink():
                    shutil.rmtree(entry, ignore_errors=True)
                else:
                    entry.unlink(missing_ok=True)
        raise
    return SweepSummary(
        out_dir=out_dir,
        runs=len(rows),
        flown=len(todo),
        reused=len(plan.runs) - len(todo),
        dropped=dropped,
        passed=sum(1 for r in rows if r.get("passed") is True),
        failed=sum(1 for r in rows if r.get("passed") is not True and r.get("error") is None),
        errors=sum(1 for r in rows if r.get("error") is not None),
        wall_time_s=time.perf_counter() - started,
        where=where,
    )
