"""The ``obstacle_detector`` node's logic, without ROS: rover position -> distance to the closest
boulder's edge and the unit direction to its centre (:class:`ObstacleDetector`)."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from marsnav.env import rules


@dataclass(frozen=True)
class ObstacleReading:
    distance_m: float
    """Distance from the reference point to the closest boulder's edge."""
    direction: tuple[float, float]
    """Unit vector from the reference point to that boulder's centre."""

    @property
    def yaw_rad(self) -> float:
        return math.atan2(self.direction[1], self.direction[0])


class ObstacleDetector:
    """The simulated 360° LiDAR of the assignment: the nearest boulder from known positions."""

    def __init__(self, boulders: ArrayLike, boulder_radius_m: float) -> None:
        self.boulders = np.asarray(boulders, dtype=np.float64).reshape(-1, 2)
        if self.boulders.shape[0] == 0:
            raise ValueError("obstacle_detector needs at least one obstacle")
        if not np.all(np.isfinite(self.boulders)):
            raise ValueError(f"obstacle positions must be finite, got {self.boulders.tolist()}")
        if not (math.isfinite(boulder_radius_m) and boulder_radius_m >= 0):
            raise ValueError(f"boulder_radius_m must be finite and >= 0, got {boulder_radius_m}")
        self.boulder_radius_m = float(boulder_radius_m)

    def detect(self, x: float, y: float) -> ObstacleReading:
        """Raises ``ValueError`` for a non-finite position (nothing is published then)."""
        if not (math.isfinite(x) and math.isfinite(y)):
            raise ValueError(f"rover position must be finite, got ({x}, {y})")
        distance, direction = rules.nearest_obstacle(np.array([x, y]), self.boulders, self.boulder_radius_m)
        return ObstacleReading(float(distance), (float(direction[0]), float(direction[1])))
