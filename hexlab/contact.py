"""The book's three-dimensional foot–ground contact model (book §4.1.3, App. A.10).

Pure, vectorised functions of the contact state; nothing here knows about legs, time or the QP.

Frames (book §3.2.1, Eqs. A.31–A.32): ``G0`` is the world; ``G`` is the terrain frame (its z
axis is the terrain normal of a planar terrain); the contact frame ``N_i3`` is parallel to ``G``.
Functions that take a ``normal_g`` work with any local terrain normal given in G components, so
uneven terrain is covered; with ``normal_g = (0, 0, 1)`` they reduce to the book's N_i3
expressions.

Units are SI: m, m/s, N, N·m, rad. Vector arguments broadcast over leading axes: ``(n, 3)``
normals give ``(n, ...)`` results.

Geometry (App. A.10, Figs. 4.3 and A.3). The footpad is a cylinder of diameter d whose bottom
face is perpendicular to the tibia centreline. Its rim point H (the kinematic tip P_i3) is the
deepest point, a depth p below the terrain. In the section plane through the pad axis and the
terrain normal, with ŝ the horizontal unit vector from A (where the terrain cuts the face) toward
B (where it cuts the side wall, the side of H) and ẑ the terrain normal:
``A = (0, 0)``, ``H = (a cos δ, -p)``, ``B = (p cot δ + p tan δ, 0)``,
``C_i = (r_e cos δ + h_c tan δ, -h_c)`` and the effective contact point ``P'_i3 = (C_i,ŝ, 0)``.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from hexlab.errors import InputError
from hexlab.frames import skew
from hexlab.profiles import step

FloatArray = NDArray[np.float64]

DELTA_MIN = np.radians(1.0)
"""Lower clamp of the pad tilt δ (rad); the geometry of App. A.10 needs 0 < δ < π/2."""
DELTA_MAX = np.radians(89.0)
"""Upper clamp of the pad tilt δ (rad); the geometry of App. A.10 needs 0 < δ < π/2."""

_DEGENERATE = 1e-9  # below this |tangential part| of a unit vector, a direction is undefined
_SERIES_Q = 0.25  # thin-segment series used for q = a/(d-a) <= this (error < 1e-15)
_SERIES_TERMS = 40
_BETA_K = {1: 4.0 / 15.0, 2: 16.0 / 105.0}  # B(k+1, 3/2)


@dataclass(frozen=True)
class ContactParams:
    """Contact and friction parameters, Table 4.2 in SI (K in N/m^e with the penetration in m).

    Attributes:
        stiffness: K of the IMPACT force, N/m^e (penetration in metres).
        exponent: force exponent e (dimensionless).
        c_max: maximum damping C_max, N·s/m.
        penetration: p, the penetration at which damping reaches C_max, m; also the default
            interaction depth of the footpad geometry (App. A.10).
        mu_s: static friction coefficient μ_s.
        mu_d: dynamic friction coefficient μ_d.
        v_s: stiction transition speed, m/s.
        v_d: friction (dynamic) transition speed, m/s.
        pad_diameter: footpad diameter d, m.

    Raises:
        ValueError: naming the field, its value and the violated limit, unless
            ``K, e, p, d > 0``, ``c_max >= 0``, ``0 < mu_d < mu_s <= 2 (rubber on rough ground can exceed 1)``
            and ``0 < v_s < v_d``.
    """

    stiffness: float = 1.0e9
    exponent: float = 2.2
    c_max: float = 1.0e7
    penetration: float = 1.0e-5
    mu_s: float = 0.3
    mu_d: float = 0.1
    v_s: float = 0.01
    v_d: float = 0.1
    pad_diameter: float = 0.025

    def __post_init__(self) -> None:
        for name in ("stiffness", "exponent", "penetration", "pad_diameter", "mu_d", "v_s"):
            _require(name, getattr(self, name), "> 0", getattr(self, name) > 0.0)
        _require("c_max", self.c_max, ">= 0", self.c_max >= 0.0)
        _require("mu_s", self.mu_s, f"> mu_d = {self.mu_d!r}", self.mu_s > self.mu_d)
        _require("mu_s", self.mu_s, "<= 2", self.mu_s <= 2.0)
        _require("v_d", self.v_d, f"> v_s = {self.v_s!r}", self.v_d > self.v_s)


def _require(name: str, value: float, limit: str, ok: bool) -> None:
    if not ok:
        raise InputError(f"ContactParams.{name} = {value!r} must be {limit}")


# --------------------------------------------------------------------------------------------
# Normal force and friction coefficient
# --------------------------------------------------------------------------------------------


def impact_normal_force(penetration: ArrayLike, penetration_rate: ArrayLike, params: ContactParams) -> FloatArray:
    """IMPACT normal force (book Eqs. 4.21–4.24) in penetration form.

    ``F = K δ^e + C_max · STEP(δ, 0, 0, p, 1) · δ̇`` for ``δ > 0`` and 0 otherwise, clamped to
    ``F >= 0`` (no adhesion).

    Args:
        penetration: δ, the depth of the pad edge H below the terrain (m).
        penetration_rate: δ̇ (m/s), positive while penetrating (``δ̇ = -ż``); broadcast with δ.
        params: the contact parameters (stiffness K, exponent e, C_max, full-damping depth p).

    Returns:
        The normal force (N), the broadcast shape.
    """
    pen = np.asarray(penetration, dtype=float)
    rate = np.asarray(penetration_rate, dtype=float)
    depth = np.maximum(pen, 0.0)
    damping = params.c_max * step(depth, 0.0, 0.0, params.penetration, 1.0)
    force = params.stiffness * depth**params.exponent + damping * rate
    return np.where(pen > 0.0, np.maximum(force, 0.0), 0.0)[()]


def friction_coefficient(v: ArrayLike, params: ContactParams) -> FloatArray:
    """Signed velocity-dependent friction coefficient μ(v) of book Eqs. 4.62–4.65 (ADAMS Coulomb).

    μ has the opposite sign of ``v``, so the tangential friction force is ``μ(v) · F_n`` along the
    slip line (F_n the terrain-normal component; the book multiplies by F_z in G0). ``|μ| = μ_d``
    above ``v_d``, rises to ``μ_s`` at ``v_s`` by a STEP, and passes through 0 at ``v = 0`` by
    ``STEP(v, -v_s, μ_s, v_s, -μ_s)``.

    Args:
        v: the signed slip speed along the slip line (m/s).
        params: the contact parameters (μ_s, μ_d, v_s, v_d).

    Returns:
        μ(v) (dimensionless), the shape of ``v``.
    """
    v = np.asarray(v, dtype=float)
    speed = np.abs(v)
    sliding = -np.sign(v) * step(speed, params.v_d, params.mu_d, params.v_s, params.mu_s)
    sticking = step(v, -params.v_s, params.mu_s, params.v_s, -params.mu_s)
    return np.where(speed < params.v_s, sticking, sliding)[()]


# --------------------------------------------------------------------------------------------
# Footpad interaction geometry (App. A.10)
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class FootpadGeometry:
    """Engulfed region of a tilted footpad (App. A.10); lengths in m, angles in rad.

    Attributes:
        delta: pad tilt δ actually used, clamped to [1°, 89°].
        depth: interaction depth p_geom = max(real penetration, p) of H below the terrain.
        r_b: distance from the face centre to the chord AK, ``d/2 - a``, positive when the chord
            lies between the centre and H; ``<= -d/2`` in the full-face case.
        a: HA along the bottom face, ``p / sin δ``.
        b: HB along the side wall, ``p / cos δ``.
        half_chord: Y = AK, half the chord where the terrain cuts the face (0 for full face).
        volume: engulfed volume V, m^3.
        h_c: depth of the centroid C_i of the engulfed volume below the terrain.
        r_e: along-face distance JA from the chord to the projection J of C_i (``2 h_c / sin δ``).
        w: length of the force line D → P'_i3 (full face: face centre → terrain, along ẑ).
        chi: angle χ of the impact force from the terrain normal (0 for full face).
        arm: moment arm H → P'_i3 in section components ``(ŝ, ẑ)``, shape ``(..., 2)``.
        full_face: ``a >= d``: the whole bottom face is engulfed (a case App. A.10
            leaves out).
    """

    delta: FloatArray
    depth: FloatArray
    r_b: FloatArray
    a: FloatArray
    b: FloatArray
    half_chord: FloatArray
    volume: FloatArray
    h_c: FloatArray
    r_e: FloatArray
    w: FloatArray
    chi: FloatArray
    arm: FloatArray
    full_face: NDArray[np.bool_]


def footpad_geometry(delta: ArrayLike, params: ContactParams, *, depth: ArrayLike | None = None) -> FootpadGeometry:
    """Closed-form interaction geometry of App. A.10 for a pad tilt.

    The geometry uses ``p_geom = max(depth, params.penetration)`` (App. A.10 uses p itself).

    Partial contact (``a < d``). With ``u`` the along-face distance from the chord into the
    engulfed side and ``M_k = ∫ u^k dA`` over the engulfed part of the face,
    ``V = tan δ · M1`` (Eq. A.197), ``r_e = M2/M1`` and ``h_c = r_e sin δ / 2`` (Eqs. A.203–A.209).
    ``M1`` and ``M2`` are the book's closed forms (denominator/12 and numerator/192 of Eq. A.205),
    which are exact for every chord position ``-d/2 < r_b < d/2`` (the book's slice integral
    ``∫_0^Y r_a² dy`` agrees only for ``r_b >= 0``: for ``r_b < 0`` it omits the fully engulfed
    slices ``|y| > Y``). For thin segments
    (``a <= d/5``) those closed forms lose up to all their digits to cancellation, so the same
    integrals are summed as the convergent series
    ``M_k = 2 a^(k+3/2) sqrt(d-a) Σ_n C(1/2, n) q^n B(k+n+1, 3/2)``, ``q = a/(d-a)``.
    Then ``tan χ = (a - r_e) cos δ / (p - h_c)`` (Eq. A.216) and the arm is
    ``(-[(a - r_e) cos δ - h_c tan δ], p)``.

    Full face (``a >= d``, not covered by App. A.10): χ = 0, and the arm runs from H to the point
    of the terrain on the normal through the face centre, ``(-(d/2) cos δ, p)`` (for the normal
    force this is the same moment as an arm to the face centre itself, and it keeps P'_i3 on the
    terrain, as in the book's Fig. 4.2). V, h_c and r_e are those of the whole engulfed cylinder.

    Args:
        delta: the pad tilt δ (rad), clamped to [1°, 89°].
        params: the contact parameters (pad diameter d, penetration p).
        depth: the real penetration of H (m), broadcast with ``delta``; ``params.penetration``
            when omitted.

    Returns:
        The :class:`FootpadGeometry` (lengths in m, χ in rad), each field the broadcast shape.
    """
    d = params.pad_diameter
    radius = d / 2.0
    p_min = params.penetration
    dl = np.clip(np.asarray(delta, dtype=float), DELTA_MIN, DELTA_MAX)
    p = np.maximum(p_min if depth is None else np.asarray(depth, dtype=float), p_min)
    dl, p = np.broadcast_arrays(dl, p)
    sin_d, cos_d, tan_d = np.sin(dl), np.cos(dl), np.tan(dl)
    a = p / sin_d
    full = a >= d

    a_part = np.where(full, radius, a)  # a safe stand-in where the partial formulas are unused
    m1_part, m2_part = _segment_moments(a_part, d)
    offset = a - radius  # -r_b: distance of the (virtual) chord beyond the face centre
    m1_full = np.pi * radius**2 * offset
    m2_full = np.pi * radius**2 * (radius**2 / 4.0 + offset**2)
    m1 = np.where(full, m1_full, m1_part)
    r_e = np.where(full, m2_full / m1_full, m2_part / m1_part)
    h_c = 0.5 * r_e * sin_d

    run = (a - r_e) * cos_d  # horizontal extent of the force line D -> P'_i3
    chi = np.where(full, 0.0, np.arctan2(run, p - h_c))
    w = np.where(full, p - radius * sin_d, np.hypot(run, p - h_c))
    arm_s = np.where(full, -radius * cos_d, -(run - h_c * tan_d))
    return FootpadGeometry(
        delta=dl[()],
        depth=p[()],
        r_b=(radius - a)[()],
        a=a[()],
        b=(p / cos_d)[()],
        half_chord=np.where(full, 0.0, np.sqrt(a_part * (d - a_part)))[()],
        volume=(tan_d * m1)[()],
        h_c=h_c[()],
        r_e=r_e[()],
        w=w[()],
        chi=chi[()],
        arm=np.stack([arm_s, p], axis=-1),
        full_face=full[()],
    )


def _segment_moments(a: FloatArray, d: float) -> tuple[FloatArray, FloatArray]:
    """``M1 = ∫u dA`` and ``M2 = ∫u² dA`` over a disk segment of height ``a`` (0 < a < d), m^3, m^4.

    ``u`` is the distance from the chord. Closed forms of Eqs. A.197/A.205 for thick segments, the
    binomial series (no cancellation) for ``q = a/(d-a) <= 1/4``.
    """
    r_b = d / 2.0 - a
    two_y = 2.0 * np.sqrt(a * (d - a))
    angle = np.arccos(np.clip(2.0 * r_b / d, -1.0, 1.0))
    m1_closed = ((d * d + 2.0 * r_b**2) * two_y - 3.0 * r_b * d * d * angle) / 12.0
    m2_closed = (
        3.0 * d * d * (16.0 * r_b**2 + d * d) * angle - 2.0 * r_b * (8.0 * r_b**2 + 13.0 * d * d) * two_y
    ) / 192.0

    q = a / (d - a)
    thin = q <= _SERIES_Q
    if not thin.any():
        return m1_closed, m2_closed
    m1, m2 = np.array(m1_closed), np.array(m2_closed)  # the series only where it is used
    a_thin, q_thin = np.broadcast_to(a, thin.shape)[thin], q[thin]
    scale = 2.0 * a_thin**2.5 * np.sqrt(d - a_thin)
    series = _binomial_beta_series(q_thin)
    m1[thin] = scale * series[0]
    m2[thin] = scale * a_thin * series[1]
    return m1, m2


def _binomial_beta_series(q: FloatArray) -> FloatArray:
    """``∫_0^1 t^k (1-t)^{1/2} (1+q t)^{1/2} dt = Σ_n C(1/2, n) q^n B(k+n+1, 3/2)``, ``|q| < 1``,
    for k = 1 and k = 2 at once: shape ``(2, *q.shape)``."""
    k = np.array([1.0, 2.0]).reshape((2,) + (1,) * q.ndim)
    term = np.broadcast_to(np.array([_BETA_K[1], _BETA_K[2]]).reshape(k.shape), (2, *q.shape))
    total = term.copy()
    for n in range(_SERIES_TERMS - 1):
        term = term * q * (0.5 - n) / (n + 1) * (k + n + 1) / (k + n + 2.5)
        # the terms shrink by more than q each: once all are below half a unit in the last place of
        # their sums, adding them and every later one leaves the sums as they are
        if n % 4 == 3 and np.all(np.abs(term) < np.abs(total) * 2.0**-54):
            break
        total = total + term
    return total


# --------------------------------------------------------------------------------------------
# Three-dimensional contact frame, moment arm and moment map
# --------------------------------------------------------------------------------------------


def terrain_basis(normal_g: ArrayLike, *, tangent_g: ArrayLike | None = None) -> FloatArray:
    """Orthonormal right-handed basis ``[e1 e2 n]`` (columns) of a terrain point, G components.

    ``e2 = n × e1``.

    Args:
        normal_g: the terrain normal in G, shape ``(..., 3)`` (normalised here).
        tangent_g: the direction of ``e1``, projected on the tangent plane and normalised; by
            default the projection of the G x axis, or of the G y axis when the normal is along x.

    Returns:
        Shape ``(..., 3, 3)``: it maps local (e1, e2, n) components to G components.

    Raises:
        hexlab.errors.InputError: a zero normal, or a ``tangent_g`` that is zero or (nearly)
            parallel to the normal.
    """
    n = _unit(normal_g, "normal_g")
    if tangent_g is None:
        e1 = _tangential(np.array([1.0, 0.0, 0.0]), n)
        e1_y = _tangential(np.array([0.0, 1.0, 0.0]), n)
        e1 = np.where(np.linalg.norm(e1, axis=-1, keepdims=True) > _DEGENERATE, e1, e1_y)
    else:
        t = np.asarray(tangent_g, dtype=float)
        e1 = _tangential(t, n)
        if np.any(np.linalg.norm(e1, axis=-1) <= _DEGENERATE * np.linalg.norm(t, axis=-1)):
            raise InputError("terrain_basis: tangent_g is zero or parallel to the normal")
    e1 = e1 / np.linalg.norm(e1, axis=-1, keepdims=True)
    e1, n = np.broadcast_arrays(e1, n)
    return np.stack([e1, np.cross(n, e1), n], axis=-1)


def pad_tilt(tibia_dir_g: ArrayLike, normal_g: ArrayLike) -> tuple[FloatArray, FloatArray]:
    """Pad tilt δ and tilt direction ŝ of the footpad, in 3-D (Eq. A.186 is the planar form of δ).

    The tibia centreline is the pad-face normal, so ``δ = arccos(|t̂·n̂|) ∈ [0, π/2]`` is the angle
    between the pad bottom face and the terrain: δ = 0 when the tibia is along the terrain normal
    (pad flat). It is evaluated as ``atan2(|t̂ - (t̂·n̂)n̂|, |t̂·n̂|)`` for accuracy near 0.
    ``ŝ`` is the tangential part of the upward-oriented centreline (``t̂`` flipped so that
    ``t̂·n̂ >= 0``), normalised: the pad leans toward +ŝ, so its deepest rim point H lies on the
    +ŝ side of the face centre and ŝ points from A toward B. Fallback: when the tangential part
    is below 1e-9 (the tibia along the normal, ŝ undefined) ŝ is the default tangent ``e1`` of
    :func:`terrain_basis` (the G x axis projected on the terrain plane).

    Args:
        tibia_dir_g: the tibia (pad) centreline direction, either sense, G components, shape ``(..., 3)``.
        normal_g: the terrain normal, G components, shape ``(..., 3)``.

    Returns:
        ``(δ, ŝ)``: δ (rad) of shape ``(...)`` and the unit ŝ (G components) of shape ``(..., 3)``.

    Raises:
        hexlab.errors.InputError: a zero direction or normal.
    """
    t = _unit(tibia_dir_g, "tibia_dir_g")
    n = _unit(normal_g, "normal_g")
    along = np.sum(t * n, axis=-1, keepdims=True)
    up = np.where(along < 0.0, -t, t)
    tangential = _tangential(up, n)
    size = np.linalg.norm(tangential, axis=-1, keepdims=True)
    delta = np.arctan2(size[..., 0], np.abs(along[..., 0]))
    s_hat = tangential / np.maximum(size, _DEGENERATE)
    flat = size[..., 0] <= _DEGENERATE
    if flat.any():  # the tibia along the normal: the default tangent, where it is needed only
        s_hat[flat] = terrain_basis(np.broadcast_to(n, s_hat.shape)[flat])[..., 0]
    return delta[()], s_hat


def contact_arm(
    tibia_dir_g: ArrayLike,
    normal_g: ArrayLike,
    params: ContactParams,
    *,
    depth: ArrayLike | None = None,
    tilt: tuple[FloatArray, FloatArray] | None = None,
) -> FloatArray:
    """Moment arm ``r_i`` from H (the kinematic tip P_i3) to P'_i3 (App. A.10; the direction of
    Eqs. 4.45–4.47).

    ``r_i = arm_s ŝ + arm_z n̂`` with ``(arm_s, arm_z)`` = :attr:`FootpadGeometry.arm` of the
    tilt δ and direction ŝ from :func:`pad_tilt`.

    Args:
        tibia_dir_g: the tibia centreline direction, G components, shape ``(..., 3)``.
        normal_g: the terrain normal, G components, shape ``(..., 3)``.
        params: the contact parameters.
        depth: the real penetration of H (m), as in :func:`footpad_geometry`.
        tilt: ``pad_tilt(tibia_dir_g, normal_g)`` when the caller has it already.

    Returns:
        ``r_i`` in G components (m), shape ``(..., 3)``.

    Raises:
        hexlab.errors.InputError: a zero direction or normal.
    """
    delta, s_hat = pad_tilt(tibia_dir_g, normal_g) if tilt is None else tilt
    arm = footpad_geometry(delta, params, depth=depth).arm
    n = _unit(normal_g, "normal_g")
    return arm[..., :1] * s_hat + arm[..., 1:] * n


def moment_map(arm_g: ArrayLike, a_g0g: ArrayLike) -> FloatArray:
    """Contact-moment matrix ``Γ_i = A^{G0G} [r_i^G]× A^{GG0}`` (book Eqs. 4.49, 4.51).

    Then ``T_i^{G0} = Γ_i F_i^{G0}`` = ``(A^{G0G} r_i) × F_i^{G0}``: Γ_i is the skew matrix of
    the arm turned into G0, which is how it is computed (one rotation of a vector instead of two
    matrix products).

    Args:
        arm_g: r_i in G (= N_i3) components (m), shape ``(..., 3)``.
        a_g0g: the terrain rotation A^{G0G}, shape ``(..., 3, 3)``.

    Returns:
        Γ_i (m), shape ``(..., 3, 3)``.
    """
    rot = np.asarray(a_g0g, dtype=float)
    return skew((rot @ np.asarray(arm_g, dtype=float)[..., None])[..., 0])


# --------------------------------------------------------------------------------------------
# Impact force vector
# --------------------------------------------------------------------------------------------


def impact_direction(
    chi: ArrayLike,
    s_hat_g: ArrayLike,
    *,
    mode: Literal["geometric", "book"] = "geometric",
    eps_s: ArrayLike = 0.0,
    normal_g: ArrayLike = (0.0, 0.0, 1.0),
) -> FloatArray:
    """Unit vector of the impact force on the foot, G components (book Eq. 4.28).

    Args:
        chi: the impact angle χ (rad).
        s_hat_g: the tilt direction ŝ (G components), shape ``(..., 3)``; unused in ``"book"`` mode.
        mode: ``"geometric"``: ``-sin χ ŝ + cos χ n̂``, i.e. the force line D → P'_i3, leaning
            away from the deepest pad edge. ``"book"``: ``(sin χ cos ε_s, -sin χ sin ε_s, cos χ)``
            in the local basis of :func:`terrain_basis` (exactly Eq. 4.28 for ``normal_g = ẑ_G``).
        eps_s: the book's ε_s (rad), for ``"book"`` mode.
        normal_g: the terrain normal, G components.

    Returns:
        The unit direction, shape ``(..., 3)``.

    Raises:
        hexlab.errors.InputError: another ``mode``, or a zero normal.
    """
    chi = np.asarray(chi, dtype=float)[..., None]
    n = _unit(normal_g, "normal_g")
    if mode == "geometric":
        s = terrain_basis(n, tangent_g=s_hat_g)[..., 0]
        return -np.sin(chi) * s + np.cos(chi) * n
    if mode == "book":
        basis = terrain_basis(n)
        eps = np.asarray(eps_s, dtype=float)[..., None]
        return (
            np.sin(chi) * np.cos(eps) * basis[..., 0]
            - np.sin(chi) * np.sin(eps) * basis[..., 1]
            + np.cos(chi) * basis[..., 2]
        )
    raise InputError(f"impact_direction: mode must be 'geometric' or 'book', got {mode!r}")


def touchdown_impact(
    descent_speed: ArrayLike,
    params: ContactParams,
    chi: ArrayLike,
    direction_g: ArrayLike,
    *,
    penetration: ArrayLike | None = None,
) -> FloatArray:
    """Superposed touchdown impact force mF_i (book Eqs. 4.35–4.37), G components.

    The normal component is ``mF_z = impact_normal_force(penetration, descent_speed)``; the force
    lies along ``direction_g``, whose normal component is cos χ, so ``mF = mF_z · direction / cos χ``
    and ``|mF_xy| = mF_z tan χ``. This is the optional ``impact_mode = "superpose"`` term; the
    pipeline default is ``"off"``.

    Args:
        descent_speed: the foot's speed into the ground at touchdown (m/s, positive downward),
            the penetration rate.
        params: the contact parameters.
        chi: the impact angle χ (rad).
        direction_g: the unit force direction from :func:`impact_direction`, shape ``(..., 3)``.
        penetration: the depth of H (m); ``params.penetration`` when omitted.

    Returns:
        mF_i in G components (N), shape ``(..., 3)``.
    """
    pen = params.penetration if penetration is None else penetration
    normal = np.asarray(impact_normal_force(pen, descent_speed, params))[..., None]
    cos_chi = np.cos(np.asarray(chi, dtype=float))[..., None]
    return normal * np.asarray(direction_g, dtype=float) / cos_chi


# --------------------------------------------------------------------------------------------
# Friction constraints
# --------------------------------------------------------------------------------------------

FRICTION_MODELS = ("pyramid4", "pyramid8", "cone")
"""Friction models: the book's inscribed four-sided pyramid (Eqs. 4.54–4.58), eight sides, the exact cone."""


def friction_sides(model: str) -> int | None:
    """Number of faces of a friction model's pyramid.

    Args:
        model: one of :data:`FRICTION_MODELS`.

    Returns:
        4 or 8, or None for the exact Coulomb cone.

    Raises:
        hexlab.errors.InputError: an unknown model.
    """
    if model not in FRICTION_MODELS:
        raise InputError(f"friction model {model!r} is not one of {', '.join(FRICTION_MODELS)}")
    return None if model == "cone" else int(model.removeprefix("pyramid"))


@lru_cache(maxsize=8)
def friction_face_directions(sides: int) -> tuple[FloatArray, float]:
    """The faces of an inscribed friction pyramid.

    Faces come in opposite pairs (−d, +d); for four sides they are ∓e1, ∓e2 (Eq. 4.56). A force
    lies inside the pyramid iff ``d·F_t ≤ μ κ F_n`` for every face d: the polygon's vertices lie
    on the cone's circle, so the pyramid is inscribed in the cone of half-angle atan μ.

    Args:
        sides: the number of faces, even and at least 4.

    Returns:
        ``(directions, κ)``: unit tangential directions of shape ``(sides, 2)`` in (e1, e2)
        components, and the face distance κ = cos(π/sides) per unit μ.

    Raises:
        hexlab.errors.InputError: an odd number of sides, or fewer than 4.
    """
    if sides < 4 or sides % 2:
        raise InputError(f"friction pyramid: sides must be an even number >= 4, got {sides}")
    angles = np.pi * np.arange(sides // 2) / (sides // 2)
    half = np.stack([np.cos(angles), np.sin(angles)], axis=-1)
    directions = np.stack([-half, half], axis=1).reshape(sides, 2)
    directions.flags.writeable = False
    return directions, float(np.cos(np.pi / sides))


def friction_pyramid(
    mu: ArrayLike, normal_g: ArrayLike, *, tangent_g: ArrayLike | None = None, sides: int = 4
) -> FloatArray:
    """Rows Q of the inscribed friction pyramid for G-frame forces (book Eqs. 4.54–4.58).

    ``Q @ F_g >= 0`` (componentwise) iff ``d·F_t <= μ cos(π/sides) F·n`` for every face
    direction d of :func:`friction_face_directions`; with four sides that is ``|F·e1| <= μ_eff
    F·n`` and ``|F·e2| <= μ_eff F·n``, ``μ_eff = μ/√2`` (inscribed in the cone of half-angle
    atan μ), built on the local normal and the tangents of :func:`terrain_basis`. It implies
    ``F·n >= 0``.

    Args:
        mu: the friction coefficient μ ≥ 0.
        normal_g: the terrain normal, G components, shape ``(..., 3)``.
        tangent_g: the direction of e1, as for :func:`terrain_basis`.
        sides: the number of faces (4 is the book's).

    Returns:
        Q, shape ``(..., sides, 3)``.

    Raises:
        hexlab.errors.InputError: a negative μ, a bad number of sides, or a zero normal.
    """
    mu = np.asarray(mu, dtype=float)
    if np.any(mu < 0.0):
        raise InputError(f"friction_pyramid: mu must be >= 0, got {mu}")
    directions, kappa = friction_face_directions(sides)
    local = np.concatenate([-directions, np.broadcast_to(0.0, (sides, 1))], axis=-1)
    local = local + (mu * kappa)[..., None, None] * np.array([0.0, 0.0, 1.0])
    return local @ np.swapaxes(terrain_basis(normal_g, tangent_g=tangent_g), -1, -2)


def required_friction(
    force_g: ArrayLike, normal_g: ArrayLike, *, tangent_g: ArrayLike | None = None, sides: int | None = None
) -> FloatArray:
    """Friction coefficient a force needs.

    Args:
        force_g: the ground force on the foot, G components (N), shape ``(..., 3)``.
        normal_g: the terrain normal, G components, shape ``(..., 3)``.
        tangent_g: the direction of e1 for a pyramid, as for :func:`terrain_basis`.
        sides: None for the cone sense ``|F_t| / F_n``, else the least μ whose inscribed pyramid
            of ``sides`` faces holds the force, ``max_d d·F_t / (κ F_n)``.

    Returns:
        μ (dimensionless), shape ``(...)``: 0 for a zero force, ∞ if F_n <= 0 while F_t ≠ 0.
    """
    f = np.asarray(force_g, dtype=float)
    if sides is None:
        n = _unit(normal_g, "normal_g")
        f_n = np.sum(f * n, axis=-1)
        f_t = np.linalg.norm(f - f_n[..., None] * n, axis=-1)
    else:
        basis = terrain_basis(normal_g, tangent_g=tangent_g)
        local = np.einsum("...ji,...j->...i", basis, f)
        directions, kappa = friction_face_directions(sides)
        f_n = local[..., 2]
        f_t = np.max(local[..., None, :2] @ directions.T, axis=(-2, -1)) / kappa
    positive = f_n > 0.0
    ratio = np.where(positive, f_t / np.where(positive, f_n, 1.0), np.where(f_t > 0.0, np.inf, 0.0))
    return ratio[()]


def slip_friction_rows(mu_v: ArrayLike, normal_g: ArrayLike, slip_dir_g: ArrayLike) -> tuple[FloatArray, FloatArray]:
    """Equality rows ``A_eq F_g = b_eq`` of a slipping stance foot, G components (in place of the
    book's ``Q_i F_i = 0`` of Eqs. 4.59–4.60, which would force F = 0).

    They impose ``F_t = -|μ(v)| F_n ŝ_slip``: the tangential component along the slip direction
    equals ``-|μ| F_n`` and the perpendicular tangential component is 0.

    Args:
        mu_v: μ(v) of :func:`friction_coefficient` (its sign is dropped).
        normal_g: the terrain normal, G components, shape ``(..., 3)``.
        slip_dir_g: the slip direction, G components (projected on the terrain plane).

    Returns:
        ``(A_eq, b_eq)`` of shapes ``(..., 2, 3)`` and ``(..., 2)`` (``b_eq = 0``).
    """
    basis = terrain_basis(normal_g, tangent_g=slip_dir_g)
    mu = np.abs(np.asarray(mu_v, dtype=float))[..., None]
    rows = np.stack([basis[..., 0] + mu * basis[..., 2], basis[..., 1]], axis=-2)
    return rows, np.zeros(rows.shape[:-1])


# --------------------------------------------------------------------------------------------
# Vector helpers
# --------------------------------------------------------------------------------------------


def _unit(v: ArrayLike, name: str) -> FloatArray:
    v = np.asarray(v, dtype=float)
    size = np.linalg.norm(v, axis=-1, keepdims=True)
    if np.any(size == 0.0):
        raise InputError(f"{name} must be a non-zero vector")
    return v / size


def _tangential(v: FloatArray, n: FloatArray) -> FloatArray:
    """Component of ``v`` in the plane normal to the unit vector ``n``."""
    return v - np.sum(v * n, axis=-1, keepdims=True) * n
