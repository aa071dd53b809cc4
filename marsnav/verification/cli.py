"""``marsnav verify``: Monte Carlo verification campaign with confidence bounds.

Examples::

    marsnav verify --episodes 10000                       # baseline table, F0 and F1, 2 cores
    marsnav verify --policies ppo_cbf --filter on --fidelity F0 --episodes 1000000 --out results/f0_1e6
    marsnav verify --fidelity F2 --episodes 200 --ray local
    marsnav verify ... --resume                           # continue an interrupted campaign
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

from marsnav.system.io import load_config
from marsnav.verification.spec import (
    BUILTIN_POLICIES,
    DEFAULT_SHARD_SIZES,
    FIDELITIES,
    FILTER_OFF,
    LEARNED_POLICIES,
    CampaignSpec,
    PolicySpec,
    Row,
    filter_kind_for,
)

DEFAULT_POLICIES = ("straight_line", "ppo_nofilter", "ppo_cbf")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--policies", nargs="+", default=None, metavar="POLICY",
                        help=f"built-in ({', '.join(BUILTIN_POLICIES)}), shipped "
                             f"({', '.join(LEARNED_POLICIES)}) or NAME=PATH.npz; default: "
                             f"{' '.join(DEFAULT_POLICIES)} (shipped ones only if their model exists)")
    parser.add_argument("--fidelity", nargs="+", default=["F0", "F1"], choices=FIDELITIES)
    parser.add_argument("--filter", nargs="+", default=["off", "on"], choices=["off", "on"],
                        dest="filters", help="rows without and/or with the safety filter")
    parser.add_argument("--episodes", type=int, default=10_000, help="scenarios per row")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", type=Path, default=Path("results/campaign"))
    parser.add_argument("--resume", action="store_true", help="continue the campaign in --out")
    parser.add_argument("--ray", nargs="?", const="local", default=None, metavar="ADDRESS",
                        help="run on Ray: a cluster address, 'auto', or 'local' (default when given "
                             "without a value: a private local instance with --workers CPUs)")
    parser.add_argument("--workers", type=int, default=min(2, os.cpu_count() or 1),
                        help="local worker processes (default: min(2, cores))")
    parser.add_argument("--models-dir", type=Path, default=Path("models"))
    parser.add_argument("--shard-size", type=int, default=None,
                        help=f"episodes per shard for every fidelity (default {DEFAULT_SHARD_SIZES})")
    parser.add_argument("--oracle-radius", type=float, default=None,
                        help="guarded radius of the oracle's disks (default: the env's 2 m rule)")
    parser.add_argument("--worst", type=int, default=12, help="worst-episode trajectories to plot")
    parser.add_argument("--no-plots", action="store_true")
    parser.add_argument("--no-progress", action="store_true")


def resolve_policy(text: str, models_dir: Path) -> PolicySpec:
    """``straight_line`` / ``random`` / ``ppo_cbf`` / ``NAME=PATH`` → a :class:`PolicySpec`.

    Learned policies are loaded once here to record their weights hash and training filter.
    """
    name, _, path = text.partition("=")
    if not path:
        if name in BUILTIN_POLICIES:
            return PolicySpec(name)
        if name not in LEARNED_POLICIES:
            raise ValueError(f"unknown policy {name!r}: use one of {BUILTIN_POLICIES + tuple(LEARNED_POLICIES)} "
                             "or NAME=PATH.npz")
        path = str(models_dir / Path(LEARNED_POLICIES[name]).name)
    from marsnav.policy import load_policy

    resolved = Path(path).resolve()
    policy = load_policy(resolved)
    config = policy.config.to_dict() if policy.config is not None else None
    return PolicySpec(name, str(resolved), policy.sha256, config)


def build_spec(args: argparse.Namespace) -> CampaignSpec:
    names = args.policies
    if names is None:
        names = [n for n in DEFAULT_POLICIES
                 if n in BUILTIN_POLICIES or (args.models_dir / Path(LEARNED_POLICIES[n]).name).is_file()]
        missing = sorted(set(DEFAULT_POLICIES) - set(names))
        if missing:
            print(f"marsnav verify: no model for {missing} in {args.models_dir}; running without them",
                  file=sys.stderr)
    policies = [resolve_policy(n, args.models_dir) for n in names]
    rows = []
    for fidelity in args.fidelity:
        for policy in policies:
            for choice in args.filters:
                kind = FILTER_OFF if choice == "off" else filter_kind_for(policy, fidelity)
                rows.append(Row(policy, fidelity, kind))
    shard_sizes = dict(DEFAULT_SHARD_SIZES)
    if args.shard_size is not None:
        shard_sizes = {f: args.shard_size for f in FIDELITIES}
    return CampaignSpec(rows=tuple(rows), episodes=args.episodes, seed=args.seed,
                        config=load_config(args.config), oracle_radius_m=args.oracle_radius,
                        shard_sizes=shard_sizes)


def run(args: argparse.Namespace) -> int:
    from marsnav.verification.campaign import run_campaign

    spec = build_spec(args)
    summary = run_campaign(spec, args.out, resume=args.resume, workers=args.workers,
                           use_ray=args.ray is not None, ray_address=args.ray,
                           progress=not args.no_progress, plots=not args.no_plots, worst=args.worst)
    from marsnav.verification.report import markdown_table

    print(markdown_table(summary))
    print(f"\nwrote {args.out}/summary.json, table.md and plots in {summary['run']['wall_time_s']:.1f} s")
    return 0
