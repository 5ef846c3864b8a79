"""Per-time-step cost of each pipeline stage on this machine, against the floor of one RNEA and
one QP solve measured in the same run.

Run with ``make bench`` (or ``python -m bench``). Prints a table of medians in µs per step.
"""

from __future__ import annotations

import statistics
import time
from collections.abc import Callable

import numpy as np
import pinocchio as pin
from qpsolvers import solve_qp

from hexlab import presets
from hexlab.contact import terrain_basis
from hexlab.distribution import FootConstraints, distribute
from hexlab.dynamics import InverseDynamics
from hexlab.kinematics import inverse_kinematics, joint_accelerations, joint_rates, relative_foot_motion
from hexlab.pipeline import contact_params, foot_geometry, pinocchio_states, robot_model
from hexlab.planner import plan
from hexlab.simulate import simulate
from hexlab.stability import margins_over_time

REPEATS = 5


def _median_us(fn: Callable[[], object], per: int, repeats: int = REPEATS) -> float:
    """Median wall time of ``fn`` over ``repeats`` runs, divided by ``per`` items, in µs."""
    samples = []
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        samples.append(time.perf_counter() - start)
    return statistics.median(samples) / per * 1e6


def main(preset: str = "tripod-flat") -> dict[str, float]:
    scenario = presets.load(preset)
    motion = plan(scenario)
    n = len(motion.t)
    rm = robot_model(motion.robot)
    dyn = InverseDynamics(rm)
    q, v, a = pinocchio_states(rm, motion)
    gammas, _, _, _ = foot_geometry(motion, contact_params(motion))
    up = np.broadcast_to([0.0, 0.0, 1.0], (6, 3))
    feet = FootConstraints(terrain_basis(up), mu=motion.terrain.mu)
    steps = [dyn.step(q[k], v[k], a[k], gammas[k]) for k in range(n)]

    rot = motion.base_rotation
    rel = motion.feet - motion.base_position[:, None]

    def ik() -> None:
        k, kd, kdd = relative_foot_motion(rot, motion.omega, motion.omega_dot, rel,
                                          motion.feet_velocity - motion.base_velocity[:, None],
                                          motion.feet_acceleration - motion.base_acceleration[:, None])
        qq = inverse_kinematics(motion.robot, k)
        qd = joint_rates(motion.robot, qq, kd)
        joint_accelerations(motion.robot, qq, qd, kdd)

    def rnea_all() -> None:
        for k in range(n):
            dyn.step(q[k], v[k], a[k], gammas[k])

    def qp_all() -> None:
        for k in range(n):
            distribute(steps[k], motion.contact[k], feet, 6.0)

    zeros = np.zeros((n, 3))

    def stability_all() -> None:
        margins_over_time(motion.com, motion.feet, motion.contact, motion.robot.mass, zeros, zeros,
                          motion.com[:, :2])

    # the floor: one bare RNEA and one bare QP of the same size, per step
    P = np.eye(9)
    G = np.vstack([np.eye(9), -np.eye(9)])
    h = np.ones(18)
    A = np.ones((6, 9))
    b = np.ones(6)

    def floor() -> None:
        for k in range(n):
            pin.rnea(rm.model, dyn.data, q[k], v[k], a[k])
            solve_qp(P, np.zeros(9), G, h, A, b, solver="daqp")

    rows = {
        "planning (trunk, feet)": _median_us(lambda: plan(scenario), n),
        "IK + rates + accelerations": _median_us(ik, n),
        "RNEA + Jacobians (affine τ)": _median_us(rnea_all, n),
        "QP distribution": _median_us(qp_all, n),
        "stability (SSM, NESM, DGSM, ZMP)": _median_us(stability_all, n),
        "whole pipeline (simulate)": _median_us(lambda: simulate(scenario), n),
        "floor: one RNEA + one QP": _median_us(floor, n),
    }
    rows["ratio pipeline / floor"] = rows["whole pipeline (simulate)"] / rows["floor: one RNEA + one QP"]
    print(f"hexlab pipeline benchmark: preset {preset}, {n} steps, median of {REPEATS} runs")
    print(f"{'stage':34s} {'µs / step':>10s}")
    for name, value in rows.items():
        print(f"{name:34s} {value:10.1f}")
    return rows


if __name__ == "__main__":
    main()
