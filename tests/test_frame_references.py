"""Check the frame references against each other and against textbook beam results.

The direct stiffness method (a displacement method), the unit-load method (a force method, as
explicit closed forms and as a general evaluation on trees) and the continuum modal determinant
share no formulas, so agreement between them verifies each of them.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from frame_references import (
    STEEL_ROD,
    Frame,
    Member,
    Section,
    beam_element_mass,
    beam_element_stiffness,
    frame_displacements,
    frame_modes,
    l_frame_in_plane_frequencies,
    l_frame_out_of_plane_frequencies,
    subdivided,
    two_leg_frame,
    two_leg_tip_displacement,
    unit_load_displacement,
    y_frame,
)
from references import cantilever_beta_l, y_frame_out_of_plane_tip_deflection

# The stiffness matrix mixes EA and EI ~1e5 apart: long double (where wider than double) keeps
# the direct stiffness solution to ~1e-14; in plain double it holds ~1e-11.
EXTENDED = np.finfo(np.longdouble).eps < 1e-18
STATIC_RTOL = 1e-12 if EXTENDED else 1e-10
FORCE_METHOD_RTOL = 1e-13  # the unit-load sums are well conditioned

ALUMINIUM_ROD = Section.solid_circle(4e-3, 70e9, 0.33, 2700.0)
# Unequal principal stiffnesses (a flat bar) to expose any mix-up of d1 and d2.
FLAT_BAR = Section(EA=3.0e6, GJ=9.0, EI1=2.5, EI2=40.0, rho_A=0.4, rho_Jp=2e-5)


def _relative(got: np.ndarray, want: np.ndarray) -> float:
    return float(np.abs(got - want).max() / np.abs(want).max())


def _rotation(axis: tuple[float, float, float], angle: float) -> np.ndarray:
    """Rodrigues' rotation matrix about ``axis`` by ``angle`` (rad)."""
    k = np.asarray(axis, dtype=float) / np.linalg.norm(axis)
    cross = np.array([[0.0, -k[2], k[1]], [k[2], 0.0, -k[0]], [-k[1], k[0], 0.0]])
    return np.eye(3) + math.sin(angle) * cross + (1.0 - math.cos(angle)) * cross @ cross


def _swapped(section: Section) -> Section:
    return Section(section.EA, section.GJ, section.EI2, section.EI1, section.rho_A, section.rho_Jp)


# ---------------------------------------------------------------------------------------------
# Elements
# ---------------------------------------------------------------------------------------------


def _local_rigid_motions(L: float) -> np.ndarray:
    """Rows: 3 translations and 3 rotations (about node a) in local element DOFs."""
    motions = []
    for k in range(3):
        motion = np.zeros(12)
        motion[[k, 6 + k]] = 1.0
        motions.append(motion)
    for k in range(3):
        axis = np.eye(3)[k]
        motion = np.zeros(12)
        motion[3:6] = motion[9:12] = axis
        motion[6:9] = np.cross(axis, [L, 0.0, 0.0])
        motions.append(motion)
    return np.array(motions)


def test_element_stiffness_is_symmetric_with_rigid_motions_as_kernel() -> None:
    L = 0.7
    k = beam_element_stiffness(L, FLAT_BAR)
    np.testing.assert_array_equal(k, k.T)
    forces = k @ _local_rigid_motions(L).T
    assert np.abs(forces).max() <= 1e-13 * np.abs(k).max()
    eigenvalues = np.linalg.eigvalsh(k)
    assert np.sum(eigenvalues > 1e-12 * eigenvalues.max()) == 6


def test_element_mass_of_rigid_motions() -> None:
    L, s = 0.7, FLAT_BAR
    m = beam_element_mass(L, s)
    motions = _local_rigid_motions(L)
    for k in range(3):
        assert motions[k] @ m @ motions[k] == pytest.approx(s.rho_A * L, rel=1e-14)
    # Rotation about the element's axis: rho_Jp L; about a transverse axis through the centre
    # (rotation about node a minus the centre's motion): rho_A L^3 / 12, exact for Hermite.
    assert motions[3] @ m @ motions[3] == pytest.approx(s.rho_Jp * L, rel=1e-14)
    for k in (4, 5):
        centre_shift = np.cross(np.eye(3)[k - 3], [0.5 * L, 0.0, 0.0])
        about_centre = motions[k] - np.r_[centre_shift, np.zeros(3), centre_shift, np.zeros(3)]
        assert about_centre @ m @ about_centre == pytest.approx(s.rho_A * L**3 / 12.0, rel=1e-12)


# ---------------------------------------------------------------------------------------------
# Cantilever: textbook formulas fix the sign and axis conventions
# ---------------------------------------------------------------------------------------------


def _textbook_tip_flexibility(L: float, s: Section) -> np.ndarray:
    """Local (t, d1, d2) tip flexibility: rows (u, theta), columns (F, M) of a cantilever."""
    C = np.zeros((6, 6))
    C[0, 0] = L / s.EA
    C[3, 3] = L / s.GJ
    # Along d1 with EI1: a moment about d2 turns t towards d1.
    C[1, 1], C[1, 5], C[5, 5] = L**3 / (3 * s.EI1), L**2 / (2 * s.EI1), L / s.EI1
    C[5, 1] = C[1, 5]
    # Along d2 with EI2: a moment about d1 turns t towards -d2.
    C[2, 2], C[2, 4], C[4, 4] = L**3 / (3 * s.EI2), -(L**2) / (2 * s.EI2), L / s.EI2
    C[4, 2] = C[2, 4]
    return C


@pytest.mark.parametrize("n_elements", [1, 3])
@pytest.mark.parametrize("reverse", [False, True])
def test_oblique_cantilever_matches_textbook_formulas(n_elements: int, reverse: bool) -> None:
    L = 0.8
    t = np.array([1.0, 2.0, -0.5]) / np.linalg.norm([1.0, 2.0, -0.5])
    m1 = np.array([0.3, 0.1, 1.0])
    d1 = (m1 - (m1 @ t) * t) / np.linalg.norm(m1 - (m1 @ t) * t)
    axes = np.array([t, d1, np.cross(t, d1)])
    base = np.array([0.2, -0.1, 0.3])
    ends = (1, 0) if reverse else (0, 1)
    frame = Frame([base, base + L * t], [Member(*ends, FLAT_BAR, m1)], [0])
    frame = subdivided(frame, n_elements)
    want = _textbook_tip_flexibility(L, FLAT_BAR)
    for j in range(6):
        load = axes[j % 3]
        loads = {"forces": {1: load}} if j < 3 else {"moments": {1: load}}
        for got in (
            frame_displacements(frame, **loads)[1],
            unit_load_displacement(frame, 1, **loads),
        ):
            local = np.r_[axes @ got[:3], axes @ got[3:]]
            np.testing.assert_allclose(local, want[:, j], rtol=0, atol=STATIC_RTOL * want.max())


# ---------------------------------------------------------------------------------------------
# Two-leg frame: closed forms against the direct stiffness method
# ---------------------------------------------------------------------------------------------

TURN_ANGLES_DEG = [0.0, 30.0, 60.0, 90.0, 120.0, -60.0, 170.0]
TWO_LEG_CASES = {
    "equal": (1.0, 1.0, STEEL_ROD, STEEL_ROD),
    "unequal legs": (1.0, 0.6, STEEL_ROD, STEEL_ROD),
    "unequal sections": (0.7, 1.3, STEEL_ROD, ALUMINIUM_ROD),
    "flat bars": (0.9, 0.5, FLAT_BAR, _swapped(FLAT_BAR)),
}


def _two_leg_forces(phi: float) -> dict[str, np.ndarray]:
    return {
        "out of plane": np.array([0.0, 0.0, 1.0]),
        "along leg 1": np.array([1.0, 0.0, 0.0]),
        "normal to leg 2": np.array([-math.sin(phi), math.cos(phi), 0.0]),
        "oblique": np.array([0.3, -0.8, 0.5]),
    }


@pytest.mark.parametrize("case", TWO_LEG_CASES)
@pytest.mark.parametrize("turn_deg", TURN_ANGLES_DEG)
def test_two_leg_closed_form_matches_direct_stiffness(case: str, turn_deg: float) -> None:
    L1, L2, leg_1, leg_2 = TWO_LEG_CASES[case]
    phi = math.radians(turn_deg)
    frame = two_leg_frame(L1, L2, phi, leg_1, leg_2)
    for name, force in _two_leg_forces(phi).items():
        want = two_leg_tip_displacement(L1, L2, phi, leg_1, leg_2, force)
        got = frame_displacements(frame, forces={2: force})[2, :3]
        assert _relative(got, want) <= STATIC_RTOL, name
        by_force_method = unit_load_displacement(frame, 2, forces={2: force})[:3]
        assert _relative(by_force_method, want) <= FORCE_METHOD_RTOL, name


@pytest.mark.parametrize("turn_deg", TURN_ANGLES_DEG)
def test_two_leg_section_axes_normal_to_the_plane_swap_the_bending_stiffnesses(
    turn_deg: float,
) -> None:
    phi = math.radians(turn_deg)
    leg_1, leg_2 = FLAT_BAR, Section(2.0e6, 5.0, 7.0, 1.5)
    frame = two_leg_frame(1.0, 0.8, phi, leg_1, leg_2, m1_in_plane=False)
    for name, force in _two_leg_forces(phi).items():
        want = two_leg_tip_displacement(1.0, 0.8, phi, _swapped(leg_1), _swapped(leg_2), force)
        got = frame_displacements(frame, forces={2: force})[2, :3]
        assert _relative(got, want) <= STATIC_RTOL, name


def test_straight_two_leg_frame_is_a_cantilever() -> None:
    L1, L2, F = 0.6, 0.9, np.array([0.2, -0.7, 1.1])
    s = STEEL_ROD
    want = np.array([F[0] * (L1 + L2) / s.EA, *(F[1:] * (L1 + L2) ** 3 / (3.0 * s.EI1))])
    got = two_leg_tip_displacement(L1, L2, 0.0, s, s, F)
    assert _relative(got, want) <= 1e-15


# ---------------------------------------------------------------------------------------------
# Three-rod Y
# ---------------------------------------------------------------------------------------------

Y_STEM, Y_ARM = 0.6, 0.4
Y_LOADS = {
    "out of plane, one tip": {"forces": {2: [0.0, 1.0, 0.0]}},
    "in plane, one tip": {"forces": {2: [1.0, 0.0, -0.3]}},
    "pull on both tips": {"forces": {2: [0.2, -1.0, 0.0], 3: [-0.2, -1.0, 0.0]}},
    "mixed, both tips": {"forces": {2: [0.4, 0.3, -0.2], 3: [0.0, 0.5, 1.0]}},
    "moment at the joint": {"moments": {1: [0.1, -0.2, 0.3]}},
}


@pytest.mark.parametrize("fork_deg", [30.0, 60.0, 90.0])
@pytest.mark.parametrize("load", Y_LOADS)
def test_y_frame_unit_load_matches_direct_stiffness(fork_deg: float, load: str) -> None:
    frame = y_frame(Y_STEM, Y_ARM, math.radians(fork_deg), STEEL_ROD, ALUMINIUM_ROD)
    everywhere = frame_displacements(frame, **Y_LOADS[load])
    for node in (1, 2, 3):
        want = unit_load_displacement(frame, node, **Y_LOADS[load])
        assert _relative(everywhere[node], want) <= STATIC_RTOL, node


@pytest.mark.parametrize("fork_deg", [30.0, 60.0, 90.0])
def test_y_frame_out_of_plane_closed_form(fork_deg: float) -> None:
    alpha, s = math.radians(fork_deg), STEEL_ROD
    frame = y_frame(Y_STEM, Y_ARM, alpha, s, s)
    want = y_frame_out_of_plane_tip_deflection(Y_STEM, Y_ARM, alpha, s.EI1, s.GJ, 1.0)
    got = frame_displacements(frame, forces={2: [0.0, 1.0, 0.0]})[2]
    assert got[1] == pytest.approx(want, rel=STATIC_RTOL)
    assert np.abs(got[[0, 2]]).max() <= STATIC_RTOL * want


@pytest.mark.parametrize("fork_deg", [30.0, 60.0, 90.0])
@pytest.mark.parametrize("tip", [2, 3])
def test_y_frame_loaded_arm_is_a_two_leg_frame(fork_deg: float, tip: int) -> None:
    # With the other arm unloaded, stem and loaded arm are a two-leg frame turning by
    # +-alpha/2; its axes (leg 1, in-plane normal, plane normal) are (z, x, y) of the Y.
    alpha = math.radians(fork_deg)
    phi = alpha / 2.0 if tip == 2 else -alpha / 2.0
    to_y = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [1.0, 0.0, 0.0]])
    frame = y_frame(Y_STEM, Y_ARM, alpha, STEEL_ROD, ALUMINIUM_ROD)
    for force in ([1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.3, 0.9, -0.4]):
        local = two_leg_tip_displacement(
            Y_STEM, Y_ARM, phi, STEEL_ROD, ALUMINIUM_ROD, to_y.T @ np.array(force)
        )
        got = frame_displacements(frame, forces={tip: force})[tip, :3]
        assert _relative(got, to_y @ local) <= STATIC_RTOL


def test_y_frame_is_invariant_under_rotation_reversal_and_subdivision() -> None:
    frame = y_frame(Y_STEM, Y_ARM, math.radians(50.0), FLAT_BAR, _swapped(FLAT_BAR))
    R = _rotation((1.0, 2.0, 3.0), 0.7)
    turned = Frame(
        frame.nodes @ R.T,
        [Member(m.b, m.a, m.section, R @ m.m1_dir) for m in frame.members],
        frame.clamps,
    )
    forces, moments = (
        {2: np.array([0.3, 0.4, -0.5]), 3: np.array([0.0, 1.0, 0.2])},
        {1: np.array([0.05, 0.0, -0.1])},
    )
    want = frame_displacements(frame, forces, moments)[:4]
    got = frame_displacements(
        subdivided(turned, 3),
        {k: R @ v for k, v in forces.items()},
        {k: R @ v for k, v in moments.items()},
    )[:4]
    back = np.hstack([got[:, :3] @ R, got[:, 3:] @ R])
    assert _relative(back, want) <= STATIC_RTOL


# ---------------------------------------------------------------------------------------------
# L-frame natural frequencies: continuum determinant against finite elements
# ---------------------------------------------------------------------------------------------

L_FRAME_CASES = {
    "steel, equal legs": (1.0, 1.0, STEEL_ROD, STEEL_ROD),
    "unequal legs and sections": (1.0, 0.6, STEEL_ROD, ALUMINIUM_ROD),
    "short clamped leg": (0.5, 1.2, ALUMINIUM_ROD, STEEL_ROD),
    "flat bars": (0.8, 0.5, FLAT_BAR, _swapped(FLAT_BAR)),
}


def _fe_l_frame_frequencies(
    case: str, n_elements: int, n_modes: int
) -> tuple[np.ndarray, np.ndarray]:
    """(out-of-plane, in-plane) FE angular frequencies of the L-frame, n_modes of each."""
    L1, L2, leg_1, leg_2 = L_FRAME_CASES[case]
    frame = subdivided(two_leg_frame(L1, L2, math.pi / 2.0, leg_1, leg_2), n_elements)
    omega, shapes = frame_modes(frame, 2 * n_modes)
    # Out-of-plane motion: u_z, theta_x, theta_y; the two families do not couple.
    out_share = np.linalg.norm(shapes[:, :, 2:5], axis=(1, 2)) / np.linalg.norm(shapes, axis=(1, 2))
    assert np.all((out_share < 1e-8) | (out_share > 1.0 - 1e-8))
    out = out_share > 0.5
    assert out.sum() == n_modes
    return omega[out], omega[~out]


@pytest.mark.parametrize("case", L_FRAME_CASES)
def test_l_frame_frequencies_match_finite_elements(case: str) -> None:
    L1, L2, leg_1, leg_2 = L_FRAME_CASES[case]
    out_fe, in_fe = _fe_l_frame_frequencies(case, n_elements=16, n_modes=3)
    np.testing.assert_allclose(
        l_frame_out_of_plane_frequencies(L1, L2, leg_1, leg_2, 3), out_fe, rtol=1e-5
    )
    np.testing.assert_allclose(
        l_frame_in_plane_frequencies(L1, L2, leg_1, leg_2, 3), in_fe, rtol=1e-5
    )


def test_l_frame_finite_elements_converge_at_fourth_order_to_the_continuum() -> None:
    L1, L2, leg_1, leg_2 = L_FRAME_CASES["steel, equal legs"]
    out = l_frame_out_of_plane_frequencies(L1, L2, leg_1, leg_2, 2)
    inp = l_frame_in_plane_frequencies(L1, L2, leg_1, leg_2, 2)
    coarse = _fe_l_frame_frequencies("steel, equal legs", 4, 2)
    fine = _fe_l_frame_frequencies("steel, equal legs", 8, 2)
    for exact, c, f in ((out, coarse[0], fine[0]), (inp, coarse[1], fine[1])):
        order = np.log2((c - exact) / (f - exact))
        assert np.all((order > 3.8) & (order < 4.2)), order


@pytest.mark.parametrize("family", ["out of plane", "in plane"])
@pytest.mark.parametrize("short_leg", [1, 2])
def test_l_frame_with_a_vanishing_leg_is_a_cantilever(family: str, short_leg: int) -> None:
    # A leg of 1e-6 m changes the other leg's cantilever frequencies by O(1e-6).
    s, tiny = STEEL_ROD, 1e-6
    lengths = (tiny, 1.0) if short_leg == 1 else (1.0, tiny)
    solve = (
        l_frame_out_of_plane_frequencies
        if family == "out of plane"
        else (l_frame_in_plane_frequencies)
    )
    omega = solve(*lengths, s, s, 2)
    beta_l = np.sqrt(omega / math.sqrt(s.EI1 / s.rho_A))
    np.testing.assert_allclose(beta_l, cantilever_beta_l(2), rtol=2e-6)
    assert beta_l[0] == pytest.approx(1.8751, abs=1e-4)


def test_straight_two_leg_finite_elements_are_a_cantilever() -> None:
    s = STEEL_ROD
    omega, _ = frame_modes(subdivided(two_leg_frame(0.5, 0.5, 0.0, s, s), 8), 4)
    # Circular section: the two bending planes give equal pairs.
    beta_l = np.sqrt(omega[::2] / math.sqrt(s.EI1 / s.rho_A))
    np.testing.assert_allclose(omega[::2], omega[1::2], rtol=1e-10)
    np.testing.assert_allclose(beta_l, cantilever_beta_l(2), rtol=1e-5)


# ---------------------------------------------------------------------------------------------
# Bad input
# ---------------------------------------------------------------------------------------------


def _bad_input_cases():
    s, z = STEEL_ROD, (0.0, 0.0, 1.0)
    line = [[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [2.0, 0.0, 0.0]]
    chain = [Member(0, 1, s, z), Member(1, 2, s, z)]
    massless = Section(1.0, 1.0, 1.0, 1.0)
    return {
        "EA": lambda: Section(-1.0, 1.0, 1.0, 1.0),
        "m1_dir": lambda: Frame(line, [Member(0, 1, s, (1.0, 0.0, 0.0)), chain[1]], [0]),
        "linked to no clamp": lambda: Frame(line, chain[:1], [0]),
        "coincide": lambda: Frame([[0.0] * 3, [0.0] * 3], [Member(0, 1, s, z)], [0]),
        "clamps entry": lambda: Frame(line, chain, [3]),
        "turn_angle": lambda: two_leg_frame(1.0, 1.0, math.pi, s, s),
        "forces key": lambda: frame_displacements(Frame(line, chain, [0]), forces={5: z}),
        "statically determinate": lambda: unit_load_displacement(Frame(line, chain, [0, 2]), 1),
        "rho_A": lambda: frame_modes(Frame(line[:2], [Member(0, 1, massless, z)], [0]), 1),
        "n_modes": lambda: frame_modes(Frame(line, chain, [0]), 0),
        "poisson_ratio": lambda: Section.solid_circle(1e-3, 1e9, 0.5, 1000.0),
    }


@pytest.mark.parametrize(("field", "build"), list(_bad_input_cases().items()))
def test_bad_input_is_rejected_by_name(field: str, build) -> None:
    with pytest.raises(ValueError, match=field):
        build()
