"""The dynamics stage of a run: per step, RNEA → affine torques → QP → energy and stability.

Input: a kinematic :class:`~hexlab.planner.MotionPlan` (world frame G0). Output: the dynamics
columns of ARCHITECTURE.md (``f{i}_*``, ``tau{i}_*``, ``power_W``, ``dgsm``, ``zmp_x/_y``, …),
the dynamics summary keys and the per-step diagnostics.
"""

from __future__ import annotations

from collections import Counter
from functools import lru_cache
from typing import Any

import numpy as np
from numpy.typing import NDArray

from hexlab.contact import (
    ContactParams,
    required_friction,
    contact_arm,
    friction_coefficient,
    friction_pyramid,
    moment_map,
    pad_tilt,
    footpad_geometry,
    impact_direction,
    slip_friction_rows,
    touchdown_impact,
)
from hexlab.distribution import FootConstraints, distribute
from hexlab.dynamics import InverseDynamics
from hexlab.energy import summarise_energy, total_power
from hexlab.frames import matrix_to_quaternion
from hexlab.kinematics import leg_chain
from hexlab.model import RobotModel, build_model
from hexlab.planner import MotionPlan
from hexlab.results import joint_columns, leg_columns
from hexlab.robot import GRAVITY, JOINT_NAMES, Robot
from hexlab.stability import margins_over_time, zmp_from_wrench

FloatArray = NDArray[np.float64]
IMPACT_SPEED_CAP = 1e-5
"""Largest penetration rate (m/s) the superposed touchdown impact uses (spec §13 A6)."""


def robot_model(robot: Robot) -> RobotModel:
    """The pinocchio model of ``robot``, built once per distinct robot."""
    return _model_of(robot.model_dump_json())


@lru_cache(maxsize=8)
def _model_of(robot_json: str) -> RobotModel:
    return build_model(Robot.model_validate_json(robot_json))


def pinocchio_states(rm: RobotModel, motion: MotionPlan) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Pinocchio q (n, 25), v and a (n, 24) of every step (free flyer with body-frame twist)."""
    n = len(motion.t)
    rot_t = np.swapaxes(motion.base_rotation, 1, 2)
    quat = matrix_to_quaternion(motion.base_rotation)  # w, x, y, z
    q = np.zeros((n, rm.model.nq))
    q[:, :3] = motion.base_position
    q[:, 3:7] = quat[:, [1, 2, 3, 0]]
    q[:, rm.q_index.reshape(-1)] = motion.q.reshape(n, 18)
    lin = np.einsum("nij,nj->ni", rot_t, motion.base_velocity)
    ang = np.einsum("nij,nj->ni", rot_t, motion.omega)
    v = np.zeros((n, rm.model.nv))
    v[:, :3], v[:, 3:6] = lin, ang
    v[:, rm.v_index.reshape(-1)] = motion.qd.reshape(n, 18)
    a = np.zeros_like(v)
    a[:, :3] = np.einsum("nij,nj->ni", rot_t, motion.base_acceleration) - np.cross(ang, lin)
    a[:, 3:6] = np.einsum("nij,nj->ni", rot_t, motion.omega_dot)
    a[:, rm.v_index.reshape(-1)] = motion.qdd.reshape(n, 18)
    return q, v, a


def contact_params(motion: MotionPlan) -> ContactParams:
    """Table 4.2 parameters of the scenario, with the terrain's μ as μ_s."""
    c = motion.scenario.dynamics.contact
    return ContactParams(stiffness=c.stiffness, exponent=c.exponent, c_max=c.damping, penetration=c.penetration,
                         mu_s=motion.terrain.mu, mu_d=min(c.mu_dynamic, 0.99 * motion.terrain.mu),
                         v_s=c.stiction_velocity, v_d=c.transition_velocity,
                         pad_diameter=motion.robot.pad_diameter)


def foot_geometry(motion: MotionPlan, params: ContactParams) -> tuple[FloatArray, ...]:
    """Contact-moment maps Γ (n, 6, 3, 3), terrain normals in G (n, 6, 3), pad tilt δ (n, 6) and
    its direction ŝ in G (n, 6, 3), from the tibia centrelines and the ground under each foot."""
    world = motion.terrain.orientation
    chain = leg_chain(motion.robot, motion.q)
    tibia_body = chain.points[:, :, 3] - chain.points[:, :, 2]
    tibia_g = np.einsum("ij,njk,nlk->nli", world.T, motion.base_rotation, tibia_body)
    feet_g = motion.feet @ world
    normals_g = motion.terrain.normal(feet_g[..., 0], feet_g[..., 1])
    arm = contact_arm(tibia_g, normals_g, params)
    delta, s_hat = pad_tilt(tibia_g, normals_g)
    return moment_map(arm, world), normals_g, delta, s_hat


def dynamics_series(motion: MotionPlan) -> tuple[dict[str, FloatArray], dict[str, Any], dict[str, Any]]:
    """Solve every step of ``motion``: series columns, summary keys (incl. ``warnings``), extras."""
    scenario, robot, terrain = motion.scenario, motion.robot, motion.terrain
    rm = robot_model(robot)
    dyn = InverseDynamics(rm)
    params = contact_params(motion)
    world = terrain.orientation
    n = len(motion.t)
    q, v, a = pinocchio_states(rm, motion)
    gammas, normals_g, delta, s_hat = foot_geometry(motion, params)

    if scenario.dynamics.friction_frame == "terrain":
        pyramids = friction_pyramid(terrain.mu, normals_g) @ world.T
        normals_w = normals_g @ world.T
    else:
        up = np.broadcast_to(np.array([0.0, 0.0, 1.0]), normals_g.shape)
        pyramids, normals_w = friction_pyramid(terrain.mu, up), up
    slip_rows = _slip_rows(motion, params, normals_g, world)

    forces = np.zeros((n, 6, 3))
    torques = np.zeros((n, 6, 3))
    feasible = np.ones(n, dtype=bool)
    com, centroidal = np.zeros((n, 3)), np.zeros((n, 6))
    affine_v, affine_u = np.zeros((n, 6, 3)), np.zeros((n, 6, 3, 3))
    problems: Counter[str] = Counter()
    first_problem: dict[str, float] = {}
    base_residual = np.zeros(n)
    limit = robot.torque_limit
    for k in range(n):
        stance = motion.contact[k]
        step = dyn.step(q[k], v[k], a[k], gammas[k])
        affine_v[k], affine_u[k] = step.V, step.U
        feet = FootConstraints(pyramids=pyramids[k], slip_rows=None if slip_rows is None else slip_rows[k])
        dist = distribute(step, stance, feet, limit, scenario.dynamics.solver)
        forces[k], torques[k] = dist.forces, dist.torques
        feasible[k] = dist.feasible
        for text in dist.violations:
            key = text.split(" by ")[0].split(" needs ")[0]
            problems[key] += 1
            first_problem.setdefault(key, float(motion.t[k]))
        swing_over = np.abs(dist.torques[~stance]) > limit + 1e-9
        if swing_over.any():
            leg = int(np.flatnonzero(~stance)[np.argwhere(swing_over)[0, 0]]) + 1
            key = f"torque: swinging leg {leg} exceeds ±{limit:g} N·m"
            problems[key] += 1
            first_problem.setdefault(key, float(motion.t[k]))
            feasible[k] = False
        base_residual[k] = np.abs(np.einsum("lij,lj->i", step.A_base[stance], dist.forces[stance]) - step.b_base).max()
        com[k], centroidal[k] = step.com, step.centroidal  # momenta about the COM (pinocchio)

    if scenario.dynamics.impact == "superpose":
        _superpose_impacts(motion, params, normals_g, delta, s_hat, world, forces, torques, affine_v, affine_u)

    tau = torques.reshape(n, 18)
    qd = motion.qd.reshape(n, 18)
    rule = scenario.dynamics.regeneration
    energy = summarise_energy(motion.t, tau, qd, robot.mass, motion.distance, motion.cycle_ends, rule, GRAVITY)
    power = total_power(tau, qd, rule)

    series: dict[str, FloatArray] = {}
    series.update(zip(leg_columns("f"), forces.reshape(n, 18).T))
    series.update(zip(joint_columns("tau"), tau.T))
    series["power_W"] = power
    linear = centroidal[:, :3]
    angular_o = np.cross(com, linear) + centroidal[:, 3:]
    moments = np.cross(motion.feet, forces) + np.einsum("nlij,nlj->nli", gammas, forces)
    ground = np.where(motion.contact, motion.feet[..., 2], 0.0).sum(1) / motion.contact.sum(1)
    zmp_xy = zmp_from_wrench(forces.sum(1), moments.sum(1), ground)
    mu_all = required_friction(forces, normals_w)
    mu_required = np.where(motion.contact, mu_all, 0.0).max(axis=1)
    series.update(margins_over_time(com, motion.feet, motion.contact, robot.mass, linear, angular_o, zmp_xy, GRAVITY))
    series["zmp_x"], series["zmp_y"] = zmp_xy.T
    series["mu_required"] = mu_required
    series["feasible"] = feasible.astype(np.int8)

    sum_fz = forces[..., 2].sum(axis=1)
    warnings = [f"{key} at {count} of {n} steps (first at t = {first_problem[key]:.2f} s)"
                for key, count in problems.items()]
    if not feasible.all() and mu_required.max() > terrain.mu / np.sqrt(2.0):
        warnings.append(f"friction: the run needs μ ≥ {mu_required.max():.3f} (cone sense), the ground has μ = "
                        f"{terrain.mu:g} (inscribed pyramid μ/√2 = {terrain.mu / np.sqrt(2.0):.3f})")
    summary: dict[str, Any] = {
        "feasible": bool(feasible.all()),
        "infeasible_steps": int((~feasible).sum()),
        "warnings": warnings,
        "P_av_W": energy.P_av_W,
        "energy_J": energy.energy_J,
        "E_s": energy.E_s,
        "energy_per_cycle_J": [float(e) for e in energy.per_cycle_J],
        "regeneration": rule,
        "tau_max_Nm": float(np.abs(torques).max()),
        "tau_max_by_joint_Nm": {name: float(np.abs(torques[..., j]).max()) for j, name in enumerate(JOINT_NAMES)},
        "dgsm_min": float(series["dgsm"].min()),
        "zmp_margin_min_m": float(series["zmp_margin_m"].min()),
        "mu_required_max": float(mu_required.max()),
        "sum_fz_N": {"min": float(sum_fz.min()), "mean": float(sum_fz.mean()), "max": float(sum_fz.max())},
        "base_residual_max": float(base_residual.max()),
    }
    return series, summary, {"forces": forces, "torques": torques, "gammas": gammas}


def _slip_rows(motion: MotionPlan, params: ContactParams, normals_g: FloatArray, world: FloatArray) -> FloatArray | None:
    """Slip equalities (n, 6, 2, 3) in G0 for feet slipping faster than v_s (NaN elsewhere), or None."""
    speed = np.linalg.norm(motion.slip_velocity, axis=-1)
    slipping = motion.contact & (speed > params.v_s)
    if not slipping.any():
        return None
    mu = friction_coefficient(speed, params)
    direction = np.where(slipping[..., None], motion.slip_velocity, np.array([1.0, 0.0, 0.0]))
    rows, _ = slip_friction_rows(mu, normals_g, direction)
    rows = rows @ world.T
    rows[~slipping] = np.nan
    return rows


def _superpose_impacts(motion: MotionPlan, params: ContactParams, normals_g: FloatArray, delta: FloatArray,
                       s_hat: FloatArray, world: FloatArray, forces: FloatArray, torques: FloatArray,
                       affine_v: FloatArray, affine_u: FloatArray) -> None:
    """Add the compliant touchdown impact (B4.21, B4.35) on top of the distribution (spec §13 A6).

    At a touchdown sample the penetration is p and its rate the descent speed of the last swing
    samples along the terrain normal, capped at :data:`IMPACT_SPEED_CAP`; the landing leg's
    torques are recomputed with the total force from the step's affine map τ = V + U·F.
    """
    contact = motion.contact
    feet_g = motion.feet @ world
    for k in range(2, len(motion.t)):
        for leg in np.flatnonzero(contact[k] & ~contact[k - 1]):
            descent = float((feet_g[k - 2, leg] - feet_g[k - 1, leg]) @ normals_g[k, leg]) / (motion.t[k - 1] - motion.t[k - 2])
            speed = min(max(descent, 0.0), IMPACT_SPEED_CAP)
            chi = footpad_geometry(delta[k, leg], params).chi
            direction = impact_direction(chi, s_hat[k, leg], normal_g=normals_g[k, leg])
            forces[k, leg] += world @ touchdown_impact(speed, params, chi, direction)
            torques[k, leg] = affine_v[k, leg] + affine_u[k, leg] @ forces[k, leg]
