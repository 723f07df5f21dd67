"""The base of the catapult environments: :class:`CatapultEnv` holds what they share (one-step
episodes, the affine action map, the reachable set of targets, rewards, domain randomisation,
infos and rendering); a subclass names its scene and the physical ranges of its actions.
"""

from __future__ import annotations

import functools
import itertools
import math
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, ClassVar

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from physics.errors import SolverError

if TYPE_CHECKING:
    from catapult_env import rendering

from physics.launch import LaunchResult
from physics.launch_map import LaunchMap
from physics.scenes.base import Launch, Scene, SceneParams
from physics.scenes.reach import Reach, estimate_reach, fit_target_range
from physics.validation import (
    check_finite_array,
    check_int_at_least,
    check_positive,
    check_range,
)

__all__ = [
    "FAILURE_MARGIN",
    "LAUNCH_MAP",
    "REWARD_TYPES",
    "SHAPED_FAILURE_REWARD",
    "BareLaunch",
    "CatapultEnv",
    "cached_launch_map",
    "pull_bounds",
]

LAUNCH_MAP = "launch_map"  # the fidelity that interpolates a map of full launches
REWARD_TYPES = ("distance", "shaped")
TARGET_LIMIT = 5.0  # largest |normalised target| accepted in options (observation bound)
FAILURE_MARGIN = 10.0  # m beyond the farthest target: the miss scale of the distance reward
SHAPED_FAILURE_REWARD = -1.0  # below every completed launch's shaped reward, which is > 0
HIT_FRACTION = 0.02  # default hit radius, as a fraction of the target interval's length


@functools.cache
def cached_launch_map(
    scene_class: type[Scene],
    params: SceneParams,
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

    Subclasses name the scene (``scene_class``, any :class:`~physics.scenes.base.Scene`), the
    scene parameters that domain randomisation varies (``randomized``) and the physical ranges
    of the action components (``bounds``, keyed by the scene's ``simulate`` arguments). The
    docstrings of :class:`~catapult_env.ycatapult_env.YCatapultEnv` and
    :class:`~catapult_env.beam_env.BeamCatapultEnv` describe the spaces, rewards and arguments.
    ``fidelities`` are the scene's fidelity levels (``SceneParams.with_fidelity``,
    ``docs/accuracy.md``) and ``"launch_map"``, added to them here.
    """

    metadata: dict[str, Any] = {"render_modes": ["rgb_array", "human"], "render_fps": 4}
    scene_class: ClassVar[type[Scene]]
    randomized: ClassVar[tuple[str, ...]]  # scene parameters varied by domain randomisation

    def __init__(
        self,
        *,
        params: SceneParams,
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
            params = params.with_fidelity(fidelity)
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
        self._launch: Launch | BareLaunch | None = None
        self._miss: float | None = None
        self._figure: Any = None

    @property
    def fidelities(self) -> tuple[str, ...]:
        """The scene's fidelity levels, ``"full"`` first (``fidelity`` also takes
        ``"launch_map"``)."""
        return self.scene_class.fidelities

    @classmethod
    def scene_params(
        cls, preset: str, overrides: Mapping[str, Any] | None, drag: bool | None
    ) -> SceneParams:
        """The preset's parameters with ``overrides`` (validated by the scene) and ``drag``
        (None keeps the preset's)."""
        _check_choice("preset", preset, list(cls.scene_class.presets))
        if overrides is not None and not isinstance(overrides, Mapping):
            raise ValueError(
                f"overrides must be a dict of scene parameters by name, e.g. "
                f"{{'bird_mass': 0.05}}, got {type(overrides).__name__} {overrides!r}"
            )
        params = cls.scene_class.presets[preset].with_values(**dict(overrides or {}))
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
        """The given interval (checked by :func:`~physics.scenes.reach.fit_target_range`), or
        the grid estimate over the nominal scene or the randomisation box's corners
        (:func:`~physics.scenes.reach.estimate_reach`; see the subclasses' docstrings)."""
        if target_range is None:
            return estimate_reach(self.scene_class, self._corner_params(), self.bounds)
        lo, hi = (float(v) for v in check_finite_array("target_range", target_range, (2,)))
        if not lo < hi:
            raise ValueError(f"target_range must be (lo, hi) with lo < hi, got {target_range}")
        completed = fit_target_range(self.scene_class, self.params, self.bounds, (lo, hi))
        if completed < 2:
            gym.logger.warn(
                f"target_range ({lo:g}, {hi:g}) m taken as given: too few launches of the "
                f"reachability grid completed ({completed}) to check it"
            )
        return Reach((lo, hi), bearing=self.bounds.get("yaw", (0.0, 0.0))[1])

    def _corner_params(self) -> list[SceneParams]:
        """The nominal scene, or the corners of the randomisation box."""
        if not self.domain_randomization:
            return [self.params]
        s = self.randomization_scale
        corners = itertools.product((1.0 - s, 1.0 + s), repeat=len(self.randomized))
        return [self._scaled_params(np.array(c)) for c in corners]

    def _scaled_params(self, factors: np.ndarray) -> SceneParams:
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

    def _simulate(self, physical: dict[str, float]) -> Launch | BareLaunch:
        """The scene's launch, or the launch map's landing point with ``"launch_map"``; where
        the map's spline leans on a failed launch, the launch counts as failed. A numerical
        failure the scene raises instead of reporting is a failed launch too, so ``step``
        never raises for one."""
        if self.launch_map is None:
            try:
                # the action components by name (mypy cannot tell them from ``observer``)
                return self._scene.simulate(**physical)  # type: ignore[arg-type]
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
        """``rgb_array``: an (H, W, 3) uint8 frame; ``human``: the frame in a window
        (:mod:`catapult_env.rendering`). Before the first ``reset`` there is no target to
        draw: ``gymnasium.error.ResetNeeded``."""
        if self.render_mode is None:
            gym.logger.warn("render() needs a render_mode: 'rgb_array' or 'human'")
            return None
        if self._target is None:
            raise gym.error.ResetNeeded("call reset() before render(): there is no target yet")
        from catapult_env import rendering

        frame = self._frame()
        if self.render_mode == "human":
            self._figure = rendering.show(frame, self._figure, self.metadata["render_fps"])
            return None
        return rendering.rgb_array(frame)

    def _frame(self) -> rendering.Frame:
        from catapult_env.rendering import Frame

        return Frame(self._launch, self._target, self.hit_radius, self.lateral, self._miss)

    def close(self) -> None:
        if self._figure is not None:
            from catapult_env.rendering import close

            close(self._figure)
            self._figure = None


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
