"""The registered env as RL libraries use it: stable-baselines3's checker, PPO on one env and on a
vector of envs, and gymnasium's RecordVideo (notebook 01)."""
import warnings

import gymnasium as gym
import imageio
import numpy as np
import pytest
from gymnasium.wrappers import RecordVideo
from stable_baselines3 import PPO
from stable_baselines3.common.env_checker import check_env
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.vec_env import DummyVecEnv

import e2e_course  # noqa: F401  (registers the env)
from e2e_course.sim.env import ENV_ID

SMALL = {"vehicles_count": 3, "course_cycles": 1, "duration": 4}


def test_stable_baselines3_check_env_finds_nothing():
    env = gym.make(ENV_ID, scenario=SMALL).unwrapped
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(env, warn=True)
    assert [str(w.message) for w in caught] == []


def _parameters(model) -> np.ndarray:
    return np.concatenate([p.detach().numpy().ravel() for p in model.policy.parameters()])


@pytest.mark.parametrize("n_envs", [1, 2])
def test_ppo_learns_on_the_camera_frames(n_envs, one_thread):
    venv = make_vec_env(ENV_ID, n_envs=n_envs, seed=0, vec_env_cls=DummyVecEnv, env_kwargs={"scenario": SMALL})
    model = PPO("CnnPolicy", venv, n_steps=128 // n_envs, batch_size=64, n_epochs=1, seed=0, device="cpu",
                policy_kwargs={"features_extractor_kwargs": {"features_dim": 64}})
    before = _parameters(model)
    model.learn(total_timesteps=256)
    assert model.num_timesteps == 256
    assert not np.allclose(_parameters(model), before)            # the updates changed the policy
    episodes = list(model.ep_info_buffer)                          # Monitor saw whole episodes end
    assert episodes and all(e["l"] <= 60 for e in episodes)        # 4 s at 15 Hz at most
    action, _ = model.predict(venv.reset(), deterministic=True)
    assert action.shape == (n_envs, 2) and np.abs(action).max() <= 1.0
    venv.close()


@pytest.mark.parametrize("frequency", [15, 30])
def test_record_video_writes_a_real_time_video(tmp_path, frequency):
    scenario = {"vehicles_count": 0, "duration": 2, "simulation_frequency": frequency}
    env = RecordVideo(gym.make(ENV_ID, scenario=scenario, render_mode="rgb_array"), str(tmp_path),
                      episode_trigger=lambda episode: True, name_prefix="drive")
    env.reset(seed=0)
    truncated, steps = False, 0
    while not truncated:
        truncated = env.step([0.0, 0.3])[3]
        steps += 1
    assert steps == 2 * frequency and len(env.recorded_frames) == steps + 1    # the reset's frame and one a step
    env.close()
    reader = imageio.get_reader(tmp_path / "drive-episode-0.mp4")
    assert reader.get_meta_data()["fps"] == frequency             # 2 s of driving play in 2 s
    assert abs(reader.count_frames() - (steps + 1)) <= 1           # moviepy 1.x may repeat the last frame
    first = reader.get_data(0)
    assert first.shape[:2] == env.observation_space.shape[:2] and first.std() > 5
    reader.close()
