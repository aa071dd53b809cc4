"""``marsnav world``: write the Gazebo SDF world of a seeded or explicit scenario.

A scenario given with ``--scenario`` must be one the configuration's filter can run safely
(:func:`marsnav.sdf.check.check_scenario`: start and target on the map, no boulder's guarded disk
on the start or the target, guarded disks apart): otherwise the command refuses (exit 2) and
writes nothing, because ``marsnav sim`` and ``marsnav deploy`` would refuse the world anyway.
``--allow-unsafe`` writes it all the same (to study a failure) with a warning per broken rule.
Breaking only the random draw's placement rules (margins, distances) is a warning: a hand-made
scenario may be tighter than a random draw and still safe.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

from marsnav.cli import UsageError, output_file
from marsnav.env.scenario import Scenario, sample_scenario
from marsnav.sdf.check import check_scenario
from marsnav.sdf.schema import SdfError
from marsnav.sdf.world import GAZEBO_FLAVOURS, write_world
from marsnav.system.io import load_config


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--seed", type=int, default=0,
                        help="draw the scenario from numpy.random.default_rng(SEED) with the "
                             "configuration's placement rules (default 0; ignored with --scenario)")
    parser.add_argument("--scenario", metavar="JSON",
                        help='an exact scenario: JSON text or a .json file with {"rover": [x, y], '
                             '"target": [x, y], "boulders": [[x, y], ...]} in metres')
    parser.add_argument("--allow-unsafe", action="store_true",
                        help="write a --scenario the configuration's filter cannot run safely "
                             "(boulder on the start or the target, guarded disks that touch)")
    parser.add_argument("--out", required=True, type=Path, help="the .sdf file to write")
    parser.add_argument("--gazebo", choices=GAZEBO_FLAVOURS, default="harmonic",
                        help="plugin names for Gazebo Harmonic (gz-sim) or Fortress (ignition-gazebo)")


def _scenario(text: str) -> Scenario:
    path = Path(text)
    if not text.lstrip().startswith("{") and path.is_file():
        try:
            text = path.read_text(encoding="utf-8")
        except UnicodeDecodeError:
            raise ValueError(f"--scenario {path} is not a UTF-8 JSON file") from None
    try:
        data = json.loads(text)
    except json.JSONDecodeError as error:
        raise ValueError(f"--scenario is neither a JSON object nor a JSON file: {error}") from None
    if not isinstance(data, dict):
        raise ValueError("--scenario must be a JSON object with rover, target and boulders")
    return Scenario.from_dict(data)


def _warn(message: str) -> None:
    print(f"marsnav world: warning: {message}", file=sys.stderr)


def run(args: argparse.Namespace) -> int:
    output_file(args.out)
    config = load_config(args.config)
    if args.scenario is not None:
        scenario, seed = _scenario(args.scenario), None
        try:
            check_scenario(scenario, config, "--scenario")
        except SdfError as error:
            if not args.allow_unsafe:
                raise UsageError(f"{error} (--allow-unsafe writes it anyway)") from None
            _warn(f"writing an unsafe scenario (--allow-unsafe): {error}")
        for problem in scenario.violations(config.env):
            _warn(f"the scenario breaks a placement rule: {problem}")
    else:
        scenario, seed = sample_scenario(np.random.default_rng(args.seed), config.env), args.seed
    path = write_world(args.out, scenario, gazebo=args.gazebo, config=config, seed=seed)
    print(json.dumps({"world": str(path), "gazebo": args.gazebo, "seed": seed, **scenario.to_dict()}))
    return 0
