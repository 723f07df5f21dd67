"""The Newton solver's convergence test: a result marked converged is converged.

"Converged" means the residual is within ``rtol`` of the force the structure carries (loads,
support reactions, inertia) or at its round-off level, and the Newton correction at the
returned point, the estimate of its error, is within ``xtol`` of the structure's size
(``docs/engine.md``, "Convergence"). The checks here recompute the residual from the returned
state and compare it with the applied load and with an independent round-off bound; the
references are the elastica (``solve_bvp``) and energy conservation.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.linalg
from builders import cantilever
from references import elastica_tip_load

from physics import (
    ConvergenceError,
    Loads,
    Model,
    NewtonOptions,
    Rectangle,
    RodNetwork,
    SolidCircle,
    integrate,
    solve_static,
)
from physics.materials import STEEL, Material
from physics.newton import _converged

EPS = np.finfo(float).eps
SOFT = Material("issue strip", youngs_modulus=1e9, density=1000.0, poisson_ratio=0.3)
STRIP = Rectangle(width=0.01, thickness=0.001)  # EA / EI = 1.2e7 / m^2
CIRCLE = SolidCircle(0.005)


def clamped(section, material, planar, n=51):
    """A 1 m cantilever along +x, clamped at the origin, no gravity: (model, tip node)."""
    net = RodNetwork(planar=planar)
    ends = ([0.0, 0.0], [1.0, 0.0]) if planar else ([0.0, 0.0, 0.0], [1.0, 0.0, 0.0])
    hint = None if planar else [0.0, 0.0, 1.0]
    rod = net.add_rod(section=section, material=material, start=ends[0], end=ends[1],
                      n_nodes=n, m1_hint=hint)  # fmt: skip
    net.clamp(rod)
    return Model(net, gravity=0.0), rod.nodes[-1]


def free_residual(model, state, loads):
    """Norm (N) of the residual at the free DOFs, recomputed at ``state``."""
    ev = model.assemble(state.q, state, dead_load=model.dead_load_vector(loads))
    return float(np.linalg.norm(ev.residual))


def round_off_bound(model, state):
    """The residual that one rounding of every coordinate can leave (N): a coordinate of size X
    is stored to eps X, felt through the axial stiffness EA / l of its edges."""
    x = np.abs(state.q[model.node_dofs]).max()
    k = model.axial_stiffness / model.rest_length
    return EPS * x * math.sqrt(float(k @ k))


# --------------------------------------------------------------------------- statics
def test_converged_means_converged_on_the_stiff_strip():
    """The case where a starting-point tolerance accepted 11 % of the load as residual: a strip
    1.2e7 times stiffer in stretch than in bending, P L^2 / EI = 1 in four increments."""
    model, tip = clamped(STRIP, SOFT, planar=True)
    load = SOFT.youngs_modulus * STRIP.I1  # P L^2 / EI = 1, L = 1 m
    loads = Loads(forces={tip: np.array([0.0, -load])})
    res = solve_static(model, loads=loads, increments=4)
    residual = free_residual(model, res.state, loads)
    assert residual <= max(1e-8 * load, round_off_bound(model, res.state))
    drop = -model.positions(res.state)[tip][2]
    assert drop == pytest.approx(elastica_tip_load(1.0).tip_drop, rel=1e-3)
    assert res.newton_iterations <= 30


@pytest.mark.parametrize("load_factor", [1.0, 2.0, 5.0, 10.0])
@pytest.mark.parametrize("planar", [True, False])
@pytest.mark.parametrize(
    ("section", "material"), [(STRIP, SOFT), (CIRCLE, STEEL)], ids=["strip", "circle"]
)
def test_elastica_in_one_increment(section, material, planar, load_factor):
    """From the straight rod to P L^2 / EI up to 10 in one increment at the default options:
    at most 30 Newton iterations, the residual within 1e-8 P (or the round-off bound where
    that is larger: the thin strip's axial stiffness turns one rounding of a coordinate into
    2e-7 P at P L^2 / EI = 1), and the elastica's tip."""
    model, tip = clamped(section, material, planar)
    load = load_factor * material.youngs_modulus * section.I1
    force = np.zeros(model.dim)
    force[-1] = -load
    loads = Loads(forces={tip: force})
    res = solve_static(model, loads=loads)
    assert res.newton_iterations <= 30
    assert free_residual(model, res.state, loads) <= max(
        1e-8 * load, round_off_bound(model, res.state)
    )
    reference = elastica_tip_load(load_factor)
    assert -model.positions(res.state)[tip][2] == pytest.approx(reference.tip_drop, rel=5e-3)


def test_too_few_iterations_raise_instead_of_returning():
    model, tip = clamped(CIRCLE, STEEL, planar=True)
    load = 5.0 * STEEL.youngs_modulus * CIRCLE.I1
    loads = Loads(forces={tip: np.array([0.0, -load])})
    with pytest.raises(ConvergenceError):
        solve_static(model, loads=loads, options=NewtonOptions(max_iter=2), max_cuts=2)


def test_a_bad_starting_point_does_not_loosen_the_test():
    """Start from a state stretched by 10 %: the first residual is huge, the result is not."""
    model, tip = clamped(CIRCLE, STEEL, planar=True)
    load = STEEL.youngs_modulus * CIRCLE.I1
    loads = Loads(forces={tip: np.array([0.0, -load])})
    start = model.rest_state()
    start.q[model.node_dofs[:, 0]] *= 1.1
    res = solve_static(model, start, loads=loads)
    assert free_residual(model, res.state, loads) <= max(
        1e-8 * load, round_off_bound(model, res.state)
    )


# --------------------------------------------------------------------------- the solver itself
def test_diverging_newton_is_reported():
    """A rod pushed along its axis at 1000 times its Euler load in one increment: the
    corrections grow, and the solve says so instead of wandering to max_iter."""
    model, tip = clamped(CIRCLE, STEEL, planar=True, n=21)
    load = 1000 * math.pi**2 * STEEL.youngs_modulus * CIRCLE.I1 / 4
    loads = Loads(forces={tip: np.array([-load, -1e-3 * load])})
    with pytest.raises(ConvergenceError, match="diverging"):
        solve_static(model, loads=loads, max_cuts=0)


def test_a_small_residual_with_a_large_correction_is_not_converged():
    """The test on the correction: a residual within tolerance does not make an iterate
    converged while the Newton correction at it is larger than xtol; at the residual's
    round-off level a correction that stopped contracting is round-off too."""
    x_tol, r_tol, round_off = 1e-12, 1e-6, 1e-9
    assert not _converged(1e-8, 1e-6, np.inf, x_tol, r_tol, round_off)  # soft-mode error
    assert _converged(1e-8, 1e-13, 1e-6, x_tol, r_tol, round_off)
    assert not _converged(1e-5, 1e-13, 1e-6, x_tol, r_tol, round_off)  # residual too large
    assert _converged(1e-10, 1e-11, 1.5e-11, x_tol, r_tol, round_off)  # stagnated at round-off
    assert not _converged(1e-10, 1e-11, 1e-9, x_tol, r_tol, round_off)  # still contracting


# --------------------------------------------------------------------------- dynamics
@pytest.mark.parametrize("scheme", ["implicit_midpoint", "newmark"])
def test_conservative_schemes_keep_energy_at_default_options(scheme):
    """The first mode of the 101-node seed strip, 1 mm tip amplitude (started from rest shape
    with the mode's velocity, so no axial mode rings), 20 periods at dt = T / 100: the energy
    stays within 1e-6 of its start."""
    model, rod = cantilever(101)
    rest = model.rest_state()
    jac = model.new_jacobian()
    model.assemble(rest.q, rest, jacobian=jac)
    free = ~model.fixed
    values, vectors = scipy.linalg.eigh(
        jac.to_dense()[np.ix_(free, free)], np.diag(model.mass[free]), subset_by_index=[0, 0]
    )
    omega = math.sqrt(values[0])
    mode = np.zeros(model.n_dofs)
    mode[free] = vectors[:, 0]
    mode *= 1e-3 / mode[model.node_dofs[rod.nodes[-1]][-1]]
    start = rest.copy()
    start.v = omega * mode
    period = 2.0 * math.pi / omega
    out = integrate(model, start, 20 * period, period / 100, scheme=scheme)
    e = out.energies
    total = e["stretch"] + e["bend"] + e["kinetic"]
    assert np.max(np.abs(total / total[0] - 1.0)) < 1e-6
