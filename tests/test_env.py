"""The registered gym env ``e2e_course/Highway-v0``: the course's own task, checked by gymnasium."""
import os
import subprocess
import sys
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import e2e_course  # noqa: F401  (registers the env)
from e2e_course.sim.env import ENV_ID, ActionError, CourseEnv, EnvArgumentError, lane_coordinates, pedal_acceleration
from e2e_course.sim.scenarios import ScenarioError


def test_registered_on_import_without_importing_highway_env_or_torch():
    code = ("import sys, gymnasium, e2e_course; "
            "print('e2e_course/Highway-v0' in gymnasium.registry, 'highway_env' in sys.modules, 'torch' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.split()
    assert out == ["True", "False", "False"]


def test_passes_gymnasium_env_checker_in_every_render_mode_without_warnings(monkeypatch):
    monkeypatch.setenv("SDL_VIDEODRIVER", "offscreen")       # asked for: "human" draws into a hidden window
    env = gym.make(ENV_ID, scenario={"vehicles_count": 5, "course_cycles": 1})
    assert env.unwrapped.render_mode is None
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(env.unwrapped)                  # also makes the env in "human" and "rgb_array" mode
    assert [str(w.message) for w in caught] == []
    env = gym.make(ENV_ID, scenario={"vehicles_count": 5, "course_cycles": 1}, render_mode="rgb_array")
    obs, info = env.reset(seed=0)
    assert env.observation_space.contains(obs) and obs.shape == env.unwrapped.view.frame_shape
    assert np.array_equal(env.render(), obs)
    assert env.action_space.shape == (2,) and env.action_space.high.tolist() == [1.0, 1.0]


HUMAN = """
import gymnasium as gym, numpy as np, pygame, e2e_course
env = gym.make("e2e_course/Highway-v0", scenario={"vehicles_count": 0}, render_mode="human")
obs, _ = env.reset(seed=0)
for _ in range(3):
    obs = env.step([0.0, 0.3])[0]
shown = pygame.surfarray.array3d(pygame.display.get_surface()).swapaxes(0, 1)
k = shown.shape[1] // obs.shape[1]
print(pygame.display.get_driver(), k, shown.shape[1] >= 600, env.render() is None,
      np.array_equal(shown[::k, ::k], obs), obs.std() > 5)
import torch                                  # torch's compiler (triton) loads fine beside the window
torch.optim.Adam([torch.zeros(1, requires_grad=True)])
env.close()
"""


def _run_human(**environ) -> subprocess.CompletedProcess:
    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY", "SDL_VIDEODRIVER")}
    return subprocess.run([sys.executable, "-c", HUMAN], capture_output=True, text=True, timeout=120,
                          env={**env, **environ})


def test_human_mode_draws_each_step_in_a_window():
    out = _run_human(SDL_VIDEODRIVER="offscreen")
    assert out.returncode == 0, out.stderr
    assert out.stdout.split() == ["offscreen", "3", "True", "True", "True", "True"]


def test_human_mode_without_a_display_is_one_clear_error():
    out = _run_human()
    assert out.returncode != 0
    last = out.stderr.strip().splitlines()[-1]
    assert last.startswith("e2e_course.sim.env.EnvArgumentError: render_mode='human' needs a display")
    assert "rgb_array" in last


def test_bad_render_mode_or_frames_refused_through_gym_make():
    with pytest.raises(EnvArgumentError, match=r"render_mode must be None or one of \('human', 'rgb_array'\)"):
        gym.make(ENV_ID, render_mode="rgb")
    with pytest.raises(EnvArgumentError, match="frames must be True .* or False .*, got 'process'"):
        gym.make(ENV_ID, frames="process")


@pytest.mark.parametrize("frequency", [5, 15, 30])
def test_one_frequency_drives_physics_policy_and_video(frequency):
    env = gym.make(ENV_ID, scenario={"vehicles_count": 0, "simulation_frequency": frequency}, frames=False)
    task = env.unwrapped
    assert env.metadata["render_fps"] == frequency and task.metadata["render_fps"] == frequency
    assert task.sim.config["policy_frequency"] == frequency and task.fps == frequency
    env.reset(seed=0)
    x0 = task.sim.vehicle.position[0]
    env.step([0.0, 0.3])
    assert task.sim.time == pytest.approx(1 / frequency)          # one physics step per action
    assert task.sim.vehicle.position[0] - x0 == pytest.approx(task.sim.vehicle.speed / frequency, rel=0.1)
    assert CourseEnv.metadata["render_fps"] == 15                     # the class default is untouched


def test_a_policy_frequency_that_differs_is_refused_naming_it():
    with pytest.raises(ScenarioError, match=r"policy_frequency \(30\) must equal simulation_frequency \(15\)"):
        gym.make(ENV_ID, scenario={"policy_frequency": 30})


def test_observation_is_the_recorded_frame_and_episode_ends_on_failure():
    env = gym.make(ENV_ID, scenario={"vehicles_count": 0, "curves": False, "initial_lane_id": 1})
    obs, info = env.reset(seed=1)
    assert obs.dtype == np.uint8 and obs.std() > 5
    for k in range(200):
        obs, reward, terminated, truncated, info = env.step([0.12, 0.34])     # drift right
        if terminated:
            break
    assert terminated and info["status"]["out_of_lane"] and not truncated
    assert reward < -90                       # progress minus the failure penalty


@pytest.mark.parametrize("duration, frequency, steps", [(2, 15, 30), (2, 30, 60), (1.5, 20, 30), (1.05, 15, 16),
                                                       (3, 5, 15)])
def test_truncated_after_exactly_the_duration_in_steps(duration, frequency, steps):
    env = CourseEnv(scenario={"vehicles_count": 0, "duration": duration, "curves": False,
                              "simulation_frequency": frequency}, frames=False)
    for seed in (0, 1):                       # and again after a reset
        env.reset(seed=seed)
        done = [env.step([0.0, 0.38])[3] for _ in range(steps + 5)]
        assert done.index(True) == steps - 1 and all(done[steps - 1:])


def test_speed_and_failure_kind_at_the_top_of_info():
    from stable_baselines3.common.monitor import Monitor
    env = Monitor(gym.make(ENV_ID, scenario={"vehicles_count": 0, "curves": False, "initial_lane_id": 1},
                           frames=False), info_keywords=("speed", "failure_kind"))
    _, info = env.reset(seed=1)
    assert info["speed"] == info["status"]["speed"] > 0 and info["failure_kind"] is None
    for _ in range(200):
        _, _, terminated, truncated, info = env.step([0.12, 0.34])      # drift right
        if terminated or truncated:
            break
    assert info["failure_kind"] == "right edge" == info["status"]["failure_kind"]
    assert info["episode"]["speed"] == info["speed"] and info["episode"]["failure_kind"] == "right edge"


def test_unknown_or_bad_settings_get_the_scenario_config_error():
    with pytest.raises(ScenarioError, match="unknown setting 'lanes'"):
        gym.make(ENV_ID, scenario={"lanes": 3})
    with pytest.raises(ScenarioError, match=r"lanes_count must be .*\[1, 8\].*got 0"):
        gym.make(ENV_ID, scenario={"lanes_count": 0})
    with pytest.raises(ScenarioError, match="traffic_speed must be"):
        gym.make(ENV_ID, scenario={"traffic_speed": [30, 10]})
    with pytest.raises(ScenarioError, match="initial_lane_id must be in \\[0, 2\\]"):
        gym.make(ENV_ID, scenario={"lanes_count": 3, "initial_lane_id": 3})
    with pytest.raises(ScenarioError, match="policy_frequency"):
        gym.make(ENV_ID, scenario={"policy_frequency": 5})


def test_actions_outside_the_box_are_clipped_and_nan_refused():
    env = CourseEnv(scenario={"vehicles_count": 0, "curves": False}, frames=False)
    env.reset(seed=0)
    _, _, _, _, info = env.step([3.0, -7.0])
    assert info["applied"] == [100.0, -60.0]          # paper units: full right, full brake
    with pytest.raises(ActionError, match="finite"):
        env.step([float("nan"), 0.0])


@pytest.mark.parametrize("action, got", [
    (None, "got None"), ("ab", "got str 'ab'"), ({"steering": 0.1}, "got dict {'steering': 0.1}"),
    ([0.1, 0.2, 0.3], r"got shape \(3,\)"), ([[0.1, 0.2]], r"got shape \(1, 2\)"), (0.5, r"got shape \(\)"),
    (["a", "b"], "got list \\['a', 'b'\\]"), ([[1.0], [2.0, 3.0]], "got list"),
    (np.array([True, False]), r"got ndarray"), (np.zeros(4, np.float32), r"got shape \(4,\)")])
def test_actions_of_the_wrong_type_get_one_clear_error(action, got):
    env = CourseEnv(scenario={"vehicles_count": 0}, frames=False)
    env.reset(seed=0)
    with pytest.raises(ActionError, match=r"^action must be \[steering, throttle\], two numbers, " + got) as e:
        env.step(action)
    assert "\n" not in str(e.value)
    assert env.steps == 0                     # nothing was stepped


def test_paper_units_give_the_same_car():
    a = CourseEnv(scenario={"vehicles_count": 0}, frames=False, action_units="paper")
    b = CourseEnv(scenario={"vehicles_count": 0}, frames=False)
    a.reset(seed=4), b.reset(seed=4)
    for _ in range(30):
        a.step([30.0, 23.0]), b.step([0.3, 23.0 / 60.0])
    assert np.allclose(a.sim.vehicle.position, b.sim.vehicle.position)


def test_lag_delays_control_by_one_step_and_holds_it():
    env = CourseEnv(scenario={"vehicles_count": 0, "control_hz": 7.5, "latency_steps": 1}, frames=False,
                    action_units="paper")
    env.reset(seed=0)
    applied = [env.step([float(k), 20.0])[4]["applied"][0] for k in range(8)]
    # commands are taken every 2nd step (7.5 Hz of 15) and reach the car one step later
    assert applied == [0.0, 0.0, 0.0, 2.0, 2.0, 4.0, 4.0, 6.0]
    env2 = CourseEnv(scenario={"vehicles_count": 0}, frames=False, action_units="paper")
    env2.reset(seed=0)
    assert [env2.step([float(k), 20.0])[4]["applied"][0] for k in range(4)] == [0.0, 1.0, 2.0, 3.0]


def test_pedal_holds_a_steady_speed():
    assert abs(pedal_acceleration(23.0, 24.8)) < 0.05


def test_lane_coordinates_match_highway_env_on_every_lane_kind():
    from highway_env.road.lane import CircularLane, SineLane, StraightLane
    lanes = [StraightLane([0, 0], [100, 30], width=4), SineLane([10, 5], [300, 5], 3.0, 0.05, 0.3),
             CircularLane([50, -300], 300, -1.2, 0.4, clockwise=True),
             CircularLane([50, -300], 312, 1.2, -0.4, clockwise=False)]
    points = np.random.default_rng(0).uniform(-500, 500, (200, 2))
    for lane in lanes:
        for p in points:
            assert np.allclose(lane_coordinates(lane, p), lane.local_coordinates(p), rtol=0, atol=1e-9)
