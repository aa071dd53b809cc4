"""``marsnav evaluate --policy PATH --episodes N --seed S [--filter on|none] [--fidelity F0|F1|F2]``.

Runs the policy on ``N`` scenarios drawn from ``default_rng(S)`` and prints one JSON summary:
counts per event, success rate, mean and p95 time, mean time relative to the straight-line
lower bound ``ceil(distance to the target square / v·Δt)``, filter interventions per episode.
The system configuration is the user's (``--config``, else the defaults, whose filter is the
deployment filter), which the policy's training configuration may only make more conservative
(:func:`marsnav.system.io.resolve_config`): a policy trained without a filter is evaluated with
the deployment filter. ``--filter none`` (or its old name ``off``) runs it without any filter,
which the summary (``filter``) and a warning on stderr say. ``S`` must differ from the policy's
training seed so that the scenarios are held out. ``--trusted-key`` (and ``MARSNAV_TRUSTED_KEYS``):
the policy must be signed by one of these keys (:mod:`marsnav.policy.signing`).

Exit code 1 when any episode collided or left the map (the summary is printed and written all
the same), or when the policy file is refused; timeouts are a figure of the summary, not a
failure: a policy that is slow in some scenarios is not unsafe. Exit code 2 for a command line
that cannot evaluate the policy: ``S`` equal to its training seed, a ``--config`` whose
``filter.mode`` is ``none`` without ``--filter none``.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from marsnav.cli import UsageError, bounded_int, output_file
from marsnav.compose.factory import FIDELITIES
from marsnav.policy.evaluation import held_out
from marsnav.policy.loading import load_policy
from marsnav.policy.signing import add_trust_arguments, trusted_keys_of
from marsnav.system.io import resolve_config
from marsnav.system.safety_settings import filter_record, unfiltered_warning

MAX_EPISODES = 1_000_000
"""The most episodes one ``evaluate`` runs: they run as one batch, whose per-episode arrays and
per-step state (a few kB an episode) must fit in memory; campaigns beyond this are ``verify``'s."""


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--policy", type=Path, required=True,
                        help="exported .npz (or its .json), or an SB3 .zip")
    parser.add_argument("--episodes", type=bounded_int(1, MAX_EPISODES, "evaluate runs every episode in one "
                                                       "batch in memory; marsnav verify runs more, in shards"),
                        default=10_000, help=f"number of scenarios (at most {MAX_EPISODES:,})")
    parser.add_argument("--seed", type=int, default=12_345,
                        help="scenario seed: default_rng(seed); must differ from the training seed")
    parser.add_argument("--filter", choices=("on", "none", "off"), default="on",
                        help="on: the configuration's safety filter (--config or the defaults, made no "
                             "weaker by the policy's training configuration); none (or off): the policy "
                             "alone, said in the summary and on stderr")
    parser.add_argument("--fidelity", choices=FIDELITIES, default="F0",
                        help="F0: the assignment's kinematics; F1: turn-or-drive deployment kinematics; "
                             "F2: physics")
    parser.add_argument("--out", type=Path, default=None, help="also write the JSON summary here")
    add_trust_arguments(parser)


UNSAFE_EVENTS = ("collision", "out_of_bounds")
"""Outcomes that make ``marsnav evaluate`` exit 1."""


def run(args: argparse.Namespace) -> int:
    if args.out is not None:
        output_file(args.out)
    policy = load_policy(args.policy, trusted_keys_of(args))
    training = policy.metadata.get("training")
    if isinstance(training, dict) and args.seed == training.get("seed"):
        raise UsageError(f"--seed {args.seed} is the seed {args.policy} was trained with; pick another "
                         "so that the evaluation scenarios are held out")
    explicit = None if args.filter == "on" else "none"
    config = resolve_config(args.config, policy.config, explicit, str(args.policy))
    warning = unfiltered_warning("marsnav evaluate", config, f"--filter {args.filter}")
    if warning:
        print(warning, file=sys.stderr)
    result = {"policy": str(args.policy), "name": policy.metadata.get("name"), "filter_mode": args.filter,
              "filter": filter_record(config, explicit), "signed_by": policy.signed_by,
              **held_out(policy, config, args.episodes, args.seed, args.fidelity)}
    if sum(result["counts"].values()) != result["episodes"]:  # every episode ends in exactly one event
        raise RuntimeError(f"the outcome counts {result['counts']} do not add up to {result['episodes']} "
                           "episodes")
    print(json.dumps(result, indent=None, allow_nan=True))
    if args.out is not None:
        args.out.write_text(json.dumps(result, indent=2) + "\n")
    unsafe = {event: result["counts"][event] for event in UNSAFE_EVENTS if result["counts"][event]}
    if unsafe:
        print(f"marsnav evaluate: {', '.join(f'{n} {e}' for e, n in unsafe.items())} in "
              f"{result['episodes']} episodes", file=sys.stderr)
        return 1
    return 0
