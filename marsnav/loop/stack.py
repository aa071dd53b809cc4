"""The per-cycle decision of the deployed control law: policy output → wheel command.

:meth:`ControlStack.decide` is the one function every fidelity's closed loop and the ROS
``motion_command`` node call each cycle::

    u  = unit_direction(policy output)          a zero vector means "stay"
    w_nom = v·u
    w_nom ← pocket_rule(position, boulders, w_nom)         (with a filter: out of wall–disk pockets)
    w* = safety_filter(position, boulders, w_nom)          (or w_nom without a filter)
    (linear, angular) = controller(yaw, w*, certified speed along the heading)
    zero command inside the arrival square                 (the assignment's §6 step 5)
    zero command on a stale pose                           (marsnav.loop.stale_pose)

Without a controller (F0) the plant moves by ``w*`` itself. Build stacks with
:func:`marsnav.compose.build_stack` so that every number comes from the system configuration.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from marsnav.controllers.heading import stop_in_target
from marsnav.env import rules
from marsnav.interfaces import Command, Controller, FloatArray, VelocityFilter
from marsnav.loop.stale_pose import hold
from marsnav.safety.pockets import PocketRule


@dataclass(frozen=True)
class Decision:
    """One cycle's decision for ``n`` rovers (m/s, rad/s)."""

    direction: FloatArray
    """``(n, 2)`` the policy's output, normalised (zero means "stay")."""
    nominal: FloatArray
    """``(n, 2)`` ``w_nom = v·u``."""
    command: Command
    """What the plant executes: ``w*`` and, with a controller, the twist."""
    arrived: NDArray[np.bool_] | None = None
    """``(n,)`` where the (measured) reference point is in the arrival square, so the
    stop-in-target rule zeroed the twist (:func:`marsnav.controllers.heading.stop_in_target`); None without a controller (F0's
    plant moves by ``w*``, and the episode's judge ends it)."""
    held: NDArray[np.bool_] | None = None
    """``(n,)`` where the pose was stale (:mod:`marsnav.loop.stale_pose`), so the rover is held:
    the twist is zero (F0: ``w*`` is); None when the caller did not say (nothing held)."""

    @property
    def velocity(self) -> FloatArray:
        """``(n, 2)`` the filtered velocity ``w*`` (``nominal`` without a filter)."""
        assert self.command.velocity_m_s is not None
        return self.command.velocity_m_s

    @property
    def intervened(self) -> NDArray[np.bool_]:
        """Where the safety layer (the pocket rule or the filter) changed the policy's velocity."""
        return np.any(self.velocity != self.nominal, axis=-1)


@dataclass(frozen=True)
class ControlStack:
    """Policy output → safe velocity → command, for a batch of rovers.

    Args:
        speed_m_s: the nominal speed ``v``.
        arrival_half_size_m: half side of the square, centred on the target, in which the rover
            stops: the target square shrunk by the pose-error budget
            (``derived.arrival_half_size_m``), so that a measured pose there means the true one
            is in the target.
        safety_filter: the filter, or None.
        controller: the heading controller, or None for a holonomic plant (F0).
        pocket_rule: rewrites the nominal velocity of a rover caught between a guarded disk and
            the wall margin (:mod:`marsnav.safety.pockets`), or None. It acts before the filter,
            whose guarantees hold for every nominal.
    """

    speed_m_s: float
    arrival_half_size_m: float
    safety_filter: VelocityFilter | None
    controller: Controller | None
    pocket_rule: PocketRule | None = None

    def decide(self, action: NDArray[np.floating], position: FloatArray, yaw: FloatArray,
               boulders: FloatArray, target: FloatArray, held: NDArray[np.bool_] | None = None) -> Decision:
        """Decide one cycle: ``action (n, 2)``, ``position (n, 2)``, ``yaw (n,)``,
        ``boulders (n, k, 2)``, ``target (n, 2)``; ``held (n,)`` marks stale poses
        (:class:`marsnav.loop.stale_pose.StalePose`), whose rovers are held (no motion).

        Raises:
            ValueError: non-finite input (a NaN never reaches the wheels).
        """
        direction = rules.unit_direction(action, name="policy output")
        nominal = self.speed_m_s * direction
        velocity = nominal
        if self.safety_filter is not None:
            asked = nominal if self.pocket_rule is None else self.pocket_rule.apply(position, boulders, nominal)
            velocity = np.asarray(self.safety_filter.filter(position, boulders, asked), dtype=np.float64)
        if self.controller is None:
            return Decision(direction, nominal, hold(Command(velocity, None, None), held), held=held)
        certified = None
        if self.controller.certified:
            heading = np.stack([np.cos(yaw), np.sin(yaw)], axis=-1)
            certified = (np.full(len(yaw), self.speed_m_s) if self.safety_filter is None
                         else self.safety_filter.certified_speed(position, boulders, heading))
        linear, angular = self.controller.command_batch(yaw, velocity, certified)
        linear, angular, arrived = stop_in_target(linear, angular, position, target, self.arrival_half_size_m)
        return Decision(direction, nominal, hold(Command(velocity, linear, angular), held), arrived, held)
