"""The registered gym env ``e2e_course/Highway-v0``: the course's own task, checked by gymnasium."""
import subprocess
import sys
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import e2e_course  # noqa: F401  (registers the env)
from e2e_course.sim.env import ENV_ID, CourseEnv, lane_coordinates, pedal_acceleration
from e2e_course.sim.scenarios import ScenarioError


def test_registered_on_import_without_importing_highway_env_or_torch():
    code = ("import sys, gymnasium, e2e_course; "
            "print('e2e_course/Highway-v0' in gymnasium.registry, 'highway_env' in sys.modules, 'torch' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.split()
    assert out == ["True", "False", "False"]


def test_passes_gymnasium_env_checker_without_warnings():
    env = gym.make(ENV_ID, scenario={"vehicles_count": 5, "course_cycles": 1})
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(env.unwrapped)
    assert [str(w.message) for w in caught] == []
    obs, info = env.reset(seed=0)
    assert env.observation_space.contains(obs) and obs.shape == env.unwrapped.view.frame_shape
    assert np.array_equal(env.render(), obs)
    assert env.action_space.shape == (2,) and env.action_space.high.tolist() == [1.0, 1.0]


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


def test_truncated_at_the_duration():
    env = CourseEnv(scenario={"vehicles_count": 0, "duration": 2, "curves": False}, frames=False)
    env.reset(seed=0)
    done = [env.step([0.0, 0.38])[3] for _ in range(40)]
    assert done.index(True) == 30             # 2 s at 15 Hz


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
    with pytest.raises(ValueError, match="finite"):
        env.step([float("nan"), 0.0])
    with pytest.raises(ValueError, match="shape"):
        env.step([0.1, 0.2, 0.3])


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
