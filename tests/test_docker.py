"""``docker compose up`` on a real Docker engine: build, serve, run a job, keep it across a restart,
show the lab in Chromium, and go down cleanly.

Skipped (with the reason) where no Docker engine or Compose answers. Where no image registry is
reachable, the base image is built locally (``docker/base-image.sh``, debootstrap; needs root) and
the wheels are downloaded on the host (``docker/wheelhouse.sh``); both steps are cached, so only
the first run on a machine pays for them. The image is built while the rest of the suite runs
(tests/docker_image.py), and these tests run last. Timings go to ``test-output/docker-timings.json``.
"""

from __future__ import annotations

import json
import math
import os
import subprocess
import tempfile
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import httpx
import pytest

from tests import docker_image
from tests.docker_image import IMAGE, run
from tests.servers import free_port
from tests.test_browser import ARGS, CHROMIUM
from tests.test_performance_reference import PORTABLE

ROOT = Path(__file__).resolve().parents[1]
OUTPUT = ROOT / "test-output"
API = "/api/v1"

pytestmark = [pytest.mark.docker, pytest.mark.slow]


class Stack:
    """One compose project of the test: its command, environment and ports."""

    def __init__(self, compose: list[str], env: dict[str, str], port: int, lab_port: int, project: str) -> None:
        self.compose, self.env, self.port, self.lab_port, self.project = compose, env, port, lab_port, project
        self.api = f"http://127.0.0.1:{port}{API}"
        self.timings: dict[str, float] = {}

    def __call__(self, *args: str, timeout: float = 120, check: bool = True) -> subprocess.CompletedProcess[str]:
        return run([*self.compose, "-p", self.project, *args], timeout=timeout, env=self.env, check=check)

    def container(self) -> str:
        return self("ps", "-q", "lab").stdout.strip()

    def wait_healthy(self, timeout: float = 120) -> float:
        """Seconds until ``/health`` answers 200."""
        t0 = time.monotonic()
        while time.monotonic() - t0 < timeout:
            try:
                if httpx.get(f"{self.api}/health", timeout=2).status_code == 200:
                    return time.monotonic() - t0
            except httpx.HTTPError:
                pass
            time.sleep(0.1)
        raise AssertionError(f"/health did not answer within {timeout} s:\n{self('logs', '--tail', '50').stdout}")


@pytest.fixture(scope="module")
def stack() -> Iterator[Stack]:
    t0 = time.monotonic()
    try:
        prepared = docker_image.result()
    except docker_image.Unavailable as why:
        pytest.skip(str(why))
    waited = time.monotonic() - t0  # what of the build the rest of the suite did not cover
    compose, base = prepared.compose, prepared.base
    port, lab_port = free_port(), free_port()
    project = f"hexlabtest{os.getpid()}"
    env = {
        **os.environ,
        "HEXLAB_BASE_IMAGE": base,
        "HEXLAB_IMAGE": IMAGE,
        "HEXLAB_PORT": str(port),
        "HEXLAB_LAB_PORT": str(lab_port),
        "HEXLAB_BIND": "127.0.0.1",
    }
    handle = Stack(compose, env, port, lab_port, project)
    handle.timings.update(prepared.timings, waited_for_image_s=waited)
    try:
        yield handle
    finally:
        handle("down", "--volumes", "--remove-orphans", timeout=120, check=False)
        OUTPUT.mkdir(exist_ok=True)
        (OUTPUT / "docker-timings.json").write_text(json.dumps({"base": base, **handle.timings}, indent=2) + "\n")


SOLVER_DEFINED = {"mu_required_cone_max": PORTABLE[1]}
"""Keys that an iterative solver defines only to its tolerance, with the relative tolerance they
are compared to (the performance reference's for solver-limited runs): μ* in the exact cone is
Clarabel's (interior point, gaps 1e-8), which inputs one unit in the last place apart move by up
to 1.2e-7 relative (seen)."""


def _row_differences(a: list[dict[str, Any]], b: list[dict[str, Any]]) -> list[str]:
    """Where two job tables differ: rows, keys and values, floats to 1e-12 (relative or absolute),
    those of :data:`SOLVER_DEFINED` to their tolerance. Not bit for bit: OpenBLAS picks its kernel
    per process (the host may force one with ``OPENBLAS_CORETYPE``, which the containers do not
    inherit: Haswell here, SkylakeX there), and two kernels sum a matrix product in different
    orders, a unit in the last place (seen: 8.7e-19 in a QP's linear term, 1e-16 in the table)."""

    def same(key: str, x: Any, y: Any) -> bool:
        if isinstance(x, float) and isinstance(y, float):
            return math.isclose(x, y, rel_tol=SOLVER_DEFINED.get(key, 1e-12), abs_tol=1e-12)
        return type(x) is type(y) and x == y

    if len(a) != len(b):
        return [f"{len(a)} rows against {len(b)}"]
    return [
        f"row {i} {key}: {r.get(key)!r} against {s.get(key)!r}"
        for i, (r, s) in enumerate(zip(a, b))
        for key in sorted(r.keys() | s.keys())
        if key not in r or key not in s or not same(key, r[key], s[key])
    ]


def _wait_job(api: str, job_id: str, timeout: float = 120) -> dict[str, Any]:
    deadline = time.monotonic() + timeout
    status: dict[str, Any] = {}
    while time.monotonic() < deadline:
        status = httpx.get(f"{api}/jobs/{job_id}", timeout=10).json()
        if status["state"] not in ("queued", "running"):
            return status
        time.sleep(0.2)
    raise AssertionError(f"job {job_id} did not finish in {timeout} s: {status}")


def _lab_renders(url: str) -> float:
    """Open the lab in headless Chromium; the canvas's pixel spread once the summary shows."""
    from io import BytesIO

    import numpy as np
    from PIL import Image
    from playwright.sync_api import sync_playwright

    with sync_playwright() as p, tempfile.TemporaryDirectory(prefix="hexlab-chromium-") as tmp:
        ctx = p.chromium.launch_persistent_context(
            tmp, executable_path=str(CHROMIUM), args=ARGS, headless=True, viewport={"width": 1100, "height": 700}
        )
        try:
            page = ctx.new_page()
            page.goto(url)
            page.get_by_text("min NESM").first.wait_for(timeout=60_000)
            page.wait_for_timeout(2000)  # the viewer fades the scene in
            canvas = page.locator("canvas").first
            box = canvas.bounding_box()
            assert box is not None and box["width"] > 100
            OUTPUT.mkdir(exist_ok=True)
            page.screenshot(path=str(OUTPUT / "lab-docker.png"))
            pixels = np.asarray(Image.open(BytesIO(page.screenshot(clip=box))).convert("L"), dtype=float)
            return float(pixels.std())
        finally:
            ctx.close()


@pytest.mark.timeout(2400)
def test_compose_up_serves_keeps_jobs_across_a_restart_and_goes_down_cleanly(stack: Stack) -> None:
    t0 = time.monotonic()
    stack("up", "-d", timeout=300)
    stack.timings["cold_start_s"] = time.monotonic() - t0 + 0.0
    stack.timings["cold_start_s"] += stack.wait_healthy()
    container = stack.container()
    assert container

    # the container: a memory limit, the unprivileged user
    inspect = json.loads(run(["docker", "inspect", container]).stdout)[0]
    assert inspect["HostConfig"]["Memory"] > 0, "no memory limit on the service"
    assert run(["docker", "exec", container, "id", "-u"]).stdout.strip() == "10001"
    health = httpx.get(f"{stack.api}/health", timeout=10).json()
    assert health["status"] == "ok" and health["versions"]["pinocchio"]

    # a 2-item job runs to the end
    job = httpx.post(
        f"{stack.api}/jobs",
        timeout=30,
        json={
            "base": {"preset": "tripod-flat", "overrides": {"gait.cycles": 1, "time_step": 0.05}},
            "grid": {"motion.speed": [0.05, 0.1]},
        },
    ).json()
    status = _wait_job(stack.api, job["id"])
    assert status["state"] == "done" and status["progress"] == {"done": 2, "failed": 0, "total": 2}, status
    results = httpx.get(f"{stack.api}/jobs/{job['id']}/results", params={"format": "csv"}, timeout=30).text
    item = httpx.get(f"{stack.api}/jobs/{job['id']}/items/1", params={"format": "parquet"}, timeout=30).content
    assert results.count("\n") == 3 and len(item) > 1000

    # restarted: the named volume keeps the job and its results
    t0 = time.monotonic()
    stack("restart", "lab", timeout=120)
    stack.timings["restart_s"] = time.monotonic() - t0 + stack.wait_healthy()
    again = httpx.get(f"{stack.api}/jobs/{job['id']}", timeout=10).json()
    assert again["state"] == "done" and again["items"] == status["items"]
    assert httpx.get(f"{stack.api}/jobs/{job['id']}/results", params={"format": "csv"}, timeout=30).text == results
    assert httpx.get(f"{stack.api}/jobs/{job['id']}/items/1", params={"format": "parquet"}, timeout=30).content == item

    # the lab page renders in Chromium from the container's port
    if CHROMIUM.exists():
        assert _lab_renders(f"http://127.0.0.1:{stack.lab_port}") > 8.0
    else:
        pytest.fail("needs Debian's chromium at /usr/bin/chromium to check the lab (`make test` installs it)")

    # down: the server stops on SIGTERM with status 0, and nothing of the project is left
    stack("stop", timeout=120)
    state = json.loads(run(["docker", "inspect", container]).stdout)[0]["State"]
    assert state["ExitCode"] == 0 and not state["OOMKilled"], state
    logs = stack("logs", "--no-color", "lab").stdout
    assert "Traceback" not in logs, logs[-3000:]
    stack("down", timeout=120)
    label = f"label=com.docker.compose.project={stack.project}"
    assert run(["docker", "ps", "-a", "-q", "--filter", label]).stdout.strip() == ""
    assert run(["docker", "network", "ls", "-q", "--filter", label]).stdout.strip() == ""
    volumes = run(["docker", "volume", "ls", "-q", "--filter", label]).stdout.split()
    assert volumes == [f"{stack.project}_hexlab-data"]  # the named volume outlives `down`, as it should


@pytest.mark.timeout(900)
def test_the_cluster_profile_finishes_a_job_when_a_worker_container_is_killed(stack: Stack) -> None:
    """``docker compose --profile cluster up --scale worker=3``: the API sends the items to the
    scheduler; one worker container killed mid-job, every item still finishes, as on the local pool."""
    port, lab_port = free_port(), free_port()
    env = {
        **stack.env,
        "HEXLAB_DASK_SCHEDULER": "tcp://scheduler:8786",
        "HEXLAB_PORT": str(port),
        "HEXLAB_LAB_PORT": str(lab_port),
    }
    cluster = Stack(stack.compose, env, port, lab_port, f"{stack.project}cluster")
    body = {
        "base": {"preset": "tripod-flat", "overrides": {"gait.cycles": 1, "time_step": 0.04}},
        "grid": {"motion.speed": [0.05, 0.07, 0.09, 0.11, 0.13, 0.15], "gait.duty_factor": [0.5, 0.75]},
    }
    try:
        t0 = time.monotonic()
        cluster("--profile", "cluster", "up", "-d", "--scale", "worker=3", timeout=300)
        cluster.wait_healthy()
        deadline = time.monotonic() + 120
        while (engine := httpx.get(f"{cluster.api}/health", timeout=10).json()["engine"])["workers"] < 3:
            assert time.monotonic() < deadline, engine
            time.sleep(0.5)
        stack.timings["cluster_up_s"] = time.monotonic() - t0
        assert engine == {"kind": "dask", "scheduler": "tcp://scheduler:8786", "workers": 3, "threads": 3}

        t0 = time.monotonic()
        job = httpx.post(f"{cluster.api}/jobs", timeout=30, json=body).json()
        deadline = time.monotonic() + 300
        while httpx.get(f"{cluster.api}/jobs/{job['id']}", timeout=10).json()["progress"]["done"] < 1:
            assert time.monotonic() < deadline, "no item finished"
            time.sleep(0.1)
        workers = cluster("--profile", "cluster", "ps", "-q", "worker").stdout.split()
        assert len(workers) == 3
        run(["docker", "kill", workers[0]])  # mid-job: one item back, the others in flight
        status = _wait_job(cluster.api, job["id"], timeout=300)
        stack.timings["cluster_job_s"] = time.monotonic() - t0
        assert status["state"] == "done" and status["progress"] == {"done": 12, "failed": 0, "total": 12}, status
        rows = httpx.get(f"{cluster.api}/jobs/{job['id']}/results", timeout=30).json()["rows"]
        item = httpx.get(f"{cluster.api}/jobs/{job['id']}/items/11", params={"format": "parquet"}, timeout=30)
        assert item.status_code == 200 and len(item.content) > 1000

        # the same job on a local pool (this machine, the same locked wheels) gives the same table,
        # point for point, to the last bits that the BLAS kernel may set (_row_differences)
        from fastapi.testclient import TestClient

        from server.rest.api import create_app
        from server.rest.settings import Settings

        with (
            tempfile.TemporaryDirectory(prefix="hexlab-local-") as tmp,
            TestClient(create_app(Settings(data_dir=Path(tmp), workers=2)), base_url="http://127.0.0.1") as c,
        ):
            again = c.post(f"{API}/jobs", json=body).json()
            while c.get(f"{API}/jobs/{again['id']}").json()["state"] in ("queued", "running"):
                time.sleep(0.1)
            local = c.get(f"{API}/jobs/{again['id']}/results").json()["rows"]
            assert _row_differences(local, rows) == []
        logs = cluster("logs", "--no-color", "lab").stdout
        assert "Traceback" not in logs, logs[-3000:]
    finally:
        t0 = time.monotonic()
        cluster("--profile", "cluster", "down", "--volumes", "--remove-orphans", timeout=120, check=False)
        stack.timings["cluster_down_s"] = time.monotonic() - t0
    label = f"label=com.docker.compose.project={cluster.project}"
    assert run(["docker", "ps", "-a", "-q", "--filter", label]).stdout.strip() == ""
    assert run(["docker", "network", "ls", "-q", "--filter", label]).stdout.strip() == ""
