"""Ballistic flight of the bird after it leaves the catapult: no rod, just a point mass.

In vacuum the trajectory is closed form. With quadratic air drag in a steady wind ``w``,
``m a = -m g z_hat - (1/2) rho C_d A |v - w| (v - w)`` (drag acts on the velocity relative to
the air), it is integrated by a compiled Dormand-Prince 5(4) pair (the tableau, step-size
control and dense output of :class:`scipy.integrate.RK45`), the landing located on the step's
dense output. :func:`integrate_drag_flight` also carries variational equations of the flow
beside it, with respect to the initial state, the wind and the drag factor
(:mod:`physics.scenes.sensitivity`). Without drag the wind has no effect.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
from numba import njit
from scipy.integrate import RK45

from physics.errors import SolverError
from physics.jit import compiled_only
from physics.model import STANDARD_GRAVITY
from physics.validation import (
    check_finite,
    check_finite_array,
    check_int_at_least,
    check_nonnegative,
    check_positive,
)


@dataclass(frozen=True)
class Drag:
    """Quadratic air drag on a sphere in a steady wind.

    Attributes:
        coefficient: drag coefficient C_d (about 0.47 for a smooth sphere at moderate Re).
        diameter: bird diameter (m).
        air_density: kg/m^3 (1.225 at sea level, 15 C).
        wind: the air's velocity (m/s, world x, y, z), horizontal (z = 0); drag acts on the
            bird's velocity relative to it.
    """

    coefficient: float = 0.47
    diameter: float = 0.05
    air_density: float = 1.225
    wind: tuple[float, float, float] = (0.0, 0.0, 0.0)

    def __post_init__(self) -> None:
        check_nonnegative("drag coefficient", self.coefficient)
        check_positive("bird diameter", self.diameter)
        check_nonnegative("air_density", self.air_density)
        object.__setattr__(self, "wind", tuple(float(c) for c in check_wind("wind", self.wind)))

    def factor(self, mass: float) -> float:
        """``k`` in ``a_drag = -k |v - w| (v - w)`` (1/m)."""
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
    """Fly a point mass from ``position`` (m) with ``velocity`` (m/s) until it lands at ``ground``
    (m), sampling its trajectory at ``samples`` evenly spaced times.

    Without ``drag`` (or with a zero drag coefficient) the vacuum closed form is used (a wind
    then has no effect), else :func:`integrate_drag_flight` in ``drag.wind``. The release
    must be at or above the ground; a bird released on the ground moving down lands at once.
    A drag flight that fails raises :class:`~physics.errors.SolverError`.
    """
    p0 = check_finite_array("release position", position, (3,))
    v0 = check_finite_array("release velocity", velocity, (3,))
    check_positive("mass", mass)
    g = check_positive("gravity", gravity)
    ground = check_finite("ground", ground)
    samples = check_int_at_least("samples", samples, 2)
    h = p0[2] - ground
    if h < -1e-12:
        raise ValueError(f"release position z must be at or above the ground ({ground} m)")
    if drag is None or drag.factor(mass) == 0.0:
        return _vacuum(p0, v0, max(h, 0.0), g, samples)
    return _with_drag(p0, v0, ground, g, drag.factor(mass), np.array(drag.wind), samples)


def check_wind(field: str, wind) -> np.ndarray:
    """``wind`` (m/s) as a finite horizontal 3-vector: an updraft could hold the bird up for
    ever (and :func:`drag_flight_time_bound` assumes none)."""
    w = check_finite_array(field, wind, (3,))
    if w[2] != 0.0:
        raise ValueError(f"{field} must be horizontal (its z component 0), got {w.tolist()}")
    return w


def vacuum_time_of_flight(vz: float, height: float, gravity: float = STANDARD_GRAVITY) -> float:
    """Positive root of ``height + vz t - g t^2 / 2 = 0`` (s), written to avoid cancellation."""
    disc = np.sqrt(vz * vz + 2.0 * gravity * height)
    if vz >= 0.0:
        return (vz + disc) / gravity
    return 2.0 * height / (disc - vz) if height > 0.0 else 0.0


def drag_flight_time_bound(
    velocity, height: float, gravity: float, k: float, wind=(0.0, 0.0, 0.0)
) -> float:
    """An upper bound (s) on the flight time under quadratic drag ``a = -g z - k |u| u``, ``u =
    v - w`` the velocity relative to a horizontal ``wind`` ``w`` (m/s), from ``height`` (m)
    above the ground with ``velocity`` (m/s).

    Drag only slows the rise, so it lasts at most ``c / g`` (``c`` the upward speed) and ends
    at most ``H = height + c^2 / (2 g)`` high. The relative speed never exceeds ``S = max(|u0|,
    v_t)`` with ``v_t = sqrt(g / k)`` the terminal velocity (``d|u|/dt <= g - k |u|^2``, the
    wind being steady), so the falling speed ``f`` obeys ``df/dt >= g - k S f``: it grows at
    least as fast as in a vertical fall with the constant drag rate ``k S``, which falls ``H``
    within ``H k S / g + 1 / (k S)``. For a light bird that is about ``H / v_t``, far longer
    than the vacuum flight."""
    v = np.asarray(velocity, float)
    rise = max(float(v[2]), 0.0)
    apex = height + rise * rise / (2.0 * gravity)
    top_speed = max(math.hypot(*(v - np.asarray(wind, float))), math.sqrt(gravity / k))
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


# ------------------------------------------------------------------------------- drag flight
FLIGHT_RTOL = 1e-10  # relative tolerance of the drag flight's steps
FLIGHT_ATOL = 1e-12  # absolute tolerance (m, m/s)
ROOT_TOLERANCE = 1e-13  # s: the landing time located on the dense output
TIME_BOUND_MARGIN = 1.5  # the flight may last this many times drag_flight_time_bound

# Dormand-Prince 5(4), as scipy.integrate.RK45: stage weights A, solution weights B, error
# weights E (over the six stages and the first-same-as-last seventh) and the weights P of the
# quartic dense output. The flow is autonomous, so the stages' times are not needed.
_A = np.ascontiguousarray(RK45.A, dtype=np.float64)
_B = np.ascontiguousarray(RK45.B, dtype=np.float64)
_E = np.ascontiguousarray(RK45.E, dtype=np.float64)
_P = np.ascontiguousarray(RK45.P, dtype=np.float64)
_ERROR_EXPONENT = -1.0 / (RK45.error_estimator_order + 1)
_SAFETY, _MIN_FACTOR, _MAX_FACTOR = 0.9, 0.2, 10.0  # step-size control, as scipy's
_LANDED, _OUT_OF_TIME, _STEP_TOO_SMALL = 0, 1, 2


class DragFlight(NamedTuple):
    """A flight integrated by :func:`integrate_drag_flight`.

    Attributes:
        time: the landing time (s).
        state: the state at the landing (as the initial state: flight, then variational
            columns), its height exactly the ground's.
        t: ``samples`` sample times (s), evenly spaced from 0 to ``time``.
        states: (samples, n) the states at ``t``, on the steps' dense output; the last is
            ``state``.
        steps: the number of accepted steps.
    """

    time: float
    state: np.ndarray
    t: np.ndarray
    states: np.ndarray
    steps: int


def integrate_drag_flight(
    state,
    k: float,
    *,
    wind=(0.0, 0.0, 0.0),
    d_parameters=None,
    ground: float = 0.0,
    gravity: float = STANDARD_GRAVITY,
    samples: int = 0,
    rtol: float = FLIGHT_RTOL,
    atol: float = FLIGHT_ATOL,
) -> DragFlight:
    """Integrate ``x'' = -g z_hat - k |u| u``, ``u = v - w`` the velocity relative to the
    horizontal ``wind`` ``w`` (m/s), from ``state = [x, v]`` (m, m/s) until the height ``x_z``
    falls to ``ground`` (m); ``k`` (1/m) is :meth:`Drag.factor`.

    ``state`` may carry ``m`` variational columns after its six entries, ``[dx; dv]`` (6 x m,
    row-major): the first-order change of the flight under a change of its initial state by
    ``[dx; dv]`` and of its parameters by ``d_parameters`` (4 x m, zero if None: rows 0-2 the
    change of the wind, m/s, row 3 that of ``k``, 1/m). They are integrated beside the flight
    by ``d/dt (dx, dv) = (dv, A (dv - dw) - |u| u dk)`` with ``A = -k (|u| I + u u^T / |u|)``
    the drag's velocity Jacobian, and error-controlled like the flight. Steps are
    Dormand-Prince 5(4) with scipy's step-size control at ``rtol`` and ``atol``; the landing
    is the first downward crossing of the ground, located on the crossing step's quartic dense
    output to :data:`ROOT_TOLERANCE`. A release on the ground that is not rising lands at once.

    Raises:
        ValueError: a non-finite or misshapen state or ``d_parameters``, a release below the
            ground, a wind that is not horizontal, a non-positive ``k``, ``gravity``, ``rtol``
            or ``atol``, or negative ``samples``.
        SolverError: the flight did not reach the ground within :data:`TIME_BOUND_MARGIN`
            times :func:`drag_flight_time_bound`, or a step fell to round-off.
    """
    y0 = check_finite_array("flight state", state, (None,))
    if y0.size < 6 or (y0.size - 6) % 6:
        raise ValueError(f"flight state must hold 6 + 6 m entries, got {y0.size}")
    ground = check_finite("ground", ground)
    if y0[2] < ground:
        raise ValueError(f"flight state: release z must be at or above the ground ({ground} m)")
    n_cols = (y0.size - 6) // 6
    if d_parameters is None:
        d_par = np.zeros((4, n_cols))
    else:
        d_par = check_finite_array("d_parameters", d_parameters, (4, n_cols))
    return _drag_flight(
        y0,
        check_positive("drag factor k", k),
        check_wind("wind", wind),
        np.ascontiguousarray(d_par),
        ground,
        check_positive("gravity", gravity),
        check_int_at_least("samples", samples, 0),
        check_positive("rtol", rtol),
        check_positive("atol", atol),
    )


def _with_drag(p0, v0, ground, g, k, wind, samples) -> Flight:
    # a release up to fly's round-off allowance below the ground starts on it
    y0 = np.concatenate([p0, v0])
    no_columns = np.zeros((4, 0))
    flight = _drag_flight(
        y0, k, wind, no_columns, min(ground, p0[2]), g, samples, FLIGHT_RTOL, FLIGHT_ATOL
    )
    end, positions = flight.state, flight.states[:, :3].copy()
    return Flight(end[:3].copy(), flight.time, end[3:6].copy(), flight.t, positions)


def _drag_flight(y0, k, wind, d_par, ground, g, samples, rtol, atol) -> DragFlight:
    """:func:`integrate_drag_flight` on checked arguments."""
    height = y0[2] - ground
    if height <= 0.0 and y0[5] <= 0.0:  # on the ground and not rising: lands at once
        return DragFlight(0.0, y0.copy(), np.zeros(samples), np.tile(y0, (samples, 1)), 0)
    t_max = TIME_BOUND_MARGIN * drag_flight_time_bound(y0[3:6], height, g, k, wind)
    status, t_end, end, t, states, steps = _integrate(
        y0, float(k), float(g), wind, d_par, float(ground), float(t_max), rtol, atol, samples
    )
    if status == _OUT_OF_TIME:
        raise SolverError(
            f"drag flight did not reach the ground within {t_max:.6g} s "
            f"({TIME_BOUND_MARGIN} times its time bound); it was {end[2] - ground:.6g} m up"
        )
    if status == _STEP_TOO_SMALL:
        raise SolverError(
            f"drag flight: the step size fell to round-off at t = {t_end:.6g} s "
            f"(rtol {rtol:g}, atol {atol:g})"
        )
    return DragFlight(t_end, end, t, states, steps)


@njit(cache=True)
def _flow(y, k, g, wind, d_par, out):
    """``out = dy/dt`` of the flight ``y = [x, v]`` in ``wind`` and of its variational columns,
    whose parameter changes are ``d_par`` (4, m: wind, k)."""
    out[0], out[1], out[2] = y[3], y[4], y[5]
    ux, uy, uz = y[3] - wind[0], y[4] - wind[1], y[5] - wind[2]
    speed = math.sqrt(ux * ux + uy * uy + uz * uz)
    out[3] = -k * speed * ux
    out[4] = -k * speed * uy
    out[5] = -g - k * speed * uz
    m = (y.size - 6) // 6
    for j in range(m):
        dvx, dvy, dvz = y[6 + 3 * m + j], y[6 + 4 * m + j], y[6 + 5 * m + j]
        out[6 + j], out[6 + m + j], out[6 + 2 * m + j] = dvx, dvy, dvz
        dux, duy, duz = dvx - d_par[0, j], dvy - d_par[1, j], dvz - d_par[2, j]
        dk = d_par[3, j]
        # A du = -k (|u| du + u (u . du) / |u|): both terms vanish with u
        along = (ux * dux + uy * duy + uz * duz) / speed if speed > 0.0 else 0.0
        out[6 + 3 * m + j] = -k * (speed * dux + ux * along) - dk * speed * ux
        out[6 + 4 * m + j] = -k * (speed * duy + uy * along) - dk * speed * uy
        out[6 + 5 * m + j] = -k * (speed * duz + uz * along) - dk * speed * uz


@compiled_only
def _initial_step(y0, f0, k, g, wind, d_par, t_bound, rtol, atol, work):
    """scipy's ``select_initial_step`` (Hairer, Norsett and Wanner, II.4) for an order-4
    error estimate; ``work`` is scratch."""
    n = y0.size
    d0 = d1 = 0.0
    for i in range(n):
        scale = atol + abs(y0[i]) * rtol
        d0 += (y0[i] / scale) ** 2
        d1 += (f0[i] / scale) ** 2
    d0, d1 = math.sqrt(d0 / n), math.sqrt(d1 / n)
    h0 = 1e-6 if d0 < 1e-5 or d1 < 1e-5 else 0.01 * d0 / d1
    h0 = min(h0, t_bound)
    for i in range(n):
        work[i] = y0[i] + h0 * f0[i]
    f1 = np.empty(n)
    _flow(work, k, g, wind, d_par, f1)
    d2 = 0.0
    for i in range(n):
        d2 += ((f1[i] - f0[i]) / (atol + abs(y0[i]) * rtol)) ** 2
    d2 = math.sqrt(d2 / n) / h0
    if d1 <= 1e-15 and d2 <= 1e-15:
        h1 = max(1e-6, h0 * 1e-3)
    else:
        h1 = (0.01 / max(d1, d2)) ** (-_ERROR_EXPONENT)
    return min(100.0 * h0, h1, t_bound)


@njit(cache=True)
def _rk_step(y, h, k, g, wind, d_par, stages, y_new, work):
    """One Dormand-Prince step of length ``h`` from ``y``, whose slope is ``stages[0]``; fills
    ``stages[1:]`` (the last is the slope at ``y_new``) and ``y_new``."""
    n_stages = stages.shape[0] - 1
    for s in range(1, n_stages):
        for i in range(y.size):
            total = 0.0
            for j in range(s):
                total += _A[s, j] * stages[j, i]
            work[i] = y[i] + h * total
        _flow(work, k, g, wind, d_par, stages[s])
    for i in range(y.size):
        total = 0.0
        for j in range(n_stages):
            total += _B[j] * stages[j, i]
        y_new[i] = y[i] + h * total
    _flow(y_new, k, g, wind, d_par, stages[n_stages])


@compiled_only
def _error_norm(y, y_new, h, stages, rtol, atol):
    """RMS norm of the step's error estimate ``h sum_j E_j k_j`` over the scale ``atol + rtol
    max(|y|, |y_new|)``."""
    total = 0.0
    for i in range(y.size):
        error = 0.0
        for j in range(_E.size):
            error += _E[j] * stages[j, i]
        scale = atol + rtol * max(abs(y[i]), abs(y_new[i]))
        total += (h * error / scale) ** 2
    return math.sqrt(total / y.size)


@compiled_only
def _dense_block(y, stages, block):
    """The step's dense output from ``y``: ``block = [y, q_0, q_1, q_2, q_3]`` (5 n) with
    ``q_c = stages^T P[:, c]``."""
    n = y.size
    for i in range(n):
        block[i] = y[i]
        for c in range(4):
            total = 0.0
            for j in range(stages.shape[0]):
                total += stages[j, i] * _P[j, c]
            block[(c + 1) * n + i] = total


@compiled_only
def _dense(block, h, x, out):
    """The quartic dense output ``y + h sum_c q_c x^(c+1)`` of ``block`` at ``x`` in [0, 1]
    (the step's start to its end)."""
    n = out.size
    for i in range(n):
        q0, q1, q2, q3 = block[n + i], block[2 * n + i], block[3 * n + i], block[4 * n + i]
        out[i] = block[i] + h * x * (q0 + x * (q1 + x * (q2 + x * q3)))


@compiled_only
def _dense_root(block, h, i, offset, lo, hi):
    """``x`` in [lo, hi] where component ``i`` of the dense output equals ``offset``, given
    that it is above at ``lo`` and not above at ``hi``: Newton's method on the polynomial,
    falling back on bisection whenever a step would leave the bracket."""
    n = block.size // 5
    y, c0, c1 = block[i] - offset, block[n + i], block[2 * n + i]
    c2, c3 = block[3 * n + i], block[4 * n + i]
    f_lo = y + h * lo * (c0 + lo * (c1 + lo * (c2 + lo * c3)))
    f_hi = y + h * hi * (c0 + hi * (c1 + hi * (c2 + hi * c3)))
    x = lo + (hi - lo) * f_lo / (f_lo - f_hi) if f_lo > f_hi else 0.5 * (lo + hi)
    for _ in range(100):
        f = y + h * x * (c0 + x * (c1 + x * (c2 + x * c3)))
        if f == 0.0:
            return x
        if f > 0.0:
            lo = x
        else:
            hi = x
        slope = h * (c0 + x * (2.0 * c1 + x * (3.0 * c2 + x * 4.0 * c3)))
        x_next = x - f / slope if slope != 0.0 else lo
        if not lo < x_next < hi:
            x_next = 0.5 * (lo + hi)
        if abs(x_next - x) * abs(h) <= ROOT_TOLERANCE or hi - lo <= 4e-16:
            return x_next
        x = x_next
    return x


@compiled_only
def _landing(block, h, ground):
    """``x`` in (0, 1] of the step's downward crossing of the ground. A step from the ground
    (only the first, of a rising release) crosses it after its apex: the search starts there."""
    # the components (z 2, v_z 5) as run-time integers: literals would compile _dense_root
    # once for each
    lo = 0.0
    if block[2] <= ground:
        lo = _dense_root(block, h, np.int64(5), 0.0, 0.0, 1.0)  # the apex: v_z falls through 0
    return _dense_root(block, h, np.int64(2), ground, lo, 1.0)


@njit(cache=True)
def _integrate(y0, k, g, wind, d_par, ground, t_max, rtol, atol, samples):
    """Dormand-Prince steps from ``y0`` at t = 0 (in ``wind``, the columns' parameter changes
    ``d_par``) until the height falls through ``ground`` or
    ``t_max`` (s) passes. Returns the status, the time and state at the end, ``samples`` times
    evenly from 0 to the landing with their states on the dense output, and the step count."""
    n = y0.size
    n_stages = _B.size
    stages = np.empty((n_stages + 1, n))
    work, y, y_new = np.empty(n), y0.copy(), np.empty(n)
    _flow(y, k, g, wind, d_par, stages[0])
    h_abs = _initial_step(y, stages[0], k, g, wind, d_par, t_max, rtol, atol, work)
    # every accepted step's start and length, and its dense output, for the samples
    spans = np.empty((64 if samples else 0, 2))
    blocks = np.empty((spans.shape[0], 5 * n))
    scratch = np.empty(5 * n)
    t, steps = 0.0, 0
    while True:
        min_step = 10.0 * (np.nextafter(t, np.inf) - t)
        h_abs = max(h_abs, min_step)
        rejected = False
        while True:
            if not h_abs >= min_step:  # (a NaN step too)
                return _STEP_TOO_SMALL, t, y, np.empty(0), np.empty((0, n)), steps
            t_new = min(t + h_abs, t_max)
            h = t_new - t
            h_abs = h
            _rk_step(y, h, k, g, wind, d_par, stages, y_new, work)
            error = _error_norm(y, y_new, h, stages, rtol, atol)
            if error < 1.0:
                factor = _MAX_FACTOR
                if error > 0.0:
                    factor = min(_MAX_FACTOR, _SAFETY * error**_ERROR_EXPONENT)
                if rejected:
                    factor = min(1.0, factor)
                h_abs *= factor
                break
            factor = _SAFETY * error**_ERROR_EXPONENT if math.isfinite(error) else 0.0
            h_abs *= max(_MIN_FACTOR, factor)
            rejected = True
        if samples and steps == spans.shape[0]:
            spans, blocks = _grown(spans), _grown(blocks)
        block = blocks[steps] if samples else scratch
        _dense_block(y, stages, block)
        if samples:
            spans[steps, 0], spans[steps, 1] = t, h
        steps += 1
        if y_new[2] <= ground:  # every step but a rising release's first starts above it
            x = _landing(block, h, ground)
            _dense(block, h, x, y_new)
            y_new[2] = ground
            t += x * h
            break
        t = t_new
        for i in range(n):  # (loops: slice copies would compile their shape checks' messages)
            y[i] = y_new[i]
            stages[0, i] = stages[n_stages, i]
        if t >= t_max:
            return _OUT_OF_TIME, t, y, np.empty(0), np.empty((0, n)), steps
    times, states = _samples(spans, blocks, steps, t, y_new, samples)
    return _LANDED, t, y_new, times, states, steps


@compiled_only
def _grown(a):
    """``a`` with twice as many rows, the new ones unset."""
    grown = np.empty((2 * a.shape[0], a.shape[1]))
    for r in range(a.shape[0]):
        for c in range(a.shape[1]):
            grown[r, c] = a[r, c]
    return grown


@compiled_only
def _samples(spans, blocks, steps, t_end, y_end, samples):
    """``samples`` times evenly from 0 to ``t_end`` (s) and the states there, on the dense
    output of the ``steps`` recorded steps, ending at ``y_end``."""
    times, states = np.empty(samples), np.empty((samples, y_end.size))
    row = 0
    for s in range(samples - 1):
        times[s] = s * (t_end / (samples - 1))
        while spans[row, 0] + spans[row, 1] < times[s] and row < steps - 1:
            row += 1
        t_old, h = spans[row, 0], spans[row, 1]
        _dense(blocks[row], h, (times[s] - t_old) / h, states[s])
    if samples:
        times[samples - 1] = t_end
        for i in range(y_end.size):
            states[samples - 1, i] = y_end[i]
    return times, states
