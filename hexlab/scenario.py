"""The one input schema of a run: robot, terrain, gait, motion, stance, slip, dynamics, time step.

Every field states its unit, range and default once; REST validation, the CLI's ``--set`` and the
lab's slider ranges all read them from here (``Scenario.model_json_schema()``). Lengths are m,
times s, speeds m/s, angles in degrees where the name ends in ``_deg`` (converted at the edge),
rates in rad/s. A bad value fails with a pydantic ``ValidationError`` that names the field path,
the value and the allowed range (see :func:`describe_errors`).
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Annotated, Any, Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator

from hexlab.robot import Robot, book_robot
from hexlab.terrain import FlatTerrain, HeightMapTerrain, RoughTerrain, Staircase, Terrain


class Section(BaseModel):
    """A frozen, strict scenario section: unknown fields are errors, and so are NaN and ±infinity."""

    model_config = ConfigDict(frozen=True, extra="forbid", allow_inf_nan=False)


class RobotSection(Section):
    """Which robot: the book's, with or without payload, or one derived from it (hexagonal trunk,
    other link lengths, other actuators)."""

    payload: bool = Field(True, description="carry the 4.244 kg payload (6.700 kg in all, else 2.456 kg)")
    middle_hip_shift: float = Field(0.0, ge=0.0, le=0.12, description="hips S3, S4 moved outward (m): 0 rectangular, 0.1 hexagonal (§4.2.2.5)")
    coxa_length: float = Field(0.085, ge=0.03, le=0.2, description="l_i1 (m); a changed link is stretched at the same density (mass, COM, inertia follow)")
    femur_length: float = Field(0.12, ge=0.05, le=0.3, description="l_i2 (m); a changed link is stretched at the same density (mass, COM, inertia follow)")
    tibia_length: float = Field(0.10, ge=0.05, le=0.3, description="l_i3 to the foot (m); a changed link is stretched at the same density (mass, COM, inertia follow)")
    torque_limit: float = Field(6.0, ge=0.5, le=50.0, description="actuator torque limit ± (N·m)")

    def build(self) -> Robot:
        """The :class:`Robot` these settings describe."""
        robot = book_robot(payload=self.payload).model_copy(update={"torque_limit": self.torque_limit})
        robot = robot.with_links(coxa=self.coxa_length, femur=self.femur_length, tibia=self.tibia_length)
        return robot.with_middle_hip_shift(self.middle_hip_shift) if self.middle_hip_shift else robot


class HeightMapGrid(Section):
    """A height map in the terrain frame: z[j][k] is the height at (x[k], y[j]) (m)."""

    x: list[float] = Field(min_length=2, max_length=2000, description="grid x, strictly ascending (m)")
    y: list[float] = Field(min_length=2, max_length=2000, description="grid y, strictly ascending (m)")
    z: list[Annotated[list[float], Field(min_length=2, max_length=2000)]] = Field(
        min_length=2, max_length=2000, description="heights, one row per y, each with one value per x (m)")

    @model_validator(mode="after")
    def _consistent(self) -> HeightMapGrid:
        for name in ("x", "y"):
            axis = getattr(self, name)
            for i in range(1, len(axis)):
                if not axis[i] > axis[i - 1]:
                    raise ValueError(f"terrain.heightmap.{name}[{i}] = {axis[i]} is not above {name}[{i - 1}] = "
                                     f"{axis[i - 1]}: the grid must be strictly ascending")
        if len(self.z) != len(self.y):
            raise ValueError(f"terrain.heightmap.z has {len(self.z)} rows, expected {len(self.y)} (one per y value)")
        for j, row in enumerate(self.z):
            if len(row) != len(self.x):
                raise ValueError(f"terrain.heightmap.z[{j}] has {len(row)} values, expected {len(self.x)} "
                                 "(one per x value)")
        return self


MethodIRow = Annotated[list[Annotated[float, Field(ge=-0.1, le=0.1)]], Field(min_length=1, max_length=20)]
"""One leg's row of a Method I table: a value per gait cycle (m), at least ``gait.cycles`` of them."""


class TerrainSection(Section):
    """The ground: a height field in the terrain frame G, tilted by slope, bank and heading."""

    kind: Literal["flat", "stairs", "rough", "heightmap"] = Field("flat", description="height field in G")
    slope_deg: float = Field(0.0, ge=-40.0, le=40.0, description="α_G, slope about X (deg; + climbs along +Y)")
    bank_deg: float = Field(0.0, ge=-40.0, le=40.0, description="β_G, bank about Y (deg)")
    heading_deg: float = Field(0.0, ge=-180.0, le=180.0, description="θ_G, heading of G in G0 (deg)")
    mu: float = Field(0.3, ge=0.05, le=2.0, description="static friction coefficient μ_s of the ground")
    stair_rise: float = Field(0.05, ge=0.005, le=0.08, description="stairs: rise per step (m)")
    stair_tread: float = Field(0.25, ge=0.1, le=1.0, description="stairs: tread depth (m)")
    stair_start: float = Field(0.35, ge=0.0, le=3.0, description="stairs: distance of the first riser from the start, along +Y of G (m)")
    stair_direction: Literal["up", "down"] = Field("up", description="stairs: climb or descend")
    stair_count: int = Field(4, ge=1, le=40, description="stairs: number of steps before the landing")
    rough_amplitude: float = Field(0.015, ge=0.0, le=0.05, description="rough: peak height (m)")
    rough_wavelength: float = Field(0.5, ge=0.1, le=5.0, description="rough: typical wavelength (m)")
    rough_seed: int = Field(1, ge=0, le=2**31 - 1, description="rough: random seed")
    heightmap: HeightMapGrid | None = Field(None, description="heightmap: the grid (required for kind = heightmap)")
    landing_heights: list[MethodIRow] | None = Field(
        None, min_length=6, max_length=6,
        description="Method I: h' per leg (6 rows) and cycle, height of each new foothold over the previous one (m)")
    swing_heights: list[MethodIRow] | None = Field(
        None, min_length=6, max_length=6,
        description="Method I: H_min per leg (6 rows) and cycle, highest ground on each swing path over lift-off (m)")

    def build(self) -> Terrain:
        """The :class:`~hexlab.terrain.Terrain` these settings describe (heights in G)."""
        eta_g = (math.radians(self.slope_deg), math.radians(self.bank_deg), math.radians(self.heading_deg))
        common = {"eta_g": eta_g, "mu": self.mu}
        if self.kind == "stairs":
            return Staircase(self.stair_rise, self.stair_tread, self.stair_start, self.stair_direction,
                             self.stair_count, **common)
        if self.kind == "rough":
            return RoughTerrain(self.rough_amplitude, self.rough_wavelength, self.rough_seed, **common)
        if self.kind == "heightmap":
            assert self.heightmap is not None
            grid = self.heightmap
            return HeightMapTerrain(np.array(grid.x), np.array(grid.y), np.array(grid.z), **common)
        return FlatTerrain(**common)

    @model_validator(mode="after")
    def _consistent(self) -> TerrainSection:
        if self.kind == "heightmap" and self.heightmap is None:
            raise ValueError("terrain.heightmap is required when terrain.kind = 'heightmap'")
        for name in ("landing_heights", "swing_heights"):
            table = getattr(self, name)
            if table is not None:
                if self.kind != "flat":
                    raise ValueError(f"terrain.{name} (Method I) needs terrain.kind = 'flat', got {self.kind!r}")
                if len(table) != 6:
                    raise ValueError(f"terrain.{name} has {len(table)} rows, expected 6 (one per leg)")
                if any(abs(v) > 0.1 for row in table for v in row):
                    raise ValueError(f"terrain.{name} values must lie in [-0.1, 0.1] m")
        return self


class GaitSection(Section):
    """The periodic wave gait: duty factor, stroke, swing shape, cycles."""

    duty_factor: float = Field(0.5, ge=0.5, le=0.9, description="fraction of a cycle each leg is in support (1/2 tripod, 2/3, 3/4)")
    cycles: int = Field(3, ge=1, le=20, description="number of gait cycles n")
    stroke: float = Field(0.08, ge=0.005, le=0.2, description="body stroke s0 during one support phase, along the motion (m); stride = s0/DF")
    swing_height: float = Field(0.03, ge=0.0, le=0.12, description="H_min: lift above the highest ground on the swing path (m), unless Method I gives it")
    clearance: float = Field(0.002, ge=0.0, le=0.05, description="Δh: extra clearance at the swing apex (m)")
    swing_rise_fraction: float = Field(0.25, ge=0.05, le=0.45, description="κ: fraction of the swing spent rising (and descending)")
    foothold_rule: Literal["neutral", "stride", "stroke"] = Field(
        "neutral", description="neutral: each support centred on the foot's neutral place; stride: the book's rule, "
        "footholds from the initial stance at t = 0, each swing one stride S along the motion; stroke: the book's "
        "printed crab rule, each swing one body stroke s0, so the feet fall behind by S − s0 per cycle (the drift "
        "is centred on the neutral stance)")
    phase_offsets: list[Annotated[float, Field(ge=0.0, lt=1.0)]] | None = Field(
        None, min_length=6, max_length=6, description="lift-off phase of legs 1..6 in [0, 1); default: the book's wave "
        "gait; at every phase at least one leg must be in support")

    @model_validator(mode="after")
    def _one_foot_down(self) -> GaitSection:
        """Each leg swings for ``1 − DF`` of the cycle from its lift-off phase; all six in the air is no gait."""
        if self.phase_offsets is None:
            return self
        swing = 1.0 - self.duty_factor
        for start in self.phase_offsets:  # the most legs are in the air just after some lift-off
            if all((start - phase) % 1.0 < swing - 1e-9 for phase in self.phase_offsets):
                raise ValueError(
                    f"gait.phase_offsets = {list(self.phase_offsets)}: at phase {start:g} all six legs are in "
                    f"swing (each swings for 1 - duty_factor = {swing:g} of the cycle); at least one must support")
        return self


class MotionSection(Section):
    """The trunk motion: straight, crab or turning, with the book's ramps and per-cycle pulses."""

    kind: Literal["straight", "crab", "turning"] = Field("straight", description="motion type")
    speed: float = Field(0.1, ge=0.005, le=0.4, description="cruise speed of P0 along the motion (m/s)")
    crab_angle_deg: float = Field(70.0, ge=20.0, le=90.0, description="crab: direction of motion from +Y toward +X (deg)")
    crab_relation: Literal["cot", "tan"] = Field(
        "cot", description="crab: ẏ = ẋ·cot θc (the case studies; the motion at θc from +Y) or ẋ·tan θc (Eq. 3.66 "
        "as printed; the motion at 90° − θc from +Y)")
    turn_radius: float = Field(1.5, ge=0.4, le=20.0, description="turning: radius of P0's circle (m)")
    turn_direction: Literal["left", "right"] = Field("left", description="turning: centre on the left (CCW) or right")
    ramp_time: float = Field(0.8, ge=0.05, le=5.0, description="Δt: acceleration and deceleration ramp (s)")
    height_rate_peak: float = Field(0.0, ge=-0.05, le=0.05, description="peak ż of the per-cycle body-height pulses (m/s)")
    pitch_rate_peak: float = Field(0.0, ge=-0.2, le=0.2, description="peak α̇0 of the per-cycle pulses about X, the book's pitching (rad/s)")
    roll_rate_peak: float = Field(0.0, ge=-0.2, le=0.2, description="peak β̇0 of the per-cycle pulses about Y, the book's rolling (rad/s)")
    initial_pitch_deg: float = Field(0.0, ge=-20.0, le=20.0, description="α0 at t = 0, about X (deg)")
    initial_roll_deg: float = Field(0.0, ge=-20.0, le=20.0, description="β0 at t = 0, about Y (deg)")
    initial_yaw_deg: float = Field(0.0, ge=-180.0, le=180.0, description="θ0 at t = 0 (deg)")
    start_x: float = Field(0.0, ge=-100.0, le=100.0, description="P0 at t = 0, x in G (m)")
    start_y: float = Field(0.0, ge=-100.0, le=100.0, description="P0 at t = 0, y in G (m)")
    follow_terrain: bool = Field(True, description="keep the body height above the ground under the feet (smoothed)")
    tilt_to_ground: bool = Field(False, description="tilt the body (pitch and roll) to the plane fitted through the smoothed ground under the feet (stairs, height fields)")

    @property
    def crab_direction_deg(self) -> float:
        """Direction of crab motion from +Y toward +X (deg), after ``crab_relation``."""
        return self.crab_angle_deg if self.crab_relation == "cot" else 90.0 - self.crab_angle_deg


class StanceSection(Section):
    """The neutral foot placement relative to the body, from which footholds are planned."""

    body_height: float = Field(0.10922, ge=0.04, le=0.2, description="height of P0 above the ground at the feet (m)")
    spread: float = Field(0.20915, ge=0.12, le=0.29, description="horizontal hip-to-foot distance in the leg plane (m)")
    coxa_deg: float | None = Field(None, ge=-60.0, le=60.0, description="neutral coxa angle (deg); default 0, or 90° − crab angle in crab")
    shift: float | None = Field(None, ge=-0.1, le=0.1, description="neutral feet moved forward along the body (m); default: centred under the COM")


class SlipSection(Section):
    """Support-phase foot slip (book §3.2.5.3): a straight line at a fixed angle, limited speed."""

    speed: float = Field(0.0, ge=0.0, le=0.02, description="v_f, maximum slip speed (m/s); 0 disables slip")
    angle_deg: float = Field(0.0, ge=-180.0, le=180.0, description="ε_s, slip direction from +X of G (deg)")
    ramp_fraction: float = Field(0.25, ge=0.05, le=0.5, description="Δt_su as a fraction of the support phase")


class ContactSection(Section):
    """Table 4.2: the compliant foot contact and the friction law (ADAMS defaults)."""

    stiffness: float = Field(1.0e9, ge=1e3, le=1e12, description="K (N/m^e)")
    exponent: float = Field(2.2, ge=1.0, le=3.0, description="force exponent e")
    damping: float = Field(1.0e7, ge=0.0, le=1e9, description="C_max (N·s/m)")
    penetration: float = Field(1.0e-5, ge=1e-7, le=1e-2, description="p, full-damping depth (m)")
    mu_dynamic: float = Field(0.1, ge=0.01, le=1.5, description="μ_d, dynamic friction coefficient")
    stiction_velocity: float = Field(0.01, ge=1e-4, le=0.5, description="v_s (m/s)")
    transition_velocity: float = Field(0.1, ge=1e-3, le=1.0, description="v_d (m/s)")


class DynamicsSection(Section):
    """Options of the inverse dynamics, the QP and the energy measure."""

    friction_frame: Literal["terrain", "G0"] = Field("terrain", description="pyramid on the terrain normal, or on G0's Z (book-compatible)")
    impact: Literal["off", "superpose"] = Field("off", description="superpose the touchdown impact force (spec §13 A6)")
    regeneration: Literal["absolute", "positive", "signed"] = Field("absolute", description="how negative joint power counts")
    solver: Literal["daqp", "quadprog"] = Field("daqp", description="dense QP solver (qpsolvers)")
    contact: ContactSection = Field(default_factory=ContactSection)


class Scenario(BaseModel):
    """One run of the gait lab."""

    model_config = ConfigDict(frozen=True, extra="forbid", allow_inf_nan=False, title="hexlab scenario")

    name: str = Field("custom", max_length=80, description="a label")
    description: str = Field("", max_length=2000, description="what the run shows")
    time_step: float = Field(0.02, ge=0.002, le=0.1, description="sampling step h (s)")
    robot: RobotSection = Field(default_factory=RobotSection)
    terrain: TerrainSection = Field(default_factory=TerrainSection)
    gait: GaitSection = Field(default_factory=GaitSection)
    motion: MotionSection = Field(default_factory=MotionSection)
    stance: StanceSection = Field(default_factory=StanceSection)
    slip: SlipSection = Field(default_factory=SlipSection)
    dynamics: DynamicsSection = Field(default_factory=DynamicsSection)

    @model_validator(mode="after")
    def _fits(self) -> Scenario:
        stride = self.gait.stroke / self.gait.duty_factor
        ramp_distance = self.motion.speed * self.motion.ramp_time / 2.0
        if ramp_distance > stride * self.gait.cycles / 2.0:
            raise ValueError(
                f"motion.ramp_time = {self.motion.ramp_time} s is too long: the ramps cover "
                f"{2 * ramp_distance:.3f} m, more than the {stride * self.gait.cycles:.3f} m of "
                f"{self.gait.cycles} strides of {stride:.3f} m; at most {stride * self.gait.cycles / self.motion.speed:.2f} s")
        if self.steps > MAX_STEPS:
            raise ValueError(f"the run has {self.steps} time steps, more than the limit {MAX_STEPS}: "
                             f"raise time_step or lower gait.cycles")
        for name in ("landing_heights", "swing_heights"):
            table = getattr(self.terrain, name)
            if table is not None and any(len(row) < self.gait.cycles for row in table):
                raise ValueError(f"terrain.{name} needs {self.gait.cycles} values per leg (gait.cycles)")
        return self

    @property
    def duration(self) -> float:
        """Total time t3 − t0 = n·S/v + Δt of the motion (s) (spec §5.3 with v_t0 = 0)."""
        stride = self.gait.stroke / self.gait.duty_factor
        return self.gait.cycles * stride / self.motion.speed + self.motion.ramp_time

    @property
    def steps(self) -> int:
        """Number of time samples: t = 0, h, 2h, … and the end time t3 itself."""
        return int(math.ceil(self.duration / self.time_step - 1e-9)) + 1

    # ---- I/O ------------------------------------------------------------------------------------
    @classmethod
    def from_file(cls, path: str | Path) -> Scenario:
        """Read a scenario JSON file."""
        return cls.model_validate_json(Path(path).read_text())

    def with_overrides(self, overrides: dict[str, Any]) -> Scenario:
        """A copy with fields replaced by dotted path, e.g. ``{"gait.duty_factor": 0.75}``."""
        data = self.model_dump()
        for path, value in overrides.items():
            node = data
            keys = path.split(".")
            for key in keys[:-1]:
                if not isinstance(node.get(key), dict):
                    raise KeyError(f"{path}: {key!r} is not a section of the scenario")
                node = node[key]
            if keys[-1] not in node:
                raise KeyError(f"{path}: no field {keys[-1]!r} (fields: {', '.join(sorted(node))})")
            node[keys[-1]] = value
        return Scenario.model_validate(data)


MAX_STEPS = 20000
"""Most time samples one scenario may have."""


def parse_value(text: str) -> Any:
    """A ``--set`` value: JSON if it parses (numbers, true, null, lists), else the plain string."""
    try:
        return json.loads(text)
    except json.JSONDecodeError:
        return text


def describe_errors(err: ValidationError) -> list[str]:
    """One line per validation error: the field path, the value and what was expected."""
    lines = []
    for e in err.errors():
        path = ".".join(str(p) for p in e["loc"]) or "scenario"
        value = e.get("input")
        shown = json.dumps(value) if isinstance(value, (int, float, str, bool)) or value is None else "…"
        lines.append(f"{path} = {shown}: {e['msg']}" if e["loc"] else e["msg"].removeprefix("Value error, "))
    return lines
