"""SB3 training and policies (agents/rl.py): the hyperparameter files, short training runs of
PPO, SAC and TD3 saved, loaded and aimed through :class:`PolicySolver`, the learning curve
against an independent evaluation, resuming from a checkpoint, the shipped policy and the CLI.

Training runs on the launch-map fidelity of a coarse Y catapult (an interpolant of 25 full
launches, microseconds a step); every solve is checked on the full simulator.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
import yaml
from stable_baselines3.common.noise import NormalActionNoise

import catapult_env  # noqa: F401  (registers the env ids)
from agents.base import AimProblem, miss_distance
from agents.rl import (
    ALGOS,
    SHIPPED_POLICY,
    PolicySolver,
    TrainConfig,
    eval_targets,
    load_hyperparams,
    parse_env_kwargs,
    read_curve,
    train,
)
from catapult_cli.main import main as cli

ENV_ID = "YCatapult-v0"
COARSE = {"stem_nodes": 5, "arm_nodes": 5, "string_nodes": 11}
FAST = {"overrides": COARSE, "fidelity": "launch_map", "launch_map_points": 5}
SHORT = {  # few steps before learning starts, short PPO rollouts
    "ppo": {"n_steps": 50, "batch_size": 25, "n_epochs": 2},
    "sac": {"learning_starts": 50, "batch_size": 32, "gradient_steps": 1},
    "td3": {"learning_starts": 50, "batch_size": 32, "gradient_steps": 1},
}


def short_hyperparams(algo: str, folder: Path) -> Path:
    """The shipped entry with fewer warm-up steps, in the rl-zoo3 layout."""
    entry = {**load_hyperparams(algo, ENV_ID), **SHORT[algo]}
    path = folder / f"{algo}.yml"
    path.write_text(yaml.safe_dump({ENV_ID: entry}))
    return path


def short_config(
    algo: str, out: Path, timesteps: int, every: int = 100, hyperparams=None, **kwargs
) -> TrainConfig:
    return TrainConfig(
        algo=algo,
        out=out,
        timesteps=timesteps,
        env_kwargs=FAST,
        eval_freq=every,
        n_eval_targets=4,
        checkpoint_freq=every,
        hyperparams=hyperparams or short_hyperparams(algo, out.parent),
        progress_bar=False,
        **kwargs,
    )


# ------------------------------------------------------------------------- hyperparameters
@pytest.mark.parametrize("algo", sorted(ALGOS))
def test_hyperparams_load_and_build_the_algorithm(algo):
    entry = load_hyperparams(algo, ENV_ID)
    assert entry["n_timesteps"] > 0 and entry["policy"] == "MlpPolicy"
    assert isinstance(entry["policy_kwargs"], str)  # rl-zoo3 keeps it a string
    env = gym.make(ENV_ID, **FAST)
    model = ALGOS[algo](entry["policy"], env, **_constructor_kwargs(algo, entry))
    assert model.learning_rate == entry["learning_rate"]
    assert model.policy_kwargs["net_arch"] == [64, 64]


def _constructor_kwargs(algo, entry):
    from agents.rl import _algo_kwargs

    kwargs = _algo_kwargs(entry, 2)
    if algo == "td3":
        assert isinstance(kwargs["action_noise"], NormalActionNoise)
    return kwargs


def test_hyperparams_refuse_unknown_ids_and_unsupported_keys(tmp_path):
    with pytest.raises(ValueError, match="no entry"):
        load_hyperparams("sac", "CartPole-v1")
    path = tmp_path / "sac.yml"
    path.write_text(yaml.safe_dump({ENV_ID: {"n_timesteps": 10, "frame_stack": 4}}))
    with pytest.raises(ValueError, match="frame_stack"):
        load_hyperparams("sac", ENV_ID, path)
    with pytest.raises(ValueError, match="algo must be one of"):
        load_hyperparams("dqn", ENV_ID)


def test_env_kwargs_are_read_as_yaml():
    parsed = parse_env_kwargs(["yaw=true", "pull_range=[0.03, 0.2]", "fidelity=full", "n=3"])
    assert parsed == {"yaw": True, "pull_range": [0.03, 0.2], "fidelity": "full", "n": 3}
    with pytest.raises(ValueError, match="key=value"):
        parse_env_kwargs(["yaw"])


# ------------------------------------------------------------------------- train, load, aim
@pytest.mark.parametrize("algo", sorted(ALGOS))
def test_train_save_load_and_aim_end_to_end(algo, tmp_path):
    out = tmp_path / algo
    result = train(short_config(algo, out, 200))
    assert result.timesteps == 200 and result.model_path.exists()
    assert (out / "best_model.zip").exists() and (out / "evaluations.npz").exists()
    assert any((out / "tb").rglob("events.out.tfevents.*"))
    card = json.loads((out / "card.json").read_text())
    assert card["algo"] == algo and card["timesteps"] == 200 and card["env_kwargs"] == FAST

    rows = read_curve(out / "learning_curve.csv")
    assert [r["timesteps"] for r in rows] == [100, 200]
    # best_model.zip is the model of the first evaluation with the best mean reward: its
    # median miss, recomputed directly on the same targets, is that row's.
    best = int(np.argmax(np.load(out / "evaluations.npz")["results"].mean(axis=1)))
    solver = PolicySolver.load(out / "best_model.zip")
    targets = eval_targets(ENV_ID, FAST, 4, seed=1)
    env = solver.env.unwrapped
    misses = []
    for target in targets:
        env.reset(options={"target": target})
        _, _, _, _, info = env.step(env.normalised_action(**solver.policy_guess(target)))
        misses.append(info["miss_distance"])
    assert rows[best]["median_miss"] == pytest.approx(np.median(misses), rel=1e-6)

    problem = AimProblem.from_env(solver.env)
    # One simulation per target: the check, on the full simulator, lands where it says.
    solution = solver.solve(problem, targets[0][0])
    assert solution.simulations == 1 and solution.converged
    landed = problem.scene.launch(**solution.action)
    assert solution.miss == pytest.approx(
        miss_distance(np.array([landed.range, landed.lateral]), np.array(targets[0][:1])),
        abs=1e-9,
    )


def test_resume_continues_from_the_last_checkpoint_with_its_replay_buffer(tmp_path):
    out = tmp_path / "sac"
    train(short_config("sac", out, 100, every=50))
    first = read_curve(out / "learning_curve.csv")
    result = train(short_config("sac", out, 150, every=50, resume=True))
    assert result.timesteps == 150
    rows = read_curve(out / "learning_curve.csv")
    assert [r["timesteps"] for r in rows] == [50, 100, 150]
    assert rows[:2] == first  # the evaluations before the checkpoint are kept, not redone
    assert rows[2]["wall_s"] >= rows[1]["wall_s"]
    # A checkpoint at step n is taken before transition n is stored, so it holds n - 1; the
    # resumed buffer saved at 150 holds the 99 restored and 49 new ones (49 without restoring).
    from stable_baselines3 import SAC

    model = SAC.load(out / "sac.zip", device="cpu")
    model.load_replay_buffer(out / "checkpoints" / "sac_replay_buffer_150_steps.pkl")
    assert model.replay_buffer.size() == (100 - 1) + (50 - 1)
    assert len(np.load(out / "evaluations.npz")["timesteps"]) == 3


def test_ctrl_c_saves_a_checkpoint_and_its_replay_buffer_that_resume_continues(
    tmp_path, monkeypatch
):
    from agents import rl

    step = rl.MissEvalCallback._on_step

    def interrupted(self):
        if self.num_timesteps >= 70:
            raise KeyboardInterrupt
        return step(self)

    monkeypatch.setattr(rl.MissEvalCallback, "_on_step", interrupted)
    out = tmp_path / "sac"
    config = short_config("sac", out, 500, every=50)
    config.checkpoint_freq = 1000  # no checkpoint of its own before the interruption
    with pytest.raises(rl.TrainingInterrupted) as info:
        train(config)
    assert info.value.timesteps == 70
    assert info.value.checkpoint == out / "checkpoints" / "sac_70_steps.zip"
    assert (out / "checkpoints" / "sac_replay_buffer_70_steps.pkl").exists()
    monkeypatch.undo()
    result = train(short_config("sac", out, 120, every=50, resume=True))
    assert result.timesteps == 120
    from stable_baselines3 import SAC

    model = SAC.load(out / "sac.zip", device="cpu")
    model.load_replay_buffer(out / "checkpoints" / "sac_replay_buffer_120_steps.pkl")
    assert model.replay_buffer.size() >= 69 + 49  # the interrupted run's transitions kept


def test_vecnormalize_statistics_are_saved_resumed_and_loaded(tmp_path):
    entry = {**load_hyperparams("ppo", ENV_ID), **SHORT["ppo"]}
    entry["normalize"] = "dict(norm_obs=False, norm_reward=True)"
    hyper = tmp_path / "ppo.yml"
    hyper.write_text(yaml.safe_dump({ENV_ID: entry}))
    out = tmp_path / "ppo"
    train(short_config("ppo", out, 100, every=50, hyperparams=hyper))
    assert (out / "checkpoints" / "ppo_vecnormalize_100_steps.pkl").exists()
    result = train(short_config("ppo", out, 150, every=50, hyperparams=hyper, resume=True))
    solver = PolicySolver.load(result.model_path)
    # 150 rewards seen in all: 100 before the checkpoint (restored) and 50 after.
    assert solver.vecnormalize is not None
    assert solver.vecnormalize.ret_rms.count == pytest.approx(150, abs=1e-3)


def test_resume_without_a_checkpoint_is_an_error(tmp_path):
    with pytest.raises(ValueError, match="no checkpoint"):
        train(short_config("td3", tmp_path / "td3", 100, resume=True))


# ------------------------------------------------------------------------- the solver
def test_unreachable_target_is_reported_without_simulating():
    solver = PolicySolver.shipped()
    problem = AimProblem.from_env(solver.env)
    far = problem.downrange[1] + 5.0
    solution = solver.solve(problem, far)
    assert not solution.reachable and solution.action is None and solution.simulations == 0


def test_problem_with_other_bounds_is_refused():
    solver = PolicySolver.shipped()
    env = gym.make(ENV_ID, max_angle_deg=45.0, target_range=(1.0, 20.0))
    with pytest.raises(ValueError, match="action bounds"):
        solver.solve(AimProblem.from_env(env), 5.0)


def test_shipped_policy_loads_and_hits_targets_with_one_simulation():
    card = json.loads(SHIPPED_POLICY.with_suffix(".json").read_text())
    assert SHIPPED_POLICY.stat().st_size < 1_000_000
    assert card["env_id"] == ENV_ID and card["command"].startswith("catapult train")
    solver = PolicySolver.shipped()
    problem = AimProblem.from_env(solver.env)
    lo, hi = problem.downrange
    for target in (lo + 0.3 * (hi - lo), lo + 0.7 * (hi - lo)):
        solution = solver.solve(problem, target)
        assert solution.simulations == 1
        assert solution.miss < problem.hit_radius, solution
        guess = solver.policy_guess(target)
        assert guess == solution.action
        assert all(lo_ <= guess[k] <= hi_ for k, (lo_, hi_) in problem.bounds.items())


# ------------------------------------------------------------------------- CLI
def test_cli_trains_and_resumes(tmp_path, capsys):
    out = tmp_path / "run"
    hyper = short_hyperparams("td3", tmp_path)
    args = [
        "train",
        "--algo",
        "td3",
        "--out",
        str(out),
        "--timesteps",
        "100",
        "--hyperparams",
        str(hyper),
        "--eval-freq",
        "100",
        "--eval-targets",
        "3",
        "--checkpoint-freq",
        "100",
        "--no-progress",
        "--env-kwargs",
        "fidelity=launch_map",
        "launch_map_points=5",
        f"overrides={json.dumps(COARSE)}",
    ]
    assert cli(args) == 0
    assert "100 env steps" in capsys.readouterr().out
    args[args.index("--timesteps") + 1] = "200"
    assert cli([*args, "--resume"]) == 0
    assert json.loads((out / "card.json").read_text())["timesteps"] == 200
    assert math.isfinite(read_curve(out / "learning_curve.csv")[-1]["median_miss"])
