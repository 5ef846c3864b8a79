"""Gait planning: trunk path, footholds on the terrain, swing and slip paths, joint trajectories.

Everything is planned in the terrain frame G (the book's "dynamic" frame) and mapped to the world
G0 at the end with A^{G0G}. The plan is analytic: trunk rates are sums of cubic STEPs with exact
integrals (:class:`~hexlab.profiles.StepSum`), swing and slip paths are STEPs, so positions,
velocities and accelerations of trunk and feet are exact; joint rates and accelerations follow
from the leg Jacobian (:mod:`hexlab.kinematics`).

Choices where the book is silent are listed in docs/physics.md ("Gait planning").
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np
from numpy.typing import NDArray
from scipy.interpolate import CubicSpline

from hexlab.frames import bryant, bryant_angular_motion, matrix_to_quaternion, rot_z
from hexlab.gait import CycleClock, Gait
from hexlab.kinematics import (
    LegChain,
    UnreachableFootError,
    aggregate_com,
    inverse_kinematics,
    joint_motion,
    leg_chain,
    relative_foot_motion,
)
from hexlab.profiles import StepSum, step, step_accel, step_rate
from hexlab.robot import JOINT_NAMES, SIDE_SIGN, Robot
from hexlab.scenario import Scenario
from hexlab.terrain import FlatTerrain, Terrain

FloatArray = NDArray[np.float64]
DEG = math.pi / 180.0


@dataclass(frozen=True)
class TrunkState:
    """Trunk pose and its rates at a batch of times, in G: P0, ṙ, r̈ (n, 3); η, η̇, η̈ (n, 3)."""

    position: FloatArray
    velocity: FloatArray
    acceleration: FloatArray
    eta: FloatArray
    eta_rate: FloatArray
    eta_accel: FloatArray

    @property
    def rotation(self) -> FloatArray:
        """A^{G,L0} (n, 3, 3)."""
        return bryant(self.eta[:, 0], self.eta[:, 1], self.eta[:, 2])

    @cached_property
    def _angular(self) -> tuple[FloatArray, FloatArray]:
        return bryant_angular_motion(self.eta, self.eta_rate, self.eta_accel)

    @property
    def omega(self) -> FloatArray:
        """Angular velocity of the trunk, G components (n, 3), rad/s."""
        return self._angular[0]

    @property
    def omega_dot(self) -> FloatArray:
        """Angular acceleration of the trunk, G components (n, 3), rad/s²."""
        return self._angular[1]


@dataclass(frozen=True)
class MotionPlan:
    """A planned run: every quantity a time series over ``t`` (n,), world frame G0, SI units.

    Base: P0 position, A^{G0,L0}, velocity, acceleration, ω and ω̇ (world components). Legs:
    joint angles ``q`` (n, 6, 3) as (θ1, β2, β3) and their rates; feet P_i3 with their velocities
    and accelerations; ``contact`` (n, 6) support flags; ``com`` the aggregate COM. ``slip_velocity``
    is each foot's support-phase slip velocity in G (n, 6, 3).
    """

    scenario: Scenario
    robot: Robot
    terrain: Terrain
    gait: Gait
    t: FloatArray
    base_position: FloatArray
    base_rotation: FloatArray
    base_velocity: FloatArray
    base_acceleration: FloatArray
    omega: FloatArray
    omega_dot: FloatArray
    q: FloatArray
    qd: FloatArray
    qdd: FloatArray
    feet: FloatArray
    feet_velocity: FloatArray
    feet_acceleration: FloatArray
    contact: NDArray[np.bool_]
    slip_velocity: FloatArray
    com: FloatArray
    distance: float
    warnings: list[str] = field(default_factory=list)

    @property
    def cycle_ends(self) -> FloatArray:
        """End time of each gait cycle (s)."""
        return self.gait.clock.ends

    @cached_property
    def base_quaternion(self) -> FloatArray:
        """The base orientation A^{G0,L0} of every step as a unit quaternion (w, x, y, z), w ≥ 0,
        shape (n, 4); computed once for the result's columns, pinocchio's states and the lab."""
        return matrix_to_quaternion(self.base_rotation)

    @cached_property
    def legs(self) -> LegChain:
        """The legs' forward kinematics at ``q`` for every step (body frame L0, m); :func:`plan`
        keeps the chain it computed for the joint rates, so readers share it."""
        return leg_chain(self.robot, self.q)


def cycle_clock(scenario: Scenario) -> CycleClock:
    """Cycle end times of book Eqs. 3.102–3.105 (v_t0 = 0): S/v + Δt/2, then S/v each, the last + Δt/2.

    Args:
        scenario: the run (stroke s0, duty factor, speed v, ramp time Δt, cycles n).

    Returns:
        The clock of the n cycles, the last ending at t3 = n·S/v + Δt (s), with S = s0/DF.
    """
    stride = scenario.gait.stroke / scenario.gait.duty_factor
    period = stride / scenario.motion.speed
    n = scenario.gait.cycles
    ends: FloatArray = scenario.motion.ramp_time / 2.0 + period * np.arange(1, n + 1, dtype=float)
    ends[-1] = n * period + scenario.motion.ramp_time
    return CycleClock(ends=ends)


def time_grid(scenario: Scenario, t_end: float) -> FloatArray:
    """The sample times of a run: t = 0, h, 2h, … and the end time itself when it is not a multiple of h.

    Args:
        scenario: the run (its ``time_step`` h, s).
        t_end: the end time t3 (s).

    Returns:
        The times (s), shape ``(n,)``, increasing, the last equal to ``t_end``.
    """
    h = scenario.time_step
    t: FloatArray = np.arange(int(math.floor(t_end / h + 1e-9)) + 1, dtype=float) * h
    return t if t_end - t[-1] < 1e-9 else np.append(t, t_end)


# ---- trunk --------------------------------------------------------------------------------------
class TrunkPlan:
    """The trunk's path in G, evaluable at any time: ramps, per-cycle pulses, turning, terrain.

    Args:
        scenario: the run (its motion, stance and gait sections).
        terrain: the ground, heights in G.
        clock: the gait cycles (:func:`cycle_clock`); the speed ramps end with the last.
        neutral_feet: the neutral foot points from P0 in L0, shape ``(6, 3)`` (m), from
            :func:`neutral_feet`; where they stand sets the ground height the trunk follows.
    """

    def __init__(self, scenario: Scenario, terrain: Terrain, clock: CycleClock, neutral_feet: FloatArray) -> None:
        m = scenario.motion
        self.kind = m.kind
        self.t_end = float(clock.ends[-1])
        self.speed = StepSum()
        self.speed.add(0.0, m.ramp_time, m.speed)
        self.speed.add(self.t_end - m.ramp_time, self.t_end, -m.speed)
        self.yaw0 = m.initial_yaw_deg * DEG
        self.start = np.array([m.start_x, m.start_y])
        heading = rot_z(self.yaw0)[:2, :2]
        if m.kind == "crab":
            angle = m.crab_direction_deg * DEG
            self.direction = heading @ np.array([math.sin(angle), math.cos(angle)])
        else:
            self.direction = heading @ np.array([0.0, 1.0])
        self.turn_sign = 1.0 if m.turn_direction == "left" else -1.0
        self.radius = m.turn_radius
        self.centre = self.start + self.radius * (heading @ np.array([-self.turn_sign, 0.0]))
        # Per-cycle pulses of ż, α̇0, β̇0 (book Eqs. 3.45–3.50) peaking at mid-cycle with alternating signs.
        self.pulses = [StepSum() for _ in range(3)]
        for k, (a, b) in enumerate(zip(clock.starts, clock.ends)):
            sign = 1.0 if k % 2 == 0 else -1.0
            mid = 0.5 * (a + b)
            for pulse, peak in zip(self.pulses, (m.height_rate_peak, m.pitch_rate_peak, m.roll_rate_peak)):
                pulse.add(a, mid, sign * peak)
                pulse.add(mid, b, -sign * peak)
        self.eta0 = np.array([m.initial_pitch_deg * DEG, m.initial_roll_deg * DEG, self.yaw0])
        self.tilt = m.tilt_to_ground
        self.ground = GroundProfile(
            self, terrain, neutral_feet, scenario.gait.stroke / scenario.gait.duty_factor, enabled=m.follow_terrain
        )
        start_height = scenario.stance.body_height if m.start_height is None else m.start_height
        self.z0 = self.ground.height(0.0) + start_height

    def path(self, s: FloatArray) -> tuple[FloatArray, FloatArray]:
        """P0's ground position and yaw at path distances ``s``.

        Args:
            s: distances travelled along the path (m), shape ``(n,)``.

        Returns:
            The position (x, y) in G, shape ``(n, 2)`` (m), and the yaw θ, shape ``(n,)`` (rad).
        """
        s = np.asarray(s, dtype=float)
        if self.kind != "turning":
            return self.start + s[:, None] * self.direction, np.full(s.shape, self.yaw0)
        angle = self.turn_sign * s / self.radius
        rel = np.einsum("nij,j->ni", rot_z(angle)[:, :2, :2], self.start - self.centre)
        return self.centre + rel, self.yaw0 + angle

    def evaluate(self, t: FloatArray) -> TrunkState:
        """The trunk's pose and its rates at times ``t``.

        Args:
            t: times (s), flattened to shape ``(n,)``.

        Returns:
            P0 with its velocity and acceleration in G (m, m/s, m/s²) and the Bryant angles
            (α, β, θ) with their rates (rad, rad/s, rad/s²), each ``(n, 3)``.
        """
        t = np.asarray(t, dtype=float).reshape(-1)
        s, u, u_dot = self.speed.integral(t), self.speed.value(t), self.speed.rate(t)
        xy, yaw = self.path(s)
        if self.kind == "turning":
            rel = xy - self.centre
            perp = self.turn_sign * np.stack([-rel[:, 1], rel[:, 0]], axis=-1) / self.radius
            vel_xy = u[:, None] * perp
            acc_xy = u_dot[:, None] * perp - (u / self.radius)[:, None] ** 2 * rel
            yaw_rate, yaw_acc = self.turn_sign * u / self.radius, self.turn_sign * u_dot / self.radius
        else:
            vel_xy, acc_xy = u[:, None] * self.direction, u_dot[:, None] * self.direction
            yaw_rate, yaw_acc = np.zeros_like(t), np.zeros_like(t)
        g, g1, g2 = self.ground.derivatives(s)
        zp = self.pulses[0]
        z = self.z0 + zp.integral(t) + g - self.ground.height(0.0)
        z_rate = zp.value(t) + g1 * u
        z_acc = zp.rate(t) + g2 * u * u + g1 * u_dot
        pitch, roll = self.pulses[1], self.pulses[2]  # α0 about X, β0 about Y
        eta = np.stack([self.eta0[0] + pitch.integral(t), self.eta0[1] + roll.integral(t), yaw], axis=-1)
        eta_rate = np.stack([pitch.value(t), roll.value(t), yaw_rate], axis=-1)
        eta_acc = np.stack([pitch.rate(t), roll.rate(t), yaw_acc], axis=-1)
        if self.tilt:  # the body's z axis along the normal of the ground plane under the feet
            for axis, (angle, rate, accel) in enumerate(self.ground.tilt(s)):
                eta[:, axis] += angle
                eta_rate[:, axis] += rate * u
                eta_acc[:, axis] += accel * u * u + rate * u_dot
        return TrunkState(
            position=np.column_stack([xy, z]),
            velocity=np.column_stack([vel_xy, z_rate]),
            acceleration=np.column_stack([acc_xy, z_acc]),
            eta=eta,
            eta_rate=eta_rate,
            eta_accel=eta_acc,
        )

    def advance(self, point: FloatArray, distance: float) -> FloatArray:
        """``point`` carried along with the body over ``distance`` of its path: shifted along the
        motion, or rotated about the turning centre by ``distance``/ρ0.

        Args:
            point: a point in G, shape ``(2,)`` or ``(3,)`` (m); z is kept.
            distance: the path distance (m).

        Returns:
            The moved point, a new array of ``point``'s shape (m, G).
        """
        out = np.array(point, dtype=float)
        if self.kind == "turning":
            turn = rot_z(self.turn_sign * distance / self.radius)[:2, :2]
            out[:2] = self.centre + turn @ (out[:2] - self.centre)
        else:
            out[:2] += distance * self.direction
        return out


class GroundProfile:
    """The ground under the body along the path, smoothed over about half a stride.

    g(s) is the mean terrain height at the six neutral foot positions when P0 has travelled s;
    (p_x, p_y)(s) the slopes of the plane fitted to those heights by least squares in G's X and Y.
    Both are smoothed with a Gaussian of σ = stride/3 in s. The tilt that puts the body's z axis
    on that plane's normal is α = atan p_y, β = −asin(p_x/√(1 + p_x² + p_y²)) for any yaw (the
    Bryant yaw is the innermost rotation). g, α and β are held as cubic splines in s, so the
    rates and accelerations taken from their derivatives are exactly those of the positions. On
    planar terrain (and Method I) all are zero: a plane given by η_G already tilts the frame G.

    Args:
        trunk: the trunk's plan, for its path and the run's length.
        terrain: the ground, heights in G.
        neutral_feet: the neutral foot points from P0 in L0, shape ``(6, 3)`` (m).
        stride: the stride S = s0/DF (m), which sets the smoothing.
        enabled: follow the ground (``motion.follow_terrain``); False makes the profile flat.
    """

    def __init__(
        self, trunk: TrunkPlan, terrain: Terrain, neutral_feet: FloatArray, stride: float, *, enabled: bool
    ) -> None:
        self.flat = isinstance(terrain, FlatTerrain) or not enabled
        if self.flat:
            return
        ds = 0.005
        total = float(trunk.speed.integral(np.array([trunk.t_end]))[0])
        pad = 3.0 * stride
        grid = np.arange(-pad, total + pad + ds, ds)
        xy, yaw = trunk.path(grid)
        rot = rot_z(yaw)[:, :2, :2]
        feet = xy[:, None, :] + np.einsum("nij,lj->nli", rot, neutral_feet[:, :2])
        heights = terrain.height(feet[..., 0], feet[..., 1])  # (n, 6)
        centred = feet - feet.mean(axis=1, keepdims=True)
        fit = np.einsum("nli,nlj->nij", centred, centred)
        rhs = np.einsum("nli,nl->ni", centred, heights - heights.mean(axis=1, keepdims=True))
        slopes = np.linalg.solve(fit, rhs[..., None])[..., 0]  # (n, 2): p_x, p_y
        sigma = max(stride / 3.0, 0.02)
        half = int(3 * sigma / ds)
        kernel = np.exp(-0.5 * (np.arange(-half, half + 1) * ds / sigma) ** 2)
        kernel /= kernel.sum()

        def smoothed(raw: FloatArray) -> FloatArray:
            return np.convolve(np.pad(raw, half, mode="edge"), kernel, mode="valid")

        self._height = CubicSpline(grid, smoothed(heights.mean(axis=1)))
        px, py = smoothed(slopes[:, 0]), smoothed(slopes[:, 1])
        roll = -np.arcsin(px / np.sqrt(1.0 + px**2 + py**2))
        self._tilt = (CubicSpline(grid, np.arctan(py)), CubicSpline(grid, roll))

    def height(self, s: float) -> float:
        """The smoothed ground height g at one path distance.

        Args:
            s: the path distance (m).

        Returns:
            g(s) in G (m); 0 on flat ground.
        """
        return 0.0 if self.flat else float(self._height(s))

    def derivatives(self, s: FloatArray) -> tuple[FloatArray, ...]:
        """The smoothed ground height and its derivatives along the path.

        Args:
            s: path distances (m), any shape.

        Returns:
            g, g′ and g″ at ``s`` (m, 1, 1/m), each of ``s``'s shape.
        """
        return self._with_derivatives(None if self.flat else self._height, s)

    def tilt(self, s: FloatArray) -> tuple[tuple[FloatArray, ...], tuple[FloatArray, ...]]:
        """The tilt that puts the body's z axis on the smoothed ground plane's normal.

        Args:
            s: path distances (m), any shape.

        Returns:
            (α, α′, α″) and (β, β′, β″) at ``s`` (rad, rad/m, rad/m²), each of ``s``'s shape.
        """
        if self.flat:
            return self._with_derivatives(None, s), self._with_derivatives(None, s)
        return self._with_derivatives(self._tilt[0], s), self._with_derivatives(self._tilt[1], s)

    @staticmethod
    def _with_derivatives(spline: CubicSpline | None, s: FloatArray) -> tuple[FloatArray, ...]:
        if spline is None:
            zero = np.zeros_like(s)
            return zero, zero, zero
        return spline(s), spline(s, 1), spline(s, 2)


# ---- feet ---------------------------------------------------------------------------------------
def neutral_feet(scenario: Scenario, robot: Robot) -> FloatArray:
    """Neutral foot points from P0 in L0 (6, 3): in the leg plane at ``spread``, ``body_height`` down.

    The leg plane of leg i is turned by its coxa angle: ``stance.coxa_deg`` (one value or six),
    by default 0 (90° − θc in crab); with ``stance.align_to_turn`` in turning motion, plus the
    angle that puts the plane on the line from the turning centre through the hip.

    Unless ``stance.shift`` is given, the stance is moved (three fixed-point passes) so that its
    centre lies under the COM of the neutral posture.

    Args:
        scenario: the run (its stance and motion sections).
        robot: the robot (hips, lateral offset, link lengths).

    Returns:
        The six foot points from P0 in L0, shape ``(6, 3)`` (m).

    Raises:
        hexlab.errors.UnreachableFootError: a neutral foot is out of its leg's reach (with a hint
            naming the stance inputs).
    """
    st = scenario.stance
    coxa = np.zeros(6)
    if st.coxa_deg is not None:
        coxa += np.asarray(st.coxa_deg, dtype=float)
    elif scenario.motion.kind == "crab":
        coxa += 90.0 - scenario.motion.crab_angle_deg
    if st.align_to_turn and scenario.motion.kind == "turning":
        centre_x = scenario.motion.turn_radius * (-1.0 if scenario.motion.turn_direction == "left" else 1.0)
        hips = robot.hip_array
        coxa += np.degrees(np.arctan(hips[:, 1] / (hips[:, 0] - centre_x)))
    cos, sin = np.cos(coxa * DEG), np.sin(coxa * DEG)
    planar = np.stack([SIDE_SIGN * st.spread, np.full(6, robot.lateral_offset)], axis=-1)
    planar = np.stack([cos * planar[:, 0] - sin * planar[:, 1], sin * planar[:, 0] + cos * planar[:, 1]], axis=-1)
    feet = np.column_stack([robot.hip_array[:, :2] + planar, np.full(6, -st.body_height)])
    if st.shift is not None:
        feet[:, 1] += st.shift
        return feet
    # centre the stance under the COM of the neutral posture (the payload sits forward)
    for _ in range(3):
        try:
            com = aggregate_com(robot, inverse_kinematics(robot, feet, times=np.array(0.0)))
        except UnreachableFootError as err:
            raise err.with_hint(reach_hint(scenario, err)) from None
        feet[:, :2] += com[:2] - feet[:, :2].mean(axis=0)
    return feet


def reach_hint(scenario: Scenario, err: UnreachableFootError) -> str:
    """Which inputs would bring an unreachable foot back, with their present values.

    Args:
        scenario: the run whose foot is out of reach.
        err: the error, whose ``kind`` (beyond reach, knee folded, coxa offset) picks the inputs.

    Returns:
        A hint such as ``try a lower stance.body_height (now 0.12 m), … or a smaller
        stance.spread (now 0.25 m)``.
    """
    st, gait, motion = scenario.stance, scenario.gait, scenario.motion
    if err.kind == "beyond reach":
        options = [
            f"a lower stance.body_height (now {st.body_height:g} m)",
            f"a shorter gait.stroke (now {gait.stroke:g} m)",
            f"a smaller stance.spread (now {st.spread:g} m)",
        ]
        if motion.kind == "turning":
            options.append(f"a larger motion.turn_radius (now {motion.turn_radius:g} m)")
    elif err.kind == "knee folded":
        options = [
            f"a higher stance.body_height (now {st.body_height:g} m)",
            f"a larger stance.spread (now {st.spread:g} m)",
        ]
    else:
        options = [f"a larger stance.spread (now {st.spread:g} m)"]
    return "try " + ", ".join(options[:-1]) + " or " + options[-1] if len(options) > 1 else "try " + options[0]


@dataclass
class _FootPath:
    """Position, velocity and acceleration of one foot on the time grid (G)."""

    p: FloatArray
    v: FloatArray
    a: FloatArray
    slip: FloatArray


def plan(scenario: Scenario) -> MotionPlan:
    """Plan the whole run of ``scenario``: trunk, footholds, swings, slip, IK, rates, COM.

    Args:
        scenario: the run.

    Returns:
        The :class:`MotionPlan` (world frame G0, SI units), with warnings for joints outside
        their range or speed limit, swings that lift before they move, and the ``stroke``
        foothold rule's drift.

    Raises:
        hexlab.errors.UnreachableFootError: a planned foot cannot be reached (names the leg, the
            time and the inputs that would bring it back).
    """
    robot = scenario.robot.build()
    terrain = scenario.terrain.build(start_y=scenario.motion.start_y)
    clock = cycle_clock(scenario)
    gait = Gait.wave(
        scenario.gait.duty_factor, clock, phases=scenario.gait.phase_offsets, first_swing=scenario.gait.first_swing
    )
    neutral = neutral_feet(scenario, robot)
    trunk = TrunkPlan(scenario, terrain, clock, neutral)
    t = time_grid(scenario, float(clock.ends[-1]))
    state = trunk.evaluate(t)
    warnings: list[str] = []
    if scenario.gait.foothold_rule == "stroke":
        drift = scenario.gait.stroke * (1.0 / scenario.gait.duty_factor - 1.0)
        warnings.append(
            f"gait.foothold_rule = stroke: each swing covers s0 = {scenario.gait.stroke:.4f} m while the "
            f"body moves S = {scenario.gait.stroke / scenario.gait.duty_factor:.4f} m per cycle, so "
            f"the feet fall behind the body by {drift * 1000:.1f} mm per cycle"
        )
    placed = _neutral_footholds(scenario, terrain, gait, trunk, neutral)
    legs = [_footholds(scenario, terrain, gait, trunk, placed[i], i, t) for i in range(6)]
    swings = [swing for _, leg_swings in legs for swing in leg_swings]
    method1 = scenario.terrain.landing_heights is not None
    # on the plane h = 0 a swing between two points of it never dips below both, so no probe can cut it
    probed = None if method1 or isinstance(terrain, FlatTerrain) else terrain
    swung = _swing_paths(t, probed, swings, scenario.gait.swing_rise_fraction)
    paths, first = [], 0
    for i, (supports, leg_swings) in enumerate(legs):
        leg_swung = swung[first : first + len(leg_swings)]
        paths.append(_foot_path(scenario, t, supports, leg_swings, leg_swung, i, warnings))
        first += len(leg_swings)
    feet = np.stack([p.p for p in paths], axis=1)
    feet_v = np.stack([p.v for p in paths], axis=1)
    feet_a = np.stack([p.a for p in paths], axis=1)
    slip = np.stack([p.slip for p in paths], axis=1)

    rot, omega, omega_dot = state.rotation, state.omega, state.omega_dot
    k, k_dot, k_ddot = relative_foot_motion(
        rot,
        omega,
        omega_dot,
        feet - state.position[:, None, :],
        feet_v - state.velocity[:, None, :],
        feet_a - state.acceleration[:, None, :],
    )
    try:
        q = inverse_kinematics(robot, k, times=t)
    except UnreachableFootError as err:
        raise err.with_hint(reach_hint(scenario, err)) from None
    qd, qdd, chain, com_body = joint_motion(robot, q, k_dot, k_ddot)
    warnings += _joint_range_warnings(robot, q, qd, t)

    world = terrain.orientation
    base_rot = world @ rot
    base_pos = state.position @ world.T
    motion = MotionPlan(
        scenario=scenario,
        robot=robot,
        terrain=terrain,
        gait=gait,
        t=t,
        base_position=base_pos,
        base_rotation=base_rot,
        base_velocity=state.velocity @ world.T,
        base_acceleration=state.acceleration @ world.T,
        omega=omega @ world.T,
        omega_dot=omega_dot @ world.T,
        q=q,
        qd=qd,
        qdd=qdd,
        feet=feet @ world.T,
        feet_velocity=feet_v @ world.T,
        feet_acceleration=feet_a @ world.T,
        contact=gait.in_support(t),
        slip_velocity=slip,
        com=base_pos + np.einsum("nij,nj->ni", base_rot, com_body),
        distance=float(trunk.speed.integral(np.array([t[-1]]))[0]),
        warnings=warnings,
    )
    motion.__dict__["legs"] = chain  # MotionPlan.legs, the chain of q already computed
    return motion


_Support = tuple[FloatArray, float, float]
"""A support phase of one leg: its foothold (G) and its start and end times (s)."""
_Swing = tuple[FloatArray, FloatArray, float, float, float]
"""A swing of one leg: lift point and landing (G), lift-off and touchdown times (s), apex height (m)."""


def _neutral_footholds(
    scenario: Scenario, terrain: Terrain, gait: Gait, trunk: TrunkPlan, neutral: FloatArray
) -> list[FloatArray]:
    """Each leg's footholds at its neutral point (G), in the order :func:`_footholds` places
    them, evaluated for all legs at once: the first support's, then each landing's (the
    ``neutral`` foothold rule), or the one at t = 0 alone (``stride``, ``stroke``). Heights are
    the terrain's, except under Method I (landing heights given), where :func:`_footholds` sets
    them; shape ``(count, 3)`` per leg."""
    fixed = scenario.gait.foothold_rule != "neutral"
    times: list[float] = []
    legs: list[int] = []
    for leg in range(6):
        placed = [0.0] if fixed else _landing_times(gait, leg)
        times += placed
        legs += [leg] * len(placed)
    xy, yaw = trunk.path(trunk.speed.integral(np.clip(np.array(times), 0.0, trunk.t_end)))
    cos, sin = np.array([math.cos(a) for a in yaw.tolist()]), np.array([math.sin(a) for a in yaw.tolist()])
    nx, ny = neutral[legs, 0], neutral[legs, 1]
    points = np.column_stack([xy[:, 0] + (cos * nx - sin * ny), xy[:, 1] + (sin * nx + cos * ny), np.zeros(len(times))])
    if scenario.terrain.landing_heights is None:
        points[:, 2] = terrain.height(points[:, 0], points[:, 1])
    counts = np.bincount(legs, minlength=6)
    return np.split(points, np.cumsum(counts)[:-1])


def _landing_times(gait: Gait, leg: int) -> list[float]:
    """The times (s) at which the ``neutral`` rule places one leg's footholds: mid-way through
    its first support, then through the support after each swing."""
    clock = gait.clock
    swings = gait.swing_windows(leg)
    lift_phases = [float(clock.phase(lift)) for lift, _ in swings] + [float(clock.cycles)]
    starts = [0.0] + [float(clock.phase(land)) for _, land in swings]
    return [_mid_support(gait, a, b) for a, b in zip(starts, lift_phases)]


def _mid_support(gait: Gait, start: float, end: float) -> float:
    """Time (s) at which a support phase spanning global phases [start, end] is half done.

    A full support (DF long, or longer where a swing window was dropped) is centred; one cut
    short by the start or the end of the run is centred where its full length would be, clamped
    to the run (the body rests before t0 and after t3)."""
    if end - start >= gait.duty_factor - 1e-9:
        mid = 0.5 * (start + end)
    elif start <= 0.0:
        mid = end - gait.duty_factor / 2.0
    else:
        mid = start + gait.duty_factor / 2.0
    return float(gait.clock.time(min(max(mid, 0.0), float(gait.clock.cycles))))


def _footholds(
    scenario: Scenario,
    terrain: Terrain,
    gait: Gait,
    trunk: TrunkPlan,
    placed: FloatArray,
    leg: int,
    t: FloatArray,
) -> tuple[list[_Support], list[_Swing]]:
    """The support phases and swings of one leg, in time order (footholds with support slip),
    from its neutral footholds ``placed`` (:func:`_neutral_footholds`)."""
    g, sl = scenario.gait, scenario.slip
    method1 = scenario.terrain.landing_heights is not None
    swings = gait.swing_windows(leg)

    def foothold(index: int, z_prev: float | None) -> FloatArray:
        point = placed[index].copy()
        if method1:
            table = scenario.terrain.landing_heights
            assert table is not None  # method1 means the table is given
            point[2] = 0.0 if z_prev is None else z_prev + table[leg][index - 1]
        return point

    fixed_swing = g.foothold_rule != "neutral"
    stride = g.stroke / g.duty_factor
    swing_length = stride if g.foothold_rule == "stride" else g.stroke
    if fixed_swing:
        if g.foothold_rule == "stride":  # s0·(1/2 − e) ahead of neutral, e = support elapsed at t0
            elapsed = min(np.mod(-(gait.phases[leg] + gait.swing_fraction), 1.0) / gait.duty_factor, 1.0)
            lead = g.stroke * (0.5 - elapsed)
        else:  # stroke: every foot falls behind by S − s0 per swing; centre that drift on neutral
            lead = 0.5 * len(swings) * (stride - swing_length)
        start = foothold(0, None)
        hold = trunk.advance(start, lead)
        hold[2] = start[2] if method1 else float(terrain.height(hold[0], hold[1]))
    else:
        hold = foothold(0, None)
    support_start = 0.0
    boundaries = [*swings, (float(t[-1]), float(t[-1]))]
    supports: list[_Support] = []
    paths: list[_Swing] = []
    for index, (lift, land) in enumerate(boundaries):
        supports.append((hold, support_start, lift))
        if index == len(swings):
            break
        lift_point = hold + _slip_offset(lift, support_start, lift, sl.speed, sl.angle_deg * DEG, sl.ramp_fraction)
        if fixed_swing:
            landing = trunk.advance(lift_point, swing_length)
            if method1:
                assert scenario.terrain.landing_heights is not None
                landing[2] = lift_point[2] + scenario.terrain.landing_heights[leg][index]
            else:
                landing[2] = float(terrain.height(landing[0], landing[1]))
        else:
            landing = foothold(index + 1, float(lift_point[2]))
        if method1:
            rise = max(
                scenario.terrain.swing_heights[leg][index] if scenario.terrain.swing_heights else g.swing_height,
                landing[2] - lift_point[2],
                0.0,
            )
        else:
            highest = terrain.max_height_on_segment(lift_point[:2], landing[:2])
            rise = max(highest - lift_point[2], landing[2] - lift_point[2], 0.0) + g.swing_height
        paths.append((lift_point, landing, lift, land, rise + g.clearance))
        hold, support_start = landing, land
    return supports, paths


def _foot_path(
    scenario: Scenario,
    t: FloatArray,
    supports: list[_Support],
    paths: list[_Swing],
    swung: list[tuple[slice, FloatArray, FloatArray, FloatArray, bool]],
    leg: int,
    warnings: list[str],
) -> _FootPath:
    """One leg's position, velocity, acceleration and slip on the grid ``t`` (G): its supports
    with their slip, and its swings as :func:`_swing_paths` evaluated them."""
    sl = scenario.slip
    out = _FootPath(*(np.zeros((len(t), 3)) for _ in range(4)))
    for index, (foot, begin, end) in enumerate(supports):  # supports and swings written in time order
        _fill_support(out, t, foot, begin, end, sl.speed, sl.angle_deg * DEG, sl.ramp_fraction)
        if index == len(paths):
            break
        sel, pos, vel, acc, lifted = swung[index]
        out.p[sel], out.v[sel], out.a[sel] = pos, vel, acc
        out.slip[sel] = 0.0
        if lifted:
            warnings.append(
                f"leg {leg + 1}: swing at t = {paths[index][2]:.2f}–{paths[index][3]:.2f} s lifts "
                "before it moves, to clear the ground on its path"
            )
    return out


def _slips(start: float, end: float, speed: float) -> bool:
    """Whether a support phase from ``start`` to ``end`` (s) slips at all (book §3.2.5.3)."""
    return speed != 0.0 and end - start > 1e-9


def _slip_offset(time: float, start: float, end: float, speed: float, angle: float, frac: float) -> FloatArray:
    """Slip displacement (G) at ``time`` since the support phase began at ``start``."""
    if not _slips(start, end, speed):
        return np.zeros(3)
    return _slip_profile(start, end, speed, frac, angle, np.array([time]))[0][0]


def _slip_profile(
    start: float, end: float, speed: float, frac: float, angle: float, times: FloatArray
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Displacement, velocity and acceleration (n, 3) of the book's slip (§3.2.5.3) over one
    support that slips (:func:`_slips`; its callers handle the others without a profile)."""
    direction = np.array([math.cos(angle), math.sin(angle), 0.0])
    ramp = frac * (end - start)
    profile = StepSum(t_ref=start)
    profile.add(start, start + ramp, speed)
    profile.add(end - ramp, end, -speed)
    return (
        profile.integral(times)[:, None] * direction,
        profile.value(times)[:, None] * direction,
        profile.rate(times)[:, None] * direction,
    )


def _fill_support(
    out: _FootPath, t: FloatArray, hold: FloatArray, start: float, end: float, speed: float, angle: float, frac: float
) -> None:
    sel = slice(np.searchsorted(t, start - 1e-12, "left"), np.searchsorted(t, end + 1e-12, "right"))  # t is sorted
    if not _slips(start, end, speed):  # the foothold itself (+ 0.0, as its sum with a zero offset)
        out.p[sel], out.v[sel], out.a[sel], out.slip[sel] = hold + 0.0, 0.0, 0.0, 0.0
        return
    disp, vel, acc = _slip_profile(start, end, speed, frac, angle, t[sel])
    out.p[sel], out.v[sel], out.a[sel], out.slip[sel] = hold + disp, vel, acc, vel


def _swing_paths(
    t: FloatArray,
    terrain: Terrain | None,
    paths: list[_Swing],
    kappa: float,
) -> list[tuple[slice, FloatArray, FloatArray, FloatArray, bool]]:
    """The swing paths (book App. A.4) of all legs, evaluated at once: per swing (lift point,
    landing, lift-off and touchdown times, apex height) the samples of ``t`` it covers, its
    position, velocity and acceleration there (G) and whether it had to lift before moving.

    The progression along the chord is one STEP over the whole swing and the height a
    rise–hold–descend profile (A.48–A.56). If that path would cut the ground (a stair edge near
    lift-off or touchdown), the progression is delayed to the hold phase instead.
    """
    if not paths:
        return []
    lift = np.array([p[0] for p in paths])
    land = np.array([p[1] for p in paths])
    t0 = np.array([p[2] for p in paths])
    t1 = np.array([p[3] for p in paths])
    apex = np.array([p[4] for p in paths])
    duration = t1 - t0
    ta, tb = t0 + kappa * duration, t1 - kappa * duration
    lifted: NDArray[np.bool_] = np.zeros(len(paths), dtype=bool)
    if terrain is not None:
        probes = 79
        times = np.concatenate([np.linspace(a, b, probes + 2)[1:-1] for a, b in zip(t0.tolist(), t1.tolist())])
        w = np.repeat(np.arange(len(paths)), probes)
        pos, _, _ = _swing_path(lift[w], land[w], t0[w], t1[w], ta[w], tb[w], apex[w], times, t0[w], t1[w])
        below = pos[:, 2] < terrain.height(pos[:, 0], pos[:, 1]) - 1e-9
        lifted = np.asarray(below.reshape(len(paths), probes).any(axis=1))
    m0, m1 = np.where(lifted, ta, t0), np.where(lifted, tb, t1)
    first, stop = np.searchsorted(t, t0, "right").tolist(), np.searchsorted(t, t1, "left").tolist()  # t0 < t < t1
    sels = [slice(a, max(a, b)) for a, b in zip(first, stop)]
    counts = [s.stop - s.start for s in sels]
    w = np.repeat(np.arange(len(paths)), counts)
    times = np.concatenate([t[s] for s in sels])
    pos, vel, acc = _swing_path(lift[w], land[w], t0[w], t1[w], ta[w], tb[w], apex[w], times, m0[w], m1[w])
    ends = np.cumsum(counts)
    return [
        (sel, pos[e - c : e], vel[e - c : e], acc[e - c : e], bool(up))
        for sel, c, e, up in zip(sels, counts, ends.tolist(), lifted)
    ]


def _swing_path(
    lift: FloatArray,
    land: FloatArray,
    t0: FloatArray,
    t1: FloatArray,
    ta: FloatArray,
    tb: FloatArray,
    apex: FloatArray,
    times: FloatArray,
    m0: FloatArray,
    m1: FloatArray,
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Position, velocity and acceleration (n, 3) at ``times`` (n,) of swings whose lift point,
    landing (n, 3), times and apex (n,) are given per sample."""
    chord = land - lift
    planar = chord * np.array([1.0, 1.0, 0.0])
    f, fd, fdd = step(times, m0, 0.0, m1, 1.0), step_rate(times, m0, 0.0, m1, 1.0), step_accel(times, m0, 0.0, m1, 1.0)
    drop = apex - chord[:, 2]
    z = step(times, t0, 0.0, ta, apex) - step(times, tb, 0.0, t1, drop)
    zd = step_rate(times, t0, 0.0, ta, apex) - step_rate(times, tb, 0.0, t1, drop)
    zdd = step_accel(times, t0, 0.0, ta, apex) - step_accel(times, tb, 0.0, t1, drop)
    pos = lift + f[:, None] * planar
    pos[:, 2] = lift[:, 2] + z
    vel = fd[:, None] * planar
    vel[:, 2] = zd
    acc = fdd[:, None] * planar
    acc[:, 2] = zdd
    return pos, vel, acc


def _joint_range_warnings(robot: Robot, q: FloatArray, qd: FloatArray, t: FloatArray) -> list[str]:
    """Warnings where a joint leaves its range or speed limit (:data:`hexlab.robot.JOINT_RANGES_DEG`)."""
    out = []
    limits = robot.joint_limits()
    bad_at = (q < limits[..., 0] - 1e-9) | (q > limits[..., 1] + 1e-9)  # (n, 6, 3)
    fast = np.asarray(np.any(np.abs(qd) > robot.joint_speed_limit, axis=0))
    for leg, j in zip(*np.nonzero(bad_at.any(axis=0) | fast)):  # only the joints that break a limit, in order
        name = JOINT_NAMES[j]
        lo, hi = limits[leg, j]
        angle, bad = q[:, leg, j], bad_at[:, leg, j]
        if bad.any():
            k = int(np.argmax(bad))
            out.append(
                f"leg {leg + 1}: {name} angle {angle[k] / DEG:.1f}° at t = {t[k]:.2f} s is outside "
                f"[{lo / DEG:.0f}°, {hi / DEG:.0f}°]"
            )
        if fast[leg, j]:
            k = int(np.argmax(np.abs(qd[:, leg, j])))
            out.append(
                f"leg {leg + 1}: {name} turns at {qd[k, leg, j]:+.1f} rad/s at t = {t[k]:.2f} s, beyond "
                f"the ±{robot.joint_speed_limit:g} rad/s speed limit"
            )
    return out
