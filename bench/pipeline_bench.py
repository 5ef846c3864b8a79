"""Per-time-step cost of each pipeline stage, and the whole run against the floor of one RNEA and
one QP solve, measured in the same run (docs/performance.md).

Run with ``make bench`` (or ``python -m bench.pipeline_bench [--rounds 5]``). Prints, per preset
(tripod-flat, and the DF 3/4 crab bank-crab), the stage medians in µs per step and the ratio of
the whole dynamic run to the floor, per round: min, median and max over the rounds. The floor of
a step is one bare ``pinocchio.rnea`` at its state plus one bare ``daqp.solve`` of the step's own
stated QP (the same shape and data the distribution solves first); a second floor calls daqp's C
function directly (:mod:`hexlab.daqp_direct`, as the pipeline does) instead of ``daqp.solve``,
and the ratio is given against both. Then the kinematics-only run
in µs per step and the batch throughput: three-cycle tripod-flat scenarios per second per core.

Times are CPU time of this process (``time.process_time``), which the other processes on a
shared machine disturb less than wall time; the ratios are what to compare between machines.
"""

from __future__ import annotations

import argparse
import statistics
import time
from collections.abc import Callable
from typing import Any

import daqp
import numpy as np
import pinocchio as pin

from hexlab import daqp_direct, presets
from hexlab.contact import terrain_basis
from hexlab.distribution import FootConstraints, distribute, distribute_run
from hexlab.dynamics import InverseDynamics
from hexlab.kinematics import inverse_kinematics, joint_accelerations, joint_rates, relative_foot_motion
from hexlab.pipeline import contact_params, foot_geometry, pinocchio_states, robot_model
from hexlab.planner import plan
from hexlab.simulate import simulate
from hexlab.stability import margins_over_time

REPEATS = 5
ROUNDS = 5
PRESETS = ("tripod-flat", "bank-crab")


def _cpu_us(fn: Callable[[], object], per: int, repeats: int = REPEATS) -> float:
    """Median CPU time of ``fn`` over ``repeats`` runs, divided by ``per`` items, in µs."""
    samples = []
    for _ in range(repeats):
        start = time.process_time()
        fn()
        samples.append(time.process_time() - start)
    return statistics.median(samples) / per * 1e6


def _stated_qps(steps: list[Any], contact: np.ndarray, feet: list[FootConstraints], limit: float) -> list[tuple]:
    """The arguments of the first daqp solve of each step's distribution (its stated QP)."""
    found: list[tuple] = []
    solve = daqp.solve

    def capture(*args: Any, **settings: Any) -> Any:
        if len(found) == current[0]:
            found.append(tuple(np.array(a, copy=True) for a in args))
        return solve(*args, **settings)

    current = [0]
    daqp.solve = capture
    try:
        for k, step in enumerate(steps):
            current[0] = k
            distribute(step, contact[k], feet[k], limit)
    finally:
        daqp.solve = solve
    return found


def preset_rows(preset: str, rounds: int) -> dict[str, Any]:
    """Stage costs (µs per step) and the run / floor ratio of ``rounds`` rounds for ``preset``."""
    scenario = presets.load(preset)
    motion = plan(scenario)
    n = len(motion.t)
    rm = robot_model(motion.robot)
    dyn = InverseDynamics(rm)
    q, v, a = pinocchio_states(rm, motion)
    gammas, normals, _, _ = foot_geometry(motion, contact_params(motion))
    if scenario.dynamics.friction_frame == "terrain":  # the run's own friction frames, as the pipeline has them
        bases = motion.terrain.orientation @ terrain_basis(normals)
    else:
        bases = np.broadcast_to(terrain_basis(np.array([0.0, 0.0, 1.0])), (n, 6, 3, 3))
    feet = [FootConstraints(bases[k], mu=motion.terrain.mu, model=scenario.dynamics.friction_model) for k in range(n)]
    steps = dyn.steps(q, v, a, gammas, motion.feet)
    qps = _stated_qps(steps, motion.contact, feet, motion.robot.torque_limit)

    rot = motion.base_rotation
    rel = motion.feet - motion.base_position[:, None]

    def ik() -> None:
        k, kd, kdd = relative_foot_motion(
            rot,
            motion.omega,
            motion.omega_dot,
            rel,
            motion.feet_velocity - motion.base_velocity[:, None],
            motion.feet_acceleration - motion.base_acceleration[:, None],
        )
        qq = inverse_kinematics(motion.robot, k)
        qd = joint_rates(motion.robot, qq, kd)
        joint_accelerations(motion.robot, qq, qd, kdd)

    def rnea_all() -> None:
        dyn.steps(q, v, a, gammas, motion.feet)

    def qp_all() -> None:
        distribute_run(steps, motion.contact, feet, motion.robot.torque_limit)

    zeros = np.zeros((n, 3))

    def stability_all() -> None:
        margins_over_time(motion.com, motion.feet, motion.contact, motion.robot.mass, zeros, zeros, motion.com[:, :2])

    data = rm.model.createData()

    def floor() -> None:
        for k in range(n):
            pin.rnea(rm.model, data, q[k], v[k], a[k])
            daqp.solve(*qps[k])

    direct = [daqp_direct.Batch(*(np.asarray(x)[None] for x in qp[:5]), qp[5]) for qp in qps]

    def floor_direct() -> None:
        for k in range(n):
            pin.rnea(rm.model, data, q[k], v[k], a[k])
            direct[k].solve(0)

    rows: dict[str, Any] = {
        "planning + IK (plan)": _cpu_us(lambda: plan(scenario), n),
        "  of which IK + rates + accelerations": _cpu_us(ik, n),
        "RNEA + Jacobians (affine τ)": _cpu_us(rnea_all, n),
        "QP distribution + μ*": _cpu_us(qp_all, n),
        "stability (SSM, NESM, DGSM, ZMP)": _cpu_us(stability_all, n),
    }
    whole, floors, lows, ratios, direct_ratios = [], [], [], [], []
    for _ in range(rounds):  # run and floors in turns, so the machine's load weighs on all alike
        w, f = _cpu_us(lambda: simulate(scenario), n, repeats=3), _cpu_us(floor, n, repeats=3)
        low = _cpu_us(floor_direct, n, repeats=3)
        whole.append(w)
        floors.append(f)
        lows.append(low)
        ratios.append(w / f)
        direct_ratios.append(w / low)
    rows["whole dynamic run (simulate)"] = statistics.median(whole)
    rows["floor: one RNEA + one daqp solve"] = statistics.median(floors)
    rows["floor, daqp's C function called directly"] = statistics.median(lows)
    rows["steps"] = n
    rows["ratios"] = ratios
    rows["direct_ratios"] = direct_ratios
    return rows


def kinematics_us(preset: str = "tripod-flat") -> float:
    """A kinematics-only run of ``preset`` in µs per step."""
    scenario = presets.load(preset)
    n = simulate(scenario, kinematics_only=True).steps
    return _cpu_us(lambda: simulate(scenario, kinematics_only=True), n)


def batch_per_core(preset: str = "tripod-flat", count: int = 10) -> float:
    """Full dynamic runs of ``preset`` (three cycles) per CPU second, one after another."""
    scenario = presets.load(preset)
    simulate(scenario)
    start = time.process_time()
    for _ in range(count):
        simulate(scenario)
    return count / (time.process_time() - start)


def main(argv: list[str] | None = None) -> dict[str, Any]:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rounds", type=int, default=ROUNDS, help="rounds of run and floor per preset")
    args = parser.parse_args(argv)
    results: dict[str, Any] = {}
    for preset in PRESETS:
        rows = preset_rows(preset, args.rounds)
        results[preset] = rows
        ratios, direct_ratios = rows.pop("ratios"), rows.pop("direct_ratios")
        n = rows.pop("steps")
        print(f"hexlab pipeline benchmark: preset {preset}, {n} steps, CPU µs per step (medians)")
        print(f"{'stage':40s} {'µs / step':>10s}")
        for name, value in rows.items():
            print(f"{name:40s} {value:10.1f}")
        print(
            f"{'ratio whole run / floor':40s} {statistics.median(ratios):10.2f}   "
            f"(min {min(ratios):.2f}, max {max(ratios):.2f} over {len(ratios)} rounds)"
        )
        print(
            f"{'ratio whole run / direct-call floor':40s} {statistics.median(direct_ratios):10.2f}   "
            f"(min {min(direct_ratios):.2f}, max {max(direct_ratios):.2f})"
        )
        print()
        rows["ratios"], rows["direct_ratios"] = ratios, direct_ratios
    kin = kinematics_us()
    batch = batch_per_core()
    print(f"{'kinematics-only run, tripod-flat':40s} {kin:10.1f} µs / step")
    print(f"{'batch: three-cycle tripod-flat runs':40s} {batch:10.1f} per CPU second (one core)")
    results["kinematics_us"], results["batch_per_core"] = kin, batch
    return results


if __name__ == "__main__":
    main()
