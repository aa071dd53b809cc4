"""The world's collision shapes in the world frame, as the safety filter sees them: from above.

The reader has already composed every shape's pose (model, link and collision ``<pose>``s,
``relative_to`` chains, ``placement_frame``; :mod:`marsnav.sdf.model_reader`), so a shape's
``pose`` is where the physics engines put it. These pure functions measure what the checks of
:mod:`marsnav.sdf.check` need: how far a shape reaches from a point in plan view, the heights it
spans, whether a cylinder stands upright, and which models are obstacles.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from marsnav.sdf.frames import Transform
from marsnav.sdf.schema import Geometry, Model, Shape, World

RIM_SAMPLES = 4096
"""Points per rim circle of a tilted cylinder (:func:`plan_reach`): the rim's plan view is an
ellipse whose farthest point has no closed form; the samples' maximum is within ``r·π/4096`` of
it, which :func:`plan_reach` adds, so the reach is never underestimated."""


@dataclass(frozen=True)
class CollisionShape:
    """One ``<collision>`` of a model, with where it is named in the file."""

    model: str
    link: str
    shape: Shape

    @property
    def where(self) -> str:
        """``<model name='m'>/<link name='l'>/<collision name='c'>``, as the reader's errors say it."""
        return (f"<model name='{self.model}'>/<link name='{self.link}'>/"
                f"<collision name='{self.shape.name}'>")


def collisions(model: Model) -> tuple[CollisionShape, ...]:
    """Every collision shape of ``model``, link by link in document order."""
    return tuple(CollisionShape(model.name, link.name, shape)
                 for link in model.links.values() for shape in link.collisions)


def is_plane(shape: Shape) -> bool:
    return shape.geometry.kind == "plane"


def obstacle_models(world: World, rover: str) -> list[Model]:
    """The models other than ``rover`` that hold a collision shape the rover can meet (anything
    but a plane: planes are the ground), in document order, whatever their names."""
    return [m for name, m in world.models.items()
            if name != rover and any(not is_plane(c.shape) for c in collisions(m))]


def axis(pose: Transform) -> np.ndarray:
    """The shape's local +z axis (a cylinder's or capsule's axis) in the world."""
    return pose.rotation[:, 2]


def tilt(pose: Transform) -> float:
    """Sine of the angle between the shape's local +z axis and the world's vertical."""
    a = axis(pose)
    return float(math.hypot(a[0], a[1]))


def plane_normal(shape: Shape) -> np.ndarray:
    """A plane's normal in the world."""
    return shape.pose.rotation @ np.asarray(shape.geometry.normal, dtype=np.float64)


def _box_corners(geometry: Geometry, pose: Transform) -> np.ndarray:
    half = np.asarray(geometry.size, dtype=np.float64) / 2
    signs = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)], dtype=np.float64)
    return (signs * half) @ pose.rotation.T + pose.translation


def _ends(geometry: Geometry, pose: Transform) -> np.ndarray:
    """Centres of a cylinder's or capsule's two end faces (hemisphere centres), (2, 3)."""
    half = geometry.size[1] / 2 * axis(pose)
    return np.array([pose.translation - half, pose.translation + half])


def plan_reach(geometry: Geometry, pose: Transform, point: ArrayLike) -> float:
    """The largest plan-view (x, y) distance from ``point`` to the solid (m); ``inf`` for a plane.

    Exact for boxes (a corner), spheres, capsules and upright cylinders; an upper bound within
    ``r·π/RIM_SAMPLES`` for a tilted cylinder (see :data:`RIM_SAMPLES`). The solids are convex,
    so the farthest point is an extreme point: a corner, or a point of a rim circle.
    """
    p = np.asarray(point, dtype=np.float64)[:2]
    kind, size = geometry.kind, geometry.size
    if kind == "plane":
        return math.inf
    if kind == "box":
        corners = _box_corners(geometry, pose)[:, :2] - p
        return float(np.max(np.hypot(corners[:, 0], corners[:, 1])))
    if kind == "sphere":
        return float(np.hypot(*(pose.translation[:2] - p)) + size[0])
    ends = _ends(geometry, pose)
    if kind == "capsule":  # a segment swept by a ball: the farther end, plus the radius
        return float(max(np.hypot(*(e[:2] - p)) for e in ends) + size[0])
    radius = size[0]
    if tilt(pose) == 0.0:  # upright: the end faces are one disk seen from above
        return float(np.hypot(*(pose.translation[:2] - p)) + radius)
    theta = np.linspace(0.0, 2 * math.pi, RIM_SAMPLES, endpoint=False)
    u, v = pose.rotation[:, 0], pose.rotation[:, 1]
    rim = np.cos(theta)[:, None] * u + np.sin(theta)[:, None] * v
    reach = max(float(np.max(np.hypot(*((end + radius * rim)[:, :2] - p).T))) for end in ends)
    return reach + radius * math.pi / RIM_SAMPLES


def height_range(geometry: Geometry, pose: Transform) -> tuple[float, float]:
    """The lowest and highest world z of the solid (m); ``(-inf, inf)`` for a plane."""
    kind, size = geometry.kind, geometry.size
    z = float(pose.translation[2])
    if kind == "plane":
        return -math.inf, math.inf
    if kind == "box":
        corners = _box_corners(geometry, pose)[:, 2]
        return float(corners.min()), float(corners.max())
    if kind == "sphere":
        return z - size[0], z + size[0]
    az = float(axis(pose)[2])
    if kind == "capsule":
        half = size[1] / 2 * abs(az) + size[0]
    else:  # cylinder: half its length along the axis, plus the rim's vertical reach
        half = size[1] / 2 * abs(az) + size[0] * math.sqrt(max(0.0, 1.0 - az * az))
    return z - half, z + half
