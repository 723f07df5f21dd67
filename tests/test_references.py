"""Check the engine-free references against published values and independent derivations."""

from __future__ import annotations

import math

import numpy as np
import pytest
from references import (
    cantilever_beta_l,
    cantilever_frequencies,
    eb_self_weight_deflection,
    eb_tip_load_deflection,
    eb_tip_load_slope,
    elastica_tip_load,
    y_frame_out_of_plane_tip_deflection,
)
from scipy.integrate import quad


def test_euler_bernoulli_formulas() -> None:
    assert eb_tip_load_deflection(3.0, 2.0, 4.0) == pytest.approx(3.0 * 8.0 / 12.0)
    assert eb_tip_load_slope(3.0, 2.0, 4.0) == pytest.approx(3.0 * 4.0 / 8.0)
    assert eb_self_weight_deflection(3.0, 2.0, 4.0) == pytest.approx(3.0 * 16.0 / 32.0)


def test_cantilever_beta_l_matches_published_roots() -> None:
    # Blevins, Formulas for Natural Frequency and Mode Shape, clamped-free beam.
    np.testing.assert_allclose(cantilever_beta_l(3), [1.8751, 4.6941, 7.8548], atol=1e-4)


def test_cantilever_beta_l_tends_to_odd_half_pi() -> None:
    roots = cantilever_beta_l(40)
    assert np.all(np.diff(roots) > 0.0)
    np.testing.assert_allclose(roots[10:], (2 * np.arange(11, 41) - 1) * math.pi / 2, atol=1e-6)


def test_cantilever_frequencies_scale() -> None:
    L, EI, rho_A = 2.0, 3.0, 0.5
    omega = cantilever_frequencies(2, L, EI, rho_A)
    # First mode: omega_1 = 3.5160 sqrt(EI / (rho_A L^4)).
    assert omega[0] == pytest.approx(3.5160 * math.sqrt(EI / (rho_A * L**4)), rel=1e-4)
    assert omega[1] / omega[0] == pytest.approx((4.6941 / 1.8751) ** 2, rel=1e-4)


@pytest.mark.parametrize(
    ("load", "drop"),
    # Bisshopp and Drucker (1945), Quart. Appl. Math. 3, 272: vertical tip deflection / L.
    [(1.0, 0.30172), (2.0, 0.49346), (5.0, 0.71379), (10.0, 0.81061)],
)
def test_elastica_matches_bisshopp_drucker(load: float, drop: float) -> None:
    assert elastica_tip_load(load).tip_drop == pytest.approx(drop, abs=2e-4)


def test_elastica_small_load_is_euler_bernoulli() -> None:
    load = 1e-3
    sol = elastica_tip_load(load)
    # In units of L with EI = 1 the load parameter is the tip force.
    assert sol.tip_drop == pytest.approx(eb_tip_load_deflection(load, 1.0, 1.0), rel=1e-3)
    assert sol.tip_angle == pytest.approx(eb_tip_load_slope(load, 1.0, 1.0), rel=1e-3)


def test_elastica_is_inextensible_and_consistent() -> None:
    sol = elastica_tip_load(5.0)
    assert sol.s[0] == 0.0 and sol.s[-1] == 1.0
    assert sol.theta[0] == pytest.approx(0.0, abs=1e-12)
    segment = np.hypot(np.diff(sol.x), np.diff(sol.z))
    assert segment.sum() == pytest.approx(1.0, abs=1e-6)
    assert sol.tip_x == pytest.approx(sol.x[-1])
    assert sol.tip_drop == pytest.approx(-sol.z[-1])
    assert 0.0 < sol.tip_angle < math.pi / 2


def _numerical_castigliano(Ls: float, La: float, angle: float, EI: float, GJ: float) -> float:
    """Unit-load integral with the moment vector computed as r x F on each member."""
    tip = np.array([La * math.sin(angle / 2), 0.0, Ls + La * math.cos(angle / 2)])
    force = np.array([0.0, 1.0, 0.0])

    def energy_density(point: np.ndarray, axis: np.ndarray) -> float:
        moment = np.cross(tip - point, force)
        torque = moment @ axis
        bending_sq = moment @ moment - torque**2
        return bending_sq / EI + torque**2 / GJ

    arm_axis = (tip - np.array([0.0, 0.0, Ls])) / La
    stem = quad(lambda z: energy_density(np.array([0.0, 0.0, z]), np.array([0.0, 0.0, 1.0])), 0, Ls)
    arm = quad(lambda s: energy_density(np.array([0.0, 0.0, Ls]) + s * arm_axis, arm_axis), 0, La)
    return stem[0] + arm[0]


@pytest.mark.parametrize("angle_deg", [0.0, 30.0, 60.0, 120.0, 180.0])
def test_y_frame_matches_numerical_unit_load(angle_deg: float) -> None:
    Ls, La, EI, GJ = 0.7, 0.4, 2.0, 1.3
    angle = math.radians(angle_deg)
    expected = _numerical_castigliano(Ls, La, angle, EI, GJ)
    got = y_frame_out_of_plane_tip_deflection(Ls, La, angle, EI, GJ, 1.0)
    assert got == pytest.approx(expected, rel=1e-10)


def test_y_frame_zero_stem_is_arm_cantilever() -> None:
    La, EI, F = 0.4, 2.0, 3.0
    got = y_frame_out_of_plane_tip_deflection(0.0, La, math.radians(70.0), EI, 1.3, F)
    assert got == pytest.approx(F * La**3 / (3.0 * EI))


def test_y_frame_zero_angle_is_straight_cantilever() -> None:
    Ls, La, EI, F = 0.7, 0.4, 2.0, 3.0
    got = y_frame_out_of_plane_tip_deflection(Ls, La, 0.0, EI, 1.3, F)
    assert got == pytest.approx(F * (Ls + La) ** 3 / (3.0 * EI))


def test_y_frame_flat_arms_is_bent_cantilever() -> None:
    # Arms horizontal: the classic bent (L-shaped) cantilever loaded out of its plane,
    # delta = F a^3 / (3 EI) + F b^3 / (3 EI) + F a^2 b / GJ.
    Ls, La, EI, GJ, F = 0.7, 0.4, 2.0, 1.3, 3.0
    got = y_frame_out_of_plane_tip_deflection(Ls, La, math.pi, EI, GJ, F)
    expected = F * (La**3 / (3 * EI) + Ls**3 / (3 * EI) + La**2 * Ls / GJ)
    assert got == pytest.approx(expected)


@pytest.mark.parametrize("field", ["arm_length", "EI", "GJ"])
def test_y_frame_rejects_bad_input(field: str) -> None:
    kwargs = {"stem_length": 1.0, "arm_length": 1.0, "y_angle": 1.0, "EI": 1.0, "GJ": 1.0}
    kwargs[field] = 0.0
    with pytest.raises(ValueError, match=field):
        y_frame_out_of_plane_tip_deflection(force=1.0, **kwargs)
