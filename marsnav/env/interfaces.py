"""The two shapes of object the rollouts plug together: policies and velocity filters.

Kept apart from the envs so that the deployed path (ROS nodes, ``.npz`` policies) imports no
torch or Stable-Baselines3.
"""

from __future__ import annotations

from typing import Protocol

import numpy as np
from numpy.typing import NDArray


class Policy(Protocol):
    """Anything that maps observations ``(N, 7)`` float32 to directions ``(N, 2)``."""

    def act(self, obs: NDArray[np.float32]) -> NDArray[np.floating]: ...


class VelocityFilter(Protocol):
    """What a rollout needs of a safety filter (e.g. :class:`marsnav.safety.CBFFilter`):
    ``.filter(position (N, 2), boulders (N, k, 2), w_nom (N, 2)) -> w* (N, 2)``, in m and m/s."""

    def filter(self, position: NDArray[np.float64], boulders: NDArray[np.float64],
               w_nom: NDArray[np.float64]) -> NDArray[np.float64]: ...
