"""Test structures shared by several test modules (geometry, coarse meshes, made-up curves,
short training configurations, an observation recorder and a scripted policy; no reference
results)."""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np

from physics import Model, Rectangle, RodNetwork, SolidCircle
from physics.materials import SEED_STEEL, STEEL

L = 1.0  # m, cantilever length
STRIP = Rectangle(width=0.03, thickness=0.0035)  # the seed steel strip, thickness along m1
JOINT_ROD = SolidCircle(0.005)  # the steel rods of the joint tests
# Coarse Y-catapult meshes (YParams overrides) for tests that need launches, not accuracy.
COARSE = {"stem_nodes": 5, "arm_nodes": 5, "string_nodes": 11}


def cantilever(n_nodes, *, planar=True, gravity=0.0, damping=0.0):
    """The seed strip, straight along +x from the origin, clamped at its start: (model, rod)."""
    net = RodNetwork(planar=planar)
    start, end = ([0.0, 0.0], [L, 0.0]) if planar else ([0.0, 0.0, 0.0], [L, 0.0, 0.0])
    hint = None if planar else [0.0, 0.0, 1.0]
    rod = net.add_rod(
        section=STRIP, material=SEED_STEEL, start=start, end=end, n_nodes=n_nodes, m1_hint=hint
    )
    net.clamp(rod, end="start")
    return Model(net, gravity=gravity, damping=damping), rod


def two_leg(n, turn_deg, length_1=1.0, length_2=1.0, flips=(False, False), planar=False,
            section=JOINT_ROD):  # fmt: skip
    """Leg 1 from (-L1, 0) to the joint at the origin, clamped at its far end; leg 2 from the
    joint to the tip at L2 (cos phi, sin phi), in the x-y plane (x-z coordinates when planar).
    ``flips`` reverse the direction in which each rod runs. Returns (model, tip node)."""
    phi = math.radians(turn_deg)
    net = RodNetwork(planar=planar)

    def point(x, y):
        return [x, y] if planar else [x, y, 0.0]

    joint = net.add_joint(point(0.0, 0.0))
    far, tip = point(-length_1, 0.0), point(length_2 * math.cos(phi), length_2 * math.sin(phi))
    hint = None if planar else [-math.sin(phi), math.cos(phi), 0.0]  # m1 in the frame's plane
    common = dict(section=section, material=STEEL, n_nodes=n)
    if flips[0]:
        leg_1 = net.add_rod(start=joint, end=far, m1_hint=None if planar else [0, 1, 0], **common)
        net.clamp(leg_1, "end")
    else:
        leg_1 = net.add_rod(start=far, end=joint, m1_hint=None if planar else [0, 1, 0], **common)
        net.clamp(leg_1, "start")
    if flips[1]:
        leg_2 = net.add_rod(start=tip, end=joint, m1_hint=hint, **common)
        tip_node = leg_2.nodes[0]
    else:
        leg_2 = net.add_rod(start=joint, end=tip, m1_hint=hint, **common)
        tip_node = leg_2.nodes[-1]
    return Model(net, gravity=0.0), tip_node


def y_network(n, fork_deg, stem=0.5, arm=0.3):
    """A Y in the x-z plane: stem clamped at the origin up to the joint, arms at +-fork/2."""
    half = math.radians(fork_deg) / 2
    net = RodNetwork()
    joint = net.add_joint([0.0, 0.0, stem])
    common = dict(section=JOINT_ROD, material=STEEL, n_nodes=n)
    stem_rod = net.add_rod(start=[0.0, 0.0, 0.0], end=joint, m1_hint=[1, 0, 0], **common)
    net.clamp(stem_rod)
    tips = []
    for side in (1.0, -1.0):
        end = [side * arm * math.sin(half), 0.0, stem + arm * math.cos(half)]
        normal = [math.cos(half), 0.0, -side * math.sin(half)]
        tips.append(net.add_rod(start=joint, end=end, m1_hint=normal, **common).nodes[-1])
    return Model(net, gravity=0.0), tips


def made_up_curves(seeds_per_algo: dict[str, int], steps: tuple[int, ...]):
    """Learning-curve rows (``studies.seeds.CURVE_COLUMNS``) of made-up runs: ``n`` seeds of
    each algorithm, evaluated at ``steps``, the median miss 1 / step + 0.01 seed (m)."""
    import pandas as pd

    return pd.DataFrame(
        [
            {
                "algo": algo,
                "seed": seed,
                "timesteps": step,
                "wall_s": 10.0 * step / 100 + seed,
                "median_miss": 1.0 / step + 0.01 * seed,
                "p95_miss": 2.0 / step,
                "mean_miss": 1.0 / step,
                "hit_rate": 0.5,
                "failures": 0,
            }
            for algo, n in seeds_per_algo.items()
            for seed in range(n)
            for step in steps
        ]
    )


def short_training(algo, out, env_id, env_kwargs, hyperparams):
    """A 64-step training run (:class:`agents.training.TrainConfig`) that evaluates and saves
    once, on 2 evaluation episodes: a smoke run of the multi-shot envs."""
    from agents.training import TrainConfig

    return TrainConfig(
        algo=algo,
        out=out,
        timesteps=64,
        env_id=env_id,
        env_kwargs=env_kwargs,
        eval_freq=64,
        n_eval_targets=2,
        save_freq=64,
        hyperparams=hyperparams,
        progress_bar=False,
    )


class Recorder(gym.Wrapper):
    """The observations the env returns, in order."""

    def __init__(self, env: gym.Env) -> None:
        super().__init__(env)
        self.seen: list[np.ndarray] = []

    def reset(self, **kwargs):
        obs, info = self.env.reset(**kwargs)
        self.seen.append(obs)
        return obs, info

    def step(self, action):
        out = self.env.step(action)
        self.seen.append(out[0])
        return out


class ScriptedModel:
    """A model's ``predict`` that records its arguments and plays fixed actions, with a state
    that counts the calls of the episode (as a recurrent policy's would carry)."""

    def __init__(self, actions: list[np.ndarray]) -> None:
        self.actions = actions
        self.calls: list[tuple[np.ndarray, object, bool]] = []

    def predict(self, obs, state=None, episode_start=None, deterministic=False):
        self.calls.append((obs.copy(), state, bool(episode_start[0])))
        count = 0 if state is None else state
        return self.actions[count % len(self.actions)], count + 1


def quiet(model):
    """``model`` (a Stable-Baselines3 algorithm) logging nowhere: without a logger of its own,
    every ``learn`` makes an empty folder in the system's temporary directory."""
    from stable_baselines3.common.logger import Logger

    model.set_logger(Logger(folder=None, output_formats=[]))
    return model
