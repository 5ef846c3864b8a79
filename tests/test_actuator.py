"""The actuator model: electrical power a battery would see (docs/physics.md, "Electrical energy")."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from pydantic import ValidationError

from hexlab import presets
from hexlab.energy import electrical_joint_power, electrical_power, motor_torque, output_torque, total_power
from hexlab.results import joint_columns
from hexlab.scenario import JointActuator, Scenario, describe_errors
from hexlab.simulate import simulate

ROOT = Path(__file__).resolve().parents[1]

# The MX-106 defaults, written out: N = 225, K_t = 0.01132 N·m/A, R = 2.31 Ω, η_f = η_b = 0.634, 1.2 W idle.
N, KT, R, ETA, IDLE = 225.0, 0.01132, 2.31, 0.634, 1.2
PARAMS = {"gear_ratio": N, "torque_constant": KT, "resistance": R, "efficiency_forward": ETA, "efficiency_back": ETA}


def test_defaults_are_the_datasheet_derivation() -> None:
    """R = 12 V / 5.2 A at stall; K_t = 12 V / (225 · 45 rpm); η_f = 8.4 N·m / (225 K_t · 5.2 A); 0.1 A · 12 V idle."""
    a = JointActuator()
    assert a.gear_ratio == 225.0
    assert a.resistance == pytest.approx(12.0 / 5.2, abs=0.005)
    assert a.torque_constant == pytest.approx(12.0 / (225.0 * 45.0 * 2.0 * np.pi / 60.0), rel=1e-3)
    assert a.efficiency_forward == pytest.approx(8.4 / (225.0 * a.torque_constant * 5.2), abs=5e-4)
    assert a.idle_power == pytest.approx(0.1 * 12.0)
    # the servo's stall torque at 12 V covers the robot's ±6 N·m
    assert (
        a.torque_constant * (12.0 / a.resistance) * a.gear_ratio * a.efficiency_forward >= Scenario().robot.torque_limit
    )


def test_holding_a_torque_costs_the_winding_loss_only() -> None:
    """One joint at rest holding 1.5 N·m: I = 1.5 / (225 · 0.634 · 0.01132) = 0.92891 A, I²R = 1.99323 W."""
    tau = np.zeros((1, 18))
    tau[0, 1] = 1.5
    p = electrical_joint_power(tau, np.zeros((1, 18)), **PARAMS)
    assert p[0, 1] == pytest.approx(1.99323, rel=1e-5)
    assert np.count_nonzero(p[0, [0, *range(2, 18)]]) == 0
    total = electrical_power(tau, np.zeros((1, 18)), **PARAMS, idle_power=IDLE)
    assert total[0] == pytest.approx(1.99323 + 18 * 1.2, rel=1e-6)
    # a holding torque of either sign costs the same (the gears are passed forward at rest)
    assert electrical_power(-tau, np.zeros((1, 18)), **PARAMS)[0] == pytest.approx(1.99323, rel=1e-5)


def test_constant_torque_and_speed_driving_and_back_driven() -> None:
    """τ = 2 N·m at ω = 0.5 rad/s: P = τω/η_f + I²R driving, τω·η_b + I²R back-driven."""
    tau = np.full((4, 18), 2.0)
    qd = np.full((4, 18), 0.5)
    p = electrical_joint_power(tau, qd, **PARAMS)
    current = 2.0 / (N * ETA * KT)
    np.testing.assert_allclose(p, 2.0 * 0.5 / ETA + current**2 * R)
    assert p[0, 0] == pytest.approx(1.57729 + 1.53400 * 2.31, rel=1e-5)  # 1.0 / 0.634, (1.23855 A)²
    back = electrical_joint_power(tau, -qd, **{**PARAMS, "efficiency_back": 0.5})
    np.testing.assert_allclose(back, -2.0 * 0.5 * 0.5 + (2.0 * 0.5 / (N * KT)) ** 2 * R)
    # the time grid does not matter: the same at every sample, and for every joint
    assert np.ptp(p) == 0.0


def test_ideal_actuator_gives_the_mechanical_power() -> None:
    """η = 1, R = 0, no friction, no idle: the electrical power is the book's τ q̇ under every rule."""
    rng = np.random.default_rng(3)
    tau, qd = rng.normal(size=(50, 18)), rng.normal(size=(50, 18))
    ideal = {**PARAMS, "resistance": 0.0, "efficiency_forward": 1.0, "efficiency_back": 1.0}
    for rule in ("absolute", "positive", "signed"):
        np.testing.assert_allclose(
            electrical_power(tau, qd, rule=rule, **ideal), total_power(tau, qd, rule=rule), atol=1e-12
        )


def test_joint_friction_adds_to_the_output_torque() -> None:
    tau = np.array([[1.0, 1.0, -1.0, 0.5]])
    qd = np.array([[2.0, -2.0, 0.0, -1.0]])
    out = output_torque(tau, qd, viscous_friction=0.1, coulomb_friction=0.05)
    np.testing.assert_allclose(out, [[1.0 + 0.2 + 0.05, 1.0 - 0.2 - 0.05, -1.0, 0.5 - 0.1 - 0.05]])
    # the friction makes the second joint's output torque 0.75 N·m against its motion: back-driven
    tm = motor_torque(out, qd, gear_ratio=10.0, efficiency_forward=0.5, efficiency_back=0.8)
    np.testing.assert_allclose(tm, [[1.25 / 5.0, 0.75 * 0.8 / 10.0, -1.0 / 5.0, 0.35 * 0.8 / 10.0]])


def test_a_static_stance_of_a_run_costs_windings_and_idle_exactly() -> None:
    """At t = 0 tripod-flat stands still (q̇ = 0): P_el = Σ (τ/(N η_f K_t))² R + 18 · idle from the run's
    own RNEA/QP torques."""
    result = simulate(presets.load("tripod-flat").with_overrides({"gait.cycles": 1, "time_step": 0.05}))
    s = result.series
    qd = np.array([s[c][0] for c in joint_columns("qd")])
    tau = np.array([s[c][0] for c in joint_columns("tau")])
    assert qd.size == tau.size == 18 and np.all(qd == 0.0) and np.abs(tau).max() > 0.5
    expected = np.sum((tau / (N * ETA * KT)) ** 2 * R) + 18 * IDLE
    assert s["power_el_W"][0] == pytest.approx(expected, rel=1e-12)
    assert s["power_W"][0] == 0.0


def _run(speed: float, **fields: object) -> dict[str, object]:
    return simulate(presets.load("tripod-flat").with_overrides({"motion.speed": speed, **fields})).summary


def test_electrical_specific_energy_falls_with_speed_where_the_mechanical_is_flat() -> None:
    """The book's §4.2.2.1 trend. Measured (3 cycles, h = 0.02 s): E_s_el 7.91 → 3.78 from 0.06 to
    0.14 m/s (ratio 0.478) while E_s stays 0.247 → 0.249. Held: the electrical E_s falls to below
    0.55 of its value, and no faster than the run's duration (a cost purely per unit time would
    scale with it: ratio 0.462)."""
    slow, fast = _run(0.06), _run(0.14)
    assert fast["E_s"] == pytest.approx(slow["E_s"], rel=0.02)
    ratio = fast["E_s_el"] / slow["E_s_el"]
    assert fast["duration_s"] / slow["duration_s"] < ratio < 0.55
    assert fast["distance_m"] == pytest.approx(slow["distance_m"])
    for s in (slow, fast):
        assert s["E_s_el"] == pytest.approx(s["energy_el_J"] / (s["mass_kg"] * 9.81 * s["distance_m"]), rel=1e-12)
        # the cycles cover the run but for its end: their sum is at most the total, to rounding
        assert len(s["energy_el_per_cycle_J"]) == 3 and sum(s["energy_el_per_cycle_J"]) <= s["energy_el_J"] * (
            1 + 1e-12
        )
        assert s["P_el_av_W"] > 18 * IDLE + s["P_av_W"] / ETA and s["energy_model"] == "mechanical"


def test_energy_model_and_actuator_through_overrides() -> None:
    base = presets.load("tripod-flat").with_overrides({"gait.cycles": 1, "time_step": 0.05})
    plain = simulate(base).summary
    chosen = simulate(base.with_overrides({"dynamics.energy": "electrical"})).summary
    assert chosen["energy_model"] == "electrical"
    assert all(chosen[k] == plain[k] for k in ("P_av_W", "E_s", "P_el_av_W", "E_s_el"))
    no_idle = simulate(
        base.with_overrides({f"robot.actuator.{k}.idle_power": 0.0 for k in ("coxa", "femur", "tibia")})
    ).summary
    assert plain["P_el_av_W"] - no_idle["P_el_av_W"] == pytest.approx(18 * IDLE, rel=1e-9)
    assert no_idle["P_av_W"] == plain["P_av_W"]


@pytest.mark.parametrize(
    ("path", "value", "limit"),
    [
        ("robot.actuator.femur.efficiency_forward", 1.5, "less than or equal to 1"),
        ("robot.actuator.tibia.gear_ratio", 0.5, "greater than or equal to 1"),
        ("dynamics.energy", "battery", "'mechanical' or 'electrical'"),
    ],
)
def test_bad_actuator_values_name_the_field_and_the_limit(path: str, value: object, limit: str) -> None:
    with pytest.raises(ValidationError) as info:
        Scenario().with_overrides({path: value})
    (line,) = describe_errors(info.value)
    assert line.startswith(f"{path} = ") and limit in line


def test_the_cli_takes_the_energy_model_and_rejects_a_bad_one() -> None:
    hexlab = [
        sys.executable,
        "-m",
        "hexlab.cli",
        "simulate",
        "--preset",
        "tripod-flat",
        "--set",
        "gait.cycles=1",
        "--set",
        "time_step=0.05",
    ]
    ok = subprocess.run(
        [*hexlab, "--set", "dynamics.energy=electrical"], capture_output=True, text=True, cwd=ROOT, timeout=120
    )
    assert ok.returncode == 0 and '"energy_model": "electrical"' in ok.stdout and '"E_s_el"' in ok.stdout
    bad = subprocess.run(
        [*hexlab, "--set", "robot.actuator.coxa.resistance=-1"], capture_output=True, text=True, cwd=ROOT, timeout=120
    )
    assert bad.returncode == 2 and "robot.actuator.coxa.resistance = -1" in bad.stderr
