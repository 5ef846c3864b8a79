"""Parameter sweeps: a base scenario × a grid of dotted paths to values.

The grid is the cartesian product in row-major order (the last path varies fastest), as for the
REST API's jobs. A point whose footholds are out of reach gets its error in the table and the
other points still run.
"""

from __future__ import annotations

import itertools
import multiprocessing
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

from hexlab.errors import require
from hexlab.kinematics import UnreachableFootError
from hexlab.scenario import Scenario
from hexlab.simulate import simulate
from hexlab.tables import flatten_summary

if TYPE_CHECKING:
    import pandas as pd


def grid_points(grid: dict[str, list[Any]]) -> list[dict[str, Any]]:
    """Every point of ``grid`` as ``{path: value}``, row-major (the last path varies fastest)."""
    return [dict(zip(grid, combo)) for combo in itertools.product(*grid.values())]


@dataclass(frozen=True)
class SweepRow:
    """One point of a sweep: its grid values, its summary or the error that stopped it."""

    point: dict[str, Any]
    summary: dict[str, Any] | None
    error: str | None


def sweep_scenarios(base: Scenario, grid: dict[str, list[Any]]) -> list[tuple[dict[str, Any], Scenario]]:
    """The scenario of every grid point; raises ``KeyError`` (unknown path) or pydantic's
    ``ValidationError`` (a value out of range) before anything runs."""
    return [(point, base.with_overrides(point) if point else base) for point in grid_points(grid)]


def run_sweep(points: list[tuple[dict[str, Any], Scenario]], *, kinematics_only: bool = False,
              workers: int = 1) -> list[SweepRow]:
    """Run the points of :func:`sweep_scenarios`, in ``workers`` processes (forkserver) when more
    than one; unreachable points are kept as rows with their error. Rows come in grid order."""
    scenarios = [scenario for _, scenario in points]
    if workers > 1 and len(points) > 1:
        context = multiprocessing.get_context("forkserver")
        with ProcessPoolExecutor(min(workers, len(points)), mp_context=context) as pool:
            outcomes = list(pool.map(_run_point, scenarios, [kinematics_only] * len(points)))
    else:
        outcomes = [_run_point(scenario, kinematics_only) for scenario in scenarios]
    return [SweepRow(point, summary, error) for (point, _), (summary, error) in zip(points, outcomes)]


def _run_point(scenario: Scenario, kinematics_only: bool) -> tuple[dict[str, Any] | None, str | None]:
    """One point: ``(summary, None)``, or ``(None, message)`` when a foothold is out of reach."""
    try:
        return simulate(scenario, kinematics_only=kinematics_only).summary, None
    except UnreachableFootError as err:
        return None, str(err)


@dataclass(frozen=True)
class SweepTable:
    """A sweep's table: ``columns`` (swept paths, scalar summary keys, ``error``) and ``rows``."""

    columns: list[str]
    rows: list[dict[str, Any]]

    def to_pandas(self) -> pd.DataFrame:
        """The table as a pandas DataFrame, one row per grid point, string columns kept as strings."""
        pandas = require("pandas", "SweepTable.to_pandas", "report")
        frame = pandas.DataFrame(self.rows, columns=self.columns)
        for column in ("warnings", "error", "regeneration", "friction_model", "name"):
            if column in frame:
                frame[column] = frame[column].fillna("").astype(str)
        return frame


def sweep_table(rows: list[SweepRow], swept: list[str]) -> tuple[list[str], list[dict[str, Any]]]:
    """Columns (swept paths, the scalar summary keys, ``error``) and one dict per row."""
    columns = list(swept)
    table = []
    for row in rows:
        flat = flatten_summary(row.summary or {})
        columns += [key for key in flat if key not in columns]
        table.append({**row.point, **flat, "error": row.error})
    columns.append("error")
    return columns, table
