"""``hexlab serve`` runs the live lab in a child process (issue 12: the lab's playback of ten tabs
held the REST API's GIL): it listens there, it dies with the server, even on ``kill -9``, and a
SIGTERM stops both, the lab gracefully, with exit status 0."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
from pathlib import Path
from urllib.parse import urlsplit

import httpx
import pytest

from server import app
from tests.servers import API, listening_pid, parent_pid, session_left, sigkill_server_alone, start_server


def _lab(proc: subprocess.Popen[str], origin: str) -> tuple[str, int]:
    """The lab's URL (from /health) and the process listening there, checked to be the server's child."""
    lab_url = httpx.get(f"{origin}{API}/health", timeout=10).json()["lab_url"]
    assert httpx.get(lab_url, timeout=10).status_code == 200  # viser's page
    assert listening_pid(int(urlsplit(origin).port or 0)) == proc.pid  # the REST API
    lab_pid = listening_pid(int(urlsplit(lab_url).port or 0))
    assert lab_pid != proc.pid, "the lab listens in the REST API's process"
    assert parent_pid(lab_pid) == proc.pid
    return lab_url, lab_pid


def _kill(proc: subprocess.Popen[str]) -> None:
    try:
        os.killpg(proc.pid, signal.SIGKILL)
    except ProcessLookupError:
        pass


@pytest.mark.slow
def test_the_lab_answers_from_a_child_process_of_the_server(tmp_path: Path) -> None:
    proc, origin = start_server(tmp_path / "data")
    try:
        _lab(proc, origin)
        assert httpx.get(f"{origin}{API}/health", timeout=10).status_code == 200
    finally:
        _kill(proc)
        proc.wait(timeout=10)


@pytest.mark.slow
def test_sigkill_of_the_server_alone_takes_the_lab_with_it(tmp_path: Path) -> None:
    """``kill -9`` of the server's PID: the lab gets its parent-death signal and is gone in seconds."""
    proc, origin = start_server(tmp_path / "data")
    try:
        lab_url, _ = _lab(proc, origin)
        assert sigkill_server_alone(proc) == [], "processes outlived the server"
        with pytest.raises(httpx.ConnectError):
            httpx.get(lab_url, timeout=5)
    finally:
        _kill(proc)


@pytest.mark.slow
def test_sigterm_stops_the_api_then_the_lab_gracefully_with_status_0(tmp_path: Path) -> None:
    proc, origin = start_server(tmp_path / "data", capture=True)
    try:
        lab_url, _ = _lab(proc, origin)
        proc.send_signal(signal.SIGTERM)  # the server only, as `docker stop` (through tini) does
        out, _ = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            _kill(proc)
    assert proc.returncode == 0, out
    assert session_left(proc.pid, 2.0) == []  # (a child may still be in its exit when the server's ends)
    assert f"Live lab: {lab_url}" in out and "REST API: " in out and "Data dir: " in out and "Allowed hosts: " in out
    assert "the live lab stopped" in out  # its SIGTERM handler ran LabHandle.stop()
    assert out.index("Application shutdown complete") < out.index("the live lab stopped")  # API, jobs, then lab
    assert "killed" not in out and "Traceback" not in out, out


@pytest.mark.parametrize(
    "child, message",
    [
        ("raise SystemExit(3)", "failed to start (its process exited with status 3)"),
        (
            "import os, sys; os.write(int(sys.argv[-1]), b'{\"error\": \"OSError: no port\"}\\n')",
            "failed to start (OSError: no port)",
        ),
    ],
)
def test_a_lab_that_fails_to_start_is_reported_for_the_banner(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, child: str, message: str
) -> None:
    """The lab's process exits, or reports its error, before any URL: serve prints why and runs the API."""
    fake = tmp_path / "python"
    fake.write_text(f"#!{sys.executable}\n{child}\n")
    fake.chmod(0o755)
    monkeypatch.setattr(sys, "executable", str(fake))
    assert app._start_lab("127.0.0.1", 0, "http://127.0.0.1:8000/api/v1") == (None, message)


@pytest.mark.slow
def test_a_lab_that_dies_is_started_again_on_its_port_and_health_says_so(tmp_path: Path) -> None:
    """``kill -9`` of the lab alone (a crash, the OOM killer): the server notices, /health says
    ``restarting`` with no URL, and a new lab process answers on the same port within seconds;
    the restarted lab still dies with the server."""
    import time

    proc, origin = start_server(tmp_path / "data")
    try:
        lab_url, lab_pid = _lab(proc, origin)
        assert httpx.get(f"{origin}{API}/health", timeout=10).json()["lab"] == {"state": "running", "restarts": 0}
        os.kill(lab_pid, signal.SIGKILL)
        seen = set()
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline:
            health = httpx.get(f"{origin}{API}/health", timeout=10).json()
            seen.add(health["lab"]["state"])
            if health["lab"]["restarts"] == 1:
                break
            if health["lab"]["state"] == "restarting":
                assert health["lab_url"] is None  # down: no URL
            time.sleep(0.1)
        assert health["lab"] == {"state": "running", "restarts": 1} and "restarting" in seen, health
        assert health["lab_url"] == lab_url  # the same port
        new_url, new_pid = _lab(proc, origin)
        assert new_pid != lab_pid
        assert sigkill_server_alone(proc) == [], "the restarted lab outlived the server"
    finally:
        _kill(proc)


def _blocked_signals(pid: int) -> list[int]:
    """For each thread of process ``pid`` but its main thread, its blocked-signal mask (``SigBlk``
    in /proc). The main thread is left out: while it waits in ``sigwait`` the kernel unblocks the
    signals it waits for."""
    masks = []
    for task in Path(f"/proc/{pid}/task").iterdir():
        if task.name == str(pid):
            continue
        for line in (task / "status").read_text().splitlines():
            if line.startswith("SigBlk:"):
                masks.append(int(line.split()[1], 16))
    return masks


@pytest.mark.slow
@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
def test_the_lab_takes_sigterm_by_sigwait_in_every_thread_and_stops_with_status_0() -> None:
    """SIGTERM is blocked in all the lab's threads (so no Python handler can run in the middle of
    the main thread's code, where one that set an Event once hung the lab for ever) and taken
    by ``sigwait``: the lab stops cleanly, status 0 (the stop watchdog's exit would be 1)."""
    from server.lab_process import STOP_TIMEOUT_S, start_lab_process

    lab = start_lab_process("127.0.0.1", 0, "http://127.0.0.1:8000/api/v1")
    try:
        assert httpx.get(lab.url, timeout=10).status_code == 200
        masks = _blocked_signals(lab.pid)
        assert masks  # viser's event loop, playback, ...
        assert all(mask & (1 << (signal.SIGTERM - 1)) for mask in masks), [hex(m) for m in masks]
        lab.proc.terminate()
        assert lab.proc.wait(STOP_TIMEOUT_S + 5) == 0
    finally:
        lab.stop()
