"""Executors for batches of objective evaluations: serial, process pool, dask.distributed.

:func:`make_executor` returns a context manager with

* ``map(fn, xs) -> list``: ``[fn(x) for x in xs]`` in order, possibly in parallel;
* ``map_as_completed(fn, xs)``: iterator of ``(index, fn(xs[index]))`` as results arrive (used
  to checkpoint each evaluation as soon as it is done);
* ``workers``: the number of parallel workers; ``kind``: ``"serial"``, ``"process"`` or
  ``"dask"``.

Worker processes are started once per executor and reused for every batch, so an objective that
caches expensive state per process (a built Drake diagram) pays for it once per worker.

Process pools use the ``forkserver`` start method by default (``spawn`` is also supported;
``fork`` is refused): Drake and ``fork`` do not mix well once Drake has started its own threads
or built systems in the parent. ``forkserver`` forks workers from a small clean server process and
can preload modules into it (``preload=("pydrake.all",)``). Measured here (2 workers, worker
imports ``pydrake.all``): first batch 1.3 s with spawn, 1.3 s forkserver, 1.2 s forkserver with
preload; shutdown 0.2 s spawn, 0.01 s forkserver; later batches cost about 0.2 ms per task.
``fn`` and the items must be picklable; lambdas and local
functions are not (dask also accepts them, through cloudpickle).

Lost workers. A worker process that dies mid-task (killed, out of memory) does not lose the
batch: the process pool is started again and the tasks without a result are submitted again,
up to :data:`MAX_RESTARTS` times per batch; Dask's scheduler does the same on a cluster (its
``allowed-failures``). Beyond that :class:`WorkerLostError` stops the job with one message; the
results yielded before it are kept by the caller's checkpoint, so a rerun resumes.
"""

from __future__ import annotations

import concurrent.futures
import multiprocessing
import os
import socket
import time
from collections.abc import Callable, Iterable, Iterator, Sequence
from dataclasses import dataclass
from typing import Any

__all__ = [
    "MAX_RESTARTS",
    "WorkerLostError",
    "Executor",
    "SerialExecutor",
    "ProcessExecutor",
    "DaskExecutor",
    "TimedResult",
    "make_executor",
    "timed_call",
    "worker_id",
]


MAX_RESTARTS = 3  # restarts of a broken process pool per batch before WorkerLostError


class WorkerLostError(RuntimeError):
    """Worker processes kept dying (killed, out of memory): the job stops; rerun to resume."""


def _lost_message(tasks: int, times: int) -> str:
    return (
        f"a worker process died {times} time(s) (killed, or out of memory) with {tasks} task(s) "
        "unfinished; the finished ones are kept in the job's checkpoint: run the same command "
        "again to resume"
    )


def worker_id() -> str:
    """``hostname:pid`` of the calling process."""
    return f"{socket.gethostname()}:{os.getpid()}"


@dataclass(frozen=True)
class TimedResult:
    """Result of :func:`timed_call`: the value, its wall time [s] and the worker that ran it."""

    value: Any
    wall_time_s: float
    worker: str


def timed_call(fn: Callable[[Any], Any], x: Any) -> TimedResult:
    """``fn(x)`` with its wall time and worker id (module-level so that it pickles)."""
    t0 = time.perf_counter()
    value = fn(x)
    return TimedResult(value=value, wall_time_s=time.perf_counter() - t0, worker=worker_id())


class Executor:
    """Base class: context manager with ``map`` and ``map_as_completed``."""

    kind: str = "base"
    workers: int = 1

    def map_as_completed(
        self, fn: Callable[[Any], Any], xs: Iterable[Any]
    ) -> Iterator[tuple[int, Any]]:
        raise NotImplementedError

    def map(self, fn: Callable[[Any], Any], xs: Iterable[Any]) -> list[Any]:
        """``[fn(x) for x in xs]``, in the order of ``xs``."""
        xs = list(xs)
        out: list[Any] = [None] * len(xs)
        for i, value in self.map_as_completed(fn, xs):
            out[i] = value
        return out

    def map_chained(
        self, first: Callable[[Any], Any], then: Callable[[Any, Any], Any], xs: Iterable[Any]
    ) -> list[Any]:
        """``[then(x, first(x)) for x in xs]``, in the order of ``xs``. Here each pair is one
        task; :class:`ProcessExecutor` and :class:`DaskExecutor` start each ``then`` as soon as
        its ``first`` is done, so that n two-stage tasks on w workers do not run in rounds of w
        (3 speed-matched windows on 2 workers: 3/4 busy as one task each, session 16)."""
        return self.map(_chained, [(first, then, x) for x in xs])

    def close(self) -> None:
        """Release workers (idempotent)."""

    def __enter__(self):
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def __repr__(self) -> str:
        return f"{type(self).__name__}(workers={self.workers})"


def _chained(job):
    first, then, x = job
    return then(x, first(x))


class SerialExecutor(Executor):
    """In-process, one evaluation after another."""

    kind = "serial"
    workers = 1

    def map_as_completed(self, fn, xs):
        for i, x in enumerate(xs):
            yield i, fn(x)


class ProcessExecutor(Executor):
    """``concurrent.futures.ProcessPoolExecutor`` with the ``forkserver`` or ``spawn`` method.

    Parameters
    ----------
    workers : int
        Number of worker processes.
    start_method : {"forkserver", "spawn"}
        Multiprocessing start method.
    preload : sequence of str
        Modules the forkserver imports before forking workers (``forkserver`` only).
    initializer, initargs
        Run once in each worker at start-up.
    """

    kind = "process"

    def __init__(
        self,
        workers: int,
        start_method: str = "forkserver",
        preload: Sequence[str] = (),
        initializer: Callable[..., Any] | None = None,
        initargs: tuple = (),
    ):
        if workers < 1:
            raise ValueError(f"workers must be >= 1, got {workers}")
        if start_method not in ("forkserver", "spawn"):
            raise ValueError(
                f"start_method {start_method!r}: use 'forkserver' or 'spawn' (fork is unsafe "
                "with Drake)"
            )
        self.workers = int(workers)
        self.start_method = start_method
        self.max_restarts = MAX_RESTARTS
        self.restarts = 0  # pool restarts after a lost worker, over the executor's life
        context = multiprocessing.get_context(start_method)
        if preload and start_method == "forkserver":
            context.set_forkserver_preload(list(preload))
        self._pool_kwargs = dict(
            max_workers=self.workers,
            mp_context=context,
            initializer=initializer,
            initargs=initargs,
        )
        self._pool: concurrent.futures.ProcessPoolExecutor | None = (
            concurrent.futures.ProcessPoolExecutor(**self._pool_kwargs)
        )

    def _restart(self) -> None:
        """A new pool in place of a broken one (a worker died)."""
        if self._pool is not None:
            self._pool.shutdown(wait=True, cancel_futures=True)
        self._pool = concurrent.futures.ProcessPoolExecutor(**self._pool_kwargs)
        self.restarts += 1

    def map_as_completed(self, fn, xs):
        """``(index, fn(xs[index]))`` as results arrive; tasks lost with a dead worker are
        submitted again to a new pool (at most ``max_restarts`` times, then
        :class:`WorkerLostError`). Every index is yielded exactly once."""
        if self._pool is None:
            raise RuntimeError("executor is closed")
        xs = list(xs)
        pending = set(range(len(xs)))
        lost = 0
        while pending:
            try:
                futures = {self._pool.submit(fn, xs[i]): i for i in sorted(pending)}
            except concurrent.futures.BrokenExecutor:
                futures = {}
            try:
                for future in concurrent.futures.as_completed(futures):
                    try:
                        value = future.result()
                    except concurrent.futures.BrokenExecutor:
                        continue  # its worker died: submitted again below
                    pending.discard(futures[future])
                    yield futures[future], value
            finally:
                for future in futures:
                    future.cancel()
            if pending:
                lost += 1
                if lost > self.max_restarts:
                    raise WorkerLostError(_lost_message(len(pending), lost))
                self._restart()

    def map_chained(self, first, then, xs):
        """See :meth:`Executor.map_chained`; a stage lost with a dead worker is submitted again
        to a new pool (at most ``max_restarts`` times, then :class:`WorkerLostError`)."""
        if self._pool is None:
            raise RuntimeError("executor is closed")
        xs = list(xs)
        firsts, out, done, lost = {}, [None] * len(xs), set(), 0
        while len(done) < len(xs):
            futures = {}
            try:
                for i in sorted(set(range(len(xs))) - done):
                    futures[self._submit_stage(first, then, xs[i], i, firsts)] = i
                while futures:
                    finished, _ = concurrent.futures.wait(
                        futures, return_when=concurrent.futures.FIRST_COMPLETED
                    )
                    for future in finished:
                        i, value = futures.pop(future), future.result()
                        if i in firsts:
                            out[i] = value
                            done.add(i)
                        else:
                            firsts[i] = value
                            futures[self._submit_stage(first, then, xs[i], i, firsts)] = i
            except concurrent.futures.BrokenExecutor:
                lost += 1
                if lost > self.max_restarts:
                    raise WorkerLostError(_lost_message(len(xs) - len(done), lost)) from None
                self._restart()
            finally:
                for future in futures:
                    future.cancel()
        return out

    def _submit_stage(self, first, then, x, i: int, firsts: dict):
        """``then(x, firsts[i])`` when task ``i``'s first stage is done, else ``first(x)``."""
        if i in firsts:
            return self._pool.submit(then, x, firsts[i])
        return self._pool.submit(first, x)

    def close(self) -> None:
        if self._pool is not None:
            self._pool.shutdown(wait=True, cancel_futures=True)
            self._pool = None

    def __repr__(self) -> str:
        return f"ProcessExecutor(workers={self.workers}, start_method={self.start_method!r})"


def _allowed_failures() -> int:
    import dask

    return int(dask.config.get("distributed.scheduler.allowed-failures", 3))


class DaskExecutor(Executor):
    """``dask.distributed.Client`` on a scheduler address or on an owned ``LocalCluster``.

    Parameters
    ----------
    scheduler : str or None
        Address of a running scheduler (``tcp://host:8786``); ``None`` starts a
        ``LocalCluster(n_workers=workers, threads_per_worker=1, processes=True)`` owned (and
        closed) by this executor.
    workers : int
        Local cluster size (ignored with a scheduler address, where ``workers`` reports the
        number of workers connected at start).
    connect_timeout_s : float
        How long to try to reach a scheduler address before ``ConnectionError``.
    """

    kind = "dask"

    def __init__(
        self,
        scheduler: str | None = None,
        workers: int = 1,
        connect_timeout_s: float = 20.0,
        **cluster_kwargs: Any,
    ):
        import logging

        from distributed import Client, LocalCluster

        self._cluster = None
        if scheduler is None:
            kwargs = dict(
                n_workers=int(workers),
                threads_per_worker=1,
                processes=True,
                dashboard_address=None,
                silence_logs=logging.WARNING,
            )
            kwargs.update(cluster_kwargs)
            self._cluster = LocalCluster(**kwargs)
            self._client = Client(self._cluster)
            self.workers = int(workers)
        else:
            try:
                self._client = Client(scheduler, timeout=connect_timeout_s)
            except (OSError, TimeoutError) as err:
                message = f"Dask scheduler {scheduler}: cannot connect ({err})"
                raise ConnectionError(message) from None
            self.workers = max(1, len(self._client.scheduler_info().get("workers", {})))
        self.address = self._client.scheduler.address

    @property
    def client(self):
        return self._client

    def map_as_completed(self, fn, xs):
        """``(index, fn(xs[index]))`` as results arrive. A task whose worker dies is run again
        by the scheduler on another worker (the nanny of a ``LocalCluster`` starts a new one);
        after the scheduler's ``allowed-failures`` it is :class:`WorkerLostError`."""
        from distributed import KilledWorker, as_completed

        if self._client is None:
            raise RuntimeError("executor is closed")
        xs = list(xs)
        if not xs:
            return
        futures = self._client.map(fn, xs, pure=False)
        index = {future.key: i for i, future in enumerate(futures)}
        try:
            for future, value in as_completed(futures, with_results=True):
                yield index[future.key], value
        except KilledWorker as err:  # the scheduler gave up on a task after its allowed failures
            raise WorkerLostError(f"{_lost_message(1, 1 + _allowed_failures())} ({err})") from None
        finally:
            for future in futures:
                future.cancel()

    def map_chained(self, first, then, xs):
        """See :meth:`Executor.map_chained` (the scheduler starts each ``then`` when its
        ``first`` is done)."""
        from distributed import KilledWorker

        if self._client is None:
            raise RuntimeError("executor is closed")
        xs = list(xs)
        if not xs:
            return []
        firsts = self._client.map(first, xs, pure=False)
        futures = self._client.map(then, xs, firsts, pure=False)
        try:
            return self._client.gather(futures)
        except KilledWorker as err:
            raise WorkerLostError(f"{_lost_message(1, 1 + _allowed_failures())} ({err})") from None
        finally:
            for future in firsts + futures:
                future.cancel()

    def close(self) -> None:
        if self._client is not None:
            self._client.close()
            self._client = None
        if self._cluster is not None:
            self._cluster.close()
            self._cluster = None

    def __repr__(self) -> str:
        return f"DaskExecutor(workers={self.workers}, address={self.address!r})"


def make_executor(
    workers: int = 1,
    scheduler: str | None = None,
    local_cluster: bool = False,
    *,
    start_method: str = "forkserver",
    preload: Sequence[str] = (),
) -> Executor:
    """Executor for batches of evaluations.

    Parameters
    ----------
    workers : int
        ``1``: in-process serial (unless ``scheduler`` or ``local_cluster``); ``> 1``: a process
        pool of that size, or the size of the local dask cluster.
    scheduler : str, optional
        Address of a dask scheduler: evaluations run on its workers.
    local_cluster : bool
        Start a ``distributed.LocalCluster(n_workers=workers, threads_per_worker=1,
        processes=True)`` and run on it.
    start_method : {"forkserver", "spawn"}
        Process pool start method.
    preload : sequence of str
        Modules preloaded by the forkserver.

    Returns
    -------
    Executor
        A context manager; closing it stops the workers it started.
    """
    if workers < 1:
        raise ValueError(f"workers must be >= 1, got {workers}")
    if scheduler is not None and local_cluster:
        raise ValueError("give either a scheduler address or local_cluster=True, not both")
    if scheduler is not None:
        return DaskExecutor(scheduler=scheduler)
    if local_cluster:
        return DaskExecutor(workers=workers)
    if workers == 1:
        return SerialExecutor()
    return ProcessExecutor(workers, start_method=start_method, preload=preload)
