"""Forward sensitivities of a launch's landing point with respect to the scene's action.

:func:`launch_jacobian` returns a launch and the Jacobian ``d(range, lateral) / d(action)`` (m per
action unit) of its landing point, carried through every stage of the launch by the
linearisation of that stage; :func:`launch_jacobian_fd` is its central-difference counterpart.
Any scene that provides a :class:`ReleaseLinearization` works: the Y catapult (pull, angle, yaw)
and the beam (pull, clamp angle) both do.

Placement: this module is in the scenes layer (it knows what a launch, a release event and a
flight are); the linearisations of the engine's solvers it is built from (equilibria, time steps,
the hidden frame state, the step interpolant) are in :mod:`physics.sensitivity`, which imports no
scene. What is scene-specific comes through the scene:

* ``scene.simulate(*action, observer=...)`` calls ``observer(linearization)`` when the hand lets
  go, with a :class:`ReleaseLinearization`: the model as released, the sensitivity of the held
  state to the action (the scene's hold: a prescribed pouch, a displacement-controlled pull), the
  change of the release's dead load, and how the separation event and the bird's release state
  are differentiated. The observer returns the ``on_step`` callback of the release's
  :func:`~physics.dynamics.integrate`; a refined rerun calls it again, so its last call belongs
  to the returned launch.
* ``scene.simulate`` returns a launch with ``result`` (:class:`~physics.launch.LaunchResult`) and
  ``release`` (the state at separation, None if the bird did not leave).
* ``scene.params`` has ``gravity``, ``drag``, ``drag_coefficient``, ``bird_diameter``,
  ``air_density``, ``bird_mass``, ``scheme`` and ``adaptive_tolerance``.

The stages:

1. Hold and release: :mod:`physics.sensitivity` (the scene's hold sensitivity, then one
   back substitution per direction and time step).
2. Release time. The separation ``g(state(t*)) = 0`` is located on the step's cubic Hermite
   interpolant: ``dt*/da = -(dg/da) / (dg/dt)``, ``dg`` through the interpolated state's
   sensitivity (:func:`~physics.sensitivity.interpolated_sensitivity`; the scene differentiates
   its own contact force); the release state's sensitivity is ``S(t*) + (d state / dt) dt*/da``.
   Where a slack band's force is exactly zero at the step's end the event stops there and
   ``dt*/da = 0`` (the computed map's derivative). A separation located at its step's start
   (the bird leaves the state the step starts from, e.g. the hold as the hand lets go: the
   located time sits on its lower bound) has no derivative and raises
   :class:`~physics.launch.NotDifferentiableError`.
3. Flight. In vacuum the landing point is closed form; with drag the variational equations
   ``d/dt (dp, dv) = (dv, A dv)``, ``A = -k (|u| I + u u^T / |u|)`` at the velocity ``u``
   relative to the wind, are integrated beside the flight by the integrator and at the
   tolerances of :func:`physics.flight.fly` (:func:`physics.flight.integrate_drag_flight`):
   exact derivatives of the flow, with no difference step to choose; the landing time moves by
   ``-dz / v_z``.
4. Time-step refinement. The launch is ``scene.simulate``'s; a scene that refines its time step
   reruns the release with the sensitivities, and the returned run's are kept.
5. Scene parameters (``launch_sensitivities(..., parameters=True)``). A linearisation may name
   parameters whose columns follow the actions': what each changes at fixed state is the
   scene's to say (:class:`ReleaseLinearization`'s ``d_mass``, ``d_elastic``, ``d_load``,
   ``d_flight``), and every stage above carries them like the actions' (the hold through its
   residual's change, each step through the terms of :mod:`physics.sensitivity`, 5., the event
   through the force's change, the flight through its variational columns in the wind and the
   drag factor). The Y: the band's Young's modulus (its springs), the bird's mass (the pouch's
   mass and weight, the bird's share of the pouch's push, ``k = c / m`` in flight) and the
   wind's horizontal components (the flight alone: ``A (dv - dw)`` in its variational
   equations).

Finite differences of the simulator need tight Newton tolerances (the scenes' ``newton_rtol``,
``newton_xtol``). A Newton solve stops at the first iterate within its tolerance, so the computed
map is the exact one plus an error of the order of the tolerance, and that error is only
piecewise smooth in the action: smooth while every step's iteration count stays the same, with
a jump where one changes. A difference quotient differentiates the error along with the map, or
divides a jump by its step; ``python -m benchmarks.sensitivity`` tabulates how far differences
at loose tolerances are off (``docs/engine.md``). The sensitivities are the derivatives of the
exact step map at the converged states, so they need no tight tolerances.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from physics.errors import SolverError
from physics.flight import Drag, integrate_drag_flight, vacuum_time_of_flight
from physics.launch import LaunchError, LaunchResult, NotDifferentiableError
from physics.model import Model
from physics.sensitivity import (
    SUPPORTED_SCHEMES,
    ElasticDerivative,
    LoadDerivative,
    StepSensitivity,
    initial_acceleration,
    interpolated_sensitivity,
)
from physics.state import RodState

__all__ = [
    "FD_STEP",
    "EventDerivatives",
    "LaunchSensitivity",
    "ReleaseLinearization",
    "landing_jacobian",
    "launch_jacobian",
    "launch_jacobian_fd",
    "launch_sensitivities",
    "relative_difference",
    "release_sensitivity",
]

# Central-difference step of every action component (m, rad). Against the sensitivities at tight
# tolerances (rtol 1e-11) the realistic Y's differences agree to 2e-8 at 1e-4, 7e-8 at 1e-5 and
# 1e-6 at 1e-6 (noise over the step); the paper Y's strongly curved map needs the smaller step:
# 2e-3 at 1e-4, 2e-5 at 1e-5 (truncation, falling as step^2).
FD_STEP = 1e-5
# A separation located within this fraction of its step from the step's start (the event
# location's own tolerance is 1e-12 of the step) is at the start: see release_sensitivity.
AT_STEP_START = 1e-9

# (release state, (dq, dv) along the action, (dq, dv) along time) -> the separation event's
# derivatives along the action (k,) and along time (a float), N per unit.
EventDerivatives = Callable[
    [RodState, tuple[np.ndarray, np.ndarray], tuple[np.ndarray, np.ndarray]],
    tuple[np.ndarray, float],
]


@dataclass(frozen=True)
class ReleaseLinearization:
    """What a scene gives the sensitivities when its hand lets go.

    Attributes:
        actions: names of the differentiated action components, in order (k of them).
        model: the model as released (the bird's node free).
        held: the hold's state, where the release starts.
        d_hold: (n_dofs, k) sensitivity of the held coordinates to the action.
        stiffness: band of the stiffness at the hold (for Newmark's initial acceleration).
        event_derivatives: differentiates the scene's separation event (:data:`EventDerivatives`).
        bird_release: ``(release state, dq, dv) -> (d_position, d_velocity)`` (3, k each): the
            bird's release position (m) and velocity (m/s) sensitivities in world coordinates
            from the release state's sensitivities (n_dofs, k).
        d_load: None, or ``d_load(t)`` the change of the release's dead load at time ``t``
            (:class:`~physics.sensitivity.StepSensitivity`).
        parameters: names of differentiated scene parameters (p of them, possibly none), whose
            columns follow the actions' in ``d_hold`` and below (k + p columns in all).
        d_mass, d_elastic: None, or how the parameters change the release's mass diagonal
            (n_dofs, k + p; kg) and elastic gradient (:class:`~physics.sensitivity.
            StepSensitivity`), zero in the actions' columns (left out without the parameters).
        d_flight: None (the flight depends on no direction but through the release state) or
            (4, k + p): the change of the flight's wind (rows 0-2, m/s) and the relative change
            ``dk / k`` of its drag factor (row 3) per unit of each direction.

    ``event_derivatives`` receives either the actions' k columns or all k + p.
    """

    actions: tuple[str, ...]
    model: Model
    held: RodState
    d_hold: np.ndarray
    stiffness: np.ndarray
    event_derivatives: EventDerivatives
    bird_release: Callable[[RodState, np.ndarray, np.ndarray], tuple[np.ndarray, np.ndarray]]
    d_load: LoadDerivative | None = None
    parameters: tuple[str, ...] = ()
    d_mass: np.ndarray | None = None
    d_elastic: ElasticDerivative | None = None
    d_flight: np.ndarray | None = None

    def columns(self, parameters: bool) -> slice:
        """The columns tracked: the actions', and the parameters' if ``parameters``."""
        return slice(None) if parameters else slice(len(self.actions))

    def tracker(self, parameters: bool = False) -> StepSensitivity:
        """The release's step sensitivities, started at the hold, for the actions and (if
        ``parameters``) the parameters."""
        cols = self.columns(parameters)
        d_hold = self.d_hold[:, cols]
        d_load = None if self.d_load is None else _sliced(self.d_load, cols)
        d_elastic = d_mass = None
        if parameters and self.d_elastic is not None:
            d_elastic = self.d_elastic
        if parameters and self.d_mass is not None:
            d_mass = self.d_mass
        held = self.held
        acceleration = None
        if d_mass is not None:
            free = ~self.model.fixed
            acceleration = np.zeros(self.model.n_dofs)
            residual = self.model.assemble(held.q, held).residual
            acceleration[free] = -residual[free] / self.model.mass[free]
        da0 = initial_acceleration(
            self.model,
            self.stiffness,
            d_hold,
            None if d_load is None else d_load(held.time),
            d_elastic=None if d_elastic is None else d_elastic(held.q, held),
            d_mass=d_mass,
            acceleration=acceleration,
        )
        zero = np.zeros_like(d_hold)
        return StepSensitivity(self.model, d_hold, zero, da0, d_load, d_mass, d_elastic)


def _sliced(function: Callable[..., np.ndarray], cols: slice) -> Callable[..., np.ndarray]:
    """``function`` with its (n, k + p) result cut to the columns ``cols``."""
    return lambda *args: function(*args)[:, cols]


@dataclass(frozen=True)
class LaunchSensitivity:
    """A launch and the derivatives of its outcome with respect to the action.

    Attributes:
        result: the launch, as ``scene.launch`` returns it.
        actions: the names of the action components (k), the columns below.
        jacobian: (2, k) d(range, lateral) / d(action) (m per m or rad).
        release_time: (k,) d(release time) / d(action) (s per action unit).
        release_position, release_velocity: (3, k) derivatives of the bird's release position
            (m per action unit) and velocity (m/s per action unit), one column per component.
        parameters: the names of the differentiated scene parameters (p; none unless asked).
        parameter_jacobian: (2, p) d(range, lateral) / d(parameter) (m per unit of each).
    """

    result: LaunchResult
    actions: tuple[str, ...]
    jacobian: np.ndarray
    release_time: np.ndarray
    release_position: np.ndarray
    release_velocity: np.ndarray
    parameters: tuple[str, ...] = ()
    parameter_jacobian: np.ndarray = field(default_factory=lambda: np.zeros((2, 0)))


def launch_jacobian(scene: Any, *action: float) -> tuple[LaunchResult, np.ndarray]:
    """The launch ``scene.launch(*action)`` and the (2, k) Jacobian of its landing point
    d(range, lateral) / d(action) by forward sensitivities, one column per component of the
    scene's differentiated action (the Y: pull, angle, yaw; the beam: pull, angle).

    Raises :class:`~physics.launch.LaunchError` if the launch did not complete and
    :class:`~physics.launch.NotDifferentiableError` if it completed without a derivative there.
    """
    sens = launch_sensitivities(scene, *action)
    return sens.result, sens.jacobian


def launch_sensitivities(scene: Any, *action: float, parameters: bool = False) -> LaunchSensitivity:
    """The launch and the sensitivities of its release and landing (see the module docstring),
    with respect to the action and, if ``parameters``, to the scene parameters its release's
    linearisation names (the Y: the band's Young's modulus, the bird's mass, the wind's x and
    y components; module docstring, 5.).

    The sensitivities ride along ``scene.simulate``'s release (its ``observer``), the run that
    is returned after any time-step refinement. Raises :class:`~physics.launch.LaunchError` if
    the launch did not complete, ValueError for adaptive time steps (not differentiated).
    """
    p = scene.params
    if p.adaptive_tolerance is not None:
        raise ValueError(
            "adaptive_tolerance must be None for sensitivities: the adaptive step sizes depend "
            "on the action and are not differentiated"
        )
    if p.scheme not in SUPPORTED_SCHEMES:
        raise ValueError(f"scheme must be one of {SUPPORTED_SCHEMES}, got {p.scheme!r}")
    runs: list[tuple[ReleaseLinearization, StepSensitivity]] = []

    def track(linearization: ReleaseLinearization) -> StepSensitivity:
        runs.append((linearization, linearization.tracker(parameters)))
        return runs[-1][1]

    launch = scene.simulate(*action, observer=track)
    result = launch.result
    if result.status != "ok" or launch.release is None:
        raise LaunchError(
            f"the launch did not complete ({result.status}): {result.message}", result
        )
    linearization, tracker = runs[-1]
    try:
        d_time, dq, dv = release_sensitivity(linearization, tracker, launch.release)
        d_pos, d_vel = linearization.bird_release(launch.release, dq, dv)
        d_flight = linearization.d_flight
        if d_flight is not None:
            d_flight = d_flight[:, linearization.columns(parameters)]
        jac = landing_jacobian(p, result, d_pos, d_vel, d_flight)
    except SolverError as exc:
        raise NotDifferentiableError(f"no derivative at this action: {exc}", result) from exc
    k = len(linearization.actions)
    names = linearization.parameters if parameters else ()
    return LaunchSensitivity(
        result,
        linearization.actions,
        jac[:, :k],
        d_time[:k],
        d_pos[:, :k],
        d_vel[:, :k],
        names,
        jac[:, k:],
    )


def launch_jacobian_fd(
    scene: Any, *action: float, steps: Sequence[float] | None = None
) -> tuple[LaunchResult, np.ndarray]:
    """The launch and the (2, k) landing Jacobian by central differences (1 + 2 k launches)
    over the components of ``action`` as given.

    ``steps`` are the differences of the components (m, rad; :data:`FD_STEP` each by default).
    Use tight Newton tolerances (module docstring). Raises :class:`~physics.launch.LaunchError`
    if any of the launches did not complete.
    """
    centre_action = np.array(action, dtype=float)
    steps = [FD_STEP] * len(action) if steps is None else list(steps)
    if len(steps) != len(action):
        raise ValueError(f"steps must have {len(action)} entries (one per action), got {steps}")
    centre = _completed(scene, centre_action)
    jac = np.empty((2, len(action)))
    for j, step in enumerate(steps):
        if not step > 0.0:
            raise ValueError(f"steps[{j}] must be positive, got {step}")
        offset = np.zeros(len(action))
        offset[j] = step
        hi = _completed(scene, centre_action + offset)
        lo = _completed(scene, centre_action - offset)
        jac[:, j] = (_landing(hi) - _landing(lo)) / (2.0 * step)
    return centre, jac


def relative_difference(exact: np.ndarray, approx: np.ndarray) -> float:
    """Largest over action columns of |exact - approx| / |exact| (Euclidean over the outputs)."""
    errors = np.linalg.norm(exact - approx, axis=0) / np.linalg.norm(exact, axis=0)
    return float(errors.max())


# ---------------------------------------------------------------------------------- release
def release_sensitivity(
    linearization: ReleaseLinearization, tracker: StepSensitivity, sep: RodState
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Sensitivities of the release time (k,) and of the release state's coordinates and rates
    (n_dofs, k each), from the event's step held by ``tracker``."""
    old, new = tracker.last[:2]
    if sep.time - old.time <= AT_STEP_START * (new.time - old.time):
        # Located at the step's start: the bird already separates in the state the step starts
        # from (e.g. the hold, at the instant the hand lets go), where the located time sits
        # on its lower bound and the crossing formula below does not hold.
        raise SolverError(
            "the separation is located at the start of its step (the bird separates as the "
            "step begins): the release time has no derivative at this action"
        )
    dq, dv, rate_q, rate_v = interpolated_sensitivity(tracker, sep)
    g_a, g_t = linearization.event_derivatives(sep, (dq, dv), (rate_q, rate_v))
    if g_t != 0.0:
        d_time = -g_a / g_t
    elif not g_a.any() and sep.time == new.time:
        # A slack band pushes with exactly zero force: the event stops on the step's end, where
        # the force first vanishes, and the located time does not move with the action.
        d_time = np.zeros_like(g_a)
    else:
        raise SolverError(
            "the separation force touches zero without crossing it: the release time has no "
            "derivative at this action"
        )
    return d_time, dq + rate_q * d_time, dv + rate_v * d_time


# ---------------------------------------------------------------------------------- flight
def landing_jacobian(
    params: Any,
    result: LaunchResult,
    d_pos: np.ndarray,
    d_vel: np.ndarray,
    d_flight: np.ndarray | None = None,
) -> np.ndarray:
    """d(range, lateral) (2, k) of the flight from the release of ``result``, for release
    position and velocity sensitivities ``d_pos``, ``d_vel`` (3, k) and changes ``d_flight`` of
    the flight's wind and drag factor (:class:`ReleaseLinearization`; None: none); ``params``
    has the scene's ``gravity``, ``drag``, ``drag_coefficient``, ``bird_diameter``,
    ``air_density``, ``bird_mass`` and optionally ``wind`` (m/s, still air without it)."""
    pos, vel = np.array(result.release_position), np.array(result.release_velocity)
    g = params.gravity
    k = 0.0
    wind = tuple(getattr(params, "wind", (0.0, 0.0, 0.0)))
    if params.drag:
        drag = Drag(params.drag_coefficient, params.bird_diameter, params.air_density, wind)
        k = drag.factor(params.bird_mass)
    if k == 0.0:  # in vacuum neither the wind nor the drag factor acts
        return _vacuum_landing_jacobian(pos, vel, d_pos, d_vel, g)
    d_par = np.zeros((4, d_pos.shape[1]))
    if d_flight is not None:
        d_par[:3] = d_flight[:3]
        d_par[3] = k * d_flight[3]
    return _drag_landing_jacobian(pos, vel, d_pos, d_vel, g, k, np.array(wind), d_par)


def _vacuum_landing_jacobian(pos, vel, d_pos, d_vel, g) -> np.ndarray:
    """Closed form: ``x + t_f v`` with ``z + v_z t_f - g t_f^2 / 2 = 0``."""
    tf = vacuum_time_of_flight(vel[2], pos[2], g)
    d_tf = -(d_pos[2] + tf * d_vel[2]) / (vel[2] - g * tf)
    return d_pos[:2] + tf * d_vel[:2] + np.outer(vel[:2], d_tf)


def _drag_landing_jacobian(pos, vel, d_pos, d_vel, g, k, wind, d_par) -> np.ndarray:
    """The flight with quadratic drag (``k``, 1/m) in ``wind`` (m/s) and its variational
    equations (the columns' wind and drag factor changes ``d_par``, 4 x k), to z = 0."""
    n_cols = d_pos.shape[1]
    state = np.concatenate([pos, vel, np.vstack([d_pos, d_vel]).ravel()])
    end = integrate_drag_flight(state, k, wind=wind, d_parameters=d_par, gravity=g).state
    dp = end[6:].reshape(6, n_cols)[:3]
    d_tf = -dp[2] / end[5]
    return dp[:2] + np.outer(end[3:5], d_tf)


def _completed(scene: Any, action: np.ndarray) -> LaunchResult:
    result = scene.launch(*action)
    if result.status != "ok":
        raise LaunchError(
            f"the launch at {action.tolist()} did not complete ({result.status}): {result.message}",
            result,
        )
    return result


def _landing(result: LaunchResult) -> np.ndarray:
    return np.array([result.range, result.lateral])
