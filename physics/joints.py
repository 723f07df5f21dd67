"""Rigid joints between rods: one spring per joint with the exact stiffness of its half-edges.

A joint is a node shared by the ends of two or more rods. Near it, each rod ``i`` is represented
by the half of its end edge next to the joint, a short straight beam of length ``l_i / 2`` whose
rotational compliance (rad per N m, in the global axes) is

    C_i = l_i / 2 (m2 m2^T / EI1 + m1 m1^T / EI2 + t t^T / GJ)

with ``(t, m1, m2)`` the end edge's material frame at rest (a moment about ``m2`` bends the rod
along ``m1``, resisted by ``EI1``). The half-edges meet at a rigid joint that may itself turn: if
the end frames turn by ``omega_i`` and the joint by ``omega_J``, the joint stores
``1/2 sum_i (omega_i - omega_J)^T C_i^-1 (omega_i - omega_J)``. Minimising over ``omega_J`` (the
joint carries no load of its own) leaves a quadratic form in the rotations relative to one end
frame, the *hub*, ``rho_i = omega_i - omega_hub``:

    E_J = 1/2 rho^T H_rho rho,   H_rho[i, j] = delta_ij K_i - K_i S^-1 K_j,   K_i = C_i^-1,

with ``S`` the sum of all ``K_i`` (hub included) and ``i, j`` over the other rods. For two rods
this is ``(C_hub + C_i)^-1``, the two half-edges in series; for three or more it is the star of
half-edges, which no set of pairwise springs reproduces once the rods' axes differ.

The rotations are measured with the discrete-elastic-rods stencil between the hub's end edge
and rod ``i``'s end edge (``physics/bending.py``): its material curvatures and twist
``w_i = (kappa1, kappa2, tau)`` change by ``A_i rho_i`` to first order, ``A_i`` the stencil's
derivative under a rigid rotation of edge ``i`` about the joint at rest. The joint energy is

    E_J = 1/2 (w - w_rest)^T H (w - w_rest),   H = A^-T H_rho A^-1   (block-wise),

frame-indifferent like every stencil energy, exact in linear theory at any joint angle and in
every direction, and, for two collinear rods, today's straight stencil: ``A`` maps the rotation
onto its components along ``m2``, ``-m1`` and ``t``, and ``H`` is diagonal with the series
stiffness of the two half-edges. Its error under refinement is that of the half-edges, second
order, as for a clamp (``docs/engine.md``, "Joints"). A planar network measures the in-plane
rotation by the stencil's ``kappa = 2 tan(phi / 2)``, whose derivative ``sec^2(phi / 2)`` at a
kink is exactly what ``A`` removes.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from physics import bending

MIN_JOINT_ANGLE_DEG = 1.0  # rods closer than this at a joint are folded back onto each other


@dataclass(frozen=True)
class Incidence:
    """A rod end at a joint: the rod, its end edge, the node at the edge's other end, and the
    unit direction from the joint along the rod (at rest)."""

    rod: int
    edge: int
    far: int
    points_in: bool
    direction: np.ndarray


@dataclass(frozen=True)
class JointSprings:
    """The joints' stencils and stiffness matrices, in the form the assembly kernels take.

    Attributes:
        stencils: per stencil ``(far_hub, joint, far_i, hub edge, edge i, sign_hub, sign_i,
            voronoi)``: the hub's end edge runs ``far_hub -> joint``, edge ``i`` ``joint ->
            far_i``; a sign is -1 where the stored edge points the other way.
        sizes: stencils per joint.
        matrices: per joint the symmetric ``H`` (N m), ``(3 n, 3 n)`` in 3-D or ``(n, n)`` in a
            planar network, ``n`` its stencils; the measures of stencil ``s`` are rows
            ``3 s .. 3 s + 2`` (kappa1, kappa2, twist) or row ``s`` (kappa).
        joints: the joint node of each joint.
        rods: per joint the rods it joins, the hub first.
        stiffnesses: per joint the half-edges' rotational stiffnesses ``K_i`` (hub first).
        slopes: per joint the stencils' ``A_i``.
    """

    stencils: list[tuple]
    sizes: list[int]
    matrices: list[np.ndarray]
    joints: list[int]
    rods: list[list[int]]
    stiffnesses: list[list[np.ndarray]]
    slopes: list[list[np.ndarray]]

    def rod_shares(self, joint: int, dw: np.ndarray) -> np.ndarray:
        """Energy (J) of each half-edge of ``joint`` (order of ``rods``) at the measure changes
        ``dw`` of its stencils: ``1/2 (rho_i - omega_J)^T K_i (rho_i - omega_J)`` with the joint's
        rotation ``omega_J`` that minimises the total (the module docstring); they sum to
        ``1/2 dw^T H dw``."""
        stiff, slopes = self.stiffnesses[joint], self.slopes[joint]
        d = stiff[0].shape[0]
        rho = [np.zeros(d)] + [
            np.linalg.solve(a, dw[d * i : d * i + d]) for i, a in enumerate(slopes)
        ]
        omega = np.linalg.solve(sum(stiff), sum(k @ r for k, r in zip(stiff, rho, strict=True)))
        return np.array(
            [0.5 * (r - omega) @ k @ (r - omega) for k, r in zip(stiff, rho, strict=True)]
        )


def incidences(network, rod_edges, edge_nodes, x0) -> dict[int, list[Incidence]]:
    """Every node where two or more rod ends meet, with the rod ends there."""
    ends: dict[int, list[Incidence]] = {}
    for rod in network.rods:
        edges = rod_edges[rod.index]
        for node, edge, points_in in (
            (rod.nodes[0], edges[0], False),
            (rod.nodes[-1], edges[-1], True),
        ):
            a, b = edge_nodes[edge]
            far = a if points_in else b
            d = x0[far] - x0[node]
            ends.setdefault(node, []).append(
                Incidence(rod.index, int(edge), int(far), points_in, d / np.linalg.norm(d))
            )
    return {node: inc for node, inc in ends.items() if len(inc) >= 2}


def build_joint_springs(model, network, stiffness) -> JointSprings:
    """The spring of every joint between rods that bend (a rod without bending stiffness, such
    as a cable, is hinged there); ``stiffness(rod) -> (EI1, EI2, GJ)``."""
    out = JointSprings([], [], [], [], [], [], [])
    for node, incident in incidences(network, model.rod_edges, model.edge_nodes, model.x0).items():
        bending_ends = [inc for inc in incident if stiffness(inc.rod).any()]
        if len(bending_ends) < 2:
            continue
        _check_angles(network, node, bending_ends)
        hub = max(bending_ends, key=lambda h: _min_angle(h, bending_ends))
        others = [inc for inc in bending_ends if inc is not hub]
        stencils = [_stencil(model, node, hub, inc) for inc in others]
        compliances = [_compliance(model, inc, stiffness(inc.rod)) for inc in [hub, *others]]
        stiff = [np.linalg.inv(np.atleast_2d(c)) for c in compliances]
        slopes = [np.atleast_2d(_rotation_slope(model, st)) for st in stencils]
        out.stencils.extend(stencils)
        out.sizes.append(len(stencils))
        out.matrices.append(_measure_stiffness(stiff, slopes))
        out.joints.append(node)
        out.rods.append([inc.rod for inc in [hub, *others]])
        out.stiffnesses.append(stiff)
        out.slopes.append(slopes)
    return out


def _check_angles(network, node: int, ends: list[Incidence]) -> None:
    for i, a in enumerate(ends):
        for b in ends[i + 1 :]:
            angle = math.degrees(math.acos(np.clip(a.direction @ b.direction, -1.0, 1.0)))
            if angle < MIN_JOINT_ANGLE_DEG:
                label = f"node {node}" + (
                    f" (joint {network.joints.index(node)})" if node in network.joints else ""
                )
                raise ValueError(
                    f"the joint at {label}: rods {a.rod} and {b.rod} meet at an angle of "
                    f"{angle:.3g} deg, folded back onto each other; the angle between two rods "
                    f"at a joint must be at least {MIN_JOINT_ANGLE_DEG:g} deg"
                )


def _min_angle(hub: Incidence, ends: list[Incidence]) -> float:
    """Smallest angle (rad) between ``hub`` and the other rods (the hub keeps away from kinks
    that are nearly folded, where the stencil is least well conditioned)."""
    return min(
        math.acos(np.clip(hub.direction @ e.direction, -1.0, 1.0)) for e in ends if e is not hub
    )


def _stencil(model, node: int, hub: Incidence, other: Incidence) -> tuple:
    voronoi = 0.5 * (model.rest_length[hub.edge] + model.rest_length[other.edge])
    sign_hub = 1.0 if hub.points_in else -1.0
    sign_other = -1.0 if other.points_in else 1.0
    return (hub.far, node, other.far, hub.edge, other.edge, sign_hub, sign_other, voronoi)


def _rest_frame(model, edge: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Tangent and material directors of ``edge`` at rest (twist angle 0)."""
    t, u = model.t0[edge], model.u0[edge]
    return t, u, np.cross(t, u)


def _compliance(model, inc: Incidence, k: np.ndarray):
    """Rotational compliance (rad / (N m)) of the half end edge next to the joint."""
    half = 0.5 * model.rest_length[inc.edge]
    if model.planar:
        return half / k[0]
    t, m1, m2 = _rest_frame(model, inc.edge)
    return half * (np.outer(m2, m2) / k[0] + np.outer(m1, m1) / k[1] + np.outer(t, t) / k[2])


def _rotation_slope(model, stencil: tuple):
    """``A``: the change of the stencil's measures per rotation (rad) of its second edge about
    the joint, at rest: (3, 3) against the rotation vector in 3-D, a number in a planar network.
    """
    n0, n1, n2, ea, eb, sa, sb, _ = stencil
    x = model.x0
    arm = x[n2] - x[n1]
    if model.planar:
        gk, hk, work = np.empty(6), np.empty((6, 6)), np.empty((4, 4))
        bending.planar_curvature_terms(x[n0], x[n1], x[n2], gk, hk, work, False)
        return float(gk[4:6] @ np.array([-arm[1], arm[0]]))
    (_, m1e, m2e), (tb, m1f, m2f) = _rest_frame(model, ea), _rest_frame(model, eb)
    g = np.empty((3, 11))
    points = [tuple(map(float, x[n])) for n in (n0, n1, n2)]
    directors = [tuple(map(float, d)) for d in (m1e, m2e, m1f, m2f)]
    bending.bend_twist_terms(
        *points, *directors, sa, sb, 0.0, 0.0, 0.0, g[0], g[1], g[2], np.empty((11, 11)),
        np.empty((7, 3, 3)), False,
    )  # fmt: skip
    axes = np.eye(3)
    moved = np.column_stack([np.cross(axes[k], arm) for k in range(3)])  # d x_far / d rho
    return g[:, 6:9] @ moved + np.outer(g[:, 10], tb)  # a turn about the stored tangent twists


def _measure_stiffness(stiff: list[np.ndarray], slopes: list[np.ndarray]) -> np.ndarray:
    """``H`` of the module docstring from the half-edges' stiffnesses ``K_i`` (hub first) and
    the stencils' slopes ``A_i``."""
    total_inv = np.linalg.inv(sum(stiff))
    d = stiff[0].shape[0]
    n = len(slopes)
    h_rho = np.zeros((d * n, d * n))
    for i in range(n):
        for j in range(n):
            block = -stiff[1 + i] @ total_inv @ stiff[1 + j]
            if i == j:
                block = block + stiff[1 + i]
            h_rho[d * i : d * i + d, d * j : d * j + d] = block
    a_inv = np.zeros((d * n, d * n))
    for i, a in enumerate(slopes):
        a_inv[d * i : d * i + d, d * i : d * i + d] = np.linalg.inv(a)
    h = a_inv.T @ h_rho @ a_inv
    return 0.5 * (h + h.T)
