"""Static equilibria of the rod engine against beam theory and exact balance laws.

Every reference here is independent of the engine: closed forms from ``references.py`` (Euler-
Bernoulli, the elastica, Castigliano for the Y frame), continuum solutions written out in the
test (uniform torsion, pure bending), global equilibrium of the reactions, or the invariance of
the elastic energy under rigid motions.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from builders import STRIP, L, cantilever
from references import (
    eb_self_weight_deflection,
    eb_tip_load_deflection,
    eb_tip_load_slope,
    elastica_tip_load,
    y_frame_out_of_plane_tip_deflection,
)
from scipy.spatial.transform import Rotation

from physics import (
    HollowCircle,
    Loads,
    Model,
    NewtonOptions,
    Rectangle,
    RodNetwork,
    RodState,
    SolidCircle,
    solve_static,
)
from physics.materials import SEED_STEEL, STEEL

EI_STRIP = SEED_STEEL.youngs_modulus * STRIP.I1  # N m^2
TIGHT = NewtonOptions(rtol=1e-12, xtol=1e-12)  # keep Newton error far below discretisation error


def down(model, force):
    """A vertical force (N, positive down) as a force vector of the model's dimension."""
    f = np.zeros(model.dim)
    f[-1] = -force
    return f


def tip_load(model, rod, force, increments=1, options=TIGHT):
    """Equilibrium under a downward dead tip load (N)."""
    loads = Loads(forces={rod.nodes[-1]: down(model, force)})
    return solve_static(model, loads=loads, increments=increments, options=options)


def tip_slope(model, rod, state):
    """Tangent angle below horizontal (rad) of the rod's last edge."""
    t = state.tangents[model.rod_edges[rod.index][-1]]
    return math.atan2(-t[-1], t[0])


def rel(value, reference):
    return abs(value / reference - 1.0)


# ---------------------------------------------------------------- 1. small-deflection cantilever
SMALL = 1e-4  # P L^2 / EI: tip slope 5e-5 rad, geometric nonlinearity ~1e-9


@pytest.fixture(scope="module")
def planar_tip():
    model, rod = cantilever(50)
    return model, rod, tip_load(model, rod, SMALL * EI_STRIP / L**2)


@pytest.fixture(scope="module")
def spatial_tip():
    model, rod = cantilever(50, planar=False)
    return model, rod, tip_load(model, rod, SMALL * EI_STRIP / L**2)


def test_tip_load_deflection_matches_euler_bernoulli(planar_tip):
    """Planar, 50 nodes: tip deflection within 0.5 % of P L^3 / (3 EI)."""
    model, rod, res = planar_tip
    drop = -model.positions(res.state)[rod.nodes[-1], 2]
    assert rel(drop, eb_tip_load_deflection(SMALL * EI_STRIP, L, EI_STRIP)) < 5e-3


def test_tip_load_slope_matches_euler_bernoulli(planar_tip):
    """Planar, 50 nodes: slope of the last edge within 0.5 % of P L^2 / (2 EI)."""
    model, rod, res = planar_tip
    slope = tip_slope(model, rod, res.state)
    assert rel(slope, eb_tip_load_slope(SMALL * EI_STRIP, L, EI_STRIP)) < 5e-3


def test_tip_load_3d_matches_euler_bernoulli(spatial_tip):
    """3-D (thickness along z), 50 nodes: tip deflection and slope within 0.5 % of EB."""
    model, rod, res = spatial_tip
    drop = -model.positions(res.state)[rod.nodes[-1], 2]
    P = SMALL * EI_STRIP
    assert rel(drop, eb_tip_load_deflection(P, L, EI_STRIP)) < 5e-3
    assert rel(tip_slope(model, rod, res.state), eb_tip_load_slope(P, L, EI_STRIP)) < 5e-3


def test_tip_load_3d_agrees_with_planar(planar_tip, spatial_tip):
    """The 3-D and planar models give the same displacement field and tip slope (1e-6 rel.)."""
    m2, rod2, res2 = planar_tip
    m3, rod3, res3 = spatial_tip
    u2 = m2.positions(res2.state) - m2.positions(m2.rest_state())
    u3 = m3.positions(res3.state) - m3.positions(m3.rest_state())
    assert np.max(np.abs(u3 - u2)) < 1e-6 * np.max(np.abs(u2))
    assert rel(tip_slope(m3, rod3, res3.state), tip_slope(m2, rod2, res2.state)) < 1e-6


def test_self_weight_deflection_matches_euler_bernoulli():
    """Planar, 50 nodes, gravity scaled by 1e-3 (tip drop 4.5e-5 L, linear): tip deflection
    within 0.5 % of q L^4 / (8 EI) with q = rho A g."""
    g = 9.80665e-3
    model, rod = cantilever(50, gravity=g)
    res = solve_static(model, options=TIGHT)
    drop = -model.positions(res.state)[rod.nodes[-1], 2]
    q = SEED_STEEL.density * STRIP.area * g
    assert rel(drop, eb_self_weight_deflection(q, L, EI_STRIP)) < 5e-3


# ---------------------------------------------------------------- 2. large-deflection cantilever
@pytest.fixture(scope="module")
def planar_cantilever():
    return cantilever(50)


@pytest.mark.parametrize("load", [1.0, 2.0, 5.0, 10.0])
def test_large_deflection_matches_elastica(planar_cantilever, load):
    """Planar, 50 nodes, dead tip load P L^2/EI = load: tip drop and tip angle (last edge)
    within 0.5 % of the inextensible elastica (axial strain P/EA < 1e-5 is negligible)."""
    model, rod = planar_cantilever
    res = tip_load(
        model,
        rod,
        load * EI_STRIP / L**2,
        increments=math.ceil(10 * math.sqrt(load)),
        options=NewtonOptions(),
    )
    ref = elastica_tip_load(load)
    drop = -model.positions(res.state)[rod.nodes[-1], 2] / L
    assert rel(drop, ref.tip_drop) < 5e-3
    assert rel(tip_slope(model, rod, res.state), ref.tip_angle) < 5e-3


# ---------------------------------------------------------------- 3. spatial convergence
def test_tip_load_converges_at_second_order():
    """Tip-deflection error against EB (P L^2/EI = 1e-4) at 10, 20, 40 nodes: the observed
    orders log2(e_N / e_2N) lie in [1.7, 2.3].

    (Against the elastica at P L^2/EI = 2 the 10 -> 20 order is 2.5: not yet asymptotic.)
    """
    P = SMALL * EI_STRIP / L**2
    errors = []
    for n in (10, 20, 40):
        model, rod = cantilever(n)
        drop = -model.positions(tip_load(model, rod, P).state)[rod.nodes[-1], 2]
        errors.append(abs(drop / eb_tip_load_deflection(P, L, EI_STRIP) - 1.0))
    orders = np.log2(np.array(errors[:-1]) / np.array(errors[1:]))
    assert np.all((orders > 1.7) & (orders < 2.3)), (errors, orders)


# ---------------------------------------------------------------- 4. uniform torsion
def test_end_torque_twists_by_t_span_over_gj():
    """3-D solid circle, 21 nodes, clamped at its start, torque T on the last edge: the last
    edge's twist angle is T l_span / (GJ) within 0.5 %, and no node moves (< 1e-9 m).

    Continuum: theta(s) = T s / (GJ), s from the clamped end. The twist DOF of an edge is the
    rotation of its material frame, sampled at the edge's midpoint, so the last edge sits at
    s = L - l/2. The discretisation agrees: the ghost edge behind the clamp has its twist fixed at
    zero and the clamp stencil (ghost edge, first edge) counts only the half of its Voronoi cell
    inside the rod, a spring GJ / (l/2); in series with the n_e - 1 interior springs GJ / l the
    compliance is (n_e - 1/2) l / GJ = (L - l/2) / GJ. So l_span = L - l/2, from the clamped node
    to the last edge's midpoint. (The ghost edge's midpoint would give L and the first edge's
    midpoint L - l; both are off by 2.5 % at l = L/20, so the test tells them apart.)
    """
    n = 21
    sec = SolidCircle(radius=0.005)
    net = RodNetwork(planar=False)
    rod = net.add_rod(
        section=sec, material=STEEL, start=[0.0, 0.0, 0.0], end=[L, 0.0, 0.0], n_nodes=n
    )
    net.clamp(rod, end="start")
    model = Model(net, gravity=0.0)
    gj = STEEL.shear_modulus * sec.J
    torque = 0.01 * gj / L  # 0.01 rad of twist, 1/100 of Greenhill's buckling torque
    last = int(model.rod_edges[rod.index][-1])
    res = solve_static(model, loads=Loads(torques={last: torque}), options=TIGHT)
    l_span = L - 0.5 * L / (n - 1)
    assert rel(model.twist_angles(res.state)[last], torque * l_span / gj) < 5e-3
    moved = model.positions(res.state) - model.positions(model.rest_state())
    assert np.max(np.abs(moved)) < 1e-9


# ---------------------------------------------------------------- 5. ring under an end moment
RING_NODES = 100


@pytest.fixture(scope="module")
def ring():
    net = RodNetwork(planar=True)
    rod = net.add_rod(
        section=STRIP, material=SEED_STEEL, start=[0.0, 0.0], end=[L, 0.0], n_nodes=RING_NODES
    )
    net.clamp(rod, end="start")
    model = Model(net, gravity=0.0)
    last = int(model.rod_edges[rod.index][-1])
    moment = 2.0 * math.pi * EI_STRIP / L
    res = solve_static(model, loads=Loads(end_moments={last: moment}), increments=20)
    return model, rod, last, res.state


def test_ring_tip_returns_to_clamp(ring):
    """End moment 2 pi EI / L bends the rod into a full circle: the tip meets the clamp
    (distance < 1 % of L)."""
    model, rod, _, state = ring
    x = model.positions(state)
    assert np.linalg.norm(x[rod.nodes[-1]] - x[rod.nodes[0]]) < 1e-2 * L


def test_ring_nodes_lie_on_the_circle(ring):
    """Every node is within 1 % of R = L / (2 pi) from the centre (0, R) of pure bending."""
    model, _, _, state = ring
    x = model.positions(state)
    radius = L / (2.0 * math.pi)
    distance = np.hypot(x[:, 0], x[:, 2] - radius)
    assert np.max(np.abs(distance / radius - 1.0)) < 1e-2


def test_ring_end_tangent_turns_full_circle(ring):
    """The last edge's unwrapped angle is 2 pi within 1 %; sharper, it is M s / EI at the
    edge's midpoint s = L - l/2 within 0.5 %.

    The edge angle samples the tangent at the edge midpoint, so it falls short of 2 pi by
    pi l / L: 0.5 % at 100 nodes but 1.0 % at 50 (with the O(l^2) curvature error the 50-node
    rod is 1.55 % short), hence 100 nodes here.
    """
    _, _, last, state = ring
    angle = state.edge_angles[last]
    assert rel(angle, 2.0 * math.pi) < 1e-2
    l_edge = L / (RING_NODES - 1)
    assert rel(angle, 2.0 * math.pi * (L - 0.5 * l_edge) / L) < 5e-3


# ---------------------------------------------------------------- 6. Y joint
Y_STEM, Y_ARM, Y_ANGLE = 1.0, 0.75, math.radians(80.0)  # m, m, rad between the arms
Y_SECTION = HollowCircle(r_out=0.02, r_in=0.018)
Y_EI = STEEL.youngs_modulus * Y_SECTION.I1
Y_GJ = STEEL.shear_modulus * Y_SECTION.J
Y_FORCE = 1e-4 * Y_EI / (Y_STEM + Y_ARM) ** 2  # tip deflection 5e-5 m: linear


def y_frame(m1_hint):
    """The planar Y in the x-z plane: stem (26 nodes) clamped at the origin, two arms (20 nodes
    each) at +-40 deg from vertical; returns (model, loaded arm)."""
    net = RodNetwork(planar=False)
    joint = net.add_joint([0.0, 0.0, Y_STEM])
    kw = {"section": Y_SECTION, "material": STEEL, "m1_hint": m1_hint}
    stem = net.add_rod(start=[0.0, 0.0, 0.0], end=joint, n_nodes=26, **kw)
    half = 0.5 * Y_ANGLE
    tips = [[s * Y_ARM * math.sin(half), 0.0, Y_STEM + Y_ARM * math.cos(half)] for s in (1, -1)]
    arm = net.add_rod(start=joint, end=tips[0], n_nodes=20, **kw)
    net.add_rod(start=joint, end=tips[1], n_nodes=20, **kw)
    net.clamp(stem, end="start")
    return Model(net, gravity=0.0), arm


@pytest.fixture(scope="module")
def y_model():
    # m1 = +y on every edge: the rods' frames agree at the joint
    return y_frame([0.0, 1.0, 0.0])


def in_plane_tip_response(model, arm):
    """Positions (rest, loaded) and twists under a force at the arm tip normal to the arm."""
    half = 0.5 * Y_ANGLE
    force = Y_FORCE * np.array([math.cos(half), 0.0, -math.sin(half)])
    res = solve_static(model, loads=Loads(forces={arm.nodes[-1]: force}))
    rest = model.positions(model.rest_state())
    return rest, model.positions(res.state), model.twist_angles(res.state)


def test_y_joint_out_of_plane_tip_deflection(y_model):
    """Out-of-plane force F at an arm tip: deflection along y within 0.2 % of Castigliano
    (bending of arm and stem, torsion of the stem) at 26/20 nodes. The joint's second-order
    convergence against frame theory is checked in ``test_joints.py``."""
    model, arm = y_model
    res = solve_static(model, loads=Loads(forces={arm.nodes[-1]: np.array([0.0, Y_FORCE, 0.0])}))
    deflection = model.positions(res.state)[arm.nodes[-1], 1]
    ref = y_frame_out_of_plane_tip_deflection(Y_STEM, Y_ARM, Y_ANGLE, Y_EI, Y_GJ, Y_FORCE)
    assert rel(deflection, ref) < 2e-3


def test_y_joint_rest_jacobian_is_positive_definite(y_model):
    """At rest (gravity 0) the Jacobian on the free DOFs is symmetric and its smallest
    eigenvalue exceeds 1e-8 times its largest: no mechanism, no spurious instability."""
    model, _ = y_model
    state = model.rest_state()
    jac = model.new_jacobian()
    model.assemble(state.q, state, jacobian=jac)
    free = ~model.fixed
    k = jac.to_dense()[np.ix_(free, free)]
    assert np.max(np.abs(k - k.T)) < 1e-12 * np.max(np.abs(k))
    eig = np.linalg.eigvalsh(0.5 * (k + k.T))
    assert eig[0] > 1e-8 * eig[-1]


def test_y_joint_in_plane_load_stays_in_plane(y_model):
    """An in-plane force at an arm tip moves the frame in its plane only: |y| < 1e-12 m and
    twists < 1e-12 rad, while the in-plane displacement is of order 1e-5 m (mirror symmetry)."""
    rest, loaded, twist = in_plane_tip_response(*y_model)
    assert np.max(np.abs(loaded[:, 1])) < 1e-12
    assert np.max(np.abs(twist)) < 1e-12
    assert np.max(np.abs(loaded - rest)) > 1e-5


def test_y_joint_in_plane_load_stays_in_plane_default_frames():
    """Same as above with the default directors (no m1_hint): a circular section has no
    preferred direction, so the response must not depend on them."""
    rest, loaded, _ = in_plane_tip_response(*y_frame(None))
    assert np.max(np.abs(loaded[:, 1])) < 1e-12


# ---------------------------------------------------------------- 7. reactions


@pytest.fixture(scope="module")
def reaction_case():
    """Planar 50-node cantilever, P L^2/EI = 2 (x_tip well below L): the clamp node and its
    ghost node, with their positions and reactions."""
    model, rod = cantilever(50)
    load = 2.0 * EI_STRIP / L**2
    res = tip_load(model, rod, load, increments=15, options=NewtonOptions())
    x = model.positions(res.state, include_ghosts=True)[:, [0, 2]]
    clamp = [rod.nodes[0], model.ghost_nodes[0]]
    forces = np.array([res.reactions[model.node_dofs[n]] for n in clamp])
    return load, x[rod.nodes[-1]], x[clamp] - x[rod.nodes[0]], forces


def test_clamp_reactions_balance_the_tip_load(reaction_case):
    """Reactions at the clamp node plus its ghost node sum to the load: vertical +P within
    1e-8 relative, horizontal zero (global force balance)."""
    load, _, _, forces = reaction_case
    total = forces.sum(axis=0)
    assert abs(total[1] - load) < 1e-8 * load
    assert abs(total[0]) < 1e-8 * load


def test_clamp_reaction_moment_balances_the_load(reaction_case):
    """Moment of the reactions about the clamp point (counter-clockwise in x-z) equals
    P x_tip within 0.1 % (global moment balance in the deformed shape)."""
    load, tip, arms, forces = reaction_case
    moment = np.sum(arms[:, 0] * forces[:, 1] - arms[:, 1] * forces[:, 0])
    assert rel(moment, load * tip[0]) < 1e-3


# ---------------------------------------------------------------- 8. rigid-body invariance
def elastic(model, state):
    e = model.energies(state)
    return np.array([e["stretch"], e["bend"], e["twist"]])


def deformed_free_rod(planar, rng):
    """A free 5-node rod with a random curved rest shape, and a random deformation of it."""
    dim = 2 if planar else 3
    net = RodNetwork(planar=planar)
    points = np.cumsum(rng.normal(scale=0.1, size=(5, dim)), axis=0)
    net.add_rod(section=Rectangle(width=0.02, thickness=0.005), material=STEEL, points=points)
    model = Model(net, gravity=0.0)
    rest = model.rest_state()
    q = rest.q.copy()
    q[model.node_dofs] += rng.normal(scale=1e-3, size=(5, dim))
    if not planar:
        q[model.edge_dofs] += rng.normal(scale=0.3, size=model.n_edges)
    ev = model.frames_at(q, rest)
    state = RodState(
        0.0, q, np.zeros_like(q), ev.tangents, ev.directors, ev.ref_twist, ev.edge_angles
    )
    return model, state


def moved(model, state, rotation, shift):
    """``state`` rotated by the matrix ``rotation`` and translated by ``shift``."""
    out = state.copy()
    x = state.q[model.node_dofs] @ rotation.T + shift
    out.q[model.node_dofs] = x
    e = x[model.edge_nodes[:, 1]] - x[model.edge_nodes[:, 0]]
    out.tangents = e / np.linalg.norm(e, axis=1)[:, None]
    if not model.planar:
        out.directors = state.directors @ rotation.T
    return out


def test_elastic_energy_is_invariant_under_rigid_motion_3d():
    """Stretch, bend and twist energies of a randomly deformed free 3-D rod are unchanged
    (1e-10 relative) by a random rotation plus translation."""
    rng = np.random.default_rng(20240611)
    model, state = deformed_free_rod(False, rng)
    rotation = Rotation.random(random_state=rng).as_matrix()
    before = elastic(model, state)
    after = elastic(model, moved(model, state, rotation, rng.normal(size=3)))
    assert np.all(before > 0.0)
    np.testing.assert_allclose(after, before, rtol=1e-10, atol=0.0)


def test_elastic_energy_is_invariant_under_rigid_motion_planar():
    """Stretch and bend energies of a randomly deformed free planar rod are unchanged (1e-10
    relative) by a random in-plane rotation plus translation."""
    rng = np.random.default_rng(7)
    model, state = deformed_free_rod(True, rng)
    a = rng.uniform(-math.pi, math.pi)
    rotation = np.array([[math.cos(a), -math.sin(a)], [math.sin(a), math.cos(a)]])
    before = elastic(model, state)[:2]
    turned = moved(model, state, rotation, rng.normal(size=2))
    turned.edge_angles = state.edge_angles + a
    after = elastic(model, turned)[:2]
    assert np.all(before > 0.0)
    np.testing.assert_allclose(after, before, rtol=1e-10, atol=0.0)


# ---------------------------------------------------------------- constraints are never changed
def test_a_solve_holds_its_prescribed_nodes_in_the_model_it_returns():
    """solve_static leaves the model it is given as it was; its result's model holds the
    prescribed node at its target; releasing and changing a mass give copies."""
    model, rod = cantilever(11, gravity=9.81)
    tip = rod.nodes[-1]
    fixed = model.fixed_dofs.copy()
    target = model.rest_state().q[model.node_dofs[tip]] + np.array([-0.05, -0.02])
    held = solve_static(model, prescribed={tip: target}, increments=2)
    assert np.array_equal(model.fixed_dofs, fixed) and model.prescribed_nodes == {}
    assert set(held.model.prescribed_nodes) == {tip}
    assert np.allclose(held.model.prescribed_nodes[tip], target)
    assert np.allclose(held.state.q[model.node_dofs[tip]], target)
    assert set(model.node_dofs[tip]) <= set(held.model.fixed_dofs)
    free = held.model.released(tip)
    assert np.array_equal(free.fixed_dofs, fixed) and free.prescribed_nodes == {}
    assert set(held.model.prescribed_nodes) == {tip}  # the held model is unchanged
    heavier = free.with_point_mass(tip, 0.5)
    assert heavier.point_masses[tip] == 0.5 and tip not in free.point_masses
    assert heavier.gravity_vector[model.node_dofs[tip][-1]] == pytest.approx(
        free.gravity_vector[model.node_dofs[tip][-1]] - 9.81 * 0.5
    )
