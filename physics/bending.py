"""Bending and twisting energies of discrete elastic rods, with exact gradients and Hessians.

A stencil is two edges meeting at a node: ``x0 -> x1`` (edge ``e``) and ``x1 -> x2`` (edge ``f``),
inside one rod or at a joint between two rods. With ``l`` its Voronoi length (half the sum of the
two rest lengths),

* planar scenes:  E_b = EI / (2 l) (kappa - kappa_bar)^2 with ``kappa = 2 tan(phi / 2)`` and ``phi``
  the signed turning angle from ``e`` to ``f``;
* 3-D scenes (Bergou et al. 2008): the curvature binormal ``kb = 2 (t_e x t_f) / (1 + t_e . t_f)``
  has material components ``kappa1 = kb . (m2_e + m2_f) / 2`` and
  ``kappa2 = -kb . (m1_e + m1_f) / 2``;
  E_b = sum_i EI_i / (2 l) (kappa_i - kappa_bar_i)^2 and E_t = GJ / (2 l) (tau - tau_bar)^2 with the
  twist ``tau = theta_f - theta_e + reference twist``.

The 3-D gradient is exact where it is evaluated. The stencil Hessian is the derivative of the
gradient with the reference twist varied by its holonomy (Bergou et al. 2008), not symmetric in
general, for directors transported from the current tangents; the assembly
(``physics/assembly.py``) adds the holonomy of their transport from the step's source, so the
Jacobian is the exact derivative of the residual everywhere.
Local DOF order: ``x0 (3), x1 (3), x2 (3), theta_e, theta_f``.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from physics.frames import dot3
from physics.jit import compiled_only


@compiled_only
def planar_bend_stencil(xa, xb, xc, k, kappa_bar, grad, hess, work, want_hess):
    """Planar bending of one stencil: energy (J); fills gradient (6) and, if ``want_hess``,
    Hessian (6 x 6) (a residual alone neither computes nor writes it).

    ``k`` is EI / l (N m). ``work`` (4, 4) is scratch space.
    """
    kappa = planar_curvature_terms(xa, xb, xc, grad, hess, work, want_hess)
    dk = kappa - kappa_bar
    c = k * dk
    if want_hess:
        for p in range(6):
            for r in range(6):
                hess[p, r] = c * hess[p, r] + k * grad[p] * grad[r]
    for p in range(6):
        grad[p] *= c
    return 0.5 * k * dk * dk


@njit(cache=True, inline="always")  # in the planar stencils' hot loops (planar scenes only)
def planar_curvature_terms(xa, xb, xc, gk, hess, work, want_hess):
    """The curvature ``kappa = 2 tan(phi / 2)`` of a planar stencil, returned; fills ``gk`` (6)
    with its gradient and, if ``want_hess``, ``hess`` (6 x 6) with its Hessian.

    With ``c = e x f`` and ``d = |e||f| + e.f``, ``kappa = 2 c / d``. ``work`` (4, 4) is
    scratch space.
    """
    e0, e1 = xb[0] - xa[0], xb[1] - xa[1]
    f0, f1 = xc[0] - xb[0], xc[1] - xb[1]
    ne = np.sqrt(e0 * e0 + e1 * e1)
    nf = np.sqrt(f0 * f0 + f1 * f1)
    cr = e0 * f1 - e1 * f0
    dd = ne * nf + e0 * f0 + e1 * f1
    kappa = 2.0 * cr / dd
    gc = (f1, -f0, -e1, e0)
    gd = (nf / ne * e0 + f0, nf / ne * e1 + f1, ne / nf * f0 + e0, ne / nf * f1 + e1)
    te = (e0 / ne, e1 / ne)
    tf = (f0 / nf, f1 / nf)
    g_e = (
        2.0 * (gc[0] / dd - cr * gd[0] / (dd * dd)),
        2.0 * (gc[1] / dd - cr * gd[1] / (dd * dd)),
        2.0 * (gc[2] / dd - cr * gd[2] / (dd * dd)),
        2.0 * (gc[3] / dd - cr * gd[3] / (dd * dd)),
    )
    # chain rule to the nodes: e = xb - xa, f = xc - xb
    for p in range(2):
        gk[p] = -g_e[p]
        gk[2 + p] = g_e[p] - g_e[2 + p]
        gk[4 + p] = g_e[2 + p]
    if not want_hess:
        return kappa
    inv_d2 = 1.0 / (dd * dd)
    for p in range(4):
        for r in range(4):
            # second derivatives of c (constant) and d with respect to (e, f)
            hc = 0.0
            if (p, r) == (0, 3) or (p, r) == (3, 0):
                hc = 1.0
            elif (p, r) == (1, 2) or (p, r) == (2, 1):
                hc = -1.0
            if p < 2 and r < 2:
                hd = nf / ne * ((1.0 if p == r else 0.0) - te[p] * te[r])
            elif p >= 2 and r >= 2:
                hd = ne / nf * ((1.0 if p == r else 0.0) - tf[p - 2] * tf[r - 2])
            elif p < 2:
                hd = te[p] * tf[r - 2] + (1.0 if p == r - 2 else 0.0)
            else:
                hd = te[r] * tf[p - 2] + (1.0 if r == p - 2 else 0.0)
            work[p, r] = 2.0 * (
                hc / dd
                - (gc[p] * gd[r] + gd[p] * gc[r]) * inv_d2
                - cr * hd * inv_d2
                + 2.0 * cr * gd[p] * gd[r] * inv_d2 / dd
            )
    for p in range(2):
        for r in range(2):
            ee, ef, fe, ff = work[p, r], work[p, 2 + r], work[2 + p, r], work[2 + p, 2 + r]
            hess[p, r] = ee
            hess[p, 2 + r] = -ee + ef
            hess[p, 4 + r] = -ef
            hess[2 + p, r] = -ee + fe
            hess[2 + p, 2 + r] = ee - ef - fe + ff
            hess[2 + p, 4 + r] = ef - ff
            hess[4 + p, r] = -fe
            hess[4 + p, 2 + r] = fe - ff
            hess[4 + p, 4 + r] = ff
    return kappa


@njit(cache=True)
def planar_curvature(x, st_nodes, out):
    """Discrete curvature ``2 tan(phi / 2)`` of every planar stencil."""
    for k in range(st_nodes.shape[0]):
        e = x[st_nodes[k, 1]] - x[st_nodes[k, 0]]
        f = x[st_nodes[k, 2]] - x[st_nodes[k, 1]]
        cr = e[0] * f[1] - e[1] * f[0]
        dd = np.sqrt((e[0] ** 2 + e[1] ** 2) * (f[0] ** 2 + f[1] ** 2)) + e[0] * f[0] + e[1] * f[1]
        out[k] = 2.0 * cr / dd


# 3-D stencils work on 3-vectors as tuples (registers, no array views to reference-count in
# the hot loop); the second-derivative accumulators are one (7, 3, 3) array indexed directly.


@compiled_only
def _cross(a, b):
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


@compiled_only
def _row(a, i):
    """Row ``i`` of an (n, 3) array as a 3-tuple."""
    return (a[i, 0], a[i, 1], a[i, 2])


@compiled_only
def _outer_add(m, c, a, b):
    """m += c a b^T (m 3 x 3)."""
    for i in range(3):
        for j in range(3):
            m[i, j] += c * a[i] * b[j]


@compiled_only
def _crossmat_add(m, c, v):
    """m += c [v]_x (the matrix of v x .; m 3 x 3)."""
    m[0, 1] -= c * v[2]
    m[0, 2] += c * v[1]
    m[1, 0] += c * v[2]
    m[1, 2] -= c * v[0]
    m[2, 0] -= c * v[1]
    m[2, 1] += c * v[0]


@compiled_only
def _eye_add(m, c):
    """m += c I (m 3 x 3)."""
    for i in range(3):
        m[i, i] += c


@compiled_only
def _assemble_edge_blocks(acc, out):
    """Node-space 9 x 9 Hessian from its edge-space blocks ``acc[0:4]`` = ee, ef, fe, ff
    (e = x1 - x0, f = x2 - x1)."""
    for i in range(3):
        for j in range(3):
            ee, ef, fe, ff = acc[0, i, j], acc[1, i, j], acc[2, i, j], acc[3, i, j]
            out[i, j] = ee
            out[i, 3 + j] = -ee + ef
            out[i, 6 + j] = -ef
            out[3 + i, j] = -ee + fe
            out[3 + i, 3 + j] = ee - ef - fe + ff
            out[3 + i, 6 + j] = ef - ff
            out[6 + i, j] = -fe
            out[6 + i, 3 + j] = fe - ff
            out[6 + i, 6 + j] = ff


@compiled_only
def _edge_theta_column(vectors, out, col):
    """Node-space column (and row) ``col`` for a mixed (edge vector, theta) second derivative,
    from the (edge e, edge f) vectors ``vectors[0]`` and ``vectors[1]``."""
    for i in range(3):
        de, df = vectors[0, i], vectors[1, i]
        out[i, col] = -de
        out[3 + i, col] = de - df
        out[6 + i, col] = df
        out[col, i] = out[i, col]
        out[col, 3 + i] = out[3 + i, col]
        out[col, 6 + i] = out[6 + i, col]


@compiled_only
def _kappa_terms(te, tf, ne, nf, chi, kb, tt, sde, sdf, qe, qf, c, grad, acc, want_hess):
    """One material curvature ``kappa = kb . (sde + sdf) / 2``: gradient and second derivatives.

    ``kappa1``: ``sd = m2``, ``q = m1``;  ``kappa2``: ``sd = -m1``, ``q = m2`` (so that
    ``d(sd)/dtheta = -q``). On return ``grad`` holds d(kappa)/d(local DOFs) and
    (if ``want_hess``) ``c`` times the second derivatives of kappa has been added to the
    accumulators ``acc`` (7, 3, 3): edge blocks ee, ef, fe, ff; theta-theta diagonal; the
    (edge, theta_e) and (edge, theta_f) vectors.
    """
    dt_ = ((sde[0] + sdf[0]) / chi, (sde[1] + sdf[1]) / chi, (sde[2] + sdf[2]) / chi)
    kappa = 0.5 * dot3(kb, sde) + 0.5 * dot3(kb, sdf)
    a = _cross(tf, dt_)
    b = _cross(te, dt_)
    for i in range(3):
        de = (-kappa * tt[i] + a[i]) / ne
        df = (-kappa * tt[i] - b[i]) / nf
        grad[i] = -de
        grad[3 + i] = de - df
        grad[6 + i] = df
    grad[9] = -0.5 * dot3(kb, qe)
    grad[10] = -0.5 * dot3(kb, qf)
    if not want_hess:
        return
    ne2, nf2, nef = ne * ne, nf * nf, ne * nf
    _outer_add(acc[0], c * 2.0 * kappa / ne2, tt, tt)
    _outer_add(acc[0], -c / ne2, a, tt)
    _outer_add(acc[0], -c / ne2, tt, a)
    _eye_add(acc[0], -c * kappa / (chi * ne2))
    _outer_add(acc[0], c * kappa / (chi * ne2), te, te)
    _outer_add(acc[0], c * 0.5 / ne2, kb, sde)
    _outer_add(acc[3], c * 2.0 * kappa / nf2, tt, tt)
    _outer_add(acc[3], c / nf2, b, tt)
    _outer_add(acc[3], c / nf2, tt, b)
    _eye_add(acc[3], -c * kappa / (chi * nf2))
    _outer_add(acc[3], c * kappa / (chi * nf2), tf, tf)
    _outer_add(acc[3], c * 0.5 / nf2, kb, sdf)
    # the cross block (1) and its transpose (2)
    cc = c / nef
    ck = -c * kappa / (chi * nef)
    for i in range(3):
        for j in range(3):
            v = ck * te[i] * tf[j] + cc * (2.0 * kappa * tt[i] * tt[j] - a[i] * tt[j])
            v += cc * tt[i] * b[j]
            acc[1, i, j] += v
            acc[2, j, i] += v
        acc[1, i, i] += ck
        acc[2, i, i] += ck
    _crossmat_add(acc[1], -cc, dt_)  # [v]_x^T = -[v]_x
    _crossmat_add(acc[2], cc, dt_)
    acc[4, 0, 0] += -0.5 * c * dot3(kb, sde)
    acc[4, 1, 1] += -0.5 * c * dot3(kb, sdf)
    for col in range(2):
        q = qe if col == 0 else qf
        kq = 0.5 * dot3(kb, q)
        cross_e = _cross(tf, q)
        cross_f = _cross(te, q)
        for i in range(3):
            acc[5 + col, 0, i] += c * (kq * tt[i] - cross_e[i] / chi) / ne
            acc[5 + col, 1, i] += c * (kq * tt[i] + cross_f[i] / chi) / nf


@compiled_only
def _twist_terms(te, tf, ne, nf, chi, kb, tt, c, grad, acc, want_hess):
    """Gradient of the twist; adds (if ``want_hess``) ``c`` times its Jacobian to the
    edge-block accumulators."""
    for i in range(3):
        grad[i] = -0.5 / ne * kb[i]
        grad[6 + i] = 0.5 / nf * kb[i]
        grad[3 + i] = -(grad[i] + grad[6 + i])
    grad[9] = -1.0
    grad[10] = 1.0
    if not want_hess:
        return
    ce, cf, cef = -0.5 * c / (ne * ne), 0.5 * c / (nf * nf), 0.5 * c / (ne * nf)
    _outer_add(acc[0], ce, kb, te)
    _outer_add(acc[0], ce, kb, tt)
    _crossmat_add(acc[0], 2.0 * ce / chi, tf)
    _crossmat_add(acc[3], 2.0 * cf / chi, te)
    _outer_add(acc[3], -cf, kb, tf)
    _outer_add(acc[3], -cf, kb, tt)
    _crossmat_add(acc[1], 2.0 * cef / chi, te)
    _outer_add(acc[1], -cef, kb, tt)
    _crossmat_add(acc[2], -2.0 * cef / chi, tf)
    _outer_add(acc[2], -cef, kb, tt)


@compiled_only
def _second_derivatives(acc, hess):
    """The stencil's weighted second-derivative matrix (11 x 11) from its accumulators."""
    _assemble_edge_blocks(acc, hess)
    for i in range(9, 11):
        for j in range(11):
            hess[i, j] = 0.0
            hess[j, i] = 0.0
    hess[9, 9] = acc[4, 0, 0]
    hess[10, 10] = acc[4, 1, 1]
    for col in range(9, 11):  # theta_e's vectors in acc[5], theta_f's in acc[6]
        _edge_theta_column(acc[col - 4], hess, col)


@compiled_only
def _geometry(xa, xb, xc):
    """Unit tangents ``te``, ``tf``, curvature binormal ``kb``, ``tt = (te + tf) / chi`` and
    ``|e|, |f|, chi = 1 + te . tf`` of a stencil (points as 3-tuples)."""
    e = (xb[0] - xa[0], xb[1] - xa[1], xb[2] - xa[2])
    f = (xc[0] - xb[0], xc[1] - xb[1], xc[2] - xb[2])
    ne = np.sqrt(dot3(e, e))
    nf = np.sqrt(dot3(f, f))
    te = (e[0] / ne, e[1] / ne, e[2] / ne)
    tf = (f[0] / nf, f[1] / nf, f[2] / nf)
    chi = 1.0 + dot3(te, tf)
    k = _cross(te, tf)
    kb = (2.0 * k[0] / chi, 2.0 * k[1] / chi, 2.0 * k[2] / chi)
    tt = ((te[0] + tf[0]) / chi, (te[1] + tf[1]) / chi, (te[2] + tf[2]) / chi)
    return te, tf, kb, tt, ne, nf, chi


@compiled_only
def _curvatures(kb, m1e, m2e, m1f, m2f, sa, sb):
    """Material curvatures ``(kappa1, kappa2)`` from the curvature binormal."""
    kappa1 = 0.5 * (sa * dot3(kb, m2e) + sb * dot3(kb, m2f))
    kappa2 = -0.5 * (dot3(kb, m1e) + dot3(kb, m1f))
    return kappa1, kappa2


@compiled_only
def _derivatives(geometry, m1e, m2e, m1f, m2f, sa, sb, c1, c2, ct, g1, g2, gt, hess, acc,
                 want_hess):  # fmt: skip
    """Gradients ``g1, g2, gt`` (11 each) of kappa1, kappa2 and the twist and, if
    ``want_hess``, ``hess`` = ``c1 d2(kappa1) + c2 d2(kappa2) + ct d2(tau)`` (11 x 11), for
    the stencil ``geometry`` of :func:`_geometry`. Derivatives are with respect to the stored
    twist angles: a flipped edge's (``sa``/``sb`` = -1) local angle is minus the stored one.
    """
    te, tf, kb, tt, ne, nf, chi = geometry
    if want_hess:
        acc[:, :, :] = 0.0
    sde = (sa * m2e[0], sa * m2e[1], sa * m2e[2])
    sdf = (sb * m2f[0], sb * m2f[1], sb * m2f[2])
    _kappa_terms(te, tf, ne, nf, chi, kb, tt, sde, sdf, m1e, m1f, c1, g1, acc, want_hess)
    _kappa_terms(te, tf, ne, nf, chi, kb, tt, (-m1e[0], -m1e[1], -m1e[2]),
                 (-m1f[0], -m1f[1], -m1f[2]), sde, sdf, c2, g2, acc, want_hess)  # fmt: skip
    _twist_terms(te, tf, ne, nf, chi, kb, tt, ct, gt, acc, want_hess)
    if want_hess:
        _second_derivatives(acc, hess)
    if sa != 1.0 or sb != 1.0:
        for col, sg in ((9, sa), (10, sb)):
            g1[col] *= sg
            g2[col] *= sg
            gt[col] *= sg
            if want_hess:
                for r in range(11):
                    hess[col, r] *= sg
                    hess[r, col] *= sg


@compiled_only
def bend_twist_stencil(
    xa, xb, xc, m1e, m2e, m1f, m2f, sa, sb, tau, k1, k2, kt, kbar1, kbar2, tbar, grad, hess,
    g1, g2, gt, acc, want_hess=True,
):  # fmt: skip
    """Energies (bend, twist), gradient (11) and Hessian (11 x 11) of one 3-D stencil.

    Points ``xa, xb, xc`` and the material directors ``m1e .. m2f`` of the stored edges are
    3-tuples, ``sa``/``sb`` the signs that orient the edges along the stencil, ``tau`` the
    twist; ``k*`` are EI1/l, EI2/l, GJ/l (N m). ``g1, g2, gt`` (11) and ``acc`` (7, 3, 3) are
    scratch. Without ``want_hess`` the Hessian is neither computed nor written (a residual
    alone).
    """
    geometry = _geometry(xa, xb, xc)
    kappa1, kappa2 = _curvatures(geometry[2], m1e, m2e, m1f, m2f, sa, sb)
    d1, d2, dtau = kappa1 - kbar1, kappa2 - kbar2, tau - tbar
    c1, c2, ct = k1 * d1, k2 * d2, kt * dtau
    _derivatives(geometry, m1e, m2e, m1f, m2f, sa, sb, c1, c2, ct, g1, g2, gt, hess, acc,
                 want_hess)  # fmt: skip
    for p in range(11):
        grad[p] = c1 * g1[p] + c2 * g2[p] + ct * gt[p]
    if want_hess:
        for p in range(11):
            a1, a2, a3 = k1 * g1[p], k2 * g2[p], kt * gt[p]
            for r in range(11):
                hess[p, r] += a1 * g1[r] + a2 * g2[r] + a3 * gt[r]
    return 0.5 * (k1 * d1 * d1 + k2 * d2 * d2), 0.5 * kt * dtau * dtau


@compiled_only
def bend_twist_measures(xa, xb, xc, m1e, m2e, m1f, m2f, sa, sb):
    """The material curvatures ``(kappa1, kappa2)`` of one 3-D stencil (3-tuple arguments)."""
    return _curvatures(_geometry(xa, xb, xc)[2], m1e, m2e, m1f, m2f, sa, sb)


@njit(cache=True)
def bend_twist_terms(
    xa, xb, xc, m1e, m2e, m1f, m2f, sa, sb, c1, c2, ct, g1, g2, gt, hess, acc, want_hess
):
    """The gradients of kappa1, kappa2 and the twist of one 3-D stencil and, if ``want_hess``,
    their second derivatives weighted by ``c1, c2, ct`` (see :func:`_derivatives`)."""
    _derivatives(_geometry(xa, xb, xc), m1e, m2e, m1f, m2f, sa, sb, c1, c2, ct, g1, g2, gt,
                 hess, acc, want_hess)  # fmt: skip


@njit(cache=True)
def material_curvatures(x, st_nodes, st_edges, st_signs, m1, m2, out):
    """Material curvatures (kappa1, kappa2) of every 3-D stencil."""
    for k in range(st_nodes.shape[0]):
        ea = st_edges[k, 0]
        eb = st_edges[k, 1]
        out[k, 0], out[k, 1] = bend_twist_measures(
            _row(x, st_nodes[k, 0]), _row(x, st_nodes[k, 1]), _row(x, st_nodes[k, 2]),
            _row(m1, ea), _row(m2, ea), _row(m1, eb), _row(m2, eb), st_signs[k, 0],
            st_signs[k, 1],
        )  # fmt: skip
