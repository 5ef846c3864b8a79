"""REST jobs on a Dask cluster (``hexlab serve --scheduler``): a real ``LocalCluster``, and ``dask
scheduler`` / ``dask worker`` processes on free ports. A job's results equal the local pool's
point for point, also when a worker is killed mid-job; cancel and purge work; ``/health`` names
the engine; a scheduler that does not answer is a one-line error at start."""

from __future__ import annotations

import logging
import os
import signal
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from fastapi.testclient import TestClient

from hexlab.errors import ClusterError
from server.rest.api import create_app
from server.rest.settings import Settings
from tests.conftest import local_client
from tests.dask_processes import dask_cluster, dask_worker, stop
from tests.servers import API, free_port, wait_for_job

distributed = pytest.importorskip("distributed")

ROOT = Path(__file__).resolve().parents[1]
# eight short items, the four with the body at 0.2 m out of reach: kinematics only
SWEEP = {
    "base": {"preset": "tripod-flat", "overrides": {"gait.cycles": 1, "time_step": 0.01}},
    "grid": {"motion.speed": [0.05, 0.08, 0.11, 0.14], "stance.body_height": [0.1, 0.2]},
    "kinematics_only": True,
}


def _run_job(c: TestClient, body: dict[str, Any]) -> tuple[dict[str, Any], dict[str, Any], bytes]:
    """Submit ``body``, wait for the end: (status, results table, item 0's series as CSV)."""
    r = c.post(f"{API}/jobs", json=body)
    assert r.status_code == 202, r.text
    status = wait_for_job(c, r.json()["id"], timeout=120.0)
    table = c.get(f"{API}/jobs/{status['id']}/results").json()
    series = c.get(f"{API}/jobs/{status['id']}/items/0", params={"format": "csv"})
    assert series.status_code == 200, series.text
    return status, table, series.content


def _rows(table: dict[str, Any]) -> list[dict[str, Any]]:
    return table["rows"]


@pytest.fixture(scope="module")
def local_pool(tmp_path_factory: pytest.TempPathFactory) -> tuple[dict[str, Any], dict[str, Any], bytes]:
    """The job on the local pool: what every engine must give."""
    with local_client(create_app(Settings(data_dir=tmp_path_factory.mktemp("local"), workers=2))) as c:
        status, table, series = _run_job(c, SWEEP)
    assert status["state"] == "done" and status["progress"] == {"done": 4, "failed": 4, "total": 8}
    return status, table, series


@pytest.fixture(scope="module")
def scheduler() -> Iterator[str]:
    """A ``dask scheduler`` and one ``dask worker`` (separate processes) on free ports."""
    with dask_cluster() as address:
        yield address


def test_a_local_cluster_gives_the_local_pools_results(tmp_path: Path, local_pool: Any) -> None:
    _, table, series = local_pool
    # workers as threads of this process (quick to start); the processes of the tests below cross a process boundary
    with distributed.LocalCluster(
        n_workers=2,
        threads_per_worker=1,
        processes=False,
        protocol="tcp",
        dashboard_address=None,
        silence_logs=logging.ERROR,
    ) as cluster:
        app = create_app(Settings(data_dir=tmp_path, scheduler=cluster.scheduler_address))
        with local_client(app) as c:
            health = c.get(f"{API}/health").json()
            assert health["engine"] == {
                "kind": "dask",
                "scheduler": cluster.scheduler_address,
                "workers": 2,
                "threads": 2,
            }
            assert health["jobs"]["workers"] == 2
            status, there, there_series = _run_job(c, SWEEP)
    assert status["state"] == "done" and status["progress"] == {"done": 4, "failed": 4, "total": 8}
    assert there["columns"] == table["columns"]
    assert _rows(there) == _rows(table)  # point for point: summaries and errors
    assert there_series == series
    files = sorted(p.name for p in (tmp_path / "jobs" / status["id"]).iterdir())
    assert files == [f"item-{k}.parquet" for k in sorted(r["item"] for r in table["rows"] if r["state"] == "done")]


def test_a_worker_killed_mid_job_still_finishes_every_item(scheduler: str, tmp_path: Path, local_pool: Any) -> None:
    _, table, _ = local_pool
    victim = dask_worker(scheduler, "victim")
    try:
        with distributed.Client(scheduler, timeout=60) as client:
            client.wait_for_workers(2, timeout=90)
        app = create_app(Settings(data_dir=tmp_path, scheduler=scheduler))
        with local_client(app) as c:
            job_id = c.post(f"{API}/jobs", json=SWEEP).json()["id"]
            deadline = time.monotonic() + 60
            while c.get(f"{API}/jobs/{job_id}").json()["progress"]["done"] < 1 and time.monotonic() < deadline:
                time.sleep(0.01)
            os.killpg(victim.pid, signal.SIGKILL)  # one item back, both workers busy
            victim.wait(timeout=30)
            status = wait_for_job(c, job_id, timeout=120.0)
            deadline = time.monotonic() + 10  # the scheduler's count, read again every 0.5 s
            while c.get(f"{API}/health").json()["engine"]["workers"] != 1:
                assert time.monotonic() < deadline, "/health still counts the killed worker"
                time.sleep(0.1)
            rows = _rows(c.get(f"{API}/jobs/{job_id}/results").json())
    finally:
        stop(victim)
    assert victim.returncode == -signal.SIGKILL
    assert status["state"] == "done" and status["progress"] == {"done": 4, "failed": 4, "total": 8}, status
    assert rows == _rows(table)  # as on the local pool, point for point


def test_cancel_and_purge_on_the_cluster(scheduler: str, tmp_path: Path) -> None:
    body = {"base": SWEEP["base"], "grid": {"motion.speed": [0.05 + 0.005 * i for i in range(12)]}}
    with local_client(create_app(Settings(data_dir=tmp_path, scheduler=scheduler))) as c:
        job_id = c.post(f"{API}/jobs", json=body).json()["id"]
        while c.get(f"{API}/jobs/{job_id}").json()["progress"]["done"] < 1:
            time.sleep(0.02)
        assert c.delete(f"{API}/jobs/{job_id}").json()["state"] == "cancelled"
        deadline = time.monotonic() + 30
        while (purged := c.delete(f"{API}/jobs/{job_id}", params={"purge": "true"})).status_code == 409:
            assert time.monotonic() < deadline, purged.text  # the item in flight comes back first
            time.sleep(0.05)
        assert purged.status_code == 200 and purged.json()["files"] >= 1
        assert c.get(f"{API}/jobs/{job_id}").status_code == 404
        assert not (tmp_path / "jobs" / job_id).exists()
        assert c.get(f"{API}/health").json()["jobs"]["items_in_flight"] == 0


def test_a_scheduler_that_does_not_answer_is_a_clear_error(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    import hexlab.engine

    monkeypatch.setattr(hexlab.engine, "CONNECT_TIMEOUT_S", 1.0)
    address = f"tcp://127.0.0.1:{free_port()}"
    with pytest.raises(ClusterError, match=rf"no Dask scheduler answers at {address} within 1 s"):
        create_app(Settings(data_dir=tmp_path, scheduler=address))
    run = subprocess.run(
        [
            sys.executable,
            "-m",
            "hexlab.cli",
            "serve",
            "--data-dir",
            str(tmp_path),
            "--port",
            str(free_port()),
            "--lab-port",
            str(free_port()),
        ],
        capture_output=True,
        text=True,
        cwd=ROOT,
        timeout=60,
        env={**os.environ, "HEXLAB_DASK_SCHEDULER": "8786"},
    )
    assert run.returncode == 2
    assert run.stderr.strip() == (
        "hexlab: error: HEXLAB_DASK_SCHEDULER=8786: '8786' is not a scheduler address; "
        "expected tcp://HOST:PORT, e.g. tcp://127.0.0.1:8786"
    )
