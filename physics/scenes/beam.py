"""The planar beam catapult (seed paper, part 1).

A slender elastic beam is clamped at its base, leaning back from the vertical by the *clamp angle*;
a bird rests on its tip. A hand pulls the tip back along the beam's backward normal by the *pull*
distance (a displacement-controlled static solve with gravity), holds it, and lets go. The beam
swings forward; the bird leaves the tip when the beam would have to pull it back (the normal
contact force changes sign, located as an event inside a time step), with the tip's velocity at
that instant, and flies to the ground.

Choices the seed leaves open (documented defaults):

* Length 1 m: with the seed's 3 cm x 3.5 mm steel section this is a beam a person can bend by hand
  (tip stiffness 3EI/L^3 of about 64 N/m) and slender (L/h of about 286).
* The clamp angle is measured from the vertical, leaning back (towards -x). The tip then swings
  out roughly perpendicular to the beam, so the clamp angle sets the launch angle.
* The clamp sits on the ground (``base_height`` 0) at the origin; range is measured along +x.
* The hand lets go over ``release_duration`` (25 ms): its force on the tip falls linearly to
  zero. An instantaneous release of a point force rings the highest, unresolved bending modes and
  makes the separation time depend on the mesh; a ramp leaves them unexcited, and the separation
  converges with nodes and time step.
* The contact is unilateral along the tip's forward normal: with ``m_t`` the beam's share of the
  tip node and ``m_b`` the bird, the force on the bird is ``m_b / (m_t + m_b)`` times the elastic
  and hand forces on the tip node, which need only positions and are exact at interpolated states.
  Re-contact after separation is not modelled.
* How fast the hand lets go matters for a light bird (the seed's 10 g on a 0.79 kg beam): let go
  in less than about 19 ms, the second bending mode makes the tip decelerate after about half its
  period (~27 ms) and the bird leaves early, at half the speed or less; over 20 ms or more it is
  barely excited and the bird rides until the beam is nearly straight (``docs/beam-study.md``);
  the default keeps a margin from the jump between the two regimes (near 19 ms).
* ``energy["hand_work"]`` is the (negative) work of the hand while it lets go, and
  ``energy["balance_error"]`` what is left of (kinetic + elastic + gravity at separation) minus
  (stored + gravity at the hold + hand work): the integrator's energy error.

The default numerics (implicit midpoint, dt = 0.2 ms, 50 nodes) land within 0.54 mm of an
8-times refined reference at pull 0.2 m, clamp angle 20 deg (``python -m benchmarks.accuracy``);
the cheaper fidelity levels (``with_fidelity``) and their errors are in ``docs/accuracy.md``.
"""

from __future__ import annotations

import math
import time
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from typing import ClassVar, NamedTuple

import numpy as np

from physics.bending import planar_curvature
from physics.dynamics import STEPPERS, Event, integrate
from physics.errors import SolverError
from physics.flight import Drag, fly
from physics.launch import LaunchResult
from physics.materials import Material, get_material
from physics.model import Model
from physics.network import RodNetwork
from physics.scenes.base import Observer, SceneParams
from physics.scenes.sensitivity import ReleaseLinearization
from physics.sections import Rectangle
from physics.sensitivity import band_matmul, pull_sensitivity
from physics.state import Loads, RodState
from physics.statics import Pull, solve_static
from physics.validation import (
    check_int_at_least,
    check_nonnegative,
    check_positive,
    check_range,
)

MAX_CLAMP_ANGLE_DEG = 80.0
BALANCE_TOLERANCE = 0.01  # energy balance at separation, as a fraction of the stored energy
SELF_WEIGHT_BUCKLING = 7.837  # q L^3 / EI at which a clamped column buckles under its weight


# Fidelity levels: cheaper models of the same launch. The beam is planar already (two
# coordinates per node, no twist). Errors and speed-ups against "full": docs/accuracy.md.
FIDELITIES = ("full", "coarse", "adaptive")
COARSE_DT_FACTOR = 4.0
ADAPTIVE_TOLERANCE = 1e-6  # m of local position error per step


@dataclass(frozen=True)
class BeamParams(SceneParams):
    """Parameters of the beam catapult (SI units); the numerics (scheme, time step, Newton
    tolerances, drag, ``with_values``, ``with_fidelity``) are :class:`SceneParams`'.

    Attributes:
        length: beam length (m).
        width, thickness: rectangular section (m); bending is through the thickness.
        material: a preset name (see ``physics.materials.MATERIALS``).
        youngs_modulus, density: override the material's values when given (Pa, kg/m^3).
        n_nodes: nodes along the beam (>= 3).
        bird_mass: kg. bird_diameter: m (for drag).
        base_height: height of the clamp above the ground (m).
        release_duration: time over which the hand's force falls to zero when it lets go (s).
        dt: 0.2 ms by default; pull_increments: 10.

    ``with_fidelity`` levels (``FIDELITIES``): ``"coarse"`` steps ``COARSE_DT_FACTOR`` times
    longer, ``"adaptive"`` keeps a local error of ``ADAPTIVE_TOLERANCE`` (m) per step.
    """

    scene_name: ClassVar[str] = "beam"
    fidelities: ClassVar[tuple[str, ...]] = FIDELITIES
    coarse_dt_factor: ClassVar[float] = COARSE_DT_FACTOR
    adaptive_error: ClassVar[float] = ADAPTIVE_TOLERANCE

    length: float = 1.0
    width: float = 0.03
    thickness: float = 0.0035
    material: str = "seed_steel"
    youngs_modulus: float | None = None
    density: float | None = None
    n_nodes: int = 50
    bird_mass: float = 0.01
    bird_diameter: float = 0.04
    base_height: float = 0.0
    release_duration: float = 0.025
    dt: float = field(default=2e-4, kw_only=True)
    pull_increments: int = field(default=10, kw_only=True)

    def __post_init__(self) -> None:
        super().__post_init__()
        for name in (
            "length",
            "width",
            "thickness",
            "bird_mass",
            "bird_diameter",
            "release_duration",
        ):
            check_positive(name, getattr(self, name))
        check_nonnegative("base_height", self.base_height)
        for name in ("youngs_modulus", "density"):
            if getattr(self, name) is not None:
                check_positive(name, getattr(self, name))
        check_int_at_least("n_nodes", self.n_nodes, 3)
        get_material(self.material)

    @property
    def resolved_material(self) -> Material:
        base = get_material(self.material)
        return replace(
            base,
            youngs_modulus=self.youngs_modulus or base.youngs_modulus,
            density=self.density or base.density,
        )


PRESETS: dict[str, BeamParams] = {
    "default": BeamParams(),
    # The seed's own numerics: implicit Euler with dt = 0.01 s.
    "seed": BeamParams(scheme="implicit_euler", dt=0.01),
}


class Hand(NamedTuple):
    """The hand's force on the tip at the hold (``loads``, N) and the time it starts to let go
    (``start``, s); the force then falls linearly to zero over ``release_duration``."""

    loads: Loads
    start: float


@dataclass
class BeamLaunch:
    """Everything a launch computed, for plots: the result and the key states."""

    result: LaunchResult
    model: Model
    hold: RodState
    release: RodState | None
    release_path: list[RodState]


class BeamCatapult:
    """The beam catapult scene: ``launch(pull, angle)`` -> :class:`LaunchResult`
    (a :class:`~physics.scenes.base.Scene`)."""

    name: ClassVar[str] = "beam"
    action_names: ClassVar[tuple[str, ...]] = ("pull", "angle")
    params_type: ClassVar[type[SceneParams]] = BeamParams
    presets: ClassVar[Mapping[str, SceneParams]] = PRESETS
    default_preset: ClassVar[str] = "default"
    action_units: ClassVar[Mapping[str, str]] = {"pull": "m", "angle": "rad"}
    # The beam studies' action: a 0.2 m pull on an upright clamp.
    default_action: ClassVar[Mapping[str, float]] = {"pull": 0.2, "angle": 0.0}
    fidelities: ClassVar[tuple[str, ...]] = FIDELITIES

    def __init__(self, params: BeamParams | None = None) -> None:
        self.params = params or BeamParams()

    def action_bounds(self) -> dict[str, tuple[float, float]]:
        """Pull (m): up to 0.8 beam lengths (exclusive of 0); clamp angle (rad): 0 to
        ``MAX_CLAMP_ANGLE_DEG``."""
        return {
            "pull": (0.0, 0.8 * self.params.length),
            "angle": (0.0, float(np.radians(MAX_CLAMP_ANGLE_DEG))),
        }

    def check_action(self, pull: float, angle: float) -> None:
        """ValueError for a pull or clamp angle outside :meth:`action_bounds`."""
        bounds = self.action_bounds()
        check_range("pull", pull, *bounds["pull"], lo_inclusive=False)
        check_range("clamp angle", angle, *bounds["angle"])

    def launch(self, pull: float, angle: float) -> LaunchResult:
        """Pull the tip back by ``pull`` (m) with the beam leaning back by ``angle`` (rad)."""
        return self.simulate(pull, angle).result

    def simulate(
        self, pull: float, angle: float, *, observer: Observer | None = None
    ) -> BeamLaunch:
        """As :meth:`launch`, keeping the model and states.

        ``observer(linearization)``, if given, is called when the hand starts to let go with
        the release's :class:`~physics.scenes.sensitivity.ReleaseLinearization` and returns the
        ``on_step`` callback of the release's :func:`~physics.dynamics.integrate` (forward
        sensitivities).
        """
        p = self.params
        self.check_action(pull, angle)
        pull, angle = float(pull), float(angle)
        started = time.perf_counter()
        model, tip, prev = self._build(angle)
        forward = np.array([np.cos(angle), np.sin(angle)])
        result = LaunchResult(scene=self.name, status="ok")
        try:
            held = solve_static(
                model,
                pull=Pull(tip, -forward, pull),
                increments=p.pull_increments,
                options=p.newton,
            )
        except SolverError as exc:
            result.status, result.message = "failed", f"pull: {exc}; {self._pull_advice()}"
            result.wall_time = time.perf_counter() - started
            return BeamLaunch(result, model, model.rest_state(), None, [])
        result.pull_force = held.pull_force
        hand = Hand(Loads(forces={tip: -forward * held.pull_force}), held.state.time)
        result.stored_energy = held.elastic_energy
        result.warnings.extend(self._yield_warnings(model, held.state))
        on_step = None
        if observer is not None:
            on_step = observer(self._linearization(model, held, hand, tip, prev, forward))
        launch = self._release(model, held.state, hand, tip, prev, forward, result, on_step)
        result.wall_time = time.perf_counter() - started
        return launch

    # ------------------------------------------------------------------ pieces
    def _build(self, angle: float) -> tuple[Model, int, int]:
        p = self.params
        net = RodNetwork(planar=True)
        base = np.array([0.0, p.base_height])
        direction = np.array([-np.sin(angle), np.cos(angle)])
        rod = net.add_rod(
            section=Rectangle(p.width, p.thickness),
            material=p.resolved_material,
            start=base,
            end=base + p.length * direction,
            n_nodes=p.n_nodes,
        )
        net.clamp(rod)
        net.add_mass(rod.nodes[-1], p.bird_mass)
        return Model(net, gravity=p.gravity), rod.nodes[-1], rod.nodes[-2]

    def _release(self, model, held, hand, tip, prev, forward, result, on_step=None) -> BeamLaunch:
        """Let go (the hand's force falls to zero over ``release_duration``) and follow the
        beam until the bird separates: the first time the contact force would turn tensile."""
        p = self.params
        stats = {"steps": 0, "newton_iterations": 0, "rejected_steps": 0}
        path: list[RodState] = []
        separation = self.separation_event(model, tip, hand)
        result.solver = stats
        try:
            out = self._run(
                model, held, hand, held.time + p.max_time, [separation], stats, path, on_step
            )
        except SolverError as exc:
            result.status, result.message = "failed", f"release: {exc}"
            return BeamLaunch(result, model, held, None, path)
        if out.status != 1:
            result.status = "no_release"
            result.message = (
                f"the bird did not leave within {p.max_time} s: raise max_time, or use a "
                "lighter bird or a stiffer beam"
            )
            return BeamLaunch(result, model, held, None, path)
        sep = out.state_events[0][0]
        self._fill_release(model, held, sep, tip, prev, result)
        result.energy["hand_work"] = self._hand_work(model, hand, path, sep, tip)
        result.energy["balance_error"] -= result.energy["hand_work"]
        self._check_balance(result)
        return BeamLaunch(result, model, held, sep, path)

    def _check_balance(self, result: LaunchResult) -> None:
        """Fail a launch of an energy-conserving scheme whose energy balance misses by more than
        ``BALANCE_TOLERANCE`` of the stored energy: its time step does not resolve the release
        (the numbers stay in the record). Implicit Euler dissipates by design."""
        p = self.params
        if p.scheme == "implicit_euler" or not result.stored_energy:
            return
        error = result.energy["balance_error"] / result.stored_energy
        if abs(error) > BALANCE_TOLERANCE:
            result.status = "failed"
            result.message = (
                f"energy balance off by {100 * error:.3g} % of the stored energy at dt = "
                f"{p.dt:.3g} s: the time step does not resolve the release; reduce dt"
            )

    def _pull_advice(self) -> str:
        """What to change when the static pull fails: a strip too thin to hold itself up
        (``q L^3 / EI`` above 7.84, where a clamped column buckles under its own weight) folds
        over; otherwise smaller load steps may get past a hard stretch of the path."""
        p = self.params
        material = p.resolved_material
        section = Rectangle(p.width, p.thickness)
        weight = material.density * section.area * p.gravity * p.length**3
        ratio = weight / (material.youngs_modulus * section.I1)
        if ratio > SELF_WEIGHT_BUCKLING:
            return (
                f"the beam cannot hold itself up (q L^3 / EI = {ratio:.3g}, a clamped column "
                f"buckles under its own weight above {SELF_WEIGHT_BUCKLING}): use a thicker or "
                "shorter beam"
            )
        return "raise pull_increments or pull less"

    def _hand_work(self, model, hand, path, sep, tip) -> float:
        """Work (J) of the hand's force on the tip while it lets go, as the integrator applies
        it: step by step, the force at the scheme's load time times the tip's displacement."""
        force, t0 = hand.loads.forces[tip], hand.start
        fraction = STEPPERS[self.params.scheme].load_fraction
        duration = self.params.release_duration
        states = [st for st in path if st.time < sep.time] + [sep]
        # the steps that start while the hand still pushes
        n = next((i for i, st in enumerate(states) if st.time >= t0 + duration), len(states) - 1)
        x = np.array([st.q[model.node_dofs[tip]] for st in states[: n + 1]])
        pushes = ((x[1:] - x[:-1]) * force).sum(axis=1).tolist()  # force . displacement
        times = [st.time for st in states[: n + 1]]
        work = 0.0
        for a, b, push in zip(times[:-1], times[1:], pushes, strict=True):  # in order
            work += self._hand_scale(a + fraction * (b - a), t0) * push
        return work

    def _hand_scale(self, t: float, t0: float) -> float:
        """Fraction of the hand's force still acting at time ``t`` (s) after letting go at t0."""
        return max(0.0, 1.0 - (t - t0) / self.params.release_duration)

    def _run(self, model, state, hand, t_limit, events, stats, path, on_step=None):
        """Integrate until a terminal event or ``t_limit``; raises
        :class:`~physics.errors.SolverError` if the solve failed."""
        p = self.params
        out = integrate(
            model,
            state,
            t_limit,
            p.dt,
            scheme=p.scheme,
            events=events,
            store_every=1,  # the hand's work is integrated over the stored states
            record_energies=False,
            loads=hand.loads,
            load_scale=lambda t: self._hand_scale(t, hand.start),
            options=p.newton,
            error_tolerance=p.adaptive_tolerance,
            on_step=on_step,
        )
        stats["steps"] += out.n_steps
        stats["newton_iterations"] += out.n_newton
        stats["rejected_steps"] += out.n_rejected
        path.extend(out.states)
        return out

    # ------------------------------------------------------------------ sensitivities
    def _linearization(self, model, held, hand, tip, prev, forward) -> ReleaseLinearization:
        """The release's linearisation, in the frame that turns with the clamp angle.

        The clamp angle turns the whole beam, its clamp and the pull's direction about the base;
        the elastic energy does not change under that rotation, gravity does. In the beam's own
        frame the angle is a rotation of gravity alone, by minus the angle (``-G g`` on every
        node, ``G (x, z) = (-z, x)`` the generator of a rotation in the x-z plane) and the pull
        (its distance along a fixed direction) is a change of the pull's target: the fixed DOFs
        do not move, and the hand's force changes only in size. Positions and velocities turn
        back into the world at the release (:meth:`_bird_release`).
        """
        pattern = np.zeros(model.n_dofs)
        pattern[model.node_dofs[tip]] = -forward
        gravity = model.gravity_vector
        d_gravity = np.zeros((model.n_dofs, 2))
        xs, zs = model.node_dofs[:, 0], model.node_dofs[:, 1]
        d_gravity[xs, 1] = gravity[zs]  # -G (0, f_z) = (f_z, 0)
        d_gravity[zs, 1] = -gravity[xs]
        d_hold, d_force, stiffness = pull_sensitivity(
            model, held.state, pattern, d_gravity, np.array([1.0, 0.0])
        )
        d_hand = np.outer(pattern, d_force)

        def d_load(t: float) -> np.ndarray:
            return d_gravity + self._hand_scale(t, hand.start) * d_hand

        def event_derivatives(sep, along_a, along_t):
            return self._separation_derivatives(
                model, hand, tip, prev, d_hand, sep, along_a, along_t
            )

        def bird_release(sep, dq, dv):
            return self._bird_release(model, tip, sep, dq, dv)

        return ReleaseLinearization(
            self.action_names,
            model,
            held.state,
            d_hold,
            stiffness,
            event_derivatives,
            bird_release,
            d_load,
        )

    def _separation_derivatives(self, model, hand, tip, prev, d_hand, sep, along_a, along_t):
        """Derivatives of the contact force (``m_b / m_t`` times the elastic and hand forces on
        the tip along its forward normal, N) along the action sensitivities (the hand's force
        changing by ``d_hand``) and along time (the hand letting go)
        (:data:`physics.scenes.sensitivity.EventDerivatives`)."""
        dofs = model.node_dofs[tip]
        t0 = hand.start
        hand_force = model.dead_load_vector(hand.loads) - model.gravity_vector
        share = self.params.bird_mass / model.node_mass[tip]
        scale = self._hand_scale(sep.time, t0)
        jac = model.new_jacobian()
        ev = model.assemble(sep.q, sep, dead_load=scale * hand_force, jacobian=jac)
        force = -ev.residual[dofs]
        x = sep.q[model.node_dofs[[prev, tip]]]
        edge = x[1] - x[0]
        length = float(np.linalg.norm(edge))
        t = edge / length
        normal = np.array([t[1], -t[0]])
        letting_go = sep.time - t0 < self.params.release_duration
        d_scale = -1.0 / self.params.release_duration if letting_go else 0.0

        def derivative(dq: np.ndarray, d_load: np.ndarray) -> np.ndarray:
            d_force = -band_matmul(jac.ab, model.half_width, dq)[dofs] + d_load[dofs]
            d_edge = dq[model.node_dofs[tip]] - dq[model.node_dofs[prev]]
            d_t = (d_edge - np.outer(t, t @ d_edge)) / length
            d_normal = np.array([d_t[1], -d_t[0]])
            return share * (normal @ d_force + force @ d_normal)

        g_a = derivative(along_a[0], scale * d_hand)
        g_t = derivative(along_t[0], d_scale * hand_force[:, None])
        return g_a, float(g_t[0])

    def _bird_release(self, model, tip, sep, dq, dv):
        """The bird's release position and velocity sensitivities (3, 2) in the world: the
        beam's frame turned back by the clamp angle (``G (x - base)``, ``G v`` on the angle's
        column), planar (x, z) as (x, 0, z)."""
        dofs = model.node_dofs[tip]
        base = np.array([0.0, self.params.base_height])
        x, v = sep.q[dofs], sep.v[dofs]
        d_pos, d_vel = dq[dofs].copy(), dv[dofs].copy()
        d_pos[:, 1] += _turn(x - base)
        d_vel[:, 1] += _turn(v)
        return np.insert(d_pos, 1, 0.0, axis=0), np.insert(d_vel, 1, 0.0, axis=0)

    def separation_event(self, model: Model, tip: int, hand: Hand | None = None) -> Event:
        """The terminal event of the release: the normal force of the beam's tip ``tip`` on
        the bird (N) falls through zero. ``hand``: the hand's force still letting go (as a
        launch's release has it); None for the beam alone. Raises ValueError if ``tip`` is not
        the end node of a rod of ``model``."""
        ends = {rod.nodes[-1]: rod.nodes[-2] for rod in model.network.rods}
        if tip not in ends:
            raise ValueError(f"node {tip} is not the tip of a rod of this model")
        prev = ends[tip]
        if hand is None:  # the beam alone: no hand force left to let go
            hand = Hand(Loads(), start=-math.inf)
        (tip_x, tip_z), (prev_x, prev_z) = model.node_dofs[[tip, prev]].tolist()
        t0 = hand.start
        hand_force = model.dead_load_vector(hand.loads) - model.gravity_vector
        hand_x, hand_z = float(hand_force[tip_x]), float(hand_force[tip_z])
        share = self.params.bird_mass / float(model.node_mass[tip])

        def contact_force(state: RodState, elastic: np.ndarray) -> float:
            """Normal force of the tip on the bird (N), from the elastic forces at the state
            and the hand's, along the tip's forward normal (the last edge's tangent turned
            clockwise): positive while the beam pushes it."""
            held = self._hand_scale(state.time, t0)
            fx = float(elastic[tip_x]) + held * hand_x  # Python floats: cheaper than NumPy's
            fz = float(elastic[tip_z]) + held * hand_z
            q = state.q
            ex = float(q[tip_x]) - float(q[prev_x])
            ez = float(q[tip_z]) - float(q[prev_z])
            length = math.sqrt(ex * ex + ez * ez)
            tx, tz = ex / length, ez / length
            return float((share * fx) * tz + (share * fz) * -tx)

        return Event(contact_force, terminal=True, direction=-1.0, name="separation",
                     forces=True, force_dofs=(tip_x, tip_z))  # fmt: skip

    def _fill_release(self, model, held, sep, tip, prev, result) -> None:
        p = self.params
        pos = model.positions(sep)
        vel = model.velocities(sep)[tip]
        edge = pos[tip] - pos[prev]
        e_hold, e_sep = model.energies(held), model.energies(sep)
        bird_ke = 0.5 * p.bird_mass * float(vel @ vel)
        result.release_time = sep.time - held.time
        result.release_position = pos[tip].tolist()
        result.release_velocity = vel.tolist()
        result.launch_angle = float(np.degrees(np.arctan2(vel[2], vel[0])))
        result.release_angle = float(np.degrees(np.arctan2(edge[2], edge[0])))
        result.bird_kinetic_energy = bird_ke
        result.structure_kinetic_energy = e_sep["kinetic"] - bird_ke
        result.efficiency = bird_ke / result.stored_energy if result.stored_energy else 0.0
        elastic_sep = e_sep["stretch"] + e_sep["bend"]
        result.energy = {
            "elastic_at_release": elastic_sep,
            "gravity_change": e_sep["gravity"] - e_hold["gravity"],
            "balance_error": (e_sep["kinetic"] + elastic_sep + e_sep["gravity"])
            - (result.stored_energy + e_hold["gravity"]),
        }
        if pos[tip][2] < 0.0:
            result.status = "failed"
            result.message = f"the bird separated below the ground (z = {pos[tip][2]:.3g} m)"
            return
        drag = Drag(p.drag_coefficient, p.bird_diameter, p.air_density) if p.drag else None
        try:
            flight = fly(pos[tip], vel, mass=p.bird_mass, drag=drag, ground=0.0, gravity=p.gravity)
        except SolverError as exc:
            result.status, result.message = "failed", f"flight: {exc}"
            return
        result.landing_point = flight.landing_point.tolist()
        result.range = float(flight.landing_point[0])
        result.lateral = float(flight.landing_point[1])
        result.time_of_flight = flight.time_of_flight
        result.trajectory = flight.positions.tolist()

    def _yield_warnings(self, model: Model, state: RodState) -> list[str]:
        """Flag a hold whose peak strain (bending plus axial) exceeds the yield strain."""
        material = self.params.resolved_material
        if material.yield_strain is None:
            return []
        x = model.positions(state, include_ghosts=True)[:, [0, 2]]
        kappa = np.zeros(model.n_stencils)
        planar_curvature(x, model.st_nodes, kappa)
        bending = np.abs(kappa) / model.voronoi * 0.5 * self.params.thickness
        e = (
            x[model.edge_nodes[: model.n_real_edges, 1]]
            - x[model.edge_nodes[: model.n_real_edges, 0]]
        )
        axial = np.abs(np.linalg.norm(e, axis=1) / model.rest_length - 1.0)
        peak = float(bending.max() + axial.max())
        if peak > material.yield_strain:
            return [
                f"peak strain {peak:.2e} at the hold exceeds the yield strain "
                f"{material.yield_strain:.2e} of {material.name}: the beam would deform plastically"
            ]
        return []


def _turn(x: np.ndarray) -> np.ndarray:
    """``G x``: the rate of a planar (x, z) vector turned counter-clockwise (rad^-1)."""
    return np.array([-x[1], x[0]])
