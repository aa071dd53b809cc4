"""``marsnav evaluate --policy PATH --episodes N --seed S [--filter on|off] [--fidelity F0|F1]``.

Runs the policy on ``N`` scenarios drawn from ``default_rng(S)`` and prints one JSON summary:
counts per event, success rate, mean and p95 time, mean time relative to the straight-line
lower bound ``ceil(distance to the target square / 0.5 m)``, filter interventions per episode.
``--filter on`` uses the filter recorded in the policy's metadata (the one it was trained with);
``S`` must differ from the policy's training seed so that the scenarios are held out.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path
from typing import Any

import numpy as np

from marsnav.env.config import EnvConfig


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--policy", type=Path, required=True,
                        help="exported .npz (or its .json), or an SB3 .zip")
    parser.add_argument("--episodes", type=int, default=10_000, help="number of scenarios")
    parser.add_argument("--seed", type=int, default=12_345,
                        help="scenario seed: default_rng(seed); must differ from the training seed")
    parser.add_argument("--filter", choices=("on", "off"), default="on",
                        help="on: the safety filter the policy was trained with (from its metadata); "
                             "off: the policy alone")
    parser.add_argument("--fidelity", choices=("F0", "F1"), default="F0",
                        help="F0: the assignment's kinematics; F1: turn-then-drive deployment kinematics")
    parser.add_argument("--out", type=Path, default=None, help="also write the JSON summary here")


def resolve_filter(metadata: dict[str, Any], mode: str, path: Path):
    """The filter ``--filter on|off`` asks for (``None`` for off)."""
    if mode == "off":
        return None
    kwargs = metadata.get("filter")
    if kwargs is None:
        raise ValueError(f"{path} was trained without a safety filter (metadata filter is null); "
                         "evaluate it with --filter off, or pick a policy trained with one")
    from marsnav.policy.train import filter_from_dict

    return filter_from_dict(kwargs)


def evaluate(policy, metadata: dict[str, Any], episodes: int, seed: int, safety_filter,
             fidelity: str) -> dict[str, Any]:
    """Roll out and summarise (the body of ``marsnav evaluate``)."""
    from marsnav.policy.evaluation import summarize

    env_config = EnvConfig(**metadata["env"]) if "env" in metadata else EnvConfig()
    from marsnav.env.scenario import sample_scenarios

    scenarios = sample_scenarios(np.random.default_rng(seed), episodes, env_config)
    start = time.perf_counter()
    if fidelity == "F0":
        from marsnav.env.rollout import rollout_f0

        batch = rollout_f0(policy, scenarios, safety_filter=safety_filter, config=env_config)
    else:
        try:
            from marsnav.controllers import rollout_f1
        except ImportError as error:
            raise ValueError(f"fidelity F1 needs marsnav.controllers.rollout_f1, which this build "
                             f"lacks ({error}); use --fidelity F0") from error
        batch = rollout_f1(policy, scenarios, safety_filter=safety_filter, config=env_config)
    wall = time.perf_counter() - start
    summary = summarize(batch, scenarios, env_config)
    return {"fidelity": fidelity, "seed": seed, "filter": getattr(safety_filter, "to_dict", lambda: None)(),
            **summary, "wall_time_s": wall}


def run(args: argparse.Namespace) -> int:
    from marsnav.policy.loading import load_policy

    if args.episodes < 1:
        raise ValueError(f"--episodes must be at least 1, got {args.episodes}")
    policy = load_policy(args.policy)
    metadata = policy.metadata
    training = metadata.get("training", {})
    if args.seed == training.get("seed"):
        raise ValueError(f"--seed {args.seed} is the seed {args.policy} was trained with; pick another "
                         "so that the evaluation scenarios are held out")
    safety_filter = resolve_filter(metadata, args.filter, args.policy)
    result = {"policy": str(args.policy), "name": metadata.get("name"), "filter_mode": args.filter,
              **evaluate(policy, metadata, args.episodes, args.seed, safety_filter, args.fidelity)}
    text = json.dumps(result, indent=None, allow_nan=True)
    print(text)
    if args.out is not None:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(json.dumps(result, indent=2) + "\n")
    return 0
