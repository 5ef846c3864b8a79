"""daqp's C solver called directly (hexlab.daqp_direct) answers as ``daqp.solve`` does, bit for bit,
the batched force distribution of a run equals the step-by-step one, and the problems handed to
daqp without their equalities have the full problems' answers."""

from __future__ import annotations

from importlib.metadata import version

import daqp
import numpy as np
import pytest

import hexlab.distribution
from hexlab import daqp_direct, presets
from hexlab.contact import terrain_basis
from hexlab.distribution import (
    DUAL_TOLERANCE,
    FootConstraints,
    FootRun,
    _reduction,
    _steps,
    distribute,
    distribute_run,
)
from hexlab.dynamics import AffineRun, InverseDynamics
from hexlab.pipeline import contact_params, foot_geometry, pinocchio_states, robot_model
from hexlab.planner import MotionPlan, plan


def _problems(count: int = 40, seed: int = 3) -> tuple[np.ndarray, ...]:
    """Random strictly convex QPs of a distribution's shape: 9 unknowns, 6 equalities, 24 rows ≤;
    every fourth infeasible."""
    rng = np.random.default_rng(seed)
    n, rows = 9, 30
    M = rng.normal(size=(count, n, n))
    H = M @ M.transpose(0, 2, 1) + np.eye(n)
    f = rng.normal(size=(count, n))
    A = rng.normal(size=(count, rows, n))
    upper = rng.uniform(0.5, 2.0, size=(count, rows))
    upper[:, :6] = rng.normal(scale=0.1, size=(count, 6))
    lower = np.full((count, rows), -1e30)
    lower[:, :6] = upper[:, :6]
    A[::4, 7] = -A[::4, 6]  # every fourth problem asks a·x ≤ −1 and −a·x ≤ −1: infeasible
    upper[::4, 6:8] = -1.0
    sense = np.zeros(rows, dtype=np.int32)
    sense[:6] = 5
    return H, f, A, upper, lower, sense


def test_the_locked_daqp_is_called_directly() -> None:
    assert version("daqp").startswith(daqp_direct.LAYOUT_VERSIONS)
    assert daqp_direct.DIRECT


def test_the_proximal_settings_sit_where_daqp_keeps_them() -> None:
    """daqp's default settings read at the offsets written for ``eps_prox`` and ``eta_prox`` are
    the defaults ``daqp.solve`` declares; values given are written there."""
    import ctypes
    import inspect

    defaults = inspect.signature(daqp.solve).parameters
    read = lambda buffer, offset: ctypes.c_double.from_buffer(buffer, offset).value  # noqa: E731
    plain = daqp_direct._settings(None, None)
    assert read(plain, daqp_direct._EPS_PROX_OFFSET) == defaults["eps_prox"].default
    assert read(plain, daqp_direct._ETA_PROX_OFFSET) == defaults["eta_prox"].default
    given = daqp_direct._settings(1e-3, 1e-12)
    assert (read(given, daqp_direct._EPS_PROX_OFFSET), read(given, daqp_direct._ETA_PROX_OFFSET)) == (1e-3, 1e-12)


@pytest.mark.parametrize("direct", [True, False])
def test_answers_equal_daqp_solve_bit_for_bit(direct: bool, monkeypatch: pytest.MonkeyPatch) -> None:
    if not direct:
        monkeypatch.setattr(daqp_direct, "_LIB", None)
    H, f, A, upper, lower, sense = _problems()
    batch = daqp_direct.Batch(H, f, A, upper, lower, sense)
    solved = 0
    for i in range(len(A)):
        exitflag = batch.solve(i)
        x, _, expected, info = daqp.solve(H[i], f[i], A[i], upper[i], lower[i], sense)
        assert exitflag == expected
        if exitflag >= 1:
            solved += 1
            assert np.array_equal(batch.x[i], x) and np.array_equal(batch.lam[i], info["lam"])
    assert solved == len(A) - len(A[::4])  # the infeasible ones have exit flag −1


@pytest.mark.parametrize("direct", [True, False])
def test_solve_many_is_solve_of_each_in_order(direct: bool, monkeypatch: pytest.MonkeyPatch) -> None:
    """The loop of foreign calls gives each problem's exit flag, x and multipliers as one
    :meth:`Batch.solve` per problem does, bit for bit, in any order and with repeats."""
    if not direct:
        monkeypatch.setattr(daqp_direct, "_LIB", None)
    H, f, A, upper, lower, sense = _problems()
    one, many = daqp_direct.Batch(H, f, A, upper, lower, sense), daqp_direct.Batch(H, f, A, upper, lower, sense)
    order = [5, 0, 3, 3, 11, 4, 8]
    flags = many.solve_many(order)
    assert flags.tolist() == [one.solve(i) for i in order] and -1 in flags.tolist()
    for i, flag in zip(order, flags.tolist()):
        if flag >= 1:  # (an infeasible problem's x and multipliers mean nothing)
            assert np.array_equal(many.x[i], one.x[i]) and np.array_equal(many.lam[i], one.lam[i])


def test_a_shared_zero_hessian_with_the_proximal_weight_is_an_lp() -> None:
    _, _, A, upper, lower, sense = _problems(seed=5)
    n = A.shape[2]
    P, q = np.zeros((n, n)), np.linspace(-1.0, 1.0, n)
    batch = daqp_direct.Batch(P, q, A, upper, lower, sense, eps_prox=1e-3)
    for i in range(len(A)):
        exitflag = batch.solve(i)
        x, _, expected, info = daqp.solve(P, q, A[i], upper[i], lower[i], sense, eps_prox=1e-3)
        assert exitflag == expected
        if exitflag >= 1:
            assert np.array_equal(batch.x[i], x) and np.array_equal(batch.lam[i], info["lam"])


def test_rows_rewritten_between_solves_are_the_rows_solved() -> None:
    H, f, A, upper, lower, sense = _problems(count=1)
    batch = daqp_direct.Batch(H, f, A, upper, lower, sense)
    batch.solve(0)
    first = batch.x[0].copy()
    f[0] += 1.0  # the arrays are read at each solve, not copied
    batch.solve(0)
    x, *_ = daqp.solve(H[0], f[0], A[0], upper[0], lower[0], sense)
    assert not np.array_equal(batch.x[0], first) and np.array_equal(batch.x[0], x)


def test_arrays_it_cannot_pass_by_address_are_refused() -> None:
    H, f, A, upper, lower, sense = _problems(count=2)
    with pytest.raises(TypeError, match="C-contiguous float64"):
        daqp_direct.Batch(H, f, A[:, :, ::-1], upper, lower, sense)
    with pytest.raises(TypeError, match="int32"):
        daqp_direct.Batch(H, f, A, upper, lower, sense.astype(np.int64))


def _dynamics(preset: str) -> tuple[MotionPlan, AffineRun, np.ndarray]:
    """A preset's plan, its steps' torque maps and the terrain normals under the feet (n, 6, 3), G."""
    motion = plan(presets.load(preset))
    rm = robot_model(motion.robot)
    q, v, a = pinocchio_states(rm, motion)
    gammas, normals, _, _ = foot_geometry(motion, contact_params(motion))
    return motion, InverseDynamics(rm).steps(q, v, a, gammas), normals


@pytest.mark.parametrize("preset", ["tripod-flat", "bank-crab"])
def test_the_batched_distribution_of_a_run_equals_the_step_by_step_one(preset: str) -> None:
    motion, steps, normals = _dynamics(preset)
    bases = motion.terrain.orientation @ terrain_basis(normals)
    feet = [FootConstraints(bases[k], mu=motion.terrain.mu, model="pyramid4") for k in range(len(motion.t))]
    limit = motion.robot.torque_limit
    run = distribute_run(steps, motion.contact, feet, limit)
    assert sum(d.feasible for d in run) > len(run) // 2
    for k in range(0, len(run), 3):
        one = distribute(steps[k], motion.contact[k], feet[k], limit)
        got = run[k]
        assert np.array_equal(got.forces, one.forces) and np.array_equal(got.torques, one.torques)
        assert (got.feasible, got.tipping, got.binding) == (one.feasible, one.tipping, one.binding)
        assert got.friction.mu == one.friction.mu or (np.isnan(got.friction.mu) and np.isnan(one.friction.mu))
        if one.friction.forces is not None:
            assert got.friction.forces is not None and np.array_equal(got.friction.forces, one.friction.forces)


def test_where_daqp_fails_without_proof_clarabel_decides(monkeypatch: pytest.MonkeyPatch) -> None:
    motion, steps, normals = _dynamics("tripod-flat")
    feet = [FootConstraints(terrain_basis(normals[k]), mu=motion.terrain.mu) for k in range(len(motion.t))]
    limit = motion.robot.torque_limit
    expected = distribute_run(steps, motion.contact, feet, limit)
    solve_many = daqp_direct.Batch.solve_many
    failed: list[int] = []

    def failing(self: daqp_direct.Batch, indices: list[int]) -> np.ndarray:
        flags = solve_many(self, indices)
        for j, i in enumerate(indices):
            if i % 7 == 0 and flags[j] >= 1:  # every seventh problem: a failure that proves nothing
                failed.append(i)
                flags[j] = -6
        return flags

    monkeypatch.setattr(daqp_direct.Batch, "solve_many", failing)
    got = distribute_run(steps, motion.contact, feet, limit)
    assert len(failed) > 50
    for one, other in zip(got, expected):
        assert one.feasible == other.feasible
        np.testing.assert_allclose(one.forces, other.forces, atol=1e-4)
        assert one.friction.mu == pytest.approx(other.friction.mu, abs=1e-5)


def test_runs_of_steps_are_sequences_of_their_steps() -> None:
    motion, run, normals = _dynamics("bank-crab")
    listed = [run[k] for k in range(len(run))]
    again = AffineRun.of(listed)
    assert len(again) == len(run) and np.array_equal(again.U, run.U) and np.array_equal(again.b_base, run.b_base)
    assert np.array_equal(run[3:5].V, run.V[3:5]) and run[4].A_base.shape == (6, 6, 3)
    feet = [FootConstraints(terrain_basis(normals[k]), mu=0.5, model="pyramid8") for k in range(len(run))]
    feet_run = FootRun.of(feet)
    assert feet_run is not None and feet_run.model == "pyramid8" and np.array_equal(feet_run[7].basis, feet[7].basis)
    assert FootRun.of(feet[:2] + [FootConstraints(feet[2].basis, mu=0.4)]) is None  # two μ: no one run
    limit = motion.robot.torque_limit
    from_lists = distribute_run(listed, motion.contact, feet, limit)
    from_runs = distribute_run(run, motion.contact, feet_run, limit)
    assert all(np.array_equal(x.forces, y.forces) and x.binding == y.binding for x, y in zip(from_lists, from_runs))


def test_the_equalities_reduction_is_the_least_norm_solution_and_an_orthonormal_rest() -> None:
    """F = F₀ + Z·w meets the rows for every w: rows·F₀ = rhs, rows·Z = 0, ZᵀZ = I, F₀ ⟂ Z (the
    least-norm solution); dependent rows are flagged and such a step keeps its full problem."""
    rng = np.random.default_rng(11)
    rows, rhs = rng.normal(size=(7, 6, 9)), rng.normal(size=(7, 6))
    rows[3, 5] = rows[3, 0] - 2.0 * rows[3, 1]  # step 3's rows are dependent
    origin, basis, reducible = _reduction(rows, rhs)
    assert reducible.tolist() == [True, True, True, False, True, True, True]
    ok = reducible
    np.testing.assert_allclose(np.einsum("mij,mj->mi", rows, origin)[ok], rhs[ok], atol=1e-12)
    np.testing.assert_allclose((rows @ basis)[ok], 0.0, atol=1e-12)
    np.testing.assert_allclose(basis.transpose(0, 2, 1) @ basis, np.broadcast_to(np.eye(3), (7, 3, 3)), atol=1e-12)
    np.testing.assert_allclose(np.einsum("mi,mij->mj", origin, basis)[ok], 0.0, atol=1e-12)
    assert _reduction(rows[:, :, :6], rhs)[2].tolist() == [False] * 7  # as many rows as unknowns: nothing to reduce


@pytest.mark.parametrize("preset", ["tripod-flat", "bank-crab"])
def test_the_reduced_qp_has_the_answer_of_the_full_one_solved_by_daqp_solve(preset: str) -> None:
    """The distribution hands daqp each step's QP without its equalities; the second route is
    ``daqp.solve`` on the full problem (the balance rows as equalities), step by step: the same
    forces to 1e-9 N and the same binding rows, on a tripod and on a DF 3/4 crab on a bank."""
    motion, steps, normals = _dynamics(preset)
    bases = motion.terrain.orientation @ terrain_basis(normals)
    feet = [FootConstraints(bases[k], mu=motion.terrain.mu) for k in range(len(motion.t))]
    limit = motion.robot.torque_limit
    run = distribute_run(steps, motion.contact, feet, limit)
    compared = 0
    for k, step in enumerate(_steps(steps, motion.contact, feet, limit, reduce=True)):
        if not run[k].feasible:
            continue
        g_tau, h_tau = step.torque_rows()
        faces = len(step.static) * step.sides
        matrix = np.vstack([step.A, -step.normals, g_tau, step.friction_rows(motion.terrain.mu)])
        upper = np.concatenate([step.b, np.zeros(len(step.legs)), h_tau, np.zeros(faces)])
        lower = np.concatenate([step.b, np.full(len(upper) - 6, -1e30)])
        sense = np.array([5] * 6 + [0] * (len(upper) - 6), dtype=np.int32)
        x, _, exitflag, info = daqp.solve(*step.objective(), matrix, upper, lower, sense)
        assert exitflag == 1
        np.testing.assert_allclose(run[k].forces[step.legs].reshape(-1), x, rtol=0, atol=1e-9)
        binding = [step.labels[r] for r in np.flatnonzero(np.abs(info["lam"][6:]) > DUAL_TOLERANCE)]
        assert run[k].binding == tuple(dict.fromkeys(binding))
        compared += 1
    assert compared > len(run) // 2
    # the reduction is daqp's alone: for the other solvers no step carries it
    assert all(step.reduced is None for step in _steps(steps, motion.contact, feet, limit, reduce=False))


def test_steps_whose_equalities_count_as_dependent_keep_their_full_problem(monkeypatch: pytest.MonkeyPatch) -> None:
    """With every step's rows counted as dependent, each step is solved in full (its QP and μ*
    programs with the equalities as rows): the same forces, binding rows and μ* as reduced."""
    motion, steps, normals = _dynamics("bank-crab")
    feet = [FootConstraints(terrain_basis(normals[k]), mu=motion.terrain.mu) for k in range(len(motion.t))]
    limit = motion.robot.torque_limit
    reduced = distribute_run(steps, motion.contact, feet, limit)
    monkeypatch.setattr(hexlab.distribution, "RANK_TOLERANCE", 2.0)  # no pivot is twice the largest
    full = distribute_run(steps, motion.contact, feet, limit)
    assert sum(d.feasible for d in full) > len(full) // 2
    for one, other in zip(full, reduced):
        np.testing.assert_allclose(one.forces, other.forces, rtol=0, atol=1e-9)
        assert (one.feasible, one.tipping, one.binding) == (other.feasible, other.tipping, other.binding)
        assert one.friction.mu == pytest.approx(other.friction.mu, abs=1e-9, nan_ok=True)
