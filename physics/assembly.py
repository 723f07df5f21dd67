"""Fused kernels: residual, incremental potential and banded Jacobian in one compiled pass.

:meth:`physics.model.Model.assemble` calls one of these per Newton iteration, so the hot path is a
single call with no Python-level loops or temporary arrays. Both evaluate

    r(y) = c M (y - y_tilde) + grad E(y) - f_dead - f_moments(y),

and the potential ``c/2 |y - y_tilde|_M^2 + E(y) - f_dead . y - sum M_k phi_k`` whose
gradient it is; the rows and columns of fixed DOFs become identity rows. Each kernel also fills
``scalars`` = (stretch, bend, twist energy in J, squared norm of the inertial force
``c M (y - y_tilde)`` in N^2) and ``reactions``, the residual at the fixed DOFs before they are
constrained (at an equilibrium, the forces the supports exert): the scales of the convergence test.
"""

from __future__ import annotations

import numpy as np
from numba import njit
from numba.extending import overload

from physics.banded import impose_fixed
from physics.bending import (
    _row,
    bend_twist_measures,
    bend_twist_stencil,
    bend_twist_terms,
    planar_bend_stencil,
    planar_curvature_terms,
)
from physics.frames import material_frames, reference_twist, transport_frames
from physics.jit import compiled_only
from physics.stretching import stretch_edge


@compiled_only
def _scatter(r, ab, offset, want_jac, dofs, g, h):
    m = dofs.shape[0]
    for p in range(m):
        i = dofs[p]
        r[i] += g[p]
        if want_jac:
            for q in range(m):
                j = dofs[q]
                ab[offset + i - j, j] += h[p, q]


@compiled_only
def _scatter_block(ab, offset, rows, cols, h):
    """Add ``h`` to the Jacobian at the DOFs ``rows`` x ``cols``."""
    for p in range(rows.shape[0]):
        i = rows[p]
        for q in range(cols.shape[0]):
            j = cols[q]
            ab[offset + i - j, j] += h[p, q]


@compiled_only
def _joints_planar(
    x, st_nodes, kappa_bar, bend_dofs, joint_ptr, joint_h, joint_h_ptr, groups, r, ab, offset,
    want_jac,
):  # fmt: skip
    """Joint springs of a planar model (``physics/joints.py``): energy ``1/2 dk^T H dk`` of
    the curvature changes ``dk`` of the stencils of each joint in ``groups``; returns their
    energy (J)."""
    energy = 0.0
    work = np.empty((4, 4))
    for g in groups:
        s0, n = joint_ptr[g], joint_ptr[g + 1] - joint_ptr[g]
        h = joint_h[joint_h_ptr[g] : joint_h_ptr[g + 1]].reshape((n, n))
        grads = np.empty((n, 6))
        hessians = np.empty((n, 6, 6))
        dk = np.empty(n)
        for i in range(n):
            s = s0 + i
            kappa = planar_curvature_terms(
                (x[st_nodes[s, 0], 0], x[st_nodes[s, 0], 1]),
                (x[st_nodes[s, 1], 0], x[st_nodes[s, 1], 1]),
                (x[st_nodes[s, 2], 0], x[st_nodes[s, 2], 1]),
                grads[i],
                hessians[i],
                work,
                want_jac,
            )
            dk[i] = kappa - kappa_bar[s]
        coef = h @ dk
        energy += 0.5 * (dk @ coef)
        for i in range(n):
            g_i = coef[i] * grads[i]
            h_i = coef[i] * hessians[i] if want_jac else hessians[i]  # unset, and unread, without
            _scatter(r, ab, offset, want_jac, bend_dofs[s0 + i], g_i, h_i)
        if want_jac:
            for i in range(n):
                for j in range(n):
                    block = h[i, j] * np.outer(grads[i], grads[j])
                    _scatter_block(ab, offset, bend_dofs[s0 + i], bend_dofs[s0 + j], block)
    return energy


@compiled_only
def _joints_3d(
    x,
    theta,
    m1,
    m2,
    twist,
    st_nodes,
    st_edges,
    st_signs,
    kappa_bar,
    twist_bar,
    bend_dofs,
    joint_ptr,
    joint_h,
    joint_h_ptr,
    groups,
    r,
    ab,
    offset,
    want_jac,
    acc,
):
    """Joint springs of a 3-D model (``physics/joints.py``): energy ``1/2 dw^T H dw`` of the
    changes ``dw`` of the stencil measures (kappa1, kappa2, twist) of each joint in
    ``groups``; returns it (J)."""
    energy = 0.0
    hess = np.empty((11, 11))
    block = np.empty((11, 11))
    g = np.empty(11)
    for grp in groups:
        s0, n = joint_ptr[grp], joint_ptr[grp + 1] - joint_ptr[grp]
        h = joint_h[joint_h_ptr[grp] : joint_h_ptr[grp + 1]].reshape((3 * n, 3 * n))
        dw = np.empty(3 * n)
        grads = np.empty((3 * n, 11))
        for i in range(n):
            s = s0 + i
            ea, eb = st_edges[s, 0], st_edges[s, 1]
            k1, k2 = bend_twist_measures(
                _row(x, st_nodes[s, 0]),
                _row(x, st_nodes[s, 1]),
                _row(x, st_nodes[s, 2]),
                _row(m1, ea),
                _row(m2, ea),
                _row(m1, eb),
                _row(m2, eb),
                st_signs[s, 0],
                st_signs[s, 1],
            )
            tau = st_signs[s, 1] * theta[eb] - st_signs[s, 0] * theta[ea] + twist[s]
            dw[3 * i] = k1 - kappa_bar[s, 0]
            dw[3 * i + 1] = k2 - kappa_bar[s, 1]
            dw[3 * i + 2] = tau - twist_bar[s]
        coef = h @ dw
        energy += 0.5 * (dw @ coef)
        for i in range(n):
            s = s0 + i
            ea, eb = st_edges[s, 0], st_edges[s, 1]
            c1, c2, ct = coef[3 * i], coef[3 * i + 1], coef[3 * i + 2]
            bend_twist_terms(
                _row(x, st_nodes[s, 0]),
                _row(x, st_nodes[s, 1]),
                _row(x, st_nodes[s, 2]),
                _row(m1, ea),
                _row(m2, ea),
                _row(m1, eb),
                _row(m2, eb),
                st_signs[s, 0],
                st_signs[s, 1],
                c1,
                c2,
                ct,
                grads[3 * i],
                grads[3 * i + 1],
                grads[3 * i + 2],
                hess,
                acc,
                want_jac,
            )
            for p in range(11):
                g[p] = c1 * grads[3 * i, p] + c2 * grads[3 * i + 1, p] + ct * grads[3 * i + 2, p]
            _scatter(r, ab, offset, want_jac, bend_dofs[s], g, hess)
        if want_jac:
            for i in range(n):
                for j in range(n):
                    block[:, :] = 0.0
                    for a in range(3):
                        for b in range(3):
                            hab = h[3 * i + a, 3 * j + b]
                            for p in range(11):
                                gp = hab * grads[3 * i + a, p]
                                for q in range(11):
                                    block[p, q] += gp * grads[3 * j + b, q]
                    _scatter_block(ab, offset, bend_dofs[s0 + i], bend_dofs[s0 + j], block)
    return energy


@compiled_only
def _stretch_all(
    x,
    edge_nodes,
    rest_length,
    axial,
    tension_only,
    neo_hookean,
    stretch_dofs,
    edges,
    r,
    ab,
    offset,
    want_jac,
    scalars,
):
    """Stretching of the real edges ``edges``: their energy into ``scalars[0]`` (J)."""
    d = x.shape[1]
    g = np.empty(2 * d)
    h = np.empty((2 * d, 2 * d))
    total = 0.0
    for j in edges:
        en = stretch_edge(
            x,
            edge_nodes[j, 0],
            edge_nodes[j, 1],
            rest_length[j],
            axial[j],
            tension_only[j],
            neo_hookean[j],
            g,
            h,
            want_jac,
        )
        total += en
        _scatter(r, ab, offset, want_jac, stretch_dofs[j], g, h)
    scalars[0] = total


@njit(cache=True)
def stretch_energies(x, edge_nodes, rest_length, axial, tension_only, neo_hookean, out):
    """Stretching energy (J) of every real edge into ``out``."""
    d = x.shape[1]
    g = np.empty(2 * d)
    h = np.empty((2 * d, 2 * d))
    for j in range(out.shape[0]):
        out[j] = stretch_edge(
            x, edge_nodes[j, 0], edge_nodes[j, 1], rest_length[j], axial[j], tension_only[j],
            neo_hookean[j], g, h, False,
        )  # fmt: skip


@compiled_only
def _inertia_and_loads(y, mass, c, y_tilde, dead, r, ab, offset, want_jac, scalars):
    """Add ``c M (y - y_tilde) - f_dead``; return its part of the potential."""
    potential = 0.0
    inertia_sq = 0.0
    for i in range(y.shape[0]):
        dy = y[i] - y_tilde[i]
        inertia = c * mass[i] * dy
        r[i] += inertia - dead[i]
        inertia_sq += inertia * inertia
        potential += 0.5 * c * mass[i] * dy * dy - dead[i] * y[i]
        if want_jac:
            ab[offset, i] += c * mass[i]
    scalars[3] = inertia_sq
    return potential


@compiled_only
def _finish(r, ab, offset, half_width, fixed_dofs, want_jac, constrain, reactions):
    for k in range(fixed_dofs.shape[0]):
        reactions[k] = r[fixed_dofs[k]]
    if want_jac:
        impose_fixed(ab, offset, half_width, fixed_dofs, r)
    elif constrain:
        for i in fixed_dofs:
            r[i] = 0.0


@compiled_only
def _planar_frames(x, edge_nodes, src_tangents, src_angles, tangents, angles):
    """Unit tangents of the edges at node positions ``x`` (n_nodes, 2) and their angles,
    unwrapped from the source's (each turns by less than half a turn from it)."""
    for j in range(edge_nodes.shape[0]):
        e0 = x[edge_nodes[j, 1], 0] - x[edge_nodes[j, 0], 0]
        e1 = x[edge_nodes[j, 1], 1] - x[edge_nodes[j, 0], 1]
        ln = np.sqrt(e0 * e0 + e1 * e1)
        tangents[j, 0], tangents[j, 1] = e0 / ln, e1 / ln
        ts0, ts1 = src_tangents[j, 0], src_tangents[j, 1]
        angles[j] = src_angles[j] + np.arctan2(ts0 * e1 - ts1 * e0, ts0 * e0 + ts1 * e1)


@compiled_only
def _positions(node_dofs, y):
    """The node positions (n_nodes, dim) held in the coordinates ``y``."""
    x = np.empty(node_dofs.shape)
    for n in range(node_dofs.shape[0]):
        for p in range(node_dofs.shape[1]):
            x[n, p] = y[node_dofs[n, p]]
    return x


@njit(cache=True)
def assemble_planar(geometry, source, system, y, want_jac, ab, offset, half_width, r, out,
                    scalars, reactions):  # fmt: skip
    """Planar model. Fills ``r``, the band ``ab``, tangents, unwrapped edge angles, ``scalars``
    (twist energy 0; the joints' energy counts as bending) and ``reactions``; returns the
    potential (J). Frames of no rows in ``out`` are not wanted: the residual needs them only
    for end moments (Newton's iterates, whose frames no one reads).

    ``bend_k`` is EI / l per stencil (N m). The arguments are those of :func:`assembly_kernel`.
    """
    (node_dofs, _, edge_nodes, rest_length, axial, tension_only, neo_hookean, stretch_dofs,
     st_nodes, _, _, bend_k, _, kappa_bar, _, bend_dofs, joint_ptr, joint_h, joint_h_ptr,
     edges, stencils, groups) = geometry  # fmt: skip
    src_tangents, _, _, src_angles = source
    mass, c, y_tilde, dead, fixed_dofs, constrain, moment_edges, moment_values = system
    tangents, _, _, angles = out
    x = _positions(node_dofs, y)
    r[:] = 0.0
    if want_jac:
        ab[:, :] = 0.0
    if tangents.shape[0] == 0 and moment_edges.shape[0] > 0:  # not wanted, but the moments
        tangents, angles = np.empty((edge_nodes.shape[0], 2)), np.empty(edge_nodes.shape[0])
    if tangents.shape[0] > 0:
        _planar_frames(x, edge_nodes, src_tangents, src_angles, tangents, angles)
    _stretch_all(
        x,
        edge_nodes,
        rest_length,
        axial,
        tension_only,
        neo_hookean,
        stretch_dofs,
        edges,
        r,
        ab,
        offset,
        want_jac,
        scalars,
    )
    g = np.empty(6)
    h = np.empty((6, 6))
    work = np.empty((4, 4))
    e_bend = 0.0
    for k in stencils:
        e_bend += planar_bend_stencil(
            (x[st_nodes[k, 0], 0], x[st_nodes[k, 0], 1]),
            (x[st_nodes[k, 1], 0], x[st_nodes[k, 1], 1]),
            (x[st_nodes[k, 2], 0], x[st_nodes[k, 2], 1]),
            bend_k[k],
            kappa_bar[k],
            g,
            h,
            work,
            want_jac,
        )
        _scatter(r, ab, offset, want_jac, bend_dofs[k], g, h)
    e_bend += _joints_planar(
        x,
        st_nodes,
        kappa_bar,
        bend_dofs,
        joint_ptr,
        joint_h,
        joint_h_ptr,
        groups,
        r,
        ab,
        offset,
        want_jac,
    )
    scalars[1] = e_bend
    scalars[2] = 0.0
    potential = scalars[0] + e_bend
    potential += _end_moments(
        x, edge_nodes, node_dofs, angles, moment_edges, moment_values, r, ab, offset, want_jac
    )
    potential += _inertia_and_loads(y, mass, c, y_tilde, dead, r, ab, offset, want_jac, scalars)
    _finish(r, ab, offset, half_width, fixed_dofs, want_jac, constrain, reactions)
    return potential


@compiled_only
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


@compiled_only
def _transport_holonomy(
    x, edge_nodes, edge_dofs, node_dofs, src_tangents, tangents, ab, offset, half_width
):
    """Complete the bend-twist Jacobian with the holonomy of the time-parallel transport.

    The stencils differentiate each reference director as if it were transported from the
    current tangent ``t``; it is transported from the source tangent ``t_s``, so moving the edge
    also turns it about ``t`` by ``g . dt`` with ``g = (t x t_s) / (1 + t_s . t)`` (the solid
    angle of the geodesic triangle ``t_s, t, t + dt``). A turn of the director acts as a twist
    change, so ``J[:, x] += J[:, theta_e] g^T dt/dx`` with ``dt/dx_b = -dt/dx_a = (I - t t^T)/|e|``
    (``g`` is normal to ``t``). Zero where the frames are at their source; must run before the
    inertial diagonal is added to the twist columns.
    """
    n = ab.shape[1]
    g = np.empty(3)
    for j in range(edge_nodes.shape[0]):
        a, b = edge_nodes[j, 0], edge_nodes[j, 1]
        length = 0.0
        for p in range(3):
            length += (x[b, p] - x[a, p]) ** 2
        t, ts = tangents[j], src_tangents[j]
        scale = 1.0 / ((1.0 + t[0] * ts[0] + t[1] * ts[1] + t[2] * ts[2]) * np.sqrt(length))
        g[0] = (t[1] * ts[2] - t[2] * ts[1]) * scale
        g[1] = (t[2] * ts[0] - t[0] * ts[2]) * scale
        g[2] = (t[0] * ts[1] - t[1] * ts[0]) * scale
        if g[0] == 0.0 and g[1] == 0.0 and g[2] == 0.0:
            continue
        th = edge_dofs[j]
        for i in range(max(0, th - half_width), min(n, th + half_width + 1)):
            k = ab[offset + i - th, th]
            if k == 0.0:
                continue
            for p in range(3):
                for node, sign in ((a, -1.0), (b, 1.0)):
                    col = node_dofs[node, p]
                    if abs(i - col) <= half_width:
                        ab[offset + i - col, col] += sign * k * g[p]


@njit(cache=True)
def assemble_3d(geometry, source, system, y, want_jac, ab, offset, half_width, r, out, scalars,
                reactions):  # fmt: skip
    """3-D model. Fills ``r``, the band ``ab``, the transported frames, the reference twists,
    ``scalars`` (the joints' energy, which couples bending and twist, counts as bending) and
    ``reactions``; returns the potential (J).

    ``bend_k`` (n, 2) is EI1 / l, EI2 / l and ``twist_k`` GJ / l per stencil (N m). The
    arguments are those of :func:`assembly_kernel`.
    """
    (node_dofs, edge_dofs, edge_nodes, rest_length, axial, tension_only, neo_hookean,
     stretch_dofs, st_nodes, st_edges, st_signs, bend_k, twist_k, kappa_bar, twist_bar, bend_dofs,
     joint_ptr, joint_h, joint_h_ptr, edges, stencils, groups) = geometry  # fmt: skip
    src_tangents, src_directors, src_twist, _ = source
    mass, c, y_tilde, dead, fixed_dofs, constrain, _, _ = system
    tangents, directors, twist, _ = out
    x = _positions(node_dofs, y)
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
        edges,
        r,
        ab,
        offset,
        want_jac,
        scalars,
    )
    g = np.empty(11)
    h = np.empty((11, 11))
    g1 = np.empty(11)
    g2 = np.empty(11)
    gt = np.empty(11)
    acc = np.empty((7, 3, 3))
    e_bend = 0.0
    e_twist = 0.0
    for k in stencils:
        ea, eb = st_edges[k, 0], st_edges[k, 1]
        sa, sb = st_signs[k, 0], st_signs[k, 1]
        tau = sb * theta[eb] - sa * theta[ea] + twist[k]
        eb_k, et_k = bend_twist_stencil(
            _row(x, st_nodes[k, 0]),
            _row(x, st_nodes[k, 1]),
            _row(x, st_nodes[k, 2]),
            _row(m1, ea),
            _row(m2, ea),
            _row(m1, eb),
            _row(m2, eb),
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
            want_jac,
        )
        e_bend += eb_k
        e_twist += et_k
        _scatter(r, ab, offset, want_jac, bend_dofs[k], g, h)
    e_bend += _joints_3d(
        x,
        theta,
        m1,
        m2,
        twist,
        st_nodes,
        st_edges,
        st_signs,
        kappa_bar,
        twist_bar,
        bend_dofs,
        joint_ptr,
        joint_h,
        joint_h_ptr,
        groups,
        r,
        ab,
        offset,
        want_jac,
        acc,
    )
    scalars[1] = e_bend
    scalars[2] = e_twist
    if want_jac:
        _transport_holonomy(
            x, edge_nodes, edge_dofs, node_dofs, src_tangents, tangents, ab, offset, half_width
        )
    potential = scalars[0] + e_bend + e_twist
    potential += _inertia_and_loads(y, mass, c, y_tilde, dead, r, ab, offset, want_jac, scalars)
    _finish(r, ab, offset, half_width, fixed_dofs, want_jac, constrain, reactions)
    return potential


@njit(cache=True)
def frames_planar(geometry, source, y, out):
    """The frames of a planar model at ``y`` into ``out``, as :func:`assemble_planar` fills
    them (the arguments are those of :func:`frames_kernel`)."""
    node_dofs, edge_nodes = geometry[0], geometry[2]
    tangents, _, _, angles = out
    _planar_frames(_positions(node_dofs, y), edge_nodes, source[0], source[3], tangents, angles)


@njit(cache=True)
def frames_3d(geometry, source, y, out):
    """The frames of a 3-D model at ``y`` into ``out``, as :func:`assemble_3d` fills them
    (the arguments are those of :func:`frames_kernel`)."""
    node_dofs, edge_nodes, st_edges, st_signs = geometry[0], geometry[2], geometry[9], geometry[10]
    tangents, directors, twist, _ = out
    transport_frames(_positions(node_dofs, y), edge_nodes, source[0], source[1], tangents,
                     directors)  # fmt: skip
    reference_twist(tangents, directors, st_edges, st_signs, source[2], twist)


def frames_kernel(geometry):
    """The frames kernel of a model's kind, :func:`frames_planar` or :func:`frames_3d`, in
    Python and in compiled code (as :func:`assembly_kernel`).

    ``frames_kernel(geometry)(geometry, source, y, out)`` fills ``out`` with the frames at
    ``y`` transported from ``source`` (both tangents, directors, reference twists, edge
    angles; see :func:`assembly_kernel`), the frames an assembly at ``y`` fills, without
    assembling.
    """
    return frames_planar if geometry[11].ndim == 1 else frames_3d


@overload(frames_kernel)
def _frames_kernel(geometry):
    kernel = frames_kernel(geometry)
    return lambda geometry: kernel


def assembly_kernel(geometry):
    """The assembly kernel of a model's kind, :func:`assemble_planar` or :func:`assemble_3d`
    (by the bending stiffnesses, one column per stencil in a planar model), in Python and in
    compiled code (where the kernel is chosen as the caller compiles).

    ``assembly_kernel(geometry)(geometry, source, system, y, want_jac, ab, offset, half_width,
    r, out, scalars, reactions)`` fills the residual ``r``, the band ``ab`` (with ``want_jac``),
    the frames at ``y`` into ``out`` and ``scalars`` and ``reactions``, and returns the
    potential (J). ``geometry`` holds the model's arrays
    (``physics.model.Model.kernel_geometry``), last the real edges, regular stencils and
    joints whose terms are summed: all of them, or those that touch some DOFs (a residual
    exact at those DOFs alone, energies of those terms alone). ``source`` holds the frames
    transported from and ``out`` those at ``y`` (tangents, directors, reference twists, edge
    angles; the arrays a kind has no use for are empty; a planar model's frames of no rows are
    not computed), ``system`` the term of the Newton system (mass, ``c``, ``y_tilde``, dead
    load, fixed DOFs, whether to constrain them, end-moment edges and values).
    """
    return assemble_planar if geometry[11].ndim == 1 else assemble_3d


@overload(assembly_kernel)
def _assembly_kernel(geometry):
    # The same choice on the types: the kernel is a constant the caller calls directly. (A
    # compiled function in between would link and optimise the whole assembly once more.)
    kernel = assembly_kernel(geometry)
    return lambda geometry: kernel
