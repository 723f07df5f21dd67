"""A third catapult in one file, as a new scene would be written: a short springboard, built on
the beam catapult's mechanics with its own parameters, presets and action default. It is
registered on import, so that sweep workers that unpickle its parameters know it by name."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field, fields
from typing import ClassVar

from physics.dynamics import Event
from physics.launch import LaunchResult
from physics.model import Model
from physics.scenes.base import Observer, SceneParams, register_scene
from physics.scenes.beam import BeamCatapult, BeamLaunch, BeamParams
from physics.validation import check_int_at_least, check_positive


@dataclass(frozen=True)
class SpringboardParams(SceneParams):
    """A short, thin steel strip with a light bird (SI units)."""

    scene_name: ClassVar[str] = "springboard"

    length: float = 0.5
    thickness: float = 0.003
    bird_mass: float = 0.005
    n_nodes: int = 15
    dt: float = field(default=5e-4, kw_only=True)

    def __post_init__(self) -> None:
        super().__post_init__()
        for name in ("length", "thickness", "bird_mass"):
            check_positive(name, getattr(self, name))
        check_int_at_least("n_nodes", self.n_nodes, 3)

    def beam(self) -> BeamParams:
        """The beam catapult's parameters of this springboard, with the same numerics."""
        numerics = {f.name: getattr(self, f.name) for f in fields(SceneParams)}
        return BeamParams(
            length=self.length,
            thickness=self.thickness,
            bird_mass=self.bird_mass,
            n_nodes=self.n_nodes,
            **numerics,
        )


class Springboard:
    """The springboard scene: ``launch(pull, angle)`` -> :class:`LaunchResult`."""

    name: ClassVar[str] = "springboard"
    params_type: ClassVar[type[SceneParams]] = SpringboardParams
    presets: ClassVar[Mapping[str, SceneParams]] = {
        "default": SpringboardParams(),
        "long": SpringboardParams(length=0.7),
    }
    default_preset: ClassVar[str] = "default"
    action_units: ClassVar[Mapping[str, str]] = {"pull": "m", "angle": "rad"}
    default_action: ClassVar[Mapping[str, float]] = {"pull": 0.1, "angle": 0.3}
    fidelities: ClassVar[tuple[str, ...]] = SpringboardParams.fidelities

    def __init__(self, params: SpringboardParams | None = None) -> None:
        self.params = params or SpringboardParams()
        self._beam = BeamCatapult(self.params.beam())

    def action_bounds(self) -> dict[str, tuple[float, float]]:
        return self._beam.action_bounds()

    def check_action(self, pull: float, angle: float) -> None:
        self._beam.check_action(pull, angle)

    def launch(self, pull: float, angle: float) -> LaunchResult:
        return self.simulate(pull, angle).result

    def simulate(
        self, pull: float, angle: float, *, observer: Observer | None = None
    ) -> BeamLaunch:
        launch = self._beam.simulate(pull, angle, observer=observer)
        launch.result.scene = self.name
        return launch

    def separation_event(self, model: Model, node: int) -> Event:
        return self._beam.separation_event(model, node)


register_scene(Springboard)
