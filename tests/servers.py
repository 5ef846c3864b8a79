"""A real ``hexlab serve`` process for the tests that need one (REST over loopback, SIGKILL)."""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import httpx

API = "/api/v1"
ROOT = Path(__file__).resolve().parents[1]


def free_port() -> int:
    """A TCP port on 127.0.0.1 that is free right now."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def peak_rss_bytes(pid: int) -> int:
    """The peak resident memory of process ``pid`` so far (``VmHWM``), in bytes."""
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmHWM:"):
            return int(line.split()[1]) * 1024
    raise AssertionError(f"no VmHWM for process {pid}")


def session_processes(sid: int) -> list[tuple[int, str]]:
    """``(pid, command line)`` of the live (not zombie) processes of session ``sid``."""
    found = []
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            fields = (entry / "stat").read_text().rsplit(")", 1)[1].split()
            if int(fields[3]) == sid and fields[0] != "Z":
                found.append((int(entry.name), (entry / "cmdline").read_bytes().replace(b"\0", b" ").decode()[:120]))
        except (FileNotFoundError, ProcessLookupError, IndexError):
            continue
    return found


def parent_pid(pid: int) -> int:
    """The parent process id of process ``pid``."""
    return int(Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[2])


def listening_pid(port: int) -> int:
    """The process that holds the TCP socket listening on ``port`` (from /proc/net/tcp and /proc/*/fd)."""
    inodes = set()
    for table in ("/proc/net/tcp", "/proc/net/tcp6"):
        for row in Path(table).read_text().splitlines()[1:]:
            fields = row.split()
            if int(fields[1].rsplit(":", 1)[1], 16) == port and fields[3] == "0A":  # 0A: LISTEN
                inodes.add(f"socket:[{fields[9]}]")
    holders = set()
    for fd_dir in Path("/proc").glob("[0-9]*/fd"):
        try:
            if any(os.readlink(fd) in inodes for fd in fd_dir.iterdir()):
                holders.add(int(fd_dir.parent.name))
        except (FileNotFoundError, PermissionError, ProcessLookupError):
            continue
    assert inodes and len(holders) == 1, f"port {port}: listening sockets {inodes}, held by {holders}"
    return holders.pop()


def start_server(
    data_dir: Path, capture: bool = False, extra: list[str] | None = None
) -> tuple[subprocess.Popen[str], str]:
    """``hexlab serve`` on free ports in its own process group (and session), once ``/health`` answers.

    Returns the process and its origin ``http://127.0.0.1:PORT``. With ``capture`` its output
    is kept on ``proc.stdout`` (for error messages); otherwise it is discarded. ``extra``: more
    ``serve`` options.
    """
    port, lab_port = free_port(), free_port()
    out = subprocess.PIPE if capture else subprocess.DEVNULL
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "hexlab.cli",
            "serve",
            "--port",
            str(port),
            "--lab-port",
            str(lab_port),
            "--data-dir",
            str(data_dir),
            *(extra or []),
        ],
        cwd=ROOT,
        stdout=out,
        stderr=subprocess.STDOUT,
        text=True,
        start_new_session=True,
        env={**os.environ, "PYTHONUNBUFFERED": "1"},
    )
    origin = f"http://127.0.0.1:{port}"
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline:
        if proc.poll() is not None:
            output = proc.stdout.read() if proc.stdout else ""
            raise AssertionError(f"server exited with {proc.returncode}: {output}")
        try:
            if httpx.get(f"{origin}{API}/health", timeout=1).status_code == 200:
                return proc, origin
        except httpx.HTTPError:
            pass
        time.sleep(0.1)
    os.killpg(proc.pid, signal.SIGKILL)
    raise AssertionError("server did not answer /health within 60 s")


def sigkill_server_alone(proc: subprocess.Popen[str], seconds: float = 10.0) -> list[tuple[int, str]]:
    """``kill -9`` of the server's PID only (not its group), then wait up to ``seconds`` for the
    processes of its session to end; those still alive."""
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait(timeout=10)
    return session_left(proc.pid, seconds)


def session_left(sid: int, seconds: float) -> list[tuple[int, str]]:
    """The processes of session ``sid`` still alive after waiting up to ``seconds`` for them to
    end (:func:`session_processes`); a process caught in its exit (its memory already released,
    an empty command line) is gone a moment later."""
    deadline = time.monotonic() + seconds
    while session_processes(sid) and time.monotonic() < deadline:
        time.sleep(0.05)
    return session_processes(sid)


def finished(status: dict[str, Any]) -> bool:
    """A job's status that is neither queued nor running."""
    return status["state"] not in ("queued", "running")


def wait_for_job(c: Any, job_id: str, timeout: float = 60.0, until: Any = finished) -> dict[str, Any]:
    """Poll ``GET /jobs/{job_id}`` with client ``c`` (a TestClient or an httpx.Client) every 50 ms
    until ``until(status)``; that status, or AssertionError after ``timeout`` seconds."""
    deadline = time.monotonic() + timeout
    status: dict[str, Any] = {}
    while time.monotonic() < deadline:
        status = c.get(f"{API}/jobs/{job_id}").json()
        if until(status):
            return status
        time.sleep(0.05)
    raise AssertionError(f"job {job_id}: condition not met in {timeout} s: {status}")
