"""The Gazebo world of a scenario, as SDFormat 1.9 text.

The scenario lives in the world itself: the model ``rover_blue`` stands at the rover start (yaw
0, facing +x), the model ``target`` at the target centre and the models ``boulder_0`` …
``boulder_{k-1}`` at the boulder centres, with shortest round-trip float text, so that
:func:`read_scenario` gives back exactly the scenario that was written — and reads a hand-edited
world just as well, because it reads the models, not a copy of them. A boulder is read by what
it is, not by its name: every model other than the rover with a collision shape other than the
ground plane (:func:`scenario_from_world`).

The rover's geometry comes from :mod:`marsnav.rover_spec`; the map, the boulders and the
actuation limits written into DiffDrive come from the system configuration, and so does the
wheels' friction under a disturbance (:func:`friction_coefficients`; neutral: no ``<surface>``
element at all, the world of every release before it).
"""

from __future__ import annotations

import math
import os
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path
from xml.sax.saxutils import escape, quoteattr

import numpy as np

from marsnav import resources
from marsnav import rover_spec as spec
from marsnav.env.config import EnvConfig
from marsnav.env.scenario import Scenario
from marsnav.sdf.geometry import obstacle_models
from marsnav.sdf.reader import SdfError, read_world
from marsnav.system.config import SystemConfig
from marsnav.system.derived import Derived

SDF_VERSION = "1.9"
WORLD_NAME = "mars"
GROUND_MODEL = "ground_plane"
TARGET_MODEL = "target"
BOULDER_PREFIX = "boulder_"
MARS_GRAVITY_M_S2 = 3.73
TARGET_HEIGHT_M = 0.02
BOULDER_HEIGHT_M = 2.0
GAZEBO_FLAVOURS = ("harmonic", "fortress")
SHIPPED_WORLD = resources.shipped_world("harmonic")
"""The default world, shipped as package data (``sdf/mars_world.sdf`` in the checkout; Gazebo
Harmonic); :func:`marsnav.resources.shipped_world` gives either flavour."""
SHIPPED_WORLD_SEED = 10
"""Seed of the shipped world: ``sample_scenario(default_rng(10))``. Chosen (among seeds 0–19)
because the straight line from the start to the target passes a boulder, so the default demo
shows the safety filter at work instead of a plain straight drive."""
PHYSICS_STEP_S = 0.004
"""The world's ``<max_step_size>`` (s), which Gazebo and the DART plant step by. Not Gazebo's
1 ms default: DART's cost per step is fixed, so 4 ms runs it four times as fast, while the
tracking runs of ``marsnav bench sim`` end within 1 mm and 0.02° of the 1 ms world's, and the
step still resolves DiffDrive's ramps (25 steps from rest to 10°/s) and a 2 mm advance per step at
0.5 m/s (``results/f2/README.md``). The MuJoCo stand-in keeps its own step
(``marsnav.sim.mjcf.PhysicsOptions.timestep_s``)."""


@dataclass(frozen=True)
class _Flavour:
    """How one Gazebo release names its system plugins."""

    library_prefix: str
    namespace: str

    def plugin(self, library: str, system: str) -> tuple[str, str]:
        return f"{self.library_prefix}-{library}-system", f"{self.namespace}::{system}"


_FLAVOURS = {
    "harmonic": _Flavour("gz-sim", "gz::sim::systems"),
    "fortress": _Flavour("ignition-gazebo", "ignition::gazebo::systems"),
}


def flavour_of(gazebo: str) -> _Flavour:
    try:
        return _FLAVOURS[gazebo]
    except KeyError:
        raise ValueError(f"unknown Gazebo release {gazebo!r}; expected one of {', '.join(GAZEBO_FLAVOURS)}") from None


# --- text helpers --------------------------------------------------------------------------------

def _num(value: float) -> str:
    """Shortest text that reads back as the same float (``12.5``, ``0``, ``-1.5707``)."""
    value = float(value)
    if not math.isfinite(value):
        raise ValueError(f"cannot write a non-finite number {value!r} into a world file")
    if value == 0.0:
        return "0"
    text = repr(value)
    return text[:-2] if text.endswith(".0") else text


def _nums(values: Iterable[float]) -> str:
    return " ".join(_num(v) for v in values)


class _Writer:
    """A minimal indenting XML writer: the output is byte-for-byte deterministic."""

    def __init__(self) -> None:
        self.lines: list[str] = []
        self.depth = 0

    def _attrs(self, attrs: dict[str, str]) -> str:
        return "".join(f" {k}={quoteattr(v)}" for k, v in attrs.items())

    def open(self, tag: str, **attrs: str) -> None:
        self.lines.append("  " * self.depth + f"<{tag}{self._attrs(attrs)}>")
        self.depth += 1

    def close(self, tag: str) -> None:
        self.depth -= 1
        self.lines.append("  " * self.depth + f"</{tag}>")

    def leaf(self, tag: str, text: str | None = None, **attrs: str) -> None:
        pad = "  " * self.depth
        if text is None:
            self.lines.append(f"{pad}<{tag}{self._attrs(attrs)}/>")
        else:
            self.lines.append(f"{pad}<{tag}{self._attrs(attrs)}>{escape(text)}</{tag}>")

    def comment(self, text: str) -> None:
        if "--" in text:
            raise ValueError("an XML comment cannot contain '--'")
        self.lines.append("  " * self.depth + f"<!-- {text} -->")

    def text(self) -> str:
        return "\n".join(self.lines) + "\n"


def _pose(w: _Writer, pose: tuple[float, ...], relative_to: str | None = None) -> None:
    attrs = {"relative_to": relative_to} if relative_to else {}
    w.leaf("pose", _nums(pose), **attrs)


def _material(w: _Writer, rgba: tuple[float, float, float, float]) -> None:
    w.open("material")
    for tag in ("ambient", "diffuse", "specular"):
        w.leaf(tag, _nums(rgba))
    w.close("material")


def _inertial(w: _Writer, mass: float, inertia: dict[str, float]) -> None:
    w.open("inertial")
    w.leaf("mass", _num(mass))
    w.open("inertia")
    for key in ("ixx", "ixy", "ixz", "iyy", "iyz", "izz"):
        w.leaf(key, _num(inertia.get(key, 0.0)))
    w.close("inertia")
    w.close("inertial")


def _geometry(w: _Writer, kind: str, **size: str) -> None:
    w.open("geometry")
    w.open(kind)
    for tag, text in size.items():
        w.leaf(tag, text)
    w.close(kind)
    w.close("geometry")


def _surface(w: _Writer, mu: float | None) -> None:
    """``<surface><friction><ode>`` with ``mu`` in both tangent directions (None: nothing, the
    SDF default 1). Both ``mu`` and ``mu2``: Gazebo's DART reads each direction's coefficient."""
    if mu is None:
        return
    w.open("surface")
    w.open("friction")
    w.open("ode")
    w.leaf("mu", _num(mu))
    w.leaf("mu2", _num(mu))
    w.close("ode")
    w.close("friction")
    w.close("surface")


def _shape(w: _Writer, kind: str, rgba: tuple[float, float, float, float], collide: bool = True,
           mu: float | None = None, **size: str) -> None:
    w.open("visual", name="visual")
    _geometry(w, kind, **size)
    _material(w, rgba)
    w.close("visual")
    if collide:
        w.open("collision", name="collision")
        _geometry(w, kind, **size)
        _surface(w, mu)
        w.close("collision")


def friction_coefficients(wheel_friction_scale: float) -> tuple[float | None, float | None]:
    """``(wheels' mu, ground's mu)`` to write for ``disturbance.wheel_friction_scale`` ``s``
    (None: write none, the SDF default 1).

    A contact's coefficient is the smaller of its two shapes' in Gazebo's DART (and in the MuJoCo
    stand-in, :mod:`marsnav.sim.mjcf`), so ``s`` goes on the wheels and, above 1, on the ground
    too: wheel–ground is then ``min(s, max(1, s)) = s`` while the caster's ground contact stays
    ``min(1, max(1, s)) = 1``. At ``s = 1`` nothing is written: the world is byte for byte the
    undisturbed one."""
    if wheel_friction_scale == 1.0:
        return None, None
    return wheel_friction_scale, (wheel_friction_scale if wheel_friction_scale > 1.0 else None)


# --- the models ----------------------------------------------------------------------------------

GROUND_RGBA = (0.78, 0.42, 0.24, 1.0)
TARGET_RGBA = (0.1, 0.85, 0.2, 1.0)
BOULDER_RGBA = (0.45, 0.36, 0.3, 1.0)


def wheel_friction_mismatch(world, wheel_friction_scale: float) -> str | None:  # noqa: ANN001 - a World
    """Why ``world`` does not hold the wheel friction ``disturbance.wheel_friction_scale`` asks for
    (its rover's wheel collisions' ``<mu>`` against :func:`friction_coefficients`), or None.
    A scale of 1 asks for nothing: the world's own friction, whatever it is, runs as it is."""
    if wheel_friction_scale == 1.0:
        return None
    wheel_mu, ground_mu = friction_coefficients(wheel_friction_scale)
    rover, ground = world.models.get(spec.MODEL_NAME), world.models.get(GROUND_MODEL)
    shapes = {f"wheel '{name}'": (wheel_mu, rover.links.get(name) if rover is not None else None)
              for name in (spec.LEFT_WHEEL_LINK, spec.RIGHT_WHEEL_LINK)}
    if ground_mu is not None:
        shapes[f"model '{GROUND_MODEL}'"] = (ground_mu, ground.links.get("link") if ground is not None else None)
    for what, (wanted, link) in shapes.items():
        found = [1.0 if c.friction is None else c.friction for c in (link.collisions if link else ())]
        if not found or any(mu != wanted for mu in found):
            return (f"disturbance.wheel_friction_scale is {_num(wheel_friction_scale)}, but the world's "
                    f"{what} has friction {found or 'no collision'} (wanted {_num(wanted)}): the world file "
                    "holds the friction it runs with; write it with this configuration "
                    "(marsnav world --config FILE), or leave the key at 1")
    return None


def _ground(w: _Writer, config: EnvConfig, mu: float | None = None) -> None:
    half = config.map_size_m / 2
    w.open("model", name=GROUND_MODEL)
    w.leaf("static", "true")
    _pose(w, (half, half, 0, 0, 0, 0))
    w.open("link", name="link")
    w.open("collision", name="collision")
    _geometry(w, "plane", normal="0 0 1", size=_nums((config.map_size_m, config.map_size_m)))
    _surface(w, mu)
    w.close("collision")
    w.open("visual", name="visual")
    _geometry(w, "plane", normal="0 0 1", size=_nums((config.map_size_m, config.map_size_m)))
    _material(w, GROUND_RGBA)
    w.close("visual")
    w.close("link")
    w.close("model")


def _target(w: _Writer, target: np.ndarray, config: EnvConfig) -> None:
    side = 2 * config.target_half_size_m
    w.open("model", name=TARGET_MODEL)
    w.leaf("static", "true")
    _pose(w, (target[0], target[1], TARGET_HEIGHT_M, 0, 0, 0))
    w.open("link", name="link")
    # Visual only: a <plane> collision is an infinite plane in every physics engine, which would
    # lift the whole map by 2 cm; the target is a marker, not an obstacle.
    w.open("visual", name="visual")
    _geometry(w, "plane", normal="0 0 1", size=_nums((side, side)))
    _material(w, TARGET_RGBA)
    w.close("visual")
    w.close("link")
    w.close("model")


def _boulder(w: _Writer, index: int, centre: np.ndarray, config: EnvConfig) -> None:
    w.open("model", name=f"{BOULDER_PREFIX}{index}")
    w.leaf("static", "true")
    _pose(w, (centre[0], centre[1], BOULDER_HEIGHT_M / 2, 0, 0, 0))
    w.open("link", name="link")
    _shape(w, "cylinder", BOULDER_RGBA, radius=_num(config.boulder_radius_m), length=_num(BOULDER_HEIGHT_M))
    w.close("link")
    w.close("model")


def _rover(w: _Writer, start: np.ndarray, flavour: _Flavour, derived: Derived, wheel_mu: float | None = None) -> None:
    w.open("model", name=spec.MODEL_NAME, canonical_link=spec.CHASSIS_LINK)
    # Yaw 0 (facing +x), as every fidelity starts; the model origin is the wheel-axle midpoint on
    # the ground, the reference point the scenario's rover position names.
    _pose(w, (start[0], start[1], 0, 0, 0, 0), relative_to="world")

    w.open("link", name=spec.CHASSIS_LINK)
    _pose(w, spec.CHASSIS_POSE_IN_MODEL, relative_to="__model__")
    _inertial(w, spec.CHASSIS_MASS_KG, spec.CHASSIS_INERTIA)
    _shape(w, "box", spec.CHASSIS_RGBA, size=_nums(spec.CHASSIS_SIZE_M))
    w.close("link")

    for name, pose in ((spec.LEFT_WHEEL_LINK, spec.LEFT_WHEEL_POSE_IN_CHASSIS),
                       (spec.RIGHT_WHEEL_LINK, spec.RIGHT_WHEEL_POSE_IN_CHASSIS)):
        w.open("link", name=name)
        _pose(w, pose, relative_to=spec.CHASSIS_LINK)
        _inertial(w, spec.WHEEL_MASS_KG, spec.WHEEL_INERTIA)
        _shape(w, "cylinder", spec.WHEEL_RGBA, mu=wheel_mu, radius=_num(spec.WHEEL_RADIUS_M),
               length=_num(spec.WHEEL_LENGTH_M))
        w.close("link")

    w.open("frame", name=spec.CASTER_FRAME, attached_to=spec.CHASSIS_LINK)
    _pose(w, spec.CASTER_FRAME_IN_CHASSIS)
    w.close("frame")
    w.open("link", name=spec.CASTER_LINK)
    w.leaf("pose", relative_to=spec.CASTER_FRAME)
    _inertial(w, spec.CASTER_MASS_KG, spec.CASTER_INERTIA)
    _shape(w, "sphere", spec.CASTER_RGBA, radius=_num(spec.CASTER_RADIUS_M))
    w.close("link")

    for name, child in ((spec.LEFT_WHEEL_JOINT, spec.LEFT_WHEEL_LINK),
                        (spec.RIGHT_WHEEL_JOINT, spec.RIGHT_WHEEL_LINK)):
        w.open("joint", name=name, type="revolute")
        w.leaf("pose", relative_to=child)
        w.leaf("parent", spec.CHASSIS_LINK)
        w.leaf("child", child)
        w.open("axis")
        w.leaf("xyz", _nums(spec.WHEEL_AXIS_IN_MODEL), expressed_in="__model__")
        w.open("limit")
        # The lecture rover's "unlimited": ±DBL_MAX.
        w.leaf("lower", "-1.79769e+308")
        w.leaf("upper", "1.79769e+308")
        w.close("limit")
        w.close("axis")
        w.close("joint")
    w.open("joint", name=spec.CASTER_JOINT, type="ball")
    w.leaf("parent", spec.CHASSIS_LINK)
    w.leaf("child", spec.CASTER_LINK)
    w.close("joint")

    filename, name = flavour.plugin("diff-drive", "DiffDrive")
    w.open("plugin", filename=filename, name=name)
    w.leaf("left_joint", spec.LEFT_WHEEL_JOINT)
    w.leaf("right_joint", spec.RIGHT_WHEEL_JOINT)
    w.leaf("wheel_separation", _num(spec.WHEEL_SEPARATION_M))
    w.leaf("wheel_radius", _num(spec.WHEEL_RADIUS_M))
    w.leaf("odom_publish_frequency", _num(derived.pose_rate_hz))
    w.leaf("topic", spec.CMD_VEL_TOPIC)
    w.comment("actuation limits from the system configuration (env.speed_m_s, rover.*); see "
              "marsnav/system/config.py")
    limits = derived.diff_drive
    for kind, limit in (("linear_velocity", limits.linear_velocity_m_s),
                        ("angular_velocity", limits.angular_velocity_rad_s),
                        ("linear_acceleration", limits.linear_acceleration_m_s2),
                        ("angular_acceleration", limits.angular_acceleration_rad_s2)):
        w.leaf(f"min_{kind}", _num(-limit))
        w.leaf(f"max_{kind}", _num(limit))
    w.close("plugin")

    filename, name = flavour.plugin("pose-publisher", "PosePublisher")
    w.open("plugin", filename=filename, name=name)
    w.leaf("publish_link_pose", "false")
    w.leaf("publish_collision_pose", "false")
    w.leaf("publish_visual_pose", "false")
    # PosePublisher publishes a top-level model's pose only when both of these are true.
    w.leaf("publish_model_pose", "true")
    w.leaf("publish_nested_model_pose", "true")
    w.leaf("use_pose_vector_msg", "false")
    w.leaf("update_frequency", _num(derived.pose_rate_hz))
    w.close("plugin")
    w.close("model")


# --- the world -----------------------------------------------------------------------------------

def world_sdf(scenario: Scenario, gazebo: str = "harmonic", config: SystemConfig | None = None,
              seed: int | None = None) -> str:
    """The SDFormat 1.9 text of the world of ``scenario`` for a Gazebo release.

    Args:
        scenario: rover start, target centre, boulder centres (m).
        gazebo: ``"harmonic"`` (``gz-sim-*`` plugins) or ``"fortress"`` (``ignition-gazebo-*``).
        config: the system configuration (map size, boulder radius, target size, DiffDrive's
            limits, ``disturbance.wheel_friction_scale``); default ``SystemConfig()``.
        seed: recorded in the header comment when the scenario was drawn from a seed.
    """
    config = config if config is not None else SystemConfig()
    flavour = flavour_of(gazebo)
    w = _Writer()
    w.lines.append('<?xml version="1.0" ?>')
    origin = f"seed {seed}" if seed is not None else "an explicit scenario"
    w.comment(f"Generated by `marsnav world` from {origin} for Gazebo {gazebo}; the scenario is "
              f"read back from the model poses (marsnav.sdf.read_scenario).")
    w.open("sdf", version=SDF_VERSION)
    w.open("world", name=WORLD_NAME)
    w.open("physics", name=f"{PHYSICS_STEP_S * 1000:g}ms", type="ignored")
    w.leaf("max_step_size", _num(PHYSICS_STEP_S))
    w.leaf("real_time_factor", "1")
    w.close("physics")
    # Declaring any world plugin switches Gazebo's default systems off: list the ones it needs.
    for library, system in (("physics", "Physics"), ("user-commands", "UserCommands"),
                            ("scene-broadcaster", "SceneBroadcaster")):
        filename, name = flavour.plugin(library, system)
        w.leaf("plugin", filename=filename, name=name)
    w.leaf("gravity", _nums((0, 0, -MARS_GRAVITY_M_S2)))
    w.open("light", type="directional", name="sun")
    w.leaf("cast_shadows", "true")
    _pose(w, (0, 0, 10, 0, 0, 0))
    w.leaf("diffuse", "0.8 0.8 0.8 1")
    w.leaf("specular", "0.2 0.2 0.2 1")
    w.leaf("direction", "-0.5 0.1 -0.9")
    w.close("light")
    wheel_mu, ground_mu = friction_coefficients(config.disturbance.wheel_friction_scale)
    _ground(w, config.env, ground_mu)
    _target(w, scenario.target, config.env)
    for i, centre in enumerate(scenario.boulders):
        _boulder(w, i, centre, config.env)
    _rover(w, scenario.rover, flavour, config.derived, wheel_mu)
    w.close("world")
    w.close("sdf")
    return w.text()


def write_world(path: str | os.PathLike[str], scenario: Scenario, gazebo: str = "harmonic",
                config: SystemConfig | None = None, seed: int | None = None) -> Path:
    """Write :func:`world_sdf` to ``path`` (parent directories are created); returns the path."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(world_sdf(scenario, gazebo, config, seed), encoding="utf-8")
    return path


def scenario_from_world(world) -> Scenario:  # noqa: ANN001 - a marsnav.sdf.reader.World
    """The scenario a parsed world describes: the rover model's origin, the target's, and a
    boulder at the origin of every obstacle model (:func:`marsnav.sdf.geometry.obstacle_models`:
    every model but the rover with a collision shape other than the ground plane), in document
    order, whatever its name.

    This reads positions only; :func:`marsnav.sdf.check.check_world` checks that each obstacle
    is the disk the filter guards at that position (and, where one is not, leaves it out)."""
    models = world.models
    missing = [name for name in (spec.MODEL_NAME, TARGET_MODEL) if name not in models]
    if missing:
        raise SdfError(f"{world.source}: no model named {', '.join(map(repr, missing))}; a marsnav "
                       f"world has '{spec.MODEL_NAME}', '{TARGET_MODEL}' and boulder models")
    boulders = [m.pose.translation[:2] for m in obstacle_models(world, spec.MODEL_NAME)]
    return Scenario(models[spec.MODEL_NAME].pose.translation[:2], models[TARGET_MODEL].pose.translation[:2],
                    np.array(boulders, dtype=np.float64).reshape(-1, 2))


def read_scenario(path: str | os.PathLike[str]) -> Scenario:
    """The scenario of a world file: rover start, target centre and boulder centres (m)."""
    return scenario_from_world(read_world(path))
