"""The REST API of hexlab under ``/api/v1``: schema, presets, one-shot runs and batch jobs.

``create_app(settings)`` builds the FastAPI app. Synchronous runs (``POST /simulate``) execute in
the thread pool, bounded by ``Settings.max_sync_steps``; anything larger goes through ``/jobs``,
which runs its items in worker processes and keeps them in a durable store (:mod:`server.rest.jobs`).
Request bodies are capped (``Settings.max_body_bytes``) before they are read, and parsed and
validated in worker threads, bounds first (:mod:`server.rest.bodies`); the ``Host`` header must name
an allowed host (:mod:`server.rest.guards`).
Errors: bad input is 422 with ``{"detail": [{"loc", "msg", "type", ...}]}`` whose ``msg`` names the
field path, the value and the limit; an unreachable foothold is 422 naming the leg and the time;
too large a request is 413, a full queue 429, a full data directory 507; any other error is
``{"detail": "..."}``. No input yields a 500 with a traceback.
"""

from __future__ import annotations

import asyncio
import logging
import os
import re
import sqlite3
import threading
import uuid
import weakref
from collections.abc import AsyncIterator
from contextlib import asynccontextmanager
from importlib import metadata
from pathlib import Path
from typing import Any, Literal

import numpy as np
from fastapi import APIRouter, FastAPI, HTTPException, Query, Request
from fastapi import Path as PathParam
from fastapi.exceptions import RequestValidationError
from fastapi.responses import FileResponse, JSONResponse, Response
from pydantic import BaseModel, ConfigDict, Field
from starlette.concurrency import run_in_threadpool
from starlette.exceptions import HTTPException as StarletteHTTPException
from starlette.routing import Match

from hexlab import presets
from hexlab.errors import HexlabError, MissingExtraError, StoreUnavailableError
from hexlab.mjcf import VP_SETTING_LIMITS
from hexlab.results import Result, json_safe
from hexlab.scenario import Scenario
from hexlab.tables import table_csv, table_parquet
from server.rest.bodies import JobBatch, JobSweep, PresetBase, override_schemas, parse_job, parse_json, parse_scenario
from server.rest.cluster import make_engine
from server.rest.diskspace import DiskGuard, is_disk_full
from server.rest.docs import install_openapi, install_pages, json_body, ref
from server.rest.errors import (
    ErrorMessage,
    ValidationErrors,
    error_responses,
    format_request_errors,
    hexlab_error_response,
    invalid,
    unprocessable,
)
from server.rest.guards import BodyLimit, HostGuard
from server.rest.jobs import JOB_STATES, JobRunner, JobSpec, JobStore
from server.rest.optimise_jobs import OptimiseJobs, OptimiseRequest, OptimiseStatus, is_optimise, parse_optimise
from server.rest.responses import (
    ColumnTables,
    JobPurged,
    JsonSchema,
    ResultsTable,
    SeriesResult,
    Summary,
    column_tables,
)
from server.rest.settings import MAX_ITEMS_PER_JOB, Settings

log = logging.getLogger("hexlab.server.rest.api")

PREFIX = "/api/v1"
DESCRIPTION = """The REST API of hexlab, a gait lab for six-legged robots: the scenario schema, presets,
one-shot runs (`POST /simulate`) and batch jobs (`POST /jobs`), which run in worker processes and
are kept in a durable store.

Errors are JSON. Invalid input is **422** `{"detail": [{"loc", "msg", "type", ...}]}`, each `msg`
naming the field, the value and the limit; any other error is `{"detail": "..."}`: 400 (a `Host`
header this server does not serve), 404, 405 (with `Allow`), 409, 413 (a body over
`limits.max_body_bytes` or a run with too many time steps), 429 (queue full), 507 (the data
directory is full). The limits of a running server are in `GET /health`."""
PARQUET = "application/vnd.apache.parquet"
CSV = "text/csv"
PNG = "image/png"
Format = Literal["json", "csv", "parquet"]
HTTP_METHODS = ("GET", "HEAD", "POST", "PUT", "PATCH", "DELETE", "OPTIONS")
JobState = Literal["queued", "running", "done", "failed", "cancelled", "interrupted"]
assert set(JobState.__args__) == set(JOB_STATES)  # type: ignore[attr-defined]


# ---- response and request models ----------------------------------------------------------------
class PresetInfo(BaseModel):
    name: str
    description: str


class Health(BaseModel):
    model_config = ConfigDict(
        json_schema_extra={
            "examples": [
                {
                    "status": "ok",
                    "versions": {"hexlab": "0.1.0", "pinocchio": "4.1.0", "numpy": "2.4.6"},
                    "lab_url": "http://127.0.0.1:8080",
                    "lab": {"state": "running", "restarts": 0},
                    "jobs": {"active": 0, "max_queue": 8, "workers": 2, "items_in_flight": 0},
                    "engine": {"kind": "local", "workers": 2},
                    "limits": {
                        "max_sync_steps": 4000,
                        "max_job_steps": 20000,
                        "max_items_per_job": 200,
                        "max_body_bytes": 8388608,
                    },
                    "storage": {"free_bytes": 52613349376, "min_free_bytes": 67108864, "full": False},
                }
            ]
        }
    )

    status: Literal["ok"]
    versions: dict[str, str | None]
    lab_url: str | None = Field(description="where the live lab answers; null while it is not running")
    lab: dict[str, str | int] = Field(
        description="the live lab's process: state running, restarting (it exited by itself and "
        "is being started again) or not running (it failed to start, or the API runs alone), and "
        "restarts, how many times it was started again"
    )
    jobs: dict[str, int]
    engine: dict[str, str | int] = Field(
        description="what runs job items: kind local (workers: the pool's size) or "
        "dask (scheduler: its address, workers and threads: the cluster's "
        "now)"
    )
    limits: dict[str, int]
    storage: dict[str, int | bool] = Field(description="free space of the data directory; new jobs get 507 while full")


class Progress(BaseModel):
    done: int = Field(description="items finished with a result")
    failed: int = Field(description="items that ended with an error")
    total: int = Field(description="items in the job")


class ItemStatus(BaseModel):
    k: int
    state: Literal["queued", "running", "done", "failed", "cancelled", "interrupted"]
    point: dict[str, Any] = Field(description="the swept values of this item, by dotted path")
    summary: Summary | None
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
    model_config = ConfigDict(
        json_schema_extra={
            "examples": [
                {
                    "id": "3f9c0a7e1b2d4c5f",
                    "state": "running",
                    "progress": {"done": 1, "failed": 0, "total": 2},
                    "created": 1765530000.1,
                    "started": 1765530000.2,
                    "finished": None,
                    "kinematics_only": False,
                    "swept": ["motion.speed"],
                    "note": None,
                    "items": [
                        {"k": 0, "state": "done", "point": {"motion.speed": 0.05}, "summary": None, "error": None},
                        {"k": 1, "state": "running", "point": {"motion.speed": 0.1}, "summary": None, "error": None},
                    ],
                }
            ]
        }
    )

    items: list[ItemStatus]


class JobList(BaseModel):
    jobs: list[JobInfo]


class JobAccepted(BaseModel):
    model_config = ConfigDict(
        json_schema_extra={
            "examples": [
                {"id": "3f9c0a7e1b2d4c5f", "total": 4, "state": "queued", "url": "/api/v1/jobs/3f9c0a7e1b2d4c5f"}
            ]
        }
    )

    id: str
    total: int
    state: JobState
    url: str


class VpResponse(BaseModel):
    report: dict[str, Any] = Field(description="mass_kg, vp_mass_kg, sum_fz_mean_rel, … (docs/api.md)")
    headline: str = Field(description="the report in one line: agrees, or tips at t = …")
    summary: dict[str, Any] = Field(description="hexlab's summary of the same run")


OPTIMISE_EXAMPLE = {
    "kind": "optimise",
    "base": {"preset": "tripod-flat", "overrides": {"gait.cycles": 2}},
    "vary": ["gait.duty_factor=0.5:0.9:0.1", "gait.stroke=0.02:0.15"],
    "objective": ["E_s"],
    "constraints": ["nesm_min_m>=0.005"],
    "budget": 40,
    "seed": 0,
}
VP_SYNC_MAX_S = 30.0
"""Longest plan (s) that POST /vp simulates while the client waits; longer ones go through /jobs."""


def _series_responses(what: str) -> dict[int | str, dict[str, Any]]:
    """The 200 of a route answering a run's series: JSON (typed), CSV or Parquet."""
    return {
        200: {
            "model": SeriesResult,
            "description": f"{what}: JSON (default), CSV or Parquet (`format`)",
            "content": {
                CSV: {"schema": {"type": "string"}},
                PARQUET: {"schema": {"type": "string", "format": "binary"}},
            },
        }
    }


class _LoopSemaphore:
    """A bound on concurrent work per event loop (one app may serve several loops, as tests do)."""

    def __init__(self, value: int) -> None:
        self.value = value
        self._by_loop: weakref.WeakKeyDictionary[asyncio.AbstractEventLoop, asyncio.Semaphore] = (
            weakref.WeakKeyDictionary()
        )

    def get(self) -> asyncio.Semaphore:
        loop = asyncio.get_running_loop()
        if loop not in self._by_loop:
            self._by_loop[loop] = asyncio.Semaphore(self.value)
        return self._by_loop[loop]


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
        return Response(
            result.to_csv(), media_type=CSV, headers={"Content-Disposition": f'attachment; filename="{stem}.csv"'}
        )
    if fmt == "parquet":
        return Response(
            result.to_parquet(),
            media_type=PARQUET,
            headers={"Content-Disposition": f'attachment; filename="{stem}.parquet"'},
        )
    payload = result.to_json()
    payload["summary"] = json_safe(payload["summary"])  # JSON has no NaN: a non-finite number is null
    return JSONResponse(payload)


def create_app(settings: Settings | None = None) -> FastAPI:
    """The REST app for ``settings`` (default: data in ``$HEXLAB_DATA_DIR`` or ``./data``)."""
    if settings is None:
        settings = Settings(data_dir=Path(os.environ.get("HEXLAB_DATA_DIR", "data")))
    settings.data_dir.mkdir(parents=True, exist_ok=True)
    disk = DiskGuard(settings.data_dir, settings.min_free_bytes, settings.disk_reserve_bytes)
    store = JobStore(settings.data_dir, disk=disk)
    runner = JobRunner(store, shutdown_grace_s=settings.shutdown_grace_s, disk=disk, engine=make_engine(settings))
    optimisations = OptimiseJobs(settings.data_dir, workers=settings.workers, scheduler=settings.scheduler)
    sync_slots = threading.BoundedSemaphore(settings.sync_concurrency)
    parse_slots = _LoopSemaphore(settings.parse_concurrency)
    versions = _versions()

    @asynccontextmanager
    async def lifespan(app: FastAPI) -> AsyncIterator[None]:
        runner.start()
        # anyio imports its thread backend on the first hand-off to a thread: ~20 ms on the event
        # loop, which would otherwise fall on the first request that parses a body
        await run_in_threadpool(lambda: None)
        try:
            yield
        finally:
            await run_in_threadpool(optimisations.stop)
            await run_in_threadpool(runner.stop)

    app = FastAPI(
        title="hexlab REST API",
        version=versions["hexlab"] or "0",
        description=DESCRIPTION,
        openapi_url=f"{PREFIX}/openapi.json",
        docs_url=None,
        redoc_url=None,
        lifespan=lifespan,
    )
    app.state.settings = settings
    app.state.store = store
    app.state.runner = runner
    app.state.optimisations = optimisations
    app.state.disk = disk
    app.add_middleware(BodyLimit, max_bytes=settings.max_body_bytes)
    app.add_middleware(HostGuard, allowed=settings.allowed_hosts)  # outermost: before the body is read

    @app.exception_handler(RequestValidationError)
    async def _on_request_error(request: Request, exc: RequestValidationError) -> JSONResponse:
        return JSONResponse(status_code=422, content={"detail": format_request_errors(list(exc.errors())[:100])})

    @app.exception_handler(StarletteHTTPException)
    async def _on_http_error(request: Request, exc: StarletteHTTPException) -> JSONResponse:
        headers = dict(exc.headers or {})
        detail = exc.detail
        if exc.status_code == 405:  # Allow: every method some route takes on this path, not just the first one's
            methods = [
                m
                for m in HTTP_METHODS
                if any(route.matches({**request.scope, "method": m})[0] == Match.FULL for route in app.router.routes)
            ]
            headers["Allow"] = ", ".join(methods)
            detail = f"method {request.method} is not allowed on {request.url.path}; allowed: {', '.join(methods)}"
        return JSONResponse(status_code=exc.status_code, content={"detail": detail}, headers=headers)

    @app.exception_handler(HexlabError)
    async def _on_hexlab_error(request: Request, exc: HexlabError) -> JSONResponse:  # the one place (errors.py)
        return hexlab_error_response(exc)

    @app.exception_handler(sqlite3.Error)
    @app.exception_handler(OSError)
    async def _on_storage_error(request: Request, exc: Exception) -> JSONResponse:
        if is_disk_full(exc):
            log.error("%s %s: the data directory is full: %s", request.method, request.url.path, exc)
            full = _full(f"the data directory is full ({exc})")
            return hexlab_error_response(StoreUnavailableError(str(settings.data_dir), full))
        return await _on_error(request, exc)

    def _full(reason: str) -> str:
        return (
            f"{reason}: free space (DELETE {PREFIX}/jobs/{{id}}?purge=true removes a finished job and its files) "
            "and retry"
        )

    @app.exception_handler(Exception)
    async def _on_error(request: Request, exc: Exception) -> JSONResponse:  # last resort
        ref = uuid.uuid4().hex[:12]
        log.error("unhandled error %s in %s %s", ref, request.method, request.url.path, exc_info=exc)
        return JSONResponse(
            status_code=500, content={"detail": f"internal error (reference {ref}); it has been logged"}
        )

    api = APIRouter(prefix=PREFIX)

    # ---- info ---------------------------------------------------------------------------------
    @api.get(
        "/health",
        response_model=Health,
        summary="server status, versions and the live lab's URL",
        responses=error_responses(400),
    )
    async def health() -> dict[str, Any]:
        # On the event loop, never waiting: no thread-pool slot, no job-store lock (its counts are in memory)
        free = disk.free_bytes()
        engine = runner.engine.describe()
        supervisor = getattr(app.state, "lab", None)  # server.lab_process.LabSupervisor under hexlab serve
        if supervisor is None:
            lab_url, lab = settings.lab_url, {"state": "running" if settings.lab_url else "not running", "restarts": 0}
        else:
            lab_url, lab = supervisor.url, supervisor.status()
        return {
            "status": "ok",
            "versions": versions,
            "lab_url": lab_url,
            "lab": lab,
            "jobs": {
                "active": store.active,
                "max_queue": settings.max_queue,
                "workers": engine["workers"],
                "items_in_flight": runner.busy,
            },
            "engine": engine,
            "limits": {
                "max_sync_steps": settings.max_sync_steps,
                "max_job_steps": settings.max_job_steps,
                "max_items_per_job": settings.max_items_per_job,
                "max_body_bytes": settings.max_body_bytes,
            },
            "storage": {
                "free_bytes": free,
                "min_free_bytes": settings.min_free_bytes,
                "full": free < settings.min_free_bytes,
            },
        }

    @api.get(
        "/schema",
        response_model=JsonSchema,
        response_model_by_alias=True,
        summary="the scenario JSON schema (units, ranges, defaults)",
        responses=error_responses(400),
    )
    def schema() -> dict[str, Any]:
        return Scenario.model_json_schema()

    columns_reference = column_tables()

    @api.get(
        "/columns",
        response_model=ColumnTables,
        responses=error_responses(400),
        summary="every series column and summary key with its unit, frame and meaning (docs/columns.md)",
    )
    async def columns() -> dict[str, list[dict[str, Any]]]:
        return columns_reference

    @api.get(
        "/presets",
        response_model=list[PresetInfo],
        summary="preset names and descriptions",
        responses=error_responses(400),
    )
    def list_presets() -> list[dict[str, str]]:
        return [{"name": n, "description": presets.load(n).description} for n in presets.names()]

    @api.get(
        "/presets/{name}",
        response_model=Scenario,
        summary="one preset's full scenario",
        responses=error_responses(400, 404, 422, _404="no such preset (the message lists the known ones)"),
    )
    def get_preset(name: str = PathParam(max_length=200)) -> dict[str, Any]:
        try:
            scenario = presets.load(name)
        except KeyError as err:
            raise HTTPException(404, detail=str(err.args[0])) from None
        return scenario.model_dump(mode="json")

    # ---- one run ------------------------------------------------------------------------------
    @api.post(
        "/simulate",
        summary="run one (partial) scenario and return summary and series",
        responses={
            **_series_responses("the run"),
            **error_responses(
                400,
                413,
                422,
                _413="too many time steps (use /jobs), or too large a body",
                _422="invalid scenario, or an unreachable foothold",
            ),
        },
        openapi_extra=json_body(
            ref(Scenario),
            "a scenario; missing fields take their defaults",
            {"one tripod cycle": {"time_step": 0.05, "gait": {"cycles": 1}}},
        ),
    )
    async def simulate_one(
        request: Request,
        fmt: Format = Query(
            "json", alias="format", description="json: {summary, series, scenario}; csv/parquet: the series"
        ),
        kinematics_only: bool = Query(False, description="skip the inverse dynamics, QP and energy"),
    ) -> Response:
        raw = await request.body()
        async with parse_slots.get():
            scenario = await run_in_threadpool(parse_scenario, raw)
        steps = scenario.steps
        if steps > settings.max_sync_steps:
            raise HTTPException(
                413,
                detail=(
                    f"the run has {steps} time steps, more than the limit {settings.max_sync_steps} of POST "
                    f"{PREFIX}/simulate: submit it as a job with POST {PREFIX}/jobs (up to "
                    f"{settings.max_job_steps} steps per item), or raise time_step / lower gait.cycles"
                ),
            )
        stem = re.sub(r"[^A-Za-z0-9_.-]+", "_", scenario.name)[:60].strip("._") or "series"
        return await run_in_threadpool(_simulate_response, scenario, kinematics_only, fmt, stem)

    def _simulate_response(scenario: Scenario, kinematics_only: bool, fmt: str, stem: str) -> Response:
        with sync_slots:
            result = _run(scenario, kinematics_only)
        return _series_response(result, fmt, stem)

    def _run(scenario: Scenario, kinematics_only: bool) -> Result:
        from hexlab.simulate import simulate

        try:
            return simulate(scenario, kinematics_only=kinematics_only)
        except HexlabError:  # an unreachable foothold, …: answered by the app's handler
            raise
        except ValueError as err:  # the engine rejects an inconsistent input
            log.warning("scenario rejected by the engine: %s", err, exc_info=True)
            raise unprocessable(
                [{"loc": ["body"], "msg": f"the scenario cannot be simulated: {err}", "type": "engine_rejected"}]
            ) from None

    # ---- the virtual prototype -----------------------------------------------------------------
    @api.post(
        "/vp",
        summary="drive a scenario's plan in MuJoCo and report how well it agrees with hexlab",
        responses={
            200: {
                "model": VpResponse,
                "description": "json: {report, headline, summary}; csv/parquet: "
                "hexlab's series with MuJoCo's beside it",
                "content": {
                    CSV: {"schema": {"type": "string"}},
                    PARQUET: {"schema": {"type": "string", "format": "binary"}},
                },
            },
            **error_responses(
                400,
                413,
                422,
                501,
                _413="too long a run: submit it as a job with vp: true",
                _422="invalid scenario or settings, an unreachable foothold, a diverging simulation",
                _501="MuJoCo is not installed on this server",
            ),
        },
        openapi_extra=json_body(
            ref(Scenario),
            "a scenario; missing fields take their defaults",
            {"one tripod cycle": {"time_step": 0.02, "gait": {"cycles": 1}}},
        ),
    )
    async def vp_one(
        request: Request,
        fmt: Format = Query(
            "json",
            alias="format",
            description="json: {report, headline, summary}; csv/parquet: hexlab's series with MuJoCo's beside it",
        ),
        kp: float | None = Query(
            None,
            ge=VP_SETTING_LIMITS["kp"][0],
            le=VP_SETTING_LIMITS["kp"][1],
            description="servo stiffness (N·m/rad, default 300)",
        ),
        kv: float | None = Query(
            None,
            ge=VP_SETTING_LIMITS["kv"][0],
            le=VP_SETTING_LIMITS["kv"][1],
            description="servo damping (N·m·s/rad, default 3)",
        ),
        timestep: float | None = Query(
            None,
            ge=VP_SETTING_LIMITS["timestep"][0],
            le=VP_SETTING_LIMITS["timestep"][1],
            description="MuJoCo step (s, default 0.001)",
        ),
    ) -> Response:
        raw = await request.body()
        async with parse_slots.get():
            scenario = await run_in_threadpool(parse_scenario, raw)
        if scenario.steps > settings.max_sync_steps or scenario.duration > VP_SYNC_MAX_S:
            raise HTTPException(
                413,
                detail=(
                    f"the run lasts {scenario.duration:.1f} s in {scenario.steps} time steps, "
                    f"more than POST {PREFIX}/vp simulates at once ({VP_SYNC_MAX_S:g} s, "
                    f"{settings.max_sync_steps} steps): submit it with POST {PREFIX}/jobs and \"vp\": true"
                ),
            )
        given = {k: v for k, v in (("kp", kp), ("kv", kv), ("timestep", timestep)) if v is not None}
        return await run_in_threadpool(_vp_response, scenario, given, fmt)

    def _vp_response(scenario: Scenario, given: dict[str, float], fmt: str) -> Response:
        from hexlab.mjcf import VpSettings

        try:
            vp_settings = VpSettings(**given)
        except ValueError as err:
            raise unprocessable(
                [{"loc": ["query"], "msg": f"virtual prototype settings: {err}", "type": "value_error"}]
            ) from None
        with sync_slots:
            result = _run(scenario, False)
            from hexlab.vp import headline, run_vp  # a missing MuJoCo (501), a diverging run (422): the app's handler

            run = run_vp(scenario, settings=vp_settings, result=result)
        stem = re.sub(r"[^A-Za-z0-9_.-]+", "_", scenario.name)[:60].strip("._") or "series"
        if fmt != "json":
            return _series_response(run.combined(), fmt, f"vp-{stem}")
        return JSONResponse({"report": run.report, "headline": headline(run.report), "summary": result.summary})

    # ---- jobs ---------------------------------------------------------------------------------
    @api.post(
        "/jobs",
        status_code=202,
        response_model=JobAccepted,
        summary="submit a batch or a sweep; runs in worker processes",
        responses=error_responses(
            400,
            413,
            422,
            429,
            507,
            _413="an item has too many time steps, or too large a body",
            _422="invalid job: names the item, field, value and limit",
        ),
        openapi_extra=json_body(
            {"anyOf": [ref(JobBatch), ref(JobSweep), ref(OptimiseRequest)]},
            'a batch (scenarios), a sweep (base × grid) or an optimisation (kind "optimise")',
            {
                "sweep": {
                    "base": {"preset": "tripod-flat"},
                    "grid": {"motion.speed": [0.05, 0.1], "gait.duty_factor": [0.5, 0.75]},
                },
                "batch": {"scenarios": [{"gait": {"cycles": 1}}, {"gait": {"cycles": 1, "duty_factor": 0.75}}]},
                "optimise": OPTIMISE_EXAMPLE,
            },
        ),
    )
    async def submit_job(request: Request, response: Response) -> dict[str, Any]:
        raw = await request.body()
        if b'"optimise"' in raw:  # maybe the optimise kind (server.rest.optimise_jobs)
            async with parse_slots.get():
                data = await run_in_threadpool(parse_json, raw)
            if is_optimise(data):
                return await run_in_threadpool(_accept_optimise, data, response)
        async with parse_slots.get():
            spec = await run_in_threadpool(parse_job, raw, settings)
        job_id = await run_in_threadpool(_accept, spec)
        url = f"{PREFIX}/jobs/{job_id}"
        response.headers["Location"] = url
        return {"id": job_id, "total": spec.total, "state": "queued", "url": url}

    def _accept(spec: JobSpec) -> str:
        shortage = disk.shortage()
        if shortage is not None:
            raise StoreUnavailableError(str(settings.data_dir), _full(shortage))
        job_id = store.create(spec, settings.max_queue)  # JobQueueFullError: 429, by the app's handler
        runner.submit(job_id)
        return job_id

    def _accept_optimise(data: dict[str, Any], response: Response) -> dict[str, Any]:
        from hexlab.errors import MissingExtraError, require

        try:
            require("optuna", "optimise jobs", "optimise")
        except MissingExtraError as err:
            raise HTTPException(501, detail=str(err)) from None
        problem, stored = parse_optimise(data, settings.max_items_per_job, settings.max_job_steps)
        shortage = disk.shortage()
        if shortage is not None:
            raise HTTPException(507, detail=f"{shortage}: free space and retry")
        job_id = optimisations.submit(problem, stored)  # JobQueueFullError: 429, by the app's handler
        url = f"{PREFIX}/jobs/{job_id}"
        response.headers["Location"] = url
        return {"id": job_id, "total": problem.budget, "state": "queued", "url": url}

    @api.get("/jobs", response_model=JobList, summary="recent jobs, newest first", responses=error_responses(400, 422))
    def list_jobs(limit: int = Query(100, ge=1, le=1000)) -> dict[str, Any]:
        return {"jobs": store.jobs(limit)}

    def _job_or_404(job_id: str, items: bool = True) -> dict[str, Any]:
        job = store.job(job_id, items=items)
        if job is None:
            raise HTTPException(404, detail=f"no job {job_id!r}")
        return job

    @api.get(
        "/jobs/{job_id}",
        response_model=JobStatus | OptimiseStatus,
        responses=error_responses(400, 404, 422, _404="no such job"),
        summary="state, progress, per-item summaries and errors (an optimisation: evaluations and best so far)",
    )
    def get_job(job_id: str = PathParam(max_length=64)) -> dict[str, Any]:
        status = optimisations.status(job_id)
        return status if status is not None else _job_or_404(job_id)

    @api.get(
        "/jobs/{job_id}/best",
        summary="the best scenario an optimise job has found",
        responses={
            200: {"model": JsonSchema, "description": "the scenario, runnable with POST /simulate"},
            **error_responses(
                400, 404, 409, 422, _404="no such optimise job", _409="no evaluation has met the constraints yet"
            ),
        },
    )
    def job_best(job_id: str = PathParam(max_length=64)) -> dict[str, Any]:
        status = optimisations.status(job_id)
        if status is None:
            raise HTTPException(404, detail=f"no optimise job {job_id!r}")
        best = optimisations.best_scenario(job_id)
        if best is None:
            raise HTTPException(
                409,
                detail=f"optimise job {job_id} is {status['state']} and has no best scenario yet "
                "(none met the constraints, or it has not finished)",
            )
        return best

    @api.get(
        "/jobs/{job_id}/results",
        summary="one row per item: swept values and scalar summary keys",
        responses={
            200: {
                "model": ResultsTable,
                "description": "the table: JSON (default), CSV or Parquet",
                "content": {
                    CSV: {"schema": {"type": "string"}},
                    PARQUET: {"schema": {"type": "string", "format": "binary"}},
                },
            },
            **error_responses(400, 404, 422, _404="no such job"),
        },
    )
    def job_results(job_id: str = PathParam(max_length=64), fmt: Format = Query("json", alias="format")) -> Response:
        table = store.result_rows(job_id) or optimisations.results(job_id)
        if table is None:
            raise HTTPException(404, detail=f"no job {job_id!r}")
        columns, rows = table
        if fmt == "csv":
            return Response(
                table_csv(columns, rows),
                media_type=CSV,
                headers={"Content-Disposition": f'attachment; filename="job-{job_id}.csv"'},
            )
        if fmt == "parquet":
            return Response(
                table_parquet(columns, rows),
                media_type=PARQUET,
                headers={"Content-Disposition": f'attachment; filename="job-{job_id}.parquet"'},
            )
        optimised = optimisations.status(job_id)
        state = optimised["state"] if optimised is not None else store.state(job_id)
        return JSONResponse({"id": job_id, "state": state, "columns": columns, "rows": rows})

    @api.get(
        "/jobs/{job_id}/items/{k}",
        summary="the series of one finished item",
        responses={
            **_series_responses("the item's series"),
            **error_responses(
                400,
                404,
                409,
                422,
                _404="no such job or item",
                _409="the item has not finished (the message gives its state and error)",
            ),
        },
    )
    def job_item(
        job_id: str = PathParam(max_length=64),
        k: int = PathParam(ge=0, le=MAX_ITEMS_PER_JOB - 1, description="the item, from 0"),
        fmt: Format = Query("json", alias="format"),
    ) -> Response:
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
        result = Result(scenario=item["scenario"], series=series, summary=item["summary"] or {})
        return _series_response(result, fmt, f"job-{job_id}-item-{k}")

    @api.get(
        "/jobs/{job_id}/plot",
        summary="a figure of the job's finished items: y against x, a line per hue",
        response_class=Response,
        responses={
            200: {
                "description": "a PNG drawn as `hexlab plot` draws it (units on the axes; hollow: "
                "infeasible steps; ✕: an item without values)",
                "content": {PNG: {"schema": {"type": "string", "format": "binary"}}},
            },
            **error_responses(
                400,
                404,
                409,
                422,
                501,
                _404="no such job",
                _409="no item of the job has finished yet",
                _422="x, y or hue is not a column of the job's results (the message "
                "lists those that are), or x repeats within a line",
                _501="matplotlib or pandas is not installed on this server",
            ),
        },
    )
    def job_plot(
        job_id: str = PathParam(max_length=64),
        x: str = Query(max_length=200, description="the x axis: a swept path (motion.speed) or a summary key"),
        y: str = Query(max_length=200, description="the y axis: a summary key (P_av_W, nesm_min_m, …)"),
        hue: str | None = Query(
            None, max_length=200, description="one line per value of this swept path (gait.duty_factor)"
        ),
    ) -> Response:
        job = _job_or_404(job_id, items=False)
        table = store.result_rows(job_id)
        if table is None:
            raise HTTPException(404, detail=f"no job {job_id!r}")
        columns, rows = table
        finished = [row for row in rows if row["state"] in ("done", "failed")]
        if not finished:
            raise HTTPException(
                409, detail=f"job {job_id} is {job['state']} and no item has finished yet; plot it once one has"
            )
        try:
            png = _plot_png(job_id, job["swept"], columns, finished, x, y, hue)
        except MissingExtraError as err:
            raise HTTPException(501, detail=str(err)) from None
        return Response(png, media_type=PNG, headers={"Content-Disposition": f'inline; filename="job-{job_id}.png"'})

    def _plot_png(
        job_id: str, swept: list[str], columns: list[str], rows: list[dict[str, Any]], x: str, y: str, hue: str | None
    ) -> bytes:
        """The PNG of ``y`` against ``x`` over ``rows`` (a 422 naming the parameter for a column that will not do)."""
        import io

        from hexlab.errors import InputError, require
        from hexlab.plot import DPI, figure
        from hexlab.tables import typed_frame

        pandas = require("pandas", "plotting a job", "report")
        frame = typed_frame(pandas.DataFrame(rows, columns=columns))  # as hexlab.read_table types the table
        types = pandas.api.types
        numeric = [
            c for c in columns if c != "item" and types.is_numeric_dtype(frame[c]) and not types.is_bool_dtype(frame[c])
        ]
        valid = {"x": numeric, "y": [c for c in numeric if c not in swept], "hue": [*swept, "name"]}
        for option, name in (("x", x), ("y", y), ("hue", hue)):
            if name is not None and name not in valid[option]:
                raise invalid(
                    ["query", option],
                    f"{option} = {name!r} is not a {'numeric ' if option != 'hue' else ''}"
                    f"column of job {job_id}'s results; valid: {', '.join(valid[option]) or 'none'}",
                    input=name,
                )
        try:
            fig = figure(frame, x, y, hue=hue, title=f"job {job_id}: {y} against {x}")
        except InputError as err:
            raise invalid(["query", err.argument or "x"], str(err).replace("--", ""), input=err.value) from None
        buffer = io.BytesIO()
        fig.savefig(buffer, format="png", dpi=DPI)
        return buffer.getvalue()

    @api.delete(
        "/jobs/{job_id}",
        response_model=JobStatus | JobPurged | OptimiseStatus,
        responses=error_responses(
            400,
            404,
            409,
            422,
            _404="no such job",
            _409="cancel: the job has already ended; purge: the job has not ended",
        ),
        summary="cancel a queued or running job (its pending items do not run), or purge an ended one",
    )
    def delete_job(
        job_id: str = PathParam(max_length=64),
        purge: bool = Query(
            False,
            description="remove the ended job, its items and its files "
            "(a job still queued or running must be cancelled first)",
        ),
    ) -> dict[str, Any]:
        if purge:
            outcome = store.purge(job_id)
            if outcome is None:
                raise HTTPException(404, detail=f"no job {job_id!r}")
            if outcome == "items running":
                raise HTTPException(
                    409,
                    headers={"Retry-After": "2"},
                    detail=(
                        f"job {job_id} is cancelled but an item is still running in a worker; purge it once that has "
                        "finished"
                    ),
                )
            if isinstance(outcome, str):
                raise HTTPException(
                    409, detail=(f"job {job_id} is {outcome}; cancel it first (DELETE without purge), then purge it")
                )
            return {**outcome, "purged": True}
        state = store.cancel(job_id) or optimisations.cancel(job_id)
        if state is None:
            raise HTTPException(404, detail=f"no job {job_id!r}")
        status = optimisations.status(job_id)
        if status is not None:
            if state != "cancelled":
                raise HTTPException(
                    409, detail=f"job {job_id} is {state}; only a running optimisation can be cancelled"
                )
            return {**status, "state": "cancelled"}  # it stops after its current batch
        if state != "cancelled":
            raise HTTPException(409, detail=f"job {job_id} is {state}; only queued or running jobs can be cancelled")
        runner.cancel(job_id)
        return _job_or_404(job_id)

    app.include_router(api)
    install_pages(app, PREFIX)
    install_openapi(
        app,
        [Scenario, JobBatch, JobSweep, OptimiseRequest],
        settings.max_items_per_job,
        [
            Health,
            JobAccepted,
            JobStatus,
            JobPurged,
            ColumnTables,
            SeriesResult,
            ResultsTable,
            JsonSchema,
            Summary,
            ErrorMessage,
            ValidationErrors,
            JobBatch,
            JobSweep,
            PresetBase,
            OptimiseRequest,
            OptimiseStatus,
        ],
        override_schemas,
    )
    return app
