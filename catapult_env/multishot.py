"""``YCatapultMultiShot-v0``: several shots of the Y catapult at one target, under hidden
parameters and wind."""

from __future__ import annotations

import itertools
import math
from collections.abc import Mapping, Sequence
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from catapult_env.base import LAUNCH_MAP, TARGET_LIMIT
from catapult_env.ycatapult_env import YCatapultEnv
from physics.scenes.base import SceneParams
from physics.validation import check_finite_array, check_int_at_least, check_positive

__all__ = ["HIDDEN", "LANDING_LIMIT", "MAX_FACTOR", "MAX_WIND", "YCatapultMultiShotEnv"]

# The hidden parameters, in the order they are drawn, as info["hidden"] and
# reset(options={"hidden": ...}) name them.
HIDDEN = ("string_youngs_modulus", "bird_mass", "tail_wind", "cross_wind")
MAX_FACTOR = 3.0  # largest factor of a prior on the band's modulus or the bird's mass
MAX_WIND = 10.0  # m/s, largest |wind component| of a prior
LANDING_LIMIT = 10.0  # |normalised landing| in the observation is clipped to this
SLOT_FLAGS = 2  # per shot slot: fired, landed


class YCatapultMultiShotEnv(YCatapultEnv):
    """
    ## Description

    The Y catapult of ``YCatapult-v0`` (:class:`~catapult_env.ycatapult_env.YCatapultEnv`,
    whose docstring describes the scene, the action map and the reachable set) as it is in a
    garden: the band's stiffness and the stone's mass are not known exactly and a steady wind
    blows. Each episode draws a target and hidden parameters; the agent has up to
    ``max_shots`` shots at the same target and sees where each one landed, so it can correct
    its aim from its misses (as artillery adjusts fire) or learn the hidden parameters from
    them. The wind acts through the drag flight, on the bird's velocity relative to the air.

    ## Action Space

    As ``YCatapult-v0`` with ``yaw=True``: ``Box(-1, 1, (3,), float32)``, pull, pull angle and
    yaw, each mapped affinely onto its range (``pull_range``, ``max_angle_deg``,
    ``max_yaw_deg``); out-of-range actions are clipped, NaN or inf raise ValueError. The yaw is
    on by default, unlike ``YCatapult-v0``: a cross wind carries the bird sideways, and
    without yaw no action corrects that. ``yaw=False`` gives ``(2,)`` (pull, angle); its
    lateral misses then stay.

    ## Observation Space

    ``Box(float32)`` of fixed size ``t + 1 + max_shots (4 + n)``, with ``t`` target components
    (2 with yaw, else 1) and ``n`` action components. ``(lo, hi)`` is the downrange interval of
    the reachable set, ``mid`` its middle and ``half`` its half-length, ``L`` the lateral scale
    ``R sin(bearing)`` with yaw (``R`` the farthest target), else ``half``:

    | Index              | Observation                                   | Scaling      | Range |
    |--------------------|-----------------------------------------------|--------------|-------|
    | 0                  | target downrange x (m)                        | (x - mid)/half | +-5 |
    | 1 (with yaw)       | target lateral y (m)                          | y / L        | +-5   |
    | t                  | shots fired so far                            | k / max_shots | 0-1  |
    | slot j, +0         | shot j fired                                  | 0 or 1       | 0-1   |
    | slot j, +1         | shot j landed (fired and completed)           | 0 or 1       | 0-1   |
    | slot j, +2 .. +n+1 | shot j's action, clipped                      | as the action | +-1  |
    | slot j, +n+2       | shot j's landing x (m)                        | (x - mid)/half | +-10 |
    | slot j, +n+3       | shot j's landing y (m)                        | y / L        | +-10  |

    Slot ``j`` (0-based) starts at ``t + 1 + j (4 + n)``. Unfired slots are all zeros; a failed
    launch has fired 1, landed 0 and its action, with zeros for the landing. Landings are
    clipped to +-10 (``LANDING_LIMIT``). The hidden parameters are never in the observation:
    it is a function of the target, the actions fired and their landings only.

    ## Rewards

    Every shot is rewarded. ``reward_type="distance"`` (default): minus the miss distance (m),
    as ``YCatapult-v0`` (saturating beyond the miss scale ``C = R + 10`` m). ``"shaped"``:
    ``YCatapult-v0``'s shaped reward minus 1, i.e. 0 on a hit and ``exp(-(d - r) / r) - 1``
    beyond, in [-1, 0]: every shot that misses costs, so that ending the episode by a hit
    pays (with the one-shot env's positive reward, missing would pay more shots). A failed
    launch gets the one-shot env's penalty, ``-(2 C + 10)`` m for ``"distance"``, ``-1 - 1 =
    -2`` for ``"shaped"``: below every completed shot.

    ## Starting State

    ``reset`` draws, from ``self.np_random`` only and in this order: the target, as
    ``YCatapult-v0`` does (a distance uniform in ``(lo, hi)``, a bearing uniform in the fan with
    yaw); then the hidden parameters, each uniform and independent:

    | Hidden (``info["hidden"]``) | Prior                                       | Unit |
    |-----------------------------|---------------------------------------------|------|
    | ``string_youngs_modulus``   | nominal times U(``modulus_range``) (0.7, 1.3) | Pa |
    | ``bird_mass``               | nominal times U(``mass_range``) (0.7, 1.3)   | kg   |
    | ``tail_wind``               | U(``tail_wind_range``) (-3, 3); > 0 downrange | m/s |
    | ``cross_wind``              | U(``cross_wind_range``) (-3, 3); > 0 to +y   | m/s  |

    The nominal values are the preset's. ``reset(options={"target": x or (x, y), "hidden":
    {name: value}})`` fixes the target (m) and any of the hidden parameters (SI units, inside
    their priors' physical ranges); the draws are made all the same, so the others are those
    of the seed. The reachable set (``env.reachable``), unless ``target_range`` gives the
    interval, is ``YCatapult-v0``'s grid estimate at every corner of the prior box (up to 16
    corners of 16 launches with yaw, 8 without, cached in-process per scene): the targets
    that every draw can reach.

    ## Episode End

    The episode terminates on a hit (a completed shot within ``hit_radius`` of the target)
    and is truncated after ``max_shots`` shots without one; a step after either raises
    ``gymnasium.error.ResetNeeded``. A failed launch (``info["failed"]``, the scene's
    ``info["status"]`` and ``info["message"]``, no ``landing_point``) uses up its shot and
    the episode goes on. ``info`` holds ``YCatapult-v0``'s step info, plus ``shot`` (shots
    fired, 1 to ``max_shots``) and ``hidden``; the reset's info holds ``target`` and
    ``hidden``. ``info["hidden"]`` is for analysis only: an agent must not read it.

    ## Vector Environments

    ``gym.make_vec("catapult_env:YCatapultMultiShot-v0", num_envs=N)`` builds the native vector
    env (:class:`catapult_env.vector.YCatapultMultiShotVectorEnv`, the launches of a step in
    worker processes) with same-step autoreset: an episode that ends in a step is reset in the
    same step, its last observation and info in ``info["final_obs"]`` and
    ``info["final_info"]``.

    ## Arguments

    ```python
    >>> import gymnasium as gym
    >>> env = gym.make("catapult_env:YCatapultMultiShot-v0", max_shots=5, hit_radius=0.1)
    >>> obs, info = env.reset(seed=0)
    ```

    * ``render_mode``, ``preset``, ``overrides``, ``drag``, ``pull_range``, ``max_angle_deg``,
      ``max_yaw_deg``, ``target_range``: as ``YCatapult-v0``. A wind needs the drag flight
      (the ``"realistic"`` preset has it): a prior with a non-zero wind and ``drag=False`` is
      a ValueError.
    * ``yaw``: the yaw action and lateral targets, default True (above).
    * ``max_shots``: shots per episode, >= 1, default 5.
    * ``hit_radius``: m, > 0, default 0.1.
    * ``reward_type``: ``"distance"`` (default) or ``"shaped"`` (above).
    * ``modulus_range``, ``mass_range``: (lo, hi) factors of the nominal band modulus and bird
      mass, ``0 < lo <= hi <= 3``; default (0.7, 1.3).
    * ``tail_wind_range``, ``cross_wind_range``: (lo, hi) m/s, ``-10 <= lo <= hi <= 10``;
      default (-3, 3). ``(0, 0)`` turns a component off.
    * ``fidelity``: a scene fidelity level of ``YCatapult-v0`` (``"full"``, ``"coarse"``,
      ``"adaptive"``, ``"cable"``). ``"launch_map"`` is refused: a map is made of one scene,
      and every episode here has its own.

    ## Version History

    * v0: Initial version.
    """

    def __init__(
        self,
        render_mode: str | None = None,
        *,
        preset: str = "realistic",
        overrides: Mapping[str, Any] | None = None,
        drag: bool | None = None,
        yaw: bool = True,
        pull_range: tuple[float, float] = (0.03, 0.3),
        max_angle_deg: float = 60.0,
        max_yaw_deg: float = 10.0,
        target_range: tuple[float, float] | None = None,
        max_shots: int = 5,
        hit_radius: float = 0.1,
        reward_type: str = "distance",
        modulus_range: tuple[float, float] = (0.7, 1.3),
        mass_range: tuple[float, float] = (0.7, 1.3),
        tail_wind_range: tuple[float, float] = (-3.0, 3.0),
        cross_wind_range: tuple[float, float] = (-3.0, 3.0),
        fidelity: str = "full",
    ) -> None:
        if fidelity == LAUNCH_MAP:
            raise ValueError(
                "fidelity='launch_map' interpolates over the actions of one scene, and every "
                "episode of YCatapultMultiShot-v0 has its own: use 'full', 'coarse', "
                "'adaptive' or 'cable'"
            )
        self.max_shots = check_int_at_least("max_shots", max_shots, 1)
        self.priors = {
            "string_youngs_modulus": _factor_range("modulus_range", modulus_range),
            "bird_mass": _factor_range("mass_range", mass_range),
            "tail_wind": _wind_range("tail_wind_range", tail_wind_range),
            "cross_wind": _wind_range("cross_wind_range", cross_wind_range),
        }
        windy = any(self.priors[k] != (0.0, 0.0) for k in ("tail_wind", "cross_wind"))
        if windy and not self.scene_params(preset, overrides, drag).drag:
            raise ValueError(
                "a wind (tail_wind_range, cross_wind_range) acts through the drag flight: "
                "use drag=True (the 'realistic' preset has it) or wind ranges of (0, 0)"
            )
        super().__init__(
            render_mode,
            preset=preset,
            overrides=overrides,
            drag=drag,
            yaw=yaw,
            pull_range=pull_range,
            max_angle_deg=max_angle_deg,
            max_yaw_deg=max_yaw_deg,
            target_range=target_range,
            reward_type=reward_type,
            hit_radius=check_positive("hit_radius", hit_radius),
            fidelity=fidelity,
        )
        n_target = 2 if self.lateral else 1
        self.slot_size = SLOT_FLAGS + len(self.bounds) + 2
        slot_high = [1.0] * (SLOT_FLAGS + len(self.bounds)) + [LANDING_LIMIT] * 2
        slot_low = [0.0] * SLOT_FLAGS + [-1.0] * len(self.bounds) + [-LANDING_LIMIT] * 2
        high = np.array([TARGET_LIMIT] * n_target + [1.0] + slot_high * self.max_shots)
        low = np.array([-TARGET_LIMIT] * n_target + [0.0] + slot_low * self.max_shots)
        self.observation_space = spaces.Box(
            low.astype(np.float32), high.astype(np.float32), dtype=np.float32
        )
        self.hidden: dict[str, float] = self.nominal_hidden
        self._fired: list[tuple[np.ndarray, np.ndarray | None]] = []
        self._over = False

    # ------------------------------------------------------------------ hidden parameters
    @property
    def nominal_hidden(self) -> dict[str, float]:
        """The nominal values of the hidden parameters: the preset's band modulus (Pa) and
        bird mass (kg), no wind (m/s)."""
        p = self.params
        return {
            "string_youngs_modulus": float(p.string_youngs_modulus),
            "bird_mass": float(p.bird_mass),
            "tail_wind": 0.0,
            "cross_wind": 0.0,
        }

    def hidden_bounds(self) -> dict[str, tuple[float, float]]:
        """The physical range of each hidden parameter's prior (Pa, kg, m/s)."""
        nominal = self.nominal_hidden
        bounds = {}
        for name, (lo, hi) in self.priors.items():
            if name in ("tail_wind", "cross_wind"):
                bounds[name] = (lo, hi)
            else:
                bounds[name] = (lo * nominal[name], hi * nominal[name])
        return bounds

    def scene_params_for(self, hidden: Mapping[str, float]) -> SceneParams:
        """The scene parameters of an episode with these hidden parameters (SI units)."""
        return self.params.with_values(
            string_youngs_modulus=hidden["string_youngs_modulus"],
            bird_mass=hidden["bird_mass"],
            wind=(hidden["tail_wind"], hidden["cross_wind"], 0.0),
        )

    def _corner_params(self) -> list[SceneParams]:
        """The corners of the prior box (``estimate_reach`` takes the targets all reach)."""
        bounds = self.hidden_bounds()
        corners = itertools.product(*(sorted(set(bounds[name])) for name in HIDDEN))
        return [self.scene_params_for(dict(zip(HIDDEN, c, strict=True))) for c in corners]

    def _draw_hidden(self, given: Mapping[str, Any]) -> dict[str, float]:
        """Every prior drawn (so the stream of draws does not depend on ``given``), then the
        given values put in their place, each checked against its prior's range."""
        unknown = set(given) - set(HIDDEN)
        if unknown:
            raise ValueError(f"unknown hidden parameter(s) {sorted(unknown)}; valid: {HIDDEN}")
        bounds = self.hidden_bounds()
        hidden = {name: float(self.np_random.uniform(*bounds[name])) for name in HIDDEN}
        for name, value in given.items():
            lo, hi = bounds[name]
            value = float(check_finite_array(f"hidden[{name!r}]", np.atleast_1d(value), (1,))[0])
            if not lo <= value <= hi:
                raise ValueError(
                    f"hidden[{name!r}] must lie in its prior's range [{lo:g}, {hi:g}], "
                    f"got {value:g}"
                )
            hidden[name] = value
        return hidden

    # ------------------------------------------------------------------ the Gymnasium API
    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """Draw a target and the hidden parameters; ``options={"target": x or (x, y), "hidden":
        {name: value}}`` fixes either (m; Pa, kg, m/s)."""
        gym.Env.reset(self, seed=seed)
        options = dict(options or {})
        unknown = set(options) - {"target", "hidden"}
        if unknown:
            raise ValueError(
                f"unknown reset option(s) {sorted(unknown)}; valid: ['hidden', 'target']"
            )
        target = options.get("target")
        self._target = self._draw_target() if target is None else self._given_target(target)
        given = options.get("hidden") or {}
        if not isinstance(given, Mapping):
            raise ValueError(f"options['hidden'] must be a dict by name of {HIDDEN}, got {given!r}")
        self.hidden = self._draw_hidden(given)
        self._scene = self.scene_class(self.scene_params_for(self.hidden))
        self._fired, self._over = [], False
        self._launch, self._miss = None, None
        if self.render_mode == "human":
            self.render()
        return self._observation(), {"target": self._target.copy(), **self._params_info()}

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        """Fire one shot with ``action`` (clipped to [-1, 1]; NaN or inf raise ValueError)."""
        if self._target is None:
            raise gym.error.ResetNeeded("call reset() before step()")
        if self._over:
            raise gym.error.ResetNeeded("the episode has ended (a hit or the last shot): reset()")
        _, reward, _, _, info = super().step(action)
        landing = None if info["failed"] else np.asarray(info["landing_point"][:2], float)
        self._fired.append((np.asarray(info["action_clipped"], float), landing))
        info["shot"] = len(self._fired)
        terminated = bool(info["hit"])
        truncated = not terminated and len(self._fired) == self.max_shots
        self._over = terminated or truncated
        return self._observation(), reward, terminated, truncated, info

    def reward(self, miss: float | None) -> float:
        """The one-shot env's reward (:meth:`CatapultEnv.reward`), minus 1 for ``"shaped"``
        (every shot that misses costs; see the class docstring)."""
        value = super().reward(miss)
        return value - 1.0 if self.reward_type == "shaped" else value

    # ------------------------------------------------------------------ observation, infos
    def _normalised_point(self, point: np.ndarray) -> np.ndarray:
        """A point on the ground (x, y) in m as the observation scales it."""
        lo, hi = self.reachable.downrange
        half = 0.5 * (hi - lo)
        lateral = half
        if self.lateral:
            lateral = self.reachable.farthest * math.sin(self.reachable.bearing)
        return np.array([(point[0] - 0.5 * (lo + hi)) / half, point[1] / lateral])

    def observation_of(self, target: Any, shots: Sequence[tuple[Any, Any | None]]) -> np.ndarray:
        """The observation (the class docstring's table) of an episode at ``target`` (x or
        (x, y), m) after ``shots``, each the action fired (in [-1, 1], as the action space)
        and its landing (x, y) in m, None for a failed launch: what :meth:`step` returns,
        rebuilt from observable quantities only, as a solver that saw the shots can.
        ValueError for more than ``max_shots`` shots."""
        if len(shots) > self.max_shots:
            raise ValueError(f"at most max_shots = {self.max_shots} shots, got {len(shots)}")
        point = np.atleast_1d(np.asarray(target, float))
        slots = np.zeros((self.max_shots, self.slot_size))
        for slot, (action, landing) in zip(slots, shots, strict=False):
            slot[0], slot[1] = 1.0, float(landing is not None)
            slot[SLOT_FLAGS : SLOT_FLAGS + len(self.bounds)] = np.clip(action, -1.0, 1.0)
            if landing is not None:
                scaled = self._normalised_point(np.asarray(landing, float)[:2])
                slot[-2:] = np.clip(scaled, -LANDING_LIMIT, LANDING_LIMIT)
        parts = [
            self._normalised_target(np.pad(point, (0, 2 - point.size))),
            [len(shots) / self.max_shots],
        ]
        return np.concatenate([*parts, slots.ravel()]).astype(np.float32)

    def _observation(self) -> np.ndarray:
        return self.observation_of(self._target, self._fired)

    def _params_info(self) -> dict[str, Any]:
        return {"hidden": dict(self.hidden)}


def _factor_range(name: str, value: Any) -> tuple[float, float]:
    lo, hi = (float(v) for v in check_finite_array(name, value, (2,)))
    if not 0.0 < lo <= hi <= MAX_FACTOR:
        raise ValueError(
            f"{name} must be (lo, hi) factors of the nominal value with 0 < lo <= hi <= "
            f"{MAX_FACTOR:g}, got {value!r}"
        )
    return lo, hi


def _wind_range(name: str, value: Any) -> tuple[float, float]:
    lo, hi = (float(v) for v in check_finite_array(name, value, (2,)))
    if not -MAX_WIND <= lo <= hi <= MAX_WIND:
        raise ValueError(
            f"{name} must be (lo, hi) m/s with {-MAX_WIND:g} <= lo <= hi <= {MAX_WIND:g}, "
            f"got {value!r}"
        )
    return lo, hi
