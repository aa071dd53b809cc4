"""Where an F0 campaign spends its time: policy forward pass, filter, rules, oracle, sampling.

``python -m marsnav.verification.profile [--policy PATH.npz|straight_line] [--episodes 10000]``
prints one JSON line: CPU seconds (``time.process_time``, robust on a shared machine) of each
part of one batched block, per episode and per rover-step, and the projected CPU time of a
10⁶-episode campaign. The rules are everything ``rollout_f0`` does besides the policy and the
filter (observation, clearance, segment clearance, classification, bookkeeping).
"""

from __future__ import annotations

import argparse
import json
import time
from typing import Any

import numpy as np

from marsnav.env.rollout import rollout_f0
from marsnav.env.scenario import sample_scenarios
from marsnav.verification.oracle import oracle_lengths


class _Timed:
    """Wraps ``obj.method`` and accumulates its CPU time."""

    def __init__(self, obj: Any, method: str) -> None:
        self._call = getattr(obj, method)
        self.seconds = 0.0
        self.calls = 0

    def __call__(self, *args: Any, **kwargs: Any) -> Any:
        start = time.process_time()
        try:
            return self._call(*args, **kwargs)
        finally:
            self.seconds += time.process_time() - start
            self.calls += 1


class _PolicyProxy:
    def __init__(self, policy: Any) -> None:
        self.act = _Timed(policy, "act")


class _FilterProxy:
    def __init__(self, safety_filter: Any) -> None:
        self.filter = _Timed(safety_filter, "filter")


def profile_f0(policy: Any, safety_filter: Any, episodes: int = 10_000, seed: int = 0) -> dict[str, Any]:
    """CPU-time breakdown of one batched F0 block of ``episodes`` scenarios."""
    start = time.process_time()
    scenarios = sample_scenarios(np.random.default_rng([seed, 0]), episodes)
    sampling = time.process_time() - start
    timed_policy = _PolicyProxy(policy)
    timed_filter = _FilterProxy(safety_filter) if safety_filter is not None else None
    start = time.process_time()
    batch = rollout_f0(timed_policy, scenarios, timed_filter)
    total = time.process_time() - start
    start = time.process_time()
    oracle_lengths(scenarios.rover, scenarios.target, scenarios.boulders, 2.0)
    oracle = time.process_time() - start
    policy_s = timed_policy.act.seconds
    filter_s = timed_filter.filter.seconds if timed_filter is not None else 0.0
    rover_steps = int(np.sum(batch.steps))
    parts = {"policy": policy_s, "filter": filter_s, "rules": total - policy_s - filter_s,
             "oracle": oracle, "sampling": sampling}
    per_episode = sum(parts.values()) / episodes
    return {
        "benchmark": "verification_f0_profile",
        "episodes": episodes,
        "rover_steps": rover_steps,
        "batch_steps": timed_policy.act.calls,
        "cpu_s": parts,
        "us_per_rover_step": {k: 1e6 * v / rover_steps for k, v in parts.items() if k not in ("oracle", "sampling")},
        "us_per_episode": {k: 1e6 * v / episodes for k, v in parts.items()},
        "projected_cpu_s_for_1e6_episodes": per_episode * 1e6,
        "projected_wall_s_for_1e6_on_2_idle_cores": per_episode * 1e6 / 2,
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m marsnav.verification.profile", description=__doc__)
    parser.add_argument("--policy", default="straight_line", help="straight_line or an exported .npz")
    parser.add_argument("--filter", choices=["training", "assignment", "deployment", "off"], default=None,
                        help="default: the policy's training filter, else the assignment's CBFFilter()")
    parser.add_argument("--episodes", type=int, default=10_000)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args(argv)
    from marsnav import safety

    if args.policy == "straight_line":
        from marsnav.controllers import StraightLinePolicy

        policy, trained = StraightLinePolicy(), None
    else:
        from marsnav.policy import load_policy

        policy = load_policy(args.policy)
        trained = policy.metadata.get("filter")
    kind = args.filter or ("training" if trained is not None else "assignment")
    safety_filter = {"training": lambda: safety.CBFFilter(**trained) if trained else None,
                     "assignment": safety.CBFFilter, "deployment": safety.deployment_filter,
                     "off": lambda: None}[kind]()
    result = profile_f0(policy, safety_filter, args.episodes, args.seed)
    result.update({"policy": args.policy, "filter": kind})
    print(json.dumps(result))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
