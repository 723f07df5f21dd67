"""A trained Stable-Baselines3 policy as an inverse solver.

:class:`PolicySolver` is the :class:`~agents.base.InverseSolver` of a saved model: one deterministic
prediction and the checking simulation per target. :meth:`PolicySolver.policy_guess` gives the
policy's action as the starting point of another solver. :class:`MultiShotPolicySolver` plays a
policy trained on the multi-shot env (``YCatapultMultiShot-v0``) shot by shot, and
:class:`ResidualPolicySolver` one trained to correct a classical solver's shots
(``YCatapultMultiShotResidual-v0``). :func:`load_policy` reads a model with its env and statistics.
:func:`score_policy` aims a saved policy at held-out targets; ``python -m agents.policy_solver
MODEL.zip ... [--targets N] [--seed S] [--refine exact|fd]`` prints it as a markdown table.
"""

from __future__ import annotations

import json
import math
import re
import sys
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from agents.base import AimProblem, Found, InverseSolver, Launcher
from agents.multishot import MultiShotSolver, ShotHistory, history_observation
from physics.extras import requires_extra

with requires_extra("rl"):
    import gymnasium as gym
    import yaml
    from sb3_contrib import TQC, RecurrentPPO
    from stable_baselines3 import PPO, SAC, TD3
    from stable_baselines3.common.base_class import BaseAlgorithm
    from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

    from agents.residual import find_residual, make_base, propose

__all__ = [
    "ALGOS",
    "SHIPPED_MULTISHOT_POLICY",
    "SHIPPED_POLICY",
    "SHIPPED_RESIDUAL_POLICY",
    "LoadedPolicy",
    "MultiShotPolicySolver",
    "PolicySolver",
    "ResidualPolicySolver",
    "eval_targets",
    "load_policy",
    "score_policy",
]

ALGOS: dict[str, type[BaseAlgorithm]] = {
    "ppo": PPO,
    "ppo_lstm": RecurrentPPO,
    "sac": SAC,
    "td3": TD3,
    "tqc": TQC,
}
SHIPPED_POLICY = Path(__file__).parent / "policies" / "ycatapult_tqc.zip"
SHIPPED_MULTISHOT_POLICY = Path(__file__).parent / "policies" / "ycatapult_multishot.zip"
SHIPPED_RESIDUAL_POLICY = Path(__file__).parent / "policies" / "ycatapult_residual.zip"


def check_algo(algo: str) -> str:
    """``algo`` if it names one of :data:`ALGOS`, else a ValueError naming them."""
    if algo not in ALGOS:
        raise ValueError(f"algo must be one of {sorted(ALGOS)}, got {algo!r}")
    return algo


def eval_targets(env_id: str, env_kwargs: Mapping[str, Any], n: int, seed: int) -> list:
    """``n`` targets drawn by the env's own distribution after ``reset(seed=seed)`` (m)."""
    env = gym.make(env_id, **env_kwargs)
    targets = [env.reset(seed=seed)[1]["target"]]
    targets += [env.reset()[1]["target"] for _ in range(n - 1)]
    env.close()
    return targets


def find_card(path: Path) -> dict[str, Any]:
    """The record of the model ``path``: ``NAME.json`` beside it (a shipped policy), the run
    directory's ``card.json`` (:func:`agents.training.train`), or the ``algo``, ``env_id`` and
    ``env_kwargs`` of rl-zoo3's ``ENV_ID/args.yml`` there (``python -m rl_zoo3.train``);
    empty if none exists."""
    for card in (path.with_suffix(".json"), path.parent / "card.json"):
        if card.exists():
            return json.loads(card.read_text())
    for args in sorted(path.parent.glob("*/args.yml")):
        data = yaml.load(args.read_text(), Loader=_ZooArgsLoader)
        if data.get("env") == args.parent.name:
            kwargs = data.get("env_kwargs") or {}
            return {"algo": data["algo"], "env_id": data["env"], "env_kwargs": kwargs}
    return {}


class _ZooArgsLoader(yaml.SafeLoader):
    """The safe loader, plus the one Python tag of rl-zoo3's ``args.yml`` (an OrderedDict of
    the arguments, read as a dict)."""


_ZooArgsLoader.add_constructor(
    "tag:yaml.org,2002:python/object/apply:collections.OrderedDict",
    lambda loader, node: dict(loader.construct_sequence(node, deep=True)[0]),
)


@dataclass(frozen=True)
class LoadedPolicy:
    """A saved model with what it needs to act: the env of its card (observations and the
    action map), its VecNormalize statistics if it has some, and its algorithm's key."""

    model: BaseAlgorithm
    env: gym.Env
    vecnormalize: VecNormalize | None
    algo: str


def load_policy(
    path: str | Path,
    *,
    algo: str | None = None,
    env_id: str | None = None,
    env_kwargs: Mapping[str, Any] | None = None,
) -> LoadedPolicy:
    """Load a model zip; ``algo``, ``env_id`` and ``env_kwargs`` default to those of its card
    (:func:`find_card`). VecNormalize statistics are read from those of a checkpoint
    (``rl_model_vecnormalize_N_steps.pkl`` beside ``rl_model_N_steps.zip``), from
    ``NAME_vecnormalize.pkl`` beside it or from the run directory's ``ENV_ID/vecnormalize.pkl``
    (where rl-zoo3 keeps them). ValueError if ``path`` is not a file or the algorithm is
    unknown."""
    import catapult_env  # noqa: F401  (registers the env ids)

    path = Path(path)
    if not path.is_file():
        raise ValueError(f"no policy model {path}: give the path of a saved model (.zip)")
    card = find_card(path)
    algo = check_algo(algo or card.get("algo", ""))
    env_id = env_id or card.get("env_id", "YCatapult-v0")
    kwargs = dict(card.get("env_kwargs", {}) if env_kwargs is None else env_kwargs)
    env = gym.make(env_id, **kwargs)
    model = ALGOS[algo].load(path, device="cpu")
    candidates = [
        path.with_name(f"{path.stem}_vecnormalize.pkl"),
        path.parent / env_id / "vecnormalize.pkl",
    ]
    checkpoint = re.fullmatch(r"(.+)_(\d+)_steps", path.stem)
    if checkpoint is not None:  # a checkpoint's own statistics come first
        prefix, steps = checkpoint.groups()
        candidates.insert(0, path.with_name(f"{prefix}_vecnormalize_{steps}_steps.pkl"))
    stats = next((p for p in candidates if p.exists()), None)
    norm = None
    if stats is not None:
        norm = VecNormalize.load(str(stats), DummyVecEnv([lambda: gym.make(env_id, **kwargs)]))
        norm.training = False
    return LoadedPolicy(model, env, norm, algo)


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
        """Load a model zip (:func:`load_policy`). A policy trained on the multi-shot env
        (``YCatapultMultiShot-v0``) solves as its first shot, with no shot fired before."""
        loaded = load_policy(path, algo=algo, env_id=env_id, env_kwargs=env_kwargs)
        if find_residual(loaded.env) is not None:
            raise ValueError(
                f"{path} corrects a base solver's shots (YCatapultMultiShotResidual-v0): play "
                "it with MultiShotPolicySolver.load, which runs its base"
            )
        return cls(loaded.model, loaded.env, loaded.vecnormalize, name=f"policy_{loaded.algo}")

    @classmethod
    def shipped(cls) -> PolicySolver:
        """The policy shipped in ``agents/policies``."""
        return cls.load(SHIPPED_POLICY)

    def policy_guess(self, target: Any) -> dict[str, float]:
        """The policy's physical action (m, rad, by component name) for ``target`` ((x,) or
        (x, y), m), without simulating: a starting point for a local solver."""
        obs, _ = self.env.reset(options={"target": np.atleast_1d(np.asarray(target, float))})
        base: Any = self.env.unwrapped  # the catapult env under its wrappers
        if base.domain_randomization:
            obs[len(obs) - len(base.randomized) :] = 0.0
        return _physical_prediction(self.model, base, self.vecnormalize, obs)[0]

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
        check_same_bounds(self.env, problem)


def _physical_prediction(
    model: BaseAlgorithm,
    base: Any,
    vecnormalize: VecNormalize | None,
    obs: Any,
    state: Any = None,
    episode_start: np.ndarray | None = None,
) -> tuple[dict[str, float], Any]:
    """The deterministic action for ``obs`` (:func:`_prediction`) mapped by the unwrapped env
    ``base`` to physical units (m, rad), and the policy's next recurrent state."""
    action, state = _prediction(model, vecnormalize, obs, state, episode_start)
    return base.physical_action(action), state


def _prediction(
    model: BaseAlgorithm,
    vecnormalize: VecNormalize | None,
    obs: Any,
    state: Any = None,
    episode_start: np.ndarray | None = None,
) -> tuple[np.ndarray, Any]:
    """The deterministic action for ``obs`` (normalised by ``vecnormalize`` if given), clipped
    to [-1, 1], and the policy's next recurrent state (None for a feed-forward policy)."""
    if vecnormalize is not None:
        obs = vecnormalize.normalize_obs(obs)
    action, state = model.predict(obs, state=state, episode_start=episode_start, deterministic=True)
    return np.clip(action, -1.0, 1.0), state


def check_same_bounds(env: gym.Env, problem: AimProblem) -> None:
    """ValueError unless ``problem`` has the action bounds the policy's ``env`` trained on."""
    bounds = env.unwrapped.bounds  # type: ignore[attr-defined]
    same = list(bounds) == list(problem.bounds) and all(
        np.allclose(bounds[k], problem.bounds[k]) for k in bounds
    )
    if not same:
        raise ValueError(
            f"the policy was trained on action bounds {bounds}, the problem "
            f"has {dict(problem.bounds)}: build the problem from the same env"
        )


class MultiShotPolicySolver(MultiShotSolver):
    """A policy trained on ``YCatapultMultiShot-v0`` as a multi-shot solver: each shot is the
    deterministic prediction for the observation the env gives after the shots so far,
    rebuilt from the target, the actions fired and their landings
    (:meth:`~catapult_env.multishot.YCatapultMultiShotEnv.observation_of`); a recurrent policy
    (RecurrentPPO) carries its LSTM state from shot to shot. It simulates nothing.

    Args:
        model: the trained model. env: the multi-shot env it trained on (its observation
        scales and action map; never stepped). vecnormalize: its observation statistics, if
        any. name: in reports.
    """

    name = "policy"

    def __init__(
        self,
        model: BaseAlgorithm,
        env: gym.Env,
        vecnormalize: VecNormalize | None = None,
        name: str | None = None,
    ) -> None:
        super().__init__()
        if not hasattr(env.unwrapped, "observation_of"):
            raise ValueError(
                f"a multi-shot policy needs the multi-shot env, got {env.unwrapped.spec}"
            )
        self.model = model
        self.env = env
        self.vecnormalize = vecnormalize
        if name is not None:
            self.name = name
        self._state: Any = None

    @classmethod
    def load(
        cls, path: str | Path, *, algo: str | None = None, name: str | None = None
    ) -> MultiShotPolicySolver:
        """Load a model zip trained on the multi-shot env (:func:`load_policy`), named
        ``policy_ALGO`` unless ``name`` is given; a :class:`ResidualPolicySolver`
        (``residual_ALGO``) for one trained on the residual env."""
        loaded = load_policy(path, algo=algo)
        solver = ResidualPolicySolver if find_residual(loaded.env) is not None else cls
        label = name or f"{solver.name}_{loaded.algo}"
        return solver(loaded.model, loaded.env, loaded.vecnormalize, name=label)

    @classmethod
    def shipped(cls) -> MultiShotPolicySolver:
        """The multi-shot policy shipped in ``agents/policies`` (its card beside it)."""
        return cls.load(SHIPPED_MULTISHOT_POLICY, name="policy_multishot")

    def _begin(self, target: np.ndarray) -> None:
        check_same_bounds(self.env, self._problem())
        self._state = None

    def _next_shot(self, history: ShotHistory) -> Mapping[str, float]:
        base: Any = self.env.unwrapped
        obs = history_observation(base, history)
        first = np.array([not history.shots])
        action, self._state = _physical_prediction(
            self.model, base, self.vecnormalize, obs, self._state, first
        )
        return action


class ResidualPolicySolver(MultiShotPolicySolver):
    """A policy trained on ``YCatapultMultiShotResidual-v0``
    (:class:`agents.residual.ResidualAimEnv`) as a multi-shot solver: each shot is its base
    solver's proposal (a base of its own, aiming the episode's problem) corrected by the
    deterministic residual the policy predicts for the residual env's observation. The base's
    simulations are the solver's.

    Args: as :class:`MultiShotPolicySolver`; ``env`` the residual env.
    """

    name = "residual"

    def __init__(
        self,
        model: BaseAlgorithm,
        env: gym.Env,
        vecnormalize: VecNormalize | None = None,
        name: str | None = None,
    ) -> None:
        super().__init__(model, env, vecnormalize, name)
        residual = find_residual(env)
        if residual is None:
            raise ValueError(f"a residual policy needs the residual env, got {env.spec}")
        self.residual = residual
        self.base = make_base(residual.base_name, residual.env)

    @classmethod
    def shipped(cls) -> ResidualPolicySolver:
        """The residual policy shipped in ``agents/policies`` (its card beside it)."""
        solver = cls.load(SHIPPED_RESIDUAL_POLICY, name="policy_residual")
        if not isinstance(solver, ResidualPolicySolver):
            raise ValueError(f"{SHIPPED_RESIDUAL_POLICY} was not trained on the residual env")
        return solver

    @property
    def simulations(self) -> int:
        return super().simulations + self.base.simulations

    def _begin(self, target: np.ndarray) -> None:
        super()._begin(target)
        self.base.begin(self._problem(), target)

    def _next_shot(self, history: ShotHistory) -> Mapping[str, float]:
        env: Any = self.env.unwrapped
        proposal, _ = propose(self.base, history, env)
        obs = self.residual.observation_of(history, proposal)
        first = np.array([not history.shots])
        residual, self._state = _prediction(self.model, self.vecnormalize, obs, self._state, first)
        return env.physical_action(self.residual.fired(proposal, residual))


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
    kwargs = dict(find_card(Path(path)).get("env_kwargs", {}))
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
    """``python -m agents.policy_solver MODEL.zip ... [--targets N] [--seed S]
    [--refine exact|fd]``: a markdown table of each policy (or hybrid) aimed at held-out
    targets on the full simulator."""
    import argparse

    parser = argparse.ArgumentParser(
        prog="python -m agents.policy_solver", description="aim saved policies at held-out targets"
    )
    parser.add_argument("models", nargs="+", metavar="MODEL.zip")
    parser.add_argument("--targets", type=int, default=200)
    parser.add_argument("--seed", type=int, default=12345)
    parser.add_argument("--refine", choices=["exact", "fd"], help="hybrid: Newton from the policy")
    args = parser.parse_args(argv)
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
