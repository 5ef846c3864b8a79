"""Scenario → result: plan the motion, solve the dynamics, measure energy and stability.

``simulate(scenario)`` is the one entry point of the CLI, the REST API and the live lab. It
raises :class:`~hexlab.kinematics.UnreachableFootError` (a ``ValueError`` naming leg and time)
for a request the legs cannot follow; friction- or torque-infeasible steps are not errors — the
summary says ``feasible: false`` and lists them in ``warnings``.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from hexlab.frames import matrix_to_quaternion
from hexlab.planner import MotionPlan, plan
from hexlab.results import Result, joint_columns, json_safe, leg_columns
from hexlab.scenario import Scenario
from hexlab.stability import nesm, ssm, support_polygon


def simulate(scenario: Scenario, kinematics_only: bool = False) -> Result:
    """Run ``scenario``; with ``kinematics_only`` skip the inverse dynamics and the QP."""
    motion = plan(scenario)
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
    static = static_stability(motion)
    series.update(static)
    summary["ssm_min_m"] = float(np.min(static["ssm_m"]))
    summary["nesm_min_m"] = float(np.min(static["nesm_m"]))
    extras: dict[str, Any] = {"plan": motion}
    if not kinematics_only:
        from hexlab.pipeline import dynamics_series

        dyn_series, dyn_summary, dyn_extras = dynamics_series(motion)
        series.update(dyn_series)
        summary["warnings"] += dyn_summary.pop("warnings")
        summary.update(dyn_summary)
        extras.update(dyn_extras)
    return Result(scenario=scenario, series=series, summary=json_safe(summary), extras=extras)


def kinematic_series(motion: MotionPlan) -> dict[str, np.ndarray]:
    """The kinematic columns of ARCHITECTURE.md from a plan."""
    n = len(motion.t)
    quat = matrix_to_quaternion(motion.base_rotation)
    columns: dict[str, np.ndarray] = {"t": motion.t}
    columns.update(zip(("base_x", "base_y", "base_z"), motion.base_position.T))
    columns.update(zip(("base_qw", "base_qx", "base_qy", "base_qz"), quat.T))
    for prefix, values in (("q", motion.q), ("qd", motion.qd), ("qdd", motion.qdd)):
        columns.update(zip(joint_columns(prefix), values.reshape(n, 18).T))
    columns.update(zip(leg_columns("foot"), motion.feet.reshape(n, 18).T))
    columns.update(zip(leg_columns("contact", ("",)), motion.contact.astype(np.int8).T))
    columns.update(zip(("com_x", "com_y", "com_z"), motion.com.T))
    return columns


def static_stability(motion: MotionPlan) -> dict[str, np.ndarray]:
    """SSM and NESM (m) at every step, and the legs (1..6) at the ends of the least-stable edge."""
    n = len(motion.t)
    out = {name: np.empty(n) for name in ("ssm_m", "nesm_m")}
    edge = np.zeros((n, 2), dtype=np.int8)
    for k in range(n):
        legs = np.flatnonzero(motion.contact[k])
        feet = motion.feet[k, legs]
        polygon = support_polygon(feet)
        out["ssm_m"][k] = ssm(motion.com[k], feet, polygon).value
        margin = nesm(motion.com[k], feet, polygon)
        out["nesm_m"][k] = margin.value
        if margin.edge >= 0:
            a, b = polygon[margin.edge], polygon[(margin.edge + 1) % len(polygon)]
            edge[k] = legs[a] + 1, legs[b] + 1
    out["nesm_edge_a"], out["nesm_edge_b"] = edge.T
    return out
