"""The world file is the truth the safety filter must match: check it against the configuration.

A world is read as written (a hand-edited or Gazebo world runs as it is), so before anything
drives in it, :func:`check_world` refuses, by name, every way it could break what the filter and
the controller were built for:

* a boulder whose cylinder radius is not ``env.boulder_radius_m`` (the filter would guard
  another rock than the one in the world);
* DiffDrive limits or a pose rate other than the configuration's (the controller would command
  what the rover cannot do, or act on poses of another period);
* a start or a target off the map, a boulder on the start (the rover would start inside the
  filter's guarded disk), a target inside a guarded disk (unreachable), guarded disks that
  overlap (no gap between them; the oracle and the filter's passability need disjoint disks).
"""

from __future__ import annotations

import math

import numpy as np

from marsnav.env.scenario import Scenario
from marsnav.sdf.plugins import DiffDriveParams, PosePublisherParams, driven_model
from marsnav.sdf.reader import World
from marsnav.sdf.schema import SdfError
from marsnav.sdf.world import BOULDER_PREFIX, scenario_from_world
from marsnav.system.config import SystemConfig

_TOLERANCE = 1e-9
"""Relative tolerance on numbers read back from the file's text."""


def _close(a: float, b: float) -> bool:
    return math.isclose(a, b, rel_tol=_TOLERANCE, abs_tol=_TOLERANCE)


def check_world(world: World, config: SystemConfig) -> Scenario:
    """The world's scenario, once the world matches ``config``; :class:`SdfError` naming the
    first element that does not (see the module docstring)."""
    scenario = scenario_from_world(world)
    _check_boulders(world, config)
    _check_rover_plugins(world, config)
    check_scenario(scenario, config, world.source)
    return scenario


def check_scenario(scenario: Scenario, config: SystemConfig, source: str = "scenario") -> None:
    """Refuse a scenario the configuration's filter cannot run safely (see the module docstring)."""
    env = config.env
    guarded = config.derived.guarded_radius_m or env.guarded_radius_m
    size = env.map_size_m
    for name, point in (("rover start", scenario.rover), ("target", scenario.target)):
        if not np.all((point >= 0.0) & (point <= size)):
            raise SdfError(f"{source}: the {name} {point.tolist()} is off the {size:g} m map")
    if scenario.num_boulders == 0:
        raise SdfError(f"{source}: the world has no '{BOULDER_PREFIX}<i>' model; the obstacle "
                       "detector needs at least one boulder")
    to_start = np.hypot(*(scenario.boulders - scenario.rover).T)
    for i in np.flatnonzero(to_start < guarded):
        raise SdfError(f"{source}: <model name='{BOULDER_PREFIX}{i}'> is {to_start[i]:.3f} m from the "
                       f"rover start, inside the {guarded:.3f} m the safety filter guards: the rover "
                       "would start in collision; move the boulder or the start")
    to_target = np.hypot(*(scenario.boulders - scenario.target).T)
    for i in np.flatnonzero(to_target < guarded):
        raise SdfError(f"{source}: the target lies {to_target[i]:.3f} m from the centre of "
                       f"<model name='{BOULDER_PREFIX}{i}'>, inside the {guarded:.3f} m the safety "
                       "filter guards: the rover could never reach it; move the target or the boulder")
    k = scenario.num_boulders
    for i in range(k):
        for j in range(i + 1, k):
            gap = float(np.hypot(*(scenario.boulders[i] - scenario.boulders[j])))
            if gap <= 2 * guarded:
                raise SdfError(f"{source}: <model name='{BOULDER_PREFIX}{i}'> and "
                               f"<model name='{BOULDER_PREFIX}{j}'> are {gap:.3f} m apart, so their "
                               f"guarded disks ({guarded:.3f} m) overlap and close the gap between "
                               "them; move them apart")


def _check_boulders(world: World, config: SystemConfig) -> None:
    radius = config.env.boulder_radius_m
    for name, model in world.models.items():
        if not name.startswith(BOULDER_PREFIX):
            continue
        shapes = [s for link in model.links.values() for s in link.collisions]
        if not shapes:
            raise SdfError(f"{world.source}: <model name='{name}'> has no collision shape: the rover "
                           "could drive through it")
        for shape in shapes:
            if shape.geometry.kind != "cylinder":
                raise SdfError(f"{world.source}: <model name='{name}'>/<collision name='{shape.name}'> is a "
                               f"{shape.geometry.kind}; boulders are cylinders (the filter guards circles)")
            if not _close(shape.geometry.size[0], radius):
                raise SdfError(f"{world.source}: <model name='{name}'>/<collision name='{shape.name}'> has "
                               f"radius {shape.geometry.size[0]:g} m, but the safety filter guards "
                               f"boulders of env.boulder_radius_m = {radius:g} m; set the configuration "
                               "to the world's boulders (--config) or fix the world")


def _check_rover_plugins(world: World, config: SystemConfig) -> None:
    rover = driven_model(world)
    drive = DiffDriveParams.from_plugin(rover.plugin("DiffDrive"))
    limits = config.derived.diff_drive
    for kind, got, want in (("linear_velocity", drive.linear.max_velocity, limits.linear_velocity_m_s),
                            ("angular_velocity", drive.angular.max_velocity, limits.angular_velocity_rad_s),
                            ("linear_acceleration", drive.linear.max_acceleration, limits.linear_acceleration_m_s2),
                            ("angular_acceleration", drive.angular.max_acceleration, limits.angular_acceleration_rad_s2)):
        if not _close(got, want):
            raise SdfError(f"{rover.plugin('DiffDrive').where}/<max_{kind}>: {got:g} in the world, {want:g} "
                           "in the configuration (env.speed_m_s, rover.*); write the world from the "
                           "configuration (`marsnav world --config`) or change the configuration")
    pose_plugin = rover.plugin("PosePublisher")
    if pose_plugin is None:
        raise SdfError(f"{world.source}: <model name='{rover.name}'> has no PosePublisher plugin: "
                       "nothing would publish the rover's pose")
    period_ns = PosePublisherParams.from_plugin(pose_plugin, rover.name).update_period_ns
    want_ns = round(1e9 / config.derived.pose_rate_hz)
    if period_ns != want_ns:
        raise SdfError(f"{pose_plugin.where}/<update_frequency>: {1e9 / period_ns if period_ns else math.inf:g} Hz "
                       f"in the world, {config.derived.pose_rate_hz:g} Hz (one pose per env.dt_s) in the "
                       "configuration")
