"""``marsnav stress``: sweep one disturbance, a verification campaign per magnitude, and the envelope.

Examples::

    marsnav stress --disturbance pose_bias_m --values 0 0.05 0.1 0.2 0.4 0.8 --policies ppo_cbf_f1 \\
        --filter on --fidelity F1 --episodes 2000 --seed 0 --out results/stress_bias
    marsnav stress ... --resume                 # continue an interrupted sweep

``--disturbance KEY`` names a setting of the configuration's ``disturbance`` section
(:func:`marsnav.verification.envelope.disturbance_keys`); ``--values`` its magnitudes (any order,
each once, each in the key's range). Every other setting, the other disturbances included, is
``--config``'s. Every option of ``marsnav verify`` applies to each magnitude's campaign, which is
exactly the campaign ``marsnav verify --config F`` runs when F sets ``disturbance.KEY: V``, in
``OUT/KEY=V/`` (``summary.json``, ``table.md``, its plots). Then ``OUT/envelope.json``,
``envelope.md`` and (unless ``--no-plots``) ``envelope.png`` gather them
(:mod:`marsnav.verification.envelope`).

SIGINT or SIGTERM stop the sweep as they stop ``verify``: the finished magnitudes' campaigns
and the running one's finished shards stay in ``OUT``, the command exits 128 + the signal number
with one line saying so, and ``--resume`` continues each magnitude's campaign where it stopped.
"""

from __future__ import annotations

import argparse
import math
import signal
from pathlib import Path
from typing import Any

from marsnav.cli import Interrupted, UsageError, output_dir
from marsnav.env.config import ConfigError, clip, quote
from marsnav.system.config import SystemConfig
from marsnav.verification import cli as verify_cli
from marsnav.verification import store
from marsnav.verification.envelope import (
    ENVELOPE_JSON,
    ENVELOPE_MD,
    ENVELOPE_PNG,
    NOT_A_MAGNITUDE,
    SECTION,
    Point,
    disturbance_keys,
    markdown_table,
    plan_points,
    point_config,
    sorted_values,
    sweep,
    value_text,
    write_envelope,
)
from marsnav.verification.films import films_by

MAX_VALUES = 100
"""The most magnitudes one sweep takes (each is a whole campaign)."""
DEFAULT_OUT = Path("results/stress")


def disturbance_key(text: str) -> str:
    """argparse ``type=``: a disturbance setting, ``KEY`` or ``disturbance.KEY``."""
    key = text.removeprefix(f"{SECTION}.")
    if key in NOT_A_MAGNITUDE:
        raise argparse.ArgumentTypeError(f"{SECTION}.{key} seeds the disturbance draws, it is no magnitude "
                                         f"(set it with --config); sweep one of {', '.join(disturbance_keys())}")
    if key not in disturbance_keys():
        raise argparse.ArgumentTypeError(f"{quote(text)} is not a disturbance setting; use one of "
                                         f"{', '.join(disturbance_keys())}")
    return key


def finite_float(text: str) -> float:
    """argparse ``type=``: a finite number (the key's range is the configuration's to check)."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a number, got {clip(repr(text))}") from None
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"must be a finite number, got {clip(repr(text))}")
    return value


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--disturbance", required=True, type=disturbance_key, metavar="KEY",
                        help=f"the disturbance to sweep: one of {', '.join(disturbance_keys())} "
                             "(`marsnav config show` gives their meaning and units)")
    parser.add_argument("--values", required=True, nargs="+", type=finite_float, metavar="V",
                        help=f"its magnitudes, each once and within the key's range (sorted here; at "
                             f"most {MAX_VALUES}); each runs one campaign, in OUT/KEY=V/")
    verify_cli.add_arguments(parser)
    parser.set_defaults(out=DEFAULT_OUT)


def checked_values(key: str, values: list[float], config: SystemConfig) -> tuple[float, ...]:
    """``values`` increasing, or :class:`UsageError` naming the first one refused: repeated,
    too many, or outside ``disturbance.KEY``'s range (the configuration's check, one line)."""
    if len(values) > MAX_VALUES:
        raise UsageError(f"--values gives {len(values)} magnitudes, more than {MAX_VALUES} (each is a "
                         "whole campaign)")
    try:
        ordered = sorted_values(values)
    except ValueError as error:
        raise UsageError(f"--values: {error}") from None
    for value in ordered:
        try:
            point_config(config, key, value)
        except ConfigError as error:
            raise UsageError(f"--values {value_text(value)}: {error}") from None
    return ordered


def run(args: argparse.Namespace) -> int:
    key = args.disturbance
    spec = verify_cli.build_spec(args)  # the campaign verify would run with --config
    values = checked_values(key, args.values, spec.config)
    points = plan_points(spec, key, values, args.out)
    verify_cli.check_film_options(args, spec)  # every magnitude runs the same rows
    output_dir(args.out)  # a file or a read-only folder: refused before any work
    for point in points:  # a folder holding another campaign: refused before any work
        store.prepare(point.out_dir, point.spec, args.resume)

    def run_point(point: Point) -> dict[str, Any]:
        summary = verify_cli.run_spec(point.spec, args, point.out_dir)
        print(f"{SECTION}.{key} = {value_text(point.value)}: wrote {point.out_dir}/summary.json, table.md "
              f"in {summary['run']['wall_time_s']:.1f} s", flush=True)
        if args.video_worst:
            for path in films_by(args.video_by, point.spec, point.out_dir, args.video_worst):
                print(f"film {path}")
        return summary

    try:
        envelope = sweep(key, points, run_point, args.command_line)
    except Interrupted as interrupt:
        stopped = "every worker has stopped; " if args.ray in (None, "local") else ""
        raise Interrupted(interrupt.signum, f"{stopped}the finished magnitudes and shards are kept in "
                                            f"{args.out}: run the same command with --resume to "
                                            "continue") from None
    except KeyboardInterrupt:  # outside a campaign (between two)
        raise Interrupted(signal.SIGINT, f"the finished magnitudes are kept in {args.out}: run the same "
                                         "command with --resume to continue") from None
    write_envelope(envelope, args.out, plots=not args.no_plots)
    print()
    print(markdown_table(envelope))
    written = [ENVELOPE_JSON, ENVELOPE_MD] + ([] if args.no_plots else [ENVELOPE_PNG])
    print(f"\nwrote {', '.join(f'{args.out}/{name}' for name in written)}")
    return 0
