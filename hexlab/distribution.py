"""Foot-force distribution: the QP that minimises the joint torques (book §4.1.6, App. A.11).

Variables: the force components of the stance feet (G0). Objective ``½ τᵀWτ`` with W = I and
τ = V + U·F (book Eqs. 4.70–4.71), plus a tiny ridge on F so P is positive definite. Equalities:
the six floating-base rows of the whole-body Newton–Euler equation (not the book's inconsistent
nine of Eqs. A.232–A.243). Inequalities: contact is unilateral, ``F·n ≥ 0`` on each stance foot's
terrain normal (Eq. 4.61, always hard); friction in the chosen model — the book's inscribed
four-sided pyramid (Eqs. 4.54–4.58), an eight-sided one, or the exact Coulomb cone (Eq. 4.52) as
a second-order cone; the torque limits ±τ_max of the stance legs (Eq. 4.69). Swing feet carry
exactly zero force.

A step is solved in up to three stages, never dropped:

1. the problem as stated (feasible step);
2. if that has no solution: friction, slip and torque rows soft (quadratic slack), balance and
   ``F·n ≥ 0`` hard — the step is infeasible and the violated rows are named with their size;
3. if no non-negative normal forces can balance the step at all (the COM or the ZMP outside the
   support polygon, too few feet), the step is **tipping**: the balance rows become soft too
   (weighted), and the forces are the physically possible ones closest to balance; the missing
   force and moment are reported.

:func:`required_mu` gives the least friction coefficient μ* for which a step's problem (same
feet, same torque limits) is feasible.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from functools import lru_cache, partial
from typing import Literal, NamedTuple, overload

import daqp
import numpy as np
from numpy.typing import NDArray
from qpsolvers import Problem, solve_problem, sparse_solvers
from scipy import sparse

from hexlab import daqp_direct
from hexlab.contact import friction_face_directions, friction_sides
from hexlab.dynamics import AffineRun, AffineTorques
from hexlab.robot import JOINT_NAMES

FloatArray = NDArray[np.float64]
RIDGE = 1e-8
"""Ridge on F (N·m)²/N² that keeps P positive definite when U is rank-deficient."""
SLACK_WEIGHT = 1e6
"""Weight of the squared slack of a softened friction, slip or torque row (per N² or (N·m)²)."""
FORCE_BALANCE_WEIGHT = 1e8
"""Weight of the squared residual of the softened force rows of a tipping step (per N²): above
:data:`SLACK_WEIGHT`, so the feet still carry the weight and the inertia forces."""
MOMENT_BALANCE_WEIGHT = 1e4
"""Weight of the squared residual of the softened moment rows of a tipping step (per (N·m)²):
below :data:`SLACK_WEIGHT`, so the forces stay (nearly) within friction and torque limits and
the missing moment, the one a support whose ZMP lies outside cannot give, is what is reported."""
MU_TOLERANCE = 1e-9
"""Absolute tolerance of the least friction coefficient μ* of :func:`required_mu`."""
LP_PROX = 1e-3
"""Proximal weight daqp uses on the μ* programs, which are linear (no quadratic term): daqp solves
an LP by proximal-point iterations, each a strictly convex QP, and ends on an exact vertex of the
optimal face. (A tiny ridge ``εI`` in its place biased μ* by up to 1e-6 and let one unit in the last
place of the inputs move it by as much: daqp's dual of a QP with Hessian ``εI`` is scaled by 1/ε.)"""
LP_PROX_TOLERANCE = 1e-12
"""daqp's ``eta_prox`` on the μ* programs: its proximal iterations stop once an iteration improves
the objective by less. At daqp's default (1e-6) they stopped, on some steps of rough ground, with
t = −5e-11 where the program's optimum is −6.9e-7 (HiGHS and Clarabel agree), which ended the
iteration with μ* 7e-7 above the least."""
LP_RIDGE = 1e-10
"""Ridge of the μ* programs for the other qpsolvers solvers, some of which need P positive definite."""
MU_ITERATIONS = 60
"""Most iterations of :func:`required_mu` (it converges superlinearly, in a few)."""
MU_CAP = 1e3
"""Largest μ* searched for; a step needing more is reported as needing more than this."""
DAQP_INFEASIBLE = -1
"""daqp's exit flag for a problem proven infeasible (other negative flags are failures)."""
TOLERANCE = 1e-6
"""Size (N or N·m) below which a softened row counts as met."""
DUAL_TOLERANCE = 1e-7
"""Multiplier ((N·m)² per N or per N·m of the row) above which a constraint counts as binding."""
RANK_TOLERANCE = 1e-9
"""Relative size of the smallest pivot of a step's equality rows below which they count as
dependent (:func:`_reduction`): the step keeps its full problem."""

Model = Literal["pyramid4", "pyramid8", "cone"]


@dataclass(frozen=True)
class FootConstraints:
    """Per-step contact data of the six feet, G0 components.

    ``basis`` (6, 3, 3): columns e1, e2, n of each foot's terrain frame (unit normal n); ``mu``
    the static friction coefficient; ``model`` the friction model; ``slip_rows`` (6, 2, 3)
    equalities ``S·F = 0`` of feet sliding faster than v_s (NaN rows for the others), which
    replace those feet's static friction.
    """

    basis: FloatArray
    mu: float
    model: Model = "pyramid4"
    slip_rows: FloatArray | None = None

    def sliding(self, legs: NDArray[np.intp]) -> NDArray[np.bool_]:
        """Which of ``legs`` slide (carry slip equalities instead of static friction).

        Args:
            legs: 0-based leg indices, shape ``(k,)``.

        Returns:
            Shape ``(k,)``, True where the leg's slip rows are given (finite).
        """
        if self.slip_rows is None:
            return np.zeros(len(legs), dtype=bool)
        return np.asarray(np.isfinite(self.slip_rows[legs]).all(axis=(1, 2)))


@dataclass(frozen=True)
class FootRun(Sequence[FootConstraints]):
    """The :class:`FootConstraints` of every step of a run with one μ and friction model, held
    as arrays with a leading time axis: ``basis`` (n, 6, 3, 3) and ``slip_rows`` (n, 6, 2, 3) or
    None. As a sequence, item k is step k's :class:`FootConstraints` (views)."""

    basis: FloatArray
    mu: float
    model: Model = "pyramid4"
    slip_rows: FloatArray | None = None

    @classmethod
    def of(cls, feet: Sequence[FootConstraints]) -> FootRun | None:
        """The run of ``feet`` (itself if it is one), or None if their μ or model differ.

        Args:
            feet: the steps' contact data, in order.

        Returns:
            A :class:`FootRun` holding them, or None.
        """
        if isinstance(feet, FootRun):
            return feet
        if len({(f.mu, f.model) for f in feet}) != 1:
            return None
        slips = [f.slip_rows for f in feet]
        if any(s is None for s in slips) and not all(s is None for s in slips):
            return None
        slip = None if slips[0] is None else np.array(slips)
        return cls(np.array([f.basis for f in feet]), feet[0].mu, feet[0].model, slip)

    def __len__(self) -> int:
        return len(self.basis)

    @overload
    def __getitem__(self, k: int) -> FootConstraints: ...

    @overload
    def __getitem__(self, k: slice | list[int]) -> FootRun: ...

    def __getitem__(self, k: int | slice | list[int]) -> FootConstraints | FootRun:
        slip = None if self.slip_rows is None else self.slip_rows[k]
        if isinstance(k, int):
            return FootConstraints(self.basis[k], self.mu, self.model, slip)
        return FootRun(self.basis[k], self.mu, self.model, slip)


@dataclass(frozen=True)
class Violation:
    """One constraint a step cannot meet: ``kind`` (friction, slip, torque), 1-based ``leg``,
    ``joint`` for torques, ``size`` by which it is missed (N, or N·m for torques) and, for
    torques, the torque ``value`` needed (N·m)."""

    kind: str
    leg: int
    size: float
    joint: str | None = None
    value: float | None = None

    def label(self) -> str:
        """Short name of the constraint, as in :attr:`Distribution.binding`.

        Returns:
            ``L{leg} {joint} torque``, ``L{leg} slip`` or ``L{leg} friction`` (e.g. ``L3 femur torque``).
        """
        what = f"{self.joint} torque" if self.kind == "torque" else "slip" if self.kind == "slip" else "friction"
        return f"L{self.leg} {what}"

    def describe(self, limit: float) -> str:
        """A one-line description, e.g. ``torque: leg 3 femur needs +7.12 N·m, limit ±6``.

        Args:
            limit: the torque limit τ_max (N·m), quoted for a torque.

        Returns:
            The line: the kind, the leg, and the torque needed or the force (N) by which the row
            is missed.
        """
        if self.kind == "torque":
            return f"torque: leg {self.leg} {self.joint} needs {self.value:+.2f} N·m, limit ±{limit:g}"
        if self.kind == "slip":
            return f"slip: leg {self.leg} misses its sliding friction μ(v)·F_n by {self.size:.3g} N"
        shape = "cone" if self.kind == "cone" else "pyramid"
        return f"friction: leg {self.leg} outside its friction {shape} by {self.size:.3g} N"


@dataclass(frozen=True)
class FrictionNeed:
    """The least friction coefficient a step needs, ``mu`` (nan where no μ makes it feasible),
    and forces (6, 3) G0 N that hold the step at that μ (None with nan)."""

    mu: float
    forces: FloatArray | None


@dataclass
class Distribution:
    """The solution of one step: forces F (6, 3) G0 N, torques τ (6, 3) N·m, and diagnostics.

    ``tipping``: no non-negative normal forces balance the step; ``residual`` (6,) the part of
    the balance the forces miss (base rows of :class:`~hexlab.dynamics.AffineTorques`: force N,
    moment N·m about P0, body axes), zero unless tipping. ``friction``: the least μ the step
    needs in its friction model (:func:`required_mu`), nan where no μ helps.
    """

    forces: FloatArray
    torques: FloatArray
    feasible: bool
    tipping: bool = False
    residual: FloatArray = field(default_factory=lambda: np.zeros(6))
    violations: list[Violation] = field(default_factory=list)
    binding: tuple[str, ...] = ()
    friction: FrictionNeed = field(default_factory=lambda: FrictionNeed(float("nan"), None))


class _Step:
    """The constraint data of one step restricted to its stance legs (k legs, n = 3k unknowns).

    The rows every stage and every μ* program share are built once, full width (n columns), for
    all the steps of a run with the same stance at once (:func:`_steps`): ``u_block`` (n, n) and
    ``v`` (n,) the torque map, ``A`` (6, n) and ``b`` (6,) the base balance, ``normals`` (k, n)
    the rows ``n_i·F_i``, ``slip`` the slip equalities of the sliding feet, ``_face_rows`` and
    ``_n_face_rows`` (s·sides, n) the pyramid's tangential faces of the s static feet and their
    normal repeated per face, so that the friction rows at any μ are one subtraction,
    ``_load_rows`` (s + s·sides, n) the static feet's normals and faces, ``labels`` the names of
    the stated problem's rows and, for daqp on a pyramid, ``reduced`` the stated problem and the
    μ* programs in the coordinates of the forces that meet the equalities (:class:`_Reduced`;
    None where the equalities are dependent: then the full problem is solved).
    """

    def __init__(self, batch: _Batch, i: int) -> None:
        self.legs, self.n, self.limit = batch.legs, batch.n, batch.limit
        self.sides, self.kappa, self.static, self.sliding = batch.sides, batch.kappa, batch.static, batch.sliding
        self.u_block, self.v, self.A, self.b = batch.u_block[i], batch.v[i], batch.A[i], batch.b[i]
        self.normals, self.slip = batch.normals[i], batch.slip[i]
        self._n_static, self._tangents = batch.n_static[i], batch.tangents[i]
        self._face_rows, self._n_face_rows = batch.face_rows[i], batch.n_face_rows[i]
        self._load_rows = batch.load_rows[i]
        self.labels = batch.labels
        self.load_floor = float(batch.load_floor[i])
        self.P, self.q = batch.P[i], batch.q[i]
        reduced = batch.reduced
        self.reduced = reduced.row(i) if reduced is not None and reduced.reducible[i] else None

    # ---- rows ----------------------------------------------------------------------------
    def friction_rows(self, mu: float) -> FloatArray:
        """Pyramid rows (|static|·sides, n), ``(d − μκn)·F_i ≤ 0``, of the static-friction feet."""
        return self._face_rows - mu * self.kappa * self._n_face_rows

    def cone_rows(self, mu: float) -> FloatArray:
        """Cone rows (|static|, 3, n): (μ n·F_i, e1·F_i, e2·F_i) must lie in the second-order cone."""
        blocks = np.concatenate([mu * self._n_static[:, None, :], self._tangents], axis=1)  # (s, 3, 3)
        return _block_rows(blocks, self.static, len(self.legs)).reshape(len(self.static), 3, self.n)

    def torque_rows(self) -> tuple[FloatArray, FloatArray]:
        """``±(V + U F) ≤ τ_max`` as (G, h)."""
        return np.vstack([self.u_block, -self.u_block]), np.concatenate([self.limit - self.v, self.limit + self.v])

    def objective(self) -> tuple[FloatArray, FloatArray]:
        """``½ FᵀPF + qᵀF`` = ½|τ|² + ridge (up to a constant); read-only by convention."""
        return self.P, self.q

    def cone_label(self, cone: int) -> str:
        """Name of cone constraint ``cone`` (the cone model), one per static foot."""
        return f"L{self.legs[self.static[cone]] + 1} friction"

    # ---- friction of given forces ------------------------------------------------------------
    def loads(self, x: FloatArray) -> tuple[FloatArray, FloatArray]:
        """Normal force F_n (N) and tangential measure (N) of each static foot under forces x: the
        largest face component ``max_d d·F_t / κ`` for a pyramid, ``|F_t|`` for the cone, so that
        the foot holds at μ iff ``tangential ≤ μ F_n``."""
        s = len(self.static)
        if self.sides is None:
            forces = x.reshape(-1, 3)[self.static]
            tangential = np.linalg.norm(np.einsum("sji,si->sj", self._tangents, forces), axis=1)
            return np.einsum("si,si->s", self._n_static, forces), tangential
        loads = self._load_rows @ x  # the normals, then the faces
        return loads[:s], loads[s:].reshape(s, self.sides).max(axis=1) / self.kappa

    def ratio_and_scale(self, x: FloatArray) -> tuple[float, FloatArray]:
        """The largest friction ratio (μ in the step's model) of the static feet under forces x,
        and the scale of each foot's friction row in the next μ* program, κ·F_n floored (N) so
        that an unloaded foot keeps a usable row. A foot carrying less than :data:`TOLERANCE` N
        is unloaded and needs no friction."""
        if self.sides is None:
            normal, tangential = self.loads(x)
            forces = x.reshape(-1, 3)[self.static]
            loaded = np.einsum("si,si->s", forces, forces) > TOLERANCE * TOLERANCE
            ratios = [
                f_t / f_n if f_n > 0.0 else MU_CAP
                for f_n, f_t, big in zip(normal.tolist(), tangential.tolist(), loaded.tolist())
                if big
            ]
            return min(max(0.0, *ratios), MU_CAP), self.kappa * np.maximum(normal, self.load_floor)
        ratio, scale = _pyramid_ratios(
            self.static, self.sides, self.kappa, np.array([self.load_floor]), x[None], (self._load_rows @ x)[None]
        )
        return float(ratio[0]), scale[0]

    # ---- diagnostics -----------------------------------------------------------------------
    def violations(self, x: FloatArray, mu: float) -> list[Violation]:
        """Rows of the stated problem that the forces ``x`` (n,) miss by more than TOLERANCE."""
        found: list[Violation] = []
        normal, tangential = self.loads(x)
        excess = (tangential - mu * normal) * self.kappa  # N beyond the nearest face
        kind = "cone" if self.sides is None else "friction"
        found += [
            Violation(kind, int(self.legs[j]) + 1, float(size))
            for j, size in zip(self.static, excess)
            if size > TOLERANCE
        ]
        if len(self.sliding):
            off = np.abs(self.slip @ x).reshape(-1, 2).max(axis=1)
            found += [
                Violation("slip", int(self.legs[j]) + 1, float(size))
                for j, size in zip(self.sliding, off)
                if size > TOLERANCE
            ]
        tau = self.v + self.u_block @ x
        for r in np.flatnonzero(np.abs(tau) > self.limit + TOLERANCE):
            found.append(
                Violation(
                    "torque",
                    int(self.legs[r // 3]) + 1,
                    float(abs(tau[r]) - self.limit),
                    JOINT_NAMES[r % 3],
                    float(tau[r]),
                )
            )
        return found


class _DaqpProblem(NamedTuple):
    """daqp's rows ``matrix·x ≤ upper``, all inequalities (sense 0, lower −1e30), of one step or,
    on a leading axis, of a batch."""

    matrix: FloatArray
    upper: FloatArray
    lower: FloatArray
    sense: NDArray[np.int32]

    def row(self, i: int) -> _DaqpProblem:
        """Step ``i`` of a batch (views: writes go to the batch's arrays)."""
        return _DaqpProblem(self.matrix[i], self.upper[i], self.lower[i], self.sense)


def _inequalities(matrix: FloatArray, upper: FloatArray) -> _DaqpProblem:
    """daqp's rows ``matrix·x ≤ upper`` ((m, r, c), (m, r))."""
    return _DaqpProblem(matrix, upper, np.full(upper.shape, -1e30), np.zeros(upper.shape[1], dtype=np.int32))


class _Reduced(NamedTuple):
    """A batch's daqp problems in the coordinates w ∈ R^d of the forces that meet its equalities
    (the balance and slip rows, e of them): ``F = origin + basis·w``, ``basis`` (n, d) orthonormal,
    d = n − e, each field with a leading axis over the batch's steps (:meth:`row`: one step's).
    daqp solves these in a fraction of the time of the full problems, which it would reduce
    itself on every call; ``basis`` being orthonormal, the proximal terms of the μ* programs,
    and so the vertices daqp ends on, are those of the full problems.

    ``reducible``: the steps whose equalities are independent and leave d ≥ 1 unknowns (the
    others' fields are meaningless). ``hessian`` (d, d) and ``linear`` (d,): the stated
    objective in w; ``stated`` its inequality rows (the order of :meth:`_Batch._labels`);
    ``mu_rows`` the rows of the μ* programs over (w, t), :class:`_FractionalProgram`: the torque
    limits, ``F·n ≥ 0``, ``t ≥ −λ − 1`` (its bound set per λ at ``upper[free − 1]``) and the
    friction rows ``≤ 0``, which each λ writes into ``matrix[free:]`` (:meth:`write_lambda`),
    free = 2n + k + 1;
    ``face``, ``n_face`` (s·sides, d) the friction faces and their normals in w and
    ``face_origin``, ``n_face_origin`` (s·sides,) their values at the origin, so that a friction
    row at any λ is one subtraction (:meth:`friction_rows`).
    """

    origin: FloatArray
    basis: FloatArray
    reducible: NDArray[np.bool_]
    hessian: FloatArray
    linear: FloatArray
    stated: _DaqpProblem
    mu_rows: _DaqpProblem
    face: FloatArray
    n_face: FloatArray
    face_origin: FloatArray
    n_face_origin: FloatArray

    def row(self, i: int) -> _Reduced:
        """Step ``i`` (views: writes to its problems go to the batch's arrays)."""
        fields = {name: getattr(self, name)[i] for name in _PER_STEP}
        return self._replace(stated=self.stated.row(i), mu_rows=self.mu_rows.row(i), **fields)

    def forces(self, w: FloatArray, steps: NDArray[np.intp] | None = None) -> FloatArray:
        """The forces ``origin + basis·w`` (n,) N of coordinates w (d,) of a step's row, or
        (m, n) of (m, d) of a batch's m ``steps``."""
        origin, basis = (self.origin, self.basis) if steps is None else (self.origin[steps], self.basis[steps])
        return origin + (basis @ w[..., None])[..., 0]

    def friction_rows(
        self, lam_kappa: float | FloatArray, steps: NDArray[np.intp] | None = None
    ) -> tuple[FloatArray, FloatArray]:
        """The friction rows of the μ* programs at λ in w, ``(face − λκn)·basis``, and their
        bounds ``−(face − λκn)·origin`` (N): ((s·sides, d), (s·sides,)) of a step's row for a
        scalar λκ, or with a leading axis of a batch's m ``steps`` for λκ of each (m,)."""
        lk = np.asarray(lam_kappa)[..., None]
        face, n_face, face_origin, n_face_origin = (
            (self.face, self.n_face, self.face_origin, self.n_face_origin)
            if steps is None
            else (self.face[steps], self.n_face[steps], self.face_origin[steps], self.n_face_origin[steps])
        )
        return face - lk[..., None] * n_face, -(face_origin - lk * n_face_origin)

    def write_lambda(
        self, lam: float | FloatArray, kappa: float, scale: FloatArray, steps: NDArray[np.intp] | None = None
    ) -> None:
        """Write the μ* programs' rows that depend on λ into :attr:`mu_rows`: the friction rows at
        λ (:meth:`friction_rows`) relaxed by ``scale·t`` (one scale per static foot, N, repeated
        over its faces) and the bound of ``t ≥ −λ − 1``; of a step's row (scalar λ, scale (s,))
        or of a batch's m ``steps`` (λ (m,), scale (m, s))."""
        program, at = self.mu_rows, () if steps is None else (steps,)
        d, faces = self.basis.shape[-1], self.face.shape[-2]
        free = program.upper.shape[-1] - faces
        program.matrix[(*at, slice(free, None), slice(None, d))], program.upper[(*at, slice(free, None))] = (
            self.friction_rows(np.asarray(lam) * kappa, steps)
        )
        program.matrix[(*at, slice(free, None), d)] = -np.repeat(scale, faces // scale.shape[-1], axis=-1)
        program.upper[(*at, free - 1)] = np.asarray(lam) + 1.0


_PER_STEP = ("origin", "basis", "reducible", "hessian", "linear", "face", "n_face", "face_origin", "n_face_origin")
"""The fields of :class:`_Reduced` with a leading axis over a batch's steps (not its problems)."""


class _Batch:
    """The rows of :class:`_Step` for the m steps ``members`` of a run with the same stance legs,
    sliding feet, friction model and μ, each on a leading axis of length m (numpy does the m
    steps in one call); with ``reduce`` (daqp solves them) also their reduced problems."""

    def __init__(
        self,
        run: AffineRun,
        members: list[int],
        feet: FootRun,
        stance: NDArray[np.bool_],
        limit: float,
        *,
        reduce: bool,
    ) -> None:
        m, first = len(members), feet[0]
        self.legs = legs = np.flatnonzero(stance)
        k = len(legs)
        self.n = n = 3 * k
        self.limit = limit
        at = np.array(members)[:, None], legs  # the members' stance legs
        self.u_block = _block_diag(run.U[at])  # (m, n, n)
        self.v = run.V[at].reshape(m, n)
        self.A = run.A_base[at].transpose(0, 2, 1, 3).reshape(m, 6, n)
        self.b = run.b_base[members]
        basis = feet.basis[:, legs]  # (m, k, 3, 3), columns e1, e2, n
        self.normals = _block_diag(basis[:, :, None, :, 2])  # (m, k, n): row i is n_i·F_i
        self.sides = friction_sides(first.model)
        sliding = first.sliding(legs)
        self.static, self.sliding = np.flatnonzero(~sliding), np.flatnonzero(sliding)
        if len(self.sliding):
            assert feet.slip_rows is not None  # a sliding foot has slip rows: every step of the batch has them
            self.slip = _block_rows(feet.slip_rows[:, legs[self.sliding]], self.sliding, k)
        else:
            self.slip = np.zeros((m, 0, n))
        static_basis = basis[:, self.static]
        n_rows = self.normals[:, self.static]
        self.n_static = static_basis[..., 2]  # (m, s, 3)
        # least normal load (N) of a μ* row scale (ratio_and_scale): a thousandth of the mean load per foot
        self.load_floor = np.maximum(1e-3 * np.abs(self.b[:, :3]).max(axis=1) / max(k, 1), 1e-6)
        self.tangents = np.swapaxes(static_basis[..., :2], -1, -2)  # (m, s, 2, 3)
        u_t = np.swapaxes(self.u_block, -1, -2)
        self.P, self.q = u_t @ self.u_block + _ridge(n), (u_t @ self.v[..., None])[..., 0]
        self.reduced: _Reduced | None = None
        if self.sides is None:
            self.kappa = 1.0
            self.face_rows = self.n_face_rows = self.load_rows = np.zeros((m, 0, n))
            self.labels = self._labels()
            return
        directions, self.kappa = friction_face_directions(self.sides)
        e1, e2 = static_basis[..., None, :, 0], static_basis[..., None, :, 1]  # (m, s, 1, 3)
        faces = directions[:, 0, None] * e1 + directions[:, 1, None] * e2  # (m, s, sides, 3)
        self.face_rows = _block_rows(faces, self.static, k)
        self.n_face_rows = np.repeat(n_rows, self.sides, axis=1)
        self.load_rows = np.concatenate([n_rows, self.face_rows], axis=1)  # (m, s + s·sides, n)
        self.labels = self._labels()
        if k and reduce:
            self.reduced = self._reduced(first.mu)

    def _reduced(self, mu: float) -> _Reduced:
        """The stated problem at μ and the μ* programs in the coordinates w of the forces that
        meet the balance and slip equalities (:class:`_Reduced`): each row block of F once
        through the basis, ``rows·basis``, with its value at the origin moved to the bound."""
        m, k, n = len(self.b), len(self.legs), self.n
        rhs = np.concatenate([self.b, np.zeros(self.slip.shape[:2])], axis=1)
        origin, basis, reducible = _reduction(np.concatenate([self.A, self.slip], axis=1), rhs)
        d = basis.shape[2]

        def through(rows: FloatArray) -> tuple[FloatArray, FloatArray]:
            return rows @ basis, (rows @ origin[..., None])[..., 0]

        (u_w, u_0), (n_w, n_0) = through(self.u_block), through(self.normals)
        (face, face_0), (n_face, n_face_0) = through(self.face_rows), through(self.n_face_rows)
        below, above = self.limit - self.v - u_0, self.limit + self.v + u_0  # the torque rows' bounds in w
        friction = mu * self.kappa
        stated = np.concatenate([-n_w, u_w, -u_w, face - friction * n_face], axis=1)  # the order of _labels
        stated_upper = np.concatenate([n_0, below, above, -(face_0 - friction * n_face_0)], axis=1)
        free = 2 * n + k + 1  # the μ* programs' rows: torques, F·n ≥ 0, t ≥ −λ − 1, then the friction rows
        programs = np.zeros((m, free + face.shape[1], d + 1))
        programs[:, :n, :d], programs[:, n : 2 * n, :d], programs[:, 2 * n : free - 1, :d] = u_w, -u_w, -n_w
        programs[:, free - 1, d] = -1.0
        programs_upper = np.zeros(programs.shape[:2])
        programs_upper[:, :n], programs_upper[:, n : 2 * n], programs_upper[:, 2 * n : free - 1] = below, above, n_0
        basis_t = np.swapaxes(basis, -1, -2)
        linear = basis_t @ (self.q + (self.P @ origin[..., None])[..., 0])[..., None]
        return _Reduced(
            origin=origin,
            basis=basis,
            reducible=reducible,
            hessian=basis_t @ self.P @ basis,
            linear=linear[..., 0],
            stated=_inequalities(stated, stated_upper),
            mu_rows=_inequalities(programs, programs_upper),
            face=face,
            n_face=n_face,
            face_origin=face_0,
            n_face_origin=n_face_0,
        )

    def _labels(self) -> list[str]:
        """Names of the stated problem's inequality rows, in :func:`_solve_stage`'s order: each
        foot's unilateral row, the upper and lower torque rows, the friction faces (pyramids)."""
        legs = [f"L{leg + 1}" for leg in self.legs.tolist()]
        torque = [f"{legs[r // 3]} {JOINT_NAMES[r % 3]} torque" for r in range(self.n)]
        friction = [f"{legs[j]} friction" for j in self.static.tolist() for _ in range(self.sides or 0)]
        return [f"{leg} lift-off" for leg in legs] + torque + torque + friction


def _reduction(rows: FloatArray, rhs: FloatArray) -> tuple[FloatArray, FloatArray, NDArray[np.bool_]]:
    """The forces that meet the equalities ``rows·F = rhs`` ((m, e, n), (m, e)) of m steps: the
    least-norm solution (m, n), an orthonormal basis (m, n, n − e) of the directions that keep
    them, both from one QR of ``rowsᵀ``, and which steps' rows are independent with n > e
    (pivots above :data:`RANK_TOLERANCE` of the largest; elsewhere the first two are meaningless)."""
    m, e, n = rows.shape
    if e >= n:
        return np.zeros((m, n)), np.zeros((m, n, 0)), np.zeros(m, dtype=bool)
    q, r = np.linalg.qr(np.swapaxes(rows, -1, -2), mode="complete")  # rowsᵀ = Q·R: Q (m, n, n), R (m, n, e)
    pivots = np.abs(np.diagonal(r, axis1=-2, axis2=-1))
    reducible = pivots.min(axis=1) > RANK_TOLERANCE * pivots.max(axis=1)
    triangle = np.where(reducible[:, None, None], r[:, :e], np.eye(e))  # rows = Rᵀ·Q₁ᵀ, R (e, e) upper
    least = q[:, :, :e] @ np.linalg.solve(np.swapaxes(triangle, -1, -2), rhs[..., None])
    return least[..., 0], q[:, :, e:], reducible


def _batches(
    affines: Sequence[AffineTorques],
    stances: NDArray[np.bool_],
    feet: Sequence[FootConstraints],
    torque_limit: float,
    *,
    reduce: bool,
) -> list[tuple[_Batch, list[int]]]:
    """The steps of a run grouped by stance (stance legs, sliding feet, friction model and μ):
    one :class:`_Batch` per group (``reduce`` as there), with the indices of its steps in the
    run, in time order."""
    run, foot_run = AffineRun.of(affines), FootRun.of(feet)
    groups: dict[tuple[int, bytes, str, float], list[int]] = {}
    codes = (np.asarray(stances, dtype=np.int64) << np.arange(6)).sum(axis=1).tolist()  # the stance legs as bits
    if foot_run is not None and foot_run.slip_rows is None:  # one μ and model, no slip: the stance decides
        stance_codes, first, which = np.unique(codes, return_index=True, return_inverse=True)
        for g in np.argsort(first).tolist():  # in the order the stances first occur
            groups[(int(stance_codes[g]), b"", foot_run.model, foot_run.mu)] = np.flatnonzero(which == g).tolist()
    else:
        for k, (code, f) in enumerate(zip(codes, feet)):
            sliding = b"" if f.slip_rows is None else f.sliding(np.flatnonzero(stances[k])).tobytes()
            groups.setdefault((code, sliding, f.model, f.mu), []).append(k)

    def group(members: list[int]) -> FootRun:
        of = foot_run[members] if foot_run is not None else FootRun.of([feet[k] for k in members])
        assert of is not None  # a group's steps share μ, model and the presence of slip rows
        return of

    return [
        (_Batch(run, members, group(members), stances[members[0]], torque_limit, reduce=reduce), members)
        for members in groups.values()
    ]


def _steps(
    affines: Sequence[AffineTorques],
    stances: NDArray[np.bool_],
    feet: Sequence[FootConstraints],
    torque_limit: float,
    *,
    reduce: bool,
) -> list[_Step]:
    """The :class:`_Step` of each time step, built in one :class:`_Batch` per stance (:func:`_batches`)."""
    steps: dict[int, _Step] = {}
    for batch, members in _batches(affines, stances, feet, torque_limit, reduce=reduce):
        steps.update((k, _Step(batch, i)) for i, k in enumerate(members))
    return [steps[k] for k in range(len(affines))]


def distribute(
    affine: AffineTorques,
    stance: NDArray[np.bool_],
    feet: FootConstraints,
    torque_limit: float,
    *,
    solver: str = "daqp",
    zmp_outside: bool = False,
) -> Distribution:
    """Solve the torque-minimising force distribution of one step.

    The stance feet's forces (G0) minimise ``½|τ|²`` with τ = V + U·F (book Eqs. 4.70–4.71)
    subject to the base balance, ``F·n ≥ 0``, friction in ``feet.model`` and ``|τ| ≤ τ_max`` on
    the stance legs. Without a solution the friction, slip and torque rows become soft (the step
    is infeasible and the violated rows are named); if no pushing forces can balance it at all
    the balance becomes soft too (the step tips, and the missing force and moment are kept).

    Args:
        affine: the step's torque map τ = V + U·F and base balance rows.
        stance: (6,) which feet are in support.
        feet: friction model, μ, terrain frames and slip rows of the feet.
        torque_limit: τ_max (N·m), the same for every joint.
        solver: dense QP solver of qpsolvers for the pyramid models (the cone uses Clarabel).
        zmp_outside: the ZMP the motion needs lies outside the support polygon (or the support
            has fewer than three feet). If the stated problem then has no solution the step is
            tipping: friction beyond the ground's μ is not used to balance it (on uneven ground a
            large enough μ could, by squeezing between feet at different heights).

    Returns:
        The forces (zero on swing feet), the torques of all legs, the diagnostics and the least
        friction coefficient the step needs.
    """
    step = _steps([affine], stance[None], [feet], torque_limit, reduce=solver == "daqp")[0]
    return _distribute(step, affine, feet, solver, zmp_outside)


def distribute_run(
    affines: Sequence[AffineTorques],
    stances: NDArray[np.bool_],
    feet: Sequence[FootConstraints],
    torque_limit: float,
    *,
    solver: str = "daqp",
    zmp_outside: NDArray[np.bool_] | None = None,
    progress: Callable[[int, int], None] | None = None,
) -> list[Distribution]:
    """:func:`distribute` of every step of a run: the same answers, bit for bit, with the rows of
    all steps of one stance built at once and, with daqp on a pyramid, their stated QPs and μ*
    programs solved together through daqp's C function (:mod:`hexlab.daqp_direct`).

    Args:
        affines: each step's torque map and base balance (an :class:`~hexlab.dynamics.AffineRun`
            is used as it is; other sequences are stacked into one).
        stances: (n, 6) which feet are in support at each step.
        feet: each step's contact data (a :class:`FootRun` is indexed as it is).
        torque_limit: τ_max (N·m).
        solver: as :func:`distribute`.
        zmp_outside: (n,) per step, as :func:`distribute` (default all False).
        progress: called as ``progress(done, total)`` each time a step is done (they are done
            stance by stance, not in time order).

    Returns:
        The :class:`Distribution` of each step, in order.
    """
    outside = np.zeros(len(affines), dtype=bool) if zmp_outside is None else zmp_outside
    run = AffineRun.of(affines)
    out: dict[int, Distribution] = {}

    def done(k: int, dist: Distribution) -> None:
        out[k] = dist
        if progress is not None:
            progress(len(out), len(affines))

    for batch, members in _batches(run, stances, feet, torque_limit, reduce=solver == "daqp"):
        staged = set(members)
        if solver == "daqp" and batch.reduced is not None:
            staged = _distribute_feasible(batch, members, run, done)
        for i, k in enumerate(members):
            if k in staged:
                done(k, _distribute(_Step(batch, i), run[k], feet[k], solver, bool(outside[k])))
    return [out[k] for k in range(len(affines))]


def _distribute_feasible(
    batch: _Batch, members: list[int], run: AffineRun, done: Callable[[int, Distribution], None]
) -> set[int]:
    """:func:`_distribute` of the steps of a pyramid batch (daqp) whose equalities reduce
    (:class:`_Reduced`) and whose stated problem has a solution, with the μ* iterations of
    :func:`_required` taken for all of them together (the rows of each iteration written for
    every step still iterating at once). Hands each result to ``done(k, distribution)``; returns
    the members left for the staged path (no solution, or dependent equalities)."""
    legs, reduced = batch.legs, batch.reduced
    assert reduced is not None
    reducible = np.flatnonzero(reduced.reducible)
    w, z, solvable = _DaqpBatch(reduced.hessian, reduced.linear, reduced.stated).solve_all(reducible)
    rows = reducible[solvable]
    staged = set(members) - {members[i] for i in rows.tolist()}
    if not len(rows):
        return staged
    solved = [(i, members[i]) for i in rows.tolist()]
    x, binds = reduced.forces(w[solvable], rows), np.abs(z[solvable]) > DUAL_TOLERANCE
    forces = np.zeros((len(solved), 6, 3))
    forces[:, legs] = x.reshape(len(solved), -1, 3)
    at = [k for _, k in solved]
    torques = run.V[at] + np.einsum("mlij,mlj->mli", run.U[at], forces)
    needs = _required_all(batch, rows, x, forces)
    names: dict[bytes, tuple[str, ...]] = {}  # the binding rows' names, once per pattern of rows
    for j, (_, k) in enumerate(solved):
        key = binds[j].tobytes()
        if key not in names:
            names[key] = tuple(dict.fromkeys(batch.labels[r] for r in np.flatnonzero(binds[j]).tolist()))
        done(
            k, Distribution(forces=forces[j], torques=torques[j], feasible=True, binding=names[key], friction=needs[j])
        )
    return staged


def _required_all(batch: _Batch, rows: NDArray[np.intp], start: FloatArray, forces: FloatArray) -> list[FrictionNeed]:
    """:func:`_required` (daqp, pyramid) of the batch's steps ``rows`` from the forces ``start``
    (len(rows), n) that meet their stated problem (``forces`` the same, (len(rows), 6, 3)):
    the same iterates, each iteration's rows written for all the steps still iterating at once."""
    count, static = len(rows), batch.static
    if len(static) == 0:
        return [FrictionNeed(0.0, forces[j]) for j in range(count)]
    reduced = batch.reduced
    assert reduced is not None and batch.sides is not None
    program, sides = reduced.mu_rows, batch.sides
    d = program.matrix.shape[2] - 1  # the programs' unknowns: (w, t)
    q = np.zeros(d + 1)
    q[d] = 1.0
    lp = _DaqpBatch(np.zeros((d + 1, d + 1)), q, program, linear=True)
    loads = np.matmul(batch.load_rows[rows], start[..., None])[..., 0]
    ratios = partial(_pyramid_ratios, batch.static, sides, batch.kappa)
    lam, scale = ratios(batch.load_floor[rows], start, loads)
    previous = start.copy()
    mu = np.full(count, np.nan)
    found = np.zeros(count, dtype=bool)
    active = np.arange(count)
    for _ in range(MU_ITERATIONS):
        if not len(active):
            break
        steps = rows[active]
        reduced.write_lambda(lam[active], batch.kappa, scale[active], steps)
        x, _, solvable = lp.solve_all(steps)
        t = x[:, d]
        proved = solvable & (t >= -MU_TOLERANCE)  # no forces do better than λ, which the previous forces reach
        mu[active[proved]], found[active[proved]] = lam[active[proved]], True
        going = solvable & ~proved  # (where no forces meet the other rows, μ* stays nan)
        previous[active[going]] = reduced.forces(x[going, :d], steps[going])
        active = active[going]
        if len(active):
            loads[active] = np.matmul(batch.load_rows[rows[active]], previous[active][..., None])[..., 0]
            lam[active], scale[active] = ratios(batch.load_floor[rows[active]], previous[active], loads[active])
    mu[active], found[active] = lam[active], True  # the iterations ran out: the last iterate's ratio
    need_forces = np.zeros((count, 6, 3))
    need_forces[:, batch.legs] = previous.reshape(count, -1, 3)
    return [
        FrictionNeed(float(mu[j]), need_forces[j]) if found[j] else FrictionNeed(float("nan"), None)
        for j in range(count)
    ]


def _pyramid_ratios(
    static: NDArray[np.intp], sides: int, kappa: float, load_floor: FloatArray, x: FloatArray, loads: FloatArray
) -> tuple[FloatArray, FloatArray]:
    """:meth:`_Step.ratio_and_scale` in a pyramid of ``sides`` faces, of m steps with the stance
    feet ``static`` (indices into the stance) under forces x (m, n), given their loads
    ``_load_rows @ x`` (m, s + s·sides) and least row loads ``load_floor`` (m,) N: the largest
    friction ratio of each step (m,) and its row scales (m, s) N."""
    m, s = len(x), len(static)
    normal = loads[:, :s]
    tangential = loads[:, s:].reshape(m, s, sides).max(axis=2) / kappa
    feet = x.reshape(m, -1, 3)[:, static]
    loaded = (
        feet[..., 0] * feet[..., 0] + feet[..., 1] * feet[..., 1] + feet[..., 2] * feet[..., 2] > TOLERANCE * TOLERANCE
    )
    ratio = np.divide(tangential, normal, out=np.full(normal.shape, MU_CAP), where=normal > 0.0)
    worst = np.where(loaded, ratio, 0.0).max(axis=1, initial=0.0)
    return np.minimum(worst, MU_CAP), kappa * np.maximum(normal, load_floor[:, None])


def _distribute(
    step: _Step, affine: AffineTorques, feet: FootConstraints, solver: str, zmp_outside: bool
) -> Distribution:
    """:func:`distribute` on a built step."""
    if step.n == 0:  # no foot down: nothing balances the step
        return Distribution(
            forces=np.zeros((6, 3)),
            torques=affine.V.copy(),
            feasible=False,
            tipping=True,
            residual=-affine.b_base.copy(),
        )
    solved = _solve_stage(step, feet.mu, solver, soft_limits=False, soft_balance=False)
    feasible, tipping = solved is not None, False
    if solved is None and not zmp_outside:
        solved = _solve_stage(step, feet.mu, solver, soft_limits=True, soft_balance=False)
    if solved is None and not feasible:
        tipping = True
        solved = _solve_stage(step, feet.mu, solver, soft_limits=True, soft_balance=True)
    # F = 0 meets every hard row of the tipping stage; only a solver failure leaves it unsolved
    x = np.zeros(step.n) if solved is None else solved.x[: step.n]
    violations = [] if feasible else step.violations(x, feet.mu)
    if feasible:
        assert solved is not None
        binding = solved.binding(step)
    else:
        binding = tuple(dict.fromkeys(v.label() for v in violations)) + (("balance",) if tipping else ())
    forces = np.zeros((6, 3))
    forces[step.legs] = x.reshape(-1, 3)
    torques = affine.V + np.einsum("lij,lj->li", affine.U, forces)
    residual = step.A @ x - step.b if tipping else np.zeros(6)
    need = FrictionNeed(float("nan"), None) if tipping else _required(step, forces if feasible else None, solver)
    return Distribution(
        forces=forces,
        torques=torques,
        feasible=feasible and not violations and not tipping,
        tipping=tipping,
        residual=residual,
        violations=violations,
        binding=binding,
        friction=need,
    )


def required_mu(
    affine: AffineTorques,
    stance: NDArray[np.bool_],
    feet: FootConstraints,
    torque_limit: float,
    *,
    model: Model | None = None,
    start: FloatArray | None = None,
    solver: str = "daqp",
) -> FrictionNeed:
    """The least friction coefficient μ* for which the step's problem is feasible.

    Same feet, slip rows and torque limits as :func:`distribute`, friction in ``model``
    (default ``feet.model``). μ* minimises the largest friction ratio over the static-friction
    feet, a quasi-convex problem; it is found by the Dinkelbach-type iteration of Crouzeix,
    Ferland and Schaible for generalized fractional programs: each iterate solves the linear
    (or second-order cone) program ``min t`` s.t. ``(d·F_t − λκF_n)/(κF_n') ≤ t`` with F' the
    previous forces, then sets λ to the largest ratio of its forces; λ decreases to μ* within
    :data:`MU_TOLERANCE` (in practice two to six programs).

    Args:
        affine: the step's torque map τ = V + U·F and base balance rows.
        stance: (6,) which feet are in support.
        feet: μ, terrain frames (G0) and slip rows of the feet.
        torque_limit: τ_max (N·m), the same for every joint.
        model: the friction model to answer in (default ``feet.model``).
        start: forces (6, 3) G0 N that meet every other row of the step (e.g. its feasible
            optimum), whose ratio starts the iteration; else it starts from the constraints alone.
        solver: the LP solver (as :func:`distribute`).

    Returns:
        μ* (≥ 0, at most :data:`MU_CAP`) with forces that reach it; ``nan`` where no μ makes the
        step feasible (it tips, or a torque limit binds whatever the friction).
    """
    legs = [feet if model is None else _with_model(feet, model)]
    step = _steps([affine], stance[None], legs, torque_limit, reduce=solver == "daqp")[0]
    return _required(step, start, solver)


def _required(step: _Step, start: FloatArray | None, solver: str) -> FrictionNeed:
    """:func:`required_mu` on a built step."""
    if len(step.static) == 0:
        return FrictionNeed(0.0, np.zeros((6, 3)) if start is None else start)
    program = _FractionalProgram(step, solver)
    previous = None if start is None else start[step.legs].reshape(-1)
    if previous is None:
        lam, scale = MU_CAP, np.full(len(step.static), step.kappa)
    else:
        lam, scale = step.ratio_and_scale(previous)
    for _ in range(MU_ITERATIONS):
        solved = program.solve(lam, scale)
        if solved is None:
            return FrictionNeed(float("nan"), None)
        x, t = solved
        if t >= -MU_TOLERANCE:  # no forces do better than λ, which the previous forces reach
            break
        (lam, scale), previous = step.ratio_and_scale(x), x
    forces = np.zeros((6, 3))
    forces[step.legs] = (x if previous is None else previous).reshape(-1, 3)
    return FrictionNeed(float(lam), forces)


def _with_model(feet: FootConstraints, model: Model) -> FootConstraints:
    return FootConstraints(basis=feet.basis, mu=feet.mu, model=model, slip_rows=feet.slip_rows)


class _FractionalProgram:
    """``min t`` over (F, t) s.t. the step's friction rows at λ relaxed by ``scale·t``,
    ``t ≥ −λ − 1``, and every other row of the step hard; one per :func:`required_mu` call, so
    the rows that do not depend on λ are built once (for daqp, the whole constraint matrix over
    the reduced coordinates (w, t), :class:`_Reduced`, whose friction rows each λ overwrites)."""

    def __init__(self, step: _Step, solver: str) -> None:
        self.step, self.solver = step, solver
        n = step.n
        self.exact = solver == "daqp" or step.sides is None  # daqp by proximal points; the cone by Clarabel
        self.reduced = step.reduced if solver == "daqp" else None
        if self.reduced is not None:
            d = self.reduced.basis.shape[-1]
            self.P, self.q = np.zeros((d + 1, d + 1)), np.zeros(d + 1)
            self.q[d] = 1.0
            return
        self.P = np.zeros((n + 1, n + 1)) if self.exact else LP_RIDGE * np.eye(n + 1)
        self.q = np.zeros(n + 1)
        self.q[n] = 1.0
        g_tau, h_tau = step.torque_rows()
        fixed = np.vstack([g_tau, -step.normals, np.zeros((1, n))])
        self.G = np.hstack([fixed, np.zeros((len(fixed), 1))])
        self.G[-1, n] = -1.0
        self.h = np.concatenate([h_tau, np.zeros(len(step.legs)), [0.0]])
        A = np.vstack([step.A, step.slip])
        self.A = np.hstack([A, np.zeros((len(A), 1))])
        self.b = np.concatenate([step.b, np.zeros(len(step.slip))])

    def solve(self, lam: float, scale: FloatArray) -> tuple[FloatArray, float] | None:
        """(F, t) at λ with the row scales (N), or None if no forces meet the other rows."""
        step, n = self.step, self.step.n
        if self.reduced is not None:
            reduced, d = self.reduced, len(self.q) - 1
            reduced.write_lambda(lam, step.kappa, scale)
            solved = _daqp(self.P, self.q, *reduced.mu_rows, linear=True)
            return None if solved is None else (reduced.forces(solved.x[:d]), float(solved.x[d]))
        if step.sides is None:
            self.h[-1] = lam + 1.0
            cones = np.concatenate([step.cone_rows(lam), np.zeros((len(step.static), 3, 1))], axis=2)
            cones[:, 0, n] = scale
            solved = _clarabel(self.P, self.q, self.G, self.h, self.A, self.b, cones)
        else:
            self.h[-1] = lam + 1.0
            rows = np.hstack([step.friction_rows(lam), -np.repeat(scale, step.sides)[:, None]])
            solved = _qp(
                self.P,
                self.q,
                np.vstack([self.G, rows]),
                np.concatenate([self.h, np.zeros(len(rows))]),
                self.A,
                self.b,
                self.solver,
                linear=self.exact,
            )
        return None if solved is None else (solved.x[:n], float(solved.x[n]))


def _solve_stage(step: _Step, mu: float, solver: str, soft_limits: bool, soft_balance: bool) -> _Solved | None:
    """One stage of :func:`distribute`: the stated problem, or with friction, slip and torque
    rows soft (``soft_limits``), and the balance rows soft too (``soft_balance``)."""
    n = step.n
    P, q = step.objective()
    if not soft_limits and step.reduced is not None and solver == "daqp":  # the stated problem, reduced
        reduced = step.reduced
        solved = _daqp(reduced.hessian, reduced.linear, *reduced.stated)
        return None if solved is None else solved._replace(x=reduced.forces(solved.x))
    g_tau, h_tau = step.torque_rows()
    hard_g, hard_h = [-step.normals], [np.zeros(len(step.legs))]
    soft_g: list[FloatArray] = []
    soft_h: list[FloatArray] = []
    (soft_g if soft_limits else hard_g).append(g_tau)
    (soft_h if soft_limits else hard_h).append(h_tau)
    cones = step.cone_rows(mu) if step.sides is None else np.zeros((0, 3, n))
    if step.sides is not None:
        (soft_g if soft_limits else hard_g).append(step.friction_rows(mu))
        (soft_h if soft_limits else hard_h).append(np.zeros(len(step.static) * step.sides))
    A, b = step.A, step.b
    if soft_balance:
        weights = np.array([FORCE_BALANCE_WEIGHT] * 3 + [MOMENT_BALANCE_WEIGHT] * 3)
        P = P + step.A.T @ (weights[:, None] * step.A)
        q = q - step.A.T @ (weights * step.b)
        A, b = np.zeros((0, n)), np.zeros(0)
    if len(step.slip):
        if soft_limits:
            P = P + SLACK_WEIGHT * step.slip.T @ step.slip
        else:
            A, b = np.vstack([A, step.slip]), np.concatenate([b, np.zeros(len(step.slip))])
    # slack columns: one per soft linear row, one per soft cone
    m = sum(len(g) for g in soft_g)
    c = len(cones) if soft_limits else 0
    size = n + m + c
    big_p = np.zeros((size, size))
    big_p[:n, :n] = P
    big_p[n:, n:] = SLACK_WEIGHT * np.eye(m + c)
    big_q = np.concatenate([q, np.zeros(m + c)])
    rows = [np.hstack([g, np.zeros((len(g), m + c))]) for g in hard_g]
    if m:
        rows.append(np.hstack([np.vstack(soft_g), -np.eye(m), np.zeros((m, c))]))
    G = np.vstack(rows)
    h = np.concatenate(hard_h + soft_h)
    big_a = np.hstack([A, np.zeros((len(A), m + c))])
    if step.sides is None:
        big_cones = np.concatenate([cones, np.zeros((len(cones), 3, m + c))], axis=2)
        for r in range(c):
            big_cones[r, 0, n + m + r] = 1.0
        return _clarabel(big_p, big_q, G, h, big_a, b, big_cones)
    return _qp(big_p, big_q, G, h, big_a, b, solver)


class _Solved(NamedTuple):
    """A solver's answer: primal ``x``, duals ``z`` of the inequality rows (in their order) and
    ``cone_z`` of the second-order cones (the first component of each cone's dual)."""

    x: FloatArray
    z: FloatArray
    cone_z: FloatArray

    def binding(self, step: _Step) -> tuple[str, ...]:
        """Names (:attr:`_Step.labels`, :meth:`_Step.cone_label`) of the rows of the stated
        problem whose dual is nonzero (|z| > :data:`DUAL_TOLERANCE`), unique, in row order."""
        rows = [step.labels[r] for r in np.flatnonzero(np.abs(self.z) > DUAL_TOLERANCE).tolist()]
        if step.sides is None:
            rows += [step.cone_label(int(c)) for c in np.flatnonzero(np.abs(self.cone_z) > DUAL_TOLERANCE)]
        return tuple(dict.fromkeys(rows))


def _qp(
    P: FloatArray,
    q: FloatArray,
    G: FloatArray,
    h: FloatArray,
    A: FloatArray,
    b: FloatArray,
    solver: str,
    linear: bool = False,
) -> _Solved | None:
    """``min ½xᵀPx + qᵀx`` s.t. ``Gx ≤ h``, ``Ax = b`` with a dense solver (None if infeasible).

    daqp is called directly (equalities as rows of sense 5): the problems are small and solved
    many times per run, and qpsolvers' conversions and checks would cost twice the solve. Where
    the active-set method fails without proving infeasibility (it cycles on a degenerate LP of
    :func:`required_mu`, say), the interior-point solver Clarabel decides; ``linear``: daqp
    solves an LP (P zero) by proximal points (:func:`_prox`). Any other solver of
    ``qpsolvers.available_solvers`` goes through ``qpsolvers.solve_problem``.
    """
    if solver != "daqp":
        if solver in sparse_solvers:  # they take CSC matrices; a dense one would be converted with a warning
            P, G, A = sparse.csc_matrix(P), sparse.csc_matrix(G), sparse.csc_matrix(A)
        problem = Problem(P, q, G, h, A if A.shape[0] else None, b if A.shape[0] else None)
        solution = solve_problem(problem, solver=solver)
        if not solution.found or solution.x is None:
            return None
        z = np.zeros(len(h)) if solution.z is None else np.asarray(solution.z)
        return _Solved(np.asarray(solution.x), z, np.zeros(0))
    matrix = np.vstack([A, G]) if len(A) else G
    upper = np.concatenate([b, h])
    lower = np.concatenate([b, np.full(len(h), -1e30)])
    sense = np.zeros(len(upper), dtype=np.int32)
    sense[: len(b)] = 5
    return _daqp(P, q, matrix, upper, lower, sense, len(b), linear)


def _daqp(
    P: FloatArray,
    q: FloatArray,
    matrix: FloatArray,
    upper: FloatArray,
    lower: FloatArray,
    sense: NDArray[np.int32],
    equalities: int = 0,
    linear: bool = False,
) -> _Solved | None:
    """daqp on ``lower ≤ matrix·x ≤ upper``, the first ``equalities`` rows equalities (sense 5)
    and the others ``≤ upper`` (lower −1e30); Clarabel decides where daqp fails without proving
    infeasibility. ``linear``: an LP (P zero), solved by proximal points (:data:`LP_PROX`,
    :data:`LP_PROX_TOLERANCE`). The duals returned are those of the inequality rows."""
    x, _, exitflag, info = daqp.solve(P, q, matrix, upper, lower, sense, **_prox(linear))
    return _daqp_answer(int(exitflag), x, info["lam"], P, q, matrix, upper, equalities)


def _prox(linear: bool) -> dict[str, float]:
    """daqp's settings for an LP (``linear``: P zero), solved by proximal points: :data:`LP_PROX`
    and :data:`LP_PROX_TOLERANCE`; none for a QP."""
    return {"eps_prox": LP_PROX, "eta_prox": LP_PROX_TOLERANCE} if linear else {}


def _daqp_answer(
    exitflag: int,
    x: FloatArray,
    lam: FloatArray,
    P: FloatArray,
    q: FloatArray,
    matrix: FloatArray,
    upper: FloatArray,
    equalities: int,
) -> _Solved | None:
    """daqp's answer (exit flag, x, multipliers of all rows) as :func:`_daqp` returns it: None
    if infeasible, Clarabel's answer where daqp failed without proving infeasibility."""
    if exitflag == DAQP_INFEASIBLE:
        return None
    if exitflag < 1:
        return _clarabel(
            P,
            q,
            matrix[equalities:],
            upper[equalities:],
            matrix[:equalities],
            upper[:equalities],
            np.zeros((0, 3, len(q))),
        )
    return _Solved(np.asarray(x), np.asarray(lam)[equalities:], np.zeros(0))


class _DaqpBatch:
    """:func:`_daqp` on the problems of a batch, one shape (``P``, ``q`` per problem on a
    leading axis or shared), solved by :class:`hexlab.daqp_direct.Batch` (``qp``: its answers in
    ``qp.x`` and ``qp.lam``); the rows are read at each solve, so rows rewritten between solves
    are those solved."""

    def __init__(self, P: FloatArray, q: FloatArray, problem: _DaqpProblem, linear: bool = False) -> None:
        self.P, self.q, self.problem = P, q, problem
        self.qp = daqp_direct.Batch(P, q, problem.matrix, problem.upper, problem.lower, problem.sense, **_prox(linear))

    def solve_all(self, rows: NDArray[np.intp]) -> tuple[FloatArray, FloatArray, NDArray[np.bool_]]:
        """Problems ``rows``, in order: their primal solutions (len(rows), n), the duals of their
        inequality rows, and which have a solution (False where a problem is infeasible; its rows
        of the other two are then meaningless)."""
        flags = self.qp.solve_many(rows.tolist())
        x, z = self.qp.x[rows], self.qp.lam[rows]
        for j in np.flatnonzero(flags < 1).tolist():  # infeasible, or daqp failed: Clarabel decides
            answer = self.fallback(int(rows[j]), int(flags[j]))
            if answer is not None:
                flags[j], x[j], z[j] = 1, answer.x, answer.z
        return x, z, flags >= 1

    def fallback(self, i: int, exitflag: int) -> _Solved | None:
        """:func:`_daqp_answer` of problem ``i`` after daqp's ``exitflag``: None if infeasible,
        Clarabel's answer if daqp failed, else daqp's."""
        problem = self.problem
        P, q = (self.P[i] if self.P.ndim == 3 else self.P), (self.q[i] if self.q.ndim == 2 else self.q)
        return _daqp_answer(exitflag, self.qp.x[i], self.qp.lam[i], P, q, problem.matrix[i], problem.upper[i], 0)


def _clarabel(
    P: FloatArray, q: FloatArray, G: FloatArray, h: FloatArray, A: FloatArray, b: FloatArray, cones: FloatArray
) -> _Solved | None:
    """As :func:`_qp` plus second-order cones ``cones[c] @ x ∈ SOC³`` (first row the bound),
    solved by Clarabel (interior point)."""
    import clarabel

    n = P.shape[0]
    matrix = _csc(np.vstack([A.reshape(-1, n), G, -cones.reshape(-1, n)]))
    rhs = np.concatenate([b, h, np.zeros(3 * len(cones))])
    kinds = [clarabel.ZeroConeT(len(b)), clarabel.NonnegativeConeT(len(h))]
    kinds += [clarabel.SecondOrderConeT(3) for _ in range(len(cones))]
    settings = clarabel.DefaultSettings()
    settings.verbose = False
    solution = clarabel.DefaultSolver(_csc(np.triu(P)), q, matrix, rhs, kinds, settings).solve()
    if solution.status not in (clarabel.SolverStatus.Solved, clarabel.SolverStatus.AlmostSolved):
        return None
    z = np.asarray(solution.z)
    return _Solved(np.asarray(solution.x), z[len(b) : len(b) + len(h)], z[len(b) + len(h) :].reshape(-1, 3)[:, 0])


def _csc(matrix: FloatArray) -> sparse.csc_matrix:
    """``matrix`` (r, c) as a CSC matrix of its nonzero entries, each column's in row order: what
    ``scipy.sparse.csc_matrix(matrix)`` gives, made from the index arrays at a quarter of its cost."""
    nonzero = matrix.T != 0
    starts = np.zeros(matrix.shape[1] + 1, dtype=np.int32)
    np.cumsum(nonzero.sum(axis=1), out=starts[1:])
    return sparse.csc_matrix((matrix.T[nonzero], np.nonzero(nonzero)[1].astype(np.int32), starts), shape=matrix.shape)


@lru_cache(maxsize=32)
def _ridge(n: int) -> FloatArray:
    """``RIDGE·I`` of size n (read-only, shared)."""
    ridge = RIDGE * np.eye(n)
    ridge.flags.writeable = False
    return ridge


def _block_diag(blocks: FloatArray) -> FloatArray:
    """Block-diagonal matrices of ``blocks`` (..., k, r, c) → (..., k·r, k·c)."""
    *lead, k, r, c = blocks.shape
    out = np.zeros((*lead, k * r * k * c))
    out[..., _diagonal_blocks(k, r, c)] = blocks.reshape(*lead, -1)
    return out.reshape(*lead, k * r, k * c)


@lru_cache(maxsize=64)
def _diagonal_blocks(k: int, r: int, c: int) -> NDArray[np.intp]:
    """Flat indices, in ``blocks``' (k, r, c) order, of the diagonal blocks of a (k·r, k·c) matrix."""
    leg, row, col = np.meshgrid(np.arange(k), np.arange(r), np.arange(c), indexing="ij")
    return ((leg * r + row) * (k * c) + leg * c + col).reshape(-1)


def _block_rows(blocks: FloatArray, feet: NDArray[np.intp], k: int) -> FloatArray:
    """Rows (..., len(feet)·r, 3k) that apply ``blocks[..., j, :, :]`` (r, 3) to the force of
    foot ``feet[j]``."""
    *lead, s, r, _ = blocks.shape
    out = np.zeros((*lead, s, r, k, 3))
    for j, foot in enumerate(feet.tolist()):
        out[..., j, :, foot, :] = blocks[..., j, :, :]
    return out.reshape(*lead, s * r, 3 * k)
