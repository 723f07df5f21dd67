"""Training through rl-zoo3 and policies as solvers (agents/training.py, agents/policy_solver.py,
agents/learning_curves.py): the repository's hyperparameter files read by rl-zoo3, short
training runs of PPO, SAC and TD3 saved, loaded and aimed through :class:`PolicySolver`, the
learning curve against an independent evaluation, resuming a killed or interrupted run from its
last checkpoint, the shipped policy and the CLI.

Training runs on the launch-map fidelity of a coarse Y catapult (an interpolant of 25 full
launches, microseconds a step); every solve is checked on the full simulator.
"""

from __future__ import annotations

import json
import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
import yaml
from builders import COARSE
from stable_baselines3 import SAC
from stable_baselines3.common.noise import NormalActionNoise

import catapult_env  # noqa: F401  (registers the env ids)
from agents.base import AimProblem, miss_distance
from agents.learning_curves import append_row, curve_row, read_curve, truncate_curve
from agents.policy_solver import ALGOS, SHIPPED_POLICY, PolicySolver, eval_targets
from agents.training import (
    HYPERPARAMS_DIR,
    CatapultExperiment,
    MissEvalCallback,
    TrainConfig,
    TrainingInterrupted,
    last_checkpoint,
    train,
)
from catapult_cli.main import main as cli
from studies.settings import parse_yaml_pairs

ROOT = Path(__file__).resolve().parents[1]
ENV_ID = "YCatapult-v0"
FAST = {"overrides": COARSE, "fidelity": "launch_map", "launch_map_points": 5}
SHORT = {  # few steps before learning starts, short PPO rollouts
    "ppo": {"n_steps": 50, "batch_size": 25, "n_epochs": 2},
    "sac": {"learning_starts": 50, "batch_size": 32, "gradient_steps": 1},
    "td3": {"learning_starts": 50, "batch_size": 32, "gradient_steps": 1},
    "tqc": {"learning_starts": 50, "batch_size": 32, "gradient_steps": 1},
}


def short_config(algo: str, out: Path, timesteps: int, every: int = 100, **kwargs) -> TrainConfig:
    """The repository's YAML for ``algo`` with fewer warm-up steps, on the fast env."""
    kwargs.setdefault("hyperparams", SHORT[algo])
    return TrainConfig(
        algo=algo,
        out=out,
        timesteps=timesteps,
        env_kwargs=FAST,
        eval_freq=every,
        n_eval_targets=4,
        save_freq=every,
        progress_bar=False,
        **kwargs,
    )


# ------------------------------------------------------------------------- hyperparameters
MULTISHOT_ID = "YCatapultMultiShot-v0"
RESIDUAL_ID = "YCatapultMultiShotResidual-v0"
YAML_ENTRIES = [
    (path.stem, env_id)
    for path in sorted(HYPERPARAMS_DIR.glob("*.yml"))
    for env_id in yaml.safe_load(path.read_text())
]


def test_every_algorithm_has_its_hyperparameters():
    assert {algo for algo, _ in YAML_ENTRIES} == set(ALGOS)
    assert {env_id for _, env_id in YAML_ENTRIES} == {ENV_ID, MULTISHOT_ID, RESIDUAL_ID}


@pytest.mark.parametrize(("algo", "env_id"), YAML_ENTRIES)
def test_rl_zoo3_builds_the_algorithm_from_the_repository_yaml(algo, env_id, tmp_path):
    entry = yaml.safe_load((HYPERPARAMS_DIR / f"{algo}.yml").read_text())[env_id]
    # Every value is plain YAML: nothing for rl-zoo3 to evaluate as Python.
    assert isinstance(entry["policy_kwargs"], dict) and entry.get("normalize") is False
    kwargs = FAST if env_id == ENV_ID else {"overrides": COARSE, "fidelity": "coarse"}
    config = TrainConfig(
        algo=algo, out=tmp_path, env_id=env_id, env_kwargs=kwargs, n_eval_targets=2
    )
    experiment = CatapultExperiment(config, None)
    model, saved = experiment.setup_experiment()
    assert experiment.n_timesteps == entry["n_timesteps"] and saved["policy"] == entry["policy"]
    assert model.lr_schedule(1.0) == entry["learning_rate"]
    assert model.gamma == entry["gamma"]
    assert model.policy_kwargs["net_arch"] == entry["policy_kwargs"]["net_arch"]
    n_actions = model.action_space.shape[0]
    if algo == "td3":
        assert isinstance(model.action_noise, NormalActionNoise)
        assert model.action_noise._sigma == pytest.approx([entry["noise_std"]] * n_actions)
    if algo in ("sac", "tqc"):
        assert model.target_entropy == entry["target_entropy"]
    if algo == "tqc":
        assert model.top_quantiles_to_drop_per_net == entry["top_quantiles_to_drop_per_net"]
        assert model.policy_kwargs["n_quantiles"] == 25
    if algo == "ppo_lstm":
        assert model.policy_kwargs["lstm_hidden_size"] == entry["policy_kwargs"]["lstm_hidden_size"]
    assert (tmp_path / env_id / "config.yml").exists()  # rl-zoo3's record of the run


def test_settings_are_read_as_yaml():
    pairs = ["yaw=true", "pull_range=[0.03, 0.2]", "fidelity=full", "n=3"]
    parsed = parse_yaml_pairs(pairs, "--env-kwargs")
    assert parsed == {"yaw": True, "pull_range": [0.03, 0.2], "fidelity": "full", "n": 3}
    with pytest.raises(ValueError, match="--hyperparams expects KEY=VALUE"):
        parse_yaml_pairs(["learning_rate"], "--hyperparams")


def test_bad_configurations_are_refused(tmp_path):
    with pytest.raises(ValueError, match="algo must be one of"):
        TrainConfig(algo="dqn", out=tmp_path)
    with pytest.raises(ValueError, match="conf_file"):
        TrainConfig(algo="sac", out=tmp_path, conf_file=tmp_path / "none.yml")
    with pytest.raises(ValueError, match="trained_agent"):
        TrainConfig(algo="sac", out=tmp_path, trained_agent=tmp_path / "none.zip")
    with pytest.raises(ValueError, match="no checkpoint"):
        train(short_config("td3", tmp_path / "td3", 100, resume=True))


# ------------------------------------------------------------------------- train, load, aim
@pytest.mark.parametrize("algo", sorted(a for a, env_id in YAML_ENTRIES if env_id == ENV_ID))
def test_train_save_load_and_aim_end_to_end(algo, tmp_path):
    out = tmp_path / algo
    result = train(short_config(algo, out, 200))
    assert result.timesteps == 200 and result.model_path == out / f"{ENV_ID}.zip"
    assert result.model_path.exists() and (out / "best_model.zip").exists()
    assert (out / "evaluations.npz").exists() and (out / "rl_model_200_steps.zip").exists()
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
    with pytest.raises(ValueError, match="checkpoints of another run"):
        train(short_config(algo, out, 100))  # a fresh run would mix with this one's


def test_the_documented_rl_zoo3_command_trains_from_the_repository_yaml(tmp_path, monkeypatch):
    from rl_zoo3.train import train as zoo_train

    argv = ["rl_zoo3.train", "--algo", "sac", "--env", ENV_ID, "--gym-packages", "catapult_env"]
    argv += ["--conf-file", str(HYPERPARAMS_DIR / "sac.yml"), "-n", "100", "-f", str(tmp_path)]
    argv += ["--seed", "0", "--eval-freq", "-1", "--device", "cpu", "--verbose", "0"]
    argv += ["-params", "learning_starts:50", "--env-kwargs", "fidelity:'launch_map'"]
    argv += ["launch_map_points:5", f"overrides:{COARSE!r}"]
    monkeypatch.setattr(sys, "argv", argv)
    zoo_train()
    path = tmp_path / "sac" / f"{ENV_ID}_1" / f"{ENV_ID}.zip"
    model = SAC.load(path, device="cpu")
    assert model.num_timesteps == 100 and model.target_entropy == -6.0
    # PolicySolver reads the algorithm and env kwargs from rl-zoo3's args.yml.
    solver = PolicySolver.load(path)
    assert solver.name == "policy_sac" and solver.env.unwrapped.fidelity == "launch_map"


# ------------------------------------------------------------------------- resuming
def test_killed_run_resumes_from_its_last_checkpoint_with_its_replay_buffer(tmp_path):
    out = tmp_path / "sac"
    command = [sys.executable, "-m", "catapult_cli.main", "train", "--algo", "sac"]
    command += ["--out", str(out), "--timesteps", "5000", "--eval-freq", "50"]
    command += ["--eval-targets", "4", "--save-freq", "50", "--no-progress", "--hyperparams"]
    command += [f"{k}={v}" for k, v in SHORT["sac"].items()]
    command += ["--env-kwargs", *(f"{k}={json.dumps(v)}" for k, v in FAST.items())]
    path = os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")])
    process = subprocess.Popen(
        command,
        env={**os.environ, "PYTHONPATH": path},
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
    )
    deadline = time.monotonic() + 300
    while _checkpoint_steps(out) < 100:
        assert process.poll() is None, process.stderr.read().decode()
        assert time.monotonic() < deadline, "no checkpoint at 100 steps within 300 s"
        time.sleep(0.2)
    process.send_signal(signal.SIGKILL)
    process.wait()
    process.stderr.close()
    done = _checkpoint_steps(out)
    kept = [r for r in read_curve(out / "learning_curve.csv") if r["timesteps"] <= done]

    result = train(short_config("sac", out, done + 50, every=50, resume=True))
    assert result.timesteps == done + 50
    rows = read_curve(out / "learning_curve.csv")
    assert [r["timesteps"] for r in rows] == list(range(50, done + 51, 50))
    assert rows[: len(kept)] == kept  # the evaluations before the checkpoint are not redone
    assert rows[-1]["wall_s"] >= rows[-2]["wall_s"]
    # A checkpoint at step n is taken before transition n is stored, so it holds n - 1; the
    # buffer saved 50 steps after resuming holds those and 49 new ones.
    model = SAC.load(out / f"rl_model_{done + 50}_steps.zip", device="cpu")
    model.load_replay_buffer(out / f"rl_model_replay_buffer_{done + 50}_steps.pkl")
    assert model.replay_buffer.size() == (done - 1) + (50 - 1)
    assert len(np.load(out / "evaluations.npz")["timesteps"]) == len(rows)


def test_a_torn_last_row_of_the_curve_is_left_out_and_repaired(tmp_path):
    path = tmp_path / "learning_curve.csv"
    for steps in (50, 100):
        append_row(path, curve_row(steps, steps / 10, [0.1, 0.2, None], radius=0.15))
    with open(path, "a") as stream:
        stream.write("150,15.0,0.1")  # a run killed while writing its third row
    rows = read_curve(path)
    assert [r["timesteps"] for r in rows] == [50, 100]
    assert rows[0]["median_miss"] == pytest.approx(0.2) and rows[0]["failures"] == 1
    assert rows[0]["hit_rate"] == pytest.approx(1 / 3) and math.isinf(rows[0]["p95_miss"])
    assert truncate_curve(path, 1000) == pytest.approx(10.0)  # the last whole row's wall time
    append_row(path, curve_row(150, 15.0, [0.1], radius=0.15))
    assert [r["timesteps"] for r in read_curve(path)] == [50, 100, 150]


def _checkpoint_steps(out: Path) -> int:
    """The steps of the last checkpoint in ``out`` (0 without one)."""
    checkpoint = last_checkpoint(out)
    return 0 if checkpoint is None else int(checkpoint.stem.split("_")[2])


def test_ctrl_c_saves_a_checkpoint_and_its_replay_buffer_that_resume_continues(
    tmp_path, monkeypatch
):
    step = MissEvalCallback._on_step

    def interrupted(self):
        if self.num_timesteps >= 70:
            raise KeyboardInterrupt
        return step(self)

    monkeypatch.setattr(MissEvalCallback, "_on_step", interrupted)
    out = tmp_path / "sac"
    config = short_config("sac", out, 500, every=50)
    config.save_freq = 1000  # no checkpoint of its own before the interruption
    with pytest.raises(TrainingInterrupted) as info:
        train(config)
    assert info.value.timesteps == 70
    assert info.value.checkpoint == out / "rl_model_70_steps.zip"
    assert (out / "rl_model_replay_buffer_70_steps.pkl").exists()
    monkeypatch.undo()
    result = train(short_config("sac", out, 120, every=50, resume=True))
    assert result.timesteps == 120 and (out / "rl_model_120_steps.zip").exists()  # the end too
    assert [r["timesteps"] for r in read_curve(out / "learning_curve.csv")] == [50, 100]
    model = SAC.load(out / "rl_model_100_steps.zip", device="cpu")
    model.load_replay_buffer(out / "rl_model_replay_buffer_100_steps.pkl")
    # 69 stored before the interruption at step 70, and 71 to 99 after resuming.
    assert model.replay_buffer.size() == 69 + 29


def test_vecnormalize_statistics_are_saved_resumed_and_loaded(tmp_path):
    hyper = {**SHORT["ppo"], "normalize": {"norm_obs": False, "norm_reward": True}}
    out = tmp_path / "ppo"
    train(short_config("ppo", out, 100, every=50, hyperparams=hyper))
    assert (out / "rl_model_vecnormalize_100_steps.pkl").exists()
    result = train(short_config("ppo", out, 150, every=50, hyperparams=hyper, resume=True))
    solver = PolicySolver.load(result.model_path)
    # 150 rewards seen in all: 100 before the checkpoint (restored) and 50 after.
    assert solver.vecnormalize is not None
    assert solver.vecnormalize.ret_rms.count == pytest.approx(150, abs=1e-3)
    checkpoint = PolicySolver.load(out / "rl_model_100_steps.zip")  # with its own statistics
    assert checkpoint.vecnormalize.ret_rms.count == pytest.approx(100, abs=1e-3)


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
def test_cli_trains_resumes_and_continues_a_trained_agent(tmp_path, capsys):
    out = tmp_path / "run"
    args = ["train", "--algo", "td3", "--out", str(out), "--timesteps", "100"]
    args += ["--eval-freq", "100", "--eval-targets", "3", "--save-freq", "100", "--no-progress"]
    args += ["--hyperparams", "learning_starts=50", "batch_size=32"]
    args += ["--env-kwargs", "fidelity=launch_map", "launch_map_points=5"]
    args += [f"overrides={json.dumps(COARSE)}"]
    assert cli(args) == 0
    assert "100 env steps" in capsys.readouterr().out
    args[args.index("--timesteps") + 1] = "200"
    assert cli([*args, "--resume"]) == 0
    assert json.loads((out / "card.json").read_text())["timesteps"] == 200
    assert math.isfinite(read_curve(out / "learning_curve.csv")[-1]["median_miss"])
    # -i: rl-zoo3's final model and replay buffer, continued into another directory.
    other = tmp_path / "more"
    args[args.index("--out") + 1] = str(other)
    args[args.index("--timesteps") + 1] = "300"
    assert cli([*args, "-i", str(out / f"{ENV_ID}.zip")]) == 0
    assert json.loads((other / "card.json").read_text())["timesteps"] == 300
    assert [r["timesteps"] for r in read_curve(other / "learning_curve.csv")] == [300]
