"""``YCatapultMultiShot-v0`` (catapult_env.multishot): registration, the checkers of Gymnasium
and stable-baselines3, determinism under a seed, hidden parameters kept out of the observation,
reward and termination semantics, failed launches, bad arguments, the vector env, and a short
SAC run.

The Y catapult runs the realistic preset on coarse meshes (about 25 ms a launch). The reachable
set of the default priors is estimated once per process (16 corners of 16 launches, cached);
tests that do not need it give ``target_range``.
"""

from __future__ import annotations

import math
import subprocess
import sys
import warnings

import gymnasium as gym
import numpy as np
import pytest
from builders import COARSE, quiet
from gymnasium.utils.env_checker import check_env, data_equivalence
from stable_baselines3 import SAC
from stable_baselines3.common.env_checker import check_env as sb3_check_env

import catapult_env  # noqa: F401  (registers the ids)
from catapult_env import FAILURE_MARGIN
from catapult_env.multishot import HIDDEN, LANDING_LIMIT, YCatapultMultiShotEnv

ENV_ID = "YCatapultMultiShot-v0"
QUICK = {"overrides": COARSE, "target_range": (1.0, 10.0)}  # no grid over the prior's corners
CALM = {"string_youngs_modulus": 1.5e6, "bird_mass": 0.02, "tail_wind": 0.0, "cross_wind": 0.0}


def make(**kwargs) -> YCatapultMultiShotEnv:
    return YCatapultMultiShotEnv(**{**QUICK, **kwargs})


def slot(env: YCatapultMultiShotEnv, obs: np.ndarray, j: int) -> np.ndarray:
    start = len(env._normalised_target(env._target)) + 1 + j * env.slot_size
    return obs[start : start + env.slot_size]


# ---------------------------------------------------------------------------------- registration
def test_registered_with_its_vector_entry_point_and_made_by_the_prefixed_id():
    spec = gym.spec(ENV_ID)
    assert spec.entry_point == "catapult_env.multishot:YCatapultMultiShotEnv"
    assert spec.vector_entry_point == "catapult_env.vector:YCatapultMultiShotVectorEnv"
    code = (
        "import sys, gymnasium as gym\n"
        "assert 'catapult_env' not in sys.modules\n"
        f"env = gym.make('catapult_env:{ENV_ID}', target_range=(1.0, 10.0))\n"
        "print(type(env.unwrapped).__name__, env.action_space.shape)\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "YCatapultMultiShotEnv (3,)"


@pytest.mark.parametrize(
    "kwargs",
    [{}, {"yaw": False, "reward_type": "shaped", "max_shots": 3, "cross_wind_range": (0, 0)}],
)
def test_gymnasium_and_sb3_checkers_pass_without_warnings(kwargs):
    env = gym.make(ENV_ID, **{"overrides": COARSE, **kwargs})
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(env.unwrapped, skip_render_check=True)
        sb3_check_env(env)
    env.close()


def test_default_reach_is_what_every_corner_of_the_priors_reaches():
    env = YCatapultMultiShotEnv(overrides=COARSE)
    nominal = gym.make("YCatapult-v0", overrides=COARSE, yaw=True).unwrapped
    assert env.reachable.launches == 16 * 16 and env.reachable.failures == 0
    lo, hi = env.reachable.downrange
    assert nominal.reachable.downrange[0] < lo < hi < nominal.reachable.downrange[1]
    # The weakest corner (soft band, heavy bird, head wind) cannot reach beyond hi.
    bounds = env.hidden_bounds()
    weak = {
        "string_youngs_modulus": bounds["string_youngs_modulus"][0],
        "bird_mass": bounds["bird_mass"][1],
        "tail_wind": bounds["tail_wind"][0],
        "cross_wind": 0.0,
    }
    env.reset(seed=0, options={"hidden": weak, "target": hi})
    farthest = env.normalised_action(pull=0.3, angle=math.radians(40.0), yaw=0.0)
    info = env.step(farthest)[4]
    assert info["landing_point"][0] < hi * 1.05


# ---------------------------------------------------------------------------------- seeds
def test_same_seed_and_actions_give_identical_episodes():
    actions = [np.array([0.2, -0.1, 0.3]), np.array([0.4, -0.1, 0.0]), np.array([0.1, 0.0, -0.2])]
    runs = []
    for _ in range(2):
        env = make(max_shots=3)
        steps = [env.reset(seed=11)]
        steps += [env.step(a) for a in actions]
        runs.append(steps)
    assert data_equivalence(runs[0], runs[1], exact=True)
    other = make(max_shots=3)
    _, info = other.reset(seed=12)
    assert info["hidden"] != runs[0][0][1]["hidden"]


def test_hidden_parameters_are_in_info_and_never_in_the_observation():
    env = make(max_shots=3)
    windy = {"string_youngs_modulus": 1.1e6, "bird_mass": 0.025, "tail_wind": -2.5, "cross_wind": 2}
    obs_calm, info_calm = env.reset(seed=3, options={"hidden": CALM})
    obs_windy, info_windy = env.reset(seed=3, options={"hidden": windy})
    obs_drawn, info_drawn = env.reset(seed=3)
    assert info_calm["hidden"] == CALM and info_windy["hidden"] == windy
    assert set(info_drawn["hidden"]) == set(HIDDEN)
    assert np.array_equal(obs_calm, obs_windy) and np.array_equal(obs_calm, obs_drawn)
    # Priors of other widths draw other parameters from the same seed, and the same target.
    narrow = make(max_shots=3, modulus_range=(1.0, 1.0), tail_wind_range=(0.0, 0.0))
    obs_narrow, info_narrow = narrow.reset(seed=3)
    assert np.array_equal(obs_narrow, obs_drawn) and info_narrow["hidden"] != info_drawn["hidden"]

    # After a shot the observations differ only in where it landed.
    action = np.array([0.3, -0.1, 0.2], dtype=np.float32)
    env.reset(seed=3, options={"hidden": CALM})
    after_calm, *_, info_a = env.step(action)
    env.reset(seed=3, options={"hidden": windy})
    after_windy, *_, info_b = env.step(action)
    differ = np.flatnonzero(after_calm != after_windy)
    landing = slot(env, np.arange(len(after_calm)), 0)[-2:]
    assert set(differ) == set(landing)
    assert info_a["hidden"] == CALM and info_b["hidden"] == windy


def test_observation_holds_target_shot_index_actions_and_landings():
    env = make(max_shots=3)
    obs, info = env.reset(seed=5, options={"target": (6.0, 0.5)})
    assert np.allclose(obs[:2], env._normalised_target(np.array([6.0, 0.5])))
    assert obs[2] == 0.0 and not np.any(obs[3:])
    action = np.array([0.2, -0.2, 0.1], dtype=np.float32)
    obs, _, _, _, info = env.step(action)
    assert obs[2] == pytest.approx(1 / 3)
    first = slot(env, obs, 0)
    assert first[0] == 1.0 and first[1] == 1.0
    assert np.array_equal(first[2:5], action)
    lo, hi = env.reachable.downrange
    x, y = info["landing_point"][:2]
    lateral = env.reachable.farthest * math.sin(env.reachable.bearing)
    expected = [(x - 0.5 * (lo + hi)) / (0.5 * (hi - lo)), y / lateral]
    assert np.allclose(first[5:], np.clip(expected, -LANDING_LIMIT, LANDING_LIMIT), atol=1e-6)
    assert not np.any(slot(env, obs, 1)) and not np.any(slot(env, obs, 2))
    assert obs in env.observation_space


# ---------------------------------------------------------------------------------- rewards
def landing_of(env: YCatapultMultiShotEnv, action: np.ndarray, hidden: dict) -> np.ndarray:
    env.reset(seed=0, options={"hidden": hidden})
    return env.step(action)[4]["landing_point"][:2]


@pytest.mark.parametrize("reward_type", ["distance", "shaped"])
def test_a_hit_terminates_the_episode(reward_type):
    env = make(reward_type=reward_type)
    action = np.array([0.3, 0.0, 0.4], dtype=np.float32)
    point = landing_of(env, action, CALM)
    env.reset(seed=1, options={"hidden": CALM, "target": point})
    obs, reward, terminated, truncated, info = env.step(action)
    assert info["hit"] and info["miss_distance"] < 1e-9 and info["shot"] == 1
    assert (terminated, truncated) == (True, False)
    assert reward == pytest.approx(0.0, abs=1e-9)  # -miss, or the shaped reward's hit, 1 - 1
    with pytest.raises(gym.error.ResetNeeded):
        env.step(action)


def test_misses_are_rewarded_by_minus_the_miss_and_the_last_shot_truncates():
    env = make(max_shots=2)
    action = np.array([-0.5, 0.0, 0.0], dtype=np.float32)
    near = landing_of(env, action, CALM)
    env.reset(seed=1, options={"hidden": CALM, "target": (near[0] + 2.0, 0.0)})
    for shot in (1, 2):
        _, reward, terminated, truncated, info = env.step(action)
        assert info["shot"] == shot and not info["hit"] and info["miss_distance"] > 1.9
        assert reward == -info["miss_distance"]
        assert (terminated, truncated) == (False, shot == 2)
    with pytest.raises(gym.error.ResetNeeded):
        env.step(action)


def test_shaped_misses_cost_less_than_failing_and_never_pay():
    env = make(reward_type="shaped", hit_radius=0.1)
    assert env.reward(0.05) == 0.0
    assert env.reward(0.2) == pytest.approx(math.exp(-1.0) - 1.0)
    assert -1.0 <= env.reward(50.0) < env.reward(0.5) < 0.0 and env.reward(None) == -2.0


def test_a_failed_launch_uses_its_shot_and_the_episode_goes_on():
    # The tension-only band goes slack on the way to a 30 degree yawed pull (YCatapult-v0).
    env = make(max_yaw_deg=30.0, max_shots=3)
    env.reset(seed=0)
    action = env.normalised_action(pull=0.1, angle=math.radians(40.0), yaw=math.radians(30.0))
    obs, reward, terminated, truncated, info = env.step(action)
    assert info["failed"] is True and info["status"] == "failed"
    assert "landing_point" not in info and info["hit"] is False and info["shot"] == 1
    assert reward == -(2 * (10.0 + FAILURE_MARGIN) + FAILURE_MARGIN)
    assert (terminated, truncated) == (False, False)
    first = slot(env, obs, 0)
    assert first[0] == 1.0 and first[1] == 0.0 and not np.any(first[-2:])
    assert obs in env.observation_space
    assert env.step(np.zeros(3, dtype=np.float32))[4]["failed"] is False


# ---------------------------------------------------------------------------------- arguments
@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"modulus_range": (0.0, 1.3)}, r"modulus_range must be .* 0 < lo <= hi <= 3"),
        ({"modulus_range": (1.3, 0.7)}, "modulus_range"),
        ({"mass_range": (0.5, 4.0)}, r"mass_range must be .* <= 3"),
        ({"tail_wind_range": (-20.0, 3.0)}, r"tail_wind_range must be .* -10 <= lo <= hi <= 10"),
        ({"cross_wind_range": (3.0, -3.0)}, "cross_wind_range"),
        ({"cross_wind_range": (0.0, math.nan)}, "cross_wind_range"),
        ({"max_shots": 0}, "max_shots"),
        ({"hit_radius": -0.1}, "hit_radius"),
        ({"fidelity": "launch_map"}, "launch_map"),
        ({"drag": False}, "drag=True"),
        ({"reward_type": "sparse"}, "reward_type"),
    ],
)
def test_bad_arguments_are_value_errors_naming_them(kwargs, message):
    with pytest.raises(ValueError, match=message):
        make(**kwargs)


def test_calm_is_the_nominal_scene():
    assert make().nominal_hidden == CALM


def test_no_wind_without_drag_is_accepted():
    env = make(drag=False, tail_wind_range=(0.0, 0.0), cross_wind_range=(0.0, 0.0))
    assert env.reset(seed=0)[1]["hidden"]["tail_wind"] == 0.0


@pytest.mark.parametrize(
    ("options", "message"),
    [
        ({"hidden": {"gravity": 9.0}}, "unknown hidden"),
        ({"hidden": {"bird_mass": 1.0}}, r"hidden\['bird_mass'\] must lie in"),
        ({"hidden": {"tail_wind": math.inf}}, "tail_wind"),
        ({"hidden": [1.0]}, "must be a dict"),
        ({"wind": 1.0}, "unknown reset option"),
    ],
)
def test_bad_reset_options_are_value_errors(options, message):
    with pytest.raises(ValueError, match=message):
        make().reset(seed=0, options=options)


# ---------------------------------------------------------------------------------- vectors
def test_make_vec_resets_ended_episodes_in_the_same_step():
    vector = gym.make_vec(f"catapult_env:{ENV_ID}", num_envs=2, workers=0, max_shots=2, **QUICK)
    try:
        obs, info = vector.reset(seed=0)
        assert obs.shape == (2, *vector.single_observation_space.shape)
        assert info["_hidden"].all()
        actions = np.zeros((2, 3), dtype=np.float32)
        obs, _, terminated, truncated, info = vector.step(actions)
        assert np.allclose(obs[:, 2], 0.5) and "final_info" not in info
        obs, rewards, terminated, truncated, info = vector.step(actions)
        ended = terminated | truncated
        assert ended.all() and np.all(obs[:, 2] == 0.0)  # the next episodes' first observation
        assert info["_final_info"].all()
        assert np.allclose(rewards, -info["final_info"]["miss_distance"])
    finally:
        vector.close()


# ---------------------------------------------------------------------------------- training
@pytest.fixture
def one_torch_thread():
    """Torch's threads fight over shared cores for a net this small: one is ten times faster."""
    import torch

    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(threads)


def test_sac_trains_for_a_hundred_shots(one_torch_thread):
    env = make(fidelity="coarse")
    model = quiet(
        SAC(
            "MlpPolicy",
            env,
            learning_starts=50,
            batch_size=32,
            policy_kwargs={"net_arch": [32, 32]},
            seed=0,
            device="cpu",
        )
    )
    model.learn(total_timesteps=100)
    action, _ = model.predict(env.reset(seed=0)[0], deterministic=True)
    assert action.shape == (3,) and np.all(np.abs(action) <= 1.0)


# ---------------------------------------------------------------------------------- rebuilt
def test_observation_of_rebuilds_every_step_observation_from_what_was_seen():
    # A 30-degree yaw at a 40-degree pull fails (above): the rebuilt slot of a failed launch too.
    env = make(max_yaw_deg=30.0, max_shots=3)
    obs, info = env.reset(seed=3)
    target, fired = info["target"], []
    assert np.array_equal(env.observation_of(target, fired), obs)
    failing = env.normalised_action(pull=0.1, angle=math.radians(40.0), yaw=math.radians(30.0))
    for action in (np.array([0.3, -0.1, 0.2], np.float32), failing, np.zeros(3, np.float32)):
        obs, _, _, _, info = env.step(action)
        fired.append((action, info.get("landing_point")))
        assert np.array_equal(env.observation_of(target, fired), obs)
    assert fired[1][1] is None  # the failed launch, rebuilt with its flags
    with pytest.raises(ValueError, match="at most max_shots = 3"):
        env.observation_of(target, fired + fired[:1])
