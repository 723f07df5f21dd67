"""Forward sensitivities of the Y catapult's landing point with respect to the action.

:func:`launch_jacobian` returns a launch and the Jacobian ``d(range, lateral) / d(pull, angle,
yaw)`` (m/m, m/rad, m/rad) of its landing point, carried through every stage of the launch by
the linearisation of that stage; :func:`launch_jacobian_fd` is its central-difference
counterpart. Each of the three action directions is one column of a sensitivity matrix ``S``
(n_dofs x 3) of the state.

1. Hold. The pouch is prescribed at ``x_p(a) = rest - pull u(angle, yaw)``; the free DOFs solve
   ``R(q_f; x_p) = 0``. With ``K = dR/dq`` at the equilibrium (pouch free), ``K_ff S_f =
   -K_fp dx_p/da``: one factorisation of ``K`` with the pouch rows replaced by identity rows.
2. Release. Each step solves ``r(y) = c M (y - y_tilde(q_n, v_n, a_n)) + grad E(y; F_n) - f = 0``
   (``F_n``: the step's source frames). Differentiating at the converged ``y``:
   ``J dy = M (c dq_n + c_v dv_n + c_a da_n) - K_theta psi``, with ``J`` the step's Jacobian at
   ``y`` (the stepper leaves it assembled; completed as in 3., it is factorised once per step
   and every column is one back substitution), ``c_v, c_a`` the coefficients of ``v_n, a_n``
   in ``c y_tilde``, and the new state follows from the scheme's update formulas.
3. Hidden frame state (3-D). The reference directors ``u`` are time-parallel transported from
   step to step, so they are state that ``q`` does not hold. Rotating every ``u_e`` by an angle
   ``phi_e`` about its tangent and subtracting ``phi_e`` from the twist angle ``theta_e`` leaves the
   material frames, the reference twists' effect (``tau = s_b theta_b - s_a theta_a + m``, and
   ``m`` changes by ``s_b phi_b - s_a phi_a``) and so every force unchanged, and the step map
   commutes with it (parallel transport commutes with rotations about the tangent): the landing
   point does not depend on this gauge. Sensitivities are kept in the gauge in which a perturbed
   state's directors are the unperturbed ones *spatially* parallel transported onto the perturbed
   tangents; their perturbation is then ``dq`` alone. Three holonomy terms keep to that gauge:

   * the step's frames at ``y`` are transported from the *perturbed* source tangent ``t_n + dt_n``,
     not from ``t_n``: they differ by the rotation ``psi_e``, the holonomy of the geodesic
     triangle ``(t_n, t_n + dt_n, t_y)`` on the unit sphere, whose solid angle to first order is
     ``psi = dt_n . (t_y x t_n) / (1 + t_n . t_y)``; a rotation of ``u`` acts like a twist-angle
     change, hence the term ``K_theta psi = (J - c M) psi`` (``psi`` on the twist DOFs);
   * the new state's directors are transported ``t_n -> t_{n+1}`` along the perturbed path, which
     differs from the gauge's path by the quadrilateral ``t_n, t_n + dt_n, t_{n+1} + dt_{n+1},
     t_{n+1}``: its holonomy ``(dt_n + dt_{n+1}) . (t_{n+1} x t_n) / (1 + t_n . t_{n+1})`` is added
     to ``d theta_{n+1}`` (:func:`transport_holonomy`);
   * the same holonomy, with ``dt_n = 0``, is part of the step's Jacobian itself: the
     directors at ``y`` are transported from ``t_n``, not from ``t_y`` (the assembly adds it,
     ``physics/assembly.py:_transport_holonomy``).

   The cable string's twist angles are fixed and act on nothing, so they carry no sensitivity.
   Zeroing all three terms changes the landing Jacobian at (0.25 m, 35 deg, yaw 10 deg) by 4e-5
   relative on the paper preset (a bending, twisting string) and 1e-8 on the realistic one (the
   twist lives only in the stiff fork): small here, but the step map is wrong without them.
4. Release time. The separation ``g(state(t*)) = 0`` is located on the step's cubic Hermite
   interpolant: ``dt*/da = -(dg/da) / (dg/dt)``, ``dg`` through the interpolated state's
   sensitivity (with the exact stiffness rows of the pouch; the interpolated frames are
   transported from the step's start, so its twist gets the same holonomy); the release state's
   sensitivity is ``S(t*) + (d state / dt) dt*/da``. Where a slack band's force is exactly zero
   at the step's end the event stops there and ``dt*/da = 0`` (the computed map's derivative).
5. Flight. In vacuum the landing point is closed form; with drag the variational equations
   ``d/dt (dp, dv) = (dv, A dv)``, ``A = -k (|v| I + v v^T / |v|)``, are integrated beside the
   flight by the integrator and at the tolerances of :func:`physics.flight.fly`
   (:func:`physics.flight.integrate_drag_flight`): exact derivatives of the flow, with no
   difference step to choose; the landing time moves by ``-dz / v_z``.
6. Time-step refinement. The launch is ``scene.simulate``'s; its release is integrated again with
   the returned run's step (``result.solver["dt"]``) and tolerances while the sensitivities are
   propagated, and must reproduce the returned release state exactly.

Finite differences of the simulator need tight Newton tolerances (``YParams.newton_rtol``,
``newton_xtol``). A Newton solve stops at the first iterate within its tolerance, so the computed
map is the exact one plus an error of the order of the tolerance, and that error is only
piecewise smooth in the action: smooth while every step's iteration count stays the same, with
a jump where one changes. A difference quotient differentiates the error along with the map, or
divides a jump by its step; ``python -m benchmarks.sensitivity`` tabulates how far differences
at loose tolerances are off (``docs/engine.md``). The sensitivities are the derivatives of the
exact step map at the converged states, so they need no tight tolerances.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.linalg.blas import dgbmv

from physics.dynamics import Event, TimeStepper
from physics.errors import LaunchError, NotDifferentiableError, SolverError
from physics.flight import Drag, integrate_drag_flight, vacuum_time_of_flight
from physics.launch import LaunchResult
from physics.model import Model
from physics.scenes.ycatapult import Rig, YCatapult, YParams
from physics.state import RodState

__all__ = [
    "ACTIONS",
    "FD_STEPS",
    "band_matmul",
    "hermite_weights",
    "hold_sensitivity",
    "landing_jacobian",
    "launch_jacobian",
    "launch_jacobian_fd",
    "launch_sensitivities",
    "LaunchSensitivity",
    "relative_difference",
    "StepSensitivity",
    "transport_holonomy",
]

ACTIONS = ("pull", "angle", "yaw")
# Central-difference steps (m, rad, rad). Against the sensitivities at tight tolerances (rtol 1e-11)
# the realistic preset's differences agree to 2e-8 at 1e-4, 7e-8 at 1e-5 and 1e-6 at 1e-6 (noise
# over the step); the paper preset's strongly curved map needs the smaller step: 2e-3 at 1e-4,
# 2e-5 at 1e-5 (truncation, falling as step^2).
FD_STEPS = (1e-5, 1e-5, 1e-5)
SUPPORTED_SCHEMES = ("implicit_euler", "implicit_midpoint", "newmark")


@dataclass(frozen=True)
class LaunchSensitivity:
    """A launch and the derivatives of its outcome with respect to (pull, angle, yaw).

    Attributes:
        result: the launch, as ``YCatapult.launch`` returns it.
        jacobian: (2, 3) d(range, lateral) / d(pull, angle, yaw) (m/m, m/rad, m/rad).
        release_time: (3,) d(release time) / d(action) (s/m, s/rad, s/rad).
        release_position, release_velocity: (3, 3) derivatives of the bird's release position
            (m per action unit) and velocity (m/s per action unit), one column per action.
    """

    result: LaunchResult
    jacobian: np.ndarray
    release_time: np.ndarray
    release_position: np.ndarray
    release_velocity: np.ndarray


def launch_jacobian(
    scene: YCatapult, pull: float, angle: float, yaw: float = 0.0
) -> tuple[LaunchResult, np.ndarray]:
    """The launch ``scene.launch(pull, angle, yaw)`` and the (2, 3) Jacobian of its landing point
    d(range, lateral) / d(pull, angle, yaw) in m/m, m/rad, m/rad, by forward sensitivities.

    Raises :class:`~physics.errors.LaunchError` if the launch did not complete and
    :class:`~physics.errors.NotDifferentiableError` if it completed without a derivative there.
    """
    sens = launch_sensitivities(scene, pull, angle, yaw)
    return sens.result, sens.jacobian


def launch_sensitivities(
    scene: YCatapult, pull: float, angle: float, yaw: float = 0.0
) -> LaunchSensitivity:
    """The launch and the sensitivities of its release and landing (see the module docstring).

    The sensitivities ride along ``scene.simulate``'s release (its ``observer``), the run that
    is returned after any time-step refinement. Raises :class:`~physics.errors.LaunchError` if the
    launch did not complete, ValueError for adaptive time steps (not differentiated).
    """
    p = scene.params
    if p.adaptive_tolerance is not None:
        raise ValueError(
            "adaptive_tolerance must be None for sensitivities: the adaptive step sizes depend "
            "on the action and are not differentiated"
        )
    if p.scheme not in SUPPORTED_SCHEMES:
        raise ValueError(f"scheme must be one of {SUPPORTED_SCHEMES}, got {p.scheme!r}")
    d_target = -np.column_stack(_direction_derivatives(pull, angle, yaw))
    trackers: list[StepSensitivity] = []

    def track(model: Model, rig: Rig, held: RodState) -> StepSensitivity:
        dq0, stiffness = hold_sensitivity(model, held, rig.pouch, d_target)
        da0 = _initial_acceleration(model, stiffness, dq0)
        trackers.append(StepSensitivity(model, dq0, np.zeros_like(dq0), da0))
        return trackers[-1]

    launch = scene.simulate(pull, angle, yaw, observer=track)
    result = launch.result
    if result.status != "ok" or launch.release is None:
        raise LaunchError(
            f"the launch did not complete ({result.status}): {result.message}", result
        )
    model, pouch, sep, tracker = launch.model, launch.rig.pouch, launch.release, trackers[-1]
    event = scene.separation_event(model, pouch)
    try:
        d_time, d_state_q, d_state_v = release_sensitivity(model, tracker, sep, pouch, event)
        dofs = model.node_dofs[pouch]
        d_pos, d_vel = d_state_q[dofs], d_state_v[dofs]
        jac = landing_jacobian(p, result, d_pos, d_vel)
    except SolverError as exc:
        raise NotDifferentiableError(f"no derivative at this action: {exc}", result) from exc
    return LaunchSensitivity(result, jac, d_time, d_pos, d_vel)


def launch_jacobian_fd(
    scene: YCatapult,
    pull: float,
    angle: float,
    yaw: float = 0.0,
    steps: tuple[float, float, float] = FD_STEPS,
) -> tuple[LaunchResult, np.ndarray]:
    """The launch and the (2, 3) landing Jacobian by central differences (1 + 6 launches).

    ``steps`` are the differences in pull (m), angle (rad) and yaw (rad); see :data:`FD_STEPS`.
    Use tight Newton tolerances (module docstring). Raises :class:`~physics.errors.LaunchError`
    if any of the launches did not complete.
    """
    action = np.array([pull, angle, yaw], dtype=float)
    centre = _completed(scene, action)
    jac = np.empty((2, 3))
    for j, step in enumerate(steps):
        if not step > 0.0:
            raise ValueError(f"steps[{j}] ({ACTIONS[j]}) must be positive, got {step}")
        offset = np.zeros(3)
        offset[j] = step
        hi, lo = _completed(scene, action + offset), _completed(scene, action - offset)
        jac[:, j] = (_landing(hi) - _landing(lo)) / (2.0 * step)
    return centre, jac


def relative_difference(exact: np.ndarray, approx: np.ndarray) -> float:
    """Largest over action columns of |exact - approx| / |exact| (Euclidean over the outputs)."""
    errors = np.linalg.norm(exact - approx, axis=0) / np.linalg.norm(exact, axis=0)
    return float(errors.max())


# ---------------------------------------------------------------------------------- hold
def hold_sensitivity(
    model: Model, state: RodState, node: int, d_position: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Sensitivity (n_dofs, k) of a static equilibrium ``state`` to the prescribed position of
    ``node`` moving by the columns of ``d_position`` (3, k), in m per unit of each column.

    ``node`` must be free in ``model`` (its rows are replaced by the prescription here). Also
    returns the band of the stiffness ``K`` at ``state`` (node free), for the accelerations.
    """
    jac = model.new_jacobian()
    model.assemble(state.q, state, jacobian=jac)
    stiffness = jac.ab.copy()
    dofs = model.node_dofs[node]
    n, hw = model.n_dofs, model.half_width
    for i in dofs:
        cols = np.arange(max(0, i - hw), min(n, i + hw + 1))
        jac.ab[jac.offset + i - cols, cols] = 0.0
        jac.ab[jac.offset, i] = 1.0
    rhs = np.zeros((n, d_position.shape[1]))
    rhs[dofs] = d_position
    return jac.solve(rhs), stiffness


def _direction_derivatives(pull: float, angle: float, yaw: float) -> list[np.ndarray]:
    """d(pull u(angle, yaw)) / d(pull, angle, yaw): the hand's target moves by minus these."""
    ca, sa, cy, sy = math.cos(angle), math.sin(angle), math.cos(yaw), math.sin(yaw)
    return [
        np.array([ca * cy, ca * sy, sa]),
        pull * np.array([-sa * cy, -sa * sy, ca]),
        pull * np.array([-ca * sy, ca * cy, 0.0]),
    ]


def _initial_acceleration(model: Model, stiffness: np.ndarray, dq: np.ndarray) -> np.ndarray:
    """Sensitivity of the released hold's acceleration ``-(grad E - f) / M`` (Newmark's a_0)."""
    force = band_matmul(stiffness, model.half_width, dq)
    free = ~model.fixed
    da = np.zeros_like(dq)
    da[free] = -force[free] / model.mass[free, None]
    return da


# ---------------------------------------------------------------------------------- steps
class StepSensitivity:
    """Propagates sensitivities through the accepted steps of :func:`~physics.dynamics.integrate`
    (pass it as ``on_step``).

    Attributes:
        dq, dv, da: sensitivities (n_dofs, k) of the current state's coordinates, rates and
            (Newmark) accelerations, in the gauge of the module docstring.
        last: of the last step: (old state, new state, dq_old, dv_old, dq_new before the
            holonomy fold, dv_new), for the event's interpolant.
    """

    def __init__(self, model: Model, dq: np.ndarray, dv: np.ndarray, da: np.ndarray) -> None:
        self.model = model
        self.dq, self.dv, self.da = dq, dv, da
        self.last: tuple | None = None
        self._jac = model.new_jacobian()
        self._free_twist = ~model.fixed[model.edge_dofs]

    def __call__(self, stepper: TimeStepper, old: RodState, new: RodState, dt: float) -> None:
        model, name = self.model, stepper.name
        if name not in SUPPORTED_SCHEMES:
            raise ValueError(f"sensitivities support the schemes {SUPPORTED_SCHEMES}, got {name!r}")
        c, c_v, c_a = step_coefficients(name, dt, model.damping)
        if name == "implicit_midpoint":
            y = 0.5 * (old.q + new.q)
            t_y = edge_tangents(model, y)
        else:
            y, t_y = new.q, new.tangents
        self._jac.ab[:] = stepper.last_jacobian.ab  # J at the converged y, not yet factorised
        dt_old = tangent_variation(model, old.q, self.dq)
        psi = self.twist_vector(transport_holonomy(old.tangents, t_y, dt_old, 0.0))
        rhs = model.mass[:, None] * (c * self.dq + c_v * self.dv + c_a * self.da)
        rhs -= band_matmul(self._jac.ab, model.half_width, psi) - c * model.mass[:, None] * psi
        rhs[model.fixed] = 0.0
        dy = self._jac.solve(rhs)
        dq_new, dv_new, da_new = _update(name, dt, self.dq, self.dv, self.da, dy)
        for d in (dq_new, dv_new, da_new):
            d[model.fixed] = 0.0
        self.last = (old, new, self.dq, self.dv, dq_new.copy(), dv_new)
        dt_new = tangent_variation(model, new.q, dq_new)
        dq_new += self.twist_vector(transport_holonomy(old.tangents, new.tangents, dt_old, dt_new))
        self.dq, self.dv, self.da = dq_new, dv_new, da_new

    def twist_vector(self, angles: np.ndarray) -> np.ndarray:
        """Per-edge angles (n_edges, k) on the free twist DOFs of a DOF vector (n_dofs, k)."""
        out = np.zeros((self.model.n_dofs, angles.shape[1]))
        free = self._free_twist
        out[self.model.edge_dofs[free]] = angles[free]
        return out


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Row-wise cross product of (n, 3) arrays (np.cross is slow on small arrays)."""
    return a[:, [1, 2, 0]] * b[:, [2, 0, 1]] - a[:, [2, 0, 1]] * b[:, [1, 2, 0]]


def step_coefficients(scheme: str, dt: float, damping: float) -> tuple[float, float, float]:
    """``c`` (1/s^2) and the coefficients of ``v_n`` (1/s) and ``a_n`` (1) in ``c y_tilde``."""
    if scheme == "newmark":
        c_in = 4.0 / dt**2
        return c_in + 2.0 * damping / dt, c_in * dt + damping, 1.0
    h = 0.5 * dt if scheme == "implicit_midpoint" else dt
    c_in = 1.0 / h**2
    return c_in + damping / h, c_in * h, 0.0


def _update(name, dt, dq, dv, da, dy):
    """The schemes' end-of-step formulas, linearised (see physics/dynamics.py)."""
    if name == "implicit_euler":
        dv1 = (dy - dq) / dt
        return dy, dv1, (dv1 - dv) / dt
    if name == "implicit_midpoint":
        dv1 = 4.0 * (dy - dq) / dt - dv
        return 2.0 * dy - dq, dv1, (dv1 - dv) / dt
    da1 = 4.0 * (dy - dq - dt * dv) / dt**2 - da
    return dy, dv + 0.5 * dt * (da + da1), da1


# ---------------------------------------------------------------------------------- geometry
def edge_tangents(model: Model, q: np.ndarray) -> np.ndarray:
    """Unit tangents (n_edges, 3) of the edges at coordinates ``q``."""
    x = q[model.node_dofs]
    e = x[model.edge_nodes[:, 1]] - x[model.edge_nodes[:, 0]]
    return e / np.linalg.norm(e, axis=1)[:, None]


def tangent_variation(model: Model, q: np.ndarray, dq: np.ndarray) -> np.ndarray:
    """First-order change (n_edges, 3, k) of the unit tangents at ``q`` along ``dq`` (n_dofs, k)."""
    x = q[model.node_dofs]
    a, b = model.edge_nodes[:, 0], model.edge_nodes[:, 1]
    e = x[b] - x[a]
    length = np.linalg.norm(e, axis=1)
    t = e / length[:, None]
    dx = dq[model.node_dofs]  # (n_nodes, 3, k)
    de = dx[b] - dx[a]
    along = np.sum(t[:, :, None] * de, axis=1)
    return (de - t[:, :, None] * along[:, None, :]) / length[:, None, None]


def transport_holonomy(t0: np.ndarray, t1: np.ndarray, dt0, dt1) -> np.ndarray:
    """Rotation (n_edges, k) about ``t1`` of a director parallel transported ``t0 + dt0 ->
    t1 + dt1`` after a spatial transport ``t0 -> t0 + dt0``, relative to transporting ``t0 ->
    t1 -> t1 + dt1``: the solid angle of that quadrilateral, ``(dt0 + dt1) . (t1 x t0) / (1 +
    t0 . t1)`` to first order (``dt0``, ``dt1``: (n_edges, 3, k) or 0)."""
    axis = _cross(t1, t0) / (1.0 + np.sum(t0 * t1, axis=1))[:, None]
    return np.sum(axis[:, :, None] * (dt0 + dt1), axis=1)


def band_matmul(ab: np.ndarray, half_width: int, x: np.ndarray) -> np.ndarray:
    """``A x`` for a band matrix ``A`` in the layout of :class:`~physics.banded.BandMatrix`
    (not factorised) and ``x`` of shape (n, k)."""
    band = ab[half_width:]  # drop the LU fill rows: plain BLAS general-band storage
    n = ab.shape[1]
    cols = [dgbmv(n, n, half_width, half_width, 1.0, band, x[:, j]) for j in range(x.shape[1])]
    return np.column_stack(cols)


# ---------------------------------------------------------------------------------- release
def release_sensitivity(
    model: Model, tracker: StepSensitivity, sep: RodState, pouch: int, event: Event
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Sensitivities of the release time (k,) and of the release state's coordinates and rates
    (n_dofs, k each), from the event's step held by ``tracker``."""
    old, new, dq0, dv0, dq1, dv1 = tracker.last
    w_q, w_v, w_a = hermite_weights(old.time, new.time, sep.time)
    dq = w_q[0] * dq0 + w_q[1] * dv0 + w_q[2] * dq1 + w_q[3] * dv1
    dv = w_v[0] * dq0 + w_v[1] * dv0 + w_v[2] * dq1 + w_v[3] * dv1
    d_old = tangent_variation(model, old.q, dq0)
    dq += tracker.twist_vector(
        transport_holonomy(old.tangents, sep.tangents, d_old, tangent_variation(model, sep.q, dq))
    )
    # Rates of the interpolated state, its twist in the same gauge (its frames move from old's).
    rate_q = sep.v[:, None].copy()
    rate_q += tracker.twist_vector(
        transport_holonomy(old.tangents, sep.tangents, 0.0, tangent_variation(model, sep.q, rate_q))
    )
    rate_v = (w_a[0] * old.q + w_a[1] * old.v + w_a[2] * new.q + w_a[3] * new.v)[:, None]
    g_a, g_t = _separation_derivatives(model, sep, pouch, event, (dq, dv), (rate_q, rate_v))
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


def hermite_weights(t0: float, t1: float, t: float) -> tuple[tuple[float, ...], ...]:
    """Weights of (q0, v0, q1, v1) in the cubic Hermite interpolant on [t0, t1] (s) at ``t``
    and in its first and second time derivatives (as :func:`physics.dynamics.hermite_state`)."""
    h = t1 - t0
    tau = (t - t0) / h
    w_q = (
        2 * tau**3 - 3 * tau**2 + 1,
        (tau**3 - 2 * tau**2 + tau) * h,
        -2 * tau**3 + 3 * tau**2,
        (tau**3 - tau**2) * h,
    )
    w_v = (
        (6 * tau**2 - 6 * tau) / h,
        3 * tau**2 - 4 * tau + 1,
        (-6 * tau**2 + 6 * tau) / h,
        3 * tau**2 - 2 * tau,
    )
    w_a = ((12 * tau - 6) / h**2, (6 * tau - 4) / h, (-12 * tau + 6) / h**2, (6 * tau - 2) / h)
    return w_q, w_v, w_a


def _separation_derivatives(model, sep, pouch, event, along_a, along_t):
    """Derivatives of the separation event (the pouch's push on the bird along its velocity,
    ``m_b / m_pouch (-grad E)_pouch . v / |v|``, N) along the action sensitivities and along
    time."""
    dofs = model.node_dofs[pouch]
    jac = model.new_jacobian()
    ev = model.assemble(sep.q, sep, dead_load=np.zeros(model.n_dofs), jacobian=jac)
    share = model.point_masses[pouch] / model.node_mass[pouch]
    force = -ev.residual[dofs]
    v = sep.v[dofs]
    speed = float(np.linalg.norm(v))
    if speed == 0.0:
        raise SolverError("the bird separated at rest: the release has no direction to follow")
    direction = v / speed
    value = share * float(force @ direction)
    scene_value = float(event.function(sep))
    if abs(value - scene_value) > 1e-9 * share * float(np.linalg.norm(force)):
        raise SolverError(
            f"the separation event ({scene_value!r} N) is not the contact force this "
            f"derivative assumes ({value!r} N)"
        )
    normal = (force - direction * float(force @ direction)) / speed

    def derivative(dq: np.ndarray, dv: np.ndarray) -> np.ndarray:
        d_force = -band_matmul(jac.ab, model.half_width, dq)[dofs]
        return share * (direction @ d_force + normal @ dv[dofs])

    return derivative(*along_a), float(derivative(*along_t)[0])


# ---------------------------------------------------------------------------------- flight
def landing_jacobian(
    params: YParams, result: LaunchResult, d_pos: np.ndarray, d_vel: np.ndarray
) -> np.ndarray:
    """d(range, lateral) (2, k) of the flight from the release of ``result``, for release
    position and velocity sensitivities ``d_pos``, ``d_vel`` (3, k)."""
    pos, vel = np.array(result.release_position), np.array(result.release_velocity)
    g = params.gravity
    k = 0.0
    if params.drag:
        k = Drag(params.drag_coefficient, params.bird_diameter, params.air_density).factor(
            params.bird_mass
        )
    if k == 0.0:
        return _vacuum_landing_jacobian(pos, vel, d_pos, d_vel, g)
    return _drag_landing_jacobian(pos, vel, d_pos, d_vel, g, k)


def _vacuum_landing_jacobian(pos, vel, d_pos, d_vel, g) -> np.ndarray:
    """Closed form: ``x + t_f v`` with ``z + v_z t_f - g t_f^2 / 2 = 0``."""
    tf = vacuum_time_of_flight(vel[2], pos[2], g)
    d_tf = -(d_pos[2] + tf * d_vel[2]) / (vel[2] - g * tf)
    return d_pos[:2] + tf * d_vel[:2] + np.outer(vel[:2], d_tf)


def _drag_landing_jacobian(pos, vel, d_pos, d_vel, g, k) -> np.ndarray:
    """The flight with quadratic drag (``k``, 1/m) and its variational equations, to z = 0."""
    n_cols = d_pos.shape[1]
    state = np.concatenate([pos, vel, np.vstack([d_pos, d_vel]).ravel()])
    end = integrate_drag_flight(state, k, gravity=g).state
    dp = end[6:].reshape(6, n_cols)[:3]
    d_tf = -dp[2] / end[5]
    return dp[:2] + np.outer(end[3:5], d_tf)


def _completed(scene: YCatapult, action: np.ndarray) -> LaunchResult:
    result = scene.launch(*action)
    if result.status != "ok":
        raise LaunchError(
            f"the launch at {dict(zip(ACTIONS, action.tolist(), strict=True))} did not complete "
            f"({result.status}): {result.message}",
            result,
        )
    return result


def _landing(result: LaunchResult) -> np.ndarray:
    return np.array([result.range, result.lateral])
