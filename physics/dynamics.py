"""Implicit time stepping of rod networks, with events located inside a step.

One interface, three schemes; each step solves one nonlinear system of the form
``c M (y - y_tilde) + grad E(y) - f = 0`` by Newton's method (see :class:`physics.model.Model`):

* :class:`ImplicitEuler`: first order, dissipative (the seed paper's scheme). Per step a mode of
  angular frequency ``omega`` keeps ``1 / (1 + (omega dt)^2)`` of its energy.
* :class:`ImplicitMidpoint`: second order, symplectic; ``y`` is the midpoint configuration, found
  by a backward-Euler half step and extrapolated to the end of the step.
* :class:`Newmark`: the average-acceleration (trapezoidal) rule, second order, conserves the
  energy of linear systems exactly.

:func:`integrate` marches from a state to a final time, halving the step on a Newton failure (and
growing it back), and locates events like :func:`scipy.integrate.solve_ivp` does: an event is a
function of the state whose sign change inside a step is found by Brent's method on the cubic
Hermite interpolant of the step.

Steps run compiled (:func:`_step_kernel`), several in one call (:meth:`TimeStepper.march`): per
step the scheme's guess, the Newton solve (from the last step's LU factors while they pay), the
scheme's update of ``q, v, a`` and, for events that take forces, the elastic forces at the new
state. :func:`integrate` evaluates the events after the call, step by step, and drops the steps
taken past a terminal event's crossing.
"""

from __future__ import annotations

import time as _time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np
from numba import njit
from scipy.optimize import brentq

from physics.assembly import assembly_kernel, frames_kernel
from physics.banded import BandMatrix
from physics.errors import ConvergenceError
from physics.jit import compiled_only
from physics.model import Model
from physics.newton import (
    DEFAULT_NEWTON,
    MESSAGES,
    NewtonOptions,
    NewtonResult,
    NewtonSystem,
    _newton,
    newton_arguments,
)
from physics.state import Loads, RodState
from physics.validation import check_finite_array, check_int_at_least, check_positive

MAX_FRESH_STEPS = 16  # longest run of steps from fresh Jacobians before old factors are tried


class StepFailure(Exception):
    """One time step did not converge (handled by :func:`integrate`, which cuts the step)."""

    def __init__(self, result: NewtonResult):
        super().__init__(result.message)
        self.result = result


class TimeStepper:
    """Base class of the implicit schemes.

    Args:
        model: the rod network.
        options: Newton tolerances.
    """

    name: str = ""
    order: int = 0
    code: int = -1  # the scheme's system and finish in _step_kernel
    load_fraction: float = 1.0  # where in the step time-dependent loads are evaluated
    #: whether a step's guess holds the last step's acceleration (else its velocity)
    accelerate: bool = True

    def __init__(self, model: Model, options: NewtonOptions = DEFAULT_NEWTON) -> None:
        self.model = model
        self.options = options
        self._jacobian = model.new_jacobian()
        # the reuse of factors, as _step_kernel keeps it: the c they were factorised for (NaN:
        # none), the steps to wait before trying them, the next wait
        self._policy = np.array([np.nan, 0.0, 1.0])
        self._linearization: BandMatrix | None = None
        # the call and step of the last converged solve (its system and solution on demand)
        self._last_solve: tuple[Marched, int] | None = None
        self._force_terms: tuple[np.ndarray, tuple] | None = None  # force_dofs, force_terms
        self._arguments: tuple[np.ndarray, tuple, tuple] | None = None  # see march
        self._linear: np.ndarray | None = None

    def step(
        self, state: RodState, dt: float, dead_load: np.ndarray, end_moments: dict[int, float]
    ) -> tuple[RodState, NewtonResult]:
        """Advance ``state`` by ``dt`` seconds; raises :class:`StepFailure` if Newton fails."""
        return self.advance(state, dt, dead_load, end_moments)[:2]

    def advance(
        self,
        state: RodState,
        dt: float,
        dead_load: np.ndarray,
        end_moments: dict[int, float],
        forces: bool = False,
    ) -> tuple[RodState, NewtonResult, np.ndarray | None]:
        """:meth:`step`, and with ``forces`` the elastic forces ``-grad E`` (N, N m per DOF)
        at the new state, computed with its frames in one pass (else None)."""
        marched = self.march(state, dt, 1, dead_load[None], end_moments, forces)
        if marched.failure is not None:
            raise StepFailure(marched.failure)
        y = marched.solve(0)[1].copy()
        result = marched.result(0, y, self.model)
        return marched.states[0], result, (marched.forces[0] if forces else None)

    def march(
        self,
        state: RodState,
        dt: float,
        n_steps: int,
        dead_loads: np.ndarray,
        end_moments: dict[int, float],
        forces: bool = False,
        force_dofs: np.ndarray | None = None,
        jacobians: bool = False,
    ) -> Marched:
        """Up to ``n_steps`` steps of ``dt`` (s) from ``state`` in one compiled call, step
        ``i`` under the dead load ``dead_loads[i]`` (N per DOF; a single row serves every
        step), stopping at the first step that fails. With ``forces``, each step's elastic
        forces too: at ``force_dofs`` alone if given (NaN elsewhere, see
        :attr:`Event.force_dofs`). With ``jacobians``, each step's Jacobian at its solution
        too, in the same call, for :meth:`linear_band` and :meth:`linearize` (else they
        assemble one when asked).

        Each step is the one :meth:`advance` takes. Its solve starts from the last step's
        factors while they pay; after a solve from them that still needed a Jacobian, the next
        1, 2, 4, ... up to ``MAX_FRESH_STEPS`` steps (doubling with each such solve in a row)
        start from fresh Jacobians: the old factors of a fast-changing Jacobian lead Newton
        further away. A solve that fails is redone before the step fails: from a fresh
        Jacobian if it started from the old factors, then, if the guess held the acceleration,
        from the constant-velocity guess (:meth:`guess`). Raises ValueError for Newmark's
        scheme from a state without accelerations.
        """
        model = self.model
        if self.code == Newmark.code and state.a is None:
            raise ValueError("the Newmark scheme needs state.a (integrate computes it first)")
        n = model.n_dofs
        y_tildes = np.empty((n_steps, n))
        # Newton's arguments vary from call to call only by the first step's source (the kernel
        # sets each step's c, y_tilde, dead load and guess): kept, as newton_arguments keeps its
        # fixed part, by the identity of the fixed DOFs, and by the end moments' values
        moments = tuple(end_moments.items())
        same = self._arguments
        if same is None or same[0] is not model.fixed_dofs or same[1] != moments:
            start = NewtonSystem(state, 0.0, y_tildes[0], dead_loads[0], end_moments)
            same = self._arguments = (model.fixed_dofs, moments, newton_arguments(
                model, start, state.q, self._jacobian, self.options, None, False))  # fmt: skip
        arguments = (same[2][0], model.frames_of(state), *same[2][2:])
        q, v, a, ys = np.empty((4, n_steps, n))
        frames = model.new_frames(n_steps)
        force = np.empty((n_steps, n if forces else 0))
        records = np.empty((n_steps, len(RECORD)))
        a0 = _NO_ACCELERATIONS if state.a is None else state.a
        force_terms = (arguments[0], _EVERY_DOF)
        if forces and force_dofs is not None:
            kept = self._force_terms  # integrate passes the same DOFs call after call
            if kept is None or kept[0] is not force_dofs:
                wanted = np.zeros(n, dtype=np.bool_)
                wanted[force_dofs] = True
                kept = self._force_terms = (force_dofs, (model.kernel_geometry(force_dofs), wanted))
            force_terms = kept[1]
        linear = _NO_JACOBIANS
        if jacobians:  # step i's band is linear[i].T: of the layout (F order) of Newton's own
            if self._linear is None or len(self._linear) < n_steps:
                self._linear = np.empty((n_steps, n, self._jacobian.ab.shape[0]))
            linear = self._linear[:n_steps]
        done, returned = _step_kernel(
            self.code, dt, model.damping, self.accelerate, (state.q, state.v, a0), model.fixed,
            arguments, self._policy, dead_loads, forces, force_terms, model._no_load, y_tildes,
            q, v, a, ys, frames, force, (jacobians, linear), records,
        )  # fmt: skip
        self._jacobian.factored = returned[6]
        states, time = [], state.time
        blocks: tuple[np.ndarray, ...] = (q, v, *frames, a)
        if done < n_steps:  # a step failed: the rows of the steps taken
            blocks = tuple(block[:done] for block in blocks)
        for q_i, v_i, tangents, directors, ref_twist, edge_angles, a_i in zip(*blocks, strict=True):
            time += dt
            states.append(RodState(time, q_i, v_i, tangents, directors, ref_twist, edge_angles,
                                   a_i))  # fmt: skip
        tried = records[: min(done + 1, n_steps)]  # the steps taken, and one that failed
        marched = Marched(states, tried, force, state, y_tildes, dead_loads, end_moments, ys,
                          linear if jacobians else None)  # fmt: skip
        if done > 0:
            self._last_solve = (marched, done - 1)
        if done < n_steps:  # the failed step: its last iterate
            last = arguments[-1][0][returned[4]].copy()
            marched.failure = marched.result(done, last, model)
        return marched

    def guess(self, state: RodState, dt: float, accelerate: bool = True) -> np.ndarray:
        """The guess of a step of ``dt`` (s) from ``state``: with ``accelerate`` (and
        ``state.a``) one that holds the acceleration, else the constant-velocity one (a new
        array; see the schemes)."""
        n = self.model.n_dofs
        y_tilde, y0 = np.empty(n), np.empty(n)
        a = _NO_ACCELERATIONS if state.a is None else state.a
        _scheme_system(self.code, dt, self.model.damping, state.q, state.v, a, self.model.fixed,
                       accelerate, y_tilde, y0)  # fmt: skip
        return y0

    @property
    def last_jacobian(self) -> BandMatrix:
        """The Jacobian of the last converged step, assembled at its solution and not
        factorised (for sensitivities)."""
        if self._last_solve is None:
            raise RuntimeError("last_jacobian needs a converged step")
        if self._linearization is None:
            self._linearization = self.model.new_jacobian()
        self.linearize(self._linearization)
        return self._linearization

    def linear_band(self) -> np.ndarray:
        """The band (:class:`~physics.banded.BandMatrix` layout) of the last converged step's
        Jacobian at its solution, not factorised, for the caller to factorise in place: the
        one its compiled call assembled (:meth:`march` with ``jacobians``; overwritten by the
        next call), else :attr:`last_jacobian`'s."""
        if self._last_solve is None:
            raise RuntimeError("linear_band needs a converged step")
        marched, step = self._last_solve
        if marched._jacobians is not None:
            return marched._jacobians[step].T
        return self.last_jacobian.ab

    def linearize(self, jacobian: BandMatrix) -> None:
        """Assemble the Jacobian of the last converged step at its solution into ``jacobian``
        (not factorised): :attr:`last_jacobian` into a matrix of the caller's."""
        if self._last_solve is None:
            raise RuntimeError("linearize needs a converged step")
        marched, step = self._last_solve
        if marched._jacobians is not None:  # assembled in the step's compiled call
            jacobian.ab[:] = marched._jacobians[step].T
            jacobian.factored = False
            return
        system, y = marched.solve(step)
        self.model.assemble(
            y,
            system.source,
            mass_coefficient=system.mass_coefficient,
            y_tilde=system.y_tilde,
            dead_load=system.dead_load,
            end_moments=system.end_moments,
            jacobian=jacobian,
        )


class ImplicitEuler(TimeStepper):
    """Backward Euler: ``M (q1 - q0 - dt v0) / dt^2 = f(q1)``, ``v1 = (q1 - q0) / dt``.

    The guess of a step's solve is ``q0 + h v0 + h^2 a0`` (``h``: the time its solve spans,
    ``dt`` here), the last step's acceleration held. Where the acceleration changes abruptly
    within a long step (a release) that guess can overshoot: a solve that fails from it is
    redone from the constant-velocity guess ``q0 + h v0`` before the step fails.
    """

    name = "implicit_euler"
    order = 1
    code = 0


class ImplicitMidpoint(ImplicitEuler):
    """Implicit midpoint: ``M (v1 - v0) / dt = f((q0 + q1) / 2)``, ``q1 - q0 = dt (v0 + v1) / 2``.

    The midpoint ``y`` solves a backward-Euler half step (``h = dt / 2``; its guess
    ``q0 + h v0 + h^2 a0`` is the midpoint of a step of constant acceleration); then
    ``q1 = 2 y - q0``.
    """

    name = "implicit_midpoint"
    order = 2
    code = 1
    load_fraction = 0.5


class Newmark(TimeStepper):
    """Newmark average acceleration (beta = 1/4, gamma = 1/2), the trapezoidal rule.

    ``q1 = q0 + dt v0 + dt^2 (a0 + a1) / 4``, ``v1 = v0 + dt (a0 + a1) / 2``, ``M a1 = f(q1)``.
    The guess of ``q1`` is ``q0 + dt v0 + dt^2 a0 / 2`` (``a1 = a0``); a solve that fails from
    it is redone from the constant-velocity guess ``q0 + dt v0`` before the step fails.
    """

    name = "newmark"
    order = 2
    code = 2


@dataclass
class Marched:
    """What :meth:`TimeStepper.march` did.

    Attributes:
        states: the new state of each step taken (their arrays are rows of shared blocks).
        records: per step taken, and last the step that failed if one did, the columns of
            :data:`RECORD` (its Newton outcome and work, summed over the solves it took).
        forces: per step, the elastic forces ``-grad E`` at its new state (N, N m per DOF), if
            asked for (else rows of no columns).
        failure: the failed step's Newton result, None if every step converged.
    """

    states: list[RodState]
    records: np.ndarray
    forces: np.ndarray
    _start: RodState = field(repr=False)
    _y_tildes: np.ndarray = field(repr=False)
    _dead_loads: np.ndarray = field(repr=False)
    _end_moments: dict[int, float] = field(repr=False)
    _ys: np.ndarray = field(repr=False)
    _jacobians: np.ndarray | None = field(repr=False)  # step i's band: _jacobians[i].T
    failure: NewtonResult | None = None

    def solve(self, i: int) -> tuple[NewtonSystem, np.ndarray]:
        """The Newton system of step ``i`` (taken) and its solution."""
        system = NewtonSystem(
            self._start if i == 0 else self.states[i - 1],
            float(self.records[i, 7]),
            self._y_tildes[i],
            self._dead_loads[min(i, len(self._dead_loads) - 1)],
            self._end_moments,
        )
        return system, self._ys[i]

    def result(self, i: int, y: np.ndarray, model: Model) -> NewtonResult:
        """The :class:`NewtonResult` of step ``i``'s last solve, at its point ``y``, with the
        iterations and work of every solve the step took."""
        record = self.records[i].tolist()
        code = int(record[0])
        return NewtonResult(
            y,
            int(record[1]),
            record[6],
            code == 0,
            MESSAGES[code],
            (int(record[2]), int(record[3]), int(record[4]), int(record[5])),
            model,
            self._start if i == 0 else self.states[i - 1],
        )


#: The columns of a step's record (:meth:`TimeStepper.march`): ``_newton``'s code, Newton
#: iterations, the four work counts of :attr:`NewtonResult.work`, the residual norm (N) and
#: the mass coefficient ``c`` (1/s^2) of its system.
RECORD = ("code", "iterations", "residuals", "jacobians", "factorisations", "solves",
          "residual_norm", "c")  # fmt: skip


_NO_ACCELERATIONS = np.zeros(0)
_EVERY_DOF = np.zeros(0, dtype=np.bool_)  # a force_terms mask of no entries: every DOF wanted
_ATTEMPTS = 3  # from the old factors, from a fresh Jacobian, from the constant-velocity guess


@njit(cache=True)
def _step_kernel(code, dt, gamma, accelerate, start, fixed, newton, policy, dead_loads, forces,
                 force_terms, no_load, y_tildes, q, v, a, ys, frames, force, linear,
                 records):  # fmt: skip
    """Time steps in compiled code (:meth:`TimeStepper.march`), or a static solve.

    A time step of the scheme ``code`` (:class:`ImplicitEuler` 0, :class:`ImplicitMidpoint`
    1, :class:`Newmark` 2) from the last step's ``q, v, a`` rows (the first from ``start``):
    its system and guess (:func:`_scheme_system`, into the ``y_tildes`` row), Newton's solve
    (:func:`physics.newton._newton` on the arguments ``newton`` with this system and dead load
    row), redone as :meth:`TimeStepper.march` says, and the scheme's finish into the step's
    ``q, v, a`` rows; the frames at the new state into the step's ``frames`` rows or, with
    ``forces``, also the elastic forces ``-grad E`` (no loads, no inertia, fixed DOFs kept) into
    its ``force`` row, and the solution of its solve into its ``ys`` row. ``force_terms``: the
    geometry those forces sum (:meth:`~physics.model.Model.kernel_geometry`) and the mask of
    the DOFs where they are exact (NaN elsewhere; a mask of no entries: every DOF). With
    ``linear = (True, block)``, the Jacobian of each step's system at its solution into the
    band ``block[i].T`` (not factorised). Steps go
    on to the last row or the first failure. ``policy`` holds, and is left holding, the reuse
    of factors: the ``c`` they were factorised for (NaN: none),
    the steps to wait before trying them, the next wait. A step's ``records`` row: see
    :data:`RECORD`.

    With ``code`` -1, Newton's solve alone on ``newton`` (a static solve, one row), its frames
    at the solution into the ``frames`` row if it converged.

    Returns ``(steps converged, what the last _newton returned)``. Compiled code called from
    Python here returns no arrays: boxing one runs Python code, where a signal handler's
    exception (a time limit) would be lost inside the call.
    """
    geometry, source, system, scales, controls, multiplier, settings, lapack, band, buffers = newton
    mass, fixed_dofs, constrain, moment_edges, moment_values = (
        system[0], system[4], system[5], system[6], system[7])  # fmt: skip
    x_tol, max_iter, max_backtracks, reuse_static = settings
    q0, v0, a0 = start
    returned = (0, 0, 0.0, multiplier, 0, 0.0, False)
    for i in range(records.shape[0]):
        if i > 0:
            source = (frames[0][i - 1], frames[1][i - 1], frames[2][i - 1], frames[3][i - 1])
            q0, v0, a0 = q[i - 1], v[i - 1], a[i - 1]
        held = accelerate and a0.shape[0] > 0  # the guess holds the acceleration
        c, y_tilde, dead = system[1], system[2], system[3]
        reuse = reuse_static
        if code >= 0:
            y_tilde, dead = y_tildes[i], dead_loads[min(i, dead_loads.shape[0] - 1)]
            c = _scheme_system(code, dt, gamma, q0, v0, a0, fixed, held, y_tilde,
                               buffers[0][0])  # fmt: skip
            reuse = _take_factors(policy, c)
        record = records[i]
        record[:] = 0.0
        record[7] = c
        for attempt in range(_ATTEMPTS):
            if (attempt == 1 and not reuse) or (attempt == 2 and not held):
                continue
            if attempt > 0:  # the guess again (the solve overwrote it), the last one with
                # constant velocity
                _scheme_system(code, dt, gamma, q0, v0, a0, fixed, held and attempt == 1,
                               y_tilde, buffers[0][0])  # fmt: skip
            buffers[7][:] = 0
            step = (mass, c, y_tilde, dead, fixed_dofs, constrain, moment_edges, moment_values)
            returned = _newton(geometry, source, step, scales, controls, multiplier,
                               (x_tol, max_iter, max_backtracks, reuse and attempt == 0), lapack,
                               band, buffers)  # fmt: skip
            record[1] += returned[1]
            for w in range(4):
                record[2 + w] += buffers[7][w]
            if code >= 0 and attempt == 0 and reuse:
                _judge_factors(policy, returned[0] == 0 and buffers[7][1] == 0)
            if returned[0] == 0 or code < 0:
                break
        record[0] = returned[0]
        record[6] = returned[2]
        if returned[0] != 0:
            return i, returned
        if code >= 0 and returned[6]:
            policy[0] = c
        y = buffers[0][returned[4]]
        if code >= 0:
            ys[i, :] = y
        _finish(code, y, q0, v0, a0, dt, fixed, q[i], v[i], a[i])
        out = (frames[0][i], frames[1][i], frames[2][i], frames[3][i])
        if not forces:
            frames_kernel(geometry)(geometry, source, q[i] if code >= 0 else y, out)
        # the elastic forces at the new state, then the Jacobian at the solution, as asked, at
        # one call site of the assembly: each site is a copy of it for the compiler
        spare = 1 - returned[4]  # the buffers the solution is not in
        for task in range(2):
            if not (forces if task == 0 else linear[0]):
                continue
            if task == 0:
                off = dt < 0.0  # run-time False: a literal would compile the kernel again
                terms = force_terms[0]
                system_i = (mass, 0.0, q[i], no_load, fixed_dofs, off, moment_edges,
                            moment_values)  # fmt: skip
                at, jac, ab, r, into = q[i], off, band[0], force[i], out
            else:
                terms, system_i = geometry, step
                at, jac, ab, r, into = y, True, linear[1][i].T, buffers[1][spare], buffers[3][spare]
            assembly_kernel(terms)(terms, source, system_i, at, jac, ab, band[1], band[2], r,
                                   into, buffers[4][spare], buffers[5][spare])  # fmt: skip
        if forces:
            wanted = force_terms[1]
            every = wanted.shape[0] == 0
            for j in range(force.shape[1]):
                force[i, j] = -force[i, j] if every or wanted[j] else np.nan
    return records.shape[0], returned


@compiled_only
def _take_factors(policy, c) -> bool:
    """Whether a step of mass coefficient ``c`` (1/s^2) starts from the factors kept in
    ``policy`` (see :func:`_step_kernel`): factorised for ``c`` and no wait left. Counts the
    wait down; the factors are no longer kept (a solve that ends factorised keeps its own)."""
    reuse = policy[0] == c and policy[1] == 0.0
    policy[1] = max(0.0, policy[1] - 1.0)
    policy[0] = np.nan
    return reuse


@compiled_only
def _judge_factors(policy, paid) -> None:
    """After a solve from kept factors: if they ``paid`` (it converged without a Jacobian)
    the next wait is one step; else the next steps wait that long before trying kept factors,
    and the wait after doubles, up to ``MAX_FRESH_STEPS``."""
    if paid:
        policy[2] = 1.0
    else:
        policy[1], policy[2] = policy[2], min(2.0 * policy[2], MAX_FRESH_STEPS)


def static_solve(model: Model, arguments: tuple, frames: tuple) -> tuple:
    """:func:`_step_kernel` without a scheme: Newton's solve alone on ``arguments`` (of
    :func:`~physics.newton.newton_arguments`), for :func:`~physics.newton.newton_solve`, the
    frames at the solution into ``frames`` (of :meth:`~physics.model.Model.new_frames` of one
    row); what ``_newton`` returned. Static solves and time steps share the one compiled call:
    each compiled function that Python calls links and optimises the whole assembly again."""
    none, rows = _NO_ACCELERATIONS, np.empty((1, 0))
    return _step_kernel(-1, 0.0, 0.0, False, (none, none, none), model.fixed, arguments,
                        _NO_POLICY, rows, False, (arguments[0], _EVERY_DOF), none, rows, rows,
                        rows, rows, rows, frames, rows, (False, _NO_JACOBIANS),
                        np.empty((1, len(RECORD))))[1]  # fmt: skip


_NO_POLICY = np.zeros(3)
_NO_JACOBIANS = np.empty((1, 1, 1))  # no Jacobians wanted: a block of march's type


@njit(cache=True)  # Python calls it too (TimeStepper.guess)
def _scheme_system(code, dt, gamma, q, v, a, fixed, accelerate, y_tilde, y0):
    """``c`` (returned), ``y_tilde`` and the guess ``y0`` of a step of the scheme ``code``
    (as :func:`_step_kernel`) of ``dt`` (s) from ``q, v, a``: the backward-Euler step of the
    time the scheme's solve spans (``dt``, or ``dt / 2`` for the midpoint rule), or Newmark's;
    the guess holds the acceleration with ``accelerate``, else the velocity."""
    if code == 2:
        return _newmark_system(q, v, a, dt, gamma, fixed, accelerate, y_tilde, y0)
    h = dt if code == 0 else 0.5 * dt
    return _backward_euler_system(q, v, a, h, gamma, fixed, accelerate, y_tilde, y0)


# The schemes' arithmetic, one compiled pass over the DOFs each (``fixed``: the model's mask).
@compiled_only
def _backward_euler_system(q, v, a, h, gamma, fixed, accelerate, y_tilde, y0):
    """``c`` (returned), ``y_tilde`` and the guess ``y0`` of a backward-Euler step of ``h``
    (s), with mass-proportional damping ``gamma M (y - q) / h`` folded into ``c`` and
    ``y_tilde``. The guess is ``q + h v + h^2 a`` on free DOFs with ``accelerate``, else
    ``q + h v``."""
    c_inertia = 1.0 / h**2
    c = c_inertia + gamma / h
    for i in range(q.shape[0]):
        y_tilde[i] = (c_inertia * (q[i] + h * v[i]) + gamma / h * q[i]) / c
        if fixed[i]:
            y0[i] = q[i]
        else:
            y0[i] = q[i] + h * v[i] + (h * h * a[i] if accelerate else 0.0)
    return c


@compiled_only
def _finish(code, y, q0, v0, a0, dt, fixed, q, v, a):
    """The scheme ``code``'s new ``q, v, a`` from its solve's solution ``y`` (none for -1)."""
    if code == 0:
        _euler_finish(y, q0, v0, dt, fixed, q, v, a)
    elif code == 1:
        _midpoint_finish(y, q0, v0, dt, fixed, q, v, a)
    elif code == 2:
        _newmark_finish(y, q0, v0, a0, dt, fixed, q, v, a)


@compiled_only
def _euler_finish(y, q0, v0, dt, fixed, q, v, a):
    """``q1 = y``, ``v1 = (q1 - q0) / dt`` (zero on fixed DOFs), ``a1 = (v1 - v0) / dt``."""
    for i in range(y.shape[0]):
        q[i] = y[i]
        v[i] = 0.0 if fixed[i] else (q[i] - q0[i]) / dt
        a[i] = (v[i] - v0[i]) / dt


@compiled_only
def _midpoint_finish(y, q0, v0, dt, fixed, q, v, a):
    """``q1 = 2 y - q0``, ``v1 = 2 (y - q0) / (dt / 2) - v0`` (q0 and zero on fixed DOFs),
    ``a1 = (v1 - v0) / dt``."""
    for i in range(y.shape[0]):
        if fixed[i]:
            q[i], v[i] = q0[i], 0.0
        else:
            q[i], v[i] = 2.0 * y[i] - q0[i], 2.0 * (y[i] - q0[i]) / (0.5 * dt) - v0[i]
        a[i] = (v[i] - v0[i]) / dt


@compiled_only
def _newmark_system(q, v, a0, dt, gamma, fixed, accelerate, y_tilde, y0):
    """``c`` (returned), ``y_tilde`` and the guess ``y0`` of a Newmark step: ``q + dt v +
    dt^2 a0 / 2`` on free DOFs with ``accelerate``, else ``q + dt v``."""
    c_in = 4.0 / dt**2
    c = c_in + 2.0 * gamma / dt
    for i in range(q.shape[0]):
        target = c_in * (q[i] + dt * v[i]) + a0[i] + gamma * (2.0 * q[i] / dt + v[i])
        y_tilde[i] = target / c
        if fixed[i]:
            y0[i] = q[i]
        else:
            y0[i] = q[i] + dt * v[i] + (0.5 * dt * dt * a0[i] if accelerate else 0.0)
    return c


@compiled_only
def _newmark_finish(y, q0, v0, a0, dt, fixed, q, v, a):
    """``q1 = y``, ``a1 = 4 (q1 - q0 - dt v0) / dt^2 - a0``, ``v1 = v0 + dt (a0 + a1) / 2``
    (both zero on fixed DOFs)."""
    for i in range(y.shape[0]):
        q[i] = y[i]
        if fixed[i]:
            v[i], a[i] = 0.0, 0.0
        else:
            a[i] = 4.0 * (q[i] - q0[i] - dt * v0[i]) / dt**2 - a0[i]
            v[i] = v0[i] + 0.5 * dt * (a0[i] + a[i])


STEPPERS: dict[str, type[TimeStepper]] = {
    cls.name: cls for cls in (ImplicitEuler, ImplicitMidpoint, Newmark)
}


def make_stepper(model: Model, scheme: str | TimeStepper, options: NewtonOptions) -> TimeStepper:
    """A stepper from its name (``implicit_euler``, ``implicit_midpoint``, ``newmark``)."""
    if isinstance(scheme, TimeStepper):
        return scheme
    if scheme not in STEPPERS:
        raise ValueError(f"scheme must be one of {sorted(STEPPERS)}, got {scheme!r}")
    return STEPPERS[scheme](model, options)


def accelerations(model: Model, state: RodState, dead_load: np.ndarray, end_moments) -> np.ndarray:
    """``M^-1 (f - grad E - damping M v)`` at ``state`` (zero on fixed DOFs)."""
    ev = model.assemble(state.q, state, dead_load=dead_load, end_moments=end_moments)
    with np.errstate(divide="ignore", invalid="ignore"):
        a = np.where(model.fixed, 0.0, -ev.residual / model.mass - model.damping * state.v)
    return a


@dataclass
class Event:
    """A scalar function of the state whose zero crossing is located in time.

    Attributes:
        function: ``g(state) -> float``, or with ``forces`` ``g(state, force) -> float``.
        terminal: stop the integration at the first crossing.
        direction: +1 counts only rising crossings, -1 only falling ones, 0 both.
        name: label used in results.
        forces: ``function`` also takes the elastic forces ``-grad E`` at the state (N, N m
            per DOF, fixed DOFs included), which the integrator computes with the state's
            frames in one compiled pass instead of the event assembling the model again.
        force_dofs: with ``forces``, the DOFs whose forces ``function`` reads: the integrator
            then sums only the terms that act on them, and the other entries of the array it
            passes are undefined (NaN at the steps' states). None: every DOF.
    """

    function: Callable[..., float]
    terminal: bool = False
    direction: float = 0.0
    name: str = ""
    forces: bool = False
    force_dofs: tuple[int, ...] | None = None

    def __post_init__(self) -> None:
        if self.force_dofs is not None and not self.forces:
            raise ValueError("Event force_dofs needs forces=True (the DOFs of the forces read)")

    def value(self, state: RodState, force: np.ndarray | None) -> float:
        """``g`` at ``state`` (``force``: its elastic forces, used if ``forces``). Raises
        ValueError if it is NaN (a crossing would go unseen)."""
        g = float(self.function(state, force) if self.forces else self.function(state))
        if g != g:
            raise ValueError(
                f"event {self.name or self.function.__name__} is NaN at t = {state.time:.6g} s"
                + (" (forces outside its force_dofs are NaN)" if self.force_dofs else "")
            )
        return g


def _force_dofs(events: Sequence[Event], n_dofs: int) -> np.ndarray | None:
    """The DOFs whose elastic forces the events read (None: all of them, or no event takes
    forces); raises ValueError for a DOF outside ``[0, n_dofs)``."""
    wanted = [e.force_dofs for e in events if e.forces]
    if not wanted or any(dofs is None for dofs in wanted):
        return None
    dofs = np.unique(np.concatenate([np.asarray(d, dtype=np.int64).ravel() for d in wanted]))
    if dofs.size and not (0 <= dofs[0] and dofs[-1] < n_dofs):
        raise ValueError(f"Event force_dofs must be DOF indices in [0, {n_dofs - 1}], got {dofs}")
    return dofs


@dataclass
class DynamicsResult:
    """The outcome of :func:`integrate`, in the spirit of ``scipy.integrate.solve_ivp``.

    Attributes:
        t: stored times (s).
        states: stored states.
        energies: energy kind -> array over the stored states (J).
        status: 0 reached ``t_end``; 1 a terminal event occurred.
        message: what happened.
        t_events: per event, the times of its crossings (s).
        state_events: per event, the interpolated states at its crossings.
        n_steps, n_rejected, n_newton: accepted steps, cut steps and Newton iterations.
        wall_time: s.
    """

    t: np.ndarray
    states: list[RodState]
    energies: dict[str, np.ndarray]
    status: int
    message: str
    t_events: list[np.ndarray]
    state_events: list[list[RodState]]
    n_steps: int
    n_rejected: int
    n_newton: int
    wall_time: float = 0.0
    extras: dict = field(default_factory=dict)

    @property
    def final(self) -> RodState:
        return self.states[-1]


def hermite_state(model: Model, s0: RodState, s1: RodState, t: float) -> RodState:
    """The state at ``t`` in [s0.time, s1.time] from cubic Hermite interpolation of q and v."""
    return _interpolate(model, s0, s1, t, False)[0]


def _interpolate(model, s0, s1, t, forces: bool) -> tuple[RodState, np.ndarray | None]:
    """:func:`hermite_state`, with the elastic forces at it if ``forces`` (else None)."""
    h = s1.time - s0.time
    tau = (t - s0.time) / h
    weights = (
        (2 * tau**3 - 3 * tau**2 + 1, (tau**3 - 2 * tau**2 + tau) * h),  # value
        (-2 * tau**3 + 3 * tau**2, (tau**3 - tau**2) * h),
        ((6 * tau**2 - 6 * tau) / h, 3 * tau**2 - 4 * tau + 1),  # first derivative
        ((-6 * tau**2 + 6 * tau) / h, 3 * tau**2 - 2 * tau),
        ((12 * tau - 6) / h**2, (6 * tau - 4) / h),  # second derivative
        ((-12 * tau + 6) / h**2, (6 * tau - 2) / h),
    )
    q, v, a = np.empty_like(s0.q), np.empty_like(s0.q), np.empty_like(s0.q)
    _hermite(s0.q, s0.v, s1.q, s1.v, weights, q, v, a)
    ev = model.frames_at(q, s0, forces=forces)
    state = RodState(t, q, v, ev.tangents, ev.directors, ev.ref_twist, ev.edge_angles, a)
    return state, (-ev.residual if forces else None)


@njit(cache=True)
def _hermite(q0, v0, q1, v1, weights, q, v, a):
    """The cubic Hermite interpolant of a step from ``(q0, v0)`` to ``(q1, v1)``, its value
    and its first and second derivatives (into ``q, v, a``), in one pass: ``weights`` are the
    pairs of factors of ``(q0, v0)`` and of ``(q1, v1)`` of each of the three."""
    (q00, q10), (q01, q11), (v00, v10), (v01, v11), (a00, a10), (a01, a11) = weights
    for i in range(q0.shape[0]):
        q[i] = q00 * q0[i] + q10 * v0[i] + q01 * q1[i] + q11 * v1[i]
        v[i] = v00 * q0[i] + v10 * v0[i] + v01 * q1[i] + v11 * v1[i]
        a[i] = a00 * q0[i] + a10 * v0[i] + a01 * q1[i] + a11 * v1[i]


def integrate(
    model: Model,
    state: RodState,
    t_end: float,
    dt: float,
    *,
    scheme: str | TimeStepper = "implicit_euler",
    loads: Loads | None = None,
    events: Sequence[Event] = (),
    store_every: int = 1,
    record_energies: bool = True,
    max_halvings: int = 6,
    options: NewtonOptions = DEFAULT_NEWTON,
    load_scale: Callable[[float], float] | None = None,
    error_tolerance: float | None = None,
    max_step: float | None = None,
    on_step: Callable[[TimeStepper, RodState, RodState, float], None] | None = None,
) -> DynamicsResult:
    """March ``state`` to ``t_end`` (s) with time step ``dt`` (s).

    A step whose Newton solve fails is retried with half the step, down to ``dt / 2**max_halvings``;
    after two good steps the step grows back. ``load_scale(t)`` multiplies ``loads`` (not gravity)
    in each step, at the time where the scheme evaluates forces (the end, or the midpoint), e.g. a
    hand letting go over a few milliseconds. If it still fails,
    raises
    :class:`~physics.errors.ConvergenceError` whose ``partial`` is the result so far.
    ``on_step(stepper, old, new, step)`` is called after every accepted step, before events are
    located, while ``stepper.last_jacobian`` holds that step's Jacobian (sensitivities; with an
    ``on_step`` each step's Jacobian at its solution is assembled in the steps' compiled call,
    :meth:`TimeStepper.linear_band`).

    Steps run several to a compiled call (:meth:`TimeStepper.march`, up to ``MAX_BATCH``, fewer
    as a terminal event nears zero); the events and ``on_step`` are evaluated after the call,
    step by step, and the steps past a terminal event's crossing are dropped. The steps are
    those taken one a call. Events and ``on_step`` read the states: the steps after theirs in
    the same call are already taken.

    With ``error_tolerance`` (m), the step adapts instead (second-order schemes only; ``dt`` is
    the first step): after each step the local error of the node positions is estimated as
    ``h^2 / 12 max |a1 - a0|`` from the accelerations at the two ends of the step (the leading
    error term ``h^3 q''' / 12`` of both the trapezoidal and the midpoint rule, as in
    Zienkiewicz and Xie's estimator for Newmark's method). A step whose estimate exceeds the
    tolerance is redone shorter; each next step is ``0.9 (tol / error)^(1/3)`` times the last
    (between 0.2 and 2 times), at most ``max_step`` (s, default unbounded). A step driven below
    ``dt / 2**max_halvings`` raises :class:`~physics.errors.ConvergenceError`.
    """
    check_positive("dt", dt)
    check_int_at_least("store_every", store_every, 1)
    check_finite_array("state.q", state.q, (model.n_dofs,))
    check_finite_array("state.v", state.v, (model.n_dofs,))
    if not t_end > state.time:
        raise ValueError(f"t_end must be after the start time {state.time}, got {t_end}")
    started = _time.perf_counter()
    stepper = make_stepper(model, scheme, options)
    control = _StepControl.make(model, stepper, dt, error_tolerance, max_step)
    dead = model.dead_load_vector(loads)
    gravity_only = model.gravity_vector.copy()
    scaled = dead - gravity_only  # the loads that load_scale multiplies
    scale: float | None = None  # the factor of load_scale that dead holds
    moments = loads.end_moments if loads is not None else {}
    current = state.copy()
    current.a = accelerations(model, current, dead, moments)
    out = _Recorder(model, loads, record_energies, len(events))
    out.store(current)
    forces = any(e.forces for e in events)
    force_dofs = _force_dofs(events, model.n_dofs)
    force = -model.frames_at(current.q, current, forces=True).residual if forces else None
    g_prev = [e.value(current, force) for e in events]
    h, good, k, status, message = dt, 0, 0, 0, "reached t_end"
    # several steps a compiled call, unless the step adapts between steps (a stepper made
    # here: its state after the steps dropped past a terminal event is nobody's)
    batched = control is None and not isinstance(scheme, TimeStepper)
    steepest: list[float | None] = [None] * len(events)  # see _batch_size
    while current.time < t_end - 1e-9 * dt:
        step = min(h, t_end - current.time)
        n_max = _batch_size(events, g_prev, steepest) if batched and step == dt else 1
        rows: list[np.ndarray] = []  # the dead load of each step
        t = current.time
        while len(rows) < n_max and t < t_end - 1e-9 * dt and min(h, t_end - t) == step:
            if load_scale is not None:
                factor = float(load_scale(t + stepper.load_fraction * step))
                if factor != scale:  # else the last step's array serves: steps only read it
                    dead, scale = gravity_only + factor * scaled, factor
            rows.append(dead)
            t += step
        dead_loads = rows[0][None] if rows[-1] is rows[0] else np.stack(rows)
        marched = stepper.march(current, step, len(rows), dead_loads, moments, forces, force_dofs,
                                jacobians=on_step is not None)  # fmt: skip
        hit, taken = None, 0
        for new, force in zip(marched.states, marched.forces[: len(marched.states)], strict=True):
            taken += 1
            if control is not None:
                h, accepted = control.next_step(current, new, step)
                if not accepted:
                    out.n_rejected += 1
                    if h < dt / 2**max_halvings:
                        out.finish(1, "failed", started)
                        raise ConvergenceError(
                            f"local error above error_tolerance = {error_tolerance} m at a "
                            f"step of {h:.3g} s",
                            step=k,
                            time=current.time,
                            residual=float(marched.records[taken - 1, 6]),
                            partial=out.result,
                        )
                    break
            out.n_steps += 1
            k += 1
            good += 1
            if control is None and h < dt and good >= 2:
                h, good = min(2 * h, dt), 0
            if on_step is not None:
                stepper._last_solve = (marched, taken - 1)  # its Jacobian for on_step
                on_step(stepper, current, new, step)
            if events:
                hit = _locate_events(model, events, current, new, force if forces else None,
                                     g_prev, out, steepest if batched else None)  # fmt: skip
                if hit is not None:
                    break
            current = new
            if k % store_every == 0 or current.time >= t_end - 1e-9 * dt:
                # a state that others than the stored ones share arrays with is copied
                out.store(current, copy=store_every > 1)
        out.add_work(marched.records[:taken])
        if hit is not None:
            index, current = hit
            out.store(current)
            status, message = 1, f"terminal event {events[index].name or index} occurred"
            break
        if marched.failure is not None:
            out.n_rejected += 1
            h, good = 0.5 * step, 0
            if h < dt / 2**max_halvings:
                out.finish(1, "failed", started)
                raise ConvergenceError(
                    f"time step failed after {max_halvings} halvings: {marched.failure.message}",
                    step=k,
                    time=current.time,
                    residual=marched.failure.residual_norm,
                    partial=out.result,
                )
    out.finish(status, message, started)
    return out.result


#: Most steps of one compiled call of :func:`integrate`.
MAX_BATCH = 16


def _batch_size(events: Sequence[Event], g_now: list[float], steepest: list) -> int:
    """How many steps :func:`integrate` takes in its next compiled call: ``MAX_BATCH``, fewer
    as a terminal event nears zero, so that few steps are taken past its crossing (they are
    dropped: work in vain): twice its value over the steepest step toward zero it took so far
    (``steepest``, None before its first step, where one step is taken). Twice: a call costs
    about as much as a step, and steps rarely fall at the steepest rate."""
    n = MAX_BATCH
    for event, g, drop in zip(events, g_now, steepest, strict=True):
        if event.terminal:
            if drop is None or g == 0.0:
                return 1
            n = min(n, max(1, int(2.0 * abs(g) / drop))) if drop > 0.0 else n
    return n


@dataclass
class _StepControl:
    """Adaptive step sizes from a local error estimate (see :func:`integrate`)."""

    tolerance: float  # m
    max_step: float  # s
    free_nodes: np.ndarray  # node position DOFs that move

    @classmethod
    def make(cls, model, stepper, dt, tolerance, max_step) -> _StepControl | None:
        if tolerance is None:
            if max_step is not None:
                raise ValueError("max_step needs error_tolerance (adaptive steps)")
            return None
        check_positive("error_tolerance", tolerance)
        if stepper.order < 2:
            raise ValueError(
                f"error_tolerance needs a second-order scheme (implicit_midpoint or newmark), "
                f"got {stepper.name}"
            )
        limit = np.inf if max_step is None else check_positive("max_step", max_step)
        if limit < dt:
            raise ValueError(f"max_step must be at least the first step dt = {dt} s, got {limit}")
        dofs = model.node_dofs.ravel()
        return cls(tolerance, limit, dofs[~model.fixed[dofs]])

    def next_step(self, s0: RodState, s1: RodState, h: float) -> tuple[float, bool]:
        """The next step (s) after a step of ``h`` from s0 to s1, and whether s1 stands."""
        jump = np.abs(s1.a[self.free_nodes] - s0.a[self.free_nodes])
        error = h * h / 12.0 * float(jump.max(initial=0.0))
        factor = 2.0 if error == 0.0 else 0.9 * (self.tolerance / error) ** (1.0 / 3.0)
        return min(h * min(2.0, max(0.2, factor)), self.max_step), error <= self.tolerance


def _locate_events(model, events, s0, s1, force1, g_prev, out, steepest=None):
    """Record the crossings of every event in the step s0 -> s1 (``force1``: the elastic
    forces at s1, for events that take them); the first terminal one (its index and state),
    or None. Updates ``g_prev`` to the values at s1 and, if given, each event's steepest step
    toward zero (``steepest``, see :func:`_batch_size`)."""
    first_terminal: tuple[float, int, RodState] | None = None
    for i, event in enumerate(events):
        g1 = event.value(s1, force1)
        g0 = g_prev[i]
        g_prev[i] = g1
        if steepest is not None:
            if event.direction == 0 or (g0 > 0.0) == (event.direction < 0):
                # a falling crossing starts above zero, a rising one below
                toward = g0 - g1 if g0 > 0.0 else g1 - g0
                steepest[i] = max(steepest[i] or 0.0, toward)
            elif steepest[i] is None:
                steepest[i] = 0.0
        if g0 != 0.0 and not _crosses(g0, g1, event.direction):
            continue  # the common case: no crossing in this step

        def g(t, event=event):
            return event.value(*_interpolate(model, s0, s1, t, event.forces))

        bracket = _bracket(g, s0.time, s1.time, g0, g1, event.direction)
        if bracket is None:
            continue
        a, b, g_b = bracket
        tol = 1e-12 * (s1.time - s0.time)
        t_root = b if g_b == 0.0 else brentq(g, a, b, xtol=tol)
        # the state at the crossing as the event evaluates it (with forces if it takes them)
        st = _interpolate(model, s0, s1, t_root, event.forces)[0] if t_root < s1.time else s1.copy()
        out.t_events[i].append(t_root)
        out.state_events[i].append(st)
        if event.terminal and (first_terminal is None or t_root < first_terminal[0]):
            first_terminal = (t_root, i, st)
    return None if first_terminal is None else first_terminal[1:]


def _crosses(ga: float, gb: float, direction: float) -> bool:
    """Whether ``g`` crosses zero from ``ga`` to ``gb`` in the event's ``direction``."""
    rising, falling = ga < 0 <= gb, ga > 0 >= gb
    return (rising and direction >= 0) or (falling and direction <= 0)


def _bracket(g, t0, t1, g0, g1, direction, samples: int = 8):
    """An interval [a, b] holding a crossing of ``g`` in the event's direction, or None.

    A step that starts exactly on the surface (``g0 == 0``, e.g. just after a contact opened)
    is scanned at interior points, so a crossing after a brief excursion is not missed.
    """
    if g0 != 0.0:
        return (t0, t1, g1) if _crosses(g0, g1, direction) else None
    ts = np.linspace(t0, t1, samples + 1)[1:]
    values = [g(t) for t in ts[:-1]] + [g1]
    for k in range(1, len(ts)):
        if values[k - 1] != 0.0 and _crosses(values[k - 1], values[k], direction):
            return ts[k - 1], ts[k], values[k]
    return None


class _Recorder:
    """Collects stored states, energies and event hits during :func:`integrate`."""

    def __init__(self, model: Model, loads: Loads | None, energies: bool, n_events: int):
        self.model, self.loads, self.energies = model, loads, energies
        self.t: list[float] = []
        self.states: list[RodState] = []
        self.energy: dict[str, list[float]] = {}
        self.t_events: list[list[float]] = [[] for _ in range(n_events)]
        self.state_events: list[list[RodState]] = [[] for _ in range(n_events)]
        self.n_steps = 0
        self.n_rejected = 0
        self.n_newton = 0
        self.work = np.zeros(4)  # the NewtonResult.work counts, summed (whole numbers)
        self.result: DynamicsResult | None = None

    def add_work(self, records: np.ndarray) -> None:
        """Add the Newton iterations and work of steps' records (rows of :data:`RECORD`)."""
        if len(records):
            sums = records[:, 1:6].sum(axis=0)  # counts, exact in floating point
            self.n_newton += int(sums[0])
            self.work += sums[1:]

    def store(self, state: RodState, copy: bool = True) -> None:
        """Store ``state`` (a copy of it unless ``copy`` is False: a state no one else
        changes)."""
        self.t.append(state.time)
        self.states.append(state.copy() if copy else state)
        if self.energies:
            for kind, value in self.model.energies(state, self.loads).items():
                self.energy.setdefault(kind, []).append(value)

    def finish(self, status: int, message: str, started: float) -> None:
        self.result = DynamicsResult(
            t=np.array(self.t),
            states=self.states,
            energies={k: np.array(v) for k, v in self.energy.items()},
            status=status,
            message=message,
            t_events=[np.array(t) for t in self.t_events],
            state_events=self.state_events,
            n_steps=self.n_steps,
            n_rejected=self.n_rejected,
            n_newton=self.n_newton,
            wall_time=_time.perf_counter() - started,
            extras={"newton_work": self.work.astype(np.int64)},
        )
