"""The live lab in a child process of ``hexlab serve``, so that its playback has its own GIL.

In one process the lab's playback of ten tabs and the REST API shared one GIL, and ``/health``
waited for it (docs/api.md, "Load"). :func:`start_lab_process` runs ``python -m
server.lab_process``, which starts the lab (:func:`server.lab.app.start_lab`) and reports its URL,
or why it failed, on a pipe; :meth:`LabProcess.stop` ends it. :class:`LabSupervisor` starts it
again should it exit by itself.

Why a subprocess and not ``multiprocessing`` with ``spawn``: a fresh interpreter that imports the
lab only, whereas ``spawn`` imports the parent's ``__main__`` again (``hexlab.cli``, or a
``python -c`` script); no multiprocessing bookkeeping, whose exit hook would join or terminate
the child outside the order :func:`server.app.serve` stops things in; and one line in ``ps``
that says what the process is.

The child (:func:`main`):

* dies with the server: on Linux it asks for SIGTERM when its parent dies
  (``prctl(PR_SET_PDEATHSIG)``), then checks that its parent is still the server, in case the
  server died before that call; elsewhere a thread watches ``getppid()``. The signal comes when
  the *thread* that started the child ends, so the server starts it from its main thread;
* runs at a lower CPU priority than the server (:data:`LAB_NICE`);
* ignores SIGINT: a Ctrl-C in the terminal reaches the whole process group, and the server stops
  the lab itself once the REST API and the job runner have stopped;
* stops the lab cleanly (:meth:`~server.lab.app.LabHandle.stop`) on SIGTERM, and exits at once
  should that take more than :data:`STOP_TIMEOUT_S`. SIGTERM is blocked in every thread and taken
  by ``sigwait`` on the main thread, not by a Python signal handler: a handler runs between any
  two bytecodes of the main thread, and one that set a ``threading.Event`` while that thread
  held the Event's lock in ``Event.wait`` hung the lab for ever (seen once in CI, on a
  ``kill -9`` of the server).
"""

from __future__ import annotations

import argparse
import ctypes
import json
import logging
import os
import select
import signal
import subprocess
import sys
import threading
import time
from urllib.parse import urlsplit

log = logging.getLogger("hexlab.server.lab")

START_TIMEOUT_S = 60.0
"""Longest the server waits for the lab to report its URL (the lab's imports take 1–4 s)."""
STOP_TIMEOUT_S = 5.0
"""Longest a graceful stop of the lab may take before the process is killed (or exits by itself)."""
LAB_NICE = 5
"""How much lower than the server's the lab's CPU priority is (``os.nice`` increment): under a
full machine the REST API answers first, the lab's playback next, the job workers
(``Settings.worker_nice``, +10) last."""
PR_SET_PDEATHSIG = 1
"""``<sys/prctl.h>``: the signal the calling process gets when its parent dies."""
RESTART_DELAYS_S = (1.0, 2.0, 5.0, 10.0, 30.0)
"""Waits before starting the lab again after it exited by itself: the n-th exit or failed start
in a row waits the n-th (then the last, for ever)."""
STABLE_S = 60.0
"""A lab that ran this long before it exited starts the row of :data:`RESTART_DELAYS_S` afresh."""


class LabStartError(RuntimeError):
    """The lab's process did not report a URL: its error, or how it ended."""


class LabProcess:
    """The lab's child process, once it has reported ``url``."""

    def __init__(self, proc: subprocess.Popen[bytes], url: str) -> None:
        self.proc = proc
        self.url = url

    @property
    def pid(self) -> int:
        """The lab's process id."""
        return self.proc.pid

    def stop(self, timeout: float = STOP_TIMEOUT_S) -> None:
        """SIGTERM, wait up to ``timeout`` seconds for the lab to stop, then SIGKILL."""
        if self.proc.poll() is not None:
            return
        self.proc.terminate()
        try:
            self.proc.wait(timeout)
        except subprocess.TimeoutExpired:
            log.warning("the live lab did not stop within %.0f s: killed", timeout)
            self.proc.kill()
            self.proc.wait()


class LabSupervisor:
    """Keeps the lab's child process running: when it exits by itself (a crash, the OOM killer,
    a ``kill``), it is started again on the same port after :data:`RESTART_DELAYS_S`.

    A thread waits on the process; :attr:`url` is where the lab answers (``None`` while it is
    down), :meth:`status` what ``GET /health`` reports. The restarted lab dies with the server as
    the first does: its parent-death signal is tied to that thread, which lives until :meth:`stop`.
    """

    def __init__(self, first: LabProcess, host: str, api_url: str) -> None:
        self._host, self._api_url = host, api_url
        self._port = int(urlsplit(first.url).port or 0)
        self._lab = first
        self.url: str | None = first.url
        self.restarts = 0
        self._lock = threading.Lock()
        self._stopping = threading.Event()
        self._thread = threading.Thread(target=self._watch, name="lab-supervisor", daemon=True)
        self._thread.start()

    def status(self) -> dict[str, str | int]:
        """``{"state": "running" | "restarting", "restarts": n}``."""
        return {"state": "running" if self.url is not None else "restarting", "restarts": self.restarts}

    def stop(self, timeout: float = STOP_TIMEOUT_S) -> None:
        """Stop watching, then stop the lab (as :meth:`LabProcess.stop`)."""
        self._stopping.set()
        with self._lock:
            lab = self._lab
        lab.stop(timeout)
        self._thread.join(START_TIMEOUT_S + timeout)

    def _watch(self) -> None:
        streak, started = 0, time.monotonic()
        while True:
            status = self._lab.proc.wait()
            if self._stopping.is_set():
                return
            self.url = None
            streak = 1 if time.monotonic() - started >= STABLE_S else streak + 1  # exits in a row
            log.error("the live lab's process exited with status %s: starting it again", status)
            while True:
                if self._stopping.wait(RESTART_DELAYS_S[min(streak, len(RESTART_DELAYS_S)) - 1]):
                    return
                try:
                    lab = start_lab_process(self._host, self._port, self._api_url)
                except (LabStartError, OSError) as err:
                    streak += 1
                    log.error("the live lab did not start again: %s", err)
                    continue
                break
            with self._lock:
                if self._stopping.is_set():
                    lab.stop()
                    return
                self._lab, self.url, started = lab, lab.url, time.monotonic()
                self.restarts += 1
            log.info("the live lab is back at %s (restart %d)", lab.url, self.restarts)


def start_lab_process(host: str, port: int, api_url: str, timeout: float = START_TIMEOUT_S) -> LabProcess:
    """Start the lab in a child process and wait until it reports its URL (call from the main thread).

    The child shares the server's stdout, stderr and process group. Raises :class:`LabStartError`
    when the lab fails to start, exits or says nothing within ``timeout`` seconds (the child is
    then killed).
    """
    read_fd, write_fd = os.pipe()
    try:
        proc = subprocess.Popen(
            [
                sys.executable,
                "-m",
                "server.lab_process",
                *("--host", host, "--port", str(port), "--api-url", api_url),
                *("--parent-pid", str(os.getpid()), "--ready-fd", str(write_fd)),
            ],
            stdin=subprocess.DEVNULL,
            pass_fds=(write_fd,),
        )
    except BaseException:
        os.close(read_fd)
        raise
    finally:
        os.close(write_fd)
    try:
        try:
            answer = _read_line(read_fd, timeout)
        finally:
            os.close(read_fd)
        if answer is None:
            raise LabStartError(f"no answer within {timeout:.0f} s")
        if not answer:
            raise LabStartError(f"its process exited with status {proc.wait(timeout)}")
        report = json.loads(answer)
        if "url" not in report:
            raise LabStartError(str(report.get("error", report)))
        return LabProcess(proc, str(report["url"]))
    except BaseException:
        if proc.poll() is None:
            proc.kill()
        proc.wait()
        raise


def _read_line(fd: int, timeout: float) -> bytes | None:
    """One line from a pipe (``b""`` at end of file), or None when none came within ``timeout`` s."""
    deadline = time.monotonic() + timeout
    data = b""
    while not data.endswith(b"\n"):
        left = deadline - time.monotonic()
        if left <= 0 or not select.select([fd], [], [], left)[0]:
            return None
        chunk = os.read(fd, 4096)
        if not chunk:
            return data
        data += chunk
    return data


# ---- the child ---------------------------------------------------------------------------------
def _die_with_parent(parent_pid: int) -> bool:
    """Get SIGTERM when ``parent_pid`` dies; False if it is no longer this process's parent."""
    if sys.platform.startswith("linux"):
        libc = ctypes.CDLL(None, use_errno=True)
        if libc.prctl(PR_SET_PDEATHSIG, ctypes.c_ulong(signal.SIGTERM), 0, 0, 0) != 0:
            log.warning("prctl(PR_SET_PDEATHSIG) failed: %s", os.strerror(ctypes.get_errno()))
    else:

        def watch() -> None:
            while os.getppid() == parent_pid:
                time.sleep(1.0)
            os.kill(os.getpid(), signal.SIGTERM)

        threading.Thread(target=watch, name="lab-parent-watch", daemon=True).start()
    return os.getppid() == parent_pid  # the parent died before prctl: nothing will signal us


def _report(fd: int, message: dict[str, str]) -> None:
    """Send the server one JSON line; a server that is gone (broken pipe) is ignored."""
    try:
        with os.fdopen(fd, "wb") as out:
            out.write(json.dumps(message).encode() + b"\n")
    except OSError:
        pass


def main(argv: list[str] | None = None) -> int:
    """``python -m server.lab_process``: the lab as the server's child, until SIGTERM."""
    parser = argparse.ArgumentParser(prog="python -m server.lab_process", description="the live lab of hexlab serve")
    parser.add_argument("--host", required=True)
    parser.add_argument("--port", type=int, required=True)
    parser.add_argument("--api-url", required=True)
    parser.add_argument("--parent-pid", type=int, required=True)
    parser.add_argument("--ready-fd", type=int, required=True)
    args = parser.parse_args(argv)
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    # blocked before any thread starts (threads inherit the mask), taken by the sigwait below;
    # why not a handler: the module's docstring
    signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGTERM})
    if not _die_with_parent(args.parent_pid):
        return 0
    os.nice(LAB_NICE)
    logging.basicConfig(level=logging.INFO, format="%(levelname)s: %(name)s: %(message)s")
    try:
        from server.lab.app import start_lab

        handle = start_lab(args.host, args.port, api_url=args.api_url)
    except Exception as err:  # the server runs the REST API without the lab
        log.exception("the live lab failed to start")
        _report(args.ready_fd, {"error": f"{type(err).__name__}: {err}"})
        return 1
    _report(args.ready_fd, {"url": handle.url})
    signal.sigwait({signal.SIGTERM})
    watchdog = threading.Timer(STOP_TIMEOUT_S, os._exit, (1,))
    watchdog.daemon = True
    watchdog.start()
    handle.stop()
    log.info("the live lab stopped")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
