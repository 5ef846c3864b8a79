"""The one definition of every series column and summary key: name, unit, frame, meaning.

The writers (CSV, Parquet, Arrow: units in the field metadata), the generated reference
``docs/columns.md`` (``hexlab columns > docs/columns.md``) and the REST schema all read it from here.
Frames: G0 is the world (Z up, gravity −Z), L0 the body frame at P0; "—" where none applies.
Per-leg columns have i = 1..6 (1 front-left, 2 front-right, 3 middle-left, 4 middle-right,
5 rear-left, 6 rear-right); per-joint columns coxa (yaw), femur and tibia (pitch).
"""

from __future__ import annotations

import re
from dataclasses import dataclass

from hexlab.errors import InputError
from hexlab.robot import JOINT_NAMES


@dataclass(frozen=True)
class Column:
    """One series column or summary key. ``name`` may hold ``{i}`` (leg 1..6) and ``{joint}``."""

    name: str
    unit: str
    frame: str
    meaning: str

    def expand(self) -> list[str]:
        """The concrete names of this entry.

        Returns:
            ``f{i}_z`` → ``f1_z`` … ``f6_z``; ``q{i}_{joint}`` → 18 names, leg-major; a plain name
            → itself.
        """
        names = [self.name]
        if "{i}" in self.name:
            names = [n.replace("{i}", str(i)) for n in names for i in range(1, 7)]
        if "{joint}" in self.name:
            names = [n.replace("{joint}", j) for n in names for j in JOINT_NAMES]
        return names

    def pattern(self) -> re.Pattern[str]:
        """A regular expression of the concrete names.

        Returns:
            The compiled pattern, anchored at both ends.
        """
        text = re.escape(self.name).replace(r"\{i\}", "[1-6]").replace(r"\{joint\}", "(?:coxa|femur|tibia)")
        return re.compile(f"^{text}$")


SERIES: tuple[Column, ...] = (
    Column("t", "s", "—", "time of the sample from the start of the run"),
    Column("base_x", "m", "G0", "x of the body origin P0"),
    Column("base_y", "m", "G0", "y of the body origin P0"),
    Column("base_z", "m", "G0", "z of the body origin P0"),
    Column("base_qw", "1", "L0 in G0", "orientation quaternion of the body, scalar part"),
    Column("base_qx", "1", "L0 in G0", "orientation quaternion of the body, x part"),
    Column("base_qy", "1", "L0 in G0", "orientation quaternion of the body, y part"),
    Column("base_qz", "1", "L0 in G0", "orientation quaternion of the body, z part"),
    Column("q{i}_{joint}", "rad", "joint", "joint angle (θ_i1 coxa, β_i2 femur, β_i3 tibia, the book's signs)"),
    Column("qd{i}_{joint}", "rad/s", "joint", "joint rate"),
    Column("qdd{i}_{joint}", "rad/s²", "joint", "joint acceleration"),
    Column("foot{i}_x", "m", "G0", "x of the foot tip P_i3"),
    Column("foot{i}_y", "m", "G0", "y of the foot tip P_i3"),
    Column("foot{i}_z", "m", "G0", "z of the foot tip P_i3"),
    Column("contact{i}", "0/1", "—", "1 while the leg is in support"),
    Column("com_x", "m", "G0", "x of the whole robot's centre of mass"),
    Column("com_y", "m", "G0", "y of the whole robot's centre of mass"),
    Column("com_z", "m", "G0", "z of the whole robot's centre of mass"),
    Column(
        "ssm_m",
        "m",
        "G0 XY",
        "static stability margin: signed distance of the COM projection to the support polygon (−∞: fewer than "
        "three non-collinear feet)",
    ),
    Column(
        "nesm_m", "m", "G0", "normalised energy stability margin of the least-stable support edge (negative: unstable)"
    ),
    Column("nesm_edge_a", "leg", "—", "first leg of the least-stable support edge (0: none)"),
    Column("nesm_edge_b", "leg", "—", "second leg of the least-stable support edge (0: none)"),
    Column("f{i}_x", "N", "G0", "ground force on foot i, x (the QP's distribution; 0 in swing)"),
    Column("f{i}_y", "N", "G0", "ground force on foot i, y"),
    Column("f{i}_z", "N", "G0", "ground force on foot i, z (never negative: contact is unilateral)"),
    Column(
        "tau{i}_{joint}", "N·m", "joint", "torque the actuator applies to the child link (touchdown impact included)"
    ),
    Column("power_W", "W", "—", "joint power Σ|τ·q̇| (or the chosen regeneration rule)"),
    Column(
        "power_el_W",
        "W",
        "—",
        "electrical power of the actuator model: Σ|τ_m ω_m + I²R| (or the chosen "
        "regeneration rule) plus every servo's idle power",
    ),
    Column("dgsm", "kg·m²/s", "G0", "dynamic gait stability measure of the least-stable edge (negative: unstable)"),
    Column(
        "zmp_x",
        "m",
        "G0",
        "x of the zero-moment point the motion needs, on the mean stance-foot height (NaN where the ground "
        "would have to pull: the needed force does not push up)",
    ),
    Column("zmp_y", "m", "G0", "y of the zero-moment point the motion needs (NaN as zmp_x)"),
    Column(
        "zmp_margin_m",
        "m",
        "G0 XY",
        "signed distance of the ZMP to the support polygon (negative: outside; −∞ where the ZMP is NaN or "
        "the support has fewer than three non-collinear feet)",
    ),
    Column(
        "mu_required",
        "1",
        "terrain",
        "least friction coefficient for which the step is feasible, in the run's friction model (NaN: no μ helps)",
    ),
    Column("feasible", "0/1", "—", "1 if the step meets balance, friction and torque limits"),
    Column(
        "binding",
        "text",
        "—",
        "the constraints that shape the step's optimum (nonzero duals), e.g. "
        "'L3 friction, L1 femur torque, L2 lift-off'; on an infeasible step the violated ones",
    ),
    Column("tipping", "0/1", "—", "1 if no pushing foot forces can balance the step (the robot would tip)"),
    Column("unbalanced_force_N", "N", "L0", "norm of the force the feet cannot supply on a tipping step"),
    Column("unbalanced_moment_Nm", "N·m", "L0 about P0", "norm of the moment the feet cannot supply on a tipping step"),
)
"""Every series column, in the order the writers emit them (dynamics columns from ``f{i}_x``)."""

SUMMARY: tuple[Column, ...] = (
    Column("feasible", "bool", "—", "every step meets balance, friction and torque limits"),
    Column("warnings", "list", "—", "one line per kind of problem, naming leg, joint, time and size"),
    Column("duration_s", "s", "—", "length of the run"),
    Column("distance_m", "m", "—", "path length of P0"),
    Column("mass_kg", "kg", "—", "mass of the robot"),
    Column("steps", "1", "—", "number of time samples"),
    Column("cycle_ends_s", "s", "—", "end time of each gait cycle"),
    Column("infeasible_steps", "1", "—", "steps that are not feasible"),
    Column("tipping_steps", "1", "—", "steps no pushing foot forces can balance"),
    Column("tipping_first_s", "s", "—", "time of the first tipping step (null: none)"),
    Column(
        "tipping_edges",
        "list",
        "G0",
        "per support edge tipped over: legs, steps, first_s, zmp_outside_m, unbalanced_force_N, unbalanced_moment_Nm",
    ),
    Column("P_av_W", "W", "—", "average joint power over the run"),
    Column("energy_J", "J", "—", "energy over the run"),
    Column("E_s", "1", "—", "specific energy consumption E/(m g d)"),
    Column("energy_per_cycle_J", "J", "—", "energy of each gait cycle"),
    Column("regeneration", "—", "—", "how negative joint power counts: absolute, positive or signed"),
    Column("P_el_av_W", "W", "—", "average electrical power of the actuator model (robot.actuator) over the run"),
    Column("energy_el_J", "J", "—", "electrical energy over the run"),
    Column("E_s_el", "1", "—", "electrical specific energy consumption E_el/(m g d)"),
    Column("energy_el_per_cycle_J", "J", "—", "electrical energy of each gait cycle"),
    Column(
        "energy_model",
        "—",
        "—",
        "the energy studies and optimisers compare (dynamics.energy): mechanical "
        "(P_av_W, E_s) or electrical (P_el_av_W, E_s_el)",
    ),
    Column("friction_model", "—", "—", "pyramid4 (the book's), pyramid8 or cone"),
    Column("tau_max_Nm", "N·m", "joint", "largest smooth joint torque (touchdown impacts excluded)"),
    Column(
        "tau_impact_max_Nm",
        "N·m",
        "joint",
        "largest joint torque at touchdown with the impact superposed (null: impacts off)",
    ),
    Column("tau_max_by_joint_Nm", "N·m", "joint", "largest torque per joint kind (coxa, femur, tibia)"),
    Column("ssm_min_m", "m", "G0 XY", "smallest static stability margin"),
    Column("nesm_min_m", "m", "G0", "smallest NESM"),
    Column("dgsm_min", "kg·m²/s", "G0", "smallest DGSM"),
    Column("zmp_margin_min_m", "m", "G0 XY", "smallest ZMP margin"),
    Column(
        "mu_required_max",
        "1",
        "terrain",
        "least μ for which the whole run is feasible in its friction model (null: no μ helps)",
    ),
    Column("mu_required_cone_max", "1", "terrain", "the same in the exact Coulomb cone"),
    Column("unbalanced_force_max_N", "N", "L0", "largest unbalanced force of a tipping step"),
    Column("unbalanced_moment_max_Nm", "N·m", "L0 about P0", "largest unbalanced moment of a tipping step"),
    Column("sum_fz_N", "N", "G0", "min, mean and max of the summed vertical foot forces"),
    Column(
        "base_residual_max",
        "N, N·m",
        "L0",
        "largest residual of the six balance rows on balanced steps (solver accuracy)",
    ),
)
"""Every summary key of a run (kinematics-only runs have the first ones and the margins)."""


VP_SERIES: tuple[Column, ...] = (
    Column("vp_base_x", "m", "G0", "x of the body origin P0 in MuJoCo"),
    Column("vp_base_y", "m", "G0", "y of the body origin P0 in MuJoCo"),
    Column("vp_base_z", "m", "G0", "z of the body origin P0 in MuJoCo"),
    Column("vp_base_qw", "1", "L0 in G0", "orientation quaternion of the body in MuJoCo, scalar part"),
    Column("vp_base_qx", "1", "L0 in G0", "orientation quaternion of the body in MuJoCo, x part"),
    Column("vp_base_qy", "1", "L0 in G0", "orientation quaternion of the body in MuJoCo, y part"),
    Column("vp_base_qz", "1", "L0 in G0", "orientation quaternion of the body in MuJoCo, z part"),
    Column("vp_q{i}_{joint}", "rad", "joint", "joint angle in MuJoCo"),
    Column("vp_f{i}_x", "N", "G0", "ground force on foot i in MuJoCo, x (its contact forces on the foot sphere)"),
    Column("vp_f{i}_y", "N", "G0", "ground force on foot i in MuJoCo, y"),
    Column("vp_f{i}_z", "N", "G0", "ground force on foot i in MuJoCo, z"),
    Column("vp_contact{i}", "0/1", "—", "1 while MuJoCo's ground pushes foot i with more than 0.5 N"),
    Column("vp_tilt_deg", "deg", "G0", "angle between MuJoCo's and the planned body z axes"),
)
"""The columns the virtual prototype (``hexlab vp``, :mod:`hexlab.vp`) adds beside a run's, one row per row."""

VP_REPORT: tuple[Column, ...] = (
    Column("mass_kg", "kg", "—", "mass of the robot in hexlab"),
    Column("vp_mass_kg", "kg", "—", "mass of the robot in MuJoCo"),
    Column("sum_fz_mean_rel", "1", "G0", "mean of MuJoCo's ΣF_z over m·g, minus 1"),
    Column("sum_fz_p05_rel", "1", "G0", "5th percentile of MuJoCo's ΣF_z over m·g, minus 1"),
    Column("sum_fz_p95_rel", "1", "G0", "95th percentile of MuJoCo's ΣF_z over m·g, minus 1"),
    Column(
        "stance_dfz_mean_N", "N", "G0", "per leg 1–6: mean |F_z(MuJoCo) − F_z(hexlab)| in settled stance (null: none)"
    ),
    Column("stance_fz_corr", "1", "—", "per leg 1–6: correlation of the two F_z series (null: one is constant)"),
    Column(
        "contact_agreement", "1", "—", "per leg 1–6: fraction of rows whose MuJoCo contact state is the planned one"
    ),
    Column("tracking_max_deg", "deg", "joint", "largest joint-angle error of MuJoCo's servos"),
    Column("drift_m", "m", "G0", "MuJoCo's minus the planned base position at the end (x, y, z)"),
    Column("drift_yaw_deg", "deg", "G0", "MuJoCo's minus the planned yaw at the end"),
    Column("tilt_max_deg", "deg", "G0", "largest angle between MuJoCo's and the planned body z axes"),
    Column("tipped", "bool", "—", "MuJoCo's robot rolled off a planned stance foot or leaned 5° from the plan"),
    Column("tipped_at_s", "s", "—", "when it first tipped (null: upright)"),
)
"""The report of the virtual prototype (``hexlab vp --report``, ``POST /vp``; a job item's ``summary["vp"]``)."""


TABLE: tuple[Column, ...] = (
    Column(
        "error", "text", "—", "why the run has no summary (a foothold out of reach, a failed worker); empty when it ran"
    ),
)
"""The columns a table of runs (``hexlab sweep``, ``hexlab study``, a REST job's results) has beside the swept
scenario paths and the summary keys, which it flattens (``sum_fz_N_min``; ``warnings`` joined by ``"; "``)."""


def describe(name: str, *, table: tuple[Column, ...] = SERIES + VP_SERIES) -> Column:
    """The entry of a concrete column or key name, e.g. ``describe("f3_z")``.

    Args:
        name: the concrete name.
        table: the entries to look in (default: the series columns, hexlab's and the VP's).

    Returns:
        The :class:`Column` whose pattern matches.

    Raises:
        hexlab.errors.InputError: for a name the table does not define.
    """
    for column in table:
        if column.pattern().match(name):
            return column
    raise InputError(f"{name!r} is not a documented column", argument="name", value=name)


def markdown() -> str:
    """The reference page ``docs/columns.md``.

    Returns:
        The Markdown text, one table per group of columns.
    """
    lines = [
        "# Result columns and summary keys",
        "",
        "Every column of a run's series (CSV, Parquet, JSON; one row per time step) and every key of its",
        "summary, with unit, frame and meaning. Parquet and Arrow files carry the unit, frame and meaning",
        "of each column in its field metadata, and the scenario and summary as JSON in the schema metadata.",
        "Frames: G0 is the world (Z up, gravity −Z), L0 the body frame at P0. Per-leg columns have",
        "i = 1..6 (1 front-left, 2 front-right, 3 middle-left, 4 middle-right, 5 rear-left, 6 rear-right);",
        "per-joint columns end in coxa (yaw), femur and tibia (pitch). Dynamics columns (from `f{i}_x` on)",
        "are absent from kinematics-only runs. A value that does not exist at a step is NaN (`nan` in CSV,",
        "null in JSON); the stability margins of a support of fewer than three non-collinear feet are −∞",
        "(`-inf` in CSV, null in JSON).",
        "",
        "This page is generated from `hexlab/columns.py` (`hexlab columns > docs/columns.md`);",
        "a test fails when it is stale.",
        "",
    ]
    for title, table in (
        ("Series columns (one row per time step)", SERIES),
        ("Summary keys", SUMMARY),
        ("Tables of runs: columns beside the swept paths and the flattened summary keys", TABLE),
        ("Virtual prototype: series columns beside the run's (`hexlab vp --out`)", VP_SERIES),
        ("Virtual prototype: report keys (`hexlab vp --report`; a job item's `summary.vp`)", VP_REPORT),
    ):
        lines += [f"## {title}", "", "| name | unit | frame | meaning |", "|---|---|---|---|"]
        lines += [f"| `{c.name}` | {c.unit} | {c.frame} | {c.meaning} |" for c in table]
        lines.append("")
    return "\n".join(lines)
