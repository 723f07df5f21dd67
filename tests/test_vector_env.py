"""The native vector environments (catapult_env.vector) and their stable-baselines3 adapter
(agents.vec_env): registration, the vector API's contracts (spaces, batch shapes, dtypes,
reset/step/close), equality with Gymnasium's SyncVectorEnv under same-step autoreset, seeding,
a failing slot, errors raised in workers, worker processes ending, and SB3 training.

Most tests share one vector env of 3 slots in 2 worker processes (a worker costs a few seconds
to start): the Y catapult on coarse meshes, with yaw.
"""

from __future__ import annotations

import functools
import gc
import math
import multiprocessing
import os
import signal
import time
import warnings
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
from builders import COARSE, quiet
from gymnasium.utils.env_checker import check_env, data_equivalence
from gymnasium.vector import AutoresetMode, SyncVectorEnv
from gymnasium.vector.utils import batch_space
from stable_baselines3 import PPO
from stable_baselines3.common.vec_env import DummyVecEnv, VecMonitor

import catapult_env  # noqa: F401  (registers the ids)
from agents.vec_env import GymnasiumVecEnv
from catapult_env.beam_env import BeamCatapultEnv
from catapult_env.vector import THREAD_VARIABLES, BeamCatapultVectorEnv, YCatapultVectorEnv
from catapult_env.ycatapult_env import YCatapultEnv

Y_ID, BEAM_ID = "YCatapult-v0", "BeamCatapult-v0"
Y_KWARGS = {"overrides": COARSE}
YAW_KWARGS = {**Y_KWARGS, "yaw": True, "target_range": (1.0, 20.0)}
# Beyond about 15 degrees of yaw the band of some pulls goes slack and the static solve fails.
SLACK_KWARGS = {**YAW_KWARGS, "max_yaw_deg": 30.0}
BEAM_KWARGS = {"preset": "seed"}
N = 3


@pytest.fixture(scope="module")
def envs():
    vector = gym.make_vec(
        f"catapult_env:{Y_ID}",
        num_envs=N,
        vectorization_mode="vector_entry_point",
        workers=2,
        **YAW_KWARGS,
    )
    yield vector
    vector.close()


def sync_envs(env_class: type, kwargs: dict, n: int = N) -> SyncVectorEnv:
    """Gymnasium's own vector env over the same sub-environments, same-step autoreset."""
    return SyncVectorEnv(
        [functools.partial(env_class, **kwargs)] * n, autoreset_mode=AutoresetMode.SAME_STEP
    )


def slack_action(env: YCatapultEnv) -> np.ndarray:
    """A 30 degree yawed pull whose static solve fails (the band goes slack on the way)."""
    return env.normalised_action(pull=0.1, angle=math.radians(40.0), yaw=math.radians(30.0))


def gone(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return True
    return False


def wait_gone(pids, seconds: float = 10.0) -> bool:
    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline:
        if all(gone(pid) for pid in pids):
            return True
        time.sleep(0.05)
    return False


# ---------------------------------------------------------------------------------- registration
def test_ids_register_vector_entry_points_that_make_vec_uses_by_default():
    for env_id, name in ((Y_ID, "YCatapultVectorEnv"), (BEAM_ID, "BeamCatapultVectorEnv")):
        assert gym.spec(env_id).vector_entry_point == f"catapult_env.vector:{name}"
    vector = gym.make_vec(Y_ID, num_envs=2, workers=0, **Y_KWARGS)  # no mode: the entry point
    try:
        assert type(vector) is YCatapultVectorEnv
        assert vector.metadata["autoreset_mode"] is AutoresetMode.SAME_STEP
        assert vector.spec.id == Y_ID and vector.spec.kwargs["num_envs"] == 2
    finally:
        vector.close()


# ---------------------------------------------------------------------------------- contracts
def test_spaces_batch_shapes_and_dtypes(envs):
    single = YCatapultEnv(**YAW_KWARGS)
    assert envs.num_envs == N and len(envs.worker_pids) == 2
    assert envs.single_observation_space == single.observation_space
    assert envs.single_action_space == single.action_space
    assert envs.observation_space == batch_space(single.observation_space, N)
    assert envs.action_space == batch_space(single.action_space, N)
    obs, info = envs.reset(seed=0)
    assert obs.shape == (N, 2) and obs.dtype == np.float32 and obs in envs.observation_space
    assert info["target"].shape == (N, 2) and info["_target"].all()
    envs.action_space.seed(0)
    obs, rewards, terminated, truncated, info = envs.step(envs.action_space.sample())
    assert obs.shape == (N, 2) and obs.dtype == np.float32 and obs in envs.observation_space
    assert rewards.shape == (N,) and rewards.dtype == np.float64 and np.isfinite(rewards).all()
    assert terminated.dtype == np.bool_ and terminated.all()
    assert truncated.dtype == np.bool_ and not truncated.any()
    assert info["final_obs"].dtype == object and info["_final_obs"].all()


def test_sub_environments_pass_gymnasium_check_env(envs):
    # The workers build exactly env_class(**env_kwargs).
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(envs.env_class(**envs.env_kwargs), skip_render_check=True)


def test_results_equal_sync_vector_env_with_same_step_autoreset(envs):
    reference = sync_envs(YCatapultEnv, YAW_KWARGS)
    envs.action_space.seed(1)
    assert data_equivalence(envs.reset(seed=11), reference.reset(seed=11), exact=True)
    for _ in range(3):
        action = envs.action_space.sample()
        assert data_equivalence(envs.step(action), reference.step(action), exact=True)
    reference.close()


@pytest.mark.parametrize(
    ("vector_class", "env_class", "kwargs"),
    [
        (
            YCatapultVectorEnv,
            YCatapultEnv,
            {
                **Y_KWARGS,
                "domain_randomization": True,
                "target_range": (1.0, 15.0),
                "reward_type": "shaped",
            },
        ),
        (BeamCatapultVectorEnv, BeamCatapultEnv, BEAM_KWARGS),
    ],
)
def test_other_configurations_equal_sync_vector_env(vector_class, env_class, kwargs):
    # In-process slots run the same assembly of results as workers do.
    ours, theirs = vector_class(2, workers=0, **kwargs), sync_envs(env_class, kwargs, 2)
    ours.action_space.seed(2)
    assert data_equivalence(ours.reset(seed=3), theirs.reset(seed=3), exact=True)
    for _ in range(2):
        action = ours.action_space.sample()
        assert data_equivalence(ours.step(action), theirs.step(action), exact=True)
    ours.close()
    theirs.close()


def test_seeding_is_reproducible_and_independent_per_slot(envs):
    space = envs.action_space
    space.seed(3)
    actions = [space.sample() for _ in range(2)]
    runs = []
    for _ in range(2):
        run = [envs.reset(seed=5)]
        run += [envs.step(a) for a in actions]
        runs.append(run)
    assert data_equivalence(runs[0], runs[1], exact=True)
    obs = runs[0][0][0]
    assert len({tuple(row) for row in obs}) == N  # every slot draws its own target
    # Slot i of seed s is the single env seeded s + i; a list seeds each slot.
    single = YCatapultEnv(**YAW_KWARGS)
    seeded, _ = envs.reset(seed=[9, None, 5])
    assert np.array_equal(seeded[0], single.reset(seed=9)[0])
    assert np.array_equal(seeded[2], obs[0])
    assert np.array_equal(envs.reset(seed=np.int64(5))[0], obs)
    fresh = [envs.reset()[0] for _ in range(2)]  # unseeded resets continue the streams
    assert not np.array_equal(fresh[0], fresh[1])


def test_every_step_launches_in_every_slot_and_resets_in_the_same_step(envs):
    obs, info = envs.reset(seed=21)
    targets = info["target"]
    envs.action_space.seed(4)
    for _ in range(3):
        next_obs, rewards, terminated, _, info = envs.step(envs.action_space.sample())
        final = info["final_info"]
        assert terminated.all() and info["_final_info"].all() and final["_status"].all()
        assert np.all(rewards != 0.0)  # a launch, never a reset step of reward 0
        # The launch aimed at the target drawn before the step; the next one is already out.
        assert np.array_equal(final["target"], targets)
        assert np.array_equal(np.stack(info["final_obs"]), obs)
        for i in range(N):
            miss = final["miss_distance"][i] if final["_miss_distance"][i] else None
            assert rewards[i] == envs.call("reward", miss)[i]
        obs, targets = next_obs, info["target"]
        assert not np.array_equal(targets, final["target"])


def test_a_failed_launch_in_one_slot_leaves_the_others_valid():
    single = YCatapultEnv(**SLACK_KWARGS)
    vector = YCatapultVectorEnv(2, workers=2, **SLACK_KWARGS)
    reference = sync_envs(YCatapultEnv, SLACK_KWARGS, 2)
    options = {"target": (8.0, 0.5)}
    actions = np.zeros((2, 3), dtype=np.float32)
    actions[0] = slack_action(single)
    try:
        vector.reset(seed=0, options=options)
        _, rewards, terminated, truncated, info = step = vector.step(actions)
        next_step = vector.step(np.zeros((2, 3)))
    finally:
        vector.close()
    reference.reset(seed=0, options=options)
    assert data_equivalence(step, reference.step(actions), exact=True)
    final = info["final_info"]
    assert final["failed"].tolist() == [True, False]
    assert final["status"].tolist() == ["failed", "ok"]
    assert "static solve failed" in final["message"][0]
    assert final["_landing_point"].tolist() == final["_release"].tolist() == [False, True]
    assert rewards[0] == single.reward(None)  # the env's failure penalty
    assert terminated.all() and not truncated.any()
    single.reset(seed=0, options=options)
    _, reward, *_, alone = single.step(actions[1])
    assert rewards[1] == reward and rewards[1] == -final["miss_distance"][1]
    assert np.array_equal(final["landing_point"][1], alone["landing_point"])
    assert not next_step[4]["final_info"]["failed"].any()  # the failed slot is usable again


def test_reset_mask_resets_only_the_selected_slots(envs):
    obs, _ = envs.reset(seed=0)
    mask = np.array([False, True, False])
    again, info = envs.reset(seed=100, options={"reset_mask": mask})
    assert np.array_equal(again[~mask], obs[~mask]) and not np.array_equal(again[1], obs[1])
    assert info["_target"].tolist() == mask.tolist()
    for bad in (np.array([1, 0, 0]), np.zeros(N, dtype=bool), np.ones(2, dtype=bool)):
        with pytest.raises(ValueError, match="reset_mask"):
            envs.reset(options={"reset_mask": bad})


def test_errors_raised_in_a_worker_are_reraised_with_its_traceback(envs):
    with pytest.raises(ValueError, match="unknown reset option") as caught:
        envs.reset(options={"aim": 4.0})
    assert any("_serve_one" in note for note in caught.value.__notes__)
    with pytest.raises(AttributeError):
        envs.get_attr("no_such_attribute")
    envs.reset(seed=0)  # the workers still serve
    assert envs.get_attr("lateral") == (True,) * N


def test_workers_leave_ctrl_c_to_the_parent(envs):
    # A terminal's Ctrl-C reaches the whole process group; the parent decides and closes.
    for pid in envs.worker_pids:
        os.kill(pid, signal.SIGINT)
    envs.reset(seed=0)
    assert envs.step(np.zeros((N, 3)))[1].shape == (N,)


def test_bad_arguments_are_clear_errors(envs):
    for kwargs, match in (
        ({"num_envs": 0}, "num_envs"),
        ({"num_envs": 2, "workers": 3}, "workers must be 0 to num_envs=2"),
        ({"num_envs": 2, "workers": -1}, "workers"),
        ({"num_envs": 2, "render_mode": "rgb_array"}, "render_mode must be None"),
    ):
        with pytest.raises(ValueError, match=match):
            YCatapultVectorEnv(**kwargs, **Y_KWARGS)
    envs.reset(seed=0)
    for actions, match in ((np.full((N, 3), np.nan), "finite"), (np.zeros((N, 2)), "shape")):
        with pytest.raises(ValueError, match=match):
            envs.step(actions)
    with pytest.raises(ValueError, match="seed must be"):
        envs.reset(seed=[1, 2])


def test_a_sub_environment_that_cannot_be_built_raises_its_error_and_leaves_no_worker():
    before = {p.pid for p in multiprocessing.active_children()}
    with pytest.raises(ValueError, match="unknown y parameter") as caught:
        YCatapultVectorEnv(2, workers=2, overrides={"bird_size": 1.0})
    assert any("worker" in note or "Traceback" in note for note in caught.value.__notes__)
    after = {p.pid for p in multiprocessing.active_children()}
    assert after <= before


def test_workers_run_one_thread_each_and_the_parent_environment_is_unchanged(envs):
    before = {name: os.environ.get(name) for name in THREAD_VARIABLES}
    for pid in envs.worker_pids:
        path = Path(f"/proc/{pid}/environ")
        if not path.exists():
            pytest.skip("no /proc on this system")
        environ = dict(item.split("=", 1) for item in path.read_text().split("\0") if "=" in item)
        assert all(environ[name] == "1" for name in THREAD_VARIABLES)
    assert {name: os.environ.get(name) for name in THREAD_VARIABLES} == before


def test_a_launch_map_file_is_built_by_one_worker_and_read_by_the_other(tmp_path):
    path = tmp_path / "map.npz"
    kwargs = {**Y_KWARGS, "fidelity": "launch_map", "launch_map_points": 4}
    vector = YCatapultVectorEnv(2, workers=2, launch_map_file=str(path), **kwargs)
    try:
        assert path.exists()
        vector.reset(seed=0, options={"target": 6.0})
        _, rewards, *_, info = vector.step(np.full((2, 2), 0.3, dtype=np.float32))
        assert rewards[0] == rewards[1] and not info["final_info"]["failed"].any()
        assert vector.get_attr("launch_map")[1].build_simulations == 16
    finally:
        vector.close()


# ---------------------------------------------------------------------------------- closing
@pytest.mark.parametrize("how", ["close", "garbage collection"])
def test_closing_ends_every_worker(how):
    vector = YCatapultVectorEnv(2, workers=2 if how == "close" else 1, **Y_KWARGS)
    pids = vector.worker_pids
    assert pids and not any(gone(pid) for pid in pids)
    if how == "close":
        vector.close()
        vector.close()  # idempotent
        assert vector.closed
        with pytest.raises(gym.error.ClosedEnvironmentError):
            vector.reset()
    else:
        del vector
        gc.collect()
    assert wait_gone(pids)


def test_a_worker_that_dies_closes_the_env_with_a_clear_error():
    vector = YCatapultVectorEnv(2, workers=2, **Y_KWARGS)
    vector.reset(seed=0)
    pids = vector.worker_pids
    os.kill(pids[0], signal.SIGKILL)
    with pytest.raises(RuntimeError, match=r"worker 0 \(pid \d+\) .* ended unexpectedly"):
        vector.step(np.zeros((2, 2), dtype=np.float32))
    assert vector.closed and wait_gone(pids)


# ---------------------------------------------------------------------------------- SB3
def test_sb3_adapter_gives_what_dummy_vec_env_gives(envs):
    ours = GymnasiumVecEnv(envs)
    theirs = DummyVecEnv([functools.partial(YCatapultEnv, **YAW_KWARGS)] * N)
    for venv in (ours, theirs):
        venv.seed(30)
    assert np.array_equal(ours.reset(), theirs.reset())
    assert data_equivalence(
        [i["target"] for i in ours.reset_infos], [i["target"] for i in theirs.reset_infos]
    )
    rng = np.random.default_rng(0)
    for _ in range(2):
        actions = rng.uniform(-1, 1, (N, 3)).astype(np.float32)
        (obs, rewards, dones, infos), expected = ours.step(actions), theirs.step(actions)
        assert np.array_equal(obs, expected[0]) and np.array_equal(rewards, expected[1])
        assert np.array_equal(dones, expected[2]) and rewards.dtype == expected[1].dtype
        for info, other in zip(infos, expected[3], strict=True):
            assert info.keys() == other.keys()
            for key in ("terminal_observation", "target", "failed", "TimeLimit.truncated"):
                assert np.array_equal(info[key], other[key])
        for info, other in zip(ours.reset_infos, theirs.reset_infos, strict=True):
            assert np.array_equal(info["target"], other["target"])
    ours.set_options([{"target": 5.0}, {"target": 6.0}, {"target": 5.0}])  # reset in 2 groups
    ours.reset()
    assert [i["target"][0] for i in ours.reset_infos] == [5.0, 6.0, 5.0]
    assert ours.get_attr("lateral", indices=[1]) == [True]
    assert ours.env_method("reward", None) == [YCatapultEnv(**YAW_KWARGS).reward(None)] * N
    with pytest.raises(ValueError, match="all 3 slots"):
        ours.env_method("reward", None, indices=[0])


def test_sb3_adapter_refuses_next_step_autoreset():
    sync = SyncVectorEnv([functools.partial(YCatapultEnv, **Y_KWARGS)])
    with pytest.raises(ValueError, match="same-step autoreset"):
        GymnasiumVecEnv(sync)
    sync.close()


def test_ppo_trains_on_the_native_vector_env(envs):
    venv = VecMonitor(GymnasiumVecEnv(envs))
    model = quiet(
        PPO(
            "MlpPolicy",
            venv,
            n_steps=16,
            batch_size=48,
            n_epochs=2,
            policy_kwargs={"net_arch": [16, 16]},
            seed=0,
            device="cpu",
        )
    )
    model.learn(total_timesteps=4 * 16 * N)  # 4 rollouts and updates
    episodes = list(model.ep_info_buffer)
    assert model.num_timesteps == 4 * 16 * N
    assert len(episodes) == 100  # the buffer is full: every env step ended a one-step episode
    assert all(e["l"] == 1 and math.isfinite(e["r"]) for e in episodes)
    action, _ = model.predict(venv.reset(), deterministic=True)
    assert action.shape == (N, 3) and np.all(np.abs(action) <= 1.0)
