"""``BeamCatapult-v0``: aim the beam catapult (``physics/scenes/beam.py``) at a target."""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

from catapult_env.base import CatapultEnv, pull_bounds
from physics.scenes.beam import (
    MAX_CLAMP_ANGLE_DEG,
    BeamCatapult,
)
from physics.validation import check_range


class BeamCatapultEnv(CatapultEnv):
    """
    ## Description

    The seed paper's beam catapult (``physics.scenes.beam``): a slender steel beam clamped on
    the ground, leaning back from the vertical by the clamp angle, with a bird on its tip. The
    agent chooses how far to pull the tip back (along the beam's normal) and the clamp angle;
    the scene solves the hold statically, lets go over 25 ms, follows the implicit planar rod
    dynamics until the bird separates from the tip and flies the bird to the ground, once per
    episode. The scene is planar: targets lie on the x axis (the clamp is the origin, x
    downrange, z up, m). A beam leaning far back throws the bird up and back: targets behind
    the clamp (x < 0) are part of the reachable set.

    ## Action Space

    ``Box(-1, 1, (2,), float32)``. Each component maps affinely onto its physical range,
    ``value = lo + (a + 1) (hi - lo) / 2``; actions outside [-1, 1] are clipped
    (``info["clipped"]``, ``info["action_clipped"]``) and NaN or inf raise ValueError.

    | Num | Action      | -1                  | +1                      | Unit |
    |-----|-------------|---------------------|-------------------------|------|
    | 0   | pull        | ``pull_range[0]``   | ``pull_range[1]``       | m    |
    |     |             | (0.1 m)             | (0.3 m)                 |      |
    | 1   | clamp angle | 0 (upright)         | ``max_angle_deg`` (80)  | deg  |

    ``info["physical_action"]`` holds the values passed to the scene (pull in m, clamp angle
    in rad).

    ## Observation Space

    ``Box(float32)``: the target, normalised, then the randomised scene parameters.

    | Num | Observation                    | Scaling                           | Min | Max |
    |-----|--------------------------------|-----------------------------------|-----|-----|
    | 0   | target downrange x (m)         | ``2 (x - lo) / (hi - lo) - 1``    | -5  | 5   |
    | 1-2 | bird mass, beam Young's        | ``(value / nominal - 1) / scale`` | -1  | 1   |
    |     | modulus, with randomisation    |                                   |     |     |

    ``(lo, hi)`` is the downrange interval of the reachable set (``env.reachable``): drawn
    targets give [-1, 1]; targets fixed through ``reset`` options may reach +-5. The
    observation after the step is the same target (the episode is over).

    ## Rewards

    ``reward_type="distance"`` (default): minus the miss distance ``d`` (m) from the landing
    point to the target, up to the miss scale ``C = max(abs(lo), abs(hi)) + 10`` m
    (``env.miss_scale``); a longer miss saturates smoothly, ``-C (1 + tanh((d - C) / C))``,
    never below ``-2 C``. ``reward_type="shaped"``: 1 within ``hit_radius`` of the target,
    ``exp(-(d - hit_radius) / hit_radius)`` beyond, in (0, 1]. ``env.reward(d)`` computes
    either.

    A launch that does not complete (the scene's status is not ``"ok"``: a solve failed, the
    bird never left the tip within the scene's ``max_time``, or its flight failed) ends the
    episode with ``info["failed"] = True``, the scene's message in ``info["message"]``, and a
    penalty below the reward of every completed launch, whatever it missed by:
    ``-(2 C + 10)`` m for ``"distance"``, -1 for ``"shaped"``. The observation stays the
    (finite) target and the environment stays usable.

    ## Starting State

    ``reset`` draws, from ``self.np_random`` only: with ``domain_randomization``, the bird's
    mass and the beam's Young's modulus, each uniform in ``nominal * (1 +- randomization_scale)``;
    then the target's downrange distance, uniform in ``(lo, hi)``.
    ``reset(options={"target": x})`` (m) fixes the target.

    The reachable interval, unless ``target_range=(lo, hi)`` gives it, is estimated at
    construction by launching a grid: the shortest and the longest pull, each at 4 clamp angles
    spread evenly from 0 to ``max_angle_deg`` (8 launches). With
    ``domain_randomization`` the grid is launched at each corner of the randomisation box and
    the interval is the one that all corners reach. The range is continuous in the action, so
    every distance between the grid's extremes is reached by some action in the box; the grid
    can miss a little of the true extremes. The landing points are cached per scene parameters
    within a process, so further environments of the same scene cost no launches. A given
    ``target_range`` is checked against the same grid (the nominal scene's, cached alike): it
    must overlap the grid's interval and lie within it widened by its own length on each side
    (ValueError otherwise).

    | preset  | randomisation | downrange (m)  |
    |---------|---------------|----------------|
    | default | no            | -0.96 to 2.89  |
    | default | 0.2           | -0.94 to 2.34  |

    ## Episode End

    Every episode is one launch: ``step`` returns ``terminated=True`` and ``truncated=False``.
    ``info`` holds ``target``, ``landing_point`` ([x, y, z] m), ``miss_distance`` (m), ``hit``,
    ``physical_action``, ``action_clipped``, ``clipped``, ``release`` (time s, position m,
    velocity m/s, launch angle deg), ``energies`` (J: stored, bird and beam kinetic, the hand's
    work, the balance error; and the efficiency), ``solver`` (steps, Newton iterations,
    rejected steps), ``fidelity``, ``status``, ``failed``, ``message``, ``warnings`` (e.g. a
    pull beyond the yield strain) and, with randomisation, ``scene_params``. A failed launch
    has no ``landing_point``, ``miss_distance`` or ``release``.
    With ``fidelity="launch_map"`` there is no ``release`` either, and ``energies`` and
    ``solver`` are empty: the map knows only the landing point.

    ## Vector Environments

    ``gym.make_vec("catapult_env:BeamCatapult-v0", num_envs=N)`` builds the native vector env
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
    >>> env = gym.make("catapult_env:BeamCatapult-v0", render_mode="rgb_array")
    >>> obs, info = env.reset(seed=0, options={"target": 1.5})
    ```

    * ``render_mode``: None, ``"rgb_array"`` (an (H, W, 3) uint8 frame of the beam at rest, at
      the hold and at separation, the flight and the target) or ``"human"`` (the same frame in a
      matplotlib window).
    * ``preset``: a key of ``physics.scenes.beam.PRESETS``, default ``"default"`` (the seed's
      1 m steel beam, 3 cm x 3.5 mm, a 10 g bird; ``"seed"`` uses the seed's numerics).
    * ``overrides``: dict of ``BeamParams`` fields replacing the preset's (e.g. ``n_nodes``,
      ``dt``), validated by the scene; anything but a dict (or None) is a ValueError.
    * ``drag``: air drag in flight; None (default) keeps the preset's.
    * ``pull_range``: (shortest, longest) pull in m, default (0.1, 0.3): below about 0.075 m a
      beam leaning back by 40 deg or more keeps the bird on its tip (no release), and each such
      launch runs to the scene's 1 s limit. The longest pull must stay within the scene's
      limit (0.8 beam lengths).
    * ``max_angle_deg``: largest clamp angle, default 80 (the scene's limit).
    * ``target_range``: (lo, hi) downrange interval in m; default None, estimated (above).
    * ``reward_type``: ``"distance"`` (default) or ``"shaped"``.
    * ``hit_radius``: m; default None, 2 % of ``hi - lo`` (0.08 m for the default interval).
    * ``domain_randomization``: randomise the bird's mass and the beam's Young's modulus
      (default False).
    * ``randomization_scale``: their relative half-range, default 0.2.
    * ``fidelity``: the physics used; each level's largest landing difference from ``"full"``
      and its speed-up are measured by ``python -m benchmarks.accuracy --fidelity`` and listed
      in ``docs/accuracy.md``. The beam is planar already (two coordinates per node, no twist)
      in every level.

      | fidelity       | what it drops                                   |
      |----------------|-------------------------------------------------|
      | ``full``       | nothing: the preset's rod simulation            |
      | ``coarse``     | time resolution: a step 4 times the preset's    |
      | ``adaptive``   | fixed steps: local error 1 um per step          |
      | ``launch_map`` | the simulation: a cubic spline of full launches |

      ``"launch_map"`` builds, at construction, a map of ``launch_map_points`` squared full
      launches over the action box (144 for the default 12; its build time is in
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

    scene_class = BeamCatapult
    randomized = ("bird_mass", "youngs_modulus")

    def __init__(
        self,
        render_mode: str | None = None,
        *,
        preset: str = "default",
        overrides: Mapping[str, Any] | None = None,
        drag: bool | None = None,
        pull_range: tuple[float, float] = (0.1, 0.3),
        max_angle_deg: float = MAX_CLAMP_ANGLE_DEG,
        target_range: tuple[float, float] | None = None,
        reward_type: str = "distance",
        hit_radius: float | None = None,
        domain_randomization: bool = False,
        randomization_scale: float = 0.2,
        fidelity: str = "full",
        launch_map_points: int = 12,
        launch_map_file: str | None = None,
    ) -> None:
        params = self.scene_params(preset, overrides, drag)
        # The modulus is randomised about the material's value, so it is made explicit.
        params = params.with_values(youngs_modulus=params.resolved_material.youngs_modulus)
        angle = math.radians(
            check_range(
                "max_angle_deg", max_angle_deg, 0.0, MAX_CLAMP_ANGLE_DEG, lo_inclusive=False
            )
        )
        super().__init__(
            params=params,
            bounds={"pull": pull_bounds(pull_range), "angle": (0.0, angle)},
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
