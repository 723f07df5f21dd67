"""Fidelity levels against the full model, and the adaptive time steps they use.

* Adaptive steps (``integrate(error_tolerance=...)``): on a linear mode of a cantilever, whose
  exact motion is ``cos(omega t)`` with omega from the model's own stiffness and mass, the global
  error falls as ``tol^(2/3)`` (steps ~ tol^(1/3), a second-order scheme), and it stays within the
  tolerance's local errors summed over the steps.
* Each scene level (``with_fidelity``) lands within its stated error of the full model at the
  worst action and at one more of the grid of 25 actions over the whole of the environment's
  default box on which ``python -m benchmarks.accuracy --fidelity`` measures it
  (``docs/accuracy.md``; the stated errors are the largest found there, rounded up).
* The environments dispatch the levels, and ``"launch_map"`` interpolates full launches: its
  landing point is within the map's error of a full launch, a saved map is loaded instead of
  rebuilt, and an action the map does not trust counts as a failed launch.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.linalg
from builders import cantilever

from catapult_env import cached_launch_map
from catapult_env.beam_env import BeamCatapultEnv
from catapult_env.ycatapult_env import YCatapultEnv
from physics import integrate
from physics.scenes import beam, ycatapult
from physics.scenes.ycatapult import YCatapult

AMPLITUDE = 1e-5  # m, tip amplitude of the linear mode


def first_mode(model):
    """omega (rad/s) and the mode vector of the lowest mode of K at rest against M."""
    rest = model.rest_state()
    jac = model.new_jacobian()
    model.assemble(rest.q, rest, jacobian=jac)
    free = ~model.fixed
    stiffness = jac.to_dense()[np.ix_(free, free)]
    values, vectors = scipy.linalg.eigh(
        stiffness, np.diag(model.mass[free]), subset_by_index=[0, 0]
    )
    mode = np.zeros(model.n_dofs)
    mode[free] = vectors[:, 0]
    return math.sqrt(values[0]), mode


def adaptive_tip_error(tolerance: float, scheme: str) -> tuple[float, int]:
    """Largest tip error (m) over one period of mode 1 with adaptive steps, and the steps.

    The beam starts straight with the mode's velocity: a displaced start would stretch the edges
    (to second order in the amplitude) and ring the stiff axial modes, which the error estimate
    rightly resolves with tiny steps."""
    model, rod = cantilever(15)
    omega, mode = first_mode(model)
    tip = model.node_dofs[rod.nodes[-1]][-1]
    mode *= AMPLITUDE / mode[tip]
    state = model.rest_state()
    state.v = omega * mode
    period = 2.0 * math.pi / omega
    out = integrate(
        model, state, period, period / 50, scheme=scheme, error_tolerance=tolerance, store_every=1
    )
    rest_tip = model.rest_state().q[tip]
    errors = [abs(s.q[tip] - rest_tip - AMPLITUDE * math.sin(omega * s.time)) for s in out.states]
    return max(errors), out.n_steps


@pytest.mark.parametrize("scheme", ["implicit_midpoint", "newmark"])
def test_adaptive_steps_converge_at_second_order(scheme):
    coarse, coarse_steps = adaptive_tip_error(1e-10, scheme)
    fine, fine_steps = adaptive_tip_error(1e-12, scheme)
    # steps ~ tol^(-1/3), error ~ steps^-2: 100 times tighter, 4.6 times as many steps and a
    # 21.5 times smaller error
    assert 3.5 < fine_steps / coarse_steps < 6.0
    assert 12.0 < coarse / fine < 40.0
    # each step keeps its local error near the tolerance: the sum bounds the global error
    assert coarse < 3.0 * coarse_steps * 1e-10


def test_adaptive_steps_respect_max_step():
    model, rod = cantilever(15)
    omega, mode = first_mode(model)
    state = model.rest_state()
    state.v = omega * AMPLITUDE / mode[model.node_dofs[rod.nodes[-1]][-1]] * mode
    period = 2.0 * math.pi / omega
    free = integrate(model, state, period, period / 50, scheme="newmark", error_tolerance=1e-9)
    capped = integrate(
        model,
        state,
        period,
        period / 50,
        scheme="newmark",
        error_tolerance=1e-9,
        max_step=period / 50,
    )
    assert np.diff(free.t).max() > period / 50  # unbounded, the steps grow past dt
    assert np.diff(capped.t).max() <= period / 50 * (1 + 1e-9)


def test_adaptive_options_are_checked():
    model, _ = cantilever(5)
    state = model.rest_state()
    with pytest.raises(ValueError, match="second-order scheme"):
        integrate(model, state, 0.01, 1e-3, scheme="implicit_euler", error_tolerance=1e-6)
    with pytest.raises(ValueError, match="max_step needs error_tolerance"):
        integrate(model, state, 0.01, 1e-3, scheme="newmark", max_step=1e-2)
    with pytest.raises(ValueError, match="error_tolerance"):
        integrate(model, state, 0.01, 1e-3, scheme="newmark", error_tolerance=-1.0)
    with pytest.raises(ValueError, match="max_step must be at least"):
        integrate(model, state, 0.01, 1e-3, scheme="newmark", error_tolerance=1e-6, max_step=1e-4)
    with pytest.raises(ValueError, match="adaptive_tolerance needs scheme"):
        beam.BeamParams(scheme="implicit_euler", adaptive_tolerance=1e-6)
    with pytest.raises(ValueError, match="adaptive_tolerance"):
        ycatapult.YParams(adaptive_tolerance=0.0)


# ---------------------------------------------------------------------------------- scene levels
# (scene module, preset, level, stated landing error (m), the grid's worst action (m, deg)); each
# level is also checked at one more action of the grid.
LEVELS = [
    (beam, "default", "coarse", 0.035, (0.3, 80.0)),
    (beam, "default", "adaptive", 0.015, (0.3, 80.0)),
    (ycatapult, "realistic", "coarse", 0.002, (0.3, 60.0)),
    (ycatapult, "realistic", "adaptive", 0.004, (0.0975, 45.0)),
    (ycatapult, "paper", "coarse", 0.01, (0.3, 45.0)),
    (ycatapult, "paper", "adaptive", 0.004, (0.3, 60.0)),
    (ycatapult, "paper", "cable", 0.3, (0.3, 60.0)),
]
# The shortest pull at the lowest angle: a corner of the box, where the adaptive level's loose
# tolerance shows first (see test_adaptive_steps_complete_where_fixed_steps_do...).
OTHER_ACTION = {beam: (0.2, 40.0), ycatapult: (0.03, 0.0)}


def scene_of(module, params):
    return (beam.BeamCatapult if module is beam else ycatapult.YCatapult)(params)


@pytest.mark.regression
@pytest.mark.parametrize(("module", "preset", "level", "bound", "worst"), LEVELS)
def test_level_lands_within_its_stated_error(module, preset, level, bound, worst):
    params = module.PRESETS[preset]
    full, reduced = scene_of(module, params), scene_of(module, params.with_fidelity(level))
    for pull, angle in (worst, OTHER_ACTION[module]):
        a = full.launch(pull, math.radians(angle))
        b = reduced.launch(pull, math.radians(angle))
        assert a.status == b.status == "ok", (a.message, b.message)
        assert math.dist(a.landing_point, b.landing_point) < bound


@pytest.mark.parametrize(("pull", "angle_deg"), [(0.03, 0.0), (0.031, 10.0), (0.035, 3.0)])
def test_adaptive_steps_complete_where_fixed_steps_do_at_the_shortest_pulls(pull, angle_deg):
    # A 3 cm pull moves the pouch so little that 0.1 mm of local error per step is too loose a
    # tolerance for the energy balance: the refined reruns must tighten the tolerance, not
    # only the first step.
    params = ycatapult.PRESETS["realistic"]
    full = YCatapult(params).launch(pull, math.radians(angle_deg))
    adaptive = YCatapult(params.with_fidelity("adaptive"))
    result = adaptive.launch(pull, math.radians(angle_deg))
    assert full.status == result.status == "ok", result.message
    assert abs(result.energy["balance_error"]) < 0.01 * result.stored_energy
    assert math.dist(full.landing_point, result.landing_point) < 0.006


def test_levels_change_only_what_they_name():
    p = ycatapult.PRESETS["paper"]
    assert p.with_fidelity("full") == p
    assert p.with_fidelity("coarse") == p.with_values(dt=2.0 * p.dt)
    assert p.with_fidelity("cable") == p.with_values(string_model="cable")
    realistic = ycatapult.PRESETS["realistic"]
    assert realistic.with_fidelity("cable") == realistic  # already a cable
    b = beam.PRESETS["default"]
    assert b.with_fidelity("adaptive").adaptive_tolerance == beam.ADAPTIVE_TOLERANCE
    with pytest.raises(ValueError, match=r"fidelity must be one of \['full', 'coarse'"):
        b.with_fidelity("cable")


# ---------------------------------------------------------------------------------- environments
def test_envs_dispatch_the_levels():
    env = YCatapultEnv(preset="paper", fidelity="cable", target_range=(-1.0, 0.0))
    assert env.params.string_model == "cable"
    _, info = env.reset(seed=0)
    _, _, _, _, info = env.step(np.zeros(2, dtype=np.float32))
    assert info["fidelity"] == "cable" and info["status"] == "ok"
    coarse = BeamCatapultEnv(fidelity="coarse", target_range=(0.0, 2.0))
    assert coarse.params.dt == beam.COARSE_DT_FACTOR * beam.PRESETS["default"].dt
    with pytest.raises(ValueError, match=r"\['full', 'coarse', 'adaptive', 'launch_map'\]"):
        BeamCatapultEnv(fidelity="cable", target_range=(0.0, 2.0))
    with pytest.raises(ValueError, match="domain_randomization"):
        YCatapultEnv(fidelity="launch_map", domain_randomization=True, target_range=(1.0, 9.0))


MAP_BOX = {"pull_range": (0.1, 0.2), "max_angle_deg": 40.0, "target_range": (1.0, 15.0)}
MAP_POINTS = 5


@pytest.fixture(scope="module")
def map_file(tmp_path_factory) -> str:
    return str(tmp_path_factory.mktemp("maps") / "y.npz")


def test_launch_map_env_matches_full_launches(map_file, monkeypatch):
    env = YCatapultEnv(
        fidelity="launch_map", launch_map_points=MAP_POINTS, launch_map_file=map_file, **MAP_BOX
    )
    launch_map = env.launch_map
    assert launch_map.build_simulations == MAP_POINTS**2 and launch_map.build_wall_time > 0.0
    full = YCatapultEnv(**MAP_BOX)
    for action in ([-0.3, 0.2], [0.5, -0.6]):
        a = np.array(action, dtype=np.float32)
        env.reset(seed=0)
        full.reset(seed=0)
        _, reward, _, _, info = env.step(a)
        _, full_reward, _, _, full_info = full.step(a)
        assert "release" not in info and info["solver"] == {}
        # 5 nodes per axis over this box: the spline is within 5 cm of the full launch
        assert math.dist(info["landing_point"], full_info["landing_point"]) < 0.05
        assert abs(reward - full_reward) < 0.05
    # a second environment reads the saved map instead of launching again
    cached_launch_map.cache_clear()
    monkeypatch.setattr(YCatapult, "launch", lambda *a, **k: pytest.fail("launched again"))
    again = YCatapultEnv(
        fidelity="launch_map", launch_map_points=MAP_POINTS, launch_map_file=map_file, **MAP_BOX
    )
    assert np.array_equal(again.launch_map.landings, launch_map.landings)
    assert again.launch_map.build_simulations == MAP_POINTS**2
    with pytest.raises(ValueError, match="another scene, box or grid"):
        YCatapultEnv(
            fidelity="launch_map", launch_map_points=6, launch_map_file=map_file, **MAP_BOX
        )


def test_untrusted_map_action_is_a_failed_launch(map_file, monkeypatch):
    env = YCatapultEnv(
        render_mode="rgb_array",
        fidelity="launch_map",
        launch_map_points=MAP_POINTS,
        launch_map_file=map_file,
        **MAP_BOX,
    )
    env.reset(seed=0)
    env.step(np.zeros(2, dtype=np.float32))
    assert env.render().shape == (288, 768, 3)  # no structure to draw: the flight and target
    monkeypatch.setattr(env.launch_map, "trusted", lambda action: np.array(False))
    env.reset(seed=0)
    _, reward, terminated, _, info = env.step(np.zeros(2, dtype=np.float32))
    assert info["failed"] and "launch map" in info["message"] and terminated
    assert reward == env.reward(None) < env.reward(1e9)
