"""``marsnav verify``: Monte Carlo verification campaign with confidence bounds.

Examples::

    marsnav verify --episodes 10000                       # baseline table, F0 and F1, 2 cores
    marsnav verify --policies ppo_cbf --filter on --fidelity F0 --episodes 1000000 --out results/f0_1e6
    marsnav verify --fidelity F2 --episodes 200 --ray local
    marsnav verify ... --resume                           # continue an interrupted campaign

SIGINT or SIGTERM stops the campaign at once: every worker process ends, the finished shards
stay in ``--out``, the command exits 128 + the signal number with one line saying so, and
``--resume`` continues to the same summary an uninterrupted run gives. Stored shards are
checked before they are counted (:mod:`marsnav.verification.store`); a refused one is redone
with a warning naming it.
"""

from __future__ import annotations

import argparse
import os
import signal
import sys
from pathlib import Path
from typing import Any

from marsnav import resources
from marsnav.cli import (
    Interrupted,
    UsageError,
    bounded_int,
    non_negative_int,
    output_dir,
    positive_float,
    positive_int,
)
from marsnav.env.config import clip, quote
from marsnav.policy.loading import load_policy, require_trusted_policy
from marsnav.policy.signing import add_trust_arguments, trusted_keys_of
from marsnav.system.io import load_config
from marsnav.verification.backends import MAX_WORKERS
from marsnav.verification.films import FILM_ORDERS, MAX_FILMS, films_by, replay_refusal
from marsnav.verification.report import markdown_table
from marsnav.verification.spec import (
    BUILTIN_POLICIES,
    DEFAULT_SHARD_SIZES,
    FIDELITIES,
    FILTER_OFF,
    LEARNED_POLICIES,
    MAX_EPISODES,
    CampaignSpec,
    PolicySpec,
    Row,
    check_policy_name,
    filter_kind_for,
)

DEFAULT_POLICIES = ("straight_line", "tangent", *LEARNED_POLICIES)
"""Every baseline that means something (``random`` only shows that the filter holds) and every
shipped policy."""


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--policies", nargs="+", default=None, metavar="POLICY",
                        help=f"built-in ({', '.join(BUILTIN_POLICIES)}), shipped "
                             f"({', '.join(LEARNED_POLICIES)}) or NAME=PATH.npz; default: "
                             f"{' '.join(DEFAULT_POLICIES)} (a shipped one missing from --models-dir is an error)")
    parser.add_argument("--fidelity", nargs="+", default=["F0", "F1"], choices=FIDELITIES)
    parser.add_argument("--filter", nargs="+", default=["off", "on"], choices=["off", "on"],
                        dest="filters", help="rows without and/or with the safety filter")
    parser.add_argument("--episodes", type=bounded_int(1, MAX_EPISODES, "the summary holds each row's "
                                                       "per-episode arrays in memory"),
                        default=10_000, help=f"scenarios per row (at most {MAX_EPISODES:,})")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", type=Path, default=Path("results/campaign"))
    parser.add_argument("--resume", action="store_true", help="continue the campaign in --out")
    parser.add_argument("--ray", nargs="?", const="local", default=None, metavar="ADDRESS",
                        help="run on Ray: a cluster address, 'auto', or 'local' (default when given "
                             "without a value: a private local instance with --workers CPUs)")
    parser.add_argument("--workers", type=bounded_int(1, MAX_WORKERS, "one process or Ray CPU each"),
                        default=min(2, os.cpu_count() or 1),
                        help=f"local worker processes (default: min(2, cores); at most {MAX_WORKERS})")
    parser.add_argument("--models-dir", type=Path, default=None,
                        help="folder of the shipped policies' .npz files (default: the ones "
                             "installed with marsnav, marsnav.resources.models_dir())")
    parser.add_argument("--shard-size", type=positive_int, default=None,
                        help=f"episodes per shard for every fidelity (default {DEFAULT_SHARD_SIZES})")
    parser.add_argument("--oracle-radius", type=positive_float, default=None,
                        help="guarded radius of the oracle's disks (default: the configuration's "
                             "clearance rule, boulder radius plus clearance)")
    parser.add_argument("--worst", type=non_negative_int, default=12, help="worst-episode trajectories to plot")
    parser.add_argument("--no-plots", action="store_true")
    parser.add_argument("--video-worst", type=bounded_int(0, MAX_FILMS, "each film takes a second or two"),
                        default=0, metavar="K",
                        help="also write top-down films of the K worst episodes the shards kept "
                             "(collisions, footprint breaches, leaving the map, timeouts, then the smallest clearance) "
                             f"into OUT/films/ (at most {MAX_FILMS}; needs marsnav[sim])")
    parser.add_argument("--video-by", choices=FILM_ORDERS, default="clearance",
                        help="what --video-worst ranks by: clearance (collisions, breaches, ..., the "
                             "smallest clearance) or time (the slowest successful episodes, over the "
                             "oracle's time, replayed)")
    parser.add_argument("--no-progress", action="store_true")
    add_trust_arguments(parser)


def resolve_policy(text: str, models_dir: Path, trusted_keys: tuple[Path, ...] = ()) -> PolicySpec:
    """``straight_line`` / ``random`` / ``ppo_cbf`` / ``NAME=PATH`` → a :class:`PolicySpec`.

    Learned policies are loaded once here to record their weights hash and training filter, and
    (with ``trusted_keys``) to check their signature; the shards load the file by that hash.
    """
    name, _, path = text.partition("=")
    if path:
        try:
            check_policy_name(name)  # it names the shard files: no path may leave --out
        except ValueError as error:
            raise UsageError(f"--policies {clip(text, 80)}: {error}") from None
    if not path:
        if name in BUILTIN_POLICIES:
            return PolicySpec(name)
        if name not in LEARNED_POLICIES:
            raise UsageError(f"--policies: unknown policy {quote(name)}; use one of "
                             f"{', '.join((*BUILTIN_POLICIES, *LEARNED_POLICIES))} or NAME=PATH.npz")
        path = str(models_dir / Path(LEARNED_POLICIES[name]).name)
    resolved = Path(path).resolve()
    policy = load_policy(resolved)
    require_trusted_policy(policy, trusted_keys, str(resolved))
    config = policy.config.to_dict() if policy.config is not None else None
    fidelity = policy.metadata.get("training", {}).get("settings", {}).get("fidelity")
    return PolicySpec(name, str(resolved), policy.sha256, config, tuple(policy.observation_names), fidelity)


def build_spec(args: argparse.Namespace) -> CampaignSpec:
    if args.models_dir is None:
        args.models_dir = resources.models_dir()  # MissingData (exit 1) when the install lacks its data
    names = args.policies
    if names is None:  # the defaults include every shipped policy: one missing is an error
        names = list(DEFAULT_POLICIES)
        missing = [Path(LEARNED_POLICIES[n]).name for n in names
                   if n in LEARNED_POLICIES and not (args.models_dir / Path(LEARNED_POLICIES[n]).name).is_file()]
        if missing:
            raise FileNotFoundError(f"--models-dir {args.models_dir} lacks the shipped "
                                    f"polic{'y' if len(missing) == 1 else 'ies'} {', '.join(missing)}; "
                                    "name the policies to run with --policies (e.g. --policies "
                                    "straight_line tangent for the baselines only)")
    keys = trusted_keys_of(args)
    policies = [resolve_policy(n, args.models_dir, keys) for n in names]
    rows = []
    for fidelity in args.fidelity:
        for policy in policies:
            if fidelity == "F0" and policy.needs_heading:
                if args.policies is not None:
                    print(f"marsnav verify: {policy.name} reads the rover's heading, which the holonomic "
                          "F0 plant does not have; skipping its F0 rows", file=sys.stderr)
                continue
            for choice in args.filters:
                kind = FILTER_OFF if choice == "off" else filter_kind_for(policy, fidelity)
                rows.append(Row(policy, fidelity, kind))
    shard_sizes = dict(DEFAULT_SHARD_SIZES)
    if args.shard_size is not None:
        shard_sizes = {f: args.shard_size for f in FIDELITIES}
    config = load_config(args.config)
    try:
        return CampaignSpec(rows=tuple(rows), episodes=args.episodes, seed=args.seed, config=config,
                            oracle_radius_m=args.oracle_radius, shard_sizes=shard_sizes)
    except ValueError as error:  # --episodes, --seed, --shard-size that do not fit together
        raise UsageError(f"{error}") from None


def run_spec(spec: CampaignSpec, args: argparse.Namespace, out: Path) -> dict[str, Any]:
    """Run (or, with ``args.resume``, resume) the campaign ``spec`` in the folder ``out`` with the
    backend (``--ray``, ``--workers``), progress, plot and worst-episode options of ``args``;
    returns its summary (also in ``out/summary.json``). SIGINT or SIGTERM stop it at once:
    :class:`~marsnav.cli.Interrupted`, saying that the finished shards are kept in ``out`` and
    that ``--resume`` continues. ``marsnav verify`` runs one; ``marsnav stress`` one per magnitude."""
    from marsnav.verification.campaign import run_campaign

    try:
        return run_campaign(spec, out, resume=args.resume, workers=args.workers,
                            use_ray=args.ray is not None, ray_address=args.ray,
                            progress=not args.no_progress, plots=not args.no_plots, worst=args.worst)
    except KeyboardInterrupt as interrupt:  # SIGINT, or SIGTERM (marsnav.cli.Interrupted)
        signum = getattr(interrupt, "signum", signal.SIGINT)
        # A private pool or Ray instance is gone; tasks already on a shared Ray cluster may run on.
        stopped = "every worker has stopped; " if args.ray in (None, "local") else ""
        raise Interrupted(signum, f"{stopped}the finished shards are kept in {out}: run the "
                                  "same command with --resume to continue") from None


def check_film_options(args: argparse.Namespace, spec: CampaignSpec) -> None:
    """:class:`UsageError` for films that cannot be made (before any work): ``--video-by time``
    of episodes that cannot be replayed (:func:`marsnav.verification.films.replay_refusal`)."""
    refusal = replay_refusal(spec) if args.video_worst and args.video_by == "time" else None
    if refusal is not None:
        raise UsageError(refusal)


def run(args: argparse.Namespace) -> int:
    spec = build_spec(args)  # a command line that names no campaign leaves no folder behind
    check_film_options(args, spec)
    output_dir(args.out)  # a file or a read-only folder: refused before any work
    summary = run_spec(spec, args, args.out)
    print(markdown_table(summary))
    print(f"\nwrote {args.out}/summary.json, table.md and plots in {summary['run']['wall_time_s']:.1f} s")
    if args.video_worst:
        for path in films_by(args.video_by, spec, args.out, args.video_worst):
            print(f"film {path}")
    return 0
