"""Terrain models: height fields ``z = h(x, y)`` in the terrain frame G (book §3.2.4).

Frames: G shares its origin with the world frame G0 and is rotated by the Bryant angles
``η_G = (α_G, β_G, θ_G)`` (slope about X, bank about Y, heading about Z, rad), so that
``A^{G0G} = bryant(α_G, β_G, θ_G)`` maps G components to G0 components. Robot forward is +Y,
right is +X, up is +Z. Every terrain is a height field in G plus that orientation: a sloping or
banked plane (book §3.2.4) is :class:`FlatTerrain` with ``η_G ≠ 0``, and a staircase on a slope
is a :class:`Staircase` with ``η_G ≠ 0``.

Units are SI throughout: lengths in m, angles in rad; the friction coefficient μ is
dimensionless. All point queries are vectorised: ``x`` and ``y`` may be any broadcastable
arrays, and results have their broadcast shape.

The planner uses the book's Method II (§3.2.4): :meth:`Terrain.height` for support
heights, :meth:`Terrain.max_height_on_segment` for the swing clearance ``H``.
"""

from __future__ import annotations

import csv
import math
from abc import ABC, abstractmethod
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, ClassVar, Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from hexlab.errors import InputError
from hexlab.frames import bryant

if TYPE_CHECKING:
    import trimesh

FloatArray = NDArray[np.float64]

_SEGMENT_SAMPLE_STEP = 0.005
"""Largest spacing (m) of the samples taken by the generic :meth:`Terrain.max_height_on_segment`."""

_EDGE_SNAP = 1e-9
"""Points closer than this fraction of a tread to a stair edge count as lying on the edge."""

_MAX_MESH_POINTS = 1_000_000
"""Largest number of surface grid points :meth:`Terrain.mesh` builds before refusing."""


@dataclass(frozen=True, kw_only=True)
class Terrain(ABC):
    """A height field ``z = h(x, y)`` in the terrain frame G, rotated into the world by ``η_G``.

    Attributes:
        eta_g: terrain Bryant angles ``(α_G, β_G, θ_G)`` in rad; ``α_G, β_G ∈ (-π/2, π/2)``,
            ``θ_G ∈ [-2π, 2π]``.
        mu: Coulomb friction coefficient (dimensionless), in ``(0, 10]``.
        orientation: ``A^{G0G} = bryant(*eta_g)``, shape ``(3, 3)``, maps G to G0 components.
    """

    eta_g: tuple[float, float, float] = (0.0, 0.0, 0.0)
    mu: float = 0.3
    orientation: FloatArray = field(init=False, repr=False, compare=False)

    _name: ClassVar[str] = "terrain"

    def __post_init__(self) -> None:
        if len(self.eta_g) != 3:
            raise InputError(f"{self._name}.eta_g = {self.eta_g!r} must have 3 angles (alpha, beta, theta) rad")
        alpha, beta, theta = (float(a) for a in self.eta_g)
        half = math.pi / 2
        _check_range(f"{self._name}.eta_g[0] (alpha_G)", alpha, -half, half, "rad", True, True)
        _check_range(f"{self._name}.eta_g[1] (beta_G)", beta, -half, half, "rad", True, True)
        _check_range(f"{self._name}.eta_g[2] (theta_G)", theta, -2 * math.pi, 2 * math.pi, "rad")
        _check_range(f"{self._name}.mu", self.mu, 0.0, 10.0, "", lo_open=True)
        object.__setattr__(self, "eta_g", (alpha, beta, theta))
        object.__setattr__(self, "mu", float(self.mu))
        rot = bryant(alpha, beta, theta)
        rot.setflags(write=False)
        object.__setattr__(self, "orientation", rot)

    # ----------------------------------------------------------------- point queries (in G)
    @abstractmethod
    def height(self, x: ArrayLike, y: ArrayLike) -> FloatArray:
        """Terrain height ``h(x, y)``.

        Args:
            x: x in G (m), broadcastable with ``y``.
            y: y in G (m).

        Returns:
            ``h`` along G's z (m), the broadcast shape of ``x`` and ``y``.
        """

    @abstractmethod
    def gradient(self, x: ArrayLike, y: ArrayLike) -> tuple[FloatArray, FloatArray]:
        """Slopes of the surface.

        Args:
            x: x in G (m), broadcastable with ``y``.
            y: y in G (m).

        Returns:
            ``(∂h/∂x, ∂h/∂y)`` (dimensionless), each the broadcast shape.
        """

    def normal(self, x: ArrayLike, y: ArrayLike) -> FloatArray:
        """Unit upward surface normal, ``(-h_x, -h_y, 1)/‖·‖``.

        Args:
            x: x in G (m), broadcastable with ``y``.
            y: y in G (m).

        Returns:
            The normals in G components, shape ``(..., 3)``.
        """
        hx, hy = self.gradient(x, y)
        n = np.stack([-hx, -hy, np.ones_like(hx)], axis=-1)
        return n / np.linalg.norm(n, axis=-1, keepdims=True)

    def normal_world(self, x: ArrayLike, y: ArrayLike) -> FloatArray:
        """Unit surface normal in world components, ``A^{G0G}·normal``.

        Args:
            x: x in G (m), broadcastable with ``y``.
            y: y in G (m).

        Returns:
            The normals in G0 components, shape ``(..., 3)``.
        """
        return self.to_world(self.normal(x, y))

    def friction(self, x: ArrayLike, y: ArrayLike) -> FloatArray:
        """Coulomb friction coefficient of the ground (uniform ``mu`` here).

        Args:
            x: x in G (m), broadcastable with ``y``.
            y: y in G (m).

        Returns:
            μ, the broadcast shape of ``x`` and ``y``.
        """
        shape = np.broadcast_shapes(np.shape(x), np.shape(y))
        return np.full(shape, self.mu)

    def max_height_on_segment(self, a_xy: ArrayLike, b_xy: ArrayLike) -> float:
        """Highest terrain height on a straight segment.

        This generic version samples the segment at most 5 mm apart (ends and midpoint included) and
        refines the best sample by golden-section search; kinds with an exact answer override it.

        Args:
            a_xy: the segment's start in G (m); only x and y are used, so 3-D foot positions may be
                passed.
            b_xy: its end, likewise.

        Returns:
            The largest ``h`` on the segment (m).
        """
        a, b = _segment_ends(a_xy, b_xy)
        length = float(np.hypot(*(b - a)))
        n_half = max(1, math.ceil(length / (2 * _SEGMENT_SAMPLE_STEP)))
        t = np.linspace(0.0, 1.0, 2 * n_half + 1)
        pts = a + t[:, None] * (b - a)
        h = self.height(pts[:, 0], pts[:, 1])
        k = int(np.argmax(h))
        best = float(h[k])
        lo, hi = t[max(k - 1, 0)], t[min(k + 1, t.size - 1)]
        if hi > lo:
            best = max(best, self._golden_max(a, b, float(lo), float(hi)))
        return best

    def _golden_max(self, a: FloatArray, b: FloatArray, lo: float, hi: float) -> float:
        """Golden-section maximum of ``h`` along ``a + t(b - a)`` for ``t ∈ [lo, hi]``."""
        inv_phi = (math.sqrt(5.0) - 1.0) / 2.0

        def f(t: float) -> float:
            p = a + t * (b - a)
            return float(self.height(p[0], p[1]))

        c, d = hi - inv_phi * (hi - lo), lo + inv_phi * (hi - lo)
        fc, fd = f(c), f(d)
        for _ in range(40):
            if fc > fd:
                hi, d, fd = d, c, fc
                c = hi - inv_phi * (hi - lo)
                fc = f(c)
            else:
                lo, c, fc = c, d, fd
                d = lo + inv_phi * (hi - lo)
                fd = f(d)
        return max(fc, fd)

    # ----------------------------------------------------------------- frames
    def to_world(self, points_g: ArrayLike) -> FloatArray:
        """Rotate G components to G0 components (the origins coincide).

        Args:
            points_g: points or vectors in G, shape ``(..., 3)``.

        Returns:
            ``A^{G0G}·p``, shape ``(..., 3)``.
        """
        return np.asarray(points_g, dtype=float) @ self.orientation.T

    def to_terrain(self, points_g0: ArrayLike) -> FloatArray:
        """Rotate G0 components to G components (inverse of :meth:`to_world`).

        Args:
            points_g0: points or vectors in G0, shape ``(..., 3)``.

        Returns:
            ``A^{G0G}ᵀ·p``, shape ``(..., 3)``.
        """
        return np.asarray(points_g0, dtype=float) @ self.orientation

    # ----------------------------------------------------------------- display
    def mesh(
        self,
        x_range: tuple[float, float],
        y_range: tuple[float, float],
        *,
        resolution: float = 0.02,
        thickness: float = 0.02,
    ) -> trimesh.Trimesh:
        """Display mesh of the surface over a G rectangle, with vertices in world G0 (m).

        Args:
            x_range: ``(min, max)`` of the rectangle's x in G (m), with ``max > min``.
            y_range: ``(min, max)`` of its y in G (m), with ``max > min``.
            resolution: grid spacing in m, in ``(0, 1]`` (the grid is refined so no cell exceeds
                it; at most 10⁶ grid points).
            thickness: m, in ``[0, 1]``. If positive, the surface is closed into a watertight
                solid with vertical side walls and a flat bottom ``thickness`` below the lowest
                surface point (in G). If zero, only the open surface is returned.

        Returns:
            The ``trimesh.Trimesh``.

        Raises:
            hexlab.errors.InputError: a range, resolution or thickness out of bounds, or a grid of
                more than 10⁶ points (the message names the field, the value and the limit).
        """
        (x0, x1), (y0, y1) = _check_rect(self._name, x_range, y_range)
        _check_range(f"{self._name}.mesh.resolution", resolution, 0.0, 1.0, "m", lo_open=True)
        _check_range(f"{self._name}.mesh.thickness", thickness, 0.0, 1.0, "m")
        xs, ys, zs = self._surface_grid((x0, x1), (y0, y1), resolution)
        return self._grid_mesh(xs, ys, zs, thickness)

    def _surface_grid(
        self, x_range: tuple[float, float], y_range: tuple[float, float], resolution: float
    ) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Grid ``xs``, ``ys`` and heights ``zs[i, j] = h(xs[j], ys[i])`` covering a G rectangle."""
        (x0, x1), (y0, y1) = x_range, y_range
        nx = math.ceil((x1 - x0) / resolution - 1e-9) + 1
        ny = math.ceil((y1 - y0) / resolution - 1e-9) + 1
        if nx * ny > _MAX_MESH_POINTS:
            raise InputError(
                f"{self._name}.mesh.resolution = {resolution} m gives {nx}x{ny} grid points, "
                f"out of range [1, {_MAX_MESH_POINTS}]; use a coarser resolution"
            )
        xs, ys = np.linspace(x0, x1, nx), np.linspace(y0, y1, ny)
        return xs, ys, self.height(xs[None, :], ys[:, None])

    def _grid_mesh(self, xs: FloatArray, ys: FloatArray, zs: FloatArray, thickness: float) -> trimesh.Trimesh:
        """Mesh of the G grid ``zs[i, j] = h(xs[j], ys[i])``, rotated into G0.

        ``ys`` may repeat a value in two consecutive rows (with different heights) to make an
        exact vertical riser.
        """
        verts, faces = _grid_solid(xs, ys, zs, thickness)
        import trimesh  # imported on first use: it costs 1.6 s, and only display needs it

        return trimesh.Trimesh(self.to_world(verts), faces, process=False)


@dataclass(frozen=True, kw_only=True)
class FlatTerrain(Terrain):
    """The plane ``h = 0`` in G: level ground, or the book's sloping / banked plane via ``η_G``."""

    _name: ClassVar[str] = "flat"

    def height(self, x: ArrayLike, y: ArrayLike) -> FloatArray:
        """Zero height (m) of the broadcast shape of the G coordinates ``x, y``."""
        return np.zeros(np.broadcast_shapes(np.shape(x), np.shape(y)))

    def gradient(self, x: ArrayLike, y: ArrayLike) -> tuple[FloatArray, FloatArray]:
        """Zero slopes ``(0, 0)``."""
        z = self.height(x, y)
        return z, z.copy()

    def max_height_on_segment(self, a_xy: ArrayLike, b_xy: ArrayLike) -> float:
        """Zero: the plane has no height in G."""
        _segment_ends(a_xy, b_xy)
        return 0.0


@dataclass(frozen=True)
class Staircase(Terrain):
    """Straight stairs along +Y of G, with edges parallel to X (book §3.2.4).

    ``h = 0`` for ``y < start``. The k-th riser (``k = 0, 1, …``) stands at
    ``y_k = start + k·tread``; after it the tread is ``(k + 1)·rise`` higher (``direction="up"``)
    or lower (``"down"``) than the ground before ``start``. After ``n_steps`` risers the last
    level continues as a landing; ``n_steps=None`` means endless stairs. So the first step
    begins at ``start`` itself (``h_s·floor((y − y0)/b_s)`` for rise ``h_s`` and tread ``b_s``,
    with ``y0 = start − tread``).

    On an edge (``y`` exactly at a riser, within 1e-9 tread) the height is that of the
    **upper** of the two adjacent levels: the top of the riser. Up-stairs thus follow
    ``rise·(floor(u) + 1)`` and down-stairs ``−rise·ceil(u)`` with ``u = (y − start)/tread``.

    Attributes:
        rise: step height in m, ``(0, 1]``. Book example (Ch. 5): 0.05 m.
        tread: step depth along Y in m, ``(0, 5]``. Book example: 0.25 m.
        start: Y of the first riser in G, m, ``[-1e4, 1e4]``.
        direction: ``"up"`` or ``"down"``.
        n_steps: number of risers, ``[1, 10000]``, or ``None`` for no end.
    """

    rise: float
    tread: float
    start: float = 0.0
    direction: Literal["up", "down"] = "up"
    n_steps: int | None = None

    _name: ClassVar[str] = "staircase"

    def __post_init__(self) -> None:
        super().__post_init__()
        _check_range("staircase.rise", self.rise, 0.0, 1.0, "m", lo_open=True)
        _check_range("staircase.tread", self.tread, 0.0, 5.0, "m", lo_open=True)
        _check_range("staircase.start", self.start, -1e4, 1e4, "m")
        if self.direction not in ("up", "down"):
            raise InputError(f"staircase.direction = {self.direction!r} is not one of 'up', 'down'")
        if self.n_steps is not None:
            if isinstance(self.n_steps, bool) or not isinstance(self.n_steps, (int, np.integer)):
                raise InputError(f"staircase.n_steps = {self.n_steps!r} must be an integer in [1, 10000] or None")
            _check_range("staircase.n_steps", self.n_steps, 1, 10000, "")
            object.__setattr__(self, "n_steps", int(self.n_steps))
        for name in ("rise", "tread", "start"):
            object.__setattr__(self, name, float(getattr(self, name)))

    def height(self, x: ArrayLike, y: ArrayLike) -> FloatArray:
        """Step height (m) at G points; independent of ``x``. Edges take the upper level."""
        shape = np.broadcast_shapes(np.shape(x), np.shape(y))
        u = (np.asarray(y, dtype=float) - self.start) / self.tread
        nearest = np.round(u)
        u = np.where(np.abs(u - nearest) < _EDGE_SNAP, nearest, u)
        if self.direction == "up":
            k = np.maximum(np.floor(u) + 1.0, 0.0)
            sign = 1.0
        else:
            k = np.maximum(np.ceil(u), 0.0)
            sign = -1.0
        if self.n_steps is not None:
            k = np.minimum(k, self.n_steps)
        return np.broadcast_to(sign * self.rise * k + 0.0, shape).copy()  # + 0.0: no -0.0

    def gradient(self, x: ArrayLike, y: ArrayLike) -> tuple[FloatArray, FloatArray]:
        """Zero slopes: treads are level (the risers are vertical, where ∇h is undefined)."""
        z = np.zeros(np.broadcast_shapes(np.shape(x), np.shape(y)))
        return z, z.copy()

    def max_height_on_segment(self, a_xy: ArrayLike, b_xy: ArrayLike) -> float:
        """Exact highest height (m) on the G segment: both ends and every edge crossed."""
        a, b = _segment_ends(a_xy, b_xy)
        ys = np.concatenate([[a[1], b[1]], self._edges_within(min(a[1], b[1]), max(a[1], b[1]))])
        return float(np.max(self.height(0.0, ys)))

    def _surface_grid(
        self, x_range: tuple[float, float], y_range: tuple[float, float], resolution: float
    ) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Treads exactly flat and risers exactly vertical: each edge is a pair of grid rows at the
        same ``y``, so the grid needs only the rectangle corners and the edges inside it
        (``resolution`` is not needed)."""
        (x0, x1), (y0, y1) = x_range, y_range
        inner = self._edges_within(y0, y1)
        inner = inner[(inner > y0) & (inner < y1)]
        bounds = np.concatenate([[y0], inner, [y1]])
        levels = self.height(0.0, 0.5 * (bounds[:-1] + bounds[1:]))
        ys = np.repeat(bounds, 2)[1:-1]  # each interval contributes its two end rows
        zs = np.repeat(levels, 2)[:, None] * np.ones(2)
        return np.array([x0, x1]), ys, zs

    def _edges_within(self, lo: float, hi: float) -> FloatArray:
        """Riser positions ``y_k`` (m, G) with ``lo ≤ y_k ≤ hi``, ascending."""
        k_lo = max(math.ceil((lo - self.start) / self.tread - _EDGE_SNAP), 0)
        k_hi = math.floor((hi - self.start) / self.tread + _EDGE_SNAP)
        if self.n_steps is not None:
            k_hi = min(k_hi, self.n_steps - 1)
        return self.start + self.tread * np.arange(k_lo, k_hi + 1, dtype=float)


@dataclass(frozen=True)
class RoughTerrain(Terrain):
    """Smooth procedural ground: a normalised sum of ``n_waves`` plane sinusoids.

    ``h(x, y) = amplitude · Σ_k a_k·sin(k_k·(x, y) + φ_k) / Σ_k a_k`` with, from
    ``numpy.random.default_rng(seed)``: directions uniform in ``[0, 2π)``, wavelengths uniform in
    ``[0.6, 1.6]·wavelength``, phases uniform in ``[0, 2π)``, weights ``a_k`` uniform in
    ``[0.5, 1]``. Hence ``|h| ≤ amplitude`` everywhere (equality would need all phases to align),
    and over a large area the peaks approach ``amplitude``. The gradient is analytic. The same
    parameters always give the same field.

    Attributes:
        amplitude: peak height bound in m, ``[0, 2]``.
        wavelength: central wavelength in m, ``(0, 100]``.
        seed: random seed, integer ``[0, 2**63)``.
        n_waves: number of sinusoids, ``[1, 64]``.
    """

    amplitude: float
    wavelength: float
    seed: int = 0
    n_waves: int = 8
    _wavevectors: FloatArray = field(init=False, repr=False, compare=False)
    _phases: FloatArray = field(init=False, repr=False, compare=False)
    _weights: FloatArray = field(init=False, repr=False, compare=False)

    _name: ClassVar[str] = "rough"

    def __post_init__(self) -> None:
        super().__post_init__()
        _check_range("rough.amplitude", self.amplitude, 0.0, 2.0, "m")
        _check_range("rough.wavelength", self.wavelength, 0.0, 100.0, "m", lo_open=True)
        for name, hi in (("seed", 2**63 - 1), ("n_waves", 64)):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
                raise InputError(f"rough.{name} = {value!r} must be an integer in [0, {hi}]")
        _check_range("rough.seed", self.seed, 0, 2**63 - 1, "")
        _check_range("rough.n_waves", self.n_waves, 1, 64, "")
        object.__setattr__(self, "amplitude", float(self.amplitude))
        object.__setattr__(self, "wavelength", float(self.wavelength))
        rng = np.random.default_rng(int(self.seed))
        n = int(self.n_waves)
        direction = rng.uniform(0.0, 2.0 * math.pi, n)
        lam = self.wavelength * rng.uniform(0.6, 1.6, n)
        phases = rng.uniform(0.0, 2.0 * math.pi, n)
        weights = rng.uniform(0.5, 1.0, n)
        k = (2.0 * math.pi / lam)[:, None] * np.stack([np.cos(direction), np.sin(direction)], -1)
        weights = self.amplitude * weights / weights.sum()
        for name, arr in (("_wavevectors", k), ("_phases", phases), ("_weights", weights)):
            arr.setflags(write=False)
            object.__setattr__(self, name, arr)

    def _arg(self, x: ArrayLike, y: ArrayLike) -> FloatArray:
        x = np.asarray(x, dtype=float)[..., None]
        y = np.asarray(y, dtype=float)[..., None]
        return x * self._wavevectors[:, 0] + y * self._wavevectors[:, 1] + self._phases

    def height(self, x: ArrayLike, y: ArrayLike) -> FloatArray:
        """Height (m) at G points ``(x, y)`` (m)."""
        return np.sin(self._arg(x, y)) @ self._weights

    def gradient(self, x: ArrayLike, y: ArrayLike) -> tuple[FloatArray, FloatArray]:
        """Analytic slopes ``(∂h/∂x, ∂h/∂y)`` at G points ``(x, y)`` (m)."""
        c = np.cos(self._arg(x, y)) * self._weights
        return c @ self._wavevectors[:, 0], c @ self._wavevectors[:, 1]


@dataclass(frozen=True, eq=False)
class HeightMapTerrain(Terrain):
    """A gridded height map in G with bilinear interpolation (the book's Method II, §3.2.4).

    ``z[i, j]`` is the height (m) at ``(x[j], y[i])``. Inside each cell the height is bilinear;
    outside the grid the query point is clamped onto it (edge values continue). The gradient
    is that of the bilinear patch: on a grid line it is taken from the cell above / to the
    right (the last cell at the far edge), and its component across a clamped direction is 0.

    Attributes (any array-like input is copied to a read-only float array):
        x: grid X coordinates in m, 1-D, at least 2, finite, strictly ascending.
        y: grid Y coordinates in m, 1-D, at least 2, finite, strictly ascending.
        z: heights in m, finite, shape ``(len(y), len(x))``.

    CSV format (:meth:`from_csv`, :meth:`to_csv`): comma separated, a grid table. The first row
    holds any label (or nothing) in its first cell, then the x values; every other row holds
    one y value, then the heights at that y for each x. Blank lines and lines starting with
    ``#`` are ignored. Example for x = (0, 1, 2), y = (0, 0.5)::

        y\\x,0,1,2
        0,0.00,0.01,0.02
        0.5,0.00,0.02,0.03
    """

    x: FloatArray
    y: FloatArray
    z: FloatArray

    _name: ClassVar[str] = "height_map"

    # Identity semantics: arrays have no single truth value, so no field-wise equality.
    __eq__ = object.__eq__
    __hash__ = object.__hash__

    def __post_init__(self) -> None:
        super().__post_init__()
        x = _check_axis("height_map.x", self.x)
        y = _check_axis("height_map.y", self.y)
        z = np.array(self.z, dtype=float)
        if z.shape != (y.size, x.size):
            raise InputError(f"height_map.z shape = {z.shape} does not match (len(y), len(x)) = ({y.size}, {x.size})")
        bad = np.argwhere(~np.isfinite(z))
        if bad.size:
            i, j = bad[0]
            raise InputError(f"height_map.z[{i}, {j}] = {z[i, j]} m is out of range (-inf, inf) m (finite)")
        for name, arr in (("x", x), ("y", y), ("z", z)):
            arr.setflags(write=False)
            object.__setattr__(self, name, arr)

    @classmethod
    def from_csv(
        cls,
        path: str | Path,
        *,
        eta_g: tuple[float, float, float] = (0.0, 0.0, 0.0),
        mu: float = 0.3,
    ) -> HeightMapTerrain:
        """Read a height map in the grid-table CSV format of the class docstring.

        Args:
            path: the CSV file: a header ``y\\x, x1, x2, …``, then one row ``y, z1, z2, …`` per y (m).
            eta_g: the terrain frame's Bryant angles η_G (rad).
            mu: the ground's friction coefficient.

        Returns:
            The terrain.

        Raises:
            hexlab.errors.InputError: fewer than 3 data rows, a row of the wrong length, a cell that
                is not a finite number, or axes that are not strictly ascending (names the line).
        """
        rows: list[tuple[int, list[str]]] = []  # (file line number, cells)
        with open(path, newline="", encoding="utf-8") as fh:
            reader = csv.reader(fh)
            for row in reader:
                if not "".join(row).strip() or row[0].lstrip().startswith("#"):
                    continue
                rows.append((reader.line_num, row))
        if len(rows) < 3:
            raise InputError(
                f"height_map.csv {path}: {len(rows)} data rows is out of range [3, inf) "
                "(a header of x values and at least 2 rows of y, z values)"
            )
        x = _parse_floats(path, rows[0][0], rows[0][1][1:])
        y = []
        z = []
        for line, row in rows[1:]:
            if len(row) != x.size + 1:
                raise InputError(
                    f"height_map.csv {path}: line {line} has {len(row)} cells, expected "
                    f"{x.size + 1} (one y value, then one height per x)"
                )
            values = _parse_floats(path, line, row)
            y.append(values[0])
            z.append(values[1:])
        return cls(x, np.array(y), np.array(z), eta_g=eta_g, mu=mu)

    def to_csv(self, path: str | Path) -> None:
        """Write the grid in the CSV format read by :meth:`from_csv` (full float precision).

        Args:
            path: the file to write.
        """
        with open(path, "w", newline="", encoding="utf-8") as fh:
            writer = csv.writer(fh)
            writer.writerow(["y\\x", *(repr(float(v)) for v in self.x)])
            for yi, zi in zip(self.y, self.z):
                writer.writerow([repr(float(yi)), *(repr(float(v)) for v in zi)])

    def _cell(
        self, axis: FloatArray, q: ArrayLike
    ) -> tuple[NDArray[np.intp], FloatArray, FloatArray, NDArray[np.bool_]]:
        """Cell index, local coordinate in [0, 1], cell size and "inside" mask along one axis."""
        q = np.asarray(q, dtype=float)
        qc = np.clip(q, axis[0], axis[-1])
        i = np.clip(np.searchsorted(axis, qc, side="right") - 1, 0, axis.size - 2)
        size = axis[i + 1] - axis[i]
        return i, (qc - axis[i]) / size, size, (q >= axis[0]) & (q <= axis[-1])

    def _corners(self, x: ArrayLike, y: ArrayLike) -> tuple[NDArray[Any], ...]:
        """Corners ``z00, z10, z01, z11`` (first digit: +x), then ``tx, ty, dx, dy, in_x, in_y``."""
        x, y = np.broadcast_arrays(np.asarray(x, dtype=float), np.asarray(y, dtype=float))
        i, tx, dx, in_x = self._cell(self.x, x)
        j, ty, dy, in_y = self._cell(self.y, y)
        z = self.z
        return z[j, i], z[j, i + 1], z[j + 1, i], z[j + 1, i + 1], tx, ty, dx, dy, in_x, in_y

    def height(self, x: ArrayLike, y: ArrayLike) -> FloatArray:
        """Bilinear height (m) at G points ``(x, y)`` (m), clamped outside the grid."""
        z00, z10, z01, z11, tx, ty, *_ = self._corners(x, y)
        return (1 - ty) * ((1 - tx) * z00 + tx * z10) + ty * ((1 - tx) * z01 + tx * z11)

    def gradient(self, x: ArrayLike, y: ArrayLike) -> tuple[FloatArray, FloatArray]:
        """Slopes of the bilinear patch at G points; 0 across a clamped direction."""
        z00, z10, z01, z11, tx, ty, dx, dy, in_x, in_y = self._corners(x, y)
        hx = ((1 - ty) * (z10 - z00) + ty * (z11 - z01)) / dx
        hy = ((1 - tx) * (z01 - z00) + tx * (z11 - z10)) / dy
        return np.where(in_x, hx, 0.0), np.where(in_y, hy, 0.0)

    def max_height_on_segment(self, a_xy: ArrayLike, b_xy: ArrayLike) -> float:
        """Exact highest height (m) on the G segment.

        The segment is cut at every grid line it crosses; on each piece the (clamped) bilinear
        height is a quadratic in the segment parameter, whose maximum is found in closed form.
        """
        a, b = _segment_ends(a_xy, b_xy)
        d = b - a
        cuts = [np.array([0.0, 1.0])]
        for axis, c in ((self.x, 0), (self.y, 1)):
            if d[c] != 0.0:
                t = (axis - a[c]) / d[c]
                cuts.append(t[(t > 0.0) & (t < 1.0)])
        t = np.unique(np.concatenate(cuts))
        t0, t1 = t[:-1], t[1:]
        ts = np.stack([t0, 0.5 * (t0 + t1), t1], axis=-1)
        pts = a + ts[..., None] * d
        h0, hm, h1 = np.moveaxis(self.height(pts[..., 0], pts[..., 1]), -1, 0)
        best = float(max(h0.max(), h1.max()))
        curv = 2 * h0 - 4 * hm + 2 * h1  # q(s) = h0 + lin·s + curv·s², s ∈ [0, 1]
        lin = -3 * h0 + 4 * hm - h1
        with np.errstate(divide="ignore", invalid="ignore"):
            s = -lin / (2 * curv)
        peak = (curv < 0) & (s > 0) & (s < 1)
        if np.any(peak):
            tp = t0[peak] + s[peak] * (t1[peak] - t0[peak])
            pp = a + tp[:, None] * d
            best = max(best, float(self.height(pp[:, 0], pp[:, 1]).max()))
        return best


# --------------------------------------------------------------------- helpers
def _fmt_range(lo: float, hi: float, lo_open: bool, hi_open: bool) -> str:
    return f"{'(' if lo_open else '['}{lo:g}, {hi:g}{')' if hi_open else ']'}"


def _check_range(
    name: str,
    value: object,
    lo: float,
    hi: float,
    unit: str,
    lo_open: bool = False,
    hi_open: bool = False,
) -> None:
    """Raise ``InputError("<name> = <value> <unit> is out of range <range> <unit>")`` if needed.

    NaN, infinities and non-numbers are always out of range.
    """
    try:
        v = float(value)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        v = math.nan
    ok = math.isfinite(v) and (v > lo if lo_open else v >= lo) and (v < hi if hi_open else v <= hi)
    if not ok:
        u = f" {unit}" if unit else ""
        raise InputError(f"{name} = {value!r}{u} is out of range {_fmt_range(lo, hi, lo_open, hi_open)}{u}")


def _check_axis(name: str, values: ArrayLike) -> FloatArray:
    """A finite, strictly ascending 1-D grid axis with at least 2 nodes (m)."""
    arr = np.array(values, dtype=float)
    if arr.ndim != 1:
        raise InputError(f"{name} has shape {arr.shape}; it must be 1-D")
    _check_range(f"len({name})", arr.size, 2, math.inf, "", hi_open=True)
    for i, v in enumerate(arr):
        lo = arr[i - 1] if i else -math.inf
        if not math.isfinite(v) or v <= lo:
            raise InputError(f"{name}[{i}] = {v} m is out of range ({lo:g}, inf) m (finite and strictly ascending)")
    return arr


def _check_rect(
    name: str, x_range: tuple[float, float], y_range: tuple[float, float]
) -> tuple[tuple[float, float], tuple[float, float]]:
    out = []
    for axis, rng in (("x_range", x_range), ("y_range", y_range)):
        lo, hi = (float(v) for v in rng)
        _check_range(f"{name}.mesh.{axis}[0]", lo, -1e4, 1e4, "m")
        _check_range(f"{name}.mesh.{axis}[1]", hi, lo, 1e4, "m", lo_open=True)
        out.append((lo, hi))
    return out[0], out[1]


def _segment_ends(a_xy: ArrayLike, b_xy: ArrayLike) -> tuple[FloatArray, FloatArray]:
    """The (x, y) of both segment ends as float arrays, checked finite."""
    ends = []
    for name, p in (("a_xy", a_xy), ("b_xy", b_xy)):
        arr = np.asarray(p, dtype=float).ravel()
        if arr.size < 2 or not (math.isfinite(arr[0]) and math.isfinite(arr[1])):
            raise InputError(f"segment end {name} = {p!r} must hold finite (x, y[, z]) in m")
        ends.append(arr[:2])
    return ends[0], ends[1]


def _parse_floats(path: str | Path, line: int, cells: list[str]) -> FloatArray:
    try:
        return np.array([float(c) for c in cells])
    except ValueError as exc:
        raise InputError(f"height_map.csv {path}: line {line} holds a non-number ({exc})") from None


def _grid_solid(
    xs: FloatArray, ys: FloatArray, zs: FloatArray, thickness: float
) -> tuple[FloatArray, NDArray[np.int64]]:
    """Vertices (G, m) and outward-wound faces of a grid surface, closed if ``thickness > 0``.

    The surface vertex ``(i, j)`` is ``(xs[j], ys[i], zs[i, j])``. When closed, vertical walls
    drop from the boundary to a flat bottom at ``min(zs) - thickness``; each wall panel between
    two boundary positions is fanned from its centre so that the vertices of the neighbouring
    riser (two surface vertices at the same (x, y)) are shared and the solid is watertight.
    """
    ny, nx = zs.shape
    gx, gy = np.meshgrid(xs, ys)
    verts = [np.stack([gx.ravel(), gy.ravel(), zs.ravel()], axis=-1)]
    idx = np.arange(ny * nx).reshape(ny, nx)
    v00, v01, v10, v11 = idx[:-1, :-1], idx[:-1, 1:], idx[1:, :-1], idx[1:, 1:]
    faces = [
        np.stack([v00, v01, v11], -1).reshape(-1, 3),
        np.stack([v00, v11, v10], -1).reshape(-1, 3),
    ]
    if thickness <= 0.0:
        return verts[0], np.concatenate(faces)
    top = verts[0]
    z_bottom = float(zs.min()) - thickness
    # Boundary ring, counter-clockwise seen from +z.
    ring = np.concatenate([idx[0, :], idx[1:, -1], idx[-1, -2::-1], idx[-2:0:-1, 0]])
    # Group consecutive ring vertices sharing (x, y) (the two ends of a riser).
    xy = top[ring, :2]
    new_group = np.ones(ring.size, bool)
    new_group[1:] = np.any(xy[1:] != xy[:-1], axis=1)
    if not np.any(xy[0] != xy[-1]):  # a riser across the ring's start
        new_group[0] = False
        shift = int(np.argmax(new_group))
        ring, new_group = np.roll(ring, -shift), np.roll(new_group, -shift)
    starts = np.flatnonzero(new_group)
    groups = np.split(ring, starts[1:])
    n_top = top.shape[0]
    g_xy = top[[g[0] for g in groups], :2]
    bottom = np.column_stack([g_xy, np.full(len(groups), z_bottom)])
    centres: list[FloatArray] = []
    wall: list[list[int]] = []
    n_groups = len(groups)
    for g in range(n_groups):
        h = (g + 1) % n_groups
        left, right = groups[g], groups[h]
        # Side at g rises to the last ring vertex of g, side at h to the first of h; any
        # other riser vertex on those vertical lines below that top is part of the side.
        zl = top[left, 2]
        zr = top[right, 2]
        side_l = left[zl <= zl[-1]][np.argsort(zl[zl <= zl[-1]])]
        side_r = right[zr <= zr[0]][np.argsort(-zr[zr <= zr[0]])]
        poly = [n_top + g, *side_l.tolist(), *side_r.tolist(), n_top + h]
        c = n_top + n_groups + len(centres)
        centres.append(np.mean(np.vstack([top[side_l], top[side_r], bottom[[g, h]]]), axis=0))
        # The polygon runs clockwise seen from outside, so reverse each fan triangle.
        wall.extend([c, poly[(k + 1) % len(poly)], poly[k]] for k in range(len(poly)))
    verts += [bottom, np.array(centres)]
    c_bottom = n_top + n_groups + len(centres)
    verts.append(np.array([[*g_xy.mean(axis=0), z_bottom]]))
    bottom_ids = n_top + np.arange(n_groups)
    faces += [
        np.array(wall),
        np.column_stack([np.full(n_groups, c_bottom), np.roll(bottom_ids, -1), bottom_ids]),
    ]
    return np.concatenate(verts), np.concatenate(faces).astype(np.int64)
