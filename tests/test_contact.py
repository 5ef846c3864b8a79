"""Tests of the foot–ground contact model (book §4.1.3, App. A.10)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from scipy.integrate import quad
from scipy.optimize import brentq

from hexlab.contact import (
    ContactParams,
    FootpadGeometry,
    contact_arm,
    footpad_geometry,
    friction_coefficient,
    friction_pyramid,
    impact_direction,
    impact_normal_force,
    moment_map,
    pad_tilt,
    required_friction,
    slip_friction_rows,
    terrain_basis,
    touchdown_impact,
)
from hexlab.frames import quaternion_to_matrix, rot_x, rot_y, rot_z, skew

P = ContactParams()
D = P.pad_diameter
R = D / 2.0
Z = np.array([0.0, 0.0, 1.0])
RNG = np.random.default_rng(20200)


def random_rotations(n: int) -> np.ndarray:
    return quaternion_to_matrix(RNG.normal(size=(n, 4)))


# --------------------------------------------------------------------------------------------
# Parameters
# --------------------------------------------------------------------------------------------


def test_defaults_are_table_4_2_in_si() -> None:
    assert (P.stiffness, P.exponent, P.c_max, P.penetration) == (1e9, 2.2, 1e7, 1e-5)
    assert (P.mu_s, P.mu_d, P.v_s, P.v_d, P.pad_diameter) == (0.3, 0.1, 0.01, 0.1, 0.025)
    with pytest.raises(dataclasses.FrozenInstanceError):
        P.mu_s = 0.5  # type: ignore[misc]


@pytest.mark.parametrize(
    ("changes", "pattern"),
    [
        ({"mu_d": 0.4}, r"mu_s = 0\.3 must be > mu_d = 0\.4"),
        ({"mu_d": 0.0}, r"mu_d = 0\.0 must be > 0"),
        ({"mu_s": 2.5, "mu_d": 0.5}, r"mu_s = 2\.5 must be <= 2"),
        ({"v_s": 0.0}, r"v_s = 0\.0 must be > 0"),
        ({"v_d": 0.005}, r"v_d = 0\.005 must be > v_s = 0\.01"),
        ({"stiffness": -1.0}, r"stiffness = -1\.0 must be > 0"),
        ({"exponent": 0.0}, r"exponent = 0\.0 must be > 0"),
        ({"penetration": float("nan")}, r"penetration = nan must be > 0"),
        ({"pad_diameter": 0.0}, r"pad_diameter = 0\.0 must be > 0"),
        ({"c_max": -1.0}, r"c_max = -1\.0 must be >= 0"),
    ],
)
def test_params_validation_names_field_value_and_limit(changes: dict, pattern: str) -> None:
    with pytest.raises(ValueError, match=r"ContactParams\." + pattern):
        ContactParams(**changes)


# --------------------------------------------------------------------------------------------
# Normal force (book Eqs. 4.21–4.24) and μ(v) (Eqs. 4.62–4.65)
# --------------------------------------------------------------------------------------------


def test_normal_force_reference_values() -> None:
    p = P.penetration
    assert impact_normal_force(p, 0.0, P) == pytest.approx(0.010, rel=1e-12)
    # Damping dominates: 1 mm/s at full damping depth adds C_max · 1e-3 = 1e4 N.
    assert impact_normal_force(p, 1e-3, P) - impact_normal_force(p, 0.0, P) == pytest.approx(1e4)
    # No contact above the terrain, no adhesion while separating fast.
    assert np.all(impact_normal_force([-1e-3, 0.0], [5.0, 5.0], P) == 0.0)
    assert impact_normal_force(p, -1.0, P) == 0.0


def test_step_damping_ramp_endpoints() -> None:
    """Damping coefficient dF/dδ̇ = C_max·f: f = 0 at first touch, 1 at δ = p, 1/2 midway."""
    p = P.penetration
    depths = np.array([1e-9 * p, 0.5 * p, p, 3.0 * p])
    coefficient = impact_normal_force(depths, 1.0, P) - impact_normal_force(depths, 0.0, P)
    np.testing.assert_allclose(coefficient / P.c_max, [0.0, 0.5, 1.0, 1.0], atol=1e-9)


@pytest.mark.parametrize(("load", "expected"), [(21.9, 3.30e-4), (10.95, 2.41e-4)])
def test_static_penetration(load: float, expected: float) -> None:
    depth = brentq(lambda x: impact_normal_force(x, 0.0, P) - load, 1e-6, 1e-2, xtol=1e-15)
    assert depth == pytest.approx(expected, abs=5e-7)


MU_TABLE = [
    (-0.2, 0.1), (-0.1, 0.1), (-0.055, 0.2), (-0.01, 0.3), (-0.005, 0.20625), (0.0, 0.0),
    (0.005, -0.20625), (0.01, -0.3), (0.02, -0.29314), (0.055, -0.2), (0.1, -0.1), (0.2, -0.1),
]  # fmt: skip


def test_friction_coefficient_reference_table() -> None:
    v, mu = np.array(MU_TABLE).T
    np.testing.assert_allclose(friction_coefficient(v, P), mu, atol=1e-5, rtol=0)
    assert friction_coefficient(0.013, P) == pytest.approx(-friction_coefficient(-0.013, P))
    # Continuous at both transition speeds.
    for edge in (P.v_s, P.v_d):
        below, above = friction_coefficient([edge * (1 - 1e-9), edge * (1 + 1e-9)], P)
        assert below == pytest.approx(above, abs=1e-8)


# --------------------------------------------------------------------------------------------
# Footpad geometry (App. A.10)
# --------------------------------------------------------------------------------------------


def test_worked_example_12_18_degrees() -> None:
    g = footpad_geometry(np.radians(12.18), P)
    assert g.r_b == pytest.approx(0.0124526, abs=5e-8)
    assert g.a == pytest.approx(4.740e-5, abs=5e-9)
    assert g.h_c == pytest.approx(2.8574e-6, abs=5e-11)
    assert g.r_e == pytest.approx(2.709e-5, abs=5e-9)
    assert np.degrees(g.chi) == pytest.approx(70.21, abs=5e-3)
    assert np.tan(g.chi) == pytest.approx(2.780, abs=5e-4)
    assert g.volume == pytest.approx(2.81e-13, abs=5e-16)
    assert g.b == pytest.approx(1e-5 / np.cos(np.radians(12.18)))
    assert not g.full_face


@pytest.mark.parametrize(("delta_deg", "h_c", "chi_deg"), [(45.0, 2.86504e-4, 30.90), (80.0, None, 6.03)])
def test_worked_examples_1mm(delta_deg: float, h_c: float | None, chi_deg: float) -> None:
    g = footpad_geometry(np.radians(delta_deg), P, depth=1e-3)
    if h_c is not None:
        assert g.h_c == pytest.approx(h_c, abs=5e-10)
    assert np.degrees(g.chi) == pytest.approx(chi_deg, abs=5e-3)


def quadrature_face(delta: float, p: float) -> tuple[float, float]:
    """V and h_c from first principles: the face point at distance u from the chord lies at depth
    u·sin δ; its generator (parallel to the pad axis) is engulfed for a length u·sin δ/cos δ at a
    mean depth u·sin δ/2. Integrated over x across the face with the full chord width
    2·sqrt(R² - x²), so it holds for any chord position (r_b < 0 and full face included)."""
    r_b = R - p / np.sin(delta)
    if r_b > -R:  # x in [r_b, R]; quadrature weight sqrt(R - x)
        lower, wvar, width = r_b, (0.0, 0.5), lambda x: 2.0 * np.sqrt(R + x)
    else:  # whole face; weight sqrt(x + R)·sqrt(R - x)
        lower, wvar, width = -R, (0.5, 0.5), lambda x: 2.0
    kw = dict(weight="alg", wvar=wvar, epsabs=0.0, epsrel=1e-13)
    m1 = quad(lambda x: (x - r_b) * width(x), lower, R, **kw)[0]
    m2 = quad(lambda x: (x - r_b) ** 2 * width(x), lower, R, **kw)[0]
    return np.tan(delta) * m1, np.sin(delta) * m2 / (2.0 * m1)


def quadrature_book_slices(delta: float, p: float) -> tuple[float, float]:
    """V = tan δ ∫_0^Y r_a² dy and h_c = sin δ I3/(3 I2) (Eqs. A.190–A.205), valid for r_b >= 0."""
    r_b = R - p / np.sin(delta)
    y_max = np.sqrt(R * R - r_b * r_b)

    def r_a(y: float) -> float:
        return float(np.sqrt(R * R - y * y) - r_b)

    i2 = quad(lambda y: r_a(y) ** 2, 0.0, y_max, epsabs=0.0, epsrel=1e-13, limit=200)[0]
    i3 = quad(lambda y: r_a(y) ** 3, 0.0, y_max, epsabs=0.0, epsrel=1e-13, limit=200)[0]
    return np.tan(delta) * i2, np.sin(delta) * i3 / (3.0 * i2)


CASES = [(d, p) for d in (2.0, 12.18, 30.0, 60.0, 89.0) for p in (1e-5, 1e-4, 1e-3)] + [
    (3.0, 1e-3),  # a = 0.76 d: chord beyond the face centre (r_b < 0)
    (10.0, 4e-3),  # a = 0.92 d
    (2.0, 1e-3),  # a = 1.15 d: full face
]


@pytest.mark.parametrize(("delta_deg", "p"), CASES)
def test_closed_form_matches_quadrature(delta_deg: float, p: float) -> None:
    delta = np.radians(delta_deg)
    g = footpad_geometry(delta, P, depth=p)
    volume, h_c = quadrature_face(delta, p)
    assert g.volume == pytest.approx(volume, rel=1e-9)
    assert g.h_c == pytest.approx(h_c, rel=1e-9)
    assert g.r_e == pytest.approx(2.0 * h_c / np.sin(delta), rel=1e-9)
    if g.r_b >= 0.0:
        volume_b, h_c_b = quadrature_book_slices(delta, p)
        assert g.volume == pytest.approx(volume_b, rel=1e-6)
        assert g.h_c == pytest.approx(h_c_b, rel=1e-6)


def test_section_coordinates_consistent() -> None:
    """χ and w from the explicit section points D and P'_i3 (App. A.10); A.216 and A.218 hold."""
    for delta_deg, p in [(12.18, 1e-5), (45.0, 1e-3), (75.0, 2e-4)]:
        dl = np.radians(delta_deg)
        g = footpad_geometry(dl, P, depth=p)
        c, s, t = np.cos(dl), np.sin(dl), np.tan(dl)
        point_d = np.array([g.a * c + g.h_c * t, -p + g.h_c])
        point_p = np.array([g.r_e * c + g.h_c * t, 0.0])
        line = point_p - point_d
        assert np.linalg.norm(line) == pytest.approx(g.w, rel=1e-12)
        np.testing.assert_allclose(line / g.w, [-np.sin(g.chi), np.cos(g.chi)], atol=1e-12)
        cos_chi = (g.h_c + (R - g.r_b - g.r_e) * s) / g.w  # Eq. A.216 as printed
        assert np.cos(g.chi) == pytest.approx(cos_chi, rel=1e-10)
        assert (p - g.w * np.cos(g.chi)) / c == pytest.approx(g.h_c / c, rel=1e-9)  # HD
        hypot_w = np.sqrt(g.h_c**2 + (g.a - g.r_e) ** 2 + 2 * g.h_c * (g.a - g.r_e) * s)
        assert g.w == pytest.approx(hypot_w, rel=1e-12)  # Eqs. A.213-A.215
        np.testing.assert_allclose(g.arm, point_p - [g.a * c, -p], rtol=1e-12)


@pytest.mark.parametrize("delta_deg", [1.0, 20.0, 60.0, 89.0])
def test_thin_sliver_limits(delta_deg: float) -> None:
    delta = np.radians(delta_deg)
    errors = []
    for p in (1e-7, 1e-9):
        g = footpad_geometry(delta, ContactParams(penetration=p))
        limits = np.array([2 * p / 7, 4 * g.a / 7, 0.6 / np.tan(delta)])
        errors.append(np.abs(np.array([g.h_c, g.r_e, np.tan(g.chi)]) / limits - 1.0))
    assert np.all(errors[1] < 1e-5)
    assert np.all(errors[1] < errors[0])  # the limit is approached, not an artefact


def test_delta_clamp_and_depth_floor() -> None:
    def at(deg: float, **kw: float) -> FootpadGeometry:
        return footpad_geometry(np.radians(deg), P, **kw)

    assert at(0.0).chi == at(1.0).chi and at(-5.0).h_c == at(1.0).h_c
    assert at(90.0).h_c == at(89.0).h_c
    assert np.degrees(at(0.0).delta) == pytest.approx(1.0)
    assert at(30.0, depth=1e-7).h_c == at(30.0).h_c  # p_geom = max(depth, p)
    assert at(30.0, depth=2e-4).depth == 2e-4
    g = footpad_geometry(np.radians([5.0, 40.0]), P, depth=[1e-4, 3e-4])
    assert g.chi.shape == (2,) and g.arm.shape == (2, 2)
    assert g.h_c[1] == pytest.approx(at(40.0, depth=3e-4).h_c, rel=1e-14)


def test_full_face_case() -> None:
    p, delta = 2e-3, np.radians(3.0)  # a = 0.038 m > d
    g = footpad_geometry(delta, P, depth=p)
    assert g.full_face and g.chi == 0.0 and g.half_chord == 0.0
    np.testing.assert_allclose(g.arm, [-R * np.cos(delta), p], rtol=1e-14)
    # Engulfed volume of an obliquely cut cylinder: face area × axial length at the centre.
    centre_depth = p - R * np.sin(delta)
    assert g.volume == pytest.approx(np.pi * R * R * centre_depth / np.cos(delta), rel=1e-12)
    assert g.w == pytest.approx(centre_depth)
    # V and h_c are continuous across a = d (partial closed form just below, full face above).
    edge = D * np.sin(delta)
    below = footpad_geometry(delta, P, depth=edge * (1 - 1e-9))
    above = footpad_geometry(delta, P, depth=edge * (1 + 1e-9))
    assert not below.full_face and above.full_face
    assert below.volume == pytest.approx(above.volume, rel=1e-6)
    assert below.h_c == pytest.approx(above.h_c, rel=1e-6)


# --------------------------------------------------------------------------------------------
# 3-D tilt, arm and moment map
# --------------------------------------------------------------------------------------------


def test_pad_tilt_matches_book_formula_in_vertical_leg_plane() -> None:
    """δ = π/2 - (β2 + β3 - ψ) (Eq. A.186) for β2 + β3 = 85°, ψ = 7.18° in any vertical plane."""
    elevation = np.radians(85.0 - 7.18)
    for azimuth in np.radians([0.0, 35.0, 200.0]):
        horizontal = np.array([np.cos(azimuth), np.sin(azimuth), 0.0])
        knee_to_foot = -(np.cos(elevation) * horizontal + np.sin(elevation) * Z)
        for tibia in (knee_to_foot, -3.0 * knee_to_foot):  # sense and length do not matter
            delta, s_hat = pad_tilt(tibia, Z)
            assert np.degrees(delta) == pytest.approx(12.18, abs=1e-10)
            np.testing.assert_allclose(s_hat, horizontal, atol=1e-14)


def test_pad_tilt_degenerate_and_vectorised() -> None:
    delta, s_hat = pad_tilt([0.0, 0.0, -2.0], Z)
    assert delta == 0.0
    np.testing.assert_array_equal(s_hat, [1.0, 0.0, 0.0])  # fallback: terrain_basis e1
    x_axis = np.array([1.0, 0.0, 0.0])
    delta, s_hat = pad_tilt(x_axis, x_axis)  # wall terrain: e1 falls back to the G y axis
    assert delta == 0.0
    np.testing.assert_allclose(s_hat, [0.0, 1.0, 0.0], atol=1e-15)
    assert np.all(np.isfinite(contact_arm([0.0, 0.0, 1.0], Z, P)))
    # Rotating tibia and normal together keeps δ and rotates ŝ (tilted terrain).
    tibias = RNG.normal(size=(5, 3))
    rot = random_rotations(5)
    normals = rot @ Z
    delta0, s0 = pad_tilt(tibias, Z)
    delta1, s1 = pad_tilt(np.einsum("nij,nj->ni", rot, tibias), normals)
    np.testing.assert_allclose(delta1, delta0, atol=1e-12)
    np.testing.assert_allclose(s1, np.einsum("nij,nj->ni", rot, s0), atol=1e-12)
    assert np.allclose(np.sum(s1 * normals, axis=-1), 0.0, atol=1e-12)


def brute_force_pad(tibia_up: np.ndarray, p: float) -> tuple[np.ndarray, float, float]:
    """Arm H → P'_i3, V and h_c of a 3-D pad of axis ``tibia_up`` dipped to depth p in z <= 0.

    Polar grid over the bottom face; each face point's generator along the axis is engulfed for
    length depth/cos δ with mean depth depth/2. No section formula is used.
    """
    t = tibia_up / np.linalg.norm(tibia_up)
    f1 = np.cross(t, [0.3, -0.5, 0.8])
    f1 /= np.linalg.norm(f1)
    f2 = np.cross(t, f1)
    rho_nodes, rho_w = np.polynomial.legendre.leggauss(300)
    rho, rho_w = R * (rho_nodes + 1) / 2, R * rho_w / 2
    theta = np.linspace(0.0, 2 * np.pi, 4000, endpoint=False)
    rr, tt = np.meshgrid(rho, theta, indexing="ij")
    weight = (rho_w * rho)[:, None] * (2 * np.pi / theta.size)
    face = rr[..., None] * (np.cos(tt)[..., None] * f1 + np.sin(tt)[..., None] * f2)
    lowest = -(Z - t[2] * t)
    h_point = R * lowest / np.linalg.norm(lowest)  # lowest rim point, face centre at 0
    face = face + np.array([0.0, 0.0, -p - h_point[2]])
    h_point = h_point + np.array([0.0, 0.0, -p - h_point[2]])
    depth = np.maximum(-face[..., 2], 0.0)
    length = depth / t[2]
    volume = np.sum(weight * length)
    moment = (weight * length)[..., None] * (face + 0.5 * length[..., None] * t)
    centroid = np.sum(moment, axis=(0, 1)) / volume
    h_c = np.sum(weight * length * depth / 2) / volume
    contact_point = centroid * [1.0, 1.0, 0.0]
    return contact_point - h_point, volume, h_c


@pytest.mark.parametrize(("tibia", "p"), [([0.3, -0.2, 1.0], 2e-3), ([-0.1, 0.5, -1.0], 1e-3)])
def test_contact_arm_against_3d_pad(tibia: list[float], p: float) -> None:
    tibia = np.array(tibia)
    up = tibia if tibia[2] > 0 else -tibia
    arm_ref, volume_ref, h_c_ref = brute_force_pad(up, p)
    arm = contact_arm(tibia, Z, P, depth=p)
    np.testing.assert_allclose(arm, arm_ref, atol=1e-4 * np.linalg.norm(arm_ref))
    assert arm[2] == pytest.approx(p)
    delta, _ = pad_tilt(tibia, Z)
    g = footpad_geometry(delta, P, depth=p)
    assert g.volume == pytest.approx(volume_ref, rel=1e-4)
    assert g.h_c == pytest.approx(h_c_ref, rel=1e-4)


def test_contact_arm_on_tilted_terrain_and_vectorised() -> None:
    rot = random_rotations(4)
    tibias = np.array([[0.3, -0.2, 1.0], [0.1, 0.1, -1.0], [-0.5, 0.0, 1.0], [0.0, 0.7, 1.0]])
    flat = contact_arm(tibias, Z, P, depth=1e-3)
    tilted = contact_arm(np.einsum("nij,nj->ni", rot, tibias), rot @ Z, P, depth=1e-3)
    assert tilted.shape == (4, 3)
    np.testing.assert_allclose(tilted, np.einsum("nij,nj->ni", rot, flat), atol=1e-15)


def test_moment_map_is_cross_product() -> None:
    rot = random_rotations(8)
    arms = RNG.normal(size=(8, 3)) * 1e-4
    forces = RNG.normal(size=(8, 3)) * 30.0
    gamma = moment_map(arms, rot)
    assert gamma.shape == (8, 3, 3)
    expected = np.cross(np.einsum("nij,nj->ni", rot, arms), forces)
    np.testing.assert_allclose(np.einsum("nij,nj->ni", gamma, forces), expected, atol=1e-12)
    # the book's form A^{G0G}·[r]×·A^{GG0} (Eqs. 4.49, 4.51)
    np.testing.assert_allclose(gamma, rot @ skew(arms) @ np.swapaxes(rot, -1, -2), rtol=0, atol=1e-18)
    bank = rot_x(0.2) @ rot_y(-0.3) @ rot_z(0.1)
    single = moment_map(arms[0], bank) @ forces[0]
    np.testing.assert_allclose(single, np.cross(bank @ arms[0], forces[0]))


# --------------------------------------------------------------------------------------------
# Impact force vector
# --------------------------------------------------------------------------------------------


def test_impact_direction_modes() -> None:
    chi = np.radians(70.21)
    s_hat = np.array([np.cos(0.4), np.sin(0.4), 0.0])
    geometric = impact_direction(chi, s_hat)
    np.testing.assert_allclose(geometric, -np.sin(chi) * s_hat + np.cos(chi) * Z, atol=1e-15)
    book = impact_direction(chi, s_hat, mode="book")
    np.testing.assert_allclose(book, [np.sin(chi), 0.0, np.cos(chi)], atol=1e-15)
    eps = np.radians(30.0)
    book = impact_direction(chi, s_hat, mode="book", eps_s=eps)
    expected = [np.sin(chi) * np.cos(eps), -np.sin(chi) * np.sin(eps), np.cos(chi)]
    np.testing.assert_allclose(book, expected, atol=1e-15)
    # On tilted terrain: unit, angle χ from the local normal, horizontal part along -ŝ.
    normal = rot_x(0.3) @ rot_y(0.2) @ Z
    delta, s_loc = pad_tilt([0.2, -0.3, 1.0], normal)
    direction = impact_direction([chi, 0.1], s_loc, normal_g=normal)
    assert direction.shape == (2, 3)
    np.testing.assert_allclose(direction @ normal, np.cos([chi, 0.1]), atol=1e-14)
    np.testing.assert_allclose(direction @ s_loc, -np.sin([chi, 0.1]), atol=1e-14)
    with pytest.raises(ValueError, match="mode"):
        impact_direction(chi, s_hat, mode="other")  # type: ignore[arg-type]


def test_impact_direction_is_section_force_line() -> None:
    """In 3-D the geometric direction is D → P'_i3 of the section, mapped with ŝ."""
    tibia = np.array([0.25, 0.1, 1.0])
    delta, s_hat = pad_tilt(tibia, Z)
    g = footpad_geometry(delta, P, depth=1e-3)
    section = np.array([(g.r_e - g.a) * np.cos(g.delta), 1e-3 - g.h_c])  # P' - D
    expected = (section[0] * s_hat + section[1] * Z) / np.linalg.norm(section)
    np.testing.assert_allclose(impact_direction(g.chi, s_hat), expected, atol=1e-14)


def test_touchdown_impact() -> None:
    chi = np.radians(70.21)
    s_hat = np.array([0.0, 1.0, 0.0])
    direction = impact_direction(chi, s_hat)
    force = touchdown_impact(2e-4, P, chi, direction)
    f_z = impact_normal_force(P.penetration, 2e-4, P)
    assert f_z == pytest.approx(0.010 + 2e3)
    assert force[2] == pytest.approx(f_z, rel=1e-14)
    assert np.hypot(force[0], force[1]) == pytest.approx(f_z * np.tan(chi), rel=1e-12)
    np.testing.assert_allclose(force / np.linalg.norm(force), direction, atol=1e-15)
    assert force[1] < 0.0  # leans away from the deepest edge (-ŝ)
    deeper = touchdown_impact([0.0, 0.0], P, [0.0, chi], [Z, direction], penetration=3.3e-4)
    assert deeper.shape == (2, 3)
    assert deeper[0, 2] == pytest.approx(1e9 * 3.3e-4**2.2) and deeper[1, 2] == deeper[0, 2]


# --------------------------------------------------------------------------------------------
# Friction pyramid, required friction and slip rows
# --------------------------------------------------------------------------------------------


def pyramid_cases(normal: np.ndarray, tangent: np.ndarray | None = None) -> None:
    basis = terrain_basis(normal, tangent_g=tangent)
    e1, e2, n = basis.T
    q = friction_pyramid(P.mu_s, normal, tangent_g=tangent)
    mu_eff = P.mu_s / np.sqrt(2.0)
    f_n = 25.0
    assert np.all(q @ (f_n * n) > 0.0)
    assert np.any(q @ (-f_n * n) < 0.0)  # unilateral contact is implied
    for direction in (e1, -e1, e2, -e2, (e1 + e2) / np.sqrt(2), (e2 - e1) / np.sqrt(2)):
        along_face = np.max(np.abs([direction @ e1, direction @ e2]))
        for scale, inside in ((0.99, True), (1.01, False)):
            force = f_n * n + scale * mu_eff * f_n * direction / along_face
            assert np.all(q @ force >= 0.0) == inside


def test_friction_pyramid_flat_and_tilted() -> None:
    q = friction_pyramid(P.mu_s, Z)
    assert q[0, 2] == pytest.approx(0.212132, abs=5e-7)
    np.testing.assert_allclose(np.abs(q[:, :2]), [[1, 0], [1, 0], [0, 1], [0, 1]], atol=1e-15)
    pyramid_cases(Z)
    pyramid_cases(rot_x(0.4) @ rot_y(-0.25) @ Z)
    pyramid_cases(rot_x(0.4) @ Z, tangent=np.array([1.0, 1.0, 0.3]))
    pyramid_cases(np.array([1.0, 0.0, 0.0]))  # tangent falls back to y
    normals = random_rotations(3) @ Z
    assert friction_pyramid(P.mu_d, normals).shape == (3, 4, 3)
    assert friction_pyramid([0.1, 0.2, 0.3], normals).shape == (3, 4, 3)
    with pytest.raises(ValueError, match="mu"):
        friction_pyramid(-0.1, Z)
    with pytest.raises(ValueError, match="tangent_g"):
        friction_pyramid(0.3, Z, tangent_g=[0.0, 0.0, 2.0])


def test_pyramid_rejects_30_degree_bank_load() -> None:
    """Weight on a 30° bank seen in the terrain frame needs tan 30° > μ_s: outside the pyramid."""
    a_g0g = rot_y(np.radians(30.0))
    weight_g = a_g0g.T @ [0.0, 0.0, 65.7 / 6]
    assert required_friction(weight_g, Z) == pytest.approx(np.tan(np.radians(30.0)))
    assert np.any(friction_pyramid(P.mu_s, Z) @ weight_g < 0.0)


def test_required_friction() -> None:
    assert required_friction([3.0, 4.0, 10.0], Z) == pytest.approx(0.5)
    normal = rot_x(0.5) @ Z
    tangent = terrain_basis(normal)[:, 1]
    force = 8.0 * normal + 2.0 * tangent
    assert required_friction(force, normal) == pytest.approx(0.25)
    values = required_friction([[1.0, 0.0, 0.0], [1.0, 0.0, -1.0], [0.0, 0.0, 2.0]], Z)
    np.testing.assert_array_equal(values, [np.inf, np.inf, 0.0])


def test_slip_friction_rows() -> None:
    normal = rot_x(0.3) @ rot_y(0.1) @ Z
    slip = np.array([0.6, 0.8, 0.5])  # not in the plane: projected
    mu_v = friction_coefficient(0.05, P)
    a_eq, b_eq = slip_friction_rows(mu_v, normal, slip)
    assert a_eq.shape == (2, 3) and np.all(b_eq == 0.0)
    slip_t = slip - (slip @ normal) * normal
    slip_t /= np.linalg.norm(slip_t)
    f_n = 20.0
    # Solving the two rows with F·n = F_n gives F_t = |μ| F_n against the slip.
    force = np.linalg.solve(np.vstack([a_eq, normal]), [0.0, 0.0, f_n])
    np.testing.assert_allclose(force, f_n * (normal - abs(mu_v) * slip_t), atol=1e-12)
    assert required_friction(force, normal) == pytest.approx(abs(mu_v))
    # Friction along the slip, or sideways, violates the rows; the sign of μ does not matter.
    assert not np.allclose(a_eq @ (f_n * (normal + abs(mu_v) * slip_t)), 0.0)
    side = np.cross(normal, slip_t)
    assert not np.allclose(a_eq @ (force + side), 0.0)
    np.testing.assert_allclose(slip_friction_rows(-mu_v, normal, slip)[0], a_eq)
    rows, zeros = slip_friction_rows([0.1, 0.2], [Z, normal], [slip, slip])
    assert rows.shape == (2, 2, 3) and zeros.shape == (2, 2)


def test_the_thin_segment_series_stops_only_where_its_sums_no_longer_change() -> None:
    from hexlab.contact import _BETA_K, _SERIES_Q, _SERIES_TERMS, _binomial_beta_series

    q = np.concatenate([np.linspace(0.0, _SERIES_Q, 400), np.geomspace(1e-12, _SERIES_Q, 400)])
    got = _binomial_beta_series(q)
    for row, k in enumerate((1, 2)):  # every term of the series, as before the early stop
        term = np.full_like(q, _BETA_K[k])
        total = term.copy()
        for n in range(_SERIES_TERMS - 1):
            term = term * q * (0.5 - n) / (n + 1) * (k + n + 1) / (k + n + 2.5)
            total = total + term
        assert np.array_equal(got[row], total)
