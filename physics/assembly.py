"""Fused kernels: residual, incremental potential and banded Jacobian in one compiled pass.

:meth:`physics.model.Model.evaluate` calls one of these per Newton iteration, so the hot path is a
single call with no Python-level loops or temporary arrays. Both evaluate

    r(y) = c M (y - y_tilde) + grad E(y) - f_dead - f_moments(y),

and the potential ``c/2 |y - y_tilde|_M^2 + E(y) - f_dead . y - sum M_k phi_k`` whose
gradient it is; the rows and columns of fixed DOFs become identity rows.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from physics.banded import impose_fixed
from physics.bending import bend_twist_stencil, planar_bend_stencil
from physics.frames import material_frames, reference_twist, transport_frames
from physics.stretching import stretch_edge


@njit(cache=True)
def _scatter(r, ab, offset, want_jac, dofs, g, h):
    m = dofs.shape[0]
    for p in range(m):
        i = dofs[p]
        r[i] += g[p]
        if want_jac:
            for q in range(m):
                j = dofs[q]
                ab[offset + i - j, j] += h[p, q]


@njit(cache=True)
def _stretch_all(
    x,
    edge_nodes,
    rest_length,
    axial,
    tension_only,
    neo_hookean,
    stretch_dofs,
    r,
    ab,
    offset,
    want_jac,
    energy,
):
    d = x.shape[1]
    g = np.empty(2 * d)
    h = np.empty((2 * d, 2 * d))
    total = 0.0
    for j in range(stretch_dofs.shape[0]):
        en = stretch_edge(
            x[edge_nodes[j, 0]],
            x[edge_nodes[j, 1]],
            rest_length[j],
            axial[j],
            tension_only[j],
            neo_hookean[j],
            g,
            h,
        )
        total += en
        _scatter(r, ab, offset, want_jac, stretch_dofs[j], g, h)
    energy[0] = total


@njit(cache=True)
def _inertia_and_loads(y, mass, c, y_tilde, dead, r, ab, offset, want_jac):
    """Add ``c M (y - y_tilde) - f_dead``; return its part of the potential."""
    potential = 0.0
    for i in range(y.shape[0]):
        dy = y[i] - y_tilde[i]
        r[i] += c * mass[i] * dy - dead[i]
        potential += 0.5 * c * mass[i] * dy * dy - dead[i] * y[i]
        if want_jac:
            ab[offset, i] += c * mass[i]
    return potential


@njit(cache=True)
def _finish(r, ab, offset, half_width, fixed_dofs, want_jac, constrain):
    if want_jac:
        impose_fixed(ab, offset, half_width, fixed_dofs, r)
    elif constrain:
        for i in fixed_dofs:
            r[i] = 0.0


@njit(cache=True)
def assemble_planar(
    y,
    node_dofs,
    edge_nodes,
    src_tangents,
    src_angles,
    rest_length,
    axial,
    tension_only,
    neo_hookean,
    stretch_dofs,
    st_nodes,
    bend_k,
    kappa_bar,
    bend_dofs,
    moment_edges,
    moment_values,
    mass,
    c,
    y_tilde,
    dead,
    fixed_dofs,
    constrain,
    want_jac,
    ab,
    offset,
    half_width,
    r,
    tangents,
    angles,
    energy,
):
    """Planar model. Fills ``r``, the band ``ab``, tangents, unwrapped edge angles and
    ``energy`` = (stretch, bend, twist = 0); returns the potential (J).

    ``bend_k`` is EI / l per stencil (N m).
    """
    x = np.empty((node_dofs.shape[0], 2))
    for n in range(node_dofs.shape[0]):
        x[n, 0] = y[node_dofs[n, 0]]
        x[n, 1] = y[node_dofs[n, 1]]
    r[:] = 0.0
    if want_jac:
        ab[:, :] = 0.0
    for j in range(edge_nodes.shape[0]):
        e0 = x[edge_nodes[j, 1], 0] - x[edge_nodes[j, 0], 0]
        e1 = x[edge_nodes[j, 1], 1] - x[edge_nodes[j, 0], 1]
        ln = np.sqrt(e0 * e0 + e1 * e1)
        tangents[j, 0], tangents[j, 1] = e0 / ln, e1 / ln
        ts0, ts1 = src_tangents[j, 0], src_tangents[j, 1]
        angles[j] = src_angles[j] + np.arctan2(ts0 * e1 - ts1 * e0, ts0 * e0 + ts1 * e1)
    _stretch_all(
        x,
        edge_nodes,
        rest_length,
        axial,
        tension_only,
        neo_hookean,
        stretch_dofs,
        r,
        ab,
        offset,
        want_jac,
        energy,
    )
    g = np.empty(6)
    h = np.empty((6, 6))
    work = np.empty((8, 4))
    e_bend = 0.0
    for k in range(st_nodes.shape[0]):
        e_bend += planar_bend_stencil(
            x[st_nodes[k, 0]],
            x[st_nodes[k, 1]],
            x[st_nodes[k, 2]],
            bend_k[k],
            kappa_bar[k],
            g,
            h,
            work,
        )
        _scatter(r, ab, offset, want_jac, bend_dofs[k], g, h)
    energy[1] = e_bend
    energy[2] = 0.0
    potential = energy[0] + e_bend
    potential += _end_moments(
        x, edge_nodes, node_dofs, angles, moment_edges, moment_values, r, ab, offset, want_jac
    )
    potential += _inertia_and_loads(y, mass, c, y_tilde, dead, r, ab, offset, want_jac)
    _finish(r, ab, offset, half_width, fixed_dofs, want_jac, constrain)
    return potential


@njit(cache=True)
def _end_moments(
    x, edge_nodes, node_dofs, angles, moment_edges, moment_values, r, ab, offset, want_jac
):
    """Dead in-plane moments: potential ``-M phi`` of the unwrapped edge angle ``phi``."""
    potential = 0.0
    g = np.empty(4)
    h = np.empty((4, 4))
    dofs = np.empty(4, dtype=np.int64)
    for k in range(moment_edges.shape[0]):
        j = moment_edges[k]
        mom = moment_values[k]
        a, b = edge_nodes[j, 0], edge_nodes[j, 1]
        e0, e1 = x[b, 0] - x[a, 0], x[b, 1] - x[a, 1]
        r2 = e0 * e0 + e1 * e1
        d0, d1 = -e1 / r2, e0 / r2
        h00, h11, h01 = 2 * e0 * e1 / r2**2, -2 * e0 * e1 / r2**2, (e1 * e1 - e0 * e0) / r2**2
        hh = ((h00, h01), (h01, h11))
        g[0], g[1], g[2], g[3] = mom * d0, mom * d1, -mom * d0, -mom * d1
        for p in range(2):
            for q in range(2):
                v = -mom * hh[p][q]
                h[p, q] = v
                h[2 + p, 2 + q] = v
                h[p, 2 + q] = -v
                h[2 + p, q] = -v
        dofs[0], dofs[1] = node_dofs[a, 0], node_dofs[a, 1]
        dofs[2], dofs[3] = node_dofs[b, 0], node_dofs[b, 1]
        _scatter(r, ab, offset, want_jac, dofs, g, h)
        potential -= mom * angles[j]
    return potential


@njit(cache=True)
def assemble_3d(
    y,
    node_dofs,
    edge_dofs,
    edge_nodes,
    src_tangents,
    src_directors,
    src_twist,
    rest_length,
    axial,
    tension_only,
    neo_hookean,
    stretch_dofs,
    st_nodes,
    st_edges,
    st_signs,
    bend_k,
    twist_k,
    kappa_bar,
    twist_bar,
    bend_dofs,
    mass,
    c,
    y_tilde,
    dead,
    fixed_dofs,
    constrain,
    want_jac,
    ab,
    offset,
    half_width,
    r,
    tangents,
    directors,
    twist,
    energy,
):
    """3-D model. Fills ``r``, the band ``ab``, the transported frames, the reference twists and
    ``energy`` = (stretch, bend, twist); returns the potential (J).

    ``bend_k`` (n, 2) is EI1 / l, EI2 / l and ``twist_k`` GJ / l per stencil (N m).
    """
    n_nodes = node_dofs.shape[0]
    x = np.empty((n_nodes, 3))
    for n in range(n_nodes):
        for p in range(3):
            x[n, p] = y[node_dofs[n, p]]
    theta = np.empty(edge_dofs.shape[0])
    for j in range(edge_dofs.shape[0]):
        theta[j] = y[edge_dofs[j]]
    transport_frames(x, edge_nodes, src_tangents, src_directors, tangents, directors)
    m1 = np.empty_like(tangents)
    m2 = np.empty_like(tangents)
    material_frames(tangents, directors, theta, m1, m2)
    reference_twist(tangents, directors, st_edges, st_signs, src_twist, twist)
    r[:] = 0.0
    if want_jac:
        ab[:, :] = 0.0
    _stretch_all(
        x,
        edge_nodes,
        rest_length,
        axial,
        tension_only,
        neo_hookean,
        stretch_dofs,
        r,
        ab,
        offset,
        want_jac,
        energy,
    )
    g = np.empty(11)
    h = np.empty((11, 11))
    g1 = np.empty(11)
    g2 = np.empty(11)
    gt = np.empty(11)
    acc = np.empty((7, 3, 3))
    w = np.empty((16, 3))
    e_bend = 0.0
    e_twist = 0.0
    for k in range(st_nodes.shape[0]):
        ea, eb = st_edges[k, 0], st_edges[k, 1]
        sa, sb = st_signs[k, 0], st_signs[k, 1]
        tau = sb * theta[eb] - sa * theta[ea] + twist[k]
        eb_k, et_k = bend_twist_stencil(
            x[st_nodes[k, 0]],
            x[st_nodes[k, 1]],
            x[st_nodes[k, 2]],
            m1[ea],
            m2[ea],
            m1[eb],
            m2[eb],
            sa,
            sb,
            tau,
            bend_k[k, 0],
            bend_k[k, 1],
            twist_k[k],
            kappa_bar[k, 0],
            kappa_bar[k, 1],
            twist_bar[k],
            g,
            h,
            g1,
            g2,
            gt,
            acc,
            w,
            want_jac,
        )
        e_bend += eb_k
        e_twist += et_k
        _scatter(r, ab, offset, want_jac, bend_dofs[k], g, h)
    energy[1] = e_bend
    energy[2] = e_twist
    potential = energy[0] + e_bend + e_twist
    potential += _inertia_and_loads(y, mass, c, y_tilde, dead, r, ab, offset, want_jac)
    _finish(r, ab, offset, half_width, fixed_dofs, want_jac, constrain)
    return potential
