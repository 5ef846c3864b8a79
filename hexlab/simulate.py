"""Scenario → result: plan the motion, solve the dynamics, measure energy and stability.

``simulate(scenario)`` is the one entry point of the CLI, the REST API and the live lab. It
raises :class:`~hexlab.errors.UnreachableFootError` (a ``ValueError`` naming leg and time)
for a request the legs cannot follow; friction- or torque-infeasible and tipping steps are not
errors — the summary says ``feasible: false`` and lists them in ``warnings``.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from hexlab.errors import InputError
from hexlab.pipeline import dynamics_series
from hexlab.planner import MotionPlan, plan
from hexlab.results import Result, joint_columns, json_safe, leg_columns
from hexlab.scenario import Scenario
from hexlab.stability import margins_over_time


def simulate(
    scenario: Scenario,
    *,
    kinematics_only: bool = False,
    motion: MotionPlan | None = None,
    progress: Callable[[int, int], None] | None = None,
) -> Result:
    """Run ``scenario``: plan the motion, then (unless ``kinematics_only``) solve the inverse
    dynamics, the force distribution, energy and stability.

    Args:
        scenario: the run's input.
        kinematics_only: skip the inverse dynamics, the QP and the energy.
        motion: the scenario's plan when the caller already has it (the lab plans first to show
            the new motion at once); it must be ``plan(scenario)``.
        progress: called as ``progress(done, total)`` while the dynamics are solved, once per time
            step (``total`` steps; not called with ``kinematics_only``).

    Returns:
        The :class:`~hexlab.results.Result` (series in G0, SI units; summary; extras).

    Raises:
        hexlab.errors.UnreachableFootError: a foothold out of reach (names leg and time).
        hexlab.errors.InputError: ``motion`` was planned for another scenario.
    """
    if motion is None:
        motion = plan(scenario)
    elif motion.scenario != scenario:
        raise InputError("simulate: the motion given was planned for another scenario")
    series = kinematic_series(motion)
    summary: dict[str, Any] = {
        "feasible": True,
        "warnings": list(motion.warnings),
        "duration_s": float(motion.t[-1]),
        "distance_m": motion.distance,
        "mass_kg": motion.robot.mass,
        "steps": len(motion.t),
        "cycle_ends_s": motion.cycle_ends.tolist(),
    }
    extras: dict[str, Any] = {"plan": motion}
    if kinematics_only:
        series.update(margins_over_time(motion.com, motion.feet, motion.contact))
    else:
        dyn_series, dyn_summary, dyn_extras = dynamics_series(motion, progress=progress)
        series.update(dyn_series)
        summary["warnings"] += dyn_summary.pop("warnings")
        summary.update(dyn_summary)
        extras.update(dyn_extras)
    summary["ssm_min_m"] = float(np.min(series["ssm_m"]))
    summary["nesm_min_m"] = float(np.min(series["nesm_m"]))
    if summary["ssm_min_m"] < 0.0:
        k = int(np.argmin(series["ssm_m"]))
        summary["warnings"].append(
            f"statically unstable: the COM leaves the support polygon (SSM "
            f"{summary['ssm_min_m'] * 1e3:.1f} mm at t = {motion.t[k]:.2f} s)"
        )
    return Result(scenario=scenario, series=series, summary=json_safe(summary), extras=extras)


def kinematic_series(motion: MotionPlan) -> dict[str, np.ndarray]:
    """The kinematic columns of a plan (docs/columns.md: ``t`` to ``com_z``).

    Args:
        motion: the planned run (world frame G0, SI units).

    Returns:
        Column name → values, each shape ``(n,)``: time (s), base pose in G0 (m; unit quaternion
        w, x, y, z), joint angles, rates and accelerations (rad, rad/s, rad/s²), feet in G0 (m),
        contact flags (0/1) and the COM in G0 (m).
    """
    n = len(motion.t)
    quat = motion.base_quaternion
    columns: dict[str, np.ndarray] = {"t": motion.t}
    columns.update(zip(("base_x", "base_y", "base_z"), motion.base_position.T))
    columns.update(zip(("base_qw", "base_qx", "base_qy", "base_qz"), quat.T))
    for prefix, values in (("q", motion.q), ("qd", motion.qd), ("qdd", motion.qdd)):
        columns.update(zip(joint_columns(prefix), values.reshape(n, 18).T))
    columns.update(zip(leg_columns("foot"), motion.feet.reshape(n, 18).T))
    columns.update(zip(leg_columns("contact", suffixes=("",)), motion.contact.astype(np.int8).T))
    columns.update(zip(("com_x", "com_y", "com_z"), motion.com.T))
    return columns
