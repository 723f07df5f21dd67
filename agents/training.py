"""Training through rl-zoo3, with what it lacks for aiming a catapult.

:func:`train` runs rl-zoo3's :class:`~rl_zoo3.exp_manager.ExperimentManager` (hyperparameters
read from ``agents/hyperparams/{algo}.yml``, schedules, action noise, ``policy_kwargs``,
VecNormalize, env creation and seeding, saving) in one fixed run directory, and adds:

* :class:`MissEvalCallback`: rl-zoo3's evaluation replaced by one on a fixed set of held-out
  targets, writing their episodes' misses to ``learning_curve.csv``
  (:mod:`agents.learning_curves`);
* checkpoints with their replay buffer and VecNormalize statistics, so that a run killed at any
  point resumes from its last checkpoint with the total step count kept; Ctrl-C saves one
  first (:class:`TrainingInterrupted`);
* ``card.json``: what was run and what it cost.

A run directory holds rl-zoo3's layout::

    DIR/YCatapult-v0.zip        the final model        DIR/replay_buffer.pkl  its replay buffer
    DIR/best_model.zip          the best evaluation    DIR/evaluations.npz    EvalCallback's record
    DIR/rl_model_N_steps.zip    checkpoints (and rl_model_replay_buffer_N_steps.pkl, ...)
    DIR/YCatapult-v0/           config.yml, args.yml, command.txt, vecnormalize.pkl
    DIR/0.monitor.csv           episodes           DIR/tb/                TensorBoard logs
    DIR/learning_curve.csv      miss vs steps      DIR/card.json          cost and evaluations
"""

from __future__ import annotations

import argparse
import importlib
import json
import os
import re
import shlex
import sys
import time
import warnings
import zipfile
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from agents.learning_curves import append_row as append_curve_row
from agents.learning_curves import curve_row, read_curve, truncate_curve
from agents.policy_solver import check_algo
from physics.extras import requires_extra
from physics.validation import check_int_at_least, check_positive

with requires_extra("rl"):
    import gymnasium as gym
    from rl_zoo3.callbacks import SaveVecNormalizeCallback
    from rl_zoo3.exp_manager import ExperimentManager
    from stable_baselines3.common.base_class import BaseAlgorithm
    from stable_baselines3.common.callbacks import BaseCallback, EvalCallback, ProgressBarCallback
    from stable_baselines3.common.vec_env import VecEnv, VecNormalize

__all__ = [
    "HYPERPARAMS_DIR",
    "CatapultExperiment",
    "FixedEpisodes",
    "MissEvalCallback",
    "TrainConfig",
    "TrainResult",
    "TrainingInterrupted",
    "eval_episodes",
    "last_checkpoint",
    "train",
]

HYPERPARAMS_DIR = Path(__file__).parent / "hyperparams"
CHECKPOINT_PREFIX = "rl_model"  # rl-zoo3's name for its checkpoints


# ---------------------------------------------------------------------- evaluation
class FixedEpisodes(gym.Wrapper):
    """Resets cycle through a fixed list of reset options (each a target, and for the
    multi-shot env the hidden parameters too: :func:`eval_episodes`); the miss of each
    episode's last step (m, None for a failed launch) is kept, and ``info["is_success"]`` is
    the env's hit, which ``EvalCallback`` logs as ``eval/success_rate``. An evaluation of
    ``len(episodes)`` episodes plays every one once, whichever it starts at. With one-step
    episodes the last step is the only one; with several shots it is the hit, or the last
    shot of an episode without one."""

    def __init__(self, env: gym.Env, episodes: Sequence[Mapping[str, Any]]) -> None:
        super().__init__(env)
        self.episodes = [dict(e) for e in episodes]
        self._next = 0
        self._misses: list[float | None] = []

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        episode = self.episodes[self._next % len(self.episodes)]
        self._next += 1
        return self.env.reset(seed=seed, options={**(options or {}), **episode})

    def step(self, action: np.ndarray):
        obs, reward, terminated, truncated, info = self.env.step(action)
        if terminated or truncated:
            self._misses.append(info.get("miss_distance"))
        info["is_success"] = info["hit"]
        return obs, reward, terminated, truncated, info

    def pop_misses(self) -> list[float | None]:
        """The misses of the episodes ended since the last call, oldest first."""
        misses, self._misses = self._misses, []
        return misses


def eval_episodes(
    env_id: str, env_kwargs: Mapping[str, Any], n: int, seed: int
) -> list[dict[str, Any]]:
    """The reset options of ``n`` evaluation episodes: the targets (m) the env draws after
    ``reset(seed=seed)``, with the hidden parameters it draws (SI units) where it has them."""
    env = gym.make(env_id, **env_kwargs)
    infos = [env.reset(seed=seed)[1]]
    infos += [env.reset()[1] for _ in range(n - 1)]
    env.close()
    keys = ("target", "hidden")
    return [{k: info[k] for k in keys if k in info} for info in infos]


class MissEvalCallback(EvalCallback):
    """``EvalCallback`` on an env of :class:`FixedEpisodes` that also writes the miss distances
    of each evaluation to ``curve_path`` (:data:`agents.learning_curves.CURVE_FIELDS`) and to
    the logger (``eval/median_miss`` etc., m), against env steps and the training wall time
    (s) with the time spent evaluating left out.

    A model that has trained before (a resumed run) keeps the curve's rows and the
    evaluations up to its step count, and its wall time goes on from the last row kept;
    evaluations stay at multiples of ``eval_freq`` steps. ``max_wall_s`` stops training once
    the training wall time exceeds it.
    """

    def __init__(
        self,
        eval_env: VecEnv,
        *,
        curve_path: Path,
        hit_radius: float,
        max_wall_s: float | None = None,
        **kwargs: Any,
    ) -> None:
        super().__init__(eval_env, **kwargs)
        self.curve_path = curve_path
        self.hit_radius = hit_radius
        self.max_wall_s = max_wall_s
        self.wall_offset = 0.0
        self._started = 0.0
        self._eval_time = 0.0

    def _on_training_start(self) -> None:
        done = self.num_timesteps
        self.n_calls = done // self.model.n_envs
        self.wall_offset = truncate_curve(self.curve_path, done)
        self._restore_evaluations(done)
        self._started = time.perf_counter()
        self._eval_time = 0.0

    def _restore_evaluations(self, timesteps: int) -> None:
        """The record (and best mean reward) up to ``timesteps`` of ``evaluations.npz``."""
        path = Path(f"{self.log_path}.npz")
        if self.log_path is None or not path.exists():
            return
        try:
            data = dict(np.load(path))
        except (OSError, ValueError, EOFError, zipfile.BadZipFile) as exc:  # killed mid-write
            message = f"{path} is unreadable ({exc}): the evaluations start afresh"
            warnings.warn(message, stacklevel=2)
            return
        keep = data["timesteps"] <= timesteps
        self.evaluations_timesteps = data["timesteps"][keep].tolist()
        self.evaluations_results = data["results"][keep].tolist()
        self.evaluations_length = data["ep_lengths"][keep].tolist()
        if "successes" in data:
            self.evaluations_successes = data["successes"][keep].tolist()
        if self.evaluations_results:
            self.best_mean_reward = float(np.max(np.mean(data["results"][keep], axis=1)))

    def train_wall_time(self) -> float:
        """Training wall time so far (s), resumed runs included, evaluations excluded."""
        return self.wall_offset + time.perf_counter() - self._started - self._eval_time

    def _on_step(self) -> bool:
        if self.max_wall_s is not None and self.train_wall_time() > self.max_wall_s:
            return False
        if not (self.eval_freq > 0 and self.n_calls % self.eval_freq == 0):
            return super()._on_step()
        wall = self.train_wall_time()
        started = time.perf_counter()
        self.eval_env.env_method("pop_misses")
        keep_going = super()._on_step()
        misses = [m for ms in self.eval_env.env_method("pop_misses") for m in ms]
        self._eval_time += time.perf_counter() - started
        row = curve_row(self.num_timesteps, wall, misses, self.hit_radius)
        for key in ("median_miss", "p95_miss", "hit_rate"):
            self.logger.record(f"eval/{key}", row[key])
        append_curve_row(self.curve_path, row)
        return keep_going


class CheckpointEvery(BaseCallback):
    """Every ``save_freq`` env steps, :func:`save_checkpoint` (files named as SB3's
    ``CheckpointCallback`` and rl-zoo3 name them). Steps count from the model's step count, so
    that a resumed run saves at the same multiples as an uninterrupted one."""

    def __init__(self, save_freq: int, save_path: Path, verbose: int = 0) -> None:
        super().__init__(verbose)
        self.save_freq = save_freq
        self.save_path = save_path

    def _on_training_start(self) -> None:
        self.n_calls = self.num_timesteps // self.model.n_envs

    def _on_step(self) -> bool:
        if self.n_calls % self.save_freq == 0:
            path = save_checkpoint(self.model, self.save_path)
            if self.verbose:
                print(f"Saving checkpoint {path}")
        return True


# ---------------------------------------------------------------------- configuration
@dataclass
class TrainConfig:
    """One training run.

    Attributes:
        algo: a key of :data:`agents.policy_solver.ALGOS` (``"ppo"``, ``"sac"``, ``"td3"``,
            ``"tqc"``, ``"ppo_lstm"``: RecurrentPPO).
        out: run directory.
        timesteps: total env steps of the run (each one full simulation), those of a loaded
            agent included; None takes ``n_timesteps`` from the hyperparameters.
        env_id: Gymnasium id, e.g. ``"YCatapult-v0"``.
        env_kwargs: passed to ``gymnasium.make`` (training and evaluation envs alike).
        seed: seeds the algorithm and the training env (``seed + N`` for a run resumed at N
            steps, so it draws targets it has not seen); ``seed + 1`` draws the eval targets.
        resume: continue from the last checkpoint in ``out``.
        trained_agent: continue from this saved model (rl-zoo3's ``--trained-agent``); its
            replay buffer and VecNormalize statistics are read from beside it.
        eval_freq: env steps between evaluations.
        n_eval_targets: episodes of every evaluation (a target each; one launch per shot).
        save_freq: env steps between checkpoints (a multiple of ``eval_freq`` keeps the
            resumed learning curve's wall time exact).
        max_wall_s: stop once training has taken this long (s, evaluations excluded); None
            runs all ``timesteps``.
        conf_file: a YAML file instead of ``agents/hyperparams/{algo}.yml`` (rl-zoo3 layout).
        hyperparams: entries that override the file's (rl-zoo3's ``--hyperparams``).
        gym_packages: modules imported first, to register their env ids.
        progress_bar: show SB3's progress bar.
        verbose: SB3 verbosity (0, 1).
    """

    algo: str
    out: Path
    timesteps: int | None = None
    env_id: str = "YCatapult-v0"
    env_kwargs: dict[str, Any] = field(default_factory=dict)
    seed: int = 0
    resume: bool = False
    trained_agent: Path | None = None
    eval_freq: int = 1000
    n_eval_targets: int = 50
    save_freq: int = 5000
    max_wall_s: float | None = None
    conf_file: Path | None = None
    hyperparams: dict[str, Any] = field(default_factory=dict)
    gym_packages: tuple[str, ...] = ("catapult_env", "agents.residual")
    progress_bar: bool = True
    verbose: int = 0

    def __post_init__(self) -> None:
        self.algo = check_algo(self.algo)
        self.out = Path(self.out)
        for name in ("eval_freq", "n_eval_targets", "save_freq"):
            check_int_at_least(name, getattr(self, name), 1)
        if self.timesteps is not None:
            check_int_at_least("timesteps", self.timesteps, 1)
        if self.max_wall_s is not None:
            check_positive("max_wall_s", self.max_wall_s)
        if self.resume and self.trained_agent is not None:
            raise ValueError("give resume or trained_agent, not both")
        if self.trained_agent is not None:
            self.trained_agent = Path(self.trained_agent)
            if self.trained_agent.suffix != ".zip" or not self.trained_agent.is_file():
                raise ValueError(
                    f"trained_agent must be a saved model (.zip), got {self.trained_agent}"
                )
        if self.conf_file is None:
            self.conf_file = HYPERPARAMS_DIR / f"{self.algo}.yml"
        self.conf_file = Path(self.conf_file)
        if not self.conf_file.is_file():
            raise ValueError(f"conf_file {self.conf_file} does not exist")


@dataclass
class TrainResult:
    """What a run produced: the model path, its cost and the last evaluation."""

    model_path: Path
    timesteps: int
    wall_time: float
    simulations: int
    last_eval: dict[str, float] | None


class TrainingInterrupted(KeyboardInterrupt):
    """Training stopped by Ctrl-C, after saving a checkpoint that ``resume=True`` continues.

    Attributes:
        checkpoint: the saved model (``rl_model_N_steps.zip``, beside its replay buffer and
            VecNormalize statistics where the run has them). timesteps: N, the env steps done.
    """

    def __init__(self, checkpoint: Path, timesteps: int) -> None:
        super().__init__(f"training interrupted after {timesteps} env steps; saved {checkpoint}")
        self.checkpoint = checkpoint
        self.timesteps = timesteps


# ---------------------------------------------------------------------- rl-zoo3
class CatapultExperiment(ExperimentManager):
    """rl-zoo3's experiment manager in the fixed run directory ``config.out``, with
    :class:`MissEvalCallback` for its evaluation, checkpoints that carry replay buffers and
    VecNormalize statistics, and resuming that keeps the step count."""

    def __init__(self, config: TrainConfig, trained_agent: Path | None) -> None:
        self.run = config
        agent = "" if trained_agent is None else str(trained_agent)
        super().__init__(
            argparse.Namespace(**_zoo_args(config, agent)),
            config.algo,
            config.env_id,
            log_folder=str(config.out),
            tensorboard_log=str(config.out / "tb"),
            n_timesteps=config.timesteps or 0,
            eval_freq=config.eval_freq,
            n_eval_episodes=config.n_eval_targets,
            save_freq=config.save_freq,
            hyperparams=dict(config.hyperparams) or None,
            env_kwargs=dict(config.env_kwargs),
            trained_agent=agent,
            seed=config.seed,
            log_interval=-1,
            save_replay_buffer=True,
            verbose=config.verbose,
            device="cpu",
            config=str(config.conf_file),
            show_progress=config.progress_bar,
        )
        self.save_path = str(config.out)
        self.params_path = str(config.out / self.env_name)
        self.miss_callback: MissEvalCallback | None = None

    def create_callbacks(self) -> None:
        if self.show_progress:
            self.callbacks.append(ProgressBarCallback())
        episodes = eval_episodes(
            self.env_name.gym_id, self.eval_env_kwargs, self.n_eval_episodes, self.run.seed + 1
        )
        eval_env = self._fixed_episodes_env(episodes)
        self.miss_callback = MissEvalCallback(
            eval_env,
            curve_path=Path(self.save_path) / "learning_curve.csv",
            hit_radius=float(eval_env.get_attr("hit_radius")[0]),
            max_wall_s=self.run.max_wall_s,
            callback_on_new_best=SaveVecNormalizeCallback(save_freq=1, save_path=self.params_path),
            n_eval_episodes=len(episodes),
            eval_freq=max(self.eval_freq // self.n_envs, 1),
            log_path=self.save_path,
            best_model_save_path=self.save_path,
            deterministic=True,
            verbose=self.verbose,
        )
        self.callbacks.append(self.miss_callback)
        # After the evaluation: a checkpoint at step n implies the evaluation at n is recorded, so
        # a run killed between the two resumes from the previous checkpoint and redoes it.
        self.callbacks.append(
            CheckpointEvery(max(self.save_freq // self.n_envs, 1), Path(self.save_path))
        )

    def _fixed_episodes_env(self, episodes: Sequence[Mapping[str, Any]]) -> VecEnv:
        """rl-zoo3's evaluation env, each env wrapped last in :class:`FixedEpisodes`."""
        inner = self.env_wrapper

        def wrap(env: gym.Env) -> gym.Env:
            return FixedEpisodes(env if inner is None else inner(env), episodes)

        self.env_wrapper = wrap
        try:
            return self.create_envs(1, eval_env=True)
        finally:
            self.env_wrapper = inner

    def create_envs(self, n_envs: int, eval_env: bool = False, no_log: bool = False) -> VecEnv:
        if self.continue_training and not eval_env:  # append to the episodes of the run
            self.monitor_kwargs = {**self.monitor_kwargs, "override_existing": False}
        return super().create_envs(n_envs, eval_env=eval_env, no_log=no_log)

    def _maybe_normalize(self, env: VecEnv, eval_env: bool) -> VecEnv:
        stats = self._checkpoint_file("vecnormalize")
        if stats is None or not stats.exists():
            return super()._maybe_normalize(env, eval_env)
        env = VecNormalize.load(str(stats), env)
        if eval_env:
            env.training = False
            env.norm_reward = False
        return env

    def _load_pretrained_agent(self, hyperparams: dict[str, Any], env: VecEnv) -> BaseAlgorithm:
        model = super()._load_pretrained_agent(hyperparams, env)
        buffer = self._checkpoint_file("replay_buffer")
        if buffer is not None and buffer.exists() and hasattr(model, "load_replay_buffer"):
            model.load_replay_buffer(buffer)
        return model

    def _checkpoint_file(self, kind: str) -> Path | None:
        """The ``kind`` file (``replay_buffer``, ``vecnormalize``) saved with the checkpoint
        being continued; None when the agent is not a checkpoint (rl-zoo3 then reads
        ``replay_buffer.pkl`` and ``ENV_ID/vecnormalize.pkl`` beside it)."""
        match = re.fullmatch(r"(.+)_(\d+)_steps\.zip", Path(self.trained_agent).name)
        if not self.continue_training or match is None:
            return None
        prefix, steps = match.groups()
        return Path(self.trained_agent).with_name(f"{prefix}_{kind}_{steps}_steps.pkl")

    def learn(self, model: BaseAlgorithm) -> None:
        """Train to ``n_timesteps`` in all, a loaded agent's steps included, and checkpoint
        the end too (so ``resume`` continues a run stopped by ``max_wall_s`` where it
        stopped); Ctrl-C saves a checkpoint and raises :class:`TrainingInterrupted`."""
        done = int(model.num_timesteps) if self.continue_training else 0
        if self.continue_training:
            model.get_env().seed(self.seed + done)  # targets the loaded agent has not seen
        try:
            model.learn(
                max(self.n_timesteps - done, 0),
                callback=self.callbacks,
                reset_num_timesteps=not self.continue_training,
            )
        except KeyboardInterrupt:
            for callback in self.callbacks:
                if isinstance(callback, ProgressBarCallback):
                    callback.on_training_end()
            saved = save_checkpoint(model, Path(self.save_path))
            raise TrainingInterrupted(saved, int(model.num_timesteps)) from None
        finally:
            model.get_env().close()
        folder = Path(self.save_path)
        end = folder / f"{CHECKPOINT_PREFIX}_{model.num_timesteps}_steps.zip"
        if last_checkpoint(folder) != end:
            save_checkpoint(model, folder)


def _zoo_args(config: TrainConfig, trained_agent: str) -> dict[str, Any]:
    """The arguments rl-zoo3 records in ``args.yml`` (its ``train`` names), plain values."""
    return {
        "algo": config.algo,
        "env": config.env_id,
        "env_kwargs": dict(config.env_kwargs),
        "eval_env_kwargs": None,
        "gym_packages": list(config.gym_packages),
        "conf_file": str(config.conf_file),
        "hyperparams": dict(config.hyperparams) or None,
        "n_timesteps": config.timesteps or -1,
        "seed": config.seed,
        "trained_agent": trained_agent,
        "eval_freq": config.eval_freq,
        "eval_episodes": config.n_eval_targets,
        "save_freq": config.save_freq,
        "save_replay_buffer": True,
        "log_folder": str(config.out),
        "tensorboard_log": str(config.out / "tb"),
        "device": "cpu",
    }


def save_checkpoint(model: BaseAlgorithm, folder: Path) -> Path:
    """Save the replay buffer, the VecNormalize statistics and then the model at the steps
    done, named as ``CheckpointCallback`` names them (``rl_model_N_steps.zip``,
    ``rl_model_replay_buffer_N_steps.pkl``, ``rl_model_vecnormalize_N_steps.pkl``). The model
    comes last and under its name only once complete (written aside, then renamed), so a
    process killed at any point leaves every ``rl_model_N_steps.zip`` with its companions."""
    folder.mkdir(parents=True, exist_ok=True)
    steps = int(model.num_timesteps)
    if getattr(model, "replay_buffer", None) is not None:
        buffer = folder / f"{CHECKPOINT_PREFIX}_replay_buffer_{steps}_steps.pkl"
        model.save_replay_buffer(buffer)  # type: ignore[attr-defined]  # off-policy models
    norm = model.get_vec_normalize_env()
    if norm is not None:
        norm.save(str(folder / f"{CHECKPOINT_PREFIX}_vecnormalize_{steps}_steps.pkl"))
    path = folder / f"{CHECKPOINT_PREFIX}_{steps}_steps.zip"
    partial = folder / f".{path.stem}.partial.zip"
    model.save(partial)
    os.replace(partial, path)
    return path


def last_checkpoint(folder: Path) -> Path | None:
    """The checkpoint in ``folder`` with the most steps (None if there is none)."""
    found = []
    for path in folder.glob(f"{CHECKPOINT_PREFIX}_*_steps.zip"):
        match = re.fullmatch(rf"{CHECKPOINT_PREFIX}_(\d+)_steps\.zip", path.name)
        if match:
            found.append((int(match.group(1)), path))
    return max(found)[1] if found else None


# ---------------------------------------------------------------------- training
def train(config: TrainConfig) -> TrainResult:
    """Train ``config.algo`` through rl-zoo3 and write the run directory (module docstring);
    return where the final model went and what it cost."""
    import torch

    torch.set_num_threads(1)  # small networks: a second thread only competes with the env
    for module in config.gym_packages:
        importlib.import_module(module)
    out = config.out
    agent = config.trained_agent
    if config.resume:
        agent = last_checkpoint(out)
        if agent is None:
            raise ValueError(f"resume: no checkpoint {CHECKPOINT_PREFIX}_*_steps.zip in {out}")
    elif agent is None and last_checkpoint(out) is not None:
        raise ValueError(
            f"{out} holds the checkpoints of another run: continue it with resume "
            "(--resume) or train into another directory"
        )
    out.mkdir(parents=True, exist_ok=True)
    experiment = CatapultExperiment(config, agent)
    setup = experiment.setup_experiment()
    if setup is None:  # only when optimising hyperparameters, which this never asks for
        raise RuntimeError("rl-zoo3 returned no model")
    model, hyperparams = setup
    experiment.learn(model)
    experiment.save_trained_model(model)
    assert experiment.miss_callback is not None
    curve = read_curve(out / "learning_curve.csv")
    result = TrainResult(
        out / f"{experiment.env_name}.zip",
        int(model.num_timesteps),
        experiment.miss_callback.train_wall_time(),
        int(model.num_timesteps),
        curve[-1] if curve else None,
    )
    _write_card(out / "card.json", config, hyperparams, result, curve)
    return result


def _write_card(
    path: Path,
    config: TrainConfig,
    hyperparams: Mapping[str, Any],
    result: TrainResult,
    rows: Sequence[dict[str, float]],
) -> None:
    """The run's record: what was trained, how, what it cost (training simulations, and the
    evaluations' apart), its best and last evaluations and the command that redoes it (the
    steps it ran, so a run stopped by ``max_wall_s`` is redone step for step)."""
    command = ["catapult", "train", "--algo", config.algo, "--timesteps", str(result.timesteps)]
    command += ["--out", str(config.out), "--seed", str(config.seed), "--env-id", config.env_id]
    command += ["--eval-freq", str(config.eval_freq), "--eval-targets", str(config.n_eval_targets)]
    command += ["--save-freq", str(config.save_freq)]
    if config.conf_file != HYPERPARAMS_DIR / f"{config.algo}.yml":  # the default: left out, so
        command += ["--conf-file", str(config.conf_file)]  # that the command runs anywhere
    overrides = {"--hyperparams": config.hyperparams, "--env-kwargs": config.env_kwargs}
    for option, pairs in overrides.items():
        if pairs:
            command += [option, *(f"{k}={json.dumps(v)}" for k, v in pairs.items())]
    card = {
        "algo": config.algo,
        "env_id": config.env_id,
        "env_kwargs": config.env_kwargs,
        "seed": config.seed,
        "timesteps": result.timesteps,
        "simulations": result.simulations,
        "wall_time_s": round(result.wall_time, 1),
        "hyperparams": dict(hyperparams),
        "eval": {
            "targets": config.n_eval_targets,
            "every": config.eval_freq,
            "simulations": _eval_simulations(config.out / "evaluations.npz"),
            "best": _best_row(config.out / "evaluations.npz", rows),
            "last": result.last_eval,
        },
        "command": shlex.join(command),
        "versions": _versions(),
    }
    path.write_text(json.dumps(card, indent=2, default=str) + "\n")


def _eval_simulations(evaluations: Path) -> int:
    """The launches of all evaluations: one per step of every evaluation episode."""
    if not evaluations.exists():
        return 0
    return int(np.sum(np.load(evaluations)["ep_lengths"]))


def _best_row(evaluations: Path, rows: Sequence[dict[str, float]]) -> dict[str, float] | None:
    """The learning-curve row of ``best_model.zip``: the first evaluation with the best mean
    reward (``EvalCallback`` saves on a strict improvement)."""
    if not rows or not evaluations.exists():
        return None
    data = np.load(evaluations)
    best = int(data["timesteps"][int(np.argmax(data["results"].mean(axis=1)))])
    return next((r for r in rows if int(r["timesteps"]) == best), None)


def _versions() -> dict[str, str]:
    import rl_zoo3
    import stable_baselines3
    import torch

    return {
        "python": sys.version.split()[0],
        "rl_zoo3": rl_zoo3.__version__,
        "stable_baselines3": stable_baselines3.__version__,
        "torch": torch.__version__,
        "gymnasium": gym.__version__,
    }
