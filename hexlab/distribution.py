"""Foot-force distribution: the QP that minimises the joint torques (book §4.1.6, spec §8, §13).

Variables: the force components of the stance feet (G0). Objective ``½ τᵀWτ`` with W = I and
τ = V + U·F, plus a tiny ridge on F so P is positive definite. Equalities: the six floating-base
rows of the whole-body Newton–Euler equation (not the book's inconsistent nine). Inequalities:
the four-sided friction pyramid of each stance foot on its terrain normal (or on G0's Z, the
book-compatible option), which implies F_n ≥ 0, and the torque limits ±τ_max of the stance legs.
Swing feet carry exactly zero force; their torques are V and are only checked.

When the QP is infeasible the step is never dropped: a relaxed problem with quadratic slack on
every friction and torque row is solved instead, the step is marked, and the violated constraint
is reported with its size and the friction coefficient the step would need.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray
from qpsolvers import solve_qp

from hexlab.dynamics import AffineTorques
from hexlab.robot import JOINT_NAMES

FloatArray = NDArray[np.float64]
RIDGE = 1e-8
"""Ridge on F (N·m)²/N² that keeps P positive definite when U is rank-deficient."""
SLACK_WEIGHT = 1e6
"""Weight of the squared slack in the relaxed problem."""


@dataclass(frozen=True)
class FootConstraints:
    """Per-step constraint data of the feet: friction rows (6, 4, 3) in G0, ``Q·F ≥ 0``, and
    optional slip equalities (6, 2, 3) with NaN rows for non-slipping feet."""

    pyramids: FloatArray
    slip_rows: FloatArray | None = None


@dataclass
class Distribution:
    """The solution of one step: forces F (6, 3) G0 N, torques τ (6, 3) N·m, and diagnostics."""

    forces: FloatArray
    torques: FloatArray
    feasible: bool
    violations: list[str] = field(default_factory=list)


def distribute(affine: AffineTorques, stance: NDArray[np.bool_], feet: FootConstraints,
               torque_limit: float, solver: str = "daqp") -> Distribution:
    """Solve the torque-minimising distribution of one step (see the module docstring)."""
    legs = np.flatnonzero(stance)
    n = 3 * len(legs)
    U = affine.U[legs]  # (k, 3, 3)
    V = affine.V[legs].reshape(-1)
    u_block = _block_diag(U)
    P = u_block.T @ u_block + RIDGE * np.eye(n)
    q = u_block.T @ V
    A = np.concatenate(list(affine.A_base[legs]), axis=1)
    b = affine.b_base.copy()
    slipping = [] if feet.slip_rows is None else [
        j for j, i in enumerate(legs) if np.isfinite(feet.slip_rows[i]).all()]
    if slipping:
        A = np.vstack([A, *(_embed(feet.slip_rows[legs[j]], j, n) for j in slipping)])
        b = np.concatenate([b, np.zeros(2 * len(slipping))])
    friction = _block_diag(feet.pyramids[legs])  # (4k, n)
    G = np.vstack([-friction, u_block, -u_block])
    h = np.concatenate([np.zeros(4 * len(legs)), torque_limit - V, torque_limit + V])
    x = solve_qp(P, q, G, h, A, b, solver=solver)
    feasible = x is not None
    violations: list[str] = []
    if x is None:
        x, violations = _relaxed(P, q, G, h, A, b, legs, slipping, torque_limit, V, u_block, solver)
    forces = np.zeros((6, 3))
    forces[legs] = x.reshape(-1, 3)
    torques = affine.V + np.einsum("lij,lj->li", affine.U, forces)
    return Distribution(forces=forces, torques=torques, feasible=feasible and not violations, violations=violations)


def _relaxed(P: FloatArray, q: FloatArray, G: FloatArray, h: FloatArray, A: FloatArray, b: FloatArray,
             legs: NDArray[np.intp], slipping: list[int], torque_limit: float, V: FloatArray,
             u_block: FloatArray, solver: str) -> tuple[FloatArray, list[str]]:
    """Soft friction, slip and torque rows: ``G x − s ≤ h``, cost + ½·w·|s|²; name the violations.

    Only the six balance rows stay hard; the slip equalities become two soft inequalities each.
    """
    slip_rows = A[6:]
    A, b = A[:6], b[:6]
    G = np.vstack([G, slip_rows, -slip_rows])
    h = np.concatenate([h, np.zeros(2 * len(slip_rows))])
    n, m = P.shape[0], G.shape[0]
    big_p = np.zeros((n + m, n + m))
    big_p[:n, :n] = P
    big_p[n:, n:] = SLACK_WEIGHT * np.eye(m)
    big_q = np.concatenate([q, np.zeros(m)])
    big_g = np.hstack([G, -np.eye(m)])
    big_a = np.hstack([A, np.zeros((A.shape[0], m))])
    x = solve_qp(big_p, big_q, big_g, h, big_a, b, solver=solver)
    if x is None:  # the balance itself cannot be met with these feet (e.g. collinear support)
        return np.linalg.lstsq(A, b, rcond=None)[0], ["balance: the stance feet cannot carry the robot"]
    forces = x[:n]
    violations = []
    slack = G @ forces - h
    k = len(legs)
    friction = slack[: 4 * k].reshape(k, 4).max(axis=1)
    for j, leg in enumerate(legs):
        if friction[j] > 1e-6:
            violations.append(f"friction: leg {leg + 1} outside its friction pyramid by {friction[j]:.3g} N")
    if slipping:
        off = np.abs(slip_rows @ forces).reshape(-1, 2).max(axis=1)
        for j, size in zip(slipping, off):
            if size > 1e-6:
                violations.append(f"slip: leg {legs[j] + 1} misses its sliding friction μ(v)·F_n by {size:.3g} N")
    tau = V + u_block @ forces
    for r in np.flatnonzero(np.abs(tau) > torque_limit + 1e-6):
        leg, joint = legs[r // 3] + 1, JOINT_NAMES[r % 3]
        violations.append(f"torque: leg {leg} {joint} needs {tau[r]:+.2f} N·m, limit ±{torque_limit:g}")
    return forces, violations or ["infeasible: the QP has no solution (solver)"]


def _block_diag(blocks: FloatArray) -> FloatArray:
    """Block-diagonal matrix of ``blocks`` (k, r, c) → (k·r, k·c)."""
    k, r, c = blocks.shape
    out = np.zeros((k * r, k * c))
    for j in range(k):
        out[j * r:(j + 1) * r, j * c:(j + 1) * c] = blocks[j]
    return out


def _embed(rows: FloatArray, index: int, n: int) -> FloatArray:
    out = np.zeros((rows.shape[0], n))
    out[:, 3 * index:3 * index + 3] = rows
    return out
