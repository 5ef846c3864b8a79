"""Per-time-step cost of each pipeline stage, and the whole run against the floor of one RNEA and
one QP solve, measured in the same run (docs/performance.md).

Run with ``make bench`` (or ``python -m bench.pipeline_bench [--rounds 5]``). Prints, per preset
(tripod-flat, and the DF 3/4 crab bank-crab), the stage medians in µs per step and the ratio of
the whole dynamic run to the floor, per round: min, median and max over the rounds. The floor of
a step is one bare ``pinocchio.rnea`` at its state plus one bare ``daqp.solve`` of the step's own
stated QP in full (its balance and slip rows as equalities, then its inequalities: the problem
the distribution solves first); a second floor calls daqp's C function directly
(:mod:`hexlab.daqp_direct`, as the pipeline does) instead of ``daqp.solve``, and a third solves,
that way, the same QP as the pipeline hands it to daqp, in the coordinates of the forces that meet
the equalities (the strictest floor). The ratio is given against all three. Then the
kinematics-only run in µs per step and the batch throughput: three-cycle tripod-flat scenarios
per second per core.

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
from hexlab.distribution import FootConstraints, _steps, distribute_run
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


def _stated_qp(step: Any, mu: float) -> tuple[np.ndarray, ...]:
    """A step's stated QP as daqp takes it in full (H, f, A, upper, lower, sense): the balance and
    slip rows as equalities, then ``F·n ≥ 0``, the torque limits and the friction faces at μ. (The
    distribution solves the same problem in the coordinates of the forces that meet the
    equalities, :func:`_reduced_qp`.)"""
    g_tau, h_tau = step.torque_rows()
    rhs = np.concatenate([step.b, np.zeros(len(step.slip))])
    rows = np.vstack([step.A, step.slip, -step.normals, g_tau, step.friction_rows(mu)])
    upper = np.concatenate([rhs, np.zeros(len(step.legs)), h_tau, np.zeros(len(step.static) * step.sides)])
    lower = np.concatenate([rhs, np.full(len(upper) - len(rhs), -1e30)])
    sense = np.zeros(len(upper), dtype=np.int32)
    sense[: len(rhs)] = 5
    return (*step.objective(), rows, upper, lower, sense)


def _reduced_qp(step: Any) -> tuple[np.ndarray, ...]:
    """The same QP as the distribution hands it to daqp: in the coordinates of the forces that
    meet the equalities, inequality rows only."""
    reduced = step.reduced
    return (reduced.hessian, reduced.linear, *reduced.stated)


def _one_problem(
    H: np.ndarray, f: np.ndarray, A: np.ndarray, upper: np.ndarray, lower: np.ndarray, sense: np.ndarray
) -> daqp_direct.Batch:
    """One QP for daqp's C function, called directly (:class:`hexlab.daqp_direct.Batch`)."""
    return daqp_direct.Batch(H, f, A[None], upper[None], lower[None], sense)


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
    limit = motion.robot.torque_limit
    built = _steps(steps, motion.contact, feet, limit, reduce=True)
    qps = [_stated_qp(step, motion.terrain.mu) for step in built]
    reduced_qps = [_reduced_qp(step) for step in built]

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

    direct, reduced = [_one_problem(*qp) for qp in qps], [_one_problem(*qp) for qp in reduced_qps]

    def floor_direct() -> None:
        for k in range(n):
            pin.rnea(rm.model, data, q[k], v[k], a[k])
            direct[k].solve(0)

    def floor_reduced() -> None:
        for k in range(n):
            pin.rnea(rm.model, data, q[k], v[k], a[k])
            reduced[k].solve(0)

    rows: dict[str, Any] = {
        "planning + IK (plan)": _cpu_us(lambda: plan(scenario), n),
        "  of which IK + rates + accelerations": _cpu_us(ik, n),
        "RNEA + Jacobians (affine τ)": _cpu_us(rnea_all, n),
        "QP distribution + μ*": _cpu_us(qp_all, n),
        "stability (SSM, NESM, DGSM, ZMP)": _cpu_us(stability_all, n),
    }
    whole, floors, lows, lowest = [], [], [], []
    for _ in range(rounds):  # run and floors in turns, so the machine's load weighs on all alike
        whole.append(_cpu_us(lambda: simulate(scenario), n, repeats=3))
        floors.append(_cpu_us(floor, n, repeats=3))
        lows.append(_cpu_us(floor_direct, n, repeats=3))
        lowest.append(_cpu_us(floor_reduced, n, repeats=3))
    rows["whole dynamic run (simulate)"] = statistics.median(whole)
    rows["floor: one RNEA + one daqp solve"] = statistics.median(floors)
    rows["floor, daqp's C function called directly"] = statistics.median(lows)
    rows["floor, the QP reduced as the run has it"] = statistics.median(lowest)
    rows["steps"] = n
    rows["ratios"] = [w / f for w, f in zip(whole, floors)]
    rows["direct_ratios"] = [w / f for w, f in zip(whole, lows)]
    rows["reduced_ratios"] = [w / f for w, f in zip(whole, lowest)]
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
        ratios, direct_ratios, reduced_ratios = (rows.pop(key) for key in ("ratios", "direct_ratios", "reduced_ratios"))
        n = rows.pop("steps")
        print(f"hexlab pipeline benchmark: preset {preset}, {n} steps, CPU µs per step (medians)")
        print(f"{'stage':40s} {'µs / step':>10s}")
        for name, value in rows.items():
            print(f"{name:40s} {value:10.1f}")
        print(
            f"{'ratio whole run / floor':40s} {statistics.median(ratios):10.2f}   "
            f"(min {min(ratios):.2f}, max {max(ratios):.2f} over {len(ratios)} rounds)"
        )
        for name, values in (("direct-call", direct_ratios), ("reduced-QP", reduced_ratios)):
            print(
                f"{'ratio whole run / ' + name + ' floor':40s} {statistics.median(values):10.2f}   "
                f"(min {min(values):.2f}, max {max(values):.2f})"
            )
        print()
        rows["ratios"], rows["direct_ratios"], rows["reduced_ratios"] = ratios, direct_ratios, reduced_ratios
    kin = kinematics_us()
    batch = batch_per_core()
    print(f"{'kinematics-only run, tripod-flat':40s} {kin:10.1f} µs / step")
    print(f"{'batch: three-cycle tripod-flat runs':40s} {batch:10.1f} per CPU second (one core)")
    results["kinematics_us"], results["batch_per_core"] = kin, batch
    return results


if __name__ == "__main__":
    main()
