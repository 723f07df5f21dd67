"""Independent linear frame references for rods joined rigidly at shared nodes.

Nothing here imports the engine (``physics``): every result is derived from beam theory and solved
with numpy/scipy only, by three methods that share no mechanics, so they check one another:

1. The direct stiffness method (a displacement method): exact Euler-Bernoulli + Saint-Venant
   12x12 beam elements assembled into a network of straight members joined rigidly at shared
   nodes (:func:`frame_displacements`), and with consistent mass matrices an eigen solver
   (:func:`frame_modes`). Loads act at nodes only, so one element per member is exact in linear
   theory; :func:`subdivided` refines members for the modal model.
2. The unit-load method (a force method, virtual work of bending + torsion + stretching, shear
   neglected): explicit closed forms for the two-leg frame (:func:`two_leg_tip_flexibility`) and a
   general evaluation of the same integrals on any statically determinate tree of straight members
   (:func:`unit_load_displacement`), e.g. the three-rod Y.
3. The continuum modal solution of the L-frame: Euler-Bernoulli bending (no rotary inertia, no
   shear deformation), Saint-Venant torsion (or bar stretching) in each leg, exact joint
   conditions, natural frequencies as roots of a 6x6 determinant
   (:func:`l_frame_out_of_plane_frequencies`, :func:`l_frame_in_plane_frequencies`).

Conventions (SI units throughout: m, N, N m, Pa, kg, rad, rad/s)
-----------------------------------------------------------------
A member runs from node ``a`` to node ``b`` with unit tangent t. Its section's principal axes are
d1, the unit projection of ``m1_dir`` normal to t, and d2 = t x d1. As in ``physics/sections.py``,
``EI1`` is the stiffness of bending that moves the centreline along d1 (moment about d2) and
``EI2`` that along d2 (moment about d1); ``GJ`` is torsion about t, ``EA`` stretching. Nodal
results are rows (u_x, u_y, u_z, theta_x, theta_y, theta_z): the translation (m) and the small
rotation vector (rad) in the global axes. Which end of a member is ``a`` does not matter.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass

import numpy as np
import scipy.linalg
from numpy.typing import ArrayLike
from scipy.optimize import brentq

Loads = Mapping[int, ArrayLike] | None


def _finite(field: str, value: float) -> float:
    x = float(value)
    if not math.isfinite(x):
        raise ValueError(f"{field} must be a finite number, got {value!r}")
    return x


def _positive(field: str, value: float) -> float:
    """Reject non-finite or non-positive inputs so a typo cannot produce a plausible number."""
    x = _finite(field, value)
    if x <= 0.0:
        raise ValueError(f"{field} must be a positive finite number, got {value!r}")
    return x


def _non_negative(field: str, value: float) -> float:
    x = _finite(field, value)
    if x < 0.0:
        raise ValueError(f"{field} must be a non-negative finite number, got {value!r}")
    return x


def _vector3(field: str, value: ArrayLike) -> np.ndarray:
    v = np.asarray(value, dtype=float)
    if v.shape != (3,) or not np.all(np.isfinite(v)):
        raise ValueError(f"{field} must be 3 finite numbers, got {value!r}")
    return v


def _node_id(field: str, value: object, n_nodes: int) -> int:
    if isinstance(value, bool) or not isinstance(value, int | np.integer):
        raise ValueError(f"{field} must be an integer node id, got {value!r}")
    if not 0 <= int(value) < n_nodes:
        raise ValueError(f"{field} must be a node id in [0, {n_nodes - 1}], got {value}")
    return int(value)


# --------------------------------------------------------------------------------------------
# Sections, members, frames
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Section:
    """Stiffness (N, N m^2) and inertia (kg/m, kg m) per length of a straight member.

    ``EI1`` moves the centreline along d1, ``EI2`` along d2 (module conventions). ``rho_A`` is the
    mass per length and ``rho_Jp`` the polar mass moment of inertia per length about the axis;
    both may be 0 for statics and must be positive for :func:`frame_modes`.
    """

    EA: float
    GJ: float
    EI1: float
    EI2: float
    rho_A: float = 0.0
    rho_Jp: float = 0.0

    def __post_init__(self) -> None:
        for name in ("EA", "GJ", "EI1", "EI2"):
            object.__setattr__(self, name, _positive(name, getattr(self, name)))
        for name in ("rho_A", "rho_Jp"):
            object.__setattr__(self, name, _non_negative(name, getattr(self, name)))

    @classmethod
    def solid_circle(
        cls, radius: float, youngs_modulus: float, poisson_ratio: float, density: float
    ) -> Section:
        """Solid circle of ``radius`` (m): A = pi r^2, I = pi r^4 / 4, J = Jp = 2 I.

        G = E / (2 (1 + nu)); ``youngs_modulus`` in Pa, ``density`` in kg/m^3.
        """
        r = _positive("radius", radius)
        E = _positive("youngs_modulus", youngs_modulus)
        nu = _finite("poisson_ratio", poisson_ratio)
        if not -1.0 < nu < 0.5:
            raise ValueError(f"poisson_ratio must lie in (-1, 0.5), got {poisson_ratio!r}")
        rho = _non_negative("density", density)
        area, inertia = math.pi * r**2, math.pi * r**4 / 4.0
        G = E / (2.0 * (1.0 + nu))
        return cls(
            EA=E * area,
            GJ=G * 2.0 * inertia,
            EI1=E * inertia,
            EI2=E * inertia,
            rho_A=rho * area,
            rho_Jp=rho * 2.0 * inertia,
        )


STEEL_ROD = Section.solid_circle(
    radius=5e-3, youngs_modulus=200e9, poisson_ratio=0.30, density=7850.0
)
"""The main test case: a solid steel rod of radius 5 mm (E 200 GPa, nu 0.30, 7850 kg/m^3)."""


@dataclass(frozen=True, eq=False)
class Member:
    """A straight member from node ``a`` to node ``b``; ``m1_dir`` (3,) fixes d1 (see module)."""

    a: int
    b: int
    section: Section
    m1_dir: ArrayLike

    def __post_init__(self) -> None:
        if not isinstance(self.section, Section):
            raise ValueError(f"section must be a Section, got {type(self.section).__name__}")
        direction = _vector3("m1_dir", self.m1_dir)
        if not np.any(direction):
            raise ValueError("m1_dir must be a non-zero vector")
        direction.flags.writeable = False
        object.__setattr__(self, "m1_dir", direction)


def _member_axes(
    p_a: np.ndarray, p_b: np.ndarray, m1_dir: np.ndarray
) -> tuple[np.floating, np.ndarray]:
    """Length (m) and the rows (t, d1, d2) of the member's section frame, in the inputs' dtype."""
    chord = p_b - p_a
    length = np.sqrt(chord @ chord)
    t = chord / length
    normal = m1_dir - (m1_dir @ t) * t
    size = np.sqrt(normal @ normal)
    if size <= 1e-9 * np.sqrt(m1_dir @ m1_dir):
        raise ValueError("m1_dir must not be parallel to the member")
    d1 = normal / size
    return length, np.array([t, d1, np.cross(t, d1)])


@dataclass(frozen=True, eq=False)
class Frame:
    """A network of members joined rigidly at shared nodes, clamped (6 DOFs) at ``clamps``.

    ``nodes`` (n, 3) are positions in m. Every node must be linked to a clamp through members,
    so the stiffness matrix of the free DOFs is positive definite.
    """

    nodes: ArrayLike
    members: Sequence[Member]
    clamps: Sequence[int]

    def __post_init__(self) -> None:
        nodes = np.array(self.nodes, dtype=float)
        if nodes.ndim != 2 or nodes.shape[1] != 3 or len(nodes) < 2:
            raise ValueError(f"nodes must be an (n, 3) array with n >= 2, got shape {nodes.shape}")
        if not np.all(np.isfinite(nodes)):
            raise ValueError("nodes must be finite")
        nodes.flags.writeable = False
        members = tuple(self.members)
        if not members or not all(isinstance(m, Member) for m in members):
            raise ValueError("members must be a non-empty sequence of Member")
        for k, m in enumerate(members):
            _check_member(k, m, nodes)
        clamps = tuple(_node_id("clamps entry", c, len(nodes)) for c in self.clamps)
        if not clamps or len(set(clamps)) != len(clamps):
            raise ValueError(f"clamps must be a non-empty list of distinct node ids, got {clamps}")
        object.__setattr__(self, "nodes", nodes)
        object.__setattr__(self, "members", members)
        object.__setattr__(self, "clamps", clamps)
        _check_connected(self)


def _check_member(k: int, m: Member, nodes: np.ndarray) -> None:
    a = _node_id(f"members[{k}].a", m.a, len(nodes))
    b = _node_id(f"members[{k}].b", m.b, len(nodes))
    if np.linalg.norm(nodes[b] - nodes[a]) <= 1e-12 * max(1.0, float(np.abs(nodes).max())):
        raise ValueError(
            f"members[{k}] joins nodes {a} and {b}, which coincide: length must be > 0"
        )
    try:
        _member_axes(nodes[a], nodes[b], m.m1_dir)
    except ValueError as err:
        raise ValueError(f"members[{k}] ({a}-{b}): {err}") from None


def _neighbours(frame: Frame) -> list[list[tuple[int, int]]]:
    """For each node, the (member index, other node) pairs incident to it."""
    adjacent: list[list[tuple[int, int]]] = [[] for _ in frame.nodes]
    for k, m in enumerate(frame.members):
        adjacent[m.a].append((k, m.b))
        adjacent[m.b].append((k, m.a))
    return adjacent


def _check_connected(frame: Frame) -> None:
    adjacent = _neighbours(frame)
    seen, stack = set(frame.clamps), list(frame.clamps)
    while stack:
        for _, other in adjacent[stack.pop()]:
            if other not in seen:
                seen.add(other)
                stack.append(other)
    loose = sorted(set(range(len(frame.nodes))) - seen)
    if loose:
        raise ValueError(f"nodes {loose} are linked to no clamp: the frame would be a mechanism")


def subdivided(frame: Frame, n_elements: int) -> Frame:
    """The same frame with every member split into ``n_elements`` equal members.

    The original nodes keep their ids; the new interior nodes are appended after them.
    """
    if isinstance(n_elements, bool) or not isinstance(n_elements, int) or n_elements < 1:
        raise ValueError(f"n_elements must be an integer >= 1, got {n_elements!r}")
    nodes = [p for p in frame.nodes]
    members: list[Member] = []
    fractions = np.arange(1, n_elements) / n_elements
    for m in frame.members:
        p_a, p_b = frame.nodes[m.a], frame.nodes[m.b]
        chain = [m.a]
        for f in fractions:
            chain.append(len(nodes))
            nodes.append(p_a + f * (p_b - p_a))
        chain.append(m.b)
        members += [
            Member(i, j, m.section, m.m1_dir) for i, j in zip(chain, chain[1:], strict=False)
        ]
    return Frame(np.array(nodes), members, frame.clamps)


# --------------------------------------------------------------------------------------------
# 1. Direct stiffness method
# --------------------------------------------------------------------------------------------

# Local DOFs per element: node a (0-5) then node b (6-11), each (u_t, u_d1, u_d2, th_t, th_d1,
# th_d2). Deflection along d1 has slope +theta_d2 (moves with EI1); deflection along d2 has slope
# -theta_d1 (moves with EI2).
_AXIAL = [0, 6]
_TWIST = [3, 9]
_BEND_ALONG_D1 = [1, 5, 7, 11]
_BEND_ALONG_D2 = [2, 4, 8, 10]
_SLOPE_SIGN_D2 = np.diag([1.0, -1.0, 1.0, -1.0])


def _hermite_stiffness(EI: float, L: float) -> np.ndarray:
    """Cubic Hermite beam stiffness on (w_a, w'_a, w_b, w'_b): exact for end-loaded beams."""
    return (EI / L**3) * np.array(
        [
            [12.0, 6 * L, -12.0, 6 * L],
            [6 * L, 4 * L**2, -6 * L, 2 * L**2],
            [-12.0, -6 * L, 12.0, -6 * L],
            [6 * L, 2 * L**2, -6 * L, 4 * L**2],
        ]
    )


def _hermite_mass(rho_A: float, L: float) -> np.ndarray:
    """Consistent translational mass of the cubic Hermite beam on (w_a, w'_a, w_b, w'_b)."""
    return (rho_A * L / 420.0) * np.array(
        [
            [156.0, 22 * L, 54.0, -13 * L],
            [22 * L, 4 * L**2, 13 * L, -3 * L**2],
            [54.0, 13 * L, 156.0, -22 * L],
            [-13 * L, -3 * L**2, -22 * L, 4 * L**2],
        ]
    )


def _bar(value: float, L: float, mass: bool) -> np.ndarray:
    """Two-node linear element: stiffness value/L [1 -1; -1 1] or mass value L/6 [2 1; 1 2]."""
    if mass:
        return (value * L / 6.0) * np.array([[2.0, 1.0], [1.0, 2.0]])
    return (value / L) * np.array([[1.0, -1.0], [-1.0, 1.0]])


def beam_element_stiffness(length: float, section: Section) -> np.ndarray:
    """12x12 stiffness (N/m, N, N m) of a straight element in its local axes (t, d1, d2).

    Axial EA/L and torsion GJ/L (linear shape functions, exact under end loads), bending along
    d1 with EI1 and along d2 with EI2 (cubic Hermite, exact Euler-Bernoulli under end loads).
    """
    L = _positive("length", length)
    k = np.zeros((12, 12))
    k[np.ix_(_AXIAL, _AXIAL)] = _bar(section.EA, L, mass=False)
    k[np.ix_(_TWIST, _TWIST)] = _bar(section.GJ, L, mass=False)
    k[np.ix_(_BEND_ALONG_D1, _BEND_ALONG_D1)] = _hermite_stiffness(section.EI1, L)
    s = _SLOPE_SIGN_D2
    k[np.ix_(_BEND_ALONG_D2, _BEND_ALONG_D2)] = s @ _hermite_stiffness(section.EI2, L) @ s
    return k


def beam_element_mass(length: float, section: Section) -> np.ndarray:
    """12x12 consistent mass (kg, kg m, kg m^2) of a straight element in its local axes.

    Translation rho_A (axial linear, transverse cubic Hermite), axial rotation rho_Jp (linear);
    no rotary inertia of bending, as in Euler-Bernoulli theory.
    """
    L = _positive("length", length)
    m = np.zeros((12, 12))
    m[np.ix_(_AXIAL, _AXIAL)] = _bar(section.rho_A, L, mass=True)
    m[np.ix_(_TWIST, _TWIST)] = _bar(section.rho_Jp, L, mass=True)
    m[np.ix_(_BEND_ALONG_D1, _BEND_ALONG_D1)] = _hermite_mass(section.rho_A, L)
    s = _SLOPE_SIGN_D2
    m[np.ix_(_BEND_ALONG_D2, _BEND_ALONG_D2)] = s @ _hermite_mass(section.rho_A, L) @ s
    return m


def _assemble(
    frame: Frame, element: Callable[[float, Section], np.ndarray], dtype: type = float
) -> np.ndarray:
    """Global 6n x 6n matrix: sum of T^T k T over members, T = blockdiag(R, R, R, R).

    ``dtype`` np.longdouble keeps the rotated stretching stiffness from leaking, through the
    rounding of R, into the much softer bending (EA L^2 / EI = 4 (L / r)^2 for a solid circle),
    where long double is wider than double.
    """
    n_dof = 6 * len(frame.nodes)
    matrix = np.zeros((n_dof, n_dof), dtype=dtype)
    nodes = frame.nodes.astype(dtype)
    for m in frame.members:
        length, axes = _member_axes(nodes[m.a], nodes[m.b], m.m1_dir.astype(dtype))
        T = np.kron(np.eye(4, dtype=dtype), axes)
        dofs = np.r_[6 * m.a : 6 * m.a + 6, 6 * m.b : 6 * m.b + 6]
        matrix[np.ix_(dofs, dofs)] += T.T @ element(float(length), m.section).astype(dtype) @ T
    return matrix


def _free_dofs(frame: Frame) -> np.ndarray:
    free = np.ones((len(frame.nodes), 6), dtype=bool)
    free[list(frame.clamps)] = False
    return free.ravel()


def _load_array(frame: Frame, forces: Loads, moments: Loads) -> np.ndarray:
    """(n, 6) nodal loads: forces (N) in columns 0-2, moments (N m) in columns 3-5."""
    loads = np.zeros((len(frame.nodes), 6))
    for name, table, columns in (
        ("forces", forces, slice(0, 3)),
        ("moments", moments, slice(3, 6)),
    ):
        for node, value in (table or {}).items():
            i = _node_id(f"{name} key", node, len(frame.nodes))
            loads[i, columns] += _vector3(f"{name}[{i}]", value)
    return loads


def frame_displacements(frame: Frame, forces: Loads = None, moments: Loads = None) -> np.ndarray:
    """Linear static response (n, 6) to nodal ``forces`` (N) and ``moments`` (N m).

    ``forces``/``moments`` map node ids to 3-vectors in global axes (loads on clamped nodes go
    straight into the supports). Each row of the result is (u (m), theta (rad)) of that node;
    clamped rows are zero. Assembled in long double, solved by Cholesky on the free DOFs with
    iterative refinement.
    """
    loads = _load_array(frame, forces, moments).ravel()
    free = _free_dofs(frame)
    K = _assemble(frame, beam_element_stiffness, np.longdouble)[np.ix_(free, free)]
    u = np.zeros(loads.shape)
    u[free] = _refined_solve(K, loads[free])
    return u.reshape(-1, 6)


def _refined_solve(K_long: np.ndarray, f: np.ndarray, sweeps: int = 3) -> np.ndarray:
    """Cholesky solve in double, refined on residuals of the long-double matrix ``K_long``.

    Stretching is far stiffer than bending in slender rods, so a plain double solve loses the
    digits of their stiffness ratio; the refinement restores them where long double is wider.
    """
    factor = scipy.linalg.cho_factor(K_long.astype(float))
    u = scipy.linalg.cho_solve(factor, f)
    for _ in range(sweeps):
        residual = f.astype(np.longdouble) - K_long @ u.astype(np.longdouble)
        u = u + scipy.linalg.cho_solve(factor, residual.astype(float))
    return u


def frame_modes(frame: Frame, n_modes: int) -> tuple[np.ndarray, np.ndarray]:
    """Lowest ``n_modes`` natural angular frequencies (rad/s) and mode shapes (n_modes, n, 6).

    Generalised eigenproblem K phi = omega^2 M phi on the free DOFs with the consistent masses of
    :func:`beam_element_mass`; shapes are mass-normalised (phi^T M phi = 1). Refine the members
    with :func:`subdivided` first: the frequencies converge as the elements shrink.
    """
    for k, m in enumerate(frame.members):
        _positive(f"members[{k}].section.rho_A", m.section.rho_A)
        _positive(f"members[{k}].section.rho_Jp", m.section.rho_Jp)
    free = _free_dofs(frame)
    n_free = int(free.sum())
    if isinstance(n_modes, bool) or not isinstance(n_modes, int) or not 1 <= n_modes <= n_free:
        raise ValueError(f"n_modes must be an integer in [1, {n_free}], got {n_modes!r}")
    K = _assemble(frame, beam_element_stiffness)[np.ix_(free, free)]
    M = _assemble(frame, beam_element_mass)[np.ix_(free, free)]
    # Solved as M v = mu K v for the largest mu = 1 / omega^2: the stiff stretching modes then
    # sit at tiny mu and cannot pollute the low modes with their rounding (v^T M v = mu).
    mu, vectors = scipy.linalg.eigh(M, K, subset_by_index=[n_free - n_modes, n_free - 1])
    mu, vectors = mu[::-1], vectors[:, ::-1]
    shapes = np.zeros((n_modes, free.size))
    shapes[:, free] = (vectors / np.sqrt(mu)).T
    return 1.0 / np.sqrt(mu), shapes.reshape(n_modes, -1, 6)


# --------------------------------------------------------------------------------------------
# Builders
# --------------------------------------------------------------------------------------------


def _in_plane_normal(tangent: np.ndarray, plane_normal: np.ndarray) -> np.ndarray:
    return np.cross(plane_normal, tangent)


def _planar_members(
    nodes: np.ndarray,
    pairs: Sequence[tuple[int, int]],
    sections: Sequence[Section],
    plane_normal: np.ndarray,
    m1_in_plane: bool,
) -> list[Member]:
    members = []
    for (a, b), section in zip(pairs, sections, strict=True):
        t = nodes[b] - nodes[a]
        m1 = _in_plane_normal(t, plane_normal) if m1_in_plane else plane_normal
        members.append(Member(a, b, section, m1))
    return members


def two_leg_frame(
    length_1: float,
    length_2: float,
    turn_angle: float,
    leg_1: Section,
    leg_2: Section,
    *,
    m1_in_plane: bool = True,
) -> Frame:
    """Two legs in the x-y plane, one member each: node 0 clamp, 1 joint, 2 free tip.

    Leg 1 runs from the clamp (-L1, 0, 0) to the joint at the origin along +x; leg 2 leaves the
    joint along (cos phi, sin phi, 0), phi = ``turn_angle`` (rad, 0 = straight through, positive
    counter-clockwise about +z), to the tip. With ``m1_in_plane`` d1 is each leg's in-plane
    normal (EI1 bends in the plane, EI2 out of it); otherwise d1 = +z and the roles swap.
    """
    L1, L2 = _positive("length_1", length_1), _positive("length_2", length_2)
    phi = _turn_angle(turn_angle)
    nodes = np.array(
        [[-L1, 0.0, 0.0], [0.0, 0.0, 0.0], [L2 * math.cos(phi), L2 * math.sin(phi), 0.0]]
    )
    members = _planar_members(nodes, [(0, 1), (1, 2)], [leg_1, leg_2], np.eye(3)[2], m1_in_plane)
    return Frame(nodes, members, [0])


def y_frame(
    stem_length: float,
    arm_length: float,
    fork_angle: float,
    stem: Section,
    arm: Section,
    *,
    m1_in_plane: bool = True,
) -> Frame:
    """A slingshot Y in the x-z plane: node 0 clamped base, 1 joint, 2 and 3 arm tips.

    The stem runs from the origin up +z to the joint (0, 0, Ls); the arms leave the joint at
    +-alpha/2 from +z (alpha = ``fork_angle``, rad, in (0, 2 pi)), node 2 towards +x, node 3
    towards -x. The plane normal is +y (out of plane); d1 as in :func:`two_leg_frame`.
    """
    Ls, La = _positive("stem_length", stem_length), _positive("arm_length", arm_length)
    alpha = _finite("fork_angle", fork_angle)
    if not 0.0 < alpha < 2.0 * math.pi:
        raise ValueError(f"fork_angle must lie in (0, 2 pi) rad, got {fork_angle!r}")
    sin_h, cos_h = math.sin(alpha / 2.0), math.cos(alpha / 2.0)
    nodes = np.array(
        [
            [0.0, 0.0, 0.0],
            [0.0, 0.0, Ls],
            [La * sin_h, 0.0, Ls + La * cos_h],
            [-La * sin_h, 0.0, Ls + La * cos_h],
        ]
    )
    members = _planar_members(
        nodes, [(0, 1), (1, 2), (1, 3)], [stem, arm, arm], np.eye(3)[1], m1_in_plane
    )
    return Frame(nodes, members, [0])


def _turn_angle(turn_angle: float) -> float:
    phi = _finite("turn_angle", turn_angle)
    if not -math.pi < phi < math.pi:
        raise ValueError(f"turn_angle must lie in (-pi, pi) rad (pi folds the legs), got {phi!r}")
    return phi


# --------------------------------------------------------------------------------------------
# 2. Unit-load method
# --------------------------------------------------------------------------------------------


def two_leg_tip_flexibility(
    length_1: float, length_2: float, turn_angle: float, leg_1: Section, leg_2: Section
) -> np.ndarray:
    """Tip flexibility C (3x3, m/N) of :func:`two_leg_frame` (m1 in plane): u_tip = C F_tip.

    Unit-load method: u_i = sum over legs of int (N n_i / EA + Mt mt_i / GJ + M m_i / EI) ds, with
    (N, Mt, M) the resultants of the tip force F and (n_i, mt_i, m_i) those of a unit force e_i.
    With c = cos phi, s = sin phi, t2 = (c, s), n2 = (-s, c), h = L2 c and, at distance xi from
    the joint along leg 1, the lever (L2 c + xi, L2 s) of the tip:

    * in plane (EI1, EA), F = (Fx, Fy): leg 2 carries N = F.t2 and M = u F.n2 at distance u from
      the tip; leg 1 carries N = Fx and M = (h + xi) Fy - L2 s Fx. Hence
      C_xy = L2^3/(3 EI1_2) n2 n2^T + L2/EA_2 t2 t2^T + L1/EA_1 e_x e_x^T + G / EI1_1,
      G = [[L1 L2^2 s^2, -L2 s (L1 h + L1^2/2)], [., ((L1 + h)^3 - h^3)/3]];
    * out of plane (EI2, GJ), F = Fz: leg 2 bends with M = u Fz; leg 1 bends with
      M = (h + xi) Fz and twists with Mt = L2 s Fz. Hence
      C_zz = L2^3/(3 EI2_2) + ((L1 + h)^3 - h^3)/(3 EI2_1) + L1 L2^2 s^2 / GJ_1.

    The two planes do not couple (C_xz = C_yz = 0). Lengths in m, ``turn_angle`` phi in rad.
    """
    L1, L2 = _positive("length_1", length_1), _positive("length_2", length_2)
    phi = _turn_angle(turn_angle)
    c, s = math.cos(phi), math.sin(phi)
    t2, n2 = np.array([c, s]), np.array([-s, c])
    h = L2 * c
    cubic = ((L1 + h) ** 3 - h**3) / 3.0
    cross_term = -L2 * s * (L1 * h + L1**2 / 2.0)
    leg_1_bending = np.array([[L1 * (L2 * s) ** 2, cross_term], [cross_term, cubic]])
    C = np.zeros((3, 3))
    C[:2, :2] = (
        L2**3 / (3.0 * leg_2.EI1) * np.outer(n2, n2)
        + L2 / leg_2.EA * np.outer(t2, t2)
        + L1 / leg_1.EA * np.diag([1.0, 0.0])
        + leg_1_bending / leg_1.EI1
    )
    C[2, 2] = L2**3 / (3.0 * leg_2.EI2) + cubic / leg_1.EI2 + L1 * (L2 * s) ** 2 / leg_1.GJ
    return C


def two_leg_tip_displacement(
    length_1: float,
    length_2: float,
    turn_angle: float,
    leg_1: Section,
    leg_2: Section,
    force: ArrayLike,
) -> np.ndarray:
    """Tip displacement (3,) in m of :func:`two_leg_frame` under a tip ``force`` (3,) in N."""
    C = two_leg_tip_flexibility(length_1, length_2, turn_angle, leg_1, leg_2)
    return C @ _vector3("force", force)


def _tree_parents(frame: Frame) -> dict[int, tuple[int, int]]:
    """node -> (member index, parent node) on the unique path to the single clamp."""
    if len(frame.clamps) != 1 or len(frame.members) != len(frame.nodes) - 1:
        raise ValueError(
            "the unit-load reference needs a statically determinate frame: a tree of members "
            f"with one clamp (got {len(frame.members)} members, {len(frame.nodes)} nodes, "
            f"clamps {list(frame.clamps)})"
        )
    adjacent = _neighbours(frame)
    parents: dict[int, tuple[int, int]] = {}
    stack = [frame.clamps[0]]
    while stack:
        node = stack.pop()
        for k, other in adjacent[node]:
            if other != frame.clamps[0] and other not in parents:
                parents[other] = (k, node)
                stack.append(other)
    return parents


def _path_members(node: int, parents: dict[int, tuple[int, int]]) -> set[int]:
    path = set()
    while node in parents:
        k, node = parents[node]
        path.add(k)
    return path


def _resultant_coefficients(
    origin: np.ndarray, tangent: np.ndarray, points: np.ndarray, loads: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(A, B, N) with moment A - s B and axial force N at origin + s t, for loads beyond it."""
    forces, moments = loads[:, :3], loads[:, 3:]
    total = forces.sum(axis=0)
    A = np.cross(points - origin, forces).sum(axis=0) + moments.sum(axis=0)
    return A, np.cross(tangent, total), np.array(total @ tangent)


def unit_load_displacement(
    frame: Frame, node: int, forces: Loads = None, moments: Loads = None
) -> np.ndarray:
    """Displacement and rotation (6,) of ``node`` (m, rad) by the unit-load method.

    For a tree with one clamp the resultants are statics: at the point x = a + s t of a member
    (a its end towards the clamp), the loads beyond it give the moment
    M(s) = sum (p - a) x F + sum M_p - s t x sum F = A - s B and the axial force N = t . sum F.
    The virtual unit force e_i at the node gives (A_v, B_v, N_v) = ((q - a) x e_i, t x e_i, t_i),
    a virtual unit moment (e_i, 0, 0). Virtual work over the members on the node's path:
    u_i = sum int_0^L [(A - s B) W (A_v - s B_v) + N N_v / EA] ds
        = sum [L A W A_v - L^2/2 (A W B_v + B W A_v) + L^3/3 B W B_v + L N N_v / EA],
    with the section compliance W = t t^T / GJ + d1 d1^T / EI2 + d2 d2^T / EI1.
    """
    parents = _tree_parents(frame)
    target = _node_id("node", node, len(frame.nodes))
    loads = _load_array(frame, forces, moments)
    load_paths = {p: _path_members(p, parents) for p in np.flatnonzero(np.any(loads, axis=1))}
    result = np.zeros(6)
    for k in _path_members(target, parents):
        result += _member_virtual_work(frame, k, parents, target, loads, load_paths)
    return result


def _member_virtual_work(
    frame: Frame,
    k: int,
    parents: dict[int, tuple[int, int]],
    target: int,
    loads: np.ndarray,
    load_paths: dict[int, set[int]],
) -> np.ndarray:
    """One member's term of :func:`unit_load_displacement` for the 6 virtual unit loads."""
    m = frame.members[k]
    near, far = (m.a, m.b) if parents.get(m.b, (None,))[0] == k else (m.b, m.a)
    L, axes = _member_axes(frame.nodes[near], frame.nodes[far], m.m1_dir)
    t, origin = axes[0], frame.nodes[near]
    W = axes.T @ np.diag([1.0 / m.section.GJ, 1.0 / m.section.EI2, 1.0 / m.section.EI1]) @ axes
    beyond = [p for p, path in load_paths.items() if k in path]
    A, B, N = _resultant_coefficients(origin, t, frame.nodes[beyond], loads[beyond])
    eye = np.eye(3)
    A_v = np.vstack([np.cross(frame.nodes[target] - origin, eye), eye])
    B_v = np.vstack([np.cross(t, eye), np.zeros((3, 3))])
    N_v = np.r_[t, np.zeros(3)]
    bending = L * A_v @ W @ A - L**2 / 2.0 * (B_v @ W @ A + A_v @ W @ B) + L**3 / 3.0 * B_v @ W @ B
    return bending + L * N * N_v / m.section.EA


# --------------------------------------------------------------------------------------------
# 3. Continuum modal solution of the L-frame
# --------------------------------------------------------------------------------------------


def _clamped_beam(beta: float, L: float) -> np.ndarray:
    """Rows w, w', w'', w''' at x = L of (cos bx - cosh bx, sin bx - sinh bx) / cosh bL.

    Both vanish with their slope at the clamp x = 0; the positive scale keeps them O(1).
    """
    b = beta
    c, s, ch, sh = math.cos(b * L), math.sin(b * L), math.cosh(b * L), math.sinh(b * L)
    rows = np.array(
        [
            [c - ch, s - sh],
            [-b * (s + sh), b * (c - ch)],
            [-(b**2) * (c + ch), -(b**2) * (s + sh)],
            [b**3 * (s - sh), -(b**3) * (c + ch)],
        ]
    )
    return rows / ch


def _free_beam(beta: float, L: float) -> np.ndarray:
    """Rows w, w', w'', w''' (d/dy) at y = 0 of (cos bz + cosh bz, sin bz + sinh bz) / cosh bL.

    z = L - y is the distance from the free tip y = L, where w'' = w''' = 0 by construction.
    """
    b = beta
    c, s, ch, sh = math.cos(b * L), math.sin(b * L), math.cosh(b * L), math.sinh(b * L)
    d_dz = np.array(
        [
            [c + ch, s + sh],
            [b * (sh - s), b * (c + ch)],
            [b**2 * (ch - c), b**2 * (sh - s)],
            [b**3 * (s + sh), b**3 * (ch - c)],
        ]
    )
    return np.diag([1.0, -1.0, 1.0, -1.0]) @ d_dz / ch


def _clamped_wave(k: float, L: float) -> np.ndarray:
    """Value and d/dx at x = L of sin(k x) / (k L): zero at the clamp, slope 1/L at k -> 0."""
    return np.array([math.sin(k * L) / (k * L), math.cos(k * L) / L])


def _free_wave(k: float, L: float) -> np.ndarray:
    """Value and d/dy at y = 0 of cos(k (L - y)): zero gradient at the free tip y = L."""
    return np.array([math.cos(k * L), k * math.sin(k * L)])


@dataclass(frozen=True)
class _JointRows:
    """One leg's fields at the joint: bending rows (4, 2) and second-order field rows (2,)."""

    beam: np.ndarray
    wave: np.ndarray


def _out_of_plane_wavenumbers(omega: float, leg: Section) -> tuple[float, float]:
    """(beta, k) in 1/m: EI2 beta^4 = rho_A omega^2 (bending), GJ k^2 = rho_Jp omega^2 (twist)."""
    return (leg.rho_A * omega**2 / leg.EI2) ** 0.25, omega * math.sqrt(leg.rho_Jp / leg.GJ)


def _in_plane_wavenumbers(omega: float, leg: Section) -> tuple[float, float]:
    """(beta, k) in 1/m: EI1 beta^4 = rho_A omega^2 (bending), EA k^2 = rho_A omega^2 (stretch)."""
    return (leg.rho_A * omega**2 / leg.EI1) ** 0.25, omega * math.sqrt(leg.rho_A / leg.EA)


Wavenumbers = Callable[[float, Section], tuple[float, float]]


def _joint_rows(
    wavenumbers: Wavenumbers, omega: float, L1: float, L2: float, legs: tuple[Section, Section]
) -> tuple[_JointRows, _JointRows]:
    """Joint-end rows of leg 1 (clamped bases) and leg 2 (free-tip bases) at ``omega``."""
    beta_1, k_1 = wavenumbers(omega, legs[0])
    beta_2, k_2 = wavenumbers(omega, legs[1])
    return (
        _JointRows(_clamped_beam(beta_1, L1), _clamped_wave(k_1, L1)),
        _JointRows(_free_beam(beta_2, L2), _free_wave(k_2, L2)),
    )


def _out_of_plane_matrix(
    omega: float, L1: float, L2: float, legs: tuple[Section, Section]
) -> np.ndarray:
    """6x6 joint matrix, columns (a1, a2, a3, b1, b2, b3), rows scaled to O(1).

    Leg 1 along x, x measured from its clamp: deflection (along z) w1 = a1 f1 + a2 f2, twist
    th1 = a3 g; leg 2 along y, y measured from the joint: w2 = b1 h1 + b2 h2, twist th2 = b3 q
    (the bases above; EI is each leg's EI2, subscripts _1 and _2 name the legs). Rotations at
    the joint: about x, th1 = w2'; about y, -w1' = th2. Resultants (the part beyond a section on
    the part before, from M' + t x F = 0): leg 1 moment (GJ th1', -EI w1'', 0), shear -EI w1''';
    leg 2 moment (EI w2'', GJ th2', 0), shear -EI w2'''. Rows: w1 = w2, th1 = w2', -w1' = th2,
    -EI_1 w1''' = -EI_2 w2''', GJ_1 th1' = EI_2 w2'', -EI_1 w1'' = GJ_2 th2'.
    """
    one, two = _joint_rows(_out_of_plane_wavenumbers, omega, L1, L2, legs)
    L, S = max(L1, L2), legs[0].EI2
    B1, B2, T1, T2 = legs[0].EI2 / S, legs[1].EI2 / S, legs[0].GJ / S, legs[1].GJ / S
    A = np.zeros((6, 6))
    A[0, :2], A[0, 3:5] = one.beam[0] / L, -two.beam[0] / L
    A[1, 2], A[1, 3:5] = one.wave[0], -two.beam[1]
    A[2, :2], A[2, 5] = -one.beam[1], -two.wave[0]
    A[3, :2], A[3, 3:5] = -B1 * one.beam[3] * L**2, B2 * two.beam[3] * L**2
    A[4, 2], A[4, 3:5] = T1 * one.wave[1] * L, -B2 * two.beam[2] * L
    A[5, :2], A[5, 5] = -B1 * one.beam[2] * L, -T2 * two.wave[1] * L
    return A


def _in_plane_matrix(
    omega: float, L1: float, L2: float, legs: tuple[Section, Section]
) -> np.ndarray:
    """6x6 joint matrix, columns (a1, a2, a3, b1, b2, b3), rows scaled to O(1).

    Leg 1 along x from its clamp: transverse v1 = a1 f1 + a2 f2 (along y), axial u1 = a3 g;
    leg 2 along y from the joint: transverse u2 = b1 h1 + b2 h2 (along x), axial v2 = b3 q
    (EI is each leg's EI1). Rotation about z: v1' = theta = -u2'. Resultants as in
    ``_out_of_plane_matrix``: leg 1 force (EA u1', -EI v1''', 0) and
    moment EI v1''; leg 2 force (-EI u2''', EA v2', 0) and moment -EI u2''. Rows: u1 = u2,
    v1 = v2, v1' = -u2', EA_1 u1' = -EI_2 u2''', -EI_1 v1''' = EA_2 v2', EI_1 v1'' = -EI_2 u2''.
    """
    one, two = _joint_rows(_in_plane_wavenumbers, omega, L1, L2, legs)
    L, S = max(L1, L2), legs[0].EI1
    B1, B2 = legs[0].EI1 / S, legs[1].EI1 / S
    X1, X2 = legs[0].EA * L**2 / S, legs[1].EA * L**2 / S
    A = np.zeros((6, 6))
    A[0, 2], A[0, 3:5] = one.wave[0] / L, -two.beam[0] / L
    A[1, :2], A[1, 5] = one.beam[0] / L, -two.wave[0] / L
    A[2, :2], A[2, 3:5] = one.beam[1], two.beam[1]
    A[3, 2], A[3, 3:5] = X1 * one.wave[1], B2 * two.beam[3] * L**2
    A[4, :2], A[4, 5] = -B1 * one.beam[3] * L**2, -X2 * two.wave[1]
    A[5, :2], A[5, 3:5] = B1 * one.beam[2] * L, B2 * two.beam[2] * L
    return A


def _lowest_roots(
    determinant: Callable[[float], float], omega_unit: float, n_roots: int
) -> np.ndarray:
    """First n sign changes of determinant(omega), refined by brentq.

    Scanned on omega = (x^2) omega_unit with x = beta L in steps of 0.01, fine against the
    spacing of about pi in beta L between the bending roots of a leg; roots closer than a step
    would be missed (the finite-element cross-check guards against that).
    """
    roots: list[float] = []
    x_prev, f_prev = 0.01, determinant(1e-4 * omega_unit)
    x = x_prev
    while len(roots) < n_roots:
        x += 0.01
        if x > 1e3:
            raise RuntimeError(f"found {len(roots)} of {n_roots} frequencies below beta L = 1e3")
        f = determinant(x**2 * omega_unit)
        if f == 0.0 or f * f_prev < 0.0:
            lo, hi = x_prev**2 * omega_unit, x**2 * omega_unit
            roots.append(brentq(determinant, lo, hi, xtol=1e-14 * hi, rtol=1e-15))
        x_prev, f_prev = x, f
    return np.array(roots)


JointMatrix = Callable[[float, float, float, tuple[Section, Section]], np.ndarray]


def _l_frame_frequencies(
    matrix: JointMatrix, L1: float, L2: float, legs: tuple[Section, Section], n: int
) -> np.ndarray:
    """Lowest n roots of det matrix(omega) = 0, scanned in units of the softer leg's scale."""
    for name, leg in zip(("leg_1", "leg_2"), legs, strict=True):
        _positive(f"{name}.rho_A", leg.rho_A)
        _positive(f"{name}.rho_Jp", leg.rho_Jp)
    if isinstance(n, bool) or not isinstance(n, int) or n < 1:
        raise ValueError(f"n_modes must be an integer >= 1, got {n!r}")
    L = max(L1, L2)
    omega_unit = min(math.sqrt(min(g.EI1, g.EI2) / g.rho_A) for g in legs) / L**2
    return _lowest_roots(lambda w: float(np.linalg.det(matrix(w, L1, L2, legs))), omega_unit, n)


def l_frame_out_of_plane_frequencies(
    length_1: float, length_2: float, leg_1: Section, leg_2: Section, n_modes: int = 1
) -> np.ndarray:
    """Lowest out-of-plane angular frequencies (rad/s) of the L-frame, continuum theory.

    :func:`two_leg_frame` at phi = pi/2 (m1 in plane): leg 1 of length L1 clamped at its far end,
    leg 2 of length L2 free. Out of plane, each leg bends with EI2 (EI2 w'''' = rho_A omega^2 w)
    and twists with GJ (GJ th'' + rho_Jp omega^2 th = 0); bending of one leg and twist of the
    other meet at the joint. The bases satisfy the clamp and free-tip conditions; the 6 joint
    conditions (continuity of w and both rotations, balance of force and both moments, rows in
    ``_out_of_plane_matrix``) give det = 0. Lengths in m.
    """
    L1, L2 = _positive("length_1", length_1), _positive("length_2", length_2)
    return _l_frame_frequencies(_out_of_plane_matrix, L1, L2, (leg_1, leg_2), n_modes)


def l_frame_in_plane_frequencies(
    length_1: float, length_2: float, leg_1: Section, leg_2: Section, n_modes: int = 1
) -> np.ndarray:
    """Lowest in-plane angular frequencies (rad/s) of the L-frame, continuum theory.

    As :func:`l_frame_out_of_plane_frequencies` in the frame's plane: each leg bends with EI1 and
    stretches as a bar (EA u'' + rho_A omega^2 u = 0); the bending of one leg drives the stretch
    of the other at the joint (rows in ``_in_plane_matrix``).
    """
    L1, L2 = _positive("length_1", length_1), _positive("length_2", length_2)
    return _l_frame_frequencies(_in_plane_matrix, L1, L2, (leg_1, leg_2), n_modes)
