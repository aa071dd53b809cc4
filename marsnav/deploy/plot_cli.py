"""``marsnav plot LOG [--world PATH] [--out DIR]``: redraw the deployment plots from a rover log."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from marsnav.env.scenario import Scenario


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("log", type=Path, help="rover TXT log written by motion_command")
    parser.add_argument("--world", type=Path, default=None,
                        help="SDF world for boulders and target (default: the scenario in "
                        "summary.json beside the log, if there is one)")
    parser.add_argument("--out", type=Path, default=None, help="output directory (default: the log's)")


def scenario_for(log: Path, world: Path | None) -> tuple[Scenario | None, float | None]:
    """The scenario to draw, and the filter's guarded radius if a summary recorded it."""
    summary = log.parent / "summary.json"
    guarded = None
    data = None
    if summary.is_file():
        try:
            data = json.loads(summary.read_text())
        except json.JSONDecodeError as error:
            raise ValueError(f"{summary}: not valid JSON ({error})") from None
        guarded = data.get("filter", {}).get("guarded_radius_m")
    if world is not None:
        from marsnav.sdf import read_scenario

        return read_scenario(world), guarded
    if data is not None and "scenario" in data:
        return Scenario.from_dict(data["scenario"]), guarded
    return None, guarded


def run(args: argparse.Namespace) -> int:
    from marsnav.telemetry.plots import plot_all

    scenario, guarded = scenario_for(args.log, args.world)
    out = args.out if args.out is not None else args.log.parent
    paths = plot_all(args.log, scenario, out, guarded_radius_m=guarded)
    for path in paths.values():
        print(path)
    return 0
