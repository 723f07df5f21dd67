"""The Gymnasium environments (catapult_env): registration, the API checkers of Gymnasium and
stable-baselines3, determinism, action and target handling, failed launches, rendering, vector
environments, a short SAC run and the seed's inverse method aimed through the action space.

The Y environment runs the realistic preset on coarse meshes (about 25 ms a launch); the beam
environment the seed's numerics (implicit Euler, dt = 10 ms: about 15 ms a launch).
"""

from __future__ import annotations

import math
import re
import subprocess
import sys
import warnings

import gymnasium as gym
import numpy as np
import pytest
from builders import COARSE, quiet
from gymnasium.utils.env_checker import check_env, data_equivalence
from gymnasium.utils.passive_env_checker import env_render_passive_checker
from stable_baselines3 import SAC
from stable_baselines3.common.env_checker import check_env as sb3_check_env
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.vec_env import SubprocVecEnv

import catapult_env
from agents.classical import seed_energy_pull
from catapult_env import FAILURE_MARGIN, SHAPED_FAILURE_REWARD, grid_landings

Y_ID, BEAM_ID = "YCatapult-v0", "BeamCatapult-v0"
Y_KWARGS = {"overrides": COARSE}
BEAM_KWARGS = {"preset": "seed"}


def y_env(**kwargs) -> gym.Env:
    return gym.make(Y_ID, **{**Y_KWARGS, **kwargs})


def assert_valid_observation(env: gym.Env, obs: np.ndarray) -> None:
    assert obs.dtype == np.float32
    assert np.all(np.isfinite(obs))
    assert obs in env.observation_space


# ---------------------------------------------------------------------------------- registration
def test_import_registers_both_ids_with_entry_point_strings():
    assert catapult_env.__name__ == "catapult_env"
    for env_id, entry_point in (
        (Y_ID, "catapult_env.ycatapult_env:YCatapultEnv"),
        (BEAM_ID, "catapult_env.beam_env:BeamCatapultEnv"),
    ):
        assert gym.spec(env_id).entry_point == entry_point


def test_module_prefix_makes_the_env_in_a_fresh_interpreter():
    code = (
        "import sys, gymnasium as gym\n"
        "assert 'catapult_env' not in sys.modules\n"
        "env = gym.make('catapult_env:YCatapult-v0', target_range=(1.0, 20.0))\n"
        "print(type(env.unwrapped).__name__)\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "YCatapultEnv"


# ---------------------------------------------------------------------------------- checkers
@pytest.mark.parametrize(
    ("env_id", "kwargs"),
    [
        (Y_ID, Y_KWARGS),
        (Y_ID, {**Y_KWARGS, "yaw": True, "domain_randomization": True, "reward_type": "shaped"}),
        (BEAM_ID, BEAM_KWARGS),
    ],
)
def test_gymnasium_and_sb3_checkers_pass_without_warnings(env_id, kwargs):
    env = gym.make(env_id, **kwargs)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        # Rendering is checked in rgb_array mode below; human mode would open a window.
        check_env(env.unwrapped, skip_render_check=True)
        sb3_check_env(env)
    env.close()


def test_rgb_array_frames_after_reset_and_step():
    env = y_env(render_mode="rgb_array", yaw=True)
    env.reset(seed=1)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        before = env_render_passive_checker(env)
    env.step(np.array([0.5, 0.2, -0.5]))
    after = env.render()
    for frame in (before, after):
        assert frame.dtype == np.uint8
        assert frame.ndim == 3 and frame.shape[2] == 3 and frame.shape[0] > 100
    assert after.shape == before.shape
    assert np.any(after != before)  # the launch is drawn


# ---------------------------------------------------------------------------------- behaviour
def test_same_seed_target_and_action_give_identical_results():
    action = np.array([0.3, -0.1], dtype=np.float32)
    runs = []
    for _ in range(2):
        env = y_env()
        obs0, _ = env.reset(seed=7)
        runs.append((obs0, *env.step(action)))
        env.reset(seed=7, options={"target": 12.0})
        runs.append(env.step(action))
    first, second = runs[0], runs[2]
    assert data_equivalence(first, second, exact=True)
    assert data_equivalence(runs[1], runs[3], exact=True)
    assert isinstance(first[2], float) and first[3] is True and first[4] is False


def test_episode_is_one_launch_with_the_documented_info():
    env = y_env()
    obs, info = env.reset(seed=0, options={"target": 10.0})
    lo, hi = env.unwrapped.reachable.downrange
    assert obs[0] == pytest.approx(2 * (10.0 - lo) / (hi - lo) - 1, rel=1e-6)
    obs_after, reward, terminated, truncated, info = env.step(np.array([0.4, 0.0]))
    assert (terminated, truncated) == (True, False)
    assert np.array_equal(obs_after, obs)
    assert reward == pytest.approx(-info["miss_distance"])
    assert info["miss_distance"] == pytest.approx(math.dist(info["landing_point"][:2], (10.0, 0.0)))
    assert info["failed"] is False and info["fidelity"] == "full"
    assert set(info["physical_action"]) == {"pull", "angle"}
    assert info["energies"]["stored"] > info["energies"]["bird_kinetic"] > 0.0
    assert info["release"]["velocity"].shape == (3,)
    assert info["solver"]["steps"] > 0
    assert "wall_time" not in info["solver"]


def test_nan_and_inf_actions_raise_and_the_env_stays_usable():
    env = y_env()
    env.reset(seed=0)
    for bad in ([math.nan, 0.0], [0.0, math.inf]):
        with pytest.raises(ValueError, match="finite"):
            env.step(np.array(bad, dtype=np.float32))
    assert env.step(np.zeros(2, dtype=np.float32))[4]["failed"] is False


def test_out_of_range_action_is_clipped_and_reported():
    env = y_env()
    env.reset(seed=0, options={"target": 5.0})
    *_, info = env.step(np.array([3.0, -2.0], dtype=np.float32))
    assert info["clipped"] is True
    assert info["action_clipped"].tolist() == [1.0, -1.0]
    low, high = env.unwrapped.bounds["pull"]
    assert info["physical_action"] == {"pull": pytest.approx(high), "angle": 0.0}
    env.reset(seed=0, options={"target": 5.0})
    *_, inside = env.step(np.array([1.0, -1.0], dtype=np.float32))
    assert inside["clipped"] is False
    assert inside["landing_point"].tolist() == info["landing_point"].tolist()
    assert low > 0.0


def test_shaped_reward_is_one_on_the_landing_point():
    env = y_env(reward_type="shaped")
    action = np.array([0.2, 0.1], dtype=np.float32)
    env.reset(seed=0, options={"target": 8.0})
    *_, info = env.step(action)
    landing = float(info["landing_point"][0])
    env.reset(seed=0, options={"target": landing})
    _, reward, _, _, info = env.step(action)
    assert reward == 1.0 and info["hit"] is True
    env.reset(seed=0, options={"target": landing + 3 * env.unwrapped.hit_radius})
    _, reward, _, _, info = env.step(action)
    assert reward == pytest.approx(math.exp(-2.0), rel=1e-6) and info["hit"] is False


def test_failed_solve_gives_penalty_finite_obs_and_a_usable_env():
    # The tension-only band goes slack on the way to a 30 degree yawed pull: the static solve
    # fails (see the max_yaw_deg argument).
    env = y_env(yaw=True, max_yaw_deg=30.0, target_range=(1.0, 20.0))
    obs, _ = env.reset(seed=0)
    action = env.unwrapped.normalised_action(
        pull=0.1, angle=math.radians(40.0), yaw=math.radians(30.0)
    )
    obs, reward, terminated, truncated, info = env.step(action)
    assert info["failed"] is True and info["status"] == "failed"
    assert "static solve failed" in info["message"]
    assert reward == -(2 * (20.0 + FAILURE_MARGIN) + FAILURE_MARGIN)
    assert "landing_point" not in info and info["hit"] is False
    assert_valid_observation(env, obs)
    assert (terminated, truncated) == (True, False)
    env.reset(seed=1)
    assert env.step(np.zeros(3, dtype=np.float32))[4]["failed"] is False


def test_launch_without_release_is_a_failure_with_the_shaped_penalty():
    with pytest.warns(UserWarning, match="taken as given"):  # no launch of the check completes
        env = y_env(
            overrides={**COARSE, "max_time": 1e-3}, target_range=(1.0, 20.0), reward_type="shaped"
        )
    env.reset(seed=0)
    obs, reward, *_, info = env.step(np.zeros(2, dtype=np.float32))
    assert info["failed"] is True and info["status"] == "no_release"
    assert reward == SHAPED_FAILURE_REWARD
    assert_valid_observation(env, obs)


def test_target_options_are_checked():
    env = y_env()
    obs, info = env.reset(seed=0, options={"target": (4.0, 0.0)})
    assert info["target"].tolist() == [4.0, 0.0]
    for options, match in (
        ({"target": (4.0, 1.0)}, "yaw"),
        ({"target": 1e4}, "observation space"),
        ({"target": math.nan}, "finite"),
        ({"aim": 4.0}, "unknown reset option"),
    ):
        with pytest.raises(ValueError, match=match):
            env.reset(options=options)


def test_arguments_are_validated():
    with pytest.raises(ValueError, match=r"fidelity must be one of \['full', 'coarse'"):
        y_env(fidelity="reduced")
    with pytest.raises(ValueError, match="reward_type"):
        y_env(reward_type="hit")
    with pytest.raises(ValueError, match="preset"):
        y_env(preset="toy")
    with pytest.raises(ValueError, match="unknown y parameter"):
        y_env(overrides={"bird_size": 1.0})
    with pytest.raises(ValueError, match="below the ground"):
        y_env(pull_range=(0.03, 0.65), max_angle_deg=80.0)


# ---------------------------------------------------------------------------------- targets
def test_reachable_set_is_a_cached_grid_and_targets_come_from_it():
    env = y_env(yaw=True)
    reach = env.unwrapped.reachable
    assert reach.launches == 16 and reach.failures == 0
    lo, hi = reach.downrange
    assert 0.0 < lo < 1.0 and 15.0 < hi < 30.0
    assert math.radians(10.0) <= reach.bearing < math.radians(20.0)
    hits = grid_landings.cache_info().hits
    y_env(yaw=True)
    assert grid_landings.cache_info().hits == hits + 2  # no launch for the second env
    for seed in range(20):
        obs, info = env.reset(seed=seed)
        x, y = info["target"]
        assert lo <= math.hypot(x, y) <= hi and abs(math.atan2(y, x)) <= reach.bearing
        assert np.all(np.abs(obs) <= 1.0 + 1e-3)


def test_domain_randomization_draws_parameters_into_the_observation():
    env = y_env(domain_randomization=True, target_range=(1.0, 15.0))
    nominal = env.unwrapped.nominal
    masses = set()
    for seed in range(3):
        obs, info = env.reset(seed=seed)
        params = info["scene_params"]
        assert obs.shape == (3,) and np.all(np.abs(obs[1:]) <= 1.0)
        assert obs[1] == pytest.approx((params["bird_mass"] / nominal["bird_mass"] - 1) / 0.2)
        masses.add(params["bird_mass"])
    assert len(masses) == 3
    assert env.step(np.zeros(2, dtype=np.float32))[4]["scene_params"] == params


def test_seed_energy_pull_through_the_action_space_lands_near_the_target():
    env = y_env()
    target, angle = 10.0, math.radians(45.0)
    env.reset(seed=0, options={"target": target})
    pull = seed_energy_pull(env.unwrapped._scene, target, angle)
    action = env.unwrapped.normalised_action(pull=pull, angle=angle)
    *_, info = env.step(action)
    assert info["physical_action"]["pull"] == pytest.approx(pull, rel=1e-6)
    assert math.isfinite(info["miss_distance"])
    assert info["miss_distance"] < 0.1 * target  # the method ignores drag and efficiency


def test_beam_env_steps_on_the_x_axis():
    env = gym.make(BEAM_ID, **BEAM_KWARGS)
    obs, info = env.reset(seed=0)
    assert obs.shape == (1,) and info["target"][1] == 0.0
    *_, info = env.step(np.array([1.0, -0.5], dtype=np.float32))
    assert info["failed"] is False and info["landing_point"][1] == 0.0
    assert info["physical_action"]["pull"] == pytest.approx(0.3)
    assert info["physical_action"]["angle"] == pytest.approx(math.radians(20.0))


# ---------------------------------------------------------------------------------- vectors
def test_async_make_vec_steps_two_envs():
    envs = gym.make_vec(Y_ID, num_envs=2, vectorization_mode="async", **Y_KWARGS)
    try:
        obs, _ = envs.reset(seed=0)
        obs, rewards, terminated, truncated, infos = envs.step(np.zeros((2, 2), np.float32))
    finally:
        envs.close()
    assert obs.shape == (2, 1) and rewards.shape == (2,)
    assert terminated.all() and not truncated.any()
    assert not infos["failed"].any()


def test_sb3_subprocess_vec_env_steps_two_envs():
    # forkserver workers start fresh: the prefixed id imports the package there.
    envs = make_vec_env(
        f"catapult_env:{Y_ID}", n_envs=2, vec_env_cls=SubprocVecEnv, env_kwargs=Y_KWARGS
    )
    try:
        envs.reset()
        _, rewards, dones, infos = envs.step(np.zeros((2, 2), np.float32))
    finally:
        envs.close()
    assert rewards.shape == (2,) and dones.all()
    assert all(not info["failed"] for info in infos)


def test_sac_trains_for_a_few_hundred_steps():
    env = y_env()
    model = quiet(
        SAC(
            "MlpPolicy",
            env,
            learning_starts=20,
            batch_size=32,
            policy_kwargs={"net_arch": [32, 32]},
            seed=0,
            device="cpu",
        )
    )
    model.learn(total_timesteps=200)
    action, _ = model.predict(env.reset(seed=0)[0], deterministic=True)
    assert action.shape == (2,) and np.all(np.abs(action) <= 1.0)


# ---------------------------------------------------------------------------------- reliability
@pytest.mark.parametrize(
    "kwargs",
    [
        {},
        {"yaw": True, "max_yaw_deg": 30.0, "target_range": (0.13, 2.0)},
        {"target_range": (5.0, 6.0)},
        {"reward_type": "shaped", "target_range": (0.5, 1.0)},
    ],
)
def test_failure_penalty_is_below_every_completed_reward(kwargs):
    env = y_env(**kwargs).unwrapped
    penalty = env.reward(None)
    misses = np.concatenate([[0.0], np.geomspace(1e-6, 1e12, 400)])
    rewards = np.array([env.reward(float(m)) for m in misses])
    assert np.all(rewards > penalty)
    assert np.all(np.diff(rewards) <= 0.0)  # a longer miss never pays more


def test_a_failed_launch_pays_less_than_the_longest_shot_at_a_near_target():
    # Targets from 0.13 to 2 m while the box throws to 23.8 m: the longest shot misses the
    # nearest target by over 20 m, more than the target interval suggests.
    env = y_env(yaw=True, max_yaw_deg=30.0, target_range=(0.13, 2.0))
    env.reset(seed=0, options={"target": (0.13, 0.0)})
    action = env.unwrapped.normalised_action(pull=0.3, angle=math.radians(43.0), yaw=0.0)
    _, far, *_, info = env.step(action)
    assert info["failed"] is False and info["miss_distance"] > 20.0
    env.reset(seed=0, options={"target": (0.13, 0.0)})
    slack = env.unwrapped.normalised_action(
        pull=0.1, angle=math.radians(40.0), yaw=math.radians(30.0)
    )
    _, failed, *_, info = env.step(slack)
    assert info["failed"] is True
    assert failed < far


def test_float64_actions_inside_the_box_are_not_reported_clipped():
    env = y_env()
    env.reset(seed=0)
    *_, info = env.step(np.array([0.1, 0.2]))
    assert info["clipped"] is False
    *_, info = env.step(np.array([0.1, 1.0 + 1e-12]))
    assert info["clipped"] is True


@pytest.mark.parametrize("pull_range", [(0.03, 0.3), (0.06, 0.3), (0.1, 0.3), (0.03, 0.15)])
def test_yawed_target_fan_follows_the_largest_yaw_over_pull_ranges(pull_range):
    # A yawed band throws the bird along the yaw; short, steep shots land near the base at any
    # bearing, and one of them must not narrow the fan of the whole box.
    env = y_env(yaw=True, pull_range=pull_range).unwrapped
    assert 0.8 * math.radians(10.0) < env.reachable.bearing < 1.5 * math.radians(10.0)
    assert re.search(r"m, bearing=\d+\.?\d* deg", repr(env.reachable))


def test_absurd_target_ranges_are_refused_and_plausible_ones_kept():
    for absurd in ((0.0, 1e9), (30.0, 40.0), (-50.0, 1.0)):
        with pytest.raises(ValueError, match="does not fit the action box"):
            y_env(target_range=absurd)
    assert y_env(target_range=(0.13, 2.0)).unwrapped.reachable.downrange == (0.13, 2.0)


def test_bad_overrides_render_before_reset_and_launch_map_files_are_clear_errors(tmp_path):
    for overrides in (["bird_mass=0.1"], [1, 2], "bird_mass=0.1"):
        with pytest.raises(ValueError, match="overrides must be a dict"):
            y_env(overrides=overrides, target_range=(1.0, 20.0))
    unwrapped = catapult_env.ycatapult_env.YCatapultEnv(
        render_mode="rgb_array", overrides=COARSE, target_range=(1.0, 20.0)
    )
    with pytest.raises(gym.error.ResetNeeded, match="reset"):
        unwrapped.render()
    garbage = tmp_path / "garbage.npz"
    garbage.write_text("not a launch map")
    np.savez(tmp_path / "other.npz", x=np.zeros(2))
    for path, match in ((garbage, "not an npz file"), (tmp_path / "other.npz", "not a launch map")):
        with pytest.raises(ValueError, match=match):
            y_env(fidelity="launch_map", launch_map_points=4, launch_map_file=str(path))
