"""A stable-baselines3 ``VecEnv`` over a Gymnasium vector environment with same-step autoreset.

SB3 2.x steps its own ``VecEnv`` API (``reset()`` returning observations only, ``step`` returning
``(obs, rewards, dones, infos)`` with a list of per-env info dicts) and does not accept a
Gymnasium ``VectorEnv``. :class:`GymnasiumVecEnv` adapts one, e.g. the catapults' native vector
env::

    import gymnasium as gym
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import VecMonitor

    from agents.vec_env import GymnasiumVecEnv

    if __name__ == "__main__":  # the native env spawns its workers
        envs = gym.make_vec("catapult_env:YCatapult-v0", num_envs=4)
        model = PPO("MlpPolicy", VecMonitor(GymnasiumVecEnv(envs)))

It gives what SB3's ``DummyVecEnv`` gives over the same sub-environments: the observation after
a done is the reset's, ``infos[i]`` is the step's info with ``terminal_observation`` and
``TimeLimit.truncated``, ``reset_infos[i]`` the reset's info. Only same-step autoreset maps onto
SB3's API (with next-step autoreset every other step would be a reset SB3 does not expect), so
other vector envs are refused. Wrap it in ``VecMonitor`` for episode statistics.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from physics.extras import requires_extra

with requires_extra("rl"):
    import gymnasium as gym
    from gymnasium.vector import AutoresetMode
    from gymnasium.wrappers.vector import DictInfoToList
    from stable_baselines3.common.vec_env.base_vec_env import (
        VecEnv,
        VecEnvIndices,
        VecEnvObs,
        VecEnvStepReturn,
    )

__all__ = ["GymnasiumVecEnv"]

FINAL_KEYS = ("final_obs", "final_info")  # where same-step autoreset puts the ended episode


class GymnasiumVecEnv(VecEnv):
    """SB3's ``VecEnv`` API over ``envs``, a Gymnasium ``VectorEnv`` whose
    ``metadata["autoreset_mode"]`` is ``AutoresetMode.SAME_STEP``; closing it closes ``envs``.

    ``get_attr``, ``set_attr`` and ``env_method`` use the vector env's ``get_attr``,
    ``set_attr`` and ``call``; ``set_attr`` and ``env_method`` act on all slots only (Gymnasium
    reaches no subset), and ``env_is_wrapped`` reports False: the sub-environments are not
    reachable through the vector API, and the catapults' native vector env holds bare ones.
    """

    def __init__(self, envs: gym.vector.VectorEnv):
        if envs.metadata.get("autoreset_mode") != AutoresetMode.SAME_STEP:
            raise ValueError(
                "GymnasiumVecEnv needs a vector env with same-step autoreset "
                f"(metadata['autoreset_mode'] == AutoresetMode.SAME_STEP), got "
                f"{envs.metadata.get('autoreset_mode')!r}; e.g. gym.make_vec(id, n, "
                "vectorization_mode='sync', vector_kwargs={'autoreset_mode': "
                "AutoresetMode.SAME_STEP})"
            )
        self.envs: Any = envs  # get_attr, set_attr, call: not on the VectorEnv base class
        self._lists = DictInfoToList(envs)
        self._actions: np.ndarray | None = None
        super().__init__(envs.num_envs, envs.single_observation_space, envs.single_action_space)

    def reset(self) -> VecEnvObs:
        """Reset every slot with the seeds of :meth:`seed` and the options of
        :meth:`set_options` (used once each); slots with different options are reset in
        groups through ``options["reset_mask"]``."""
        groups: list[tuple[dict[str, Any], np.ndarray]] = []
        for options in self._options:
            if all(options != known for known, _ in groups):
                mask = np.array([o == options for o in self._options])
                groups.append((options, mask))
        reset_infos: list[dict[str, Any]] = [{} for _ in range(self.num_envs)]
        for options, mask in groups:
            masked = {**options, "reset_mask": mask} if len(groups) > 1 else options
            seeds: Any = list(self._seeds)  # one per slot, as vector envs take them
            obs, infos = self._lists.reset(seed=seeds, options=masked or None)
            for i in np.flatnonzero(mask):
                reset_infos[i] = infos[i]
        self.reset_infos = reset_infos
        self._reset_seeds()
        self._reset_options()
        return obs

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = actions

    def step_wait(self) -> VecEnvStepReturn:
        obs, rewards, terminated, truncated, infos = self._lists.step(self._actions)
        dones = terminated | truncated
        step_infos = []
        for i, info in enumerate(infos):
            if dones[i]:
                self.reset_infos[i] = {k: v for k, v in info.items() if k not in FINAL_KEYS}
                info = {**info["final_info"], "terminal_observation": info["final_obs"]}
            info["TimeLimit.truncated"] = bool(truncated[i] and not terminated[i])
            step_infos.append(info)
        return obs, rewards.astype(np.float32), dones, step_infos

    def close(self) -> None:
        self.envs.close()

    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        values = self.envs.get_attr(attr_name)
        return [values[i] for i in self._get_indices(indices)]

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        self._check_all(indices, "set_attr")
        self.envs.set_attr(attr_name, [value] * self.num_envs)

    def env_method(
        self, method_name: str, *method_args: Any, indices: VecEnvIndices = None, **method_kwargs
    ) -> list[Any]:
        self._check_all(indices, "env_method")
        return list(self.envs.call(method_name, *method_args, **method_kwargs))

    def env_is_wrapped(
        self, wrapper_class: type[gym.Wrapper], indices: VecEnvIndices = None
    ) -> list[bool]:
        return [False for _ in self._get_indices(indices)]

    def get_images(self) -> Sequence[np.ndarray | None]:
        raise NotImplementedError(
            "the vector env does not render; render a single env (render_mode='rgb_array')"
        )

    def _check_all(self, indices: VecEnvIndices, what: str) -> None:
        if sorted(self._get_indices(indices)) != list(range(self.num_envs)):
            raise ValueError(
                f"{what} reaches all {self.num_envs} slots of a Gymnasium vector env at once; "
                f"got indices={indices!r}"
            )
