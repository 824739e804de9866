"""Where a sweep's tasks run: Dask's process scheduler on a local pool, or a Dask cluster.

Both engines take a list of :data:`Task` (a function, its arguments and keyword
arguments) and call ``done(index, result)`` on the client as each task finishes, in the
order they finish:

- :class:`LocalEngine`, the default: Dask's multiprocessing scheduler
  (``dask.multiprocessing.get``) on a ``ProcessPoolExecutor`` of ``workers`` processes, one
  task at a time each. The workers are forked from a fork server that imported the sweep's
  worker side once (numpy, fmpy, the runner: :data:`WORKER_MODULES`), so a worker starts
  with nothing left to import; they are started when the engine opens, and come up while
  the client prepares the runs. No scheduler, no network: a full ``distributed``
  ``LocalCluster`` (a scheduler in the client, two more processes importing ``distributed``)
  cost about 2 s of CPU more for the same runs.
- :class:`DistributedEngine`: a ``distributed.Client`` (``--scheduler ADDRESS``, or one a
  caller made): the shared values are scattered once to every worker, so a remote cluster
  needs no shared file system.

A worker never forks the client (whose threads may hold a lock), see
:func:`smartbrake.scenarios.sweep.local_cluster`.
"""

from __future__ import annotations

import multiprocessing
import os
import tempfile
import threading
from collections.abc import Callable, Iterator, Mapping, Sequence
from concurrent.futures import Future, ProcessPoolExecutor
from contextlib import contextmanager
from functools import partial
from pathlib import Path
from typing import Any

from smartbrake.errors import InputError
from smartbrake.tempdirs import TempFolder

__all__ = ["Task", "LocalEngine", "DistributedEngine", "Engine", "local_pool", "local_engine", "open_engine",
           "WORKER_MODULES"]

#: One task: ``(function, args, kwargs)``; the function must be importable on the workers.
Task = tuple[Callable[..., Any], tuple[Any, ...], Mapping[str, Any]]
#: What the local workers' fork server imports before it forks them (the figures are drawn on the workers).
WORKER_MODULES = ("smartbrake.scenarios.sweep", "matplotlib.figure", "matplotlib.backends.backend_agg")
_KEY = "smartbrake-sweep-task"


def _pid() -> int:
    """A worker's process id (run once per worker as it starts: unpickling this imports the sweep)."""
    return os.getpid()


def _use_folder(folder: str) -> None:
    """A worker's start: its temporary files go into ``folder``."""
    os.environ["TMPDIR"] = tempfile.tempdir = folder


def local_pool(workers: int | None = None, folder: Path | None = None) -> ProcessPoolExecutor:
    """A pool of ``workers`` processes (default: the CPU count) forked from a pre-loaded fork
    server where the platform has one (spawned elsewhere). Its processes start as tasks come.

    With ``folder``, the workers' temporary folder (``TMPDIR``) is inside it: a worker ends
    without running exit handlers, so the caller removes it after the pool has closed."""
    n = workers or os.cpu_count() or 1
    where: dict[str, Any] = {"initializer": _use_folder, "initargs": (str(folder),)} if folder else {}
    if "forkserver" not in multiprocessing.get_all_start_methods():  # Windows
        return ProcessPoolExecutor(n, mp_context=multiprocessing.get_context("spawn"), **where)
    context = multiprocessing.get_context("forkserver")
    context.set_forkserver_preload(list(WORKER_MODULES))
    return ProcessPoolExecutor(n, mp_context=context, **where)


class LocalEngine:
    """Dask's multiprocessing scheduler on a process pool (see the module's text)."""

    def __init__(self, pool: ProcessPoolExecutor, workers: int) -> None:
        self.pool = pool
        self.workers = workers
        self._warming: list[Future[int]] = []
        # a submit that starts a worker waits for the fork server to fork it, and a fork server
        # that is new imports the worker side first: ask from a thread, the caller goes on
        self._starting = threading.Thread(target=self._start, name="smartbrake-sweep-workers", daemon=True)
        self._starting.start()

    def _start(self) -> None:
        try:
            self._warming = [self.pool.submit(_pid) for _ in range(self.workers)]
        except RuntimeError:  # the pool was shut down first (Ctrl-C before the runs)
            pass

    def ready(self) -> None:
        """Wait until every worker process has started (asked for when the engine was made)."""
        self._starting.join()
        for future in self._warming:
            future.result()

    def share(self, value: Any) -> Any:
        """A value every task takes (the FMUs): here it travels with each task."""
        return value

    def run(self, tasks: Sequence[Task], done: Callable[[int, Any], None]) -> None:
        from dask.callbacks import Callback
        from dask.multiprocessing import get

        graph = {(_KEY, i): (partial(function, *args, **kwargs),) for i, (function, args, kwargs) in enumerate(tasks)}

        def finished(key: Any, result: Any, *_: Any) -> None:
            done(key[1], result)

        # one task per message (Dask's default batches 6); the tasks are the sweep's chunks
        with Callback(posttask=finished):
            get(graph, list(graph), pool=self.pool, chunksize=1, optimize_graph=False)


class DistributedEngine:
    """Tasks on a ``distributed`` cluster through ``client``."""

    def __init__(self, client: Any) -> None:
        self.client = client
        self.workers = len(client.scheduler_info()["workers"])

    def ready(self) -> None:
        self.client.run(_pid)  # imports and tables, once per worker

    def share(self, value: Any) -> Any:
        return self.client.scatter(value, broadcast=True)

    def run(self, tasks: Sequence[Task], done: Callable[[int, Any], None]) -> None:
        from distributed import as_completed

        futures = {self.client.submit(function, *args, pure=False, **kwargs): i
                   for i, (function, args, kwargs) in enumerate(tasks)}
        try:
            for future in as_completed(futures):
                done(futures[future], future.result())
        finally:
            self.client.cancel([f for f in futures if not f.done()])


Engine = LocalEngine | DistributedEngine


@contextmanager
def local_engine(workers: int | None = None) -> Iterator[LocalEngine]:
    """A :class:`LocalEngine` on a pool of its own (its workers asked for at once), closed at the
    end with its queued tasks cancelled; the workers' temporary files go with it."""
    n = workers or os.cpu_count() or 1
    with TempFolder("pool") as folder:  # the workers' files: removed when the pool has closed
        pool = local_pool(n, folder)
        try:
            yield LocalEngine(pool, n)
        finally:
            pool.shutdown(wait=True, cancel_futures=True)


@contextmanager
def open_engine(*, engine: Engine | None = None, client: Any = None, scheduler: str | None = None,
                workers: int | None = None, status: Callable[[str], None] = lambda _: None) -> Iterator[Engine]:
    """The engine of a sweep: ``engine`` as it is, else ``client`` (a ``distributed.Client``),
    else a client of ``scheduler``, else a :func:`local_engine` of ``workers`` processes."""
    if engine is not None:
        yield engine
    elif client is not None:
        yield DistributedEngine(client)
    elif scheduler is not None:
        from distributed import Client

        status(f"connecting to {scheduler}")
        try:
            own = Client(scheduler)
        except (OSError, ValueError) as exc:  # no scheduler there (after Dask's connect timeout), a bad address
            raise InputError(f"--scheduler {scheduler}: no Dask scheduler to connect to ({exc})") from None
        with own:
            yield DistributedEngine(own)
    else:
        status(f"starting {workers or os.cpu_count() or 1} local workers")
        with local_engine(workers) as own_engine:
            yield own_engine
