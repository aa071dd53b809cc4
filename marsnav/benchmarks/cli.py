"""``marsnav bench NAME``: run one benchmark (each module has ``add_arguments`` and ``run``)."""

from __future__ import annotations

import argparse
import importlib
import sys
from pathlib import Path

# name -> (module, what it measures)
BENCHMARKS = {
    "env": ("marsnav.benchmarks.env", "single env vs DummyVecEnv vs the batched env (steps/s)"),
    "filter": ("marsnav.benchmarks.filter", "exact vs OSQP vs CVXPY safety filter (latency, batched throughput)"),
    "train": ("marsnav.benchmarks.train", "PPO on the batched env vs on DummyVecEnv of single envs (steps/s)"),
    "disturbance": ("marsnav.benchmarks.disturbance", "a campaign's rollout with every disturbance on vs undisturbed (time ratio)"),
    "sim": ("marsnav.benchmarks.physics_cli", "F2 physics, MuJoCo and DART side by side: tracking and x real time"),
}


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("name", choices=sorted(BENCHMARKS), help="; ".join(f"{k}: {v[1]}" for k, v in BENCHMARKS.items()))
    parser.add_argument("rest", nargs=argparse.REMAINDER, help="arguments of that benchmark")


def run(args: argparse.Namespace) -> int:
    module_name, description = BENCHMARKS[args.name]
    module = importlib.import_module(module_name)
    bench = argparse.ArgumentParser(prog=f"marsnav bench {args.name}", description=description)
    # The benchmarks read args.config: `marsnav bench --config FILE NAME` or `marsnav bench NAME --config FILE`.
    bench.add_argument("--config", type=Path, default=getattr(args, "config", None), metavar="FILE",
                       help="system configuration (YAML or JSON); default: the defaults")
    module.add_arguments(bench)
    return int(module.run(bench.parse_args(args.rest)) or 0)


if __name__ == "__main__":
    sys.exit(run(argparse.Namespace(name=sys.argv[1], rest=sys.argv[2:])))
