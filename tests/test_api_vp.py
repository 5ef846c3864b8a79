"""The virtual prototype over REST: POST /vp and the per-job option (FastAPI's TestClient)."""

from __future__ import annotations

import io
import sqlite3
from pathlib import Path

import pyarrow.parquet as pq
import pytest
from fastapi.testclient import TestClient

from hexlab import presets
from hexlab.vp import REPORT_KEYS
from server.rest.jobs import JobStore
from tests.servers import wait_for_job

API = "/api/v1"
SMALL = presets.load("tripod-flat").with_overrides({"gait.cycles": 1, "time_step": 0.05}).model_dump(mode="json")
"""One cycle of tripod-flat at h = 0.05 s: 43 steps, 2.1 s of plan, a fraction of a second to simulate."""


def test_vp_returns_the_report_its_headline_and_hexlabs_summary(client: TestClient) -> None:
    r = client.post(f"{API}/vp", json=SMALL)
    assert r.status_code == 200, r.text
    body = r.json()
    assert tuple(body["report"]) == REPORT_KEYS
    assert body["report"]["vp_mass_kg"] == pytest.approx(6.7)
    assert body["headline"].startswith("agrees")
    assert body["summary"]["steps"] == 43 and "tipping_first_s" in body["summary"]


def test_vp_csv_and_parquet_hold_mujocos_columns_beside_hexlabs(client: TestClient) -> None:
    r = client.post(f"{API}/vp?format=csv", json=SMALL)
    assert r.status_code == 200 and r.headers["content-type"].startswith("text/csv")
    header = r.text.splitlines()[0].split(",")
    assert {"t", "f1_z", "vp_f1_z", "vp_base_x", "vp_q6_tibia"} <= set(header)
    r = client.post(f"{API}/vp?format=parquet&kp=200&kv=2", json=SMALL)
    assert r.status_code == 200
    assert "vp_contact3" in pq.read_table(io.BytesIO(r.content)).column_names


def test_vp_refuses_bad_settings_long_runs_and_unreachable_plans(client: TestClient) -> None:
    r = client.post(f"{API}/vp?kv=40", json=SMALL)
    assert r.status_code == 422 and "kv·timestep" in r.json()["detail"][0]["msg"]
    r = client.post(f"{API}/vp", json={"gait": {"cycles": 20}, "time_step": 0.1})
    assert r.status_code == 413 and "/jobs" in r.json()["detail"] and '"vp": true' in r.json()["detail"]
    unreachable = presets.load("tripod-flat").with_overrides({"stance.body_height": 0.2}).model_dump(mode="json")
    r = client.post(f"{API}/vp", json=unreachable)
    assert r.status_code == 422 and "cannot reach" in r.json()["detail"][0]["msg"]


def test_a_job_can_run_the_vp_for_every_item(client: TestClient) -> None:
    tip = presets.load("book-3.3.1").with_overrides({"time_step": 0.1}).model_dump(mode="json")
    r = client.post(f"{API}/jobs", json={"scenarios": [SMALL, tip], "vp": True})
    assert r.status_code == 202, r.text
    status = wait_for_job(client, r.json()["id"])
    assert status["state"] == "done" and status["vp"] is True
    reports = [item["summary"]["vp"] for item in status["items"]]
    assert [tuple(rep) for rep in reports] == [REPORT_KEYS, REPORT_KEYS]
    assert [rep["tipped"] for rep in reports] == [False, True]
    table = client.get(f"{API}/jobs/{r.json()['id']}/results").json()
    assert {"vp_tipped", "vp_tracking_max_deg", "vp_sum_fz_mean_rel", "vp_mass_kg", "vp_vp_mass_kg"} <= set(
        table["columns"]
    )
    series = client.get(f"{API}/jobs/{r.json()['id']}/items/0?format=parquet")
    assert "vp_f1_z" in pq.read_table(io.BytesIO(series.content)).column_names
    plain = client.post(f"{API}/jobs", json={"scenarios": [SMALL]})
    assert client.get(f"{API}/jobs/{plain.json()['id']}").json()["vp"] is False


def test_a_vp_job_needs_the_dynamics(client: TestClient) -> None:
    r = client.post(f"{API}/jobs", json={"scenarios": [SMALL], "vp": True, "kinematics_only": True})
    assert r.status_code == 422 and "kinematics_only" in r.json()["detail"][0]["msg"]


def test_a_store_from_before_the_vp_gets_the_column(tmp_path: Path) -> None:
    db = sqlite3.connect(tmp_path / "jobs.sqlite")
    db.executescript("""
        CREATE TABLE jobs (seq INTEGER PRIMARY KEY AUTOINCREMENT, id TEXT NOT NULL UNIQUE, state TEXT NOT NULL,
            created REAL NOT NULL, started REAL, finished REAL, total INTEGER NOT NULL,
            done INTEGER NOT NULL DEFAULT 0, failed INTEGER NOT NULL DEFAULT 0,
            kinematics_only INTEGER NOT NULL DEFAULT 0, swept TEXT NOT NULL, note TEXT);
        INSERT INTO jobs (id, state, created, total, swept) VALUES ('old', 'done', 0, 0, '[]');""")
    db.commit()
    db.close()
    store = JobStore(tmp_path)
    try:
        assert store.job("old", items=False)["vp"] is False
        assert not store.runs_vp("old")
    finally:
        store.close()
