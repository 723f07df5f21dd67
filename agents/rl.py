"""Stable-Baselines3 policies that aim a catapult: training, learning curves and a solver.

:func:`train` trains PPO, SAC or TD3 on a Gymnasium env id with hyperparameters read from
``agents/hyperparams/{algo}.yml`` (the rl-zoo3 layout: one entry per env id, ``n_timesteps``,
``policy``, ``policy_kwargs`` as a string, ``normalize``, ``noise_type``/``noise_std``; the
rest goes to the algorithm's constructor). A run directory holds::

    DIR/{algo}.zip             the final model          DIR/card.json   what was run, its cost
    DIR/best_model.zip         the best evaluated model DIR/tb/         TensorBoard logs
    DIR/checkpoints/           models (and replay buffers, VecNormalize stats) every few steps
    DIR/evaluations.npz        EvalCallback's record    DIR/learning_curve.csv  miss vs steps, time
    DIR/vecnormalize.pkl       observation/reward statistics, when ``normalize`` is set

Every ``eval_freq`` steps the policy is evaluated deterministically on one fixed set of targets
drawn once by a separately seeded environment, and the miss distances (m) are appended to
``learning_curve.csv`` against env steps (one step is one full simulation) and training wall
time (s, evaluations excluded). ``resume=True`` continues from the last checkpoint; Ctrl-C
saves one first (:class:`TrainingInterrupted`), so a run stopped at any point resumes.

:class:`PolicySolver` is the :class:`~agents.base.InverseSolver` of a trained policy: one
prediction and the checking simulation per target. :meth:`PolicySolver.policy_guess` gives the
policy's action as the starting point of another solver.
"""

from __future__ import annotations

import csv
import json
import math
import re
import sys
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from agents.base import AimProblem, Found, InverseSolver, Launcher
from physics.extras import requires_extra
from physics.validation import check_int_at_least, check_positive

with requires_extra("rl"):
    import gymnasium as gym
    import yaml
    from stable_baselines3 import PPO, SAC, TD3
    from stable_baselines3.common.base_class import BaseAlgorithm
    from stable_baselines3.common.callbacks import CheckpointCallback, EvalCallback
    from stable_baselines3.common.monitor import Monitor
    from stable_baselines3.common.noise import NormalActionNoise, OrnsteinUhlenbeckActionNoise
    from stable_baselines3.common.vec_env import DummyVecEnv, VecEnv, VecNormalize

__all__ = [
    "ALGOS",
    "HYPERPARAMS_DIR",
    "SHIPPED_POLICY",
    "PolicySolver",
    "TrainConfig",
    "TrainResult",
    "TrainingInterrupted",
    "eval_targets",
    "load_hyperparams",
    "parse_env_kwargs",
    "plot_learning_curves",
    "read_curve",
    "score_policy",
    "train",
]

ALGOS: dict[str, type[BaseAlgorithm]] = {"ppo": PPO, "sac": SAC, "td3": TD3}
HYPERPARAMS_DIR = Path(__file__).parent / "hyperparams"
SHIPPED_POLICY = Path(__file__).parent / "policies" / "ycatapult_sac.zip"
CURVE_FIELDS = (
    "timesteps",
    "wall_s",
    "median_miss",
    "p95_miss",
    "mean_miss",
    "hit_rate",
    "failures",
)
# rl-zoo3 keys this module reads itself; the others of rl-zoo3 are refused, not ignored.
ZOO_KEYS = (
    "n_timesteps",
    "policy",
    "policy_kwargs",
    "normalize",
    "n_envs",
    "noise_type",
    "noise_std",
)
UNSUPPORTED_ZOO_KEYS = ("env_wrapper", "frame_stack", "callback", "vec_env_wrapper")
NOISES = {"normal": NormalActionNoise, "ornstein-uhlenbeck": OrnsteinUhlenbeckActionNoise}


# ---------------------------------------------------------------------- hyperparameters
def load_hyperparams(algo: str, env_id: str, path: Path | None = None) -> dict[str, Any]:
    """The entry for ``env_id`` in ``path`` (default ``agents/hyperparams/{algo}.yml``), as
    written there (``policy_kwargs`` still a string)."""
    algo = _check_algo(algo)
    path = HYPERPARAMS_DIR / f"{algo}.yml" if path is None else Path(path)
    with open(path) as stream:
        table = yaml.safe_load(stream)
    if env_id not in table:
        raise ValueError(f"env id {env_id!r} has no entry in {path}; entries: {sorted(table)}")
    entry = dict(table[env_id])
    unsupported = sorted(set(entry) & set(UNSUPPORTED_ZOO_KEYS))
    if unsupported:
        raise ValueError(f"{path}: keys {unsupported} are not supported here; remove them")
    return entry


def _eval_expression(name: str, text: str) -> Any:
    """An rl-zoo3 string value such as ``"dict(net_arch=[64, 64])"``, evaluated with only
    ``dict`` and ``torch.nn`` in scope."""
    from torch import nn

    try:
        return eval(text, {"__builtins__": {}, "dict": dict, "nn": nn})  # noqa: S307
    except Exception as exc:
        raise ValueError(f"{name} must be a dict(...) expression, got {text!r}: {exc}") from exc


def _normalize_kwargs(value: Any) -> dict[str, Any] | None:
    """VecNormalize arguments of an rl-zoo3 ``normalize`` value: false, true or a string."""
    if value is False or value is None:
        return None
    if value is True:
        return {}
    if isinstance(value, str):
        return dict(_eval_expression("normalize", value))
    raise ValueError(f"normalize must be true, false or a dict(...) string, got {value!r}")


def _algo_kwargs(entry: Mapping[str, Any], n_actions: int) -> dict[str, Any]:
    """Constructor arguments of the algorithm from a hyperparameter entry."""
    kwargs = {k: v for k, v in entry.items() if k not in ZOO_KEYS}
    if "policy_kwargs" in entry:
        kwargs["policy_kwargs"] = _eval_expression("policy_kwargs", entry["policy_kwargs"])
    noise = entry.get("noise_type")
    if noise is not None:
        if noise not in NOISES:
            raise ValueError(f"noise_type must be one of {sorted(NOISES)}, got {noise!r}")
        std = float(entry.get("noise_std", 0.1))
        kwargs["action_noise"] = NOISES[noise](np.zeros(n_actions), std * np.ones(n_actions))
    return kwargs


def parse_env_kwargs(pairs: Sequence[str]) -> dict[str, Any]:
    """``key=value`` strings to env kwargs; values are read as YAML (``yaw=true``,
    ``pull_range=[0.03, 0.2]``, ``fidelity=full``)."""
    out: dict[str, Any] = {}
    for pair in pairs:
        key, sep, raw = pair.partition("=")
        if not sep or not key.strip():
            raise ValueError(f"--env-kwargs expects key=value, got {pair!r}")
        out[key.strip()] = yaml.safe_load(raw)
    return out


# ---------------------------------------------------------------------- environments
class FixedTargets(gym.Wrapper):
    """Resets cycle through a fixed list of targets; each step's miss (m, None for a failed
    launch) is kept, and ``info["is_success"]`` is the env's hit, which ``EvalCallback`` logs
    as ``eval/success_rate``. An evaluation of ``len(targets)`` episodes sees every target
    once, whichever target it starts at."""

    def __init__(self, env: gym.Env, targets: Sequence[np.ndarray]) -> None:
        super().__init__(env)
        self.targets = [np.asarray(t, float) for t in targets]
        self._next = 0
        self._misses: list[float | None] = []

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        target = self.targets[self._next % len(self.targets)]
        self._next += 1
        return self.env.reset(seed=seed, options={**(options or {}), "target": target})

    def step(self, action: np.ndarray):
        obs, reward, terminated, truncated, info = self.env.step(action)
        self._misses.append(info.get("miss_distance"))
        info["is_success"] = info["hit"]
        return obs, reward, terminated, truncated, info

    def pop_misses(self) -> list[float | None]:
        """The misses since the last call, oldest first."""
        misses, self._misses = self._misses, []
        return misses


def eval_targets(env_id: str, env_kwargs: Mapping[str, Any], n: int, seed: int) -> list:
    """``n`` targets drawn by the env's own distribution after ``reset(seed=seed)`` (m)."""
    env = gym.make(env_id, **env_kwargs)
    targets = [env.reset(seed=seed)[1]["target"]]
    targets += [env.reset()[1]["target"] for _ in range(n - 1)]
    env.close()
    return targets


def _make_vec_env(
    env_id: str, env_kwargs: Mapping[str, Any], n_envs: int, targets: Sequence | None = None
) -> VecEnv:
    def make() -> gym.Env:
        env = gym.make(env_id, **env_kwargs)
        return Monitor(env if targets is None else FixedTargets(env, targets))

    return DummyVecEnv([make] * n_envs)


# ---------------------------------------------------------------------- learning curve
class MissEvalCallback(EvalCallback):
    """``EvalCallback`` that also writes the miss distances of each evaluation to a CSV file
    (``CURVE_FIELDS``) and to the logger (``eval/median_miss`` etc., m), against env steps and
    the training wall time (s) with the time spent evaluating left out."""

    def __init__(
        self,
        eval_env: VecEnv,
        *,
        curve_path: Path,
        hit_radius: float,
        wall_offset: float,
        max_wall_s: float | None = None,
        **kwargs: Any,
    ) -> None:
        super().__init__(eval_env, **kwargs)
        self.max_wall_s = max_wall_s
        self.curve_path = curve_path
        self.hit_radius = hit_radius
        self.wall_offset = wall_offset
        self._started = 0.0
        self._eval_time = 0.0

    def _on_training_start(self) -> None:
        self._started = time.perf_counter()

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
        row = _curve_row(self.num_timesteps, wall, misses, self.hit_radius)
        for key in ("median_miss", "p95_miss", "hit_rate"):
            self.logger.record(f"eval/{key}", row[key])
        _append_row(self.curve_path, row)
        return keep_going


def _curve_row(
    timesteps: int, wall: float, misses: Sequence[float | None], radius: float
) -> dict[str, float]:
    """Statistics of one evaluation; a failed launch counts as an infinite miss (it sorts
    above every completed one, so medians and percentiles stay defined while failures are
    fewer than the share above them)."""
    values = np.array([math.inf if m is None else m for m in misses])
    return {
        "timesteps": timesteps,
        "wall_s": round(wall, 3),
        "median_miss": float(np.median(values)),
        "p95_miss": float(np.percentile(values, 95, method="higher")),
        "mean_miss": float(np.mean(values)),
        "hit_rate": float(np.mean(values <= radius)),
        "failures": int(np.sum(np.isinf(values))),
    }


def _append_row(path: Path, row: Mapping[str, float]) -> None:
    new = not path.exists()
    with open(path, "a", newline="") as stream:
        writer = csv.DictWriter(stream, fieldnames=CURVE_FIELDS)
        if new:
            writer.writeheader()
        writer.writerow(row)


def read_curve(path: Path) -> list[dict[str, float]]:
    """The rows of a ``learning_curve.csv`` as floats (none if it does not exist yet)."""
    if not path.exists():
        return []
    with open(path, newline="") as stream:
        return [{k: float(v) for k, v in row.items()} for row in csv.DictReader(stream)]


def _truncate_curve(path: Path, timesteps: int) -> float:
    """Drop the rows after ``timesteps`` (evaluations a resumed run repeats); return the
    training wall time (s) of the last row kept, 0 without one."""
    if not path.exists():
        return 0.0
    rows = [r for r in read_curve(path) if r["timesteps"] <= timesteps]
    path.unlink()
    for row in rows:
        _append_row(
            path, {**row, "timesteps": int(row["timesteps"]), "failures": int(row["failures"])}
        )
    return rows[-1]["wall_s"] if rows else 0.0


def _restore_evaluations(callback: EvalCallback, path: Path, timesteps: int) -> None:
    """Give a resumed ``EvalCallback`` the record (and best reward) up to ``timesteps``."""
    if not path.exists():
        return
    data = np.load(path)
    keep = data["timesteps"] <= timesteps
    callback.evaluations_timesteps = data["timesteps"][keep].tolist()
    callback.evaluations_results = data["results"][keep].tolist()
    callback.evaluations_length = data["ep_lengths"][keep].tolist()
    if "successes" in data:
        callback.evaluations_successes = data["successes"][keep].tolist()
    if callback.evaluations_results:
        callback.best_mean_reward = float(np.max(np.mean(data["results"][keep], axis=1)))


# ---------------------------------------------------------------------- training
@dataclass
class TrainConfig:
    """One training run.

    Attributes:
        algo: ``"ppo"``, ``"sac"`` or ``"td3"``.
        out: run directory.
        timesteps: total env steps (each one full simulation); None takes ``n_timesteps``
            from the hyperparameters.
        env_id: Gymnasium id, e.g. ``"YCatapult-v0"`` (``catapult_env`` is imported first).
        env_kwargs: passed to ``gymnasium.make`` (training and evaluation envs alike).
        seed: seeds the algorithm and the training env; ``seed + 1`` draws the eval targets.
        resume: continue from the last checkpoint in ``out/checkpoints``.
        eval_freq: env steps between evaluations.
        n_eval_targets: targets of every evaluation (one launch each).
        checkpoint_freq: env steps between checkpoints (a multiple of ``eval_freq`` keeps the
            resumed learning curve's wall time exact).
        max_wall_s: stop once training has taken this long (s, evaluations excluded); None
            runs all ``timesteps``.
        hyperparams: a YAML file instead of ``agents/hyperparams/{algo}.yml``.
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
    eval_freq: int = 1000
    n_eval_targets: int = 50
    checkpoint_freq: int = 5000
    max_wall_s: float | None = None
    hyperparams: Path | None = None
    progress_bar: bool = True
    verbose: int = 0

    def __post_init__(self) -> None:
        self.algo = _check_algo(self.algo)
        self.out = Path(self.out)
        for name in ("eval_freq", "n_eval_targets", "checkpoint_freq"):
            check_int_at_least(name, getattr(self, name), 1)
        if self.timesteps is not None:
            check_int_at_least("timesteps", self.timesteps, 1)
        if self.max_wall_s is not None:
            check_positive("max_wall_s", self.max_wall_s)


@dataclass
class TrainResult:
    """What a run produced: the model path, its cost and the last evaluation."""

    model_path: Path
    timesteps: int
    wall_time: float
    simulations: int
    last_eval: dict[str, float] | None


def train(config: TrainConfig) -> TrainResult:
    """Train ``config.algo`` and write the run directory (module docstring); return where
    the model went and what it cost."""
    import torch

    import catapult_env  # noqa: F401  (registers the env ids)

    torch.set_num_threads(1)  # small networks: a second thread only competes with the env
    entry = load_hyperparams(config.algo, config.env_id, config.hyperparams)
    total = int(config.timesteps or entry["n_timesteps"])
    out = config.out
    out.mkdir(parents=True, exist_ok=True)
    checkpoint = _last_checkpoint(out / "checkpoints", config.algo) if config.resume else None
    if config.resume and checkpoint is None:
        folder = out / "checkpoints"
        raise ValueError(f"resume: no checkpoint {config.algo}_*_steps.zip in {folder}")
    done = 0 if checkpoint is None else checkpoint[1]
    if checkpoint is None:
        for stale in ("learning_curve.csv", "evaluations.npz"):
            (out / stale).unlink(missing_ok=True)

    n_envs = int(entry.get("n_envs", 1))
    env = _make_vec_env(config.env_id, config.env_kwargs, n_envs)
    env.seed(config.seed + done)  # a resumed run draws targets it has not seen
    targets = eval_targets(config.env_id, config.env_kwargs, config.n_eval_targets, config.seed + 1)
    eval_env = _make_vec_env(config.env_id, config.env_kwargs, 1, targets)
    norm = _normalize_kwargs(entry.get("normalize", False))
    if norm is not None:
        env = _vecnormalize(env, norm, checkpoint, config.algo, out)
        norm_obs = norm.get("norm_obs", True)  # as in training; statistics synced at each eval
        eval_env = VecNormalize(eval_env, training=False, norm_obs=norm_obs, norm_reward=False)

    model = _build_model(config, entry, env, checkpoint, out)
    wall_offset = _truncate_curve(out / "learning_curve.csv", done)
    callback = MissEvalCallback(
        eval_env,
        curve_path=out / "learning_curve.csv",
        hit_radius=float(eval_env.get_attr("hit_radius")[0]),
        wall_offset=wall_offset,
        max_wall_s=config.max_wall_s,
        verbose=config.verbose,
        n_eval_episodes=len(targets),
        eval_freq=max(config.eval_freq // n_envs, 1),
        log_path=str(out),
        best_model_save_path=str(out),
        deterministic=True,
    )
    _restore_evaluations(callback, out / "evaluations.npz", done)
    checkpoints = CheckpointCallback(
        save_freq=max(config.checkpoint_freq // n_envs, 1),
        save_path=str(out / "checkpoints"),
        name_prefix=config.algo,
        save_replay_buffer=True,
        save_vecnormalize=True,
    )
    try:
        model.learn(
            total_timesteps=max(total - done, 0),
            callback=[checkpoints, callback],
            tb_log_name=config.algo,
            reset_num_timesteps=checkpoint is None,
            progress_bar=config.progress_bar,
        )
    except KeyboardInterrupt:
        saved = _save_checkpoint(model, out / "checkpoints", config.algo, norm is not None)
        raise TrainingInterrupted(saved, int(model.num_timesteps)) from None
    model_path = out / f"{config.algo}.zip"
    model.save(model_path)
    if norm is not None:
        model.get_vec_normalize_env().save(str(out / "vecnormalize.pkl"))
    wall = callback.train_wall_time()
    curve = read_curve(out / "learning_curve.csv")
    result = TrainResult(
        model_path,
        int(model.num_timesteps),
        wall,
        int(model.num_timesteps),
        curve[-1] if curve else None,
    )
    _write_card(out / "card.json", config, entry, result)
    return result


class TrainingInterrupted(KeyboardInterrupt):
    """Training stopped by Ctrl-C, after saving a checkpoint that ``resume=True`` continues.

    Attributes:
        checkpoint: the saved model (``checkpoints/ALGO_N_steps.zip``, beside its replay buffer
            and VecNormalize statistics where the run has them). timesteps: N, the env steps
            done.
    """

    def __init__(self, checkpoint: Path, timesteps: int) -> None:
        super().__init__(f"training interrupted after {timesteps} env steps; saved {checkpoint}")
        self.checkpoint = checkpoint
        self.timesteps = timesteps


def _save_checkpoint(model: BaseAlgorithm, folder: Path, algo: str, normalized: bool) -> Path:
    """Save the model, its replay buffer and VecNormalize statistics as ``CheckpointCallback``
    names them, at the steps done, so that :func:`train` resumes from them."""
    folder.mkdir(parents=True, exist_ok=True)
    steps = int(model.num_timesteps)
    path = folder / f"{algo}_{steps}_steps.zip"
    model.save(path)
    if getattr(model, "replay_buffer", None) is not None:
        model.save_replay_buffer(folder / f"{algo}_replay_buffer_{steps}_steps.pkl")  # type: ignore[attr-defined]
    if normalized:
        model.get_vec_normalize_env().save(str(folder / f"{algo}_vecnormalize_{steps}_steps.pkl"))
    return path


def _check_algo(algo: str) -> str:
    if algo not in ALGOS:
        raise ValueError(f"algo must be one of {sorted(ALGOS)}, got {algo!r}")
    return algo


def _last_checkpoint(folder: Path, algo: str) -> tuple[Path, int] | None:
    """The checkpoint with the most steps, and that number."""
    found = []
    for path in folder.glob(f"{algo}_*_steps.zip"):
        match = re.fullmatch(rf"{algo}_(\d+)_steps\.zip", path.name)
        if match:
            found.append((int(match.group(1)), path))
    if not found:
        return None
    steps, path = max(found)
    return path, steps


def _vecnormalize(
    env: VecEnv, kwargs: dict[str, Any], checkpoint: tuple[Path, int] | None, algo: str, out: Path
) -> VecNormalize:
    if checkpoint is not None:
        stats = out / "checkpoints" / f"{algo}_vecnormalize_{checkpoint[1]}_steps.pkl"
        if stats.exists():
            return VecNormalize.load(str(stats), env)
    return VecNormalize(env, **kwargs)


def _build_model(
    config: TrainConfig,
    entry: Mapping[str, Any],
    env: VecEnv,
    checkpoint: tuple[Path, int] | None,
    out: Path,
) -> BaseAlgorithm:
    """A new model from the hyperparameters, or the checkpoint (with its replay buffer)."""
    cls = ALGOS[config.algo]
    tensorboard = str(out / "tb")
    if checkpoint is None:
        return cls(
            entry.get("policy", "MlpPolicy"),
            env,
            seed=config.seed,
            tensorboard_log=tensorboard,
            verbose=config.verbose,
            device="cpu",
            **_algo_kwargs(entry, env.action_space.shape[0]),
        )
    path, steps = checkpoint
    model = cls.load(path, env=env, device="cpu", tensorboard_log=tensorboard)
    buffer = path.parent / f"{config.algo}_replay_buffer_{steps}_steps.pkl"
    if hasattr(model, "replay_buffer") and buffer.exists():
        model.load_replay_buffer(buffer)  # type: ignore[attr-defined]  # off-policy only
    return model


def _write_card(
    path: Path, config: TrainConfig, entry: Mapping[str, Any], result: TrainResult
) -> None:
    """The run's record: what was trained, how, what it cost (training simulations, and the
    evaluations' apart), its best evaluation and the command that redoes it (the steps it ran,
    so a run stopped by ``max_wall_s`` is redone step for step)."""
    command = ["catapult", "train", "--algo", config.algo, "--timesteps", str(result.timesteps)]
    command += ["--out", str(config.out), "--seed", str(config.seed), "--env-id", config.env_id]
    command += ["--eval-freq", str(config.eval_freq), "--eval-targets", str(config.n_eval_targets)]
    command += ["--checkpoint-freq", str(config.checkpoint_freq)]
    if config.hyperparams is not None:
        command += ["--hyperparams", str(config.hyperparams)]
    if config.env_kwargs:
        command += ["--env-kwargs", *(f"{k}={json.dumps(v)}" for k, v in config.env_kwargs.items())]
    rows = read_curve(config.out / "learning_curve.csv")
    card = {
        "algo": config.algo,
        "env_id": config.env_id,
        "env_kwargs": config.env_kwargs,
        "seed": config.seed,
        "timesteps": result.timesteps,
        "simulations": result.simulations,
        "wall_time_s": round(result.wall_time, 1),
        "hyperparams": dict(entry),
        "eval": {
            "targets": config.n_eval_targets,
            "every": config.eval_freq,
            "simulations": config.n_eval_targets * len(rows),
            "best": _best_row(config.out / "evaluations.npz", rows),
            "last": result.last_eval,
        },
        "command": " ".join(command),
        "versions": _versions(),
    }
    path.write_text(json.dumps(card, indent=2, default=str) + "\n")


def _best_row(evaluations: Path, rows: Sequence[dict[str, float]]) -> dict[str, float] | None:
    """The learning-curve row of ``best_model.zip``: the first evaluation with the best mean
    reward (``EvalCallback`` saves on a strict improvement)."""
    if not rows or not evaluations.exists():
        return None
    data = np.load(evaluations)
    best = int(data["timesteps"][int(np.argmax(data["results"].mean(axis=1)))])
    return next((r for r in rows if int(r["timesteps"]) == best), None)


def _versions() -> dict[str, str]:
    import stable_baselines3
    import torch

    return {
        "python": sys.version.split()[0],
        "stable_baselines3": stable_baselines3.__version__,
        "torch": torch.__version__,
        "gymnasium": gym.__version__,
    }


# ---------------------------------------------------------------------- the solver
class PolicySolver(InverseSolver):
    """A trained policy as an inverse solver: the action for a target is the deterministic
    prediction for the env's observation of that target, mapped to physical units; the only
    simulation is the check the base class makes.

    With domain randomisation the observed scene parameters are set to the nominal ones
    (normalised value 0), the scene an :class:`AimProblem` from the env poses.
    """

    name = "policy"

    def __init__(
        self,
        model: BaseAlgorithm,
        env: gym.Env,
        vecnormalize: VecNormalize | None = None,
        name: str | None = None,
    ) -> None:
        self.model = model
        self.env = env
        self.vecnormalize = vecnormalize
        if name is not None:
            self.name = name

    @classmethod
    def load(
        cls,
        path: str | Path,
        *,
        algo: str | None = None,
        env_id: str | None = None,
        env_kwargs: Mapping[str, Any] | None = None,
    ) -> PolicySolver:
        """Load a model zip; ``algo``, ``env_id`` and ``env_kwargs`` default to those of the
        card beside it (``NAME.json`` or the run directory's ``card.json``), and VecNormalize
        statistics are read from ``NAME_vecnormalize.pkl`` or the run's ``vecnormalize.pkl``."""
        import catapult_env  # noqa: F401  (registers the env ids)

        path = Path(path)
        if not path.is_file():
            raise ValueError(f"no policy model {path}: give the path of a saved model (.zip)")
        card = _find_card(path)
        algo = _check_algo(algo or card.get("algo", ""))
        env_id = env_id or card.get("env_id", "YCatapult-v0")
        kwargs = dict(card.get("env_kwargs", {}) if env_kwargs is None else env_kwargs)
        env = gym.make(env_id, **kwargs)
        model = ALGOS[algo].load(path, device="cpu")
        stats = next(
            (
                p
                for p in (
                    path.with_name(f"{path.stem}_vecnormalize.pkl"),
                    path.parent / "vecnormalize.pkl",
                )
                if p.exists()
            ),
            None,
        )
        norm = None
        if stats is not None:
            norm = VecNormalize.load(str(stats), DummyVecEnv([lambda: gym.make(env_id, **kwargs)]))
            norm.training = False
        return cls(model, env, norm, name=f"policy_{algo}")

    @classmethod
    def shipped(cls) -> PolicySolver:
        """The policy shipped in ``agents/policies``."""
        return cls.load(SHIPPED_POLICY)

    def policy_guess(self, target: Any) -> dict[str, float]:
        """The policy's physical action (m, rad, by component name) for ``target`` ((x,) or
        (x, y), m), without simulating: a starting point for a local solver."""
        obs, _ = self.env.reset(options={"target": np.atleast_1d(np.asarray(target, float))})
        base: Any = self.env.unwrapped  # a CatapultEnv
        if base.domain_randomization:
            obs[len(obs) - len(base.randomized) :] = 0.0
        if self.vecnormalize is not None:
            obs = self.vecnormalize.normalize_obs(obs)
        action, _ = self.model.predict(obs, deterministic=True)
        return base.physical_action(np.clip(action, -1.0, 1.0))

    def _solve(self, problem: AimProblem, target: np.ndarray, launcher: Launcher) -> Found:
        self._check_problem(problem)
        if not problem.in_reach(target):
            return Found(
                None,
                converged=False,
                reachable=False,
                message=f"target outside the reachable set {problem.downrange} m",
            )
        return Found(
            problem.clip(self.policy_guess(target)), converged=True, message="policy prediction"
        )

    def _check_problem(self, problem: AimProblem) -> None:
        base: Any = self.env.unwrapped  # a CatapultEnv
        bounds = base.bounds
        same = list(bounds) == list(problem.bounds) and all(
            np.allclose(bounds[k], problem.bounds[k]) for k in bounds
        )
        if not same:
            raise ValueError(
                f"the policy was trained on action bounds {bounds}, the problem "
                f"has {dict(problem.bounds)}: build the problem from the same env"
            )


def _find_card(path: Path) -> dict[str, Any]:
    for card in (path.with_suffix(".json"), path.parent / "card.json"):
        if card.exists():
            return json.loads(card.read_text())
    return {}


# ---------------------------------------------------------------------- plots
def plot_learning_curves(runs: Mapping[str, Path], out: Path) -> list[Path]:
    """Median miss (m, log scale; shaded to the 95th percentile) of each run's
    ``learning_curve.csv`` against env steps and training wall time:
    ``out/rl_learning_steps.png``, ``out/rl_learning_time.png`` and the rows of all runs in
    ``out/rl_learning.csv`` (column ``algo``)."""
    with requires_extra("plot"):
        import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out.mkdir(parents=True, exist_ok=True)
    curves = {label: read_curve(Path(p) / "learning_curve.csv") for label, p in runs.items()}
    written = []
    for axis, name, xlabel in (
        ("timesteps", "steps", "env steps (full simulations)"),
        ("wall_s", "time", "training wall time (s)"),
    ):
        fig, ax = plt.subplots(figsize=(6.4, 4.2))
        for label, rows in curves.items():
            x = [r[axis] for r in rows]
            (line,) = ax.plot(x, [r["median_miss"] for r in rows], label=f"{label} median")
            ax.fill_between(
                x,
                [r["median_miss"] for r in rows],
                [r["p95_miss"] for r in rows],
                color=line.get_color(),
                alpha=0.15,
                lw=0,
            )
        ax.axhline(0.1, color="k", ls=":", lw=1, label="10 cm")
        ax.set_yscale("log")
        ax.set_xlabel(xlabel)
        ax.set_ylabel("miss on the evaluation targets (m)")
        ax.set_title("YCatapult-v0: median (line) to 95th percentile (band)")
        ax.legend(fontsize=8)
        fig.tight_layout()
        path = out / f"rl_learning_{name}.png"
        fig.savefig(path, dpi=110)
        plt.close(fig)
        written.append(path)
    table = out / "rl_learning.csv"
    with open(table, "w", newline="") as stream:
        writer = csv.DictWriter(stream, fieldnames=("algo", *CURVE_FIELDS))
        writer.writeheader()
        for label, rows in curves.items():
            writer.writerows({"algo": label, **r} for r in rows)
    return [*written, table]


def score_policy(
    path: str | Path, n_targets: int, seed: int, refine: str | None = None
) -> dict[str, float]:
    """Aim a saved policy through :class:`PolicySolver` at ``n_targets`` targets drawn by its
    (full-fidelity) env after ``reset(seed=seed)``: median and 95th-percentile miss (m; a
    failed launch counts as infinite), hit rate, simulations and wall time (s) per target.
    ``refine="exact"`` or ``"fd"``: the hybrid, the policy's action as the start of
    :class:`agents.classical.NewtonSolver` with those derivatives (to a 1 mm miss)."""
    policy = PolicySolver.load(path)
    solver: InverseSolver = policy
    if refine is not None:
        from agents.classical import NewtonSolver

        solver = NewtonSolver(refine, initial=policy.policy_guess, tolerance=1e-3)
    kwargs = dict(_find_card(Path(path)).get("env_kwargs", {}))
    for name in ("fidelity", "launch_map_points", "launch_map_file"):
        kwargs.pop(name, None)
    env_id = policy.env.spec.id if policy.env.spec else "YCatapult-v0"
    problem = AimProblem.from_env(gym.make(env_id, **kwargs))
    targets = eval_targets(env_id, kwargs, n_targets, seed)
    solutions = [solver.solve(problem, t if problem.lateral else t[:1]) for t in targets]
    misses = np.array([math.inf if s.miss is None else s.miss for s in solutions])
    return {
        "median_miss": float(np.median(misses)),
        "p95_miss": float(np.percentile(misses, 95, method="higher")),
        "hit_rate": float(np.mean(misses <= problem.hit_radius)),
        "simulations": float(np.mean([s.simulations for s in solutions])),
        "wall_s": float(np.mean([s.wall_time for s in solutions])),
    }


def _main(argv: Sequence[str] | None = None) -> int:
    """``python -m agents.rl plot LABEL=DIR ... --out DIR``: the learning-curve figures;
    ``python -m agents.rl score MODEL.zip ... [--targets N] [--seed S] [--refine exact|fd]``:
    a markdown table of each policy (or hybrid) aimed at held-out targets on the full
    simulator."""
    import argparse

    parser = argparse.ArgumentParser(prog="python -m agents.rl")
    sub = parser.add_subparsers(dest="command", required=True)
    plot = sub.add_parser("plot", help="plot learning curves of run directories")
    plot.add_argument("runs", nargs="+", metavar="LABEL=DIR")
    plot.add_argument("--out", default="docs/figures")
    score = sub.add_parser("score", help="aim saved policies at held-out targets")
    score.add_argument("models", nargs="+", metavar="MODEL.zip")
    score.add_argument("--targets", type=int, default=200)
    score.add_argument("--seed", type=int, default=12345)
    score.add_argument("--refine", choices=["exact", "fd"], help="hybrid: Newton from the policy")
    args = parser.parse_args(argv)
    if args.command == "plot":
        runs = dict(item.split("=", 1) for item in args.runs)
        for path in plot_learning_curves({k: Path(v) for k, v in runs.items()}, Path(args.out)):
            print(path)
        return 0
    print("| policy | median miss (m) | p95 miss (m) | hit rate | simulations | wall (s) |")
    print("|---|---|---|---|---|---|")
    for model in args.models:
        r = score_policy(model, args.targets, args.seed, args.refine)
        label = model if args.refine is None else f"{model} + newton_{args.refine}"
        print(
            f"| {label} | {r['median_miss']:.3g} | {r['p95_miss']:.3g} | {r['hit_rate']:.2f} "
            f"| {r['simulations']:.0f} | {r['wall_s']:.3f} |"
        )
    return 0


if __name__ == "__main__":
    sys.exit(_main())
