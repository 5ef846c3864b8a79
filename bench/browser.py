"""Debian's headless Chromium as the benches start it: software WebGL (SwiftShader), no network
calls of its own, a fresh profile each time (the caller's ``user_data_dir``)."""

from pathlib import Path

CHROMIUM = Path("/usr/bin/chromium")
ARGS = [
    "--headless",
    "--no-sandbox",
    "--enable-unsafe-swiftshader",
    "--use-angle=swiftshader",
    "--disable-background-networking",
    "--disable-component-update",
    "--no-first-run",
]
