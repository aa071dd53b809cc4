"""A pose the decision must not act on: the previous measurement again, after the rover moved.

The filter's proof budgets ``filter.pose_error_m`` for the error of the pose it decides on. A
dropped pose (``disturbance.pose_dropout``, a localisation that missed a cycle) leaves the
previous measurement in force while the rover has moved on by up to a whole step (0.5 m at
0.5 m/s): ten times the budget, so no margin covers it. The decision therefore *holds* (zero
command) on a stale pose, and a zero command moves neither the F0/F1 rover nor (beyond braking)
the F2 one, so it is safe whatever the pose's error.

Stale means: the measurement is bit for bit the previous one, and a command since the one before
that measurement moved the rover (:func:`command_motion` above :data:`MOTION_RESOLUTION`). The
command before the measurement counts because under a command latency it keeps acting after the
pose was taken. A real measurement of a rover that moved is never bit-identical to the last one
(the motion is at least :data:`MOTION_RESOLUTION`, far above a float's resolution on the map), so
nothing fresh is held; a rover that truly stood still sends the same pose again and is not held.
A hold leaves the motion count as it was, so a run of dropped poses holds for all of them, and
the first new measurement decides again.

The rule reads only what a controller has: the poses it received and the commands it sent. The
closed loop of every fidelity (:func:`marsnav.loop.closed_loop.run_closed_loop`) and the ROS
``motion_command`` node (:class:`marsnav.deploy.motion.MotionCore`) apply it, so F3 holds on the
same cycles as F2. Shapes: ``n`` rover slots of ``rows``.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from marsnav.interfaces import Command, FloatArray, Rows

MOTION_RESOLUTION = 1e-9
"""A command moves the rover when its motion over a period exceeds this (m, or rad of turning):
far below any pose error that matters, far above the spacing of floats on a 25 m map (≈4e-15 m),
so that a motion above it always changes the measured pose."""


def command_motion(command: Command, dt_s: float) -> FloatArray:
    """``(n,)`` how far ``command`` moves the rover in ``dt_s``: ``|w*|·dt`` metres for a
    holonomic command (F0), ``|v|·dt`` metres plus ``|ω|·dt`` radians for a twist (F1–F3)."""
    if command.linear_m_s is None or command.angular_rad_s is None:
        assert command.velocity_m_s is not None
        return np.hypot(*np.asarray(command.velocity_m_s, dtype=np.float64).T) * dt_s
    return (np.abs(np.asarray(command.linear_m_s, dtype=np.float64))
            + np.abs(np.asarray(command.angular_rad_s, dtype=np.float64))) * dt_s


def hold(command: Command, held: NDArray[np.bool_] | None) -> Command:
    """``command`` with the motion of every ``held`` row zero: its twist, or for a holonomic
    command (F0) its velocity (``command`` itself when nothing is held). A twist command keeps
    ``w*``, as the stop-in-target rule does: the twist is what the rover executes."""
    if held is None or not np.any(held):
        return command
    if command.linear_m_s is None or command.angular_rad_s is None:
        assert command.velocity_m_s is not None
        return Command(np.where(held[:, None], 0.0, command.velocity_m_s), None, None)
    return Command(command.velocity_m_s, np.where(held, 0.0, command.linear_m_s),
                   np.where(held, 0.0, command.angular_rad_s))


class StalePose:
    """Which measured poses are stale (see the module), for ``n`` rover slots.

    Each cycle: :meth:`stale` with the measured pose before the decision, :meth:`commanded`
    with the command sent after it.

    Args:
        n: rover slots.
        dt_s: the control period (s).
    """

    def __init__(self, n: int, dt_s: float) -> None:
        self.dt_s = dt_s
        self.position = np.full((n, 2), np.nan)
        """The last measured position of each slot (NaN: none yet)."""
        self.yaw = np.full(n, np.nan)
        self.moved = np.zeros(n)
        """The motion commanded since (and just before) the last new measurement (m + rad)."""
        self.last_motion = np.zeros(n)
        """The motion of the last command sent."""

    def reset(self, rows: Rows) -> None:
        """Start the episodes of ``rows``: nothing measured or commanded yet."""
        self.position[rows], self.yaw[rows] = np.nan, np.nan
        self.moved[rows] = self.last_motion[rows] = 0.0

    def stale(self, rows: Rows, position: FloatArray, yaw: FloatArray) -> NDArray[np.bool_]:
        """``(n,)`` where the measured ``position (n, 2)`` and ``yaw (n,)`` of ``rows`` are the
        previous measurement again after a motion: the decision must hold those rovers."""
        same = np.all(position == self.position[rows], axis=-1) & (yaw == self.yaw[rows])
        # A new measurement: only the command before it can still be acting on the rover.
        self.moved[rows] = np.where(same, self.moved[rows], self.last_motion[rows])
        self.position[rows], self.yaw[rows] = position, yaw
        return same & (self.moved[rows] > MOTION_RESOLUTION)

    def commanded(self, rows: Rows, command: Command) -> None:
        """The ``command`` sent to ``rows`` after this cycle's decision."""
        motion = command_motion(command, self.dt_s)
        self.last_motion[rows] = motion
        self.moved[rows] += motion
