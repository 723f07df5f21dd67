"""Stretching energy of rod edges, with exact gradient and Hessian.

For an edge ``e = x_b - x_a`` of rest length ``l0`` and axial stiffness ``EA`` (N),

    E_s = EA / (2 l0) (|e| - l0)^2,

the discrete form of ``(EA / 2) int eps^2 ds`` with the engineering strain ``eps = |e| / l0 - 1``.
A *tension-only* edge (a cable or rubber band) stores no energy while slack (``|e| < l0``): it cannot
push. The kernels work in 2-D (planar scenes) and 3-D alike; ``d`` is the number of coordinates.
"""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True)
def stretch_terms(x, edge_nodes, rest_length, axial_stiffness, tension_only, energy, grad, hess):
    """Energy (J), local gradient (2d) and local Hessian (2d x 2d) of every edge.

    ``x`` holds node positions (n_nodes, d); outputs are per edge, in the local order
    ``(x_a, x_b)``.
    """
    d = x.shape[1]
    for j in range(edge_nodes.shape[0]):
        e = x[edge_nodes[j, 1]] - x[edge_nodes[j, 0]]
        length = np.sqrt(np.sum(e * e))
        l0 = rest_length[j]
        k = axial_stiffness[j] / l0
        stretch = length - l0
        grad[j, :] = 0.0
        hess[j, :, :] = 0.0
        if tension_only[j] and stretch <= 0.0:
            energy[j] = 0.0
            continue
        energy[j] = 0.5 * k * stretch * stretch
        t = e / length
        # d2E/de2 = k [t t^T + (1 - l0/|e|)(I - t t^T)]
        a = k * stretch / length
        for p in range(d):
            grad[j, p] = -k * stretch * t[p]
            grad[j, d + p] = k * stretch * t[p]
            for r in range(d):
                h = (k - a) * t[p] * t[r]
                if p == r:
                    h += a
                hess[j, p, r] = h
                hess[j, d + p, d + r] = h
                hess[j, p, d + r] = -h
                hess[j, d + p, r] = -h
