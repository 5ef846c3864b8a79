"""Batch jobs: a durable SQLite job store and a runner that feeds job items to worker processes.

Layout of the data directory::

    data_dir/jobs.sqlite                 jobs and items (WAL mode): state, progress, summaries, errors
    data_dir/jobs/<id>/item-<k>.parquet  the series of item k of job <id>

Durability rule: a worker writes an item's Parquet file (to a temporary name, fsync, atomic
rename) *before* the server marks the item done in SQLite, in one transaction together with the
job's progress counter. A client that was told an item is done can therefore always fetch it,
even after a crash. A new :class:`JobStore` on the same directory (a server restart) keeps every
finished job, and marks jobs that were still queued or running as ``interrupted``, keeping the
items that had finished.

Job states: ``queued`` (accepted, no item started), ``running``, ``done`` (every item ran; items
that failed carry their error), ``failed`` (every item failed), ``cancelled`` (``DELETE``; pending
items never run), ``interrupted`` (the server stopped or died while the job was unfinished).
Item states: ``queued``, ``running``, ``done``, ``failed``, ``cancelled``, ``interrupted``.
"""

from __future__ import annotations

import json
import logging
import multiprocessing
import os
import secrets
import signal
import sqlite3
import threading
import time
from collections import deque
from concurrent.futures import Future, ProcessPoolExecutor
from concurrent.futures.process import BrokenProcessPool
from contextlib import contextmanager
from functools import partial
from pathlib import Path
from typing import Any, Iterator

from hexlab.scenario import Scenario
from hexlab.tables import flatten_summary

log = logging.getLogger("hexlab.server.jobs")

ACTIVE = ("queued", "running")
"""Job states that count against the queue bound."""
JOB_STATES = ("queued", "running", "done", "failed", "cancelled", "interrupted")
ITEM_STATES = ("queued", "running", "done", "failed", "cancelled", "interrupted")

_SCHEMA = """
CREATE TABLE IF NOT EXISTS jobs (
    seq             INTEGER PRIMARY KEY AUTOINCREMENT,
    id              TEXT NOT NULL UNIQUE,
    state           TEXT NOT NULL,
    created         REAL NOT NULL,
    started         REAL,
    finished        REAL,
    total           INTEGER NOT NULL,
    done            INTEGER NOT NULL DEFAULT 0,
    failed          INTEGER NOT NULL DEFAULT 0,
    kinematics_only INTEGER NOT NULL DEFAULT 0,
    swept           TEXT NOT NULL,
    note            TEXT,
    vp              INTEGER NOT NULL DEFAULT 0
);
CREATE TABLE IF NOT EXISTS items (
    job_id   TEXT NOT NULL REFERENCES jobs(id),
    k        INTEGER NOT NULL,
    state    TEXT NOT NULL,
    point    TEXT NOT NULL,
    scenario TEXT NOT NULL,
    summary  TEXT,
    error    TEXT,
    PRIMARY KEY (job_id, k)
);
"""


class QueueFull(Exception):
    """More jobs are queued or running than the store accepts."""


class JobStore:
    """Jobs and items in ``data_dir/jobs.sqlite``; item series in ``data_dir/jobs/<id>/``.

    Thread-safe (one connection behind a lock). Opening a store recovers from a previous process:
    jobs still ``queued``/``running`` become ``interrupted``.
    """

    def __init__(self, data_dir: Path) -> None:
        self.data_dir = Path(data_dir)
        self.jobs_dir = self.data_dir / "jobs"
        self.jobs_dir.mkdir(parents=True, exist_ok=True)
        self.path = self.data_dir / "jobs.sqlite"
        self._lock = threading.RLock()
        self._db = sqlite3.connect(self.path, check_same_thread=False, isolation_level=None, timeout=30)
        self._db.row_factory = sqlite3.Row
        self._db.execute("PRAGMA journal_mode=WAL")
        self._db.execute("PRAGMA synchronous=FULL")
        self._db.execute("PRAGMA foreign_keys=ON")
        self._db.executescript(_SCHEMA)
        self._add_vp_column()
        self.recovered = self._recover()

    # ---- plumbing -------------------------------------------------------------------------------
    @contextmanager
    def _tx(self) -> Iterator[sqlite3.Connection]:
        """One write transaction (BEGIN IMMEDIATE … COMMIT, rolled back on error)."""
        with self._lock:
            self._db.execute("BEGIN IMMEDIATE")
            try:
                yield self._db
            except BaseException:
                self._db.execute("ROLLBACK")
                raise
            self._db.execute("COMMIT")

    def _query(self, sql: str, args: tuple[Any, ...] = ()) -> list[sqlite3.Row]:
        with self._lock:
            return self._db.execute(sql, args).fetchall()

    def close(self) -> None:
        """Close the database connection."""
        with self._lock:
            self._db.close()

    def item_path(self, job_id: str, k: int) -> Path:
        """Where the series of item ``k`` of ``job_id`` lives (the file exists once it is done)."""
        return self.jobs_dir / job_id / f"item-{k}.parquet"

    def _add_vp_column(self) -> None:
        """A store written before jobs could run the virtual prototype gets the ``vp`` column (0)."""
        columns = {row["name"] for row in self._query("PRAGMA table_info(jobs)")}
        if "vp" not in columns:
            with self._lock:
                self._db.execute("ALTER TABLE jobs ADD COLUMN vp INTEGER NOT NULL DEFAULT 0")

    def _recover(self) -> list[str]:
        """Mark jobs left queued/running by a previous process as interrupted; their ids."""
        ids = self.interrupt_active()
        for job_id in ids:  # half-written item files of workers that died with the previous process
            for tmp in (self.jobs_dir / job_id).glob(".*.tmp"):
                tmp.unlink(missing_ok=True)
        return ids

    def _interrupt(self, db: sqlite3.Connection, job_id: str, now: float) -> None:
        db.execute("UPDATE items SET state = 'interrupted' WHERE job_id = ? AND state IN ('queued', 'running')",
                   (job_id,))
        job = db.execute("SELECT done, failed, total FROM jobs WHERE id = ?", (job_id,)).fetchone()
        db.execute("UPDATE jobs SET state = 'interrupted', finished = ?, note = ? WHERE id = ?",
                   (now, _interrupted_note(job), job_id))

    # ---- writes ---------------------------------------------------------------------------------
    def create(self, scenarios: list[Scenario], points: list[dict[str, Any]], swept: list[str],
               kinematics_only: bool, max_active: int, vp: bool = False) -> str:
        """Store a new queued job; :class:`QueueFull` if ``max_active`` jobs are already active.

        With ``vp`` every item also runs the virtual prototype (:func:`hexlab.vp.run_vp`)."""
        job_id = secrets.token_hex(8)
        items = [(job_id, k, "queued", json.dumps(p), s.model_dump_json())
                 for k, (s, p) in enumerate(zip(scenarios, points, strict=True))]
        with self._tx() as db:
            active = db.execute("SELECT COUNT(*) FROM jobs WHERE state IN ('queued', 'running')").fetchone()[0]
            if active >= max_active:
                raise QueueFull(f"{active} jobs are queued or running, the limit of this server is {max_active}")
            db.execute("INSERT INTO jobs (id, state, created, total, kinematics_only, swept, vp) "
                       "VALUES (?, 'queued', ?, ?, ?, ?, ?)",
                       (job_id, time.time(), len(items), int(kinematics_only), json.dumps(swept), int(vp)))
            db.executemany("INSERT INTO items (job_id, k, state, point, scenario) VALUES (?, ?, ?, ?, ?)", items)
        (self.jobs_dir / job_id).mkdir(parents=True, exist_ok=True)
        return job_id

    def start_item(self, job_id: str, k: int) -> bool:
        """Mark item ``k`` running (and its job, if it was queued); False if it is no longer queued."""
        with self._tx() as db:
            changed = db.execute("UPDATE items SET state = 'running' WHERE job_id = ? AND k = ? AND state = 'queued'",
                                 (job_id, k)).rowcount
            if changed:
                db.execute("UPDATE jobs SET state = 'running', started = ? WHERE id = ? AND state = 'queued'",
                           (time.time(), job_id))
        return bool(changed)

    def finish_item(self, job_id: str, k: int, summary: dict[str, Any] | None, error: str | None) -> None:
        """Record item ``k`` as done (``summary``; its file is already written) or failed (``error``).

        One transaction: the item's state and summary, the job's counters and, when this was the
        job's last item, the job's final state.
        """
        ok = error is None
        with self._tx() as db:
            changed = db.execute(
                "UPDATE items SET state = ?, summary = ?, error = ? WHERE job_id = ? AND k = ? "
                "AND state IN ('running', 'queued', 'interrupted', 'cancelled')",
                ("done" if ok else "failed", json.dumps(summary) if ok else None, error, job_id, k)).rowcount
            if not changed:
                return
            db.execute(f"UPDATE jobs SET {'done' if ok else 'failed'} = {'done' if ok else 'failed'} + 1 WHERE id = ?",
                       (job_id,))
            job = db.execute("SELECT state, done, failed, total FROM jobs WHERE id = ?", (job_id,)).fetchone()
            if job["state"] == "running" and job["done"] + job["failed"] >= job["total"]:
                final = "done" if job["done"] else "failed"
                db.execute("UPDATE jobs SET state = ?, finished = ? WHERE id = ?", (final, time.time(), job_id))
            elif job["state"] == "interrupted":
                # an item that finished during shutdown: keep the note's count in step
                db.execute("UPDATE jobs SET note = ? WHERE id = ?", (_interrupted_note(job), job_id))

    def release_item(self, job_id: str, k: int) -> None:
        """An item that was handed to a worker but did not run (cancelled or shut down)."""
        with self._tx() as db:
            job = db.execute("SELECT state FROM jobs WHERE id = ?", (job_id,)).fetchone()
            state = "cancelled" if job is not None and job["state"] == "cancelled" else "interrupted"
            db.execute("UPDATE items SET state = ? WHERE job_id = ? AND k = ? AND state IN ('queued', 'running')",
                       (state, job_id, k))

    def cancel(self, job_id: str) -> str | None:
        """Cancel a queued or running job (pending items will not run); its state, None if unknown."""
        with self._tx() as db:
            job = db.execute("SELECT state FROM jobs WHERE id = ?", (job_id,)).fetchone()
            if job is None:
                return None
            if job["state"] in ACTIVE:
                db.execute("UPDATE items SET state = 'cancelled' WHERE job_id = ? AND state = 'queued'", (job_id,))
                db.execute("UPDATE jobs SET state = 'cancelled', finished = ?, note = ? WHERE id = ?",
                           (time.time(), "cancelled by the client", job_id))
                return "cancelled"
            return str(job["state"])

    def interrupt_active(self) -> list[str]:
        """Mark every queued/running job interrupted (server shutdown); their ids."""
        now = time.time()
        with self._tx() as db:
            rows = db.execute("SELECT id FROM jobs WHERE state IN ('queued', 'running')").fetchall()
            for row in rows:
                self._interrupt(db, row["id"], now)
        return [r["id"] for r in rows]

    # ---- reads ----------------------------------------------------------------------------------
    def active_count(self) -> int:
        """Jobs queued or running."""
        return int(self._query("SELECT COUNT(*) FROM jobs WHERE state IN ('queued', 'running')")[0][0])

    def job(self, job_id: str, items: bool = True) -> dict[str, Any] | None:
        """The job's status (with per-item state, summary and error), or None."""
        rows = self._query("SELECT * FROM jobs WHERE id = ?", (job_id,))
        if not rows:
            return None
        out = _job_dict(rows[0])
        if items:
            out["items"] = [_item_dict(r) for r in self._query(
                "SELECT k, state, point, summary, error FROM items WHERE job_id = ? ORDER BY k", (job_id,))]
        return out

    def jobs(self, limit: int = 100) -> list[dict[str, Any]]:
        """The newest ``limit`` jobs, newest first (without items)."""
        return [_job_dict(r) for r in self._query("SELECT * FROM jobs ORDER BY seq DESC LIMIT ?", (limit,))]

    def state(self, job_id: str) -> str | None:
        """The job's state, or None if unknown."""
        rows = self._query("SELECT state FROM jobs WHERE id = ?", (job_id,))
        return str(rows[0]["state"]) if rows else None

    def queued_items(self, job_id: str) -> list[tuple[int, str, bool]]:
        """``(k, scenario JSON, kinematics_only)`` of the job's items still queued, in order."""
        rows = self._query("SELECT i.k, i.scenario, j.kinematics_only FROM items i JOIN jobs j ON j.id = i.job_id "
                           "WHERE i.job_id = ? AND i.state = 'queued' ORDER BY i.k", (job_id,))
        return [(int(r["k"]), str(r["scenario"]), bool(r["kinematics_only"])) for r in rows]

    def runs_vp(self, job_id: str) -> bool:
        """Whether the job's items also run the virtual prototype."""
        rows = self._query("SELECT vp FROM jobs WHERE id = ?", (job_id,))
        return bool(rows and rows[0]["vp"])

    def item(self, job_id: str, k: int) -> dict[str, Any] | None:
        """Item ``k`` with its scenario JSON, or None."""
        rows = self._query("SELECT * FROM items WHERE job_id = ? AND k = ?", (job_id, k))
        if not rows:
            return None
        out = _item_dict(rows[0])
        out["scenario"] = json.loads(rows[0]["scenario"])
        return out

    def result_rows(self, job_id: str) -> tuple[list[str], list[dict[str, Any]]] | None:
        """The results table of a job: column names and one row per item, or None if unknown.

        Columns: ``item``, ``state``, the swept dotted paths, ``name``, the scalar summary keys
        (``sum_fz_N`` flattened to ``sum_fz_N_min/mean/max``; ``warnings`` joined by ``"; "``),
        and ``error``.
        """
        job = self.job(job_id, items=False)
        if job is None:
            return None
        rows_db = self._query("SELECT k, state, point, scenario, summary, error FROM items WHERE job_id = ? ORDER BY k",
                              (job_id,))
        swept = list(job["swept"])
        columns = ["item", "state", *swept, "name"]
        summary_cols: list[str] = []
        rows = []
        for r in rows_db:
            point = json.loads(r["point"])
            row: dict[str, Any] = {"item": int(r["k"]), "state": r["state"]}
            row.update({p: point.get(p) for p in swept})
            row["name"] = json.loads(r["scenario"]).get("name")
            for key, value in flatten_summary(json.loads(r["summary"]) if r["summary"] else {}).items():
                if key not in summary_cols:
                    summary_cols.append(key)
                row[key] = value
            row["error"] = r["error"]
            rows.append(row)
        columns += [c for c in summary_cols if c not in columns] + ["error"]
        return columns, [{c: row.get(c) for c in columns} for row in rows]


def _interrupted_note(job: sqlite3.Row) -> str:
    note = f"interrupted: the server stopped before the job finished; {job['done']} of {job['total']} items finished"
    return note + (f", {job['failed']} failed" if job["failed"] else "")


def _job_dict(row: sqlite3.Row) -> dict[str, Any]:
    return {
        "id": row["id"],
        "state": row["state"],
        "progress": {"done": row["done"], "failed": row["failed"], "total": row["total"]},
        "created": row["created"],
        "started": row["started"],
        "finished": row["finished"],
        "kinematics_only": bool(row["kinematics_only"]),
        "vp": bool(row["vp"]),
        "swept": json.loads(row["swept"]),
        "note": row["note"],
    }


def _item_dict(row: sqlite3.Row) -> dict[str, Any]:
    return {
        "k": row["k"],
        "state": row["state"],
        "point": json.loads(row["point"]),
        "summary": json.loads(row["summary"]) if row["summary"] else None,
        "error": row["error"],
    }


# ---- worker side --------------------------------------------------------------------------------
def _init_worker() -> None:
    """Worker start-up: leave Ctrl-C to the server (it stops the pool), load the engine once."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    import hexlab.pipeline  # noqa: F401
    import hexlab.simulate  # noqa: F401


def run_item(scenario_json: str, kinematics_only: bool, path: str, vp: bool = False) -> dict[str, Any]:
    """Run one job item in a worker process; write its series to ``path`` (atomically, fsynced).

    With ``vp`` the virtual prototype runs too: its report is the summary's ``vp`` entry and its
    columns join the series. Returns ``{"summary": …}`` or, for a request the engine rejects (an
    unreachable foothold, an inconsistent terrain, a diverging simulation), ``{"error": message}``.
    Anything else propagates as a bug.
    """
    from hexlab.kinematics import UnreachableFootError
    from hexlab.simulate import simulate

    scenario = Scenario.model_validate_json(scenario_json)
    try:
        result = simulate(scenario, kinematics_only=kinematics_only)
    except UnreachableFootError as err:
        return {"error": str(err)}
    except ValueError as err:
        return {"error": f"the scenario cannot be simulated: {err}"}
    if vp:
        try:
            from hexlab.vp import VpError, run_vp
        except ImportError as err:
            return {"error": f"the virtual prototype needs MuJoCo, missing on this server ({err})"}
        try:
            result = run_vp(scenario, result=result).combined()
        except VpError as err:
            return {"error": f"the virtual prototype cannot run: {err}"}
    write_atomic(Path(path), result.to_parquet())
    return {"summary": result.summary}


def write_atomic(path: Path, data: bytes) -> None:
    """Write ``data`` to ``path`` so that the file is either absent or complete, and on disk."""
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    with open(tmp, "wb") as fh:
        fh.write(data)
        fh.flush()
        os.fsync(fh.fileno())
    os.replace(tmp, path)
    fd = os.open(path.parent, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


# ---- runner -------------------------------------------------------------------------------------
class JobRunner:
    """Feeds queued job items, in submission order, to a pool of ``workers`` processes.

    A dispatcher thread hands out at most ``workers`` items at a time, so a cancelled job's
    pending items are never started. Worker processes come from a ``forkserver`` (a clean
    single-threaded process that has preloaded the engine) or from ``spawn``; never ``fork`` from
    this multi-threaded server.
    """

    def __init__(self, store: JobStore, workers: int = 2, start_method: str = "forkserver",
                 shutdown_grace_s: float = 5.0) -> None:
        self.store = store
        self.workers = workers
        self.start_method = start_method
        self.shutdown_grace_s = shutdown_grace_s
        self._pool: ProcessPoolExecutor | None = None
        self._pool_lock = threading.Lock()
        self._slots = threading.Semaphore(workers)
        self._cond = threading.Condition()
        self._queue: deque[str] = deque()
        self._running = threading.Event()
        self._running.set()
        self._stopping = False
        self._thread: threading.Thread | None = None
        self._futures: dict[Future[Any], tuple[str, int]] = {}

    # ---- control --------------------------------------------------------------------------------
    def start(self) -> None:
        """Start the dispatcher thread (idempotent)."""
        with self._cond:
            if self._thread is None and not self._stopping:
                self._thread = threading.Thread(target=self._dispatch, name="hexlab-jobs", daemon=True)
                self._thread.start()

    def submit(self, job_id: str) -> None:
        """Queue a stored job for running."""
        self.start()
        with self._cond:
            self._queue.append(job_id)
            self._cond.notify_all()

    def cancel(self, job_id: str) -> None:
        """Drop the job's items that were handed to the pool but have not started."""
        for fut, (jid, _) in list(self._futures.items()):
            if jid == job_id:
                fut.cancel()

    def pause(self) -> None:
        """Hand no new items to the workers until :meth:`resume` (a test and maintenance hook)."""
        self._running.clear()

    def resume(self) -> None:
        """Undo :meth:`pause`."""
        self._running.set()
        with self._cond:
            self._cond.notify_all()

    @property
    def busy(self) -> int:
        """Items handed to the pool and not finished."""
        return len(self._futures)

    def stop(self) -> None:
        """Shut down: interrupt unfinished jobs, drop pending items, let running items finish for up
        to ``shutdown_grace_s``, then terminate the workers."""
        with self._cond:
            self._stopping = True
            self._cond.notify_all()
        self._running.set()
        if self._thread is not None:
            self._thread.join(timeout=5)
        interrupted = self.store.interrupt_active()
        if interrupted:
            log.info("shutdown: jobs %s interrupted", ", ".join(interrupted))
        with self._pool_lock:
            pool, self._pool = self._pool, None
        if pool is None:
            return
        processes = list(getattr(pool, "_processes", {}).values())  # to terminate stragglers
        pool.shutdown(wait=False, cancel_futures=True)
        deadline = time.monotonic() + self.shutdown_grace_s
        for proc in processes:
            proc.join(timeout=max(0.0, deadline - time.monotonic()))
        for proc in processes:
            if proc.is_alive():
                proc.terminate()
                proc.join(timeout=2)

    # ---- dispatcher -----------------------------------------------------------------------------
    def _get_pool(self) -> ProcessPoolExecutor:
        with self._pool_lock:
            if self._stopping:
                raise RuntimeError("the job runner is shutting down")
            if self._pool is None:
                ctx = multiprocessing.get_context(self.start_method)
                if self.start_method == "forkserver":
                    ctx.set_forkserver_preload(["hexlab.simulate", "hexlab.pipeline", "server.jobs"])
                self._pool = ProcessPoolExecutor(self.workers, mp_context=ctx, initializer=_init_worker)
            return self._pool

    def _discard_pool(self, pool: ProcessPoolExecutor) -> None:
        with self._pool_lock:
            if self._pool is pool:
                self._pool = None
        pool.shutdown(wait=False, cancel_futures=True)

    def _next_job(self) -> str | None:
        with self._cond:
            while not self._queue and not self._stopping:
                self._cond.wait()
            return None if self._stopping else self._queue[0]

    def _dispatch(self) -> None:
        while True:
            job_id = self._next_job()
            if job_id is None:
                return
            try:
                self._run_job(job_id)
            except Exception:  # the dispatcher must survive anything
                log.exception("dispatching job %s failed", job_id)
            with self._cond:
                if self._queue and self._queue[0] == job_id:
                    self._queue.popleft()

    def _run_job(self, job_id: str) -> None:
        vp = self.store.runs_vp(job_id)
        for k, scenario_json, kinematics_only in self.store.queued_items(job_id):
            while not self._slots.acquire(timeout=0.2):
                if self._stopping:
                    return
            while not self._running.wait(timeout=0.2):
                if self._stopping:
                    self._slots.release()
                    return
            if self._stopping or not self.store.start_item(job_id, k):  # cancelled meanwhile
                self._slots.release()
                if self._stopping or self.store.state(job_id) not in ACTIVE:
                    return
                continue
            path = str(self.store.item_path(job_id, k))
            try:
                pool = self._get_pool()
                fut = pool.submit(run_item, scenario_json, kinematics_only, path, vp)
            except Exception as err:  # pool broken or shut down between checks
                self._slots.release()
                if self._stopping:
                    self.store.release_item(job_id, k)
                    return
                log.warning("could not hand item %d of job %s to a worker: %s", k, job_id, err)
                self.store.finish_item(job_id, k, None, f"internal error: no worker available ({err})")
                continue
            self._futures[fut] = (job_id, k)
            fut.add_done_callback(partial(self._finished, job_id, k, pool))

    def _finished(self, job_id: str, k: int, pool: ProcessPoolExecutor, fut: Future[Any]) -> None:
        self._futures.pop(fut, None)
        self._slots.release()
        try:
            if fut.cancelled():
                self.store.release_item(job_id, k)
                return
            err = fut.exception()
            if err is None:
                outcome = fut.result()
                self.store.finish_item(job_id, k, outcome.get("summary"), outcome.get("error"))
            elif self._stopping:
                self.store.release_item(job_id, k)
            elif isinstance(err, BrokenProcessPool):
                log.error("a worker process died while running item %d of job %s", k, job_id)
                self.store.finish_item(job_id, k, None, "internal error: the worker process died")
                self._discard_pool(pool)
            else:
                log.error("item %d of job %s raised", k, job_id, exc_info=err)
                self.store.finish_item(job_id, k, None, f"internal error: {type(err).__name__}: {err}")
        except Exception:
            log.exception("recording item %d of job %s failed", k, job_id)
