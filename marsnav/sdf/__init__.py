"""The SDF world: generator (:mod:`world`), SDFormat 1.9 reader with frame semantics
(:mod:`reader`), and the lecture rover's numbers (:mod:`rover_spec`)."""

from marsnav.sdf.reader import SdfError, World, parse_world, read_world
from marsnav.sdf.world import (
    GAZEBO_FLAVOURS,
    SHIPPED_WORLD,
    read_scenario,
    scenario_from_world,
    world_sdf,
    write_world,
)

__all__ = ["GAZEBO_FLAVOURS", "SHIPPED_WORLD", "SdfError", "World", "parse_world", "read_scenario",
           "read_world", "scenario_from_world", "world_sdf", "write_world"]
