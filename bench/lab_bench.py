"""Benchmark of the live lab: control change → new motion on screen, and playback frame cost.

    python -m bench.lab_bench [--changes 12] [--seconds 4] [--clients 1,3]

Starts the lab on a free port and opens real tabs in headless Chromium (Debian's
``/usr/bin/chromium`` through Playwright, software WebGL), then measures on the server side:

* **change → motion**: from a programmatic control change on a tab (the same path a GUI event
  takes: ``LabSession.set_value``) to the swap of the new motion into that tab's scene with its
  messages flushed to the browser; and to the full run (dynamics, summary, plots);
* **frame update**: the time to pose one tab for one playback frame (robot links, forces, support
  polygon, margins, throttled readouts) and one whole tick for all tabs, with 1 and 3 tabs playing;
  the achieved tick rate; and the scene-update messages each browser actually received per second.

Prints a table of medians (and 90th percentiles). Without Chromium only the change timings of the
run controller are measured.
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

CHROMIUM = Path("/usr/bin/chromium")
ARGS = ["--headless", "--no-sandbox", "--enable-unsafe-swiftshader", "--use-angle=swiftshader",
        "--disable-background-networking", "--disable-component-update", "--no-first-run"]


def _pct(values: list[float], q: float) -> float:
    if not values:
        return float("nan")
    values = sorted(values)
    return values[min(len(values) - 1, int(round(q * (len(values) - 1))))]


def _row(name: str, values: list[float], unit: str = "ms", scale: float = 1e3) -> tuple[str, str, str, str]:
    return (name, f"{statistics.median(values) * scale:.2f}" if values else "–",
            f"{_pct(values, 0.9) * scale:.2f}" if values else "–", f"{unit} (n={len(values)})")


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


def _controller_only(count: int) -> list[tuple[str, str, str, str]]:
    from hexlab import presets
    from server.lab_run import RunController

    marks: dict[int, list[float]] = {}
    ctl = RunController(presets.load(presets.DEFAULT),
                        on_preview=lambda v: marks.setdefault(ctl.generation, []).append(time.perf_counter()),
                        on_result=lambda v: marks.setdefault(ctl.generation, []).append(time.perf_counter()))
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
    parser.add_argument("--clients", default="1,3", help="tab counts for the playback measurement")
    args = parser.parse_args(argv)
    counts = [int(c) for c in args.clients.split(",") if c.strip()]

    rows: list[tuple[str, str, str, str]] = []
    if not CHROMIUM.exists():
        print(f"{CHROMIUM} not found: measuring the run controller only (no tabs, no playback)")
        rows += _controller_only(args.changes)
        _print(rows)
        return 0

    from playwright.sync_api import sync_playwright

    from server.lab import start_lab

    handle = start_lab(host="127.0.0.1", port=0)
    lab = handle.lab
    received: dict[int, int] = {}
    try:
        with sync_playwright() as p, tempfile.TemporaryDirectory(prefix="hexlab-bench-") as tmp:
            ctx = p.chromium.launch_persistent_context(tmp, executable_path=str(CHROMIUM), args=ARGS,
                                                       viewport={"width": 900, "height": 600})
            pages = []

            def open_tab() -> None:
                page = ctx.new_page()
                key = len(pages)
                received[key] = 0

                def on_ws(ws) -> None:  # count the scene/GUI update windows the browser receives
                    def on_frame(_payload) -> None:
                        received[key] += 1
                    ws.on("framereceived", on_frame)
                page.on("websocket", on_ws)
                page.goto(handle.url)
                pages.append(page)
                lab.wait_for_sessions(len(pages), timeout=60)

            open_tab()
            first = lab.session_list()[0]
            pages[0].wait_for_timeout(1500)
            motion, full = _changes(first, args.changes)
            rows.append(_row("slider change → new motion in the tab", motion))
            rows.append(_row("slider change → full run (dynamics, summary, plots)", full))

            for count in counts:
                while len(pages) < count:
                    open_tab()
                sessions = lab.wait_for_sessions(count, timeout=60)
                for s in sessions:
                    s.set_playing(True)
                pages[0].wait_for_timeout(1000)
                for s in sessions:
                    s.frame_times.clear()
                lab.tick_times.clear()
                start_counts = dict(received)
                t0 = time.perf_counter()
                pages[0].wait_for_timeout(args.seconds * 1000)  # keeps Playwright's event loop pumping
                elapsed = time.perf_counter() - t0
                ticks = list(lab.tick_times)
                per_tab = [x for s in sessions for x in s.frame_times]
                rows.append(_row(f"frame update per tab, {count} tab(s) playing", per_tab))
                rows.append(_row(f"playback tick (all tabs), {count} tab(s)", ticks))
                rate = len(ticks) / elapsed
                msgs = [(received[k] - start_counts.get(k, 0)) / elapsed for k in range(count)]
                rows.append((f"achieved playback rate, {count} tab(s)", f"{rate:.1f}", "", "frames/s"))
                rows.append((f"update windows received per tab, {count} tab(s)", f"{statistics.median(msgs):.1f}",
                             f"{min(msgs):.1f} min", "per s"))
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
