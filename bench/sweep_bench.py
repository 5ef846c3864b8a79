"""Sweep throughput on this machine: points per second at 1 and N workers, the parallel efficiency,
the start-up (time to the first finished point) and the per-point overhead against ``simulate``
alone, for the local pool and for a Dask ``LocalCluster`` — all measured in the same run.

Run with ``make bench`` (or ``python -m bench.sweep_bench [POINTS] [WORKERS]``). The sweep is
tripod-flat (three cycles, h = 0.02 s) over speed × duty factor.
"""

from __future__ import annotations

import logging
import os
import sys
import time

import numpy as np

from hexlab import presets
from hexlab.engine import run_point, run_points
from hexlab.sweep import sweep_scenarios


def scenarios(points: int) -> list:
    """``points`` scenarios of tripod-flat: speeds × duty factors, the last varying fastest."""
    duty = [0.5, 0.55, 0.6, 0.65, 0.7, 0.75, 0.8, 0.85, 0.9, 0.6]
    speeds = np.linspace(0.04, 0.16, max(1, -(-points // len(duty)))).round(4).tolist()
    grid = {"motion.speed": speeds, "gait.duty_factor": duty}
    return [scenario for _, scenario in sweep_scenarios(presets.load("tripod-flat"), grid)][:points]


def _timed(runs) -> tuple[float, float]:
    """Wall time of the whole iteration and of its first item (s)."""
    start = time.perf_counter()
    first = None
    for _ in runs:
        first = first if first is not None else time.perf_counter() - start
    return time.perf_counter() - start, first or 0.0


def main(points: int = 200, workers: int = 2) -> dict[str, float]:
    items = scenarios(points)
    run_point(items[0])  # warm: the robot model and solver set-up of this process
    start = time.perf_counter()
    for scenario in items:
        run_point(scenario)
    alone = time.perf_counter() - start  # simulate alone, point after point, in this process
    rows: dict[str, tuple[float, float, int]] = {"serial (1 process)": (alone, 0.0, 1)}
    rows[f"local pool, {workers} workers"] = (*_timed(run_points(items, workers=workers)), workers)
    try:
        from distributed import Client, LocalCluster
    except ImportError:  # the cluster extra is not installed
        pass
    else:
        start = time.perf_counter()
        with LocalCluster(n_workers=workers, threads_per_worker=1, dashboard_address=None,
                          silence_logs=logging.ERROR) as cluster, Client(cluster) as client:
            up = time.perf_counter() - start
            wall, first = _timed(run_points(items, scheduler=client))
        rows[f"Dask LocalCluster, {workers} workers"] = (wall + up, first + up, workers)
    print(f"hexlab sweep benchmark: {points} points of tripod-flat (3 cycles, h = 0.02 s), "
          f"{os.cpu_count()} CPUs, load {os.getloadavg()[0]:.2f}")
    print(f"{'engine':32s} {'wall s':>8s} {'points/s':>9s} {'speed-up':>9s} {'efficiency':>10s} "
          f"{'first s':>8s} {'overhead ms/point':>18s}")
    result = {}
    for name, (wall, first, n) in rows.items():
        speedup = alone / wall
        overhead = (n * wall - alone) / points * 1e3  # worker time per point beyond simulate alone
        print(f"{name:32s} {wall:8.2f} {points / wall:9.2f} {speedup:9.2f} {speedup / n:10.2f} {first:8.2f} "
              f"{overhead:18.1f}")
        result[name] = speedup / n
    return result


if __name__ == "__main__":
    main(*(int(a) for a in sys.argv[1:3]))
