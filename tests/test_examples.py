"""The examples run and print what they promise."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_duty_factor_sweep_prints_one_row_per_run() -> None:
    out = subprocess.run([sys.executable, str(ROOT / "examples" / "duty_factor_sweep.py"), "--cycles", "1"],
                         capture_output=True, text=True, check=True, cwd=ROOT).stdout.splitlines()
    assert out[0].split()[0] == "DF" and len(out) == 1 + 6
    assert all(line.split()[-1] in ("True", "False") for line in out[1:])
