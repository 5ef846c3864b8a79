"""A real ``hexlab serve`` process for the tests that need one (REST over loopback, SIGKILL)."""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import httpx

API = "/api/v1"
ROOT = Path(__file__).resolve().parents[1]


def free_port() -> int:
    """A TCP port on 127.0.0.1 that is free right now."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def start_server(data_dir: Path, capture: bool = False) -> tuple[subprocess.Popen[str], str]:
    """``hexlab serve`` on free ports in its own process group, once ``/health`` answers.

    Returns the process and its origin ``http://127.0.0.1:PORT``. With ``capture`` its output
    is kept on ``proc.stdout`` (for error messages); otherwise it is discarded.
    """
    port, lab_port = free_port(), free_port()
    out = subprocess.PIPE if capture else subprocess.DEVNULL
    proc = subprocess.Popen(
        [sys.executable, "-m", "hexlab.cli", "serve", "--port", str(port), "--lab-port", str(lab_port),
         "--data-dir", str(data_dir)],
        cwd=ROOT, stdout=out, stderr=subprocess.STDOUT, text=True, start_new_session=True,
        env={**os.environ, "PYTHONUNBUFFERED": "1"})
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
