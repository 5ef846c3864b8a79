"""The gait planner: book presets, stance and swing feet, FK through pinocchio, rates, errors."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pinocchio as pin
import pytest

from hexlab import presets
from hexlab.kinematics import UnreachableFootError
from hexlab.pipeline import pinocchio_states, robot_model
from hexlab.planner import MotionPlan, plan
from hexlab.scenario import Scenario

DEG = np.pi / 180.0


@pytest.fixture(scope="module")
def plans() -> dict[str, MotionPlan]:
    return {name: plan(presets.load(name)) for name in presets.names()}


def test_book_cycle_times_within_one_step(plans: dict[str, MotionPlan]) -> None:
    for name, book, h in (("book-3.3.1", [2.45, 2.05, 2.45], 0.05), ("book-3.3.2", [2.05, 1.80, 2.05], 0.01)):
        durations = np.diff(np.concatenate([[0.0], plans[name].cycle_ends]))
        np.testing.assert_allclose(durations, book, atol=h + 1e-9)


def test_book_distances_are_n_strides(plans: dict[str, MotionPlan]) -> None:
    assert plans["book-3.3.1"].distance == pytest.approx(3 * 0.15 / 0.5)
    assert plans["book-3.3.2"].distance == pytest.approx(3 * 0.028733 / 0.75)
    base = plans["book-3.3.1"].base_position
    assert base[-1, 1] - base[0, 1] == pytest.approx(0.9, abs=1e-9)


def test_book_332_leg3_ranges(plans: dict[str, MotionPlan]) -> None:
    """Book Fig. 3.17: β32 ∈ (−22.5°, −7.5°) and β33 ∈ (−87.5°, −45°) for leg 3.

    The preset uses the book's printed crab rule (each swing one body stroke s0); the range ends
    are held to ±5°. The no-drift stride rule gives a β33 span of only ≈ 31°
    against the book's 42.5° (docs/physics.md, "Book case 3.3.2 joint ranges").
    """
    q = plans["book-3.3.2"].q[:, 2] / DEG
    np.testing.assert_allclose([q[:, 1].min(), q[:, 1].max()], [-22.5, -7.5], atol=5.0)
    np.testing.assert_allclose([q[:, 2].min(), q[:, 2].max()], [-87.5, -45.0], atol=5.0)
    assert np.ptp(q[:, 0]) < 2.0  # θ31 nearly constant: the leg plane contains the crab direction


def test_book_crab_rule_swings_one_stroke_and_the_feet_fall_behind(plans: dict[str, MotionPlan]) -> None:
    """``foothold_rule = "stroke"``: every swing covers s0 along the crab axis while the body moves
    S = s0/DF per cycle, so each foot ends the run n·(S − s0) further behind its neutral place than
    it started, the drift centred on neutral; the run says so in its warnings."""
    motion = plans["book-3.3.2"]
    s0, stride = 0.028733, 0.028733 / 0.75
    crab = np.array([np.sin(70 * DEG), np.cos(70 * DEG)])
    feet_g = motion.feet @ motion.terrain.orientation
    base_g = motion.base_position @ motion.terrain.orientation
    for leg in range(6):
        down = motion.contact[:, leg]
        lifts = np.flatnonzero(down[:-1] & ~down[1:])
        lands = np.flatnonzero(~down[:-1] & down[1:]) + 1
        for a, b in zip(lifts, lands[lands > lifts[0]]):
            np.testing.assert_allclose(feet_g[b, leg, :2] - feet_g[a, leg, :2], s0 * crab, atol=1e-9)
        lead = (feet_g[[0, -1], leg, :2] - base_g[[0, -1], :2]) @ crab
        np.testing.assert_allclose(lead[0] - lead[1], len(lifts) * (stride - s0), atol=1e-9)
    assert any("9.6 mm per cycle" in w for w in motion.warnings)


def test_book_stride_rule_reproduces_the_initial_coxa_angles(plans: dict[str, MotionPlan]) -> None:
    """Case 3.3.1 lists θ_i1 = ±20° at t = 0; with the book's foothold rule (each foot s0(1/2 − e)
    ahead of neutral by its phase; docs/physics.md, "Footholds") the IK gives
    (−20, −20, +20, +20, −20, −20)°."""
    theta = plans["book-3.3.1"].q[0, :, 0] / DEG
    np.testing.assert_allclose(theta, [-20, -20, 20, 20, -20, -20], atol=1.0)
    np.testing.assert_allclose(plans["book-3.3.2"].q[0, :, 0] / DEG, 20.0, atol=1e-6)  # 90° − θc, all legs


def test_book_stride_rule_swings_one_stride_along_the_motion(plans: dict[str, MotionPlan]) -> None:
    motion = plans["book-3.3.1"]
    for leg in range(6):
        down = motion.contact[:, leg]
        lifts = np.flatnonzero(down[:-1] & ~down[1:])
        lands = np.flatnonzero(~down[:-1] & down[1:]) + 1
        for a, b in zip(lifts, lands[lands > lifts[0]]):
            step = motion.feet[b, leg] - motion.feet[a, leg]
            np.testing.assert_allclose(step[:2], [0.0, 0.30], atol=1e-9)  # S = s0/DF along +Y


def test_stance_feet_stay_put_and_swing_feet_clear_the_ground(plans: dict[str, MotionPlan]) -> None:
    for name, motion in plans.items():
        world = motion.terrain.orientation
        feet_g = motion.feet @ world
        for leg in range(6):
            down = motion.contact[:, leg]
            steps = np.flatnonzero(down[1:] & down[:-1])
            moved = np.linalg.norm(feet_g[steps + 1, leg] - feet_g[steps, leg], axis=-1)
            assert moved.max(initial=0.0) < 1e-9, (name, leg)
            if motion.scenario.terrain.landing_heights is None:
                air = ~down
                ground = motion.terrain.height(feet_g[air, leg, 0], feet_g[air, leg, 1])
                assert np.all(feet_g[air, leg, 2] >= ground - 1e-9), (name, leg)
                on = motion.terrain.height(feet_g[down, leg, 0], feet_g[down, leg, 1])
                np.testing.assert_allclose(feet_g[down, leg, 2], on, atol=1e-9)


def test_slip_is_bounded_by_speed_times_time() -> None:
    scenario = presets.load("tripod-flat").with_overrides({"slip.speed": 0.004, "slip.angle_deg": 30.0})
    motion = plan(scenario)
    feet = motion.feet
    for leg in range(6):
        down = motion.contact[:, leg]
        steps = np.flatnonzero(down[1:] & down[:-1])
        step = np.linalg.norm(feet[steps + 1, leg] - feet[steps, leg], axis=-1)
        assert step.max() <= 0.004 * scenario.time_step + 1e-12
        assert step.max() > 0.5 * 0.004 * scenario.time_step  # it really slips
        direction = (feet[steps + 1, leg] - feet[steps, leg])[step > 1e-9]
        angles = np.arctan2(direction[:, 1], direction[:, 0])
        np.testing.assert_allclose(angles, 30 * DEG, atol=1e-6)


def test_pinocchio_fk_of_planned_joints_reproduces_the_feet(plans: dict[str, MotionPlan]) -> None:
    for motion in plans.values():
        rm = robot_model(motion.robot)
        q, _, _ = pinocchio_states(rm, motion)
        data = rm.model.createData()
        for k in range(0, len(motion.t), max(1, len(motion.t) // 25)):
            pin.framesForwardKinematics(rm.model, data, q[k])
            for i, frame in enumerate(rm.foot_frames):
                np.testing.assert_allclose(data.oMf[frame].translation, motion.feet[k, i], atol=1e-9)


def test_analytic_rates_match_finite_differences_of_the_plan() -> None:
    scenario = presets.load("turning-left").with_overrides(
        {"time_step": 0.002, "motion.roll_rate_peak": 0.02, "motion.height_rate_peak": 0.003}
    )
    motion = plan(scenario)
    h = scenario.time_step
    q = motion.q
    fd = (q[2:] - q[:-2]) / (2 * h)
    fdd = (q[2:] - 2 * q[1:-1] + q[:-2]) / h**2
    # q̈ jumps where a STEP starts or ends (book Eqs. 3.41–3.43); a central difference straddling such an
    # instant is off by O(h·jump), so compare on the samples whose neighbourhood is smooth
    jump = np.abs(np.diff(motion.qdd, axis=0)).max(axis=(1, 2))
    ok = (jump[1:] < 3.0) & (jump[:-1] < 3.0)
    assert ok.mean() > 0.95
    # truncation error of the differences: h²/6·|q⃛| ≤ 1e-3 rad/s here
    np.testing.assert_allclose(motion.qd[1:-1][ok], fd[ok], atol=2e-3)
    np.testing.assert_allclose(motion.qdd[1:-1][ok], fdd[ok], atol=0.1)
    # everywhere: a central difference across a jump J of q̈ is off by at most h·J/2
    np.testing.assert_allclose(motion.qd[1:-1], fd, atol=0.5 * h * jump.max() + 2e-3)
    np.testing.assert_allclose(
        motion.base_velocity[1:-1], (motion.base_position[2:] - motion.base_position[:-2]) / (2 * h), atol=1e-5
    )


def test_crab_moves_at_the_crab_angle(plans: dict[str, MotionPlan]) -> None:
    motion = plans["bank-crab"]
    travel = (motion.base_position[-1] - motion.base_position[0]) @ motion.terrain.orientation
    assert np.degrees(np.arctan2(travel[0], travel[1])) == pytest.approx(70.0, abs=1e-6)


def test_crab_tan_relation_is_the_complementary_direction() -> None:
    """Eq. 3.66 as printed (ẏ = ẋ·tan θc) moves at 90° − θc from +Y; the neutral coxa angle stays
    the book's 90° − θc, so the leg planes now stand across the motion."""
    scenario = presets.load("bank-crab").with_overrides({"motion.crab_relation": "tan"})
    motion = plan(scenario)
    travel = (motion.base_position[-1] - motion.base_position[0]) @ motion.terrain.orientation
    assert np.degrees(np.arctan2(travel[0], travel[1])) == pytest.approx(20.0, abs=1e-6)
    travel_body = motion.feet[-1] - motion.feet[0]
    assert np.all(np.abs(travel_body[:, 0]) < np.abs(travel_body[:, 1]))  # the feet advance mostly along +Y


def test_turning_follows_its_radius(plans: dict[str, MotionPlan]) -> None:
    motion = plans["turning-left"]
    centre = np.array([-1.5, 0.0])  # left of the start, heading +Y
    radius = np.linalg.norm(motion.base_position[:, :2] - centre, axis=1)
    np.testing.assert_allclose(radius, 1.5, atol=1e-9)
    heading = np.arctan2(-motion.base_rotation[:, 0, 1], motion.base_rotation[:, 1, 1])
    assert heading[-1] == pytest.approx(motion.distance / 1.5, abs=1e-9)  # CCW yaw = arc / radius


def test_staircase_is_climbed(plans: dict[str, MotionPlan]) -> None:
    motion = plans["stairs-up"]
    assert motion.base_position[-1, 2] - motion.base_position[0, 2] >= 0.05 - 1e-3
    assert motion.feet[-1, :, 2].max() >= 0.10 - 1e-9  # front feet stand on the second step


def test_staircase_is_descended_with_the_body_pitched_to_the_feet(plans: dict[str, MotionPlan]) -> None:
    motion = plans["stairs-down"]
    assert motion.base_position[-1, 2] - motion.base_position[0, 2] <= -0.05 + 1e-3
    assert motion.feet[-1, :, 2].min() <= -0.10 + 1e-9  # front feet stand two steps down
    pitch = np.degrees(np.arctan2(motion.base_rotation[:, 2, 1], motion.base_rotation[:, 1, 1]))
    # nose down, by at most the slope between a foot row one rise down and the rows behind
    assert pitch.max() < 0.01 and -20.0 < pitch.min() < -5.0
    untilted = presets.load("stairs-down").with_overrides({"motion.tilt_to_ground": False})
    with pytest.raises(UnreachableFootError, match=r"leg 1 .* at t = "):
        plan(untilted)  # level, the front legs cannot reach the lower steps


@pytest.mark.parametrize(
    ("name", "overrides"),
    [
        ("stairs-down", {"gait.cycles": 6}),
        ("rough-ground", {"motion.kind": "turning", "motion.tilt_to_ground": True, "gait.cycles": 2}),
    ],
    ids=["stairs-down", "rough-turning"],
)
def test_tilted_trunk_rates_match_finite_differences(name: str, overrides: dict[str, object]) -> None:
    motion = plan(presets.load(name).with_overrides({"time_step": 0.005, **overrides}))
    h = motion.scenario.time_step
    rot = motion.base_rotation
    # ω from the rotation: [ω]× ≈ (R(t+h) − R(t−h))/(2h) · R(t)ᵀ
    skew = np.einsum("nij,nkj->nik", (rot[2:] - rot[:-2]) / (2 * h), rot[1:-1])
    omega_fd = np.stack([skew[:, 2, 1], skew[:, 0, 2], skew[:, 1, 0]], axis=-1)
    assert np.abs(motion.omega[:, :2]).max() > 0.005  # it really tilts
    np.testing.assert_allclose(motion.omega[1:-1], omega_fd, atol=2e-3)
    alpha_fd = (motion.omega[2:] - motion.omega[:-2]) / (2 * h)
    np.testing.assert_allclose(motion.omega_dot[1:-1], alpha_fd, atol=0.05 * np.abs(motion.omega_dot).max())


PLANE_SLOPES = (0.06, 0.04)  # dh/dx, dh/dy of a plane given as a height map


@pytest.mark.parametrize(
    "motion",
    [
        {"motion.kind": "straight", "motion.initial_yaw_deg": 30.0},
        {"motion.kind": "crab", "motion.crab_angle_deg": 70.0},
        {"motion.kind": "turning", "motion.turn_radius": 1.0},
    ],
    ids=["straight-yawed", "crab", "turning"],
)
def test_tilt_puts_the_body_axis_on_the_ground_normal(motion: dict[str, object]) -> None:
    grid = np.linspace(-3.0, 3.0, 61)
    heights = PLANE_SLOPES[0] * grid[None, :] + PLANE_SLOPES[1] * grid[:, None]
    scenario = presets.load("tripod-flat").with_overrides(
        {
            "terrain.kind": "heightmap",
            "terrain.heightmap": {"x": grid.tolist(), "y": grid.tolist(), "z": heights.tolist()},
            "motion.tilt_to_ground": True,
            "gait.cycles": 2,
            "gait.stroke": 0.05,
            **motion,
        }
    )
    plan_ = plan(scenario)
    normal = np.array([-PLANE_SLOPES[0], -PLANE_SLOPES[1], 1.0]) / np.linalg.norm([*PLANE_SLOPES, 1.0])
    np.testing.assert_allclose(plan_.base_rotation[:, :, 2], np.broadcast_to(normal, (len(plan_.t), 3)), atol=1e-9)


@pytest.mark.parametrize("name", ["slope-up", "bank-crab", "rough-ground", "stairs-up", "stairs-down"])
def test_terrain_presets_run_to_the_end(plans: dict[str, MotionPlan], name: str) -> None:
    motion = plans[name]
    assert motion.t[-1] == pytest.approx(motion.cycle_ends[-1])
    assert np.isfinite(motion.q).all()


@pytest.mark.parametrize(
    ("overrides", "pattern"),
    [
        (
            ["stance.spread=0.209", "gait.stroke=0.2", "motion.speed=0.2"],
            r"leg \d \(.*\) cannot reach .* at t = \d+\.\d+ s",
        ),
        (["stance.body_height=0.2", "stance.spread=0.27"], r"leg \d .* at t = 0\.000 s"),
    ],
)
def test_unreachable_request_exits_with_leg_and_time(overrides: list[str], pattern: str) -> None:
    args = [sys.executable, "-m", "hexlab.cli", "simulate", "--preset", "tripod-flat", "--kinematics-only"]
    for o in overrides:
        args += ["--set", o]
    proc = subprocess.run(args, capture_output=True, text=True)
    assert proc.returncode == 3
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in proc.stderr
    import re

    assert re.search(pattern, lines[0]), lines[0]


def test_scenario_round_trips_and_names_bad_fields() -> None:
    scenario = presets.load("book-3.3.1")
    assert Scenario.model_validate_json(scenario.model_dump_json()) == scenario
    with pytest.raises(ValueError, match=r"gait.duty_factor"):
        scenario.with_overrides({"gait.duty_factor": 0.3})
    with pytest.raises(KeyError, match="no field 'speeed'"):
        scenario.with_overrides({"motion.speeed": 1})


@pytest.mark.parametrize(
    "terrain",
    [
        {},
        {"terrain.kind": "stairs"},
        {"terrain.kind": "stairs", "terrain.stair_direction": "down"},
        {"terrain.kind": "rough"},
        {"terrain.slope_deg": 10.0},
        {"terrain.bank_deg": 10.0},
    ],
    ids=["flat", "stairs-up", "stairs-down", "rough", "slope", "bank"],
)
@pytest.mark.parametrize("motion", ["straight", "crab", "turning"])
def test_the_lab_default_takes_every_motion_and_terrain(motion: str, terrain: dict[str, object]) -> None:
    """The lab opens on the default preset; each Motion and Terrain choice from it must walk."""
    motion_plan = plan(presets.load(presets.DEFAULT).with_overrides({"motion.kind": motion, **terrain}))
    assert motion_plan.t[-1] == pytest.approx(motion_plan.cycle_ends[-1])


@pytest.mark.parametrize("angle", [20.0, 45.0, 70.0, 90.0])
def test_the_lab_default_crabs_at_every_angle(angle: float) -> None:
    motion_plan = plan(
        presets.load(presets.DEFAULT).with_overrides({"motion.kind": "crab", "motion.crab_angle_deg": angle})
    )
    travel = motion_plan.base_position[-1] - motion_plan.base_position[0]
    assert np.degrees(np.arctan2(travel[0], travel[1])) == pytest.approx(angle, abs=1e-6)


# ---- inputs a user of the book needs ------------------------------------------------------------
def test_per_leg_coxa_angles_turn_each_leg_plane() -> None:
    from hexlab.planner import neutral_feet

    angles = [10.0, -5.0, 0.0, 20.0, -15.0, 3.0]
    scenario = presets.load("tripod-flat").with_overrides({"stance.coxa_deg": angles, "stance.shift": 0.0})
    robot = scenario.robot.build()
    rel = neutral_feet(scenario, robot)[:, :2] - robot.hip_array[:, :2]
    # the leg plane (through the hip, offset d from it) is turned by θ: the foot's angle about the
    # hip changes by exactly θ from the straight stance
    straight = neutral_feet(scenario.with_overrides({"stance.coxa_deg": 0.0}), robot)[:, :2] - robot.hip_array[:, :2]
    turned = np.degrees(np.arctan2(rel[:, 1], rel[:, 0]) - np.arctan2(straight[:, 1], straight[:, 0]))
    np.testing.assert_allclose((turned + 180.0) % 360.0 - 180.0, angles, atol=1e-9)
    for bad, pattern in (([1.0] * 5, "has 5 values, expected one or six"), ([0.0] * 5 + [70.0], r"coxa_deg\[5\] = 70")):
        with pytest.raises(ValueError, match=pattern):
            presets.load("tripod-flat").with_overrides({"stance.coxa_deg": bad})


def test_align_to_turn_puts_every_leg_plane_through_the_turning_centre() -> None:
    from hexlab.planner import neutral_feet

    for direction, sign in (("left", -1.0), ("right", 1.0)):
        scenario = presets.load("turning-left").with_overrides(
            {"stance.align_to_turn": True, "motion.turn_direction": direction, "stance.shift": 0.0}
        )
        robot = scenario.robot.build()
        hips, feet = robot.hip_array[:, :2], neutral_feet(scenario, robot)[:, :2]
        centre = np.array([sign * scenario.motion.turn_radius, 0.0])
        # the leg plane stands at the lateral offset d from the hip; the line from the centre through
        # the hip is parallel to it: cross(foot − hip, hip − centre) = ±d·|foot − hip| … so check angles
        radial = np.arctan2(hips[:, 1] - centre[1], hips[:, 0] - centre[0])
        straight = neutral_feet(scenario.with_overrides({"stance.align_to_turn": False}), robot)[:, :2] - hips
        turn = np.arctan2((feet - hips)[:, 1], (feet - hips)[:, 0]) - np.arctan2(straight[:, 1], straight[:, 0])
        np.testing.assert_allclose(np.tan(turn), np.tan(radial), atol=1e-12)
        assert plan(scenario.with_overrides({"gait.cycles": 1})).q.shape[1] == 6  # it walks


def test_first_swing_chooses_which_tripod_lifts_first() -> None:
    base = presets.load("tripod-flat").with_overrides({"gait.cycles": 1})
    book = plan(base)
    other = plan(base.with_overrides({"gait.first_swing": 1}))
    first = lambda motion: set(np.flatnonzero(~motion.contact[np.argmax(~motion.contact.all(axis=1))]) + 1)  # noqa: E731
    assert first(book) == {2, 3, 6}
    assert first(other) == {1, 4, 5}
    wave = plan(base.with_overrides({"gait.duty_factor": 0.75, "gait.first_swing": 4}))
    assert first(wave) == {4}


def test_start_height_and_stairs_measured_from_the_start() -> None:
    base = presets.load("tripod-flat").with_overrides({"gait.cycles": 1})
    assert plan(base.with_overrides({"motion.start_height": 0.12})).base_position[0, 2] == pytest.approx(0.12)
    assert plan(base).base_position[0, 2] == pytest.approx(base.stance.body_height)
    stairs = base.with_overrides({"terrain.kind": "stairs", "motion.start_y": 1.0, "terrain.stair_start": 0.35})
    terrain = plan(stairs).terrain
    assert terrain.height(0.0, 1.34) == 0.0 and terrain.height(0.0, 1.36) == pytest.approx(stairs.terrain.stair_rise)


def test_reach_is_checked_at_the_samples_as_docs_physics_md_says() -> None:
    """docs/physics.md (Reach errors): leg 2 of this crab run swings past full reach for about
    24 ms before its touchdown; time steps whose samples fall in that window report it, the
    others step over it, and the finest grid finds its start."""
    crab = presets.load("tripod-flat").with_overrides(
        {
            "gait.cycles": 1,
            "motion.speed": 0.33,
            "gait.stroke": 0.085,
            "stance.spread": 0.13,
            "stance.body_height": 0.152,
            "gait.swing_height": 0.049,
            "motion.kind": "crab",
            "motion.crab_angle_deg": 52.6,
        }
    )
    for h in (0.04, 0.03):
        plan(crab.with_overrides({"time_step": h}))
    for h, at in ((0.02, 0.5), (0.002, 0.484)):
        with pytest.raises(UnreachableFootError) as err:
            plan(crab.with_overrides({"time_step": h}))
        assert (err.value.leg, err.value.kind) == (2, "beyond reach") and err.value.time == pytest.approx(at)
        assert 0.0 < err.value.distance - err.value.limit < 1e-3
