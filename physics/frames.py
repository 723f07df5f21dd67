"""Reference and material frames of discrete elastic rods (Bergou et al. 2008, 2010).

Every edge carries an orthonormal reference frame ``(t, u, v)`` with ``t`` the unit tangent. The
frame is *time-parallel transported*: when the edge turns from ``t_src`` to ``t`` the reference
director follows the minimal rotation that takes ``t_src`` to ``t``, so it never spins about the
tangent. The material frame ``(t, m1, m2)`` is the reference frame rotated about ``t`` by the edge's
twist angle ``theta`` (a degree of freedom). At each bend-twist stencil the *reference twist* is the
angle between the parallel-transported reference director of the first edge and the reference
director of the second; it is tracked incrementally so that it is continuous beyond ``pi``.

A stencil may use an edge against its stored direction (joints, where rods meet head to head):
then its tangent is ``-t``, its reference director is unchanged, and its twist angle and second
material director change sign (``m1' = m1``, ``m2' = -m2``, ``theta' = -theta``), which keeps the
flipped frame right-handed.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from physics.jit import compiled_only


@compiled_only
def dot3(a, b):
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


@compiled_only
def cross3(a, b):
    out = np.empty(3)
    out[0] = a[1] * b[2] - a[2] * b[1]
    out[1] = a[2] * b[0] - a[0] * b[2]
    out[2] = a[0] * b[1] - a[1] * b[0]
    return out


@njit(cache=True)
def parallel_transport(u, t0, t1):
    """Rotate ``u`` (perpendicular to unit ``t0``) by the minimal rotation taking ``t0`` to ``t1``.

    Uses ``u - (u.t1) / (1 + t0.t1) (t0 + t1)``, exact for ``u`` perpendicular to ``t0`` and well
    conditioned unless the tangent reverses, which one solver step never does.
    """
    c = 1.0 + dot3(t0, t1)
    if c < 1e-12:
        return u.copy()
    s = dot3(u, t1) / c
    return u - s * (t0 + t1)


@njit(cache=True)
def transport_frames(x, edge_nodes, t_src, u_src, t_out, u_out):
    """Tangents and time-parallel reference directors of every edge at positions ``x``."""
    for j in range(edge_nodes.shape[0]):
        a, b = edge_nodes[j, 0], edge_nodes[j, 1]
        e0, e1, e2 = x[b, 0] - x[a, 0], x[b, 1] - x[a, 1], x[b, 2] - x[a, 2]
        inv = 1.0 / np.sqrt(e0 * e0 + e1 * e1 + e2 * e2)
        t0, t1, t2 = e0 * inv, e1 * inv, e2 * inv
        s0, s1, s2 = t_src[j, 0], t_src[j, 1], t_src[j, 2]
        v0, v1, v2 = u_src[j, 0], u_src[j, 1], u_src[j, 2]
        c = 1.0 + s0 * t0 + s1 * t1 + s2 * t2
        if c > 1e-12:  # parallel transport, see parallel_transport()
            k = (v0 * t0 + v1 * t1 + v2 * t2) / c
            v0, v1, v2 = v0 - k * (s0 + t0), v1 - k * (s1 + t1), v2 - k * (s2 + t2)
        # Re-orthonormalise: keeps round-off from accumulating over many steps.
        d = v0 * t0 + v1 * t1 + v2 * t2
        v0, v1, v2 = v0 - d * t0, v1 - d * t1, v2 - d * t2
        inv = 1.0 / np.sqrt(v0 * v0 + v1 * v1 + v2 * v2)
        t_out[j, 0], t_out[j, 1], t_out[j, 2] = t0, t1, t2
        u_out[j, 0], u_out[j, 1], u_out[j, 2] = v0 * inv, v1 * inv, v2 * inv


@njit(cache=True)
def material_frames(t, u, theta, m1_out, m2_out):
    """Material directors ``m1 = cos(theta) u + sin(theta) v``, ``m2 = -sin u + cos v``."""
    for j in range(t.shape[0]):
        c = np.cos(theta[j])
        s = np.sin(theta[j])
        for i in range(3):
            i1 = (i + 1) % 3
            i2 = (i + 2) % 3
            v = t[j, i1] * u[j, i2] - t[j, i2] * u[j, i1]
            m1_out[j, i] = c * u[j, i] + s * v
            m2_out[j, i] = -s * u[j, i] + c * v


@njit(cache=True)
def reference_twist(t, u, st_edges, st_signs, ref_twist_src, out):
    """Reference twist of every stencil, continued from its value at the source frames.

    The director of the first edge is parallel transported onto the second edge's tangent and
    rotated by the source reference twist; the remaining signed angle to the second edge's
    director (about its tangent) is the change of reference twist.
    """
    for k in range(st_edges.shape[0]):
        ea, eb = st_edges[k, 0], st_edges[k, 1]
        sa, sb = st_signs[k, 0], st_signs[k, 1]
        a0, a1, a2 = sa * t[ea, 0], sa * t[ea, 1], sa * t[ea, 2]
        b0, b1, b2 = sb * t[eb, 0], sb * t[eb, 1], sb * t[eb, 2]
        p0, p1, p2 = u[ea, 0], u[ea, 1], u[ea, 2]
        c = 1.0 + a0 * b0 + a1 * b1 + a2 * b2
        if c > 1e-12:
            f = (p0 * b0 + p1 * b1 + p2 * b2) / c
            p0, p1, p2 = p0 - f * (a0 + b0), p1 - f * (a1 + b1), p2 - f * (a2 + b2)
        # rotate p about b by the source reference twist (Rodrigues; p is perpendicular to b)
        cs, sn = np.cos(ref_twist_src[k]), np.sin(ref_twist_src[k])
        w0, w1, w2 = b1 * p2 - b2 * p1, b2 * p0 - b0 * p2, b0 * p1 - b1 * p0
        p0, p1, p2 = cs * p0 + sn * w0, cs * p1 + sn * w1, cs * p2 + sn * w2
        q0, q1, q2 = u[eb, 0], u[eb, 1], u[eb, 2]
        x0, x1, x2 = p1 * q2 - p2 * q1, p2 * q0 - p0 * q2, p0 * q1 - p1 * q0
        angle = np.arctan2(x0 * b0 + x1 * b1 + x2 * b2, p0 * q0 + p1 * q1 + p2 * q2)
        out[k] = ref_twist_src[k] + angle


def initial_director(t: np.ndarray, hint: np.ndarray | None) -> np.ndarray:
    """A unit vector perpendicular to ``t``: ``hint`` projected, else the least-aligned axis."""
    if hint is None:
        hint = np.eye(3)[int(np.argmin(np.abs(t)))]
    u = hint - np.dot(hint, t) * t
    norm = np.linalg.norm(u)
    if norm < 1e-8:
        raise ValueError("m1_hint must not be parallel to the rod's first edge")
    return u / norm


def space_parallel_directors(tangents: np.ndarray, u0: np.ndarray) -> np.ndarray:
    """Reference directors along a chain of edges, each transported from the previous one.

    This is the twist-free frame of the rest shape: with it every reference twist along the rod
    starts at zero.
    """
    out = np.empty_like(tangents)
    out[0] = u0
    for j in range(1, len(tangents)):
        u = parallel_transport(out[j - 1], tangents[j - 1], tangents[j])
        u -= np.dot(u, tangents[j]) * tangents[j]
        out[j] = u / np.linalg.norm(u)
    return out
