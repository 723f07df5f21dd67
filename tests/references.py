"""Independent closed-form and numerical references for validating the rod engine.

Nothing here imports the engine: each reference is derived from beam theory directly and solved
with numpy/scipy only, so agreement with the engine is a genuine check. All inputs and outputs
are SI (N, m, Pa, kg/m, rad, rad/s) unless a docstring says the value is a fraction of L.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.integrate import solve_bvp
from scipy.optimize import brentq


def _positive(field: str, value: float) -> float:
    """Reject non-finite or non-positive inputs so a typo cannot produce a plausible number."""
    x = float(value)
    if not (math.isfinite(x) and x > 0.0):
        raise ValueError(f"{field} must be a positive finite number, got {value!r}")
    return x


def eb_tip_load_deflection(P: float, L: float, EI: float) -> float:
    """Euler-Bernoulli cantilever tip deflection under tip load P (N): P L^3 / (3 EI), in m."""
    return P * _positive("L", L) ** 3 / (3.0 * _positive("EI", EI))


def eb_tip_load_slope(P: float, L: float, EI: float) -> float:
    """Euler-Bernoulli cantilever tip slope under tip load P (N): P L^2 / (2 EI), in rad."""
    return P * _positive("L", L) ** 2 / (2.0 * _positive("EI", EI))


def eb_self_weight_deflection(q: float, L: float, EI: float) -> float:
    """Euler-Bernoulli cantilever tip deflection under uniform load q (N/m): q L^4 / (8 EI)."""
    return q * _positive("L", L) ** 4 / (8.0 * _positive("EI", EI))


def _cantilever_characteristic(x: float) -> float:
    """(1 + cos x cosh x) / cosh x, which has the same roots but stays O(1) for large x."""
    sech = 2.0 * math.exp(-x) / (1.0 + math.exp(-2.0 * x))
    return math.cos(x) + sech


def cantilever_beta_l(n_modes: int) -> np.ndarray:
    """First ``n_modes`` roots beta_k L of the clamped-free frequency equation 1 + cos cosh = 0.

    Root k lies in ((k-1) pi, k pi), the interval centred on (2k-1) pi / 2, where the scaled
    characteristic function changes sign exactly once.
    """
    if isinstance(n_modes, bool) or int(n_modes) != n_modes or n_modes < 1:
        raise ValueError(f"n_modes must be an integer >= 1, got {n_modes!r}")
    roots = [
        brentq(_cantilever_characteristic, (k - 1) * math.pi, k * math.pi, xtol=1e-14)
        for k in range(1, int(n_modes) + 1)
    ]
    return np.array(roots)


def cantilever_frequencies(n_modes: int, L: float, EI: float, rho_A: float) -> np.ndarray:
    """Euler-Bernoulli cantilever angular frequencies (rad/s) for mass per length rho_A (kg/m).

    omega_k = (beta_k L)^2 sqrt(EI / (rho_A L^4)).
    """
    scale = math.sqrt(_positive("EI", EI) / (_positive("rho_A", rho_A) * _positive("L", L) ** 4))
    return cantilever_beta_l(n_modes) ** 2 * scale


@dataclass(frozen=True, eq=False)
class ElasticaSolution:
    """Large-deflection cantilever shape; lengths are fractions of L, angles in rad.

    ``s`` is arc length / L on the solver mesh; ``x`` (along the undeformed rod) and ``z``
    (upward, so negative under the load) are the centreline coordinates / L; ``theta`` is the
    tangent angle below horizontal.
    """

    load_parameter: float
    s: np.ndarray
    x: np.ndarray
    z: np.ndarray
    theta: np.ndarray
    tip_drop: float
    tip_x: float
    tip_angle: float


def _elastica_rhs(load: float):
    """ODE right-hand side and Jacobian for the state (theta, theta', x, z)."""

    def fun(_s: np.ndarray, y: np.ndarray) -> np.ndarray:
        theta, kappa = y[0], y[1]
        return np.vstack([kappa, -load * np.cos(theta), np.cos(theta), -np.sin(theta)])

    def jac(_s: np.ndarray, y: np.ndarray) -> np.ndarray:
        theta = y[0]
        dfdy = np.zeros((4, 4, theta.size))
        dfdy[0, 1] = 1.0
        dfdy[1, 0] = load * np.sin(theta)
        dfdy[2, 0] = -np.sin(theta)
        dfdy[3, 0] = -np.cos(theta)
        return dfdy

    return fun, jac


def _elastica_bc(ya: np.ndarray, yb: np.ndarray) -> np.ndarray:
    """Clamped at s=0 (theta = x = z = 0); moment-free tip at s=1 (theta' = 0)."""
    return np.array([ya[0], yb[1], ya[2], ya[3]])


def _linear_guess(load: float, s: np.ndarray) -> np.ndarray:
    """Small-deflection solution theta = load (s - s^2/2) with its geometry, as a BVP guess."""
    theta = load * (s - 0.5 * s**2)
    return np.vstack([theta, load * (1.0 - s), s, -load * (0.5 * s**2 - s**3 / 6.0)])


def _solve_elastica(load: float, s: np.ndarray, guess: np.ndarray):
    fun, jac = _elastica_rhs(load)
    sol = solve_bvp(fun, _elastica_bc, s, guess, fun_jac=jac, tol=1e-10, max_nodes=200_000)
    if not sol.success:
        raise RuntimeError(f"elastica solve failed at load {load:g}: {sol.message}")
    return sol


def elastica_tip_load(load_parameter: float) -> ElasticaSolution:
    """Inextensible cantilever under a vertical dead tip load; load_parameter = P L^2 / (E I).

    Solves theta'' = -load_parameter cos(theta) on s in [0, 1] with theta(0) = 0 and
    theta'(1) = 0, together with x' = cos(theta), z' = -sin(theta), x(0) = z(0) = 0. The load
    is raised by continuation from the linear solution so Newton always starts close by.
    """
    target = _positive("load_parameter", load_parameter)
    # The linear guess is good while the tip angle load/2 stays well below pi/2; beyond that,
    # step the load up geometrically, reusing each converged shape as the next guess.
    loads = [min(target, 1.0)]
    while loads[-1] < target:
        loads.append(min(target, 1.5 * loads[-1]))
    s = np.linspace(0.0, 1.0, 101)
    sol = _solve_elastica(loads[0], s, _linear_guess(loads[0], s))
    for load in loads[1:]:
        sol = _solve_elastica(load, sol.x, sol.y)
    theta, _, x, z = sol.y
    return ElasticaSolution(
        load_parameter=target,
        s=sol.x.copy(),
        x=x.copy(),
        z=z.copy(),
        theta=theta.copy(),
        tip_drop=float(-z[-1]),
        tip_x=float(x[-1]),
        tip_angle=float(theta[-1]),
    )


def y_frame_out_of_plane_tip_deflection(
    stem_length: float, arm_length: float, y_angle: float, EI: float, GJ: float, force: float
) -> float:
    """Out-of-plane tip deflection (m) of a planar Y frame by Castigliano's unit-load method.

    Geometry: a vertical stem of length Ls clamped at the origin, joint at (0, 0, Ls), and two
    arms of length La leaving the joint at y_angle / 2 (rad) either side of vertical in the x-z
    plane. A force F (N) along +y acts at one arm tip; the other arm is unloaded, so only the
    loaded arm and the stem carry moment. Linear, small deflection, Euler-Bernoulli bending with
    the same EI about both section axes, Saint-Venant torsion GJ.

    Moments from r x F with r from the section to the tip (magnitudes, signs drop out because
    each enters squared):
      * arm, distance s from the tip: pure bending F s (the force is normal to the arm);
      * stem at height z: bending F (Ls - z + La cos(a/2)) from the tip's height above the
        section, and torque F La sin(a/2) from the tip's horizontal offset.
    Multiplying each moment by its unit-load counterpart (the same expression with F = 1) and
    integrating over the members gives, with c = La cos(a/2),
      delta = F [La^3 / (3 EI) + ((Ls + c)^3 - c^3) / (3 EI) + Ls (La sin(a/2))^2 / GJ].
    """
    Ls = float(stem_length)
    if not (math.isfinite(Ls) and Ls >= 0.0):
        raise ValueError(f"stem_length must be a non-negative finite number, got {stem_length!r}")
    La = _positive("arm_length", arm_length)
    EI = _positive("EI", EI)
    GJ = _positive("GJ", GJ)
    if not math.isfinite(float(y_angle)):
        raise ValueError(f"y_angle must be a finite angle in rad, got {y_angle!r}")
    half = 0.5 * float(y_angle)
    c = La * math.cos(half)
    arm_bending = La**3 / (3.0 * EI)
    stem_bending = ((Ls + c) ** 3 - c**3) / (3.0 * EI)
    stem_torsion = Ls * (La * math.sin(half)) ** 2 / GJ
    return float(force) * (arm_bending + stem_bending + stem_torsion)
