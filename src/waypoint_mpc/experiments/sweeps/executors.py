"""Where tasks run: on a Dask cluster (:class:`DaskExecutor`), or in this process
(:class:`SerialExecutor`, for one worker).

:func:`open_executor` starts a ``LocalCluster`` of worker processes (one thread each, on
localhost) or connects to a running scheduler, and closes what it opened on the way out,
whatever happened (an error, Ctrl-C, SIGTERM), so that no worker outlives it. The local
workers are forked from a fork server (multiprocessing's ``forkserver``, one per process,
:func:`start_worker_server`) that has imported the run's modules and loaded the compiled
kernels and matplotlib's fonts once (worker_server.py): a worker starts in a fraction of a
second instead of importing everything itself (about 2.5 s of CPU each, docs/sweeps.md
§5). A caller that knows it will need workers starts the server early, so its imports
overlap its own (``waypoint-mpc reproduce`` does). The workers then move to the working
directory of the process that opened the cluster, as spawned ones would start in it.

- every task is submitted with ``pure=False`` and a unique key (``LABEL-<uuid4>``): two
  tasks with equal arguments are two tasks, never one result shared;
- leaving the iteration of :meth:`DaskExecutor.submit` early cancels the tasks not done;
- the local cluster's workers ignore SIGINT (blocked while the fork server and they
  start, a mask they inherit; then ignored by worker_setup.py), so a Ctrl-C at the
  terminal, which reaches the whole process group, is handled by the parent alone, which
  then closes the cluster; one that arrives while they start stays pending and is handled
  when they exist (the fork server ignores it too, and exits with this process);
- an unreachable scheduler is refused within ``connect_timeout`` seconds, with its
  address, as is one without workers, and a listener that accepts the connection but never
  answers as a scheduler (the client's start-up runs under that deadline, in a thread).

Inside :func:`reusing_local_cluster`, a call that would start a local cluster of as many
workers as one already open gets that one instead (its workers moved to the caller's
working directory) and leaves it open: the test suite starts one real cluster for its
in-process commands instead of one per command.
"""

from __future__ import annotations

import contextlib
import importlib
import logging
import os
import signal
import socket
import threading
import uuid
from collections.abc import Callable, Iterator, Sequence
from typing import Any, Protocol

from waypoint_mpc.errors import ConfigError

Task = tuple[str, Callable[..., Any], tuple[Any, ...]]
"""``(label, function, args)``: one task."""

WORKER_PRELOAD = "waypoint_mpc.experiments.sweeps.worker_setup"
SERVER_PRELOAD = "waypoint_mpc.experiments.sweeps.worker_server"
"""What the fork server imports before it forks the first worker (the warm-up)."""
START_METHOD = "forkserver"
"""How local worker processes are started (``distributed.worker.multiprocessing-method``)."""
WORKER_START_TIMEOUT_S = 120.0
"""How long the local workers may take to start and join [s]."""
CONNECT_TIMEOUT_S = 5.0
"""How long a scheduler (and then its first worker) may take to answer [s]."""


class Executor(Protocol):
    """Runs tasks and yields ``(label, result)`` as each finishes."""

    @property
    def workers(self) -> int: ...

    @property
    def where(self) -> str: ...

    def submit(
        self, tasks: Sequence[Task], return_exceptions: bool = False
    ) -> Iterator[tuple[str, Any]]: ...


def _distributed() -> Any:
    """The ``distributed`` package, untyped (its annotations are partial)."""
    return importlib.import_module("distributed")


def default_workers() -> int:
    """One worker per core this process may run on."""
    if hasattr(os, "sched_getaffinity"):
        return max(1, len(os.sched_getaffinity(0)))
    return os.cpu_count() or 1


class SerialExecutor:
    """This process, one task after the other, in order."""

    workers = 1
    where = "this process"

    def submit(
        self, tasks: Sequence[Task], return_exceptions: bool = False
    ) -> Iterator[tuple[str, Any]]:
        for label, function, args in tasks:
            try:
                result = function(*args)
            except Exception as exc:
                if not return_exceptions:
                    raise
                result = exc
            yield label, result


class DaskExecutor:
    """A Dask ``Client``'s cluster."""

    def __init__(self, client: Any, where: str, expected: int = 0, cwd: str | None = None) -> None:
        self.client = client
        self._where = where
        self._expected = expected
        self._cwd = cwd

    @property
    def where(self) -> str:
        return self._where

    def _ready(self) -> None:
        """Wait (once) for the ``expected`` workers of a cluster still starting."""
        if self._expected:
            try:
                self.client.wait_for_workers(self._expected, timeout=WORKER_START_TIMEOUT_S)
            except TimeoutError:
                raise RuntimeError(
                    f"the {self._expected} local Dask workers did not start within "
                    f"{WORKER_START_TIMEOUT_S:g} s"
                ) from None
            self._expected = 0
            if self._cwd is not None:
                # Forked from the fork server, they started in its directory: relative
                # paths resolve as in the process that opened the cluster.
                self.client.run(os.chdir, self._cwd)

    def work_in(self, cwd: str) -> None:
        """Move the workers to the directory ``cwd``, once they have all joined (a move
        made earlier would miss those still starting, and be undone by :meth:`_ready`)."""
        self._ready()
        self.client.run(os.chdir, cwd)

    @property
    def workers(self) -> int:
        """Worker threads in the cluster (tasks it runs at once)."""
        self._ready()
        info = self.client.scheduler_info()
        return max(1, sum(int(w.get("nthreads", 1)) for w in info["workers"].values()))

    def submit(
        self, tasks: Sequence[Task], return_exceptions: bool = False
    ) -> Iterator[tuple[str, Any]]:
        """Submit every task at once; yield ``(label, result)`` in the order they finish.

        A task that raised yields its exception with ``return_exceptions`` (else raises it).
        """
        self._ready()
        as_completed = _distributed().as_completed
        futures: dict[Any, str] = {}
        for label, function, args in tasks:
            key = f"{label}-{uuid.uuid4().hex}"
            futures[self.client.submit(function, *args, key=key, pure=False)] = label
        pending = set(futures)
        try:
            for future in as_completed(futures, loop=self.client.loop):
                pending.discard(future)
                try:
                    result = future.result()
                except Exception as exc:
                    if not return_exceptions:
                        raise
                    result = exc
                future.release()
                yield futures[future], result
        finally:
            if pending:
                with contextlib.suppress(Exception):
                    self.client.cancel(list(pending), force=True)


@contextlib.contextmanager
def _sigint_blocked() -> Iterator[None]:
    """Block SIGINT (``pthread_sigmask``) while the local worker processes are started.

    Threads started meanwhile (Dask's event loop, which spawns the workers) and the
    processes they start inherit the blocked mask, so a Ctrl-C at the terminal, which
    reaches the whole process group, never kills a worker mid-import (the worker then
    ignores SIGINT itself, worker_setup). In this process a blocked signal stays pending:
    it is delivered when the block ends, never lost (an ignored one would be)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    # multiprocessing starts its resource tracker on first use with every signal blocked,
    # then unblocks them in the thread that asked (Dask's event loop, which would then
    # start the workers unblocked): it is started here, before the block, once.
    from multiprocessing import resource_tracker

    resource_tracker.ensure_running()
    previous = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, previous)


@contextlib.contextmanager
def _quiet_distributed() -> Iterator[None]:
    """Only errors from Dask's loggers while a sweep runs (not its progress chatter)."""
    logger = logging.getLogger("distributed")
    level = logger.level
    logger.setLevel(logging.ERROR)
    try:
        yield
    finally:
        logger.setLevel(level)


def _probe(address: str, timeout: float) -> None:
    """Refuse a malformed address, or a host:port nothing listens on, within ``timeout``."""
    from distributed.comm.addressing import parse_address, parse_host_port

    try:
        scheme, location = parse_address(address, strict=True)
        if scheme not in ("tcp", "tls"):
            return  # inproc://, ucx://...: let Dask try
        host, port = parse_host_port(location)
    except ValueError as exc:
        raise ConfigError("--scheduler", address, f"not a scheduler address: {exc}") from None
    outcome: dict[str, BaseException | None] = {}

    def attempt() -> None:
        try:
            socket.create_connection((host, port), timeout=timeout).close()
            outcome["error"] = None
        except OSError as exc:
            outcome["error"] = exc

    thread = threading.Thread(target=attempt, daemon=True)  # getaddrinfo has no timeout
    thread.start()
    thread.join(timeout + 0.5)
    if "error" not in outcome:
        raise ConfigError(
            "--scheduler", address, f"no answer from {host}:{port} within {timeout:g} s"
        )
    if outcome["error"] is not None:
        raise ConfigError("--scheduler", address, f"cannot reach {host}:{port}: {outcome['error']}")


def _client_within(address: str, timeout: float) -> Any:
    """A ``Client`` of the scheduler at ``address``, or a ``ConfigError`` when none is made
    within ``timeout`` (plus a second's grace): Dask's own ``timeout`` does not bound its
    whole handshake, and a listener that accepts the connection but never answers (a hung
    scheduler, another server on that port) would hold the client's start-up for minutes.
    It is made in a daemon thread, so the deadline holds whatever Dask does."""
    outcome: dict[str, Any] = {}

    def attempt() -> None:
        try:
            outcome["client"] = _distributed().Client(
                address, timeout=f"{timeout}s", set_as_default=False
            )
        except Exception as exc:
            outcome["error"] = exc

    thread = threading.Thread(target=attempt, name="dask-client-start", daemon=True)
    thread.start()
    thread.join(timeout + 1.0)
    if thread.is_alive():
        raise ConfigError(
            "--scheduler",
            address,
            f"accepts connections but no Dask scheduler answered within {timeout:g} s "
            "(a hung scheduler, or another server on that port)",
        )
    if "error" in outcome:
        exc = outcome["error"]
        raise ConfigError(
            "--scheduler", address, f"no Dask scheduler answered: {type(exc).__name__}: {exc}"
        )
    return outcome["client"]


def connect(address: str, timeout: float = CONNECT_TIMEOUT_S) -> Any:
    """A ``Client`` of the scheduler at ``address`` with at least one worker."""
    _probe(address, timeout)
    client = _client_within(address, timeout)
    try:
        client.wait_for_workers(1, timeout=timeout)
    except Exception:
        client.close()
        raise ConfigError(
            "--scheduler",
            address,
            f"the scheduler has no workers (none joined within {timeout:g} s); "
            f"start some with `dask worker {address}`",
        ) from None
    return client


def start_worker_server() -> None:
    """Start the fork server the local workers are forked from, if it is not running: it
    imports and warms up (:data:`SERVER_PRELOAD`) in the background, while this process
    goes on. Idempotent; a later :func:`open_executor` starts it if nobody did.

    Started with SIGINT blocked (a mask it and the workers it forks inherit), so that a
    Ctrl-C at the terminal never interrupts its imports (it ignores SIGINT itself once they
    are done); it exits when this process does.
    """
    import multiprocessing
    from multiprocessing import forkserver

    # "__main__" too: each worker would otherwise import this program's main module again
    # (as spawned ones do: the ``if __name__ == "__main__":`` guard is needed either way).
    multiprocessing.get_context(START_METHOD).set_forkserver_preload(["__main__", SERVER_PRELOAD])
    with _sigint_blocked():
        forkserver.ensure_running()


def _local_cluster(dd: Any, count: int) -> Any:
    """A LocalCluster whose ``count`` worker processes are being started (not yet joined).

    SIGINT is blocked only until the worker processes exist (they inherit the blocked
    mask, see :func:`_sigint_blocked`): a fraction of a second.
    """
    import multiprocessing
    import time

    import dask

    # Our preload, not Dask's: its list imports pandas and lz4 here and in the server, which
    # no run needs (``distributed.utils.get_mp_context`` leaves the preload alone once set).
    setattr(importlib.import_module("distributed.utils"), "_forkserver_preload_set", True)  # noqa: B010
    start_worker_server()
    before = {p.pid for p in multiprocessing.active_children()}
    # Read by each nanny as it starts its worker process, so held until they exist.
    with (
        dask.config.set({"distributed.worker.multiprocessing-method": START_METHOD}),
        _sigint_blocked(),
    ):
        cluster = dd.LocalCluster(
            n_workers=0,
            threads_per_worker=1,
            processes=True,
            # No dashboard page (bokeh is not needed); the scheduler's HTTP server still
            # starts: on a free port, so a busy 8787 gives no warning.
            dashboard_address="127.0.0.1:0",
            silence_logs=logging.ERROR,
            preload=[WORKER_PRELOAD],
        )
        try:
            cluster.scale(count)
            deadline = time.monotonic() + 30.0
            while time.monotonic() < deadline:
                started = {p.pid for p in multiprocessing.active_children()} - before
                if len(started) >= count:
                    break
                time.sleep(0.01)
        except BaseException:
            cluster.close()
            raise
    return cluster


STOP_TIMEOUT_S = 0.5
"""On an error or interrupt, each local worker may finish its task this long before its
process is killed [s] (Dask's own close waits 4 s)."""


def _stop_workers(cluster: Any) -> None:
    """Close the local cluster's workers now, killing those still busy after a moment."""
    for nanny in list(getattr(cluster, "workers", {}).values()):
        with contextlib.suppress(Exception):
            cluster.sync(nanny.close, timeout=STOP_TIMEOUT_S)


@contextlib.contextmanager
def _signals_held() -> Iterator[None]:
    """SIGINT and SIGTERM arriving inside the block are delivered when it ends (main thread
    only; elsewhere the block runs as it is)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    caught: list[int] = []
    previous: dict[int, Any] = {
        int(sig): signal.signal(sig, lambda signum, frame: caught.append(signum))
        for sig in (signal.SIGINT, signal.SIGTERM)
    }
    try:
        yield
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)
        for signum in caught[:1]:
            handler = previous[signum]
            if callable(handler):
                handler(signum, None)
            elif handler == signal.SIG_DFL and signum == signal.SIGINT:
                raise KeyboardInterrupt


_REUSED: list[tuple[int, Executor]] = []
"""The local clusters :func:`reusing_local_cluster` lends, innermost last."""


@contextlib.contextmanager
def reusing_local_cluster(executor: Executor, workers: int) -> Iterator[None]:
    """Within the block, :func:`open_executor` gives ``executor`` (a local cluster of
    ``workers`` processes that the caller keeps open, e.g. from ``open_executor(workers=
    workers)``) wherever it would start a local cluster of ``workers`` processes, with its
    workers moved to the caller's working directory, and closes nothing of it; other
    requests (another count, a scheduler, one worker in this process) are served as
    always."""
    _REUSED.append((workers, executor))
    try:
        yield
    finally:
        _REUSED.remove((workers, executor))


@contextlib.contextmanager
def open_executor(
    scheduler: str | None = None,
    workers: int | None = None,
    *,
    serial_if_one: bool = False,
    connect_timeout: float = CONNECT_TIMEOUT_S,
) -> Iterator[Executor]:
    """An executor for the duration of the ``with`` block. A local cluster's workers are
    still starting when it is entered (its first use waits for them).

    Args:
        scheduler: address of a running Dask scheduler (``tcp://host:port``); None: start
            a ``LocalCluster`` of ``workers`` processes.
        workers: local worker processes (default one per core); not with ``scheduler``.
        serial_if_one: with one local worker, run in this process instead of a cluster.
        connect_timeout: see :data:`CONNECT_TIMEOUT_S`.
    """
    if workers is not None and workers < 1:
        raise ConfigError("--workers", workers, "must be at least 1")
    if scheduler is not None and workers is not None:
        raise ConfigError(
            "--workers", workers, "sizes the local cluster only: --scheduler brings its own"
        )
    count = workers if workers is not None else default_workers()
    if scheduler is None and count == 1 and serial_if_one:
        yield SerialExecutor()
        return
    lent = [e for n, e in _REUSED if n == count]
    if scheduler is None and lent:
        if isinstance(lent[-1], DaskExecutor):
            # Its workers then resolve relative paths as a cluster started here would (its
            # workers work in this directory).
            lent[-1].work_in(os.getcwd())
        yield lent[-1]
        return
    dd = _distributed()
    cluster: Any = None
    client: Any = None
    with _quiet_distributed():
        try:
            if scheduler is None:
                # A Ctrl-C while the cluster or its client is being built would leave an
                # object this function never holds, so never closes (distributed's __del__
                # then blocks the interpreter's exit): it is held back until both exist.
                with _signals_held():
                    cluster = _local_cluster(dd, count)
                    client = dd.Client(cluster, set_as_default=False)
                where = f"a local Dask cluster of {count} worker process" + (
                    "es" if count > 1 else ""
                )
                # The workers start (and warm up) while the caller goes on; the first
                # use of the executor waits for them.
                executor = DaskExecutor(client, where, expected=count, cwd=os.getcwd())
            else:
                client = connect(scheduler, connect_timeout)
                executor = DaskExecutor(client, f"the Dask scheduler at {scheduler}")
            yield executor
        except BaseException:
            if cluster is not None:  # stopping early: don't wait for tasks still running
                _stop_workers(cluster)
            raise
        finally:
            if client is not None:
                with contextlib.suppress(Exception):
                    client.close()
            if cluster is not None:
                with contextlib.suppress(Exception):
                    cluster.close()
