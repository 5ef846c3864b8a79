"""Load: Chromium tabs on the live lab and batch jobs at once, against one ``hexlab serve``.

    python -m bench load [--tabs 10] [--jobs 10] [--items 4] [--seconds 90] [--json FILE]
    python -m bench.load_bench ...

Starts ``hexlab serve`` on free loopback ports with its own data directory, opens ``--tabs``
headless Chromium tabs on the lab (Debian's ``/usr/bin/chromium`` through Playwright, software
WebGL, a fresh profile; the browser runs at nice 19, since it stands for remote users' machines),
submits ``--jobs`` sweeps of ``--items`` items each at the same moment, and samples
``GET /api/v1/health`` every 100 ms for the whole run (at least ``--seconds``). It reports:

* errors: HTTP answers other than the expected ones, failed health samples, the pages' console
  errors and uncaught exceptions;
* every item checked against a direct :func:`hexlab.simulate` of the same scenario (series and
  summary);
* ``/health`` latency p50/p95/p99/max (sampled from a process of its own), and the p99 while the
  tabs open, while the jobs run and after;
* the server's resident memory, its worker processes included: before, peak and after;
* frames per second each tab drew (``requestAnimationFrame``) and websocket windows it received;
* the machine's load average before and during the run (the figures depend on it).
"""

from __future__ import annotations

import argparse
import io
import json
import multiprocessing
import os
import signal
import statistics
import subprocess
import sys
import tempfile
import threading
import time
import urllib.error
import urllib.request
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

if __package__ in (None, ""):
    sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from bench.browser import ARGS, CHROMIUM  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
API = "/api/v1"
BASE = {"preset": "tripod-flat", "overrides": {"gait.cycles": 2}}
"""Each job sweeps motion.speed on two tripod cycles of tripod-flat (h = 0.02 s: 1.5 s of work per item)."""
HEALTH_PERIOD_S = 0.1
FRAME_COUNTER = """(() => { window.__hexlabFrames = 0;
  const tick = () => { window.__hexlabFrames++; requestAnimationFrame(tick); }; requestAnimationFrame(tick); })();"""


def free_port() -> int:
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def rss_bytes(pid: int) -> int:
    """Resident memory of process ``pid`` alone (bytes; 0 once it is gone)."""
    try:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) * 1024
    except OSError:
        pass
    return 0


def tree_rss_bytes(pid: int) -> int:
    """Resident memory of process ``pid`` and all its descendants (bytes; 0 once it is gone)."""
    children: dict[int, list[int]] = {}
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                ppid = int((entry / "stat").read_text().rsplit(")", 1)[1].split()[1])
            except (OSError, IndexError, ValueError):
                continue
            children.setdefault(ppid, []).append(int(entry.name))
    total, todo = 0, [pid]
    while todo:
        p = todo.pop()
        todo += children.get(p, [])
        total += rss_bytes(p)
    return total


def _get(url: str, timeout: float = 10.0) -> tuple[int, bytes]:
    try:
        with urllib.request.urlopen(url, timeout=timeout) as r:
            return r.status, r.read()
    except urllib.error.HTTPError as err:
        return err.code, err.read()


def _post(url: str, body: dict[str, Any], timeout: float = 30.0) -> tuple[int, dict[str, Any]]:
    req = urllib.request.Request(
        url, data=json.dumps(body).encode(), method="POST", headers={"Content-Type": "application/json"}
    )
    try:
        with urllib.request.urlopen(req, timeout=timeout) as r:
            return r.status, json.loads(r.read())
    except urllib.error.HTTPError as err:
        return err.code, json.loads(err.read() or b"{}")


@dataclass
class Sampler:
    """``/health`` every :data:`HEALTH_PERIOD_S` from a process of its own (so that the latency
    measured is the server's, not this process's GIL, which Playwright's event handling of ten
    tabs holds), and the server's memory and the load average every second, in a thread."""

    api: str
    pid: int
    samples: list[tuple[float, float]] = field(default_factory=list)  # (time.monotonic(), latency s)
    failures: list[str] = field(default_factory=list)
    rss: list[int] = field(default_factory=list)
    load: list[float] = field(default_factory=list)
    _stop: threading.Event = field(default_factory=threading.Event)
    _thread: threading.Thread | None = None
    _probe: Any = None

    @property
    def latencies(self) -> list[float]:
        return [latency for _, latency in self.samples]

    def start(self) -> None:
        context = multiprocessing.get_context("spawn")
        self._probe_stop, (self._results, sender) = context.Event(), context.Pipe(duplex=False)
        self._probe = context.Process(target=probe_health, args=(self.api, self._probe_stop, sender), daemon=True)
        self._probe.start()
        self._thread = threading.Thread(target=self._run, name="memory-sampler", daemon=True)
        self._thread.start()

    def stop(self) -> None:
        self._stop.set()
        self._probe_stop.set()
        self.samples, self.failures = self._results.recv()
        self._probe.join(10)
        if self._thread is not None:
            self._thread.join(10)

    def _run(self) -> None:
        while not self._stop.wait(1.0):
            self.rss.append(tree_rss_bytes(self.pid))
            self.load.append(os.getloadavg()[0])


def probe_health(api: str, stop: Any, results: Any) -> None:
    """In its own process: ``GET /health`` every :data:`HEALTH_PERIOD_S` until ``stop`` is set,
    then ``(samples, failures)`` to the pipe ``results``."""
    samples: list[tuple[float, float]] = []
    failures: list[str] = []
    next_at = time.monotonic()
    while not stop.is_set():
        t0 = time.monotonic()
        try:
            status, _ = _get(f"{api}/health", timeout=5.0)
            if status != 200:
                failures.append(f"HTTP {status}")
        except OSError as err:
            failures.append(f"{type(err).__name__}: {err}")
        samples.append((t0, time.monotonic() - t0))
        next_at += HEALTH_PERIOD_S
        stop.wait(max(0.0, next_at - time.monotonic()))
    results.send((samples, failures))


def _pct(values: list[float], q: float) -> float:
    ordered = sorted(values)
    return ordered[min(len(ordered) - 1, int(round(q * (len(ordered) - 1))))] if ordered else float("nan")


def start_server(data_dir: Path, log_path: Path, max_queue: int) -> tuple[subprocess.Popen[bytes], str, str]:
    """``hexlab serve`` on free ports (own process group); the process, the API URL and the lab URL."""
    port, lab_port = free_port(), free_port()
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
            "--max-queue",
            str(max_queue),
        ],
        cwd=ROOT,
        stdout=open(log_path, "wb"),
        stderr=subprocess.STDOUT,
        start_new_session=True,
        env={**os.environ, "PYTHONUNBUFFERED": "1"},
    )
    api = f"http://127.0.0.1:{port}{API}"
    deadline = time.monotonic() + 90
    while time.monotonic() < deadline:
        if proc.poll() is not None:
            raise SystemExit(f"hexlab serve exited with {proc.returncode}: {log_path.read_text()[-2000:]}")
        try:
            if _get(f"{api}/health", timeout=1)[0] == 200:
                return proc, api, f"http://127.0.0.1:{lab_port}"
        except OSError:
            pass
        time.sleep(0.2)
    os.killpg(proc.pid, signal.SIGKILL)
    raise SystemExit("hexlab serve did not answer /health within 90 s")


def stop_server(proc: subprocess.Popen[bytes]) -> None:
    proc.send_signal(signal.SIGINT)
    try:
        proc.wait(timeout=30)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait(timeout=10)


def nice_chromium(folder: Path) -> Path:
    """An executable that runs Chromium at nice 19 (Playwright starts it with its pipes intact).

    Chromium sets its own processes' priorities: run as root it raises its GPU process and browser
    to nice -8 and its renderers to 0 or 5, above the server it loads. Without ``CAP_SYS_NICE``
    (dropped from its bounding and inheritable sets by ``setpriv``) it can only lower them, so
    every Chromium process stays at 19."""
    wrapper = folder / "chromium-nice19"
    drop = "setpriv --inh-caps=-sys_nice --bounding-set=-sys_nice " if os.geteuid() == 0 else ""
    wrapper.write_text(f'#!/bin/sh\nexec {drop}nice -n 19 {CHROMIUM} "$@"\n')
    wrapper.chmod(0o755)
    return wrapper


def job_bodies(jobs: int, items: int) -> list[dict[str, Any]]:
    """``jobs`` sweeps of ``items`` distinct speeds each (no two items alike, so no cache can help)."""
    return [
        {"base": BASE, "grid": {"motion.speed": [round(0.06 + 0.002 * (j * items + i), 4) for i in range(items)]}}
        for j in range(jobs)
    ]


def check_items(api: str, job_ids: list[str]) -> tuple[int, list[str]]:
    """Every item of the jobs against a direct ``hexlab.simulate`` of its scenario: (items checked, problems)."""
    import numpy as np
    import pyarrow.parquet as pq

    import hexlab

    checked, problems = 0, []
    for job_id in job_ids:
        status = json.loads(_get(f"{api}/jobs/{job_id}")[1])
        if status["state"] != "done":
            problems.append(f"job {job_id} ended {status['state']}: {status.get('note')}")
        for item in status["items"]:
            k = item["k"]
            if item["state"] != "done":
                problems.append(f"job {job_id} item {k}: {item['state']} {item['error']}")
                continue
            code, raw = _get(f"{api}/jobs/{job_id}/items/{k}?format=parquet")
            if code != 200:
                problems.append(f"job {job_id} item {k}: GET items answered {code}")
                continue
            table = pq.read_table(io.BytesIO(raw))
            direct = hexlab.simulate(BASE["preset"], **{**BASE["overrides"], **item["point"]})
            if set(table.column_names) != set(direct.series):
                problems.append(f"job {job_id} item {k}: columns differ")
            for name, values in direct.series.items():
                served = table.column(name).to_numpy(zero_copy_only=False) if name in table.column_names else None
                if served is None:
                    continue
                if values.dtype.kind in "fiub":
                    if not np.allclose(
                        served.astype(float), values.astype(float), rtol=1e-9, atol=1e-9, equal_nan=True
                    ):
                        problems.append(f"job {job_id} item {k}: column {name} differs")
                elif list(served) != list(values):
                    problems.append(f"job {job_id} item {k}: column {name} differs")
            for key in ("P_av_W", "energy_J", "tau_max_Nm", "mu_required_max", "steps", "feasible"):
                a, b = item["summary"].get(key), direct.summary.get(key)
                close = isinstance(a, float) and isinstance(b, float) and abs(a - b) <= 1e-9 * max(1.0, abs(b))
                if not (a == b or close):
                    problems.append(f"job {job_id} item {k}: summary {key} {a} ≠ {b}")
            checked += 1
    return checked, problems


def run(args: argparse.Namespace) -> dict[str, Any]:
    from playwright.sync_api import TimeoutError as PlaywrightTimeout
    from playwright.sync_api import sync_playwright

    with tempfile.TemporaryDirectory(prefix="hexlab-load-") as tmp_text:
        tmp = Path(tmp_text)
        load_before = os.getloadavg()
        proc, api, lab_url = start_server(tmp / "data", tmp / "server.log", max_queue=max(8, args.jobs))
        errors: list[str] = []
        report: dict[str, Any] = {
            "tabs": args.tabs,
            "jobs": args.jobs,
            "items_per_job": args.items,
            "cpus": os.cpu_count(),
            "load_before": [round(v, 2) for v in load_before],
        }
        try:
            time.sleep(3.0)
            report["rss_before_MiB"] = tree_rss_bytes(proc.pid) / 2**20
            report["rss_before_server_alone_MiB"] = rss_bytes(proc.pid) / 2**20
            sampler = Sampler(api, proc.pid)
            sampler.start()
            t_start = time.monotonic()
            with sync_playwright() as p:
                ctx = p.chromium.launch_persistent_context(
                    str(tmp / "profile"),
                    executable_path=str(nice_chromium(tmp)),
                    args=ARGS,
                    headless=True,
                    viewport={"width": 1000, "height": 650},
                )
                ctx.add_init_script(FRAME_COUNTER)
                pages, windows = [], []
                for i in range(args.tabs):
                    page = ctx.new_page()
                    count = [0]
                    page.on(
                        "console",
                        lambda m, i=i: errors.append(f"tab {i} console: {m.text}") if m.type == "error" else None,
                    )
                    page.on("pageerror", lambda e, i=i: errors.append(f"tab {i} page error: {e}"))
                    page.on(
                        "websocket",
                        lambda ws, count=count: ws.on("framereceived", lambda _: count.__setitem__(0, count[0] + 1)),
                    )
                    page.goto(lab_url)
                    pages.append(page)
                    windows.append(count)
                for i, page in enumerate(pages):  # the summary of a complete run is on screen
                    try:
                        left_ms = max(1_000.0, 1e3 * (t_start + 300 - time.monotonic()))
                        page.get_by_text("min NESM").first.wait_for(timeout=left_ms)
                    except PlaywrightTimeout:
                        errors.append(f"tab {i} showed no complete run within 300 s")
                t_ready = time.monotonic()
                report["tabs_ready_s"] = t_ready - t_start

                def submit(body: dict[str, Any]) -> tuple[int, dict[str, Any]]:
                    return _post(f"{api}/jobs", body)

                frames0 = [page.evaluate("window.__hexlabFrames") for page in pages]
                windows0 = [c[0] for c in windows]
                t_jobs = time.monotonic()
                with ThreadPoolExecutor(args.jobs) as pool:
                    answers = list(pool.map(submit, job_bodies(args.jobs, args.items)))
                job_ids = [body["id"] for code, body in answers if code == 202]
                errors += [f"POST /jobs answered {code}: {body}" for code, body in answers if code != 202]
                while time.monotonic() - t_jobs < 600:
                    states = [json.loads(_get(f"{api}/jobs/{j}")[1])["state"] for j in job_ids]
                    if all(s not in ("queued", "running") for s in states):
                        break
                    pages[0].wait_for_timeout(500)
                t_jobs_end = time.monotonic()
                report["jobs_wall_s"] = t_jobs_end - t_jobs
                while time.monotonic() - t_start < args.seconds:
                    pages[0].wait_for_timeout(500)
                elapsed = time.monotonic() - t_jobs
                frames = [page.evaluate("window.__hexlabFrames") - f0 for page, f0 in zip(pages, frames0)]
                report["fps_per_tab"] = [round(f / elapsed, 1) for f in frames]
                report["ws_windows_per_s_per_tab"] = [
                    round((c[0] - w0) / elapsed, 1) for c, w0 in zip(windows, windows0)
                ]
                ctx.close()
            time.sleep(5.0)  # tabs closed, jobs done: what stays
            sampler.stop()
            report["run_s"] = time.monotonic() - t_start
            report["rss_after_MiB"] = tree_rss_bytes(proc.pid) / 2**20
            report["rss_after_server_alone_MiB"] = rss_bytes(proc.pid) / 2**20
            report["rss_peak_MiB"] = max(sampler.rss) / 2**20 if sampler.rss else float("nan")
            lat = sampler.latencies
            report["health"] = {
                "samples": len(lat),
                "failures": len(sampler.failures),
                **{f"p{int(q * 100)}_ms": round(_pct(lat, q) * 1e3, 1) for q in (0.5, 0.95, 0.99)},
                "max_ms": round(max(lat) * 1e3, 1) if lat else None,
            }
            phases = {"tabs opening": (t_start, t_ready), "jobs": (t_jobs, t_jobs_end), "after": (t_jobs_end, 1e30)}
            report["health_p99_by_phase_ms"] = {
                name: round(_pct([lat for t, lat in sampler.samples if lo <= t < hi], 0.99) * 1e3, 1)
                for name, (lo, hi) in phases.items()
            }
            worst = sorted(sampler.samples, key=lambda sample: -sample[1])[:10]
            report["health_worst_ms_at_s_after_jobs"] = [(round(lat * 1e3), round(t - t_jobs, 1)) for t, lat in worst]
            errors += [f"/health: {f}" for f in sampler.failures[:20]]
            report["load_during"] = {
                "mean": round(statistics.fmean(sampler.load), 2) if sampler.load else None,
                "max": round(max(sampler.load), 2) if sampler.load else None,
            }
            checked, problems = check_items(api, job_ids)
            report["items_checked"] = checked
            errors += problems
        finally:
            stop_server(proc)
        log = (tmp / "server.log").read_text(errors="replace")
        if args.keep_log is not None:
            args.keep_log.write_text(log)
        report["server_log_errors"] = [
            line for line in log.splitlines() if "Traceback" in line or "ERROR" in line or "Warning" in line
        ][:20]
        report["errors"] = errors
    return report


def print_report(r: dict[str, Any]) -> None:
    h = r["health"]
    fps = r["fps_per_tab"]
    rows = [
        ("tabs × jobs × items", f"{r['tabs']} × {r['jobs']} × {r['items_per_job']}"),
        ("errors (HTTP, console, items)", str(len(r["errors"]))),
        ("items checked against hexlab.simulate", str(r["items_checked"])),
        ("/health samples (failures)", f"{h['samples']} ({h['failures']})"),
        ("/health p50 / p95 / p99 / max (ms)", f"{h['p50_ms']} / {h['p95_ms']} / {h['p99_ms']} / {h['max_ms']}"),
        (
            "server RSS with children before / peak / after (MiB)",
            f"{r['rss_before_MiB']:.0f} / {r['rss_peak_MiB']:.0f} / {r['rss_after_MiB']:.0f}",
        ),
        (
            "server process alone before / after (MiB)",
            f"{r['rss_before_server_alone_MiB']:.0f} / {r['rss_after_server_alone_MiB']:.0f}",
        ),
        ("frames/s per tab (min / median / max)", f"{min(fps)} / {statistics.median(fps)} / {max(fps)}"),
        ("ws windows/s per tab (median)", f"{statistics.median(r['ws_windows_per_s_per_tab'])}"),
        (
            "/health p99 while tabs open / jobs run / after (ms)",
            " / ".join(str(v) for v in r["health_p99_by_phase_ms"].values()),
        ),
        ("tabs ready after (s)", f"{r['tabs_ready_s']:.1f}"),
        ("jobs all ended after (s)", f"{r['jobs_wall_s']:.1f}"),
        ("run (s)", f"{r['run_s']:.0f}"),
        ("load average before (1/5/15 min)", " / ".join(str(v) for v in r["load_before"])),
        (
            "load average during (1 min: mean / max)",
            f"{r['load_during']['mean']} / {r['load_during']['max']} on {r['cpus']} CPUs",
        ),
    ]
    width = max(len(k) for k, _ in rows)
    print("hexlab under load")
    print("-" * (width + 30))
    for key, value in rows:
        print(f"{key:<{width}}  {value}")
    for err in r["errors"][:30]:
        print(f"  error: {err}")
    for line in r["server_log_errors"]:
        print(f"  server log: {line}")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m bench load", description=__doc__.splitlines()[0])
    parser.add_argument("--tabs", type=int, default=10)
    parser.add_argument("--jobs", type=int, default=10)
    parser.add_argument("--items", type=int, default=4, help="items per job")
    parser.add_argument("--seconds", type=float, default=90.0, help="least duration of the run with the tabs open")
    parser.add_argument("--json", type=Path, default=None, help="also write the figures to this file")
    parser.add_argument("--keep-log", type=Path, default=None, help="copy the server's log to this file")
    args = parser.parse_args(argv)
    if not CHROMIUM.exists():
        print(f"{CHROMIUM} not found: the load bench needs Debian's chromium")
        return 1
    report = run(args)
    print_report(report)
    if args.json is not None:
        args.json.write_text(json.dumps(report, indent=2))
    return 1 if report["errors"] else 0


if __name__ == "__main__":
    raise SystemExit(main())
