"""The world file is the truth the safety filter must match: check it against the configuration.

A world is read as written (a hand-edited or Gazebo world runs as it is), so before anything
drives in it, :func:`check_world` refuses every way it could break what the filter and the
controller were built for, naming the element and what to change:

* its physics (:func:`marsnav.sdf.physics.check_physics`): gravity straight down within sane
  bounds, a ``<max_step_size>`` within bounds that divides the control period;
* **anything the rover can touch that the filter does not guard** (:func:`world_guard`). The
  filter's proof assumes the obstacles are exactly the disks it guards, so the world is read by
  geometry, not by names: every collision shape of every model other than the rover, in the
  world frame (model, link and collision poses composed), must be either the ground (a
  horizontal plane at z = 0, facing up) or a boulder: an upright cylinder (rotation about z
  only) of radius ``env.boulder_radius_m``, its axis on its model's origin, standing on the
  ground and at least as tall as the rover, in a static model. Each such model is one guarded
  disk of the scenario, whatever its name;
* a rover (the one DiffDrive model, ``rover_blue``) whose collision shapes reach farther from its
  reference point, in plan view, than ``filter.footprint_m`` (the deployment margin assumes it);
* DiffDrive limits or a pose rate other than the configuration's (the controller would command
  what the rover cannot do, or act on poses of another period);
* a start or a target off the map, a boulder on the start (the rover would start inside the
  filter's guarded disk), a target inside a guarded disk (unreachable), guarded disks that
  overlap (no gap between them; the oracle and the filter's passability need disjoint disks).

``check_world(..., allow_unguarded=True)`` lets a deliberately unsafe world through the second
and third rules (``marsnav sim --allow-unguarded-world``): the scenario then holds only the disks
the filter can guard, and :attr:`WorldGuard.unguarded` says what it cannot.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from marsnav import rover_spec as spec
from marsnav.env.scenario import Scenario
from marsnav.sdf.geometry import (
    CollisionShape,
    collisions,
    height_range,
    is_plane,
    plan_reach,
    plane_normal,
    tilt,
)
from marsnav.sdf.physics import check_physics
from marsnav.sdf.plugins import DiffDriveParams, PosePublisherParams, driven_model
from marsnav.sdf.reader import Model, World
from marsnav.sdf.schema import SdfError
from marsnav.sdf.world import BOULDER_PREFIX, TARGET_MODEL
from marsnav.system.config import SystemConfig

_TOLERANCE = 1e-9
"""Relative tolerance on numbers read back from the file's text."""
GEOMETRY_TOLERANCE_M = 1e-6
"""How far (m, or the sine of an angle) a shape may sit from where the filter assumes it: the
worlds ``marsnav world`` writes are exact to the last bit, and composing poses rounds by about
1e-15 m; a micrometre is far below every margin of the filter, and far above rounding."""


class UnguardedWorldError(SdfError):
    """The world holds something the rover can touch that the safety filter does not guard, or a
    rover larger than the filter's footprint (:func:`world_guard`)."""


def _close(a: float, b: float) -> bool:
    return math.isclose(a, b, rel_tol=_TOLERANCE, abs_tol=_TOLERANCE)


@dataclass(frozen=True)
class GuardedDisk:
    """One boulder the filter guards: its model and the disk's centre (the model origin, m)."""

    model: str
    centre: tuple[float, float]


@dataclass(frozen=True)
class WorldGuard:
    """What the safety filter guards in a world, and what it does not."""

    disks: tuple[GuardedDisk, ...]
    """The boulders, in document order."""
    unguarded: tuple[str, ...]
    """One line per shape (or model) the rover could touch unguarded, or rover shape beyond the
    footprint: ``file: <model ...>/<link ...>/<collision ...>: what is wrong; what to change``."""


def check_world(world: World, config: SystemConfig, *, allow_unguarded: bool = False) -> Scenario:
    """The world's scenario (its boulders are :attr:`WorldGuard.disks`), once the world matches
    ``config``; :class:`SdfError` naming the first element that does not (module docstring),
    :class:`UnguardedWorldError` for what :func:`world_guard` finds unless ``allow_unguarded``."""
    check_physics(world, config.env.dt_s)
    rover = driven_model(world)
    if rover.name != spec.MODEL_NAME:
        raise SdfError(f"{world.source}: the DiffDrive model is '{rover.name}', but the rover the scenario, "
                       f"the pose topic and the controller name is '{spec.MODEL_NAME}'; rename it")
    guard = world_guard(world, config)
    if guard.unguarded and not allow_unguarded:
        raise UnguardedWorldError(guard.unguarded[0])
    _check_rover_plugins(world, config)
    if TARGET_MODEL not in world.models:
        raise SdfError(f"{world.source}: no model named '{TARGET_MODEL}'; a marsnav world has "
                       f"'{spec.MODEL_NAME}', '{TARGET_MODEL}' and boulder models")
    scenario = Scenario(rover.pose.translation[:2], world.models[TARGET_MODEL].pose.translation[:2],
                        np.array([d.centre for d in guard.disks], dtype=np.float64).reshape(-1, 2))
    check_scenario(scenario, config, world.source, names=[d.model for d in guard.disks])
    return scenario


def check_scenario(scenario: Scenario, config: SystemConfig, source: str = "scenario",
                   names: Sequence[str] | None = None) -> None:
    """Refuse a scenario the configuration's filter cannot run safely (see the module docstring);
    ``names`` are the boulders' model names for the messages (default ``boulder_<i>``)."""
    env = config.env
    guarded = config.derived.guarded_radius_m or env.guarded_radius_m
    size = env.map_size_m
    label = [f"<model name='{n}'>" for n in (names if names is not None else
                                               [f"{BOULDER_PREFIX}{i}" for i in range(scenario.num_boulders)])]
    for name, point in (("rover start", scenario.rover), ("target", scenario.target)):
        if not np.all((point >= 0.0) & (point <= size)):
            raise SdfError(f"{source}: the {name} {point.tolist()} is off the {size:g} m map")
    if scenario.num_boulders == 0:
        raise SdfError(f"{source}: the world has no boulder (an upright cylinder of env.boulder_radius_m "
                       f"= {env.boulder_radius_m:g} m standing on the ground); the obstacle detector "
                       "needs at least one boulder")
    to_start = np.hypot(*(scenario.boulders - scenario.rover).T)
    for i in np.flatnonzero(to_start < guarded):
        raise SdfError(f"{source}: {label[i]} is {to_start[i]:.3f} m from the "
                       f"rover start, inside the {guarded:.3f} m the safety filter guards: the rover "
                       "would start in collision; move the boulder or the start")
    to_target = np.hypot(*(scenario.boulders - scenario.target).T)
    for i in np.flatnonzero(to_target < guarded):
        raise SdfError(f"{source}: the target lies {to_target[i]:.3f} m from the centre of "
                       f"{label[i]}, inside the {guarded:.3f} m the safety "
                       "filter guards: the rover could never reach it; move the target or the boulder")
    k = scenario.num_boulders
    for i in range(k):
        for j in range(i + 1, k):
            gap = float(np.hypot(*(scenario.boulders[i] - scenario.boulders[j])))
            if gap <= 2 * guarded:
                raise SdfError(f"{source}: {label[i]} and {label[j]} are {gap:.3f} m apart, so their "
                               f"guarded disks ({guarded:.3f} m) overlap and close the gap between "
                               "them; move them apart")


# --- what the filter guards, by geometry ------------------------------------------------------------

def world_guard(world: World, config: SystemConfig) -> WorldGuard:
    """Every collision shape of the world against what the filter guards (module docstring).

    Raises:
        SdfError: the world has not exactly one DiffDrive model (there is no rover to check).
    """
    rover = driven_model(world)
    problems, rover_top = _rover_problems(world, rover, config)
    disks: list[GuardedDisk] = []
    for model in world.models.values():
        if model.name == rover.name:
            continue
        shapes = collisions(model)
        if not shapes and model.name.startswith(BOULDER_PREFIX):
            problems.append(f"{world.source}: <model name='{model.name}'> has no collision shape: the "
                            "rover could drive through it; give it the boulder's cylinder")
        guarded = False
        for shape in shapes:
            problem = (_ground_problem(shape) if is_plane(shape.shape)
                       else _boulder_problem(shape, model, config, rover_top))
            if problem is None:
                guarded = guarded or not is_plane(shape.shape)
            else:
                problems.append(f"{world.source}: {shape.where}: {problem}")
        if any(not is_plane(s.shape) for s in shapes) and not model.static:
            problems.append(f"{world.source}: <model name='{model.name}'> is not static: pushed or "
                            "settling, it would leave the disk the safety filter guards where it "
                            "stands; add <static>true</static>")
        if guarded:
            x, y = model.pose.translation[:2].tolist()
            disks.append(GuardedDisk(model.name, (x, y)))
    return WorldGuard(tuple(disks), tuple(problems))


def _rover_problems(world: World, rover: Model, config: SystemConfig) -> tuple[list[str], float]:
    """The rover's shapes beyond ``filter.footprint_m``, and the height of its top (m)."""
    footprint = config.filter.footprint_m
    origin = rover.pose.translation
    problems, top = [], 0.0
    for shape in collisions(rover):
        geometry, pose = shape.shape.geometry, shape.shape.pose
        if is_plane(shape.shape):
            problems.append(f"{world.source}: {shape.where}: a plane on the rover collides as an "
                            "infinite plane; give the rover solid shapes")
            continue
        top = max(top, height_range(geometry, pose)[1])
        reach = plan_reach(geometry, pose, origin)
        if reach > footprint + GEOMETRY_TOLERANCE_M:
            problems.append(f"{world.source}: {shape.where}: reaches {reach:.4g} m from the rover's "
                            f"reference point (its model origin) in plan view, beyond filter.footprint_m "
                            f"= {footprint:.4g} m, the rover's extent the safety filter's margin assumes; "
                            f"set filter.footprint_m to at least {math.ceil(reach * 1e3) / 1e3:g} (--config) "
                            "or shrink the shape")
    return problems, top


def _ground_problem(shape: CollisionShape) -> str | None:
    n = plane_normal(shape.shape)
    if math.hypot(n[0], n[1]) > GEOMETRY_TOLERANCE_M or n[2] < 0:
        return (f"a plane with normal ({n[0]:.3g}, {n[1]:.3g}, {n[2]:.3g}) in the world is not the "
                "ground (horizontal, facing up): the rover would meet it as a wall the safety filter "
                "does not guard; remove it")
    height = float(shape.shape.pose.translation[2])
    if abs(height) > GEOMETRY_TOLERANCE_M:
        return (f"the ground plane is at z = {height:.4g} m, but the rover and every pose of the "
                "scenario stand at z = 0; put it at z = 0")
    return None


def _boulder_problem(shape: CollisionShape, model: Model, config: SystemConfig, rover_top: float) -> str | None:
    """Why ``shape`` is not a boulder the filter guards (None: it is one)."""
    radius = config.env.boulder_radius_m
    geometry, pose = shape.shape.geometry, shape.shape.pose
    if geometry.kind != "cylinder":
        return (f"is a {geometry.kind}, but the safety filter guards only boulders: upright cylinders of "
                f"env.boulder_radius_m = {radius:g} m on their model's origin; make it one or remove it")
    if not _close(geometry.size[0], radius):
        # The wording "<collision ...> has radius R m" is what users and tests search for.
        return (f"has radius {geometry.size[0]:g} m, but the safety filter guards boulders of "
                f"env.boulder_radius_m = {radius:g} m; set the configuration to the world's boulders "
                "(--config) or fix the world")
    lean = tilt(pose)
    if lean > GEOMETRY_TOLERANCE_M:
        return (f"the cylinder's axis leans {math.degrees(math.asin(min(1.0, lean))):.4g}° from the vertical "
                "(a roll or pitch in the model's, link's or collision's <pose>), so from above it is "
                "not the disk the safety filter guards; stand it upright (rotate about z only)")
    origin = model.pose.translation[:2]
    offset = float(np.hypot(*(pose.translation[:2] - origin)))
    if offset > GEOMETRY_TOLERANCE_M:
        return (f"the cylinder's axis is {offset:.4g} m from its model's origin ({origin[0]:g}, "
                f"{origin[1]:g}), where the safety filter guards the boulder (a <pose> offset on the "
                "link or the collision); move the offset onto the model's <pose>")
    bottom, top = height_range(geometry, pose)
    if abs(bottom) > GEOMETRY_TOLERANCE_M:
        return (f"its base is at z = {bottom:.4g} m, not on the ground (z = 0); a boulder stands on the "
                "ground: set its <pose> z to half its <length>")
    if top < rover_top - GEOMETRY_TOLERANCE_M:
        return (f"its top is at z = {top:.4g} m, below the rover's {rover_top:.4g} m; a boulder must be "
                "tall enough to meet every part of the rover: lengthen it")
    reach = plan_reach(geometry, pose, model.pose.translation)
    if reach > radius + GEOMETRY_TOLERANCE_M:
        return (f"from above it reaches {reach:.4g} m from its model's origin, beyond the boulder's "
                f"{radius:g} m radius the safety filter guards; stand it upright on the origin")
    return None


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
