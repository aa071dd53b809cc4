"""The kinematic plants: F0 (the assignment's holonomic step) and F1 (turn-or-drive unicycle).

Both are batched numpy arrays of rovers, exact and instant. The physics plants (F2) live in
:mod:`marsnav.sim.plant`; the ROS graph (F3) runs one of these behind its sim node.
"""

from __future__ import annotations

import math

import numpy as np

from marsnav.env import rules
from marsnav.env.scenario import ScenarioBatch
from marsnav.interfaces import Command, FloatArray, Rows


class _ArrayPlant:
    """Positions, yaws and held commands of ``n`` rovers, in arrays."""

    def __init__(self, n: int, dt_s: float) -> None:
        self.dt_s = dt_s
        self.position = np.zeros((n, 2))
        self.yaw = np.zeros(n)

    def reset(self, rows: Rows, scenarios: ScenarioBatch, yaw_rad: FloatArray) -> None:
        self.position[rows] = scenarios.rover
        self.yaw[rows] = yaw_rad

    def pose(self, rows: Rows) -> tuple[FloatArray, FloatArray]:
        return self.position[rows], self.yaw[rows]

    def apply(self, rows: Rows, command: Command) -> None:
        self._hold(rows, self._held(command))

    def advance(self, rows: Rows) -> None:
        self._move(rows, self.dt_s)

    def advance_switching(self, rows: Rows, switch_s: float, command: Command) -> None:
        """One period with a command latency (:class:`marsnav.loop.disturbance.DelayedActuation`),
        exactly: the held command for ``switch_s`` (``0 ≤ switch_s ≤ dt_s``), then ``command``
        for ``dt_s − switch_s``; ``command`` is checked before anything moves."""
        if not 0.0 <= switch_s <= self.dt_s:
            raise ValueError(f"switch_s must lie in [0, dt_s = {self.dt_s}] s, got {switch_s!r}")
        held = self._held(command)
        self._move(rows, switch_s)
        self._hold(rows, held)
        self._move(rows, self.dt_s - switch_s)

    def trace(self, rows: Rows) -> None:
        return None  # the path between samples is the straight chord

    def extras(self, rows: Rows) -> dict[str, list[object]]:
        return {}

    def close(self) -> None:
        pass


class HolonomicPlant(_ArrayPlant):
    """F0, the assignment's kinematics: the rover moves by the safe velocity, ``x' = x + w·Δt``
    (:func:`marsnav.env.rules.advance`); it has no heading to turn."""

    def __init__(self, n: int, dt_s: float) -> None:
        super().__init__(n, dt_s)
        self.velocity = np.zeros((n, 2))

    def _held(self, command: Command) -> FloatArray:
        if command.velocity_m_s is None:
            raise ValueError("the holonomic plant (F0) moves by a velocity; the command has none")
        return command.velocity_m_s

    def _hold(self, rows: Rows, velocity: FloatArray) -> None:
        self.velocity[rows] = velocity

    def _move(self, rows: Rows, seconds: float) -> None:
        self.position[rows] = rules.advance(self.position[rows], self.velocity[rows], seconds)


class UnicyclePlant(_ArrayPlant):
    """F1, deployment kinematics: each period the rover turns in place (``ψ += ω·Δt``) or drives
    along its heading (``x += v·(cos ψ, sin ψ)·Δt``), exactly what the heading controller
    commands and an ideal DiffDrive executes; a command with both turns first. Commands are held
    until the next, as DiffDrive holds them."""

    def __init__(self, n: int, dt_s: float) -> None:
        super().__init__(n, dt_s)
        self.linear = np.zeros(n)
        self.angular = np.zeros(n)

    def _held(self, command: Command) -> tuple[FloatArray, FloatArray]:
        if command.linear_m_s is None or command.angular_rad_s is None:
            raise ValueError("the unicycle plant (F1) takes a twist (linear, angular); the command has none")
        linear = np.asarray(command.linear_m_s, dtype=np.float64)
        angular = np.asarray(command.angular_rad_s, dtype=np.float64)
        if not (np.all(np.isfinite(linear)) and np.all(np.isfinite(angular))):
            raise ValueError(f"non-finite twist ({linear.tolist()}, {angular.tolist()}); the previous "
                             "command stays in force")
        return linear, angular

    def _hold(self, rows: Rows, twist: tuple[FloatArray, FloatArray]) -> None:
        self.linear[rows], self.angular[rows] = twist

    def _move(self, rows: Rows, seconds: float) -> None:
        heading = self.yaw[rows]
        step = (self.linear[rows] * seconds)[:, None] * np.stack([np.cos(heading), np.sin(heading)], axis=-1)
        turned = wrap_angle(heading + self.angular[rows] * seconds)
        # A turn in place keeps the position bit for bit; a drive keeps the heading.
        self.yaw[rows] = turned
        moving = self.linear[rows] != 0.0
        if np.any(moving & (self.angular[rows] != 0.0)):
            # Turn first, then drive along the new heading (never sent by the heading controller).
            step = (self.linear[rows] * seconds)[:, None] * np.stack([np.cos(turned), np.sin(turned)], axis=-1)
        self.position[rows] = self.position[rows] + step


def wrap_angle(angle_rad: FloatArray) -> FloatArray:
    """Into ``(-π, π]``, touching only angles outside it (an aligned heading keeps its bits)."""
    return np.where(angle_rad > math.pi, angle_rad - 2 * math.pi,
                    np.where(angle_rad <= -math.pi, angle_rad + 2 * math.pi, angle_rad))
