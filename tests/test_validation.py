"""Bad input fails early with a ValueError that names the field."""

import numpy as np
import pytest

from physics import HollowCircle, Loads, Model, Rectangle, RodNetwork, integrate, solve_static
from physics.materials import STEEL, Material

SEC = Rectangle(0.03, 0.0035)


def _cantilever(planar=True, n=5):
    net = RodNetwork(planar=planar)
    d = 2 if planar else 3
    end = np.zeros(d)
    end[0] = 1.0
    rod = net.add_rod(section=SEC, material=STEEL, start=np.zeros(d), end=end, n_nodes=n)
    net.clamp(rod)
    return net, rod


@pytest.mark.parametrize(
    ("build", "field"),
    [
        (lambda: Material("x", -1.0, 7800.0, 0.3), "youngs_modulus"),
        (lambda: Material("x", 2e11, 0.0, 0.3), "density"),
        (lambda: Material("x", 2e11, 7800.0, 0.7), "poisson_ratio"),
        (lambda: HollowCircle(0.003, 0.004), "r_in"),
        (lambda: Rectangle(0.03, float("nan")), "thickness"),
    ],
)
def test_materials_and_sections_reject_bad_values(build, field):
    with pytest.raises(ValueError, match=field):
        build()


def test_rod_needs_three_nodes_and_finite_distinct_points():
    net = RodNetwork(planar=True)
    with pytest.raises(ValueError, match="n_nodes"):
        net.add_rod(section=SEC, material=STEEL, start=[0, 0], end=[1, 0], n_nodes=2)
    with pytest.raises(ValueError, match="points"):
        net.add_rod(section=SEC, material=STEEL, points=[[0, 0], [np.nan, 0], [1, 0]])
    with pytest.raises(ValueError, match="distinct"):
        net.add_rod(section=SEC, material=STEEL, points=[[0, 0], [0, 0], [1, 0]])
    with pytest.raises(ValueError, match="start"):
        net.add_rod(section=SEC, material=STEEL, start=[0, 0, 0], end=[1, 0], n_nodes=3)
    with pytest.raises(ValueError, match="start"):
        net.add_rod(section=SEC, material=STEEL, start=7, end=[1, 0], n_nodes=3)


def test_a_joint_that_joins_nothing_is_rejected_when_the_model_is_built():
    net, rod = _cantilever()
    net.add_joint([0.0, 2.0])
    with pytest.raises(ValueError, match="joint"):
        Model(net)


def test_masses_supports_and_model_options_are_validated():
    net, rod = _cantilever()
    with pytest.raises(ValueError, match="mass"):
        net.add_mass(rod.nodes[-1], -0.1)
    with pytest.raises(ValueError, match="clamp end"):
        net.clamp(rod, end="middle")
    with pytest.raises(ValueError, match="gravity"):
        Model(net, gravity=float("inf"))
    with pytest.raises(ValueError, match="damping"):
        Model(net, damping=-1.0)


def test_solvers_reject_bad_loads_steps_and_states():
    net, rod = _cantilever()
    model = Model(net)
    with pytest.raises(ValueError, match="force"):
        solve_static(model, loads=Loads(forces={rod.nodes[-1]: [np.nan, 0.0]}))
    with pytest.raises(ValueError, match="torques"):
        solve_static(model, loads=Loads(torques={0: 1.0}))
    with pytest.raises(ValueError, match="increments"):
        solve_static(model, increments=0)
    with pytest.raises(ValueError, match="prescribed position"):
        solve_static(model, prescribed={rod.nodes[-1]: [1.0]})
    state = model.rest_state()
    with pytest.raises(ValueError, match="dt"):
        integrate(model, state, 1.0, 0.0)
    with pytest.raises(ValueError, match="t_end"):
        integrate(model, state, 0.0, 0.01)
    state.q[3] = np.nan
    with pytest.raises(ValueError, match=r"state\.q"):
        integrate(model, state, 1.0, 0.01)
    with pytest.raises(ValueError, match="scheme"):
        integrate(model, model.rest_state(), 1.0, 0.01, scheme="rk4")


def test_a_scalar_nan_is_not_finite():
    from physics.validation import check_finite_array

    with pytest.raises(ValueError, match="target"):
        check_finite_array("target", np.float64("nan"))


def test_check_finite_takes_finite_reals_only():
    from physics.validation import check_finite, check_finite_array

    assert check_finite("ground", np.int64(-2)) == -2.0
    for bad in (np.nan, -np.inf, True, "1.0", 1j):
        with pytest.raises(ValueError, match="ground must be a finite real number"):
            check_finite("ground", bad)
    with pytest.raises(ValueError, match=r"state must be finite .*entry \(1, 0\) is inf"):
        check_finite_array("state", [[0.0, 1.0], [np.inf, 2.0]])
