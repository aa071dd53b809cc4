"""The logic of the ``sim`` node (the stand-in for Gazebo + ros_gz_bridge), without ROS.

A backend moves the rover under a held ``(linear, angular)`` command, as DiffDrive does:

* :class:`KinematicRover` — fidelity F1's unicycle (turn in place or drive, never both, the rule
  of :func:`marsnav.controllers.rollout_f1`), exact and instant;
* :func:`physics_rover` — fidelity F2, the MuJoCo rover built from the SDF world
  (:func:`marsnav.sim.load_world`), with real contacts.

:class:`EpisodeJudge` classifies each 1 Hz sample with the env's rules (plus physical contacts),
and :class:`PoseFaults` decides which pose messages are dropped or delayed (seeded).
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Protocol

import numpy as np

from marsnav.env import rules
from marsnav.env.config import EnvConfig
from marsnav.env.rules import Event
from marsnav.env.scenario import Scenario


class RoverBackend(Protocol):
    def apply(self, linear: float, angular: float) -> None: ...
    def advance(self, seconds: float) -> None: ...
    def pose(self) -> tuple[float, float, float]: ...
    def contacts(self) -> Sequence[object]: ...
    def close(self) -> None: ...


def _wrap(angle: float) -> float:
    # The same wrap as F1 (only angles outside (-π, π] are touched), so the two agree bit for bit.
    if angle > math.pi:
        return angle - 2 * math.pi
    if angle <= -math.pi:
        return angle + 2 * math.pi
    return angle


class KinematicRover:
    """F1 deployment kinematics as a held-command backend.

    Like F1 the rover turns in place (``yaw += ω·Δt``) or drives along its yaw
    (``x += v·(cos yaw, sin yaw)·Δt``); a command with both (never sent by the heading
    controller) turns first, then drives along the new heading. The command is held until the
    next one, as DiffDrive holds it.
    """

    def __init__(self, x: float, y: float, yaw: float = 0.0) -> None:
        self._x, self._y, self._yaw = float(x), float(y), float(yaw)
        self._linear = 0.0
        self._angular = 0.0

    def apply(self, linear: float, angular: float) -> None:
        if not (math.isfinite(linear) and math.isfinite(angular)):
            raise ValueError(f"non-finite command ({linear}, {angular})")
        self._linear, self._angular = float(linear), float(angular)

    def advance(self, seconds: float) -> None:
        if self._angular != 0.0:
            self._yaw = _wrap(self._yaw + self._angular * seconds)
        if self._linear != 0.0:
            self._x += self._linear * seconds * math.cos(self._yaw)
            self._y += self._linear * seconds * math.sin(self._yaw)

    def pose(self) -> tuple[float, float, float]:
        return self._x, self._y, self._yaw

    def contacts(self) -> tuple[object, ...]:
        return ()  # a point rover has no body to touch anything; F1 judges by clearance only

    def close(self) -> None:
        pass


def physics_rover(world_path: str | Path) -> RoverBackend:
    """The F2 MuJoCo rover of ``world_path`` (fidelity F2)."""
    from marsnav.sim import load_world

    return load_world(world_path)


@dataclass
class EpisodeJudge:
    """The outcome of each 1 Hz sample: the env's rules on the reference point."""

    scenario: Scenario
    config: EnvConfig = field(default_factory=EnvConfig)
    max_cycles: int = 618
    cycles: int = 0
    min_clearance_m: float = math.inf

    def judge(self, x: float, y: float) -> Event:
        """Classify the sample after one more cycle (the rule of F1 and F2: the reference point
        against the clearance, the map and the target; physical contacts are counted by the
        backend, as F2 counts them, and do not end the episode)."""
        self.cycles += 1
        position = np.array([x, y])
        clearance = float(rules.nearest_obstacle(position, self.scenario.boulders,
                                                 self.config.boulder_radius_m)[0])
        self.min_clearance_m = min(self.min_clearance_m, clearance)
        config = self.config.replace(max_steps=self.max_cycles)
        return Event(int(rules.classify(position, self.scenario.target, self.scenario.boulders,
                                        np.asarray(self.cycles), config)))


class PoseFaults:
    """Seeded pose-message faults: drop a fraction, or deliver each pose ``delay_cycles`` late."""

    def __init__(self, drop_fraction: float = 0.0, delay_cycles: int = 0, seed: int = 0) -> None:
        if not (0.0 <= drop_fraction < 1.0):
            raise ValueError(f"drop_fraction must be in [0, 1), got {drop_fraction}")
        if delay_cycles < 0:
            raise ValueError(f"delay_cycles must be >= 0, got {delay_cycles}")
        self.drop_fraction = drop_fraction
        self.delay_cycles = int(delay_cycles)
        self._rng = np.random.default_rng(seed)
        self._queue: deque[tuple[float, float, float]] = deque()
        self.dropped = 0

    def filter(self, pose: tuple[float, float, float], first: bool = False) -> tuple[float, float, float] | None:
        """The pose to publish this cycle, or ``None``. The first pose is never dropped (the
        nodes must learn where the rover is before anything can happen)."""
        self._queue.append(pose)
        if len(self._queue) <= self.delay_cycles:
            return None
        out = self._queue.popleft()
        if not first and self.drop_fraction > 0 and self._rng.random() < self.drop_fraction:
            self.dropped += 1
            return None
        return out
