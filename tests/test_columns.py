"""Every series column and summary key is defined once (hexlab.columns) and documented."""

from __future__ import annotations

import csv
import io
import json
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest

from hexlab import presets
from hexlab.columns import SERIES, SUMMARY, describe, markdown
from hexlab.simulate import simulate

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def runs():
    scenario = presets.load("tripod-flat").with_overrides({"gait.cycles": 1})
    return simulate(scenario), simulate(scenario, kinematics_only=True)


def test_docs_columns_md_is_generated_from_the_registry() -> None:
    assert (ROOT / "docs" / "columns.md").read_text() == markdown(), (
        "docs/columns.md is stale: run .venv/bin/hexlab columns > docs/columns.md"
    )


def test_every_column_and_key_of_a_run_is_defined_and_every_definition_is_used(runs) -> None:
    full, kinematic = runs
    defined = {name for column in SERIES for name in column.expand()}
    assert set(full.series) == defined
    assert set(kinematic.series) <= defined
    keys = {c.name for c in SUMMARY}
    assert set(full.summary) == keys
    assert set(kinematic.summary) <= keys
    assert describe("tau4_femur").unit == "N·m" and describe("f2_z").frame == "G0"
    with pytest.raises(ValueError, match="f7_z"):
        describe("f7_z")


def test_parquet_carries_units_and_the_scenario(runs) -> None:
    full, _ = runs
    table = pq.read_table(io.BytesIO(full.to_parquet()))
    assert table.schema.field("qd3_tibia").metadata[b"unit"] == b"rad/s"
    assert table.schema.field("t").metadata[b"unit"] == b"s"
    meta = table.schema.metadata
    assert json.loads(meta[b"scenario"]) == json.loads(full.scenario.model_dump_json())
    assert json.loads(meta[b"summary"])["P_av_W"] == pytest.approx(full.summary["P_av_W"])
    np.testing.assert_array_equal(table.column("f1_z").to_numpy(), full.series["f1_z"])


def test_to_pandas_keeps_units(runs) -> None:
    pytest.importorskip("pandas")
    full, _ = runs
    frame = full.to_pandas()
    assert list(frame.columns) == list(full.series) and len(frame) == full.steps
    assert frame.attrs["units"]["power_W"] == "W"


def test_the_rest_api_serves_the_registry(client) -> None:
    """GET /api/v1/columns is the registry (the same entries docs/columns.md is written from), and
    every column of a /simulate series and every key of its summary is in it."""
    from hexlab.columns import VP_REPORT, VP_SERIES

    r = client.get("/api/v1/columns")
    assert r.status_code == 200
    served = r.json()
    for key, table in (("series", SERIES), ("summary", SUMMARY), ("vp_series", VP_SERIES), ("vp_report", VP_REPORT)):
        assert [(e["name"], e["unit"], e["frame"], e["meaning"]) for e in served[key]] == [
            (c.name, c.unit, c.frame, c.meaning) for c in table
        ], key
    for entry in served["series"]:
        if "{i}" in entry["name"]:
            assert len(entry["names"]) in (6, 18) and all("{" not in n for n in entry["names"])
    run = client.post("/api/v1/simulate", json={"time_step": 0.05, "gait": {"cycles": 1}}).json()
    names = {n for entry in served["series"] for n in entry["names"]}
    assert set(run["series"]) <= names and len(run["series"]) == len(names)
    assert set(run["summary"]) <= {e["name"] for e in served["summary"]}
    assert next(e for e in served["series"] if "f1_z" in e["names"])["unit"] == "N"


def test_missing_values_are_written_as_the_reference_page_says() -> None:
    """docs/columns.md: a value that does not exist is NaN (``nan`` in CSV, null in JSON), the
    margins of a support of fewer than three feet −∞ (``-inf``, null). A gait with four legs in
    swing at once leaves two feet down: there every margin is −∞; where no μ helps (those steps
    tip) ``mu_required`` is NaN."""
    scenario = presets.load("tripod-flat").with_overrides(
        {"gait.phase_offsets": [0, 0, 0, 0, 0.5, 0.5], "gait.cycles": 1, "time_step": 0.04}
    )
    result = simulate(scenario)
    s = result.series
    two = sum(np.asarray(s[f"contact{i}"]) for i in range(1, 7)) < 3
    assert 0 < two.sum() < len(two)
    margins = ["ssm_m", "nesm_m", "dgsm", "zmp_margin_m"]
    for name in margins:
        assert np.all(np.asarray(s[name])[two] == -np.inf) and np.isfinite(np.asarray(s[name])[~two]).all(), name
    no_mu = np.isnan(np.asarray(s["mu_required"]))
    assert no_mu.any()
    rows = list(csv.DictReader(io.StringIO(result.to_csv())))
    for name in margins:
        assert {row[name] for row, down in zip(rows, two) if down} == {"-inf"}
    assert {row["mu_required"] for row, missing in zip(rows, no_mu) if missing} == {"nan"}
    data = json.loads(json.dumps(result.to_json(), allow_nan=False))
    assert all(data["series"]["ssm_m"][k] is None for k in np.flatnonzero(two))
    assert all(data["series"]["mu_required"][k] is None for k in np.flatnonzero(no_mu))
