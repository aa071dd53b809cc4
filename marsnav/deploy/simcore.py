"""The logic of the ``sim`` node (the stand-in for Gazebo + ros_gz_bridge), without ROS.

:class:`SimCore` is a batch-of-one run of the closed loop's plant and bookkeeping, driven by the
twists that arrive over ROS instead of by an in-process decision: the plant is F1's unicycle
(``kinematic``) or the physics built from the SDF world (``physics``, MuJoCo; ``dart``, Gazebo's
own engine), and :class:`marsnav.loop.tracker.EpisodeTracker` judges every 1 Hz sample exactly
as at F1 and F2. :class:`PoseFaults` decides which pose messages are dropped or delayed (seeded).
"""

from __future__ import annotations

import math
from collections import deque
from pathlib import Path
from typing import Any

import numpy as np

from marsnav.env.rules import Event
from marsnav.env.scenario import Scenario, ScenarioBatch
from marsnav.interfaces import Command, Plant
from marsnav.loop.plants import UnicyclePlant
from marsnav.loop.tracker import EpisodeBatch, EpisodeTracker
from marsnav.system.config import SystemConfig

BACKENDS = ("physics", "dart", "kinematic")
"""The sim node's plants: MuJoCo physics (F2), DART physics (F2), F1 kinematics."""
ONE = np.array([0])


def make_backend(backend: str, world_file: str | None, config: SystemConfig, video_fps: float = 0.0) -> Plant:
    """The plant of one rover for a sim-node backend; physics back ends load ``world_file``
    itself (so a hand-edited or Gazebo world runs as written)."""
    if backend == "kinematic":
        return UnicyclePlant(1, config.env.dt_s)
    if backend not in BACKENDS:
        raise ValueError(f"unknown sim backend {backend!r}; choose from {', '.join(BACKENDS)}")
    if not world_file:
        raise ValueError(f"the {backend} backend needs a world file")
    from marsnav.sim.plant import PhysicsPlant, engine_loader

    text = Path(world_file).read_text(encoding="utf-8")
    states = 1.0 / video_fps if video_fps > 0 and backend == "physics" else None
    return PhysicsPlant(1, config.env.dt_s, lambda _batch, _i: text,
                        engine_loader("mujoco" if backend == "physics" else "dart"), state_period_s=states)


class SimCore:
    """One rover's episode in ``plant`` under held twist commands, judged every period.

    Args:
        plant: a plant of one rover.
        scenario: the episode's scenario (from the world file).
        config: the rules and the deployed fidelities' time limit.
        initial_yaw_rad: the spawn heading.
    """

    def __init__(self, plant: Plant, scenario: Scenario, config: SystemConfig, initial_yaw_rad: float = 0.0) -> None:
        self.plant, self.scenario, self.config = plant, scenario, config
        batch = ScenarioBatch.stack([scenario])
        plant.reset(ONE, batch, np.array([initial_yaw_rad]))
        rules = config.env.replace(max_steps=config.derived.f1_max_cycles)
        self.tracker = EpisodeTracker(1, rules, record_trajectories=True)
        self.tracker.start(ONE, batch, *plant.pose(ONE))
        self.held = (0.0, 0.0)
        self.cycles = 0

    @property
    def time_s(self) -> float:
        return round(self.cycles * self.config.env.dt_s, 9)

    def pose(self) -> tuple[float, float, float]:
        position, yaw = self.plant.pose(ONE)
        return float(position[0, 0]), float(position[0, 1]), float(yaw[0])

    def step(self, command: tuple[float, float] | None) -> Event:
        """Run one period under ``command`` (``None``: DiffDrive holds the last one); returns
        the sample's outcome."""
        if command is not None:
            if not all(math.isfinite(v) for v in command):
                raise ValueError(f"non-finite command {command}")
            self.held = (float(command[0]), float(command[1]))
        twist = Command(None, np.array([self.held[0]]), np.array([self.held[1]]))
        self.plant.apply(ONE, twist)
        self.plant.advance(ONE)
        self.cycles += 1
        position, yaw = self.plant.pose(ONE)
        outcome = self.tracker.step(ONE, position, yaw, twist, None, self.plant.trace(ONE))
        return Event(int(outcome[0]))

    def result(self) -> EpisodeBatch:
        """The episode so far, as every fidelity reports it (interventions are motion_command's
        to count: the sim sees only twists)."""
        return self.tracker.result(ONE, extra=self.plant.extras(ONE))

    def close(self) -> None:
        self.plant.close()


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


def contact_dict(contact: Any) -> dict[str, Any]:
    """A physics contact as JSON (time, boulder, link, point, depth)."""
    fields = ("time_s", "boulder", "link", "position", "penetration_m")
    return {f: getattr(contact, f) for f in fields if hasattr(contact, f)}
