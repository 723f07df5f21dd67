"""Ballistic flight of the bird after it leaves the catapult: no rod, just a point mass.

In vacuum the trajectory is closed form. With quadratic air drag
``m a = -m g z_hat - (1/2) rho C_d A |v| v`` it is integrated by :func:`scipy.integrate.solve_ivp`,
the landing being a terminal event on the height above the ground.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.integrate import solve_ivp

from physics.errors import SolverError
from physics.model import STANDARD_GRAVITY
from physics.validation import check_finite_array, check_nonnegative, check_positive


@dataclass(frozen=True)
class Drag:
    """Quadratic air drag on a sphere.

    Attributes:
        coefficient: drag coefficient C_d (about 0.47 for a smooth sphere at moderate Re).
        diameter: bird diameter (m).
        air_density: kg/m^3 (1.225 at sea level, 15 C).
    """

    coefficient: float = 0.47
    diameter: float = 0.05
    air_density: float = 1.225

    def __post_init__(self) -> None:
        check_nonnegative("drag coefficient", self.coefficient)
        check_positive("bird diameter", self.diameter)
        check_nonnegative("air_density", self.air_density)

    def factor(self, mass: float) -> float:
        """``k`` in ``a_drag = -k |v| v`` (1/m)."""
        area = 0.25 * np.pi * self.diameter**2
        return 0.5 * self.air_density * self.coefficient * area / mass


@dataclass(frozen=True)
class Flight:
    """A flight from release to landing.

    Attributes:
        landing_point: (x, y, z) where the bird reaches the ground (m).
        time_of_flight: s.
        landing_velocity: m/s.
        t: sample times (s); positions: (n, 3) sampled trajectory (m).
    """

    landing_point: np.ndarray
    time_of_flight: float
    landing_velocity: np.ndarray
    t: np.ndarray
    positions: np.ndarray


def fly(
    position,
    velocity,
    *,
    mass: float = 1.0,
    drag: Drag | None = None,
    ground: float = 0.0,
    gravity: float = STANDARD_GRAVITY,
    samples: int = 60,
) -> Flight:
    """Fly a point mass from ``position`` (m) with ``velocity`` (m/s) until it lands at ``ground``.

    Without ``drag`` (or with a zero drag coefficient) the vacuum closed form is used. The
    release must be at or above the ground; a bird released on the ground moving down lands at
    once.
    """
    p0 = check_finite_array("release position", position, (3,))
    v0 = check_finite_array("release velocity", velocity, (3,))
    check_positive("mass", mass)
    g = check_positive("gravity", gravity)
    h = p0[2] - ground
    if h < -1e-12:
        raise ValueError(f"release position z must be at or above the ground ({ground} m)")
    if drag is None or drag.factor(mass) == 0.0:
        return _vacuum(p0, v0, max(h, 0.0), g, samples)
    return _with_drag(p0, v0, ground, g, drag.factor(mass), samples)


def vacuum_time_of_flight(vz: float, height: float, gravity: float = STANDARD_GRAVITY) -> float:
    """Positive root of ``height + vz t - g t^2 / 2 = 0`` (s), written to avoid cancellation."""
    disc = np.sqrt(vz * vz + 2.0 * gravity * height)
    if vz >= 0.0:
        return (vz + disc) / gravity
    return 2.0 * height / (disc - vz) if height > 0.0 else 0.0


def drag_flight_time_bound(velocity, height: float, gravity: float, k: float) -> float:
    """An upper bound (s) on the flight time under quadratic drag ``a = -g z - k |v| v`` from
    ``height`` (m) above the ground with ``velocity`` (m/s).

    Drag only slows the rise, so it lasts at most ``w / g`` (``w`` the upward speed) and ends
    at most ``H = height + w^2 / (2 g)`` high. The speed never exceeds ``S = max(|v0|, v_t)``
    with ``v_t = sqrt(g / k)`` the terminal velocity (``d|v|/dt <= g - k |v|^2``), so the
    falling speed ``u`` obeys ``du/dt >= g - k S u``: it grows at least as fast as in a
    vertical fall with the constant drag rate ``k S``, which falls ``H`` within
    ``H k S / g + 1 / (k S)``. For a light bird that is about ``H / v_t``, far longer than the
    vacuum flight."""
    v = np.asarray(velocity, float)
    rise = max(float(v[2]), 0.0)
    apex = height + rise * rise / (2.0 * gravity)
    top_speed = max(float(np.linalg.norm(v)), math.sqrt(gravity / k))
    rate = k * top_speed
    return rise / gravity + apex * rate / gravity + 1.0 / rate


def _vacuum(p0, v0, height, g, samples) -> Flight:
    tf = vacuum_time_of_flight(v0[2], height, g)
    t = np.linspace(0.0, tf, samples)
    pos = p0 + np.outer(t, v0)
    pos[:, 2] -= 0.5 * g * t**2
    landing = p0 + tf * v0
    landing[2] = p0[2] - height
    vel = v0 - np.array([0.0, 0.0, g * tf])
    pos[-1] = landing
    return Flight(landing, tf, vel, t, pos)


def _with_drag(p0, v0, ground, g, k, samples) -> Flight:
    def rhs(_t, y):
        v = y[3:]
        a = -k * np.linalg.norm(v) * v
        a[2] -= g
        return np.concatenate([v, a])

    def hit_ground(_t, y):
        return y[2] - ground

    hit_ground.terminal = True
    hit_ground.direction = -1
    t_max = 1.5 * drag_flight_time_bound(v0, p0[2] - ground, g, k)  # a margin over the bound
    sol = solve_ivp(
        rhs,
        (0.0, t_max),
        np.concatenate([p0, v0]),
        events=hit_ground,
        rtol=1e-10,
        atol=1e-12,
        dense_output=True,
    )
    if sol.status != 1 or not len(sol.t_events[0]):
        raise SolverError(f"drag flight did not reach the ground: {sol.message}")
    tf = float(sol.t_events[0][0])
    end = sol.y_events[0][0]
    t = np.linspace(0.0, tf, samples)
    pos = sol.sol(t)[:3].T
    pos[-1] = end[:3]
    return Flight(end[:3].copy(), tf, end[3:].copy(), t, pos)
