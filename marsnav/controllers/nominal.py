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


class TangentPolicy:
    """Go to the target square, round the nearest boulder along its tangent (a reactive planner).

    Aims at the nearest point of the target square (the shortest way in), or from inside it at
    its centre (a rover whose measured pose is inside the target but not yet inside the arrival
    square, :attr:`marsnav.system.derived.Derived.arrival_half_size_m`, must go on in rather
    than stay). When the straight
    segment there passes within ``guarded_radius_m`` of the nearest boulder's centre, it heads
    along the tangent from the rover to that circle, on the side the target lies: the first leg
    of the shortest path round one disk (on the circle, the tangent is the circle's own, which
    the filter's row for that disk always admits). It sees only what the assignment's observation
    holds (the nearest boulder), so it is the classical baseline a learned policy with the same
    input must match, and the teacher that behaviour cloning starts PPO from
    (:mod:`marsnav.policy.imitation`).

    Args:
        guarded_radius_m: the filter's guarded radius (m): the disk it keeps the rover out of.
        boulder_radius_m: the boulders' radius (m): the observation's ``d`` is to their edge.
        target_half_size_m: half side of the target square (m).

    Build it for a configuration with :func:`marsnav.compose.tangent_policy`.
    """

    metadata: dict = {"name": "tangent"}
    observation_names = ASSIGNMENT_OBSERVATION

    def __init__(self, *, guarded_radius_m: float, boulder_radius_m: float, target_half_size_m: float) -> None:
        self.radius_m = guarded_radius_m
        self.boulder_radius_m = boulder_radius_m
        self.half_m = target_half_size_m

    def act(self, obs: ArrayLike) -> NDArray[np.float64]:
        obs = np.asarray(obs, dtype=np.float64)
        single = obs.ndim == 1
        obs = np.atleast_2d(obs)
        position, target = obs[:, 0:2], obs[:, 2:4]
        goal = np.clip(position, target - self.half_m, target + self.half_m) - position
        inside = np.all(goal == 0.0, axis=1)
        goal[inside] = (target - position)[inside]
        length = np.hypot(goal[:, 0], goal[:, 1])
        along = goal / np.maximum(length, 1e-9)[:, None]
        centre = obs[:, 5:7] * (obs[:, 4] + self.boulder_radius_m)[:, None]  # rover → boulder centre
        distance = np.hypot(centre[:, 0], centre[:, 1])
        # The segment's closest approach to the centre.
        t = np.clip(np.sum(centre * along, axis=1), 0.0, length)
        miss = np.hypot(*(centre - t[:, None] * along).T)
        blocked = (miss < self.radius_m) & (distance > 0)
        half_angle = np.arcsin(np.clip(self.radius_m / np.maximum(distance, 1e-9), -1.0, 1.0))
        side = np.where(centre[:, 0] * along[:, 1] - centre[:, 1] * along[:, 0] >= 0, 1.0, -1.0)
        heading = np.arctan2(centre[:, 1], centre[:, 0]) + side * half_angle
        tangent = np.stack([np.cos(heading), np.sin(heading)], axis=-1)
        out = np.where(blocked[:, None], tangent, along)
        return out[0] if single else out
