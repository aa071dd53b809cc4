"""The scenario a deployed run acts on (start, target, boulders): a world file's, once the world
matches the configuration the filter was built for, else a scenario JSON file's."""

from __future__ import annotations

import json
from pathlib import Path

from marsnav.env.scenario import Scenario
from marsnav.sdf.check import check_scenario, check_world
from marsnav.sdf.reader import read_world
from marsnav.system.config import SystemConfig


def checked_scenario(world_file: str, config: SystemConfig) -> Scenario:
    """The scenario of ``world_file`` (start, target, boulders), once the world matches
    ``config``: boulder radii, DiffDrive limits and pose rate, placement rules
    (:func:`marsnav.sdf.check.check_world`; :class:`marsnav.sdf.SdfError` names the element)."""
    return check_world(read_world(world_file), config)


def scenario_of(world_file: str, scenario_json: str, config: SystemConfig) -> Scenario:
    """The scenario of a run: ``world_file``'s (:func:`checked_scenario`), else the one in the
    JSON file ``scenario_json`` (:meth:`Scenario.to_dict`'s form), checked against ``config``'s
    placement rules and filter (:func:`marsnav.sdf.check.check_scenario`)."""
    if world_file:
        return checked_scenario(world_file, config)
    path = Path(scenario_json)
    if not scenario_json or not path.is_file():
        raise FileNotFoundError(f"scenario file not found: {scenario_json or '(none given)'}")
    scenario = Scenario.from_dict(json.loads(path.read_text(encoding="utf-8")))
    check_scenario(scenario, config, str(path))
    return scenario
