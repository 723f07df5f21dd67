"""Solvers that choose the pull angle too: among the actions that hit a target, the least pull
(the least stored energy) or the one nearest a preferred angle.

The problem, in the box scaled to the unit cube (``z = (action - lo) / (hi - lo)``):
minimise the preference subject to landing(action) = target (downrange, and lateral with yaw).

* :class:`AngleChoiceSolver` on the full simulator, by
  ``"slsqp"`` (``scipy.optimize.minimize(method="SLSQP")``, the landing constraint's Jacobian
  by forward differences or forward sensitivities), or by
  ``"nelder-mead"``, the derivative-free baseline, on the exact penalty ``preference + PENALTY
  * miss`` (m): its minimiser is the constrained one when ``PENALTY`` exceeds the constraint's
  Lagrange multiplier (at most about 0.3 per m here, for the least pull: ``d pull / d range``
  over the pull range).
* :class:`SurrogateSolver`: the same SLSQP problem on a :class:`~physics.launch_map.LaunchMap`
  (spline values and exact spline derivatives, no simulation), started from the best node of a
  dense table of the map; its only simulation is the check. Its build cost is the map's.

A solution that stops on a face of the box while missing by more than the tolerance is
reported unreachable. Units: m, rad.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from scipy.optimize import minimize

from agents.base import AimProblem, Found, InverseSolver, Launcher, miss_distance
from agents.classical import (
    DEFAULT_ANGLE,
    DEFAULT_TOLERANCE,
    EnergyTable,
    Simulated,
    _Budget,
    _check_derivatives,
    _Failed,
    _failed_found,
    _padded,
    energy_start,
)
from physics.launch_map import LaunchMap
from physics.validation import check_int_at_least, check_positive, check_range

__all__ = [
    "METHODS",
    "PENALTY",
    "PREFERENCES",
    "AngleChoiceSolver",
    "Preference",
    "SurrogateSolver",
]

PREFERENCES = ("least_pull", "preferred_angle")
METHODS = ("slsqp", "nelder-mead")
PENALTY = 1.0  # exact-penalty weight, per m of miss, on the unit-cube preference
SIMPLEX_SIZE = 0.05  # Nelder-Mead's initial simplex edge, in the unit cube
FACE = 1e-5  # distance to a face of the unit cube that counts as on it
SLSQP_FTOL = 1e-8  # on the unit-cube preference: pull to 3e-9 m, angle to about 1e-4 rad
TABLE_POINTS = 41  # per action component, the surrogate's dense starting table


@dataclass(frozen=True)
class Preference:
    """Which of the actions that hit a target to take.

    Attributes:
        kind: ``"least_pull"`` (the least stored energy) or ``"preferred_angle"``.
        angle: the preferred pull angle (rad), for ``"preferred_angle"``.
    """

    kind: str = "least_pull"
    angle: float | None = None

    def __post_init__(self) -> None:
        if self.kind not in PREFERENCES:
            raise ValueError(f"preference kind must be one of {PREFERENCES}, got {self.kind!r}")
        if self.kind == "preferred_angle":
            if self.angle is None:
                raise ValueError("the preferred_angle preference needs an angle (rad)")
            check_range("angle", self.angle, 0.0, math.pi / 2)

    @property
    def label(self) -> str:
        if self.kind == "least_pull":
            return "least_pull"
        return f"angle{math.degrees(self.angle):g}"

    def value(self, problem: AimProblem, z: np.ndarray) -> np.ndarray:
        """The preference (dimensionless) at points ``z`` (..., n) of the unit cube."""
        if self.kind == "least_pull":
            return z[..., problem.names.index("pull")]
        lo, hi = problem.bounds["angle"]
        return (z[..., problem.names.index("angle")] - (self.angle - lo) / (hi - lo)) ** 2

    def gradient(self, problem: AimProblem, z: np.ndarray) -> np.ndarray:
        """d(value)/dz at one point ``z`` (n,)."""
        grad = np.zeros(len(z))
        if self.kind == "least_pull":
            grad[problem.names.index("pull")] = 1.0
            return grad
        k = problem.names.index("angle")
        lo, hi = problem.bounds["angle"]
        grad[k] = 2.0 * (z[k] - (self.angle - lo) / (hi - lo))
        return grad

    def start_angle(self) -> float:
        return DEFAULT_ANGLE if self.angle is None else self.angle


class _Cube:
    """The map between the action box and the unit cube."""

    def __init__(self, problem: AimProblem) -> None:
        self.lo = np.array([problem.bounds[k][0] for k in problem.names])
        self.width = np.array([problem.bounds[k][1] - problem.bounds[k][0] for k in problem.names])

    def action(self, z: np.ndarray) -> np.ndarray:
        return self.lo + self.width * np.clip(z, 0.0, 1.0)

    def unit(self, x: np.ndarray) -> np.ndarray:
        return (x - self.lo) / self.width

    def on_face(self, z: np.ndarray) -> bool:
        return bool(np.any(z <= FACE) or np.any(z >= 1.0 - FACE))


def _slsqp(
    problem: AimProblem,
    preference: Preference,
    residual: Callable[[np.ndarray], np.ndarray],
    jacobian: Callable[[np.ndarray], np.ndarray],
    z0: np.ndarray,
    maxiter: int,
):
    """SLSQP in the unit cube: minimise the preference subject to ``residual(z) = 0``."""
    return minimize(
        lambda z: float(preference.value(problem, z)),
        z0,
        jac=lambda z: preference.gradient(problem, z),
        method="SLSQP",
        bounds=[(0.0, 1.0)] * len(z0),
        constraints=[{"type": "eq", "fun": residual, "jac": jacobian}],
        options={"ftol": SLSQP_FTOL, "maxiter": maxiter},
    )


def _finish(
    action: dict[str, float] | None,
    miss: float,
    on_face: bool,
    tolerance: float,
    detail: str,
    history: list[dict[str, float]],
) -> Found:
    """The found action, reported unreachable when it misses from a face of the box."""
    if miss <= tolerance:
        return Found(action, converged=True, message=detail, history=history)
    if on_face:
        return Found(
            action,
            converged=False,
            reachable=False,
            message=f"the target lies outside the box's reach: closest miss {miss:.3g} m on a "
            f"face of the box ({detail})",
            history=history,
        )
    return Found(action, False, message=f"{detail}; miss {miss:.3g} m", history=history)


class AngleChoiceSolver(InverseSolver):
    """Chooses pull, angle (and yaw) on the full simulator: the least pull, or the angle nearest
    a preferred one, among the actions that land on the target.

    Args:
        preference: which hit to take (default the least pull).
        method: ``"slsqp"`` (gradient) or ``"nelder-mead"`` (derivative-free, exact penalty).
        derivatives: for SLSQP, ``"fd"`` or ``"exact"`` (see ``NewtonSolver``).
        tolerance: the miss (m) below which a solution counts as converged.
        max_simulations: budget of full simulations.
        name: in reports (default from method, derivatives and preference).

    The start is the energy method at the preferred angle (43 deg for the least pull).
    """

    name = "angle_choice"

    def __init__(
        self,
        preference: Preference | None = None,
        *,
        method: str = "slsqp",
        derivatives: str = "fd",
        tolerance: float = DEFAULT_TOLERANCE,
        max_simulations: int = 60,
        name: str | None = None,
    ) -> None:
        if method not in METHODS:
            raise ValueError(f"method must be one of {METHODS}, got {method!r}")
        self.preference = preference or Preference()
        self.method = method
        self.derivatives = _check_derivatives(derivatives)
        self.tolerance = check_positive("tolerance", tolerance)
        self.max_simulations = check_int_at_least("max_simulations", max_simulations, 4)
        suffix = f"_{derivatives}" if method == "slsqp" else ""
        self.name = name or f"{method.replace('-', '_')}{suffix}_{self.preference.label}"
        self._energy: EnergyTable | None = None

    def _solve(self, problem: AimProblem, target: np.ndarray, launcher: Launcher) -> Found:
        cube = _Cube(problem)
        derivatives = self.derivatives if self.method == "slsqp" else "fd"
        sim = Simulated(
            problem, launcher, target, problem.names, {}, derivatives, None, self.max_simulations
        )
        z0 = cube.unit(problem.to_vector(self._start(problem, target)))
        try:
            if self.method == "slsqp":
                out = self._slsqp(problem, sim, cube, z0)
            else:
                out = self._nelder_mead(problem, sim, cube, z0)
        except _Failed as failed:
            return _failed_found(sim, failed)
        except _Budget:
            found = sim.out_of_budget(self.tolerance)
            found.converged = False  # the preference's optimum was not confirmed
            return found
        z = np.clip(out.x, 0.0, 1.0)
        action = problem.to_action(cube.action(z))
        miss = miss_distance(sim.landing(cube.action(z)), target)
        detail = f"{self.method}: {out.message}"
        return _finish(action, miss, cube.on_face(z), self.tolerance, detail, sim.history)

    def _start(self, problem: AimProblem, target: np.ndarray) -> dict[str, float]:
        lo, hi = problem.bounds["angle"]
        angle = min(max(self.preference.start_angle(), lo), hi)
        if self._energy is None or not self._energy.fits(problem) or self._energy.angle != angle:
            self._energy = EnergyTable(problem, angle)
        return energy_start(problem, target, self._energy)

    def _slsqp(self, problem: AimProblem, sim: Simulated, cube: _Cube, z0: np.ndarray):
        goal = _padded(sim.target)[: sim.rows]

        def residual(z: np.ndarray) -> np.ndarray:
            return sim.landing(cube.action(z))[: sim.rows] - goal

        def jacobian(z: np.ndarray) -> np.ndarray:
            return sim.jacobian(cube.action(z)) * cube.width

        return _slsqp(problem, self.preference, residual, jacobian, z0, self.max_simulations)

    def _nelder_mead(self, problem: AimProblem, sim: Simulated, cube: _Cube, z0: np.ndarray):
        def penalised(z: np.ndarray) -> float:
            miss = miss_distance(sim.landing(cube.action(z)), sim.target)
            return float(self.preference.value(problem, z)) + PENALTY * miss

        n = len(z0)
        start = np.clip(z0, 0.0, 1.0 - SIMPLEX_SIZE)
        simplex = np.vstack([start, start + SIMPLEX_SIZE * np.eye(n)])
        return minimize(
            penalised,
            start,
            method="Nelder-Mead",
            bounds=[(0.0, 1.0)] * n,
            options={
                "initial_simplex": simplex,
                "xatol": 1e-7,
                "fatol": 1e-7,
                "maxfev": self.max_simulations,
            },
        )


class SurrogateSolver(InverseSolver):
    """Inverts a :class:`~physics.launch_map.LaunchMap` at once: SLSQP on the interpolant for
    the preferred hit, from the best node of a dense table of the map; the only full simulation
    is the check. Refuses a map built for another scene or box.

    Args:
        launch_map: the interpolant (its ``build_simulations`` and ``build_wall_time`` are
            this method's build cost).
        preference: which hit to take (default the least pull).
        tolerance: the interpolated miss (m) below which the inversion counts as converged.
        name: in reports (default ``surrogate_<preference>``).
    """

    name = "surrogate"

    def __init__(
        self,
        launch_map: LaunchMap,
        preference: Preference | None = None,
        *,
        tolerance: float = 1e-6,
        name: str | None = None,
    ) -> None:
        self.launch_map = launch_map
        self.preference = preference or Preference()
        self.tolerance = check_positive("tolerance", tolerance)
        self.name = name or f"surrogate_{self.preference.label}"
        self._table: tuple[np.ndarray, np.ndarray] | None = None

    @property
    def build_simulations(self) -> int:
        return self.launch_map.build_simulations

    @property
    def build_wall_time(self) -> float:
        return self.launch_map.build_wall_time

    def guess(self, target: np.ndarray, problem: AimProblem) -> dict[str, float] | None:
        """The inverted map's action for ``target`` without simulating (a start for Newton)."""
        return self._invert(problem, problem.check_target(target)).action

    def _solve(self, problem: AimProblem, target: np.ndarray, launcher: Launcher) -> Found:
        return self._invert(problem, target)

    def _invert(self, problem: AimProblem, target: np.ndarray) -> Found:
        self.launch_map.check_scene(problem.scene, problem.bounds)
        cube = _Cube(problem)
        rows = 2 if problem.lateral else 1
        goal = _padded(target)

        def residual(z: np.ndarray) -> np.ndarray:
            return self.launch_map.landing(cube.action(z))[:rows] - goal[:rows]

        def jacobian(z: np.ndarray) -> np.ndarray:
            return self.launch_map.jacobian(cube.action(z))[:rows] * cube.width

        out = _slsqp(problem, self.preference, residual, jacobian, self._start(problem, goal), 100)
        z = np.clip(out.x, 0.0, 1.0)
        x = cube.action(z)
        miss = miss_distance(self.launch_map.landing(x), target)
        detail = f"map inverted by SLSQP ({out.message})"
        if not self.launch_map.trusted(x):
            detail += "; the map is untrusted there (failed launches nearby)"
        found = _finish(problem.to_action(x), miss, cube.on_face(z), self.tolerance, detail, [])
        found.converged = found.converged and bool(self.launch_map.trusted(x))
        return found

    def _start(self, problem: AimProblem, goal: np.ndarray) -> np.ndarray:
        """The node of the dense table with the least penalised preference."""
        if self._table is None:
            axes = [np.linspace(0.0, 1.0, TABLE_POINTS)] * len(problem.names)
            z = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, len(axes))
            self._table = (z, self.launch_map.landing(_Cube(problem).action(z)))
        z, landings = self._table
        misses = np.hypot(landings[:, 0] - goal[0], landings[:, 1] - goal[1])
        return z[np.argmin(self.preference.value(problem, z) + PENALTY * misses)]
