"""Rigid joints between rods against linear frame theory (``frame_references.py``).

The references import no engine code: the unit-load method's closed forms for two-leg frames,
the direct stiffness method with exact beam elements for the three-rod Y, and the L-frame's
continuum modal solution. The engine's joint (``physics/joints.py``) must be within 0.5 % at 11
nodes per leg and converge at second order (observed order >= 1.8 between 11 and 21 nodes per
leg) at every turn angle, in and out of the frame's plane, for every orientation of the rods
at the joint.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.linalg
from builders import JOINT_ROD, two_leg, y_network
from frame_references import (
    Section,
    frame_displacements,
    l_frame_out_of_plane_frequencies,
    two_leg_tip_flexibility,
    y_frame,
)

from physics import Loads, Model, Rectangle, RodNetwork, solve_static
from physics.materials import STEEL

ROD = JOINT_ROD
REF = Section.solid_circle(ROD.radius, STEEL.youngs_modulus, STEEL.poisson_ratio, STEEL.density)
FORCE = 1e-4  # N: tip deflections ~ 1e-6 m, linear to ~1e-6
ANGLES = (30, 60, 90, 120)  # turn angles at the joint, degrees (0 = straight through)
ORIENTATIONS = [(False, False), (True, False), (False, True), (True, True)]


def displacement(model, node, force):
    """Static displacement (m, 3 components; y = 0 planar) of ``node`` under a tip force."""
    res = solve_static(model, loads=Loads(forces={node: np.asarray(force, float)}))
    return model.positions(res.state)[node] - model.positions(model.rest_state())[node]


def relative_error(u, reference):
    return float(np.linalg.norm(u - reference) / np.linalg.norm(reference))


def errors_and_order(build, force, reference):
    """Relative errors at 11 and 21 nodes per leg and the observed order between them."""
    e11, e21 = (relative_error(displacement(*build(n), force), reference) for n in (11, 21))
    return e11, e21, math.log2(e11 / e21)


def in_plane_forces(turn_deg):
    phi = math.radians(turn_deg)
    return {
        "along clamped leg": np.array([FORCE, 0.0, 0.0]),
        "normal to tip leg": FORCE * np.array([-math.sin(phi), math.cos(phi), 0.0]),
    }


# --------------------------------------------------------------------------- two-leg frames
@pytest.mark.parametrize("flips", ORIENTATIONS)
@pytest.mark.parametrize("turn", ANGLES)
def test_two_leg_frame_out_of_plane(turn, flips):
    force = np.array([0.0, 0.0, FORCE])
    reference = two_leg_tip_flexibility(1.0, 1.0, math.radians(turn), REF, REF) @ force
    e11, _, order = errors_and_order(lambda n: two_leg(n, turn, flips=flips), force, reference)
    assert e11 < 5e-3
    assert order >= 1.8


@pytest.mark.parametrize("flips", ORIENTATIONS)
@pytest.mark.parametrize("turn", ANGLES)
def test_two_leg_frame_in_plane(turn, flips):
    for force in in_plane_forces(turn).values():
        reference = two_leg_tip_flexibility(1.0, 1.0, math.radians(turn), REF, REF) @ force
        e11, _, order = errors_and_order(lambda n: two_leg(n, turn, flips=flips), force, reference)
        assert e11 < 5e-3
        assert order >= 1.8


@pytest.mark.parametrize("turn", ANGLES)
def test_two_leg_frame_unequal_legs(turn):
    """A 1 m clamped leg and a 0.6 m tip leg, every load direction."""
    flexibility = two_leg_tip_flexibility(1.0, 0.6, math.radians(turn), REF, REF)
    for force in [np.array([0.0, 0.0, FORCE]), *in_plane_forces(turn).values()]:
        e11, _, order = errors_and_order(
            lambda n: two_leg(n, turn, length_2=0.6, flips=(True, False)),
            force,
            flexibility @ force,
        )
        assert e11 < 5e-3
        assert order >= 1.8


@pytest.mark.parametrize("turn", ANGLES)
def test_planar_two_leg_frame(turn):
    """The planar engine (x-z coordinates) with the in-plane closed form."""
    flexibility = two_leg_tip_flexibility(1.0, 1.0, math.radians(turn), REF, REF)
    for force in in_plane_forces(turn).values():
        planar_force = force[:2]  # (x, y) of the reference is (x, z) of the planar network

        def build(n):
            return two_leg(n, turn, planar=True, flips=(False, True))

        e = []
        for n in (11, 21):
            u = displacement(*build(n), planar_force)
            e.append(relative_error(u[[0, 2]], (flexibility @ force)[:2]))
        assert e[0] < 5e-3
        assert math.log2(e[0] / e[1]) >= 1.8


def test_rectangular_legs_bend_with_their_own_stiffness():
    """A flat bar (EI1 != EI2) with m1 in the frame's plane, loaded out of and in the plane."""
    bar = Rectangle(width=0.02, thickness=0.004)
    e_mod, g_mod = STEEL.youngs_modulus, STEEL.shear_modulus
    ref = Section(EA=e_mod * bar.area, GJ=g_mod * bar.J, EI1=e_mod * bar.I1, EI2=e_mod * bar.I2)
    flexibility = two_leg_tip_flexibility(1.0, 1.0, math.radians(60), ref, ref)
    for force in [np.array([0.0, 0.0, FORCE]), *in_plane_forces(60).values()]:
        e11, _, order = errors_and_order(
            lambda n: two_leg(n, 60, section=bar), force, flexibility @ force
        )
        assert e11 < 5e-3
        assert order >= 1.8


def test_straight_through_joint_is_a_straight_rod():
    """Two collinear rods joined at a joint respond as one rod with the same nodes."""
    force = np.array([0.0, FORCE, FORCE])
    joined = displacement(*two_leg(11, 0.0), force)
    net = RodNetwork()
    rod = net.add_rod(section=ROD, material=STEEL, start=[-1, 0, 0], end=[1, 0, 0], n_nodes=21,
                      m1_hint=[0, 1, 0])  # fmt: skip
    net.clamp(rod)
    single = displacement(Model(net, gravity=0.0), rod.nodes[-1], force)
    np.testing.assert_allclose(joined, single, rtol=1e-9, atol=0.0)


# --------------------------------------------------------------------------- three-rod Y
@pytest.mark.parametrize("fork", [40, 80, 120])
def test_y_joint_against_the_direct_stiffness_method(fork):
    """Out-of-plane (y) and in-plane (x, z) tip forces on one arm, and on both arms."""
    frame = y_frame(0.5, 0.3, math.radians(fork), REF, REF)
    loads = [
        {2: [0.0, FORCE, 0.0]},
        {2: [FORCE, 0.0, 0.0]},
        {2: [0.0, 0.0, -FORCE]},
        {2: [0.0, FORCE, 0.0], 3: [0.0, FORCE, 0.0]},
    ]
    for load in loads:
        reference = frame_displacements(frame, forces=load)[[2, 3], :3]
        errors = []
        for n in (11, 21):
            model, tips = y_network(n, fork)
            forces = {tips[k - 2]: np.array(f) for k, f in load.items()}
            res = solve_static(model, loads=Loads(forces=forces))
            moved = model.positions(res.state) - model.positions(model.rest_state())
            u = moved[tips]
            errors.append(float(np.linalg.norm(u - reference) / np.linalg.norm(reference)))
        assert errors[0] < 5e-3
        assert math.log2(errors[0] / errors[1]) >= 1.8


# --------------------------------------------------------------------------- large deflection
def test_large_out_of_plane_load_converges_at_second_order():
    """A 90-degree frame under an out-of-plane tip load that turns its tip by about a radian:
    self-convergence of the tip position (11, 21, 41 nodes per leg) at order about 2."""
    load = np.array([0.0, 0.0, 2.0 * STEEL.youngs_modulus * ROD.I1])  # P L^2 / EI = 2
    tips = [displacement(*two_leg(n, 90), load) for n in (11, 21, 41)]
    assert np.linalg.norm(tips[2]) > 0.5  # large: half the leg length
    order = math.log2(np.linalg.norm(tips[0] - tips[1]) / np.linalg.norm(tips[1] - tips[2]))
    assert 1.8 <= order <= 2.3


# --------------------------------------------------------------------------- dynamics
def out_of_plane_frequency(model):
    """Lowest eigenfrequency (rad/s) of (K, M) at rest whose mode moves mostly along z."""
    rest = model.rest_state()
    jac = model.new_jacobian()
    model.assemble(rest.q, rest, jacobian=jac)
    free = ~model.fixed
    stiffness = jac.to_dense()[np.ix_(free, free)]
    omega2, modes = scipy.linalg.eigh(stiffness, np.diag(model.mass[free]))
    z = np.zeros(model.n_dofs, dtype=bool)
    z[model.node_dofs[:, 2]] = True
    z_share = model.mass[free][z[free]] @ modes[z[free]] ** 2  # modes are M-normalised
    return math.sqrt(omega2[int(np.flatnonzero(z_share > 0.5)[0])])


def test_l_frame_first_out_of_plane_frequency():
    """The L-frame's lowest out-of-plane eigenfrequency against the continuum solution
    (Euler-Bernoulli bending, Saint-Venant torsion): within 0.5 % at 11 and 21 nodes per leg,
    converging at second order."""
    reference = l_frame_out_of_plane_frequencies(1.0, 1.0, REF, REF, n_modes=1)[0]
    e11, e21 = (abs(out_of_plane_frequency(two_leg(n, 90)[0]) / reference - 1) for n in (11, 21))
    assert e21 < e11 < 5e-3
    assert math.log2(e11 / e21) >= 1.8


# --------------------------------------------------------------------------- bad input
def test_joint_with_one_or_no_rod_is_refused():
    net = RodNetwork()
    joint = net.add_joint([0.0, 0.0, 0.0])
    net.add_joint([5.0, 0.0, 0.0])
    net.add_rod(section=ROD, material=STEEL, start=joint, end=[1.0, 0.0, 0.0], n_nodes=5)
    with pytest.raises(ValueError, match=r"joint 0 .*joins 1 rod"):
        Model(net)


def test_joint_with_no_rod_is_refused():
    net = RodNetwork()
    net.add_joint([5.0, 0.0, 0.0])
    net.add_rod(section=ROD, material=STEEL, start=[0, 0, 0], end=[1.0, 0.0, 0.0], n_nodes=5)
    with pytest.raises(ValueError, match=r"joint 0 .*joins 0 rod"):
        Model(net)


@pytest.mark.parametrize("planar", [False, True])
def test_rods_folded_back_at_a_joint_are_refused(planar):
    net = RodNetwork(planar=planar)
    origin = [0.0, 0.0] if planar else [0.0, 0.0, 0.0]
    far = [1.0, 0.0] if planar else [1.0, 0.0, 0.0]
    joint = net.add_joint(origin)
    almost_far = [1.0, 1e-9] if planar else [1.0, 1e-9, 0.0]
    net.add_rod(section=ROD, material=STEEL, start=joint, end=far, n_nodes=5)
    net.add_rod(section=ROD, material=STEEL, start=joint, end=almost_far, n_nodes=5)
    with pytest.raises(ValueError, match=r"joint 0\).*folded back"):
        Model(net)
