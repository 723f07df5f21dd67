"""Stretching energy of rod edges, with exact gradient and Hessian.

For an edge ``e = x_b - x_a`` of rest length ``l0`` and axial stiffness ``EA`` (N),

    E_s = EA / (2 l0) (|e| - l0)^2,

the discrete form of ``(EA / 2) int eps^2 ds`` with the engineering strain ``eps = |e| / l0 - 1``.
A *tension-only* edge (a cable or rubber band) stores no energy while slack (``|e| < l0``):
it cannot push. The kernels work in 2-D (planar scenes) and 3-D alike; ``d`` is the number of
coordinates.
"""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True)
def stretch_edge(xa, xb, rest_length, axial_stiffness, tension_only, grad, hess):
    """Energy (J) of one edge; fills its gradient (2d) and Hessian (2d x 2d), order (xa, xb)."""
    d = xa.shape[0]
    length = 0.0
    for p in range(d):
        length += (xb[p] - xa[p]) ** 2
    length = np.sqrt(length)
    k = axial_stiffness / rest_length
    stretch = length - rest_length
    if tension_only and stretch <= 0.0:
        grad[:] = 0.0
        hess[:, :] = 0.0
        return 0.0
    # d2E/de2 = k [t t^T + (1 - l0/|e|)(I - t t^T)]
    a = k * stretch / length
    for p in range(d):
        tp = (xb[p] - xa[p]) / length
        grad[p] = -k * stretch * tp
        grad[d + p] = k * stretch * tp
        for r in range(d):
            h = (k - a) * tp * (xb[r] - xa[r]) / length
            if p == r:
                h += a
            hess[p, r] = h
            hess[d + p, d + r] = h
            hess[p, d + r] = -h
            hess[d + p, r] = -h
    return 0.5 * k * stretch * stretch
