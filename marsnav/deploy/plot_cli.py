"""``marsnav plot LOG [--world PATH] [--out DIR]``: redraw the deployment plots from a rover log."""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

from marsnav.cli import output_dir
from marsnav.env.config import ConfigError, clip, quote
from marsnav.env.scenario import Scenario
from marsnav.sdf import read_scenario
from marsnav.system.config import SystemConfig
from marsnav.system.io import load_config
from marsnav.telemetry.plots import plot_all


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("log", type=Path, help="rover TXT log written by motion_command")
    parser.add_argument("--world", type=Path, default=None,
                        help="SDF world for boulders and target (default: the scenario in "
                        "summary.json beside the log, if there is one)")
    parser.add_argument("--out", type=Path, default=None, help="output directory (default: the log's)")


def scenario_for(log: Path, world: Path | None, config_path: Path | None
                 ) -> tuple[Scenario | None, SystemConfig]:
    """The scenario to draw and the configuration the episode ran with: ``--world`` and
    ``--config`` when given, else what the ``summary.json`` beside the log recorded. A summary
    that cannot be used is an error naming it and what is wrong (``ValueError``)."""
    summary = log.parent / "summary.json"
    needed = config_path is None or world is None  # else nothing is read from it
    data = _summary(summary) if needed and summary.is_file() else {}
    if config_path is not None:
        config = load_config(config_path)
    else:
        try:
            config = SystemConfig.from_dict(data.get("config"), f"{summary}: config")
        except ConfigError as error:
            raise ValueError(f"{clip(str(summary))}: config: {error}") from None
    if world is not None:
        return read_scenario(world), config
    if "scenario" in data:
        try:
            if not isinstance(data["scenario"], dict):
                raise ValueError(f"must be an object with rover, target and boulders, got {quote(data['scenario'])}")
            return Scenario.from_dict(data["scenario"]), config
        except ValueError as error:
            raise ValueError(f"{clip(str(summary))}: scenario: {error}") from None
    return None, config


def _summary(path: Path) -> dict[str, Any]:
    """The JSON object in ``path`` (the ``summary.json`` marsnav deploy writes beside the log)."""
    shown = clip(str(path))
    try:
        data = json.loads(path.read_bytes().decode("utf-8"))
    except UnicodeDecodeError:
        raise ValueError(f"{shown}: not UTF-8 text") from None
    except json.JSONDecodeError as error:
        raise ValueError(f"{shown}: not valid JSON ({error})") from None
    except (RecursionError, ValueError):  # nested past the recursion limit; a 5000-digit number
        raise ValueError(f"{shown}: not a summary marsnav deploy wrote (it nests too deep or holds a "
                         "number too long to read)") from None
    if not isinstance(data, dict):
        raise ValueError(f"{shown}: must be a JSON object, got {type(data).__name__}")
    return data


def run(args: argparse.Namespace) -> int:
    scenario, config = scenario_for(args.log, args.world, args.config)
    out = output_dir(args.out if args.out is not None else args.log.parent)
    paths = plot_all(args.log, scenario, out, config.env, guarded_radius_m=config.derived.guarded_radius_m)
    for path in paths.values():
        print(path)
    return 0
