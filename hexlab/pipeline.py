"""The dynamics stage of a run: per step, RNEA → affine torques → QP → energy and stability.

Input: a kinematic :class:`~hexlab.planner.MotionPlan` (world frame G0). Output: the dynamics
columns of docs/columns.md (``f{i}_*``, ``tau{i}_*``, ``power_W``, ``dgsm``, ``zmp_x/_y``, …),
the dynamics summary keys and the per-step diagnostics.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from functools import lru_cache
from typing import Any

import numpy as np
from numpy.typing import NDArray

from hexlab.contact import (
    ContactParams,
    contact_arm,
    footpad_geometry,
    friction_coefficient,
    impact_direction,
    moment_map,
    pad_tilt,
    required_friction,
    slip_friction_rows,
    terrain_basis,
    touchdown_impact,
)
from hexlab.distribution import (
    MU_TOLERANCE,
    TOLERANCE,
    FootRun,
    Violation,
    distribute_run,
    required_mu,
)
from hexlab.dynamics import AffineTorques, InverseDynamics
from hexlab.energy import electrical_power, summarise_power, total_power
from hexlab.model import RobotModel, build_model
from hexlab.planner import MotionPlan
from hexlab.results import joint_columns, leg_columns
from hexlab.robot import GRAVITY, JOINT_NAMES, Robot
from hexlab.stability import margins_over_time, polygon_margin, zmp_from_wrench

FloatArray = NDArray[np.float64]
IMPACT_SPEED_CAP = 1e-5
"""Largest penetration rate (m/s) the superposed touchdown impact uses; the book gives none, and
with C_max = 1e7 N·s/m a faster one gives tens of kN (docs/physics.md, "Contact moments and impact")."""


def robot_model(robot: Robot) -> RobotModel:
    """The pinocchio model of ``robot``, built once per distinct robot (the last eight are kept).

    Args:
        robot: the robot.

    Returns:
        Its :class:`~hexlab.model.RobotModel` (free flyer, 18 joints, foot frames), shared by
        the calls with an equal robot: do not modify it.
    """
    return _model_of(robot.model_dump_json())


@lru_cache(maxsize=8)
def _model_of(robot_json: str) -> RobotModel:
    return build_model(Robot.model_validate_json(robot_json))


def pinocchio_states(rm: RobotModel, motion: MotionPlan) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Pinocchio's q, v and a of every step of a plan (free flyer with body-frame twist).

    Args:
        rm: the robot's pinocchio model (its joint indices).
        motion: the planned run (world frame G0).

    Returns:
        ``q`` (n, 25): base position in G0 (m), quaternion (x, y, z, w) of A^{G0,L0}, joint
        angles (rad); ``v`` (n, 24): base linear and angular velocity in L0 (m/s, rad/s), joint
        rates (rad/s); ``a`` (n, 24): pinocchio's spatial acceleration of the base in L0
        (Rᵀr̈ − ω × v with R = A^{G0,L0}, m/s²; ω̇ in L0, rad/s²) and the joint accelerations (rad/s²).
    """
    n = len(motion.t)
    rot_t = np.swapaxes(motion.base_rotation, 1, 2)
    quat = motion.base_quaternion  # w, x, y, z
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
    """Table 4.2 parameters of the scenario, with the terrain's μ as μ_s.

    Args:
        motion: the planned run (its scenario's ``dynamics.contact``, the terrain and the robot).

    Returns:
        The contact parameters; μ_d is capped at 0.99 μ_s so that the dynamic friction stays
        below the static one.
    """
    c = motion.scenario.dynamics.contact
    return ContactParams(
        stiffness=c.stiffness,
        exponent=c.exponent,
        c_max=c.damping,
        penetration=c.penetration,
        mu_s=motion.terrain.mu,
        mu_d=min(c.mu_dynamic, 0.99 * motion.terrain.mu),
        v_s=c.stiction_velocity,
        v_d=c.transition_velocity,
        pad_diameter=motion.robot.pad_diameter,
    )


def foot_geometry(motion: MotionPlan, params: ContactParams) -> tuple[FloatArray, ...]:
    """The foot pads' geometry on the ground, from the tibia centrelines and the ground under each foot.

    Args:
        motion: the planned run (joint angles, base pose, feet in G0).
        params: the contact parameters (pad diameter, stiffness, penetration).

    Returns:
        The contact-moment maps Γ with T = Γ·F, G0 axes (n, 6, 3, 3) (N·m per N), the terrain
        normals in G (n, 6, 3), the pad tilt δ (n, 6) (rad) and its direction ŝ in G (n, 6, 3).
    """
    world = motion.terrain.orientation
    chain = motion.legs
    tibia_body = chain.points[:, :, 3] - chain.points[:, :, 2]
    tibia_g = np.matmul(tibia_body, np.swapaxes(world.T @ motion.base_rotation, -1, -2))  # A^{GG0}·A^{G0L0}·t
    feet_g = motion.feet @ world
    normals_g = motion.terrain.normal(feet_g[..., 0], feet_g[..., 1])
    delta, s_hat = pad_tilt(tibia_g, normals_g)
    arm = contact_arm(tibia_g, normals_g, params, tilt=(delta, s_hat))
    return moment_map(arm, world), normals_g, delta, s_hat


def dynamics_series(
    motion: MotionPlan,
    *,
    progress: Callable[[int, int], None] | None = None,
) -> tuple[dict[str, FloatArray], dict[str, Any], dict[str, Any]]:
    """Solve every step of ``motion``: RNEA, the force distribution, energy and stability.

    Args:
        motion: the planned run (:func:`hexlab.planner.plan`; world frame G0, SI units).
        progress: called as ``progress(done, total)`` after each step's force distribution (the
            bulk of the time), ``done`` from 1 to ``total``, the number of time steps.

    Returns:
        ``(series, summary, extras)``: the dynamics series columns (docs/columns.md: forces in G0
        N, torques N·m, powers W, margins, ZMP, feasibility, binding rows; each shape ``(n,)``),
        the dynamics summary keys (including ``warnings``, a list of lines naming leg, joint and
        time) and the extras ``forces`` (n, 6, 3) N, ``torques`` (n, 6, 3) N·m and ``gammas``
        (n, 6, 3, 3) N·m per N.
    """
    scenario, robot, terrain = motion.scenario, motion.robot, motion.terrain
    rm = robot_model(robot)
    dyn = InverseDynamics(rm)
    params = contact_params(motion)
    world = terrain.orientation
    n = len(motion.t)
    q, v, a = pinocchio_states(rm, motion)
    gammas, normals_g, delta, s_hat = foot_geometry(motion, params)

    if scenario.dynamics.friction_frame == "terrain":
        if np.all(normals_g == normals_g[:1, :1]):  # one plane under every foot: one frame
            basis = np.broadcast_to(world @ terrain_basis(normals_g[0, 0]), (n, 6, 3, 3))
        else:
            basis = world @ terrain_basis(normals_g)
    else:
        basis = np.broadcast_to(terrain_basis(np.array([0.0, 0.0, 1.0])), (n, 6, 3, 3))
    slip_rows = _slip_rows(motion, params, normals_g, world)
    model = scenario.dynamics.friction_model
    solver = scenario.dynamics.solver
    limit = robot.torque_limit

    steps = dyn.steps(q, v, a, gammas, motion.feet)
    com = steps.com
    centroidal = steps.centroidal  # momenta about the COM (pinocchio)
    linear = centroidal[:, :3]
    angular_o = np.cross(com, linear) + centroidal[:, 3:]
    feet_down = motion.contact.sum(1)
    ground = np.divide(
        np.where(motion.contact, motion.feet[..., 2], 0.0).sum(1),
        feet_down,
        out=np.full(n, np.nan),
        where=feet_down > 0,
    )  # no feet down: no ZMP, the step tips
    zmp_xy = required_zmp(com, steps.centroidal_rate, robot.mass, ground)
    margins = margins_over_time(com, motion.feet, motion.contact, robot.mass, linear, angular_o, zmp_xy, g=GRAVITY)

    zmp_outside = margins["zmp_margin_m"] < 0.0
    feet_of = FootRun(basis=basis, mu=terrain.mu, model=model, slip_rows=slip_rows)
    dists = distribute_run(
        steps, motion.contact, feet_of, limit, solver=solver, zmp_outside=zmp_outside, progress=progress
    )
    forces = np.array([d.forces for d in dists]).reshape(n, 6, 3)
    torques = np.array([d.torques for d in dists]).reshape(n, 6, 3)
    feasible = np.array([d.feasible for d in dists], dtype=bool).reshape(n)
    tipping = np.array([d.tipping for d in dists], dtype=bool).reshape(n)
    residual = np.array([d.residual for d in dists]).reshape(n, 6)
    mu_required = np.array([d.friction.mu for d in dists], dtype=float).reshape(n)
    holding: list[FloatArray | None] = [d.friction.forces for d in dists]
    binding = [", ".join(d.binding) for d in dists]
    violations = [d.violations for d in dists]
    problems = _Problems(motion.t, limit)
    swing_over = (np.abs(torques) > limit + TOLERANCE) & ~motion.contact[:, :, None]  # a swing leg's torque
    feasible &= ~swing_over.any(axis=(1, 2))
    for row in np.flatnonzero(swing_over.any(axis=(1, 2)) | np.array([bool(v) for v in violations])):
        problems.add(int(row), violations[row])
        for leg, joint in zip(*np.nonzero(swing_over[row])):
            value = float(torques[row, leg, joint])
            problems.add(int(row), [Violation("torque", int(leg) + 1, abs(value) - limit, JOINT_NAMES[joint], value)])
    a_base = steps.A_base  # (n, 6 feet, 6 rows, 3)
    stance_forces = np.where(motion.contact[..., None], forces, 0.0)
    base_residual = np.abs(np.einsum("nlij,nlj->ni", a_base, stance_forces) - steps.b_base - residual).max(axis=1)

    smooth_tau_max = float(np.abs(torques).max())
    impact_tau_max = None
    if scenario.dynamics.impact == "superpose":
        landing = _superpose_impacts(motion, params, normals_g, delta, s_hat, world, forces, torques, steps)
        impact_tau_max = float(np.abs(torques[landing]).max()) if landing.any() else 0.0
        for row in np.flatnonzero(landing):
            for leg, joint in zip(*np.nonzero(np.abs(torques[row]) > limit + TOLERANCE)):
                value = float(torques[row, leg, joint])
                problems.add(
                    int(row), [Violation("impact torque", int(leg) + 1, abs(value) - limit, JOINT_NAMES[joint], value)]
                )
                feasible[row] = False

    tau = torques.reshape(n, 18)
    qd = motion.qd.reshape(n, 18)
    rule = scenario.dynamics.regeneration
    power = total_power(tau, qd, rule=rule)
    energy = summarise_power(
        motion.t, power, robot.mass, motion.distance, cycle_ends=motion.cycle_ends, rule=rule, g=GRAVITY
    )
    power_el = electrical_power(tau, qd, rule=rule, **scenario.robot.actuator.per_joint())
    energy_el = summarise_power(
        motion.t, power_el, robot.mass, motion.distance, cycle_ends=motion.cycle_ends, rule=rule, g=GRAVITY
    )

    series: dict[str, FloatArray] = {}
    series.update(zip(leg_columns("f"), forces.reshape(n, 18).T))
    series.update(zip(joint_columns("tau"), tau.T))
    series["power_W"] = power
    series["power_el_W"] = power_el
    series.update(margins)
    series["zmp_x"], series["zmp_y"] = zmp_xy.T
    series["mu_required"] = mu_required
    series["feasible"] = feasible.astype(np.int8)
    series["binding"] = np.array(binding, dtype=str)
    series["tipping"] = tipping.astype(np.int8)
    series["unbalanced_force_N"] = np.linalg.norm(residual[:, :3], axis=1)
    series["unbalanced_moment_Nm"] = np.linalg.norm(residual[:, 3:], axis=1)

    cone_max = mu_required_max = _run_mu(mu_required)
    if model != "cone" and mu_required_max is not None:
        cone_max = _cone_mu_max(steps, motion.contact, feet_of, limit, holding, solver)
    edges = tipping_edges(motion, tipping, zmp_xy, residual)
    warnings = problems.warnings()
    warnings += [_tipping_warning(edge, n) for edge in edges]
    if mu_required_max is not None and mu_required_max > terrain.mu + MU_TOLERANCE:
        warnings.append(
            f"friction: the run needs μ ≥ {mu_required_max:.4g} in the {_MODEL_WORDS[model]} "
            f"(μ ≥ {cone_max:.4g} in the exact cone); the ground has μ = {terrain.mu:g}"
        )
    elif mu_required_max is None and not feasible.all():
        warnings.append(f"friction: no friction coefficient makes the run feasible: {_unhelped(tipping, mu_required)}")
    sum_fz = forces[..., 2].sum(axis=1)
    summary: dict[str, Any] = {
        "feasible": bool(feasible.all()),
        "infeasible_steps": int((~feasible).sum()),
        "tipping_steps": int(tipping.sum()),
        "tipping_first_s": float(motion.t[np.argmax(tipping)]) if tipping.any() else None,
        "tipping_edges": edges,
        "warnings": warnings,
        "P_av_W": energy.P_av_W,
        "energy_J": energy.energy_J,
        "E_s": energy.E_s,
        "energy_per_cycle_J": [float(e) for e in energy.per_cycle_J],
        "regeneration": rule,
        "P_el_av_W": energy_el.P_av_W,
        "energy_el_J": energy_el.energy_J,
        "E_s_el": energy_el.E_s,
        "energy_el_per_cycle_J": [float(e) for e in energy_el.per_cycle_J],
        "energy_model": scenario.dynamics.energy,
        "friction_model": model,
        "tau_max_Nm": smooth_tau_max,
        "tau_impact_max_Nm": impact_tau_max,
        "tau_max_by_joint_Nm": {name: float(np.abs(torques[..., j]).max()) for j, name in enumerate(JOINT_NAMES)},
        "dgsm_min": float(series["dgsm"].min()),
        "zmp_margin_min_m": float(series["zmp_margin_m"].min()),
        "mu_required_max": mu_required_max,
        "mu_required_cone_max": cone_max,
        "unbalanced_force_max_N": float(series["unbalanced_force_N"].max()),
        "unbalanced_moment_max_Nm": float(series["unbalanced_moment_Nm"].max()),
        "sum_fz_N": {"min": float(sum_fz.min()), "mean": float(sum_fz.mean()), "max": float(sum_fz.max())},
        "base_residual_max": float(base_residual.max()),
    }
    return series, summary, {"forces": forces, "torques": torques, "gammas": gammas}


_MODEL_WORDS = {"pyramid4": "four-sided pyramid", "pyramid8": "eight-sided pyramid", "cone": "exact cone"}


def required_zmp(com: FloatArray, centroidal_rate: FloatArray, mass: float, ground: FloatArray) -> FloatArray:
    """ZMP (n, 2) of the ground wrench the motion needs, on the plane ``z = ground`` (G0, m).

    The contact forces must supply ``F = ṗ − m g`` and, about the COM, ``ṁ_G = k̇_G`` (the
    centroidal momentum rate, world axes). Equal to the ZMP of the solved foot forces wherever
    they balance the step, and still defined where they cannot (a tipping step, whose ZMP lies
    outside the support polygon).

    Args:
        com: the COM in G0, shape ``(n, 3)`` (m).
        centroidal_rate: ḣ_G = (ṗ, k̇_G) (:attr:`hexlab.dynamics.AffineRun.centroidal_rate`),
            shape ``(n, 6)`` (N, N·m), world axes about the COM.
        mass: the robot's mass (kg).
        ground: the height of the plane of each step in G0, shape ``(n,)`` (m); NaN gives a NaN ZMP.

    Returns:
        The ZMP's (x, y) in G0, shape ``(n, 2)`` (m).
    """
    force = centroidal_rate[:, :3] + np.array([0.0, 0.0, mass * GRAVITY])
    moment_o = np.cross(com, force) + centroidal_rate[:, 3:]
    return zmp_from_wrench(force, moment_o, ground)


def tipping_edges(
    motion: MotionPlan, tipping: NDArray[np.bool_], zmp_xy: FloatArray, residual: FloatArray
) -> list[dict[str, Any]]:
    """The support edges a tipping run would tip over: per edge (the legs of the support-polygon
    edge the needed ZMP lies furthest beyond; all stance legs for a support of fewer than three
    feet) the number of steps, the first time (s), how far outside the ZMP lies (m) and the
    largest unbalanced force (N) and moment (N·m).

    Args:
        motion: the planned run (contacts, feet in G0, times).
        tipping: which steps tip, shape ``(n,)``.
        zmp_xy: the needed ZMP in G0, shape ``(n, 2)`` (m), from :func:`required_zmp`.
        residual: the balance each step's forces miss, shape ``(n, 6)`` (N, N·m), from
            :class:`~hexlab.distribution.Distribution`.

    Returns:
        One dict per edge, in order of first appearance: ``legs`` (1-based), ``steps``,
        ``first_s``, ``zmp_outside_m`` (None for a degenerate support, fewer than three non-collinear
        feet, or no ZMP), ``unbalanced_force_N`` and ``unbalanced_moment_Nm``.
    """
    found: dict[tuple[int, ...], dict[str, Any]] = {}
    for k in np.flatnonzero(tipping):
        legs = np.flatnonzero(motion.contact[k])
        margin = polygon_margin(zmp_xy[k], motion.feet[k, legs]) if np.isfinite(zmp_xy[k]).all() else None
        if margin is None or margin.degenerate:
            key, outside = tuple(int(i) + 1 for i in legs), None
        else:
            a, b = margin.edge_vertices()
            key, outside = (int(legs[a]) + 1, int(legs[b]) + 1), -margin.value
        entry = found.setdefault(
            key,
            {
                "legs": list(key),
                "steps": 0,
                "first_s": float(motion.t[k]),
                "zmp_outside_m": None,
                "unbalanced_force_N": 0.0,
                "unbalanced_moment_Nm": 0.0,
            },
        )
        entry["steps"] += 1
        entry["unbalanced_force_N"] = max(entry["unbalanced_force_N"], float(np.linalg.norm(residual[k, :3])))
        entry["unbalanced_moment_Nm"] = max(entry["unbalanced_moment_Nm"], float(np.linalg.norm(residual[k, 3:])))
        if outside is not None:
            entry["zmp_outside_m"] = max(outside, entry["zmp_outside_m"] or -np.inf)
    return list(found.values())


def _tipping_warning(edge: dict[str, Any], n: int) -> str:
    legs = "–".join(str(leg) for leg in edge["legs"])
    where = {0: "with no foot down", 1: f"on leg {legs} alone", 2: f"over the support edge of legs {legs}"}.get(
        len(edge["legs"]), f"on legs {legs} alone"
    )
    outside = "" if edge["zmp_outside_m"] is None else f", ZMP up to {edge['zmp_outside_m'] * 1e3:.1f} mm outside"
    return (
        f"tipping: the robot would tip {where} at t = {edge['first_s']:.2f} s: no pushing foot forces balance "
        f"{edge['steps']} of {n} steps (up to {edge['unbalanced_force_N']:.3g} N and "
        f"{edge['unbalanced_moment_Nm']:.3g} N·m missing{outside})"
    )


def _run_mu(mu_required: FloatArray) -> float | None:
    """The run's μ needed: the largest step value, or None where some step no μ helps."""
    return None if np.isnan(mu_required).any() else float(mu_required.max())


def _unhelped(tipping: NDArray[np.bool_], mu_required: FloatArray) -> str:
    torque = np.isnan(mu_required) & ~tipping
    parts = []
    if tipping.any():
        parts.append(f"{_steps(int(tipping.sum()))} tip (no pushing forces balance them)")
    if torque.any():
        parts.append(f"at {_steps(int(torque.sum()))} a torque limit binds whatever the friction")
    return "; ".join(parts)


def _steps(count: int) -> str:
    return f"{count} step" if count == 1 else f"{count} steps"


def _cone_mu_max(
    steps: Sequence[AffineTorques],
    contact: NDArray[np.bool_],
    feet: FootRun,
    limit: float,
    holding: list[FloatArray | None],
    solver: str,
) -> float:
    """The run's μ needed in the exact cone. Each step's forces that hold it in the pyramid at
    its μ* are cone-feasible at their cone ratio, an upper bound of the step's cone μ*; steps
    are solved as cone programs in the order of that bound, until it falls below the best."""
    held = np.array([np.zeros((6, 3)) if f is None else f for f in holding])  # None: a tipping step, none here
    normals = feet.basis[..., 2]
    ratios = required_friction(np.where(contact[..., None], held, 0.0), np.where(contact[..., None], normals, 1.0))
    bounds = np.where(contact, ratios, 0.0).max(axis=1)
    best = 0.0
    for k in np.argsort(-bounds):
        if bounds[k] <= best:
            break
        best = max(
            best, required_mu(steps[k], contact[k], feet[k], limit, model="cone", start=holding[k], solver=solver).mu
        )
    return float(best)


class _Problems:
    """Violations gathered over a run: per constraint (kind, leg, joint) the steps, the first
    time and the worst size, as one warning line each."""

    def __init__(self, t: FloatArray, limit: float) -> None:
        self.t, self.limit = t, limit
        self.found: dict[tuple[str, int, str | None], list[Any]] = {}

    def add(self, k: int, violations: list[Violation]) -> None:
        for v in violations:
            entry = self.found.setdefault((v.kind, v.leg, v.joint), [0, float(self.t[k]), v, float(self.t[k])])
            entry[0] += 1
            if v.size > entry[2].size:
                entry[2], entry[3] = v, float(self.t[k])

    def warnings(self) -> list[str]:
        n = len(self.t)
        lines = []
        for (kind, leg, joint), (count, first, worst, at) in self.found.items():
            if kind in ("torque", "impact torque"):
                what = f"{kind}: leg {leg} {joint} exceeds ±{self.limit:g} N·m"
                size = f"worst {worst.value:+.2f} N·m at t = {at:.2f} s"
            else:
                what = worst.describe(self.limit).split(" by ")[0]
                size = f"worst by {worst.size:.3g} N at t = {at:.2f} s"
            lines.append(f"{what} at {count} of {n} steps (first at t = {first:.2f} s, {size})")
        return lines


def _slip_rows(
    motion: MotionPlan, params: ContactParams, normals_g: FloatArray, world: FloatArray
) -> FloatArray | None:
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


def _superpose_impacts(
    motion: MotionPlan,
    params: ContactParams,
    normals_g: FloatArray,
    delta: FloatArray,
    s_hat: FloatArray,
    world: FloatArray,
    forces: FloatArray,
    torques: FloatArray,
    steps: Sequence[AffineTorques],
) -> NDArray[np.bool_]:
    """Add the compliant touchdown impact (book Eqs. 4.21, 4.35) on top of the distribution; returns the
    touchdown samples (n,) it changed.

    At a touchdown sample the penetration is p and its rate the descent speed of the last swing
    samples along the terrain normal, capped at :data:`IMPACT_SPEED_CAP`; the landing leg's
    torques are recomputed with the total force from the step's affine map τ = V + U·F.
    """
    contact = motion.contact
    feet_g = motion.feet @ world
    landing = np.zeros(len(motion.t), dtype=bool)
    for k in range(2, len(motion.t)):
        for leg in np.flatnonzero(contact[k] & ~contact[k - 1]):
            drop = float((feet_g[k - 2, leg] - feet_g[k - 1, leg]) @ normals_g[k, leg])
            descent = drop / (motion.t[k - 1] - motion.t[k - 2])
            speed = min(max(descent, 0.0), IMPACT_SPEED_CAP)
            chi = footpad_geometry(delta[k, leg], params).chi
            direction = impact_direction(chi, s_hat[k, leg], normal_g=normals_g[k, leg])
            forces[k, leg] += world @ touchdown_impact(speed, params, chi, direction)
            torques[k, leg] = steps[k].V[leg] + steps[k].U[leg] @ forces[k, leg]
            landing[k] = True
    return landing
