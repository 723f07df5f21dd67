"""Aiming with several shots at one target: the multi-shot solver interface, the episode runner,
and the adjust-fire baseline.

A :class:`MultiShotSolver` chooses each shot of an episode (``YCatapultMultiShot-v0``,
:class:`catapult_env.multishot.YCatapultMultiShotEnv`) from what the shooter sees: the target
and the shots so far (:class:`ShotHistory`: each shot's physical action and where it landed),
never the episode's hidden parameters. It aims with a model, the
:class:`~agents.base.AimProblem` it is given (the nominal scene), and is charged for every
simulation of a model as every solver is: through the :class:`~agents.base.Launcher` objects it
makes with :meth:`MultiShotSolver.launcher` (for the nominal problem, or another scene, e.g. a
calibrated one) and the inner solves it reports with :meth:`MultiShotSolver.charge`.
``simulations`` is what the solver spent; the shots fired are the episode's, counted apart.
:func:`run_episode` plays one episode of the environment with a solver and records every shot
(:class:`EpisodeRecord`).

:class:`AdjustFireSolver` is the classical baseline: the first shot aims the nominal model at
the target with an exact solver (:class:`~agents.classical.NewtonSolver` on the pull and,
with yaw, the yaw at a fixed pull angle), and each later shot corrects from the observed
misses, as artillery adjusts fire:

* ``"aimpoint"``: the nominal model is aimed at an aim point moved by minus each miss,
  ``P_{k+1} = P_k - (L_k - T)`` (``P_1 = T``), a fixed-point iteration that removes an offset
  of the landing in one shot and a gain error geometrically;
* ``"broyden"``: Newton's method on the observed landing error ``L(x) - T`` over the free
  components ``x`` (pull, and yaw with yaw), the Jacobian being the nominal model's at the
  first shot (forward sensitivities, one simulation) updated after each landing by Broyden's
  rank-one secant formula (in one dimension, the secant method): no simulation after the first
  shot's.

:class:`HandoverSolver` chains two solvers: the first shots by one (a policy's guess, say), the
rest by another that sees them all (the calibrating solver, say).

A launch that fails (no landing) teaches nothing about the landing: the next shot goes halfway
back from it to the last shot that landed (or, before any landing, aims the nominal model at the
target's aim point moved halfway back to the target).

Units: m, rad, s.
"""

from __future__ import annotations

import time
from abc import ABC, abstractmethod
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from agents.base import AimProblem, InverseSolver, Launcher
from agents.classical import NewtonSolver
from physics.validation import check_int_at_least

__all__ = [
    "ADJUSTMENTS",
    "AdjustFireSolver",
    "EpisodeRecord",
    "HandoverSolver",
    "MultiShotSolver",
    "Shot",
    "ShotHistory",
    "ShotRecord",
    "history_observation",
    "run_episode",
    "shot_of",
]

ADJUSTMENTS = ("aimpoint", "broyden")
SMALLEST_STEP = 1e-9  # a change of the free components (m, rad) too small to update Broyden by


@dataclass(frozen=True)
class Shot:
    """One shot as the shooter saw it.

    Attributes:
        action: the physical action fired (m, rad), by the env's component names.
        landing: (x, y) where it landed (m); None for a launch that did not complete.
    """

    action: dict[str, float]
    landing: tuple[float, float] | None


def shot_of(info: Mapping[str, Any]) -> Shot:
    """The shot a multi-shot env's step ``info`` reports: the physical action fired and where it
    landed (None for a failed launch)."""
    landing = info.get("landing_point")
    point = None if landing is None else (float(landing[0]), float(landing[1]))
    return Shot({k: float(v) for k, v in info["physical_action"].items()}, point)


@dataclass(frozen=True)
class ShotHistory:
    """What a multi-shot solver sees before a shot.

    Attributes:
        target: (x,) or, with yaw, (x, y) in m (as :meth:`AimProblem.check_target` gives it).
        shots: the shots so far, in order.
    """

    target: np.ndarray
    shots: tuple[Shot, ...] = ()

    @property
    def landed(self) -> tuple[Shot, ...]:
        """The shots that landed, in order."""
        return tuple(s for s in self.shots if s.landing is not None)


def history_observation(env: Any, history: ShotHistory) -> np.ndarray:
    """The observation the multi-shot env ``env`` (unwrapped) gives after ``history``:
    ``env.observation_of`` of the target and each shot's normalised action and landing."""
    fired = [(env.normalised_action(**s.action), s.landing) for s in history.shots]
    return env.observation_of(history.target, fired)


class MultiShotSolver(ABC):
    """Chooses the shots of an episode. Subclasses implement :meth:`_begin` and
    :meth:`_next_shot`; :meth:`begin` starts the count of simulations and :meth:`next_shot`
    clips the action into the box.

    The solver simulates only through :meth:`launcher` objects (or inner
    :class:`~agents.base.InverseSolver` solves whose ``simulations`` it passes to
    :meth:`charge`), so ``simulations`` counts every simulation of a model it made since
    :meth:`begin`."""

    name: str  # in reports: a class default, which an instance may override

    def __init__(self) -> None:
        self.problem: AimProblem | None = None
        self._launchers: list[Launcher] = []
        self._charged = 0

    def begin(self, problem: AimProblem, target: Any) -> None:
        """Start an episode: aim ``problem`` (the model) at ``target`` ((x,) or (x, y), m)."""
        self.problem = problem
        self._launchers, self._charged = [], 0
        self._begin(problem.check_target(target))

    def launcher(self, problem: AimProblem | None = None) -> Launcher:
        """A counted launcher of ``problem`` (default: the episode's)."""
        launcher = Launcher(problem or self._problem())
        self._launchers.append(launcher)
        return launcher

    def charge(self, simulations: int) -> None:
        """Count ``simulations`` made outside this solver's launchers (an inner solve's)."""
        self._charged += int(simulations)

    @property
    def simulations(self) -> int:
        """Simulations of a model since :meth:`begin`."""
        return self._charged + sum(launcher.simulations for launcher in self._launchers)

    def next_shot(self, history: ShotHistory) -> dict[str, float]:
        """The physical action (m, rad) of the next shot, inside the box."""
        return self._problem().clip(self._next_shot(history))

    def _problem(self) -> AimProblem:
        if self.problem is None:
            raise RuntimeError(f"{type(self).__name__}: call begin(problem, target) first")
        return self.problem

    @abstractmethod
    def _begin(self, target: np.ndarray) -> None:
        """Reset the solver's state for a new episode at ``target``."""

    @abstractmethod
    def _next_shot(self, history: ShotHistory) -> Mapping[str, float]:
        """The next shot's physical action, from the target and the shots so far."""

    def _model_action(
        self,
        aim: InverseSolver,
        problem: AimProblem,
        point: np.ndarray,
        start: Mapping[str, float] | None,
    ) -> dict[str, float]:
        """The action ``problem``'s model lands on ``point`` with, by ``aim`` or, from ``start``
        (its pull angle kept), by exact Newton; ``start`` again if the model finds none.
        Charges the solve's simulations; RuntimeError if there is neither."""
        solver = aim
        if start is not None:
            solver = NewtonSolver("exact", initial=lambda _: start, name=aim.name)
        solution = solver.solve(problem, point)
        self.charge(solution.simulations)
        if solution.action is not None:
            return solution.action
        if start is not None:
            return dict(start)
        raise RuntimeError(
            f"{self.name}: the model found no action for the target {point.tolist()} m "
            f"({solution.message})"
        )


class AdjustFireSolver(MultiShotSolver):
    """Aim the nominal model, then correct from the observed misses (the module docstring).

    Args:
        adjustment: ``"aimpoint"`` or ``"broyden"``.
        aim: the solver of the nominal model for the first shot (and, with ``"aimpoint"``,
            every shot); default :class:`~agents.classical.NewtonSolver` with forward
            sensitivities. Its pull angle is kept for all shots.
        name: in reports (default ``adjust_ADJUSTMENT``).
    """

    def __init__(
        self, adjustment: str = "broyden", aim: InverseSolver | None = None, name: str | None = None
    ) -> None:
        super().__init__()
        if adjustment not in ADJUSTMENTS:
            raise ValueError(f"adjustment must be one of {ADJUSTMENTS}, got {adjustment!r}")
        self.adjustment = adjustment
        self.aim = aim or NewtonSolver("exact")
        self.name = name or f"adjust_{adjustment}"
        self._target = np.zeros(1)
        self._aim_point = np.zeros(1)
        self._jacobian: np.ndarray | None = None

    @property
    def free(self) -> tuple[str, ...]:
        """The components corrected: the pull, and the yaw with yaw."""
        return ("pull", "yaw") if self._problem().lateral else ("pull",)

    def _begin(self, target: np.ndarray) -> None:
        self._target = target.copy()
        self._aim_point = target.copy()
        self._jacobian = None

    def _next_shot(self, history: ShotHistory) -> Mapping[str, float]:
        if not history.shots:
            return self._aim_at(self._target, None)
        last = history.shots[-1]
        if last.landing is None:
            return self._after_failure(history)
        if self.adjustment == "aimpoint":
            miss = np.asarray(last.landing)[: len(self._target)] - self._target
            self._aim_point = self._aim_point - miss
            return self._aim_at(self._aim_point, last.action)
        return self._broyden_step(history)

    def _aim_at(self, point: np.ndarray, start: Mapping[str, float] | None) -> dict[str, float]:
        """The nominal model's action for ``point``, from the last action if given (its pull
        angle kept); the last action again if the model finds none."""
        return self._model_action(self.aim, self._problem(), point, start)

    def _broyden_step(self, history: ShotHistory) -> dict[str, float]:
        """Newton on the observed landing error with the Broyden-updated Jacobian."""
        problem = self._problem()
        landed = history.landed
        rows = len(self._target)
        if self._jacobian is None:
            self._jacobian = self._nominal_jacobian(landed[0].action)
        x = self._vector(landed[-1].action)
        f = np.asarray(landed[-1].landing)[:rows]
        if len(landed) >= 2:
            dx = x - self._vector(landed[-2].action)
            df = f - np.asarray(landed[-2].landing)[:rows]
            if np.linalg.norm(dx) > SMALLEST_STEP:
                self._jacobian += np.outer(df - self._jacobian @ dx, dx) / (dx @ dx)
        step = np.linalg.lstsq(self._jacobian, f - self._target, rcond=None)[0]
        return problem.clip({**landed[-1].action, **dict(zip(self.free, x - step, strict=True))})

    def _nominal_jacobian(self, action: Mapping[str, float]) -> np.ndarray:
        """d(landing)/d(free components) of the nominal model at ``action`` (one simulation);
        by a secant of the nominal model's own landings if the sensitivities are unavailable
        there (two more)."""
        problem = self._problem()
        launcher = self.launcher()
        rows = len(self._target)
        columns = [problem.names.index(k) for k in self.free]
        found = launcher.jacobian(action)
        if found is not None:
            return found[1][:rows][:, columns]
        jacobian = np.zeros((rows, len(self.free)))
        base = launcher.landing(action)
        for j, name in enumerate(self.free):
            lo, hi = problem.bounds[name]
            step = 1e-3 * (hi - lo) * (1 if action[name] < 0.5 * (lo + hi) else -1)
            shifted = launcher.landing({**action, name: action[name] + step})
            if base is None or shifted is None:
                raise RuntimeError(f"{self.name}: the nominal model fails near {action}")
            jacobian[:, j] = (shifted - base)[:rows] / step
        return jacobian

    def _after_failure(self, history: ShotHistory) -> dict[str, float]:
        """Halfway back from the failed shot to the last that landed; before any landing, the
        aim point halfway back to the target."""
        failed = history.shots[-1].action
        landed = history.landed
        if not landed:
            self._aim_point = 0.5 * (self._aim_point + self._target)
            return self._aim_at(self._aim_point, None)
        good = landed[-1].action
        return {k: 0.5 * (failed[k] + good[k]) for k in good}

    def _vector(self, action: Mapping[str, float]) -> np.ndarray:
        return np.array([action[k] for k in self.free])


class HandoverSolver(MultiShotSolver):
    """The first ``handover`` shots by ``first``, the later ones by ``then``, which sees every
    shot of the episode (its own history starts with ``first``'s shots). Both are begun on the
    episode's problem and target, and the simulations of both are counted.

    Args:
        first, then: the two solvers. handover: shots by ``first``, >= 1. name: in reports.
    """

    name = "handover"

    def __init__(
        self,
        first: MultiShotSolver,
        then: MultiShotSolver,
        handover: int = 1,
        name: str | None = None,
    ) -> None:
        super().__init__()
        self.first, self.then = first, then
        self.handover = check_int_at_least("handover", handover, 1)
        self.name = name or f"{first.name}+{then.name}"

    @property
    def simulations(self) -> int:
        return super().simulations + self.first.simulations + self.then.simulations

    def _begin(self, target: np.ndarray) -> None:
        for solver in (self.first, self.then):
            solver.begin(self._problem(), target)

    def _next_shot(self, history: ShotHistory) -> Mapping[str, float]:
        solver = self.first if len(history.shots) < self.handover else self.then
        return solver.next_shot(history)


# ---------------------------------------------------------------------------------- episodes
@dataclass(frozen=True)
class ShotRecord:
    """One shot of an episode, as :func:`run_episode` recorded it.

    Attributes:
        shot: 1-based. action: physical action fired (m, rad). landing: (x, y) m, None if the
        launch failed. miss: m, None if it failed. hit: within the env's hit radius.
        failed: the launch did not complete. reward: the env's.
        simulations: the solver's simulations for this shot. solver_time: s the solver took to
        choose it. launch_time: s the shot's launch took.
    """

    shot: int
    action: dict[str, float]
    landing: tuple[float, float] | None
    miss: float | None
    hit: bool
    failed: bool
    reward: float
    simulations: int
    solver_time: float
    launch_time: float


@dataclass
class EpisodeRecord:
    """One episode: the target (m), the hidden parameters (from the env's info, for analysis:
    the solver never saw them) and the shots."""

    target: tuple[float, ...]
    hidden: dict[str, float]
    shots: list[ShotRecord] = field(default_factory=list)

    @property
    def hit(self) -> bool:
        return bool(self.shots) and self.shots[-1].hit

    @property
    def simulations(self) -> int:
        """The solver's simulations over the episode."""
        return sum(s.simulations for s in self.shots)


def run_episode(
    env: Any,
    solver: MultiShotSolver,
    problem: AimProblem | None = None,
    *,
    seed: int | None = None,
    options: dict[str, Any] | None = None,
) -> EpisodeRecord:
    """Play one episode of a multi-shot env (``YCatapultMultiShot-v0``, wrapped or not) with
    ``solver``, aiming the model ``problem`` (default: the env's nominal problem,
    :meth:`AimProblem.from_env`; pass one to reuse it over episodes). The solver sees the
    target and, after each shot, its fired action and landing point from the step's info
    (observable quantities only); ``reset`` gets ``seed`` and ``options``."""
    unwrapped = env.unwrapped
    problem = problem or AimProblem.from_env(env)
    _, info = env.reset(seed=seed, options=options)
    target = np.asarray(info["target"], float)[: 2 if problem.lateral else 1]
    solver.begin(problem, target)
    record = EpisodeRecord(tuple(float(t) for t in target), dict(info["hidden"]))
    shots: list[Shot] = []
    done = False
    while not done:
        spent, started = solver.simulations, time.perf_counter()
        action = solver.next_shot(ShotHistory(target, tuple(shots)))
        thought = time.perf_counter() - started
        started = time.perf_counter()
        _, reward, terminated, truncated, info = env.step(unwrapped.normalised_action(**action))
        launched = time.perf_counter() - started
        shot = shot_of(info)
        shots.append(shot)
        record.shots.append(
            ShotRecord(
                shot=int(info["shot"]),
                action=shot.action,
                landing=shot.landing,
                miss=info.get("miss_distance"),
                hit=bool(info["hit"]),
                failed=bool(info["failed"]),
                reward=float(reward),
                simulations=solver.simulations - spent,
                solver_time=thought,
                launch_time=launched,
            )
        )
        done = terminated or truncated
    return record
