"""``YCatapultMultiShotResidual-v0`` (agents.residual): the shot fired is the base solver's
proposal plus the scaled residual; a zero residual shoots as the base; the observation is the
multi-shot env's plus the proposal, never the hidden parameters; the base's simulations are
counted; a base that finds nothing is flagged; bad arguments; the checkers; and a residual
policy played as a multi-shot solver sees what the env shows, from a short training to its
held-out scoring.

The Y catapult runs the realistic preset on coarse meshes with the reach given
(tests/test_multishot_env.py).
"""

from __future__ import annotations

import json
import subprocess
import sys
import warnings
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
from builders import COARSE, Recorder, ScriptedModel, short_training
from gymnasium.utils.env_checker import check_env
from stable_baselines3.common.env_checker import check_env as sb3_check_env

import catapult_env  # noqa: F401  (registers the ids)
from agents.multishot import (
    AdjustFireSolver,
    MultiShotSolver,
    ShotHistory,
    run_episode,
    shot_of,
)
from agents.policy_solver import MultiShotPolicySolver, PolicySolver, ResidualPolicySolver
from agents.residual import RESIDUAL_ENV_ID, ResidualAimEnv, find_residual
from agents.training import train
from studies.multishot_seeds import score_run
from studies.seeds import MULTISHOT_ENV_IDS

MULTISHOT_ID = "YCatapultMultiShot-v0"
QUICK = {"overrides": COARSE, "target_range": (2.0, 8.0)}
NEVER_HIT = {"max_shots": 3, "hit_radius": 1e-6, **QUICK}


def make(**kwargs) -> ResidualAimEnv:
    return ResidualAimEnv(**{**NEVER_HIT, **kwargs})


def play(env: gym.Env, residuals: list[np.ndarray], seed: int) -> list[dict]:
    """The infos of one episode stepped with ``residuals`` (cycled)."""
    env.reset(seed=seed)
    infos, done = [], False
    while not done:
        _, _, terminated, truncated, info = env.step(residuals[len(infos) % len(residuals)])
        infos.append(info)
        done = terminated or truncated
    return infos


def test_registered_and_made_by_the_prefixed_id():
    assert RESIDUAL_ENV_ID in MULTISHOT_ENV_IDS  # trained and scored as the multi-shot runs
    code = (
        "import sys, gymnasium as gym\n"
        "assert 'agents.residual' not in sys.modules\n"
        f"env = gym.make('agents.residual:{RESIDUAL_ENV_ID}', target_range=(2.0, 8.0))\n"
        "print(type(env.unwrapped).__name__, env.observation_space.shape)\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    # 38 of the multi-shot env, 2 misses for each of its 5 shots, the 3 of the proposal
    assert out.stdout.strip() == "YCatapultMultiShotEnv (51,)"


def test_gymnasium_and_sb3_checkers_pass():
    env = gym.make(RESIDUAL_ENV_ID, **QUICK)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        warnings.filterwarnings("ignore", message=".*different from the unwrapped version")
        check_env(find_residual(env), skip_render_check=True)
        sb3_check_env(env)


def test_a_zero_residual_shoots_as_the_base_and_its_simulations_are_counted():
    env = make()
    infos = play(env, [np.zeros(3)], seed=3)
    record = run_episode(gym.make(MULTISHOT_ID, **NEVER_HIT), AdjustFireSolver("broyden"), seed=3)
    assert len(infos) == len(record.shots) == 3
    for info, shot in zip(infos, record.shots, strict=True):
        assert info["physical_action"] == pytest.approx(shot.action, abs=1e-6)
        assert info["base_action"] == pytest.approx(shot.action, abs=1e-6)
        assert info["landing_point"][:2] == pytest.approx(shot.landing, abs=1e-6)
    assert [i["solver_simulations"] for i in infos] == [s.simulations for s in record.shots]
    assert infos[0]["solver_simulations"] >= 2  # the nominal aim and its Jacobian


def test_the_shot_is_the_proposal_plus_the_scaled_residual_clipped_to_the_box():
    env = make(residual_scale=0.5)
    obs, _ = env.reset(seed=5)
    proposal = obs[-3:]
    residual = np.array([0.4, -3.0, 1.0], np.float32)  # -3 is clipped to -1
    _, _, _, _, info = env.step(residual)
    expected = np.clip(proposal + 0.5 * np.array([0.4, -1.0, 1.0]), -1.0, 1.0)
    assert info["residual"] == pytest.approx([0.4, -1.0, 1.0])
    assert info["physical_action"] == pytest.approx(env.unwrapped.physical_action(expected))
    assert info["base_action"] == pytest.approx(env.unwrapped.physical_action(proposal))


def test_the_observation_is_the_multishot_one_the_misses_and_the_proposal_never_the_hidden():
    env = make(hit_radius=0.3)  # misses seen on a 3 m scale, not clipped
    first, _ = env.reset(seed=2, options={"hidden": {"bird_mass": 0.015}})
    other, _ = env.reset(seed=2, options={"hidden": {"bird_mass": 0.025}})
    assert np.array_equal(first, other)  # the base aims the nominal model: the same proposal
    obs, _, _, _, info = env.step(np.array([0.3, 0.0, -0.2], np.float32))
    inner = env.unwrapped
    landing = np.asarray(info["landing_point"][:2])
    fired = [(inner.normalised_action(**info["physical_action"]), landing)]
    size = inner.observation_space.shape[0]
    assert np.allclose(obs[:size], inner.observation_of(inner._target, fired), atol=1e-6)
    miss = (landing - inner._target) / (10 * inner.hit_radius)
    assert np.abs(miss).max() < 10 and obs[size : size + 2] == pytest.approx(miss, rel=1e-6)
    assert not obs[size + 2 : size + 2 * inner.max_shots].any()  # shots not fired yet
    history = ShotHistory(inner._target, (shot_of(info),))
    assert np.array_equal(obs, env.observation_of(history, obs[-3:]))
    assert env.observation_space.contains(obs)


class Failing(MultiShotSolver):
    """A base that never finds an action."""

    name = "failing"

    def _begin(self, target: np.ndarray) -> None:
        pass

    def _next_shot(self, history: ShotHistory) -> dict[str, float]:
        raise RuntimeError("no action for this target")


def test_a_base_that_finds_nothing_proposes_the_last_shot_and_says_why():
    env = make(residual_scale=0.1)
    env.base = Failing()
    obs, _ = env.reset(seed=1)
    assert np.array_equal(obs[-3:], np.zeros(3))  # the box's centre before any shot
    _, _, _, _, info = env.step(np.array([1.0, 0.0, 0.0], np.float32))
    assert info["base_message"] == "no action for this target"
    obs, _, _, _, info = env.step(np.zeros(3, np.float32))
    assert info["physical_action"] == pytest.approx(env.unwrapped.physical_action([0.1, 0, 0]))


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"residual_scale": 0.0}, "residual_scale"),
        ({"residual_scale": 2.5}, "residual_scale"),
        ({"residual_scale": float("nan")}, "residual_scale"),
        ({"base": "oracle"}, "base must be one of"),
    ],
)
def test_bad_arguments_are_refused_by_name(kwargs, match):
    with pytest.raises(ValueError, match=match):
        make(**kwargs)
    with pytest.raises(ValueError, match="action"):
        make().step(np.array([np.nan, 0.0, 0.0]))


def test_the_residual_solver_shows_the_policy_what_the_env_shows():
    actions = [np.array(a, np.float32) for a in ([0.5, 0.0, 0.1], [-0.3, 0.4, -0.2], [0.2, 0, 0])]
    model = ScriptedModel(actions)
    residual_env = Recorder(gym.make(RESIDUAL_ENV_ID, **NEVER_HIT))
    infos = play(residual_env, actions, seed=4)
    solver = ResidualPolicySolver(model, gym.make(RESIDUAL_ENV_ID, **NEVER_HIT))
    record = run_episode(gym.make(MULTISHOT_ID, **NEVER_HIT), solver, seed=4)
    assert len(record.shots) == len(model.calls) == 3
    for call, shown in zip(model.calls, residual_env.seen, strict=False):
        assert np.allclose(call[0], shown, atol=1e-6)
    for shot, info in zip(record.shots, infos, strict=True):
        assert shot.action == pytest.approx(info["physical_action"], abs=1e-6)
        assert shot.simulations == info["solver_simulations"]
    with pytest.raises(ValueError, match="residual env"):
        ResidualPolicySolver(model, gym.make(MULTISHOT_ID, **NEVER_HIT))


def test_a_short_training_plays_and_scores_as_a_residual_solver(tmp_path):
    kwargs = {**QUICK, "fidelity": "coarse", "residual_scale": 0.2}
    hyper = {"learning_starts": 40, "batch_size": 32}
    config = short_training("td3", tmp_path, RESIDUAL_ENV_ID, kwargs, hyper)
    result = train(config)
    assert result.timesteps == 64 and result.last_eval is not None
    solver = MultiShotPolicySolver.load(Path(result.model_path))
    assert isinstance(solver, ResidualPolicySolver) and solver.residual.residual_scale == 0.2
    assert solver.name == "residual_td3"
    with pytest.raises(ValueError, match="MultiShotPolicySolver.load"):
        PolicySolver.load(Path(result.model_path))
    # Scoring plays the multi-shot env's episodes on the full simulator, the base in the solver.
    rows = score_run(tmp_path, "td3", 0, n_episodes=2)
    assert len(rows) == 4 and {r["model"] for r in rows} == {"best", "final"}
    spec = json.loads((tmp_path / "held_out" / "episodes.jsonl.spec.json").read_text())
    assert spec["env_id"] == MULTISHOT_ID and "residual_scale" not in spec["env_kwargs"]
    assert all(r["shots"][0]["simulations"] >= 2 for r in rows)  # the base's aim, charged
