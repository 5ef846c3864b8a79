"""Sweep duty factor × speed on the everyday tripod scenario and print energy and stability.

    .venv/bin/python examples/duty_factor_sweep.py [--cycles N]

The same sweep runs in the background through the REST API as a job (docs/api.md).
"""

from __future__ import annotations

import argparse
import itertools

from hexlab import presets
from hexlab.simulate import simulate


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cycles", type=int, default=3, help="gait cycles per run")
    args = parser.parse_args()
    base = presets.load("tripod-flat").with_overrides({"gait.cycles": args.cycles})
    print(f"{'DF':>5} {'v (m/s)':>8} {'P_av (W)':>9} {'E_s':>7} {'NESM (mm)':>10} {'DGSM':>7} feasible")
    for duty, speed in itertools.product((0.5, 2 / 3, 0.75), (0.06, 0.1)):
        summary = simulate(base.with_overrides({"gait.duty_factor": duty, "motion.speed": speed})).summary
        print(f"{duty:5.2f} {speed:8.2f} {summary['P_av_W']:9.3f} {summary['E_s']:7.3f} "
              f"{summary['nesm_min_m'] * 1e3:10.2f} {summary['dgsm_min']:7.3f} {summary['feasible']}")


if __name__ == "__main__":
    main()
