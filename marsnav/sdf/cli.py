"""``marsnav world``: write the Gazebo SDF world of a seeded or explicit scenario."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from marsnav.env.scenario import Scenario, sample_scenario
from marsnav.sdf.world import GAZEBO_FLAVOURS, write_world
from marsnav.system.io import load_config


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--seed", type=int, default=0,
                        help="draw the scenario from numpy.random.default_rng(SEED) with the "
                             "configuration's placement rules (default 0; ignored with --scenario)")
    parser.add_argument("--scenario", metavar="JSON",
                        help='an exact scenario: JSON text or a .json file with {"rover": [x, y], '
                             '"target": [x, y], "boulders": [[x, y], ...]} in metres')
    parser.add_argument("--out", required=True, type=Path, help="the .sdf file to write")
    parser.add_argument("--gazebo", choices=GAZEBO_FLAVOURS, default="harmonic",
                        help="plugin names for Gazebo Harmonic (gz-sim) or Fortress (ignition-gazebo)")


def _scenario(text: str) -> Scenario:
    path = Path(text)
    if not text.lstrip().startswith("{") and path.is_file():
        text = path.read_text(encoding="utf-8")
    try:
        data = json.loads(text)
    except json.JSONDecodeError as error:
        raise ValueError(f"--scenario is neither a JSON object nor a JSON file: {error}") from None
    if not isinstance(data, dict):
        raise ValueError("--scenario must be a JSON object with rover, target and boulders")
    return Scenario.from_dict(data)


def run(args: argparse.Namespace) -> int:
    config = load_config(args.config)
    if args.scenario is not None:
        scenario, seed = _scenario(args.scenario), None
        problems = scenario.violations(config.env)
        for problem in problems:
            print(f"marsnav world: warning: the scenario breaks a placement rule: {problem}")
    else:
        scenario, seed = sample_scenario(np.random.default_rng(args.seed), config.env), args.seed
    path = write_world(args.out, scenario, gazebo=args.gazebo, config=config, seed=seed)
    print(json.dumps({"world": str(path), "gazebo": args.gazebo, "seed": seed, **scenario.to_dict()}))
    return 0
