"""A pool of worker processes for campaigns of many runs (the study, random missions).

With fork (where there is one) a worker starts in milliseconds with the modules already
imported; the pool forks all its workers at the first submit, so a caller makes that submit
before starting any progress-bar thread (fork copies no threads).
"""

from __future__ import annotations

import multiprocessing
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import Future, ProcessPoolExecutor, as_completed
from typing import Any


class WorkerPool:
    """Worker processes for a whole campaign (its runs, then its figures), or this
    process alone for ``count == 1``."""

    def __init__(self, count: int) -> None:
        self.count = count
        self._pool: ProcessPoolExecutor | None = None
        if count > 1:
            method = "fork" if "fork" in multiprocessing.get_all_start_methods() else "spawn"
            self._pool = ProcessPoolExecutor(count, mp_context=multiprocessing.get_context(method))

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
        if self._pool is not None:
            self._pool.shutdown(wait=True, cancel_futures=True)
