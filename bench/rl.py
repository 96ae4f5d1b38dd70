"""PPO on the registered env, side by side in one run: steps/s with 1 and 2 vector envs
(stable-baselines3's DummyVecEnv and SubprocVecEnv) beside bare env stepping (README, "The
course's task as a gymnasium env").

    nice python bench/rl.py [--steps 512] [--rounds 2] [--threads 1]

Bare stepping: ``env.step`` with random actions on one env, camera frames drawn (the ceiling
for any learner on one process). PPO: ``PPO("CnnPolicy").learn`` on the camera frames, its
rollouts of 256 steps split over the envs (``n_steps = 256 / n_envs``), batch 64, 4 epochs per
rollout, so every row does the same learning work; steps/s counts environment steps over the
whole ``learn`` (rollouts and updates). Every case runs in each round, in reversed order every
other round; the table shows medians and the ratio to bare stepping. torch runs on
``--threads`` threads in the learner (SubprocVecEnv's workers step the env only).
"""
from __future__ import annotations

import argparse
import os
import statistics
import time

import gymnasium as gym
import numpy as np
import torch
from stable_baselines3 import PPO
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv

import e2e_course  # noqa: F401  (registers the env)
from e2e_course.sim.env import ENV_ID

SCENARIO = {"vehicles_count": 20, "duration": 60}
ROLLOUT = 256


def bare_steps_per_s(steps: int, seed: int) -> float:
    env = gym.make(ENV_ID, scenario=SCENARIO)
    env.reset(seed=seed)
    rng = np.random.default_rng(seed)
    t = time.perf_counter()
    for _ in range(steps):
        _, _, terminated, truncated, _ = env.step(rng.uniform(-1, 1, 2).astype(np.float32))
        if terminated or truncated:
            env.reset()
    rate = steps / (time.perf_counter() - t)
    env.close()
    return rate


def ppo_steps_per_s(steps: int, n_envs: int, vec_env_cls, seed: int) -> float:
    venv = make_vec_env(ENV_ID, n_envs=n_envs, seed=seed, vec_env_cls=vec_env_cls,
                        env_kwargs={"scenario": SCENARIO})
    model = PPO("CnnPolicy", venv, n_steps=ROLLOUT // n_envs, batch_size=64, n_epochs=4, seed=seed, device="cpu")
    t = time.perf_counter()
    model.learn(total_timesteps=steps)
    rate = model.num_timesteps / (time.perf_counter() - t)
    venv.close()
    return rate


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=2 * ROLLOUT, help="env steps per case and round")
    ap.add_argument("--rounds", type=int, default=2)
    ap.add_argument("--threads", type=int, default=1, help="torch threads of the learner")
    a = ap.parse_args()
    torch.set_num_threads(a.threads)
    cases = {
        "bare env.step, 1 env": lambda r: bare_steps_per_s(a.steps, r),
        "PPO, 1 env, DummyVecEnv": lambda r: ppo_steps_per_s(a.steps, 1, DummyVecEnv, r),
        "PPO, 2 envs, DummyVecEnv": lambda r: ppo_steps_per_s(a.steps, 2, DummyVecEnv, r),
        "PPO, 1 env, SubprocVecEnv": lambda r: ppo_steps_per_s(a.steps, 1, SubprocVecEnv, r),
        "PPO, 2 envs, SubprocVecEnv": lambda r: ppo_steps_per_s(a.steps, 2, SubprocVecEnv, r),
    }
    rates = {name: [] for name in cases}
    for r in range(a.rounds):
        for name in (list(cases) if r % 2 == 0 else list(cases)[::-1]):
            rates[name].append(cases[name](r))
    base = statistics.median(rates["bare env.step, 1 env"])
    print(f"{a.steps} env steps per case, median of {a.rounds} rounds, {os.cpu_count()} CPUs, "
          f"learner on {a.threads} torch thread(s); {SCENARIO['vehicles_count']} vehicles, dashcam frames")
    print("| case | steps/s | x bare |\n|---|---:|---:|")
    for name, rs in rates.items():
        m = statistics.median(rs)
        print(f"| {name} | {m:.1f} | {m / base:.2f} |")


if __name__ == "__main__":
    main()
