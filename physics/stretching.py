"""Stretching energy of rod edges, with exact gradient and Hessian.

For an edge ``e = x_b - x_a`` of rest length ``l0``, stretch ``lam = |e| / l0`` and axial
stiffness ``EA`` (N, E the small-strain Young's modulus), two laws:

* Hookean (the default): ``E_s = EA l0 / 2 (lam - 1)^2``, the discrete ``(EA / 2) int eps^2 ds``.
  Valid while the strain is small: for rubber within about 10-20 %.
* incompressible neo-Hookean, for rubber bands stretched far: ``E_s = EA l0 / 6 (lam^2 + 2 / lam
  - 3)`` (shear modulus E / 3). It agrees with the Hookean law to first order in the strain and,
  for natural rubber, stays close to measured uniaxial curves up to stretches of about 3-4
  (Treloar); beyond that the chains' finite extensibility stiffens real rubber.

A *tension-only* edge (a cable or band) stores no energy while slack (``lam < 1``): it cannot
push. With ``f = dE/d|e|`` and ``k = d2E/d|e|^2`` the gradient is ``f t`` and the Hessian
``k t t^T + (f / |e|)(I - t t^T)``. The kernels work in 2-D and 3-D alike.
"""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True, inline="always")  # in the assembly's hot loop over edges
def stretch_edge(x, a, b, rest_length, axial_stiffness, tension_only, neo_hookean, grad, hess,
                 want_hess):  # fmt: skip
    """Energy (J) of the edge from node ``a`` to node ``b`` of positions ``x`` (n, d); fills
    its gradient (2d) and, if ``want_hess``, Hessian (2d x 2d), order (x_a, x_b)."""
    d = x.shape[1]
    length = 0.0
    for p in range(d):
        length += (x[b, p] - x[a, p]) ** 2
    length = np.sqrt(length)
    lam = length / rest_length
    if tension_only and lam <= 1.0:
        grad[:] = 0.0
        if want_hess:
            hess[:, :] = 0.0
        return 0.0
    ea = axial_stiffness
    if neo_hookean:
        energy = ea * rest_length / 6.0 * (lam * lam + 2.0 / lam - 3.0)
        force = ea / 3.0 * (lam - 1.0 / (lam * lam))
        stiffness = ea / (3.0 * rest_length) * (1.0 + 2.0 / (lam * lam * lam))
    else:
        energy = 0.5 * ea * rest_length * (lam - 1.0) ** 2
        force = ea * (lam - 1.0)
        stiffness = ea / rest_length
    for p in range(d):
        tp = (x[b, p] - x[a, p]) / length
        grad[p] = -force * tp
        grad[d + p] = force * tp
    if not want_hess:
        return energy
    f_over_l = force / length
    for p in range(d):
        tp = (x[b, p] - x[a, p]) / length
        for r in range(d):
            h = (stiffness - f_over_l) * tp * (x[b, r] - x[a, r]) / length
            if p == r:
                h += f_over_l
            hess[p, r] = h
            hess[d + p, d + r] = h
            hess[p, d + r] = -h
            hess[d + p, r] = -h
    return energy
