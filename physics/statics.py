"""Static equilibrium with load and displacement stepping (continuation)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from physics.errors import ConvergenceError
from physics.model import Model
from physics.newton import DEFAULT_NEWTON, LoadControl, NewtonOptions, newton_solve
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
    """

    state: RodState
    reactions: np.ndarray
    load_factors: list[float]
    newton_iterations: int
    residual_norm: float
    pull_force: float = 0.0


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
    load factor; a step whose Newton solve
    fails is halved (up to ``max_cuts`` times) and then grown again. Raises
    :class:`~physics.errors.ConvergenceError` carrying the last equilibrium reached.
    """
    check_int_at_least("increments", increments, 1)
    current = (model.rest_state() if state is None else state).copy()
    check_finite_array("state.q", current.q, (model.n_dofs,))
    current.v[:] = 0.0
    targets = {
        int(n): check_finite_array("prescribed position", p, (model.dim,))
        for n, p in (prescribed or {}).items()
    }
    starts = {n: current.q[model.node_dofs[n]].copy() for n in targets}
    for n in targets:
        model.prescribe(current, n, starts[n])
    f_start = np.zeros(model.n_dofs) if start_loads is None else model.dead_load_vector(start_loads)
    f_end = model.dead_load_vector(loads)
    moments = loads.end_moments if loads is not None else {}
    control = _pull_control(model, current, pull)
    pull_start = float(control.pattern @ current.q) if control is not None else 0.0
    jac = model.new_jacobian()
    lam, d_lam, min_d_lam = 0.0, 1.0 / increments, 1.0 / increments / 2**max_cuts
    factors, iterations, res = [], 0, None
    previous: tuple[float, np.ndarray] | None = None  # last accepted (factor, q): secant predictor
    while lam < 1.0 - 1e-14:
        step = min(d_lam, 1.0 - lam)
        trial_lam = lam + step
        guess = current.q.copy()
        if previous is not None:
            guess += (step / (lam - previous[0])) * (current.q - previous[1])
        accepted_force = control.multiplier if control is not None else 0.0
        res = _solve_increment(
            model,
            current,
            guess,
            targets,
            starts,
            trial_lam,
            f_start,
            f_end,
            moments,
            jac,
            options,
            control,
            pull,
            pull_start,
        )
        iterations += res.iterations
        if not res.converged and control is not None:
            control.multiplier = accepted_force
        if res.converged:
            previous = (lam, current.q.copy())
            current = _accept(model, res, current.time)
            lam = trial_lam
            factors.append(lam)
            d_lam = min(1.5 * d_lam, 1.0 / increments)
            continue
        d_lam = step / 2
        if d_lam < min_d_lam:
            raise ConvergenceError(
                f"static solve failed: {res.message}",
                step=len(factors),
                time=lam,
                residual=res.residual_norm,
                partial=current,
            )
    pull_force = control.multiplier if control is not None else 0.0
    if control is not None:
        f_end = f_end + pull_force * control.pattern
    full = model.evaluate(current.q, current, dead_load=f_end, end_moments=moments, constrain=False)
    # At equilibrium grad E - f_dead equals the support forces on the rod.
    reactions = np.where(model.fixed, full.residual, 0.0)
    return StaticResult(
        current,
        reactions,
        factors,
        iterations,
        0.0 if res is None else res.residual_norm,
        pull_force,
    )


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


def _solve_increment(
    model,
    current,
    y0,
    targets,
    starts,
    lam,
    f_start,
    f_end,
    moments,
    jac,
    options,
    control,
    pull,
    pull_start,
):
    for n, target in targets.items():
        dofs = model.node_dofs[n]
        y0[dofs] = starts[n] + lam * (target - starts[n])
        model.prescribe(current, n, y0[dofs])
    dead = (1.0 - lam) * f_start + lam * f_end
    scaled_moments = {e: lam * m for e, m in moments.items()}
    if control is not None:
        control.target = pull_start + lam * pull.distance

    def evaluate(y, jacobian):
        load = dead if control is None else dead + control.multiplier * control.pattern
        return model.evaluate(
            y, current, dead_load=load, end_moments=scaled_moments, jacobian=jacobian
        )

    return newton_solve(
        evaluate,
        y0,
        jac,
        force_scale=float(np.linalg.norm(dead)),
        length_scale=model.length_scale,
        force_floor=model.force_floor,
        options=options,
        control=control,
    )


def _accept(model: Model, res, time: float) -> RodState:
    ev = res.evaluation
    return RodState(
        time=time,
        q=res.y.copy(),
        v=np.zeros(model.n_dofs),
        tangents=ev.tangents.copy(),
        directors=ev.directors.copy(),
        ref_twist=ev.ref_twist.copy(),
        edge_angles=ev.edge_angles.copy(),
    )
