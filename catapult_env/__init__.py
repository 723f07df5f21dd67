"""Gymnasium environments for the elastic catapults: aim one launch at a target on the ground.

``import catapult_env`` registers three environments, each with a native vector environment as its
``vector_entry_point``:

* ``YCatapult-v0``: :class:`catapult_env.ycatapult_env.YCatapultEnv`, the Y catapult
  (``physics/scenes/ycatapult.py``); :class:`catapult_env.vector.YCatapultVectorEnv`;
* ``BeamCatapult-v0``: :class:`catapult_env.beam_env.BeamCatapultEnv`, the beam catapult
  (``physics/scenes/beam.py``); :class:`catapult_env.vector.BeamCatapultVectorEnv`;
* ``YCatapultMultiShot-v0``: :class:`catapult_env.multishot.YCatapultMultiShotEnv`, up to five
  shots of the Y catapult at one target under a hidden band modulus, bird mass and wind;
  :class:`catapult_env.vector.YCatapultMultiShotVectorEnv`.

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

All three are built on :class:`catapult_env.base.CatapultEnv`, which holds what they share:
one-step episodes (the multi-shot env adds its history of shots), the affine action map, the
reachable set of targets (:mod:`physics.scenes.reach`), rewards, domain randomisation and
infos; its frames are drawn by
:mod:`catapult_env.rendering`. Any scene of the :class:`~physics.scenes.base.Scene` protocol can
be wrapped: a subclass names the scene, the parameters to randomise and the action box.
"""

from physics.extras import requires_extra

with requires_extra("env"):  # before the modules that import gymnasium
    import gymnasium as gym

from catapult_env.base import (
    FAILURE_MARGIN,
    LAUNCH_MAP,
    REWARD_TYPES,
    SHAPED_FAILURE_REWARD,
    BareLaunch,
    CatapultEnv,
    cached_launch_map,
    pull_bounds,
)
from physics.scenes.reach import Reach, grid_landings

__all__ = [
    "FAILURE_MARGIN",
    "LAUNCH_MAP",
    "REWARD_TYPES",
    "SHAPED_FAILURE_REWARD",
    "BareLaunch",
    "CatapultEnv",
    "Reach",
    "cached_launch_map",
    "grid_landings",
    "pull_bounds",
]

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
gym.register(
    id="YCatapultMultiShot-v0",
    entry_point="catapult_env.multishot:YCatapultMultiShotEnv",
    vector_entry_point="catapult_env.vector:YCatapultMultiShotVectorEnv",
)
