"""The calibrating multi-shot solver (agents.calibration): its estimate of the hidden parameters
against the parameters that made the observed landings, its hits on episodes of
``YCatapultMultiShot-v0`` drawn from the prior, and its count of simulations.

The Y catapult runs the realistic preset on coarse meshes (the model and the episodes' world
are the same simulator; only the hidden parameters differ).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from builders import COARSE

from agents.base import AimProblem
from agents.calibration import PARAMETERS, CalibratingSolver, default_bounds
from agents.classical import NewtonSolver
from agents.multishot import Shot, ShotHistory, run_episode
from catapult_env.multishot import YCatapultMultiShotEnv
from physics.scenes.ycatapult import YCatapult

QUICK = {"overrides": COARSE, "target_range": (2.0, 10.0)}


def make_env(**kwargs) -> YCatapultMultiShotEnv:
    return YCatapultMultiShotEnv(**{**QUICK, **kwargs})


def test_calibration_recovers_the_parameters_behind_diverse_shots():
    """Four shots at different pulls, angles and yaws, landed by a catapult with known
    parameters inside the prior: the estimate is those parameters (the prior's pull on it is
    of the order of the observation scale squared)."""
    env = make_env()
    problem = AimProblem.from_env(env)
    solver = CalibratingSolver()
    solver.begin(problem, np.array([6.0, 0.0]))
    truth = {"string_youngs_modulus": 1.2e6, "bird_mass": 0.024, "wind_x": -2.0, "wind_y": 1.5}
    world = YCatapult(solver.calibrated_params(truth))
    actions = [
        {"pull": 0.12, "angle": math.radians(20.0), "yaw": 0.05},
        {"pull": 0.25, "angle": math.radians(45.0), "yaw": -0.1},
        {"pull": 0.18, "angle": math.radians(55.0), "yaw": 0.0},
        {"pull": 0.28, "angle": math.radians(30.0), "yaw": 0.15},
    ]
    shots = []
    for action in actions:
        r = world.launch(**action)
        shots.append(Shot(action, (r.range, r.lateral)))
    calibration = solver.calibrate(ShotHistory(np.array([6.0, 0.0]), tuple(shots)))
    assert calibration.shots == 4 and calibration.simulations >= 4
    assert calibration.residual < 1e-5
    for name in PARAMETERS:
        scale = 1.0 if name.startswith("wind") else truth[name]
        assert calibration.values[name] == pytest.approx(truth[name], abs=2e-3 * scale)


def test_calibrating_solver_hits_within_a_centimetre_by_the_third_shot(monkeypatch):
    """Episodes drawn from the default prior with a fixed seed: a hit within 1 cm by the third
    shot on at least 4 of 5 (on 40 episodes of the full preset: docs/inverse.md). Every
    simulation of the solver's models is charged: the scene's simulations outside the episode's
    own shots are the solver's count."""
    counted = {"model": 0}
    simulate = YCatapult.simulate

    def counting(self, *args, **kwargs):
        if self is not env.unwrapped._scene:
            counted["model"] += 1
        return simulate(self, *args, **kwargs)

    env = make_env(hit_radius=0.01, max_shots=3)
    problem = AimProblem.from_env(env)
    solver = CalibratingSolver()
    monkeypatch.setattr(YCatapult, "simulate", counting)
    hits, spent = 0, 0
    for seed in range(5):
        record = run_episode(env, solver, problem, seed=seed)
        hits += record.hit
        spent += record.simulations
        assert len(solver.calibrations) == len(record.shots) - 1
    assert hits >= 4
    assert spent == counted["model"] > 0


def test_first_shot_aims_the_nominal_model():
    env = make_env()
    problem = AimProblem.from_env(env)
    solver = CalibratingSolver()
    target = np.array([6.0, 0.3])
    solver.begin(problem, target)
    shot = solver.next_shot(ShotHistory(target))
    nominal = NewtonSolver("exact").solve(problem, target)
    assert shot == pytest.approx(nominal.action, abs=1e-12)
    assert solver.calibrations == [] and solver.simulations == nominal.simulations


def test_priors_from_the_env_are_its_ranges():
    env = make_env(mass_range=(0.8, 1.1), cross_wind_range=(0.0, 0.0))
    solver = CalibratingSolver.from_env(env, prior_weight=0.5)
    box = env.hidden_bounds()
    assert solver.bounds["bird_mass"] == pytest.approx(box["bird_mass"])
    assert solver.bounds["wind_x"] == box["tail_wind"] and solver.bounds["wind_y"] == (0.0, 0.0)
    assert solver.prior_weight == 0.5


def test_default_bounds_and_bad_bounds():
    params = make_env().params
    bounds = default_bounds(params)
    assert bounds["bird_mass"] == pytest.approx((0.7 * params.bird_mass, 1.3 * params.bird_mass))
    assert bounds["wind_y"] == (-3.0, 3.0)
    with pytest.raises(ValueError, match="bounds must name exactly"):
        CalibratingSolver({"bird_mass": (0.01, 0.03)})
    with pytest.raises(ValueError, match=r"bounds\['bird_mass'\] must be positive"):
        CalibratingSolver({**bounds, "bird_mass": (0.0, 0.03)})
    with pytest.raises(ValueError, match=r"bounds\['wind_x'\] must be finite"):
        CalibratingSolver({**bounds, "wind_x": (1.0, -1.0)})
    with pytest.raises(ValueError, match="observation_scale"):
        CalibratingSolver(observation_scale=0.0)
