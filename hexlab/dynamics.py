"""Inverse dynamics with foot contact: joint torques as an affine function of the foot forces.

With pinocchio's RNEA (gravity included) the floating-base equation of motion is
``rnea(q, v, a) = Sᵀτ + Σ_i J_iᵀ w_i`` with the ground wrench ``w_i = [F_i; T_i]`` on foot i
(world-aligned axes at P_i3) and the contact moment ``T_i = Γ_i F_i`` (book Eqs. 4.45–4.51).
So, per step,

* the six base rows are the whole-system Newton–Euler balance ``Σ_i K_i[0:6] F_i = rnea[0:6]``,
* the joint rows give ``τ = V + U·F`` with ``V = rnea[joints]`` and ``U_i = −K_i[joints of leg i]``,

where ``K_i = J_v,iᵀ + J_ω,iᵀ Γ_i`` (:func:`force_to_generalized`). Swinging legs' inertia is in
RNEA through their planned q̇, q̈. τ is the torque the actuator applies to the child link.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, fields
from typing import overload

import numpy as np
import pinocchio as pin
from numpy.typing import NDArray

from hexlab.frames import quaternion_to_matrix, skew
from hexlab.kinematics import foot_positions
from hexlab.model import RobotModel

FloatArray = NDArray[np.float64]


def force_to_generalized(jacobian: FloatArray, gamma: FloatArray) -> FloatArray:
    """Map a foot force F (3,) to generalized forces: ``K = J_vᵀ + J_ωᵀ·Γ`` (..., nv, 3).

    The ground wrench ``[F; Γ·F]`` at the foot point P_i3 does the generalized force ``K·F``
    (book Eqs. 4.45–4.51). The Jacobian may be taken at any point O instead, with the moment
    about O: ``Γ + [r]×`` for the foot at r from O. Leading axes (several feet) broadcast.

    Args:
        jacobian: the Jacobian of the point where the moment is taken, world axes (pinocchio's
            LOCAL_WORLD_ALIGNED at the foot, or its WORLD at the origin), shape ``(..., 6, nv)``,
            rows linear (m per unit of v) then angular (rad).
        gamma: the moment map about that point, ``T = Γ·F``, shape ``(..., 3, 3)`` (N·m per N, i.e. m).

    Returns:
        ``K``, shape ``(..., nv, 3)``: generalized force per N of foot force, in the units of
        pinocchio's v (N for the base's linear rows, N·m for its angular rows and the joints).
    """
    return np.swapaxes(jacobian[..., :3, :], -1, -2) + np.swapaxes(jacobian[..., 3:, :], -1, -2) @ gamma


@dataclass(frozen=True)
class _AffineFields:
    """The fields of :class:`AffineTorques` (one step) and :class:`AffineRun` (a run of them)."""

    V: FloatArray
    U: FloatArray
    A_base: FloatArray
    b_base: FloatArray
    com: FloatArray
    centroidal: FloatArray
    centroidal_rate: FloatArray


@dataclass(frozen=True)
class AffineTorques(_AffineFields):
    """One time step: τ = V + U·F per leg, and the base balance ``A_base·F = b_base``.

    ``V`` (6, 3) N·m; ``U`` (6, 3, 3) N·m/N (leg i's torques from its own foot force);
    ``A_base`` (6, 6, 3) the base rows of each foot's K_i; ``b_base`` (6,) = rnea[0:6] (base-local
    axes, N and N·m). ``com`` (3,) the COM in G0 (m); ``centroidal`` is pinocchio's
    h_G = (m·v_com, k_G) and ``centroidal_rate`` its time derivative, world axes about the COM.
    """


class InverseDynamics:
    """RNEA and foot Jacobians of a :class:`~hexlab.model.RobotModel`, one step at a time.

    Args:
        robot_model: the pinocchio model of the robot (free flyer and 18 joints) with its foot
            frames; its data are created once and reused by every :meth:`step`.
    """

    def __init__(self, robot_model: RobotModel) -> None:
        self.rm = robot_model
        self.model = robot_model.model
        self.data = self.model.createData()
        self.joint_rows = robot_model.v_index  # (6, 3)
        # the columns of each foot's Jacobian that can be nonzero, the base's and its own leg's joints,
        # as flat indices into a step's joint Jacobians (6, nv), foot by foot: (6 feet, 6 rows, 9)
        own = np.concatenate([np.broadcast_to(np.arange(6), (6, 6)), self.joint_rows], axis=1)  # (6, 9)
        row = np.arange(6)[None, :, None]
        self._own_columns = (row * self.model.nv + own[:, None, :]).reshape(-1)
        self._weight = sum(inertia.mass for inertia in self.model.inertias) * self.model.gravity.linear  # m·g (N)

    def step(
        self, q: FloatArray, v: FloatArray, a: FloatArray, gammas: FloatArray, feet: FloatArray | None = None
    ) -> AffineTorques:
        """The affine torque map τ = V + U·F and the base balance of one time step.

        Args:
            q: configuration, shape ``(nq,)`` = (25,): base position in G0 (m), base quaternion
                (x, y, z, w), then the 18 joint angles (rad), pinocchio's order.
            v: velocity, shape ``(nv,)`` = (24,): base linear and angular velocity in the body
                frame L0 (m/s, rad/s), then the joint rates (rad/s).
            a: acceleration, shape ``(nv,)``, as ``v`` (m/s², rad/s²), the spatial (body-frame)
                acceleration of pinocchio.
            gammas: the contact-moment maps Γ_i of the six feet, shape ``(6, 3, 3)`` (N·m per N).
            feet: the points P_i3 in G0 where the ground wrenches act, shape ``(6, 3)`` (m); by
                default the foot frames' points, from the legs' forward kinematics of ``q``.

        Returns:
            The step's :class:`AffineTorques` (V, U, base rows, COM in G0, centroidal momentum
            and its rate about the COM, world axes).
        """
        return self.steps(q[None], v[None], a[None], gammas[None], None if feet is None else feet[None])[0]

    def steps(
        self, q: FloatArray, v: FloatArray, a: FloatArray, gammas: FloatArray, feet: FloatArray | None = None
    ) -> AffineRun:
        """:meth:`step` of every time step of a run: pinocchio per step (the joint Jacobians with
        their kinematic pass, RNEA, the centroidal momentum from RNEA's link velocities), then for
        all steps at once the centroidal momentum's rate from RNEA's base rows and the foot maps K
        from the joints' Jacobians at the world origin, each foot's wrench moved there.

        Args:
            q: configurations (n, nq), as :meth:`step`'s.
            v: velocities (n, nv).
            a: accelerations (n, nv).
            gammas: contact-moment maps (n, 6, 3, 3) (N·m per N).
            feet: the foot points (n, 6, 3) in G0 (m), as :meth:`step`'s (the plan's feet, which
                the legs reach exactly, spare their forward kinematics).

        Returns:
            The :class:`AffineTorques` of each step, in order, held as arrays over the run.
        """
        model, data = self.model, self.data
        n = len(q)
        rnea = np.empty((n, model.nv))
        jacobians = np.empty((n, 6, model.nv))
        com, centroidal = np.empty((n, 3)), np.empty((n, 6))
        for k in range(n):  # three passes: the kinematics with the Jacobians, RNEA, the centroidal momentum
            qk = q[k]
            jacobians[k] = pin.computeJointJacobians(model, data, qk)  # every joint's column, world axes at the origin
            rnea[k] = pin.rnea(model, data, qk, v[k], a[k])
            centroidal[k] = pin.computeCentroidalMomentum(model, data).vector  # from RNEA's link velocities
            com[k] = data.com[0]
        own = np.take(jacobians.reshape(n, -1), self._own_columns, axis=1).reshape(n, 6, 6, 9)
        # the ground wrench of foot i moved from P_i3 to the origin: moment (Γ_i + [r_i]×)·F
        feet = self._feet(q) if feet is None else feet
        maps = force_to_generalized(own, gammas + skew(feet))  # (n, 6, 9, 3): base, then the leg's joints
        return AffineRun(
            V=rnea[:, self.joint_rows],
            U=-maps[:, :, 6:],
            A_base=maps[:, :, :6],
            b_base=rnea[:, :6],
            com=com,
            centroidal=centroidal,
            centroidal_rate=self._centroidal_rate(q, rnea[:, :6], com),
        )

    def _centroidal_rate(self, q: FloatArray, base: FloatArray, com: FloatArray) -> FloatArray:
        """ḣ_G = (ṗ, k̇_G) (n, 6), N and N·m, world axes about the COM, from RNEA's base rows.

        The base rows ``base`` (n, 6) are the wrench (force, moment about the base origin P0, body
        axes) that the floating base would need to move as planned against gravity: the whole
        system's Newton–Euler balance (book §4.1) gives ``ṗ = R·f + m·g`` and, gravity acting at
        the COM, ``k̇_G = R·n + (P0 − G) × R·f``; pinocchio's
        ``computeCentroidalMomentumTimeVariation`` gives the same to rounding (tests/test_dynamics.py).
        """
        rotation = quaternion_to_matrix(q[:, [6, 3, 4, 5]])  # pinocchio's (x, y, z, w) → (w, x, y, z)
        force = np.einsum("nij,nj->ni", rotation, base[:, :3])
        moment = np.einsum("nij,nj->ni", rotation, base[:, 3:]) + np.cross(q[:, :3] - com, force)
        return np.concatenate([force + self._weight, moment], axis=1)

    def _feet(self, q: FloatArray) -> FloatArray:
        """The foot points P_i3 in G0 (n, 6, 3), m, of configurations ``q`` (n, nq): the legs'
        forward kinematics from the base pose, as pinocchio places the foot frames."""
        rotation = quaternion_to_matrix(q[:, [6, 3, 4, 5]])  # pinocchio's (x, y, z, w) → (w, x, y, z)
        feet = foot_positions(self.rm.robot, q[:, self.rm.q_index])  # L0 from P0
        return q[:, None, :3] + np.einsum("nij,nlj->nli", rotation, feet)


@dataclass(frozen=True)
class AffineRun(_AffineFields, Sequence[AffineTorques]):
    """The :class:`AffineTorques` of every time step of a run, each field with a leading time axis
    (n, ...): ``V`` (n, 6, 3), ``U`` (n, 6, 3, 3), ``A_base`` (n, 6, 6, 3), ``b_base`` (n, 6),
    ``com`` (n, 3), ``centroidal`` and ``centroidal_rate`` (n, 6), in the units and frames of
    :class:`AffineTorques`. As a sequence, item k is step k's :class:`AffineTorques` (views)."""

    @classmethod
    def of(cls, steps: Sequence[AffineTorques]) -> AffineRun:
        """The run of ``steps`` (itself if it is one).

        Args:
            steps: the steps, in order.

        Returns:
            An :class:`AffineRun` holding them.
        """
        if isinstance(steps, AffineRun):
            return steps
        return cls(**{f.name: np.array([getattr(s, f.name) for s in steps]) for f in fields(cls)})

    def __len__(self) -> int:
        return len(self.V)

    @overload
    def __getitem__(self, k: int) -> AffineTorques: ...

    @overload
    def __getitem__(self, k: slice) -> AffineRun: ...

    def __getitem__(self, k: int | slice) -> AffineTorques | AffineRun:
        kind = AffineRun if isinstance(k, slice) else AffineTorques
        return kind(**{f.name: getattr(self, f.name)[k] for f in fields(self)})
