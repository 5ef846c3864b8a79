"""``hexlab serve``: the REST API (uvicorn) in this process, the live lab (viser) in a child process.

Two processes so that the lab's playback of many tabs does not hold the API's GIL (docs/api.md,
"Load"). The lab is started first (:func:`server.lab_process.start_lab_process`) and reports its
URL, or why it failed, before the banner is printed; the REST API runs without it if it failed.
The REST app then runs in uvicorn on the main thread until SIGINT or SIGTERM, after which the job
runner is stopped (unfinished jobs are marked ``interrupted``) and then the lab's process (SIGTERM,
killed after a few seconds). Exit status 0. The lab's process dies with this one, even on
``kill -9``, and is started again should it exit by itself (see :mod:`server.lab_process`).
"""

from __future__ import annotations

import logging
import signal
import sqlite3
import sys
import threading
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from server.lab_process import LabProcess, LabStartError, LabSupervisor, start_lab_process
from server.rest.settings import LOOPBACK_HOSTS, Settings

log = logging.getLogger("hexlab.server")

__all__ = ["create_app", "serve"]

SWITCH_INTERVAL_S = 0.001
"""The REST process's GIL switch interval (Python's default 5 ms): with ten job submissions
validated in worker threads at once, the event loop waited for the GIL in 5 ms turns and
``/health`` took up to 147 ms; in 1 ms turns, 66 ms (``python -m bench load``)."""


def create_app(settings: Settings | None = None) -> Any:
    """The REST app (see :func:`server.rest.api.create_app`)."""
    from server.rest.api import create_app as _create

    return _create(settings)


def _client_host(host: str) -> str:
    """A host name clients on this machine can use for a bind address."""
    if host in ("0.0.0.0", "", "::"):
        return "127.0.0.1"
    return f"[{host}]" if ":" in host and not host.startswith("[") else host


def _start_lab(host: str, lab_port: int, api_url: str) -> tuple[LabProcess | None, str]:
    """Start the live lab's process; ``(its handle or None, what to print)``."""
    try:
        lab = start_lab_process(host, lab_port, api_url)
    except LabStartError as err:  # the REST API is still useful without the lab
        log.error("the live lab failed to start: %s", err)
        return None, f"failed to start ({err})"
    except Exception as err:
        log.exception("the live lab failed to start")
        return None, f"failed to start ({type(err).__name__}: {err})"
    return lab, lab.url


def allowed_hosts_for(host: str, given: Sequence[str] = ()) -> tuple[str, ...]:
    """The ``Host`` names the REST API answers for: ``given``, else loopback names plus a specific bind address."""
    if given:
        return tuple(given)
    bound = host.strip("[]").lower()
    specific = bound not in ("", "0.0.0.0", "::") and bound not in LOOPBACK_HOSTS
    return LOOPBACK_HOSTS + ((bound,) if specific else ())


def serve(
    host: str = "127.0.0.1",
    port: int = 8000,
    lab_port: int = 8080,
    data_dir: Path | str = "data",
    allowed_hosts: Sequence[str] = (),
    **settings: Any,
) -> None:
    """Run REST on ``host:port`` and the live lab (a child process) on ``host:lab_port`` until SIGINT/SIGTERM.

    The REST API answers only requests whose ``Host`` header names one of ``allowed_hosts``
    (default: :func:`allowed_hosts_for`), against DNS rebinding.
    """
    import uvicorn

    from server.rest.api import PREFIX
    from server.rest.api import create_app as _create

    logging.basicConfig(level=logging.INFO, format="%(levelname)s: %(name)s: %(message)s")
    data_dir = Path(data_dir)
    hosts = allowed_hosts_for(host, allowed_hosts)
    if settings.get("scheduler"):
        from server.rest.cluster import check_scheduler

        check_scheduler(settings["scheduler"])
    api_url = f"http://{_client_host(host)}:{port}{PREFIX}"
    lab, lab_text = _start_lab(host, lab_port, api_url)
    supervisor: LabSupervisor | None = None
    try:
        try:
            app = _create(
                Settings(
                    data_dir=data_dir, lab_url=lab_text if lab is not None else None, allowed_hosts=hosts, **settings
                )
            )
        except (OSError, sqlite3.Error) as err:
            from hexlab.errors import StoreUnavailableError

            raise StoreUnavailableError(str(data_dir), f"cannot open the job store ({err})") from None
        if lab is not None:  # starts the lab again should it exit by itself; /health reports it
            supervisor = app.state.lab = LabSupervisor(lab, host, api_url)
        sys.setswitchinterval(SWITCH_INTERVAL_S)
        warm = getattr(app.state.runner.engine, "warm", None)  # the local pool's forkserver
        if warm is not None:
            threading.Thread(target=warm, name="warm-workers", daemon=True).start()
        server = uvicorn.Server(uvicorn.Config(app, host=host, port=port, log_level="info", lifespan="on"))
        print(f"REST API: http://{host}:{port}{PREFIX}", flush=True)
        print(f"Live lab: {lab_text}", flush=True)
        print(f"Data dir: {data_dir.resolve()}", flush=True)
        print(f"Allowed hosts: {', '.join(hosts)}", flush=True)
        # uvicorn handles SIGINT/SIGTERM itself and re-raises the signal after a graceful stop;
        # with these handlers that re-raise is a no-op and we fall through to stopping the lab.
        previous = {sig: signal.signal(sig, lambda *_: None) for sig in (signal.SIGINT, signal.SIGTERM)}
        try:
            server.run()
        finally:
            for sig, handler in previous.items():
                signal.signal(sig, handler)
    except KeyboardInterrupt:  # Ctrl-C before uvicorn took over the signals
        pass
    finally:
        if lab is not None:
            try:
                (supervisor or lab).stop()
            except Exception:
                log.exception("stopping the live lab failed")
    sys.stdout.flush()
