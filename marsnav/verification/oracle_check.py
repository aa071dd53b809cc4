"""Validate the oracle against the fine-grid search on seeded random scenarios.

``python -m marsnav.verification.oracle_check [--scenarios 100] [--spacing 0.1] [--radius R]``
prints one JSON line: how many scenarios (all with a detour: the straight line is blocked),
the smallest and largest grid/oracle length ratio (must be ≥ 1 and ≤ 1.01), and the CPU time of
the oracle per scenario on a 10⁴ batch. The scenarios, map and target square are the default
configuration's; ``R`` defaults to its guarded radius (boulder radius plus clearance).
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np

from marsnav.env.config import DEFAULT_CONFIG
from marsnav.env.rules import distance_to_target_square
from marsnav.env.scenario import sample_scenarios
from marsnav.verification.grid import grid_path_length
from marsnav.verification.oracle import oracle_lengths


def check(scenarios: int, spacing: float, reach: int, radius: float, seed: int) -> dict:
    batch = sample_scenarios(np.random.default_rng(seed), 10_000)
    start = time.process_time()
    lengths = oracle_lengths(batch.rover, batch.target, batch.boulders, radius,
                             DEFAULT_CONFIG.target_half_size_m, DEFAULT_CONFIG.map_size_m)
    cpu = time.process_time() - start
    straight = distance_to_target_square(batch.rover, batch.target)
    detour = np.flatnonzero(lengths > straight + 1e-6)
    picked = detour[:scenarios]
    ratios = np.array([grid_path_length(batch.rover[i], batch.target[i], batch.boulders[i], radius,
                                        spacing=spacing, reach=reach) / lengths[i] for i in picked])
    return {
        "check": "oracle_vs_grid", "seed": seed, "radius_m": radius, "grid_spacing_m": spacing,
        "grid_reach": reach, "scenarios": int(picked.size),
        "detour_share_of_10k": float(detour.size / 10_000),
        "grid_over_oracle_min": float(ratios.min()), "grid_over_oracle_max": float(ratios.max()),
        "grid_over_oracle_mean": float(ratios.mean()),
        "oracle_never_longer": bool(ratios.min() >= 1 - 1e-12), "within_1pct": bool(ratios.max() <= 1.01),
        "oracle_cpu_us_per_scenario": 1e6 * cpu / 10_000,
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m marsnav.verification.oracle_check", description=__doc__)
    parser.add_argument("--scenarios", type=int, default=100)
    parser.add_argument("--spacing", type=float, default=0.1)
    parser.add_argument("--reach", type=int, default=5)
    parser.add_argument("--radius", type=float, default=DEFAULT_CONFIG.guarded_radius_m)
    parser.add_argument("--seed", type=int, default=2024)
    args = parser.parse_args(argv)
    result = check(args.scenarios, args.spacing, args.reach, args.radius, args.seed)
    print(json.dumps(result))
    return 0 if result["oracle_never_longer"] and result["within_1pct"] else 1


if __name__ == "__main__":
    raise SystemExit(main())
