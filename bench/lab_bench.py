"""Benchmark of the live lab: control change → new motion on screen, and playback frame cost.

    python -m bench.lab_bench [--changes 12] [--seconds 4] [--clients 1,3,10] [--no-browser]

Starts the lab on a free port and measures, in two settings:

1. **websocket tabs** (:class:`server.lab.probe.LabProbe`, viser's protocol without rendering):
   *slider → new motion* is the time from sending a control change the way the browser does to
   receiving the new run's scene update (the rebuilt foot trajectories, sent in the same window
   as the new pose); *slider → full run* to receiving the summary of the full result (dynamics);
   then playback with 1, 3 and 10 tabs.
2. **Chromium tabs** (Debian's ``/usr/bin/chromium`` through Playwright, software WebGL, which
   competes with the server for the CPU): a control change on a tab (``LabSession.set_value``,
   the path a GUI event takes) to the swap of the new motion into its scene, messages flushed;
   then playback with 1, 3 and 10 real tabs (the goal: 30 frames/s in each of 10).

For playback: *frame update per tab* is the server time to pose one tab for one frame (robot
links, forces, support polygon, margins and the throttled readouts), *tick* the time for all
tabs, *rate* the achieved frames per second and *windows received* the update messages a tab
actually got per second. Prints medians and 90th percentiles.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
import time
from pathlib import Path

if __package__ in (None, ""):
    sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from bench.browser import ARGS, CHROMIUM  # noqa: E402

TAB_TIMEOUT_S = 180.0
"""How long a new Chromium tab may take to connect: software WebGL tabs that already play slow it."""


def _pct(values: list[float], q: float) -> float:
    if not values:
        return float("nan")
    values = sorted(values)
    return values[min(len(values) - 1, int(round(q * (len(values) - 1))))]


def _row(name: str, values: list[float], unit: str = "ms", scale: float = 1e3) -> tuple[str, str, str, str]:
    return (
        name,
        f"{statistics.median(values) * scale:.2f}" if values else "–",
        f"{_pct(values, 0.9) * scale:.2f}" if values else "–",
        f"{unit} (n={len(values)})",
    )


def _changes(session, count: int) -> tuple[list[float], list[float]]:
    """Time from set_value to the swapped-in motion and to the full run, for ``count`` changes."""
    motion, full = [], []
    for i in range(count):
        path, value = ("motion.speed", 0.07 + 0.003 * i) if i % 2 == 0 else ("gait.stroke", 0.06 + 0.002 * i)
        n_swaps = len(session.swaps)
        t0 = time.perf_counter()
        gen = session.set_value(path, round(value, 6))
        assert gen is not None and session.controller.wait(gen, timeout=30)
        swaps = [s for s in session.swaps[n_swaps:] if s[0] >= t0]
        if swaps:
            motion.append(swaps[0][0] - t0)
        done = [s for s in swaps if s[1]]
        if done:
            full.append(done[0][0] - t0)
        time.sleep(0.25)  # past the debounce: every change is a fresh one
    return motion, full


def _probe_changes(url: str, count: int) -> tuple[list[float], list[float]]:
    """Over the websocket: control change sent → new motion received, → full summary received."""
    from server.lab.probe import LabProbe

    probe = LabProbe(url)
    motion, full = [], []
    try:
        probe.wait_for(lambda m: "P_av" in str(m.get("updates", m.get("props", ""))), timeout=30)
        uuids = {"motion.speed": probe.gui_uuid("Speed (m/s)"), "gait.stroke": probe.gui_uuid("Stroke (m)")}
        time.sleep(0.5)
        for i in range(count):
            path, value = ("motion.speed", 0.071 + 0.003 * i) if i % 2 == 0 else ("gait.stroke", 0.061 + 0.002 * i)
            mark = len(probe.windows)
            t0 = time.perf_counter()
            probe.set_gui(uuids[path], round(value, 6))
            got = probe.wait_for(
                lambda m: m.get("type") == "LineSegmentsMessage" and m.get("name") == "/overlay/trajectories",
                timeout=30,
                since=mark,
            )
            if got:
                motion.append(got[0] - t0)
            done = probe.wait_for(
                lambda m: "P_av" in str(m.get("updates", "")) and "updating" not in str(m.get("updates", "")),
                timeout=30,
                since=mark,
            )
            if done:
                full.append(done[0] - t0)
            time.sleep(0.25)
    finally:
        probe.close()
    return motion, full


def _probe_playback(lab, url: str, counts: list[int], seconds: float) -> list[tuple[str, str, str, str]]:
    from server.lab.probe import LabProbe

    rows = []
    probes: list[LabProbe] = []
    try:
        for count in counts:
            while len(probes) < count:
                probes.append(LabProbe(url))
            sessions = lab.wait_for_sessions(count, timeout=60)
            time.sleep(1.0)
            rows += _playback(lab, sessions, seconds, lambda: [len(p.windows) for p in probes], f"{count} ws tab(s)")
    finally:
        for p in probes:
            p.close()
    return rows


def _playback(lab, sessions, seconds: float, counter, label: str, pump=None) -> list[tuple[str, str, str, str]]:
    for s in sessions:
        s.set_playing(True)
    time.sleep(0.3)
    for s in sessions:
        s.frame_times.clear()
    lab.tick_times.clear()
    before = counter()
    t0 = time.perf_counter()
    if pump is None:
        time.sleep(seconds)
    else:
        pump(seconds)
    elapsed = time.perf_counter() - t0
    after = counter()
    ticks = list(lab.tick_times)
    per_tab = [x for s in sessions for x in s.frame_times]
    got = [(a - b) / elapsed for a, b in zip(after, before)]
    return [
        _row(f"frame update per tab, {label}", per_tab),
        _row(f"playback tick (all tabs), {label}", ticks),
        (f"achieved playback rate, {label}", f"{len(ticks) / elapsed:.1f}", "", "frames/s"),
        (f"update windows received per tab, {label}", f"{statistics.median(got):.1f}", f"{min(got):.1f} min", "per s"),
    ]


def _controller_only(count: int) -> list[tuple[str, str, str, str]]:
    from hexlab import presets
    from server.lab.run import RunController

    marks: dict[int, list[float]] = {}
    ctl = RunController(
        presets.load(presets.DEFAULT),
        on_preview=lambda v: marks.setdefault(ctl.generation, []).append(time.perf_counter()),
        on_result=lambda v: marks.setdefault(ctl.generation, []).append(time.perf_counter()),
    )
    motion, full = [], []
    try:
        ctl.wait(ctl.request())
        for i in range(count):
            gen = ctl.set_value("motion.speed", round(0.07 + 0.003 * i, 6))
            t0 = ctl.requested_at[gen]
            ctl.wait(gen)
            got = marks.get(gen, [])
            if got:
                motion.append(got[0] - t0)
                full.append(got[-1] - t0)
            time.sleep(0.2)
    finally:
        ctl.close()
    return [_row("change → motion preview (no browser)", motion), _row("change → full run (no browser)", full)]


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--changes", type=int, default=12, help="control changes to time")
    parser.add_argument("--seconds", type=float, default=4.0, help="playback seconds per client count")
    parser.add_argument("--clients", default="1,3,10", help="tab counts for the playback measurement")
    parser.add_argument("--no-browser", action="store_true", help="skip the Chromium part")
    args = parser.parse_args(argv)
    counts = [int(c) for c in args.clients.split(",") if c.strip()]

    from server.lab.app import start_lab

    rows: list[tuple[str, str, str, str]] = []
    handle = start_lab(host="127.0.0.1", port=0)
    try:
        motion, full = _probe_changes(handle.url, args.changes)
        rows.append(_row("slider change → new motion received (ws tab)", motion))
        rows.append(_row("slider change → full-run summary received (ws tab)", full))
        deadline = time.monotonic() + 10
        while handle.lab.session_list() and time.monotonic() < deadline:  # the probe's tab is gone
            time.sleep(0.05)
        rows += _probe_playback(handle.lab, handle.url, counts, args.seconds)
    finally:
        handle.stop()

    if args.no_browser or not CHROMIUM.exists():
        if not args.no_browser:
            print(f"{CHROMIUM} not found: skipped the Chromium part")
        _print(rows)
        return 0

    from playwright.sync_api import sync_playwright

    handle = start_lab(host="127.0.0.1", port=0)
    lab = handle.lab
    received: dict[int, int] = {}
    try:
        with sync_playwright() as p, tempfile.TemporaryDirectory(prefix="hexlab-bench-") as tmp:
            ctx = p.chromium.launch_persistent_context(
                tmp, executable_path=str(CHROMIUM), args=ARGS, viewport={"width": 900, "height": 600}
            )
            pages = []

            def open_tab() -> None:
                page = ctx.new_page()
                key = len(pages)
                received[key] = 0

                def on_ws(ws) -> None:  # count the update windows the browser receives
                    def on_frame(_payload) -> None:
                        received[key] += 1

                    ws.on("framereceived", on_frame)

                page.on("websocket", on_ws)
                page.goto(handle.url)
                pages.append(page)
                lab.wait_for_sessions(len(pages), timeout=TAB_TIMEOUT_S)

            open_tab()
            first = lab.session_list()[0]
            pages[0].wait_for_timeout(1500)
            motion, full = _changes(first, args.changes)
            rows.append(_row("slider change → new motion swapped in (Chromium tab)", motion))
            rows.append(_row("slider change → full run swapped in (Chromium tab)", full))
            for count in counts:
                try:
                    while len(pages) < count:
                        open_tab()
                    sessions = lab.wait_for_sessions(count, timeout=TAB_TIMEOUT_S)
                except TimeoutError as err:  # the machine cannot start that many software-WebGL tabs
                    rows.append((f"{count} Chromium tabs", "–", "", f"not measured: {err}"))
                    break
                pages[0].wait_for_timeout(1000)
                rows += _playback(
                    lab,
                    sessions,
                    args.seconds,
                    lambda count=count: [received[k] for k in range(count)],
                    f"{count} Chromium tab(s)",
                    pump=lambda sec: pages[0].wait_for_timeout(sec * 1000),
                )
            ctx.close()
    finally:
        handle.stop()
    _print(rows)
    return 0


def _print(rows: list[tuple[str, str, str, str]]) -> None:
    width = max(len(r[0]) for r in rows)
    print(f"{'hexlab live lab':<{width}}  {'median':>8}  {'p90':>8}  unit")
    print("-" * (width + 32))
    for name, med, p90, unit in rows:
        print(f"{name:<{width}}  {med:>8}  {p90:>8}  {unit}")


if __name__ == "__main__":
    raise SystemExit(main())
