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

A step runs compiled (:func:`_step_kernel`): the Newton solve, the scheme's update of ``q, v, a``
and, for events that take forces, the elastic forces at the new state, in one call; it starts
from the last step's LU factors while they pay (:meth:`TimeStepper._solve`).
"""

from __future__ import annotations

import time as _time
from abc import ABC, abstractmethod
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace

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
    NewtonOptions,
    NewtonResult,
    NewtonSystem,
    _newton,
    newton_arguments,
    newton_result,
)
from physics.state import Loads, RodState
from physics.validation import check_finite_array, check_int_at_least, check_positive

MAX_FRESH_STEPS = 16  # longest run of steps from fresh Jacobians before old factors are tried


class StepFailure(Exception):
    """One time step did not converge (handled by :func:`integrate`, which cuts the step)."""

    def __init__(self, result: NewtonResult):
        super().__init__(result.message)
        self.result = result


class TimeStepper(ABC):
    """Base class of the implicit schemes.

    Args:
        model: the rod network.
        options: Newton tolerances.
    """

    name: str = ""
    order: int = 0
    code: int = -1  # the scheme's finish in _step_kernel
    load_fraction: float = 1.0  # where in the step time-dependent loads are evaluated

    def __init__(self, model: Model, options: NewtonOptions = DEFAULT_NEWTON) -> None:
        self.model = model
        self.options = options
        self._jacobian = model.new_jacobian()
        self._factors_of: tuple[float, np.ndarray] | None = None  # (c, fixed DOFs) factorised
        self._wait, self._backoff = 0, 1  # steps until the factors are tried again, next wait
        self._linearization: BandMatrix | None = None
        self._last_solve: tuple[NewtonSystem, np.ndarray] | None = None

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
        c, y_tilde, y0 = self._system(state, dt)
        system = NewtonSystem(state, c, y_tilde, dead_load, end_moments)
        result, (q, v, a, frames, force) = self._solve(system, y0, dt, forces)
        if not result.converged:
            raise StepFailure(result)
        self._last_solve = (system, result.y)
        # every step allocates its own arrays, so the state can own them
        tangents, directors, ref_twist, edge_angles = frames
        new = RodState(state.time + dt, q, v, tangents, directors, ref_twist, edge_angles, a)
        return new, result, (force if forces else None)

    def _solve(self, system: NewtonSystem, y0: np.ndarray, dt: float, forces: bool):
        """The step's :meth:`_run`, from the last step's factors where they pay.

        They serve while the step and the constraints stay the same (chord steps; a slow
        contraction assembles a Jacobian, see :func:`~physics.newton.newton_solve`). A solve
        from them that still needed a Jacobian makes the next steps start from fresh ones,
        1, 2, 4, ... up to ``MAX_FRESH_STEPS`` steps after such solves in a row (the old factors
        of a fast-changing Jacobian lead Newton further away). A solve that fails is redone
        before the step is cut: from a fresh Jacobian if it started from the old factors, then
        from the scheme's fallback guess (:meth:`_fallback_guess`) if it has one.
        """
        model, c, last = self.model, system.mass_coefficient, self._factors_of
        same = last is not None and last[0] == c and last[1] is model.fixed_dofs
        reuse = same and self._wait == 0
        self._wait = max(0, self._wait - 1)
        self._factors_of = None
        result, end = self._run(system, y0, dt, forces, reuse)
        if reuse and result.converged and result.work[1] == 0:
            self._backoff = 1
        elif reuse:
            self._wait, self._backoff = self._backoff, min(2 * self._backoff, MAX_FRESH_STEPS)
        if reuse and not result.converged:
            first = result
            result, end = self._run(system, y0, dt, forces, False)
            result = _after(first, result)
        if not result.converged and (guess := self._fallback_guess(system.source, dt)) is not None:
            first = result
            result, end = self._run(system, guess, dt, forces, False)
            result = _after(first, result)
        if result.converged and self._jacobian.factored:
            self._factors_of = (c, model.fixed_dofs)
        return result, end

    def _run(self, system: NewtonSystem, y0: np.ndarray, dt: float, forces: bool, reuse: bool):
        """One compiled step (:func:`_step_kernel`): the Newton result and the new ``q, v, a``
        (those of the last iterate if Newton failed), the frames at ``q`` (if it converged) and
        with ``forces`` the elastic forces ``-grad E`` at ``q``."""
        model, source = self.model, system.source
        arguments = newton_arguments(model, system, y0, self._jacobian, self.options, None, reuse)
        n = model.n_dofs
        frames = model.new_frames()
        force = np.empty(n if forces else 0)
        a0 = source.a if source.a is not None else _NO_ACCELERATIONS
        q, v, a = np.empty(n), np.empty(n), np.empty(n)
        returned = _step_kernel(
            self.code, dt, source.q, source.v, a0, model.fixed, arguments, forces,
            model._no_load, force, frames, q, v, a,
        )  # fmt: skip
        result = newton_result(model, system, self._jacobian, None, returned, arguments)
        return result, (q, v, a, frames, force)

    def _fallback_guess(self, state: RodState, dt: float) -> np.ndarray | None:
        """Another guess of the step from ``state`` to retry a failed solve from, or None."""
        return None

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

    def linearize(self, jacobian: BandMatrix) -> None:
        """Assemble the Jacobian of the last converged step at its solution into ``jacobian``
        (not factorised): :attr:`last_jacobian` into a matrix of the caller's."""
        if self._last_solve is None:
            raise RuntimeError("linearize needs a converged step")
        system, y = self._last_solve
        self.model.assemble(
            y,
            system.source,
            mass_coefficient=system.mass_coefficient,
            y_tilde=system.y_tilde,
            dead_load=system.dead_load,
            end_moments=system.end_moments,
            jacobian=jacobian,
        )

    @abstractmethod
    def _system(self, state: RodState, dt: float) -> tuple[float, np.ndarray, np.ndarray]:
        """Mass coefficient ``c`` (1/s^2), target ``y_tilde`` and initial guess of the step."""


class ImplicitEuler(TimeStepper):
    """Backward Euler: ``M (q1 - q0 - dt v0) / dt^2 = f(q1)``, ``v1 = (q1 - q0) / dt``.

    The guess of a step's solve is ``q0 + h v0 + h^2 a0`` (``h``: the time its solve spans,
    ``dt`` here), the last step's acceleration held. Where the acceleration changes abruptly
    within a long step (a release) that guess can overshoot: a solve that fails from it is
    redone from the constant-velocity guess ``q0 + h v0`` before the step is cut.
    """

    name = "implicit_euler"
    order = 1
    code = 0
    span = 1.0  # the fraction of the step its backward-Euler solve spans

    def _system(self, state, dt):
        return _backward_euler(state, self.span * dt, self.model, state.a)

    def _fallback_guess(self, state, dt):
        return None if state.a is None else _backward_euler(state, self.span * dt, self.model)[2]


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
    span = 0.5


class Newmark(TimeStepper):
    """Newmark average acceleration (beta = 1/4, gamma = 1/2), the trapezoidal rule.

    ``q1 = q0 + dt v0 + dt^2 (a0 + a1) / 4``, ``v1 = v0 + dt (a0 + a1) / 2``, ``M a1 = f(q1)``.
    The guess of ``q1`` is ``q0 + dt v0 + dt^2 a0 / 2`` (``a1 = a0``); a solve that fails from
    it is redone from the constant-velocity guess ``q0 + dt v0`` before the step is cut.
    """

    name = "newmark"
    order = 2
    code = 2

    def _system(self, state, dt):
        return self._newmark(state, dt, True)

    def _fallback_guess(self, state, dt):
        return self._newmark(state, dt, False)[2]

    def _newmark(self, state: RodState, dt: float, accelerate: bool):
        a0 = self._acceleration(state)
        model = self.model
        y_tilde, y0 = np.empty(model.n_dofs), np.empty(model.n_dofs)
        c = _newmark_system(state.q, state.v, a0, dt, model.damping, model.fixed, accelerate,
                            y_tilde, y0)  # fmt: skip
        return c, y_tilde, y0

    def _acceleration(self, state: RodState) -> np.ndarray:
        if state.a is not None:
            return state.a
        raise ValueError("the Newmark scheme needs state.a; integrate() computes it at the start")


def _after(first: NewtonResult, second: NewtonResult) -> NewtonResult:
    """``second``, a solve redone after ``first`` failed, with the work of both."""
    (a0, a1, a2, a3), (b0, b1, b2, b3) = first.work, second.work
    work = (a0 + b0, a1 + b1, a2 + b2, a3 + b3)
    return replace(second, iterations=first.iterations + second.iterations, work=work)


_NO_ACCELERATIONS = np.zeros(0)


def _backward_euler(state: RodState, h: float, model: Model, a0: np.ndarray | None = None):
    """``c, y_tilde, y0`` of a backward-Euler step of ``h`` (s) from ``state``, new arrays;
    the guess holds the acceleration ``a0`` (m/s^2 per DOF) if given, else the velocity."""
    y_tilde, y0 = np.empty(model.n_dofs), np.empty(model.n_dofs)
    a0 = _NO_ACCELERATIONS if a0 is None else a0
    c = _backward_euler_system(state.q, state.v, a0, h, model.damping, model.fixed, y_tilde, y0)
    return c, y_tilde, y0


@njit(cache=True)
def _step_kernel(code, dt, q0, v0, a0, fixed, newton, forces, no_load, force, frames, q, v, a):
    """A time step in compiled code: Newton's solve (:func:`physics.newton._newton` on its
    arguments ``newton``), the finish of the scheme ``code`` (:class:`ImplicitEuler` 0,
    :class:`ImplicitMidpoint` 1, :class:`Newmark` 2; none for -1, a static solve) and, with
    ``forces``, the elastic forces ``-grad E`` (no loads, no inertia, fixed DOFs kept) into
    ``force``; the frames at the new state (a static solve's solution) into ``frames`` if it
    converged; the new state's coordinates, rates and accelerations into ``q, v, a``. Returns
    what ``_newton`` returned.

    Compiled code called from Python here returns no arrays: boxing one runs Python code, where
    a signal handler's exception (a time limit) would be lost inside the call.
    """
    returned = _newton(newton[0], newton[1], newton[2], newton[3], newton[4], newton[5],
                       newton[6], newton[7], newton[8], newton[9])  # fmt: skip
    y = newton[9][0][returned[4]]
    if code == 0:
        _euler_finish(y, q0, v0, dt, fixed, q, v, a)
    elif code == 1:
        _midpoint_finish(y, q0, v0, dt, fixed, q, v, a)
    elif code == 2:
        _newmark_finish(y, q0, v0, a0, dt, fixed, q, v, a)
    if returned[0] == 0:
        geometry, source, system, band, buffers = newton[:3] + newton[8:]
        if forces:
            off = dt < 0.0  # run-time False: a literal would compile the kernel a second time
            elastic = (system[0], 0.0, q, no_load, system[4], off, system[6], system[7])
            assembly_kernel(geometry)(geometry, source, elastic, q, off, band[0], band[1],
                                      band[2], force, frames, buffers[4][1],
                                      buffers[5][1])  # fmt: skip
            for i in range(force.shape[0]):
                force[i] = -force[i]
        else:
            frames_kernel(geometry)(geometry, source, q if code >= 0 else y, frames)
    return returned


def static_solve(model: Model, arguments: tuple, frames: tuple) -> tuple:
    """:func:`_step_kernel` without a scheme: Newton's solve alone on ``arguments`` (of
    :func:`~physics.newton.newton_arguments`), for :func:`~physics.newton.newton_solve`, the
    frames at the solution into ``frames`` (of :meth:`~physics.model.Model.new_frames`); what
    ``_newton`` returned. Static solves and time steps share the one compiled call: each
    compiled function that Python calls links and optimises the whole assembly again."""
    none = _NO_ACCELERATIONS
    return _step_kernel(-1, 0.0, none, none, none, model.fixed, arguments, False, none, none,
                        frames, none, none, none)  # fmt: skip


# The schemes' arithmetic, one compiled pass over the DOFs each (``fixed``: the model's mask).
@njit(cache=True)
def _backward_euler_system(q, v, a, h, gamma, fixed, y_tilde, y0):
    """``c`` (returned), ``y_tilde`` and the guess ``y0`` of a backward-Euler step of ``h``
    (s), with mass-proportional damping ``gamma M (y - q) / h`` folded into ``c`` and
    ``y_tilde``. The guess is ``q + h v + h^2 a`` on free DOFs, with constant velocity for an
    empty ``a``."""
    c_inertia = 1.0 / h**2
    c = c_inertia + gamma / h
    accelerate = a.shape[0] > 0
    for i in range(q.shape[0]):
        y_tilde[i] = (c_inertia * (q[i] + h * v[i]) + gamma / h * q[i]) / c
        if fixed[i]:
            y0[i] = q[i]
        else:
            y0[i] = q[i] + h * v[i] + (h * h * a[i] if accelerate else 0.0)
    return c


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


@njit(cache=True)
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
    """

    function: Callable[..., float]
    terminal: bool = False
    direction: float = 0.0
    name: str = ""
    forces: bool = False

    def value(self, state: RodState, force: np.ndarray | None) -> float:
        """``g`` at ``state`` (``force``: its elastic forces, used if ``forces``)."""
        return float(self.function(state, force) if self.forces else self.function(state))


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
    located, while ``stepper.last_jacobian`` still holds that step's Jacobian (sensitivities).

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
    force = -model.frames_at(current.q, current, forces=True).residual if forces else None
    g_prev = [e.value(current, force) for e in events]
    h, good, k, status, message = dt, 0, 0, 0, "reached t_end"
    while current.time < t_end - 1e-9 * dt:
        step = min(h, t_end - current.time)
        try:
            if load_scale is not None:
                factor = float(load_scale(current.time + stepper.load_fraction * step))
                if factor != scale:  # else the last step's array serves: steps only read it
                    dead, scale = gravity_only + factor * scaled, factor
            new, res, force = stepper.advance(current, step, dead, moments, forces)
        except StepFailure as failure:
            out.n_rejected += 1
            h, good = 0.5 * step, 0
            if h < dt / 2**max_halvings:
                out.finish(1, "failed", started)
                raise ConvergenceError(
                    f"time step failed after {max_halvings} halvings: {failure}",
                    step=k,
                    time=current.time,
                    residual=failure.result.residual_norm,
                    partial=out.result,
                ) from None
            continue
        out.n_newton += res.iterations
        out.add_work(res.work)
        if control is not None:
            h, accepted = control.next_step(current, new, step)
            if not accepted:
                out.n_rejected += 1
                if h < dt / 2**max_halvings:
                    out.finish(1, "failed", started)
                    raise ConvergenceError(
                        f"local error above error_tolerance = {error_tolerance} m at a step of "
                        f"{h:.3g} s",
                        step=k,
                        time=current.time,
                        residual=res.residual_norm,
                        partial=out.result,
                    )
                continue
        out.n_steps += 1
        k += 1
        good += 1
        if control is None and h < dt and good >= 2:
            h, good = min(2 * h, dt), 0
        if on_step is not None:
            on_step(stepper, current, new, step)
        hit = _locate_events(model, events, current, new, force, g_prev, out) if events else None
        if hit is not None:
            index, current = hit
            out.store(current)
            status, message = 1, f"terminal event {events[index].name or index} occurred"
            break
        current = new
        if k % store_every == 0 or current.time >= t_end - 1e-9 * dt:
            out.store(current, copy=False)  # a step's new state owns its arrays
    out.finish(status, message, started)
    return out.result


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


def _locate_events(model, events, s0, s1, force1, g_prev, out) -> tuple[int, RodState] | None:
    """Record the crossings of every event in the step s0 -> s1 (``force1``: the elastic
    forces at s1, for events that take them); the first terminal one."""
    first_terminal: tuple[float, int, RodState] | None = None
    for i, event in enumerate(events):
        g1 = event.value(s1, force1)
        g0 = g_prev[i]
        g_prev[i] = g1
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
        self.work = [0, 0, 0, 0]  # the NewtonResult.work counts, summed
        self.result: DynamicsResult | None = None

    def add_work(self, work: tuple[int, int, int, int]) -> None:
        total = self.work
        for i, count in enumerate(work):
            total[i] += count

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
            extras={"newton_work": np.array(self.work, dtype=np.int64)},
        )
