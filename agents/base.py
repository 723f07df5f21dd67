"""The hit-the-target problem that every aiming method solves, and the record of one solve.

An :class:`AimProblem` is a scene, the physical box of actions (the environment's, so classical
solvers and policies search the same set) and the reachable targets (the environment's
:class:`~physics.scenes.reach.Reach`, estimated once). An :class:`InverseSolver`
turns a target into a :class:`Solution`: the action, and what it cost. Every solve is charged
for each full simulation it makes through its :class:`Launcher`, including the one that checks
the returned action, so ``simulations`` compares methods fairly.

Units: positions and distances in m, pulls in m, angles in rad, times in s.
"""

from __future__ import annotations

import math
import time
from abc import ABC, abstractmethod
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from physics.launch import LaunchResult
from physics.scenes.base import Scene
from physics.scenes.reach import Reach
from physics.validation import check_finite_array, check_positive

__all__ = [
    "AimProblem",
    "Found",
    "InverseSolver",
    "Launcher",
    "Solution",
    "format_action",
    "miss_distance",
]

# Columns of physics.scenes.sensitivity.launch_jacobian's Jacobian.
JACOBIAN_COMPONENTS = ("pull", "angle", "yaw")


def miss_distance(landing: np.ndarray, target: np.ndarray) -> float:
    """Horizontal distance (m) from a landing point (x, y) to a target (x,) or (x, y)."""
    goal = np.zeros(2)
    goal[: len(target)] = target
    return float(math.hypot(landing[0] - goal[0], landing[1] - goal[1]))


@dataclass(frozen=True)
class AimProblem:
    """A scene to aim, the box of actions to aim it with and the targets it can reach.

    Attributes:
        scene: a :class:`~physics.scenes.base.Scene` (``YCatapult``, ``BeamCatapult``).
        bounds: physical range of each action component, by the scene's argument name, in the
            environment's order, e.g. ``{"pull": (0.03, 0.3), "angle": (0.0, 1.047)}`` (m, rad).
        reach: the reachable targets: the downrange interval (m) and, with yaw, the fan's
            half-angle (rad).
        hit_radius: a miss within this distance (m) is a hit.
    """

    scene: Scene
    bounds: Mapping[str, tuple[float, float]]
    reach: Reach
    hit_radius: float

    def __post_init__(self) -> None:
        check_positive("hit_radius", self.hit_radius)
        for name, (lo, hi) in self.bounds.items():
            if not lo <= hi:
                raise ValueError(f"bounds[{name!r}] must be (lo, hi) with lo <= hi, got {lo, hi}")

    @classmethod
    def from_env(cls, env: Any) -> AimProblem:
        """The problem an environment poses (a ``CatapultEnv``, wrapped or not), at its nominal
        scene parameters."""
        env = env.unwrapped
        return cls(
            scene=env.scene_class(env.params),
            bounds=dict(env.bounds),
            reach=env.reachable,
            hit_radius=env.hit_radius,
        )

    @property
    def downrange(self) -> tuple[float, float]:
        """(lo, hi), the reachable interval of downrange distances (m)."""
        return self.reach.downrange

    @property
    def bearing(self) -> float:
        """Half-angle (rad) of the fan of reachable target directions; 0 without yaw."""
        return self.reach.bearing

    @property
    def names(self) -> tuple[str, ...]:
        """Action components, in order."""
        return tuple(self.bounds)

    @property
    def lateral(self) -> bool:
        """Whether targets have a lateral offset (yaw is an action)."""
        return "yaw" in self.bounds

    def check_target(self, target: Any) -> np.ndarray:
        """The target as an array of shape (1,) (downrange x) or, with yaw, (2,) (x, y), in m."""
        shape = (2,) if self.lateral else (1,)
        return check_finite_array("target", np.atleast_1d(np.asarray(target, float)), shape)

    def in_reach(self, target: np.ndarray) -> bool:
        """Whether a target lies in the reachable set: its distance within ``downrange`` and,
        with yaw, its bearing within ``bearing`` (:meth:`~physics.scenes.reach.Reach.contains`)."""
        return self.reach.contains(target)

    def clip(self, action: Mapping[str, float]) -> dict[str, float]:
        """The action with every component clipped into its bounds."""
        return {k: float(np.clip(action[k], *self.bounds[k])) for k in self.names}

    def to_vector(self, action: Mapping[str, float]) -> np.ndarray:
        return np.array([action[k] for k in self.names])

    def to_action(self, vector: np.ndarray) -> dict[str, float]:
        return {k: float(v) for k, v in zip(self.names, vector, strict=True)}


@dataclass
class Solution:
    """What one solve returned and what it cost.

    Attributes:
        method: the solver's name.
        target: (x,) or (x, y), m.
        action: physical action by component name (m, rad); None if the solver found none.
        landing: (x, y) of the returned action, re-simulated (m); None if that launch failed.
        miss: horizontal distance from ``landing`` to the target (m); None without a landing.
        simulations: full simulations used, the checking one included.
        wall_time: s, the checking simulation included.
        converged: the solver met its own stopping criterion.
        reachable: False when the solver found the target outside the reachable set.
        message: why it stopped, in words.
        history: per-iteration records (e.g. miss per simulation), solver-specific.
    """

    method: str
    target: tuple[float, ...]
    action: dict[str, float] | None
    landing: tuple[float, float] | None
    miss: float | None
    simulations: int
    wall_time: float
    converged: bool
    reachable: bool
    message: str = ""
    history: list[dict[str, float]] = field(default_factory=list)

    def hit(self, radius: float) -> bool:
        """Whether the re-simulated landing point lies within ``radius`` (m) of the target."""
        return self.miss is not None and self.miss <= radius

    def __repr__(self) -> str:
        """The record with its units, angles in degrees (the history left out)."""
        landing = None if self.landing is None else f"{_metres(self.landing)} m"
        miss = None if self.miss is None else f"{self.miss:.4g} m"
        return (
            f"Solution(method={self.method!r}, target={_metres(self.target)} m, "
            f"action={format_action(self.action)}, landing={landing}, miss={miss}, "
            f"simulations={self.simulations}, wall_time={self.wall_time:.3g} s, "
            f"converged={self.converged}, reachable={self.reachable}, "
            f"message={self.message!r})"
        )


ANGLES = ("angle", "yaw")  # action components in rad inside, shown in degrees


def format_action(action: Mapping[str, float] | None) -> str:
    """An action with units: ``{pull: 0.1234 m, angle: 43 deg}`` (None as ``None``)."""
    if action is None:
        return "None"
    parts = [
        f"{k}: {math.degrees(v):.4g} deg" if k in ANGLES else f"{k}: {v:.4g} m"
        for k, v in action.items()
    ]
    return "{" + ", ".join(parts) + "}"


def _metres(values: tuple[float, ...]) -> str:
    return "(" + ", ".join(f"{v:.6g}" for v in values) + ")"


class Launcher:
    """Full simulations of one solve, counted, with the landing point of each kept by action
    (so asking again for an action already simulated costs nothing)."""

    def __init__(self, problem: AimProblem) -> None:
        self.problem = problem
        self.simulations = 0
        self._landings: dict[tuple[float, ...], np.ndarray | None] = {}
        self._jacobians: dict[tuple[float, ...], np.ndarray | None] = {}
        self.failures: list[LaunchResult] = []  # launches with derivatives that did not complete

    def launch(self, action: Mapping[str, float]) -> LaunchResult:
        """One full simulation of an action (physical units, inside the bounds)."""
        self.simulations += 1
        result = self.problem.scene.launch(**{k: action[k] for k in self.problem.names})
        key = tuple(self.problem.to_vector(action))
        self._landings[key] = _landing(result)
        return result

    def landing(self, action: Mapping[str, float]) -> np.ndarray | None:
        """Landing point (x, y) in m of an action, None if its launch did not complete."""
        key = tuple(self.problem.to_vector(action))
        if key not in self._landings:
            self.launch(action)
        return self._landings[key]

    def jacobian(self, action: Mapping[str, float]) -> tuple[np.ndarray, np.ndarray] | None:
        """Landing point (x, y) in m of an action and its Jacobian (2, n), d(x, y)/d(action)
        over the problem's components in order, from one simulation with forward
        sensitivities (``physics.scenes.sensitivity.launch_jacobian``, charged as one simulation);
        None if the launch did not complete, or completed without a derivative at this action
        (its landing point is then kept for :meth:`landing`)."""
        from physics.launch import LaunchError, NotDifferentiableError
        from physics.scenes.sensitivity import launch_jacobian

        key = tuple(self.problem.to_vector(action))
        if key not in self._jacobians:
            self.simulations += 1
            args = {"yaw": 0.0, **{k: action[k] for k in self.problem.names}}
            columns = [JACOBIAN_COMPONENTS.index(k) for k in self.problem.names]
            try:
                result, jac = launch_jacobian(
                    self.problem.scene, args["pull"], args["angle"], args["yaw"]
                )
            except LaunchError as exc:
                self._landings[key], self._jacobians[key] = None, None
                self.failures.append(exc.result)
            except NotDifferentiableError as exc:
                self._landings[key], self._jacobians[key] = _landing(exc.result), None
            else:
                self._landings[key] = _landing(result)
                self._jacobians[key] = np.asarray(jac, float)[:, columns]
        jac = self._jacobians[key]
        return None if jac is None else (self._landings[key], jac)


def _landing(result: LaunchResult) -> np.ndarray | None:
    if result.status != "ok":
        return None
    return np.array([result.range, result.lateral])


class InverseSolver(ABC):
    """Turns a target into an action. Subclasses implement :meth:`_solve`; :meth:`solve` adds
    the target check, the timing and the re-simulation of the returned action."""

    name: str  # in reports: a class default, which an instance may override

    def solve(self, problem: AimProblem, target: Any) -> Solution:
        """Aim ``problem`` at ``target`` ((x,) or, with yaw, (x, y), m)."""
        goal = problem.check_target(target)
        started = time.perf_counter()
        launcher = Launcher(problem)
        found = self._solve(problem, goal, launcher)
        landing = None if found.action is None else launcher.landing(found.action)
        return Solution(
            method=self.name,
            target=tuple(float(t) for t in goal),
            action=found.action,
            landing=None if landing is None else (float(landing[0]), float(landing[1])),
            miss=None if landing is None else miss_distance(landing, goal),
            simulations=launcher.simulations,
            wall_time=time.perf_counter() - started,
            converged=found.converged,
            reachable=found.reachable,
            message=found.message,
            history=found.history,
        )

    @abstractmethod
    def _solve(self, problem: AimProblem, target: np.ndarray, launcher: Launcher) -> Found:
        """The action for ``target``, simulating through ``launcher`` only."""


@dataclass
class Found:
    """What :meth:`InverseSolver._solve` returns (:class:`Solution` without the check)."""

    action: dict[str, float] | None
    converged: bool
    reachable: bool = True
    message: str = ""
    history: list[dict[str, float]] = field(default_factory=list)
