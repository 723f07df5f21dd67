"""Forward sensitivities of rod-network solutions: static equilibria and implicit time steps.

The pieces a launch is differentiated with (:mod:`physics.scenes.sensitivity` puts them together
for a scene); each linearises one solver of the engine at its converged solution, for ``k``
directions at once (a sensitivity matrix ``S``, n_dofs x k, one column per direction).

1. Equilibria. A static equilibrium ``R(q_f; x_p) = 0`` with prescribed nodes ``x_p``:
   with ``K = dR/dq`` at the equilibrium (the prescribed nodes free), ``K_ff S_f = -K_fp dx_p``,
   one factorisation of ``K`` with the prescribed rows replaced by identity rows
   (:func:`hold_sensitivity`). Under a displacement-controlled :class:`~physics.statics.Pull`
   (a dead load ``lambda n`` whose size keeps ``n . q`` at its target) and a change ``df`` of the
   dead load, ``K S = df + n d lambda`` with ``n . S = d target``: two back substitutions
   (:func:`pull_sensitivity`).
2. Time steps. Each step solves ``r(y) = c M (y - y_tilde(q_n, v_n, a_n)) + grad E(y; F_n) - f =
   0`` (``F_n``: the step's source frames). Differentiating at the converged ``y``:
   ``J dy = M (c dq_n + c_v dv_n + c_a da_n) - K_theta psi + df``, with ``J`` the step's Jacobian
   at ``y`` (the stepper leaves it assembled; completed as in 3., it is factorised once per step
   and every column is one back substitution), ``c_v, c_a`` the coefficients of ``v_n, a_n`` in
   ``c y_tilde``, ``df`` the change of the step's dead load, and the new state follows from the
   scheme's update formulas (:class:`StepSensitivity`).
3. Hidden frame state (3-D). The reference directors ``u`` are time-parallel transported from
   step to step, so they are state that ``q`` does not hold. Rotating every ``u_e`` by an angle
   ``phi_e`` about its tangent and subtracting ``phi_e`` from the twist angle ``theta_e`` leaves the
   material frames, the reference twists' effect (``tau = s_b theta_b - s_a theta_a + m``, and
   ``m`` changes by ``s_b phi_b - s_a phi_a``) and so every force unchanged, and the step map
   commutes with it (parallel transport commutes with rotations about the tangent): positions do
   not depend on this gauge. Sensitivities are kept in the gauge in which a perturbed state's
   directors are the unperturbed ones *spatially* parallel transported onto the perturbed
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

   Twist angles fixed by the model (a cable's) act on nothing and carry no sensitivity. Planar
   models have no twist and no hidden frame state.
4. Inside a step. A state interpolated on the step's cubic Hermite interpolant (where an event
   is located) has the interpolated sensitivity, its twist with the same holonomy
   (:func:`interpolated_sensitivity`).

5. Parameters. A direction may also change the model itself: its masses (``dM``, the diagonal
   of the mass matrix, with the dead load's share ``dM g`` through the dead-load change), or its
   stiffness, ``d grad E / dp`` at fixed coordinates (:func:`modulus_derivative`: a rod's springs
   are all proportional to its Young's modulus). The equilibrium then solves ``K S = -dR/dp``
   (prescribed nodes fixed, :func:`hold_sensitivity`'s ``d_residual``) and each step gains
   ``- dM (c y - c y_tilde) - d grad E(y) / dp`` on its right-hand side, ``c (y - y_tilde)`` being
   the step's inertial acceleration.

The sensitivities are the derivatives of the exact step map at the converged states: they need
no tight Newton tolerances, unlike finite differences of the solver's output.
"""

from __future__ import annotations

import copy
from collections.abc import Callable

import numpy as np
from numba import njit

from physics.banded import LAPACK, SingularMatrixError, band_factor, band_solve
from physics.dynamics import TimeStepper
from physics.jit import compiled_only
from physics.model import Model
from physics.state import RodState

__all__ = [
    "SUPPORTED_SCHEMES",
    "StepSensitivity",
    "band_matmul",
    "edge_tangents",
    "hermite_weights",
    "hold_sensitivity",
    "initial_acceleration",
    "interpolated_sensitivity",
    "modulus_derivative",
    "pull_sensitivity",
    "step_coefficients",
    "tangent_variation",
    "transport_holonomy",
]

SUPPORTED_SCHEMES = ("implicit_euler", "implicit_midpoint", "newmark")
# The change of a step's dead load (N per unit of each direction, (n_dofs, k)) at a time (s).
LoadDerivative = Callable[[float], np.ndarray]
# (coordinates y, the state its frames are transported from) -> the change (n_dofs, k) of the
# elastic gradient grad E(y) at fixed y, N per unit of each direction.
ElasticDerivative = Callable[[np.ndarray, RodState], np.ndarray]


# ---------------------------------------------------------------------------------- hold
def hold_sensitivity(
    model: Model,
    state: RodState,
    node: int,
    d_position: np.ndarray,
    d_residual: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Sensitivity (n_dofs, k) of a static equilibrium ``state`` to the prescribed position of
    ``node`` moving by the columns of ``d_position`` (3, k), in m per unit of each column, and
    to parameters that change the equilibrium's residual ``R = grad E - f`` at fixed
    coordinates by the columns of ``d_residual`` (n_dofs, k; N per unit, or None).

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
    if d_residual is not None:
        rhs -= d_residual
        rhs[model.fixed] = 0.0
    rhs[dofs] = d_position
    return jac.solve(rhs), stiffness


def pull_sensitivity(
    model: Model,
    state: RodState,
    pattern: np.ndarray,
    d_load: np.ndarray,
    d_target: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Sensitivity of a static equilibrium ``state`` held by a displacement-controlled pull
    (:class:`~physics.statics.Pull`: the dead load ``lambda pattern`` keeps ``pattern . q`` at its
    target) to a change ``d_load`` (n_dofs, k; N) of the other dead loads and ``d_target`` (k,;
    m) of the pull's target, the pattern fixed.

    Returns the sensitivity of the coordinates (n_dofs, k), of the pull's force ``lambda`` (k,;
    N) and the band of the stiffness ``K`` at ``state``. The fixed DOFs do not move.
    """
    jac = model.new_jacobian()
    model.assemble(state.q, state, jacobian=jac)
    band = jac.ab.copy()
    rhs = np.where(model.fixed[:, None], 0.0, d_load)
    solved = jac.solve(np.column_stack([rhs, pattern]))
    by_load, by_force = solved[:, :-1], solved[:, -1]
    d_force = (d_target - pattern @ by_load) / float(pattern @ by_force)
    return by_load + np.outer(by_force, d_force), d_force, band


def initial_acceleration(
    model: Model,
    stiffness: np.ndarray,
    dq: np.ndarray,
    d_load: np.ndarray | None = None,
    *,
    d_elastic: np.ndarray | None = None,
    d_mass: np.ndarray | None = None,
    acceleration: np.ndarray | None = None,
) -> np.ndarray:
    """Sensitivity of the acceleration ``a = (f - grad E) / M`` of a state at rest (Newmark's
    ``a_0``), for coordinate sensitivities ``dq``, a dead-load change ``d_load`` (N), a change
    ``d_elastic`` of ``grad E`` at fixed coordinates (N) and ``d_mass`` of the mass diagonal
    (kg; then ``acceleration`` is ``a``), all (n_dofs, k)."""
    force = -band_matmul(stiffness, model.half_width, dq)
    if d_load is not None:
        force += d_load
    if d_elastic is not None:
        force -= d_elastic
    if d_mass is not None:
        force -= d_mass * acceleration[:, None]
    free = ~model.fixed
    da = np.zeros_like(dq)
    da[free] = force[free] / model.mass[free, None]
    return da


def modulus_derivative(model: Model, rods: list[int]) -> ElasticDerivative:
    """``d grad E / dE_mod`` (n_dofs, 1; N/Pa) at fixed coordinates, for the Young's modulus
    ``E_mod`` shared by the rods ``rods`` (indices into the model's network) at a fixed Poisson
    ratio: their stretching ``EA``, bending ``EI`` and twisting ``GJ`` springs are all
    proportional to it, so the derivative is the elastic gradient of a copy of the model that
    keeps only their springs, each divided by ``E_mod``.

    Raises ValueError if a joint spring involves one of the rods (a joint's stiffness is not
    proportional to one rod's modulus) or the rods' moduli differ.
    """
    network = model.network
    moduli = {network.rods[r].material.youngs_modulus for r in rods}
    if len(moduli) != 1:
        raise ValueError(f"the rods {rods} must share one Young's modulus, got {sorted(moduli)}")
    e_mod = moduli.pop()
    edges = np.concatenate([model.rod_edges[r] for r in rods])
    ours = np.zeros(model.n_edges, dtype=np.bool_)
    ours[edges] = True
    joint_edges = model.st_edges[model.n_regular :]
    if ours[joint_edges].any():
        raise ValueError(
            f"a joint spring involves the rods {rods}: its stiffness is not proportional to "
            "their modulus (use rods without bending, e.g. a cable)"
        )
    share = copy.copy(model)
    real = ours[: model.axial_stiffness.size]  # (ghost edges have no stretching spring)
    share.axial_stiffness = np.where(real, model.axial_stiffness / e_mod, 0.0)
    stencil = np.zeros(model.n_stencils, dtype=np.bool_)
    stencil[: model.n_regular] = ours[model.st_edges[: model.n_regular]].all(axis=1)
    mask = stencil if model.bend_k.ndim == 1 else stencil[:, None]
    share.bend_k = np.where(mask, model.bend_k / e_mod, 0.0)
    if not model.planar:
        share.twist_k = np.where(stencil, model.twist_k / e_mod, 0.0)
    share.joint_h = np.zeros_like(model.joint_h)
    no_load = np.zeros(model.n_dofs)

    def derivative(y: np.ndarray, source: RodState) -> np.ndarray:
        return share.assemble(y, source, dead_load=no_load).residual[:, None]

    return derivative


# ---------------------------------------------------------------------------------- steps
class StepSensitivity:
    """Propagates sensitivities through the accepted steps of :func:`~physics.dynamics.integrate`
    (pass it as ``on_step``).

    Args:
        model: the model integrated.
        dq, dv, da: the sensitivities (n_dofs, k) of the start state.
        d_load: None (the dead load does not depend on the directions) or ``d_load(t)``, the
            change (n_dofs, k; N) of the dead load applied at time ``t`` (s), where the scheme
            evaluates a step's loads.
        d_mass: None or the change (n_dofs, k; kg) of the mass diagonal (module docstring, 5.).
        d_elastic: None or the change of the elastic gradient at fixed coordinates
            (:data:`ElasticDerivative`).

    Attributes:
        dq, dv, da: sensitivities (n_dofs, k) of the current state's coordinates, rates and
            (Newmark) accelerations, in the gauge of the module docstring.
        last: of the last step: (old state, new state, dq_old, dv_old, dq_new before the
            holonomy fold, dv_new), for the event's interpolant.
    """

    def __init__(
        self,
        model: Model,
        dq: np.ndarray,
        dv: np.ndarray,
        da: np.ndarray,
        d_load: LoadDerivative | None = None,
        d_mass: np.ndarray | None = None,
        d_elastic: ElasticDerivative | None = None,
    ) -> None:
        self.model = model
        self.d_load = d_load
        self.d_mass, self.d_elastic = d_mass, d_elastic
        self.dq, self.dv, self.da = (np.ascontiguousarray(d, dtype=float) for d in (dq, dv, da))
        self.last: tuple | None = None
        self._jac = model.new_jacobian()
        self._free_twist = ~model.fixed[model.edge_dofs]
        self._geometry = (
            model.node_dofs,
            model.edge_nodes,
            model.edge_dofs,
            self._free_twist,
            model.fixed,
            model.mass,
            model.planar,
        )

    def __call__(self, stepper: TimeStepper, old: RodState, new: RodState, dt: float) -> None:
        model, name = self.model, stepper.name
        if name not in SUPPORTED_SCHEMES:
            raise ValueError(f"sensitivities support the schemes {SUPPORTED_SCHEMES}, got {name!r}")
        c, c_v, c_a = step_coefficients(name, dt, model.damping)
        band = self._jac  # its pivots and LAPACK's integers
        ab = stepper.linear_band()  # J at the converged y, factorised in the kernel, in place
        extra = None
        if self.d_load is not None:
            extra = self.d_load(old.time + stepper.load_fraction * dt)
        if self.d_mass is not None or self.d_elastic is not None:
            terms = self._parameter_terms(name, old, new, c, c_v, c_a)
            extra = -terms if extra is None else extra - terms
        extra = _NO_COLUMNS if extra is None else np.ascontiguousarray(extra, dtype=float)
        dq_new, dv_new, da_new, dq_raw = (np.empty_like(self.dq) for _ in range(4))
        info = _step_kernel(
            SUPPORTED_SCHEMES.index(name), dt, (c, c_v, c_a), self._geometry,
            (old.q, new.q, old.tangents, new.tangents), LAPACK,
            (ab, band.half_width, band.ipiv, band.ints), (self.dq, self.dv, self.da), extra,
            (dq_new, dv_new, da_new, dq_raw),
        )  # fmt: skip
        if info != 0:
            raise SingularMatrixError(f"banded LU failed (LAPACK info {info}): singular matrix")
        self.last = (old, new, self.dq, self.dv, dq_raw, dv_new)
        self.dq, self.dv, self.da = dq_new, dv_new, da_new

    def _parameter_terms(self, name, old, new, c, c_v, c_a) -> np.ndarray:
        """``dM (c y - c y_tilde) + d grad E(y) / dp`` of a step from ``old`` to ``new``."""
        y = 0.5 * (old.q + new.q) if name == "implicit_midpoint" else new.q
        terms = np.zeros_like(self.dq)
        if self.d_mass is not None:
            inertia = c * (y - old.q) - c_v * old.v
            if c_a:
                inertia -= c_a * old.a
            terms += self.d_mass * inertia[:, None]
        if self.d_elastic is not None:
            terms += self.d_elastic(y, old)
        return terms

    def twist_vector(self, angles: np.ndarray) -> np.ndarray:
        """Per-edge angles (n_edges, k) on the free twist DOFs of a DOF vector (n_dofs, k)."""
        out = np.zeros((self.model.n_dofs, angles.shape[1]))
        _add_twist(self.model.edge_dofs, self._free_twist, np.ascontiguousarray(angles), out)
        return out


def step_coefficients(scheme: str, dt: float, damping: float) -> tuple[float, float, float]:
    """``c`` (1/s^2) and the coefficients of ``v_n`` (1/s) and ``a_n`` (1) in ``c y_tilde``."""
    if scheme == "newmark":
        c_in = 4.0 / dt**2
        return c_in + 2.0 * damping / dt, c_in * dt + damping, 1.0
    h = 0.5 * dt if scheme == "implicit_midpoint" else dt
    c_in = 1.0 / h**2
    return c_in + damping / h, c_in * h, 0.0


_NO_COLUMNS = np.zeros((0, 0))  # no dead-load or parameter terms in a step's right-hand side


@njit(cache=True)
def _step_kernel(code, dt, coefficients, geometry, states, lapack, band, d_old, extra, d_new):
    """:meth:`StepSensitivity.__call__` in compiled code, for the scheme ``code`` (its index
    in :data:`SUPPORTED_SCHEMES`): the right-hand side of the step's linearisation (module
    docstring, 2. and 3.: ``M (c dq + c_v dv + c_a da) + extra - (J - c M) psi`` with
    ``extra`` the dead-load and parameter terms, or empty), its solution with ``J`` (the
    ``band``, assembled at the step's solution; factorised here, in place), the scheme's
    linearised update and the holonomy of the new state's transport.

    ``states``: the step's start and end coordinates and tangents; ``d_old``: ``dq, dv, da``
    at the start; ``d_new``: ``dq, dv, da`` at the end and ``dq`` before the holonomy, written
    here (all (n_dofs, k)). Returns LAPACK's ``info`` of the factorisation (0: regular).
    """
    c, c_v, c_a = coefficients
    node_dofs, edge_nodes, edge_dofs, free_twist, fixed, mass, planar = geometry
    q0, q1, t0, t1 = states
    dq, dv, da = d_old
    dq1, dv1, da1, dq_raw = d_new
    ab, half_width, ipiv, ints = band
    n, k = dq.shape
    rhs = np.empty((k, n)).T  # Fortran order, for LAPACK
    for i in range(n):
        for j in range(k):
            rhs[i, j] = mass[i] * (c * dq[i, j] + c_v * dv[i, j] + c_a * da[i, j])
    if extra.size:
        for i in range(n):
            for j in range(k):
                rhs[i, j] += extra[i, j]
    if not planar:
        t_y = t1
        if code == 1:  # the midpoint's frames are at the midpoint configuration
            t_y = np.empty_like(t1)
            _edge_tangents(node_dofs, edge_nodes, 0.5 * (q0 + q1), t_y)
        dt0 = np.empty((edge_nodes.shape[0], 3, k))
        _tangent_variation(node_dofs, edge_nodes, q0, dq, dt0)
        angles = np.zeros((edge_nodes.shape[0], k))
        _holonomy(t0, t_y, dt0, angles)
        _subtract_twist_columns(ab, half_width, edge_dofs, free_twist, c * mass, angles, rhs)
    for i in range(n):
        if fixed[i]:
            for j in range(k):
                rhs[i, j] = 0.0
    info = band_factor(lapack, ab, half_width, ipiv, ints)
    if info != 0:
        return info
    band_solve(lapack, ab, half_width, ipiv, ints, rhs)
    _update(code, dt, dq, dv, da, rhs, dq1, dv1, da1)
    for i in range(n):
        for j in range(k):
            if fixed[i]:
                dq1[i, j] = dv1[i, j] = da1[i, j] = 0.0
            dq_raw[i, j] = dq1[i, j]
    if not planar:
        dt1 = np.empty((edge_nodes.shape[0], 3, k))
        _tangent_variation(node_dofs, edge_nodes, q1, dq1, dt1)
        angles = np.zeros((edge_nodes.shape[0], k))
        _holonomy(t0, t1, dt0, angles)
        _holonomy(t0, t1, dt1, angles)
        _add_twist(edge_dofs, free_twist, angles, dq1)
    return 0


@compiled_only
def _update(code, dt, dq, dv, da, dy, dq1, dv1, da1):
    """The schemes' end-of-step formulas, linearised (see physics/dynamics.py), into ``dq1,
    dv1, da1`` (``code``: as :func:`_step_kernel`)."""
    for i in range(dq.shape[0]):
        for j in range(dq.shape[1]):
            if code == 0:
                dq1[i, j] = dy[i, j]
                dv1[i, j] = (dy[i, j] - dq[i, j]) / dt
                da1[i, j] = (dv1[i, j] - dv[i, j]) / dt
            elif code == 1:
                dv1[i, j] = 4.0 * (dy[i, j] - dq[i, j]) / dt - dv[i, j]
                dq1[i, j] = 2.0 * dy[i, j] - dq[i, j]
                da1[i, j] = (dv1[i, j] - dv[i, j]) / dt
            else:
                da1[i, j] = 4.0 * (dy[i, j] - dq[i, j] - dt * dv[i, j]) / dt**2 - da[i, j]
                dq1[i, j] = dy[i, j]
                dv1[i, j] = dv[i, j] + 0.5 * dt * (da[i, j] + da1[i, j])


# ---------------------------------------------------------------------------------- geometry
def edge_tangents(model: Model, q: np.ndarray) -> np.ndarray:
    """Unit tangents (n_edges, 3) of the edges at coordinates ``q``."""
    out = np.empty((model.n_edges, 3))
    _edge_tangents(model.node_dofs, model.edge_nodes, q, out)
    return out


def tangent_variation(model: Model, q: np.ndarray, dq: np.ndarray) -> np.ndarray:
    """First-order change (n_edges, 3, k) of the unit tangents at ``q`` along ``dq`` (n_dofs, k)."""
    out = np.empty((model.n_edges, 3, dq.shape[1]))
    _tangent_variation(model.node_dofs, model.edge_nodes, q, np.ascontiguousarray(dq), out)
    return out


def transport_holonomy(t0: np.ndarray, t1: np.ndarray, dt0, dt1) -> np.ndarray:
    """Rotation (n_edges, k) about ``t1`` of a director parallel transported ``t0 + dt0 ->
    t1 + dt1`` after a spatial transport ``t0 -> t0 + dt0``, relative to transporting ``t0 ->
    t1 -> t1 + dt1``: the solid angle of that quadrilateral, ``(dt0 + dt1) . (t1 x t0) / (1 +
    t0 . t1)`` to first order (``dt0``, ``dt1``: (n_edges, 3, k) or 0)."""
    shapes = [np.shape(d) for d in (dt0, dt1) if np.ndim(d) == 3]
    out = np.zeros((len(t0), shapes[0][2] if shapes else 1))
    t0, t1 = np.ascontiguousarray(t0, dtype=float), np.ascontiguousarray(t1, dtype=float)
    for d in (dt0, dt1):
        if np.ndim(d) == 3:
            _holonomy(t0, t1, np.ascontiguousarray(d, dtype=float), out)
    return out


def band_matmul(ab: np.ndarray, half_width: int, x: np.ndarray) -> np.ndarray:
    """``A x`` for a band matrix ``A`` in the layout of :class:`~physics.banded.BandMatrix`
    (not factorised) and ``x`` of shape (n, k)."""
    out = np.zeros((ab.shape[1], x.shape[1]))
    _band_matmul(ab, half_width, np.ascontiguousarray(x, dtype=float), out)
    return out


@njit(cache=True)
def _edge_tangents(node_dofs, edge_nodes, q, out):
    """Unit tangents of the edges at ``q`` into ``out`` (n_edges, 3)."""
    for e in range(edge_nodes.shape[0]):
        a, b = node_dofs[edge_nodes[e, 0]], node_dofs[edge_nodes[e, 1]]
        length = 0.0
        for i in range(3):
            out[e, i] = q[b[i]] - q[a[i]]
            length += out[e, i] * out[e, i]
        length = np.sqrt(length)
        for i in range(3):
            out[e, i] /= length


@njit(cache=True)
def _tangent_variation(node_dofs, edge_nodes, q, dq, out):
    """:func:`tangent_variation` into ``out`` (n_edges, 3, k)."""
    t = np.empty(3)
    for e in range(edge_nodes.shape[0]):
        a, b = node_dofs[edge_nodes[e, 0]], node_dofs[edge_nodes[e, 1]]
        length = 0.0
        for i in range(3):
            t[i] = q[b[i]] - q[a[i]]
            length += t[i] * t[i]
        length = np.sqrt(length)
        for i in range(3):
            t[i] /= length
        for j in range(dq.shape[1]):
            along = 0.0
            for i in range(3):
                de = dq[b[i], j] - dq[a[i], j]
                out[e, i, j] = de
                along += t[i] * de
            for i in range(3):
                out[e, i, j] = (out[e, i, j] - t[i] * along) / length


@njit(cache=True)
def _holonomy(t0, t1, d, out):
    """Adds ``d . (t1 x t0) / (1 + t0 . t1)`` per edge and column to ``out`` (n_edges, k), for
    a tangent change ``d`` (n_edges, 3, k) (:func:`transport_holonomy`)."""
    for e in range(t0.shape[0]):
        a0, a1, a2 = t0[e, 0], t0[e, 1], t0[e, 2]
        b0, b1, b2 = t1[e, 0], t1[e, 1], t1[e, 2]
        scale = 1.0 / (1.0 + a0 * b0 + a1 * b1 + a2 * b2)
        x, y, z = (
            (b1 * a2 - b2 * a1) * scale,
            (b2 * a0 - b0 * a2) * scale,
            (b0 * a1 - b1 * a0) * scale,
        )
        for j in range(d.shape[2]):
            out[e, j] += x * d[e, 0, j] + y * d[e, 1, j] + z * d[e, 2, j]


@njit(cache=True)
def _add_twist(edge_dofs, free_twist, angles, out):
    """Adds per-edge angles (n_edges, k) to the free twist DOFs of ``out`` (n_dofs, k)."""
    for e in range(edge_dofs.shape[0]):
        if free_twist[e]:
            for j in range(angles.shape[1]):
                out[edge_dofs[e], j] += angles[e, j]


@compiled_only
def _subtract_twist_columns(ab, half_width, edge_dofs, free_twist, inertia, angles, out):
    """Subtracts ``(A - diag(inertia)) psi`` from ``out`` (n, k), ``psi`` the per-edge
    ``angles`` (n_edges, k) on the free twist DOFs (:meth:`StepSensitivity.twist_vector`): the
    band ``ab``'s twist columns alone."""
    n, offset = ab.shape[1], 2 * half_width
    for e in range(edge_dofs.shape[0]):
        if not free_twist[e]:
            continue
        col = edge_dofs[e]
        for j in range(angles.shape[1]):
            angle = angles[e, j]
            for row in range(max(0, col - half_width), min(n, col + half_width + 1)):
                out[row, j] -= ab[offset + row - col, col] * angle
            out[col, j] += inertia[col] * angle


@njit(cache=True)
def _band_matmul(ab, half_width, x, out):
    """Adds ``A x`` to ``out`` (n, k) for the band ``ab`` (:func:`band_matmul`)."""
    n, offset = ab.shape[1], 2 * half_width
    for col in range(n):
        for row in range(max(0, col - half_width), min(n, col + half_width + 1)):
            a = ab[offset + row - col, col]
            for j in range(x.shape[1]):
                out[row, j] += a * x[col, j]


# ---------------------------------------------------------------------------------- inside a step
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


def interpolated_sensitivity(
    tracker: StepSensitivity, state: RodState
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Sensitivities (n_dofs, k) of the coordinates and rates of ``state``, interpolated inside
    the last step of ``tracker`` (as :func:`physics.dynamics.hermite_state` interpolates it),
    and the rates of that state's coordinates and of its rates along time (n_dofs, 1 each), in
    the gauge of the module docstring (its frames move from the step's start)."""
    model = tracker.model
    old, new, dq0, dv0, dq1, dv1 = tracker.last
    w_q, w_v, w_a = hermite_weights(old.time, new.time, state.time)
    dq = w_q[0] * dq0 + w_q[1] * dv0 + w_q[2] * dq1 + w_q[3] * dv1
    dv = w_v[0] * dq0 + w_v[1] * dv0 + w_v[2] * dq1 + w_v[3] * dv1
    rate_q = state.v[:, None].copy()
    rate_v = (w_a[0] * old.q + w_a[1] * old.v + w_a[2] * new.q + w_a[3] * new.v)[:, None]
    if not model.planar:
        d_old = tangent_variation(model, old.q, dq0)
        dq += tracker.twist_vector(
            transport_holonomy(
                old.tangents, state.tangents, d_old, tangent_variation(model, state.q, dq)
            )
        )
        rate_q += tracker.twist_vector(
            transport_holonomy(
                old.tangents, state.tangents, 0.0, tangent_variation(model, state.q, rate_q)
            )
        )
    return dq, dv, rate_q, rate_v
