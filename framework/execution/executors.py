"""Executors: where the tasks of an analysis or of a sweep run.

An executor runs ``task(shared, item)`` for every item of an iterable and yields
``(position, value)`` pairs as the tasks finish, in whatever order that is: the caller puts them
back in order (:func:`robustrel.execution.chunks.run_chunks` folds sampled chunks in their order,
so that an estimate never depends on which worker finished first).  ``shared`` (a problem, a
sampling density) is sent to each worker once, not with every item.  Closing the iterator early
(the caller has its answer) cancels the tasks not yet started.

- :class:`SerialExecutor` (the default) runs each task in the calling thread, on the caller's
  own objects.
- :class:`ProcessExecutor` runs them in forked local worker processes, which inherit ``shared``
  (nothing is pickled but the items and the values).  A worker that dies costs only the tasks it
  held: the pool is made again and they are sent again.
- :class:`DaskExecutor` runs them on a Dask cluster, given as a ``dask.distributed.Client`` or a
  scheduler's address; ``shared`` goes to the workers once (``Client.scatter``), pickled with
  cloudpickle, so a problem written with lambdas travels too.  Dask computes again the tasks of
  a worker that dies.  Dask is an optional extra (``pip install robustrel[dask]``) and is
  imported only here, only when a Dask executor is made.

:func:`using` makes an executor the current one for a block of code (a context variable, so
threads and asynchronous code each see their own); :func:`current_executor` is what the
samplers ask for.
"""

from __future__ import annotations

import contextlib
import contextvars
import multiprocessing
import os
from abc import ABC, abstractmethod
from collections.abc import Callable, Iterable, Iterator
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from typing import Any

from robustrel.errors import AnalysisError, ModelError

__all__ = ["DaskExecutor", "Executor", "ProcessExecutor", "SerialExecutor", "current_executor",
           "make_executor", "using"]

#: Tasks kept in flight per worker: one running and one waiting, so no worker idles while the
#: next task is sent.
IN_FLIGHT_PER_WORKER = 2
#: Times the tasks of a dead local worker are sent again before the run gives up.
PROCESS_RETRIES = 3

Task = Callable[[Any, Any], Any]


class Executor(ABC):
    """Runs tasks and yields their values as they finish.

    Attributes
    ----------
    name : str
        ``"serial"``, ``"processes"`` or ``"dask"``.
    workers : int
        Tasks that can run at once.
    in_process : bool
        Whether the tasks run on the caller's own objects (so what they count is counted
        already) rather than on copies in other processes.
    """

    name: str = ""
    workers: int = 1
    in_process: bool = False

    @abstractmethod
    def map_unordered(self, task: Task, shared: Any,
                      items: Iterable[Any]) -> Iterator[tuple[int, Any]]:
        """Yield ``(position, task(shared, item))`` for every item, as each finishes.

        Parameters
        ----------
        task : callable
            A module-level function ``task(shared, item)`` (a worker imports it by name).
        shared : object
            What every task reads; sent to each worker once.
        items : iterable
            The tasks' items, drawn only as workers become free.

        Raises
        ------
        Exception
            What a task raised, as it raised it.
        """

    def describe(self) -> str:
        """``"serial"``, ``"2 local processes"``, ``"dask (4 workers at tcp://...)"``."""
        return self.name

    def close(self) -> None:
        """Release what the executor started (a cluster it made); nothing by default."""
        return


class SerialExecutor(Executor):
    """Every task in the calling thread, one after the other, on the caller's objects."""

    name = "serial"
    workers = 1
    in_process = True

    def map_unordered(self, task: Task, shared: Any,
                      items: Iterable[Any]) -> Iterator[tuple[int, Any]]:
        for i, item in enumerate(items):
            yield i, task(shared, item)


#: What the workers of a :class:`ProcessExecutor` pool inherited, by pool (set in the parent
#: just before the pool forks; read in the children).
_INHERITED: dict[int, Any] = {}


def _call_inherited(key: int, task: Task, item: Any) -> Any:
    """``task(shared, item)`` in a forked worker, ``shared`` as it was when the pool forked."""
    return task(_INHERITED[key], item)


class ProcessExecutor(Executor):
    """Tasks in ``workers`` forked local processes (POSIX; ``fork`` start method).

    Parameters
    ----------
    workers : int
        Worker processes (default: the CPUs).
    """

    name = "processes"

    def __init__(self, workers: int | None = None) -> None:
        n = (os.cpu_count() or 1) if workers is None else workers
        if isinstance(n, bool) or not isinstance(n, int) or n < 1:
            raise ModelError(f"workers must be a whole number >= 1, got {workers!r}")
        if "fork" not in multiprocessing.get_all_start_methods():
            raise ModelError("local worker processes need the 'fork' start method, which this "
                             "platform lacks; use a Dask cluster (--workers N with robustrel[dask])"
                             " or the serial executor")
        self.workers = n

    def describe(self) -> str:
        return f"{self.workers} local process{'es' if self.workers != 1 else ''}"

    def map_unordered(self, task: Task, shared: Any,
                      items: Iterable[Any]) -> Iterator[tuple[int, Any]]:
        key = id(shared) ^ os.getpid()
        _INHERITED[key] = shared
        source = enumerate(items)
        pending: dict[Future[Any], tuple[int, Any]] = {}
        retries = 0
        pool = self._pool()
        try:
            exhausted = False
            while True:
                while not exhausted and len(pending) < IN_FLIGHT_PER_WORKER * self.workers:
                    nxt = next(source, None)
                    if nxt is None:
                        exhausted = True
                    else:
                        pending[pool.submit(_call_inherited, key, task, nxt[1])] = nxt
                if not pending:
                    return
                done, _ = wait(pending, return_when=FIRST_COMPLETED)
                for fut in done:
                    i, item = pending.pop(fut)
                    try:
                        value = fut.result()
                    except BrokenProcessPool as exc:  # a worker died: its tasks go again
                        retries += 1
                        if retries > PROCESS_RETRIES:
                            raise AnalysisError(
                                f"local worker processes died {retries} times (the last: "
                                f"{exc}); run with fewer workers or serially") from exc
                        lost = [(i, item), *pending.values()]
                        pending.clear()
                        pool.shutdown(wait=False, cancel_futures=True)
                        pool = self._pool()
                        for entry in lost:
                            pending[pool.submit(_call_inherited, key, task, entry[1])] = entry
                        break
                    yield i, value
        finally:
            pool.shutdown(wait=True, cancel_futures=True)
            _INHERITED.pop(key, None)

    def _pool(self) -> ProcessPoolExecutor:
        return ProcessPoolExecutor(self.workers, mp_context=multiprocessing.get_context("fork"))


class DaskExecutor(Executor):
    """Tasks on a Dask cluster.

    Parameters
    ----------
    client : dask.distributed.Client, optional
        A client of the cluster.
    scheduler : str, optional
        Its scheduler's address (``tcp://host:8786``); a client is made and closed with the
        executor.
    workers : int, optional
        With neither: a ``LocalCluster`` of this many single-threaded worker processes on the
        loopback interface, made now and closed with the executor.
    """

    name = "dask"
    in_process = False

    def __init__(self, client: Any = None, *, scheduler: str | None = None,
                 workers: int | None = None) -> None:
        try:
            import distributed
        except ImportError as exc:
            raise ModelError("a Dask executor needs Dask's distributed scheduler: pip install "
                             "'robustrel[dask]' (or run with local processes: executor="
                             "'processes')") from exc
        self._owned: list[Any] = []
        if client is None and scheduler is not None:
            client = distributed.Client(scheduler)
            self._owned.append(client)
        elif client is None:
            n = workers or os.cpu_count() or 1
            if isinstance(n, bool) or not isinstance(n, int) or n < 1:
                raise ModelError(f"workers must be a whole number >= 1, got {workers!r}")
            # one thread per worker, and one for its kernels: the workers share the CPUs;
            # not daemonic, so a task can fork the worker that enforces a back-end's deadline
            import dask

            with dask.config.set({"distributed.worker.daemon": False}):
                cluster = self._local_cluster(distributed, n)
            client = distributed.Client(cluster)
            self._owned += [client, cluster]
        self.client = client

    @staticmethod
    def _local_cluster(distributed: Any, n: int) -> Any:
        """A LocalCluster of ``n`` single-threaded worker processes on the loopback."""
        return distributed.LocalCluster(
            n_workers=n, threads_per_worker=1, processes=True, host="127.0.0.1",
            dashboard_address=None, silence_logs=40,
            env={"ROBUSTREL_THREADS": "1", "OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1",
                 "MKL_NUM_THREADS": "1", "ROBUSTREL_PROGRESS": "0"})

    @property
    def workers(self) -> int:  # type: ignore[override]
        """Threads of the cluster's workers (at least 1)."""
        return max(1, sum(self.client.nthreads().values()))

    def describe(self) -> str:
        return f"dask ({self.workers} workers at {self.client.scheduler.address})"

    def map_unordered(self, task: Task, shared: Any,
                      items: Iterable[Any]) -> Iterator[tuple[int, Any]]:
        from distributed import as_completed

        [remote] = self.client.scatter([shared], broadcast=True, hash=False)
        source = enumerate(items)
        index: dict[Any, int] = {}
        running = as_completed()

        def send() -> bool:
            nxt = next(source, None)
            if nxt is None:
                return False
            fut = self.client.submit(task, remote, nxt[1], pure=False)
            index[fut.key] = nxt[0]
            running.add(fut)
            return True

        try:
            more = True
            while more and running.count() < IN_FLIGHT_PER_WORKER * self.workers:
                more = send()
            for fut in running:
                value = fut.result()
                i = index.pop(fut.key)
                fut.release()
                if more:
                    more = send()
                yield i, value
        finally:
            self.client.cancel(list(running.futures))
            self.client.cancel([remote])

    def close(self) -> None:
        for thing in self._owned:
            with contextlib.suppress(Exception):
                thing.close()
        self._owned.clear()


_CURRENT: contextvars.ContextVar[Executor | None] = contextvars.ContextVar(
    "robustrel_executor", default=None)


def current_executor() -> Executor:
    """The executor of the code running (:func:`using`), else a :class:`SerialExecutor`."""
    return _CURRENT.get() or SerialExecutor()


@contextlib.contextmanager
def using(executor: Executor | None) -> Iterator[Executor]:
    """Make ``executor`` the current one in the block (``None``: keep the current one).

    Parameters
    ----------
    executor : Executor or None
    """
    if executor is None:
        yield current_executor()
        return
    if not isinstance(executor, Executor):
        raise ModelError(f"executor must be an Executor (robustrel.execution.executors), got "
                         f"{type(executor).__name__}; make one with make_executor(...)")
    token = _CURRENT.set(executor)
    try:
        yield executor
    finally:
        _CURRENT.reset(token)


def make_executor(kind: str | None = None, *, workers: int | None = None,
                  scheduler: str | None = None, client: Any = None) -> Executor:
    """The executor a user asked for.

    Parameters
    ----------
    kind : {"serial", "processes", "dask"}, optional
        By default: ``"dask"`` when a client, a scheduler or ``workers`` is given, else
        ``"serial"``.
    workers : int, optional
        Local worker processes (``"processes"``) or local Dask workers (``"dask"``).
    scheduler : str, optional
        Address of a running Dask scheduler.
    client : dask.distributed.Client, optional
        A client of a running Dask cluster.

    Raises
    ------
    ModelError
        For an unknown kind, or Dask asked for without the ``dask`` extra.
    """
    if kind is None:
        kind = "dask" if (client is not None or scheduler or workers) else "serial"
    if kind == "serial":
        if client is not None or scheduler or (workers or 1) > 1:
            raise ModelError("the serial executor takes no workers, scheduler or client; "
                             "choose 'processes' or 'dask'")
        return SerialExecutor()
    if kind == "processes":
        if client is not None or scheduler:
            raise ModelError("a scheduler or client is a Dask cluster's: choose 'dask'")
        return ProcessExecutor(workers)
    if kind == "dask":
        return DaskExecutor(client, scheduler=scheduler, workers=workers)
    raise ModelError(f"unknown executor {kind!r}: choose 'serial', 'processes' or 'dask'")
