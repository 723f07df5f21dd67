"""Classical inverse solvers on the full simulator: the seed's energy method, Brent on the pull,
and Newton with derivatives by finite differences or by forward sensitivities.

Every solver is an :class:`~agents.base.InverseSolver`: it simulates only through the
:class:`~agents.base.Launcher` it is given, which counts the simulations. The iterative ones
stop as soon as a simulated landing lies within ``tolerance`` (m) of the target (that action is
returned, and its check costs nothing: the launcher keeps it).

* :class:`SeedEnergySolver`: projectile kinematics and the energy equation, all of the stored
  energy to the bird (:func:`seed_energy_pull`); no launch but the check.
* :class:`BrentSolver`: ``scipy.optimize.brentq`` on the pull at a fixed pull angle; a target
  the two ends of the pull range do not bracket is reported unreachable at that angle.
* :class:`SecantSolver`: ``scipy.optimize.root_scalar(method="secant")`` on the pull at a fixed
  angle: one simulation per step.
* :class:`NewtonSolver`: ``scipy.optimize.least_squares`` (trust-region Gauss-Newton, which on
  the square system is Newton's method kept inside the bounds) on the pull, and the yaw with
  lateral targets, at a fixed angle; the Jacobian by forward differences (``"fd"``, one more
  simulation per unknown) or from ``physics.scenes.sensitivity.launch_jacobian`` (``"exact"``, one
  simulation in all). The initial guess is the energy method's (:class:`EnergyTable`), or
  any callable's (a policy's: the hybrid), whose angle is then kept.

Units: m, rad.
"""

from __future__ import annotations

import math
import time
import warnings
from collections.abc import Callable, Mapping

import numpy as np
from scipy.interpolate import CubicSpline
from scipy.optimize import brentq, least_squares, root_scalar

from agents.base import AimProblem, Found, InverseSolver, Launcher, miss_distance
from physics.scenes.base import Scene
from physics.scenes.ycatapult import MAX_ANGLE_DEG, YCatapult
from physics.validation import check_int_at_least, check_positive, check_range

__all__ = [
    "DEFAULT_ANGLE",
    "DEFAULT_TOLERANCE",
    "DERIVATIVES",
    "BrentSolver",
    "EnergyTable",
    "NewtonSolver",
    "SecantSolver",
    "SeedEnergySolver",
    "Simulated",
    "seed_energy_pull",
]

# About the angle of the longest shot of the realistic Y catapult at its longest pull (43 deg:
# 23.9 m); fixed-angle solvers reach every target of its environment above 0.19 m from it.
DEFAULT_ANGLE = math.radians(43.0)
DEFAULT_TOLERANCE = 1e-4  # m: a miss the iterative solvers stop at
DERIVATIVES = ("fd", "exact")
# Forward-difference step, as a fraction of each component's range. At the scenes' default
# Newton tolerances the launch is only piecewise smooth (physics/scenes/sensitivity.py): a
# difference at a 1e-6 rad step was 0.2 % off the sensitivities, which slows Newton's quadratic
# convergence by no more than that factor per step.
FD_STEP = 1e-6
ON_BOUND = 1e-5  # distance to a bound, as a fraction of the range, that counts as on it
SECANT_OFFSET = 0.01  # second secant point, as a fraction of the pull range
SEED_ANGLE = math.radians(45.0)  # the seed's Table I angle

Guess = Callable[[np.ndarray], Mapping[str, float]]


def y_scene(scene: Scene) -> YCatapult:
    """``scene`` if it is a Y catapult, else a ValueError: the energy methods tabulate its
    stored energy at a hold (:meth:`~physics.scenes.ycatapult.YCatapult.stored_energy`)."""
    if not isinstance(scene, YCatapult):
        raise ValueError(f"the energy method needs the Y catapult scene, got {scene.name!r}")
    return scene


def seed_energy_pull(scene: Scene, target_range: float, angle: float) -> float:
    """The seed's inverse method: the pull (m) for a ``target_range`` (m) at ``angle`` (rad).

    Projectile kinematics on flat ground, ``R = v^2 sin(2 theta) / g``, give the launch speed;
    the bird's kinetic energy ``m v^2 / 2`` is equated to the elastic energy stored at the hold,
    and the pull whose static hold stores it is found by Brent's method. This ignores the energy
    left in the structure at separation and the release height, as the seed does. Raises
    ValueError if no pull up to the catapult height (or the ground) stores that energy, or if
    ``scene`` is not a Y catapult (the method needs its stored energy at a hold).
    """
    scene = y_scene(scene)
    p = scene.params
    target_range = check_positive("target_range", target_range)
    angle = check_range("angle", angle, 0.0, math.radians(MAX_ANGLE_DEG), lo_inclusive=False)
    needed = 0.5 * p.bird_mass * p.gravity * target_range / math.sin(2.0 * angle)
    # Longest pull: the catapult height, or just short of the ground along the pull.
    longest = min(p.catapult_height, 0.999 * p.tip_height / math.sin(angle))
    shortest = 1e-3 * longest

    def excess(pull: float) -> float:
        return scene.stored_energy(pull, angle) - needed

    low, high = excess(shortest), excess(longest)
    if low > 0.0 or high < 0.0:
        raise ValueError(
            f"target_range {target_range} m needs {needed:.4g} J, outside the {low + needed:.4g} "
            f"to {high + needed:.4g} J stored by pulls of {shortest:.3g} to {longest:.3g} m"
        )
    return float(brentq(excess, shortest, longest, xtol=1e-6 * longest))


class _Hit(Exception):
    """Raised inside an objective when a simulated landing is within the tolerance."""

    def __init__(self, vector: np.ndarray) -> None:
        super().__init__("target hit")
        self.vector = vector


class _Failed(Exception):
    """Raised inside an objective when a launch does not complete."""

    def __init__(self, vector: np.ndarray) -> None:
        super().__init__("launch failed")
        self.vector = vector


class _Budget(Exception):
    """Raised inside an objective when a new launch would exceed the simulation budget."""


class Simulated:
    """Landing point and derivatives of the full simulator at actions given as vectors over
    some free components (the others held at ``fixed``), for scipy's solvers.

    ``residual(x)`` is landing minus target (the lateral component only with lateral targets,
    m) and raises ``_Hit`` when its norm is within ``tolerance``; ``jacobian(x)`` is its
    derivative by forward differences or forward sensitivities (``derivatives``). A launch
    beyond ``budget`` simulations raises ``_Budget``; ``history`` records every launch.
    """

    def __init__(
        self,
        problem: AimProblem,
        launcher: Launcher,
        target: np.ndarray,
        free: tuple[str, ...],
        fixed: Mapping[str, float],
        derivatives: str,
        tolerance: float | None,
        budget: int,
    ) -> None:
        self.problem, self.launcher, self.target = problem, launcher, target
        self.free, self.fixed = free, dict(fixed)
        self.derivatives, self.tolerance, self.budget = derivatives, tolerance, budget
        self.columns = [problem.names.index(k) for k in free]
        self.rows = 2 if problem.lateral else 1
        self.history: list[dict[str, float]] = []
        self._seen: set[tuple[float, ...]] = set()

    def action(self, x: np.ndarray) -> dict[str, float]:
        return self.problem.clip({**self.fixed, **dict(zip(self.free, x.tolist(), strict=True))})

    def landing(self, x: np.ndarray) -> np.ndarray:
        """Landing (x, y) in m; raises ``_Failed`` for a launch that did not complete."""
        action = self.action(x)
        key = tuple(self.problem.to_vector(action))
        new = key not in self._seen
        if new and self.launcher.simulations >= self.budget:
            raise _Budget
        self._seen.add(key)
        if self.derivatives == "exact":
            self.launcher.jacobian(action)  # one launch for both; keeps the landing
        landing = self.launcher.landing(action)
        if landing is None:
            raise _Failed(np.array(x, float))
        if new:
            miss = miss_distance(landing, self.target)
            self.history.append({**action, "miss": miss, "simulations": self.launcher.simulations})
        return landing

    def best(self) -> dict[str, float] | None:
        """The launched action with the least miss, None before any launch."""
        if not self.history:
            return None
        best = min(self.history, key=lambda h: h["miss"])
        return {k: best[k] for k in self.problem.names}

    def _on_bound(self, name: str, value: float) -> bool:
        lo, hi = self.problem.bounds[name]
        return min(value - lo, hi - value) <= ON_BOUND * (hi - lo)

    def out_of_budget(self, tolerance: float) -> Found:
        """The best launch when the budget ran out (see :meth:`stopped`)."""
        return self.stopped(tolerance, f"budget of {self.budget} simulations used")

    def stopped(self, tolerance: float, reason: str) -> Found:
        """The best launch when a solver stopped: converged if within ``tolerance`` (m),
        unreachable if it misses from a bound of a free component."""
        best = self.best()
        miss = min((h["miss"] for h in self.history), default=math.inf)
        message = f"{reason} (best miss {miss:.3g} m)"
        if miss <= tolerance:
            return Found(best, converged=True, message=message, history=self.history)
        on_bound = best is not None and any(self._on_bound(k, best[k]) for k in self.free)
        if on_bound:
            message += ", against a bound of the box: the target lies beyond its reach"
        return Found(best, False, not on_bound, message, self.history)

    def residual(self, x: np.ndarray) -> np.ndarray:
        r = self.landing(x)[: self.rows] - _padded(self.target)[: self.rows]
        if self.tolerance is not None and math.hypot(*r) <= self.tolerance:
            raise _Hit(np.array(x, float))
        return r

    def jacobian(self, x: np.ndarray) -> np.ndarray:
        """d(residual)/dx, (rows, len(free))."""
        if self.derivatives == "exact":
            found = self.launcher.jacobian(self.action(x))
            if found is None:
                raise _Failed(np.array(x, float))
            return found[1][: self.rows][:, self.columns]
        base = self.landing(x)[: self.rows]
        jac = np.empty((self.rows, len(self.free)))
        for j, name in enumerate(self.free):
            lo, hi = self.problem.bounds[name]
            step = FD_STEP * (hi - lo)
            if x[j] + step > hi:  # stay in the box: step backwards at the upper bound
                step = -step
            shifted = np.array(x, float)
            shifted[j] += step
            jac[:, j] = (self.landing(shifted)[: self.rows] - base) / step
        return jac


def _padded(target: np.ndarray) -> np.ndarray:
    goal = np.zeros(2)
    goal[: len(target)] = target
    return goal


def _check_derivatives(derivatives: str) -> str:
    if derivatives not in DERIVATIVES:
        raise ValueError(f"derivatives must be one of {DERIVATIVES}, got {derivatives!r}")
    return derivatives


def _check_angle(problem: AimProblem, angle: float) -> float:
    lo, hi = problem.bounds["angle"]
    return check_range("angle", angle, lo, hi)


# ---------------------------------------------------------------------------------- seed
class SeedEnergySolver(InverseSolver):
    """The seed's energy method: the pull whose static hold stores the kinetic energy that a
    vacuum projectile from the ground at ``angle`` needs to reach the target's distance; with
    lateral targets, the yaw is the target's bearing. It ignores drag, the release height and
    the energy left in the structure, and is reported unreachable when the pull range of the
    box cannot store that energy, when the target lies behind the catapult (its projectile
    flies forwards) or when its bearing needs a yaw outside the box. Costs static solves and
    the check launch."""

    name = "seed_energy"

    def __init__(self, angle: float = SEED_ANGLE) -> None:
        self.angle = check_range("angle", angle, 0.0, math.pi / 2, lo_inclusive=False)

    def _solve(self, problem: AimProblem, target: np.ndarray, launcher: Launcher) -> Found:
        angle = _check_angle(problem, self.angle)
        goal = _padded(target)
        distance = math.hypot(*goal)
        if goal[0] <= 0.0:
            return Found(
                None,
                converged=False,
                reachable=False,
                message=f"seed method: the target at x = {goal[0]:.4g} m is not in front of "
                "the catapult, and its projectile flies forwards",
            )
        yaw = math.atan2(goal[1], goal[0])
        if problem.lateral and not problem.bounds["yaw"][0] <= yaw <= problem.bounds["yaw"][1]:
            lo, hi = (math.degrees(b) for b in problem.bounds["yaw"])
            return Found(
                None,
                converged=False,
                reachable=False,
                message=f"seed method: the target's bearing {math.degrees(yaw):.3g} deg needs "
                f"a yaw outside [{lo:g}, {hi:g}] deg",
            )
        try:
            pull = seed_energy_pull(problem.scene, distance, angle)
        except ValueError as exc:
            return Found(None, converged=False, reachable=False, message=f"seed method: {exc}")
        lo, hi = problem.bounds["pull"]
        if not lo <= pull <= hi:
            return Found(
                None,
                converged=False,
                reachable=False,
                message=f"seed method: needs a pull of {pull:.4g} m, outside [{lo:g}, {hi:g}] m",
            )
        action = {"pull": pull, "angle": angle}
        if problem.lateral:
            action["yaw"] = yaw
        return Found(problem.clip(action), converged=True, message="energy balance")


class EnergyTable:
    """The seed's energy method with the hold's stored energy tabulated once: ``pull(distance)``
    is the pull (m) whose hold stores the kinetic energy a vacuum projectile from the ground at
    ``angle`` needs for ``distance`` (m), by a cubic spline of log energy over log pull through
    ``points`` static holds (made at construction; ``build_wall_time`` s). Pulls outside the
    box are clipped. A cheap start for local solvers: no launch and no static solve per target.
    """

    def __init__(self, problem: AimProblem, angle: float, points: int = 12) -> None:
        self.angle = _check_angle(problem, angle)
        points = check_int_at_least("points", points, 4)
        started = time.perf_counter()
        self.pulls = np.geomspace(*problem.bounds["pull"], points)
        scene = y_scene(problem.scene)
        energies = [scene.stored_energy(p, self.angle) for p in self.pulls]
        self.spline = CubicSpline(np.log(energies), np.log(self.pulls))
        self.scene, self.pull_range = problem.scene, tuple(problem.bounds["pull"])
        self.params = problem.scene.params
        self.build_wall_time = time.perf_counter() - started

    def fits(self, problem: AimProblem) -> bool:
        """Whether the table was made for this problem's scene and pull range."""
        return problem.scene is self.scene and tuple(problem.bounds["pull"]) == self.pull_range

    def pull(self, distance: float) -> float:
        p = self.params
        sine = max(math.sin(2.0 * self.angle), 1e-3)
        needed = 0.5 * p.bird_mass * p.gravity * max(distance, 1e-3) / sine
        return float(np.clip(np.exp(self.spline(np.log(needed))), self.pulls[0], self.pulls[-1]))


# ---------------------------------------------------------------------------------- Brent
class BrentSolver(InverseSolver):
    """Brent's method (``scipy.optimize.brentq``) on the pull at a fixed pull ``angle``: the
    range grows with the pull, so the ends of the pull range bracket every target the angle
    reaches; others are reported unreachable at that angle. Downrange targets only (no yaw).

    Args:
        angle: rad. tolerance: stop at a miss within this (m). max_simulations: budget.
    """

    name = "brent"

    def __init__(
        self,
        angle: float = DEFAULT_ANGLE,
        tolerance: float = DEFAULT_TOLERANCE,
        max_simulations: int = 40,
    ) -> None:
        self.angle = check_range("angle", angle, 0.0, math.pi / 2)
        self.tolerance = check_positive("tolerance", tolerance)
        self.max_simulations = check_int_at_least("max_simulations", max_simulations, 3)

    def _solve(self, problem: AimProblem, target: np.ndarray, launcher: Launcher) -> Found:
        if problem.lateral:
            raise ValueError("BrentSolver aims downrange targets only: use NewtonSolver for yaw")
        angle = _check_angle(problem, self.angle)
        sim = Simulated(
            problem,
            launcher,
            target,
            ("pull",),
            {"angle": angle},
            "fd",
            self.tolerance,
            self.max_simulations,
        )
        lo, hi = problem.bounds["pull"]
        try:
            f_lo = sim.residual(np.array([lo]))[0]
            f_hi = sim.residual(np.array([hi]))[0]
            if f_lo > 0.0 or f_hi < 0.0:
                reach = (target[0] + f_lo, target[0] + f_hi)
                return Found(
                    None,
                    converged=False,
                    reachable=False,
                    message=f"outside the {reach[0]:.4g} to {reach[1]:.4g} m reached at "
                    f"{math.degrees(angle):g} deg",
                    history=sim.history,
                )
            pull, info = brentq(
                lambda p: sim.residual(np.array([p]))[0],
                lo,
                hi,
                xtol=1e-12,
                full_output=True,
                disp=False,
            )
        except _Hit as hit:
            return Found(sim.action(hit.vector), True, message="hit", history=sim.history)
        except _Failed as failed:
            return _failed_found(sim, failed)
        except _Budget:
            return sim.out_of_budget(self.tolerance)
        return Found(
            sim.action(np.array([pull])),
            converged=False,
            message=f"brentq stopped ({info.flag}) before the tolerance",
            history=sim.history,
        )


def _failed_found(sim: Simulated, failed: _Failed) -> Found:
    return Found(
        None,
        converged=False,
        message=f"a launch failed at {sim.action(failed.vector)}",
        history=sim.history,
    )


# ---------------------------------------------------------------------------------- Newton
class NewtonSolver(InverseSolver):
    """Newton's method on the full simulator for the pull (and the yaw with lateral targets) at
    a fixed pull angle, inside the bounds (``scipy.optimize.least_squares``, trust-region
    reflective; on a square system its Gauss-Newton step is Newton's).

    Args:
        derivatives: ``"fd"`` (forward differences, ``FD_STEP`` of each range) or ``"exact"``
            (``physics.scenes.sensitivity.launch_jacobian``, one simulation for value and Jacobian).
        angle: pull angle (rad) when there is no ``initial`` guess.
        initial: callable target -> physical action (e.g. a policy's): the start, whose angle
            is kept. Default: the seed's energy method at ``angle`` (static solves only),
            or the middle of the pull range if that fails.
        tolerance: stop at a miss within this (m). max_simulations: budget.
        name: the method's name in reports (default ``newton_fd`` / ``newton_exact``).

    A target it cannot reach within the box stops it against a bound: reported unreachable.
    """

    name = "newton"

    def __init__(
        self,
        derivatives: str = "fd",
        *,
        angle: float = DEFAULT_ANGLE,
        initial: Guess | None = None,
        tolerance: float = DEFAULT_TOLERANCE,
        max_simulations: int = 30,
        name: str | None = None,
    ) -> None:
        self.derivatives = _check_derivatives(derivatives)
        self.angle = check_range("angle", angle, 0.0, math.pi / 2)
        self.initial = initial
        self.tolerance = check_positive("tolerance", tolerance)
        self.max_simulations = check_int_at_least("max_simulations", max_simulations, 2)
        self.name = name or f"newton_{derivatives}"
        self._energy: EnergyTable | None = None

    def start(self, problem: AimProblem, target: np.ndarray) -> dict[str, float]:
        """The initial action (physical units, clipped into the bounds)."""
        if self.initial is not None:
            return problem.clip(self.initial(target))
        return energy_start(problem, target, self._table(problem))

    def _table(self, problem: AimProblem) -> EnergyTable:
        if self._energy is None or not self._energy.fits(problem):
            self._energy = EnergyTable(problem, self.angle)
        return self._energy

    def _solve(self, problem: AimProblem, target: np.ndarray, launcher: Launcher) -> Found:
        start = self.start(problem, target)
        free = ("pull", "yaw") if problem.lateral else ("pull",)
        fixed = {k: v for k, v in start.items() if k not in free}
        sim = Simulated(
            problem,
            launcher,
            target,
            free,
            fixed,
            self.derivatives,
            self.tolerance,
            self.max_simulations,
        )
        x0 = np.array([start[k] for k in free])
        lo = np.array([problem.bounds[k][0] for k in free])
        hi = np.array([problem.bounds[k][1] for k in free])
        try:
            out = least_squares(
                sim.residual,
                x0,
                jac=sim.jacobian,
                bounds=(lo, hi),
                x_scale=hi - lo,
                method="dogbox",
                xtol=1e-12,
                ftol=1e-12,
                gtol=1e-12,
            )
        except _Hit as hit:
            return Found(sim.action(hit.vector), True, message="hit", history=sim.history)
        except _Failed as failed:
            return _failed_found(sim, failed)
        except _Budget:
            return sim.out_of_budget(self.tolerance)
        action = sim.action(out.x)
        if np.any(out.active_mask != 0):
            return Found(
                action,
                converged=False,
                reachable=False,
                message="the target lies beyond the box at this angle: stopped against the "
                f"bound of {[free[i] for i in np.flatnonzero(out.active_mask)]}",
                history=sim.history,
            )
        return Found(
            action,
            converged=False,
            message=f"least_squares stopped ({out.message}) before the tolerance",
            history=sim.history,
        )


# ---------------------------------------------------------------------------------- secant
class SecantSolver(NewtonSolver):
    """The secant method (``scipy.optimize.root_scalar(method="secant")``) on the pull at a
    fixed pull angle: Newton's method with the derivative from the last two launches, so one
    simulation per step after the first two. Downrange targets only; the start as for
    :class:`NewtonSolver`, the second point ``SECANT_OFFSET`` of the pull range beyond it.
    Pulls beyond the box are clipped into it; a target it cannot reach leaves it stalled
    against a bound (reported unreachable)."""

    name = "secant"

    def __init__(self, **kwargs) -> None:
        super().__init__("fd", name=kwargs.pop("name", "secant"), **kwargs)

    def _solve(self, problem: AimProblem, target: np.ndarray, launcher: Launcher) -> Found:
        if problem.lateral:
            raise ValueError("SecantSolver aims downrange targets only: use NewtonSolver for yaw")
        start = self.start(problem, target)
        sim = Simulated(
            problem,
            launcher,
            target,
            ("pull",),
            {"angle": start["angle"]},
            "fd",
            self.tolerance,
            self.max_simulations,
        )
        lo, hi = problem.bounds["pull"]
        step = SECANT_OFFSET * (hi - lo)
        x1 = start["pull"] + step if start["pull"] + step <= hi else start["pull"] - step
        try:
            with warnings.catch_warnings():  # a stall against a bound is reported below
                warnings.simplefilter("ignore", RuntimeWarning)
                out = root_scalar(
                    lambda p: sim.residual(np.array([p]))[0],
                    x0=start["pull"],
                    x1=x1,
                    method="secant",
                    xtol=1e-12,
                    maxiter=self.max_simulations,
                )
        except _Hit as hit:
            return Found(sim.action(hit.vector), True, message="hit", history=sim.history)
        except _Failed as failed:
            return _failed_found(sim, failed)
        except _Budget:
            return sim.out_of_budget(self.tolerance)
        return sim.stopped(self.tolerance, f"secant stopped ({out.flag})")


def energy_start(problem: AimProblem, target: np.ndarray, table: EnergyTable) -> dict[str, float]:
    """The energy method's action from ``table`` (its angle), yawed to the target's bearing
    with lateral targets."""
    goal = _padded(target)
    action = {"pull": table.pull(math.hypot(*goal)), "angle": table.angle}
    if problem.lateral:
        action["yaw"] = math.atan2(goal[1], goal[0])
    return problem.clip(action)
