"""The planar beam catapult (physics.scenes.beam) against theory and conservation laws.

References, all computed here: the vacuum parabola from the reported release state; a
quadratic-drag flight integrated with scipy's DOP853; the energy balance rebuilt from the held and
separation states (kinetic and gravitational energy from the lumped masses rho A l / 2, elastic
energy from the model's read-out); the hand's work during the release ramp bounded by the tip's
travel; Euler-Bernoulli tip stiffness 3 E I / L^3 and the inextensible elastica for the pull; the
first cantilever mode for the release time; the unilateral contact force recomputed from finite
differences of the elastic energy; the peak bending strain of the elastica for the yield warning.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from references import cantilever_frequencies, elastica_tip_load
from scipy.integrate import solve_ivp
from scipy.optimize import brentq

from physics.launch import numbers_in
from physics.materials import SEED_STEEL
from physics.scenes.beam import PRESETS, BeamCatapult, BeamParams

PULL = 0.2  # m, tip pull of the reference launch
ANGLE = math.radians(30.0)  # clamp angle from the vertical
DEFAULTS = BeamParams()
L = DEFAULTS.length
I_SECTION = DEFAULTS.width * DEFAULTS.thickness**3 / 12.0  # m^4, bending through the thickness
EI = SEED_STEEL.youngs_modulus * I_SECTION  # N m^2
RHO_A = SEED_STEEL.density * DEFAULTS.width * DEFAULTS.thickness  # kg/m
TIP_STIFFNESS = 3.0 * EI / L**3  # N/m, Euler-Bernoulli cantilever under a tip load
# Gravity must be positive for the bird to land; this small a gravity changes the statics by
# ~1e-10 relative.
NO_GRAVITY = 1e-9


def beam_node_masses(params: BeamParams) -> np.ndarray:
    """Lumped masses (kg): half of every edge's rho A l to each end node, plus the bird at the
    tip; the clamped base node is included (it does not move)."""
    n = params.n_nodes
    rho = params.resolved_material.density
    edge = rho * params.width * params.thickness * params.length / (n - 1)
    m = np.full(n, edge)
    m[[0, -1]] = 0.5 * edge
    m[-1] += params.bird_mass
    return m


def vacuum_landing_x(x0: float, z0: float, vx: float, vz: float, g: float) -> float:
    return x0 + vx / g * (vz + math.sqrt(vz * vz + 2.0 * g * z0))


def tip_frame(positions: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Unit tangent of the last edge and its forward normal (t rotated by -90 deg), in (x, z)."""
    e = positions[-1, [0, 2]] - positions[-2, [0, 2]]
    t = e / np.linalg.norm(e)
    return t, np.array([t[1], -t[0]])


def contact_force(model, state, bird_mass: float, h: float = 1e-7) -> float:
    """Normal force of the tip on the bird (N) from the tip node's elastic force, taken as a
    central finite difference of the elastic energy (not the assembled residual): the tip node
    (beam share m_t plus bird m_b) moves as one, so the bird feels m_b / (m_t + m_b) of it."""
    tip = model.network.n_nodes - 1
    dofs = model.node_dofs[tip]

    def elastic(q):
        s = state.copy()
        s.q = q
        e = model.energies(s)
        return e["stretch"] + e["bend"]

    force = np.empty(2)
    for i in range(2):
        qp, qm = state.q.copy(), state.q.copy()
        qp[dofs[i]] += h
        qm[dofs[i]] -= h
        force[i] = -(elastic(qp) - elastic(qm)) / (2.0 * h)
    _, normal = tip_frame(model.positions(state))
    share = bird_mass / model.node_mass[tip]
    return float(share * force @ normal)


def launch(pull=PULL, angle=ANGLE, **changes):
    return BeamCatapult(DEFAULTS.with_values(**changes)).simulate(pull, angle)


# ---------------------------------------------------------------------------------- fixtures
@pytest.fixture(scope="module")
def reference():
    """The default beam, 0.2 m pull at 30 degrees."""
    return launch()


@pytest.fixture(scope="module")
def heavy():
    return launch(bird_mass=0.1)


@pytest.fixture(scope="module")
def rigid():
    """A very stiff, very light beam: it vibrates in ~6 ms, shorter than the hand's release."""
    return launch(pull=0.02, youngs_modulus=1e13, density=100.0)


@pytest.fixture(scope="module")
def seed():
    return BeamCatapult(PRESETS["seed"]).simulate(PULL, ANGLE)


@pytest.fixture(scope="module")
def upright_small():
    """Upright beam, (almost) no gravity, pull d = 0.02 L: linear beam theory applies."""
    return launch(pull=0.02 * L, angle=0.0, gravity=NO_GRAVITY)


@pytest.fixture(scope="module")
def quick_release():
    """The hand lets go within one time step: it does (almost) no work on the beam."""
    return launch(release_duration=DEFAULTS.dt)


# ---------------------------------------------------------------------------------- flight
@pytest.mark.parametrize("name", ["reference", "heavy", "rigid", "seed"])
def test_landing_is_the_vacuum_parabola_from_the_release_state(request, name):
    r = request.getfixturevalue(name).result
    assert r.status == "ok"
    (x0, y0, z0), (vx, vy, vz) = r.release_position, r.release_velocity
    assert y0 == 0.0 and vy == 0.0
    assert z0 > 0.0
    g = DEFAULTS.gravity
    assert r.landing_point[0] == pytest.approx(vacuum_landing_x(x0, z0, vx, vz, g), abs=1e-9)
    assert r.landing_point[1] == 0.0
    assert r.landing_point[2] == pytest.approx(0.0, abs=1e-12)
    assert r.range == r.landing_point[0]
    assert r.time_of_flight == pytest.approx((vz + math.sqrt(vz * vz + 2 * g * z0)) / g, 1e-12)
    assert r.launch_angle == pytest.approx(math.degrees(math.atan2(vz, vx)), abs=1e-12)


def test_drag_flight_matches_an_independent_integration():
    p = DEFAULTS.with_values(drag=True)
    r = BeamCatapult(p).launch(PULL, ANGLE)
    area = 0.25 * math.pi * p.bird_diameter**2
    k = 0.5 * p.air_density * p.drag_coefficient * area / p.bird_mass

    def rhs(_t, y):
        speed = math.hypot(y[2], y[3])
        return [y[2], y[3], -k * speed * y[2], -p.gravity - k * speed * y[3]]

    def ground(_t, y):
        return y[1]

    ground.terminal, ground.direction = True, -1
    (x0, _, z0), (vx, _, vz) = r.release_position, r.release_velocity
    sol = solve_ivp(rhs, (0, 10), [x0, z0, vx, vz], "DOP853", events=ground, rtol=1e-12, atol=1e-12)
    assert r.range == pytest.approx(sol.y_events[0][0][0], abs=1e-6)
    assert r.range < vacuum_landing_x(x0, z0, vx, vz, p.gravity)


# ---------------------------------------------------------------------------------- energy
@pytest.mark.parametrize("name", ["reference", "heavy", "quick_release"])
def test_energy_balance_at_separation(request, name):
    """The implicit midpoint rule conserves energy: what is missing at separation is at most 1 %
    of the stored energy. Rebuilt here from the held and separation states."""
    launch_ = request.getfixturevalue(name)
    r, model, hold, sep = launch_.result, launch_.model, launch_.hold, launch_.release
    p = DEFAULTS.with_values(bird_mass=model.point_masses[model.network.n_nodes - 1])
    assert abs(r.energy["balance_error"]) <= 0.01 * r.stored_energy

    np.testing.assert_array_equal(hold.v, 0.0)
    masses = beam_node_masses(p)
    e_hold, e_sep = model.energies(hold), model.energies(sep)
    vel = model.velocities(sep)
    kinetic = 0.5 * float(masses @ np.sum(vel * vel, axis=1))
    gravity_hold = p.gravity * float(masses @ model.positions(hold)[:, 2])
    gravity_sep = p.gravity * float(masses @ model.positions(sep)[:, 2])
    assert kinetic == pytest.approx(e_sep["kinetic"], rel=1e-12)
    assert gravity_sep == pytest.approx(e_sep["gravity"], rel=1e-12)
    stored = e_hold["stretch"] + e_hold["bend"]
    assert r.stored_energy == pytest.approx(stored, rel=1e-12)
    balance = (kinetic + e_sep["stretch"] + e_sep["bend"] + gravity_sep) - (stored + gravity_hold)
    balance -= r.energy["hand_work"]
    assert r.energy["balance_error"] == pytest.approx(balance, abs=1e-10 * stored)
    assert r.energy["gravity_change"] == pytest.approx(gravity_sep - gravity_hold, rel=1e-10)

    bird_ke = 0.5 * p.bird_mass * float(vel[-1] @ vel[-1])
    assert r.bird_kinetic_energy == pytest.approx(bird_ke, rel=1e-12)
    assert r.structure_kinetic_energy == pytest.approx(kinetic - bird_ke, rel=1e-10)
    assert r.efficiency == pytest.approx(bird_ke / stored, rel=1e-12)


def test_near_instant_release_conserves_energy(quick_release):
    """With the hand gone within one step, the balance measures the integrator alone."""
    r = quick_release.result
    assert abs(r.energy["balance_error"]) <= 1e-4 * r.stored_energy


def test_hand_work_is_bounded_by_the_tip_travel(reference):
    """The hand's force P lambda(t) (lambda falling 1 -> 0 over tau) points backwards while the
    tip moves forwards by s(t): its work W = -P int lambda ds is negative, and for a tip moving
    steadily forward P lambda(t1) s(t1) <= -W <= P s(tau) for every t1 <= tau."""
    r, model = reference.result, reference.model
    tau, t0 = DEFAULTS.release_duration, reference.hold.time
    forward = np.array([math.cos(ANGLE), math.sin(ANGLE)])
    x_hold = model.positions(reference.hold)[-1, [0, 2]]
    times = np.array([s.time - t0 for s in reference.release_path])
    travel = np.array(
        [(model.positions(s)[-1, [0, 2]] - x_hold) @ forward for s in reference.release_path]
    )
    after = int(np.searchsorted(times, tau))  # first stored state at or after tau
    assert np.all(np.diff(travel[: after + 1]) > 0.0)
    before = after - 1
    lam = 1.0 - times[before] / tau
    work = -r.energy["hand_work"]
    assert r.pull_force * lam * travel[before] <= work
    assert work <= r.pull_force * travel[after]
    assert work > 0.0


def test_hand_work_shrinks_with_the_release_duration():
    """The hand's work scales like tau^2: a faster release wastes less, and with it accounted
    for the balance closes to the integrator's error whatever the release time."""
    results = [launch(release_duration=tau).result for tau in (5e-3, 1e-3)]
    assert abs(results[1].energy["hand_work"]) < 0.2 * abs(results[0].energy["hand_work"])
    for r in results:
        assert abs(r.energy["balance_error"]) <= 1e-3 * r.stored_energy


# ---------------------------------------------------------------------------------- statics
def test_small_pull_matches_linear_beam_theory(upright_small):
    r = upright_small.result
    d = 0.02 * L
    assert r.pull_force == pytest.approx(TIP_STIFFNESS * d, rel=0.02)
    assert r.stored_energy == pytest.approx(0.5 * TIP_STIFFNESS * d * d, rel=0.01)
    # the pulled tip moved by d along -x, perpendicular to the upright beam
    tip = upright_small.model.positions(upright_small.hold)[-1]
    assert tip[0] == pytest.approx(-d, rel=1e-9)
    # and rose by the shortening (1/2) int w'^2 = 3 d^2 / (5 L) of the cubic deflection
    assert L - tip[2] == pytest.approx(0.6 * d * d / L, rel=0.02)


def test_large_pull_matches_the_elastica():
    """Upright beam pulled 0.4 L: with alpha = P L^2 / EI the inextensible elastica gives the
    tip drop, and its bending energy is (EI / L) alpha (sin theta_tip - drop / L) (from the
    first integral theta'^2 / 2 = alpha (sin theta_tip - sin theta))."""
    d = 0.4 * L
    beam = launch(pull=d, angle=0.0, gravity=NO_GRAVITY)
    r = beam.result
    alpha = r.pull_force * L**2 / EI
    ref = elastica_tip_load(alpha)
    assert ref.tip_drop * L == pytest.approx(d, rel=5e-3)
    energy = EI / L * alpha * (math.sin(ref.tip_angle) - ref.tip_drop)
    assert r.stored_energy == pytest.approx(energy, rel=1e-2)
    assert r.pull_force > TIP_STIFFNESS * d  # the elastica stiffens under a dead load


# ---------------------------------------------------------------------------------- separation
@pytest.mark.parametrize("name", ["reference", "heavy", "rigid"])
def test_release_state_is_the_tip_node(request, name):
    launch_ = request.getfixturevalue(name)
    r, model, sep = launch_.result, launch_.model, launch_.release
    pos, vel = model.positions(sep), model.velocities(sep)
    np.testing.assert_array_equal(r.release_position, pos[-1])
    np.testing.assert_array_equal(r.release_velocity, vel[-1])
    assert r.release_time == pytest.approx(sep.time - launch_.hold.time, abs=1e-15)
    t, _ = tip_frame(pos)
    assert r.release_angle == pytest.approx(math.degrees(math.atan2(t[1], t[0])), abs=1e-12)
    times = [s.time for s in launch_.release_path]
    assert np.all(np.diff(times) > 0.0)
    assert times[0] == launch_.hold.time
    assert times[-1] == sep.time


def test_release_time_within_a_quarter_of_the_first_mode(reference):
    """The bird leaves after the hand has let go and before the beam could first straighten."""
    omega1 = cantilever_frequencies(1, L, EI, RHO_A)[0]
    quarter = 0.25 * 2.0 * math.pi / omega1
    r = reference.result
    assert DEFAULTS.release_duration < r.release_time < quarter + DEFAULTS.release_duration


def test_separation_is_the_first_sign_change_of_the_contact_force(reference):
    """Recomputed from energy differences: the tip pushes the bird at every stored state before
    separation, and at separation the force crosses zero from above."""
    model, sep = reference.model, reference.release
    m_b = DEFAULTS.bird_mass
    n_hold = contact_force(model, reference.hold, m_b)
    assert n_hold > 0.0
    for state in reference.release_path[:-1]:
        assert contact_force(model, state, m_b) > 0.0, state.time
    assert abs(contact_force(model, sep, m_b)) < 1e-4 * n_hold
    eps = 1e-4  # s: move the configuration along its velocity, back and forth
    back, ahead = sep.copy(), sep.copy()
    back.q = sep.q - eps * sep.v
    ahead.q = sep.q + eps * sep.v
    assert contact_force(model, back, m_b) > 1e-4 * n_hold
    assert contact_force(model, ahead, m_b) < -1e-4 * n_hold


# ---------------------------------------------------------------------------------- trends
def test_heavier_bird_takes_more_of_the_energy(reference, heavy):
    light, big = reference.result, heavy.result
    assert big.efficiency > light.efficiency
    for r in (light, big):
        assert 0.0 < r.efficiency <= 1.0
        assert r.bird_kinetic_energy + r.structure_kinetic_energy <= r.stored_energy + abs(
            r.energy["gravity_change"]
        )
    # with the default slow release both ride to near the straight (rest) shape
    rest = 90.0 + math.degrees(ANGLE)
    for r in (light, big):
        assert abs(r.release_angle - rest) < 10.0


def test_rigid_light_beam_efficiency_is_at_most_one(rigid):
    r = rigid.result
    assert r.status == "ok"
    assert 0.0 < r.efficiency <= 1.0


@pytest.mark.regression
def test_seed_numerics_lose_a_third_of_the_range_to_numerical_dissipation():
    """docs/accuracy.md: at its action (0.2 m, 20 degrees) the seed's implicit Euler at
    dt = 10 ms loses 30 % of the range of the default numerics (which are within 0.5 mm of
    converged references there). The cause is the scheme's dissipation: the seed's launch does
    not close its energy balance by a fifth of the stored energy, the default's does to 1e-5."""
    assert PRESETS["seed"].scheme == "implicit_euler" and PRESETS["seed"].dt == 0.01
    action = (0.2, math.radians(20.0))
    seed = BeamCatapult(PRESETS["seed"]).launch(*action)
    accurate = BeamCatapult(PRESETS["default"]).launch(*action)
    assert seed.status == accurate.status == "ok"
    assert seed.stored_energy == pytest.approx(accurate.stored_energy, rel=1e-9)  # same statics
    assert 1.0 - seed.range / accurate.range == pytest.approx(0.30, abs=0.03)
    assert -seed.energy["balance_error"] > 0.15 * seed.stored_energy
    assert abs(accurate.energy["balance_error"]) < 1e-5 * accurate.stored_energy


# ---------------------------------------------------------------------------------- input
@pytest.mark.parametrize(
    ("pull", "angle", "field"),
    [
        (-0.01, ANGLE, "pull"),
        (0.0, ANGLE, "pull"),  # as the Y scene: a pull of nothing launches nothing
        (math.nan, ANGLE, "pull"),
        (math.inf, ANGLE, "pull"),
        (PULL, math.radians(80.5), "angle"),
        (PULL, -0.01, "angle"),
        (PULL, math.nan, "angle"),
    ],
)
def test_bad_launch_input_raises_naming_the_field(pull, angle, field):
    with pytest.raises(ValueError, match=field):
        BeamCatapult().launch(pull, angle)


def test_bad_parameters_raise_naming_the_field():
    with pytest.raises(ValueError, match="foo"):
        BeamParams().with_values(foo=1)
    for bad in (0.0, -1.0, math.nan):
        with pytest.raises(ValueError, match="length"):
            BeamParams(length=bad)
        with pytest.raises(ValueError, match="length"):
            BeamParams().with_values(length=bad)


def elastica_peak_strain(pull: float, thickness: float) -> float:
    """Peak bending strain (h/2) theta'(0) / L of the elastica whose tip drop is ``pull``;
    theta'(0)^2 = 2 alpha sin theta_tip from the first integral."""
    alpha = brentq(lambda a: elastica_tip_load(a).tip_drop - pull / L, 0.5, 5.0, xtol=1e-8)
    tip_angle = elastica_tip_load(alpha).tip_angle
    return 0.5 * thickness * math.sqrt(2.0 * alpha * math.sin(tip_angle)) / L


def test_yield_warning_follows_the_peak_strain():
    """A 0.5 m pull strains the seed's 3.5 mm strip to only ~0.6 of its yield strain (no
    warning) and a 10 mm one to ~1.7 times it (warning); the warning switches on between 0.95
    and 1.05 of the elastica's critical thickness; a small pull never warns."""
    pull = 0.5
    per_metre = elastica_peak_strain(pull, 1.0)  # peak strain per metre of thickness
    yield_strain = SEED_STEEL.yield_strain
    critical = yield_strain / per_metre  # m, thickness at which the peak strain is the yield
    thin, thick = 0.0035, 0.01
    assert per_metre * thin < 0.8 * yield_strain and per_metre * thick > 1.2 * yield_strain

    for thickness in (thick, 1.05 * critical):
        r = launch(pull=pull, angle=0.0, thickness=thickness).result
        assert r.status == "ok"
        assert r.warnings and any("yield" in w for w in r.warnings), thickness
    for thickness in (thin, 0.95 * critical):
        r = launch(pull=pull, angle=0.0, thickness=thickness).result
        assert r.status == "ok" and r.warnings == [], thickness
    r = launch(pull=0.02, angle=0.0, thickness=thick).result
    assert r.status == "ok" and r.warnings == []


def test_zero_gravity_is_rejected_up_front():
    """A bird needs gravity to land: gravity = 0 fails when the parameters are built."""
    with pytest.raises(ValueError, match="gravity"):
        BeamParams(gravity=0.0)


# ---------------------------------------------------------------------------------- record
def test_result_json_round_trip(reference):
    r = reference.result
    data = json.loads(r.to_json())
    keys = {
        "range",
        "landing_point",
        "release_time",
        "release_position",
        "release_velocity",
        "launch_angle",
        "stored_energy",
        "bird_kinetic_energy",
        "efficiency",
        "status",
        "wall_time",
    }
    assert keys <= set(data)
    assert "trajectory" not in data
    assert data["status"] == "ok"
    assert data["wall_time"] > 0.0

    values = list(numbers_in(data))
    assert len(values) > 20
    assert all(math.isfinite(v) for v in values)
    assert data["range"] == r.range and data["landing_point"] == r.landing_point
    assert len(json.loads(r.to_json(trajectory=True))["trajectory"]) > 2
