"""Classical baseline policies with the learned policy's interface (``.act(obs) -> directions``).

Observations are ``[x, y, xT, yT, d, dx, dy]`` (shape ``(7,)`` or ``(N, 7)``); directions are
2-vectors (shape ``(2,)`` or ``(N, 2)``) that the env normalises.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from marsnav.env.observation import ASSIGNMENT_OBSERVATION


class StraightLinePolicy:
    """Go to goal: head straight for the target centre, ignoring the boulders.

    With the safety filter this is the classical CBF baseline; it can stall where the boulder
    lies straight between the rover and the target (the deadlock the CBF literature warns about).
    """

    metadata: dict = {"name": "straight_line"}
    observation_names = ASSIGNMENT_OBSERVATION

    def act(self, obs: ArrayLike) -> NDArray[np.float64]:
        obs = np.asarray(obs, dtype=np.float64)
        return obs[..., 2:4] - obs[..., 0:2]


class RandomDirectionPolicy:
    """A uniformly random direction every step, from its own seeded generator."""

    metadata: dict = {"name": "random"}
    observation_names = ASSIGNMENT_OBSERVATION

    def __init__(self, seed: int | None = 0) -> None:
        self._rng = np.random.default_rng(seed)

    def act(self, obs: ArrayLike) -> NDArray[np.float64]:
        obs = np.asarray(obs)
        angle = self._rng.uniform(-np.pi, np.pi, size=obs.shape[:-1])
        return np.stack([np.cos(angle), np.sin(angle)], axis=-1)
