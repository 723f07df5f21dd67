"""``YCatapult-v0``: aim the Y catapult (``physics/scenes/ycatapult.py``) at a target."""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

from catapult_env.base import CatapultEnv, pull_bounds
from physics.scenes.ycatapult import (
    MAX_ANGLE_DEG,
    MAX_YAW_DEG,
    YCatapult,
)
from physics.validation import check_range


class YCatapultEnv(CatapultEnv):
    """
    ## Description

    A Y-shaped catapult (a forked elastic frame clamped in the ground, an elastic band between
    the arm tips, a bird in the band's pouch; ``physics.scenes.ycatapult``) launches a bird at a
    target on the ground, once per episode. The agent chooses how far to pull the pouch back,
    at what angle above the horizontal (and, with ``yaw=True``, how far to turn the pull
    sideways); the scene solves the hold statically, releases the pouch, follows the implicit
    rod dynamics until the bird separates and flies the bird (vacuum or air drag) to the
    ground. Coordinates: the stem's base is the origin, x downrange, y to the left, z up (m).

    ## Action Space

    ``Box(-1, 1, (2,), float32)``, or ``(3,)`` with ``yaw=True``. Each component maps affinely
    onto its physical range, ``value = lo + (a + 1) (hi - lo) / 2``; actions outside [-1, 1] are
    clipped (``info["clipped"]``, ``info["action_clipped"]``) and NaN or inf raise ValueError.

    | Num | Action     | -1                    | +1                        | Unit |
    |-----|------------|-----------------------|---------------------------|------|
    | 0   | pull       | ``pull_range[0]``     | ``pull_range[1]``         | m    |
    |     |            | (0.03 m)              | (0.3 m)                   |      |
    | 1   | pull angle | 0                     | ``max_angle_deg`` (60)    | deg  |
    | 2   | yaw        | ``-max_yaw_deg`` (10) | ``max_yaw_deg`` (10)      | deg  |

    The pull moves the pouch from its rest point by ``-pull (cos a cos y, cos a sin y, sin a)``
    (back and down, yawed towards +y for y > 0): the band aims along the opposite direction.
    ``info["physical_action"]`` holds the values passed to the scene (pull in m, angles in
    rad).

    ## Observation Space

    ``Box(float32)``: the target, normalised, then the randomised scene parameters.

    | Num | Observation                    | Scaling                           | Min | Max |
    |-----|--------------------------------|-----------------------------------|-----|-----|
    | 0   | target downrange x (m)         | ``2 (x - lo) / (hi - lo) - 1``    | -5  | 5   |
    | 1   | target lateral y (m), with yaw | ``y / (R sin(bearing))``          | -5  | 5   |
    | 2-3 | bird mass, band Young's        | ``(value / nominal - 1) / scale`` | -1  | 1   |
    |     | modulus, with randomisation    |                                   |     |     |

    ``(lo, hi)`` is the downrange interval of the reachable set and ``bearing`` the half-angle
    of its fan of directions (``env.reachable``), ``R = max(abs(lo), abs(hi))`` the farthest
    target: drawn targets give about [-1, 1] (a turned target's downrange x can fall slightly
    below ``lo``); targets fixed through ``reset`` options may reach +-5. The observation after
    the step is the same target (the episode is over).

    ## Rewards

    ``reward_type="distance"`` (default): minus the miss distance ``d``, the horizontal
    distance (m) from the landing point to the target, up to the miss scale ``C = R + 10`` m
    (``env.miss_scale``); a longer miss saturates smoothly, ``-C (1 + tanh((d - C) / C))``,
    never below ``-2 C`` (with the defaults every miss is shorter than ``C``).
    ``reward_type="shaped"``: 1 within ``hit_radius`` of the target,
    ``exp(-(d - hit_radius) / hit_radius)`` beyond, in (0, 1]. ``env.reward(d)`` computes
    either.

    A launch that does not complete (the scene's status is not ``"ok"``: a solve failed, the
    bird never left the pouch, it separated below the ground, or its flight failed) ends the
    episode with ``info["failed"] = True``, the scene's message in ``info["message"]``, and a
    penalty below the reward of every completed launch, whatever it missed by:
    ``-(2 C + 10)`` m for ``"distance"``, -1 for ``"shaped"``. The observation stays the
    (finite) target and the environment stays usable.

    ## Starting State

    ``reset`` draws, from ``self.np_random`` only: with ``domain_randomization``, the bird's
    mass and the band's Young's modulus, each uniform in ``nominal * (1 +- randomization_scale)``;
    then the target: a downrange distance uniform in ``(lo, hi)`` and, with ``yaw=True``, a
    bearing uniform in ``(-bearing, bearing)`` about the x axis, the target being
    ``distance (cos bearing, sin bearing)``. ``reset(options={"target": x})`` or
    ``{"target": (x, y)}`` (m) fixes the target.

    The reachable set, unless ``target_range=(lo, hi)`` gives the interval, is estimated at
    construction by launching a grid: the shortest and the longest pull, each at 4 pull angles
    spread evenly from 0 to ``max_angle_deg`` (8 launches); with yaw, the same 8
    at the largest yaw give ``bearing``: for each of the two pulls the widest
    ``atan(abs(lateral) / abs(range))`` of its angles, and of those the narrower (the scene is
    mirror-symmetric in y, and the yaw sweeps a landing through every smaller bearing; a
    short, steep shot can land nearly straight, and the widest angle of its pull keeps it from
    narrowing the fan). With ``domain_randomization`` the grid is launched at each corner of
    the randomisation box and the interval and fan are those that all corners reach. The
    range is continuous in the action, so every downrange distance between the grid's extremes
    is reached by some action in the box; the grid can miss a little of the true extremes, and
    a turned target's distance is taken to be reachable as it is at zero yaw. The landing
    points are cached per scene parameters within a process, so further environments of the
    same scene cost no launches. A given ``target_range`` is checked against the same grid
    without yaw (the nominal scene's 8 launches, cached alike): it must overlap the grid's
    interval and lie within it widened by its own length on each side (ValueError otherwise);
    ``bearing`` is then ``max_yaw_deg``. The presets' intervals and fans:
    ``docs/y-catapult.md`` ("Reachable targets").

    ## Episode End

    Every episode is one launch: ``step`` returns ``terminated=True`` and ``truncated=False``.
    ``info`` holds ``target``, ``landing_point`` ([x, y, z] m), ``miss_distance`` (m), ``hit``,
    ``physical_action``, ``action_clipped``, ``clipped``, ``release`` (time s, position m,
    velocity m/s, launch angle deg), ``energies`` (J: stored, bird and structure kinetic, the
    scene's split; and the efficiency), ``solver`` (steps, Newton iterations, rejected steps,
    time step), ``fidelity``, ``status``, ``failed``, ``message``, ``warnings`` and, with
    randomisation, ``scene_params``. A failed launch has no ``landing_point``,
    ``miss_distance`` or ``release``.
    With ``fidelity="launch_map"`` there is no ``release`` either, and ``energies`` and
    ``solver`` are empty: the map knows only the landing point.

    ## Vector Environments

    ``gym.make_vec("catapult_env:YCatapult-v0", num_envs=N)`` builds the native vector env
    (:mod:`catapult_env.vector`): N of these environments in worker processes (``workers=``,
    default one per core) that launch in parallel, with same-step autoreset
    (``metadata["autoreset_mode"]`` is ``AutoresetMode.SAME_STEP``): every vector step is N
    launches, their observations and infos (this environment's, slot by slot, with ``_key``
    masks) are ``info["final_obs"]`` and ``info["final_info"]``, and the observations returned
    are the next targets (``info["target"]``). ``agents.vec_env.GymnasiumVecEnv`` adapts it to
    stable-baselines3.

    ## Arguments

    ```python
    >>> import gymnasium as gym
    >>> env = gym.make("catapult_env:YCatapult-v0", preset="realistic", yaw=True)
    >>> obs, info = env.reset(seed=0, options={"target": (12.0, 1.0)})
    ```

    * ``render_mode``: None, ``"rgb_array"`` (an (H, W, 3) uint8 frame of the catapult at
      rest, at the hold and at separation, the flight and the target) or ``"human"`` (the same
      frame in a matplotlib window).
    * ``preset``: a key of ``physics.scenes.ycatapult.PRESETS``, default ``"realistic"`` (a
      garden catapult: maple fork, latex band, 20 g stone, air drag). The seed's ``"paper"``
      preset is accepted, but its soft frame lands every bird behind the stem (-0.85 to 0 m).
    * ``overrides``: dict of ``YParams`` fields replacing the preset's (e.g. node counts or
      ``dt``), validated by the scene; anything but a dict (or None) is a ValueError.
    * ``drag``: air drag in flight; None (default) keeps the preset's.
    * ``yaw``: add the yaw action and lateral targets (default False).
    * ``pull_range``: (shortest, longest) pull in m, default (0.03, 0.3): the realistic band
      reaches the end of its law's range (4 times its rest length) at 0.3 m, and below about
      0.01 m the band cannot carry the bird. The longest pull at the largest angle must keep
      the pouch above the ground.
    * ``max_angle_deg``: largest pull angle, default 60 (at most 80).
    * ``max_yaw_deg``: largest yaw, default 10 (at most 60). The realistic band is a
      tension-only cable: from about 15 deg the static pull fails at some pulls (one half of
      the band goes slack on the way from rest), which such launches report as failed.
    * ``target_range``: (lo, hi) downrange interval in m; default None, estimated (above);
      one that does not fit the action box is a ValueError.
    * ``reward_type``: ``"distance"`` (default) or ``"shaped"``.
    * ``hit_radius``: m; default None, 2 % of ``hi - lo`` (0.47 m for the default interval).
    * ``domain_randomization``: randomise the bird's mass and the band's modulus (default False).
    * ``randomization_scale``: their relative half-range, default 0.2.
    * ``fidelity``: the physics used; each level's largest landing difference from ``"full"``
      (over 25 actions spread over the whole default box) and its speed-up are measured by
      ``python -m benchmarks.accuracy --fidelity`` and listed in ``docs/accuracy.md``:

      | fidelity       | what it drops                          |
      |----------------|----------------------------------------|
      | ``full``       | nothing: the preset's rod simulation   |
      | ``coarse``     | time resolution: twice the preset's dt |
      | ``adaptive``   | fixed steps: 0.1 mm local error a step |
      | ``cable``      | the string's bending and twisting      |
      | ``launch_map`` | the simulation: a spline of launches   |

      ``"launch_map"`` builds, at construction, a map of ``launch_map_points`` squared (cubed
      with yaw) full launches over the action box (144 for the default 12; its build time is in
      ``env.launch_map.build_wall_time``), cached in-process per scene and box; with
      ``launch_map_file`` (an npz path) it is saved there, read back by later environments of
      the same scene, box and grid, and a build interrupted midway resumes from it. A step
      then returns the interpolated landing point only: ``info`` has no ``release`` and empty
      ``energies`` and ``solver``; where the spline leans on a launch that failed, the step
      counts as a failed launch. It cannot follow ``domain_randomization``.
    * ``launch_map_points``: nodes per action component of the launch map (>= 4), default 12.
    * ``launch_map_file``: None (default, in-process only) or an npz file for the launch map.

    ## Version History

    * v0: Initial version.
    """

    scene_class = YCatapult
    randomized = ("bird_mass", "string_youngs_modulus")

    def __init__(
        self,
        render_mode: str | None = None,
        *,
        preset: str = "realistic",
        overrides: Mapping[str, Any] | None = None,
        drag: bool | None = None,
        yaw: bool = False,
        pull_range: tuple[float, float] = (0.03, 0.3),
        max_angle_deg: float = 60.0,
        max_yaw_deg: float = 10.0,
        target_range: tuple[float, float] | None = None,
        reward_type: str = "distance",
        hit_radius: float | None = None,
        domain_randomization: bool = False,
        randomization_scale: float = 0.2,
        fidelity: str = "full",
        launch_map_points: int = 12,
        launch_map_file: str | None = None,
    ) -> None:
        if not isinstance(yaw, bool):
            raise ValueError(f"yaw must be True or False, got {yaw!r}")
        params = self.scene_params(preset, overrides, drag)
        angle = math.radians(
            check_range("max_angle_deg", max_angle_deg, 0.0, MAX_ANGLE_DEG, lo_inclusive=False)
        )
        bounds = {"pull": pull_bounds(pull_range), "angle": (0.0, angle)}
        if yaw:
            most = check_range("max_yaw_deg", max_yaw_deg, 0.0, MAX_YAW_DEG, lo_inclusive=False)
            bounds["yaw"] = (-math.radians(most), math.radians(most))
        # The deepest pull of the box must be a valid hold (below the frame's top, above ground).
        YCatapult(params).pull_target(bounds["pull"][1], angle)
        super().__init__(
            params=params,
            bounds=bounds,
            render_mode=render_mode,
            target_range=target_range,
            reward_type=reward_type,
            hit_radius=hit_radius,
            domain_randomization=domain_randomization,
            randomization_scale=randomization_scale,
            fidelity=fidelity,
            launch_map_points=launch_map_points,
            launch_map_file=launch_map_file,
        )
