"""Inverse dynamics and force distribution: hand-checkable statics, balance, book targets, trends."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from hexlab import presets
from hexlab.contact import terrain_basis
from hexlab.distribution import FootConstraints, distribute
from hexlab.dynamics import InverseDynamics, force_to_generalized
from hexlab.kinematics import inverse_kinematics
from hexlab.model import RobotModel
from hexlab.planner import neutral_feet, plan
from hexlab.results import Result
from hexlab.robot import GRAVITY, Robot
from hexlab.simulate import simulate


@pytest.fixture(scope="module")
def runs() -> dict[str, Result]:
    return {name: simulate(presets.load(name)) for name in ("tripod-flat", "book-3.3.1")}


def _standing(robot: Robot, rm: RobotModel) -> tuple[np.ndarray, np.ndarray]:
    feet = neutral_feet(presets.load("tripod-flat"), robot)
    q = inverse_kinematics(robot, feet)
    config = rm.configuration(np.array([0.0, 0.0, 0.11]), np.eye(3), q)
    return config, feet


def test_force_to_generalized_is_j_transpose_of_the_wrench(robot_model: RobotModel) -> None:
    rng = np.random.default_rng(5)
    jac = rng.normal(size=(6, 24))
    gamma = rng.normal(size=(3, 3))
    force = rng.normal(size=3)
    wrench = np.concatenate([force, gamma @ force])
    np.testing.assert_allclose(force_to_generalized(jac, gamma) @ force, jac.T @ wrench, atol=1e-12)


def test_the_run_s_foot_maps_are_those_of_pinocchio_s_foot_frame_jacobians() -> None:
    """InverseDynamics.steps takes every joint's Jacobian at the world origin once per step and moves
    each foot's wrench there (moment (Γ + [r]×)·F); the second route is pinocchio's Jacobian of each
    foot frame (LOCAL_WORLD_ALIGNED, at the foot) with the moment Γ·F, on a crab run on a bank."""
    from hexlab.pipeline import contact_params, foot_geometry, pinocchio_states, robot_model

    motion = plan(presets.load("bank-crab"))
    rm = robot_model(motion.robot)
    q, v, a = pinocchio_states(rm, motion)
    gammas = foot_geometry(motion, contact_params(motion))[0]
    run = InverseDynamics(rm).steps(q, v, a, gammas)
    data = rm.model.createData()
    for k in range(0, len(q), 9):
        pin.forwardKinematics(rm.model, data, q[k], v[k], a[k])
        pin.computeJointJacobians(rm.model, data)
        pin.updateFramePlacements(rm.model, data)
        for leg, frame in enumerate(rm.foot_frames):
            jac = pin.getFrameJacobian(rm.model, data, frame, pin.LOCAL_WORLD_ALIGNED)
            maps = force_to_generalized(jac, gammas[k, leg])  # (nv, 3)
            np.testing.assert_allclose(run.A_base[k, leg], maps[:6], rtol=0, atol=1e-12)
            np.testing.assert_allclose(run.U[k, leg], -maps[rm.v_index[leg]], rtol=0, atol=1e-12)
        np.testing.assert_allclose(run.V[k], pin.rnea(rm.model, data, q[k], v[k], a[k])[rm.v_index], atol=1e-12)


@pytest.mark.parametrize("name", ["turning-left", "bank-crab"])
def test_the_run_s_centroidal_terms_are_pinocchio_s_from_a_full_kinematic_pass(name: str) -> None:
    """InverseDynamics.steps reads the centroidal momentum after RNEA (its link velocities) and
    makes its rate from RNEA's base rows (the whole system's Newton–Euler balance); the second
    route is pinocchio's documented one, ``forwardKinematics(q, v, a)`` then
    ``computeCentroidalMomentumTimeVariation``, on a turning run (the trunk yaws) and a crab run
    on a bank."""
    from hexlab.pipeline import contact_params, foot_geometry, pinocchio_states, robot_model

    motion = plan(presets.load(name))
    rm = robot_model(motion.robot)
    q, v, a = pinocchio_states(rm, motion)
    run = InverseDynamics(rm).steps(q, v, a, foot_geometry(motion, contact_params(motion))[0])
    data = rm.model.createData()
    for k in range(0, len(q), 5):
        pin.forwardKinematics(rm.model, data, q[k], v[k], a[k])
        rate = pin.computeCentroidalMomentumTimeVariation(rm.model, data).vector
        np.testing.assert_allclose(run.com[k], data.com[0], rtol=0, atol=1e-14)
        np.testing.assert_allclose(run.centroidal[k], data.hg.vector, rtol=0, atol=1e-12)
        np.testing.assert_allclose(run.centroidal_rate[k], rate, rtol=0, atol=1e-10)
        np.testing.assert_allclose(run.b_base[k], pin.rnea(rm.model, data, q[k], v[k], a[k])[:6], atol=1e-12)
    assert np.ptp(run.centroidal_rate[:, 3:], axis=0).max() > 0.01  # the rates move: the check is not of zeros


def test_static_stance_balances_the_weight_and_matches_gravity_torques(robot: Robot, robot_model: RobotModel) -> None:
    config, _ = _standing(robot, robot_model)
    zero = np.zeros(robot_model.model.nv)
    dyn = InverseDynamics(robot_model)
    step = dyn.step(config, zero, zero, np.zeros((6, 3, 3)))
    up = np.broadcast_to([0.0, 0.0, 1.0], (6, 3))
    stance = np.ones(6, dtype=bool)
    dist = distribute(step, stance, FootConstraints(terrain_basis(up), mu=0.3), 6.0)
    assert dist.feasible
    np.testing.assert_allclose(dist.forces.sum(axis=0), [0.0, 0.0, robot.mass * GRAVITY], atol=1e-7)
    # second route: pinocchio's static torque with the same foot forces as external forces
    model, data = robot_model.model, robot_model.data
    pin.framesForwardKinematics(model, data, config)
    fext = pin.StdVec_Force()
    for _ in range(model.njoints):
        fext.append(pin.Force.Zero())
    for i, frame in enumerate(robot_model.foot_frames):
        joint = model.frames[frame].parentJoint
        placement = data.oMi[joint]
        f_world = pin.Force(dist.forces[i], np.cross(data.oMf[frame].translation, dist.forces[i]))
        fext[joint] += placement.actInv(f_world)
    static = pin.computeStaticTorque(model, data, config, fext)
    np.testing.assert_allclose(static[robot_model.v_index], dist.torques, atol=1e-9)
    np.testing.assert_allclose(static[:6], 0.0, atol=1e-8)
    # hand check: τ = g(q) − Jᵀ F per leg
    gravity = pin.computeGeneralizedGravity(model, data, config)
    pin.computeJointJacobians(model, data, config)
    for i, frame in enumerate(robot_model.foot_frames):
        jac = pin.getFrameJacobian(model, data, frame, pin.LOCAL_WORLD_ALIGNED)[:3]
        rows = robot_model.v_index[i]
        np.testing.assert_allclose(dist.torques[i], gravity[rows] - jac[:, rows].T @ dist.forces[i], atol=1e-9)


def test_qp_optimum_is_invariant_to_the_book_torque_sign(robot: Robot, robot_model: RobotModel) -> None:
    config, _ = _standing(robot, robot_model)
    zero = np.zeros(robot_model.model.nv)
    step = InverseDynamics(robot_model).step(config, zero, zero, np.zeros((6, 3, 3)))
    flipped = type(step)(
        V=-step.V,
        U=-step.U,
        A_base=step.A_base,
        b_base=step.b_base,
        com=step.com,
        centroidal=step.centroidal,
        centroidal_rate=step.centroidal_rate,
    )
    up = np.broadcast_to([0.0, 0.0, 1.0], (6, 3))
    feet = FootConstraints(terrain_basis(up), mu=0.3)
    a = distribute(step, np.ones(6, bool), feet, 6.0)
    b = distribute(flipped, np.ones(6, bool), feet, 6.0)
    np.testing.assert_allclose(a.forces, b.forces, atol=1e-6)


@pytest.mark.parametrize("name", ["tripod-flat", "book-3.3.1"])
def test_every_step_balances_and_respects_or_marks_constraints(runs: dict[str, Result], name: str) -> None:
    result = runs[name]
    s, motion = result.series, result.extras["plan"]
    assert result.summary["base_residual_max"] <= 1e-6
    forces = result.extras["forces"]
    contact = motion.contact
    assert np.all(forces[~contact] == 0.0)  # swing feet carry exactly nothing
    # ΣF = m (a_com − g) from the model's COM acceleration (pinocchio, independent of the QP)
    rm_data = InverseDynamics(__import__("hexlab.pipeline", fromlist=["robot_model"]).robot_model(motion.robot))
    from hexlab.pipeline import pinocchio_states

    q, v, a = pinocchio_states(rm_data.rm, motion)
    tipping = s["tipping"].astype(bool)
    for k in list(range(0, len(motion.t), 7)) + list(np.flatnonzero(tipping)):
        pin.centerOfMass(rm_data.model, rm_data.data, q[k], v[k], a[k])
        expected = motion.robot.mass * (rm_data.data.acom[0] - np.array([0, 0, -GRAVITY]))
        # a tipping step misses exactly its reported unbalanced force and moment (norms: frame-free)
        missing = np.linalg.norm(forces[k].sum(axis=0) - expected)
        assert missing == pytest.approx(s["unbalanced_force_N"][k], abs=1e-6)
        pin.computeCentroidalMomentumTimeVariation(rm_data.model, rm_data.data, q[k], v[k], a[k])
        p0 = motion.base_position[k]
        needed = np.cross(rm_data.data.com[0] - p0, expected) + rm_data.data.dhg.angular
        lever = motion.feet[k] - p0
        given = (np.cross(lever, forces[k]) + np.einsum("lij,lj->li", result.extras["gammas"][k], forces[k])).sum(0)
        assert np.linalg.norm(given - needed) == pytest.approx(s["unbalanced_moment_Nm"][k], abs=1e-6)
        assert (np.linalg.norm(given - needed) > 1e-3) == tipping[k]
    assert np.all(forces[..., 2][contact] >= -1e-9)  # contact is unilateral on every step, feasible or not
    feasible = s["feasible"].astype(bool)
    tau = result.extras["torques"]
    assert np.all(np.abs(tau[feasible]) <= motion.robot.torque_limit + 1e-6)
    mu = motion.terrain.mu / np.sqrt(2.0)
    for k in np.flatnonzero(feasible):
        for leg in np.flatnonzero(contact[k]):
            f = forces[k, leg]
            assert f[2] >= -1e-9 and abs(f[0]) <= mu * f[2] + 1e-6 and abs(f[1]) <= mu * f[2] + 1e-6
    if not feasible.all():
        assert result.summary["feasible"] is False and result.summary["warnings"]


def test_book_331_weight_torques_and_power(runs: dict[str, Result]) -> None:
    result = runs["book-3.3.1"]
    s = result.series
    sum_fz = sum(s[f"f{i}_z"] for i in range(1, 7))
    # ΣF_z = m(a_com,z + g) exactly (tested above). It departs from the weight only while a foot
    # accelerates vertically at the start or end of its swing (the STEP lift and landing, the
    # analogue of the book's touchdown spikes); outside those transients it is the weight ± 1 %.
    plan = result.extras["plan"]
    quiet = np.abs(plan.feet_acceleration[..., 2]).max(axis=1) < 1e-9
    quiet &= s["tipping"] == 0  # tipping steps miss part of the balance (tested above)
    assert quiet.mean() > 0.5
    np.testing.assert_allclose(sum_fz[quiet], 65.73, rtol=0.01)
    assert sum_fz.mean() == pytest.approx(65.727, rel=1e-3)
    by_joint = result.summary["tau_max_by_joint_Nm"]
    assert by_joint["femur"] > by_joint["coxa"] and by_joint["femur"] > by_joint["tibia"]
    tau = result.extras["torques"]
    support = np.abs(tau[plan.contact]).mean()
    swing = np.abs(tau[~plan.contact]).mean()
    assert support > swing
    # the book's 1.27 W; ours is 1.37 W (ratio 1.08, reasons in docs/physics.md "Energy and P_av")
    assert result.summary["P_av_W"] / 1.27 == pytest.approx(1.0, abs=0.15)


def test_book_331_normal_forces_follow_fig_4_8(runs: dict[str, Result]) -> None:
    """Within each support the front legs' F_z rises and the rear legs' falls as the COG moves
    forward; the middle legs stay nearly constant and carry the largest mean force."""
    s = runs["book-3.3.1"].series
    t = s["t"]
    fz = np.stack([s[f"f{i}_z"] for i in range(1, 7)], axis=1)
    down = np.stack([s[f"contact{i}"] for i in range(1, 7)], axis=1).astype(bool)
    slopes: dict[int, list[float]] = {leg: [] for leg in range(6)}
    for leg in range(6):
        edges = np.diff(np.concatenate([[0], down[:, leg].astype(int), [0]]))
        for a, b in zip(np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)):
            if b - a > 4:
                slopes[leg].append(np.polyfit(t[a:b], fz[a:b, leg], 1)[0])
    for leg in (0, 1):
        assert min(slopes[leg]) > 5.0  # N/s: front legs load up
    for leg in (4, 5):
        assert max(slopes[leg]) < -5.0  # rear legs unload
    for leg in (2, 3):
        assert max(abs(x) for x in slopes[leg]) < 2.0  # middle legs nearly constant
    mean = [fz[down[:, leg], leg].mean() for leg in range(6)]
    assert min(mean[2], mean[3]) > max(mean[0], mean[1], mean[4], mean[5])


def test_book_332_bank_is_friction_infeasible_until_mu_is_raised() -> None:
    low = simulate(presets.load("book-3.3.2").with_overrides({"gait.cycles": 1}))
    assert low.summary["feasible"] is False
    assert low.summary["mu_required_max"] >= np.tan(np.radians(30.0)) - 1e-6
    assert any("friction" in w for w in low.summary["warnings"])
    high = simulate(presets.load("book-3.3.2").with_overrides({"gait.cycles": 1, "terrain.mu": 0.9}))
    assert high.summary["feasible"] is True
    # book Fig. 4.12-4.13: ΣF_z = 65.7 N; the front legs (1, 2) carry more than the rear (5, 6)
    assert high.summary["sum_fz_N"]["mean"] == pytest.approx(65.73, rel=5e-3)
    fz = np.stack([high.series[f"f{i}_z"] for i in range(1, 7)], axis=1)
    mean_support = np.array([fz[fz[:, i] > 0, i].mean() for i in range(6)])
    assert mean_support[:2].sum() > mean_support[4:].sum()


def _summary(name: str, overrides: dict[str, object]) -> dict[str, float]:
    base = {"gait.cycles": 2, "time_step": 0.04}
    return simulate(presets.load(name).with_overrides({**base, **overrides})).summary


def test_chapter4_trends_hold_on_small_sweeps() -> None:
    slow, fast = _summary("tripod-flat", {"motion.speed": 0.06}), _summary("tripod-flat", {"motion.speed": 0.14})
    assert fast["P_av_W"] > slow["P_av_W"]
    assert fast["nesm_min_m"] <= slow["nesm_min_m"] + 1e-9
    tripod, wave = (
        _summary("tripod-flat", {"gait.duty_factor": 0.5}),
        _summary("tripod-flat", {"gait.duty_factor": 0.75}),
    )
    assert wave["nesm_min_m"] > tripod["nesm_min_m"]
    low, high = (
        _summary("tripod-flat", {"stance.body_height": 0.09}),
        _summary("tripod-flat", {"stance.body_height": 0.13}),
    )
    assert high["nesm_min_m"] < low["nesm_min_m"]
    # §4.2.2.6: energy and both margins grow with the crab angle (legs at their straight posture)
    narrow, wide = (_summary("tripod-flat", {"motion.kind": "crab", "motion.crab_angle_deg": a}) for a in (20.0, 90.0))
    assert all(wide[key] > narrow[key] for key in ("P_av_W", "E_s", "nesm_min_m", "dgsm_min"))


def test_fast_slip_uses_sliding_friction_or_says_why_not() -> None:
    """Feet slipping faster than v_s get F_t = −|μ(v)|F_n along the slip (docs/physics.md, "QP
    details")."""
    slow = simulate(presets.load("tripod-flat").with_overrides({"slip.speed": 0.005, "gait.cycles": 1}))
    assert slow.summary["feasible"] is True  # below v_s = 0.01 m/s the static pyramid applies
    fast = simulate(presets.load("tripod-flat").with_overrides({"slip.speed": 0.015, "gait.cycles": 1}))
    plan = fast.extras["plan"]
    forces = fast.extras["forces"]
    speed = np.linalg.norm(plan.slip_velocity, axis=-1)
    sliding = plan.contact & (speed > 0.01)
    ok = fast.series["feasible"].astype(bool)
    for k, leg in zip(*np.nonzero(sliding & ok[:, None])):
        f, v = forces[k, leg], plan.slip_velocity[k, leg]
        along = f[:2] @ v[:2] / np.linalg.norm(v[:2])
        assert along < 0.0  # friction opposes the slip
    if not ok.all():  # three feet sliding the same way cannot balance: the run says so
        assert any(w.startswith("slip: leg") for w in fast.summary["warnings"])
    np.testing.assert_allclose(forces.sum(axis=1)[:, 2].mean(), 65.727, rtol=0.01)


def test_superposed_touchdown_impact_spikes_only_the_landing_leg() -> None:
    """Impact 'superpose' (docs/physics.md, "Contact moments and impact"): F = F̄_QP + mF at touchdown
    samples, on the landing foot alone."""
    scenario = presets.load("tripod-flat").with_overrides({"gait.cycles": 1})
    off = simulate(scenario)
    on = simulate(scenario.with_overrides({"dynamics.impact": "superpose"}))
    contact = off.extras["plan"].contact
    landing = np.zeros_like(contact)
    landing[2:] = contact[2:] & ~contact[1:-1]
    extra = on.extras["forces"] - off.extras["forces"]
    assert landing.any()
    assert np.all(extra[landing][:, 2] > 1.0)  # the impact pushes up on every landing foot
    np.testing.assert_allclose(extra[~landing], 0.0, atol=1e-12)  # and nowhere else
    tau_extra = on.extras["torques"] - off.extras["torques"]
    np.testing.assert_allclose(tau_extra[~landing], 0.0, atol=1e-12)


def test_average_power_converges_with_the_time_step() -> None:
    """P_av at the lab's h = 0.02 s is within 0.5 % of h = 0.005 s (measured 0.3 %)."""

    def p_av(h: float) -> float:
        return simulate(presets.load("tripod-flat").with_overrides({"time_step": h, "gait.cycles": 2})).summary[
            "P_av_W"
        ]

    fine = p_av(0.005)
    assert p_av(0.02) == pytest.approx(fine, rel=5e-3)
    assert p_av(0.01) == pytest.approx(fine, rel=2e-3)
