"""Closed-form leg kinematics: IK∘FK, case 3.3.1's initial posture, rates and accelerations, errors."""

from __future__ import annotations

import numpy as np
import pytest

from hexlab.frames import bryant, bryant_rates_matrix, bryant_rates_matrix_dot, rot_y, rot_z
from hexlab.kinematics import (
    UnreachableFootError,
    aggregate_com,
    feet_in_body,
    foot_positions,
    inverse_kinematics,
    joint_accelerations,
    joint_motion,
    joint_rates,
    leg_chain,
    leg_jacobian,
    link_coms,
    link_quaternions,
    relative_foot_motion,
)
from hexlab.robot import SIDE_SIGN, Robot, book_robot

DEG = np.pi / 180.0


def random_joints(rng: np.random.Generator, n: int) -> np.ndarray:
    """Joint sets inside the working branch: θ ∈ ±60°, σβ2 ∈ [−30°, 60°], σβ3 ∈ [20°, 140°]."""
    q = (
        np.stack([rng.uniform(-60, 60, (n, 6)), rng.uniform(-30, 60, (n, 6)), rng.uniform(20, 140, (n, 6))], axis=-1)
        * DEG
    )
    q[..., 1:] *= SIDE_SIGN[:, None]
    return q


def test_ik_inverts_fk_on_random_poses(robot: Robot) -> None:
    rng = np.random.default_rng(7)
    n = 1000
    q = random_joints(rng, n)
    eta = rng.uniform(-0.3, 0.3, (n, 3))
    rot = bryant(eta[:, 0], eta[:, 1], eta[:, 2])
    base = rng.uniform(-1, 1, (n, 3))
    feet_world = base[:, None, :] + np.einsum("nij,nlj->nli", rot, foot_positions(robot, q))
    q_back = inverse_kinematics(robot, feet_in_body(base, rot, feet_world))
    assert np.abs(q_back - q).max() <= 1e-9


def test_spec_test_vector(robot: Robot) -> None:
    """Case 3.3.1's start: P0 = (0, 450, 150) mm, η0 = (−1°, 2°, 0), leg 2 at (20°, 16°, 69°); k, k4, k5
    of the book's IK (Eqs. 3.29–3.40)."""
    q = np.tile(np.array([20.0, 16.0, 69.0]) * DEG, (6, 1))
    q[:, 1:] *= SIDE_SIGN[:, None]
    rot = bryant(-1 * DEG, 2 * DEG, 0.0)
    base = np.array([0.0, 0.45, 0.15])
    feet_world = base + foot_positions(robot, q) @ rot.T
    k = rot.T @ (feet_world[1] - base) - robot.hip_array[1]
    np.testing.assert_allclose(k * 1e3, [194.407, 77.143, -132.696], atol=1e-3)
    k4 = np.sqrt(k[0] ** 2 + k[1] ** 2 - robot.lateral_offset**2)
    assert k4 * 1e3 == pytest.approx(209.067, abs=1e-3)
    k5 = ((k4 - 0.085) ** 2 + k[2] ** 2 - 0.12**2 - 0.1**2) / (2 * 0.12 * 0.1)
    assert k5 == pytest.approx(0.3584, abs=1e-4)
    q_back = inverse_kinematics(robot, feet_in_body(base, rot, feet_world))
    np.testing.assert_allclose(q_back / DEG, q / DEG, atol=1e-9)
    # the forward kinematics (A.29) of a left leg: leg 1 at (+20°, −16°, −69°)
    np.testing.assert_allclose(
        (foot_positions(robot, q)[0] - robot.hip_array[0]) * 1e3, [-198.51, -65.87, -132.70], atol=0.01
    )


def test_jacobian_against_finite_differences(robot: Robot) -> None:
    q = random_joints(np.random.default_rng(1), 50)
    h = 1e-6
    jac = leg_jacobian(robot, q)
    for j in range(3):
        dq = np.zeros_like(q)
        dq[..., j] = h
        fd = (foot_positions(robot, q + dq) - foot_positions(robot, q - dq)) / (2 * h)
        np.testing.assert_allclose(jac[..., j], fd, atol=1e-8)


def test_closed_form_rates_and_accelerations_match_the_jacobian_solve(robot: Robot) -> None:
    """joint_rates and joint_accelerations invert the leg Jacobian in closed form in the coxa frame;
    the general route solves J·q̇ = k̇ by LU, and takes J̇q̇ from central differences of J along q̇."""
    rng = np.random.default_rng(11)
    q = random_joints(rng, 200)
    k_d, k_dd = rng.normal(size=q.shape) * 0.3, rng.normal(size=q.shape) * 3.0
    jac = leg_jacobian(robot, q)
    qd = joint_rates(robot, q, k_d)
    np.testing.assert_allclose(qd, np.linalg.solve(jac, k_d[..., None])[..., 0], rtol=1e-10, atol=1e-12)
    h = 1e-6
    jdot_qd = np.einsum(
        "...ij,...j->...i", (leg_jacobian(robot, q + h * qd) - leg_jacobian(robot, q - h * qd)) / (2 * h), qd
    )
    want = np.linalg.solve(jac, (k_dd - jdot_qd)[..., None])[..., 0]
    np.testing.assert_allclose(joint_accelerations(robot, q, qd, k_dd), want, rtol=1e-6, atol=1e-6)


def _path(t: float) -> dict[str, np.ndarray]:
    """A smooth body and foot path with exact derivatives (value, rate, acceleration)."""
    w = 1.3
    base = np.array([0.02 * np.sin(w * t), 0.1 * t, 0.15 + 0.01 * np.cos(w * t)])
    base_d = np.array([0.02 * w * np.cos(w * t), 0.1, -0.01 * w * np.sin(w * t)])
    base_dd = np.array([-0.02 * w * w * np.sin(w * t), 0.0, -0.01 * w * w * np.cos(w * t)])
    eta = np.array([0.05 * np.sin(t), -0.04 * np.cos(2 * t), 0.1 * np.sin(0.5 * t)])
    eta_d = np.array([0.05 * np.cos(t), 0.08 * np.sin(2 * t), 0.05 * np.cos(0.5 * t)])
    eta_dd = np.array([-0.05 * np.sin(t), 0.16 * np.cos(2 * t), -0.025 * np.sin(0.5 * t)])
    phase = np.arange(6)[:, None]
    feet0 = np.array(
        [
            [-0.28, 0.27, 0.04],
            [0.28, 0.27, 0.04],
            [-0.3, 0.0, 0.04],
            [0.3, 0.0, 0.04],
            [-0.28, -0.27, 0.04],
            [0.28, -0.27, 0.04],
        ]
    )
    amp = np.array([0.01, 0.03, 0.02])
    feet = feet0 + amp * np.sin(2 * t + phase) + np.array([0, 0.1 * t, 0])
    feet_d = amp * 2 * np.cos(2 * t + phase) + np.array([0, 0.1, 0])
    feet_dd = -amp * 4 * np.sin(2 * t + phase)
    return dict(
        base=base,
        base_d=base_d,
        base_dd=base_dd,
        eta=eta,
        eta_d=eta_d,
        eta_dd=eta_dd,
        feet=feet,
        feet_d=feet_d,
        feet_dd=feet_dd,
    )


def _ik_at(robot: Robot, t: float) -> np.ndarray:
    p = _path(t)
    return inverse_kinematics(robot, feet_in_body(p["base"], bryant(*p["eta"]), p["feet"]))


@pytest.mark.parametrize("t", [0.0, 0.7, 1.9])
def test_analytic_rates_and_accelerations_match_finite_differences(robot: Robot, t: float) -> None:
    p = _path(t)
    rot = bryant(*p["eta"])
    omega = bryant_rates_matrix(p["eta"]) @ p["eta_d"]
    omega_dot = bryant_rates_matrix(p["eta"]) @ p["eta_dd"] + bryant_rates_matrix_dot(p["eta"], p["eta_d"]) @ p["eta_d"]
    rel = p["feet"] - p["base"]
    k, k_d, k_dd = relative_foot_motion(
        rot, omega, omega_dot, rel, p["feet_d"] - p["base_d"], p["feet_dd"] - p["base_dd"]
    )
    q = inverse_kinematics(robot, k)
    qd = joint_rates(robot, q, k_d)
    qdd = joint_accelerations(robot, q, qd, k_dd)
    h = 1e-4
    q_plus, q_minus = _ik_at(robot, t + h), _ik_at(robot, t - h)
    np.testing.assert_allclose(qd, (q_plus - q_minus) / (2 * h), atol=1e-6)
    np.testing.assert_allclose(qdd, (q_plus - 2 * q + q_minus) / h**2, atol=2e-4)
    # the planner's single pass gives the same numbers, bit for bit, and the same chain and COM
    shared_qd, shared_qdd, chain, com = joint_motion(robot, q, k_d, k_dd)
    assert np.array_equal(shared_qd, qd) and np.array_equal(shared_qdd, qdd)
    assert np.array_equal(chain.points, leg_chain(robot, q).points) and np.array_equal(com, aggregate_com(robot, q))


def test_aggregate_com_is_the_mass_weighted_link_coms(robot: Robot) -> None:
    """The COM sums the links in their coxa planes; the second route weights the link COMs of the
    chain's frames (Eqs. 3.127–3.129) and the trunk's, on random postures."""
    q = random_joints(np.random.default_rng(5), 100)
    links = link_coms(robot, leg_chain(robot, q))  # (100, 6, 3 links, 3)
    weighted = np.einsum("j,nljk->nk", robot.link_masses, links) + robot.body_mass * robot.body_com
    np.testing.assert_allclose(aggregate_com(robot, q), weighted / robot.mass, rtol=0, atol=1e-15)


def test_unreachable_target_names_leg_time_and_condition(robot: Robot) -> None:
    feet = foot_positions(robot, np.tile(np.array([0.0, 0.3, 1.2]), (6, 1)) * [1, 1, 1])
    far = np.stack([feet, feet])
    far[1, 3] += [0.3, 0.0, -0.2]
    with pytest.raises(UnreachableFootError, match=r"leg 4 \(middle-right\).*t = 0\.050 s.*beyond reach") as err:
        inverse_kinematics(robot, far, times=np.array([0.0, 0.05]))
    assert err.value.leg == 4 and err.value.time == pytest.approx(0.05)
    # the numbers quoted agree: the femur joint's distance in the leg plane exceeds l2 + l3
    assert err.value.kind == "beyond reach" and err.value.limit == pytest.approx(
        robot.femur.length + robot.tibia.length
    )
    assert err.value.distance > err.value.limit
    assert f"{err.value.distance:.4f} m from the femur joint" in str(err.value)
    # second route: the same distance from the leg's own geometry (hip → coxa end → target)
    k = far[1, 3] - robot.hip_array[3]
    d = robot.lateral_offset
    rho = np.sqrt(k[0] ** 2 + k[1] ** 2 - d * d) - robot.coxa.length
    assert err.value.distance == pytest.approx(np.hypot(rho, k[2]))
    near = feet.copy()
    near[2] = robot.hip_array[2] + [-(robot.coxa.length + 0.005), 0.0, -0.005]
    with pytest.raises(UnreachableFootError, match=r"leg 3 .*knee folded") as err:
        inverse_kinematics(robot, near)
    assert err.value.distance < err.value.limit == pytest.approx(abs(robot.femur.length - robot.tibia.length))
    above = feet.copy()
    above[0] = robot.hip_array[0] + [0.0, 0.001, -0.1]
    with pytest.raises(UnreachableFootError, match=r"leg 1 .*coxa offset"):
        inverse_kinematics(robot, above)


def test_a_straight_or_flat_folded_knee_is_out_of_reach_not_infinite_rates(robot: Robot) -> None:
    """At β3 = 0 (full reach) or ±180° (folded flat) the leg Jacobian is singular, a second route
    to the condition the IK checks on cos β3; such a target is reported, with its leg, instead of
    giving infinite joint rates. A hair inside, the rates are finite again."""
    q = np.tile(np.array([0.2, 0.3, 0.9]), (6, 1)) * np.array([1.0, 1.0, 1.0])
    q[:, 1:] *= SIDE_SIGN[:, None]
    feet = foot_positions(robot, q)
    for leg, beta3, kind in ((2, 0.0, "beyond reach"), (5, np.pi, "knee folded")):
        bent = q.copy()
        bent[leg, 2] = SIDE_SIGN[leg] * beta3
        assert abs(np.linalg.det(leg_jacobian(robot, bent)[leg])) < 1e-15
        target = feet.copy()
        target[leg] = foot_positions(robot, bent)[leg]
        with pytest.raises(UnreachableFootError, match=rf"leg {leg + 1} .*t = 0\.500 s.*{kind}") as err:
            inverse_kinematics(robot, target[None], times=np.array([0.5]))
        assert err.value.kind == kind and err.value.distance == pytest.approx(err.value.limit, abs=1e-9)
        inside = bent.copy()
        inside[leg, 2] = SIDE_SIGN[leg] * (beta3 + (1e-3 if beta3 == 0.0 else -1e-3))
        target[leg] = foot_positions(robot, inside)[leg]
        qq = inverse_kinematics(robot, target)
        np.testing.assert_allclose(qq[leg], inside[leg], atol=1e-9)
        assert np.isfinite(joint_rates(robot, qq, np.full((6, 3), 0.1))).all()


def test_link_quaternions_are_the_link_frames() -> None:
    """From half angles, against Shepperd's method on the chain's frames, at any angles."""
    from hexlab.frames import matrix_to_quaternion

    q = np.random.default_rng(9).uniform(-np.pi, np.pi, (60, 6, 3))
    quats = link_quaternions(q)
    assert np.all(quats[..., 0] >= 0.0)
    np.testing.assert_allclose(quats, matrix_to_quaternion(leg_chain(book_robot(), q).frames), atol=1e-12)


def test_link_frames_are_the_products_of_the_elementary_rotations() -> None:
    """leg_chain writes the frames element by element; they must be Rz(θ1), Rz(θ1)·Ry(β2) and
    Rz(θ1)·Ry(β2 + β3), and the pitch axis the coxa frame's y axis, at any angles."""
    q = np.random.default_rng(7).uniform(-np.pi, np.pi, (50, 6, 3))
    chain = leg_chain(book_robot(), q)
    coxa = rot_z(q[..., 0])
    np.testing.assert_allclose(chain.frames[..., 0, :, :], coxa, atol=1e-15)
    np.testing.assert_allclose(chain.frames[..., 1, :, :], coxa @ rot_y(q[..., 1]), atol=1e-15)
    np.testing.assert_allclose(chain.frames[..., 2, :, :], coxa @ rot_y(q[..., 1] + q[..., 2]), atol=1e-15)
    np.testing.assert_allclose(chain.axis_pitch, coxa @ np.array([0.0, 1.0, 0.0]), atol=1e-15)
