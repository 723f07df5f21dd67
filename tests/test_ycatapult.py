"""The Y catapult (physics.scenes.ycatapult) against symmetry, statics and conservation laws.

References, all computed here: the mirror symmetry of the scene about the x-z plane; the pouch's
equilibrium under the hand, its weight and the two adjacent string edges, with tensions
E A (l / l0 - 1) from the edges' lengths; the energy balance rebuilt from the held and separation
states (kinetic and gravitational energy from lumped masses rho A l / 2 per edge plus the bird);
the lumped spring-and-mass launch of a rigid frame and a massless prestretched cable (string
energy E A (l - l0)^2 / l0 per half at the hold and at the straight chord); the vacuum parabola
from the reported release state; projectile kinematics R = v^2 sin(2 theta) / g for the seed's
inverse method.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from builders import COARSE

from catapult_cli.main import main
from physics.flight import Drag, fly
from physics.launch import numbers_in
from physics.scenes.ycatapult import (
    DEFAULT_PRESET,
    PAPER_ACTION,
    PRESETS,
    YCatapult,
    YParams,
    launch_direction,
    pull_from_backward_displacement,
)

ANGLE = PAPER_ACTION["angle"]
PULL = PAPER_ACTION["pull"]
# Small meshes keep the suite fast; accuracy against refined meshes is benchmarks/launch.py's job.
PAPER = PRESETS["paper"].with_values(**COARSE)
# The closed forms below (T = E A strain, E A (l - l0)^2 / 2 l0) are Hookean: the realistic band is
# checked with that law here and with the neo-Hookean law in test_neo_hookean_band_tension.
REALISTIC = PRESETS["realistic"].with_values(**COARSE, drag=False, string_law="hookean")
# Gravity must be positive for the bird to land; this small a gravity is negligible here.
NO_GRAVITY = 1e-9


def y_launch(params: YParams, pull=PULL, angle=ANGLE, yaw=0.0):
    return YCatapult(params).simulate(pull, angle, yaw)


def node_masses(launch_) -> np.ndarray:
    """Lumped masses (kg): half of every edge's rho A l (rest geometry) on each end node, plus
    the bird on the pouch."""
    model, p = launch_.model, launch_.model.network
    x0 = np.array(p.positions)
    m = np.zeros(len(x0))
    for rod in p.rods:
        rho_a = rod.material.density * rod.section.area
        for a, b in zip(rod.nodes[:-1], rod.nodes[1:], strict=True):
            half = 0.5 * rho_a * np.linalg.norm(x0[b] - x0[a])
            m[[a, b]] += half
    m[launch_.rig.pouch] += model.point_masses[launch_.rig.pouch]
    return m


def edge_inertias(launch_) -> np.ndarray:
    """Spin inertia rho (I1 + I2) l (kg m) of every edge, in the model's edge order; the clamp's
    ghost edge does not move."""
    model = launch_.model
    x0 = np.array(model.network.positions)
    inertia = np.zeros(model.n_edges)
    for rod in model.network.rods:
        lengths = np.linalg.norm(np.diff(x0[list(rod.nodes)], axis=0), axis=1)
        inertia[model.rod_edges[rod.index]] = rod.material.density * rod.section.polar * lengths
    return inertia


# ---------------------------------------------------------------------------------- fixtures
@pytest.fixture(scope="module")
def paper():
    return y_launch(PAPER)


@pytest.fixture(scope="module")
def garden():
    """The realistic garden catapult (a stiff fork and a latex band), in vacuum."""
    return y_launch(REALISTIC)


@pytest.fixture(scope="module")
def garden_newmark():
    return y_launch(REALISTIC.with_values(scheme="newmark"))


@pytest.fixture(scope="module")
def paper_cable():
    return y_launch(PAPER.with_values(string_model="cable"))


# ---------------------------------------------------------------------------------- setup
def test_presets_follow_table_one():
    p = PRESETS[DEFAULT_PRESET]
    assert DEFAULT_PRESET == "paper" and p == YParams()
    assert (p.frame_r_out, p.frame_r_in, p.string_radius) == (0.004, 0.003, 0.01)
    assert p.y_angle == pytest.approx(math.radians(80.0), abs=1e-15)
    assert p.catapult_height == pytest.approx(1.1, abs=1e-15)
    assert (p.stem_length, p.arm_length) == (0.5, 0.6)
    assert (p.frame_youngs_modulus, p.string_youngs_modulus, p.bird_mass) == (5e9, 5e6, 0.2)
    assert p.string_model == "rod"
    assert PAPER_ACTION["angle"] == pytest.approx(math.radians(45.0), abs=1e-15)
    # the seed's 30 mm back and 30 mm down is a pull of 30 sqrt(2) mm at 45 degrees
    assert pull_from_backward_displacement(0.03, ANGLE) == pytest.approx(0.03 * math.sqrt(2))
    r = PRESETS["realistic"]
    assert r.string_model == "cable" and r.drag and r.string_law == "neo_hookean"
    assert math.pi * r.string_radius**2 == pytest.approx(0.005 * 0.001, rel=1e-12)


def test_geometry_of_the_built_network():
    scene = YCatapult(PAPER)
    model, rig = scene.build()
    p = PAPER
    x = np.array(model.network.positions)
    stem, left, right = rig.frame
    half = 0.5 * p.y_angle
    np.testing.assert_allclose(x[stem.nodes[0]], [0.0, 0.0, 0.0], atol=1e-15)
    np.testing.assert_allclose(x[stem.nodes[-1]], [0.0, 0.0, p.stem_length], atol=1e-15)
    assert left.nodes[0] == right.nodes[0] == stem.nodes[-1]  # J1 is one shared node
    tip = [0.0, p.arm_length * math.sin(half), p.stem_length + p.arm_length * math.cos(half)]
    np.testing.assert_allclose(x[left.nodes[-1]], tip, atol=1e-15)
    np.testing.assert_allclose(x[right.nodes[-1]], np.array(tip) * [1, -1, 1], atol=1e-15)
    assert rig.string.nodes[0] == left.nodes[-1] and rig.string.nodes[-1] == right.nodes[-1]
    assert rig.string.nodes[len(rig.string.nodes) // 2] == rig.pouch
    np.testing.assert_allclose(x[rig.pouch], scene.pouch_rest(), atol=1e-15)
    assert model.point_masses == {rig.pouch: p.bird_mass}
    # prestretch: the string's rest lengths add up to the tip distance / (1 + prestretch)
    rest = model.rest_length[model.rod_edges[rig.string.index]]
    assert rest.sum() == pytest.approx(p.tip_spacing / (1.0 + p.prestretch), rel=1e-12)


def test_pull_target_and_hold():
    scene = YCatapult(PAPER)
    yaw = math.radians(20.0)
    target = scene.pull_target(PULL, ANGLE, yaw)
    direction = launch_direction(ANGLE, yaw)
    assert np.linalg.norm(direction) == pytest.approx(1.0, abs=1e-15)
    np.testing.assert_allclose(target, scene.pouch_rest() - PULL * direction, atol=1e-15)
    model, rig, held = scene.hold(PULL, ANGLE, yaw)
    np.testing.assert_allclose(model.positions(held.state)[rig.pouch], target, atol=1e-12)


# ---------------------------------------------------------------------------------- symmetry
@pytest.mark.parametrize("name", ["paper", "garden", "paper_cable"])
def test_zero_yaw_lands_on_the_centre_line(request, name):
    r = request.getfixturevalue(name).result
    assert r.status == "ok"
    assert abs(r.lateral) <= 1e-9
    assert abs(r.release_velocity[1]) <= 1e-9 and abs(r.release_position[1]) <= 1e-9


def test_yaw_mirrors():
    """Yawing left and right are mirror images; the bird goes the way it is aimed."""
    yaw = math.radians(10.0)
    left = YCatapult(REALISTIC).launch(PULL, ANGLE, yaw)
    right = YCatapult(REALISTIC).launch(PULL, ANGLE, -yaw)
    assert left.status == right.status == "ok"
    assert left.lateral > 0.1
    assert right.lateral == pytest.approx(-left.lateral, rel=1e-6)
    assert right.range == pytest.approx(left.range, rel=1e-6)
    assert left.release_angle == pytest.approx(-right.release_angle, rel=1e-6)


# ---------------------------------------------------------------------------------- statics
def test_hold_reaction_is_the_string_tension():
    """The hand holds the pouch against the two adjacent edges (tension T = E A strain, along
    each edge away from the pouch) and the weight of the pouch node: the reaction is
    m g z_hat - T1 u1 - T2 u2. With yaw 0 the tensions are equal, and the edges' pull has the
    size 2 T sin(half-angle), the half-angle being each edge's turn from a straight string."""
    p = REALISTIC
    model, rig, held = YCatapult(p).hold(PULL, ANGLE)
    x = model.positions(held.state)
    nodes = rig.string.nodes
    k = nodes.index(rig.pouch)
    edges = model.rod_edges[rig.string.index][[k - 1, k]]
    ea = p.string_youngs_modulus * math.pi * p.string_radius**2
    force = np.zeros(3)
    tensions = []
    for neighbour, edge in zip((nodes[k - 1], nodes[k + 1]), edges, strict=True):
        e = x[neighbour] - x[rig.pouch]
        length = float(np.linalg.norm(e))
        tension = ea * (length / model.rest_length[edge] - 1.0)
        tensions.append(tension)
        force += tension * e / length
    weight = np.array([0.0, 0.0, model.node_mass[rig.pouch] * p.gravity])
    reaction = held.reactions[model.node_dofs[rig.pouch]]
    np.testing.assert_allclose(reaction, weight - force, rtol=0, atol=1e-6 * np.linalg.norm(force))
    assert tensions[0] == pytest.approx(tensions[1], rel=1e-9)
    u = [x[nodes[k - 1]] - x[rig.pouch], x[nodes[k + 1]] - x[rig.pouch]]
    cos_between = float(u[0] @ u[1]) / float(np.linalg.norm(u[0]) * np.linalg.norm(u[1]))
    half_angle = 0.5 * (math.pi - math.acos(cos_between))  # each edge's turn from straight
    tension_sum = 2.0 * tensions[0] * math.sin(half_angle)
    assert np.linalg.norm(weight - reaction) == pytest.approx(tension_sum, rel=1e-6)
    result = YCatapult(p).launch(PULL, ANGLE)
    assert result.pull_force == pytest.approx(float(np.linalg.norm(reaction)), rel=1e-9)


def test_rigid_frame_stores_the_string_energy():
    """A rigid frame and a straight cable: each half stores E A (l - l0)^2 / (2 l0)."""
    p = REALISTIC.with_values(frame_youngs_modulus=1e15, string_density=1.0, gravity=NO_GRAVITY)
    stored = YCatapult(p).stored_energy(PULL, ANGLE)
    assert stored == pytest.approx(cable_energy(p, PULL), rel=1e-4)


def cable_energy(p: YParams, pull: float) -> float:
    """Energy (J) of a cable tied between the unloaded tips, its middle pulled by ``pull``
    perpendicular to the chord."""
    ea = p.string_youngs_modulus * math.pi * p.string_radius**2
    half = 0.5 * p.tip_spacing
    rest = half / (1.0 + p.prestretch)
    length = math.hypot(half, pull)
    return ea * (length - rest) ** 2 / rest


# ---------------------------------------------------------------------------------- energy
@pytest.mark.parametrize("name", ["paper", "garden", "garden_newmark", "paper_cable"])
def test_energy_balance_at_separation(request, name):
    """Energy-conserving schemes (implicit midpoint, Newmark): stored + gravity at the hold =
    kinetic + elastic + gravity at separation, within 1 % of the stored energy; rebuilt here."""
    launch_ = request.getfixturevalue(name)
    r, model, hold, sep = launch_.result, launch_.model, launch_.hold, launch_.release
    g = model.gravity
    masses = node_masses(launch_)
    vel = model.velocities(sep)
    kinetic = 0.5 * float(masses @ np.sum(vel * vel, axis=1))
    kinetic += 0.5 * float(edge_inertias(launch_) @ sep.v[model.edge_dofs] ** 2)
    gravity_hold = g * float(masses @ model.positions(hold)[:, 2])
    gravity_sep = g * float(masses @ model.positions(sep)[:, 2])
    e_hold, e_sep = model.energies(hold), model.energies(sep)
    elastic_hold = e_hold["stretch"] + e_hold["bend"] + e_hold["twist"]
    elastic_sep = e_sep["stretch"] + e_sep["bend"] + e_sep["twist"]
    assert kinetic == pytest.approx(e_sep["kinetic"], rel=1e-12)
    assert r.stored_energy == pytest.approx(elastic_hold, rel=1e-12)
    balance = (kinetic + elastic_sep + gravity_sep) - (elastic_hold + gravity_hold)
    assert abs(balance) <= 0.01 * r.stored_energy
    assert r.energy["balance_error"] == pytest.approx(balance, abs=1e-9 * r.stored_energy)
    assert r.energy["gravity_change"] == pytest.approx(gravity_sep - gravity_hold, rel=1e-9)

    v_bird = vel[launch_.rig.pouch]
    bird_ke = 0.5 * model.point_masses[launch_.rig.pouch] * float(v_bird @ v_bird)
    assert r.bird_kinetic_energy == pytest.approx(bird_ke, rel=1e-12)
    assert r.structure_kinetic_energy == pytest.approx(kinetic - bird_ke, rel=1e-9)
    assert r.energy["frame_kinetic"] + r.energy["string_kinetic"] == pytest.approx(
        r.structure_kinetic_energy, rel=1e-12
    )
    assert r.energy["frame_stored"] + r.energy["string_stored"] == pytest.approx(
        r.stored_energy, rel=1e-12
    )
    assert min(r.energy["frame_stored"], r.energy["string_stored"]) >= 0.0
    assert r.efficiency == pytest.approx(bird_ke / r.stored_energy, rel=1e-12)
    assert r.energy["seed_bird_kinetic"] == r.stored_energy
    assert r.energy["seed_excess"] == pytest.approx(r.stored_energy - bird_ke, rel=1e-12)


def test_implicit_euler_dissipates():
    r = y_launch(REALISTIC.with_values(scheme="implicit_euler")).result
    assert r.status == "ok"
    assert r.energy["balance_error"] < 0.0


def test_energy_split_between_frame_and_string(paper, paper_cable, garden):
    """A cable has no joint springs: the split is by edge and the frame's share is its bending.
    The paper's frame is much softer than its string and holds most of the energy; the garden
    catapult's stiff fork holds little of it."""
    for launch_ in (paper_cable, garden):
        model, rig = launch_.model, launch_.rig
        e = model.energies(launch_.hold)
        string_edges = model.rod_edges[rig.string.index]
        assert launch_.result.energy["frame_stored"] == pytest.approx(
            e["bend"]
            + e["twist"]
            + e["stretch"]
            - string_stretch(model, launch_.hold, string_edges),
            rel=1e-9,
        )
    assert paper.result.energy["frame_stored"] > 0.5 * paper.result.stored_energy
    assert garden.result.energy["frame_stored"] < 0.1 * garden.result.stored_energy


def string_stretch(model, state, edges) -> float:
    """E A (l - l0)^2 / (2 l0) of taut edges (tension only)."""
    x = model.positions(state)
    total = 0.0
    for j in edges:
        a, b = model.edge_nodes[j]
        length = float(np.linalg.norm(x[b] - x[a]))
        stretch = max(length - model.rest_length[j], 0.0)
        total += 0.5 * model.axial_stiffness[j] * stretch**2 / model.rest_length[j]
    return total


@pytest.mark.parametrize("angle_deg", [30.0, 45.0])
def test_rigid_frame_massless_string_is_a_spring_and_mass(angle_deg):
    """Rigid frame, massless prestretched cable, no gravity: the string pulls the pouch straight
    towards the chord's midpoint (the two halves are equally long), the bird leaves as it passes
    it and keeps everything but the prestretch energy: m v^2 / 2 = E(hold) - E(straight)."""
    p = REALISTIC.with_values(frame_youngs_modulus=1e15, string_density=1.0, gravity=NO_GRAVITY)
    angle = math.radians(angle_deg)
    r = YCatapult(p).launch(PULL, angle)
    assert r.status == "ok"
    prestretch_energy = cable_energy(p, 0.0)
    speed = math.sqrt(2.0 * (cable_energy(p, PULL) - prestretch_energy) / p.bird_mass)
    assert np.linalg.norm(r.release_velocity) == pytest.approx(speed, rel=5e-3)
    np.testing.assert_allclose(
        np.array(r.release_velocity) / speed, launch_direction(angle), atol=5e-3
    )
    np.testing.assert_allclose(r.release_position, YCatapult(p).pouch_rest(), atol=2e-3)


# ---------------------------------------------------------------------------------- flight
@pytest.mark.parametrize("name", ["paper", "garden"])
def test_landing_is_the_vacuum_parabola_from_the_release_state(request, name):
    launch_ = request.getfixturevalue(name)
    r = launch_.result
    (x0, y0, z0), (vx, vy, vz) = r.release_position, r.release_velocity
    np.testing.assert_array_equal(
        r.release_position, launch_.model.positions(launch_.release)[launch_.rig.pouch]
    )
    g = launch_.model.gravity
    tf = (vz + math.sqrt(vz * vz + 2.0 * g * z0)) / g
    assert r.time_of_flight == pytest.approx(tf, rel=1e-12)
    assert r.range == pytest.approx(x0 + vx * tf, abs=1e-9)
    assert r.lateral == pytest.approx(y0 + vy * tf, abs=1e-9)
    assert r.landing_point[2] == pytest.approx(0.0, abs=1e-12)
    assert r.launch_angle == pytest.approx(math.degrees(math.atan2(vz, math.hypot(vx, vy))))


def test_drag_shortens_the_flight(garden):
    r = YCatapult(REALISTIC.with_values(drag=True)).launch(PULL, ANGLE)
    assert r.status == "ok"
    assert r.release_velocity == pytest.approx(garden.result.release_velocity, rel=1e-12)
    assert 0.0 < r.range < garden.result.range


def test_wind_acts_on_the_flight_alone(garden):
    """The wind leaves the release as it is; its flight is the drag flight in that wind (a tail
    wind carries the bird further, a cross wind sideways)."""
    still = YCatapult(REALISTIC.with_values(drag=True)).launch(PULL, ANGLE)
    params = REALISTIC.with_values(drag=True, wind=(3.0, -2.0, 0.0))
    r = YCatapult(params).launch(PULL, ANGLE)
    assert r.status == "ok"
    assert r.release_velocity == pytest.approx(still.release_velocity, rel=1e-12)
    drag = Drag(params.drag_coefficient, params.bird_diameter, params.air_density, params.wind)
    flight = fly(r.release_position, r.release_velocity, mass=params.bird_mass, drag=drag)
    assert r.range == pytest.approx(flight.landing_point[0], abs=1e-12)
    assert r.lateral == pytest.approx(flight.landing_point[1], abs=1e-12)
    assert r.range > still.range and r.lateral < still.lateral - 0.01


def test_garden_catapult_launches_forwards(garden):
    r = garden.result
    assert r.range > 10.0
    assert 0.8 < r.efficiency < 1.0
    assert r.launch_angle == pytest.approx(45.0, abs=5.0)


# ---------------------------------------------------------------------------------- input
@pytest.mark.parametrize(
    ("pull", "angle", "yaw", "field"),
    [
        (-0.01, ANGLE, 0.0, "pull"),
        (0.0, ANGLE, 0.0, "pull"),
        (math.nan, ANGLE, 0.0, "pull"),
        (math.inf, ANGLE, 0.0, "pull"),
        (PULL, math.nan, 0.0, "angle"),
        (PULL, math.radians(81.0), 0.0, "angle"),
        (PULL, ANGLE, math.nan, "yaw"),
        (PULL, ANGLE, math.radians(61.0), "yaw"),
        (1.05, math.radians(80.0), 0.0, "ground"),
    ],
)
def test_bad_launch_input_raises_naming_the_field(pull, angle, yaw, field):
    with pytest.raises(ValueError, match=field):
        YCatapult(PAPER).launch(pull, angle, yaw)


@pytest.mark.parametrize(
    ("changes", "field"),
    [
        ({"y_angle": 0.0}, "y_angle"),
        ({"y_angle": math.pi}, "y_angle"),
        ({"y_angle": math.radians(200.0)}, "y_angle"),
        ({"y_angle": math.nan}, "y_angle"),
        ({"frame_r_in": 0.004}, "frame_r_in"),
        ({"frame_r_in": 0.005}, "frame_r_in"),
        ({"frame_r_in": -0.001}, "frame_r_in"),
        ({"frame_r_out": math.nan}, "frame_r_out"),
        ({"string_radius": 0.0}, "string_radius"),
        ({"bird_mass": -0.1}, "bird_mass"),
        ({"gravity": 0.0}, "gravity"),
        ({"string_nodes": 10}, "string_nodes"),
        ({"arm_nodes": 2}, "arm_nodes"),
        ({"string_model": "spring"}, "string_model"),
        ({"string_model": "cable", "prestretch": 0.0}, "prestretch"),
        ({"prestretch": -0.01}, "prestretch"),
        ({"scheme": "rk4"}, "scheme"),
        ({"dt": 0.0}, "dt"),
        ({"drag": "yes"}, "drag"),
        ({"foo": 1.0}, "foo"),
        ({"drag": True, "wind": (1.0, 0.0, 0.5)}, "wind must be horizontal"),
        ({"drag": True, "wind": (math.inf, 0.0, 0.0)}, "wind"),
        ({"drag": True, "wind": (1.0, 0.0)}, "wind"),
        ({"wind": (0.0, 2.0, 0.0)}, "wind .* needs drag=True"),
    ],
)
def test_bad_parameters_raise_naming_the_field(changes, field):
    with pytest.raises(ValueError, match=field):
        YParams().with_values(**changes)


def test_cli_rejects_an_unknown_setting(capsys):
    with pytest.raises(SystemExit) as exit_:
        main(["launch", "--scene", "y", "--pull", "0.3", "--angle", "45", "--set", "foo=1"])
    assert exit_.value.code == 2
    assert "foo" in capsys.readouterr().err


# ---------------------------------------------------------------------------------- hard cases
@pytest.mark.parametrize(
    "changes",
    [
        {"y_angle": math.radians(20.0)},
        {"y_angle": math.radians(150.0)},
        {"frame_youngs_modulus": 5e12},
        {"frame_youngs_modulus": 5e7, "string_model": "cable"},
        {"string_youngs_modulus": 5e9, "string_model": "cable"},
        {"string_youngs_modulus": 5e3},
        {"bird_mass": 1e-3},
        {"bird_mass": 2.0},
    ],
)
def test_hard_cases_converge_or_fail_cleanly(changes):
    r = YCatapult(PAPER.with_values(**changes)).launch(PULL, ANGLE)
    assert r.status in ("ok", "failed", "no_release")
    if r.status != "ok":
        assert r.message
    data = r.to_dict(trajectory=True)
    assert all(math.isfinite(v) for v in numbers_in(data))
    json.dumps(data, allow_nan=False)


def test_a_string_that_cannot_lift_the_bird_is_flagged():
    """A 2 kg bird on the paper's soft frame falls as soon as it is let go."""
    r = YCatapult(PAPER.with_values(bird_mass=2.0)).launch(PULL, ANGLE)
    assert r.status == "ok"
    assert any("cannot carry the bird" in w for w in r.warnings)
    assert r.efficiency < 1e-6


# ---------------------------------------------------------------------------------- record
def test_result_json_round_trip(garden):
    r = garden.result
    data = json.loads(r.to_json())
    assert data["scene"] == "y" and data["status"] == "ok"
    assert "trajectory" not in data
    assert {"frame_stored", "string_stored", "string_kinetic", "balance_error"} <= set(
        data["energy"]
    )
    assert all(math.isfinite(v) for v in numbers_in(data))
    again = type(r).from_dict(json.loads(r.to_json(trajectory=True)))
    assert again == r
    shown = repr(r)  # the headline numbers with units, not the trajectory
    assert f"range={r.range:.4g} m" in shown and " deg" in shown and " J" in shown
    assert len(shown) < 300


def test_cli_launch_json_plot_and_animation(tmp_path, capsys):
    plot, gif = tmp_path / "y.png", tmp_path / "y.gif"
    args = ["launch", "--scene", "y", "--preset", "realistic", "--pull", "0.2", "--angle", "40"]
    args += ["--yaw", "5", "--json", "--plot", str(plot), "--animate", str(gif)]
    args += ["--set", "stem_nodes=5", "--set", "drag=false"]
    assert main(args) == 0
    data = json.loads(capsys.readouterr().out)
    assert data["scene"] == "y" and data["lateral"] > 0.0
    assert plot.stat().st_size > 0 and gif.stat().st_size > 0
    assert gif.read_bytes()[:6] in (b"GIF87a", b"GIF89a")


def test_neo_hookean_band_tension_matches_the_uniaxial_law():
    """With the neo-Hookean band, the pull's reaction at the pouch is the vector sum of the two
    adjacent edges' tensions T = (E A / 3) (lam - 1 / lam^2) (uniaxial incompressible
    neo-Hookean), plus the weight the hand holds: same geometry check as the Hookean case."""
    params = REALISTIC.with_values(string_law="neo_hookean", gravity=NO_GRAVITY)
    model, rig, held = YCatapult(params).hold(0.2, ANGLE)
    edges = model.rod_edges[rig.string.index]
    x = held.state.q[model.node_dofs]
    pouch = rig.pouch
    ea = params.string_youngs_modulus * math.pi * params.string_radius**2
    total = np.zeros(3)
    for j in edges:
        a, b = model.edge_nodes[j]
        if pouch not in (a, b):
            continue
        vec = x[b] - x[a] if a == pouch else x[a] - x[b]
        length = float(np.linalg.norm(vec))
        lam = length / model.rest_length[j]
        tension = ea / 3.0 * (lam - 1.0 / lam**2)
        total += tension * vec / length
    reaction = held.reactions[model.node_dofs[pouch]]
    np.testing.assert_allclose(-reaction, total, atol=1e-6 * np.linalg.norm(total))


def test_a_drag_limited_flight_lands(capsys):
    # A 1 mg bird is stopped by the air within centimetres and falls at its terminal velocity
    # (0.26 m/s), far longer than its vacuum flight would last.
    argv = ["launch", "--scene", "y", "--preset", "realistic", "--pull", "0.03", "--angle", "0"]
    assert main([*argv, "--set", "bird_mass=1e-6", "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert data["status"] == "ok" and data["time_of_flight"] > 2.0


def test_a_failed_flight_is_a_failed_launch_in_scenes_and_envs(monkeypatch):
    import gymnasium as gym

    import catapult_env  # noqa: F401
    from physics.errors import SolverError
    from physics.scenes import beam, ycatapult

    def failing_flight(*args, **kwargs):
        raise SolverError("drag flight did not reach the ground")

    monkeypatch.setattr(ycatapult, "fly", failing_flight)
    monkeypatch.setattr(beam, "fly", failing_flight)
    result = YCatapult(REALISTIC).launch(0.2, math.radians(30.0))
    assert result.status == "failed" and result.message.startswith("flight:")
    assert result.landing_point is None
    seed_beam = beam.BeamCatapult(beam.PRESETS["seed"])
    assert seed_beam.launch(0.2, math.radians(20.0)).status == "failed"
    # Parameters of its own, so that no grid of launches is cached: its check launches fail.
    overrides = {**COARSE, "max_time": 0.9}
    with pytest.warns(UserWarning, match="taken as given"):
        env = gym.make("YCatapult-v0", overrides=overrides, target_range=(1.0, 20.0))
    env.reset(seed=0)
    *_, info = env.step(np.zeros(2, dtype=np.float32))
    assert info["failed"] is True and "flight" in info["message"]
    monkeypatch.setattr(env.unwrapped._scene, "simulate", failing_flight)
    env.reset(seed=0)
    *_, info = env.step(np.zeros(2, dtype=np.float32))
    assert info["failed"] is True and info["message"].startswith("SolverError")


def test_the_hold_does_not_depend_on_the_pull_steps():
    """A soft frame has more than one equilibrium for a pull: the load stepping must follow
    the one reached continuously from rest, whatever its number of steps (the paper preset at
    30 degree arms jumped to another with 5 steps and stored 60 % more)."""
    params = PRESETS["paper"].with_values(y_angle=math.radians(30))
    energies = []
    for steps in (5, 40):
        scene = YCatapult(params.with_values(pull_increments=steps))
        model, _, held = scene.hold(0.3, math.radians(45))
        energies.append(model.elastic_energy(held.state))
    assert energies[0] == pytest.approx(energies[1], rel=1e-6)
