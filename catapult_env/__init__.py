"""Gymnasium environments for the elastic catapults: aim one launch at a target on the ground.

``import catapult_env`` registers two environments, each with a native vector environment as its
``vector_entry_point``:

* ``YCatapult-v0``: :class:`catapult_env.ycatapult_env.YCatapultEnv`, the Y catapult
  (``physics/scenes/ycatapult.py``); :class:`catapult_env.vector.YCatapultVectorEnv`;
* ``BeamCatapult-v0``: :class:`catapult_env.beam_env.BeamCatapultEnv`, the beam catapult
  (``physics/scenes/beam.py``); :class:`catapult_env.vector.BeamCatapultVectorEnv`.

Gymnasium 1.x no longer loads plugin entry points, so installing this package does not register
the environments: ``import catapult_env`` first, or name the module in the id,
``gymnasium.make("catapult_env:YCatapult-v0")``, which imports it. Use the prefixed id where a
fresh interpreter builds the environment, e.g. stable-baselines3's ``SubprocVecEnv`` (its
``forkserver`` workers have not imported the package)::

    import gymnasium as gym

    env = gym.make("catapult_env:YCatapult-v0", render_mode="rgb_array")
    obs, info = env.reset(seed=0)
    obs, reward, terminated, truncated, info = env.step(env.action_space.sample())

``gymnasium.make_vec("catapult_env:YCatapult-v0", num_envs=N)`` builds the ids' native vector
environment (:mod:`catapult_env.vector`): the N launches of a step in parallel worker processes
of one thread each, with same-step autoreset. With other subprocess environments (Gymnasium's
``AsyncVectorEnv``, stable-baselines3's ``SubprocVecEnv``), set ``OPENBLAS_NUM_THREADS=1`` (and
``OMP_NUM_THREADS=1``) before numpy is imported: the solves are small, and BLAS threads in every
process oversubscribe the cores (``python -m benchmarks.vector_env`` compares them).

Both environments are built on :class:`CatapultEnv`, which holds what they share: one-step
episodes, the affine action map, the reachable set of targets, rewards, domain randomisation,
infos and rendering.
"""

from __future__ import annotations

import functools
import itertools
import math
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, ClassVar

import numpy as np

from physics.errors import SolverError
from physics.extras import requires_extra
from physics.launch import LaunchResult
from physics.launch_map import LaunchMap
from physics.validation import (
    check_finite_array,
    check_int_at_least,
    check_positive,
    check_range,
)

with requires_extra("env"):
    import gymnasium as gym
    from gymnasium import spaces

__all__ = [
    "LAUNCH_MAP",
    "REWARD_TYPES",
    "CatapultEnv",
    "BareLaunch",
    "Reach",
    "cached_launch_map",
    "grid_landings",
    "pull_bounds",
]

LAUNCH_MAP = "launch_map"  # the fidelity that interpolates a map of full launches
REWARD_TYPES = ("distance", "shaped")
GRID_ANGLES = 4  # pull angles of the reachability grid, at the shortest and the longest pull
TARGET_LIMIT = 5.0  # largest |normalised target| accepted in options (observation bound)
FAILURE_MARGIN = 10.0  # m beyond the farthest target: the miss scale of the distance reward
SHAPED_FAILURE_REWARD = -1.0  # below every completed launch's shaped reward, which is > 0
HIT_FRACTION = 0.02  # default hit radius, as a fraction of the target interval's length
FIGURE_SIZE = (9.6, 3.6)  # inches; at FIGURE_DPI the frame is 768 x 288 pixels
FIGURE_DPI = 80

gym.register(
    id="YCatapult-v0",
    entry_point="catapult_env.ycatapult_env:YCatapultEnv",
    vector_entry_point="catapult_env.vector:YCatapultVectorEnv",
)
gym.register(
    id="BeamCatapult-v0",
    entry_point="catapult_env.beam_env:BeamCatapultEnv",
    vector_entry_point="catapult_env.vector:BeamCatapultVectorEnv",
)


@dataclass(frozen=True)
class Reach:
    """The set targets are drawn from, on the ground (m, rad).

    Attributes:
        downrange: (lo, hi), the interval of downrange distances (m) along +x.
        bearing: half-angle (rad) of the fan of target directions about the x axis; 0 without
            yaw.
        launches: launches made to estimate it (0 when ``target_range`` was given).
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

    def __repr__(self) -> str:
        lo, hi = self.downrange
        return (
            f"Reach(downrange=({lo:.4g}, {hi:.4g}) m, bearing={math.degrees(self.bearing):.4g} "
            f"deg, launches={self.launches}, failures={self.failures})"
        )


@functools.cache
def grid_landings(
    scene_class: type, params: Any, actions: tuple[tuple[tuple[str, float], ...], ...]
) -> tuple[tuple[float, float] | None, ...]:
    """Landing (range, lateral) in m of each launch of ``actions`` (each a tuple of (name,
    value) pairs, SI units); None where the launch did not complete. Cached in-process per scene
    class, parameters and actions, so environments that share them pay the launches once."""
    scene = scene_class(params)
    landings: list[tuple[float, float] | None] = []
    for action in actions:
        result = scene.launch(**dict(action))
        landings.append((result.range, result.lateral) if result.status == "ok" else None)
    return tuple(landings)


@functools.cache
def cached_launch_map(
    scene_class: type,
    params: Any,
    bounds: tuple[tuple[str, tuple[float, float]], ...],
    points: int,
    path: str | None,
) -> LaunchMap:
    """A :class:`~physics.launch_map.LaunchMap` of full launches of the scene over ``bounds``
    ((name, (lo, hi)) pairs, SI units), ``points`` nodes per component. With ``path`` (an npz
    file), the build checkpoints there: a complete map of the same scene, box and grid is read
    back without launching, a partial one is resumed, and another raises ValueError. Cached
    in-process, so environments that share the scene and box pay the build once."""
    return LaunchMap.build(scene_class(params), dict(bounds), points, checkpoint=path)


@dataclass
class BareLaunch:
    """A launch known by its result only, with no structure to draw: the launch map's answer,
    or a launch whose solver raised."""

    result: LaunchResult


class CatapultEnv(gym.Env[np.ndarray, np.ndarray]):
    """A one-step episode: a target on the ground, one launch, the miss distance.

    Subclasses name the scene (``scene_class``, ``presets``, ``randomized``) and the physical
    ranges of the action components (``bounds``, keyed by the scene's ``simulate`` arguments).
    The docstrings of :class:`~catapult_env.ycatapult_env.YCatapultEnv` and
    :class:`~catapult_env.beam_env.BeamCatapultEnv` describe the spaces, rewards and arguments.
    ``fidelities`` and ``with_fidelity`` name the scene's fidelity levels and apply one to the
    scene's parameters (``docs/accuracy.md``); ``"launch_map"`` is added to them here.
    """

    metadata: ClassVar[dict[str, Any]] = {"render_modes": ["rgb_array", "human"], "render_fps": 4}
    scene_class: ClassVar[type]
    presets: ClassVar[Mapping[str, Any]]
    randomized: ClassVar[tuple[str, ...]]  # scene parameters varied by domain randomisation
    fidelities: ClassVar[tuple[str, ...]]  # the scene's levels, "full" first
    with_fidelity: ClassVar[Any]  # (params, level) -> params

    def __init__(
        self,
        *,
        params: Any,
        bounds: Mapping[str, tuple[float, float]],
        render_mode: str | None,
        target_range: tuple[float, float] | None,
        reward_type: str,
        hit_radius: float | None,
        domain_randomization: bool,
        randomization_scale: float,
        fidelity: str,
        launch_map_points: int,
        launch_map_file: str | None,
    ) -> None:
        _check_choice("render_mode", render_mode, (None, *self.metadata["render_modes"]))
        _check_choice("reward_type", reward_type, REWARD_TYPES)
        _check_choice("fidelity", fidelity, (*self.fidelities, LAUNCH_MAP))
        if not isinstance(domain_randomization, bool):
            raise ValueError(
                f"domain_randomization must be True or False, got {domain_randomization!r}"
            )
        if fidelity == LAUNCH_MAP and domain_randomization:
            raise ValueError(
                "fidelity='launch_map' interpolates over the actions of one scene: it cannot "
                "follow domain_randomization; use another fidelity or domain_randomization=False"
            )
        self.render_mode = render_mode
        self.reward_type = reward_type
        self.fidelity = fidelity
        if fidelity != LAUNCH_MAP:
            params = type(self).with_fidelity(params, fidelity)
        self.params = params
        self.bounds = dict(bounds)
        self.domain_randomization = domain_randomization
        self.randomization_scale = check_range(
            "randomization_scale",
            randomization_scale,
            0.0,
            1.0,
            lo_inclusive=False,
            hi_inclusive=False,
        )
        self.nominal = {name: float(getattr(params, name)) for name in self.randomized}
        self.reachable = self._reach(target_range)
        lo, hi = self.reachable.downrange
        default_radius = HIT_FRACTION * (hi - lo)
        self.hit_radius = (
            default_radius if hit_radius is None else check_positive("hit_radius", hit_radius)
        )
        self.action_space = spaces.Box(-1.0, 1.0, shape=(len(self.bounds),), dtype=np.float32)
        n_target = 2 if self.lateral else 1
        n_params = len(self.randomized) if domain_randomization else 0
        high = np.array([TARGET_LIMIT] * n_target + [1.0] * n_params, dtype=np.float32)
        self.observation_space = spaces.Box(-high, high, dtype=np.float32)
        self._scene = self.scene_class(params)
        self.launch_map: LaunchMap | None = None
        if fidelity == LAUNCH_MAP:
            points = check_int_at_least("launch_map_points", launch_map_points, 4)
            self.launch_map = cached_launch_map(
                self.scene_class,
                params,
                tuple(self.bounds.items()),
                points,
                _launch_map_path(launch_map_file),
            )
        self._factors = np.ones(len(self.randomized))
        self._target: np.ndarray | None = None
        self._launch: Any = None
        self._miss: float | None = None
        self._figure: Any = None

    @classmethod
    def scene_params(
        cls, preset: str, overrides: Mapping[str, Any] | None, drag: bool | None
    ) -> Any:
        """The preset's parameters with ``overrides`` (validated by the scene) and ``drag``
        (None keeps the preset's)."""
        _check_choice("preset", preset, list(cls.presets))
        if overrides is not None and not isinstance(overrides, Mapping):
            raise ValueError(
                f"overrides must be a dict of scene parameters by name, e.g. "
                f"{{'bird_mass': 0.05}}, got {type(overrides).__name__} {overrides!r}"
            )
        params = cls.presets[preset].with_values(**dict(overrides or {}))
        if drag is None:
            return params
        if not isinstance(drag, bool):
            raise ValueError(f"drag must be True, False or None, got {drag!r}")
        return params.with_values(drag=drag)

    # ------------------------------------------------------------------ the reachable set
    @property
    def lateral(self) -> bool:
        """Whether targets (and the observation) have a lateral offset: yaw is an action."""
        return "yaw" in self.bounds

    def _reach(self, target_range: tuple[float, float] | None) -> Reach:
        """The given interval (checked), or the grid estimate (see the subclasses'
        docstrings)."""
        if target_range is None:
            return self._estimate_reach()
        lo, hi = (float(v) for v in check_finite_array("target_range", target_range, (2,)))
        if not lo < hi:
            raise ValueError(f"target_range must be (lo, hi) with lo < hi, got {target_range}")
        self._check_target_range(lo, hi)
        return Reach((lo, hi), bearing=self.bounds.get("yaw", (0.0, 0.0))[1])

    def _grid(self) -> tuple[tuple, tuple]:
        """The reachability grid's actions, without and (with yaw) at the largest yaw."""
        pulls = self.bounds["pull"]
        angles = np.linspace(*self.bounds["angle"], GRID_ANGLES)
        plain = tuple((("pull", pull), ("angle", float(a))) for pull in pulls for a in angles)
        yawed = tuple((*a, ("yaw", self.bounds["yaw"][1])) for a in plain) if self.lateral else ()
        return plain, yawed

    def _check_target_range(self, lo: float, hi: float) -> None:
        """Refuse a target interval that no launch of the box comes near: it must overlap the
        downrange interval of the nominal scene's grid without yaw (the launches the estimate
        makes, cached alike) and lie within that interval widened by its own length on each
        side. Where too few of those launches complete, the interval is taken as given."""
        ranges = [p[0] for p in grid_landings(self.scene_class, self.params, self._grid()[0]) if p]
        if len(ranges) < 2:
            gym.logger.warn(
                f"target_range ({lo:g}, {hi:g}) m taken as given: too few launches of the "
                f"reachability grid completed ({len(ranges)}) to check it"
            )
            return
        near, far = min(ranges), max(ranges)
        span = far - near
        if lo < far and hi > near and lo >= near - span and hi <= far + span:
            return
        raise ValueError(
            f"target_range ({lo:g}, {hi:g}) m does not fit the action box, whose grid of "
            f"launches lands from {near:.3g} to {far:.3g} m: give an interval that overlaps "
            f"that one and lies within {near - span:.3g} to {far + span:.3g} m"
        )

    def _estimate_reach(self) -> Reach:
        """Launch a grid (the shortest and longest pull, each at ``GRID_ANGLES`` pull angles
        spread over their range; with yaw, the same at the largest yaw) for each corner of the
        randomisation box (the nominal scene alone without randomisation) and keep the
        downrange interval and bearing that every corner reaches.

        The bearing is the narrowest, over the corners and the two pulls, of the widest bearing
        the pull's angles reach: a target is reachable if some angle reaches its bearing (the
        yaw then sweeps the landing through every smaller one), so one steep, short shot that
        happens to land straight does not narrow the fan of the whole box."""
        pulls = self.bounds["pull"]
        plain, yawed = self._grid()
        lows, highs, bearings, failures = [], [], [], 0
        for params in self._corner_params():
            ranges = [p[0] for p in grid_landings(self.scene_class, params, plain) if p]
            offsets = grid_landings(self.scene_class, params, yawed)
            completed = [p for p in offsets if p]
            failures += len(plain) + len(yawed) - len(ranges) - len(completed)
            widest = [
                max((math.atan2(abs(p[1]), abs(p[0])) for p in row if p), default=None)
                for row in (offsets[:GRID_ANGLES], offsets[GRID_ANGLES:])
            ]
            if len(ranges) < 2 or (self.lateral and None in widest):
                raise ValueError(
                    f"too few launches of the reachability grid completed ({len(ranges)} of "
                    f"{len(plain)} without yaw, {len(completed)} of {len(yawed)} with yaw, "
                    f"none at one of the pulls {pulls} m) for {params}; pass "
                    "target_range=(lo, hi) or change the scene"
                )
            lows.append(min(ranges))
            highs.append(max(ranges))
            bearings.extend(widest if self.lateral else [])
        lo, hi = max(lows), min(highs)
        if not lo < hi:
            raise ValueError(
                f"the randomised scenes share no range interval ({lows} to {highs} m): use a "
                "smaller randomization_scale"
            )
        n = (len(plain) + len(yawed)) * len(lows)
        return Reach((lo, hi), min(bearings, default=0.0), launches=n, failures=failures)

    def _corner_params(self) -> list[Any]:
        """The nominal scene, or the corners of the randomisation box."""
        if not self.domain_randomization:
            return [self.params]
        s = self.randomization_scale
        corners = itertools.product((1.0 - s, 1.0 + s), repeat=len(self.randomized))
        return [self._scaled_params(np.array(c)) for c in corners]

    def _scaled_params(self, factors: np.ndarray) -> Any:
        values = {
            n: self.nominal[n] * float(f) for n, f in zip(self.randomized, factors, strict=True)
        }
        return self.params.with_values(**values)

    # ------------------------------------------------------------------ the Gymnasium API
    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """Draw the scene (with randomisation) and a target; ``options={"target": x}`` or
        ``{"target": (x, y)}`` (m) fixes the target instead."""
        super().reset(seed=seed)
        options = dict(options or {})
        unknown = set(options) - {"target"}
        if unknown:
            raise ValueError(f"unknown reset option(s) {sorted(unknown)}; valid: ['target']")
        if self.domain_randomization:
            s = self.randomization_scale
            self._factors = self.np_random.uniform(1.0 - s, 1.0 + s, len(self.randomized))
            self._scene = self.scene_class(self._scaled_params(self._factors))
        target = options.get("target")
        self._target = self._draw_target() if target is None else self._given_target(target)
        self._launch, self._miss = None, None
        if self.render_mode == "human":
            self.render()
        return self._observation(), {"target": self._target.copy(), **self._params_info()}

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        """Launch with ``action`` (clipped to [-1, 1]; NaN or inf raise ValueError)."""
        if self._target is None:
            raise gym.error.ResetNeeded("call reset() before step()")
        raw = check_finite_array("action", action, self.action_space.shape)
        was_clipped = bool(np.any(np.abs(raw) > 1.0))  # in the caller's precision
        clipped = np.clip(raw, -1.0, 1.0).astype(np.float32)
        physical = self.physical_action(clipped)
        self._launch = self._simulate(physical)
        result = self._launch.result
        miss = None
        if result.status == "ok":
            miss = math.dist(result.landing_point[:2], self._target)
        self._miss = miss
        info = self._step_info(result, clipped, was_clipped, physical, miss)
        if self.render_mode == "human":
            self.render()
        return self._observation(), self.reward(miss), True, False, info

    def _simulate(self, physical: dict[str, float]) -> Any:
        """The scene's launch, or the launch map's landing point with ``"launch_map"``; where
        the map's spline leans on a failed launch, the launch counts as failed. A numerical
        failure the scene raises instead of reporting is a failed launch too, so ``step``
        never raises for one."""
        if self.launch_map is None:
            try:
                return self._scene.simulate(**physical)
            except SolverError as exc:
                message = f"{type(exc).__name__}: {exc}"
                return BareLaunch(LaunchResult(self._scene.name, "failed", message=message))
        action = np.array([physical[name] for name in self.launch_map.names])
        x, y = (float(v) for v in self.launch_map.landing(action))
        result = LaunchResult(
            scene=self._scene.name, status="ok", range=x, lateral=y, landing_point=[x, y, 0.0]
        )
        if not bool(self.launch_map.trusted(action)):
            result.status = "failed"
            result.message = "the launch map interpolates a failed launch near this action"
        return BareLaunch(result)

    def physical_action(self, action: np.ndarray) -> dict[str, float]:
        """The affine map of each action component from [-1, 1] onto its physical range
        (``lo + (a + 1) (hi - lo) / 2``; m for the pull, rad for angles)."""
        return {
            name: lo + 0.5 * (float(a) + 1.0) * (hi - lo)
            for a, (name, (lo, hi)) in zip(action, self.bounds.items(), strict=True)
        }

    def normalised_action(self, **physical: float) -> np.ndarray:
        """The inverse of :meth:`physical_action`: the action (float32) of physical values
        given by name (m, rad), e.g. from an inverse solver; values outside their ranges map
        outside [-1, 1]."""
        unknown = set(physical) ^ set(self.bounds)
        if unknown:
            raise ValueError(f"need exactly the values {list(self.bounds)}, got {list(physical)}")
        return np.array(
            [2.0 * (physical[n] - lo) / (hi - lo) - 1.0 for n, (lo, hi) in self.bounds.items()],
            dtype=np.float32,
        )

    # ------------------------------------------------------------------ targets, rewards
    def _draw_target(self) -> np.ndarray:
        """A downrange distance uniform in the interval, turned about the base by a bearing
        uniform in the fan when yaw is an action (m)."""
        distance = self.np_random.uniform(*self.reachable.downrange)
        if not self.lateral:
            return np.array([distance, 0.0])
        bearing = self.np_random.uniform(-self.reachable.bearing, self.reachable.bearing)
        return distance * np.array([math.cos(bearing), math.sin(bearing)])

    def _given_target(self, target: Any) -> np.ndarray:
        # atleast_1d: the validator does not see a NaN in a 0-d array.
        point = check_finite_array("target", np.atleast_1d(target)).reshape(-1)
        if point.size == 1:
            point = np.array([point[0], 0.0])
        if point.size != 2:
            raise ValueError(f"target must be x or (x, y) in m, got {target!r}")
        if point[1] != 0.0 and not self.lateral:
            raise ValueError("a lateral target offset needs yaw (yaw=True)")
        if np.any(np.abs(self._normalised_target(point)) > TARGET_LIMIT):
            raise ValueError(
                f"target {point.tolist()} m lies outside the observation space: |normalised "
                f"target| <= {TARGET_LIMIT} (downrange interval {self.reachable.downrange} m)"
            )
        return point

    def _normalised_target(self, point: np.ndarray) -> np.ndarray:
        """Downrange scaled to [-1, 1] over the interval; lateral by the largest drawn offset."""
        lo, hi = self.reachable.downrange
        scaled = [(point[0] - 0.5 * (lo + hi)) / (0.5 * (hi - lo))]
        if self.lateral:
            scaled.append(point[1] / (self.reachable.farthest * math.sin(self.reachable.bearing)))
        return np.array(scaled)

    def _observation(self) -> np.ndarray:
        parts = [self._normalised_target(self._target)]
        if self.domain_randomization:
            parts.append((self._factors - 1.0) / self.randomization_scale)
        return np.concatenate(parts).astype(np.float32)

    @property
    def miss_scale(self) -> float:
        """``C`` (m): the farthest target plus ``FAILURE_MARGIN``; beyond it the distance
        reward saturates (see :meth:`reward`)."""
        return self.reachable.farthest + FAILURE_MARGIN

    def reward(self, miss: float | None) -> float:
        """The reward of a launch that missed by ``miss`` (m), or of a failed launch (None).

        ``"distance"``: ``-miss`` up to the miss scale ``C``, then ``-C (1 + tanh((miss - C) /
        C))`` (continuous with its slope, decreasing, never below ``-2 C``); a failed launch
        gets ``-(2 C + FAILURE_MARGIN)``, below every completed launch whatever its miss, so
        failing never pays. ``"shaped"``: 1 within the
        hit radius ``r``, ``exp(-(miss - r) / r)`` beyond (in (0, 1]); a failed launch gets
        ``SHAPED_FAILURE_REWARD`` (-1)."""
        if self.reward_type == "distance":
            scale = self.miss_scale
            if miss is None:
                return -(2.0 * scale + FAILURE_MARGIN)
            if miss <= scale:
                return -miss
            return -scale * (1.0 + math.tanh((miss - scale) / scale))
        if miss is None:
            return SHAPED_FAILURE_REWARD
        if miss <= self.hit_radius:
            return 1.0
        return math.exp(-(miss - self.hit_radius) / self.hit_radius)

    # ------------------------------------------------------------------ infos
    def _params_info(self) -> dict[str, Any]:
        if not self.domain_randomization:
            return {}
        params = self._scene.params
        return {"scene_params": {name: float(getattr(params, name)) for name in self.randomized}}

    def _step_info(
        self,
        result: Any,
        clipped: np.ndarray,
        was_clipped: bool,
        physical: dict[str, float],
        miss: float | None,
    ) -> dict[str, Any]:
        """What the launch computed; values a failed launch did not reach are left out."""
        info: dict[str, Any] = {
            "target": self._target.copy(),
            "action_clipped": clipped.copy(),
            "clipped": was_clipped,
            "physical_action": dict(physical),
            "fidelity": self.fidelity,
            "status": result.status,
            "failed": miss is None,
            "message": result.message,
            "warnings": list(result.warnings),
            "hit": miss is not None and miss <= self.hit_radius,
            "energies": _present(
                stored=result.stored_energy,
                bird_kinetic=result.bird_kinetic_energy,
                structure_kinetic=result.structure_kinetic_energy,
                efficiency=result.efficiency,
                **result.energy,
            ),
            # Wall time is left out so that equal inputs give equal infos.
            "solver": {key: float(value) for key, value in result.solver.items()},
            **self._params_info(),
        }
        if miss is not None:
            info["landing_point"] = np.array(result.landing_point)
            info["miss_distance"] = miss
        if miss is not None and result.release_time is not None:
            info["release"] = {
                "time": float(result.release_time),
                "position": np.array(result.release_position),
                "velocity": np.array(result.release_velocity),
                "launch_angle_deg": float(result.launch_angle),
            }
        return info

    # ------------------------------------------------------------------ rendering
    def render(self) -> np.ndarray | None:
        """``rgb_array``: an (H, W, 3) uint8 frame; ``human``: the frame in a window. Before the
        first ``reset`` there is no target to draw: ``gymnasium.error.ResetNeeded``."""
        if self.render_mode is None:
            gym.logger.warn("render() needs a render_mode: 'rgb_array' or 'human'")
            return None
        if self._target is None:
            raise gym.error.ResetNeeded("call reset() before render(): there is no target yet")
        if self.render_mode == "human":
            return self._show()
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure

        figure = Figure(figsize=FIGURE_SIZE, dpi=FIGURE_DPI)
        canvas = FigureCanvasAgg(figure)
        self._draw(figure)
        canvas.draw()
        return np.asarray(canvas.buffer_rgba())[..., :3].copy()

    def _show(self) -> None:
        import matplotlib.pyplot as plt

        if self._figure is None:
            self._figure = plt.figure(figsize=FIGURE_SIZE, dpi=FIGURE_DPI)
        self._figure.clear()
        self._draw(self._figure)
        plt.pause(1.0 / self.metadata["render_fps"])

    def close(self) -> None:
        if self._figure is not None:
            import matplotlib.pyplot as plt

            plt.close(self._figure)
            self._figure = None

    def _draw(self, figure: Any) -> None:
        """The catapult close up (side view), the flight from the side and, with lateral
        targets, from above; the target and its hit radius on the ground."""
        views = (2, 1) if self.lateral else (2,)
        axes = figure.subplots(
            1, 1 + len(views), gridspec_kw={"width_ratios": [1, *[2] * len(views)]}
        )
        self._draw_structure(axes[0])
        for ax, view in zip(axes[1:], views, strict=True):
            self._draw_flight(ax, view)
        figure.suptitle(self._caption(), fontsize=10)
        figure.tight_layout()

    def _draw_structure(self, ax: Any) -> None:
        ax.set_title("catapult, side view", fontsize=9)
        ax.axhline(0.0, color="0.5", lw=1)
        ax.set_aspect("equal", adjustable="datalim")
        if self._launch is None or isinstance(self._launch, BareLaunch):
            text = "no launch yet" if self._launch is None else "no structure to draw"
            ax.text(0.5, 0.5, text, ha="center", transform=ax.transAxes)
            return
        launch = self._launch
        shapes = [(launch.model.rest_state(), "0.7", "rest"), (launch.hold, "tab:blue", "hold")]
        if launch.release is not None:
            shapes.append((launch.release, "tab:orange", "separation"))
        for state, color, label in shapes:
            x = launch.model.positions(state)
            for k, rod in enumerate(launch.model.network.rods):
                nodes = list(rod.nodes)
                ax.plot(x[nodes, 0], x[nodes, 2], color=color, lw=2, label=None if k else label)
        if launch.result.release_position is not None:
            ax.plot(*np.array(launch.result.release_position)[[0, 2]], "ro", ms=5, label="bird")
        ax.legend(fontsize=7)

    def _draw_flight(self, ax: Any, view: int) -> None:
        """Flight against x: height (``view`` 2) or lateral offset (``view`` 1)."""
        from matplotlib.patches import Circle

        ax.set_title(f"flight, {'side' if view == 2 else 'top'} view", fontsize=9)
        ax.set_xlabel("x (m)", fontsize=8)
        ax.set_ylabel(f"{'xyz'[view]} (m)", fontsize=8)
        ax.axhline(0.0, color="0.5", lw=1)
        target = np.array([self._target[0], self._target[1], 0.0])
        if view == 1:
            ax.add_patch(Circle(tuple(target[:2]), self.hit_radius, color="tab:green", alpha=0.3))
        else:
            reach = target[0] + self.hit_radius * np.array([-1.0, 1.0])
            ax.plot(reach, [0.0, 0.0], color="tab:green", lw=6, alpha=0.5)
        ax.plot(target[0], target[view], "gx", ms=9, mew=2, label="target")
        ax.plot(0.0, 0.0, "ks", ms=5, label="catapult")
        trajectory = self._launch.result.trajectory if self._launch is not None else []
        if trajectory:
            path = np.array(trajectory)
            ax.plot(path[:, 0], path[:, view], "k--", lw=1, label="flight")
            ax.plot(path[-1, 0], path[-1, view], "rv", ms=7, label="landing")
        ax.set_aspect("equal", adjustable="datalim")
        ax.margins(0.1)
        ax.legend(fontsize=7, loc="upper left")

    def _caption(self) -> str:
        target = f"target ({self._target[0]:.2f}, {self._target[1]:.2f}) m"
        if self._launch is None:
            return target
        result = self._launch.result
        if self._miss is None:
            return f"{target}: launch {result.status}"
        landed = f"landed at ({result.range:.2f}, {result.lateral:.2f}) m"
        return f"{target}, {landed}, miss {self._miss:.2f} m"


def pull_bounds(pull_range: tuple[float, float]) -> tuple[float, float]:
    """``pull_range`` (m) checked: 0 < lo < hi."""
    lo, hi = check_finite_array("pull_range", pull_range, (2,))
    if not 0.0 < lo < hi:
        raise ValueError(f"pull_range must be (lo, hi) m with 0 < lo < hi, got {pull_range}")
    return float(lo), float(hi)


def _launch_map_path(path: Any) -> str | None:
    """``launch_map_file`` checked before any launch: its folder is made, and a file already
    there must be a launch map (an npz file of a build, complete or partial)."""
    if path is None:
        return None
    if not isinstance(path, str | os.PathLike):
        raise ValueError(f"launch_map_file must be None or a path, got {path!r}")
    file = Path(path)
    try:
        file.parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ValueError(f"launch_map_file {path}: cannot make its folder ({exc})") from None
    if file.exists():
        try:
            with np.load(file) as data:
                is_map = "meta" in data.files
        except Exception as exc:  # numpy raises several types for a file that is not npz
            raise ValueError(f"launch_map_file {path} is not an npz file ({exc})") from None
        if not is_map:
            raise ValueError(
                f"launch_map_file {path} is an npz file but not a launch map: delete it or "
                "pass another path"
            )
    return str(file)


def _present(**values: float | None) -> dict[str, float]:
    """The values that were computed, as floats."""
    return {key: float(value) for key, value in values.items() if value is not None}


def _check_choice(name: str, value: Any, valid: Sequence[Any]) -> None:
    if value not in valid:
        raise ValueError(f"{name} must be one of {list(valid)}, got {value!r}")
