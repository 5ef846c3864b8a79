"""Static and dynamic stability margins of the support polygon (book §4.1.8).

Every input is in the world frame ``G0`` (Z up, gravity ``(0, 0, -g)``), SI units. The functions
work on one time step (a handful of stance feet) with plain numpy; call them once per step.

Support polygon
    The convex hull of the stance feet projected on the G0 XY plane, vertices ordered
    **counter-clockwise seen from +Z** (the book's Fig. 4.6 orients its edge the other way; see
    docs/physics.md, "Stability"). Edge ``k`` joins vertex ``k`` to vertex ``k+1`` (cyclically)
    and has the unit direction ``ê_k`` taken between the two feet in 3D.
    With this orientation the polygon interior lies to the left of ``ê_k`` and a positive
    (right-handed) rotation about ``ê_k`` tips the robot *outward* across edge ``k``.

Sign conventions (all margins)
    Positive inside / stable, negative outside / toppling, continuous through zero when the
    centre of mass (COM) crosses an edge line. The least-stable edge is the edge with the smallest
    per-edge value. Nothing here raises on degenerate data: fewer than three non-collinear feet,
    non-finite numbers or a non-positive mass give ``value = -inf`` and ``edge = -1``.
    (Arrays of the wrong *shape* are a programming error and do raise ``ValueError``.)

* :func:`ssm` / :func:`polygon_margin`: signed horizontal distance (m) from a ground point to
  each edge *line* (positive on the interior side).
* :func:`nesm`: energy-stability height ``h_l`` (m) of book Eqs. 4.79–4.92 (see the function for
  the sign).
* :func:`dgsm`: dynamic gait stability measure (kg·m²/s) of book Eqs. 4.93–4.115.
* :func:`zmp`, :func:`zmp_from_wrench`: the zero-moment point, to be fed to :func:`polygon_margin`.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from hexlab.errors import InputError

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.intp]

G: float = 9.81
"""Default gravitational acceleration (m/s²); the book does not state g."""

_EZ = np.array([0.0, 0.0, 1.0])
_REL_TOL = 1e-12  # relative tolerance of the hull's collinearity / duplicate tests


def _frozen(a: ArrayLike, dtype: type = float) -> NDArray[Any]:
    out: NDArray[Any] = np.array(a, dtype=dtype)
    out.setflags(write=False)
    return out


_EMPTY_F = _frozen(np.empty(0))
_EMPTY_I = _frozen(np.empty(0, dtype=np.intp), dtype=np.intp)


@dataclass(frozen=True, eq=False)
class Margin:
    """A stability margin and where it is smallest.

    Attributes:
        value: the margin, ``min(per_edge)``; ``-inf`` for a degenerate support.
            Units depend on the criterion: m (SSM, NESM, ZMP) or kg·m²/s (DGSM).
        edge: index of the least-stable edge of the CCW polygon (edge ``k`` joins
            ``vertices[k]`` to ``vertices[(k+1) % len(vertices)]``); ``-1`` if degenerate.
        per_edge: the margin of every edge, shape ``(n_edges,)`` (empty if degenerate).
        vertices: indices into the ``feet`` array of the CCW hull vertices, shape ``(n_edges,)``
            (what there is, possibly fewer than 3, when degenerate).

    The arrays are read-only. ``eq=False``: margins compare by identity (they hold arrays).
    """

    value: float
    edge: int
    per_edge: FloatArray
    vertices: IntArray = field(default_factory=lambda: _EMPTY_I)

    @property
    def stable(self) -> bool:
        """``True`` when the margin is strictly positive."""
        return bool(self.value > 0.0)

    @property
    def degenerate(self) -> bool:
        """``True`` when no margin could be computed (``edge == -1``)."""
        return self.edge < 0

    def edge_vertices(self) -> tuple[int, int]:
        """The feet of the least-stable edge.

        Returns:
            Indices ``(a, b)`` into the feet given, ``(-1, -1)`` if degenerate.
        """
        if self.edge < 0:
            return (-1, -1)
        n = len(self.vertices)
        return (int(self.vertices[self.edge]), int(self.vertices[(self.edge + 1) % n]))


def _degenerate(vertices: ArrayLike = _EMPTY_I) -> Margin:
    return Margin(-np.inf, -1, _EMPTY_F, _frozen(vertices, dtype=np.intp))


def _from_per_edge(per_edge: FloatArray, vertices: IntArray) -> Margin:
    if per_edge.size == 0 or not np.all(np.isfinite(per_edge)):
        return _degenerate(vertices)
    k = int(np.argmin(per_edge))
    return Margin(float(per_edge[k]), k, _frozen(per_edge), _frozen(vertices, dtype=np.intp))


# ---------------------------------------------------------------------------------------------
# Input checking (shapes raise, content never does)


def _feet_array(feet: ArrayLike, min_cols: int = 3) -> FloatArray:
    f = np.asarray(feet, dtype=float)
    if f.ndim == 1 and f.size == 0:
        f = f.reshape(0, 3)
    if f.ndim != 2 or f.shape[1] < min_cols:
        raise InputError(f"feet: expected shape (k, {min_cols}), got {f.shape}")
    return f


def _vec(x: ArrayLike, n: int, name: str) -> FloatArray:
    v = np.asarray(x, dtype=float)
    if v.shape != (n,):
        raise InputError(f"{name}: expected shape ({n},), got {v.shape}")
    return v


def _hull_or_given(f: FloatArray, polygon: ArrayLike | None) -> IntArray:
    if polygon is None:
        return support_polygon(f)
    return np.asarray(polygon, dtype=np.intp).reshape(-1)


# ---------------------------------------------------------------------------------------------
# Support polygon


def support_polygon(feet: ArrayLike) -> IntArray:
    """Indices of the convex hull of the feet's XY projections, counter-clockwise from +Z.

    Andrew's monotone chain on at most a few points. The hull starts at the vertex with the
    smallest ``x`` (then smallest ``y``), so the same set of feet gives the same vertex
    *positions* whatever their input order. Points on an edge (collinear) and duplicates are
    dropped (relative tolerance 1e-12 of the point spread).

    Args:
        feet: stance-foot positions in G0, shape ``(k, 3)`` (m); only X and Y are used.
            ``(k, 2)`` is accepted too.

    Returns:
        Indices into ``feet``, shape ``(n,)``. ``n >= 3`` for a proper polygon; a degenerate
        support returns what there is (2 indices for collinear feet, 1 for a single or coincident
        foot, 0 for none or if any coordinate is non-finite).
    """
    f = _feet_array(feet, min_cols=2)
    k = f.shape[0]
    if k == 0 or not np.isfinite(f[:, :2]).all():
        return _EMPTY_I.copy()
    pts: list[tuple[float, float]] = [(x, y) for x, y, *_ in f.tolist()]  # plain floats: a few points
    xs, ys = [x for x, _ in pts], [y for _, y in pts]
    spread = max(max(xs) - min(xs), max(ys) - min(ys))
    if k == 1 or spread == 0.0:
        return np.array([0], dtype=np.intp)
    tol_len = _REL_TOL * spread
    tol_cross = _REL_TOL * spread * spread

    order = sorted(range(k), key=pts.__getitem__)  # by x, then y; ties keep their input order
    uniq: list[int] = []
    for i in order:
        if uniq:
            j = uniq[-1]
            if abs(pts[i][0] - pts[j][0]) <= tol_len and abs(pts[i][1] - pts[j][1]) <= tol_len:
                continue
        uniq.append(int(i))
    if len(uniq) == 1:
        return np.array(uniq, dtype=np.intp)

    def cross(o: int, a: int, b: int) -> float:
        (ox, oy), (ax, ay), (bx, by) = pts[o], pts[a], pts[b]
        return (ax - ox) * (by - oy) - (ay - oy) * (bx - ox)

    lower: list[int] = []
    for i in uniq:
        while len(lower) >= 2 and cross(lower[-2], lower[-1], i) <= tol_cross:
            lower.pop()
        lower.append(i)
    upper: list[int] = []
    for i in reversed(uniq):
        while len(upper) >= 2 and cross(upper[-2], upper[-1], i) <= tol_cross:
            upper.pop()
        upper.append(i)
    return np.array(lower[:-1] + upper[:-1], dtype=np.intp)


def _cross(a: FloatArray, b: FloatArray) -> FloatArray:
    """``a × b`` over the last axis (broadcasting); cheaper than ``np.cross`` on tiny arrays."""
    ax, ay, az = a[..., 0], a[..., 1], a[..., 2]
    bx, by, bz = b[..., 0], b[..., 1], b[..., 2]
    return np.stack([ay * bz - az * by, az * bx - ax * bz, ax * by - ay * bx], axis=-1)


def _edges(f: FloatArray, v: IntArray) -> tuple[FloatArray, FloatArray]:
    """3D edge start points ``P_a`` and unit directions ``ê`` of the CCW polygon ``v``."""
    pa = f[v]
    pb = f[np.roll(v, -1)]
    d = pb - pa
    return pa, d / np.linalg.norm(d, axis=1, keepdims=True)


def _signed_line_distance(point_xy: FloatArray, f: FloatArray, v: IntArray) -> FloatArray:
    """Signed XY distance of ``point_xy`` to each edge line, positive on the interior (left)."""
    a = f[v, :2]
    d = f[np.roll(v, -1), :2] - a
    w = point_xy[None, :] - a
    return (d[:, 0] * w[:, 1] - d[:, 1] * w[:, 0]) / np.hypot(d[:, 0], d[:, 1])


# ---------------------------------------------------------------------------------------------
# Static margins


def polygon_margin(point_xy: ArrayLike, feet: ArrayLike, *, polygon: ArrayLike | None = None) -> Margin:
    """Signed horizontal distance (m) of a ground point to the support polygon's edges.

    Per edge ``l``: the signed distance from ``point_xy`` to the *line* through edge ``l`` in the
    XY plane, positive on the interior side. The margin is the minimum over edges, so it is the
    distance to the boundary when the point is inside and negative when it is outside (there
    its magnitude is the distance to the most-violated edge line, at most the Euclidean
    distance to the polygon). Used for the COM projection (SSM) and for the ZMP.

    Args:
        point_xy: the point's G0 ``(x, y)`` (m); a 3-vector is accepted and its z ignored.
        feet: stance-foot positions in G0, shape ``(k, 3)`` (m).
        polygon: optional precomputed :func:`support_polygon` of ``feet`` (saves the hull).

    Returns:
        :class:`Margin` in metres; ``-inf`` / edge ``-1`` if the polygon is degenerate or the
        point is not finite (e.g. the NaN ZMP of an unloaded robot).

    Raises:
        hexlab.errors.InputError: a point or feet array of the wrong shape.
    """
    f = _feet_array(feet, min_cols=2)
    pt = np.asarray(point_xy, dtype=float).reshape(-1)
    if pt.shape[0] not in (2, 3):
        raise InputError(f"point_xy: expected shape (2,) or (3,), got {np.shape(point_xy)}")
    v = _hull_or_given(f, polygon)
    if v.size < 3 or not np.all(np.isfinite(pt)):
        return _degenerate(v)
    return _from_per_edge(_signed_line_distance(pt[:2], f, v), v)


def ssm(com: ArrayLike, feet: ArrayLike, *, polygon: ArrayLike | None = None) -> Margin:
    """Static stability margin (McGhee & Frank; book §4.1.8), in metres.

    Signed horizontal distance from the vertical projection of the COM to the support-polygon
    edges: ``min_l`` of the distance to edge line ``l``, negative outside. See
    :func:`polygon_margin`.

    Args:
        com: system centre of mass in G0, shape ``(3,)`` (m).
        feet: stance-foot positions in G0, shape ``(k, 3)`` (m).
        polygon: optional precomputed :func:`support_polygon` of ``feet``.

    Returns:
        :class:`Margin` in metres, as :func:`polygon_margin`.

    Raises:
        hexlab.errors.InputError: a COM or feet array of the wrong shape.
    """
    c = _vec(com, 3, "com")
    return polygon_margin(c[:2], feet, polygon=polygon)


def _nesm_edges(c: FloatArray, f: FloatArray, v: IntArray) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    """Per-edge signed ``h_l``, ``r_{Cm/l}``, ``ê_l`` and ``P_a`` (see :func:`nesm`)."""
    pa, e = _edges(f, v)
    w = c[None, :] - pa  # r_{Cm Pa}
    r = w - np.sum(w * e, axis=1, keepdims=True) * e  # r_{Cm/l}, orthogonal to the edge
    r_norm = np.linalg.norm(r, axis=1)
    cos_psi = np.sqrt(np.clip(1.0 - e[:, 2] ** 2, 0.0, 1.0))
    barrier = np.maximum(r_norm * cos_psi - r[:, 2], 0.0)  # peak height over the edge - now
    side = e[:, 0] * w[:, 1] - e[:, 1] * w[:, 0]  # > 0: COM projection on the interior side
    h = np.where(side < 0.0, -barrier, barrier)
    return h, r, e, pa


def nesm(com: ArrayLike, feet: ArrayLike, *, polygon: ArrayLike | None = None) -> Margin:
    """Normalised energy stability margin ``S_NESM = min_l h_l`` (m), book Eq. 4.92.

    For CCW edge ``l`` from ``P_a`` to ``P_b`` (3D foot positions):
    ``ê = (P_b - P_a)/|P_b - P_a|``, ``r = (com - P_a) - ((com - P_a)·ê) ê`` (the COM lever
    orthogonal to the edge), ``cos Ψ_l = sqrt(1 - (ê·ẑ)²)`` (edge inclination), and the height
    barrier ``b_l = |r| cos Ψ_l - ẑ·r`` ≥ 0: how far the COM rises when the robot rotates
    rigidly about the edge until the COM is straight over it (= ``|r|(1 - cos Θ_l) cos Ψ_l``
    of Eq. 4.82). The ESM is ``m_T g`` times this.

    Sign (the book only says "negative outside"): ``h_l = +b_l`` when the COM's vertical
    projection is on the interior side of edge ``l``'s line, ``h_l = -b_l`` when it is outside,
    i.e. minus the height the COM has already dropped since it passed over the edge. ``b_l``
    vanishes exactly when the COM is in the vertical plane through the edge (the projection is
    on the edge line), so ``h_l`` is continuous through 0 and has the same sign as the SSM's
    per-edge distance; on flat ground ``h_l = sign(d)(sqrt(d² + z²) - z)`` for horizontal
    distance ``d`` and height ``z`` above the edge.

    Args:
        com: system centre of mass in G0, shape ``(3,)`` (m).
        feet: stance-foot positions in G0, shape ``(k, 3)`` (m); their heights matter.
        polygon: optional precomputed :func:`support_polygon` of ``feet``.

    Returns:
        :class:`Margin` in metres; ``per_edge`` holds ``h_l``.
    """
    c = _vec(com, 3, "com")
    f = _feet_array(feet)
    v = _hull_or_given(f, polygon)
    if v.size < 3 or not (np.all(np.isfinite(c)) and np.all(np.isfinite(f[v]))):
        return _degenerate(v)
    h, _, _, _ = _nesm_edges(c, f, v)
    return _from_per_edge(h, v)


# ---------------------------------------------------------------------------------------------
# Dynamic margins


def dgsm(
    com: ArrayLike,
    feet: ArrayLike,
    mass: float,
    linear_momentum: ArrayLike,
    angular_momentum_o: ArrayLike,
    *,
    g: float = G,
    polygon: ArrayLike | None = None,
) -> Margin:
    """Dynamic gait stability measure (Koo & Yoon; book §4.1.8.2), in kg·m²/s.

    Per CCW edge ``l`` (start foot ``P_a``, unit direction ``ê_l``):

    * ``H_Pa = H_O - r_Pa × L``: angular momentum about the foot ``P_a`` (Eq. 4.107);
    * ``H_l = H_Pa · ê_l`` (Eq. 4.108). **Sign:** with CCW edges, a positive rotation about ``ê_l``
      tips the robot outward across edge ``l``, so ``H_l > 0`` means momentum *toward* toppling
      over that edge (e.g. the COM moving outward across it); no extra sign is applied;
    * ``H_ref,l = sgn(h_l) · m_T · sqrt(2 g |h_l|) · |r_{Cm/l}|`` with ``h_l`` the signed NESM
      height of :func:`nesm`: the momentum whose kinetic energy just lifts the COM over the edge
      (Eqs. 4.109–4.113). For ``h_l ≥ 0`` this is the book's ``(r_{Cm/l} × m_T v_ref ê_ref)·ê_l``
      ``= m_T v_ref |r_{Cm/l}|``. For ``h_l < 0`` (COM already past the edge) it is negative:
      this is the book's own rule (Eqs. 4.110–4.112) that ``ê_ref`` has a positive Z component,
      which flips ``ê_ref`` once the COM has crossed
      the edge. It makes ``S_l`` continuous through the crossing and negative outside unless
      the robot moves back inward with more than the momentum needed to climb back over the
      edge (the same energy balance mirrored).
    * ``S_l = H_ref,l - H_l`` (Eq. 4.114); ``DGSM = min_l S_l`` (Eq. 4.115).

    Args:
        com: system centre of mass ``r_Cm`` in G0, shape ``(3,)`` (m).
        feet: stance-foot positions in G0, shape ``(k, 3)`` (m).
        mass: total mass ``m_T`` (kg).
        linear_momentum: total linear momentum ``L`` in G0, shape ``(3,)`` (kg·m/s).
        angular_momentum_o: total angular momentum ``H_O`` about the G0 origin, in G0,
            ``r_Cm × L + h_G``, shape ``(3,)`` (kg·m²/s).
        g: gravitational acceleration (m/s²).
        polygon: optional precomputed :func:`support_polygon` of ``feet``.

    Returns:
        :class:`Margin` in kg·m²/s; ``per_edge`` holds ``S_l``. ``-inf`` / ``-1`` if degenerate,
        non-finite, or if ``mass`` or ``g`` is not positive.
    """
    c = _vec(com, 3, "com")
    lin = _vec(linear_momentum, 3, "linear_momentum")
    ang = _vec(angular_momentum_o, 3, "angular_momentum_o")
    f = _feet_array(feet)
    v = _hull_or_given(f, polygon)
    ok = (
        v.size >= 3
        and np.isfinite(mass)
        and mass > 0.0
        and np.isfinite(g)
        and g > 0.0
        and np.all(np.isfinite(c))
        and np.all(np.isfinite(lin))
        and np.all(np.isfinite(ang))
        and np.all(np.isfinite(f[v]))
    )
    if not ok:
        return _degenerate(v)
    h, r, e, pa = _nesm_edges(c, f, v)
    h_pa = ang[None, :] - _cross(pa, lin[None, :])
    h_l = np.sum(h_pa * e, axis=1)
    h_ref = np.sign(h) * mass * np.sqrt(2.0 * g * np.abs(h)) * np.linalg.norm(r, axis=1)
    return _from_per_edge(h_ref - h_l, v)


def zmp(
    com: ArrayLike,
    com_accel: ArrayLike,
    mass: float,
    angular_momentum_rate_com: ArrayLike,
    ground_height: float,
    *,
    g: float = G,
) -> FloatArray:
    """Zero-moment point on the horizontal plane ``z = ground_height`` from centroidal dynamics.

    The total ground wrench is ``F = m (a - g_vec)`` with ``g_vec = (0, 0, -g)``, and its moment
    about the COM is ``ḣ_G`` (gravity has no moment about the COM). The ZMP is the point ``p``
    of the plane where the horizontal components of ``ḣ_G + (r_Cm - p) × F`` vanish:
    ``p_x = x_C - (ḣ_y + (z_C - z_0) F_x)/F_z``, ``p_y = y_C + (ḣ_x - (z_C - z_0) F_y)/F_z``.

    Args:
        com: COM position in G0, shape ``(3,)`` (m).
        com_accel: COM acceleration in G0, shape ``(3,)`` (m/s²).
        mass: total mass (kg).
        angular_momentum_rate_com: ``dh_G/dt``, rate of the centroidal angular momentum about
            the COM, in G0, shape ``(3,)`` (N·m).
        ground_height: G0 height ``z_0`` of the plane (m).
        g: gravitational acceleration (m/s²).

    Returns:
        ``(x, y)`` in G0 (m); ``(nan, nan)`` when the ground does not push up (``F_z ≤ 0``,
        e.g. free fall) or the inputs are not finite. :func:`polygon_margin` maps NaN to -inf.
    """
    c = _vec(com, 3, "com")
    a = _vec(com_accel, 3, "com_accel")
    hd = _vec(angular_momentum_rate_com, 3, "angular_momentum_rate_com")
    force = mass * (a - np.array([0.0, 0.0, -g]))
    # Moment about the origin of the same wrench: M_O = ḣ_G + r_Cm × F.
    return zmp_from_wrench(force, hd + _cross(c, force), ground_height)


def zmp_from_wrench(force_sum: ArrayLike, moment_about_origin: ArrayLike, ground_height: ArrayLike) -> FloatArray:
    """Zero-moment point (centre of pressure) of a ground wrench on the plane ``z = ground_height``.

    With ``F = Σ F_i`` and ``M_O = Σ (r_i × F_i + T_i)`` (all foot forces ``F_i`` at contact points
    ``r_i`` and contact moments ``T_i``, G0, about the G0 origin), the moment about a point ``p``
    is ``M_O - p × F``; its horizontal components vanish at
    ``p_x = (z_0 F_x - M_y)/F_z``, ``p_y = (z_0 F_y + M_x)/F_z``.

    Args:
        force_sum: total ground force on the robot in G0, shape ``(..., 3)`` (N).
        moment_about_origin: total ground moment about the G0 origin, shape ``(..., 3)`` (N·m).
        ground_height: G0 height ``z_0`` of the plane (m), shape ``(...)``.

    Returns:
        ``(..., 2)``: ``(x, y)`` in G0 (m); NaN where ``F_z`` is not positive (robot not pushed up).

    Raises:
        hexlab.errors.InputError: force and moment arrays that are not matching ``(..., 3)``.
    """
    force = np.asarray(force_sum, dtype=float)
    mom = np.asarray(moment_about_origin, dtype=float)
    if force.shape[-1:] != (3,) or mom.shape != force.shape:
        raise InputError(
            f"force_sum and moment_about_origin: expected matching (..., 3), got {force.shape}, {mom.shape}"
        )
    z0 = np.asarray(ground_height, dtype=float)
    fz = force[..., 2]
    pushed = np.isfinite(fz) & (fz > _REL_TOL * np.linalg.norm(force, axis=-1)) & np.isfinite(z0)
    pushed &= np.all(np.isfinite(mom), axis=-1)
    safe = np.where(pushed, fz, 1.0)
    p = np.stack([(z0 * force[..., 0] - mom[..., 1]) / safe, (z0 * force[..., 1] + mom[..., 0]) / safe], axis=-1)
    return np.where(pushed[..., None], p, np.nan)


# ---------------------------------------------------------------------------------------------
# Whole runs at once


def margins_over_time(
    com: ArrayLike,
    feet: ArrayLike,
    contact: ArrayLike,
    mass: float | None = None,
    linear_momentum: ArrayLike | None = None,
    angular_momentum_o: ArrayLike | None = None,
    zmp_xy: ArrayLike | None = None,
    *,
    g: float = G,
) -> dict[str, FloatArray]:
    """SSM, NESM (with its least-stable edge), DGSM and the ZMP margin of a whole run, vectorised.

    The same quantities as :func:`ssm`, :func:`nesm`, :func:`dgsm` and :func:`polygon_margin`,
    evaluated for every step at once. The run is split into stretches of constant contact; in
    each, the stance feet stand still (or slip slowly), so the support polygon's vertex order is
    taken from the stretch's first step, and the margins of all stretches whose polygons have the
    same number of vertices are computed together.

    Args:
        com: system COM per step in G0, shape ``(n, 3)`` (m).
        feet: all six foot positions per step in G0, shape ``(n, 6, 3)`` (m).
        contact: support flags, shape ``(n, 6)``.
        mass: the robot's mass m_T (kg), for DGSM; DGSM is skipped when it or either momentum
            is None.
        linear_momentum: the robot's linear momentum per step in G0, shape ``(n, 3)`` (kg·m/s).
        angular_momentum_o: its angular momentum about the G0 origin, shape ``(n, 3)`` (kg·m²/s).
        zmp_xy: ZMP per step, shape ``(n, 2)`` (m); its margin is skipped when None.
        g: gravity (m/s²).

    Returns:
        ``ssm_m``, ``nesm_m``, ``nesm_edge_a``, ``nesm_edge_b`` (leg numbers 1..6 of the
        least-stable NESM edge, 0 if degenerate) and, when their inputs are given, ``dgsm`` and
        ``zmp_margin_m``. Degenerate supports give ``-inf``.
    """
    c = np.asarray(com, dtype=float)
    f = np.asarray(feet, dtype=float)
    down = np.asarray(contact, dtype=bool)
    n = len(c)
    out = {"ssm_m": np.full(n, -np.inf), "nesm_m": np.full(n, -np.inf)}
    edge_legs = np.zeros((n, 2), dtype=np.int8)
    dynamic = mass is not None and linear_momentum is not None and angular_momentum_o is not None
    if dynamic:
        lin, ang = np.asarray(linear_momentum, dtype=float), np.asarray(angular_momentum_o, dtype=float)
        out["dgsm"] = np.full(n, -np.inf)
    if zmp_xy is not None:
        zp = np.asarray(zmp_xy, dtype=float)
        out["zmp_margin_m"] = np.full(n, -np.inf)
    change = np.flatnonzero(np.any(down[1:] != down[:-1], axis=1)) + 1
    polygons: dict[int, list[tuple[NDArray[np.intp], NDArray[np.intp]]]] = {}  # by vertex count
    for start, stop in zip(np.r_[0, change], np.r_[change, n]):
        legs = np.flatnonzero(down[start])
        v = legs[support_polygon(f[start, legs])]
        if v.size >= 3:
            polygons.setdefault(v.size, []).append((np.arange(start, stop), v))
    for stretches in polygons.values():  # the stretches of one polygon size, all at once
        steps = np.concatenate([k for k, _ in stretches])
        v = np.concatenate([np.broadcast_to(v, (len(k), len(v))) for k, v in stretches])  # (steps, vertices)
        rows, following = steps[:, None], np.roll(v, -1, axis=1)  # each edge's second vertex
        pa, pb = f[rows, v], f[rows, following]
        d = pb - pa
        e = d / np.linalg.norm(d, axis=-1, keepdims=True)
        w = c[steps, None, :] - pa
        out["ssm_m"][steps] = _line_distances(c[steps, :2], pa, d).min(axis=1)
        r = w - np.sum(w * e, axis=-1, keepdims=True) * e
        r_norm = np.linalg.norm(r, axis=-1)
        cos_psi = np.sqrt(np.clip(1.0 - e[..., 2] ** 2, 0.0, 1.0))
        barrier = np.maximum(r_norm * cos_psi - r[..., 2], 0.0)
        side = e[..., 0] * w[..., 1] - e[..., 1] * w[..., 0]
        h = np.where(side < 0.0, -barrier, barrier)
        weakest = np.argmin(h, axis=1)
        every = np.arange(len(h))
        out["nesm_m"][steps] = h[every, weakest]
        edge_legs[steps, 0] = v[every, weakest] + 1
        edge_legs[steps, 1] = following[every, weakest] + 1
        if dynamic:
            h_pa = ang[steps, None, :] - _cross(pa, lin[steps, None, :])
            h_l = np.sum(h_pa * e, axis=-1)
            h_ref = np.sign(h) * mass * np.sqrt(2.0 * g * np.abs(h)) * r_norm
            out["dgsm"][steps] = (h_ref - h_l).min(axis=1)
        if zmp_xy is not None:
            margin = _line_distances(zp[steps], pa, d).min(axis=1)
            out["zmp_margin_m"][steps] = np.where(np.isfinite(margin), margin, -np.inf)
    out["nesm_edge_a"], out["nesm_edge_b"] = edge_legs.T
    return out


def _line_distances(point_xy: FloatArray, pa: FloatArray, d: FloatArray) -> FloatArray:
    """Signed XY distances (m, ..., edges) of points (..., 2) to edge lines from ``pa`` along ``d``."""
    wx = point_xy[:, None, 0] - pa[..., 0]
    wy = point_xy[:, None, 1] - pa[..., 1]
    return (d[..., 0] * wy - d[..., 1] * wx) / np.hypot(d[..., 0], d[..., 1])


__all__ = [
    "G",
    "Margin",
    "dgsm",
    "margins_over_time",
    "nesm",
    "polygon_margin",
    "ssm",
    "support_polygon",
    "zmp",
    "zmp_from_wrench",
]
