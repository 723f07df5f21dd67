"""The Y catapult (seed paper, part 2): a forked elastic frame with an elastic string, in 3-D.

Geometry (z up, launch towards +x; the unloaded frame lies in the vertical y-z plane, facing +x):

* the *stem* is clamped at the ground, from the origin up to joint J1 at ``(0, 0, stem_length)``;
* two *arms* of ``arm_length`` run from J1 to the tips J2 (+y) and J3 (-y), each at
  ``y_angle / 2`` from the vertical; stem and arms share one hollow circular section;
* the *string* runs straight from J2 to J3 with an odd number of nodes; its middle node is the
  *pouch*, which carries the bird as a point mass.

Joints are shared nodes: J1 joins three rods, J2 and J3 two, each holding its rest angles with a
bend-twist spring (none towards a string without bending stiffness, which is then hinged there).

Action: a hand moves the pouch by the *pull* ``d`` from its rest point (the midpoint of the
unloaded arm tips) to ``rest - d u``, ``u = (cos(theta) cos(psi), cos(theta) sin(psi),
sin(theta))``: back and down, so that the string aims along ``u``; ``theta`` is the *pull angle*
above the horizontal and ``psi`` the optional *yaw* towards +y. The seed's "backward displacement"
delta is measured at the string's centre node, which at theta = 45 degrees also moves "downward by
the same amount": read that way, delta is the backward component of the pull and
``d = delta / cos(theta)`` (``pull_from_backward_displacement``; the methodology's 30 mm back and
30 mm down is d = 42.4 mm). ``PAPER_ACTION`` takes Table I's delta = 0.3 m as the pull d itself.

Launch: a static solve with displacement stepping holds the pouch at its target; the hand lets go
at once (the pouch is freed), and the implicit dynamics run until the bird separates. The bird is
lumped into the pouch node (mass ``m_b + m_pouch``); the pouch pushes it along the pouch's
direction of motion with ``m_b / (m_b + m_pouch)`` of the elastic force on the pouch node
(gravity accelerates both alike and drops out of the contact force). The bird leaves when that
force would turn tensile, located as an event inside a time step, and flies (vacuum or quadratic
drag) to the ground ``z = 0``. Range is the landing x, lateral offset the landing y, both from the
stem's base. The structure is not followed after separation.

Choices the seed leaves open (documented defaults):

* Catapult height ``h_c`` is ``stem_length + arm_length`` (Table I's 1.1 m = the methodology's
  0.5 m stem + 0.6 m arms); the tips stand ``stem_length + arm_length cos(y_angle / 2)`` high.
* Prestretch: the string is tied on shorter than the tip distance, rest length = chord /
  ``(1 + prestretch)``. A tension-only cable needs it (at zero tension it has no transverse
  stiffness, and the static problem is singular); the bending "rod" string gets it too, so the two
  models differ only in their mechanics. The engine takes rest lengths from the initial geometry,
  whose string ends are the arm tips; the string is therefore built along the chord and its edges'
  rest lengths are shortened in the model afterwards. Its mass and bending rest lengths stay those
  of the chord (a difference of ``prestretch``, 1 % by default).
* The hand lets go instantaneously: the pouch is a heavy node (bird plus string share), so the
  release does not ring unresolved modes the way a point load on a light beam tip does.
* ``energy["balance_error"]`` is (kinetic + elastic + gravity at separation) minus (stored +
  gravity at the hold); nothing else does work after the release. ``energy`` also splits the
  stored and kinetic energies between frame and string (``elastic_energy``, ``kinetic_energy``)
  and holds the seed's assumption, all of the stored energy in the bird (``seed_bird_kinetic``),
  and how much it overestimates the bird's energy (``seed_excess``).

Presets (``PRESETS``; the default, ``"paper"``, is the seed's Table I, so that results compare
with the paper):

* ``"paper"``: Table I as it reads: frame r_c = 4 mm outer with the methodology's R_in = 3 mm,
  string radius r_s = 10 mm, alpha = 80 degrees, h_c = 1.1 m (0.5 m + 0.6 m), E_c = 5 GPa, E_s =
  5 MPa, bird 0.2 kg; action theta = 45 degrees, pull 0.3 m (``PAPER_ACTION``). The methodology
  differs: R_out = 5 mm, a 5 mm string radius and a 30 mm x 30 mm pull. Densities are not given:
  the frame "represents wood" (``WOOD``: 705 kg/m^3, and its Poisson ratio) and the string is
  rubber (``LATEX``: 950 kg/m^3, nu 0.499). The seed's string bends ("rod"). Numerics: 9/11/31
  nodes (stem/arm/string), dt = 5 ms. (What these values launch, far from the seed's ranges:
  ``docs/paper-studies.md``.)
* ``"realistic"``: a garden catapult: a solid sugar-maple fork (``WOOD``; 12 mm radius, a 0.5 m
  stake and 15 cm arms at 60 degrees), a latex band (``LATEX``, E = 1.5 MPa; the common
  5 mm x 1 mm flat band as a round cord of equal area, radius 1.26 mm) modelled as a tension-only
  cable, a 20 g stone (25 mm, about 2600 kg/m^3) and air drag. Numerics: 13/7/21 nodes,
  dt = 0.5 ms.

What the presets launch, how accurate the defaults are against refined references and how fast
they run (``python -m benchmarks.launch``, ``python -m benchmarks.accuracy``) are in
``docs/y-catapult.md`` and ``docs/accuracy.md``, with the cheaper fidelity levels
(``with_fidelity``).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from functools import partial
from typing import Any, ClassVar, NamedTuple

import numpy as np

from physics.dynamics import Event, integrate
from physics.errors import SolverError
from physics.flight import Drag, check_wind, fly
from physics.launch import LaunchResult
from physics.materials import LATEX, WOOD, Material
from physics.model import Model
from physics.network import STRETCH_LAWS, Rod, RodNetwork
from physics.scenes.base import Observer, SceneParams
from physics.scenes.sensitivity import ReleaseLinearization
from physics.sections import HollowCircle, SolidCircle
from physics.sensitivity import band_matmul, hold_sensitivity, modulus_derivative
from physics.state import RodState
from physics.statics import StaticResult, solve_static
from physics.validation import (
    check_int_at_least,
    check_nonnegative,
    check_positive,
    check_range,
)

MAX_ANGLE_DEG = 80.0
MAX_YAW_DEG = 60.0
STRING_MODELS = ("rod", "cable")
BALANCE_TOLERANCE = 0.01  # energy balance at separation, as a fraction of the stored energy
MAX_REFINEMENTS = 2
REFINEMENT = 4.0  # time step division of a rerun whose energy balance does not close
# Stretch (current / rest length) up to which each band law describes rubber (physics/stretching)
HOOKEAN_STRETCH_LIMIT = 1.2
NEO_HOOKEAN_STRETCH_LIMIT = 4.0

# Scene parameters the launch sensitivities differentiate (physics.scenes.sensitivity); the
# band's modulus only for a band without bending (a bending band's joint springs at the arm tips
# are not proportional to it).
SENSITIVITY_PARAMETERS = ("string_youngs_modulus", "bird_mass", "wind_x", "wind_y")

# Fidelity levels: cheaper models of the same launch. Errors and speed-ups against "full":
# docs/accuracy.md. ("cable" leaves a cable string as it is.)
FIDELITIES = ("full", "coarse", "adaptive", "cable")
COARSE_DT_FACTOR = 2.0
ADAPTIVE_TOLERANCE = 1e-4  # m of local position error per step


@dataclass(frozen=True)
class YParams(SceneParams):
    """Parameters of the Y catapult (SI units; the defaults are the ``"paper"`` preset); the
    numerics (scheme, time step, Newton tolerances, drag, ``with_values``, ``with_fidelity``)
    are :class:`SceneParams`'.

    Attributes:
        stem_length, arm_length: m. y_angle: angle between the arms (rad), in (0, pi).
        frame_r_out, frame_r_in: hollow circular section of stem and arms (m), r_in < r_out.
        frame_youngs_modulus (Pa), frame_density (kg/m^3), frame_poisson_ratio.
        string_radius: solid circular section (m).
        string_youngs_modulus (Pa), string_density (kg/m^3), string_poisson_ratio.
        string_model: "rod" (stretching, bending and twisting) or "cable" (tension only).
        string_law: "hookean" or "neo_hookean": the band's stretching law. Hookean is valid for
            strains up to about 10-20 %; a rubber band pulled to several times its length needs
            the neo-Hookean law (valid to stretches of about 3-4, see physics/stretching.py).
        prestretch: string strain when tied between the unloaded tips; > 0 for "cable".
        bird_mass: kg. bird_diameter: m (for drag).
        wind: a steady horizontal wind in the flight (m/s; x downrange, so positive is a tail
            wind, y cross, z must be 0); the drag acts on the air-relative velocity, so a wind
            needs ``drag=True``.
        stem_nodes, arm_nodes, string_nodes: nodes per rod (string: odd, its middle is the pouch).
        dt: 5 ms by default.

    ``with_fidelity`` levels (``FIDELITIES``): ``"coarse"`` steps ``COARSE_DT_FACTOR`` times
    longer, ``"adaptive"`` keeps a local error of ``ADAPTIVE_TOLERANCE`` (m) per step,
    ``"cable"`` makes the string a tension-only cable, without bending or twisting.
    """

    scene_name: ClassVar[str] = "y"
    fidelities: ClassVar[tuple[str, ...]] = FIDELITIES
    coarse_dt_factor: ClassVar[float] = COARSE_DT_FACTOR
    adaptive_error: ClassVar[float] = ADAPTIVE_TOLERANCE

    stem_length: float = 0.5
    arm_length: float = 0.6
    y_angle: float = math.radians(80.0)
    frame_r_out: float = 0.004
    frame_r_in: float = 0.003
    frame_youngs_modulus: float = 5e9
    frame_density: float = WOOD.density
    frame_poisson_ratio: float = WOOD.poisson_ratio
    string_radius: float = 0.01
    string_youngs_modulus: float = 5e6
    string_density: float = LATEX.density
    string_poisson_ratio: float = LATEX.poisson_ratio
    string_model: str = "rod"
    string_law: str = "hookean"
    prestretch: float = 0.01
    bird_mass: float = 0.2
    bird_diameter: float = 0.05
    stem_nodes: int = 9
    arm_nodes: int = 11
    string_nodes: int = 31
    wind: tuple[float, float, float] = (0.0, 0.0, 0.0)
    dt: float = field(default=5e-3, kw_only=True)

    def __post_init__(self) -> None:
        super().__post_init__()
        for name in (
            "stem_length",
            "arm_length",
            "frame_r_out",
            "frame_youngs_modulus",
            "frame_density",
            "string_radius",
            "string_youngs_modulus",
            "string_density",
            "bird_mass",
            "bird_diameter",
        ):
            check_positive(name, getattr(self, name))
        check_nonnegative("frame_r_in", self.frame_r_in)
        check_range("y_angle", self.y_angle, 0.0, math.pi, lo_inclusive=False, hi_inclusive=False)
        if not self.frame_r_in < self.frame_r_out:
            raise ValueError(
                f"frame_r_in must be smaller than frame_r_out ({self.frame_r_out!r} m), "
                f"got {self.frame_r_in!r}"
            )
        for name in ("frame_poisson_ratio", "string_poisson_ratio"):
            check_range(name, getattr(self, name), -1.0, 0.5, lo_inclusive=False)
        check_range("prestretch", self.prestretch, 0.0, 1.0, hi_inclusive=False)
        if self.string_model not in STRING_MODELS:
            raise ValueError(
                f"string_model must be one of {STRING_MODELS}, got {self.string_model!r}"
            )
        if self.string_law not in STRETCH_LAWS:
            raise ValueError(f"string_law must be one of {STRETCH_LAWS}, got {self.string_law!r}")
        if self.string_model == "cable" and self.prestretch <= 0.0:
            raise ValueError("prestretch must be positive for the cable string model (got 0)")
        check_int_at_least("stem_nodes", self.stem_nodes, 3)
        check_int_at_least("arm_nodes", self.arm_nodes, 3)
        check_int_at_least("string_nodes", self.string_nodes, 3)
        if self.string_nodes % 2 == 0:
            raise ValueError(f"string_nodes must be odd (the pouch), got {self.string_nodes}")
        wind = tuple(float(c) for c in check_wind("wind", self.wind))
        object.__setattr__(self, "wind", wind)
        if any(wind) and not self.drag:
            raise ValueError(
                f"wind {list(wind)} m/s needs drag=True: without drag the wind does not act on "
                "the bird"
            )

    def with_fidelity(self, level: str) -> YParams:
        """As :meth:`SceneParams.with_fidelity`, and ``"cable"``: the string as a tension-only
        cable."""
        if level == "cable":
            return self.with_values(string_model="cable")
        return super().with_fidelity(level)

    @property
    def catapult_height(self) -> float:
        """h_c = stem_length + arm_length (m), as the seed's Table I counts it."""
        return self.stem_length + self.arm_length

    @property
    def tip_height(self) -> float:
        """Height of the unloaded arm tips and of the pouch's rest point (m)."""
        return self.stem_length + self.arm_length * math.cos(0.5 * self.y_angle)

    @property
    def tip_spacing(self) -> float:
        """Distance between the unloaded arm tips (m)."""
        return 2.0 * self.arm_length * math.sin(0.5 * self.y_angle)

    @property
    def frame_material(self) -> Material:
        """The material of stem and arms."""
        return Material(
            "y_frame", self.frame_youngs_modulus, self.frame_density, self.frame_poisson_ratio
        )

    @property
    def string_material(self) -> Material:
        """The material of the string."""
        return Material(
            "y_string", self.string_youngs_modulus, self.string_density, self.string_poisson_ratio
        )


PRESETS: dict[str, YParams] = {
    "paper": YParams(),
    "realistic": YParams(
        stem_length=0.5,
        arm_length=0.15,
        y_angle=math.radians(60.0),
        frame_r_out=0.012,
        frame_r_in=0.0,
        frame_youngs_modulus=WOOD.youngs_modulus,
        frame_density=WOOD.density,
        frame_poisson_ratio=WOOD.poisson_ratio,
        string_radius=math.sqrt(0.005 * 0.001 / math.pi),
        string_youngs_modulus=LATEX.youngs_modulus,
        string_density=LATEX.density,
        string_poisson_ratio=LATEX.poisson_ratio,
        string_model="cable",
        string_law="neo_hookean",
        bird_mass=0.02,
        bird_diameter=0.025,
        stem_nodes=13,
        arm_nodes=7,
        string_nodes=21,
        drag=True,
        dt=5e-4,
    ),
}
DEFAULT_PRESET = "paper"

# Table I: launch angle 45 degrees, backward displacement 0.3 m (taken as the pull).
PAPER_ACTION = {"pull": 0.3, "angle": math.radians(45.0)}


def launch_direction(angle: float, yaw: float = 0.0) -> np.ndarray:
    """Unit vector the string aims along: pull angle ``angle`` up, ``yaw`` towards +y (rad)."""
    return np.array(
        [math.cos(angle) * math.cos(yaw), math.cos(angle) * math.sin(yaw), math.sin(angle)]
    )


def _direction_derivatives(pull: float, angle: float, yaw: float) -> list[np.ndarray]:
    """d(pull u(angle, yaw)) / d(pull, angle, yaw): the hand's target moves by minus these."""
    ca, sa, cy, sy = math.cos(angle), math.sin(angle), math.cos(yaw), math.sin(yaw)
    return [
        np.array([ca * cy, ca * sy, sa]),
        pull * np.array([-sa * cy, -sa * sy, ca]),
        pull * np.array([-ca * sy, ca * cy, 0.0]),
    ]


def pull_from_backward_displacement(delta: float, angle: float) -> float:
    """The pull ``d`` (m) whose backward component is the seed's displacement ``delta`` (m), at
    pull angle ``angle`` (rad)."""
    angle = check_range("angle", angle, 0.0, math.radians(MAX_ANGLE_DEG))
    return check_positive("delta", delta) / math.cos(angle)


class Rig(NamedTuple):
    """Where things are in a built model: the pouch node and the rods by part."""

    pouch: int
    string: Rod
    frame: tuple[Rod, ...]


@dataclass
class YLaunch:
    """Everything a launch computed, for plots: the result and the key states."""

    result: LaunchResult
    model: Model
    rig: Rig
    hold: RodState
    release: RodState | None
    release_path: list[RodState] = field(default_factory=list)


def _refined(params: YParams) -> YParams:
    """The numerics of a refined rerun: the (first) step divided by ``REFINEMENT`` and an
    adaptive tolerance by ``REFINEMENT**3``."""
    tolerance = params.adaptive_tolerance
    return params.with_values(
        dt=params.dt / REFINEMENT,
        adaptive_tolerance=None if tolerance is None else tolerance / REFINEMENT**3,
    )


def _tolerance_note(params: YParams) -> str:
    tolerance = params.adaptive_tolerance
    return "" if tolerance is None else f" (local error tolerance {tolerance:.3g} m)"


class YCatapult:
    """The Y catapult scene: ``launch(pull, angle, yaw)`` -> :class:`LaunchResult`
    (a :class:`~physics.scenes.base.Scene`)."""

    name: ClassVar[str] = "y"
    action_names: ClassVar[tuple[str, ...]] = ("pull", "angle", "yaw")
    params_type: ClassVar[type[SceneParams]] = YParams
    presets: ClassVar[Mapping[str, SceneParams]] = PRESETS
    default_preset: ClassVar[str] = DEFAULT_PRESET
    action_units: ClassVar[Mapping[str, str]] = {"pull": "m", "angle": "rad", "yaw": "rad"}
    default_action: ClassVar[Mapping[str, float]] = {**PAPER_ACTION, "yaw": 0.0}
    fidelities: ClassVar[tuple[str, ...]] = FIDELITIES

    def __init__(self, params: YParams | None = None) -> None:
        self.params = params or YParams()
        self._template: tuple[Model, Rig] | None = None

    def action_bounds(self) -> dict[str, tuple[float, float]]:
        """Pull (m): up to the catapult height (exclusive of 0); pull angle (rad): 0 to
        ``MAX_ANGLE_DEG``; yaw (rad): within ``MAX_YAW_DEG`` either way. A pull must also keep
        the pouch above the ground (:meth:`check_action`)."""
        return {
            "pull": (0.0, self.params.catapult_height),
            "angle": (0.0, math.radians(MAX_ANGLE_DEG)),
            "yaw": (-math.radians(MAX_YAW_DEG), math.radians(MAX_YAW_DEG)),
        }

    def check_action(self, pull: float, angle: float, yaw: float = 0.0) -> None:
        """ValueError for an action outside :meth:`action_bounds` or one that puts the pouch
        below the ground."""
        self.pull_target(pull, angle, yaw)

    def launch(self, pull: float, angle: float, yaw: float = 0.0) -> LaunchResult:
        """Pull the pouch back by ``pull`` (m) at ``angle`` (rad) above the horizontal, turned
        by ``yaw`` (rad) towards +y, and let go."""
        return self.simulate(pull, angle, yaw).result

    def simulate(
        self, pull: float, angle: float, yaw: float = 0.0, *, observer: Observer | None = None
    ) -> YLaunch:
        """As :meth:`launch`, keeping the model and states.

        With an energy-conserving scheme, a launch whose energy balance misses by more than
        ``BALANCE_TOLERANCE`` of the stored energy is an unresolved time step: it is rerun with
        the step divided by 4 (with adaptive steps, also the local error tolerance divided by
        4^3, the same refinement for a second-order scheme's local error of order h^3: the
        controller would otherwise grow the shorter first step straight back), up to
        ``MAX_REFINEMENTS`` times, and reported as failed (with the advice to reduce dt) if
        that does not help.

        ``observer(linearization)``, if given, is called when the pouch is let go with the
        release's :class:`~physics.scenes.sensitivity.ReleaseLinearization` and returns the
        ``on_step`` callback of the release's :func:`~physics.dynamics.integrate` (forward
        sensitivities); a refined rerun calls it again, so its last call belongs to the returned
        launch.
        """
        launch = self._simulate_once(pull, angle, yaw, observer)
        params = self.params
        for _ in range(MAX_REFINEMENTS):
            if not self._unbalanced(launch.result):
                break
            params = _refined(params)
            launch = YCatapult(params)._simulate_once(pull, angle, yaw, observer)
            launch.result.warnings.append(
                f"time step refined to {params.dt:.3g} s{_tolerance_note(params)} to close the "
                f"energy balance within {100 * BALANCE_TOLERANCE:g} %"
            )
        dt = params.dt
        if self._unbalanced(launch.result):
            error = launch.result.energy["balance_error"] / launch.result.stored_energy
            advice = "dt" if params.adaptive_tolerance is None else "dt and adaptive_tolerance"
            launch.result.status = "failed"
            launch.result.message = (
                f"energy balance off by {100 * error:.3g} % of the stored energy at dt = "
                f"{dt:.3g} s{_tolerance_note(params)}: the time step does not resolve the "
                f"release; reduce {advice}"
            )
        launch.result.solver["dt"] = dt
        return launch

    def _unbalanced(self, result: LaunchResult) -> bool:
        if result.status != "ok" or self.params.scheme == "implicit_euler":
            return False  # implicit Euler dissipates by design
        return abs(result.energy["balance_error"]) > BALANCE_TOLERANCE * result.stored_energy

    def _simulate_once(
        self, pull: float, angle: float, yaw: float, observer: Observer | None = None
    ) -> YLaunch:
        started = time.perf_counter()
        target = self.pull_target(pull, angle, yaw)
        model, rig = self.build()
        result = LaunchResult(scene=self.name, status="ok")
        try:
            held = self._hold(model, rig, target)
        except SolverError as exc:
            result.status, result.message = "failed", f"pull: {exc}"
            if self.params.string_model == "cable":
                result.message += (
                    "; a slack tension-only string has no stiffness: use a stiffer frame, more "
                    "prestretch or string_model='rod'"
                )
            result.wall_time = time.perf_counter() - started
            return YLaunch(result, model, rig, model.rest_state(), None)
        result.pull_force = float(np.linalg.norm(held.reactions[model.node_dofs[rig.pouch]]))
        result.stored_energy = held.elastic_energy
        result.warnings.extend(self._strain_warnings(model, rig, held.state))
        result.solver = {"static_iterations": held.newton_iterations}
        on_release = None
        if observer is not None:
            action = (pull, angle, yaw)
            on_release = partial(self._observe, observer, rig, held.state, action)
        launch = self._release(held.model, rig, held.state, result, on_release)
        result.wall_time = time.perf_counter() - started
        return launch

    def hold(self, pull: float, angle: float, yaw: float = 0.0) -> tuple[Model, Rig, StaticResult]:
        """The static hold of a pull alone: the model holding the pouch, where things are, and
        the equilibrium (whose ``reactions`` at the pouch are the hand's force, N). Raises
        :class:`~physics.errors.SolverError` if the pull cannot be solved."""
        target = self.pull_target(pull, angle, yaw)
        model, rig = self.build()
        held = self._hold(model, rig, target)
        return held.model, rig, held

    def stored_energy(self, pull: float, angle: float, yaw: float = 0.0) -> float:
        """Elastic energy (J) at the hold of a pull, without the launch."""
        return self.hold(pull, angle, yaw)[2].elastic_energy

    def pull_target(self, pull: float, angle: float, yaw: float = 0.0) -> np.ndarray:
        """Where the hand holds the pouch (m); checks the action."""
        p = self.params
        bounds = self.action_bounds()
        pull = check_range("pull", pull, *bounds["pull"], lo_inclusive=False)
        angle = check_range("pull angle", angle, *bounds["angle"])
        yaw = check_range("yaw", yaw, *bounds["yaw"])
        target = self.pouch_rest() - pull * launch_direction(angle, yaw)
        if target[2] <= 0.0:
            raise ValueError(
                f"pull of {pull} m at {math.degrees(angle):g} deg would put the pouch below the "
                f"ground (pouch rest height {p.tip_height:.3f} m)"
            )
        return target

    def pouch_rest(self) -> np.ndarray:
        """Rest point of the pouch (m): the midpoint of the unloaded arm tips."""
        return np.array([0.0, 0.0, self.params.tip_height])

    def build(self) -> tuple[Model, Rig]:
        """The rod network as a model, with the string prestretched: a copy of the scene's
        template (:meth:`physics.model.Model.copy`), built on first use."""
        if self._template is None:
            self._template = self._build()
        model, rig = self._template
        return model.copy(), rig

    def _build(self) -> tuple[Model, Rig]:
        p = self.params
        net = RodNetwork(planar=False)
        frame_section = HollowCircle(p.frame_r_out, p.frame_r_in)
        half = 0.5 * p.y_angle
        j1 = net.add_joint([0.0, 0.0, p.stem_length])
        tips = [
            net.add_joint([0.0, side * p.arm_length * math.sin(half), p.tip_height])
            for side in (1.0, -1.0)
        ]
        frame_rod: dict[str, Any] = {"section": frame_section, "material": p.frame_material}
        stem = net.add_rod(**frame_rod, start=[0.0, 0.0, 0.0], end=j1, n_nodes=p.stem_nodes)
        net.clamp(stem)
        arms = [net.add_rod(**frame_rod, start=j1, end=tip, n_nodes=p.arm_nodes) for tip in tips]
        cable = p.string_model == "cable"
        string = net.add_rod(
            section=SolidCircle(p.string_radius),
            material=p.string_material,
            start=tips[0],
            end=tips[1],
            n_nodes=p.string_nodes,
            tension_only=cable,
            bending=not cable,
            stretch_law=p.string_law,
        )
        pouch = string.nodes[p.string_nodes // 2]
        net.add_mass(pouch, p.bird_mass)
        model = Model(net, gravity=p.gravity)
        # The engine's rest lengths are the initial (chord) lengths: shorten them to prestretch.
        model.rest_length[model.rod_edges[string.index]] /= 1.0 + p.prestretch
        return model, Rig(pouch, string, (stem, *arms))

    # ------------------------------------------------------------------ pieces
    def _hold(self, model: Model, rig: Rig, target: np.ndarray) -> StaticResult:
        p = self.params
        return solve_static(
            model, prescribed={rig.pouch: target}, increments=p.pull_increments, options=p.newton
        )

    def _release(
        self,
        model: Model,
        rig: Rig,
        held: RodState,
        result: LaunchResult,
        on_release: Callable[[Model], Callable | None] | None = None,
    ) -> YLaunch:
        """Let go of the pouch held by ``model`` and follow the structure until the bird
        separates; ``on_release(released model)`` gives the release's ``on_step``."""
        p = self.params
        model = model.released(rig.pouch)
        on_step = on_release(model) if on_release is not None else None
        try:
            out = integrate(
                model,
                held,
                held.time + p.max_time,
                p.dt,
                scheme=p.scheme,
                events=[self.separation_event(model, rig.pouch)],
                store_every=max(1, round(2e-3 / p.dt)),
                record_energies=False,
                options=p.newton,
                error_tolerance=p.adaptive_tolerance,
                on_step=on_step,
            )
        except SolverError as exc:
            result.status, result.message = "failed", f"release: {exc}"
            return YLaunch(result, model, rig, held, None)
        result.solver.update(
            steps=out.n_steps, newton_iterations=out.n_newton, rejected_steps=out.n_rejected
        )
        if out.status != 1:
            result.status = "no_release"
            result.message = f"the bird did not leave within {p.max_time} s: raise max_time"
            return YLaunch(result, model, rig, held, None, out.states)
        sep = out.state_events[0][0]
        self._fill_release(model, rig, held, sep, result)
        return YLaunch(result, model, rig, held, sep, out.states)

    def _observe(
        self,
        observer: Observer,
        rig: Rig,
        held: RodState,
        action: tuple[float, float, float],
        model: Model,
    ) -> Callable | None:
        """The observer's ``on_step`` for the release of a hold (the pouch just let go), with
        the columns of the actions and of the parameters (:meth:`_parameter_columns`)."""
        names, d_elastic, d_mass, d_load, d_flight = self._parameter_columns(model, rig)
        d_target = -np.column_stack(_direction_derivatives(*action))
        d_target = np.hstack([d_target, np.zeros((3, len(names)))])
        d_residual = d_elastic(held.q, held) - d_load(held.time)
        d_hold, stiffness = hold_sensitivity(model, held, rig.pouch, d_target, d_residual)
        dofs = model.node_dofs[rig.pouch]
        linearization = ReleaseLinearization(
            self.action_names,
            model,
            held,
            d_hold,
            stiffness,
            partial(self._separation_derivatives, model, rig.pouch, d_elastic, names),
            lambda sep, dq, dv: (dq[dofs], dv[dofs]),
            d_load,
            names,
            d_mass,
            d_elastic,
            d_flight,
        )
        return observer(linearization)

    def _parameter_columns(self, model: Model, rig: Rig):
        """How the differentiated parameters (``SENSITIVITY_PARAMETERS``, the band's modulus only
        for a band without bending) act, in columns after the actions'. The band's modulus
        scales its springs (:func:`~physics.sensitivity.modulus_derivative`); the bird's mass
        adds to the pouch's mass and gravity load, and divides the flight's drag factor; the
        wind acts on the flight alone. Returns the names, the elastic gradient's, mass's and
        dead load's changes and the flight's (:class:`ReleaseLinearization`)."""
        names: tuple[str, ...] = SENSITIVITY_PARAMETERS
        if self.params.string_model != "cable":
            names = names[1:]
        k, n = len(self.action_names), model.n_dofs
        col = {name: k + i for i, name in enumerate(names)}
        n_cols = k + len(names)
        pouch_dofs = model.node_dofs[rig.pouch]
        d_mass = np.zeros((n, n_cols))
        d_mass[pouch_dofs, col["bird_mass"]] = 1.0
        gravity_change = np.zeros((n, n_cols))
        gravity_change[pouch_dofs[-1], col["bird_mass"]] = -model.gravity
        d_flight = np.zeros((4, n_cols))
        d_flight[0, col["wind_x"]] = d_flight[1, col["wind_y"]] = 1.0
        d_flight[3, col["bird_mass"]] = -1.0 / self.params.bird_mass  # k = c / m
        modulus = None
        if "string_youngs_modulus" in col:
            modulus = modulus_derivative(model, [rig.string.index])

        def d_elastic(y: np.ndarray, source: RodState) -> np.ndarray:
            out = np.zeros((n, n_cols))
            if modulus is not None:
                out[:, col["string_youngs_modulus"] : col["string_youngs_modulus"] + 1] = modulus(
                    y, source
                )
            return out

        return names, d_elastic, d_mass, lambda t: gravity_change, d_flight

    def _separation_derivatives(self, model, pouch, d_elastic, names, sep, along_a, along_t):
        """Derivatives of the separation event (the pouch's push on the bird along its velocity,
        ``m_b / m_pouch (-grad E)_pouch . v / |v|``, N) along the action (and parameter)
        sensitivities and along time (:data:`physics.scenes.sensitivity.EventDerivatives`): a
        parameter also changes the elastic force at fixed coordinates (``d_elastic``) and, the
        bird's mass, the bird's share ``m_b / m_pouch`` of it."""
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
        scene_value = self.separation_event(model, pouch).value(sep, -ev.residual)
        if abs(value - scene_value) > 1e-9 * share * float(np.linalg.norm(force)):
            raise SolverError(
                f"the separation event ({scene_value!r} N) is not the contact force this "
                f"derivative assumes ({value!r} N)"
            )
        normal = (force - direction * float(force @ direction)) / speed

        def derivative(dq: np.ndarray, dv: np.ndarray) -> np.ndarray:
            d_force = -band_matmul(jac.ab, model.half_width, dq)[dofs]
            return share * (direction @ d_force + normal @ dv[dofs])

        g_a = derivative(*along_a)
        k = len(self.action_names)
        if g_a.size > k:  # the parameters' columns
            g_a -= share * (direction @ d_elastic(sep.q, sep)[dofs])
            m_pouch = model.node_mass[pouch]
            d_share = (m_pouch - model.point_masses[pouch]) / m_pouch**2
            g_a[k + names.index("bird_mass")] += d_share * float(force @ direction)
        return g_a, float(derivative(*along_t)[0])

    def _strain_warnings(self, model: Model, rig: Rig, state: RodState) -> list[str]:
        """Flag a hold whose band stretch lies outside the validity of its stretching law."""
        edges = model.rod_edges[rig.string.index]
        x = state.q[model.node_dofs]
        e = x[model.edge_nodes[edges, 1]] - x[model.edge_nodes[edges, 0]]
        stretch = float(np.max(np.linalg.norm(e, axis=1) / model.rest_length[edges]))
        law, limit = self.params.string_law, HOOKEAN_STRETCH_LIMIT
        if law == "neo_hookean":
            limit = NEO_HOOKEAN_STRETCH_LIMIT
        if stretch <= limit:
            return []
        advice = "use string_law='neo_hookean'" if law == "hookean" else "pull less"
        return [
            f"the band is stretched to {stretch:.2f} times its rest length, beyond the "
            f"{law} law's range (up to {limit}): {advice}"
        ]

    def separation_event(self, model: Model, pouch: int) -> Event:
        """The terminal event of the release: the pouch's push on the bird (N) falls through
        zero (also what :meth:`_separation_derivatives` differentiates)."""
        x, y, z = (int(i) for i in model.node_dofs[pouch])
        share = self.params.bird_mass / model.node_mass[pouch]

        def contact_force(state: RodState, elastic: np.ndarray) -> float:
            """Force of the pouch on the bird along the pouch's motion (N), from the elastic
            forces at the state; from rest, along the elastic force (the direction the pouch
            starts to move in)."""
            fx, fy, fz = float(elastic[x]), float(elastic[y]), float(elastic[z])
            vx, vy, vz = float(state.v[x]), float(state.v[y]), float(state.v[z])
            speed = math.sqrt(vx * vx + vy * vy + vz * vz)
            if speed > 0.0:
                return share * (fx * vx + fy * vy + fz * vz) / speed
            return share * math.sqrt(fx * fx + fy * fy + fz * fz)

        return Event(contact_force, terminal=True, direction=-1.0, name="separation",
                     forces=True, force_dofs=(x, y, z))  # fmt: skip

    def _fill_release(
        self, model: Model, rig: Rig, held: RodState, sep: RodState, result: LaunchResult
    ) -> None:
        p = self.params
        pos = model.positions(sep)[rig.pouch]
        vel = model.velocities(sep)[rig.pouch]
        result.release_time = sep.time - held.time
        result.release_position = pos.tolist()
        result.release_velocity = vel.tolist()
        result.launch_angle = math.degrees(math.atan2(vel[2], math.hypot(vel[0], vel[1])))
        result.release_angle = math.degrees(math.atan2(vel[1], vel[0]))
        if result.release_time < p.dt:
            result.warnings.append(
                "the bird left the pouch within the first time step: from the start the string's "
                "force on the pouch opposes its motion, so the string cannot carry the bird"
            )
        self._fill_energy(model, rig, held, sep, result)
        if pos[2] < 0.0:
            result.status = "failed"
            result.message = f"the bird separated below the ground (z = {pos[2]:.3g} m)"
            return
        drag = None
        if p.drag:
            drag = Drag(p.drag_coefficient, p.bird_diameter, p.air_density, wind=p.wind)
        try:
            flight = fly(pos, vel, mass=p.bird_mass, drag=drag, ground=0.0, gravity=p.gravity)
        except SolverError as exc:
            result.status, result.message = "failed", f"flight: {exc}"
            return
        result.landing_point = flight.landing_point.tolist()
        result.range = float(flight.landing_point[0])
        result.lateral = float(flight.landing_point[1])
        result.time_of_flight = flight.time_of_flight
        result.trajectory = flight.positions.tolist()

    def _fill_energy(
        self, model: Model, rig: Rig, held: RodState, sep: RodState, result: LaunchResult
    ) -> None:
        p = self.params
        e_hold, e_sep = model.energies(held), model.energies(sep)
        stored = result.stored_energy
        elastic_sep = e_sep["stretch"] + e_sep["bend"] + e_sep["twist"]
        v = model.velocities(sep)[rig.pouch]
        bird_ke = 0.5 * p.bird_mass * float(v @ v)
        frame_ke = kinetic_energy(model, sep, rig.frame)
        string_ke = kinetic_energy(model, sep, (rig.string,))
        result.bird_kinetic_energy = bird_ke
        result.structure_kinetic_energy = frame_ke + string_ke
        result.efficiency = bird_ke / stored if stored > 0.0 else 0.0
        held_rods = model.rod_energies(held)  # one pass for both parts
        result.energy = {
            "frame_stored": _rods_total(held_rods, rig.frame),
            "string_stored": _rods_total(held_rods, (rig.string,)),
            "frame_kinetic": frame_ke,
            "string_kinetic": string_ke,
            "elastic_at_release": elastic_sep,
            "gravity_change": e_sep["gravity"] - e_hold["gravity"],
            "balance_error": (e_sep["kinetic"] + elastic_sep + e_sep["gravity"])
            - (stored + e_hold["gravity"]),
            # The seed assumes all of the stored energy ends up in the bird.
            "seed_bird_kinetic": stored,
            "seed_excess": stored - bird_ke,
        }


# ---------------------------------------------------------------------------------- energy split
def elastic_energy(model: Model, state: RodState, rods: tuple[Rod, ...]) -> float:
    """Elastic energy (J) stored in ``rods``, their half-edges' shares of the joints included
    (:meth:`physics.model.Model.rod_energies`)."""
    return _rods_total(model.rod_energies(state), rods)


def _rods_total(rod_energies: np.ndarray, rods: tuple[Rod, ...]) -> float:
    """The sum of ``rod_energies`` (J, one per rod of the network) over ``rods``."""
    return float(rod_energies[[r.index for r in rods]].sum())


def kinetic_energy(model: Model, state: RodState, rods: tuple[Rod, ...]) -> float:
    """Kinetic energy (J) of the rods' own mass: half of every edge's rho A l on each end node,
    and the edges' spin; point masses (the bird) are not included."""
    v = model.velocities(state)
    spin = state.v[model.edge_dofs]
    total = 0.0
    for rod in rods:
        edges = model.rod_edges[rod.index]
        ends = model.edge_nodes[edges]
        mass = rod.material.density * rod.section.area * model.rest_edge_length[edges]
        total += 0.25 * float(mass @ np.sum(v[ends[:, 0]] ** 2 + v[ends[:, 1]] ** 2, axis=1))
        total += 0.5 * float(model.mass[model.edge_dofs[edges]] @ spin[edges] ** 2)
    return total
