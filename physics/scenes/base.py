"""What every catapult scene provides: the :class:`Scene` protocol, the numerics its parameters
share (:class:`SceneParams`), and the registry of scenes by name.

A new catapult is one module: a frozen dataclass of its parameters derived from
:class:`SceneParams` (its geometry, materials and bird, SI units, validated in
``__post_init__`` after ``super().__post_init__()``), and a scene class with the attributes and
methods of :class:`Scene`, passed to :func:`register_scene` (``physics/scenes/__init__.py``
registers the built-in ones). The environments' base (``catapult_env.base.CatapultEnv``), the
aiming problem (``agents.base.AimProblem``) and the sweeps (``studies.sweep``) need nothing
else of it.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, fields, replace
from typing import Any, ClassVar, Protocol, Self

from physics.dynamics import STEPPERS, Event
from physics.launch import LaunchResult
from physics.model import STANDARD_GRAVITY, Model
from physics.newton import DEFAULT_NEWTON, NewtonOptions
from physics.scenes.sensitivity import ReleaseLinearization
from physics.state import RodState
from physics.validation import check_int_at_least, check_nonnegative, check_positive

__all__ = [
    "SCENES",
    "Launch",
    "Observer",
    "Scene",
    "SceneParams",
    "get_scene",
    "register_scene",
]

# Called when the bird's carrier is let go, with the release's linearisation (for the forward
# sensitivities of physics.scenes.sensitivity): returns the release's ``on_step`` callback for
# :func:`physics.dynamics.integrate` (or None).
Observer = Callable[[ReleaseLinearization], Callable | None]


@dataclass(frozen=True, kw_only=True)
class SceneParams:
    """The numerics and flight settings every scene's parameters share (SI units).

    Scenes derive their parameters from this class and may give a field another default with
    ``field(default=..., kw_only=True)`` (these fields are keyword-only, after the scene's own).

    Attributes:
        gravity: m/s^2.
        drag: quadratic air drag in flight; drag_coefficient, air_density (kg/m^3).
        scheme: time integrator of the release, a key of ``physics.dynamics.STEPPERS``.
        dt: time step (s) of the release (the first one with adaptive steps).
        max_time: longest release simulated before reporting "no_release" (s).
        pull_increments: load steps of the static pull.
        newton_rtol, newton_xtol: Newton tolerances of the pull and of every time step
            (relative residual and relative correction, ``physics.newton.NewtonOptions``).
        adaptive_tolerance: None (fixed steps of ``dt``) or the local position error (m) per
            step that adaptive time steps keep to, starting from ``dt``
            (``physics.dynamics.integrate``'s ``error_tolerance``; second-order schemes).

    Class attributes (set by each scene):
        scene_name: the scene's name, for error messages.
        fidelities: the fidelity levels :meth:`with_fidelity` accepts, ``"full"`` first.
        coarse_dt_factor: how many times longer the ``"coarse"`` level's time step is.
        adaptive_error: the ``"adaptive"`` level's local error per step (m).
    """

    scene_name: ClassVar[str] = "scene"
    fidelities: ClassVar[tuple[str, ...]] = ("full", "coarse", "adaptive")
    coarse_dt_factor: ClassVar[float] = 2.0
    adaptive_error: ClassVar[float] = 1e-4

    gravity: float = STANDARD_GRAVITY
    drag: bool = False
    drag_coefficient: float = 0.47
    air_density: float = 1.225
    scheme: str = "implicit_midpoint"
    dt: float = 1e-3
    max_time: float = 1.0
    pull_increments: int = 5
    newton_rtol: float = DEFAULT_NEWTON.rtol
    newton_xtol: float = DEFAULT_NEWTON.xtol
    adaptive_tolerance: float | None = None

    def __post_init__(self) -> None:
        for name in ("gravity", "dt", "max_time", "newton_rtol", "newton_xtol"):
            check_positive(name, getattr(self, name))
        for name in ("drag_coefficient", "air_density"):
            check_nonnegative(name, getattr(self, name))
        if not isinstance(self.drag, bool):
            raise ValueError(f"drag must be True or False, got {self.drag!r}")
        if self.scheme not in STEPPERS:
            raise ValueError(f"scheme must be one of {sorted(STEPPERS)}, got {self.scheme!r}")
        check_int_at_least("pull_increments", self.pull_increments, 1)
        if self.adaptive_tolerance is not None:
            check_positive("adaptive_tolerance", self.adaptive_tolerance)
            if STEPPERS[self.scheme].order < 2:
                second_order = sorted(k for k, s in STEPPERS.items() if s.order >= 2)
                raise ValueError(
                    f"adaptive_tolerance needs scheme {' or '.join(second_order)} (second "
                    f"order), got {self.scheme!r}"
                )

    @property
    def newton(self) -> NewtonOptions:
        """The Newton tolerances as solver options."""
        return replace(DEFAULT_NEWTON, rtol=self.newton_rtol, xtol=self.newton_xtol)

    def with_values(self, **changes: Any) -> Self:
        """A copy with some fields changed (validated); unknown names are rejected."""
        valid = sorted(f.name for f in fields(self))
        unknown = set(changes) - set(valid)
        if unknown:
            raise ValueError(
                f"unknown {self.scene_name} parameter(s) {sorted(unknown)}; valid: {valid}"
            )
        return replace(self, **changes)

    def with_fidelity(self, level: str) -> Self:
        """These parameters at a fidelity level (a cheaper model of the same launch):
        ``"full"`` as given; ``"coarse"`` with a time step ``coarse_dt_factor`` times longer;
        ``"adaptive"`` with adaptive time steps from ``dt`` keeping a local error of
        ``adaptive_error`` (m; the scheme must be second order). Scenes with levels of their
        own override this and hand the shared ones on to it."""
        if level == "full":
            return self
        if level == "coarse":
            return self.with_values(dt=self.coarse_dt_factor * self.dt)
        if level == "adaptive":
            return self.with_values(adaptive_tolerance=self.adaptive_error)
        raise ValueError(f"fidelity must be one of {list(self.fidelities)}, got {level!r}")


class Launch(Protocol):
    """What :meth:`Scene.simulate` returns: the result and the states to draw."""

    result: LaunchResult
    model: Model
    hold: RodState
    release: RodState | None  # the state at separation; None if the bird did not leave
    release_path: list[RodState]


class Scene(Protocol):
    """A catapult: a geometry, a pull, a release and a flight, as one ``launch``.

    Class attributes:
        name: the scene's name in the registry, the CLI and the sweeps (``"beam"``, ``"y"``).
        params_type: its parameters' class, a :class:`SceneParams`.
        presets: named parameter sets; ``default_preset`` is one of their keys.
        action_units: the action components, in the order of ``launch``'s arguments, with the
            unit of each (``"m"`` or ``"rad"``); the first two are ``pull`` and ``angle``.
        default_action: a value for each component (SI units), e.g. the paper's action.
        fidelities: the levels of ``params.with_fidelity``, ``"full"`` first.
    """

    name: ClassVar[str]
    params_type: ClassVar[type[SceneParams]]
    presets: ClassVar[Mapping[str, SceneParams]]
    default_preset: ClassVar[str]
    action_units: ClassVar[Mapping[str, str]]
    default_action: ClassVar[Mapping[str, float]]
    fidelities: ClassVar[tuple[str, ...]]

    params: Any  # the scene's params_type

    def __init__(self, params: Any = None) -> None: ...

    def action_bounds(self) -> dict[str, tuple[float, float]]:
        """The range of each action component (SI units) that ``launch`` accepts."""
        ...

    def check_action(self, pull: float, angle: float) -> None:
        """Raise ValueError, naming the component and its range, for an action ``launch``
        refuses (further components by keyword, as ``launch`` takes them)."""
        ...

    def launch(self, pull: float, angle: float) -> LaunchResult:
        """One launch: ``pull`` (m) at ``angle`` (rad), further components by keyword."""
        ...

    def simulate(self, pull: float, angle: float, *, observer: Observer | None = None) -> Launch:
        """As ``launch``, keeping the model and states; ``observer`` (see :data:`Observer`)
        is called when the bird's carrier is let go."""
        ...

    def separation_event(self, model: Model, node: int) -> Event:
        """The terminal event of the release: the carrier's push on the bird at ``node`` (N)
        falls through zero."""
        ...


SCENES: dict[str, type[Scene]] = {}


def register_scene(scene: type[Scene]) -> type[Scene]:
    """Add a scene class to :data:`SCENES` under its ``name`` (usable as a class decorator);
    a name taken by another class raises ValueError."""
    taken = SCENES.get(scene.name)
    if taken is not None and taken is not scene:
        raise ValueError(f"scene name {scene.name!r} is taken by {taken.__qualname__}")
    SCENES[scene.name] = scene
    return scene


def get_scene(name: str) -> type[Scene]:
    """The registered scene class of ``name``; ValueError listing the names otherwise."""
    if name not in SCENES:
        raise ValueError(f"scene must be one of {sorted(SCENES)}, got {name!r}")
    return SCENES[name]
