"""Yaw and the quaternions of the ROS messages: the orientation of a pose about +z.

The nodes carry a heading as a ``geometry_msgs`` quaternion (the pose's orientation, the
direction of the closest obstacle); the logic works with the yaw angle.
"""

from __future__ import annotations

import math


def yaw_from_quaternion(x: float, y: float, z: float, w: float) -> float:
    """Yaw (rotation about +z) of a unit quaternion, in ``(-π, π]``."""
    return math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


def quaternion_from_yaw(yaw: float) -> tuple[float, float, float, float]:
    """``(x, y, z, w)`` of a pure rotation by ``yaw`` about +z."""
    return 0.0, 0.0, math.sin(yaw / 2.0), math.cos(yaw / 2.0)
