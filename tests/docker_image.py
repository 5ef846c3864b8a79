"""The Docker test's image, prepared while the rest of the suite runs.

Building it (a local base image by debootstrap where no registry answers, the wheelhouse, then
``docker compose build``) is minutes of mostly the engine's own work: tests/conftest.py starts
:func:`start` in a thread as soon as the Docker tests are collected, and runs them last, so that
the build overlaps the rest of the suite. :func:`result` waits for it (and starts it, for a Docker
test run on its own).
"""

from __future__ import annotations

import os
import shutil
import subprocess
import threading
import time
from pathlib import Path
from typing import NamedTuple

ROOT = Path(__file__).resolve().parents[1]
LOCAL_BASE = "hexlab-base:bookworm"
PUBLIC_BASE = "python:3.11-slim-bookworm"
IMAGE = "hexlab:test"


class Unavailable(Exception):
    """No Docker engine, no Compose, or no way to a base image here: the tests skip with this reason."""


class Prepared(NamedTuple):
    """A built :data:`IMAGE`: the Compose command, the base image it was built on, and the seconds
    each preparation step took (``base_image_s``, ``wheelhouse_s``, ``build_s``)."""

    compose: list[str]
    base: str
    timings: dict[str, float]


def run(
    cmd: list[str], timeout: float = 60, env: dict[str, str] | None = None, check: bool = True
) -> subprocess.CompletedProcess[str]:
    """``cmd`` in the repository; its output captured, the tail of it in the error if it fails."""
    done = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout, env=env, cwd=ROOT)
    if check and done.returncode != 0:
        raise AssertionError(f"{' '.join(cmd)} exited {done.returncode}:\n{done.stdout[-3000:]}\n{done.stderr[-3000:]}")
    return done


def has_image(tag: str) -> bool:
    """Whether the engine holds the image ``tag``."""
    return subprocess.run(["docker", "image", "inspect", tag], capture_output=True, timeout=20).returncode == 0


def _engine_problem() -> str | None:
    if shutil.which("docker") is None:
        return "no docker client on PATH"
    try:
        info = subprocess.run(
            ["docker", "info", "--format", "{{.ServerVersion}}"], capture_output=True, text=True, timeout=20
        )
    except subprocess.TimeoutExpired:
        return "the Docker engine did not answer `docker info` within 20 s"
    if info.returncode != 0:
        return f"no Docker engine answers: {info.stderr.strip()[:200]}"
    return None


def _compose() -> list[str] | None:
    """The Compose command: the ``docker compose`` plugin, else ``docker-compose``."""
    if subprocess.run(["docker", "compose", "version"], capture_output=True, timeout=20).returncode == 0:
        return ["docker", "compose"]
    if shutil.which("docker-compose"):
        return ["docker-compose"]
    return None


def prepare() -> Prepared:
    """Build :data:`IMAGE` as ``docker compose build`` does for a user, on the public base image
    where the engine has it, else on the local one (built first if missing). The helper scripts
    run at low CPU priority, to leave the tests that run beside them their share.

    Raises:
        Unavailable: no engine, no Compose, or a local base image that needs root to build.
        AssertionError: a step failed (its output's tail in the message).
    """
    problem = _engine_problem()
    if problem:
        raise Unavailable(problem)
    compose = _compose()
    if compose is None:
        raise Unavailable("no Docker Compose: neither `docker compose` nor `docker-compose` answers")
    timings: dict[str, float] = {}
    base = os.environ.get("HEXLAB_BASE_IMAGE") or (PUBLIC_BASE if has_image(PUBLIC_BASE) else LOCAL_BASE)
    if base == LOCAL_BASE:
        if os.geteuid() != 0 and not has_image(LOCAL_BASE):
            raise Unavailable(
                f"no base image ({PUBLIC_BASE} cannot be pulled here) and building {LOCAL_BASE} "
                "with debootstrap needs root: run docker/base-image.sh as root once"
            )
        t0 = time.monotonic()
        run(["nice", "-n", "10", str(ROOT / "docker" / "base-image.sh"), LOCAL_BASE], timeout=900)
        timings["base_image_s"] = time.monotonic() - t0
    t0 = time.monotonic()
    run(["nice", "-n", "10", str(ROOT / "docker" / "wheelhouse.sh")], timeout=900)
    timings["wheelhouse_s"] = time.monotonic() - t0

    previous = run(["docker", "image", "inspect", "-f", "{{.Id}}", IMAGE], check=False).stdout.strip()
    t0 = time.monotonic()
    env = {**os.environ, "HEXLAB_BASE_IMAGE": base, "HEXLAB_IMAGE": IMAGE}
    run(["nice", "-n", "10", *compose, "-p", f"hexlabbuild{os.getpid()}", "build", "lab"], timeout=1800, env=env)
    timings["build_s"] = time.monotonic() - t0
    current = run(["docker", "image", "inspect", "-f", "{{.Id}}", IMAGE]).stdout.strip()
    if previous and previous != current:  # the image of an earlier run: not kept
        run(["docker", "rmi", previous], check=False)
    timings["image_bytes"] = float(run(["docker", "image", "inspect", "-f", "{{.Size}}", IMAGE]).stdout)
    return Prepared(compose, base, timings)


_lock = threading.Lock()
_thread: threading.Thread | None = None
_outcome: list[Prepared | BaseException] = []


def _prepare_into_outcome() -> None:
    try:
        _outcome.append(prepare())
    except BaseException as error:  # handed to the test that waits for it
        _outcome.append(error)


def start() -> None:
    """Begin :func:`prepare` in a daemon thread (once)."""
    global _thread
    with _lock:
        if _thread is None:
            _thread = threading.Thread(target=_prepare_into_outcome, name="docker-image", daemon=True)
            _thread.start()


def result(timeout: float = 1800) -> Prepared:
    """The prepared image, waiting for :func:`start`'s thread (started here if nothing started
    it); raises what :func:`prepare` raised."""
    start()
    assert _thread is not None
    _thread.join(timeout)
    if _thread.is_alive():
        raise AssertionError(f"the Docker image was not ready within {timeout} s")
    outcome = _outcome[0]
    if isinstance(outcome, BaseException):
        raise outcome
    return outcome
