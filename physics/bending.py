"""Bending and twisting energies of discrete elastic rods, with exact gradients and Hessians.

A stencil is two edges meeting at a node: ``x0 -> x1`` (edge ``e``) and ``x1 -> x2`` (edge ``f``),
inside one rod or at a joint between two rods. With ``l`` its Voronoi length (half the sum of the
two rest lengths),

* planar scenes:  E_b = EI / (2 l) (kappa - kappa_bar)^2 with ``kappa = 2 tan(phi / 2)`` and ``phi``
  the signed turning angle from ``e`` to ``f``;
* 3-D scenes (Bergou et al. 2008): the curvature binormal ``kb = 2 (t_e x t_f) / (1 + t_e . t_f)``
  has material components ``kappa1 = kb . (m2_e + m2_f) / 2`` and ``kappa2 = -kb . (m1_e + m1_f) / 2``;
  E_b = sum_i EI_i / (2 l) (kappa_i - kappa_bar_i)^2 and E_t = GJ / (2 l) (tau - tau_bar)^2 with the
  twist ``tau = theta_f - theta_e + reference twist``.

The 3-D derivatives are taken with the reference frames parallel transported from the current
configuration, so the gradient is exact where it is evaluated; the Hessian is the exact Jacobian
of that gradient (not symmetric in general: the reference twist is a holonomy, not a potential).
Local DOF order: ``x0 (3), x1 (3), x2 (3), theta_e, theta_f``.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from physics.frames import cross3, dot3

# Coefficients of the edges (rows: e, f) on the three nodes (columns): e = x1 - x0, f = x2 - x1.
_EDGE_ON_NODE = np.array([[-1.0, 1.0, 0.0], [0.0, -1.0, 1.0]])


@njit(cache=True)
def _edges_to_nodes(g_e, h_e, d, grad, hess):
    """Chain rule from edge vectors (e, f) to the three nodes, in ``d`` dimensions."""
    c = _EDGE_ON_NODE
    for na in range(3):
        for p in range(d):
            grad[na * d + p] = c[0, na] * g_e[p] + c[1, na] * g_e[d + p]
    for na in range(3):
        for nb in range(3):
            for ea in range(2):
                ca = c[ea, na]
                if ca == 0.0:
                    continue
                for eb in range(2):
                    cb = c[eb, nb]
                    if cb == 0.0:
                        continue
                    for p in range(d):
                        for r in range(d):
                            hess[na * d + p, nb * d + r] += ca * cb * h_e[ea * d + p, eb * d + r]


@njit(cache=True)
def planar_bend_terms(x, st_nodes, stiffness, voronoi, kappa_bar, energy, grad, hess):
    """Planar bending: energy (J), local gradient (6) and Hessian (6 x 6) of every stencil."""
    g_e = np.empty(4)
    h_e = np.empty((4, 4))
    for k in range(st_nodes.shape[0]):
        e = x[st_nodes[k, 1]] - x[st_nodes[k, 0]]
        f = x[st_nodes[k, 2]] - x[st_nodes[k, 1]]
        ne = np.sqrt(e[0] * e[0] + e[1] * e[1])
        nf = np.sqrt(f[0] * f[0] + f[1] * f[1])
        te = e / ne
        tf = f / nf
        cr = e[0] * f[1] - e[1] * f[0]
        dd = ne * nf + e[0] * f[0] + e[1] * f[1]
        kappa = 2.0 * cr / dd
        # gradients of cr and dd with respect to (e, f)
        gc = np.array([f[1], -f[0], -e[1], e[0]])
        gd = np.array([nf * te[0] + f[0], nf * te[1] + f[1], ne * tf[0] + e[0], ne * tf[1] + e[1]])
        hc = np.zeros((4, 4))
        hc[0, 3] = 1.0
        hc[1, 2] = -1.0
        hc[3, 0] = 1.0
        hc[2, 1] = -1.0
        hd = np.zeros((4, 4))
        for p in range(2):
            for r in range(2):
                idt = 1.0 if p == r else 0.0
                hd[p, r] = nf / ne * (idt - te[p] * te[r])
                hd[2 + p, 2 + r] = ne / nf * (idt - tf[p] * tf[r])
                hd[p, 2 + r] = te[p] * tf[r] + idt
                hd[2 + r, p] = hd[p, 2 + r]
        gk = 2.0 * (gc / dd - cr * gd / (dd * dd))
        for p in range(4):
            for r in range(4):
                h_e[p, r] = 2.0 * (
                    hc[p, r] / dd
                    - (gc[p] * gd[r] + gd[p] * gc[r]) / (dd * dd)
                    - cr * hd[p, r] / (dd * dd)
                    + 2.0 * cr * gd[p] * gd[r] / (dd * dd * dd)
                )
        kk = stiffness[k] / voronoi[k]
        dk = kappa - kappa_bar[k]
        energy[k] = 0.5 * kk * dk * dk
        for p in range(4):
            g_e[p] = kk * dk * gk[p]
            for r in range(4):
                h_e[p, r] = kk * (gk[p] * gk[r] + dk * h_e[p, r])
        hess[k, :, :] = 0.0
        _edges_to_nodes(g_e, h_e, 2, grad[k], hess[k])


@njit(cache=True)
def planar_curvature(x, st_nodes, out):
    """Discrete curvature ``2 tan(phi / 2)`` of every planar stencil."""
    for k in range(st_nodes.shape[0]):
        e = x[st_nodes[k, 1]] - x[st_nodes[k, 0]]
        f = x[st_nodes[k, 2]] - x[st_nodes[k, 1]]
        cr = e[0] * f[1] - e[1] * f[0]
        dd = np.sqrt((e[0] ** 2 + e[1] ** 2) * (f[0] ** 2 + f[1] ** 2)) + e[0] * f[0] + e[1] * f[1]
        out[k] = 2.0 * cr / dd


@njit(cache=True, inline="always")
def _outer(a, b):
    out = np.empty((3, 3))
    for i in range(3):
        for j in range(3):
            out[i, j] = a[i] * b[j]
    return out


@njit(cache=True, inline="always")
def _crossmat(v):
    out = np.zeros((3, 3))
    out[0, 1] = -v[2]
    out[0, 2] = v[1]
    out[1, 0] = v[2]
    out[1, 2] = -v[0]
    out[2, 0] = -v[1]
    out[2, 1] = v[0]
    return out


@njit(cache=True)
def _assemble_edge_blocks(dee, def_, dfe, dff, out):
    """Node-space 9 x 9 Hessian from its edge-space blocks (e = x1 - x0, f = x2 - x1)."""
    for i in range(3):
        for j in range(3):
            out[i, j] = dee[i, j]
            out[i, 3 + j] = -dee[i, j] + def_[i, j]
            out[i, 6 + j] = -def_[i, j]
            out[3 + i, j] = -dee[i, j] + dfe[i, j]
            out[3 + i, 3 + j] = dee[i, j] - def_[i, j] - dfe[i, j] + dff[i, j]
            out[3 + i, 6 + j] = def_[i, j] - dff[i, j]
            out[6 + i, j] = -dfe[i, j]
            out[6 + i, 3 + j] = dfe[i, j] - dff[i, j]
            out[6 + i, 6 + j] = dff[i, j]


@njit(cache=True)
def _edge_theta_column(de, df, out, col):
    """Node-space column for a mixed (edge vector, theta) second derivative."""
    for i in range(3):
        out[i, col] = -de[i]
        out[3 + i, col] = de[i] - df[i]
        out[6 + i, col] = df[i]
        out[col, i] = out[i, col]
        out[col, 3 + i] = out[3 + i, col]
        out[col, 6 + i] = out[6 + i, col]


@njit(cache=True)
def _curvature_derivatives(te, tf, ne, nf, m1e, m2e, m1f, m2f, grad1, grad2, hess1, hess2):
    """Material curvatures (kappa1, kappa2) with their gradients and Hessians (11 local DOFs)."""
    chi = 1.0 + dot3(te, tf)
    kb = 2.0 * cross3(te, tf) / chi
    tt = (te + tf) / chi
    d1t = (m1e + m1f) / chi
    d2t = (m2e + m2f) / chi
    kappa1 = 0.5 * dot3(kb, m2e + m2f)
    kappa2 = -0.5 * dot3(kb, m1e + m1f)

    dk1de = (-kappa1 * tt + cross3(tf, d2t)) / ne
    dk1df = (-kappa1 * tt - cross3(te, d2t)) / nf
    dk2de = (-kappa2 * tt - cross3(tf, d1t)) / ne
    dk2df = (-kappa2 * tt + cross3(te, d1t)) / nf
    for i in range(3):
        grad1[i] = -dk1de[i]
        grad1[3 + i] = dk1de[i] - dk1df[i]
        grad1[6 + i] = dk1df[i]
        grad2[i] = -dk2de[i]
        grad2[3 + i] = dk2de[i] - dk2df[i]
        grad2[6 + i] = dk2df[i]
    grad1[9] = -0.5 * dot3(kb, m1e)
    grad1[10] = -0.5 * dot3(kb, m1f)
    grad2[9] = -0.5 * dot3(kb, m2e)
    grad2[10] = -0.5 * dot3(kb, m2f)

    eye = np.eye(3)
    ne2 = ne * ne
    nf2 = nf * nf
    tt_tt = _outer(tt, tt)
    te_tf = _outer(te, tf)

    # kappa1
    a = cross3(tf, d2t)
    a_tt = _outer(a, tt)
    b = cross3(te, d2t)
    b_tt = _outer(b, tt)
    d2k1dee = (
        (2.0 * kappa1 * tt_tt - a_tt - a_tt.T) / ne2
        - kappa1 / (chi * ne2) * (eye - _outer(te, te))
        + 0.5 / ne2 * _outer(kb, m2e)
    )
    d2k1dff = (
        (2.0 * kappa1 * tt_tt + b_tt + b_tt.T) / nf2
        - kappa1 / (chi * nf2) * (eye - _outer(tf, tf))
        + 0.5 / nf2 * _outer(kb, m2f)
    )
    d2k1def = -kappa1 / (chi * ne * nf) * (eye + te_tf) + (
        2.0 * kappa1 * tt_tt - a_tt + b_tt.T - _crossmat(d2t)
    ) / (ne * nf)
    _assemble_edge_blocks(d2k1dee, d2k1def, d2k1def.T, d2k1dff, hess1)

    # kappa2
    a = cross3(tf, d1t)
    a_tt = _outer(a, tt)
    b = cross3(te, d1t)
    b_tt = _outer(b, tt)
    d2k2dee = (
        (2.0 * kappa2 * tt_tt + a_tt + a_tt.T) / ne2
        - kappa2 / (chi * ne2) * (eye - _outer(te, te))
        - 0.5 / ne2 * _outer(kb, m1e)
    )
    d2k2dff = (
        (2.0 * kappa2 * tt_tt - b_tt - b_tt.T) / nf2
        - kappa2 / (chi * nf2) * (eye - _outer(tf, tf))
        - 0.5 / nf2 * _outer(kb, m1f)
    )
    d2k2def = -kappa2 / (chi * ne * nf) * (eye + te_tf) + (
        2.0 * kappa2 * tt_tt + a_tt - b_tt.T + _crossmat(d1t)
    ) / (ne * nf)
    _assemble_edge_blocks(d2k2dee, d2k2def, d2k2def.T, d2k2dff, hess2)

    hess1[9, 9] = -0.5 * dot3(kb, m2e)
    hess1[10, 10] = -0.5 * dot3(kb, m2f)
    hess2[9, 9] = 0.5 * dot3(kb, m1e)
    hess2[10, 10] = 0.5 * dot3(kb, m1f)
    hess1[9, 10] = 0.0
    hess1[10, 9] = 0.0
    hess2[9, 10] = 0.0
    hess2[10, 9] = 0.0
    _edge_theta_column(
        (0.5 * dot3(kb, m1e) * tt - cross3(tf, m1e) / chi) / ne,
        (0.5 * dot3(kb, m1e) * tt + cross3(te, m1e) / chi) / nf,
        hess1,
        9,
    )
    _edge_theta_column(
        (0.5 * dot3(kb, m1f) * tt - cross3(tf, m1f) / chi) / ne,
        (0.5 * dot3(kb, m1f) * tt + cross3(te, m1f) / chi) / nf,
        hess1,
        10,
    )
    _edge_theta_column(
        (0.5 * dot3(kb, m2e) * tt - cross3(tf, m2e) / chi) / ne,
        (0.5 * dot3(kb, m2e) * tt + cross3(te, m2e) / chi) / nf,
        hess2,
        9,
    )
    _edge_theta_column(
        (0.5 * dot3(kb, m2f) * tt - cross3(tf, m2f) / chi) / ne,
        (0.5 * dot3(kb, m2f) * tt + cross3(te, m2f) / chi) / nf,
        hess2,
        10,
    )
    return kappa1, kappa2


@njit(cache=True)
def _twist_derivatives(te, tf, ne, nf, grad, hess):
    """Gradient and Jacobian of the twist with respect to the 11 local DOFs."""
    chi = 1.0 + dot3(te, tf)
    kb = 2.0 * cross3(te, tf) / chi
    tt = (te + tf) / chi
    for i in range(3):
        grad[i] = -0.5 / ne * kb[i]
        grad[6 + i] = 0.5 / nf * kb[i]
        grad[3 + i] = -(grad[i] + grad[6 + i])
    grad[9] = -1.0
    grad[10] = 1.0
    d2mdee = -0.5 / (ne * ne) * (_outer(kb, te + tt) + 2.0 / chi * _crossmat(tf))
    d2mdff = 0.5 / (nf * nf) * (2.0 / chi * _crossmat(te) - _outer(kb, tf + tt))
    d2mdef = 0.5 / (ne * nf) * (2.0 / chi * _crossmat(te) - _outer(kb, tt))
    d2mdfe = 0.5 / (ne * nf) * (-2.0 / chi * _crossmat(tf) - _outer(kb, tt))
    hess[:, :] = 0.0
    _assemble_edge_blocks(d2mdee, d2mdef, d2mdfe, d2mdff, hess)


@njit(cache=True)
def bend_twist_terms(
    x,
    st_nodes,
    st_edges,
    st_signs,
    t,
    m1,
    m2,
    theta,
    ref_twist,
    bend_stiffness,
    twist_stiffness,
    voronoi,
    kappa_bar,
    twist_bar,
    energy_bend,
    energy_twist,
    grad,
    hess,
):
    """3-D bending and twisting of every stencil: energies (J), local gradient and Hessian.

    ``bend_stiffness`` is (n, 2): EI1, EI2 (N m^2); ``twist_stiffness`` GJ (N m^2).
    """
    g1 = np.empty(11)
    g2 = np.empty(11)
    gt = np.empty(11)
    h1 = np.empty((11, 11))
    h2 = np.empty((11, 11))
    ht = np.empty((11, 11))
    for k in range(st_nodes.shape[0]):
        ea = st_edges[k, 0]
        eb = st_edges[k, 1]
        sa = st_signs[k, 0]
        sb = st_signs[k, 1]
        e = x[st_nodes[k, 1]] - x[st_nodes[k, 0]]
        f = x[st_nodes[k, 2]] - x[st_nodes[k, 1]]
        ne = np.sqrt(dot3(e, e))
        nf = np.sqrt(dot3(f, f))
        te = e / ne
        tf = f / nf
        kappa1, kappa2 = _curvature_derivatives(
            te, tf, ne, nf, m1[ea], sa * m2[ea], m1[eb], sb * m2[eb], g1, g2, h1, h2
        )
        _twist_derivatives(te, tf, ne, nf, gt, ht)
        tau = sb * theta[eb] - sa * theta[ea] + ref_twist[k]
        k1 = bend_stiffness[k, 0] / voronoi[k]
        k2 = bend_stiffness[k, 1] / voronoi[k]
        kt = twist_stiffness[k] / voronoi[k]
        d1 = kappa1 - kappa_bar[k, 0]
        d2 = kappa2 - kappa_bar[k, 1]
        dt = tau - twist_bar[k]
        energy_bend[k] = 0.5 * (k1 * d1 * d1 + k2 * d2 * d2)
        energy_twist[k] = 0.5 * kt * dt * dt
        # Flipped edges: the local theta is sign * theta, so its row and column change sign.
        for p in range(11):
            sp = sa if p == 9 else (sb if p == 10 else 1.0)
            grad[k, p] = sp * (k1 * d1 * g1[p] + k2 * d2 * g2[p] + kt * dt * gt[p])
            for r in range(11):
                sr = sa if r == 9 else (sb if r == 10 else 1.0)
                hess[k, p, r] = (
                    sp
                    * sr
                    * (
                        k1 * (g1[p] * g1[r] + d1 * h1[p, r])
                        + k2 * (g2[p] * g2[r] + d2 * h2[p, r])
                        + kt * (gt[p] * gt[r] + dt * ht[p, r])
                    )
                )


@njit(cache=True)
def material_curvatures(x, st_nodes, st_edges, st_signs, m1, m2, out):
    """Material curvatures (kappa1, kappa2) of every 3-D stencil."""
    for k in range(st_nodes.shape[0]):
        ea = st_edges[k, 0]
        eb = st_edges[k, 1]
        e = x[st_nodes[k, 1]] - x[st_nodes[k, 0]]
        f = x[st_nodes[k, 2]] - x[st_nodes[k, 1]]
        te = e / np.sqrt(dot3(e, e))
        tf = f / np.sqrt(dot3(f, f))
        kb = 2.0 * cross3(te, tf) / (1.0 + dot3(te, tf))
        out[k, 0] = 0.5 * dot3(kb, st_signs[k, 0] * m2[ea] + st_signs[k, 1] * m2[eb])
        out[k, 1] = -0.5 * dot3(kb, m1[ea] + m1[eb])
