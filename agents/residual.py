"""Residual aiming: a policy that corrects a classical solver's shots (residual policy learning).

``YCatapultMultiShotResidual-v0`` (:class:`ResidualAimEnv`) is ``YCatapultMultiShot-v0`` with
a classical multi-shot solver in the loop. Before each shot the solver (the *base*, by default
:class:`~agents.multishot.AdjustFireSolver` ``"broyden"``: the nominal model's aim, then
Broyden's secant corrections) proposes an action from the target and the shots so far; the
agent sees it and answers with a correction, and the shot fired is

    ``fired = clip(base + residual_scale * residual, -1, 1)``

in the normalised action space of the multi-shot env (``residual`` in [-1, 1] per component).
A policy that answers zero shoots as the base does; learning can only add what the base lacks
(on the multi-shot task: how a miss tells a stiffer band from a heavier stone or a wind), and
starts from the base's hit rate instead of from nothing. This is residual policy learning
(Silver et al. 2018, "Residual Policy Learning"; Johannink et al. 2019, "Residual
Reinforcement Learning for Robot Control").

The base aims the env's nominal model, never the episode's hidden parameters, and every
simulation it makes is counted (``info["solver_simulations"]`` of each shot). Importing this
module registers the id; ``gymnasium.make("agents.residual:YCatapultMultiShotResidual-v0")``
imports it first.

Units: as ``YCatapultMultiShot-v0`` (m, rad).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from agents.base import AimProblem
from agents.calibration import CalibratingSolver
from agents.multishot import (
    AdjustFireSolver,
    MultiShotSolver,
    Shot,
    ShotHistory,
    history_observation,
    shot_of,
)
from physics.extras import requires_extra
from physics.validation import check_finite_array, check_range

with requires_extra("env"):
    import gymnasium as gym
    from gymnasium import spaces

    from catapult_env.multishot import LANDING_LIMIT, YCatapultMultiShotEnv

__all__ = [
    "BASES",
    "RESIDUAL_ENV_ID",
    "RESIDUAL_KWARGS",
    "ResidualAimEnv",
    "check_base",
    "find_residual",
    "make_base",
    "propose",
]

RESIDUAL_ENV_ID = "YCatapultMultiShotResidual-v0"
RESIDUAL_KWARGS = ("base", "residual_scale")  # the arguments the multi-shot env does not take
MAX_RESIDUAL_SCALE = 2.0  # a residual of 1 moves a component across the whole range
MISS_SCALE = 10.0  # hit radii: the observed misses are (landing - target) / (10 hit_radius)

# The base solvers by name; each is built for the env (its priors, for the calibrating one).
BASES: dict[str, Callable[[gym.Env], MultiShotSolver]] = {
    "broyden": lambda env: AdjustFireSolver("broyden"),
    "aimpoint": lambda env: AdjustFireSolver("aimpoint"),
    "calibrate": CalibratingSolver.from_env,
}


def check_base(name: str) -> str:
    """``name`` if it is a key of :data:`BASES`, else a ValueError naming them."""
    if name not in BASES:
        raise ValueError(f"base must be one of {sorted(BASES)}, got {name!r}")
    return name


def make_base(name: str, env: gym.Env) -> MultiShotSolver:
    """The base solver ``name`` (a key of :data:`BASES`, else ValueError) for the multi-shot
    env ``env``."""
    return BASES[check_base(name)](env)


def propose(
    base: MultiShotSolver, history: ShotHistory, env: YCatapultMultiShotEnv
) -> tuple[np.ndarray, str | None]:
    """The base's proposal for the next shot in ``env``'s normalised actions, and None; if the
    base finds no action (RuntimeError), the last shot fired (the box's centre before any)
    and the reason."""
    try:
        return env.normalised_action(**base.next_shot(history)), None
    except RuntimeError as exc:
        fallback = history.shots[-1].action if history.shots else None
        action = fallback or env.physical_action(np.zeros(len(env.bounds)))
        return env.normalised_action(**action), str(exc)


def find_residual(env: gym.Env) -> ResidualAimEnv | None:
    """The :class:`ResidualAimEnv` among ``env``'s wrappers (``gymnasium.make`` adds its own
    around it), or None."""
    while isinstance(env, gym.Wrapper):
        if isinstance(env, ResidualAimEnv):
            return env
        env = env.env
    return None


class ResidualAimEnv(gym.Wrapper):
    """
    ## Description

    ``YCatapultMultiShot-v0`` (:class:`~catapult_env.multishot.YCatapultMultiShotEnv`, whose
    docstring describes the scene, the hidden parameters, the rewards and the episode's end)
    in which each shot is a base solver's proposal corrected by the agent (the module
    docstring). Rewards, termination, truncation and failed launches are the multi-shot env's.

    ## Action Space

    ``Box(-1, 1, (n,), float32)``, ``n`` as the multi-shot env's action (3 with yaw): the
    residual. The shot fired is ``clip(base + residual_scale * residual, -1, 1)`` in the
    multi-shot env's normalised actions; out-of-range residuals are clipped, NaN or inf raise
    ValueError.

    ## Observation Space

    ``Box(float32)``: the multi-shot env's observation (its docstring's table), then each shot
    slot's miss, ``(landing - target) / (10 hit_radius)`` in x and y (zeros for a slot not
    fired or a launch that failed; clipped to +-10), then the base's proposal for the next shot
    in normalised actions (``n`` entries in [-1, 1]; after the episode's last shot, the last
    proposal). The misses are in the multi-shot observation already (the landings and the
    target); given apart, on the scale of the hit, they are what a correction is made of.

    ## Info

    The multi-shot env's, plus ``base_action`` (the proposal, physical, m and rad),
    ``residual`` (clipped) and ``solver_simulations`` (the base's simulations for this shot's
    proposal). A base that finds no action proposes the last shot fired (the box's centre
    before any), with ``base_message`` saying why.

    ## Arguments

    * ``base``: a key of :data:`BASES`, default ``"broyden"``.
    * ``residual_scale``: in (0, 2], default 0.03 (a residual of 1 moves each component by 0.03
      of its half-range, about 4 mm of pull with the default ``pull_range``: enough to mend the
      Broyden step after one landing, too little for a poorly learnt residual to spoil the
      shots the base already has right).
    * everything else: the multi-shot env's arguments (``max_shots``, ``hit_radius``, priors,
      ``fidelity``, ...). The base aims a model of the same fidelity.
    """

    def __init__(
        self,
        render_mode: str | None = None,
        *,
        base: str = "broyden",
        residual_scale: float = 0.03,
        **kwargs: Any,
    ) -> None:
        scale = check_range(
            "residual_scale", residual_scale, 0.0, MAX_RESIDUAL_SCALE, lo_inclusive=False
        )
        check_base(base)  # both before the multi-shot env estimates its reach
        super().__init__(YCatapultMultiShotEnv(render_mode, **kwargs))
        self.residual_scale = scale
        self.base_name = base
        self.base = make_base(base, self.env)
        self.problem = AimProblem.from_env(self.env)
        n = self.action_space.shape[0]
        inner: Any = self.env.observation_space
        misses = np.full(2 * self.multishot.max_shots, LANDING_LIMIT, np.float32)
        self.observation_space = spaces.Box(
            np.concatenate([inner.low, -misses, -np.ones(n, np.float32)]),
            np.concatenate([inner.high, misses, np.ones(n, np.float32)]),
            dtype=np.float32,
        )
        self._shots: list[Shot] = []
        self._target = np.zeros(1)
        self._proposal = np.zeros(n, np.float32)
        self._spent = 0
        self._message: str | None = None

    @property
    def multishot(self) -> Any:
        """The multi-shot env under this wrapper (:class:`YCatapultMultiShotEnv`)."""
        return self.env.unwrapped

    # ------------------------------------------------------------------ the Gymnasium API
    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """The multi-shot env's reset (same ``seed`` and ``options``), then the base's first
        proposal."""
        _, info = self.env.reset(seed=seed, options=options)
        self._target = np.asarray(info["target"], float)[: 2 if self.problem.lateral else 1]
        self._shots = []
        self.base.begin(self.problem, self._target)
        self._propose()
        return self.observation_of(self._history(), self._proposal), info

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        """Fire the base's proposal corrected by ``action`` (the residual)."""
        residual = check_finite_array("action", np.asarray(action, float), self.action_space.shape)
        residual = np.clip(residual, -1.0, 1.0)
        proposal, spent, message = self._proposal, self._spent, self._message
        _, reward, terminated, truncated, info = self.env.step(self.fired(proposal, residual))
        info["base_action"] = self.multishot.physical_action(proposal)
        info["residual"] = residual.astype(np.float32)
        info["solver_simulations"] = spent
        if message is not None:
            info["base_message"] = message
        self._shots.append(shot_of(info))
        if not (terminated or truncated):
            self._propose()
        obs = self.observation_of(self._history(), self._proposal)
        return obs, float(reward), terminated, truncated, info

    # ------------------------------------------------------------------ shared with solvers
    def fired(self, proposal: np.ndarray, residual: np.ndarray) -> np.ndarray:
        """The normalised action fired for a proposal and a residual (both in [-1, 1])."""
        shot = np.asarray(proposal, float) + self.residual_scale * np.asarray(residual, float)
        return np.clip(shot, -1.0, 1.0).astype(np.float32)

    def observation_of(self, history: ShotHistory, proposal: np.ndarray) -> np.ndarray:
        """The observation (the class docstring's) after the shots of ``history`` (physical
        actions and landings, m), with the base's normalised ``proposal`` for the next shot:
        what :meth:`step` returns, rebuilt from observable quantities only."""
        inner = self.multishot
        point = np.pad(history.target, (0, 2 - history.target.size))
        misses = np.zeros((inner.max_shots, 2))
        for row, shot in zip(misses, history.shots, strict=False):
            if shot.landing is not None:
                miss = (np.asarray(shot.landing) - point) / (MISS_SCALE * inner.hit_radius)
                row[:] = np.clip(miss, -LANDING_LIMIT, LANDING_LIMIT)
        observed = history_observation(inner, history)
        parts = [observed, misses.ravel(), np.clip(proposal, -1.0, 1.0)]
        return np.concatenate(parts).astype(np.float32)

    def _history(self) -> ShotHistory:
        return ShotHistory(self._target, tuple(self._shots))

    def _propose(self) -> None:
        """The base's proposal for the next shot, and its cost."""
        spent = self.base.simulations
        self._proposal, self._message = propose(self.base, self._history(), self.multishot)
        self._spent = self.base.simulations - spent


if RESIDUAL_ENV_ID not in gym.registry:
    gym.register(id=RESIDUAL_ENV_ID, entry_point="agents.residual:ResidualAimEnv")
