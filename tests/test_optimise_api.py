"""The REST job kind ``optimise``: progress in evaluations with the best so far, the evaluations
table and the best scenario as results, 422 naming the field for bad input, cancel, restart."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from fastapi.testclient import TestClient

from hexlab.scenario import Scenario
from server.rest.api import create_app
from server.rest.settings import Settings
from tests.conftest import local_client
from tests.servers import API, wait_for_job

BODY: dict[str, Any] = {
    "kind": "optimise",
    "base": {"preset": "tripod-flat", "overrides": {"gait.cycles": 2, "time_step": 0.05, "motion.ramp_time": 0.2}},
    "vary": ["gait.duty_factor=0.5:0.9:0.1", "gait.stroke=0.04:0.14"],
    "objective": ["E_s"],
    "constraints": ["nesm_min_m>=0.005"],
    "budget": 6,
    "seed": 3,
}


@pytest.fixture(scope="module")
def data_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return tmp_path_factory.mktemp("optimise-data")


@pytest.fixture(scope="module")
def client(data_dir: Path) -> Iterator[TestClient]:
    with local_client(create_app(Settings(data_dir=data_dir, workers=1))) as c:
        yield c


def test_an_optimise_job_reports_progress_and_gives_the_table_and_the_best_scenario(client: TestClient) -> None:
    accepted = client.post(f"{API}/jobs", json=BODY)
    assert accepted.status_code == 202 and accepted.json()["total"] == 6
    job = accepted.json()["id"]
    assert accepted.headers["Location"] == f"{API}/jobs/{job}"
    seen = wait_for_job(client, job, until=lambda s: s["progress"]["done"] >= 1)
    assert seen["kind"] == "optimise" and seen["progress"]["total"] == 6
    status = wait_for_job(client, job, timeout=120)
    assert status["state"] == "done" and status["progress"]["done"] == 6
    assert status["swept"] == ["gait.duty_factor", "gait.stroke"] and status["constraints"] == ["nesm_min_m>=0.005"]
    table = client.get(f"{API}/jobs/{job}/results").json()
    assert len(table["rows"]) == 6 and {"trial", "gait.stroke", "E_s", "feasible", "reason"} <= set(table["columns"])
    ok = [row for row in table["rows"] if row["feasible"]]
    best = status["best"]
    assert best["values"]["E_s"] == pytest.approx(min(row["E_s"] for row in ok), rel=1e-9)
    assert status["progress"]["failed"] == 6 - len(ok)
    scenario = Scenario.model_validate(client.get(f"{API}/jobs/{job}/best").json())
    assert scenario.gait.stroke == pytest.approx(best["params"]["gait.stroke"])
    csv_text = client.get(f"{API}/jobs/{job}/results", params={"format": "csv"}).text
    assert csv_text.splitlines()[0].startswith("trial,gait.duty_factor,gait.stroke,E_s")
    assert client.delete(f"{API}/jobs/{job}").status_code == 409  # it has ended


@pytest.mark.parametrize(
    ("change", "loc", "message"),
    [
        (
            {"vary": ["gait.duty_factor=0.3:0.9"]},
            ["body", "vary", "0"],
            "low 0.3 is outside the field's range [0.5, 0.9]",
        ),
        ({"objective": ["speed"]}, ["body", "objective", "0"], "not a numeric summary key"),
        ({"constraints": ["feasible", "nesm>1"]}, ["body", "constraints", "1"], "expected feasible, KEY>=VALUE"),
        ({"budget": 201}, ["body", "budget"], "more than the limit 200 evaluations"),
        ({"budget": 1}, ["body", "budget"], "greater than or equal to 2"),
        ({"base": {"preset": "nowhere"}}, ["body", "base", "preset"], "nowhere"),
    ],
)
def test_bad_optimise_bodies_are_422_naming_the_field(
    client: TestClient, change: dict[str, Any], loc: list[str], message: str
) -> None:
    answer = client.post(f"{API}/jobs", json={**BODY, **change})
    assert answer.status_code == 422, answer.text
    entry = answer.json()["detail"][0]
    assert entry["loc"] == loc and message in entry["msg"], entry


def test_a_running_optimisation_can_be_cancelled_and_a_restart_marks_it_interrupted(data_dir: Path) -> None:
    with local_client(create_app(Settings(data_dir=data_dir, workers=1))) as c:
        job = c.post(f"{API}/jobs", json={**BODY, "budget": 100}).json()["id"]
        wait_for_job(c, job, until=lambda s: s["progress"]["done"] >= 1)
        assert c.delete(f"{API}/jobs/{job}").json()["state"] == "cancelled"
        status = wait_for_job(c, job)
        assert status["state"] == "cancelled" and 1 <= status["progress"]["done"] < 100
        assert status["note"].startswith("cancelled after")
    status_file = data_dir / "optimise" / job / "status.json"
    status_file.write_text(status_file.read_text().replace('"state": "cancelled"', '"state": "running"'))
    with local_client(create_app(Settings(data_dir=data_dir, workers=1))) as c:
        again = c.get(f"{API}/jobs/{job}").json()
        assert again["state"] == "interrupted" and "the server stopped after" in again["note"]
        assert len(c.get(f"{API}/jobs/{job}/results").json()["rows"]) == status["progress"]["done"]
