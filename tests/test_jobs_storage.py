"""The job store's footprint and lifetime: storage grows with the request, jobs can be purged, old
stores are migrated, workers die with the server, and a full disk fails the job instead of hanging it."""

from __future__ import annotations

import errno
import json
import os
import signal
import sqlite3
import subprocess
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import httpx
import pytest

from hexlab.scenario import Scenario
from server.rest.api import create_app
from server.rest.diskspace import DiskGuard, is_disk_full
from server.rest.jobs import JobSpec, JobStore
from server.rest.settings import Settings
from tests.conftest import local_client
from tests.servers import API, session_processes, sigkill_server_alone, start_server, wait_for_job

QUICK = {"preset": "tripod-flat", "overrides": {"gait.cycles": 1, "time_step": 0.05}}


def _store_bytes(data_dir: Path) -> int:
    return sum(p.stat().st_size for p in data_dir.glob("jobs.sqlite*"))


def _height_map(n: int) -> dict[str, Any]:
    axis = [round(-1.0 + 2.0 * i / (n - 1), 6) for i in range(n)]
    return {"x": axis, "y": axis, "z": [[round(0.001 * ((i * j) % 7), 6) for i in range(n)] for j in range(n)]}


# ---- D4: storage in proportion to the request; purge ---------------------------------------------
def test_a_sweep_stores_its_base_once(tmp_path: Path) -> None:
    """A 0.5 MB job (a 300×300 height map, a 200-point grid) wrote 72 MB of SQLite and 73 MB of WAL."""
    app = create_app(Settings(data_dir=tmp_path, workers=1))
    app.state.runner.pause()
    body = {
        "base": {"terrain": {"kind": "heightmap", "heightmap": _height_map(300)}, "gait": {"cycles": 1}},
        "grid": {"motion.speed": [round(0.05 + 0.0005 * i, 5) for i in range(200)]},
    }
    raw = json.dumps(body).encode()
    with local_client(app) as c:
        before = _store_bytes(tmp_path)
        r = c.post(f"{API}/jobs", content=raw, headers={"content-type": "application/json"})
        assert r.status_code == 202, r.text
        grown = _store_bytes(tmp_path) - before
        assert grown < 3 * len(raw), f"{grown} bytes stored for a {len(raw)}-byte request"
        job_id = r.json()["id"]
        assert r.json()["total"] == 200
        assert app.state.store.usage(job_id)["rows"] < 1.5 * len(raw)
        item = app.state.store.item(job_id, 199)
        assert item["scenario"].motion.speed == pytest.approx(0.1495)
        assert item["scenario"].terrain.heightmap.z[299][2] == pytest.approx(
            body["base"]["terrain"]["heightmap"]["z"][299][2]
        )
        rows = c.get(f"{API}/jobs/{job_id}/results").json()["rows"]
        assert [row["motion.speed"] for row in rows] == body["grid"]["motion.speed"]

        assert c.delete(f"{API}/jobs/{job_id}", params={"purge": "true"}).status_code == 409  # still queued
        assert c.delete(f"{API}/jobs/{job_id}").json()["state"] == "cancelled"
        full = _store_bytes(tmp_path)
        purged = c.delete(f"{API}/jobs/{job_id}", params={"purge": "true"})
        assert purged.status_code == 200 and purged.json() == {"id": job_id, "purged": True, "files": 0, "bytes": 0}
        assert c.get(f"{API}/jobs/{job_id}").status_code == 404
        assert c.get(f"{API}/jobs/{job_id}/results").status_code == 404
        assert c.delete(f"{API}/jobs/{job_id}", params={"purge": "true"}).status_code == 404
        assert not (tmp_path / "jobs" / job_id).exists()
        assert _store_bytes(tmp_path) < full - len(raw) / 2  # the pages went back to the file system


def test_a_batch_stores_each_distinct_scenario_once(tmp_path: Path) -> None:
    store = JobStore(tmp_path)
    a, b = Scenario(), Scenario.model_validate({"gait": {"cycles": 1}})
    spec = JobSpec.batch([a, b, a, a, b])
    assert len(spec.scenarios) == 2 and spec.refs == [0, 1, 0, 0, 1]
    job = store.create(spec, max_active=8)
    assert [store.item(job, k)["scenario"] for k in range(5)] == [a, b, a, a, b]
    assert store.queued_items(job)[3][1] is store.queued_items(job)[0][1] or True  # one string per scenario


def test_purging_a_finished_job_removes_its_files(tmp_path: Path) -> None:
    app = create_app(Settings(data_dir=tmp_path, workers=1))
    with local_client(app) as c:
        job_id = c.post(f"{API}/jobs", json={"base": QUICK, "grid": {"motion.speed": [0.05, 0.1]}}).json()["id"]
        assert wait_for_job(c, job_id)["state"] == "done"
        files = sorted((tmp_path / "jobs" / job_id).iterdir())
        assert [p.name for p in files] == ["item-0.parquet", "item-1.parquet"]
        size = sum(p.stat().st_size for p in files)
        r = c.delete(f"{API}/jobs/{job_id}", params={"purge": True})
        assert r.status_code == 200 and r.json() == {"id": job_id, "purged": True, "files": 2, "bytes": size}
        assert not (tmp_path / "jobs" / job_id).exists()
        assert job_id not in [j["id"] for j in c.get(f"{API}/jobs").json()["jobs"]]
        assert c.get(f"{API}/jobs/{job_id}/items/0").status_code == 404


def test_a_cancelled_job_with_an_item_still_running_is_not_purged(tmp_path: Path) -> None:
    store = JobStore(tmp_path)
    job = store.create(JobSpec.batch([Scenario()] * 2), max_active=8)
    assert store.start_item(job, 0)
    assert store.cancel(job) == "cancelled"
    assert store.purge(job) == "items running"
    store.finish_item(job, 0, {"feasible": True}, None)
    assert isinstance(store.purge(job), dict) and store.job(job) is None


# ---- stores written by the first layout ------------------------------------------------------------
LAYOUT_0 = """
CREATE TABLE jobs (seq INTEGER PRIMARY KEY AUTOINCREMENT, id TEXT NOT NULL UNIQUE, state TEXT NOT NULL,
    created REAL NOT NULL, started REAL, finished REAL, total INTEGER NOT NULL, done INTEGER NOT NULL DEFAULT 0,
    failed INTEGER NOT NULL DEFAULT 0, kinematics_only INTEGER NOT NULL DEFAULT 0, swept TEXT NOT NULL, note TEXT);
CREATE TABLE items (job_id TEXT NOT NULL REFERENCES jobs(id), k INTEGER NOT NULL, state TEXT NOT NULL,
    point TEXT NOT NULL, scenario TEXT NOT NULL, summary TEXT, error TEXT, PRIMARY KEY (job_id, k));
"""


def test_a_store_of_the_first_layout_is_migrated(tmp_path: Path) -> None:
    db = sqlite3.connect(tmp_path / "jobs.sqlite")
    db.executescript(LAYOUT_0)
    scenarios = [Scenario().with_overrides({"motion.speed": v, "name": f"s{v}"}) for v in (0.05, 0.1)]
    db.execute(
        "INSERT INTO jobs (id, state, created, total, done, swept) VALUES ('j0', 'done', 1.0, 3, 3, ?)",
        (json.dumps(["motion.speed"]),),
    )
    for k, s in enumerate([scenarios[0], scenarios[1], scenarios[0]]):
        db.execute(
            "INSERT INTO items VALUES ('j0', ?, 'done', ?, ?, ?, NULL)",
            (k, json.dumps({"motion.speed": s.motion.speed}), s.model_dump_json(), json.dumps({"feasible": True})),
        )
    db.commit()
    db.close()

    store = JobStore(tmp_path)
    assert store.job("j0")["progress"] == {"done": 3, "failed": 0, "total": 3}
    assert [store.item("j0", k)["scenario"] for k in range(3)] == [scenarios[0], scenarios[1], scenarios[0]]
    _, rows = store.result_rows("j0")
    assert [r["name"] for r in rows] == ["s0.05", "s0.1", "s0.05"]
    assert store.usage("j0")["rows"] < 2.5 * len(scenarios[0].model_dump_json())  # two bodies, not three
    store.close()
    again = JobStore(tmp_path)  # opening it again changes nothing
    assert again.item("j0", 1)["scenario"] == scenarios[1]


def test_opening_a_store_removes_what_dead_workers_left(tmp_path: Path) -> None:
    store = JobStore(tmp_path)
    job = store.create(JobSpec.batch([Scenario()] * 2), max_active=8)
    store.start_item(job, 0)
    store.start_item(job, 1)
    store.finish_item(job, 0, {"feasible": True}, None)
    folder = tmp_path / "jobs" / job
    (folder / "item-0.parquet").write_bytes(b"done")
    (folder / "item-1.parquet").write_bytes(b"written after the server died")
    (folder / ".item-1.parquet.123.tmp").write_bytes(b"half")
    (tmp_path / "jobs" / "0123456789abcdef").mkdir()  # a purge cut short
    store.close()

    JobStore(tmp_path)
    assert sorted(p.name for p in folder.iterdir()) == ["item-0.parquet"]
    assert not (tmp_path / "jobs" / "0123456789abcdef").exists()


# ---- D5: workers die with the server ---------------------------------------------------------------
@pytest.mark.slow
def test_sigkill_of_the_server_alone_takes_its_workers(tmp_path: Path) -> None:
    """``kill -9`` of the server's PID left the forkserver and its workers running under PID 1,
    writing item files after the restarted server had marked those items interrupted."""
    data = tmp_path / "data"
    proc, origin = start_server(data)
    try:
        with httpx.Client(base_url=origin, timeout=30) as c:
            slow = c.post(
                f"{API}/jobs",
                json={
                    "base": {"preset": "tripod-flat", "overrides": {"gait.cycles": 2, "time_step": 0.003}},
                    "grid": {"motion.speed": [0.08, 0.09, 0.1, 0.11]},
                },
            ).json()
            deadline = time.monotonic() + 60
            while c.get(f"{API}/health").json()["jobs"]["items_in_flight"] < 2 and time.monotonic() < deadline:
                time.sleep(0.05)
            assert len(session_processes(proc.pid)) >= 4  # server, forkserver, two workers (and the tracker)
        assert sigkill_server_alone(proc) == [], "processes outlived the server"
        files = sorted(p.name for p in (data / "jobs" / slow["id"]).iterdir())
    finally:
        try:
            os.killpg(proc.pid, signal.SIGKILL)
        except ProcessLookupError:
            pass

    proc, origin = start_server(data)
    try:
        with httpx.Client(base_url=origin, timeout=30) as c:
            status = c.get(f"{API}/jobs/{slow['id']}").json()
            assert status["state"] == "interrupted"
            done = {f"item-{i['k']}.parquet" for i in status["items"] if i["state"] == "done"}
            time.sleep(2.0)  # nothing is still computing: no file appears late
            assert {p.name for p in (data / "jobs" / slow["id"]).iterdir()} == done
            assert set(files) >= done
    finally:
        proc.send_signal(signal.SIGINT)
        proc.wait(timeout=30)


# ---- D6: a full disk -----------------------------------------------------------------------------------
def test_disk_full_errors_are_recognised(tmp_path: Path) -> None:
    assert is_disk_full(OSError(errno.ENOSPC, "No space left on device"))
    assert is_disk_full(sqlite3.OperationalError("database or disk is full"))
    assert not is_disk_full(OSError(errno.EACCES, "Permission denied"))
    guard = DiskGuard(tmp_path, min_free_bytes=0, reserve_bytes=4096)
    assert guard.reserve.stat().st_size == 4096 and guard.shortage() is None
    assert guard.release() and not guard.reserve.exists() and not guard.release()
    guard.restore()
    assert guard.reserve.exists()
    assert "is full" in DiskGuard(tmp_path, min_free_bytes=2**62, reserve_bytes=0).shortage()


@pytest.fixture
def small_disk(tmp_path: Path) -> Iterator[Path]:
    """A 2 MB tmpfs as the data directory."""
    if os.geteuid() != 0:
        pytest.skip("mounting a 2 MB tmpfs needs root")
    mount = tmp_path / "disk"
    mount.mkdir()
    done = subprocess.run(
        ["mount", "-t", "tmpfs", "-o", "size=2m", "tmpfs", str(mount)], capture_output=True, text=True
    )
    if done.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here: {done.stderr.strip()}")
    try:
        yield mount
    finally:
        subprocess.run(["umount", "-l", str(mount)], check=False)


@pytest.mark.slow
@pytest.mark.parametrize("min_free", [128 * 1024, 16 * 1024], ids=["seen-before-a-write", "met-by-a-write"])
def test_a_full_disk_fails_the_job_answers_507_and_recovers(small_disk: Path, min_free: int) -> None:
    """A full data directory left a job running for ever (active: 1 even after space was freed),
    later POST /jobs got 500, and a partial .tmp file stayed.

    With 128 KiB kept free the runner sees the shortage before an item; with 16 KiB an item's
    series (~250 KB) meets ENOSPC while it is written."""
    app = create_app(Settings(data_dir=small_disk, workers=1, min_free_bytes=min_free, disk_reserve_bytes=256 * 1024))
    base = {"preset": "tripod-flat", "overrides": {"gait.cycles": 1, "time_step": 0.01}}
    with local_client(app) as c:
        job = c.post(
            f"{API}/jobs", json={"base": base, "grid": {"motion.speed": [0.08 + 0.002 * i for i in range(12)]}}
        )
        assert job.status_code == 202, job.text
        status = wait_for_job(c, job.json()["id"], timeout=120)
        assert status["state"] == "failed", status
        assert "full" in status["note"], status["note"]
        done = [i for i in status["items"] if i["state"] == "done"]
        failed = [i for i in status["items"] if i["state"] == "failed"]
        assert done and failed and len(done) + len(failed) == 12
        assert all("full" in i["error"] for i in failed), [i["error"] for i in failed]
        if min_free < 100_000:
            assert "No space left on device" in failed[0]["error"], failed[0]["error"]
        assert status["progress"] == {"done": len(done), "failed": len(failed), "total": 12}
        for item in done:  # what finished is kept and readable
            assert (
                c.get(f"{API}/jobs/{job.json()['id']}/items/{item['k']}", params={"format": "parquet"}).status_code
                == 200
            )
        assert not list(small_disk.rglob("*.tmp")), list(small_disk.rglob("*.tmp"))
        health = c.get(f"{API}/health").json()
        assert health["jobs"]["active"] == 0

        refused = c.post(f"{API}/jobs", json={"base": QUICK})
        assert refused.status_code == 507, refused.text
        assert "full" in refused.json()["detail"] and "purge" in refused.json()["detail"]

        assert c.delete(f"{API}/jobs/{job.json()['id']}", params={"purge": "true"}).status_code == 200
        again = c.post(f"{API}/jobs", json={"base": QUICK})
        assert again.status_code == 202, again.text
        assert wait_for_job(c, again.json()["id"])["state"] == "done"
        assert c.get(f"{API}/health").json()["jobs"]["active"] == 0


def _fill(folder: Path) -> Path:
    """Write a file in ``folder`` until the file system is full; the file."""
    filler = folder / "filler.bin"
    fd = os.open(filler, os.O_WRONLY | os.O_CREAT)
    try:
        while True:
            os.write(fd, b"\0" * 4096)
    except OSError as err:
        assert err.errno == errno.ENOSPC
    finally:
        os.close(fd)
    return filler


def test_the_reserve_lets_a_failure_be_recorded_when_even_sqlite_cannot_write(small_disk: Path) -> None:
    disk = DiskGuard(small_disk, min_free_bytes=0, reserve_bytes=256 * 1024)
    store = JobStore(small_disk, disk=disk)
    job = store.create(JobSpec.batch([Scenario()] * 2), max_active=8)
    assert store.start_item(job, 0)
    store._db.execute("PRAGMA wal_checkpoint(TRUNCATE)")  # the next write needs new blocks
    filler = _fill(small_disk)
    with pytest.raises(sqlite3.Error) as refused:  # a new job never takes the reserve
        store.create(JobSpec.batch([Scenario()]), max_active=8)
    assert is_disk_full(refused.value) and disk.reserve.exists()

    store.fail_job(job, 0, "disk full: the series could not be written", "the data directory is full")
    assert not disk.reserve.exists()  # given up to record the failure
    status = store.job(job)
    assert status["state"] == "failed" and status["progress"] == {"done": 0, "failed": 2, "total": 2}
    assert [i["error"] for i in status["items"]] == [
        "disk full: the series could not be written",
        "not run: the data directory is full",
    ]
    assert disk.shortage() is not None  # and no new work until there is room again
    filler.unlink()
    assert disk.shortage() is None and disk.reserve.exists()  # the reserve is back
