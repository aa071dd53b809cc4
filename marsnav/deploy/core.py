"""The logic of the ROS nodes, without ROS (DESIGN.md §6: nodes are thin shells over this).

* :class:`ObstacleDetector`: rover position -> distance to the closest boulder edge and the unit
  direction to its centre (``obstacle_detector`` node).
* :class:`MotionCore`: pose + obstacle data -> policy -> safety filter -> heading controller ->
  ``(linear, angular)`` and the log record of the cycle (``motion_command`` node).
* :class:`Freshness`: when input is too old to act on (the stale-input stop).

Everything here is deterministic and unit-testable; the nodes add topics, parameters and time.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np
from numpy.typing import ArrayLike, NDArray

from marsnav.controllers.heading import HeadingController
from marsnav.env import rules
from marsnav.telemetry.log import StepRecord


class Policy(Protocol):
    def act(self, obs: NDArray[np.float32]) -> NDArray[np.floating]: ...


class VelocityFilter(Protocol):
    def filter(self, position: NDArray[np.float64], boulders: NDArray[np.float64],
               w_nom: NDArray[np.float64]) -> NDArray[np.float64]: ...


def yaw_from_quaternion(x: float, y: float, z: float, w: float) -> float:
    """Yaw (rotation about +z) of a unit quaternion, in ``(-π, π]``."""
    return math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


def quaternion_from_yaw(yaw: float) -> tuple[float, float, float, float]:
    """``(x, y, z, w)`` of a pure rotation by ``yaw`` about +z."""
    return 0.0, 0.0, math.sin(yaw / 2.0), math.cos(yaw / 2.0)


@dataclass(frozen=True)
class ObstacleReading:
    distance_m: float
    """Distance from the reference point to the closest boulder's edge."""
    direction: tuple[float, float]
    """Unit vector from the reference point to that boulder's centre."""

    @property
    def yaw_rad(self) -> float:
        return math.atan2(self.direction[1], self.direction[0])


class ObstacleDetector:
    """The simulated 360° LiDAR of the assignment: the nearest boulder from known positions."""

    def __init__(self, boulders: ArrayLike, boulder_radius_m: float = 1.0) -> None:
        self.boulders = np.asarray(boulders, dtype=np.float64).reshape(-1, 2)
        if self.boulders.shape[0] == 0:
            raise ValueError("obstacle_detector needs at least one obstacle")
        if not np.all(np.isfinite(self.boulders)):
            raise ValueError(f"obstacle positions must be finite, got {self.boulders.tolist()}")
        if not (math.isfinite(boulder_radius_m) and boulder_radius_m >= 0):
            raise ValueError(f"boulder_radius_m must be finite and >= 0, got {boulder_radius_m}")
        self.boulder_radius_m = float(boulder_radius_m)

    def detect(self, x: float, y: float) -> ObstacleReading:
        """Raises ``ValueError`` for a non-finite position (nothing is published then)."""
        if not (math.isfinite(x) and math.isfinite(y)):
            raise ValueError(f"rover position must be finite, got ({x}, {y})")
        distance, direction = rules.nearest_obstacle(np.array([x, y]), self.boulders, self.boulder_radius_m)
        return ObstacleReading(float(distance), (float(direction[0]), float(direction[1])))


@dataclass(frozen=True)
class Command:
    linear_m_s: float
    angular_rad_s: float
    record: StepRecord | None
    """The log line of this cycle (``None`` when the input was invalid)."""
    arrived: bool = False
    error: str | None = None
    """Why the rover was stopped (invalid input), for the node's error log."""


STOP = (0.0, 0.0)


class MotionCore:
    """One control cycle of ``motion_command`` (DESIGN.md §4).

    The policy sees the obstacle topics, as the assignment's graph says. The safety filter
    guards every known boulder (``boulders``: from the world file or the ``obstacles``
    parameter — the assignment fixes them in advance), because its proof of forward invariance
    holds for the full constraint set. Without known boulders it falls back to the nearest one
    reconstructed from the topics (``centre = x + (d + r)·u``); that is still safe while
    boulders lie more than ``2·(R + v·Δt)`` apart (the rover cannot reach a second guarded disk
    of radius ``R`` in one step while it is nearer the first), which the 6.8 m placement rule
    gives for ``R`` up to 2.9 m, but it is not the filter the campaigns verified.
    """

    def __init__(self, policy: Policy, target: ArrayLike, controller: HeadingController,
                 safety_filter: VelocityFilter | None = None, speed_m_s: float = 0.5,
                 boulder_radius_m: float = 1.0, target_half_size_m: float = 1.0,
                 boulders: ArrayLike | None = None) -> None:
        self.policy = policy
        self.target = np.asarray(target, dtype=np.float64)
        if self.target.shape != (2,) or not np.all(np.isfinite(self.target)):
            raise ValueError(f"target must be two finite numbers (x, y), got {target!r}")
        self.controller = controller
        self.safety_filter = safety_filter
        self.speed_m_s = float(speed_m_s)
        self.boulder_radius_m = float(boulder_radius_m)
        self.target_half_size_m = float(target_half_size_m)
        self.boulders = None if boulders is None else np.asarray(boulders, dtype=np.float64).reshape(-1, 2)
        if self.boulders is not None and not np.all(np.isfinite(self.boulders)):
            raise ValueError(f"obstacle positions must be finite, got {self.boulders.tolist()}")
        self.arrived = False

    def step(self, time_s: float, x: float, y: float, yaw: float, distance_m: float,
             direction: tuple[float, float]) -> Command:
        values = (time_s, x, y, yaw, distance_m, *direction)
        if not all(math.isfinite(v) for v in values):
            return Command(*STOP, None, self.arrived,
                           error=f"non-finite input at t={time_s}: pose=({x}, {y}, yaw {yaw}), "
                                 f"obstacle distance {distance_m}, direction {direction}; stopping")
        position = np.array([x, y])
        target_distance = float(np.hypot(*(self.target - position)))
        obs = np.array([x, y, *self.target, distance_m, *direction], dtype=np.float32)
        try:
            raw = np.asarray(self.policy.act(obs), dtype=np.float64).reshape(2)
            u = rules.unit_direction(raw, name="policy output")
        except ValueError as error:
            return Command(*STOP, None, self.arrived, error=f"policy failed at t={time_s}: {error}; stopping")
        nominal = self.speed_m_s * u
        velocity = nominal
        if self.safety_filter is not None:
            boulders = self.boulders
            if boulders is None:
                boulders = (position + (distance_m + self.boulder_radius_m)
                            * np.asarray(direction, dtype=np.float64))[None, :]
            velocity = np.asarray(self.safety_filter.filter(position, boulders, nominal),
                                  dtype=np.float64).reshape(2)
            if not np.all(np.isfinite(velocity)):
                return Command(*STOP, None, self.arrived,
                               error=f"safety filter returned {velocity.tolist()} at t={time_s}; stopping")
        active = bool(np.any(velocity != nominal))
        inside = bool(rules.in_target(position, self.target, self.target_half_size_m))
        # Once in the target the rover stays stopped: the episode is over (assignment §6 step 5).
        self.arrived = self.arrived or inside
        if self.arrived:
            linear, angular = STOP
        else:
            try:
                linear, angular = self.controller.command(yaw, velocity)
            except ValueError as error:
                return Command(*STOP, None, self.arrived, error=f"heading controller: {error}")
        record = StepRecord(
            time_s=float(time_s), x_m=float(x), y_m=float(y), yaw_rad=float(yaw),
            policy_dx=float(u[0]), policy_dy=float(u[1]),
            filtered_vx_m_s=float(velocity[0]), filtered_vy_m_s=float(velocity[1]),
            obstacle_dx=float(direction[0]), obstacle_dy=float(direction[1]),
            obstacle_distance_m=float(distance_m), target_distance_m=target_distance,
            linear_m_s=float(linear), angular_rad_s=float(angular), filter_active=float(active),
        )
        return Command(float(linear), float(angular), record, self.arrived)


class Watchdog:
    """Stale-input detection: stale when no control cycle completed within ``stale_cycles``
    periods (a cycle completes when a pose and its obstacle data are in, so a silent pose
    source and a silent obstacle detector look alike here; the node names which one).

    Times are the node's clock (sim time under ``use_sim_time``). At a cycle boundary the last
    cycle is about one period old; ``stale_cycles`` periods without one means that many missed
    cycles. The half-period slack absorbs transport jitter around the boundary.
    """

    def __init__(self, period_s: float, stale_cycles: int = 2) -> None:
        self.limit_s = (stale_cycles - 0.5) * period_s
        self.last_cycle_s: float | None = None

    def cycle_done(self, now_s: float) -> None:
        self.last_cycle_s = now_s

    def stale(self, now_s: float) -> float | None:
        """Seconds since the last cycle when that is too long, else ``None`` (also before the
        first cycle: nothing was commanded yet, the rover stands still)."""
        if self.last_cycle_s is None:
            return None
        age = now_s - self.last_cycle_s
        return age if age > self.limit_s else None


def policy_from_spec(spec: str) -> tuple[Policy, dict[str, Any]]:
    """``straight_line`` (the classical baseline) or the path of an exported ``.npz`` policy
    (weights loaded without pickle, SHA-256 checked against its metadata)."""
    if spec == "straight_line":
        from marsnav.controllers.nominal import StraightLinePolicy

        return StraightLinePolicy(), dict(StraightLinePolicy.metadata)
    from pathlib import Path

    path = Path(spec)
    if path.suffix != ".npz":
        # DESIGN.md §10: the deployed path never unpickles (an SB3 .zip can run code on load).
        raise ValueError(f"policy {path}: the deployed rover loads only exported .npz policies; "
                         "convert it with `marsnav export`")
    if not path.is_file():
        raise FileNotFoundError(f"policy model file not found: {path}")
    from marsnav.policy.loading import load_npz

    policy = load_npz(path)
    return policy, dict(getattr(policy, "metadata", {}) or {})


def build_filter(mode: str, policy_metadata: dict[str, Any], gamma: float = 0.0,
                 speed_m_s: float = 0.5, dt_s: float = 1.0) -> VelocityFilter | None:
    """The safety filter of the deployed rover.

    ``deployment``: :func:`marsnav.safety.deployment_filter` (guards the footprint plus the
    heading and pose error margins, DESIGN.md §3); ``policy``: the filter the policy was trained
    with (its metadata's ``filter`` kwargs); ``none``: no filter (a baseline, never the default).
    ``gamma`` > 0 overrides the filter's decay rate.
    """
    if mode == "none":
        return None
    from marsnav import safety

    if mode == "deployment":
        return safety.deployment_filter(speed_m_s=speed_m_s, dt_s=dt_s,
                                        gamma=gamma if gamma else safety.DEFAULT_GAMMA)
    if mode == "policy":
        kwargs = policy_metadata.get("filter")
        if not kwargs:
            raise ValueError("filter 'policy' needs a policy whose metadata names its training filter; "
                             "this one has none (use filter 'deployment')")
        kwargs = dict(kwargs)
        kwargs.update(speed_m_s=speed_m_s, dt_s=dt_s)
        if gamma:
            kwargs["gamma"] = gamma
        return safety.CBFFilter(**kwargs)
    raise ValueError(f"unknown filter mode {mode!r} (deployment, policy, none)")
