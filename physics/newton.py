"""Newton-Raphson with full, watched steps, for statics and implicit time steps."""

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
        rtol: converged when the residual norm is below ``rtol`` times the force the structure
            carries (loads, reactions, inertia; or below the round-off level)...
        xtol: ...and the last correction is below ``xtol`` times the structure's size.
        max_iter: iterations before giving up.
        max_backtracks: step halvings away from non-finite values.
    """

    rtol: float = 1e-6
    xtol: float = 1e-12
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
    tolerance: Callable[[np.ndarray, Evaluation], tuple[float, float]],
    length_scale: float,
    options: NewtonOptions = DEFAULT_NEWTON,
    control: LoadControl | None = None,
) -> NewtonResult:
    """Solve ``residual(y) = 0`` from ``y0`` by Newton's method with full steps.

    ``tolerance(y, evaluation)`` gives the residual tolerance and the residual's round-off level
    (N; see :meth:`physics.model.Model.residual_tolerance`). An iterate ``y`` is converged
    when its residual norm is within the tolerance and the Newton correction *at* ``y``, the
    estimate of ``y``'s own error, is at most ``xtol * length_scale`` in every component, or,
    with the residual at its round-off level, stops contracting (see :func:`_converged`). The
    correction is the next Newton step, or the simplified one (see below). ``y`` itself is
    returned.
    Neither test involves the starting point, and the correction test sees errors in soft modes
    that the residual of stiff springs hides below its round-off.

    Steps are not damped by a merit function: for rods that are stiff in stretch, a Newton step
    that turns edges lengthens them to first order, so any merit (energy or residual) rises
    steeply along it although the next step restores the lengths; a line search on it then
    creeps. Full steps converge in a few iterations (``docs/engine.md``, "Convergence"). The
    iteration is watched instead: if the correction grows in two successive iterations the
    solve stops as diverging, and the caller (load stepping, time-step control) retries with a
    smaller step. A step is halved only while it leads to non-finite values or a singular
    Jacobian.

    Once the corrections contract, a step is evaluated without its Jacobian and the next
    correction is the simplified one, with the factors of the last Jacobian (a back
    substitution); such chord steps go on while they pay (:func:`_chord_pays`), else the
    Jacobian is assembled again. Near a solution one Jacobian then serves the last two or
    three iterations. The returned evaluation
    has ``jacobian=None``: ``jacobian`` holds the LU factors of a Jacobian.
    """
    y = y0.copy()
    ev = evaluate(y, jacobian)
    r_norm = _norm(ev.residual)
    if not math.isfinite(r_norm):
        return NewtonResult(y, ev, 0, r_norm, False, "non-finite residual at the initial guess")
    try:
        dy, d_lam = _correction(jacobian, control, y, ev.residual, factorise=True)
    except SingularMatrixError as exc:
        return NewtonResult(y, ev, 0, r_norm, False, str(exc))
    x_tol = options.xtol * length_scale
    prev_dy, growths = math.inf, 0
    for it in range(options.max_iter + 1):
        dy_max = float(np.abs(dy).max())
        if not math.isfinite(dy_max + d_lam):
            return NewtonResult(y, ev, it, r_norm, False, "non-finite Newton correction")
        if _converged(y, ev, r_norm, dy_max, prev_dy, x_tol, tolerance):
            # the band now holds the factors of a Jacobian, not the matrix
            return NewtonResult(y, ev._replace(jacobian=None), it, r_norm, True, "converged")
        if it == options.max_iter:
            break
        growths = growths + 1 if dy_max > prev_dy else 0
        if growths == 2:
            return NewtonResult(
                y, ev, it, r_norm, False, "diverging: the correction grew twice in succession"
            )
        lean = it == 0 or dy_max <= 0.5 * prev_dy  # contracting: the factors may serve again
        prev_dy = dy_max
        step = _full_step(evaluate, jacobian, control, y, dy, d_lam, lean, options)
        if isinstance(step, str):
            return NewtonResult(y, ev, it, r_norm, False, step)
        y, ev, dy, d_lam, simplified = step
        r_norm = _norm(ev.residual)
        if simplified and not _chord_pays(float(np.abs(dy).max()), prev_dy, x_tol):
            ev = evaluate(y, jacobian)  # the old factors contract too slowly: Newton again
            try:
                dy, d_lam = _correction(jacobian, control, y, ev.residual, factorise=True)
            except SingularMatrixError as exc:
                return NewtonResult(y, ev, it + 1, r_norm, False, str(exc))
    return NewtonResult(y, ev, options.max_iter, r_norm, False, "maximum iterations reached")


def _full_step(evaluate, jacobian, control, y, dy, d_lam, lean, options):
    """The Newton step from ``y``: ``(y_new, evaluation, correction at y_new, its multiplier
    change, whether that correction is the simplified one)``, or a failure message.

    The full step, evaluated without its Jacobian when ``lean`` (the correction at the new
    point is then the simplified one, with the current factors); it is halved while it leads to
    a non-finite residual or a singular Jacobian (e.g. a tension-only cable gone slack).
    """
    lam0 = control.multiplier if control is not None else 0.0
    alpha = 1.0
    for _ in range(options.max_backtracks + 1):
        trial = y + dy if alpha == 1.0 else y + alpha * dy
        if control is not None:
            control.multiplier = lam0 + alpha * d_lam
        simplified = lean and alpha == 1.0
        ev = evaluate(trial, None if simplified else jacobian)
        if math.isfinite(_norm(ev.residual)) and math.isfinite(ev.potential):
            try:
                dy_new, d_lam_new = _correction(
                    jacobian, control, trial, ev.residual, factorise=not simplified
                )
                return trial, ev, dy_new, d_lam_new, simplified
            except SingularMatrixError:
                pass
        alpha *= 0.5
    if control is not None:
        control.multiplier = lam0
    return "no point along the Newton step with a finite residual and a regular Jacobian"


def _chord_pays(dy_max: float, prev_dy: float, x_tol: float) -> bool:
    """Whether chord steps (the same factors) should go on after a correction of ``dy_max``
    that followed one of ``prev_dy``: while they contract at least tenfold and, at that rate,
    converge within two more steps (a chord step costs a residual and a back substitution,
    less than half an assembled Jacobian and its factorisation)."""
    rate = dy_max / prev_dy
    return rate <= 0.1 and dy_max * rate * rate <= x_tol


def _converged(y, ev, r_norm, dy_max, prev_dy, x_tol, tolerance) -> bool:
    """The convergence test of :func:`newton_solve` at ``y`` with correction ``dy_max``.

    Where the residual is at its round-off level and the correction no longer contracts
    (``dy_max > prev_dy / 2``: Newton's quadratic convergence would have shrunk a true error
    far more), the correction is round-off too: ``y`` is as accurate as the arithmetic allows.
    """
    r_tol, round_off = tolerance(y, ev)
    if r_norm > r_tol:
        return False
    return dy_max <= x_tol or (r_norm <= round_off and 2.0 * dy_max > prev_dy)


def _correction(
    jacobian: BandMatrix,
    control: LoadControl | None,
    y: np.ndarray,
    residual: np.ndarray,
    *,
    factorise: bool,
) -> tuple[np.ndarray, float]:
    """The Newton correction ``(dy, d_multiplier)`` for ``residual`` at ``y``: with the matrix
    assembled in ``jacobian`` (factorised now), or with its last factors (``factorise=False``:
    the simplified correction)."""
    dy = jacobian.solve(-residual) if factorise else jacobian.resolve(-residual)
    if control is None:
        return dy, 0.0
    return _border(jacobian, control, y, dy)


def _norm(v: np.ndarray) -> float:
    return math.sqrt(float(v @ v))


def _border(jacobian: BandMatrix, control: LoadControl, y: np.ndarray, a: np.ndarray):
    """Newton correction of the bordered system ``[J, -p; d^T, 0] [dy; dlam] = [-r; gap]``."""
    b = jacobian.resolve(control.pattern)
    gap = control.target - float(control.direction @ y)
    d_lam = (gap - float(control.direction @ a)) / float(control.direction @ b)
    return a + d_lam * b, d_lam
