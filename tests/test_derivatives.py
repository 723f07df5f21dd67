"""Exact derivatives: every energy's gradient and Hessian against central finite differences.

The frames of a discrete elastic rod are parallel transported from a *source* configuration; the
analytic gradient is exact at the source and the Hessian is the exact Jacobian of that gradient.
So each check is made at a random configuration taken as its own source: the gradient against
central differences of the energy, the Hessian against central differences of the gradient
(both with frames transported from the base point).
"""

import numpy as np
import pytest

from physics import HollowCircle, Loads, Model, Rectangle, RodNetwork, SolidCircle
from physics.materials import STEEL, Material
from physics.state import RodState

SOFT = Material("soft", 3.0e6, 1100.0, 0.45)
H_STEP = 1e-6
TOL = 1e-6


def _y_network(planar: bool) -> RodNetwork:
    """A Y frame with a string between its arm tips: joints where edges meet head to head."""
    net = RodNetwork(planar=planar)
    p = (lambda x, z: [x, z]) if planar else (lambda x, z: [x, 0.1 * x * z, z])
    joint = net.add_joint(p(0.0, 0.5))
    left = net.add_joint(p(-0.3, 0.9))
    right = net.add_joint(p(0.35, 0.85))
    sec = HollowCircle(0.006, 0.004)
    net.add_rod(section=sec, material=SOFT, start=p(0.0, 0.0), end=joint, n_nodes=5)
    net.add_rod(section=sec, material=SOFT, start=joint, end=left, n_nodes=4)
    net.add_rod(section=sec, material=SOFT, start=right, end=joint, n_nodes=4)  # reversed
    net.add_rod(section=SolidCircle(0.003), material=SOFT, start=left, end=right, n_nodes=5)
    return net


def _strip_network(planar: bool) -> RodNetwork:
    """One curved rectangular strip (anisotropic bending), free in space."""
    net = RodNetwork(planar=planar)
    s = np.linspace(0, 1, 7)
    pts = (
        np.column_stack([s, 0.2 * np.sin(3 * s)])
        if planar
        else np.column_stack([s, 0.1 * s**2, 0.2 * np.sin(3 * s)])
    )
    net.add_rod(points=pts, section=Rectangle(0.02, 0.004), material=SOFT, m1_hint=None)
    return net


def _random_source(model: Model, rng: np.random.Generator, scale: float) -> RodState:
    """A random configuration with its own frames (the source of the derivative checks)."""
    rest = model.rest_state()
    q = rest.q + scale * rng.standard_normal(model.n_dofs)
    ev = model.frames_at(q, rest)
    return RodState(
        0.0, q, np.zeros(model.n_dofs), ev.tangents, ev.directors, ev.ref_twist, ev.edge_angles
    )


def _check(model: Model, source: RodState, moments=None):
    dead = np.zeros(model.n_dofs)
    jac = model.new_jacobian()
    base = model.assemble(
        source.q, source, dead_load=dead, end_moments=moments, jacobian=jac, constrain=False
    )
    grad = model.assemble(
        source.q, source, dead_load=dead, end_moments=moments, constrain=False
    ).residual
    hess = jac.to_dense()
    n = model.n_dofs
    g_fd = np.zeros(n)
    h_fd = np.zeros((n, n))
    for k in range(n):
        dq = np.zeros(n)
        dq[k] = H_STEP
        plus = model.assemble(
            source.q + dq, source, dead_load=dead, end_moments=moments, constrain=False
        )
        minus = model.assemble(
            source.q - dq, source, dead_load=dead, end_moments=moments, constrain=False
        )
        g_fd[k] = (plus.potential - minus.potential) / (2 * H_STEP)
        h_fd[:, k] = (plus.residual - minus.residual) / (2 * H_STEP)
    free = ~model.fixed
    assert np.abs(grad - g_fd).max() <= TOL * np.abs(grad).max()
    sub = np.ix_(free, free)
    assert np.abs(hess[sub] - h_fd[sub]).max() <= TOL * np.abs(hess[sub]).max()
    if moments is None:
        energies = model.energies(source)
        elastic = energies["stretch"] + energies["bend"] + energies["twist"]
        assert base.potential == pytest.approx(elastic, rel=1e-12)


@pytest.mark.parametrize("planar", [True, False])
@pytest.mark.parametrize("builder", [_y_network, _strip_network])
def test_gradient_and_hessian_match_finite_differences(planar, builder):
    """Stretch, bend and (3-D) twist, joints with flipped edges, on random configurations."""
    rng = np.random.default_rng(7)
    model = Model(builder(planar), gravity=0.0)
    for _ in range(2):
        _check(model, _random_source(model, rng, 0.03))


@pytest.mark.parametrize("planar", [True, False])
def test_terms_at_some_dofs_give_the_residual_there_to_the_bit(planar):
    """The geometry of the terms that touch some DOFs (``kernel_geometry(at=...)``, what an
    event's ``force_dofs`` asks for) gives the full residual's entries at those DOFs, to the
    bit, with fewer terms: at a joint (its springs), a string node and a free end."""
    from physics.assembly import assembly_kernel

    model = Model(_y_network(planar), gravity=0.0)
    source = _random_source(model, np.random.default_rng(11), 0.03)
    full = model.assemble(source.q, source, dead_load=np.zeros(model.n_dofs), constrain=False)
    joint, string_node = model.network.joints[0], model.network.rods[3].nodes[2]
    for nodes in ([joint], [string_node], [joint, string_node, model.network.rods[1].nodes[1]]):
        dofs = model.node_dofs[nodes].ravel()
        geometry = model.kernel_geometry(at=dofs)
        assert sum(map(len, geometry[-3:])) < sum(map(len, model.kernel_geometry()[-3:]))
        assert len(geometry[-1]) == (1 if joint in nodes else 0)  # the joint's springs
        r = np.empty(model.n_dofs)
        system = (model.mass, 0.0, source.q, np.zeros(model.n_dofs), model._fixed_dofs, False,
                  model._no_moment_edges, model._no_moment_values)  # fmt: skip
        assembly_kernel(geometry)(geometry, model.frames_of(source), system, source.q, False,
                                  model._no_band, 0, model.half_width, r, model.new_frames(),
                                  np.empty(4), np.empty(len(model._fixed_dofs)))  # fmt: skip
        np.testing.assert_array_equal(r[dofs], full.residual[dofs])


@pytest.mark.parametrize("law", ["hookean", "neo_hookean"])
def test_tension_only_edges_and_end_moment_derivatives(law):
    """A slack-or-taut cable (either stretching law) and a dead end moment keep exact
    derivatives."""
    net = RodNetwork(planar=True)
    net.add_rod(
        section=SolidCircle(0.002),
        material=SOFT,
        start=[0, 0],
        end=[1, 0],
        n_nodes=6,
        tension_only=True,
        stretch_law=law,
    )
    model = Model(net, gravity=0.0)
    source = _random_source(model, np.random.default_rng(3), 0.05)
    _check(model, source, moments={model.n_real_edges - 1: 0.7})


def test_slack_tension_only_edge_stores_nothing():
    """A tension-only edge shorter than its rest length has zero energy and force."""
    net = RodNetwork(planar=True)
    net.add_rod(
        section=SolidCircle(0.002),
        material=SOFT,
        start=[0, 0],
        end=[1, 0],
        n_nodes=3,
        tension_only=True,
        bending=False,
    )
    model = Model(net, gravity=0.0)
    state = model.rest_state()
    state.q[model.node_dofs[2, 0]] = 0.8  # compress the second edge
    ev = model.assemble(state.q, state, constrain=False)
    assert model.energies(state)["stretch"] == 0.0
    assert np.abs(ev.residual).max() == 0.0


def test_dead_loads_enter_the_residual_and_potential():
    """f_dead = gravity + forces: residual = grad E - f and potential = E - f.q."""
    net = RodNetwork(planar=True)
    rod = net.add_rod(
        section=Rectangle(0.03, 0.0035), material=STEEL, start=[0, 0], end=[1, 0], n_nodes=4
    )
    model = Model(net)
    state = model.rest_state()
    dead = model.dead_load_vector(Loads(forces={rod.nodes[-1]: np.array([2.0, -3.0])}))
    ev = model.assemble(state.q, state, dead_load=dead, constrain=False)
    np.testing.assert_allclose(ev.residual, -dead, atol=1e-9)
    assert ev.potential == pytest.approx(-dead @ state.q)
    tip = model.node_dofs[rod.nodes[-1]]
    assert dead[tip[1]] == pytest.approx(-3.0 - 9.80665 * model.node_mass[rod.nodes[-1]])


def test_neo_hookean_edge_follows_the_uniaxial_law_and_its_small_strain_limit():
    """One edge stretched to lam: force (E A / 3)(lam - 1/lam^2) and energy
    (E A l0 / 6)(lam^2 + 2/lam - 3); at small strain both reduce to Hooke's law."""
    net = RodNetwork(planar=True)
    net.add_rod(
        section=SolidCircle(0.002),
        material=SOFT,
        start=[0, 0],
        end=[0.5, 0],
        n_nodes=3,
        stretch_law="neo_hookean",
        bending=False,
    )
    model = Model(net, gravity=0.0)
    ea = SOFT.youngs_modulus * SolidCircle(0.002).area
    l0 = model.rest_length[0]
    for lam in (1.0 + 1e-6, 1.5, 3.0):
        state = model.rest_state()
        state.q[model.node_dofs[:, 0]] *= lam
        ev = model.assemble(state.q, state, dead_load=np.zeros(model.n_dofs), constrain=False)
        force = ev.residual[model.node_dofs[2, 0]]
        assert force == pytest.approx(ea / 3 * (lam - 1 / lam**2), rel=1e-9)
        energy = 2 * ea * l0 / 6 * (lam**2 + 2 / lam - 3)
        assert ev.potential == pytest.approx(energy, rel=1e-6)
    assert force != pytest.approx(ea * (lam - 1), rel=0.1)  # far from Hooke at lam = 3
    state = model.rest_state()
    state.q[model.node_dofs[:, 0]] *= 1.0 + 1e-6
    ev = model.assemble(state.q, state, dead_load=np.zeros(model.n_dofs), constrain=False)
    assert ev.residual[model.node_dofs[2, 0]] == pytest.approx(ea * 1e-6, rel=1e-5)
