"""``marsnav bench disturbance``: what a disturbed campaign costs over the undisturbed one.

The same scenarios and policy run through :func:`marsnav.compose.rollout` at one fidelity, once
undisturbed and once with every disturbance of the loop on at once (the within-budget set of
``results/envelope/``: pose bias, actuation scale errors, command latency, pose dropout, and pose
and heading noise), both timed in the same run (medians of repeats, taken in turns), so the ratio
means something on a noisy machine. Both runs reach the same outcomes in nearly the same number of cycles; the ratio is of
whole rollouts, as a campaign shard runs them.
"""

from __future__ import annotations

import argparse

import numpy as np

from marsnav import resources
from marsnav.benchmarks.timing import emit, paired_median_seconds
from marsnav.compose.fidelities import rollout
from marsnav.env.scenario import sample_scenarios
from marsnav.policy.loading import load_policy
from marsnav.system.config import SystemConfig
from marsnav.system.io import resolve_config

DISTURBED = {"disturbance.pose_bias_m": 0.05, "disturbance.pose_noise_m": 0.02,
             "disturbance.heading_noise_deg": 1.0, "disturbance.speed_scale_error": 0.1,
             "disturbance.turn_rate_scale_error": 0.1, "disturbance.command_latency_s": 0.2,
             "disturbance.pose_dropout": 0.05}
"""Every disturbance the kinematic loop injects, at once."""


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--fidelity", choices=("F0", "F1"), default="F1")
    parser.add_argument("--episodes", type=int, default=2000, help="scenarios per timed rollout")
    parser.add_argument("--repeats", type=int, default=3, help="timed repeats of each (median reported)")
    parser.add_argument("--seed", type=int, default=0)


def run(args: argparse.Namespace) -> int:
    path = resources.shipped_policy(resources.DEPLOYED_POLICY if args.fidelity == "F1" else resources.ASSIGNMENT_POLICY)
    policy = load_policy(path)
    config = resolve_config(args.config, policy.config, None, str(path))  # as verify's "training" row
    disturbed = config.replace(**DISTURBED)
    scenarios = sample_scenarios(np.random.default_rng(args.seed), args.episodes)
    cycles = {}

    def rollout_of(run_config: SystemConfig, name: str):
        def once() -> None:
            cycles[name] = int(rollout(args.fidelity, policy, scenarios, run_config).steps.sum())
        return once

    plain_s, disturbed_s = paired_median_seconds(rollout_of(config, "plain"), rollout_of(disturbed, "disturbed"),
                                                 args.repeats)
    emit("disturbance", {
        "fidelity": args.fidelity, "episodes": args.episodes, "policy": policy.metadata.get("name"),
        "undisturbed_s": round(plain_s, 3), "disturbed_s": round(disturbed_s, 3),
        "cycles_undisturbed": cycles["plain"], "cycles_disturbed": cycles["disturbed"],
        "ratio_disturbed_vs_undisturbed": round(disturbed_s / plain_s, 3),
        "ratio_per_cycle": round((disturbed_s / cycles["disturbed"]) / (plain_s / cycles["plain"]), 3),
    })
    return 0
