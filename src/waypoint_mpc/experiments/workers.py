"""A pool of worker processes for campaigns of many runs (the study, random missions).

With fork (where there is one) a worker starts in milliseconds with the modules already
imported; the pool forks all its workers at the first submit, so a caller makes that submit
before starting any progress-bar thread (fork copies no threads).

Interrupts belong to the parent: a worker ignores SIGINT (Ctrl-C reaches the whole process
group, and a worker's traceback would only add noise) and dies quietly on SIGTERM. When
the parent is interrupted, or anything else goes wrong, :meth:`WorkerPool.terminate`
cancels what is queued and ends every worker, so that none stays behind.
"""

from __future__ import annotations

import contextlib
import multiprocessing
import signal
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import Future, ProcessPoolExecutor, as_completed
from typing import Any

TERMINATE_GRACE_S = 2.0
"""How long :meth:`WorkerPool.terminate` waits for a worker to end on SIGTERM before it
kills it."""


def _worker_signals() -> None:
    """In each worker: SIGINT ignored (the parent decides), SIGTERM back to its default
    (the parent's handler, inherited through fork, would raise in the worker)."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)


class WorkerPool:
    """Worker processes for a whole campaign (its runs, then its figures), or this
    process alone for ``count == 1``."""

    def __init__(self, count: int) -> None:
        self.count = count
        self._pool: ProcessPoolExecutor | None = None
        if count > 1:
            method = "fork" if "fork" in multiprocessing.get_all_start_methods() else "spawn"
            self._pool = ProcessPoolExecutor(
                count,
                mp_context=multiprocessing.get_context(method),
                initializer=_worker_signals,
            )

    def submit(
        self, tasks: Sequence[tuple[str, Callable[..., Any], tuple[Any, ...]]]
    ) -> Iterator[tuple[str, Any]]:
        """Start ``(label, function, args)`` tasks now; the iterator yields ``(label,
        result)`` as each finishes (in this process, serially, for one worker)."""
        if self._pool is None:
            return ((label, function(*args)) for label, function, args in tasks)
        futures: dict[Future[Any], str] = {
            self._pool.submit(function, *args): label for label, function, args in tasks
        }
        return ((futures[f], f.result()) for f in as_completed(futures))

    def close(self) -> None:
        """Wait for the tasks running now (queued ones are cancelled), then end."""
        if self._pool is not None:
            self._pool.shutdown(wait=True, cancel_futures=True)

    def terminate(self) -> None:
        """End now: cancel the queued tasks and terminate (then kill) every worker."""
        if self._pool is None:
            return
        processes = list((getattr(self._pool, "_processes", None) or {}).values())
        self._pool.shutdown(wait=False, cancel_futures=True)
        for process in processes:
            with contextlib.suppress(Exception):
                process.terminate()
        for process in processes:
            with contextlib.suppress(Exception):
                process.join(TERMINATE_GRACE_S)
                if process.is_alive():
                    process.kill()
                    process.join(TERMINATE_GRACE_S)
        self._pool = None
