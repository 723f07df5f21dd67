"""The Scene protocol: the scenes' shared numerics, the registry, the reachable set, and a third
catapult (``third_scene.py``, one file and its registration) that the environment base, the
aiming problem and the sweep accept without a change of theirs."""

from __future__ import annotations

import csv
import math
from dataclasses import fields

import numpy as np
import pytest
from third_scene import Springboard, SpringboardParams

from agents.base import AimProblem
from catapult_env.base import CatapultEnv
from physics.dynamics import STEPPERS
from physics.scenes import SCENES, get_scene, register_scene
from physics.scenes.base import SceneParams
from physics.scenes.beam import BeamCatapult, BeamParams, Hand
from physics.scenes.reach import Reach
from physics.scenes.ycatapult import YCatapult, YParams
from physics.state import Loads
from studies.sweep import SweepSpec, plan_sweep, run_sweep

NUMERICS = [f.name for f in fields(SceneParams)]


class SpringboardEnv(CatapultEnv):
    """A springboard to aim: pull 5 to 15 cm, clamp angle 0 to 60 degrees."""

    scene_class = Springboard
    randomized = ("bird_mass",)

    def __init__(
        self,
        render_mode: str | None = None,
        *,
        fidelity: str = "full",
        domain_randomization: bool = False,
    ) -> None:
        super().__init__(
            params=self.scene_params("default", None, None),
            bounds={"pull": (0.05, 0.15), "angle": (0.0, math.radians(60.0))},
            render_mode=render_mode,
            target_range=None,
            reward_type="distance",
            hit_radius=None,
            domain_randomization=domain_randomization,
            randomization_scale=0.2,
            fidelity=fidelity,
            launch_map_points=12,
            launch_map_file=None,
        )


@pytest.fixture
def springboard():
    """The third scene in the registry for one test (its module registers it on import, for
    sweep workers; the fixture restores the registry of the other tests)."""
    register_scene(Springboard)
    yield Springboard
    SCENES.pop(Springboard.name)


# ---------------------------------------------------------------------------------- numerics base
@pytest.mark.parametrize("params", [BeamParams, YParams, SpringboardParams])
def test_scene_params_share_the_numerics_and_their_checks(params):
    names = [f.name for f in fields(params)]
    assert set(NUMERICS) <= set(names)
    base = params()
    assert base.newton.rtol == base.newton_rtol and base.newton.xtol == base.newton_xtol
    with pytest.raises(ValueError, match=r"scheme must be one of \['implicit_euler'"):
        params(scheme="rk4")
    assert sorted(STEPPERS) == ["implicit_euler", "implicit_midpoint", "newmark"]
    with pytest.raises(ValueError, match="drag must be True or False"):
        params(drag=1)
    with pytest.raises(ValueError, match="dt must be"):
        base.with_values(dt=0.0)
    with pytest.raises(ValueError, match=f"unknown {params.scene_name} parameter"):
        base.with_values(time_step=1e-3)
    with pytest.raises(ValueError, match="adaptive_tolerance needs scheme"):
        params(scheme="implicit_euler", adaptive_tolerance=1e-5)
    coarse = base.with_fidelity("coarse")
    assert coarse.dt == params.coarse_dt_factor * base.dt
    assert coarse.with_values(dt=base.dt) == base  # nothing else changed
    assert base.with_fidelity("adaptive").adaptive_tolerance == params.adaptive_error


def test_numerics_keep_each_scenes_defaults():
    assert (BeamParams().dt, BeamParams().pull_increments) == (2e-4, 10)
    assert (YParams().dt, YParams().pull_increments) == (5e-3, 5)
    assert BeamParams(1.5).length == 1.5  # the scene's own fields stay positional


# ---------------------------------------------------------------------------------- registry
def test_registry_finds_scenes_by_name(springboard):
    assert get_scene("beam") is BeamCatapult and get_scene("y") is YCatapult
    assert get_scene("springboard") is springboard
    with pytest.raises(ValueError, match=r"scene must be one of \['beam', 'springboard', 'y'\]"):
        get_scene("trebuchet")

    class Impostor(Springboard):
        pass

    with pytest.raises(ValueError, match="taken by Springboard"):
        register_scene(Impostor)


@pytest.mark.parametrize("scene", [BeamCatapult, YCatapult, Springboard])
def test_scenes_state_their_actions(scene):
    assert list(scene.action_units)[:2] == ["pull", "angle"]
    assert set(scene.default_action) == set(scene.action_units)
    assert scene.default_preset in scene.presets
    assert scene.fidelities[0] == "full"
    instance = scene(scene.presets[scene.default_preset])
    bounds = instance.action_bounds()
    assert set(bounds) == set(scene.action_units)
    instance.check_action(**scene.default_action)
    too_far = {**scene.default_action, "angle": bounds["angle"][1] + 0.01}
    with pytest.raises(ValueError, match="angle"):
        instance.check_action(**too_far)
    with pytest.raises(ValueError, match="angle"):
        instance.launch(**too_far)


# ---------------------------------------------------------------------------------- reachable set
def test_reach_contains_its_interval_and_fan():
    line = Reach((-0.5, 2.0))
    assert line.contains(np.array([-0.4])) and line.contains(np.array([2.0, 0.0]))
    assert not line.contains(np.array([2.1])) and not line.contains(np.array([1.0, 0.1]))
    fan = Reach((0.5, 2.0), bearing=math.radians(10.0))
    turned = 1.5 * np.array([math.cos(math.radians(9.0)), math.sin(math.radians(9.0))])
    assert fan.contains(turned) and fan.contains(-turned * [-1.0, 1.0])
    assert not fan.contains(1.5 * np.array([math.cos(0.2), math.sin(0.2)]))
    assert not fan.contains(np.array([0.4, 0.0]))
    assert fan.farthest == 2.0 and line.farthest == 2.0


# ---------------------------------------------------------------------------------- a third scene
def test_env_base_wraps_a_third_scene(springboard):
    env = SpringboardEnv(render_mode="rgb_array")
    assert env.fidelities == springboard.fidelities == ("full", "coarse", "adaptive")
    assert env.reachable.launches == 8  # the grid: 2 pulls x 4 angles, estimated once
    lo, hi = env.reachable.downrange
    assert 0.0 < hi - lo
    obs, info = env.reset(seed=3)
    assert env.reachable.contains(info["target"][:1])
    action = np.array([0.5, -0.2], dtype=np.float32)
    obs, reward, terminated, truncated, info = env.step(action)
    direct = springboard(env.params).launch(**env.physical_action(action))
    assert info["status"] == direct.status == "ok", info["message"]
    assert info["landing_point"].tolist() == direct.landing_point
    assert reward == -info["miss_distance"] and terminated and not truncated
    frame = env.render()
    assert frame.shape == (288, 768, 3) and frame.dtype == np.uint8
    assert len(np.unique(frame.reshape(-1, 3), axis=0)) > 10  # something was drawn

    problem = AimProblem.from_env(env)
    assert isinstance(problem.scene, Springboard) and problem.reach is env.reachable
    assert problem.in_reach(np.array([0.5 * (lo + hi)])) and not problem.in_reach(
        np.array([hi + 1.0])
    )
    coarse = SpringboardEnv(fidelity="coarse")
    assert coarse.params.dt == 2.0 * env.params.dt
    with pytest.raises(ValueError, match="fidelity must be one of"):
        SpringboardEnv(fidelity="cable")


def test_sweep_runs_a_third_scene(springboard, tmp_path):
    spec = SweepSpec(scene="springboard", actions={"angle": 20.0}, vary={"bird_mass": [4e-3, 6e-3]})
    plan = plan_sweep(spec)
    assert plan.columns[:3] == ("pull", "angle", "bird_mass") and len(plan.points) == 2
    with pytest.raises(ValueError, match=r"angle \(deg\) must be in \[0, 80\]"):
        plan_sweep(SweepSpec(scene="springboard", actions={"angle": 85.0}))
    out = tmp_path / "springboard.csv"
    summary = run_sweep(spec, out, workers=1, progress=False)
    assert summary.failures == 0 and summary.computed == 2
    with out.open() as f:
        rows = list(csv.DictReader(f))
    assert [float(r["bird_mass"]) for r in rows] == [4e-3, 6e-3]
    for row in rows:
        params = SpringboardParams(bird_mass=float(row["bird_mass"]))
        direct = springboard(params).launch(0.1, math.radians(20.0))
        assert row["scene"] == "springboard" and row["status"] == "ok"
        assert float(row["range"]) == direct.range


def test_beam_observer_and_separation_event():
    """The beam's release calls the observer once with its linearisation at the hold and steps
    its callback with every accepted step; its public separation event, given the launch's
    hand, is the contact force, which pushes at the hold and has fallen to zero at the located
    separation."""
    calls, steps = [], []

    def observer(linearization):
        calls.append(linearization)
        return lambda stepper, old, new, step: steps.append(step)

    scene = BeamCatapult(BeamParams(n_nodes=15, dt=5e-4))
    launch = scene.simulate(0.1, 0.3, observer=observer)
    assert launch.result.status == "ok", launch.result.message
    (linearization,) = calls
    assert linearization.model is launch.model and linearization.held is launch.hold
    assert linearization.actions == ("pull", "angle")
    assert len(steps) == launch.result.solver["steps"]
    model = launch.model
    tip, prev = model.network.rods[0].nodes[-1], model.network.rods[0].nodes[-2]
    forward = np.array([np.cos(0.3), np.sin(0.3)])
    hand = Hand(Loads(forces={tip: -forward * launch.result.pull_force}), launch.hold.time)
    event = scene.separation_event(model, tip, hand)

    def contact(state):  # the event on the state's elastic forces, -grad E
        return event.value(state, -model.frames_at(state.q, state, forces=True).residual)

    at_hold = contact(launch.hold)
    assert at_hold > 0.0
    assert abs(contact(launch.release)) < 1e-6 * at_hold
    with pytest.raises(ValueError, match="not the tip of a rod"):
        scene.separation_event(model, prev)
