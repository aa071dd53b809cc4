"""What the SDF reader returns: worlds, models, links, shapes, joints and plugins, with every
pose resolved to the world frame (:class:`~marsnav.sdf.frames.Transform`, metres and radians)."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from marsnav.sdf.frames import Transform

MODEL_FRAME = "__model__"
WORLD_FRAME = "world"
UNLIMITED = 1e16
"""SDFormat's default joint limit magnitude: a limit at least this large means "no limit"."""

SUPPORTED_GEOMETRY = ("box", "cylinder", "sphere", "plane", "capsule")


class SdfError(ValueError):
    """A world file that cannot be read; the message names the file and the element."""


# --- the parsed world ------------------------------------------------------------------------------

@dataclass(frozen=True)
class Geometry:
    """One shape: ``kind`` is one of :data:`SUPPORTED_GEOMETRY`.

    ``size`` (m): box ``(sx, sy, sz)`` full lengths; cylinder and capsule ``(radius, length)``;
    sphere ``(radius,)``; plane ``(sx, sy)`` with ``normal`` (3,) (planes collide as infinite).
    """

    kind: str
    size: tuple[float, ...]
    normal: tuple[float, float, float] = (0.0, 0.0, 1.0)


@dataclass(frozen=True)
class Shape:
    """A ``<collision>`` or ``<visual>`` of a link."""

    name: str
    role: str
    """``"collision"`` or ``"visual"``."""
    geometry: Geometry
    pose_in_link: Transform
    pose: Transform
    """World pose at the file's initial state."""
    rgba: tuple[float, float, float, float] | None = None
    friction: float | None = None
    """``<surface><friction><ode><mu>`` when given."""


@dataclass(frozen=True)
class Inertial:
    """Mass (kg) and inertia (kg·m², (3, 3), about the centre of mass in ``pose_in_link``)."""

    mass: float
    inertia: NDArray[np.float64]
    pose_in_link: Transform


@dataclass(frozen=True)
class Link:
    name: str
    pose: Transform
    """World pose of the link frame."""
    pose_in_model: Transform
    inertial: Inertial
    collisions: tuple[Shape, ...]
    visuals: tuple[Shape, ...]


@dataclass(frozen=True)
class Joint:
    name: str
    type: str
    """``revolute``, ``continuous``, ``prismatic``, ``ball`` or ``fixed``."""
    parent: str
    """Parent link name, or ``"world"``."""
    child: str
    """Child link name."""
    pose: Transform
    """World pose of the joint frame."""
    axis: NDArray[np.float64] | None
    """Unit axis in world coordinates (revolute, continuous, prismatic), else ``None``."""
    lower: float = -math.inf
    upper: float = math.inf
    damping: float = 0.0


@dataclass(frozen=True)
class Plugin:
    """A ``<plugin filename name>`` with its parameter elements (text, in document order)."""

    filename: str
    name: str
    params: dict[str, tuple[str, ...]]
    where: str
    """``file: <model name='…'>/<plugin name='…'>`` for error messages."""

    def has(self, key: str) -> bool:
        return key in self.params

    def text(self, key: str, default: str | None = None) -> str:
        values = self.params.get(key)
        if not values:
            if default is None:
                raise SdfError(f"{self.where}: missing parameter <{key}>")
            return default
        if len(values) > 1:
            raise SdfError(f"{self.where}/<{key}>: given {len(values)} times, expected once")
        return values[0]

    def texts(self, key: str) -> tuple[str, ...]:
        """Every value of a repeatable parameter (e.g. DiffDrive's ``<left_joint>``)."""
        return self.params.get(key, ())

    def number(self, key: str, default: float | None = None) -> float:
        if key not in self.params and default is not None:
            return default
        text = self.text(key)
        try:
            value = float(text)
        except ValueError:
            raise SdfError(f"{self.where}/<{key}>: expected a number, got {text!r}") from None
        if not math.isfinite(value):
            raise SdfError(f"{self.where}/<{key}>: expected a finite number, got {text!r}")
        return value

    def flag(self, key: str, default: bool) -> bool:
        if key not in self.params:
            return default
        text = self.text(key).strip().lower()
        if text in ("true", "1"):
            return True
        if text in ("false", "0"):
            return False
        raise SdfError(f"{self.where}/<{key}>: expected true or false, got {text!r}")


@dataclass(frozen=True)
class Model:
    name: str
    static: bool
    pose: Transform
    """World pose of the model frame ``__model__``."""
    canonical_link: str | None
    links: dict[str, Link]
    joints: dict[str, Joint]
    frames: dict[str, Transform]
    """World pose of every named frame of the model: links, joints, ``<frame>``s, ``__model__``."""
    frame_attached_link: dict[str, str | None]
    """Link every frame is (eventually) attached to (``None`` for a model without links)."""
    plugins: tuple[Plugin, ...]

    def plugin(self, suffix: str) -> Plugin | None:
        """The plugin whose ``name`` ends with ``suffix`` (e.g. ``"DiffDrive"``), if any."""
        found = [p for p in self.plugins if p.name.split("::")[-1] == suffix]
        if len(found) > 1:
            raise SdfError(f"{found[1].where}: model '{self.name}' has {len(found)} {suffix} plugins")
        return found[0] if found else None


@dataclass(frozen=True)
class World:
    name: str
    source: str
    gravity: NDArray[np.float64]
    """m/s², world frame, shape (3,)."""
    max_step_size_s: float
    models: dict[str, Model]
    plugins: tuple[Plugin, ...]
    frames: dict[str, Transform] = field(default_factory=dict)
