"""Rotations of the book: elementary matrices, Bryant angles (A.23–A.28), quaternions.

Convention (book App. A.3): ``A^{XY}`` maps components in frame Y to components in
frame X. The Bryant (Cardan x–y′–z″) angles ``η = (α, β, θ)`` give
``A^{GL0} = Rx(α)·Ry(β)·Rz(θ)``; the same pattern gives ``A^{G0G}`` from the terrain angles η_G.
All angles are in radians. Functions broadcast over leading axes: ``bryant`` of arrays of shape
``(n,)`` returns ``(n, 3, 3)``.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

FloatArray = NDArray[np.float64]


def rot_x(a: ArrayLike) -> FloatArray:
    """Active rotation about x.

    Args:
        a: the angle (rad), any shape ``(...)``.

    Returns:
        The matrices, shape ``(..., 3, 3)``.
    """
    c, s = np.cos(a), np.sin(a)
    o, z = np.ones_like(c), np.zeros_like(c)
    return _stack([[o, z, z], [z, c, -s], [z, s, c]])


def rot_y(a: ArrayLike) -> FloatArray:
    """Active rotation about y.

    Args:
        a: the angle (rad), any shape ``(...)``.

    Returns:
        The matrices, shape ``(..., 3, 3)``.
    """
    c, s = np.cos(a), np.sin(a)
    o, z = np.ones_like(c), np.zeros_like(c)
    return _stack([[c, z, s], [z, o, z], [-s, z, c]])


def rot_z(a: ArrayLike) -> FloatArray:
    """Active rotation about z.

    Args:
        a: the angle (rad), any shape ``(...)``.

    Returns:
        The matrices, shape ``(..., 3, 3)``.
    """
    c, s = np.cos(a), np.sin(a)
    o, z = np.ones_like(c), np.zeros_like(c)
    return _stack([[c, -s, z], [s, c, z], [z, z, o]])


def bryant(alpha: ArrayLike, beta: ArrayLike, theta: ArrayLike) -> FloatArray:
    """Bryant-angle matrix ``Rx(α)·Ry(β)·Rz(θ)`` (book A.24/A.26 transposed as printed).

    Args:
        alpha: rotation about x, α (rad), broadcastable with the others.
        beta: rotation about the once-turned y, β (rad).
        theta: rotation about the twice-turned z, θ (rad).

    Returns:
        ``A^{GL0}`` (components in L0 → in G), shape ``(..., 3, 3)``.
    """
    ca, sa, cb, sb = np.cos(alpha), np.sin(alpha), np.cos(beta), np.sin(beta)
    ct, st = np.cos(theta), np.sin(theta)
    # Rx(α)·(Ry(β)·Rz(θ)) written out: Ry·Rz has rows (cβcθ, −cβsθ, sβ), (sθ, cθ, 0), (−sβcθ, sβsθ, cβ)
    return _stack(
        [
            [cb * ct, -cb * st, sb],
            [ca * st + sa * (sb * ct), ca * ct - sa * (sb * st), -sa * cb],
            [sa * st - ca * (sb * ct), sa * ct + ca * (sb * st), ca * cb],
        ]
    )


def bryant_rates_matrix(eta: ArrayLike) -> FloatArray:
    """World-frame map ``E(η)`` with ``ω^G = E(η)·η̇`` for ``A = Rx(α)Ry(β)Rz(θ)``.

    Columns are the axes of the three elementary rotations in the outer frame:
    ``x``, ``Rx(α)·y``, ``Rx(α)Ry(β)·z``. The book's Eq. 3.53 gives the body-frame (L0)
    components ``K0·η̇ = Aᵀ·E·η̇`` of the same vector (docs/physics.md,
    "Angular velocity of the trunk").

    Args:
        eta: Bryant angles ``(α, β, θ)`` (rad), shape ``(..., 3)``.

    Returns:
        ``E``, shape ``(..., 3, 3)`` (θ does not enter it).
    """
    eta = np.asarray(eta, dtype=float)
    a, b = eta[..., 0], eta[..., 1]
    ca, sa, cb, sb = np.cos(a), np.sin(a), np.cos(b), np.sin(b)
    o, z = np.ones_like(a), np.zeros_like(a)
    return _stack([[o, z, sb], [z, ca, -sa * cb], [z, sa, ca * cb]])


def bryant_rates_matrix_dot(eta: ArrayLike, eta_dot: ArrayLike) -> FloatArray:
    """Time derivative ``Ė(η, η̇)`` of :func:`bryant_rates_matrix`, for ``ω̇ = E·η̈ + Ė·η̇``.

    Args:
        eta: Bryant angles ``(α, β, θ)`` (rad), shape ``(..., 3)``.
        eta_dot: their rates η̇ (rad/s), the same shape.

    Returns:
        ``Ė`` (1/s), shape ``(..., 3, 3)``.
    """
    eta, eta_dot = np.asarray(eta, dtype=float), np.asarray(eta_dot, dtype=float)
    a, b = eta[..., 0], eta[..., 1]
    ad, bd = eta_dot[..., 0], eta_dot[..., 1]
    ca, sa, cb, sb = np.cos(a), np.sin(a), np.cos(b), np.sin(b)
    z = np.zeros_like(a)
    return _stack(
        [
            [z, z, cb * bd],
            [z, -sa * ad, -ca * cb * ad + sa * sb * bd],
            [z, ca * ad, -sa * cb * ad - ca * sb * bd],
        ]
    )


def bryant_angular_motion(eta: ArrayLike, eta_dot: ArrayLike, eta_ddot: ArrayLike) -> tuple[FloatArray, FloatArray]:
    """ω = E(η)·η̇ and ω̇ = E·η̈ + Ė·η̇ (:func:`bryant_rates_matrix` and its derivative), written
    out: with the cosines and sines of α and β,

        ω = (α̇ + sβ·θ̇,  cα·β̇ − sα·cβ·θ̇,  sα·β̇ + cα·cβ·θ̇).

    Args:
        eta: Bryant angles ``(α, β, θ)`` (rad), shape ``(..., 3)``.
        eta_dot: their rates η̇ (rad/s), the same shape.
        eta_ddot: their accelerations η̈ (rad/s²), the same shape.

    Returns:
        ω (rad/s) and ω̇ (rad/s²) in the outer frame's components, each of shape ``(..., 3)``.
    """
    eta, eta_dot, eta_ddot = (np.asarray(x, dtype=float) for x in (eta, eta_dot, eta_ddot))
    ca, sa, cb, sb = np.cos(eta[..., 0]), np.sin(eta[..., 0]), np.cos(eta[..., 1]), np.sin(eta[..., 1])
    ad, bd, td = eta_dot[..., 0], eta_dot[..., 1], eta_dot[..., 2]
    add, bdd, tdd = eta_ddot[..., 0], eta_ddot[..., 1], eta_ddot[..., 2]
    sacb, cacb = sa * cb, ca * cb
    omega = np.stack([ad + sb * td, ca * bd - sacb * td, sa * bd + cacb * td], axis=-1)
    omega_dot = np.stack(
        [
            add + sb * tdd + cb * bd * td,
            ca * bdd - sacb * tdd - sa * ad * bd + (sa * sb * bd - cacb * ad) * td,
            sa * bdd + cacb * tdd + ca * ad * bd - (sacb * ad + ca * sb * bd) * td,
        ],
        axis=-1,
    )
    return omega, omega_dot


def skew(v: ArrayLike) -> FloatArray:
    """Skew matrix ``[v]×`` with ``[v]×·w = v × w`` (A.138).

    Args:
        v: vectors, shape ``(..., 3)``.

    Returns:
        The matrices, shape ``(..., 3, 3)``.
    """
    v = np.asarray(v, dtype=float)
    x, y, z = v[..., 0], v[..., 1], v[..., 2]
    out = np.zeros(v.shape[:-1] + (3, 3))
    out[..., 0, 1], out[..., 0, 2], out[..., 1, 2] = -z, y, -x
    out[..., 1, 0], out[..., 2, 0], out[..., 2, 1] = z, -y, x
    return out


def matrix_to_quaternion(r: ArrayLike) -> FloatArray:
    """Unit quaternion of rotation matrices (Shepperd's method).

    Args:
        r: rotation matrices, shape ``(..., 3, 3)``.

    Returns:
        ``(w, x, y, z)`` with ``w ≥ 0``, shape ``(..., 4)``.
    """
    r = np.asarray(r, dtype=float)
    m00, m11, m22 = r[..., 0, 0], r[..., 1, 1], r[..., 2, 2]
    q = np.stack(
        [
            1.0 + m00 + m11 + m22,
            1.0 + m00 - m11 - m22,
            1.0 - m00 + m11 - m22,
            1.0 - m00 - m11 + m22,
        ],
        axis=-1,
    )
    # Pick the numerically largest component (Shepperd's method), then derive the others.
    k = np.argmax(q, axis=-1)
    out = np.empty(r.shape[:-2] + (4,))
    s21, s12 = r[..., 2, 1], r[..., 1, 2]
    s02, s20 = r[..., 0, 2], r[..., 2, 0]
    s10, s01 = r[..., 1, 0], r[..., 0, 1]
    cands = np.stack(
        [
            np.stack([q[..., 0], s21 - s12, s02 - s20, s10 - s01], -1),
            np.stack([s21 - s12, q[..., 1], s01 + s10, s02 + s20], -1),
            np.stack([s02 - s20, s01 + s10, q[..., 2], s12 + s21], -1),
            np.stack([s10 - s01, s02 + s20, s12 + s21, q[..., 3]], -1),
        ],
        axis=-2,
    )
    out = np.take_along_axis(cands, k[..., None, None], axis=-2)[..., 0, :]
    out /= np.linalg.norm(out, axis=-1, keepdims=True)
    return np.where(out[..., :1] < 0.0, -out, out)


def quaternion_to_matrix(q: ArrayLike) -> FloatArray:
    """Rotation matrices of quaternions (normalised first).

    Args:
        q: quaternions ``(w, x, y, z)``, shape ``(..., 4)``; need not be unit.

    Returns:
        The matrices, shape ``(..., 3, 3)``.
    """
    unit: FloatArray = np.asarray(q, dtype=float)
    unit = unit / np.linalg.norm(unit, axis=-1, keepdims=True)
    w, x, y, z = unit[..., 0], unit[..., 1], unit[..., 2], unit[..., 3]
    return _stack(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )


def matrix_to_bryant(r: ArrayLike) -> FloatArray:
    """Bryant angles of ``R = Rx(α)Ry(β)Rz(θ)``.

    Args:
        r: rotation matrices, shape ``(..., 3, 3)``.

    Returns:
        ``(α, β, θ)`` (rad) with ``β ∈ [-π/2, π/2]``, shape ``(..., 3)``.
    """
    r = np.asarray(r, dtype=float)
    beta = np.arcsin(np.clip(r[..., 0, 2], -1.0, 1.0))
    alpha = np.arctan2(-r[..., 1, 2], r[..., 2, 2])
    theta = np.arctan2(-r[..., 0, 1], r[..., 0, 0])
    return np.stack([alpha, beta, theta], axis=-1)


def _stack(rows: list[list[ArrayLike]]) -> FloatArray:
    """Assemble a ``(..., 3, 3)`` array from a 3×3 nested list of broadcastable arrays."""
    arrs = np.broadcast_arrays(*[np.asarray(e, dtype=float) for row in rows for e in row])
    return np.stack(arrs, axis=-1).reshape(arrs[0].shape + (3, 3))
