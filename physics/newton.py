"""Newton-Raphson with full, watched steps, for statics and implicit time steps.

The iteration runs compiled (:func:`_newton`, numba, inside the time step's compiled call
:func:`physics.dynamics._step_kernel`, which static solves make without a scheme), with the
model's assembly kernel and LAPACK's band factorisation called from inside, so no Python runs per
iteration; :func:`newton_solve` is its front.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property

import numpy as np
from numba import njit

from physics.assembly import assembly_kernel
from physics.banded import LAPACK, BandMatrix, band_factor, band_solve
from physics.jit import compiled_only
from physics.model import Evaluation, Model
from physics.state import RodState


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
    xtol: float = 1e-10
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
class NewtonSystem:
    """The system ``c M (y - y_tilde) + grad E(y) - f_dead - f_moments(y) = 0`` of one solve.

    Attributes:
        source: the state the frames are transported from.
        mass_coefficient: ``c`` (1/s^2), 0 in statics.
        y_tilde: the inertial target (model DOF order); None in statics.
        dead_load: dead load (N per DOF); the pulling force of a ``LoadControl`` is added.
        end_moments: edge -> in-plane moment (N m), planar models only.
    """

    source: RodState
    mass_coefficient: float = 0.0
    y_tilde: np.ndarray | None = None
    dead_load: np.ndarray | None = None
    end_moments: dict[int, float] = field(default_factory=dict)


@dataclass(frozen=True)
class NewtonResult:
    """Outcome of one Newton solve.

    Attributes:
        y: the solution: the converged iterate plus its last correction (or, on failure, the
            last iterate).
        iterations: Newton steps taken.
        residual_norm: at the converged (or last) iterate (N).
        converged, message: the outcome.
        work: residual-only evaluations, evaluations with the Jacobian, factorisations and
            back substitutions.
        frames: tangents, directors, reference twists and edge angles at ``y`` (an
            :class:`~physics.model.Evaluation` with frames only: a converged static solve's
            from its compiled call, else :meth:`~physics.model.Model.frames_at`'s, computed
            when first asked for).
    """

    y: np.ndarray
    iterations: int
    residual_norm: float
    converged: bool
    message: str
    work: tuple[int, int, int, int]
    _model: Model = field(repr=False, compare=False)
    _source: RodState = field(repr=False, compare=False)
    _frames: tuple | None = field(default=None, repr=False, compare=False)

    @cached_property
    def frames(self) -> Evaluation:
        if self._frames is not None:
            return Evaluation(_EMPTY, 0.0, None, *self._frames)
        return self._model.frames_at(self.y, self._source)


def newton_solve(
    model: Model,
    system: NewtonSystem,
    y0: np.ndarray,
    jacobian: BandMatrix,
    *,
    options: NewtonOptions = DEFAULT_NEWTON,
    control: LoadControl | None = None,
    reuse: bool = False,
) -> NewtonResult:
    """Solve ``system`` for the model's coordinates from ``y0`` by Newton's method.

    Convergence (``docs/engine.md``, "Convergence"): an iterate ``y`` is converged when its
    residual norm is within ``rtol`` times the force the structure carries or at its round-off
    level (:func:`_tolerance`), and the Newton correction *at*
    ``y``, the estimate of ``y``'s own error, is at most ``xtol`` times the structure's size in
    every component, or, with the residual at its round-off level, stops contracting
    (:func:`_converged`). ``y`` plus that correction is returned. Neither test involves the
    starting point,
    and the correction test sees errors in soft modes that the residual of stiff springs hides
    below its round-off.

    Steps are not damped by a merit function: for rods that are stiff in stretch, a Newton step
    that turns edges lengthens them to first order, so any merit (energy or residual) rises
    steeply along it although the next step restores the lengths; a line search on it then
    creeps. Full steps converge in a few iterations. The iteration is watched instead: if the
    correction grows in two successive iterations the solve stops as diverging, and the caller
    (load stepping, time-step control) retries with a smaller step. A step is halved only while
    it leads to non-finite values or a singular Jacobian.

    Once the corrections contract, a step is evaluated without its Jacobian and the next
    correction is the simplified one, with the factors of the last Jacobian (a back
    substitution); such chord steps go on while they pay (:func:`_chord_pays`), else the
    Jacobian is assembled again. Afterwards ``jacobian`` holds the LU factors of a Jacobian near
    the solution.

    With ``reuse`` (and ``jacobian.factored``) the solve starts from the factors ``jacobian``
    holds, those of a nearby system with the same mass coefficient and fixed DOFs (the last
    time step's): its first corrections are chord steps, and a Jacobian is assembled only when
    they do not pay.

    With a ``control`` the pulling force is an unknown too (a bordered system); its
    ``multiplier`` is updated in place.
    """
    # the compiled solve is the time step's compiled call without a scheme (imported here:
    # physics.dynamics imports this module)
    from physics.dynamics import static_solve

    arguments = newton_arguments(model, system, y0, jacobian, options, control, reuse)
    frames = model.new_frames(1)
    returned = static_solve(model, arguments, frames)
    return newton_result(model, system, jacobian, control, returned, arguments,
                         tuple(f[0] for f in frames))  # fmt: skip


def newton_arguments(
    model: Model,
    system: NewtonSystem,
    y0: np.ndarray,
    jacobian: BandMatrix,
    options: NewtonOptions,
    control: LoadControl | None,
    reuse: bool,
) -> tuple:
    """The arguments of :func:`_newton` for :func:`newton_solve` (``y0`` copied into its
    first buffer): for compiled code that runs the solve itself (a time step)."""
    kept = jacobian.workspace.get("newton_arguments")
    if kept is None or not (
        kept[0] is model and kept[1] is model.fixed_dofs and kept[2] is options
    ):
        kept = _fixed_arguments(model, jacobian, options)
    _, fixed_dofs, _, geometry, mass, scales, x_tol, max_iter, max_backtracks, band, buffers = kept
    y_tilde = y0 if system.y_tilde is None else system.y_tilde
    base = model.gravity_vector if system.dead_load is None else system.dead_load
    if control is not None:
        pattern, direction, multiplier = control.pattern, control.direction, control.multiplier
        dead = base + multiplier * pattern  # the kernel's to update with the multiplier
        controls = (True, pattern, direction, control.target, base)
    else:
        dead, multiplier, controls = base, 0.0, (False, _EMPTY, _EMPTY, 0.0, base)
    end_moments = system.end_moments
    moments = 0.0
    if end_moments:
        moments = sum(m * m for m in end_moments.values()) / model.length_scale**2
    moment_edges, moment_values = model._moment_arrays(end_moments)
    c = float(system.mass_coefficient)
    buffers[0][0] = y0
    buffers[7].fill(0)  # the work counts start at 0
    source = system.source
    return (
        geometry,
        (source.tangents, source.directors, source.ref_twist, source.edge_angles),
        (mass, c, y_tilde, dead, fixed_dofs, True, moment_edges, moment_values),
        (*scales, moments),
        controls,
        multiplier,
        (x_tol, max_iter, max_backtracks, reuse and jacobian.factored),
        LAPACK,
        band,
        buffers,
    )


def newton_result(
    model: Model,
    system: NewtonSystem,
    jacobian: BandMatrix,
    control: LoadControl | None,
    returned: tuple,
    arguments: tuple,
    frames: tuple | None = None,
) -> NewtonResult:
    """The :class:`NewtonResult` of what :func:`_newton` ``returned`` on ``arguments``, with
    ``frames`` the frames at its solution where the compiled call filled them (a converged
    static solve); updates the control's multiplier and whether ``jacobian`` holds factors."""
    code, iterations, r_norm, multiplier, cur, _, factored = returned
    if control is not None:
        control.multiplier = multiplier
    jacobian.factored = factored
    buffers = arguments[-1]
    return NewtonResult(
        buffers[0][cur].copy(),
        iterations,
        r_norm,
        code == 0,
        MESSAGES[code],
        tuple(buffers[7].tolist()),
        model,
        system.source,
        frames if code == 0 else None,
    )


def _fixed_arguments(model: Model, jacobian: BandMatrix, options: NewtonOptions) -> tuple:
    """The arguments of :func:`_newton` that stay the same from one solve to the next on this
    model, matrix and options (geometry, mass, the tolerance's scales, settings, band,
    buffers), after the model, fixed DOFs and options they are built for: kept on ``jacobian``
    (:func:`newton_arguments` builds them again for another model, fixed DOFs or options). The
    buffers are kept by their shape, so a solve allocates nothing."""
    cache = jacobian.workspace
    n, n_fixed = model.n_dofs, len(model.fixed_dofs)
    key = ("newton", n, n_fixed, model.planar)
    if key not in cache:
        # a planar residual needs no frames: Newton's iterates get none (arrays of no rows)
        frames = (_NO_ROWS_2D, _NO_ROWS_3, _EMPTY, _EMPTY)
        cache[key] = (
            np.empty((2, n)),  # iterates
            np.empty((2, n)),  # residuals
            np.empty((2, n)),  # corrections
            (frames, frames) if model.planar else (model.new_frames(), model.new_frames()),
            np.empty((2, 4)),  # energies and inertial force
            np.empty((2, n_fixed)),  # reactions
            np.empty(n),  # the bordered system's second solution
            np.zeros(4, dtype=np.int64),  # work counts
        )
    scales = (
        options.rtol,
        model._free_dofs,
        model._fixed_support,
        model._support_sums,
        model._position_dofs,
        model._round_off_stiffness,
        model._mass_norm,
    )
    kept = (
        model,
        model.fixed_dofs,
        options,
        model.kernel_geometry(),
        model.mass,
        scales,
        options.xtol * model.length_scale,
        options.max_iter,
        options.max_backtracks,
        (jacobian.ab, jacobian.offset, jacobian.half_width, jacobian.ipiv, jacobian.ints),
        cache[key],
    )
    cache["newton_arguments"] = kept
    return kept


_EMPTY = np.zeros(0)
_NO_ROWS_2D, _NO_ROWS_3 = np.zeros((0, 2)), np.zeros((0, 3))
EPS = float(np.finfo(np.float64).eps)

#: The outcome of :func:`_newton`, by its code.
MESSAGES = (
    "converged",
    "non-finite residual at the initial guess",
    "singular matrix at the initial guess (a mechanism, or a slack tension-only band)",
    "non-finite Newton correction",
    "diverging: the correction grew twice in succession",
    "no point along the Newton step with a finite residual and a regular Jacobian",
    "maximum iterations reached",
    "singular matrix (a mechanism, or a slack tension-only band)",
)


# Inlined into its one caller, physics.dynamics._step_kernel, which static solves call too: a
# compiled function of its own would link and optimise the whole assembly once more.
@njit(cache=True, inline="always")
def _newton(geometry, source, system, scales, controls, multiplier, settings, lapack, band,
            buffers):  # fmt: skip
    """The iteration of :func:`newton_solve` on double buffers (``k`` and ``1 - k``: the
    current iterate and the trial). Returns ``(code, iterations, residual norm, multiplier,
    buffer of the result, its potential, whether the band holds valid factors)``; ``code``
    indexes :data:`MESSAGES`. With ``reuse`` the band holds factors to start with."""
    x_tol, max_iter, max_backtracks, reuse = settings
    ys, rs, dys = buffers[0], buffers[1], buffers[2]
    # run-time values: literals would compile the functions they reach a second time
    full = max_iter >= 0
    k = max_iter * 0
    potential, multiplier = _evaluate(geometry, source, system, controls, multiplier, band,
                                      buffers, k, not reuse)  # fmt: skip
    r_norm = _norm(rs[k])
    if not np.isfinite(r_norm):
        return 1, 0, r_norm, multiplier, k, potential, reuse
    ok, d_lam = _correction(controls, lapack, band, buffers, k, not reuse)
    if not ok:
        return 2, 0, r_norm, multiplier, k, potential, False
    prev_dy = np.inf
    growths = 0
    for it in range(max_iter + 1):
        dy_max = _max_abs(dys[k])
        if not np.isfinite(dy_max + d_lam):
            return 3, it, r_norm, multiplier, k, potential, True
        r_tol, round_off = _tolerance(scales, system, buffers, k)
        if _converged(r_norm, dy_max, prev_dy, x_tol, r_tol, round_off):
            for i in range(ys.shape[1]):  # the correction is computed: apply it (its error
                ys[k, i] += dys[k, i]  # is second order)
            return 0, it, r_norm, multiplier + d_lam, k, potential, True
        if it == max_iter:
            break
        growths = growths + 1 if dy_max > prev_dy else 0
        if growths == 2:
            return 4, it, r_norm, multiplier, k, potential, True
        lean = it == 0 or dy_max <= 0.5 * prev_dy  # contracting: the factors may serve again
        prev_dy = dy_max
        # the full step, halved while it leads to a non-finite residual or a singular Jacobian
        trial = 1 - k
        lam0 = multiplier
        alpha = 1.0
        accepted = False
        simplified = False
        d_lam_new = 0.0
        for _ in range(max_backtracks + 1):
            for i in range(ys.shape[1]):
                ys[trial, i] = ys[k, i] + alpha * dys[k, i]
            multiplier = lam0 + alpha * d_lam
            simplified = lean and alpha == 1.0
            potential, multiplier = _evaluate(geometry, source, system, controls, multiplier,
                                              band, buffers, trial, not simplified)  # fmt: skip
            if np.isfinite(_norm(rs[trial])) and np.isfinite(potential):
                accepted, d_lam_new = _correction(controls, lapack, band, buffers, trial,
                                                  not simplified)  # fmt: skip
                if accepted:
                    break
            alpha *= 0.5
        if not accepted:
            return 5, it, r_norm, lam0, k, potential, False
        slow = simplified and not _chord_pays(_max_abs(dys[trial]), prev_dy, x_tol)
        if slow and it == 0 and reuse:
            # factors of another system that do not serve: Newton from the first iterate
            multiplier, prev_dy = lam0, np.inf
        else:
            k, d_lam = trial, d_lam_new
        r_norm = _norm(rs[k])
        if slow:
            # the old factors contract too slowly: Newton again
            potential, multiplier = _evaluate(geometry, source, system, controls, multiplier,
                                              band, buffers, k, full)  # fmt: skip
            ok, d_lam = _correction(controls, lapack, band, buffers, k, full)
            if not ok:
                return 7, it + 1, r_norm, multiplier, k, potential, False
    return 6, max_iter, r_norm, multiplier, k, potential, True


@njit(cache=True, inline="always")  # as _newton
def _evaluate(geometry, source, system, controls, multiplier, band, buffers, k, want_jac):
    """Evaluate buffer ``k``'s iterate (with the pulling force of the current multiplier);
    returns ``(potential, multiplier)``."""
    active, pattern, _, _, base = controls
    if active:
        dead = system[3]
        for i in range(dead.shape[0]):
            dead[i] = base[i] + multiplier * pattern[i]
    ab, offset, half_width = band[0], band[1], band[2]
    ys, rs, frames, scalars, reactions = buffers[0], buffers[1], buffers[3], buffers[4], buffers[5]
    buffers[7][1 if want_jac else 0] += 1
    kernel = assembly_kernel(geometry)
    potential = kernel(geometry, source, system, ys[k], want_jac, ab, offset, half_width, rs[k],
                       frames[k], scalars[k], reactions[k])  # fmt: skip
    return potential, multiplier


@compiled_only
def _correction(controls, lapack, band, buffers, k, factorise):
    """The Newton correction at buffer ``k``'s iterate into its ``dys`` row, with the matrix
    assembled in the band (factorised now) or with the band's factors (the simplified
    correction); with a control, of the bordered system. Returns ``(ok, multiplier change)``,
    ``ok`` False where the matrix is singular."""
    active, pattern, direction, target, _ = controls
    ab, _, half_width, ipiv, ints = band
    ys, rs, dys, bvec, work = buffers[0], buffers[1], buffers[2], buffers[6], buffers[7]
    if factorise:
        work[2] += 1
        if band_factor(lapack, ab, half_width, ipiv, ints) != 0:
            return False, 0.0
    work[3] += 1 if not active else 2
    dy = dys[k]
    for i in range(dy.shape[0]):
        dy[i] = -rs[k, i]
    band_solve(lapack, ab, half_width, ipiv, ints, dy)
    if not active:
        return True, 0.0
    # [J, -p; d^T, 0] [dy; dlam] = [-r; gap]: dy = J^-1 (-r) + dlam J^-1 p
    for i in range(bvec.shape[0]):  # loops, not slice copies: less code to compile
        bvec[i] = pattern[i]
    band_solve(lapack, ab, half_width, ipiv, ints, bvec)
    gap = target - direction @ ys[k]
    d_lam = (gap - direction @ dy) / (direction @ bvec)
    for i in range(dy.shape[0]):
        dy[i] += d_lam * bvec[i]
    return True, d_lam


@compiled_only
def _tolerance(scales, system, buffers, k):
    """``(residual tolerance, round-off level)`` (N) at buffer ``k``'s iterate.

    The tolerance is ``rtol`` times the force the structure carries, which its elastic forces
    balance at a solution: the norm of the dead loads on free DOFs, the inertial force
    ``c M (y - y_tilde)``, the supports' reaction forces (a clamp's resultant on its two fixed
    nodes; their couple, moment over edge length, grows as the mesh is refined and is left out)
    and the end moments over the structure's size, together; or the round-off level if that is
    larger. Round-off: a coordinate of size ``X`` is stored to ``eps X``, which the stiffest
    springs turn into a force (``Model._round_off_stiffness``: the root-sum-square of ``EA / l``
    of every edge and ``EI / l^3`` of every bend stencil), plus ``2 eps c |M| (|y| + |y_tilde|)``
    for the inertial term.
    """
    rtol, free, support, sums, positions, stiffness, mass_norm, moments = scales
    c, y_tilde, dead, fixed = system[1], system[2], system[3], system[4]
    y, scalars, reactions = buffers[0][k], buffers[4][k], buffers[5][k]
    total = scalars[3] + moments  # inertia^2
    for i in free:
        total += dead[i] * dead[i]
    for j in range(fixed.shape[0]):
        if support[j] >= 0:
            sums[support[j]] = 0.0
    for j in range(fixed.shape[0]):
        if support[j] >= 0:
            sums[support[j]] += reactions[j]
    for j in range(fixed.shape[0]):
        g = support[j]
        if g >= 0:
            total += sums[g] * sums[g]
            sums[g] = 0.0  # each support once
    eps = EPS
    size = 0.0
    for i in positions:
        size = max(size, abs(y[i]))
    floor = eps * size * stiffness
    if c != 0.0:
        floor += 2.0 * eps * c * mass_norm * (_max_abs(y) + _max_abs(y_tilde))
    return max(rtol * np.sqrt(total), floor), floor


@compiled_only
def _chord_pays(dy_max: float, prev_dy: float, x_tol: float) -> bool:
    """Whether chord steps (the same factors) should go on after a correction of ``dy_max``
    that followed one of ``prev_dy``: while they contract at least tenfold and, at that rate,
    converge within two more steps (a chord step costs a residual and a back substitution,
    less than half an assembled Jacobian and its factorisation)."""
    rate = dy_max / prev_dy
    return rate <= 0.1 and dy_max * rate * rate <= x_tol


@njit(cache=True)
def _converged(r_norm, dy_max, prev_dy, x_tol, r_tol, round_off) -> bool:
    """The convergence test of :func:`newton_solve` at an iterate with residual norm
    ``r_norm`` (N) and correction ``dy_max``.

    Where the residual is at its round-off level and the correction no longer contracts
    (``dy_max > prev_dy / 2``: Newton's quadratic convergence would have shrunk a true error
    far more), the correction is round-off too: the iterate is as accurate as the arithmetic
    allows.
    """
    if r_norm > r_tol:
        return False
    return dy_max <= x_tol or (r_norm <= round_off and 2.0 * dy_max > prev_dy)


@compiled_only
def _norm(v) -> float:
    return np.sqrt(v @ v)


@compiled_only
def _max_abs(v) -> float:
    """``max |v_i|`` (0 for an empty ``v``; NaN if any is)."""
    out = 0.0
    for x in v:
        a = abs(x)
        if a > out or a != a:
            out = a
            if a != a:
                break
    return out
