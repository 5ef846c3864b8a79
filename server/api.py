"""The REST API of hexlab under ``/api/v1``: schema, presets, one-shot runs and batch jobs.

``create_app(settings)`` builds the FastAPI app. Synchronous runs (``POST /simulate``) execute in
the thread pool, bounded by ``Settings.max_sync_steps``; anything larger goes through ``/jobs``,
which runs its items in worker processes and keeps them in a durable store (:mod:`server.jobs`).
Errors: bad input is 422 with ``{"detail": [{"loc", "msg", "type", ...}]}`` whose ``msg`` names the
field path, the value and the limit; an unreachable foothold is 422 naming the leg and the time;
too large a request is 413, a full queue 429. No input yields a 500 with a traceback.
"""

from __future__ import annotations

import json
import logging
import math
import os
import re
import threading
import uuid
from contextlib import asynccontextmanager
from importlib import metadata
from pathlib import Path
from typing import Any, AsyncIterator, Literal

import numpy as np
from fastapi import APIRouter, Body, FastAPI, HTTPException, Path as PathParam, Query, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import FileResponse, JSONResponse, Response
from pydantic import BaseModel, ConfigDict, Field, ValidationError
from starlette.concurrency import run_in_threadpool

from hexlab import presets
from hexlab.results import Result
from hexlab.scenario import Scenario
from hexlab.sweep import grid_points
from hexlab.tables import table_csv, table_parquet
from server.jobs import JOB_STATES, JobRunner, JobStore, QueueFull
from server.settings import Settings

log = logging.getLogger("hexlab.server.api")

PREFIX = "/api/v1"
PARQUET = "application/vnd.apache.parquet"
CSV = "text/csv"
Format = Literal["json", "csv", "parquet"]
JobState = Literal["queued", "running", "done", "failed", "cancelled", "interrupted"]
assert set(JobState.__args__) == set(JOB_STATES)  # type: ignore[attr-defined]


# ---- response and request models ----------------------------------------------------------------
class PresetInfo(BaseModel):
    name: str
    description: str


class Health(BaseModel):
    status: Literal["ok"]
    versions: dict[str, str | None]
    lab_url: str | None
    jobs: dict[str, int]
    limits: dict[str, int]


class Progress(BaseModel):
    done: int = Field(description="items finished with a result")
    failed: int = Field(description="items that ended with an error")
    total: int = Field(description="items in the job")


class ItemStatus(BaseModel):
    k: int
    state: Literal["queued", "running", "done", "failed", "cancelled", "interrupted"]
    point: dict[str, Any] = Field(description="the swept values of this item, by dotted path")
    summary: dict[str, Any] | None
    error: str | None


class JobInfo(BaseModel):
    id: str
    state: JobState
    progress: Progress
    created: float
    started: float | None
    finished: float | None
    kinematics_only: bool
    vp: bool = Field(False, description="each item also ran the virtual prototype (MuJoCo)")
    swept: list[str]
    note: str | None = Field(description="why the job ended early (cancelled, interrupted: how many items finished)")


class JobStatus(JobInfo):
    items: list[ItemStatus]


class JobList(BaseModel):
    jobs: list[JobInfo]


class JobAccepted(BaseModel):
    id: str
    total: int
    state: JobState
    url: str


class JobRequest(BaseModel):
    """A batch: either ``scenarios`` (a list), or a sweep ``base`` × ``grid`` (cartesian product)."""

    model_config = ConfigDict(extra="forbid", json_schema_extra={"examples": [
        {"base": {"preset": "tripod-flat"}, "grid": {"motion.speed": [0.05, 0.1], "gait.duty_factor": [0.5, 0.75]}},
        {"scenarios": [{"gait": {"cycles": 1}}, {"gait": {"cycles": 1, "duty_factor": 0.75}}]},
    ]})

    scenarios: list[Scenario] | None = Field(None, description="the items, each a (partial) scenario")
    base: dict[str, Any] | None = Field(
        None, description='sweep base: a (partial) scenario, or {"preset": NAME} with optional '
                          '"overrides": {dotted.path: value}')
    grid: dict[str, list[Any]] | None = Field(
        None, description="sweep axes: dotted path → values; one item per point of the cartesian product")
    kinematics_only: bool = Field(False, description="skip the inverse dynamics, QP and energy")
    vp: bool = Field(False, description="also run the virtual prototype (MuJoCo) for every item: its report "
                                        "goes into the item's summary under 'vp', its columns (vp_f1_z, …) "
                                        "into the item's series")


class VpResponse(BaseModel):
    report: dict[str, Any] = Field(description="mass_kg, vp_mass_kg, sum_fz_mean_rel, … (docs/api.md)")
    headline: str = Field(description="the report in one line: agrees, or tips at t = …")
    summary: dict[str, Any] = Field(description="hexlab's summary of the same run")


VP_SYNC_MAX_S = 30.0
"""Longest plan (s) that POST /vp simulates while the client waits; longer ones go through /jobs."""


SERIES_RESPONSES: dict[int | str, dict[str, Any]] = {
    200: {
        "description": "the series: JSON (default), CSV or Parquet (`format`)",
        "content": {
            "application/json": {"schema": {"type": "object"}},
            CSV: {"schema": {"type": "string"}},
            PARQUET: {"schema": {"type": "string", "format": "binary"}},
        },
    }
}


def _err(status: int, description: str) -> dict[int | str, dict[str, Any]]:
    return {status: {"description": description}}


# ---- error formatting ---------------------------------------------------------------------------
def _shown(value: Any) -> str:
    if isinstance(value, (bool, int, float, str)) or value is None:
        text = json.dumps(value) if not (isinstance(value, float) and not math.isfinite(value)) else str(value)
        return text if len(text) <= 80 else text[:77] + "…"
    return "…"


def describe_error(error: dict[str, Any], skip: int = 0) -> str:
    """``path = value: message`` for one pydantic error (``loc`` minus its first ``skip`` parts)."""
    loc = [str(p) for p in error.get("loc", ())[skip:]]
    msg = str(error.get("msg", "invalid")).removeprefix("Value error, ").removeprefix("Assertion failed, ")
    if not loc:
        return msg
    shown = _shown(error.get("input"))
    if shown == "…":  # a section or a whole object: its validator's message says what is wrong
        return f"{'.'.join(loc)}: {msg}"
    return f"{'.'.join(loc)} = {shown}: {msg}"


def _safe_ctx(ctx: Any) -> dict[str, Any] | None:
    if not isinstance(ctx, dict):
        return None
    return {str(k): (v if isinstance(v, (bool, int, float, str)) or v is None else str(v)) for k, v in ctx.items()
            if k != "error"}  # a validator's error is already the message


def _error_entry(error: dict[str, Any], loc: list[Any], msg: str, **extra: Any) -> dict[str, Any]:
    entry: dict[str, Any] = {"loc": loc, "msg": msg, "type": error.get("type", "value_error")}
    value = error.get("input")
    if (isinstance(value, (bool, int)) or value is None or (isinstance(value, str) and len(value) <= 200)
            or (isinstance(value, float) and math.isfinite(value))):
        entry["input"] = value
    ctx = _safe_ctx(error.get("ctx"))
    if ctx:
        entry["ctx"] = ctx
    entry.update(extra)
    return entry


def format_request_errors(errors: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """FastAPI's request errors with messages that name the field path, value and limit."""
    out = []
    for e in errors:
        loc = list(e.get("loc", ()))
        if len(loc) >= 3 and loc[0] == "body" and loc[1] == "scenarios" and isinstance(loc[2], int):
            out.append(_error_entry(e, loc, f"item {loc[2]}: {describe_error(e, skip=3)}", item=loc[2]))
        elif loc and loc[0] == "body":
            out.append(_error_entry(e, loc, describe_error(e, skip=1)))
        elif loc and loc[0] in ("query", "path"):
            out.append(_error_entry(e, loc, f"{loc[0]} parameter {describe_error(e, skip=1)}"))
        else:
            out.append(_error_entry(e, loc, describe_error(e)))
    return out


def _validation_detail(err: ValidationError, prefix: list[Any], label: str = "", **extra: Any) -> list[dict[str, Any]]:
    return [_error_entry(e, [*prefix, *e["loc"]], f"{label}{describe_error(e)}", **extra)
            for e in err.errors(include_url=False)]


def _unprocessable(detail: list[dict[str, Any]]) -> HTTPException:
    return HTTPException(status_code=422, detail=detail[:100])


# ---- helpers ------------------------------------------------------------------------------------
def _versions() -> dict[str, str | None]:
    out: dict[str, str | None] = {}
    for key, dist in (("hexlab", "hexlab"), ("pinocchio", "pin"), ("numpy", "numpy")):
        try:
            out[key] = metadata.version(dist)
        except metadata.PackageNotFoundError:
            out[key] = None
    if out["numpy"] is None:
        out["numpy"] = np.__version__
    return out


def _series_response(result: Result, fmt: str, stem: str) -> Response:
    if fmt == "csv":
        return Response(result.to_csv(), media_type=CSV,
                        headers={"Content-Disposition": f'attachment; filename="{stem}.csv"'})
    if fmt == "parquet":
        return Response(result.to_parquet(), media_type=PARQUET,
                        headers={"Content-Disposition": f'attachment; filename="{stem}.parquet"'})
    return JSONResponse(result.to_json())


def create_app(settings: Settings | None = None) -> FastAPI:
    """The REST app for ``settings`` (default: data in ``$HEXLAB_DATA_DIR`` or ``./data``)."""
    if settings is None:
        settings = Settings(data_dir=Path(os.environ.get("HEXLAB_DATA_DIR", "data")))
    store = JobStore(settings.data_dir)
    runner = JobRunner(store, workers=settings.workers, start_method=settings.start_method,
                       shutdown_grace_s=settings.shutdown_grace_s)
    sync_slots = threading.BoundedSemaphore(settings.sync_concurrency)

    @asynccontextmanager
    async def lifespan(app: FastAPI) -> AsyncIterator[None]:
        runner.start()
        try:
            yield
        finally:
            await run_in_threadpool(runner.stop)

    app = FastAPI(
        title="hexlab REST API",
        version=_versions()["hexlab"] or "0",
        description=__doc__,
        openapi_url=f"{PREFIX}/openapi.json",
        docs_url=f"{PREFIX}/docs",
        redoc_url=None,
        lifespan=lifespan,
    )
    app.state.settings = settings
    app.state.store = store
    app.state.runner = runner

    @app.exception_handler(RequestValidationError)
    async def _on_request_error(request: Request, exc: RequestValidationError) -> JSONResponse:
        return JSONResponse(status_code=422, content={"detail": format_request_errors(list(exc.errors())[:100])})

    @app.exception_handler(Exception)
    async def _on_error(request: Request, exc: Exception) -> JSONResponse:  # last resort
        ref = uuid.uuid4().hex[:12]
        log.error("unhandled error %s in %s %s", ref, request.method, request.url.path, exc_info=exc)
        return JSONResponse(status_code=500, content={"detail": f"internal error (reference {ref}); it has been logged"})

    api = APIRouter(prefix=PREFIX)

    # ---- info ---------------------------------------------------------------------------------
    @api.get("/health", response_model=Health, summary="server status, versions and the live lab's URL")
    def health() -> dict[str, Any]:
        return {
            "status": "ok",
            "versions": _versions(),
            "lab_url": settings.lab_url,
            "jobs": {"active": store.active_count(), "max_queue": settings.max_queue, "workers": settings.workers,
                     "items_in_flight": runner.busy},
            "limits": {"max_sync_steps": settings.max_sync_steps, "max_job_steps": settings.max_job_steps,
                       "max_items_per_job": settings.max_items_per_job},
        }

    @api.get("/schema", summary="the scenario JSON schema (units, ranges, defaults)")
    def schema() -> dict[str, Any]:
        return Scenario.model_json_schema()

    @api.get("/presets", response_model=list[PresetInfo], summary="preset names and descriptions")
    def list_presets() -> list[dict[str, str]]:
        return [{"name": n, "description": presets.load(n).description} for n in presets.names()]

    @api.get("/presets/{name}", summary="one preset's full scenario", responses=_err(404, "no such preset"))
    def get_preset(name: str = PathParam(max_length=200)) -> dict[str, Any]:
        try:
            scenario = presets.load(name)
        except KeyError as err:
            raise HTTPException(404, detail=str(err.args[0])) from None
        return scenario.model_dump(mode="json")

    # ---- one run ------------------------------------------------------------------------------
    @api.post("/simulate", summary="run one (partial) scenario and return summary and series",
              responses={**SERIES_RESPONSES, **_err(413, "too many time steps: use /jobs"),
                         **_err(422, "invalid scenario, or an unreachable foothold")})
    def simulate_one(
        scenario: Scenario = Body(description="a scenario; missing fields take their defaults"),
        fmt: Format = Query("json", alias="format", description="json: {summary, series, scenario}; csv/parquet: the series"),
        kinematics_only: bool = Query(False, description="skip the inverse dynamics, QP and energy"),
    ) -> Response:
        steps = scenario.steps
        if steps > settings.max_sync_steps:
            raise HTTPException(413, detail=(
                f"the run has {steps} time steps, more than the limit {settings.max_sync_steps} of POST "
                f"{PREFIX}/simulate: submit it as a job with POST {PREFIX}/jobs (up to "
                f"{settings.max_job_steps} steps per item), or raise time_step / lower gait.cycles"))
        with sync_slots:
            result = _run(scenario, kinematics_only)
        return _series_response(result, fmt, _stem(scenario))

    def _stem(scenario: Scenario) -> str:
        """A file name stem from the scenario's name."""
        return re.sub(r"[^A-Za-z0-9_.-]+", "_", scenario.name)[:60].strip("._") or "series"

    def _run(scenario: Scenario, kinematics_only: bool) -> Result:
        from hexlab.kinematics import UnreachableFootError
        from hexlab.simulate import simulate

        try:
            return simulate(scenario, kinematics_only=kinematics_only)
        except UnreachableFootError as err:
            raise _unprocessable([{"loc": ["body"], "msg": str(err), "type": "unreachable_foot",
                                   "ctx": {"leg": err.leg, "time": err.time}}]) from None
        except ValueError as err:  # the engine rejects an inconsistent input
            log.warning("scenario rejected by the engine: %s", err, exc_info=True)
            raise _unprocessable([{"loc": ["body"], "msg": f"the scenario cannot be simulated: {err}",
                                   "type": "engine_rejected"}]) from None

    # ---- the virtual prototype -----------------------------------------------------------------
    @api.post("/vp", summary="drive a scenario's plan in MuJoCo and report how well it agrees with hexlab",
              response_model=VpResponse,
              responses={**SERIES_RESPONSES, **_err(413, "too long a run: submit it as a job with vp: true"),
                         **_err(422, "invalid scenario or settings, an unreachable foothold, a diverging simulation"),
                         **_err(501, "MuJoCo is not installed on this server")})
    def vp_one(
        scenario: Scenario = Body(description="a scenario; missing fields take their defaults"),
        fmt: Format = Query("json", alias="format", description="json: {report, headline, summary}; csv/parquet: "
                                                                "hexlab's series with MuJoCo's beside it"),
        kp: float | None = Query(None, description="servo stiffness (N·m/rad, default 300)"),
        kv: float | None = Query(None, description="servo damping (N·m·s/rad, default 3)"),
        timestep: float | None = Query(None, description="MuJoCo step (s, default 0.001)"),
    ) -> Response:
        from hexlab.mjcf import VpSettings

        if scenario.steps > settings.max_sync_steps or scenario.duration > VP_SYNC_MAX_S:
            raise HTTPException(413, detail=(
                f"the run lasts {scenario.duration:.1f} s in {scenario.steps} time steps, more than POST {PREFIX}/vp "
                f"simulates at once ({VP_SYNC_MAX_S:g} s, {settings.max_sync_steps} steps): submit it with POST "
                f"{PREFIX}/jobs and \"vp\": true"))
        given = {k: v for k, v in (("kp", kp), ("kv", kv), ("timestep", timestep)) if v is not None}
        try:
            vp_settings = VpSettings(**given)
        except ValueError as err:
            raise _unprocessable([{"loc": ["query"], "msg": f"virtual prototype settings: {err}",
                                   "type": "value_error"}]) from None
        with sync_slots:
            result = _run(scenario, False)
            run = _run_vp(scenario, result, vp_settings)
        if fmt != "json":
            return _series_response(run.combined(), fmt, f"vp-{_stem(scenario)}")
        from hexlab.vp import headline

        return JSONResponse({"report": run.report, "headline": headline(run.report), "summary": result.summary})

    def _run_vp(scenario: Scenario, result: Result, vp_settings: Any) -> Any:
        try:
            from hexlab.vp import VpError, run_vp
        except ImportError as err:
            raise HTTPException(501, detail=f"the virtual prototype needs MuJoCo, missing on this server ({err})") from None
        try:
            return run_vp(scenario, vp_settings, result=result)
        except VpError as err:
            raise _unprocessable([{"loc": ["body"], "msg": f"the virtual prototype cannot run: {err}",
                                   "type": "vp_failed"}]) from None

    # ---- jobs ---------------------------------------------------------------------------------
    @api.post("/jobs", status_code=202, response_model=JobAccepted,
              summary="submit a batch or a sweep; runs in worker processes",
              responses={**_err(413, "a scenario has too many time steps"),
                         **_err(422, "invalid batch: names the item, field, value and limit"),
                         **_err(429, "too many jobs queued or running")})
    def submit_job(request: JobRequest, response: Response) -> dict[str, Any]:
        scenarios, points, swept = _expand(request)
        if request.vp and request.kinematics_only:
            raise _unprocessable([{"loc": ["body", "vp"], "type": "value_error",
                                   "msg": "vp = true needs the inverse dynamics: kinematics_only must be false"}])
        for k, s in enumerate(scenarios):
            if s.steps > settings.max_job_steps:
                raise HTTPException(413, detail=(
                    f"item {k} has {s.steps} time steps, more than the limit {settings.max_job_steps} of this "
                    "server per job item: raise time_step or lower gait.cycles"))
        try:
            job_id = store.create(scenarios, points, swept, request.kinematics_only, settings.max_queue, vp=request.vp)
        except QueueFull as err:
            raise HTTPException(429, detail=f"{err}; retry when a job has finished", headers={"Retry-After": "5"}) from None
        runner.submit(job_id)
        url = f"{PREFIX}/jobs/{job_id}"
        response.headers["Location"] = url
        return {"id": job_id, "total": len(scenarios), "state": "queued", "url": url}

    def _expand(request: JobRequest) -> tuple[list[Scenario], list[dict[str, Any]], list[str]]:
        limit = settings.max_items_per_job
        if request.scenarios is not None:
            if request.base is not None or request.grid is not None:
                raise _unprocessable([{"loc": ["body"], "type": "value_error",
                                       "msg": "give either scenarios, or base and grid, not both"}])
            if not request.scenarios:
                raise _unprocessable([{"loc": ["body", "scenarios"], "type": "too_short",
                                       "msg": "scenarios = []: give at least one scenario"}])
            if len(request.scenarios) > limit:
                raise _unprocessable([{"loc": ["body", "scenarios"], "type": "too_long", "ctx": {"max_length": limit},
                                       "msg": f"scenarios has {len(request.scenarios)} items, more than the limit "
                                              f"{limit} per job: split the batch"}])
            return list(request.scenarios), [{} for _ in request.scenarios], []
        if request.base is None:
            raise _unprocessable([{"loc": ["body"], "type": "missing",
                                   "msg": "give scenarios (a list), or a sweep: base (a scenario or {\"preset\": NAME}) and grid"}])
        base = _base_scenario(request.base)
        grid = request.grid or {}
        errors = []
        for path, values in grid.items():
            if not values:
                errors.append({"loc": ["body", "grid", path], "type": "too_short",
                               "msg": f"grid.{path} = []: give at least one value"})
                continue
            try:
                base.with_overrides({path: values[0]})
            except KeyError as err:
                errors.append({"loc": ["body", "grid", path], "type": "unknown_field", "msg": f"grid: {err.args[0]}"})
            except ValidationError:
                pass  # reported per item below
        if errors:
            raise _unprocessable(errors)
        total = math.prod(len(v) for v in grid.values())
        if total > limit:
            raise _unprocessable([{"loc": ["body", "grid"], "type": "too_long", "ctx": {"max_length": limit},
                                   "msg": f"the grid has {total} points ({' × '.join(str(len(v)) for v in grid.values())}), "
                                          f"more than the limit {limit} per job: use fewer values"}])
        swept = list(grid)
        scenarios, points = [], []
        for k, point in enumerate(grid_points(grid)):
            try:
                scenarios.append(base.with_overrides(point) if point else base)
            except ValidationError as err:
                where = ", ".join(f"{p} = {_shown(v)}" for p, v in point.items())
                errors += _validation_detail(err, ["body", "grid", k], f"item {k} ({where}): ", item=k)
            points.append(point)
        if errors:
            raise _unprocessable(errors)
        return scenarios, points, swept

    def _base_scenario(base: dict[str, Any]) -> Scenario:
        if "preset" in base:
            extra = set(base) - {"preset", "overrides"}
            if extra:
                raise _unprocessable([{"loc": ["body", "base", sorted(extra)[0]], "type": "extra_forbidden",
                                       "msg": f"base with a preset takes only 'preset' and 'overrides', not {', '.join(sorted(extra))}"}])
            name, overrides = base["preset"], base.get("overrides") or {}
            if not isinstance(name, str) or not isinstance(overrides, dict):
                raise _unprocessable([{"loc": ["body", "base"], "type": "type_error",
                                       "msg": "base.preset must be a name and base.overrides an object {dotted.path: value}"}])
            try:
                scenario = presets.load(name)
            except KeyError as err:
                raise _unprocessable([{"loc": ["body", "base", "preset"], "type": "unknown_preset", "input": name,
                                       "msg": str(err.args[0])}]) from None
            try:
                return scenario.with_overrides(overrides) if overrides else scenario
            except KeyError as err:
                raise _unprocessable([{"loc": ["body", "base", "overrides"], "type": "unknown_field",
                                       "msg": f"base.overrides: {err.args[0]}"}]) from None
            except ValidationError as err:
                raise _unprocessable(_validation_detail(err, ["body", "base", "overrides"], "base: ")) from None
        try:
            return Scenario.model_validate(base)
        except ValidationError as err:
            raise _unprocessable(_validation_detail(err, ["body", "base"], "base: ")) from None

    @api.get("/jobs", response_model=JobList, summary="recent jobs, newest first")
    def list_jobs(limit: int = Query(100, ge=1, le=1000)) -> dict[str, Any]:
        return {"jobs": store.jobs(limit)}

    def _job_or_404(job_id: str, items: bool = True) -> dict[str, Any]:
        job = store.job(job_id, items=items)
        if job is None:
            raise HTTPException(404, detail=f"no job {job_id!r}")
        return job

    @api.get("/jobs/{job_id}", response_model=JobStatus, responses=_err(404, "no such job"),
             summary="state, progress, per-item summaries and errors")
    def get_job(job_id: str = PathParam(max_length=64)) -> dict[str, Any]:
        return _job_or_404(job_id)

    @api.get("/jobs/{job_id}/results", summary="one row per item: swept values and scalar summary keys",
             responses={200: {"description": "the table: JSON {columns, rows} (default), CSV or Parquet",
                              "content": {"application/json": {"schema": {"type": "object"}},
                                          CSV: {"schema": {"type": "string"}},
                                          PARQUET: {"schema": {"type": "string", "format": "binary"}}}},
                        **_err(404, "no such job")})
    def job_results(job_id: str = PathParam(max_length=64), fmt: Format = Query("json", alias="format")) -> Response:
        table = store.result_rows(job_id)
        if table is None:
            raise HTTPException(404, detail=f"no job {job_id!r}")
        columns, rows = table
        if fmt == "csv":
            return Response(table_csv(columns, rows), media_type=CSV,
                            headers={"Content-Disposition": f'attachment; filename="job-{job_id}.csv"'})
        if fmt == "parquet":
            return Response(table_parquet(columns, rows), media_type=PARQUET,
                            headers={"Content-Disposition": f'attachment; filename="job-{job_id}.parquet"'})
        state = store.state(job_id)
        return JSONResponse({"id": job_id, "state": state, "columns": columns, "rows": rows})

    @api.get("/jobs/{job_id}/items/{k}", summary="the series of one finished item",
             responses={**SERIES_RESPONSES, **_err(404, "no such job or item"), **_err(409, "the item has not finished")})
    def job_item(job_id: str = PathParam(max_length=64), k: int = PathParam(ge=0),
                 fmt: Format = Query("json", alias="format")) -> Response:
        _job_or_404(job_id, items=False)
        item = store.item(job_id, k)
        if item is None:
            raise HTTPException(404, detail=f"job {job_id} has no item {k}")
        if item["state"] != "done":
            why = f": {item['error']}" if item["error"] else ""
            raise HTTPException(409, detail=f"item {k} of job {job_id} is {item['state']}{why}; no series")
        path = store.item_path(job_id, k)
        if fmt == "parquet":
            return FileResponse(path, media_type=PARQUET, filename=f"job-{job_id}-item-{k}.parquet")
        import pyarrow.parquet as pq

        table = pq.read_table(path)
        series = {name: table.column(name).to_numpy() for name in table.column_names}
        result = Result(scenario=Scenario.model_validate(item["scenario"]), series=series, summary=item["summary"] or {})
        return _series_response(result, fmt, f"job-{job_id}-item-{k}")

    @api.delete("/jobs/{job_id}", response_model=JobStatus,
                responses={**_err(404, "no such job"), **_err(409, "the job has already ended")},
                summary="cancel a queued or running job: its pending items do not run")
    def cancel_job(job_id: str = PathParam(max_length=64)) -> dict[str, Any]:
        state = store.cancel(job_id)
        if state is None:
            raise HTTPException(404, detail=f"no job {job_id!r}")
        if state != "cancelled":
            raise HTTPException(409, detail=f"job {job_id} is {state}; only queued or running jobs can be cancelled")
        runner.cancel(job_id)
        return _job_or_404(job_id)

    app.include_router(api)
    return app
