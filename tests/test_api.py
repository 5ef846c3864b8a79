"""The REST API (server/rest/api.py) through FastAPI's TestClient, a real uvicorn server, and a fuzz."""

from __future__ import annotations

import atexit
import importlib.util
import io
import os
import shutil
import signal
import tempfile
from pathlib import Path
from typing import Any

import httpx
import pyarrow.parquet as pq
import pytest
import schemathesis
from fastapi.testclient import TestClient
from hypothesis import HealthCheck, settings
from schemathesis.checks import not_a_server_error

from hexlab import presets
from hexlab.scenario import Scenario
from server.rest.api import create_app
from server.rest.settings import Settings
from tests.conftest import local_client
from tests.servers import start_server, wait_for_job

API = "/api/v1"
ROOT = Path(__file__).resolve().parents[1]
SMALL = {"name": "small", "time_step": 0.05, "gait": {"cycles": 1}}
"""A run of 43 steps (tripod-flat's gait, one cycle, h = 0.05 s): tens of milliseconds."""
SMALL_PRESET = presets.load("tripod-flat").with_overrides({"gait.cycles": 1, "time_step": 0.05}).model_dump(mode="json")
UNREACHABLE = (
    presets.load("tripod-flat")
    .with_overrides({"stance.spread": 0.29, "gait.stroke": 0.2, "stance.body_height": 0.2})
    .model_dump(mode="json")
)
TOO_LONG = {"time_step": 0.002, "gait": {"cycles": 6}}  # > 4000 steps


# ---- info endpoints ------------------------------------------------------------------------------
def test_health_names_versions_and_lab(client: TestClient) -> None:
    body = client.get(f"{API}/health").json()
    assert body["status"] == "ok"
    assert set(body["versions"]) >= {"hexlab", "pinocchio", "numpy"}
    assert body["versions"]["numpy"]
    assert "lab_url" in body


def test_schema_is_the_scenario_schema(client: TestClient) -> None:
    r = client.get(f"{API}/schema")
    assert r.status_code == 200
    assert r.json() == Scenario.model_json_schema()


def test_presets_list_and_get(client: TestClient) -> None:
    listed = client.get(f"{API}/presets").json()
    assert [p["name"] for p in listed] == presets.names()
    assert all(p["description"] for p in listed)
    r = client.get(f"{API}/presets/tripod-flat")
    assert r.status_code == 200
    assert Scenario.model_validate(r.json()) == presets.load("tripod-flat")


def test_unknown_preset_is_404_naming_the_known_ones(client: TestClient) -> None:
    r = client.get(f"{API}/presets/no-such-preset")
    assert r.status_code == 404
    assert "no-such-preset" in r.json()["detail"] and "tripod-flat" in r.json()["detail"]


# ---- POST /simulate ------------------------------------------------------------------------------
def test_simulate_json_full_dynamics(client: TestClient) -> None:
    r = client.post(f"{API}/simulate", json=SMALL_PRESET)
    assert r.status_code == 200, r.text
    body = r.json()
    summary, series = body["summary"], body["series"]
    assert summary["feasible"] is True
    for key in (
        "duration_s",
        "distance_m",
        "mass_kg",
        "P_av_W",
        "energy_J",
        "E_s",
        "tau_max_Nm",
        "nesm_min_m",
        "dgsm_min",
        "mu_required_max",
        "sum_fz_N",
    ):
        assert key in summary, key
    assert len(series["t"]) == Scenario.model_validate(SMALL_PRESET).steps
    assert {"tau1_femur", "f1_z", "power_W", "q6_tibia", "nesm_m"} <= set(series)


def test_simulate_partial_scenario_takes_defaults(client: TestClient) -> None:
    r = client.post(f"{API}/simulate", params={"kinematics_only": "true"}, json=SMALL)
    assert r.status_code == 200, r.text
    body = r.json()
    assert body["summary"]["mass_kg"] == pytest.approx(6.7, abs=0.01)  # robot.payload defaults to True
    assert "tau1_femur" not in body["series"] and "q1_coxa" in body["series"]
    assert len(body["series"]["t"]) == Scenario.model_validate(SMALL).steps


def test_simulate_csv_and_parquet(client: TestClient) -> None:
    csv = client.post(f"{API}/simulate", params={"format": "csv"}, json=SMALL)
    assert csv.status_code == 200
    assert csv.headers["content-type"].startswith("text/csv")
    lines = csv.text.strip().splitlines()
    header = lines[0].split(",")
    assert header[0] == "t" and "tau1_femur" in header
    assert len(lines) == 1 + Scenario.model_validate(SMALL).steps

    pqr = client.post(f"{API}/simulate", params={"format": "parquet"}, json=SMALL)
    assert pqr.status_code == 200
    assert pqr.headers["content-type"] == "application/vnd.apache.parquet"
    table = pq.read_table(io.BytesIO(pqr.content))
    assert table.column_names == header
    assert table.num_rows == len(lines) - 1


def test_simulate_too_long_is_413_pointing_to_jobs(client: TestClient) -> None:
    assert Scenario.model_validate(TOO_LONG).steps > 4000
    r = client.post(f"{API}/simulate", json=TOO_LONG)
    assert r.status_code == 413
    assert "/jobs" in r.json()["detail"] and "4000" in r.json()["detail"]


def test_simulate_out_of_range_is_422_naming_field_value_and_limit(client: TestClient) -> None:
    r = client.post(f"{API}/simulate", json={"gait": {"duty_factor": 0.3}})
    assert r.status_code == 422
    (err,) = r.json()["detail"]
    assert err["loc"] == ["body", "gait", "duty_factor"]
    assert "gait.duty_factor = 0.3" in err["msg"] and "0.5" in err["msg"]


def test_simulate_model_validator_error_is_422_with_a_clear_message(client: TestClient) -> None:
    r = client.post(f"{API}/simulate", json={"gait": {"cycles": 1}, "motion": {"ramp_time": 5.0}})
    assert r.status_code == 422
    (err,) = r.json()["detail"]
    assert "motion.ramp_time = 5.0 s is too long" in err["msg"]
    assert not err["msg"].startswith("Value error")


@pytest.mark.parametrize(
    "body, field",
    [
        ({"gait": {"no_such_field": 1}}, "gait.no_such_field"),
        ({"terrain": {"kind": "lava"}}, "terrain.kind"),
        ({"time_step": "fast"}, "time_step"),
        ({"terrain": {"kind": "heightmap"}}, "terrain.heightmap"),
    ],
)
def test_simulate_bad_fields_are_422_naming_them(client: TestClient, body: dict[str, Any], field: str) -> None:
    r = client.post(f"{API}/simulate", json=body)
    assert r.status_code == 422
    assert any(field in e["msg"] for e in r.json()["detail"]), r.json()


@pytest.mark.parametrize("content", [b"{not json", b"[1, 2]", b"null", b""])
def test_simulate_malformed_bodies_are_422(client: TestClient, content: bytes) -> None:
    r = client.post(f"{API}/simulate", content=content, headers={"content-type": "application/json"})
    assert r.status_code == 422
    assert isinstance(r.json()["detail"], list)


def test_simulate_bad_format_is_422(client: TestClient) -> None:
    r = client.post(f"{API}/simulate", params={"format": "xlsx"}, json=SMALL)
    assert r.status_code == 422
    assert "format" in r.json()["detail"][0]["msg"]


def test_unreachable_foothold_is_422_naming_leg_and_time(client: TestClient) -> None:
    r = client.post(f"{API}/simulate", json=UNREACHABLE)
    assert r.status_code == 422
    (err,) = r.json()["detail"]
    assert err["type"] == "unreachable_foot"
    assert "leg 1" in err["msg"] and "t = 0.000 s" in err["msg"]
    assert err["ctx"]["leg"] == 1 and err["ctx"]["time"] == 0.0


def test_friction_infeasible_run_is_200_with_warnings(client: TestClient) -> None:
    body = {**SMALL, "terrain": {"slope_deg": 30.0, "mu": 0.1}}
    r = client.post(f"{API}/simulate", json=body)
    assert r.status_code == 200
    summary = r.json()["summary"]
    assert summary["feasible"] is False
    assert any("friction" in w for w in summary["warnings"])


# ---- jobs: validation, queue bound, cancellation ---------------------------------------------------
def test_job_validation_names_item_field_value_and_limit(client: TestClient) -> None:
    sweep = {"base": {"preset": "tripod-flat"}, "grid": {"gait.duty_factor": [0.5, 0.3]}}
    r = client.post(f"{API}/jobs", json=sweep)
    assert r.status_code == 422
    (err,) = r.json()["detail"]
    assert err["item"] == 1 and err["loc"] == ["body", "grid", 1, "gait", "duty_factor"]
    assert "item 1" in err["msg"] and "gait.duty_factor = 0.3" in err["msg"] and "0.5" in err["msg"]

    r = client.post(f"{API}/jobs", json={"scenarios": [SMALL, {"gait": {"cycles": 0}}]})
    assert r.status_code == 422
    (err,) = r.json()["detail"]
    assert "item 1: gait.cycles = 0" in err["msg"] and "1" in err["msg"]

    r = client.post(f"{API}/jobs", json={"base": SMALL, "grid": {"gait.no_field": [1]}})
    assert r.status_code == 422 and "gait.no_field" in r.json()["detail"][0]["msg"]

    r = client.post(f"{API}/jobs", json={"base": {"preset": "nope"}, "grid": {}})
    assert r.status_code == 422 and "tripod-flat" in r.json()["detail"][0]["msg"]

    r = client.post(f"{API}/jobs", json={"base": {"gait": {"cycles": 1}, "motion": {"ramp_time": 5}}, "grid": {}})
    assert r.status_code == 422 and "motion.ramp_time" in r.json()["detail"][0]["msg"]

    for bad in (
        {},
        {"scenarios": []},
        {"scenarios": [SMALL], "base": SMALL},
        {"grid": {"motion.speed": [0.1]}},
        {"base": SMALL, "grid": {"motion.speed": []}},
    ):
        r = client.post(f"{API}/jobs", json=bad)
        assert r.status_code == 422, (bad, r.text)


def test_job_limits_items_422_and_steps_413(tmp_path: Path) -> None:
    app = create_app(Settings(data_dir=tmp_path, max_items_per_job=4, max_job_steps=100))
    with local_client(app) as c:
        r = c.post(
            f"{API}/jobs",
            json={"base": SMALL, "grid": {"motion.speed": [0.05, 0.1, 0.15], "gait.stroke": [0.05, 0.08]}},
        )
        assert r.status_code == 422
        assert "6 points" in r.json()["detail"][0]["msg"] and "4" in r.json()["detail"][0]["msg"]
        r = c.post(f"{API}/jobs", json={"scenarios": [SMALL, {**SMALL, "time_step": 0.01}]})
        assert r.status_code == 413
        assert "item 1" in r.json()["detail"] and "100" in r.json()["detail"]


def test_queue_bound_429_and_cancel(tmp_path: Path) -> None:
    app = create_app(Settings(data_dir=tmp_path, max_queue=1, workers=1))
    with local_client(app) as c:
        app.state.runner.pause()  # hold the workers: the first job stays queued
        first = c.post(f"{API}/jobs", json={"base": SMALL, "grid": {"motion.speed": [0.05, 0.1]}})
        assert first.status_code == 202
        job = first.json()
        assert job["total"] == 2 and first.headers["location"] == f"{API}/jobs/{job['id']}"
        second = c.post(f"{API}/jobs", json={"scenarios": [SMALL]})
        assert second.status_code == 429
        assert "1" in second.json()["detail"]
        assert c.get(f"{API}/jobs/{job['id']}").json()["state"] == "queued"
        assert c.get(f"{API}/jobs/{job['id']}/items/0").status_code == 409

        cancelled = c.delete(f"{API}/jobs/{job['id']}")
        assert cancelled.status_code == 200 and cancelled.json()["state"] == "cancelled"
        app.state.runner.resume()
        third = c.post(f"{API}/jobs", json={"scenarios": [SMALL]})  # the queue has room again
        assert third.status_code == 202
        status = wait_for_job(c, third.json()["id"], timeout=30.0)
        assert status["state"] == "done"
        old = c.get(f"{API}/jobs/{job['id']}").json()
        assert old["state"] == "cancelled" and [i["state"] for i in old["items"]] == ["cancelled", "cancelled"]
        assert not list((tmp_path / "jobs" / job["id"]).glob("*.parquet"))  # pending items never ran
        assert c.delete(f"{API}/jobs/{third.json()['id']}").status_code == 409  # already done


def test_unknown_jobs_and_items_are_404(client: TestClient) -> None:
    assert client.get(f"{API}/jobs/0123456789abcdef").status_code == 404
    assert client.get(f"{API}/jobs/0123456789abcdef/results").status_code == 404
    assert client.get(f"{API}/jobs/0123456789abcdef/items/0").status_code == 404
    assert client.delete(f"{API}/jobs/0123456789abcdef").status_code == 404
    assert client.get(f"{API}/jobs").status_code == 200


# ---- a real server -------------------------------------------------------------------------------
@pytest.mark.slow
def test_real_server_health_simulate_and_clean_sigint(tmp_path: Path) -> None:
    proc, origin = start_server(tmp_path / "data", capture=True)
    base = f"{origin}{API}"
    try:
        health = httpx.get(f"{base}/health", timeout=10)
        assert health.status_code == 200 and health.json()["status"] == "ok"
        r = httpx.post(f"{base}/simulate", json=SMALL, timeout=30)
        assert r.status_code == 200
        assert r.json()["summary"]["feasible"] is True
        proc.send_signal(signal.SIGINT)
        out, _ = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
    assert proc.returncode == 0, out
    assert f"REST API: {base}" in out and "Live lab:" in out
    if importlib.util.find_spec("server.lab.app") is not None:
        assert "Live lab: http://127.0.0.1:" in out
    assert "Traceback" not in out


# ---- container files (tests/test_docker.py runs them on a real engine) ------------------------------
def test_dockerfile_and_compose_sanity() -> None:
    docker = (ROOT / "Dockerfile").read_text()
    lines = [ln.strip() for ln in docker.splitlines() if ln.strip() and not ln.strip().startswith("#")]
    assert lines[0] == "ARG BASE_IMAGE=python:3.11-slim-bookworm"  # a plain `docker compose up` pulls it
    assert [ln for ln in lines if ln.startswith("FROM ")] == [
        "FROM ${BASE_IMAGE} AS source",
        "FROM ${BASE_IMAGE} AS build",
        "FROM ${BASE_IMAGE}",
    ]
    install = (ROOT / "docker" / "install.sh").read_text()
    assert "uv sync --frozen --no-dev" in install and "--require-hashes" in install and "--extra dev" not in install
    users = [ln.split()[1] for ln in lines if ln.startswith("USER ")]
    assert users and users[-1] not in ("root", "0")
    assert "EXPOSE 8000 8080" in lines
    health = next(ln for ln in lines if ln.startswith("HEALTHCHECK"))
    assert "/api/v1/health" in docker and "curl" not in health
    snippet = docker.split('"-c", "', 1)[1].split('"]', 1)[0]
    compile(snippet, "HEALTHCHECK", "exec")  # the health probe is valid Python
    assert 'CMD ["hexlab", "serve", "--host", "0.0.0.0", "--data-dir", "/data"]' in lines
    run_stage = lines[lines.index("FROM ${BASE_IMAGE}") :]
    assert run_stage[-1] == "COPY --from=build /app /app"  # the settings before the large layer

    compose = (ROOT / "docker-compose.yml").read_text()
    assert "\nservices:\n  lab:\n" in compose
    for needle in (
        ":8000\"",
        ":8080\"",
        "hexlab-data:/data",
        "\nvolumes:\n  hexlab-data:",
        "mem_limit:",
        "BASE_IMAGE: ${HEXLAB_BASE_IMAGE:-python:3.11-slim-bookworm}",
    ):
        assert needle in compose, needle
    ignored = (ROOT / ".dockerignore").read_text().split()
    assert ".venv" in ignored and "data" in ignored and "tests" in ignored


# ---- fuzz ----------------------------------------------------------------------------------------
# The API with small limits: runs of up to 60 steps (milliseconds) are simulated or driven in MuJoCo,
# longer ones answer 413 at once (the coverage phase sends /vp some 1,400 cases, the boundaries of
# its query ranges combined: at 400 steps they took 390 s); jobs are accepted (at most 2) but never
# run, the runner being paused.
# Built at import time: schemathesis' fixture loader (schemathesis.pytest.from_fixture) fails on
# pytest 9 ('Function' object has no attribute '_nodeid').
_FUZZ_DIR = tempfile.mkdtemp(prefix="hexlab-fuzz-")
atexit.register(shutil.rmtree, _FUZZ_DIR, ignore_errors=True)
_fuzz_app = create_app(
    Settings(
        data_dir=Path(_FUZZ_DIR),
        max_sync_steps=60,
        max_job_steps=60,
        max_items_per_job=3,
        max_queue=2,
        workers=1,
        allowed_hosts=("127.0.0.1", "testserver"),
    )
)  # schemathesis' ASGI host
_fuzz_app.state.runner.pause()
fuzz = schemathesis.openapi.from_asgi(f"{API}/openapi.json", _fuzz_app)


@pytest.mark.slow
@fuzz.parametrize()
@settings(max_examples=15, deadline=None, database=None, derandomize=True, suppress_health_check=list(HealthCheck))
def test_fuzz_no_server_errors(case: Any) -> None:
    case.call_and_validate(checks=[not_a_server_error])
