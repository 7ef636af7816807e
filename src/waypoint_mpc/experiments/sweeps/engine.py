"""Planned runs cut into batches and flown on an executor, batch by batch as they finish.

A task carries a batch of runs, so that scheduling costs (a Dask task costs about a
millisecond: serialising it, scheduling it, sending the result back) are paid per batch.
Batches are contiguous in plan order; their size (:func:`batch_size`) aims at 16 batches
per worker, so the last ones finish close together and progress moves smoothly, and is at
most :data:`MAX_BATCH`, which keeps a batch of quick point-mass runs well under a few
seconds. A batch whose task failed as a whole (its worker died, its result could not be
sent) becomes one error row per run.
"""

from __future__ import annotations

import math
from collections.abc import Iterator, Mapping, Sequence
from pathlib import Path

from waypoint_mpc.experiments.sweeps.executors import Executor, Task
from waypoint_mpc.experiments.sweeps.plan import PlannedRun, Start
from waypoint_mpc.experiments.sweeps.rows import error_row, identity
from waypoint_mpc.experiments.sweeps.tasks import Batch, Collect, RunResult, run_batch

BATCHES_PER_WORKER = 16
MAX_BATCH = 50


def batch_size(runs: int, workers: int) -> int:
    """Runs per task: ``ceil(runs / (16 workers))``, between 1 and :data:`MAX_BATCH`."""
    return max(1, min(MAX_BATCH, math.ceil(runs / (BATCHES_PER_WORKER * max(1, workers)))))


def make_batches(
    runs: Sequence[PlannedRun],
    starts: Mapping[str, Start],
    size: int,
    *,
    runs_dir: Path | None = None,
    html: bool = False,
    collect: Collect | None = None,
    catch: bool = True,
) -> list[Batch]:
    """``runs`` in batches of ``size`` (each with the starts of its own parts only)."""
    out = []
    for first in range(0, len(runs), size):
        chunk = tuple(runs[first : first + size])
        out.append(
            Batch(
                label=f"batch-{chunk[0].index}",
                runs=chunk,
                starts={p: starts[p] for p in dict.fromkeys(r.part for r in chunk)},
                runs_dir=None if runs_dir is None else str(runs_dir),
                html=html,
                collect=collect,
                catch=catch,
            )
        )
    return out


def _failed_batch(batch: Batch, exc: BaseException) -> list[RunResult]:
    reason = RuntimeError(f"the batch's task failed on its worker: {type(exc).__name__}: {exc}")
    return [
        RunResult(
            r.index,
            error_row(identity(r.run, r.part, r.repeat, r.seed, r.fingerprint, r.params), reason),
        )
        for r in batch.runs
    ]


def fly_runs(
    executor: Executor,
    runs: Sequence[PlannedRun],
    starts: Mapping[str, Start],
    *,
    size: int | None = None,
    runs_dir: Path | None = None,
    html: bool = False,
    collect: Collect | None = None,
    catch: bool = True,
) -> Iterator[list[RunResult]]:
    """Fly ``runs`` on ``executor``; yield each batch's results as the batch finishes.

    Args:
        size: runs per batch; default :func:`batch_size` for the executor's workers.
        runs_dir, html, collect, catch: see :class:`~.tasks.Batch`. With ``catch`` false a
            run that raises stops everything (the exception propagates).
    """
    if not runs:
        return
    size = size if size is not None else batch_size(len(runs), executor.workers)
    batches = make_batches(
        runs, starts, size, runs_dir=runs_dir, html=html, collect=collect, catch=catch
    )
    by_label = {b.label: b for b in batches}
    tasks: list[Task] = [(b.label, run_batch, (b,)) for b in batches]
    for label, result in executor.submit(tasks, return_exceptions=catch):
        if isinstance(result, BaseException):
            yield _failed_batch(by_label[label], result)
        else:
            yield result
