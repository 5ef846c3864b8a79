"""Batch jobs (server/rest/jobs.py): sweeps, the results table, the durable store, crash recovery."""

from __future__ import annotations

import csv
import io
import itertools
import os
import signal
import subprocess
from pathlib import Path
from typing import Any

import httpx
import pyarrow.parquet as pq
import pytest
from fastapi.testclient import TestClient

from hexlab import presets
from hexlab.scenario import Scenario
from server.rest.api import create_app
from server.rest.jobs import JobSpec, JobStore, write_atomic
from server.rest.settings import Settings
from tests.conftest import local_client
from tests.servers import API, start_server, wait_for_job

BASE = {"preset": "tripod-flat", "overrides": {"gait.cycles": 1, "time_step": 0.05}}
SPEEDS = [0.05, 0.1, 0.15]
DUTY = [0.5, 0.75, 0.8]


@pytest.fixture(scope="module")
def api_settings() -> dict[str, Any]:
    return {"workers": 2}


def test_sweep_3x3_runs_to_completion(client: TestClient) -> None:
    r = client.post(f"{API}/jobs", json={"base": BASE, "grid": {"motion.speed": SPEEDS, "gait.duty_factor": DUTY}})
    assert r.status_code == 202, r.text
    job = r.json()
    assert job["total"] == 9 and job["state"] == "queued"
    status = wait_for_job(client, job["id"])
    assert status["state"] == "done", status
    assert status["progress"] == {"done": 9, "failed": 0, "total": 9}
    assert status["swept"] == ["motion.speed", "gait.duty_factor"]
    points = [item["point"] for item in status["items"]]
    assert points == [{"motion.speed": v, "gait.duty_factor": d} for v, d in itertools.product(SPEEDS, DUTY)]
    assert all(item["summary"]["feasible"] in (True, False) and "P_av_W" in item["summary"] for item in status["items"])
    assert job["id"] in [j["id"] for j in client.get(f"{API}/jobs").json()["jobs"]]

    # results table: one row per item, swept values as columns, scalar summary keys, sum_fz_N flattened
    table = client.get(f"{API}/jobs/{job['id']}/results").json()
    assert len(table["rows"]) == 9
    for col in (
        "motion.speed",
        "gait.duty_factor",
        "P_av_W",
        "E_s",
        "feasible",
        "sum_fz_N_min",
        "sum_fz_N_mean",
        "sum_fz_N_max",
        "duration_s",
    ):
        assert col in table["columns"], col
    assert "sum_fz_N" not in table["columns"]

    text = client.get(f"{API}/jobs/{job['id']}/results", params={"format": "csv"})
    assert text.headers["content-type"].startswith("text/csv")
    rows = list(csv.DictReader(io.StringIO(text.text)))
    assert len(rows) == 9
    assert [(float(r["motion.speed"]), float(r["gait.duty_factor"])) for r in rows] == list(
        itertools.product(SPEEDS, DUTY)
    )
    assert all(float(r["sum_fz_N_min"]) <= float(r["sum_fz_N_mean"]) <= float(r["sum_fz_N_max"]) for r in rows)

    parquet = client.get(f"{API}/jobs/{job['id']}/results", params={"format": "parquet"})
    assert parquet.headers["content-type"] == "application/vnd.apache.parquet"
    frame = pq.read_table(io.BytesIO(parquet.content)).to_pydict()
    assert frame["motion.speed"] == [v for v, _ in itertools.product(SPEEDS, DUTY)]
    assert frame["gait.duty_factor"] == [d for _, d in itertools.product(SPEEDS, DUTY)]
    assert frame["item"] == list(range(9))

    # one item's series, in the three formats
    expected = presets.load("tripod-flat").with_overrides(
        {**BASE["overrides"], "motion.speed": 0.1, "gait.duty_factor": 0.75}
    )
    item = client.get(f"{API}/jobs/{job['id']}/items/4").json()
    assert len(item["series"]["t"]) == expected.steps
    assert item["summary"] == status["items"][4]["summary"]
    assert Scenario.model_validate(item["scenario"]) == expected
    item_csv = client.get(f"{API}/jobs/{job['id']}/items/4", params={"format": "csv"}).text.strip().splitlines()
    assert item_csv[0].startswith("t,") and len(item_csv) == expected.steps + 1
    item_pq = pq.read_table(
        io.BytesIO(client.get(f"{API}/jobs/{job['id']}/items/4", params={"format": "parquet"}).content)
    )
    assert item_pq.num_rows == expected.steps and "tau1_femur" in item_pq.column_names
    assert client.get(f"{API}/jobs/{job['id']}/items/9").status_code == 404


def test_failed_item_is_reported_and_the_rest_runs(client: TestClient) -> None:
    unreachable = {
        "stance": {"spread": 0.29, "body_height": 0.2},
        "gait": {"stroke": 0.2, "cycles": 1},
        "time_step": 0.05,
    }
    r = client.post(f"{API}/jobs", json={"scenarios": [{"gait": {"cycles": 1}, "time_step": 0.05}, unreachable]})
    assert r.status_code == 202
    status = wait_for_job(client, r.json()["id"])
    assert status["state"] == "done" and status["progress"] == {"done": 1, "failed": 1, "total": 2}
    assert "leg 1" in status["items"][1]["error"] and "t = " in status["items"][1]["error"]
    assert not status["kinematics_only"] and "P_av_W" in status["items"][0]["summary"]
    table = client.get(f"{API}/jobs/{r.json()['id']}/results").json()
    assert table["rows"][1]["state"] == "failed" and "leg 1" in table["rows"][1]["error"]
    missing = client.get(f"{API}/jobs/{r.json()['id']}/items/1")
    assert missing.status_code == 409 and "leg 1" in missing.json()["detail"]


def test_new_store_marks_unfinished_jobs_interrupted_and_keeps_results(tmp_path: Path) -> None:
    store = JobStore(tmp_path)
    scenario = Scenario()
    finished = store.create(JobSpec.batch([scenario]), max_active=8)
    assert store.start_item(finished, 0)
    write_atomic(store.item_path(finished, 0), b"series")
    store.finish_item(finished, 0, {"feasible": True}, None)
    points = [{"gait.cycles": c} for c in (1, 2, 3)]
    unfinished = store.create(JobSpec.sweep(scenario, points, ["custom"] * 3, ["gait.cycles"]), 8)
    store.start_item(unfinished, 0)
    write_atomic(store.item_path(unfinished, 0), b"series 0")
    store.finish_item(unfinished, 0, {"feasible": True}, None)
    store.start_item(unfinished, 1)  # the process dies here
    queued = store.create(JobSpec.batch([scenario]), 8)

    again = JobStore(tmp_path)
    assert sorted(again.recovered) == sorted([unfinished, queued])
    assert again.job(finished)["state"] == "done"
    job = again.job(unfinished)
    assert job["state"] == "interrupted" and job["progress"]["done"] == 1
    assert "1 of 3 items finished" in job["note"]
    assert [i["state"] for i in job["items"]] == ["done", "interrupted", "interrupted"]
    assert again.item_path(unfinished, 0).read_bytes() == b"series 0"
    assert again.job(queued)["state"] == "interrupted" and again.active_count() == 0
    columns, rows = again.result_rows(unfinished)
    assert columns[:3] == ["item", "state", "gait.cycles"] and [r["gait.cycles"] for r in rows] == [1, 2, 3]


def test_shutdown_interrupts_a_running_job(tmp_path: Path) -> None:
    slow = {
        "base": {"preset": "tripod-flat", "overrides": {"gait.cycles": 2, "time_step": 0.002}},
        "grid": {"motion.speed": [0.08, 0.1, 0.12, 0.14]},
    }
    app = create_app(Settings(data_dir=tmp_path, workers=1, shutdown_grace_s=0.0))
    with local_client(app) as c:
        job_id = c.post(f"{API}/jobs", json=slow).json()["id"]
        wait_for_job(c, job_id, until=lambda s: s["state"] == "running")
    status = JobStore(tmp_path).job(job_id)
    assert status["state"] == "interrupted"
    assert status["progress"]["done"] < 4
    assert all(i["state"] in ("done", "interrupted") for i in status["items"])


# ---- a real server killed with SIGKILL ---------------------------------------------------------------
def start_client(data_dir: Path) -> tuple[subprocess.Popen[str], httpx.Client]:
    """A real server on ``data_dir`` and an HTTP client on its origin."""
    proc, origin = start_server(data_dir)
    return proc, httpx.Client(base_url=origin, timeout=30)


@pytest.mark.slow
def test_sigkill_then_restart_keeps_finished_work(tmp_path: Path) -> None:
    data = tmp_path / "data"
    proc, c = start_client(data)
    try:
        quick = c.post(f"{API}/jobs", json={"base": BASE, "grid": {"motion.speed": [0.05, 0.1]}}).json()
        assert wait_for_job(c, quick["id"])["state"] == "done"
        quick_results = c.get(f"{API}/jobs/{quick['id']}/results", params={"format": "csv"}).text
        quick_item = c.get(f"{API}/jobs/{quick['id']}/items/1", params={"format": "parquet"}).content

        slow = c.post(
            f"{API}/jobs",
            json={
                "base": {"preset": "tripod-flat", "overrides": {"gait.cycles": 2, "time_step": 0.003}},
                "grid": {"motion.speed": [0.08, 0.09, 0.1, 0.11, 0.12, 0.13]},
            },
        ).json()  # ~0.8 s each
        seen = wait_for_job(c, slow["id"], until=lambda s: s["progress"]["done"] >= 1)
        os.killpg(proc.pid, signal.SIGKILL)  # the server, its forkserver and the workers
        proc.wait(timeout=10)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
        c.close()
    assert seen["state"] == "running"

    proc, c = start_client(data)
    try:
        again = c.get(f"{API}/jobs/{quick['id']}").json()
        assert again["state"] == "done" and again["progress"]["done"] == 2
        assert c.get(f"{API}/jobs/{quick['id']}/results", params={"format": "csv"}).text == quick_results
        assert c.get(f"{API}/jobs/{quick['id']}/items/1", params={"format": "parquet"}).content == quick_item

        status = c.get(f"{API}/jobs/{slow['id']}").json()
        assert status["state"] == "interrupted", status
        done = [i["k"] for i in status["items"] if i["state"] == "done"]
        assert seen["progress"]["done"] <= status["progress"]["done"] == len(done) < 6
        assert f"{len(done)} of 6 items finished" in status["note"]
        for k in done:
            series = pq.read_table(
                io.BytesIO(c.get(f"{API}/jobs/{slow['id']}/items/{k}", params={"format": "parquet"}).content)
            )
            assert series.num_rows == status["items"][k]["summary"]["steps"]
        pending = next(i["k"] for i in status["items"] if i["state"] != "done")
        r = c.get(f"{API}/jobs/{slow['id']}/items/{pending}")
        assert r.status_code == 409 and "interrupted" in r.json()["detail"]
        rows = c.get(f"{API}/jobs/{slow['id']}/results").json()["rows"]
        assert [row["state"] == "done" for row in rows] == [i["state"] == "done" for i in status["items"]]
        assert c.get(f"{API}/health").json()["jobs"]["active"] == 0  # the queue is free again
        proc.send_signal(signal.SIGINT)
        assert proc.wait(timeout=30) == 0
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
        c.close()


def test_a_job_plots_as_png_from_the_code_of_hexlab_plot(client: TestClient, tmp_path: Path) -> None:
    from PIL import Image

    from hexlab.plot import plot_table
    from hexlab.tables import read_table

    body = {
        "base": BASE,
        "grid": {"motion.speed": [0.05, 0.1], "gait.duty_factor": [0.5, 0.75]},
        "kinematics_only": True,
    }
    job_id = client.post(f"{API}/jobs", json=body).json()["id"]
    wait_for_job(client, job_id)
    r = client.get(
        f"{API}/jobs/{job_id}/plot", params={"x": "motion.speed", "y": "nesm_min_m", "hue": "gait.duty_factor"}
    )
    assert r.status_code == 200, r.text
    assert r.headers["content-type"] == "image/png" and r.content[:8] == b"\x89PNG\r\n\x1a\n"
    assert Image.open(io.BytesIO(r.content)).size == (770, 495)  # 7 × 4.5 in at 110 dpi, as hexlab plot writes
    (tmp_path / "job.parquet").write_bytes(
        client.get(f"{API}/jobs/{job_id}/results", params={"format": "parquet"}).content
    )
    same = plot_table(
        read_table(tmp_path / "job.parquet"),
        "motion.speed",
        "nesm_min_m",
        tmp_path / "cli.png",
        hue="gait.duty_factor",
        title=f"job {job_id}: nesm_min_m against motion.speed",
    )
    assert same.read_bytes() == r.content  # the same figure, pixel for pixel

    unknown = client.get(f"{API}/jobs/{job_id}/plot", params={"x": "motion.speeed", "y": "nesm_min_m"})
    assert unknown.status_code == 422
    detail = unknown.json()["detail"][0]
    assert detail["loc"] == ["query", "x"]
    assert detail["msg"].startswith(
        f"x = 'motion.speeed' is not a numeric column of job {job_id}'s results; "
        "valid: motion.speed, gait.duty_factor, "
    )
    bad_hue = client.get(f"{API}/jobs/{job_id}/plot", params={"x": "motion.speed", "y": "nesm_min_m", "hue": "P_av_W"})
    assert bad_hue.status_code == 422 and bad_hue.json()["detail"][0]["msg"].endswith(
        "valid: motion.speed, gait.duty_factor, name"
    )
    mixed = client.get(f"{API}/jobs/{job_id}/plot", params={"x": "motion.speed", "y": "nesm_min_m"})
    assert mixed.status_code == 422 and "another column varies; name it with hue" in mixed.text
    assert client.get(f"{API}/jobs/nope/plot", params={"x": "motion.speed", "y": "nesm_min_m"}).status_code == 404


def test_a_job_without_a_finished_item_has_no_plot(tmp_path: Path) -> None:
    app = create_app(Settings(data_dir=tmp_path, workers=1))
    app.state.runner.pause()
    with local_client(app) as c:
        job_id = c.post(f"{API}/jobs", json={"base": BASE, "grid": {"motion.speed": [0.05, 0.1]}}).json()["id"]
        r = c.get(f"{API}/jobs/{job_id}/plot", params={"x": "motion.speed", "y": "nesm_min_m"})
        assert r.status_code == 409
        assert r.json()["detail"] == f"job {job_id} is queued and no item has finished yet; plot it once one has"
        schema = c.get(f"{API}/openapi.json").json()["paths"]["/api/v1/jobs/{job_id}/plot"]["get"]["responses"]
        assert schema["200"]["content"] == {"image/png": {"schema": {"type": "string", "format": "binary"}}}
        c.delete(f"{API}/jobs/{job_id}")
