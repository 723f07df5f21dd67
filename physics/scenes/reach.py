"""The reachable set of a scene over a box of actions: the targets on the ground it can hit.

Estimated from a grid of launches (:func:`estimate_reach`): the shortest and the longest pull,
each at ``GRID_ANGLES`` angles spread over their range and, with yaw, the same at the largest
yaw. The range is continuous in the action, so every distance between the grid's extremes is
reached by some action in the box; the grid can miss a little of the true extremes. The
environments draw their targets from it and the aiming problem (``agents.base.AimProblem``)
tests targets against the environment's.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from physics.scenes.base import Scene, SceneParams

__all__ = ["GRID_ANGLES", "Reach", "estimate_reach", "fit_target_range", "grid_landings"]

GRID_ANGLES = 4  # angles of the reachability grid, at the shortest and the longest pull

Action = tuple[tuple[str, float], ...]  # (name, value) pairs, SI units


@dataclass(frozen=True)
class Reach:
    """The set targets are drawn from, on the ground (m, rad).

    Attributes:
        downrange: (lo, hi), the interval of downrange distances (m) along +x (of distances
            from the catapult's base, with a bearing).
        bearing: half-angle (rad) of the fan of target directions about the x axis; 0 without
            yaw.
        launches: launches made to estimate it (0 when the interval was given).
        failures: of those, launches that did not complete (left out of the estimate).
    """

    downrange: tuple[float, float]
    bearing: float = 0.0
    launches: int = 0
    failures: int = 0

    @property
    def farthest(self) -> float:
        """Largest distance (m) of a drawn target from the catapult's base."""
        return max(abs(self.downrange[0]), abs(self.downrange[1]))

    def contains(self, target: np.ndarray) -> bool:
        """Whether a target, (x,) or (x, y) in m, lies in the set: without a fan (``bearing``
        0), x within ``downrange`` and y zero; with one, its distance within ``downrange`` and
        its bearing within ``bearing``."""
        point = np.zeros(2)
        point[: len(target)] = target
        lo, hi = self.downrange
        if self.bearing == 0.0:
            return bool(lo <= point[0] <= hi and point[1] == 0.0)
        distance, bearing = math.hypot(*point), abs(math.atan2(point[1], point[0]))
        return lo <= distance <= hi and bearing <= self.bearing

    def __repr__(self) -> str:
        lo, hi = self.downrange
        return (
            f"Reach(downrange=({lo:.4g}, {hi:.4g}) m, bearing={math.degrees(self.bearing):.4g} "
            f"deg, launches={self.launches}, failures={self.failures})"
        )


@functools.cache
def grid_landings(
    scene_class: type[Scene], params: SceneParams, actions: tuple[Action, ...]
) -> tuple[tuple[float, float] | None, ...]:
    """Landing (range, lateral) in m of each launch of ``actions``; None where the launch did
    not complete. Cached in-process per scene class, parameters and actions, so environments
    that share them pay the launches once."""
    scene = scene_class(params)
    landings: list[tuple[float, float] | None] = []
    for action in actions:
        result = scene.launch(**dict(action))
        x, y = result.range, result.lateral
        ok = result.status == "ok"
        landings.append((x, y) if ok and x is not None and y is not None else None)
    return tuple(landings)


def reach_grid(bounds: Mapping[str, tuple[float, float]]) -> tuple[tuple[Action, ...], ...]:
    """The grid's actions without yaw and (with ``"yaw"`` in ``bounds``) at the largest yaw."""
    pulls = bounds["pull"]
    angles = np.linspace(*bounds["angle"], GRID_ANGLES)
    plain = tuple((("pull", pull), ("angle", float(a))) for pull in pulls for a in angles)
    yawed = tuple((*a, ("yaw", bounds["yaw"][1])) for a in plain) if "yaw" in bounds else ()
    return plain, yawed


def estimate_reach(
    scene_class: type[Scene],
    corners: Sequence[SceneParams],
    bounds: Mapping[str, tuple[float, float]],
) -> Reach:
    """The downrange interval and bearing that the grid of every parameter set of ``corners``
    (the nominal scene, or the corners of a randomisation box) reaches.

    The bearing is the narrowest, over the corners and the two pulls, of the widest bearing
    the pull's angles reach: a target is reachable if some angle reaches its bearing (the yaw
    then sweeps the landing through every smaller one), so one steep, short shot that happens
    to land straight does not narrow the fan of the whole box. Raises ValueError if too few
    launches complete, or if the corners share no interval."""
    lateral = "yaw" in bounds
    plain, yawed = reach_grid(bounds)
    lows: list[float] = []
    highs: list[float] = []
    bearings: list[float] = []
    failures = 0
    for params in corners:
        ranges = [p[0] for p in grid_landings(scene_class, params, plain) if p]
        offsets = grid_landings(scene_class, params, yawed)
        completed = [p for p in offsets if p]
        failures += len(plain) + len(yawed) - len(ranges) - len(completed)
        widest = [
            max((math.atan2(abs(p[1]), abs(p[0])) for p in row if p), default=None)
            for row in (offsets[:GRID_ANGLES], offsets[GRID_ANGLES:])
        ]
        if len(ranges) < 2 or (lateral and None in widest):
            raise ValueError(
                f"too few launches of the reachability grid completed ({len(ranges)} of "
                f"{len(plain)} without yaw, {len(completed)} of {len(yawed)} with yaw, "
                f"none at one of the pulls {bounds['pull']} m) for {params}; pass "
                "target_range=(lo, hi) or change the scene"
            )
        lows.append(min(ranges))
        highs.append(max(ranges))
        bearings.extend(w for w in widest if lateral and w is not None)
    lo, hi = max(lows), min(highs)
    if not lo < hi:
        raise ValueError(
            f"the randomised scenes share no range interval ({lows} to {highs} m): use a "
            "smaller randomization_scale"
        )
    n = (len(plain) + len(yawed)) * len(lows)
    return Reach((lo, hi), min(bearings, default=0.0), launches=n, failures=failures)


def fit_target_range(
    scene_class: type[Scene],
    params: SceneParams,
    bounds: Mapping[str, tuple[float, float]],
    target_range: tuple[float, float],
) -> int:
    """Check a given downrange interval (m) against the box: it must overlap the downrange
    interval of the scene's grid without yaw (the launches :func:`estimate_reach` makes,
    cached alike) and lie within that interval widened by its own length on each side
    (ValueError otherwise). Returns the number of the grid's launches that completed: with
    fewer than 2 the interval is not checked."""
    lo, hi = target_range
    ranges = [p[0] for p in grid_landings(scene_class, params, reach_grid(bounds)[0]) if p]
    if len(ranges) < 2:
        return len(ranges)
    near, far = min(ranges), max(ranges)
    span = far - near
    if lo < far and hi > near and lo >= near - span and hi <= far + span:
        return len(ranges)
    raise ValueError(
        f"target_range ({lo:g}, {hi:g}) m does not fit the action box, whose grid of "
        f"launches lands from {near:.3g} to {far:.3g} m: give an interval that overlaps "
        f"that one and lies within {near - span:.3g} to {far + span:.3g} m"
    )
