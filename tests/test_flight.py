"""Ballistic flight of the bird (physics.flight) against closed forms and an independent solver.

References: the vacuum parabola from a height (range, time of flight, landing speed from energy
conservation, optimum angle atan(v / sqrt(v^2 + 2 g h))); the closed-form vertical motion under
quadratic drag (tanh / ln cosh); and the same quadratic-drag ODE integrated here with scipy's
DOP853 (a different Runge-Kutta pair from the one :func:`fly` uses) at tighter tolerances.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.optimize import minimize_scalar

from physics.flight import Drag, fly, vacuum_time_of_flight

G = 9.80665  # m/s^2, standard gravity (fly's default)
MASS = 0.01  # kg, the scene's default bird
DIAMETER = 0.04  # m
# A strong drag: k v^2 / g is about 1.5 at 20 m/s, so drag changes the flight a lot.
DRAG = Drag(coefficient=0.47, diameter=DIAMETER, air_density=1.225)
K = 0.5 * 1.225 * 0.47 * (0.25 * math.pi * DIAMETER**2) / MASS  # 1/m, a_drag = -K |v| v


def vacuum_range(v: float, angle: float, h: float, g: float = G) -> float:
    """Horizontal distance of the vacuum parabola launched at ``angle`` from height ``h``."""
    s, c = math.sin(angle), math.cos(angle)
    return v * c / g * (v * s + math.sqrt(v * v * s * s + 2.0 * g * h))


def velocity(v: float, angle: float, heading: float = 0.0) -> np.ndarray:
    """Velocity of speed ``v`` at elevation ``angle`` and horizontal ``heading`` from +x."""
    c = math.cos(angle)
    return np.array([v * c * math.cos(heading), v * c * math.sin(heading), v * math.sin(angle)])


def reference_drag_flight(p0, v0, k: float, ground: float = 0.0, g: float = G):
    """Landing point, time and velocity of m a = -m g z - m k |v| v, integrated independently."""

    def rhs(_t, y):
        v = y[3:]
        speed = math.sqrt(v[0] ** 2 + v[1] ** 2 + v[2] ** 2)
        return [v[0], v[1], v[2], -k * speed * v[0], -k * speed * v[1], -g - k * speed * v[2]]

    def ground_hit(_t, y):
        return y[2] - ground

    ground_hit.terminal = True
    ground_hit.direction = -1
    sol = solve_ivp(
        rhs,
        (0.0, 100.0),
        np.concatenate([p0, v0]),
        method="DOP853",
        events=ground_hit,
        rtol=1e-13,
        atol=1e-13,
    )
    assert sol.status == 1
    end = sol.y_events[0][0]
    return end[:3], float(sol.t_events[0][0]), end[3:]


# ---------------------------------------------------------------------------------- vacuum
@pytest.mark.parametrize(
    ("speed", "angle_deg", "height"),
    [(10.0, 45.0, 0.0), (7.0, 30.0, 1.5), (3.0, 70.0, 0.8), (12.0, 5.0, 2.0), (5.0, 0.0, 1.0)],
)
def test_vacuum_range_matches_closed_form(speed, angle_deg, height):
    a = math.radians(angle_deg)
    p0 = np.array([0.3, -0.2, height])
    flight = fly(p0, velocity(speed, a), mass=MASS)
    expected = vacuum_range(speed, a, height)
    assert flight.landing_point[0] - p0[0] == pytest.approx(expected, rel=1e-12, abs=1e-12)
    assert flight.landing_point[1] == pytest.approx(p0[1], abs=1e-15)
    assert flight.landing_point[2] == pytest.approx(0.0, abs=1e-12)


def test_vacuum_landing_height_time_and_speed_consistent():
    """Above a raised ground: lands at the ground's height; x = x0 + vx t; z(t) = ground;
    the landing speed follows from energy conservation: v^2 = v0^2 + 2 g h."""
    ground, z0 = 0.7, 2.2
    v0 = velocity(6.0, math.radians(40.0), heading=math.radians(20.0))
    p0 = np.array([1.0, 0.5, z0])
    flight = fly(p0, v0, mass=MASS, ground=ground)
    h = z0 - ground
    tf = flight.time_of_flight
    assert flight.landing_point[2] == pytest.approx(ground, abs=1e-14)
    assert h + v0[2] * tf - 0.5 * G * tf**2 == pytest.approx(0.0, abs=1e-12)
    assert tf == pytest.approx(vacuum_time_of_flight(v0[2], h, G), rel=1e-14)
    np.testing.assert_allclose(flight.landing_point[:2], p0[:2] + v0[:2] * tf, rtol=1e-13)
    assert flight.landing_velocity @ flight.landing_velocity == pytest.approx(
        v0 @ v0 + 2.0 * G * h, rel=1e-12
    )
    np.testing.assert_allclose(flight.landing_velocity[:2], v0[:2], rtol=1e-15)
    # the sampled trajectory lies on the parabola and ends at the landing point
    t = flight.t
    parabola = p0 + np.outer(t, v0)
    parabola[:, 2] -= 0.5 * G * t**2
    np.testing.assert_allclose(flight.positions, parabola, atol=1e-12)
    np.testing.assert_array_equal(flight.positions[-1], flight.landing_point)


def test_vacuum_time_of_flight_roots():
    """Positive root of h + vz t - g t^2 / 2, including downward launches and h = 0."""
    for vz, h in [(3.0, 0.0), (3.0, 2.0), (-3.0, 2.0), (0.0, 5.0), (-1e-3, 1e-4), (40.0, 1e-9)]:
        t = vacuum_time_of_flight(vz, h, G)
        assert t >= 0.0
        assert h + vz * t - 0.5 * G * t * t == pytest.approx(0.0, abs=1e-12 * max(1.0, vz * t))
    assert vacuum_time_of_flight(-2.0, 0.0, G) == 0.0
    assert vacuum_time_of_flight(0.0, 5.0, G) == pytest.approx(math.sqrt(2.0 * 5.0 / G), 1e-15)


@pytest.mark.parametrize("angle_deg", [-10.0, -45.0, -80.0])
def test_vacuum_downward_launch_from_height(angle_deg):
    a, h, v = math.radians(angle_deg), 3.0, 4.0
    flight = fly([0.0, 0.0, h], velocity(v, a), mass=MASS)
    assert flight.landing_point[0] == pytest.approx(vacuum_range(v, a, h), rel=1e-12, abs=1e-12)
    assert flight.landing_point[2] == pytest.approx(0.0, abs=1e-12)
    assert 0.0 < flight.time_of_flight < math.sqrt(2.0 * h / G)  # sooner than a drop from rest


def test_on_the_ground_moving_down_lands_at_once():
    flight = fly([2.0, 0.0, 0.0], [1.0, 0.0, -1.0], mass=MASS)
    assert flight.time_of_flight == 0.0
    np.testing.assert_array_equal(flight.landing_point, [2.0, 0.0, 0.0])


def test_vacuum_optimum_angle_from_height_is_closed_form():
    """From h > 0 the best angle is atan(v / sqrt(v^2 + 2 g h)) < 45 degrees."""
    v, h = 5.0, 2.0

    def neg_range(a):
        return -fly([0.0, 0.0, h], velocity(v, a), mass=MASS).landing_point[0]

    best = minimize_scalar(
        neg_range, bounds=(0.0, math.pi / 2), method="bounded", options={"xatol": 1e-10}
    )
    expected = math.atan(v / math.sqrt(v * v + 2.0 * G * h))
    assert best.x == pytest.approx(expected, abs=1e-4)
    assert best.x < math.radians(45.0) - 0.05
    # and from the ground it is 45 degrees, range v^2 / g
    ground = minimize_scalar(
        lambda a: -fly([0.0, 0.0, 0.0], velocity(v, a), mass=MASS).landing_point[0],
        bounds=(0.0, math.pi / 2),
        method="bounded",
        options={"xatol": 1e-10},
    )
    assert ground.x == pytest.approx(math.pi / 4, abs=1e-4)
    assert -ground.fun == pytest.approx(v * v / G, rel=1e-12)


# ---------------------------------------------------------------------------------- drag
def test_drag_factor_is_half_rho_cd_area_over_mass():
    assert DRAG.factor(MASS) == pytest.approx(K, rel=1e-15)


def test_zero_drag_coefficient_is_vacuum():
    p0, v0 = np.array([0.0, 0.0, 1.2]), velocity(8.0, math.radians(35.0))
    vac = fly(p0, v0, mass=MASS)
    for drag in (Drag(coefficient=0.0), Drag(air_density=0.0)):
        flight = fly(p0, v0, mass=MASS, drag=drag)
        np.testing.assert_allclose(flight.landing_point, vac.landing_point, atol=1e-6)
        assert flight.landing_point[0] == pytest.approx(
            vacuum_range(8.0, math.radians(35), 1.2), abs=1e-6
        )


def test_tiny_drag_tends_to_vacuum_linearly():
    """The range deficit is first order in the drag factor: deficit / k tends to a constant."""
    p0, v0 = np.array([0.0, 0.0, 1.0]), velocity(10.0, math.radians(40.0))
    vac = vacuum_range(10.0, math.radians(40.0), 1.0)
    deficits = []
    for cd in (1e-3, 1e-4, 1e-5):
        x = fly(p0, v0, mass=MASS, drag=Drag(cd, DIAMETER)).landing_point[0]
        assert 0.0 < vac - x < 2e-3 * vac * cd / 1e-3
        deficits.append((vac - x) / cd)
    assert deficits[1] == pytest.approx(deficits[0], rel=2e-2)
    assert deficits[2] == pytest.approx(deficits[1], rel=2e-3)


@pytest.mark.parametrize(("speed", "angle_deg", "height"), [(20.0, 45.0, 0.0), (3.0, 30.0, 1.0)])
def test_drag_shortens_range_and_flight(speed, angle_deg, height):
    a = math.radians(angle_deg)
    p0, v0 = np.array([0.0, 0.0, height]), velocity(speed, a)
    vac = fly(p0, v0, mass=MASS)
    drag = fly(p0, v0, mass=MASS, drag=DRAG)
    assert drag.landing_point[0] < vac.landing_point[0]
    # drag dissipates energy, so the bird lands slower (its flight may last longer: it falls
    # more slowly too)
    assert np.linalg.norm(drag.landing_velocity) < np.linalg.norm(vac.landing_velocity)
    assert drag.landing_point[2] == pytest.approx(0.0, abs=1e-9)


def test_drag_optimum_angle_from_the_ground_is_below_45_degrees():
    v = 20.0

    def neg_range(a):
        return -fly([0.0, 0.0, 0.0], velocity(v, a), mass=MASS, drag=DRAG).landing_point[0]

    best = minimize_scalar(
        neg_range, bounds=(0.0, math.pi / 2), method="bounded", options={"xatol": 1e-6}
    )
    assert 0.0 < best.x < math.radians(45.0) - 0.02
    assert -best.fun > -neg_range(math.pi / 4)


@pytest.mark.parametrize(
    ("p0", "v0", "ground"),
    [
        ([0.0, 0.0, 0.0], velocity(20.0, math.radians(40.0)), 0.0),
        ([0.2, 0.1, 1.5], velocity(6.0, math.radians(25.0), heading=0.6), 0.0),
        ([0.0, 0.0, 3.0], velocity(5.0, math.radians(-30.0)), 0.5),
    ],
)
def test_drag_matches_independent_integration(p0, v0, ground):
    flight = fly(p0, v0, mass=MASS, drag=DRAG, ground=ground)
    x_ref, t_ref, v_ref = reference_drag_flight(np.array(p0), np.array(v0), K, ground)
    np.testing.assert_allclose(flight.landing_point, x_ref, atol=1e-6)
    assert flight.time_of_flight == pytest.approx(t_ref, abs=1e-7)
    np.testing.assert_allclose(flight.landing_velocity, v_ref, atol=1e-6)


def test_drag_vertical_motion_matches_closed_form():
    """Vertical quadratic drag has closed forms (u = sqrt(g k) t, v_term = sqrt(g / k)):
    a drop from height H lasts acosh(exp(k H)) / sqrt(g k) and ends at v_term tanh(u); a throw
    up at w rises ln(1 + k w^2 / g) / (2 k) in atan(w / v_term) / sqrt(g k)."""
    gk, v_term = math.sqrt(G * K), math.sqrt(G / K)
    h = 4.0
    drop = fly([0.0, 0.0, h], [0.0, 0.0, 0.0], mass=MASS, drag=DRAG)
    t_drop = math.acosh(math.exp(K * h)) / gk
    assert drop.time_of_flight == pytest.approx(t_drop, rel=1e-8)
    assert drop.landing_velocity[2] == pytest.approx(-v_term * math.tanh(gk * t_drop), rel=1e-8)
    np.testing.assert_array_equal(drop.landing_point[:2], [0.0, 0.0])

    w, h0 = 15.0, 1.0
    throw = fly([0.0, 0.0, h0], [0.0, 0.0, w], mass=MASS, drag=DRAG)
    rise = math.log1p(K * w * w / G) / (2.0 * K)
    t_up = math.atan(w / v_term) / gk
    t_down = math.acosh(math.exp(K * (h0 + rise))) / gk
    assert throw.time_of_flight == pytest.approx(t_up + t_down, rel=1e-8)
    assert throw.positions[:, 2].max() <= h0 + rise + 1e-9


@pytest.mark.parametrize(
    ("mass", "height", "speed"), [(1e-6, 0.6, 5.0), (1e-6, 3.0, 30.0), (1e-4, 0.0, 1.0)]
)
def test_drag_limited_descents_reach_the_ground(mass, height, speed):
    """A light bird is slowed to its terminal velocity within centimetres and then falls far
    longer than any vacuum flight of its launch would take."""
    drag = Drag(coefficient=0.47, diameter=0.025)
    k = drag.factor(mass)
    v0 = velocity(speed, math.radians(40.0))
    flight = fly([0.0, 0.0, height], v0, mass=mass, drag=drag)
    x_ref, t_ref, v_ref = reference_drag_flight(np.array([0.0, 0.0, height]), v0, k)
    np.testing.assert_allclose(flight.landing_point, x_ref, atol=1e-6)
    assert flight.time_of_flight == pytest.approx(t_ref, rel=1e-7)
    np.testing.assert_allclose(flight.landing_velocity, v_ref, atol=1e-6)


def test_heavy_drag_drop_lasts_its_closed_form():
    drag = Drag(coefficient=0.47, diameter=0.025)
    k = drag.factor(1e-6)
    gk, h = math.sqrt(G * k), 0.6
    drop = fly([0.0, 0.0, h], [0.0, 0.0, 0.0], mass=1e-6, drag=drag)
    # acosh(exp(k h)) = k h + ln(1 + sqrt(1 - exp(-2 k h))) for large k h, without overflow
    t_drop = (k * h + math.log1p(math.sqrt(-math.expm1(-2.0 * k * h)))) / gk
    assert drop.time_of_flight > 2.0 * vacuum_time_of_flight(0.0, h, G) + 1.0
    assert drop.time_of_flight == pytest.approx(t_drop, rel=1e-8)


# ---------------------------------------------------------------------------------- input
def test_release_below_ground_raises_naming_the_field():
    with pytest.raises(ValueError, match="release position"):
        fly([0.0, 0.0, -0.01], [1.0, 0.0, 1.0], mass=MASS)
    with pytest.raises(ValueError, match="release position"):
        fly([0.0, 0.0, 0.5], [1.0, 0.0, 1.0], mass=MASS, ground=1.0)


@pytest.mark.parametrize("bad", [math.nan, math.inf])
def test_non_finite_velocity_or_position_raises(bad):
    with pytest.raises(ValueError, match="release velocity"):
        fly([0.0, 0.0, 1.0], [1.0, bad, 1.0], mass=MASS)
    with pytest.raises(ValueError, match="release position"):
        fly([bad, 0.0, 1.0], [1.0, 0.0, 1.0], mass=MASS)
    with pytest.raises(ValueError, match="release velocity"):
        fly([0.0, 0.0, 1.0], [1.0, 1.0], mass=MASS)


def test_bad_mass_gravity_and_drag_raise():
    with pytest.raises(ValueError, match="mass"):
        fly([0.0, 0.0, 1.0], [1.0, 0.0, 1.0], mass=0.0)
    with pytest.raises(ValueError, match="gravity"):
        fly([0.0, 0.0, 1.0], [1.0, 0.0, 1.0], gravity=-1.0)
    with pytest.raises(ValueError, match="drag coefficient"):
        Drag(coefficient=-0.1)
    with pytest.raises(ValueError, match="diameter"):
        Drag(diameter=0.0)
