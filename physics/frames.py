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


@njit(cache=True, inline="always")
def dot3(a, b):
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


@njit(cache=True, inline="always")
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
def rotate_about(v, axis, angle):
    """Rotate ``v`` about the unit ``axis`` by ``angle`` (Rodrigues)."""
    c = np.cos(angle)
    s = np.sin(angle)
    return c * v + s * cross3(axis, v) + (1.0 - c) * dot3(axis, v) * axis


@njit(cache=True)
def signed_angle(a, b, n):
    """Angle from ``a`` to ``b`` measured about ``n`` (radians, in (-pi, pi])."""
    w = cross3(a, b)
    return np.arctan2(dot3(w, n), dot3(a, b))


@njit(cache=True)
def transport_frames(x, edge_nodes, t_src, u_src, t_out, u_out):
    """Tangents and time-parallel reference directors of every edge at positions ``x``."""
    for j in range(edge_nodes.shape[0]):
        e = x[edge_nodes[j, 1]] - x[edge_nodes[j, 0]]
        t = e / np.sqrt(dot3(e, e))
        u = parallel_transport(u_src[j], t_src[j], t)
        # Re-orthonormalise: keeps round-off from accumulating over many steps.
        u = u - dot3(u, t) * t
        u = u / np.sqrt(dot3(u, u))
        t_out[j] = t
        u_out[j] = u


@njit(cache=True)
def material_frames(t, u, theta, m1_out, m2_out):
    """Material directors ``m1 = cos(theta) u + sin(theta) v``, ``m2 = -sin u + cos v``."""
    for j in range(t.shape[0]):
        v = cross3(t[j], u[j])
        c = np.cos(theta[j])
        s = np.sin(theta[j])
        m1_out[j] = c * u[j] + s * v
        m2_out[j] = -s * u[j] + c * v


@njit(cache=True)
def reference_twist(t, u, st_edges, st_signs, ref_twist_src, out):
    """Reference twist of every stencil, continued from its value at the source frames."""
    for k in range(st_edges.shape[0]):
        ea = st_edges[k, 0]
        eb = st_edges[k, 1]
        te = st_signs[k, 0] * t[ea]
        tf = st_signs[k, 1] * t[eb]
        ut = parallel_transport(u[ea], te, tf)
        ut = rotate_about(ut, tf, ref_twist_src[k])
        out[k] = ref_twist_src[k] + signed_angle(ut, u[eb], tf)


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
