"""``marsnav bench env``: env steps per second, single vs DummyVecEnv vs the batched env.

All figures come from one run on the same machine, so the ratios mean something even on a
noisy shared machine; absolute medians are printed beside them.
"""

from __future__ import annotations

import argparse

import numpy as np
from stable_baselines3.common.vec_env import DummyVecEnv

from marsnav.benchmarks.timing import emit, median_seconds
from marsnav.compose.rover_vec_env import MarsRoverVecEnv
from marsnav.env import MarsRoverEnv


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--steps", type=int, default=20, help="vector steps per timed repeat")
    parser.add_argument("--repeats", type=int, default=5, help="timed repeats (median reported)")
    parser.add_argument("--seed", type=int, default=0)


def _actions(rng: np.random.Generator, obs: np.ndarray) -> np.ndarray:
    """Towards the target with noise: episodes end the way they do in training."""
    return obs[..., 2:4] - obs[..., :2] + rng.normal(scale=5.0, size=obs[..., :2].shape)


def single_env_steps_per_s(steps: int, repeats: int, seed: int) -> float:
    env = MarsRoverEnv()
    obs, _ = env.reset(seed=seed)
    rng = np.random.default_rng(seed)

    def run() -> None:
        nonlocal obs
        for _ in range(steps * 50):
            obs, _, terminated, truncated, _ = env.step(_actions(rng, obs))
            if terminated or truncated:
                obs, _ = env.reset()

    return steps * 50 / median_seconds(run, repeats)


def vec_steps_per_s(venv, steps: int, repeats: int, seed: int) -> float:
    obs = venv.reset()
    rng = np.random.default_rng(seed)

    def run() -> None:
        nonlocal obs
        for _ in range(steps):
            obs, *_ = venv.step(_actions(rng, obs))

    return steps * venv.num_envs / median_seconds(run, repeats)


def run(args: argparse.Namespace) -> int:
    single = single_env_steps_per_s(args.steps, args.repeats, args.seed)
    dummy = DummyVecEnv([MarsRoverEnv for _ in range(1024)])
    dummy.seed(args.seed)
    dummy_1024 = vec_steps_per_s(dummy, max(2, args.steps // 4), args.repeats, args.seed)
    batched = {n: vec_steps_per_s(MarsRoverVecEnv(n, seed=args.seed), args.steps, args.repeats, args.seed)
               for n in (1024, 4096)}
    emit("env", {
        "single_env_steps_per_s": round(single),
        "dummy_vec_env_1024_steps_per_s": round(dummy_1024),
        "batched_1024_steps_per_s": round(batched[1024]),
        "batched_4096_steps_per_s": round(batched[4096]),
        "ratio_batched_1024_vs_dummy_1024": round(batched[1024] / dummy_1024, 1),
        "ratio_batched_4096_vs_single": round(batched[4096] / single, 1),
    })
    return 0
