"""``marsnav bench train``: the PPO training loop on the batched env vs on SB3's ``DummyVecEnv``.

Both sides run the very same PPO (``marsnav.policy.train.build_model`` with the shipped
settings: network, ``n_envs``, ``n_steps``, epochs, minibatches) for the same number of env
steps; only the env differs:

* batched: the closed loop's ``VecEnv`` on the F0 plant (all rovers stepped at once in numpy,
  the filter batched), as ``marsnav train`` builds it;
* baseline: ``DummyVecEnv`` of single ``MarsRoverEnv``s, each wrapped in
  ``marsnav.compose.filtered_env.SafetyFilterWrapper`` when the filter is on
  (``marsnav.compose.filtered_env.single_env``) (one QP per rover
  per step), which decides with the same control stack as the batched env (the pocket rule
  included): both sides run the same control law.

The runs alternate (baseline, batched, baseline, ...) so that a load spike on the shared machine
hits both; the figure is the ratio of median steps/s, printed as one JSON line with the medians.
"""

from __future__ import annotations

import argparse
import json
import statistics
import time
from typing import Any

import torch
from stable_baselines3.common.logger import Logger
from stable_baselines3.common.vec_env import DummyVecEnv, VecMonitor

from marsnav.compose.filtered_env import single_env
from marsnav.policy.train import TrainSettings, build_model, make_env
from marsnav.system.io import load_config


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--filter", choices=("on", "off"), default="on",
                        help="on: the configuration's filter in the loop (as the shipped policies train); off: none")
    parser.add_argument("--n-envs", type=int, default=None, help="envs per side (default: the shipped setting)")
    parser.add_argument("--rollouts", type=int, default=2,
                        help="PPO iterations (rollout + update) per timed run")
    parser.add_argument("--repeats", type=int, default=3, help="timed runs per side (median reported)")
    parser.add_argument("--seed", type=int, default=0)


def _timed_learn(model, timesteps: int) -> float:
    start = time.perf_counter()
    model.learn(total_timesteps=timesteps, progress_bar=False)
    return time.perf_counter() - start


def run(args: argparse.Namespace) -> int:
    base = TrainSettings()
    n_envs = args.n_envs or base.n_envs
    settings = TrainSettings(n_envs=n_envs, seed=args.seed, eval_seed=args.seed + 1,
                             batch_size=min(base.batch_size, n_envs * base.n_steps))
    config = load_config(args.config)
    if args.filter == "off":
        config = config.replace(**{"filter.mode": "none"})
    torch.set_num_threads(settings.torch_threads)
    timesteps = args.rollouts * settings.n_envs * settings.n_steps
    reward = settings.reward

    def batched():
        return VecMonitor(make_env(settings, config))

    def dummy():
        def make(i: int):
            def thunk():
                env = single_env(config, reward)
                env.reset(seed=args.seed + i)
                return env
            return thunk
        return VecMonitor(DummyVecEnv([make(i) for i in range(n_envs)]))

    times: dict[str, list[float]] = {"dummy": [], "batched": []}
    for _ in range(args.repeats):
        for name, factory in (("dummy", dummy), ("batched", batched)):
            model = build_model(settings, factory(), config.env)
            model.set_logger(Logger(None, []))  # no output: time the loop, not the logging
            times[name].append(_timed_learn(model, timesteps))
    median = {k: statistics.median(v) for k, v in times.items()}
    result: dict[str, Any] = {
        "benchmark": "train",
        "filter": config.filter.mode,
        "n_envs": n_envs,
        "n_steps": settings.n_steps,
        "n_epochs": settings.n_epochs,
        "batch_size": settings.batch_size,
        "timesteps_per_run": timesteps,
        "repeats": args.repeats,
        "dummy_vec_env_steps_per_s": timesteps / median["dummy"],
        "batched_env_steps_per_s": timesteps / median["batched"],
        "ratio": median["dummy"] / median["batched"],
        "median_s": median,
        "torch_threads": settings.torch_threads,
    }
    print(json.dumps(result))
    return 0
