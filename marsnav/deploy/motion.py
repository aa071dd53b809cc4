"""The ``motion_command`` node's control cycle, without ROS (:class:`MotionCore`).

Pose + obstacle data -> the closed loop's per-cycle decision
(:meth:`marsnav.loop.stack.ControlStack.decide`: policy, safety filter, heading controller)
-> ``(linear, angular)``, holding the rover on a stale pose as the loop does
(:mod:`marsnav.loop.stale_pose`). It counts the consecutive cycles that failed (a policy returning
NaN or raising, a failing filter, non-finite input), after ``max_failed_cycles``
(:data:`marsnav.deploy.params.MAX_FAILED_CYCLES` by default) of which the node ends the run with
a fault (:class:`DecisionFailed`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from marsnav.compose.factory import build_stack
from marsnav.deploy.params import MAX_FAILED_CYCLES
from marsnav.env.observation import build_observation
from marsnav.interfaces import Command, Policy
from marsnav.loop.stack import Decision
from marsnav.loop.stale_pose import StalePose
from marsnav.system.config import SystemConfig


@dataclass(frozen=True)
class CycleResult:
    """What one ``motion_command`` cycle decided (one rover; m, rad, m/s, rad/s)."""

    linear_m_s: float
    angular_rad_s: float
    decision: Decision | None
    """The closed loop's decision (None when the input was invalid and the rover stops)."""
    position: NDArray[np.float64]
    yaw_rad: float
    arrived: bool = False
    """The reference point is inside the target square (the command is zero)."""
    held: bool = False
    """The pose was the previous one again after a motion (stale): the command is zero."""
    error: str | None = None
    """Why the rover was stopped (invalid input, a failed policy or filter), for the node's error log."""
    failed_cycles: int = 0
    """Consecutive failed cycles up to this one (0 for a good cycle)."""


class DecisionFailed(RuntimeError):
    """``max_failed_cycles`` cycles in a row had no decision: the run ends with this fault."""


ONE_ROVER = np.zeros(1, dtype=np.intp)
STANDING = Command(np.zeros((1, 2)), np.zeros(1), np.zeros(1))
"""The command of a failed cycle: the rover stands."""


class MotionCore:
    """One control cycle of ``motion_command``: the same decision as every fidelity's loop.

    The policy sees the obstacle topics, as the assignment's graph says. The safety filter
    guards every known boulder (``boulders``: from the world file or the ``obstacles``
    parameter: the assignment fixes them in advance), because its proof of forward invariance
    holds for the full constraint set. A pose that is the previous one again after the rover was
    told to move is stale, and the rover is held for that cycle (:class:`StalePose`, as in the
    loop: F3 holds on the same cycles as F2).

    Args:
        policy: ``.act(obs)`` with ``observation_names``.
        target: target centre ``(2,)`` (m).
        boulders: boulder centres ``(k, 2)`` (m).
        config: the system configuration (filter, controller, rules).
        policy_name: how errors name the policy (default: its file, else its class).
        max_failed_cycles: :meth:`check_failures` raises after this many failed cycles in a row.
    """

    def __init__(self, policy: Policy, target: ArrayLike, boulders: ArrayLike, config: SystemConfig, *,
                 policy_name: str | None = None, max_failed_cycles: int = MAX_FAILED_CYCLES) -> None:
        self.policy = policy
        self.target = np.asarray(target, dtype=np.float64)
        if self.target.shape != (2,) or not np.all(np.isfinite(self.target)):
            raise ValueError(f"target must be two finite numbers (x, y), got {target!r}")
        self.boulders = np.asarray(boulders, dtype=np.float64).reshape(-1, 2)
        if self.boulders.shape[0] == 0 or not np.all(np.isfinite(self.boulders)):
            raise ValueError(f"obstacle positions must be finite and at least one, got {self.boulders.tolist()}")
        if isinstance(max_failed_cycles, bool) or not isinstance(max_failed_cycles, int) or max_failed_cycles < 1:
            raise ValueError(f"max_failed_cycles must be an integer >= 1, got {max_failed_cycles!r}")
        self.config = config
        self.stack = build_stack(config, "F3")
        path = getattr(policy, "path", None)
        self.policy_name = policy_name or (str(path) if path is not None else type(policy).__name__)
        self.max_failed_cycles = max_failed_cycles
        self.failed_cycles = 0
        """Consecutive failed cycles so far (reset by a good one)."""
        self.stale = StalePose(1, config.env.dt_s)

    def reset(self) -> None:
        """Forget the episode's poses and commands (a simulation reset)."""
        self.stale.reset(ONE_ROVER)

    def step(self, x: float, y: float, yaw: float, distance_m: float, direction: tuple[float, float]
             ) -> CycleResult:
        """Decide one cycle from the pose and the obstacle topics; a zero command and an
        ``error`` for non-finite input, a policy that raises or returns a non-finite action, or
        a failing filter (never a NaN on the wheels)."""
        position = np.array([x, y], dtype=np.float64)
        values = (x, y, yaw, distance_m, *direction)
        if not all(math.isfinite(v) for v in values):
            return self._failed(position, yaw, f"non-finite input: pose=({x}, {y}, yaw {yaw}), obstacle distance "
                                               f"{distance_m}, direction {direction}; stopping")
        # Before anything can fail: a failed cycle's pose is still the latest measurement.
        held = self.stale.stale(ONE_ROVER, position[None], np.array([yaw]))
        obs = build_observation(self.policy.observation_names, position[None], np.array([yaw]),
                                self.target[None], np.array([distance_m]), np.asarray(direction)[None])
        try:
            action = np.asarray(self.policy.act(obs), dtype=np.float64).reshape(1, 2)
        except Exception as error:  # noqa: BLE001 - whatever the policy raises, the rover stops
            text = " ".join(str(error).split()) or repr(error)
            return self._failed(position, yaw, f"policy {self.policy_name} failed ({type(error).__name__}: "
                                               f"{text}); stopping")
        if not np.all(np.isfinite(action)):
            return self._failed(position, yaw, f"policy {self.policy_name} returned a non-finite action "
                                               f"{action[0].tolist()}; stopping")
        try:
            decision = self.stack.decide(action, position[None], np.array([yaw]), self.boulders[None],
                                         self.target[None], held)
        except ValueError as error:
            return self._failed(position, yaw, f"policy or filter failed: {error}; stopping")
        linear = float(decision.command.linear_m_s[0])
        angular = float(decision.command.angular_rad_s[0])
        if not (math.isfinite(linear) and math.isfinite(angular)):
            return self._failed(position, yaw, f"non-finite command ({linear}, {angular}); stopping")
        self.failed_cycles = 0
        self.stale.commanded(ONE_ROVER, decision.command)
        assert decision.arrived is not None  # the motion core always decides with a controller
        return CycleResult(linear, angular, decision, position, yaw, bool(decision.arrived[0]), bool(held[0]))

    def _failed(self, position: NDArray[np.float64], yaw: float, error: str) -> CycleResult:
        self.failed_cycles += 1
        self.stale.commanded(ONE_ROVER, STANDING)
        return CycleResult(0.0, 0.0, None, position, yaw, error=error, failed_cycles=self.failed_cycles)

    def check_failures(self, result: CycleResult) -> None:
        """Raise :class:`DecisionFailed` once ``max_failed_cycles`` cycles in a row failed
        (``result``: the latest), naming the last failure (and so the policy)."""
        if result.error is not None and result.failed_cycles >= self.max_failed_cycles:
            raise DecisionFailed(f"{result.failed_cycles} consecutive cycles without a decision "
                                 f"(max_failed_cycles = {self.max_failed_cycles}), the last: "
                                 f"{result.error.removesuffix('; stopping')}; the rover is stopped")
