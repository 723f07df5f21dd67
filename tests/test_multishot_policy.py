"""Policies on the multi-shot env: :class:`agents.policy_solver.MultiShotPolicySolver` shows the
policy exactly the observations the env would (rebuilt from the shots it saw) and carries a
recurrent policy's state, :class:`agents.multishot.HandoverSolver` chains two solvers, and a
short rl-zoo3 training of SAC and RecurrentPPO whose models load as both policy solvers, and
the shipped multi-shot policies play as their models do on their own envs.

The Y catapult runs the realistic preset on coarse meshes with the reach given
(tests/test_multishot_env.py).
"""

from __future__ import annotations

import json
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
from builders import COARSE, Recorder, ScriptedModel, short_training

import catapult_env  # noqa: F401  (registers the ids)
from agents.base import AimProblem
from agents.multishot import HandoverSolver, MultiShotSolver, ShotHistory, run_episode
from agents.policy_solver import (
    SHIPPED_MULTISHOT_POLICY,
    SHIPPED_RESIDUAL_POLICY,
    MultiShotPolicySolver,
    PolicySolver,
    ResidualPolicySolver,
)
from agents.training import train
from studies.multishot import make_method

ENV_ID = "YCatapultMultiShot-v0"
QUICK = {"overrides": COARSE, "target_range": (2.0, 8.0)}


def test_the_policy_sees_what_the_env_shows_and_keeps_its_state():
    kwargs = {"max_shots": 3, "hit_radius": 1e-6, **QUICK}
    env = Recorder(gym.make(ENV_ID, **kwargs))
    actions = [np.array(a, np.float32) for a in ([0.2, 0.0, 0.1], [-0.3, 0.4, -0.2], [0.5, 0.1, 0])]
    model = ScriptedModel(actions)
    solver = MultiShotPolicySolver(model, gym.make(ENV_ID, **kwargs))
    for seed in (4, 5):
        env.seen.clear()
        start = len(model.calls)
        record = run_episode(env, solver, seed=seed)
        calls = model.calls[start:]
        assert len(record.shots) == len(calls) == 3  # a 1 um radius is never hit
        for call, shown in zip(calls, env.seen, strict=False):
            assert np.array_equal(call[0], shown)
        assert [c[1] for c in calls] == [None, 1, 2] and [c[2] for c in calls] == [1, 0, 0]
        for shot, action in zip(record.shots, actions, strict=True):
            expected = env.unwrapped.physical_action(action)
            assert shot.action == pytest.approx(expected, abs=1e-6)
        assert record.simulations == 0  # a policy simulates nothing


def test_a_policy_needs_the_multishot_env():
    with pytest.raises(ValueError, match="multi-shot env"):
        MultiShotPolicySolver(ScriptedModel([np.zeros(2)]), gym.make("YCatapult-v0"))


class Fixed(MultiShotSolver):
    """Always the same action; records the histories it was shown and charges a simulation."""

    def __init__(self, action: dict[str, float], name: str) -> None:
        super().__init__()
        self.action, self.name, self.histories = action, name, []

    def _begin(self, target: np.ndarray) -> None:
        self.histories = []

    def _next_shot(self, history: ShotHistory) -> dict[str, float]:
        self.histories.append(history)
        self.charge(1)
        return self.action


def test_the_handover_plays_the_first_shots_by_one_and_the_rest_by_the_other():
    env = gym.make(ENV_ID, max_shots=4, hit_radius=1e-6, **QUICK)
    problem = AimProblem.from_env(env)
    first = Fixed({"pull": 0.1, "angle": 0.5, "yaw": 0.0}, "a")
    then = Fixed({"pull": 0.2, "angle": 0.6, "yaw": 0.05}, "b")
    solver = HandoverSolver(first, then, handover=2)
    assert solver.name == "a+b"
    record = run_episode(env, solver, problem, seed=1)
    assert [s.action["pull"] for s in record.shots] == pytest.approx([0.1, 0.1, 0.2, 0.2])
    assert [len(h.shots) for h in then.histories] == [2, 3]  # the later solver sees them all
    assert record.simulations == 4 and solver.simulations == 4
    with pytest.raises(ValueError, match="handover"):
        HandoverSolver(first, then, handover=0)


@pytest.mark.parametrize("algo", ["sac", "ppo_lstm"])
def test_a_short_training_loads_as_both_policy_solvers(algo, tmp_path):
    kwargs = {**QUICK, "fidelity": "coarse"}
    hyper = {"sac": {"learning_starts": 40, "batch_size": 32}, "ppo_lstm": {"n_steps": 64}}
    config = short_training(algo, tmp_path, ENV_ID, kwargs, hyper[algo])
    result = train(config)
    assert result.timesteps == 64 and result.last_eval is not None
    solver = MultiShotPolicySolver.load(Path(result.model_path))
    env = gym.make(ENV_ID, **{**kwargs, "fidelity": "full"})
    record = run_episode(env, solver, seed=7)
    assert 1 <= len(record.shots) <= 5 and all(s.simulations == 0 for s in record.shots)
    hybrid = make_method(f"hybrid:{result.model_path}", env)
    assert hybrid.name == f"policy_{algo}+calibrate"
    assert make_method(f"policy:{result.model_path}", env).name == f"policy_{algo}"
    with pytest.raises(ValueError, match="unknown multi-shot method"):
        make_method(f"scripted:{result.model_path}", env)
    one_shot = PolicySolver.load(Path(result.model_path))  # its first shot, as a one-shot solver
    solution = one_shot.solve(AimProblem.from_env(env), record.target)
    assert solution.action == pytest.approx(record.shots[0].action, abs=1e-6)


@pytest.mark.parametrize(
    ("load", "path"),
    [
        (MultiShotPolicySolver.shipped, SHIPPED_MULTISHOT_POLICY),
        (ResidualPolicySolver.shipped, SHIPPED_RESIDUAL_POLICY),
    ],
)
def test_a_shipped_multishot_policy_plays_as_its_model_does_on_its_own_env(load, path):
    """The file, under 1 MB, and its card are enough: the solver's shots on a held-out episode
    of the multi-shot env are those of the model stepped on the env of its card (for the
    residual policy, the residual env with its own base)."""
    card = json.loads(path.with_suffix(".json").read_text())
    assert path.stat().st_size < 1_000_000 and card["held_out"]["episodes"] == 200
    solver = load()
    kwargs = card["env_kwargs"]  # its fidelity too: the observation's scales are its reach's
    seed = card["held_out"]["seed"]
    env = gym.make(card["env_id"], **kwargs)
    obs, _ = env.reset(seed=seed)
    rollout, done = [], False
    while not done:
        action, _ = solver.model.predict(obs, deterministic=True)
        obs, _, terminated, truncated, info = env.step(action)
        rollout.append(info["physical_action"])
        done = terminated or truncated
    episodes = gym.make(ENV_ID, **{k: v for k, v in kwargs.items() if k != "residual_scale"})
    record = run_episode(episodes, solver, seed=seed)
    assert [s.action for s in record.shots] == [pytest.approx(a, abs=1e-6) for a in rollout]
