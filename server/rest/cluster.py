"""Where REST job items run: a local pool of worker processes (the default) or a Dask cluster.

:func:`make_engine` picks the engine from :class:`~server.rest.settings.Settings`: ``scheduler``
(``hexlab serve --scheduler tcp://HOST:PORT`` or ``$HEXLAB_DASK_SCHEDULER``) sends items to that
Dask cluster, otherwise ``workers`` local processes run them. The job runner
(:class:`server.rest.jobs.JobRunner`) sees only the :class:`Engine` interface, so any item
function (a module-level callable returning a picklable dict) runs on either engine:

* :meth:`Engine.capacity`: how many items may be in flight now (the pool's size; the cluster's
  worker threads, which change as workers join or die);
* :meth:`Engine.submit` ``(fn, args, done)``: run ``fn(*args)`` somewhere, then call
  ``done(Outcome)`` on a thread of the engine;
* :meth:`Engine.cancel`, :meth:`Engine.describe` (for ``/health``) and :meth:`Engine.stop`.

``shares_disk`` says whether the engine's processes see the server's data directory: local
workers write an item's file themselves; Dask workers (other machines, other containers) return
the payload and the server writes it, so an item's file exists only once its result is back.

Worker loss: a local worker that dies breaks the pool, which is replaced, and the items in flight
are ``lost``. On Dask, the scheduler runs a lost worker's tasks again on another worker; after
``distributed.scheduler.allowed-failures`` deaths (3) the item is ``lost`` with Dask's reason.
An item function that *raises* on a Dask worker is tried :data:`DASK_RETRIES` more times.
"""

from __future__ import annotations

import logging
import multiprocessing
import os
import signal
import threading
import time
import uuid
from collections.abc import Callable
from concurrent.futures import Future, ProcessPoolExecutor
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass
from multiprocessing.connection import Connection
from typing import TYPE_CHECKING, Any, Literal, Protocol

if TYPE_CHECKING:
    from server.rest.settings import Settings

log = logging.getLogger("hexlab.server.rest.cluster")

DASK_RETRIES = 1
"""More tries of an item whose function raised on a Dask worker (a lost worker is Dask's
``allowed-failures``, not this)."""
CAPACITY_TTL_S = 0.5
"""How long the cluster's thread count is reused before the scheduler is asked again (s)."""
PRELOAD = ["hexlab.simulate", "hexlab.pipeline", "server.rest.jobs", "server.rest.cluster"]
"""What the local forkserver imports once, so that each worker starts with the engine loaded."""


@dataclass(frozen=True)
class Outcome:
    """How one submitted item ended.

    ``kind``: ``done`` (``value`` is what the item function returned), ``cancelled`` (cancelled
    before it started, by :meth:`Engine.cancel` or a shutdown), ``lost`` (its worker died;
    ``message`` says how), ``error`` (the function raised ``error``).
    """

    kind: Literal["done", "cancelled", "lost", "error"]
    value: Any = None
    error: BaseException | None = None
    message: str = ""


Done = Callable[[Outcome], None]


class Engine(Protocol):
    """What the job runner needs of the processes that run items."""

    shares_disk: bool

    def capacity(self) -> int:
        """Items that may be in flight now (0: wait, no worker is there)."""

    def submit(self, fn: Callable[..., Any], args: tuple[Any, ...], done: Done, *, name: str) -> Any:
        """Start ``fn(*args)``; ``done(Outcome)`` is called once it ends. Returns a handle for
        :meth:`cancel`. Raises if the engine cannot take it (broken, shut down)."""

    def cancel(self, handle: Any) -> None:
        """Drop the item if it has not started (a started one runs to its end)."""

    def describe(self) -> dict[str, Any]:
        """For ``/health``: ``kind`` (``local`` or ``dask``), ``workers`` and, for Dask,
        ``scheduler`` and ``threads``."""

    def stop(self, grace_s: float) -> None:
        """Drop pending items, give running ones ``grace_s`` to finish, then let go of the workers."""


def make_engine(settings: Settings) -> Engine:
    """The engine ``settings`` ask for: a Dask cluster for ``scheduler``, else the local pool.

    Raises:
        hexlab.errors.ClusterError: no scheduler answers at ``settings.scheduler`` (or it is not
            an address).
        hexlab.errors.MissingExtraError: a scheduler without the ``cluster`` extra.
    """
    if settings.scheduler is not None:
        return DaskEngine(settings.scheduler)
    return LocalPool(settings.workers, start_method=settings.start_method, nice=settings.worker_nice)


def check_scheduler(address: str) -> None:
    """Connect to the scheduler at ``address`` and let go: ``hexlab serve`` fails fast, before the
    lab starts, when none answers.

    Args:
        address: ``tcp://HOST:PORT``.

    Raises:
        hexlab.errors.ClusterError: no scheduler answers within :data:`hexlab.engine.CONNECT_TIMEOUT_S`,
            or ``address`` is not an address.
        hexlab.errors.MissingExtraError: without the ``cluster`` extra.
    """
    from hexlab import engine

    engine.connect(address, timeout_s=engine.CONNECT_TIMEOUT_S).close()


# ---- the local pool -----------------------------------------------------------------------------
class LocalPool:
    """``workers`` processes of this machine, from a ``forkserver`` (a clean single-threaded
    process that has imported the engine) or from ``spawn``; never ``fork`` from this
    multi-threaded server. Every worker watches a lifeline pipe and exits when the server is gone,
    and runs ``nice`` lower in CPU priority than the server (``os.nice``).
    A worker that dies breaks the pool: its items in flight are ``lost`` and the next item starts
    a fresh pool."""

    shares_disk = True

    def __init__(self, workers: int, *, start_method: str = "forkserver", nice: int = 0) -> None:
        self.workers = workers
        self.start_method = start_method
        self.nice = nice
        self._pool: ProcessPoolExecutor | None = None
        self._lock = threading.Lock()
        self._stopping = False
        self._lifeline: tuple[Connection, Connection] | None = None  # (read end for workers, write end kept here)

    def capacity(self) -> int:
        return self.workers

    def describe(self) -> dict[str, Any]:
        return {"kind": "local", "workers": self.workers}

    def submit(self, fn: Callable[..., Any], args: tuple[Any, ...], done: Done, *, name: str) -> Future[Any]:
        pool = self._get_pool()
        future = pool.submit(fn, *args)
        future.add_done_callback(lambda f: done(self._outcome(pool, f)))
        return future

    def cancel(self, handle: Future[Any]) -> None:
        handle.cancel()

    def warm(self) -> None:
        """Start the forkserver now (it imports the engine: a second or two of CPU at the server's
        priority) rather than when the first job comes, which is when the machine is busiest."""
        if self.start_method == "forkserver":
            from multiprocessing import forkserver

            self._context()
            forkserver.ensure_running()

    def _context(self) -> Any:
        """The start method's multiprocessing context; a forkserver's preloads the engine."""
        ctx = multiprocessing.get_context(self.start_method)
        if self.start_method == "forkserver":
            ctx.set_forkserver_preload(PRELOAD)
        return ctx

    def _outcome(self, pool: ProcessPoolExecutor, future: Future[Any]) -> Outcome:
        if future.cancelled():
            return Outcome("cancelled")
        err = future.exception()
        if err is None:
            return Outcome("done", future.result())
        if isinstance(err, BrokenProcessPool):
            self._discard(pool)
            return Outcome("lost", error=err, message="the worker process died")
        return Outcome("error", error=err)

    def _get_pool(self) -> ProcessPoolExecutor:
        with self._lock:
            if self._stopping:
                raise RuntimeError("the job runner is shutting down")
            if self._pool is None:
                ctx = self._context()
                if self._lifeline is None:
                    self._lifeline = ctx.Pipe(duplex=False)
                self._pool = ProcessPoolExecutor(
                    self.workers, mp_context=ctx, initializer=_init_worker, initargs=(self._lifeline[0], self.nice)
                )
            return self._pool

    def _discard(self, pool: ProcessPoolExecutor) -> None:
        with self._lock:
            if self._pool is pool:
                self._pool = None
        pool.shutdown(wait=False, cancel_futures=True)

    def stop(self, grace_s: float) -> None:
        with self._lock:
            self._stopping = True
            pool, self._pool = self._pool, None
        try:
            if pool is not None:
                processes = list(getattr(pool, "_processes", {}).values())  # to terminate stragglers
                pool.shutdown(wait=False, cancel_futures=True)
                deadline = time.monotonic() + grace_s
                for proc in processes:
                    proc.join(timeout=max(0.0, deadline - time.monotonic()))
                for proc in processes:
                    if proc.is_alive():
                        proc.terminate()
                        proc.join(timeout=2)
        finally:
            if self._lifeline is not None:  # any worker still alive reads end-of-file and exits
                for end in self._lifeline:
                    end.close()
                self._lifeline = None


def _init_worker(lifeline: Connection | None = None, nice: int = 0) -> None:
    """Worker start-up: leave Ctrl-C to the server (it stops the pool), die with the server, yield the CPU
    to the server (``nice`` more than its niceness), load the engine once."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    if nice:
        os.nice(nice)
    if lifeline is not None:
        threading.Thread(target=_watch_lifeline, args=(lifeline,), name="hexlab-lifeline", daemon=True).start()
    import hexlab.pipeline  # noqa: F401
    import hexlab.simulate  # noqa: F401


def _watch_lifeline(lifeline: Connection) -> None:
    """Block on the lifeline; at end-of-file the server is gone (killed, crashed or stopped): exit at once.

    The server never writes to the pipe, and only it holds the write end, so the read returns only
    when every copy of that end is closed, which the kernel does when the server process dies.
    The item being computed is dropped unwritten: the restarted server marks it interrupted.
    """
    try:
        while True:
            lifeline.recv_bytes()
    except (EOFError, OSError):
        pass
    os._exit(0)


# ---- a Dask cluster -----------------------------------------------------------------------------
class DaskEngine:
    """Items as tasks of the Dask cluster whose scheduler is at ``address`` (``tcp://HOST:PORT``).

    Connects at once (a :class:`~hexlab.errors.ClusterError` if no scheduler answers within
    :data:`hexlab.engine.CONNECT_TIMEOUT_S`). Each item is one task with a key of its own
    (``hexlab-item-<name>-<uuid>``, never cached), :data:`DASK_RETRIES` retries, and its result
    released as soon as the server has it.
    """

    shares_disk = False

    def __init__(self, address: str) -> None:
        from hexlab import engine

        self.address = address
        self._client = engine.connect(address, timeout_s=engine.CONNECT_TIMEOUT_S)
        self._lock = threading.Lock()
        self._seen = (0, 0, -float("inf"))  # workers, threads, when the scheduler said so (monotonic s)
        self._live: dict[str, Any] = {}  # key → future, until its outcome is handed on

    def capacity(self) -> int:
        return self._cluster()[1]

    def _cluster(self) -> tuple[int, int]:
        """(workers, threads) of the cluster, asked of the scheduler at most every :data:`CAPACITY_TTL_S`."""
        now = time.monotonic()
        with self._lock:
            workers, threads, when = self._seen
            if now - when < CAPACITY_TTL_S:
                return workers, threads
        try:
            nthreads = self._client.nthreads()
        except Exception as err:  # noqa: BLE001 - the scheduler is away: no capacity until it answers
            log.warning("the Dask scheduler at %s does not answer: %s", self.address, err)
            nthreads = {}
        with self._lock:
            self._seen = (len(nthreads), sum(nthreads.values()), now)
        return len(nthreads), sum(nthreads.values())

    def describe(self) -> dict[str, Any]:
        workers, threads = self._cluster()
        return {"kind": "dask", "scheduler": self.address, "workers": workers, "threads": threads}

    def submit(self, fn: Callable[..., Any], args: tuple[Any, ...], done: Done, *, name: str) -> Any:
        key = f"hexlab-item-{name}-{uuid.uuid4().hex[:8]}"
        future = self._client.submit(fn, *args, key=key, pure=False, retries=DASK_RETRIES)
        with self._lock:
            self._live[key] = future
        future.add_done_callback(lambda f: done(self._outcome(f)))
        return future

    def cancel(self, handle: Any) -> None:
        """Nothing: the runner sends no more items than the cluster has threads, so every item on
        the cluster is running, and a Dask cancel would throw its result away. It comes back and
        is kept, as a running item on the local pool is."""

    def _outcome(self, future: Any) -> Outcome:
        from distributed import KilledWorker

        with self._lock:
            self._live.pop(future.key, None)
        try:
            if future.cancelled():  # not by us: the scheduler went away, or the client closed
                return Outcome("lost", message=f"the Dask scheduler at {self.address} dropped the item")
            return Outcome("done", future.result())
        except KilledWorker as err:
            return Outcome("lost", error=err, message=f"the Dask workers running it died again and again ({err})")
        except Exception as err:  # noqa: BLE001 - the item function raised on the worker
            return Outcome("error", error=err)
        finally:
            future.release()

    def stop(self, grace_s: float) -> None:
        """Give the items on the cluster ``grace_s`` to come back, then close the client, which
        cancels the rest (the cluster itself stays up)."""
        from distributed import wait

        with self._lock:
            live = list(self._live.values())
        try:
            if live:
                wait(live, timeout=grace_s)
        except TimeoutError:
            pass
        try:
            self._client.close(timeout=max(grace_s, 1.0))
        except Exception as err:  # noqa: BLE001 - shutting down: log and go on
            log.warning("closing the Dask client of %s: %s", self.address, err)
