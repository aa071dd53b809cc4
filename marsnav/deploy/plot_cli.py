"""``marsnav plot LOG [--world PATH] [--out DIR]``: redraw the deployment plots from a rover log."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from marsnav.env.scenario import Scenario
from marsnav.system.config import SystemConfig
from marsnav.system.io import load_config


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("log", type=Path, help="rover TXT log written by motion_command")
    parser.add_argument("--world", type=Path, default=None,
                        help="SDF world for boulders and target (default: the scenario in "
                        "summary.json beside the log, if there is one)")
    parser.add_argument("--out", type=Path, default=None, help="output directory (default: the log's)")


def scenario_for(log: Path, world: Path | None, config_path: Path | None
                 ) -> tuple[Scenario | None, SystemConfig]:
    """The scenario to draw and the configuration the episode ran with: ``--world`` and
    ``--config`` when given, else what the ``summary.json`` beside the log recorded."""
    summary = log.parent / "summary.json"
    data: dict = {}
    if summary.is_file():
        try:
            data = json.loads(summary.read_text())
        except json.JSONDecodeError as error:
            raise ValueError(f"{summary}: not valid JSON ({error})") from None
    config = (load_config(config_path) if config_path is not None
              else SystemConfig.from_dict(data.get("config"), f"{summary}: config"))
    if world is not None:
        from marsnav.sdf import read_scenario

        return read_scenario(world), config
    if "scenario" in data:
        return Scenario.from_dict(data["scenario"]), config
    return None, config


def run(args: argparse.Namespace) -> int:
    from marsnav.telemetry.plots import plot_all

    scenario, config = scenario_for(args.log, args.world, args.config)
    out = args.out if args.out is not None else args.log.parent
    paths = plot_all(args.log, scenario, out, config.env, guarded_radius_m=config.derived.guarded_radius_m)
    for path in paths.values():
        print(path)
    return 0
