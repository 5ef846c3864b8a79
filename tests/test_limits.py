"""Answers at the limits: unilateral contact, tipping, the exact μ needed, friction models, torque limits."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from hexlab import presets
from hexlab.contact import friction_face_directions, terrain_basis
from hexlab.distribution import MU_TOLERANCE, FootConstraints, distribute, required_mu
from hexlab.dynamics import AffineTorques, InverseDynamics
from hexlab.frames import rot_x
from hexlab.kinematics import inverse_kinematics
from hexlab.model import RobotModel
from hexlab.planner import neutral_feet
from hexlab.robot import GRAVITY, Robot
from hexlab.simulate import simulate

ALL = np.ones(6, dtype=bool)


def _static_step(robot: Robot, rm: RobotModel) -> tuple[AffineTorques, np.ndarray]:
    """The book's robot standing still on its six neutral feet (tripod-flat stance), P0 0.11 m up."""
    feet = neutral_feet(presets.load("tripod-flat"), robot)
    q = inverse_kinematics(robot, feet)
    base = np.array([0.0, 0.0, 0.11])
    config = rm.configuration(base, np.eye(3), q)
    zero = np.zeros(rm.model.nv)
    return InverseDynamics(rm).step(config, zero, zero, np.zeros((6, 3, 3))), feet + base


def _tilted(theta: float, mu: float = 1.0, model: str = "pyramid4") -> FootConstraints:
    """Feet on a plane tilted by θ about X (its downhill direction along e2, a pyramid face)."""
    normal = rot_x(theta) @ np.array([0.0, 0.0, 1.0])
    return FootConstraints(basis=np.broadcast_to(terrain_basis(normal), (6, 3, 3)), mu=mu, model=model)


@pytest.mark.parametrize("degrees", [5.0, 20.0, 35.0])
def test_static_stance_on_a_tilted_plane_needs_tan_theta(robot: Robot, robot_model: RobotModel, degrees: float) -> None:
    """Weight mg on feet whose normals lean by θ: ΣF_t/ΣF_n = tan θ, and vertical forces reach it
    at every foot, so μ*_cone = tan θ; the inscribed pyramids need tan θ / cos(π/sides)."""
    step, _ = _static_step(robot, robot_model)
    theta = np.radians(degrees)
    cone = required_mu(step, ALL, _tilted(theta, model="cone"), 6.0).mu
    pyramid4 = required_mu(step, ALL, _tilted(theta), 6.0).mu
    pyramid8 = required_mu(step, ALL, _tilted(theta, model="pyramid8"), 6.0).mu
    assert cone == pytest.approx(np.tan(theta), abs=1e-7)  # Clarabel's interior-point tolerance
    # the pyramids' programs are linear and solved to a vertex: exact to rounding
    assert pyramid4 == pytest.approx(np.sqrt(2.0) * np.tan(theta), abs=1e-12)
    assert pyramid8 == pytest.approx(np.tan(theta) / np.cos(np.pi / 8), abs=1e-12)


def test_required_mu_is_the_feasibility_threshold_found_by_bisection(robot: Robot, robot_model: RobotModel) -> None:
    """Second route: bisect on μ over the feasibility of the distribution itself."""
    step, _ = _static_step(robot, robot_model)
    tripod = np.array([True, False, False, True, True, False])
    for model in ("pyramid4", "pyramid8", "cone"):
        need = required_mu(step, tripod, _tilted(np.radians(12.0), model=model), 6.0).mu
        low, high = 0.0, 2.0
        for _ in range(40):
            mid = 0.5 * (low + high)
            ok = distribute(step, tripod, _tilted(np.radians(12.0), mu=mid, model=model), 6.0).feasible
            low, high = (low, mid) if ok else (mid, high)
        assert need == pytest.approx(high, abs=1e-5)
        assert distribute(step, tripod, _tilted(np.radians(12.0), mu=need * 1.001, model=model), 6.0).feasible


def _feasible_by_highs(
    affine: AffineTorques, stance: np.ndarray, feet: FootConstraints, limit: float, mu: float
) -> bool:
    """Third route, written apart from hexlab.distribution: is there a foot force F (G0) with the
    base balance ``A F = b``, ``F·n ≥ 0``, every pyramid face ``d·F_t ≤ μκ F_n`` and
    ``|V + U F| ≤ τ_max`` on the stance legs? Decided by HiGHS (simplex) to 1e-10 N."""
    from scipy.linalg import block_diag
    from scipy.optimize import linprog

    legs = np.flatnonzero(stance)
    sides = {"pyramid4": 4, "pyramid8": 8}[feet.model]
    directions, kappa = friction_face_directions(sides)
    u = block_diag(*affine.U[legs])
    v = affine.V[legs].reshape(-1)
    basis = feet.basis[legs]
    rows = [u, -u, block_diag(*[-b[:, 2][None, :] for b in basis])]
    rows += [block_diag(*[directions @ b[:, :2].T - mu * kappa * b[:, 2][None, :] for b in basis])]
    bounds = np.concatenate([limit - v, limit + v, np.zeros(len(legs)), np.zeros(len(legs) * sides)])
    A = np.concatenate([affine.A_base[leg] for leg in legs], axis=1)
    tight = {"primal_feasibility_tolerance": 1e-10, "dual_feasibility_tolerance": 1e-10}
    found = linprog(
        np.zeros(3 * len(legs)),
        A_ub=np.vstack(rows),
        b_ub=bounds,
        A_eq=A,
        b_eq=affine.b_base,
        bounds=(None, None),
        method="highs",
        options=tight,
    )
    return bool(found.status == 0)


@pytest.mark.parametrize(
    "preset, model, every",
    [("bank-crab", "pyramid4", 10), ("slope-up", "pyramid8", 10), ("rough-ground", "pyramid4", 1)],
)
def test_required_mu_of_a_run_is_the_threshold_found_by_highs(
    preset: str, model: str, every: int, monkeypatch: pytest.MonkeyPatch
) -> None:
    """μ* of every tenth step of a dynamic run (every step on rough ground) is exact: the step is
    feasible at μ*·(1 + 1e-9) and not at μ*·(1 − 1e-8) less twice the iteration's tolerance
    (about 1e-7 N of friction), decided by another LP solver. (μ* was once biased upward by up
    to 2e-6: its programs carried a ridge of 1e-10·I that daqp's dual scales by 1e10; and by up
    to 7e-7 on rough ground while daqp's proximal iterations stopped at its default progress
    tolerance, short of the programs' optima.) And one unit in the last place of the balance
    moves μ* by less than 1e-12."""
    import hexlab.pipeline

    calls: list[tuple] = []
    real = hexlab.pipeline.distribute_run

    def recording(affines, stances, feet, limit, **options):  # type: ignore[no-untyped-def]
        dists = real(affines, stances, feet, limit, **options)
        for step in zip(affines, stances, feet, dists):
            affine, stance, foot, dist = step
            calls.append((affine, stance, foot, limit, dist.friction.mu, dist.forces if dist.feasible else None))
        return dists

    monkeypatch.setattr(hexlab.pipeline, "distribute_run", recording)
    simulate(presets.load(preset).with_overrides({"dynamics.friction_model": model}))
    checked = 0
    for affine, stance, feet, limit, need, start in calls[::every]:
        if not np.isfinite(need) or need < 1e-3 or feet.slip_rows is not None:
            continue
        assert _feasible_by_highs(affine, stance, feet, limit, need * (1 + 1e-9))
        assert not _feasible_by_highs(affine, stance, feet, limit, need * (1 - 1e-8) - 2 * MU_TOLERANCE)
        nudged = dataclasses.replace(affine, b_base=affine.b_base * (1 + 2.3e-16))
        assert required_mu(nudged, stance, feet, limit, start=start).mu == pytest.approx(need, abs=1e-12)
        checked += 1
    assert checked >= 15


def test_a_support_line_away_from_the_com_tips_by_the_weight_times_the_distance(
    robot: Robot, robot_model: RobotModel
) -> None:
    """Hand-computed: on legs 1, 3, 5 alone (a line on the left) nothing pushing can balance the
    robot; the closest forces carry the weight on that line and miss the moment m·g·d, d the
    horizontal distance of the COM from the line."""
    step, feet = _static_step(robot, robot_model)
    left = np.array([True, False, True, False, True, False])
    flat = FootConstraints(basis=np.broadcast_to(terrain_basis([0.0, 0.0, 1.0]), (6, 3, 3)), mu=0.6)
    dist = distribute(step, left, flat, 6.0, zmp_outside=True)
    assert dist.tipping and not dist.feasible
    assert np.all(dist.forces[left, 2] >= 0.0) and np.all(dist.forces[~left] == 0.0)
    assert np.isnan(dist.friction.mu)
    assert dist.forces[:, 2].sum() == pytest.approx(robot.mass * GRAVITY, rel=1e-4)
    distance = abs(step.com[0] - feet[left, 0].mean())
    assert np.ptp(feet[left, 0]) < 1e-9  # the three left feet stand on one line x = const
    assert np.linalg.norm(dist.residual[3:]) == pytest.approx(robot.mass * GRAVITY * distance, rel=1e-3)


def test_book_331_tips_instead_of_pulling_and_says_over_which_edge() -> None:
    result = simulate(presets.load("book-3.3.1"))
    s, summary = result.series, result.summary
    fz = np.stack([s[f"f{i}_z"] for i in range(1, 7)], axis=1)
    assert fz.min() >= -1e-9  # the relaxed QP once carried −7.9 N on leg 5 at 5.55 s
    assert summary["tipping_steps"] == int(s["tipping"].sum()) > 0
    assert summary["tipping_first_s"] == pytest.approx(s["t"][np.argmax(s["tipping"])])
    tip = s["tipping"].astype(bool)
    assert np.all(s["zmp_margin_m"][tip] < 0.0)  # the needed ZMP lies outside the support
    assert np.all(s["unbalanced_moment_Nm"][tip] > 1e-3) and np.all(s["unbalanced_moment_Nm"][~tip] == 0.0)
    assert np.all(np.isnan(s["mu_required"][tip]))
    assert summary["mu_required_max"] is None
    lines = [w for w in summary["warnings"] if w.startswith("tipping:")]
    assert lines and all("would tip over the support edge of legs" in w for w in lines)
    assert {tuple(e["legs"]) for e in summary["tipping_edges"]} and sum(
        e["steps"] for e in summary["tipping_edges"]
    ) == tip.sum()
    assert not any("μ ≥ inf" in w for w in summary["warnings"])


def test_book_332_mu_required_is_the_threshold_of_the_run() -> None:
    """The run is feasible at 1.01·mu_required_max and not at 0.97·mu_required_max, and the value
    does not move with the μ set (it once read 2.335 at μ 0.3, 1.196 at 0.6, 1.061 at 0.7)."""
    base = presets.load("book-3.3.2")
    low = simulate(base)
    need = low.summary["mu_required_max"]
    assert low.summary["feasible"] is False and need > base.terrain.mu
    assert any(f"needs μ ≥ {need:.4g} in the four-sided pyramid" in w for w in low.summary["warnings"])
    above = simulate(base.with_overrides({"terrain.mu": 1.01 * need}))
    below = simulate(base.with_overrides({"terrain.mu": 0.97 * need}))
    assert above.summary["feasible"] is True and below.summary["feasible"] is False
    assert above.summary["mu_required_max"] == pytest.approx(need, abs=1e-5)
    # at rest on the 30° bank, first and last step: the hand-computed √2·tan 30° (once 6e-7 above)
    at_rest = low.series["mu_required"][[0, -1]]
    np.testing.assert_allclose(at_rest, np.sqrt(2.0) * np.tan(np.radians(30.0)), rtol=0, atol=1e-12)
    # the pyramid is inscribed in the cone: the cone needs less, at least cos(π/4) of it
    cone = low.summary["mu_required_cone_max"]
    assert friction_face_directions(4)[1] * need - 1e-6 <= cone <= need
    assert cone >= np.tan(np.radians(30.0))  # the 30° bank itself


def test_friction_models_order_and_the_summary_says_which() -> None:
    base = presets.load("book-3.3.2").with_overrides({"gait.cycles": 1})
    needs = {}
    for model in ("pyramid4", "pyramid8", "cone"):
        summary = simulate(base.with_overrides({"dynamics.friction_model": model})).summary
        assert summary["friction_model"] == model
        needs[model] = summary["mu_required_max"]
        assert summary["mu_required_cone_max"] == pytest.approx(
            needs.get("cone", summary["mu_required_cone_max"]), abs=1e-5
        )
    assert needs["cone"] < needs["pyramid8"] < needs["pyramid4"]
    assert needs["pyramid8"] * np.cos(np.pi / 8) == pytest.approx(needs["cone"], rel=0.02)
    feasible = simulate(base.with_overrides({"dynamics.friction_model": "cone", "terrain.mu": 1.01 * needs["cone"]}))
    assert feasible.summary["feasible"] is True


def test_touchdown_impacts_over_the_torque_limit_are_infeasible_and_named() -> None:
    smooth = simulate(presets.load("stairs-up"))
    spiky = simulate(presets.load("stairs-up").with_overrides({"dynamics.impact": "superpose"}))
    summary = spiky.summary
    assert smooth.summary["tau_impact_max_Nm"] is None
    assert summary["tau_max_Nm"] == pytest.approx(smooth.summary["tau_max_Nm"])  # the smooth peak stays visible
    assert summary["tau_impact_max_Nm"] > 6.0 and summary["feasible"] is False
    lines = [w for w in summary["warnings"] if w.startswith("impact torque: leg")]
    assert lines and all("exceeds ±6 N·m" in w and "worst" in w and "at t = " in w for w in lines)
    tau = np.abs(np.stack([spiky.series[f"tau{i}_{j}"] for i in range(1, 7) for j in ("coxa", "femur", "tibia")], 1))
    over = (tau > 6.0 + 1e-6).any(axis=1)
    assert over.any() and np.all(spiky.series["feasible"][over] == 0)  # no torque over the limit on a feasible row


@pytest.mark.parametrize("solver", ["daqp", "quadprog", "clarabel", "proxqp", "osqp", "highs"])
def test_every_installed_solver_gives_the_same_golden_case(solver: str) -> None:
    import qpsolvers

    if solver not in qpsolvers.available_solvers:
        pytest.skip(f"{solver} is not installed")
    base = presets.load("book-3.3.2").with_overrides({"gait.cycles": 1, "terrain.mu": 0.9})
    reference = simulate(base)
    result = simulate(base.with_overrides({"dynamics.solver": solver}))
    assert result.summary["feasible"] is True
    assert result.summary["P_av_W"] == pytest.approx(reference.summary["P_av_W"], rel=1e-4)
    assert result.summary["mu_required_max"] == pytest.approx(reference.summary["mu_required_max"], abs=1e-4)
    np.testing.assert_allclose(result.series["f3_z"], reference.series["f3_z"], atol=1e-3)


def test_an_unknown_solver_is_refused_with_the_installed_ones() -> None:
    with pytest.raises(ValueError, match=r"dynamics.solver = 'gurobi' is not installed; available: .*daqp"):
        presets.load("tripod-flat").with_overrides({"dynamics.solver": "gurobi"})


def test_binding_rows_are_the_active_ones() -> None:
    """Second route: a row named binding (nonzero dual) is one the forces sit on."""
    scenario = presets.load("book-3.3.2").with_overrides(
        {"gait.cycles": 1, "terrain.mu": 0.9, "robot.torque_limit": 2.05}
    )
    result = simulate(scenario)
    s = result.series
    forces = result.extras["forces"]
    torques = result.extras["torques"]
    seen_torque = seen_friction = 0
    for k in np.flatnonzero(s["feasible"]):
        for item in filter(None, str(s["binding"][k]).split(", ")):
            leg = int(item[1]) - 1
            if item.endswith(" torque"):
                joint = ("coxa", "femur", "tibia").index(item.split()[1])
                assert abs(torques[k, leg, joint]) == pytest.approx(2.05, abs=1e-6)
                seen_torque += 1
            elif item.endswith(" friction"):  # on a face of the pyramid, in the terrain frame of the bank
                local = terrain_basis(result.extras["plan"].terrain.orientation @ [0.0, 0.0, 1.0]).T @ forces[k, leg]
                assert max(abs(local[0]), abs(local[1])) == pytest.approx(0.9 / np.sqrt(2.0) * local[2], abs=1e-6)
                seen_friction += 1
    assert seen_torque > 10 and seen_friction > 10
    assert all("balance" in str(b) for b in s["binding"][s["tipping"] == 1])
