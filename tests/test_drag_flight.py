"""The compiled drag-flight integrator (physics.flight.integrate_drag_flight) against closed
forms and an independent solver.

References: the vertical fall and throw under quadratic drag (ln cosh / ln cos, tanh / tan);
the straight-line motion under drag alone, ``s(t) = ln(1 + k v0 t) / k``; the energy balance
``d/dt (|v|^2 / 2 + g z) = -k |v|^3``; scipy's DOP853 (a different Runge-Kutta pair) at tight
tolerances; the order of the Dormand-Prince step; exact solutions of the variational equations
(the flow's own direction and its translation invariance).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import simpson, solve_ivp

import physics.flight as flight_module
from physics.errors import SolverError
from physics.flight import Drag, fly, integrate_drag_flight

G = 9.80665  # m/s^2
K = 0.3  # 1/m: k v^2 / g is 1 at 5.7 m/s, a strong drag


def reference(y0, k: float, ground: float = 0.0, g: float = G, t_end: float | None = None):
    """Landing state and time (or the state at ``t_end``) of x'' = -g z - k |v| v by DOP853."""

    def rhs(_t, y):
        v = y[3:]
        a = -k * math.sqrt(v @ v) * v
        a[2] -= g
        return np.concatenate([v, a])

    def ground_hit(_t, y):
        return y[2] - ground

    ground_hit.terminal = True
    ground_hit.direction = -1
    events = None if t_end is not None else ground_hit
    sol = solve_ivp(
        rhs, (0.0, t_end or 1e3), y0, method="DOP853", events=events, rtol=3e-14, atol=1e-15
    )
    if t_end is not None:
        return sol.y[:, -1], t_end
    assert sol.status == 1
    return sol.y_events[0][0], float(sol.t_events[0][0])


def state(position, velocity) -> np.ndarray:
    return np.concatenate([np.asarray(position, float), np.asarray(velocity, float)])


# ----------------------------------------------------------------------------- closed forms
def test_vertical_drop_follows_log_cosh_at_every_sample():
    """From rest at height h: z = h - ln cosh(sqrt(g k) t) / k, v_z = -v_t tanh(sqrt(g k) t)."""
    h = 5.0
    gk, v_term = math.sqrt(G * K), math.sqrt(G / K)
    flight = integrate_drag_flight(state([0.1, -0.2, h], [0.0, 0.0, 0.0]), K, samples=200)
    t = flight.t
    np.testing.assert_allclose(flight.states[:, 2], h - np.log(np.cosh(gk * t)) / K, atol=1e-9)
    np.testing.assert_allclose(flight.states[:, 5], -v_term * np.tanh(gk * t), atol=1e-9)
    np.testing.assert_array_equal(flight.states[:, :2], np.tile([0.1, -0.2], (200, 1)))
    assert flight.time == pytest.approx(math.acosh(math.exp(K * h)) / gk, rel=1e-11)


def test_vertical_throw_follows_log_cos_then_log_cosh():
    """Up at w from h0: z = h0 + ln(cos(u (t_up - t)) / cos(u t_up)) / k while rising
    (u = sqrt(g k), t_up = atan(w / v_t) / u), then the drop from the apex."""
    w, h0 = 12.0, 1.0
    gk, v_term = math.sqrt(G * K), math.sqrt(G / K)
    t_up = math.atan(w / v_term) / gk
    apex = h0 + math.log1p(K * w * w / G) / (2.0 * K)
    flight = integrate_drag_flight(state([0.0, 0.0, h0], [0.0, 0.0, w]), K, samples=301)
    t = flight.t
    rising = t <= t_up
    z = np.where(
        rising,
        h0 + np.log(np.cos(gk * (t_up - np.minimum(t, t_up))) / math.cos(gk * t_up)) / K,
        apex - np.log(np.cosh(gk * (np.maximum(t, t_up) - t_up))) / K,
    )
    vz = np.where(
        rising,
        v_term * np.tan(gk * (t_up - np.minimum(t, t_up))),
        -v_term * np.tanh(gk * (np.maximum(t, t_up) - t_up)),
    )
    assert 0 < rising.sum() < len(t)
    np.testing.assert_allclose(flight.states[:, 2], z, atol=1e-9)
    np.testing.assert_allclose(flight.states[:, 5], vz, atol=1e-9)
    t_down = math.acosh(math.exp(K * apex)) / gk
    assert flight.time == pytest.approx(t_up + t_down, rel=1e-11)


@pytest.mark.parametrize("w", [1e-4, 0.05, 3.0])
def test_throw_up_from_the_ground_lands_after_its_apex(w):
    """Released on the ground rising: the first crossing downwards, not the release itself,
    even when one step spans the whole flight."""
    gk, v_term = math.sqrt(G * K), math.sqrt(G / K)
    rise = math.log1p(K * w * w / G) / (2.0 * K)
    expected = (math.atan(w / v_term) + math.acosh(math.exp(K * rise))) / gk
    flight = integrate_drag_flight(state([0.0, 0.0, 0.0], [0.0, 0.0, w]), K, samples=5)
    assert flight.time == pytest.approx(expected, rel=1e-9)
    assert flight.states[:, 2].min() >= 0.0 and flight.states[1:-1, 2].min() > 0.0


def test_drag_alone_moves_along_a_line_as_log_of_time():
    """With gravity negligible (1e-12 m/s^2) the bird runs straight along its release direction
    e, its speed v0 / (1 + k v0 t) and its distance s = ln(1 + k v0 t) / k, and reaches the
    ground (h below, e_z < 0) at t = (exp(k h / |e_z|) - 1) / (k v0)."""
    k, v0, h = 0.05, 30.0, 2.0
    e = np.array([0.6, -0.3, -0.2])
    e /= np.linalg.norm(e)
    p0 = np.array([1.0, 2.0, h])
    flight = integrate_drag_flight(state(p0, v0 * e), k, gravity=1e-12, samples=100)
    s = np.log1p(k * v0 * flight.t) / k
    np.testing.assert_allclose(flight.states[:, :3], p0 + np.outer(s, e), atol=1e-9)
    speed = v0 / (1.0 + k * v0 * flight.t)
    np.testing.assert_allclose(flight.states[:, 3:6], np.outer(speed, e), rtol=1e-9)
    assert flight.time == pytest.approx(math.expm1(k * h / -e[2]) / (k * v0), rel=1e-10)


@pytest.mark.parametrize(
    ("k", "velocity", "height"),
    [(0.007, [15.0, 2.0, 12.0], 0.8), (K, [20.0, -3.0, 5.0], 1.0), (3.0, [8.0, 0.0, 8.0], 2.0)],
)
def test_energy_lost_is_the_work_of_drag(k, velocity, height):
    """E = |v|^2 / 2 + g z falls by k times the integral of |v|^3 (Simpson's rule on 20001
    samples of the dense output), per unit mass."""
    flight = integrate_drag_flight(state([0.0, 0.0, height], velocity), k, samples=20001)
    v = flight.states[:, 3:6]
    energy = 0.5 * np.sum(v * v, axis=1) + G * flight.states[:, 2]
    speed = np.linalg.norm(v, axis=1)
    dissipated = k * simpson(speed**3, x=flight.t)
    assert energy[0] - energy[-1] == pytest.approx(dissipated, rel=1e-9)
    assert 0.0 < dissipated < energy[0]


# ------------------------------------------------------------------------ independent solver
def random_releases(n: int, seed: int):
    """Releases across the drag regimes: vacuum-like (k 1e-5) to drag-limited (k 1e3, a bird
    at its terminal velocity within millimetres), steep descents and throws from the ground."""
    rng = np.random.default_rng(seed)
    for i in range(n):
        k = 10.0 ** rng.uniform(-5.0, 3.0)
        angle = math.radians(rng.uniform(-89.0, 85.0))
        heading = rng.uniform(-math.pi, math.pi)
        speed = rng.uniform(0.5, 40.0)
        height = 0.0 if i % 5 == 0 and angle > 0 else rng.uniform(0.05, 4.0)
        c = math.cos(angle)
        v = speed * np.array([c * math.cos(heading), c * math.sin(heading), math.sin(angle)])
        yield k, state([rng.normal(), rng.normal(), height], v)


@pytest.mark.parametrize("seed", [0, 1])
def test_landings_match_dop853_over_random_releases(seed):
    for k, y0 in random_releases(15, seed):
        flight = integrate_drag_flight(y0, k, samples=3)
        end, t_end = reference(y0, k)
        np.testing.assert_allclose(flight.state[:3], end[:3], rtol=0.0, atol=1e-7)
        np.testing.assert_allclose(flight.state[3:6], end[3:6], rtol=0.0, atol=1e-7)
        assert flight.time == pytest.approx(t_end, rel=1e-8)
        assert flight.state[2] == 0.0


def test_fly_is_the_integrator_on_the_bird():
    """fly with drag returns the integrator's landing and its evenly spaced samples."""
    drag = Drag(coefficient=0.47, diameter=0.025)
    p0, v0 = np.array([0.0, 0.1, 0.9]), np.array([18.0, 1.0, 14.0])
    result = fly(p0, v0, mass=0.02, drag=drag, samples=50)
    flight = integrate_drag_flight(state(p0, v0), drag.factor(0.02), samples=50)
    np.testing.assert_array_equal(result.landing_point, flight.state[:3])
    np.testing.assert_array_equal(result.positions, flight.states[:, :3])
    np.testing.assert_allclose(result.t, np.linspace(0.0, result.time_of_flight, 50), rtol=1e-15)
    np.testing.assert_array_equal(result.positions[0], p0)
    end, _ = reference(state(p0, v0), drag.factor(0.02))
    for i in (10, 25, 40):  # the dense output between the steps
        mid, _ = reference(state(p0, v0), drag.factor(0.02), t_end=result.t[i])
        np.testing.assert_allclose(result.positions[i], mid[:3], atol=1e-9)
    np.testing.assert_allclose(result.landing_point, end[:3], atol=1e-9)


# ---------------------------------------------------------------------------------- order
def dormand_prince_steps(y0, k: float, h: float, n_steps: int):
    """``n_steps`` fixed steps of the compiled Dormand-Prince step; the last step's error
    estimate ``h sum_j E_j k_j``."""
    y, y_new, work = y0.copy(), np.empty(6), np.empty(6)
    stages = np.empty((flight_module._B.size + 1, 6))
    still, no_columns = np.zeros(3), np.zeros((4, 0))
    flight_module._flow(y, k, G, still, no_columns, stages[0])
    for _ in range(n_steps):
        flight_module._rk_step(y, h, k, G, still, no_columns, stages, y_new, work)
        estimate = h * (flight_module._E @ stages)
        y[:] = y_new
        stages[0] = stages[-1]
    return y, estimate


def test_compiled_step_is_scipys_rk45_step():
    """One step equals scipy's RK45 step of the same length (taken with tolerances it meets)."""
    y0, h = state([0.0, 0.0, 1.0], [20.0, -3.0, 5.0]), 0.05

    def rhs(_t, y):
        v = y[3:]
        return np.concatenate([v, -K * math.sqrt(v @ v) * v - [0.0, 0.0, G]])

    scipy_step = solve_ivp(rhs, (0.0, h), y0, first_step=h, max_step=h, rtol=1.0, atol=1e3)
    assert len(scipy_step.t) == 2
    y, _ = dormand_prince_steps(y0, K, h, 1)
    np.testing.assert_allclose(y, scipy_step.y[:, -1], rtol=1e-15, atol=1e-15)


def test_dormand_prince_pair_orders():
    """Over 1.5 s of a strongly dragged flight the fixed-step error falls at least 2^5 times per
    halving (fifth order; Dormand and Prince made the leading error coefficients small, so it
    falls faster at these steps), and the embedded error estimate of one step falls as h^5."""
    y0, t_end = state([0.0, 0.0, 1.0], [20.0, -3.0, 5.0]), 1.5
    exact, _ = reference(y0, K, t_end=t_end)
    errors = [
        np.abs(dormand_prince_steps(y0, K, t_end / n, n)[0] - exact).max() for n in (48, 96, 192)
    ]
    orders = np.log2(np.array(errors[:-1]) / np.array(errors[1:]))
    assert np.all((orders > 4.8) & (orders < 7.5))
    estimates = [np.abs(dormand_prince_steps(y0, K, h, 1)[1]).max() for h in (0.0125, 0.00625)]
    assert math.log2(estimates[0] / estimates[1]) == pytest.approx(5.0, abs=0.2)


def test_adaptive_error_follows_the_tolerance():
    """Over rtol 1e-6 ... 1e-11 the landing error is proportional to the tolerance (slope
    about 1 in log-log) and the steps grow as rtol^(-1/5): a fifth-order step with an
    error estimate of order h^5."""
    y0, k = state([0.0, 0.0, 1.0], [20.0, -3.0, 5.0]), K
    end, _ = reference(y0, k)
    tolerances = 10.0 ** -np.arange(6.0, 12.0)
    errors, steps = [], []
    for rtol in tolerances:
        flight = integrate_drag_flight(y0, k, rtol=rtol, atol=1e-2 * rtol)
        errors.append(np.abs(flight.state[:2] - end[:2]).max())
        steps.append(flight.steps)
    assert np.all(np.array(errors) < 100.0 * tolerances)
    error_slope = np.polyfit(np.log(tolerances), np.log(errors), 1)[0]
    steps_slope = np.polyfit(np.log(tolerances), np.log(steps), 1)[0]
    assert error_slope == pytest.approx(1.0, abs=0.3)
    assert steps_slope == pytest.approx(-0.2, abs=0.05)


def test_landing_time_is_located_to_round_off():
    """At tight tolerances the landing time of a drop matches its closed form
    acosh(exp(k h)) / sqrt(g k) to 1e-12 s."""
    for h in (0.3, 2.0, 9.0):
        flight = integrate_drag_flight(state([0, 0, h], [0, 0, 0]), K, rtol=1e-13, atol=1e-15)
        assert flight.time == pytest.approx(
            math.acosh(math.exp(K * h)) / math.sqrt(G * K), abs=1e-12
        )


# ------------------------------------------------------------------------------- variations
def test_variational_columns_solve_the_linearised_flow():
    """Two exact solutions of the variational equations: along the flow, (dx, dv)(0) =
    (v0, a0) stays (v, a)(t), so the landing point does not move (dt = -1 s); a horizontal
    shift of the release stays a shift (the flow is invariant under it)."""
    k, y0 = 0.05, state([0.0, 0.0, 1.5], [14.0, 3.0, 9.0])
    a0 = -k * np.linalg.norm(y0[3:]) * y0[3:] - [0.0, 0.0, G]
    columns = np.column_stack([np.concatenate([y0[3:], a0]), [1.0, 0, 0, 0, 0, 0]])
    flight = integrate_drag_flight(np.concatenate([y0, columns.ravel()]), k)
    plain = integrate_drag_flight(y0, k)
    # the columns are error-controlled too, so the steps differ from the flight's alone
    np.testing.assert_allclose(flight.state[:6], plain.state, rtol=0.0, atol=1e-9)
    end = flight.state
    v = end[3:6]
    a = -k * np.linalg.norm(v) * v - [0.0, 0.0, G]
    d = end[6:].reshape(6, 2)
    np.testing.assert_allclose(d[:, 0], np.concatenate([v, a]), rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(d[:, 1], [1.0, 0, 0, 0, 0, 0], atol=1e-12)
    landing_shift = d[:3, 0] + v * (-d[2, 0] / v[2])
    np.testing.assert_allclose(landing_shift, 0.0, atol=1e-9)


# ---------------------------------------------------------------------------------- failure
def test_a_flight_that_cannot_land_is_a_solver_error(monkeypatch):
    """A speed whose square overflows makes every step non-finite: the steps shrink to
    round-off and the flight fails with a SolverError (not NaN); so does a flight that outlasts
    its time bound."""
    y0 = state([0.0, 0.0, 1.0], [10.0, 0.0, 10.0])
    with pytest.raises(SolverError, match="step size fell to round-off"):
        integrate_drag_flight(state([0.0, 0.0, 1.0], [1e200, 0.0, 1e200]), K)
    monkeypatch.setattr(flight_module, "drag_flight_time_bound", lambda *_: 0.1)
    with pytest.raises(SolverError, match="did not reach the ground within 0.15 s"):
        integrate_drag_flight(y0, K)
    with pytest.raises(SolverError, match="did not reach the ground"):
        fly(y0[:3], y0[3:], mass=0.02, drag=Drag())


def test_bad_input_names_the_field():
    y0 = state([0.0, 0.0, 1.0], [10.0, 0.0, 10.0])
    with pytest.raises(ValueError, match="flight state must hold 6"):
        integrate_drag_flight(np.zeros(8), K)
    with pytest.raises(ValueError, match="flight state must be finite"):
        integrate_drag_flight(np.r_[y0[:5], math.nan], K)
    with pytest.raises(ValueError, match="above the ground"):
        integrate_drag_flight(y0, K, ground=1.5)
    with pytest.raises(ValueError, match="drag factor k"):
        integrate_drag_flight(y0, 0.0)
    with pytest.raises(ValueError, match="ground"):
        integrate_drag_flight(y0, K, ground=math.inf)
    with pytest.raises(ValueError, match="samples"):
        integrate_drag_flight(y0, K, samples=-1)
    with pytest.raises(ValueError, match="samples"):
        fly(y0[:3], y0[3:], samples=1)
    with pytest.raises(ValueError, match="rtol"):
        integrate_drag_flight(y0, K, rtol=0.0)


def test_release_on_the_ground_not_rising_lands_at_once():
    y0 = state([1.0, 2.0, 0.5], [3.0, 0.0, 0.0])
    flight = integrate_drag_flight(y0, K, ground=0.5, samples=4)
    assert flight.time == 0.0 and flight.steps == 0
    np.testing.assert_array_equal(flight.state, y0)
    np.testing.assert_array_equal(flight.states, np.tile(y0, (4, 1)))


# ---------------------------------------------------------------------------------- wind
def wind_reference(y0, k: float, wind, g: float = G):
    """Landing state and time of x'' = -g z - k |v - w| (v - w) by DOP853, written apart from
    the engine."""
    w = np.asarray(wind, float)

    def rhs(_t, y):
        u = y[3:] - w
        a = -k * math.sqrt(u @ u) * u
        a[2] -= g
        return np.concatenate([y[3:], a])

    def ground_hit(_t, y):
        return y[2]

    ground_hit.terminal = True
    ground_hit.direction = -1
    sol = solve_ivp(rhs, (0.0, 1e3), y0, method="DOP853", events=ground_hit, rtol=3e-14, atol=1e-15)
    assert sol.status == 1
    return sol.y_events[0][0], float(sol.t_events[0][0])


@pytest.mark.parametrize("wind", [(3.0, 0.0, 0.0), (-3.0, 2.0, 0.0), (0.0, -2.5, 0.0)])
def test_wind_flight_matches_dop853(wind):
    y0 = state([0.0, 0.0, 0.8], [18.0, 1.0, 12.0])
    flight = integrate_drag_flight(y0, K / 10, wind=wind)
    end, t_end = wind_reference(y0, K / 10, wind)
    assert flight.time == pytest.approx(t_end, rel=1e-9)
    np.testing.assert_allclose(flight.state, end, rtol=0.0, atol=1e-8)


def test_bird_moving_with_the_wind_drifts_with_it_and_drops_as_in_still_air():
    """Released at the wind's velocity, the horizontal relative velocity starts at zero and
    stays so: x = x0 + w t, and z follows the still-air drop h - ln cosh(sqrt(g k) t) / k."""
    h, w = 4.0, np.array([2.5, -1.5, 0.0])
    gk = math.sqrt(G * K)
    flight = integrate_drag_flight(state([0.3, 0.1, h], w), K, wind=w, samples=120)
    t = flight.t
    np.testing.assert_allclose(flight.states[:, 0], 0.3 + w[0] * t, atol=1e-12)
    np.testing.assert_allclose(flight.states[:, 1], 0.1 + w[1] * t, atol=1e-12)
    np.testing.assert_allclose(flight.states[:, 2], h - np.log(np.cosh(gk * t)) / K, atol=1e-9)
    assert flight.time == pytest.approx(math.acosh(math.exp(K * h)) / gk, rel=1e-11)


def test_strong_drag_carries_the_bird_at_the_wind_speed():
    """Under strong drag the horizontal relative velocity relaxes at about sqrt(g k) per second:
    after a long fall the bird moves across the ground at the wind's velocity."""
    w = np.array([-2.0, 1.0, 0.0])
    flight = integrate_drag_flight(state([0.0, 0.0, 6.0], [15.0, 0.0, 3.0]), 5.0, wind=w)
    assert flight.time * math.sqrt(G * 5.0) > 30.0
    np.testing.assert_allclose(flight.state[3:5], w[:2], atol=1e-9)
    assert flight.state[5] == pytest.approx(-math.sqrt(G / 5.0), rel=1e-9)


def test_wind_is_still_air_seen_from_a_frame_moving_with_it():
    """Galilean check: the flight in a steady horizontal wind w from velocity v is the flight in
    still air from v - w, shifted by w t (the ground is the same plane in both frames)."""
    w = np.array([2.0, -3.0, 0.0])
    y0 = state([0.0, 0.0, 1.0], [16.0, 2.0, 10.0])
    windy = integrate_drag_flight(y0, 0.02, wind=w, samples=50)
    still = integrate_drag_flight(state(y0[:3], y0[3:] - w), 0.02, samples=50)
    assert windy.time == pytest.approx(still.time, rel=1e-10)
    np.testing.assert_allclose(
        windy.states[:, :3], still.states[:, :3] + np.outer(windy.t, w), atol=1e-9
    )
    np.testing.assert_allclose(windy.state[3:], still.state[3:] + w, atol=1e-9)


def test_no_wind_is_still_air_and_fly_passes_the_wind_on():
    y0 = state([0.0, 0.0, 1.0], [16.0, 2.0, 10.0])
    np.testing.assert_array_equal(
        integrate_drag_flight(y0, 0.02, wind=np.zeros(3)).state,
        integrate_drag_flight(y0, 0.02).state,
    )
    drag = Drag(wind=(1.5, -0.5, 0.0))
    bird = fly(y0[:3], y0[3:], mass=0.02, drag=drag)
    end, _ = wind_reference(y0, drag.factor(0.02), drag.wind)
    np.testing.assert_allclose(bird.landing_point, end[:3], atol=1e-9)
    # without drag the wind does nothing
    vacuum = fly(y0[:3], y0[3:], drag=Drag(coefficient=0.0, wind=(3.0, 0.0, 0.0)))
    np.testing.assert_array_equal(vacuum.landing_point, fly(y0[:3], y0[3:]).landing_point)


def test_variational_columns_match_central_differences_in_state_wind_and_k():
    """Columns for the release state, the wind and k against central differences of flights
    (the landing point moved to the ground with the landing time's change -dz / v_z)."""
    k, w = 0.03, np.array([1.5, -2.0, 0.0])
    y0 = state([0.0, 0.0, 1.2], [14.0, 3.0, 9.0])
    # columns: v0_x, x0_z, wind_x, wind_y, k
    d_state = np.zeros((6, 5))
    d_state[3, 0], d_state[2, 1] = 1.0, 1.0
    d_par = np.zeros((4, 5))
    d_par[0, 2], d_par[1, 3], d_par[3, 4] = 1.0, 1.0, 1.0
    flight = integrate_drag_flight(
        np.concatenate([y0, d_state.ravel()]), k, wind=w, d_parameters=d_par
    )
    end = flight.state
    cols = end[6:].reshape(6, 5)
    exact = cols[:2] + np.outer(end[3:5], -cols[2] / end[5])

    def landing(y, wind, kk):
        return integrate_drag_flight(y, kk, wind=wind, rtol=1e-13, atol=1e-14).state[:2]

    steps = [1e-4, 1e-4, 1e-4, 1e-4, 1e-6]
    for j, step in enumerate(steps):
        dy, dw, dk = d_state[:, j] * step, d_par[:3, j] * step, d_par[3, j] * step
        fd = (landing(y0 + dy, w + dw, k + dk) - landing(y0 - dy, w - dw, k - dk)) / (2 * step)
        np.testing.assert_allclose(exact[:, j], fd, rtol=1e-6, atol=1e-7)


def test_bad_wind_names_the_field():
    y0 = state([0.0, 0.0, 1.0], [10.0, 0.0, 10.0])
    with pytest.raises(ValueError, match="wind must be horizontal"):
        integrate_drag_flight(y0, K, wind=(0.0, 0.0, 1.0))
    with pytest.raises(ValueError, match="wind must be finite"):
        Drag(wind=(math.nan, 0.0, 0.0))
    with pytest.raises(ValueError, match="wind must have shape"):
        Drag(wind=(1.0, 0.0))
    with pytest.raises(ValueError, match="d_parameters must have shape"):
        integrate_drag_flight(np.r_[y0, np.zeros(6)], K, d_parameters=np.zeros((4, 2)))
