"""Bryant angles, quaternions and angular-rate maps against independent routes."""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from hexlab import frames


def test_bryant_matches_the_books_printed_transpose() -> None:
    a, b, t = 0.3, -0.2, 0.7
    ca, sa, cb, sb, ct, st = np.cos(a), np.sin(a), np.cos(b), np.sin(b), np.cos(t), np.sin(t)
    # first row of A^{L0 G} as printed in A.24 = first column of A^{G L0}
    np.testing.assert_allclose(
        frames.bryant(a, b, t)[:, 0], [cb * ct, ca * st + sa * sb * ct, sa * st - ca * sb * ct], atol=1e-15
    )


def test_round_trips_and_pinocchio_quaternion() -> None:
    rng = np.random.default_rng(3)
    eta = rng.uniform([-1.5, -1.5, -3.1], [1.5, 1.5, 3.1], (200, 3))
    rot = frames.bryant(eta[:, 0], eta[:, 1], eta[:, 2])
    np.testing.assert_allclose(frames.matrix_to_bryant(rot), eta, atol=1e-12)
    quat = frames.matrix_to_quaternion(rot)
    np.testing.assert_allclose(frames.quaternion_to_matrix(quat), rot, atol=1e-12)
    for r, q in zip(rot[:20], quat[:20]):
        pq = pin.Quaternion(r)
        ref = np.array([pq.w, pq.x, pq.y, pq.z])
        np.testing.assert_allclose(q, ref * np.sign(ref[0]), atol=1e-12)


def test_rate_map_against_finite_differences() -> None:
    eta, eta_dot = np.array([0.2, -0.4, 1.1]), np.array([0.3, -0.1, 0.5])
    h = 1e-6
    r_dot = (frames.bryant(*(eta + h * eta_dot)) - frames.bryant(*(eta - h * eta_dot))) / (2 * h)
    w_hat = r_dot @ frames.bryant(*eta).T
    omega = np.array([w_hat[2, 1], w_hat[0, 2], w_hat[1, 0]])
    np.testing.assert_allclose(frames.bryant_rates_matrix(eta) @ eta_dot, omega, atol=1e-9)
    e_dot = (frames.bryant_rates_matrix(eta + h * eta_dot) - frames.bryant_rates_matrix(eta - h * eta_dot)) / (2 * h)
    np.testing.assert_allclose(frames.bryant_rates_matrix_dot(eta, eta_dot), e_dot, atol=1e-9)
    # the book's Eq. 3.53 gives the same vector in body components
    a, b, t = eta
    book = np.array(
        [
            np.cos(b) * np.cos(t) * eta_dot[0] + np.sin(t) * eta_dot[1],
            -np.cos(b) * np.sin(t) * eta_dot[0] + np.cos(t) * eta_dot[1],
            np.sin(b) * eta_dot[0] + eta_dot[2],
        ]
    )
    np.testing.assert_allclose(frames.bryant(*eta).T @ omega, book, atol=1e-9)


def test_written_out_angular_motion_is_the_rate_maps() -> None:
    rng = np.random.default_rng(6)
    eta, eta_dot, eta_ddot = rng.uniform(-1.5, 1.5, (3, 50, 3))
    omega, omega_dot = frames.bryant_angular_motion(eta, eta_dot, eta_ddot)
    e, e_dot = frames.bryant_rates_matrix(eta), frames.bryant_rates_matrix_dot(eta, eta_dot)
    np.testing.assert_allclose(omega, np.einsum("nij,nj->ni", e, eta_dot), atol=1e-14)
    want = np.einsum("nij,nj->ni", e, eta_ddot) + np.einsum("nij,nj->ni", e_dot, eta_dot)
    np.testing.assert_allclose(omega_dot, want, atol=1e-14)
    rot = frames.rot_x(eta[:, 0]) @ frames.rot_y(eta[:, 1]) @ frames.rot_z(eta[:, 2])
    np.testing.assert_allclose(frames.bryant(eta[:, 0], eta[:, 1], eta[:, 2]), rot, atol=1e-15)


def test_skew_is_the_cross_product() -> None:
    rng = np.random.default_rng(4)
    v, w = rng.normal(size=(2, 10, 3))
    np.testing.assert_allclose(np.einsum("nij,nj->ni", frames.skew(v), w), np.cross(v, w), atol=1e-15)
