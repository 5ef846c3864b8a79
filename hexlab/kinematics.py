"""Closed-form leg kinematics of the book's Z-Y-Y legs, vectorised over time steps and legs.

Frames (book Eqs. 3.9–3.12, A.29): leg vectors are in the body frame L0 measured from P0.
Joint i1 (coxa) turns about L0's z axis at the hip S_i by θ_i1; joints i2 (femur) and i3 (tibia)
turn about the coxa's y axis ``Rz(θ_i1)·ŷ`` by β_i2 and β_i3. With the fixed hip angle γ = 0 and
the coxa twist φ = 0 the link frames are

    A^{L0,coxa} = Rz(θ1),  A^{L0,femur} = Rz(θ1)·Ry(β2),  A^{L0,tibia} = Rz(θ1)·Ry(β2 + β3),

and a right leg pointing down has β > 0, a left leg β < 0 (the book's ±16°, ±69°).

Arrays: joint angles ``q`` are shaped ``(..., 6, 3)`` as ``[leg, (θ1, β2, β3)]`` in rad;
positions ``(..., 6, 3)`` in m. The inverse kinematics is the book's Eqs. 3.29–3.31 in atan2
form with per-side branches (docs/physics.md, "Inverse-kinematics branches"); rates and
accelerations come from the analytic leg Jacobian, inverted in closed form in each leg's coxa
frame.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from hexlab.errors import UnreachableFootError
from hexlab.robot import SIDE_SIGN, Robot

FloatArray = NDArray[np.float64]
_EZ = np.array([0.0, 0.0, 1.0])
KNEE_SINGULAR = 1e-12
"""How near |cos β3| may come to 1 before a foot target counts as out of reach: with the knee
straight (full reach) or folded flat the leg Jacobian's determinant l2·l3·sin β3 is zero, and
within 1e-12 of it (β3 below 1.4e-6 rad) the joint rates a foot speed of 0.1 m/s needs exceed
5e5 rad/s on the book's robot (femur 0.12 m). Rounding decides which side of the exact boundary
a target built at it lands on."""


@dataclass(frozen=True)
class LegChain:
    """Points and frames of every leg for a batch of joint angles, all in L0 from P0.

    ``points[..., i, k]`` is S_i, P_i1, P_i2, P_i3 for k = 0..3 (m); ``frames[..., i, j]`` is the
    rotation A^{L0,link j} of coxa, femur and tibia (j = 0, 1, 2); ``axis_pitch`` is the common
    axis of joints i2 and i3 in L0.
    """

    points: FloatArray
    frames: FloatArray
    axis_pitch: FloatArray

    @property
    def feet(self) -> FloatArray:
        """Foot tips P_i3 from P0 in L0, shape (..., 6, 3), m."""
        return self.points[..., 3, :]


def leg_chain(robot: Robot, q: ArrayLike) -> LegChain:
    """Forward kinematics of all legs from the book's link vectors (Eqs. 3.130–3.133).

    Args:
        robot: the robot (hips, link vectors).
        q: joint angles ``[leg, (θ1, β2, β3)]`` (rad), shape ``(..., 6, 3)``.

    Returns:
        The :class:`LegChain`: points S_i, P_i1..P_i3 and link frames, in L0 from P0 (m).
    """
    return _LegPlane(robot, q).chain()


def foot_positions(robot: Robot, q: ArrayLike) -> FloatArray:
    """Foot tips P_i3 for joint angles ``q``.

    Args:
        robot: the robot.
        q: joint angles (rad), shape ``(..., 6, 3)``.

    Returns:
        The feet from P0 in L0, shape ``(..., 6, 3)`` (m).
    """
    return leg_chain(robot, q).feet


def leg_jacobian(robot: Robot, q: ArrayLike) -> FloatArray:
    """∂(foot in L0)/∂(θ1, β2, β3) per leg.

    Columns: ẑ × (P3 − S), ŷ_c × (P3 − P1), ŷ_c × (P3 − P2), with ŷ_c = Rz(θ1)·ŷ.

    Args:
        robot: the robot.
        q: joint angles (rad), shape ``(..., 6, 3)``.

    Returns:
        The Jacobians, shape ``(..., 6, 3, 3)`` (m/rad).
    """
    return _jacobian(leg_chain(robot, q))


def inverse_kinematics(robot: Robot, feet_body: ArrayLike, *, times: ArrayLike | None = None) -> FloatArray:
    """Joint angles that put each foot at its target.

    Eqs. 3.29–3.31 in atan2 form: θ1 = atan2(k2, k1) − atan2(d, σ·k4); β̄3 = arccos k5;
    β̄2 = atan2(−k3, ρ) − atan2(l3 sin β̄3, l2 + l3 cos β̄3); β = σ·β̄.

    Args:
        robot: the robot.
        feet_body: foot targets from P0 in L0 (m), shape ``(..., 6, 3)``.
        times: the time of each step (s), shape of the leading axes; only labels the error.

    Returns:
        Joint angles ``[leg, (θ1, β2, β3)]`` (rad), shape ``(..., 6, 3)``.

    Raises:
        hexlab.errors.UnreachableFootError: for the first step and leg whose target is out of
            reach (coxa offset, beyond reach or knee folded). The boundary is out of reach too: a
            knee straight at full reach or folded flat (|cos β3| = 1) makes the leg Jacobian
            singular (within :data:`KNEE_SINGULAR`), and no finite joint rates move the foot along it.
    """
    k = np.asarray(feet_body, dtype=float) - robot.hip_array
    sigma = SIDE_SIGN
    l1, l2, l3 = robot.coxa.length, robot.femur.length, robot.tibia.length
    d = robot.lateral_offset
    k4_sq = k[..., 0] ** 2 + k[..., 1] ** 2 - d * d
    rho = np.sqrt(np.maximum(k4_sq, 0.0)) - l1
    height = -k[..., 2]
    c3 = (rho**2 + height**2 - l2 * l2 - l3 * l3) / (2.0 * l2 * l3)
    bad = (k4_sq <= 0.0) | (np.abs(c3) > 1.0 - KNEE_SINGULAR)
    if np.any(bad):
        _raise_unreachable(robot, k, k4_sq, c3, bad, times)
    k4 = np.sqrt(k4_sq)
    theta1 = _wrap(np.arctan2(k[..., 1], k[..., 0]) - np.arctan2(d, sigma * k4))
    b3 = np.arccos(c3)
    b2 = np.arctan2(height, rho) - np.arctan2(l3 * np.sin(b3), l2 + l3 * c3)
    return np.stack([theta1, sigma * b2, sigma * b3], axis=-1)


def joint_rates(robot: Robot, q: ArrayLike, foot_velocity_body: ArrayLike) -> FloatArray:
    """Joint rates from the foot velocity: q̇ = J⁻¹·k̇, solved in closed form in the leg plane.

    Args:
        robot: the robot.
        q: joint angles (rad), shape ``(..., 6, 3)``.
        foot_velocity_body: foot velocity relative to the hip, L0 components (m/s), shape ``(..., 6, 3)``.

    Returns:
        q̇ (rad/s), shape ``(..., 6, 3)``.
    """
    return _LegPlane(robot, q).rates(foot_velocity_body)


def joint_accelerations(robot: Robot, q: ArrayLike, qd: ArrayLike, foot_accel_body: ArrayLike) -> FloatArray:
    """Joint accelerations from the foot acceleration: q̈ = J⁻¹(k̈ − J̇q̇).

    Args:
        robot: the robot.
        q: joint angles (rad), shape ``(..., 6, 3)``.
        qd: joint rates (rad/s), the same shape.
        foot_accel_body: foot acceleration relative to the hip, L0 components (m/s²), the same shape.

    Returns:
        q̈ (rad/s²), shape ``(..., 6, 3)``.
    """
    return _LegPlane(robot, q).accelerations(np.asarray(qd, dtype=float), foot_accel_body)


def joint_motion(
    robot: Robot, q: ArrayLike, foot_velocity_body: ArrayLike, foot_accel_body: ArrayLike
) -> tuple[FloatArray, FloatArray, LegChain, FloatArray]:
    """q̇ and q̈ as :func:`joint_rates` and :func:`joint_accelerations` give them, with the legs'
    forward kinematics and the aggregate COM, from one pass over the legs' geometry.

    Args:
        robot: the robot.
        q: joint angles (rad), shape ``(..., 6, 3)``.
        foot_velocity_body: k̇, the foot velocity relative to the hip in L0 (m/s), shape ``(..., 6, 3)``.
        foot_accel_body: k̈, its acceleration (m/s²), shape ``(..., 6, 3)``.

    Returns:
        q̇ (rad/s) and q̈ (rad/s²), each of shape ``(..., 6, 3)``, the legs' :class:`LegChain`
        at q and the aggregate COM C_m from P0 in L0 (m), shape ``(..., 3)``, as
        :func:`aggregate_com` gives it.
    """
    plane = _LegPlane(robot, q)
    qd = plane.rates(foot_velocity_body)
    return qd, plane.accelerations(qd, foot_accel_body), plane.chain(), plane.com()


def link_quaternions(q: ArrayLike) -> FloatArray:
    """Unit quaternions (w, x, y, z), w ≥ 0, of the link frames A^{L0,link}: coxa Rz(θ1), femur
    Rz(θ1)·Ry(β2) and tibia Rz(θ1)·Ry(β2 + β3), from the half angles (the product of the two
    elementary quaternions (c_z, 0, 0, s_z)·(c_y, 0, s_y, 0) = (c_z·c_y, −s_z·s_y, c_z·s_y, s_z·c_y)).

    Args:
        q: joint angles ``[leg, (θ1, β2, β3)]`` (rad), shape ``(..., 6, 3)``.

    Returns:
        The quaternions, shape ``(..., 6, 3, 4)`` ([leg, link (coxa, femur, tibia), wxyz]).
    """
    q = np.asarray(q, dtype=float)
    cz, sz = np.cos(0.5 * q[..., 0]), np.sin(0.5 * q[..., 0])
    out = np.zeros(q.shape[:-1] + (3, 4))
    out[..., 0, 0], out[..., 0, 3] = cz, sz
    for j, pitch in ((1, q[..., 1]), (2, q[..., 1] + q[..., 2])):
        cy, sy = np.cos(0.5 * pitch), np.sin(0.5 * pitch)
        out[..., j, 0], out[..., j, 1], out[..., j, 2], out[..., j, 3] = cz * cy, -sz * sy, cz * sy, sz * cy
    return np.where(out[..., :1] < 0.0, -out, out)


def feet_in_body(base_position: ArrayLike, base_rotation: ArrayLike, feet: ArrayLike) -> FloatArray:
    """Foot points of a fixed frame F (G or G0) into L0 from P0: Aᵀ·(r_foot − r_P0).

    Args:
        base_position: P0 in F (m), shape ``(..., 3)``.
        base_rotation: A^{F,L0} (components in L0 → in F), shape ``(..., 3, 3)``.
        feet: foot points in F (m), shape ``(..., 6, 3)``.

    Returns:
        The feet from P0 in L0 (m), shape ``(..., 6, 3)``.
    """
    rel = np.asarray(feet, dtype=float) - np.asarray(base_position, dtype=float)[..., None, :]
    return np.einsum("...ji,...lj->...li", np.asarray(base_rotation, dtype=float), rel)


def relative_foot_motion(
    base_rotation: ArrayLike,
    omega: ArrayLike,
    omega_dot: ArrayLike,
    rel: ArrayLike,
    rel_dot: ArrayLike,
    rel_ddot: ArrayLike,
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """The foot seen from the moving body: k, k̇, k̈ in L0 from d = r_foot − r_P0 and its rates.

    With ω_b = Aᵀω: k = Aᵀd, k̇ = Aᵀḋ − ω_b × k, k̈ = Aᵀd̈ − ω_b × Aᵀḋ − ω̇_b × k − ω_b × k̇.

    Args:
        base_rotation: A^{F,L0} of a fixed frame F, shape ``(..., 3, 3)``.
        omega: the body's angular velocity in F (rad/s), shape ``(..., 3)``.
        omega_dot: its angular acceleration in F (rad/s²), shape ``(..., 3)``.
        rel: d = r_foot − r_P0 in F (m), shape ``(..., 6, 3)``.
        rel_dot: ḋ in F (m/s), the same shape.
        rel_ddot: d̈ in F (m/s²), the same shape.

    Returns:
        ``(k, k̇, k̈)`` in L0 (m, m/s, m/s²), each shape ``(..., 6, 3)``.
    """
    rates = [np.asarray(w, dtype=float)[..., None, :] for w in (omega, omega_dot)]
    vectors = np.concatenate([np.asarray(v, dtype=float) for v in (rel, rel_dot, rel_ddot)] + rates, axis=-2)
    body = vectors @ np.asarray(base_rotation, dtype=float)  # row vectors: vᵀ·A = (Aᵀv)ᵀ, all at once
    k, rel_dot_b, rel_ddot_b = body[..., 0:6, :], body[..., 6:12, :], body[..., 12:18, :]
    w_b, wd_b = body[..., 18:19, :], body[..., 19:20, :]
    k_dot = rel_dot_b - _cross(w_b, k)
    k_ddot = rel_ddot_b - _cross(w_b, rel_dot_b) - _cross(wd_b, k) - _cross(w_b, k_dot)
    return k, k_dot, k_ddot


def link_coms(robot: Robot, chain: LegChain) -> FloatArray:
    """COMs of every leg link (Eqs. 3.127–3.129).

    Args:
        robot: the robot (link COMs from each distal point).
        chain: the legs' points and frames from :func:`leg_chain`.

    Returns:
        ``[..., leg, link (coxa, femur, tibia), xyz]`` from P0 in L0 (m), shape ``(..., 6, 3, 3)``.
    """
    return chain.points[..., 1:, :] + _apply(chain.frames, robot.link_coms)


def aggregate_com(robot: Robot, q: ArrayLike) -> FloatArray:
    """System COM C_m for joint angles (Eqs. 3.136–3.138).

    Args:
        robot: the robot.
        q: joint angles (rad), shape ``(..., 6, 3)``.

    Returns:
        C_m from P0 in L0 (m), shape ``(..., 3)``.
    """
    return _LegPlane(robot, q).com()


# ---- internals -------------------------------------------------------------------------------
def _apply(frames: FloatArray, vectors: FloatArray) -> FloatArray:
    """Rotate per-leg, per-link vectors (6, 3, 3) by frames (..., 6, 3, 3, 3): the three columns
    scaled and summed (a third of the time of the equivalent einsum on a run's arrays)."""
    v = vectors[:, :, None, :]
    return frames[..., 0] * v[..., 0] + frames[..., 1] * v[..., 1] + frames[..., 2] * v[..., 2]


def _link_frames(c1: FloatArray, s1: FloatArray, pitches: tuple[tuple[FloatArray, FloatArray], ...]) -> FloatArray:
    """Frames (..., 3, 3, 3) of coxa Rz(θ1), femur Rz(θ1)·Ry(β2) and tibia Rz(θ1)·Ry(β2 + β3) from
    the cosines and sines of θ1 and of the two pitches, written element by element: the products of
    the elementary rotations, without one small matrix product per leg and step."""
    frames = np.zeros(c1.shape + (3, 3, 3))
    coxa = frames[..., 0, :, :]
    coxa[..., 0, 0], coxa[..., 0, 1], coxa[..., 1, 0], coxa[..., 1, 1], coxa[..., 2, 2] = c1, -s1, s1, c1, 1.0
    for j, (cb, sb) in enumerate(pitches, start=1):
        link = frames[..., j, :, :]  # Rz(θ1)·Ry(b) = [[c1·cb, −s1, c1·sb], [s1·cb, c1, s1·sb], [−sb, 0, cb]]
        link[..., 0, 0], link[..., 0, 1], link[..., 0, 2] = c1 * cb, -s1, c1 * sb
        link[..., 1, 0], link[..., 1, 1], link[..., 1, 2] = s1 * cb, c1, s1 * sb
        link[..., 2, 0], link[..., 2, 2] = -sb, cb
    return frames


def _cross(a: FloatArray, b: FloatArray) -> FloatArray:
    """``np.cross`` of 3-vectors on the last axis, with its arithmetic (a1·b2 − a2·b1, …) and
    without its per-call axis handling, which costs more than the products on these arrays."""
    a0, a1, a2 = a[..., 0], a[..., 1], a[..., 2]
    b0, b1, b2 = b[..., 0], b[..., 1], b[..., 2]
    return np.stack([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0], axis=-1)


def _jacobian(chain: LegChain) -> FloatArray:
    p = chain.points
    foot = p[..., 3, :]
    axis = chain.axis_pitch
    cols = [
        _cross(_EZ, foot - p[..., 0, :]),
        _cross(axis, foot - p[..., 1, :]),
        _cross(axis, foot - p[..., 2, :]),
    ]
    return np.stack(cols, axis=-1)


class _LegPlane:
    """The legs at joint angles q in their coxa frames Rz(θ1), where the forward kinematics is
    planar and the Jacobian of a Z-Y-Y leg sparse, so that q̇ = J⁻¹·k̇ has a closed form.

    In the coxa frame the femur and tibia vectors are r2 = Ry(β2)·l2 and r3 = Ry(β2 + β3)·l3, the
    foot p = l1 + r2 + r3 from the hip, and the Jacobian's columns (:func:`leg_jacobian`) are
    ẑ × p = (−p_y, p_x, 0), ŷ × (r2 + r3) and ŷ × r3 = (r_z, 0, −r_x). Its second row gives θ̇1
    from the foot's sideways rate; the first and third a 2 × 2 system in β̇2, β̇3, whose
    determinant (r2 × r3)_y vanishes only with the knee straight. Arrays are (..., 6).
    """

    def __init__(self, robot: Robot, q: ArrayLike) -> None:
        q = np.asarray(q, dtype=float)
        self.robot = robot
        self.c1, self.s1 = np.cos(q[..., 0]), np.sin(q[..., 0])
        beta23 = q[..., 1] + q[..., 2]
        self.pitches = ((np.cos(q[..., 1]), np.sin(q[..., 1])), (np.cos(beta23), np.sin(beta23)))
        l1, l2, l3 = (robot.link_vectors[:, j] for j in range(3))  # (6, 3) each, own frames
        (c2, s2), (c23, s23) = self.pitches
        self.r2x, self.r2z = c2 * l2[:, 0] + s2 * l2[:, 2], c2 * l2[:, 2] - s2 * l2[:, 0]
        self.r3x, self.r3z = c23 * l3[:, 0] + s23 * l3[:, 2], c23 * l3[:, 2] - s23 * l3[:, 0]
        self.r23x, self.r23z = self.r2x + self.r3x, self.r2z + self.r3z
        self.px = l1[:, 0] + self.r23x
        self.py = l1[:, 1] + l2[:, 1] + l3[:, 1]
        self.det = self.r23x * self.r3z - self.r23z * self.r3x

    def chain(self) -> LegChain:
        """The legs' points S_i, P_i1..P_i3 and link frames in L0 (:func:`leg_chain`): the planar
        points l1, l1 + r2 and p of the coxa frame, turned by Rz(θ1) and moved to the hip."""
        l1, l2 = self.robot.link_vectors[:, 0], self.robot.link_vectors[:, 1]
        shape = self.c1.shape + (4,)
        x = np.zeros(shape)  # the four points in the coxa frame from the hip
        x[..., 1], x[..., 2], x[..., 3] = l1[:, 0], l1[:, 0] + self.r2x, self.px
        y = np.zeros(shape)
        y[..., 1], y[..., 2], y[..., 3] = l1[:, 1], l1[:, 1] + l2[:, 1], self.py
        z = np.zeros(shape)
        z[..., 1], z[..., 2], z[..., 3] = l1[:, 2], l1[:, 2] + self.r2z, l1[:, 2] + self.r23z
        c1, s1, hips = self.c1[..., None], self.s1[..., None], self.robot.hip_array[:, None, :]
        points = np.stack([c1 * x - s1 * y + hips[..., 0], s1 * x + c1 * y + hips[..., 1], z + hips[..., 2]], axis=-1)
        frames = _link_frames(self.c1, self.s1, self.pitches)
        return LegChain(points=points, frames=frames, axis_pitch=frames[..., 0, :, 1].copy())

    def com(self) -> FloatArray:
        """The aggregate COM C_m from P0 in L0 (..., 3) (Eqs. 3.127–3.138). In the coxa frame the
        coxa's COM is l1 + c1, the femur's l1 + Ry(β2)·(l2 + c2) and the tibia's
        l1 + Ry(β2)·l2 + Ry(β2 + β3)·(l3 + c3) (c_j the link's COM offset from its distal point):
        each leg's first moment of mass is a constant plus the two pitches' cosines and sines times
        constant moments. It is turned by Rz(θ1) and the hips' moment added."""
        robot = self.robot
        l1, l2, l3 = (robot.link_vectors[:, j] for j in range(3))  # (6, 3) each, own frames
        c1, c2, c3 = (robot.link_coms[:, j] for j in range(3))
        m1, m2, m3 = robot.link_masses.tolist()
        femur = m2 * (l2 + c2) + m3 * l2  # moments turned by Ry(β2): the femur's and the tibia's lever
        tibia = m3 * (l3 + c3)  # turned by Ry(β2 + β3)
        fixed = (m1 + m2 + m3) * l1 + m1 * c1  # every link's mass at the coxa's tip P1, and the coxa's offset
        fixed[:, 1] += femur[:, 1] + tibia[:, 1]  # pitches keep y
        (cb, sb), (cbb, sbb) = self.pitches
        x = fixed[:, 0] + cb * femur[:, 0] + sb * femur[:, 2] + cbb * tibia[:, 0] + sbb * tibia[:, 2]
        z = fixed[:, 2] + cb * femur[:, 2] - sb * femur[:, 0] + cbb * tibia[:, 2] - sbb * tibia[:, 0]
        y = fixed[:, 1]
        legs = np.stack(
            [(self.c1 * x - self.s1 * y).sum(axis=-1), (self.s1 * x + self.c1 * y).sum(axis=-1), z.sum(axis=-1)],
            axis=-1,
        )
        hips = (m1 + m2 + m3) * robot.hip_array.sum(axis=0)
        return (robot.body_mass * robot.body_com + hips + legs) / robot.mass

    def rates(self, foot_velocity_body: ArrayLike) -> FloatArray:
        """q̇ (rad/s, (..., 6, 3)) for the foot velocity k̇ relative to the hip, L0 (m/s)."""
        return self._solve(np.asarray(foot_velocity_body, dtype=float))

    def accelerations(self, qd: FloatArray, foot_accel_body: ArrayLike) -> FloatArray:
        """q̈ (rad/s², (..., 6, 3)) for q̇ and the foot acceleration k̈ relative to the hip, L0 (m/s²).

        J̇q̇, the foot's acceleration with q̈ = 0, in the coxa frame with w = θ̇1, u = β̇2 and
        v = β̇2 + β̇3: x = −w²·p_x − u²·r2x − v²·r3x, y = −w²·p_y + 2w·(u·r2z + v·r3z) (the
        Coriolis term of the turning plane), z = −u²·r2z − v²·r3z; expressed in L0 it is
        subtracted from k̈ before the solve.
        """
        w, u = qd[..., 0], qd[..., 1]
        v = u + qd[..., 2]
        bias_x = -(w * w) * self.px - u * u * self.r2x - v * v * self.r3x
        bias_y = -(w * w) * self.py + 2.0 * w * (u * self.r2z + v * self.r3z)
        bias_z = -(u * u * self.r2z + v * v * self.r3z)
        bias = np.stack([self.c1 * bias_x - self.s1 * bias_y, self.s1 * bias_x + self.c1 * bias_y, bias_z], axis=-1)
        return self._solve(np.asarray(foot_accel_body, dtype=float) - bias)

    def _solve(self, rhs: FloatArray) -> FloatArray:
        """J⁻¹·rhs for rhs (..., 6, 3) in L0."""
        x = self.c1 * rhs[..., 0] + self.s1 * rhs[..., 1]  # rhs in the coxa frame
        y = self.c1 * rhs[..., 1] - self.s1 * rhs[..., 0]
        z = rhs[..., 2]
        theta1 = y / self.px
        along = x + self.py * theta1
        beta2 = (-self.r3x * along - self.r3z * z) / self.det
        beta3 = (self.r23x * along + self.r23z * z) / self.det
        return np.stack([theta1, beta2, beta3], axis=-1)


def _wrap(angle: FloatArray) -> FloatArray:
    return np.mod(angle + np.pi, 2.0 * np.pi) - np.pi


def _raise_unreachable(
    robot: Robot, k: FloatArray, k4_sq: FloatArray, c3: FloatArray, bad: NDArray[np.bool_], times: ArrayLike | None
) -> None:
    flat = np.argwhere(bad.reshape(-1, 6))[0]
    step, leg = int(flat[0]), int(flat[1])
    target = k.reshape(-1, 6, 3)[step, leg]
    time = None if times is None else float(np.asarray(times, dtype=float).reshape(-1)[step])
    d = robot.lateral_offset
    l1, l2, l3 = robot.coxa.length, robot.femur.length, robot.tibia.length
    if k4_sq.reshape(-1, 6)[step, leg] <= 0.0:
        horizontal = float(np.hypot(target[0], target[1]))
        raise UnreachableFootError(
            leg + 1,
            time,
            target,
            "coxa offset",
            horizontal,
            abs(d),
            f"coxa offset: its horizontal distance {horizontal:.4f} m from the coxa axis is within the "
            f"leg-plane offset |d| = {abs(d):.4f} m",
        )
    rho = float(np.sqrt(k4_sq.reshape(-1, 6)[step, leg])) - l1
    span = float(np.hypot(rho, target[2]))  # femur joint to target, in the leg plane
    if c3.reshape(-1, 6)[step, leg] > 0.0:
        raise UnreachableFootError(
            leg + 1,
            time,
            target,
            "beyond reach",
            span,
            l2 + l3,
            f"beyond reach: it is {span:.4f} m from the femur joint in the leg plane, not nearer than "
            f"femur + tibia l2 + l3 = {l2 + l3:.4f} m (at full reach the knee is straight and the "
            "joint rates unbounded)",
        )
    raise UnreachableFootError(
        leg + 1,
        time,
        target,
        "knee folded",
        span,
        abs(l2 - l3),
        f"knee folded: it is {span:.4f} m from the femur joint in the leg plane, not farther than "
        f"|l2 − l3| = {abs(l2 - l3):.4f} m (folded flat the joint rates are unbounded)",
    )
