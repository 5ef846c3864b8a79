"""``/health`` answers whatever the jobs do, and job workers yield the CPU to the server."""

from __future__ import annotations

import os
import threading
import time
from pathlib import Path

import pytest

from server.rest.api import create_app
from server.rest.settings import Settings
from tests.conftest import local_client
from tests.servers import API

QUICK = {"preset": "tripod-flat", "overrides": {"gait.cycles": 1, "time_step": 0.05}}


def test_health_answers_while_the_store_lock_is_held_and_the_thread_pool_is_full(tmp_path: Path) -> None:
    """/health used the thread pool and the store's lock: a long store transaction (or 40 requests
    waiting on one) held it up. Now it answers from the event loop with counts kept in memory."""
    app = create_app(Settings(data_dir=tmp_path, workers=1))
    app.state.runner.pause()
    store = app.state.store
    with local_client(app) as c:
        job = c.post(f"{API}/jobs", json={"base": QUICK}).json()["id"]
        assert c.get(f"{API}/health").json()["jobs"]["active"] == 1
        held, release = threading.Event(), threading.Event()

        def hold() -> None:
            with store._lock:  # what a long write transaction does
                held.set()
                release.wait(30)

        holder = threading.Thread(target=hold)
        holder.start()
        held.wait(5)
        waiting = [threading.Thread(target=c.get, args=(f"{API}/jobs/{job}",)) for _ in range(48)]
        try:
            for t in waiting:  # more than the 40 worker threads of the pool: every one blocks on the lock
                t.start()
            time.sleep(0.5)
            t0 = time.perf_counter()
            r = c.get(f"{API}/health")
            elapsed = time.perf_counter() - t0
            assert r.status_code == 200 and r.json()["jobs"]["active"] == 1
            assert elapsed < 2.0, f"/health took {elapsed:.2f} s while the store was locked"
            assert all(t.is_alive() for t in waiting[:40])  # the requests it overtook are still waiting
        finally:
            release.set()
            holder.join(10)
            for t in waiting:
                t.join(30)
        assert c.delete(f"{API}/jobs/{job}").json()["state"] == "cancelled"
        assert c.get(f"{API}/health").json()["jobs"]["active"] == 0  # the in-memory count follows each write


def test_the_active_count_survives_a_restart(tmp_path: Path) -> None:
    from hexlab.scenario import Scenario
    from server.rest.jobs import JobSpec, JobStore

    store = JobStore(tmp_path)
    store.create(JobSpec.batch([Scenario()]), max_active=8)
    store.create(JobSpec.batch([Scenario()]), max_active=8)
    assert store.active == store.active_count() == 2
    store.close()
    again = JobStore(tmp_path)  # the two were interrupted by the "restart"
    assert again.active == again.active_count() == 0


@pytest.mark.parametrize("nice", [10, 3])
def test_job_workers_run_at_a_lower_cpu_priority(tmp_path: Path, nice: int) -> None:
    app = create_app(Settings(data_dir=tmp_path, workers=1, worker_nice=nice))
    with local_client(app) as c:
        job = c.post(f"{API}/jobs", json={"base": QUICK}).json()["id"]
        deadline = time.monotonic() + 60
        while c.get(f"{API}/jobs/{job}").json()["state"] in ("queued", "running") and time.monotonic() < deadline:
            time.sleep(0.05)
        assert c.get(f"{API}/jobs/{job}").json()["state"] == "done"
        pool = app.state.runner.engine._pool  # the local engine (server.rest.cluster.LocalPool)
        pids = list(pool._processes)
        assert pids
        mine = os.getpriority(os.PRIO_PROCESS, 0)
        for pid in pids:
            assert os.getpriority(os.PRIO_PROCESS, pid) == min(19, mine + nice), pid


def test_worker_nice_is_bounded() -> None:
    with pytest.raises(ValueError, match="worker_nice"):
        Settings(worker_nice=20)


def test_serve_takes_the_worker_count_and_the_queue_bound(tmp_path: Path) -> None:
    import signal

    import httpx

    from tests.servers import start_server

    proc, origin = start_server(tmp_path, extra=["--workers", "1", "--max-queue", "12"])
    try:
        jobs = httpx.get(f"{origin}{API}/health", timeout=10).json()["jobs"]
        assert (jobs["workers"], jobs["max_queue"]) == (1, 12)
    finally:
        proc.send_signal(signal.SIGINT)
        assert proc.wait(timeout=60) == 0


def test_the_thread_backend_is_loaded_before_the_first_request(tmp_path: Path) -> None:
    """anyio imports its asyncio thread backend on the first hand-off to a thread: ~20 ms of
    imports on the event loop, which fell on the first ``POST /jobs`` and held every ``/health``
    behind it (48–64 ms with ten jobs submitted at once). The app's start-up now takes that cost."""
    import subprocess
    import sys

    probe = (
        "import asyncio, sys\n"
        "from pathlib import Path\n"
        "from server.rest.api import create_app\n"
        "from server.rest.settings import Settings\n"
        f"app = create_app(Settings(data_dir=Path({str(tmp_path)!r})))\n"
        "async def main():\n"
        "    async with app.router.lifespan_context(app):\n"
        "        print('anyio._backends._asyncio' in sys.modules)\n"
        "asyncio.run(main())\n"
    )
    out = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, timeout=120, check=True)
    assert out.stdout.strip().splitlines()[-1] == "True", out.stderr[-2000:]
