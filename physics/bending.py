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


@njit(cache=True)
def planar_bend_stencil(xa, xb, xc, k, kappa_bar, grad, hess, work):
    """Planar bending of one stencil: energy (J); fills gradient (6) and Hessian (6 x 6).

    ``k`` is EI / l (N m). ``work`` (9, 4) is scratch space.
    """
    kappa = planar_curvature_terms(xa, xb, xc, grad, hess, work, True)
    dk = kappa - kappa_bar
    c = k * dk
    for p in range(6):
        for r in range(6):
            hess[p, r] = c * hess[p, r] + k * grad[p] * grad[r]
    for p in range(6):
        grad[p] *= c
    return 0.5 * k * dk * dk


@njit(cache=True)
def planar_curvature_terms(xa, xb, xc, gk, hess, work, want_hess):
    """The curvature ``kappa = 2 tan(phi / 2)`` of a planar stencil, returned; fills ``gk`` (6)
    with its gradient and, if ``want_hess``, ``hess`` (6 x 6) with its Hessian.

    With ``c = e x f`` and ``d = |e||f| + e.f``, ``kappa = 2 c / d``. ``work`` (9, 4) is
    scratch space.
    """
    e0, e1 = xb[0] - xa[0], xb[1] - xa[1]
    f0, f1 = xc[0] - xb[0], xc[1] - xb[1]
    ne = np.sqrt(e0 * e0 + e1 * e1)
    nf = np.sqrt(f0 * f0 + f1 * f1)
    cr = e0 * f1 - e1 * f0
    dd = ne * nf + e0 * f0 + e1 * f1
    kappa = 2.0 * cr / dd
    gc, gd, g_e = work[0], work[1], work[2]
    h_e = work[4:8]
    gc[0], gc[1], gc[2], gc[3] = f1, -f0, -e1, e0
    gd[0], gd[1] = nf / ne * e0 + f0, nf / ne * e1 + f1
    gd[2], gd[3] = ne / nf * f0 + e0, ne / nf * f1 + e1
    te = (e0 / ne, e1 / ne)
    tf = (f0 / nf, f1 / nf)
    for p in range(4):
        g_e[p] = 2.0 * (gc[p] / dd - cr * gd[p] / (dd * dd))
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
            d2k = 2.0 * (
                hc / dd
                - (gc[p] * gd[r] + gd[p] * gc[r]) * inv_d2
                - cr * hd * inv_d2
                + 2.0 * cr * gd[p] * gd[r] * inv_d2 / dd
            )
            h_e[p, r] = d2k
    for p in range(2):
        for r in range(2):
            ee, ef, fe, ff = h_e[p, r], h_e[p, 2 + r], h_e[2 + p, r], h_e[2 + p, 2 + r]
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


@njit(cache=True, inline="always")
def _cross_into(a, b, out):
    out[0] = a[1] * b[2] - a[2] * b[1]
    out[1] = a[2] * b[0] - a[0] * b[2]
    out[2] = a[0] * b[1] - a[1] * b[0]


@njit(cache=True, inline="always")
def _outer_add(m, c, a, b):
    """m += c a b^T."""
    for i in range(3):
        for j in range(3):
            m[i, j] += c * a[i] * b[j]


@njit(cache=True, inline="always")
def _crossmat_add(m, c, v):
    """m += c [v]_x (the matrix of v x .)."""
    m[0, 1] -= c * v[2]
    m[0, 2] += c * v[1]
    m[1, 0] += c * v[2]
    m[1, 2] -= c * v[0]
    m[2, 0] -= c * v[1]
    m[2, 1] += c * v[0]


@njit(cache=True, inline="always")
def _eye_add(m, c):
    for i in range(3):
        m[i, i] += c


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
def _kappa_terms(te, tf, ne, nf, chi, kb, tt, sde, sdf, qe, qf, c, grad, acc, w, want_hess):
    """One material curvature ``kappa = kb . (sde + sdf) / 2``: gradient and second derivatives.

    ``kappa1``: ``sd = m2``, ``q = m1``;  ``kappa2``: ``sd = -m1``, ``q = m2`` (so that
    ``d(sd)/dtheta = -q``). On return ``grad`` holds d(kappa)/d(local DOFs) and
    (if ``want_hess``) ``c`` times the second derivatives of kappa has been added to the
    accumulators ``acc`` (7, 3, 3): edge blocks ee, ef, fe, ff; theta-theta diagonal; the
    (edge, theta_e) and (edge, theta_f) vectors. ``w`` (8, 3) is scratch space.
    """
    dt_, a, b, de, df = w[0], w[1], w[2], w[3], w[4]
    for i in range(3):
        dt_[i] = (sde[i] + sdf[i]) / chi
    kappa = 0.5 * dot3(kb, sde) + 0.5 * dot3(kb, sdf)
    _cross_into(tf, dt_, a)
    _cross_into(te, dt_, b)
    for i in range(3):
        de[i] = (-kappa * tt[i] + a[i]) / ne
        df[i] = (-kappa * tt[i] - b[i]) / nf
        grad[i] = -de[i]
        grad[3 + i] = de[i] - df[i]
        grad[6 + i] = df[i]
    grad[9] = -0.5 * dot3(kb, qe)
    grad[10] = -0.5 * dot3(kb, qf)
    if not want_hess:
        return
    dee, def_, dfe, dff = acc[0], acc[1], acc[2], acc[3]
    ne2, nf2, nef = ne * ne, nf * nf, ne * nf
    _outer_add(dee, c * 2.0 * kappa / ne2, tt, tt)
    _outer_add(dee, -c / ne2, a, tt)
    _outer_add(dee, -c / ne2, tt, a)
    _eye_add(dee, -c * kappa / (chi * ne2))
    _outer_add(dee, c * kappa / (chi * ne2), te, te)
    _outer_add(dee, c * 0.5 / ne2, kb, sde)
    _outer_add(dff, c * 2.0 * kappa / nf2, tt, tt)
    _outer_add(dff, c / nf2, b, tt)
    _outer_add(dff, c / nf2, tt, b)
    _eye_add(dff, -c * kappa / (chi * nf2))
    _outer_add(dff, c * kappa / (chi * nf2), tf, tf)
    _outer_add(dff, c * 0.5 / nf2, kb, sdf)
    # the cross block and its transpose
    for blk, tr in ((def_, False), (dfe, True)):
        cc = c / nef
        ck = -c * kappa / (chi * nef)
        for i in range(3):
            for j in range(3):
                p, r = (j, i) if tr else (i, j)
                v = ck * te[p] * tf[r] + cc * (2.0 * kappa * tt[p] * tt[r] - a[p] * tt[r])
                v += cc * tt[p] * b[r]
                blk[i, j] += v
            blk[i, i] += ck
        sgn = 1.0 if tr else -1.0  # [v]_x^T = -[v]_x
        _crossmat_add(blk, sgn * cc, dt_)
    acc[4, 0, 0] += -0.5 * c * dot3(kb, sde)
    acc[4, 1, 1] += -0.5 * c * dot3(kb, sdf)
    cross_e, cross_f = w[5], w[6]
    for col, q in ((0, qe), (1, qf)):
        kq = 0.5 * dot3(kb, q)
        _cross_into(tf, q, cross_e)
        _cross_into(te, q, cross_f)
        for i in range(3):
            acc[5 + col, 0, i] += c * (kq * tt[i] - cross_e[i] / chi) / ne
            acc[5 + col, 1, i] += c * (kq * tt[i] + cross_f[i] / chi) / nf


@njit(cache=True)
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
    dee, def_, dfe, dff = acc[0], acc[1], acc[2], acc[3]
    ce, cf, cef = -0.5 * c / (ne * ne), 0.5 * c / (nf * nf), 0.5 * c / (ne * nf)
    _outer_add(dee, ce, kb, te)
    _outer_add(dee, ce, kb, tt)
    _crossmat_add(dee, 2.0 * ce / chi, tf)
    _crossmat_add(dff, 2.0 * cf / chi, te)
    _outer_add(dff, -cf, kb, tf)
    _outer_add(dff, -cf, kb, tt)
    _crossmat_add(def_, 2.0 * cef / chi, te)
    _outer_add(def_, -cef, kb, tt)
    _crossmat_add(dfe, -2.0 * cef / chi, tf)
    _outer_add(dfe, -cef, kb, tt)


@njit(cache=True)
def _second_derivatives(acc, hess):
    """The stencil's weighted second-derivative matrix (11 x 11) from its accumulators."""
    _assemble_edge_blocks(acc[0], acc[1], acc[2], acc[3], hess)
    for i in range(9, 11):
        for j in range(11):
            hess[i, j] = 0.0
            hess[j, i] = 0.0
    hess[9, 9] = acc[4, 0, 0]
    hess[10, 10] = acc[4, 1, 1]
    _edge_theta_column(acc[5, 0], acc[5, 1], hess, 9)
    _edge_theta_column(acc[6, 0], acc[6, 1], hess, 10)


@njit(cache=True)
def _geometry(xa, xb, xc, w):
    """Unit tangents ``te``, ``tf``, curvature binormal ``kb`` and ``tt = (te + tf) / chi`` of a
    stencil into ``w[8:12]``; returns ``(|e|, |f|, chi = 1 + te . tf)``."""
    te, tf, kb, tt = w[8], w[9], w[10], w[11]
    for i in range(3):
        te[i] = xb[i] - xa[i]
        tf[i] = xc[i] - xb[i]
    ne = np.sqrt(dot3(te, te))
    nf = np.sqrt(dot3(tf, tf))
    for i in range(3):
        te[i] /= ne
        tf[i] /= nf
    chi = 1.0 + dot3(te, tf)
    _cross_into(te, tf, kb)
    for i in range(3):
        kb[i] *= 2.0 / chi
        tt[i] = (te[i] + tf[i]) / chi
    return ne, nf, chi


@njit(cache=True, inline="always")
def _curvatures(kb, m1e, m2e, m1f, m2f, sa, sb):
    """Material curvatures ``(kappa1, kappa2)`` from the curvature binormal."""
    kappa1 = 0.5 * (sa * dot3(kb, m2e) + sb * dot3(kb, m2f))
    kappa2 = -0.5 * (dot3(kb, m1e) + dot3(kb, m1f))
    return kappa1, kappa2


@njit(cache=True)
def _derivatives(
    ne, nf, chi, m1e, m2e, m1f, m2f, sa, sb, c1, c2, ct, g1, g2, gt, hess, acc, w, want_hess
):
    """Gradients ``g1, g2, gt`` (11 each) of kappa1, kappa2 and the twist and, if
    ``want_hess``, ``hess`` = ``c1 d2(kappa1) + c2 d2(kappa2) + ct d2(tau)`` (11 x 11), for the
    geometry that :func:`_geometry` left in ``w``. Derivatives are with respect to the stored
    twist angles: a flipped edge's (``sa``/``sb`` = -1) local angle is minus the stored one.
    """
    te, tf, kb, tt = w[8], w[9], w[10], w[11]
    sde, sdf, qe, qf = w[12], w[13], w[14], w[15]
    if want_hess:
        acc[:, :, :] = 0.0
    for i in range(3):
        sde[i] = sa * m2e[i]
        sdf[i] = sb * m2f[i]
        qe[i] = m1e[i]
        qf[i] = m1f[i]
    _kappa_terms(te, tf, ne, nf, chi, kb, tt, sde, sdf, qe, qf, c1, g1, acc, w, want_hess)
    for i in range(3):
        sde[i] = -m1e[i]
        sdf[i] = -m1f[i]
        qe[i] = sa * m2e[i]
        qf[i] = sb * m2f[i]
    _kappa_terms(te, tf, ne, nf, chi, kb, tt, sde, sdf, qe, qf, c2, g2, acc, w, want_hess)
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


@njit(cache=True)
def bend_twist_stencil(
    xa,
    xb,
    xc,
    m1e,
    m2e,
    m1f,
    m2f,
    sa,
    sb,
    tau,
    k1,
    k2,
    kt,
    kbar1,
    kbar2,
    tbar,
    grad,
    hess,
    g1,
    g2,
    gt,
    acc,
    w,
    want_hess=True,
):
    """Energies (bend, twist), gradient (11) and Hessian (11 x 11) of one 3-D stencil.

    ``m1e .. m2f`` are the material directors of the stored edges, ``sa``/``sb`` the signs that
    orient them along the stencil, ``tau`` the twist; ``k*`` are EI1/l, EI2/l, GJ/l (N m).
    Without ``want_hess`` the Hessian is neither computed nor written (a residual alone).
    """
    ne, nf, chi = _geometry(xa, xb, xc, w)
    kappa1, kappa2 = _curvatures(w[10], m1e, m2e, m1f, m2f, sa, sb)
    d1, d2, dtau = kappa1 - kbar1, kappa2 - kbar2, tau - tbar
    c1, c2, ct = k1 * d1, k2 * d2, kt * dtau
    _derivatives(
        ne, nf, chi, m1e, m2e, m1f, m2f, sa, sb, c1, c2, ct, g1, g2, gt, hess, acc, w, want_hess
    )
    for p in range(11):
        grad[p] = c1 * g1[p] + c2 * g2[p] + ct * gt[p]
    if want_hess:
        for p in range(11):
            a1, a2, a3 = k1 * g1[p], k2 * g2[p], kt * gt[p]
            for r in range(11):
                hess[p, r] += a1 * g1[r] + a2 * g2[r] + a3 * gt[r]
    return 0.5 * (k1 * d1 * d1 + k2 * d2 * d2), 0.5 * kt * dtau * dtau


@njit(cache=True)
def bend_twist_measures(xa, xb, xc, m1e, m2e, m1f, m2f, sa, sb, w):
    """The material curvatures ``(kappa1, kappa2)`` of one 3-D stencil (``w``: scratch)."""
    _geometry(xa, xb, xc, w)
    return _curvatures(w[10], m1e, m2e, m1f, m2f, sa, sb)


@njit(cache=True)
def bend_twist_terms(
    xa, xb, xc, m1e, m2e, m1f, m2f, sa, sb, c1, c2, ct, g1, g2, gt, hess, acc, w, want_hess
):
    """The gradients of kappa1, kappa2 and the twist of one 3-D stencil and, if ``want_hess``,
    their second derivatives weighted by ``c1, c2, ct`` (see :func:`_derivatives`)."""
    ne, nf, chi = _geometry(xa, xb, xc, w)
    _derivatives(
        ne, nf, chi, m1e, m2e, m1f, m2f, sa, sb, c1, c2, ct, g1, g2, gt, hess, acc, w, want_hess
    )


@njit(cache=True)
def material_curvatures(x, st_nodes, st_edges, st_signs, m1, m2, out):
    """Material curvatures (kappa1, kappa2) of every 3-D stencil."""
    w = np.empty((16, 3))
    for k in range(st_nodes.shape[0]):
        ea = st_edges[k, 0]
        eb = st_edges[k, 1]
        out[k, 0], out[k, 1] = bend_twist_measures(
            x[st_nodes[k, 0]],
            x[st_nodes[k, 1]],
            x[st_nodes[k, 2]],
            m1[ea],
            m2[ea],
            m1[eb],
            m2[eb],
            st_signs[k, 0],
            st_signs[k, 1],
            w,
        )
