"""Static equilibrium with load and displacement stepping (continuation)."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from physics.banded import SingularMatrixError
from physics.errors import ConvergenceError
from physics.model import Model
from physics.newton import (
    DEFAULT_NEWTON,
    LoadControl,
    NewtonOptions,
    NewtonSystem,
    newton_solve,
)
from physics.state import Loads, RodState
from physics.validation import check_finite_array, check_int_at_least, check_nonnegative


@dataclass(frozen=True)
class Pull:
    """A hand pulling ``node`` along ``direction`` until it has moved ``distance`` (m) that way.

    The pulling force is a dead load along ``direction`` whose size the solve finds
    (displacement control); the node stays free across the pull, so a stiff beam is not
    stretched by a slightly wrong target point.
    """

    node: int
    direction: np.ndarray
    distance: float

    def __post_init__(self) -> None:
        d = check_finite_array("pull direction", self.direction)
        norm = float(np.linalg.norm(d))
        if norm == 0.0:
            raise ValueError("pull direction must be a non-zero vector")
        object.__setattr__(self, "direction", d / norm)
        check_nonnegative("pull distance", self.distance)


@dataclass(frozen=True)
class StaticResult:
    """An equilibrium and how it was reached.

    Attributes:
        state: the equilibrium (velocities zero).
        reactions: force (N) or torque (N m) that the supports exert, per DOF (zero on free DOFs).
        load_factors: the accepted continuation parameters, ending at 1.
        newton_iterations: total over all increments.
        residual_norm: of the last solve (N).
        pull_force: size of the pulling force of a :class:`Pull` (N), else 0.
        elastic: the stretch, bend and twist energies (J) of the equilibrium.
        model: the model that holds the equilibrium: the model solved, with the prescribed
            nodes held at their targets (:meth:`~physics.model.Model.holding`; the hand still
            holds them; :meth:`~physics.model.Model.released` lets them go).
    """

    state: RodState
    reactions: np.ndarray
    load_factors: list[float]
    newton_iterations: int
    residual_norm: float
    pull_force: float = 0.0
    elastic: np.ndarray = field(default_factory=lambda: np.zeros(3))
    model: Model | None = None

    @property
    def elastic_energy(self) -> float:
        """The elastic energy (J) of the equilibrium, as :meth:`Model.elastic_energy` gives it."""
        stretch, bend, twist = (float(e) for e in self.elastic)
        return stretch + bend + twist


def solve_static(
    model: Model,
    state: RodState | None = None,
    *,
    loads: Loads | None = None,
    prescribed: dict[int, np.ndarray] | None = None,
    start_loads: Loads | None = None,
    pull: Pull | None = None,
    increments: int = 1,
    max_cuts: int = 8,
    options: NewtonOptions = DEFAULT_NEWTON,
) -> StaticResult:
    """Find the equilibrium under gravity and ``loads``, with nodes moved to ``prescribed``.

    From ``state`` (the rest shape by default), the dead load ramps linearly from ``start_loads``
    (zero by default) to gravity plus ``loads`` and each prescribed node moves on a straight line
    to its target, and a ``pull`` grows to its distance, over ``increments`` equal steps of the
    load factor; a step whose Newton solve fails is halved (up to ``max_cuts`` times) and then
    grown again. Raises
    :class:`~physics.errors.ConvergenceError` carrying the last equilibrium reached.

    ``model`` is not changed: the result's ``model`` is the one holding the ``prescribed``
    nodes at their targets.
    """
    check_int_at_least("increments", increments, 1)
    current = (model.rest_state() if state is None else state).copy()
    check_finite_array("state.q", current.q, (model.n_dofs,))
    current.v[:] = 0.0
    path = _LoadPath(model, current, loads, prescribed, start_loads, pull)
    jac = model.new_jacobian()
    lam, d_lam, min_d_lam = 0.0, 1.0 / increments, 1.0 / increments / 2**max_cuts
    factors, iterations, res = [], 0, None
    previous: tuple[float, np.ndarray] | None = None  # last accepted (factor, q): secant predictor
    while lam < 1.0 - 1e-14:
        step = min(d_lam, 1.0 - lam)
        guess = current.q.copy()
        if previous is not None:
            guess += (step / (lam - previous[0])) * (current.q - previous[1])
        accepted_force = path.pull_force
        res = path.solve(current.copy(), guess, lam + step, jac, options, tangent=False)
        iterations += res.iterations
        if not res.converged and previous is None and path.targets:
            path.pull_force = accepted_force  # again, from the linear response at the start
            res = path.solve(current.copy(), current.q.copy(), lam + step, jac, options, True)
            iterations += res.iterations
        on_path = previous is None or _stayed_on_path(res.y, guess, current.q)
        if res.converged and on_path:
            previous = (lam, current.q.copy())
            current = _accept(model, res, current.time)
            lam += step
            factors.append(lam)
            d_lam = min(1.5 * d_lam, 1.0 / increments)
            continue
        path.pull_force = accepted_force
        d_lam = step / 2
        if d_lam < min_d_lam:
            raise ConvergenceError(
                f"static solve failed: {res.message}",
                step=len(factors),
                time=lam,
                residual=res.residual_norm,
                partial=current,
            )
    model = path.held_model(current)
    full = model.assemble(
        current.q, current, dead_load=path.dead_load(1.0), end_moments=path.moments, constrain=False
    )
    # At equilibrium grad E - f_dead equals the support forces on the rod.
    reactions = np.where(model.fixed, full.residual, 0.0)
    return StaticResult(
        current,
        reactions,
        factors,
        iterations,
        0.0 if res is None else res.residual_norm,
        path.pull_force,
        full.elastic.copy(),
        model,
    )


class _LoadPath:
    """The loads, prescribed positions and pull as functions of the load factor in [0, 1]."""

    def __init__(self, model, state, loads, prescribed, start_loads, pull) -> None:
        self.model = model
        self.targets = {
            int(n): check_finite_array("prescribed position", p, (model.dim,))
            for n, p in (prescribed or {}).items()
        }
        self.starts = {n: state.q[model.node_dofs[n]].copy() for n in self.targets}
        for n in self.targets:
            self.model = self.model.holding(state, n, self.starts[n])
        zero = np.zeros(model.n_dofs)
        self.f_start = zero if start_loads is None else model.dead_load_vector(start_loads)
        self.f_end = model.dead_load_vector(loads)
        self.moments = loads.end_moments if loads is not None else {}
        self.pull = pull
        self.control = _pull_control(model, state, pull)
        self.pull_start = float(self.control.pattern @ state.q) if self.control else 0.0

    def held_model(self, state: RodState) -> Model:
        """The model holding the prescribed nodes where ``state`` has them. Along the path the
        model holds them where they started: a solve reads where they are from its guess (the
        held DOFs keep their values), not from the model."""
        model = self.model
        for n in self.targets:
            model = model.holding(state, n, state.q[model.node_dofs[n]].copy())
        return model

    @property
    def pull_force(self) -> float:
        return self.control.multiplier if self.control is not None else 0.0

    @pull_force.setter
    def pull_force(self, value: float) -> None:
        if self.control is not None:
            self.control.multiplier = value

    def dead_load(self, lam: float) -> np.ndarray:
        """Gravity and loads at factor ``lam``, plus the current pulling force (N)."""
        dead = (1.0 - lam) * self.f_start + lam * self.f_end
        if self.control is not None:
            dead = dead + self.control.multiplier * self.control.pattern
        return dead

    def solve(self, current: RodState, y0: np.ndarray, lam: float, jac, options, tangent: bool):
        """Newton solve of the equilibrium at factor ``lam`` from the guess ``y0``.

        With ``tangent`` the guess is the linear response at ``current`` to the moved
        prescribed nodes (:meth:`_tangent_guess`), the retry of a first load step that failed:
        moved alone, a prescribed node stretches its edges far, and Newton from there may
        diverge (a mesh 16 times finer than the Y catapult's did). It is not the first try:
        where the prescribed motion has a component that linear theory takes up by stretching
        (a cantilever's tip moved sideways and down), the linear response is far too
        compressed and leads Newton to another equilibrium.
        """
        model = self.model
        base = (1.0 - lam) * self.f_start + lam * self.f_end
        moments = {e: lam * m for e, m in self.moments.items()}
        moved = np.zeros(model.n_dofs)
        for n, target in self.targets.items():
            dofs = model.node_dofs[n]
            y0[dofs] = self.starts[n] + lam * (target - self.starts[n])
            moved[dofs] = y0[dofs] - current.q[dofs]
        if tangent and moved.any():
            y0 = self._tangent_guess(current, moved, base, moments, jac)
        if self.control is not None:
            self.control.target = self.pull_start + lam * self.pull.distance
        system = NewtonSystem(current, dead_load=base, end_moments=moments)
        return newton_solve(model, system, y0, jac, options=options, control=self.control)

    def _tangent_guess(self, current, moved, dead, moments, jac) -> np.ndarray:
        """``current`` moved by one Newton step of the problem linearised there, with the
        prescribed DOFs displaced by ``moved``: ``J dy = -(r + K_fp moved)``, ``K_fp moved`` a
        directional difference of the residual over a step small enough to stay linear."""
        model = self.model
        ev = model.assemble(current.q, current, dead_load=dead, end_moments=moments, jacobian=jac)
        h = 1e-6 * float(model.rest_length.min()) / float(np.abs(moved).max())
        nudged = model.assemble(current.q + h * moved, current, dead_load=dead, end_moments=moments)
        coupling = (nudged.residual - ev.residual) / h
        try:
            return current.q + jac.solve(-(ev.residual + coupling)) + moved
        except SingularMatrixError:  # no tangent to follow: move the prescribed nodes alone
            return current.q + moved


def _stayed_on_path(y: np.ndarray, guess: np.ndarray, start: np.ndarray) -> bool:
    """Whether a load step's equilibrium ``y`` is the one its (secant) predictor aimed at:
    Newton moved it from the ``guess`` by at most twice the predicted motion from the
    ``start``. A soft
    structure has more than one equilibrium for a load; a step so long that the corrector
    travels further than the predictor may land on another branch (the paper Y at 30 degree
    arms stored 3.4 J instead of 2.1 J with its 5 pull steps), and is halved instead."""
    predicted = float(np.abs(guess - start).max())
    return float(np.abs(y - guess).max()) <= 2.0 * predicted


def _pull_control(model: Model, state: RodState, pull: Pull | None) -> LoadControl | None:
    if pull is None:
        return None
    dofs = model.node_dofs[model._node(pull.node)]
    if pull.direction.shape != (model.dim,):
        raise ValueError(f"pull direction must have {model.dim} components")
    if model.fixed[dofs].any():
        raise ValueError("the pulled node must not be fixed or prescribed")
    pattern = np.zeros(model.n_dofs)
    pattern[dofs] = pull.direction
    return LoadControl(pattern, pattern, float(pattern @ state.q))


def _accept(model: Model, res, time: float) -> RodState:
    ev = res.frames
    return RodState(
        time=time,
        q=res.y.copy(),
        v=np.zeros(model.n_dofs),
        tangents=ev.tangents.copy(),
        directors=ev.directors.copy(),
        ref_twist=ev.ref_twist.copy(),
        edge_angles=ev.edge_angles.copy(),
    )
