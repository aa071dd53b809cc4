"""``marsnav bench NAME``: run one benchmark (module ``marsnav.benchmarks.NAME``)."""

from __future__ import annotations

import argparse
import importlib
import sys

BENCHMARKS = {
    "env": "single env vs DummyVecEnv vs the batched env (steps/s)",
    "filter": "exact vs OSQP vs CVXPY safety filter (latency, batched throughput)",
    "train": "PPO on the batched env vs on DummyVecEnv of single envs (steps/s)",
}


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("name", choices=sorted(BENCHMARKS), help="; ".join(f"{k}: {v}" for k, v in BENCHMARKS.items()))
    parser.add_argument("rest", nargs=argparse.REMAINDER, help="arguments of that benchmark")


def run(args: argparse.Namespace) -> int:
    module = importlib.import_module(f"marsnav.benchmarks.{args.name}")
    bench = argparse.ArgumentParser(prog=f"marsnav bench {args.name}", description=BENCHMARKS[args.name])
    module.add_arguments(bench)
    return int(module.run(bench.parse_args(args.rest)) or 0)


if __name__ == "__main__":
    sys.exit(run(argparse.Namespace(name=sys.argv[1], rest=sys.argv[2:])))
