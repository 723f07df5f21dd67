"""Newton-Raphson with a backtracking line search, for statics and implicit time steps."""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from physics.banded import BandMatrix, SingularMatrixError
from physics.model import Evaluation


@dataclass(frozen=True)
class NewtonOptions:
    """Tolerances of the Newton solver.

    Attributes:
        rtol: converged when the residual norm is below ``rtol`` times the reference force...
        xtol: ...and the last correction is below ``xtol`` times the reference length.
        max_iter: iterations before giving up.
        max_backtracks: step halvings of the line search.
    """

    rtol: float = 1e-6
    xtol: float = 1e-4
    max_iter: int = 30
    max_backtracks: int = 8


DEFAULT_NEWTON = NewtonOptions()


@dataclass
class LoadControl:
    """Displacement control of one load: its size is an unknown of the Newton solve.

    The residual includes ``-multiplier * pattern``; the solve also enforces
    ``direction . y == target`` (bordered Newton: two back substitutions per iteration).

    Attributes:
        pattern: the load per unit multiplier (N per DOF).
        direction: the measured combination of DOFs.
        target: the value it must reach (m).
        multiplier: current size of the load (N); updated in place by the solve.
    """

    pattern: np.ndarray
    direction: np.ndarray
    target: float
    multiplier: float = 0.0


@dataclass(frozen=True)
class NewtonResult:
    """Outcome of one Newton solve (residuals in N)."""

    y: np.ndarray
    evaluation: Evaluation
    iterations: int
    residual_norm: float
    converged: bool
    message: str


def newton_solve(
    evaluate: Callable[[np.ndarray, BandMatrix | None], Evaluation],
    y0: np.ndarray,
    jacobian: BandMatrix,
    *,
    force_scale: float,
    length_scale: float,
    force_floor: float = 0.0,
    options: NewtonOptions = DEFAULT_NEWTON,
    control: LoadControl | None = None,
) -> NewtonResult:
    """Solve ``residual(y) = 0`` from ``y0``.

    Converged when the correction is below ``xtol * length_scale`` and the residual norm below
    ``max(rtol * max(force_scale, |r(y0)|), force_floor)``: the residual of a stiff rod cannot
    drop below the round-off of its axial forces. The line search backtracks until the
    incremental potential satisfies Armijo's condition or the residual norm decreases. With a
    ``control`` the potential is no merit function and the start may have zero residual, so
    full steps are taken (backtracking only away from non-finite values).

    A full step that should converge (small enough, and the residual's quadratic rate predicts
    it below a tenth of the tolerance; on the first iteration, with no rate yet, a small enough
    step alone) is evaluated without its Jacobian, which is assembled only if the iterations go
    on: the returned evaluation then has ``jacobian=None``.
    """
    y = y0.copy()
    ev = evaluate(y, jacobian)
    r_norm = _norm(ev.residual)
    if not math.isfinite(r_norm):
        return NewtonResult(y, ev, 0, r_norm, False, "non-finite residual at the initial guess")
    r_tol = max(options.rtol * max(force_scale, r_norm), force_floor)
    x_tol = options.xtol * length_scale
    prev_norm = math.inf  # no rate before the first step: _predicted gives 0
    for it in range(1, options.max_iter + 1):
        try:
            dy = jacobian.solve(-ev.residual)
            d_lam = 0.0
            if control is not None:
                dy, d_lam = _border(jacobian, control, y, dy)
        except SingularMatrixError as exc:
            return NewtonResult(y, ev, it, r_norm, False, str(exc))
        dy_max = float(np.abs(dy).max())
        if not math.isfinite(dy_max + d_lam):
            return NewtonResult(y, ev, it, r_norm, False, "non-finite Newton correction")
        slope = None  # directional derivative of the potential, computed if needed
        lam0 = control.multiplier if control is not None else 0.0
        lean = control is None and dy_max <= x_tol and _predicted(r_norm, prev_norm) <= 0.1 * r_tol
        alpha = 1.0
        for _ in range(options.max_backtracks + 1):
            trial = y + dy if alpha == 1.0 else y + alpha * dy
            if control is not None:
                control.multiplier = lam0 + alpha * d_lam
            ev_trial = evaluate(trial, None if lean and alpha == 1.0 else jacobian)
            n_trial = _norm(ev_trial.residual)
            if math.isfinite(n_trial) and math.isfinite(ev_trial.potential):
                if control is not None:
                    break  # full bordered steps; continuation keeps them small
                if n_trial <= (1.0 - 1e-4 * alpha) * r_norm:
                    break
                if slope is None:
                    slope = float(ev.residual @ dy)
                if slope < 0 and ev_trial.potential <= ev.potential + 1e-4 * alpha * slope:
                    break
            alpha *= 0.5
        else:
            if not math.isfinite(n_trial):
                return NewtonResult(y, ev, it, r_norm, False, "residual non-finite along the step")
        y, ev, prev_norm, r_norm = trial, ev_trial, r_norm, n_trial
        if alpha * dy_max <= x_tol and r_norm <= r_tol:
            return NewtonResult(y, ev, it, r_norm, True, "converged")
        if ev.jacobian is None:
            ev = evaluate(y, jacobian)
    return NewtonResult(y, ev, options.max_iter, r_norm, False, "maximum iterations reached")


def _predicted(r_norm: float, prev_norm: float) -> float:
    """The next residual norm if convergence is quadratic: the rate squares each iteration."""
    return r_norm * (r_norm / prev_norm) ** 2


def _norm(v: np.ndarray) -> float:
    return math.sqrt(float(v @ v))


def _border(jacobian: BandMatrix, control: LoadControl, y: np.ndarray, a: np.ndarray):
    """Newton correction of the bordered system ``[J, -p; d^T, 0] [dy; dlam] = [-r; gap]``."""
    b = jacobian.resolve(control.pattern)
    gap = control.target - float(control.direction @ y)
    d_lam = (gap - float(control.direction @ a)) / float(control.direction @ b)
    return a + d_lam * b, d_lam
