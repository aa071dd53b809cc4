"""Fidelity F2 as a plant of the closed loop: one physics simulation per rover.

Each row's world is generated from its scenario (:func:`marsnav.sdf.world_sdf` with the system
configuration's DiffDrive limits) and read back by the SDF reader, so F2 runs exactly the file
Gazebo would. The engine is MuJoCo (:mod:`marsnav.sim.simulation`) or Gazebo's own DART through
ign-physics (:mod:`marsnav.sim.dart`); both offer ``apply``, ``advance``, ``pose``, ``trail``,
``contacts``, ``close`` and, for the video, ``record_states``, ``states`` and ``render_state``
(DART's frames are drawn by MuJoCo's renderer at DART's link poses). Physical contacts do not end an episode (nothing stops a real rover
that touched a rock): they are counted and reported in ``extras``.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from typing import Any, Protocol

import numpy as np

from marsnav.env.scenario import ScenarioBatch
from marsnav.interfaces import Command, FloatArray, Rows
from marsnav.loop.disturbance import latency_steps
from marsnav.sdf.world import world_sdf
from marsnav.sim.dart import load_dart_world_text
from marsnav.system.config import SystemConfig

PHYSICS_ENGINES = ("mujoco", "dart")


class PhysicsSimulation(Protocol):
    """What the plant needs of one engine's simulation of one world."""

    trail: list[tuple[float, float]]
    contact_time_s: float
    timestep_s: float

    def apply(self, linear_m_s: float, angular_rad_s: float) -> None: ...
    def advance(self, seconds: float) -> None: ...
    def pose(self) -> tuple[float, float, float]: ...
    def contacts(self) -> Sequence[Any]: ...
    def close(self) -> None: ...
    def record_states(self, period_s: float) -> None: ...


Loader = Callable[[str, str], PhysicsSimulation]
"""``(sdf_text, source_name) -> simulation``."""


def engine_loader(physics: str) -> Loader:
    """The world loader of a physics engine (``mujoco`` or ``dart``)."""
    if physics == "mujoco":
        from marsnav.sim.simulation import load_world_text

        return load_world_text
    if physics == "dart":
        return load_dart_world_text
    raise ValueError(f"unknown physics engine {physics!r}; choose from {', '.join(PHYSICS_ENGINES)}")


class PhysicsPlant:
    """``n`` rovers, each in its own physics simulation of its own world.

    Args:
        n: rover slots.
        dt_s: the control period (s).
        world_text: the SDF text of a row's world from its scenario.
        load: builds a simulation from SDF text.
        state_period_s: keep each simulation's states this often (s), for a video rendered after
            the episode (either engine; None: keep none).
    """

    def __init__(self, n: int, dt_s: float, world_text: Callable[[ScenarioBatch, int], str],
                 load: Loader, state_period_s: float | None = None) -> None:
        self.dt_s = dt_s
        self.state_period_s = state_period_s
        self._world_text = world_text
        self._load = load
        self.sims: list[PhysicsSimulation | None] = [None] * n
        self._trail_start = [0] * n
        self._physics_s = np.zeros(n)

    def reset(self, rows: Rows, scenarios: ScenarioBatch, yaw_rad: FloatArray) -> None:
        if np.any(np.asarray(yaw_rad) != 0.0):
            raise ValueError("the physics plant starts the rover as the SDF world spawns it, facing "
                             "+x (yaw 0); got another initial yaw")
        for i, row in enumerate(np.asarray(rows).tolist()):
            if self.sims[row] is not None:
                self.sims[row].close()
            self.sims[row] = sim = self._load(self._world_text(scenarios, i), f"<scenario world {row}>")
            if self.state_period_s is not None:
                sim.record_states(self.state_period_s)
            self._trail_start[row] = 0
            self._physics_s[row] = 0.0

    def _sim(self, row: int) -> PhysicsSimulation:
        sim = self.sims[row]
        if sim is None:
            raise RuntimeError(f"physics plant row {row} has no episode; call reset() first")
        return sim

    def pose(self, rows: Rows) -> tuple[FloatArray, FloatArray]:
        poses = np.array([self._sim(r).pose() for r in np.asarray(rows).tolist()]).reshape(-1, 3)
        return poses[:, :2], poses[:, 2]

    def apply(self, rows: Rows, command: Command) -> None:
        if command.linear_m_s is None or command.angular_rad_s is None:
            raise ValueError("the physics plant (F2) takes a twist (linear, angular); the command has none")
        for r, linear, angular in zip(np.asarray(rows).tolist(), np.asarray(command.linear_m_s).tolist(),
                                      np.asarray(command.angular_rad_s).tolist()):
            self._sim(r).apply(linear, angular)

    def advance(self, rows: Rows) -> None:
        for r in np.asarray(rows).tolist():
            sim = self._sim(r)
            self._trail_start[r] = len(sim.trail) - 1
            start = time.perf_counter()
            sim.advance(self.dt_s)
            self._physics_s[r] += time.perf_counter() - start

    def advance_switching(self, rows: Rows, switch_s: float, command: Command) -> None:
        """One period with a command latency (:class:`marsnav.loop.disturbance.DelayedActuation`):
        the held command until the physics step nearest ``switch_s`` (``0 ≤ switch_s ≤ dt_s``),
        then ``command`` for the rest of the period; the trace covers the whole period. The
        engines' steps divide the period, so the two parts are whole numbers of steps."""
        if not 0.0 <= switch_s <= self.dt_s:
            raise ValueError(f"switch_s must lie in [0, dt_s = {self.dt_s}] s, got {switch_s!r}")
        twists = self._twists(rows, command)
        for r, (linear, angular) in zip(np.asarray(rows).tolist(), twists):
            sim = self._sim(r)
            first_s = latency_steps(switch_s, sim.timestep_s) * sim.timestep_s
            self._trail_start[r] = len(sim.trail) - 1
            start = time.perf_counter()
            sim.advance(first_s)
            sim.apply(linear, angular)
            sim.advance(self.dt_s - first_s)
            self._physics_s[r] += time.perf_counter() - start

    @staticmethod
    def _twists(rows: Rows, command: Command) -> list[tuple[float, float]]:
        """``(linear, angular)`` per row of ``command``, all finite (checked before any moves)."""
        if command.linear_m_s is None or command.angular_rad_s is None:
            raise ValueError("the physics plant (F2) takes a twist (linear, angular); the command has none")
        linear = np.broadcast_to(np.asarray(command.linear_m_s, dtype=np.float64), (len(rows),))
        angular = np.broadcast_to(np.asarray(command.angular_rad_s, dtype=np.float64), (len(rows),))
        if not (np.all(np.isfinite(linear)) and np.all(np.isfinite(angular))):
            raise ValueError(f"non-finite twist ({linear.tolist()}, {angular.tolist()}); the previous "
                             "command stays in force")
        return list(zip(linear.tolist(), angular.tolist()))

    def trace(self, rows: Rows) -> list[FloatArray]:
        return [np.asarray(self._sim(r).trail[self._trail_start[r]:], dtype=np.float64)
                for r in np.asarray(rows).tolist()]

    def extras(self, rows: Rows) -> dict[str, Any]:
        sims = [self._sim(r) for r in np.asarray(rows).tolist()]
        return {"contacts": np.array([len(s.contacts()) for s in sims], dtype=np.int64),
                "contact_time_s": np.array([s.contact_time_s for s in sims]),
                "contact_events": [list(s.contacts()) for s in sims],
                "wall_time_s": self._physics_s[np.asarray(rows)].copy()}

    def close(self) -> None:
        for sim in self.sims:
            if sim is not None:
                sim.close()


def physics_plant(n: int, config: SystemConfig, physics: str = "mujoco") -> PhysicsPlant:
    """F2's plant: each row's world generated from its scenario and ``config``."""
    return PhysicsPlant(n, config.env.dt_s, lambda batch, i: world_sdf(batch[i], config=config),
                        engine_loader(physics))
