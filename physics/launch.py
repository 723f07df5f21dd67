"""The record of one launch, shared by every scene: plain, serialisable, in SI units, and the
errors of a launch that has no landing point (:class:`LaunchError`) or no derivative there
(:class:`NotDifferentiableError`).

Angles are reported in degrees (a user-facing edge); everything else is SI.
"""

from __future__ import annotations

import json
from collections.abc import Iterator
from dataclasses import asdict, dataclass, field

import numpy as np

from physics.errors import SolverError


@dataclass
class LaunchResult:
    """What a launch computed.

    Attributes:
        scene: scene name ("beam", "y").
        status: "ok"; "no_release" when the bird never separated within the time limit;
            "failed" when a solve failed (see ``message``).
        range: downrange distance (m) on the ground from the catapult's base to the landing point.
        lateral: sideways offset (m) of the landing point (y).
        landing_point: [x, y, z] (m).
        release_time: time from letting go to separation (s).
        release_position, release_velocity: of the bird at separation ([x, y, z] m, m/s).
        launch_angle: angle of the bird's velocity above the horizontal at separation (deg).
        release_angle: scene-specific angle at separation (deg), e.g. the beam's last edge.
        time_of_flight: s.
        stored_energy: elastic energy at the hold (J).
        bird_kinetic_energy: at separation (J).
        structure_kinetic_energy: of the rods at separation (J).
        efficiency: bird kinetic energy / stored energy.
        energy: further energy terms (J) by name, e.g. the frame / string split.
        pull_force: force that holds the pull (N).
        warnings: conditions worth knowing (e.g. yield exceeded).
        message: details of a failure.
        wall_time: s.
        solver: statistics (steps, Newton iterations, rejected steps).
        trajectory: sampled flight path [[x, y, z], ...] (m); left out of JSON unless asked.
    """

    scene: str
    status: str
    range: float | None = None
    lateral: float | None = None
    landing_point: list[float] | None = None
    release_time: float | None = None
    release_position: list[float] | None = None
    release_velocity: list[float] | None = None
    launch_angle: float | None = None
    release_angle: float | None = None
    time_of_flight: float | None = None
    stored_energy: float | None = None
    bird_kinetic_energy: float | None = None
    structure_kinetic_energy: float | None = None
    efficiency: float | None = None
    energy: dict[str, float] = field(default_factory=dict)
    pull_force: float | None = None
    warnings: list[str] = field(default_factory=list)
    message: str = ""
    wall_time: float = 0.0
    solver: dict[str, float] = field(default_factory=dict)
    trajectory: list[list[float]] = field(default_factory=list)

    def __repr__(self) -> str:
        """The headline numbers with their units (``to_dict`` has every field)."""
        parts = [f"scene={self.scene!r}", f"status={self.status!r}"]
        if self.range is not None:
            parts.append(f"range={self.range:.4g} m, lateral={self.lateral:.4g} m")
        if self.release_velocity is not None:
            speed = float(np.linalg.norm(self.release_velocity))
            parts.append(f"release_speed={speed:.4g} m/s, launch_angle={self.launch_angle:.4g} deg")
        if self.stored_energy is not None:
            parts.append(f"stored_energy={self.stored_energy:.4g} J")
        if self.efficiency is not None:
            parts.append(f"efficiency={self.efficiency:.3g}")
        if self.message:
            parts.append(f"message={self.message!r}")
        if self.warnings:
            parts.append(f"warnings={len(self.warnings)}")
        return f"LaunchResult({', '.join(parts)})"

    def to_dict(self, trajectory: bool = False) -> dict:
        """Plain Python types only (floats, lists, dicts)."""
        out = {k: _plain(v) for k, v in asdict(self).items()}
        if not trajectory:
            out.pop("trajectory")
        return out

    def to_json(self, trajectory: bool = False, **kwargs) -> str:
        return json.dumps(self.to_dict(trajectory), **kwargs)

    @classmethod
    def from_dict(cls, data: dict) -> LaunchResult:
        return cls(**data)

    def numbers(self) -> list[float]:
        """Every number in the record, the trajectory included (to check that all are finite)."""
        return list(numbers_in(self.to_dict(trajectory=True)))


def numbers_in(value) -> Iterator[float]:
    """Every int or float (not bool) in a nest of dicts and lists, as floats."""
    if isinstance(value, dict):
        for v in value.values():
            yield from numbers_in(v)
    elif isinstance(value, list):
        for v in value:
            yield from numbers_in(v)
    elif isinstance(value, int | float) and not isinstance(value, bool):
        yield float(value)


def _plain(value):
    if isinstance(value, np.ndarray):
        return [_plain(v) for v in value.tolist()]
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    if isinstance(value, dict):
        return {k: _plain(v) for k, v in value.items()}
    if isinstance(value, (np.floating, np.integer)):
        return value.item()
    return value


class LaunchError(SolverError):
    """A launch did not complete (the bird never left, or a solve failed), so it has no landing
    point to differentiate.

    Attributes:
        result: the launch's :class:`LaunchResult` (``status``, ``message``).
    """

    def __init__(self, message: str, result: LaunchResult):
        super().__init__(message)
        self.result = result


class NotDifferentiableError(SolverError):
    """A launch completed, but its landing point has no derivative at this action (the
    separation force touches zero without crossing it, or the bird leaves at rest).

    Attributes:
        result: the completed launch's :class:`LaunchResult` (its landing point is valid).
    """

    def __init__(self, message: str, result: LaunchResult):
        super().__init__(message)
        self.result = result
