"""The logic of the ROS nodes, without ROS (the nodes are thin shells over this).

* :class:`ObstacleDetector`: rover position -> distance to the closest boulder edge and the unit
  direction to its centre (``obstacle_detector`` node).
* :class:`MotionCore`: pose + obstacle data -> the closed loop's per-cycle decision
  (:meth:`marsnav.loop.stack.ControlStack.decide`: policy, safety filter, heading controller)
  -> ``(linear, angular)`` (``motion_command`` node), holding the rover on a stale pose as the
  loop does (:mod:`marsnav.loop.stale_pose`); it counts the consecutive cycles that
  failed (a policy returning NaN or raising, a failing filter, non-finite input), after
  ``max_failed_cycles`` of which the node ends the run with a fault (:class:`DecisionFailed`).
* :class:`Watchdog`: when input is too old to act on (``motion_command``'s stale input).
* :class:`StaleRows`: which control cycles were missed, so that the log flags them as rows.
* :class:`CommandWatchdog`: when the velocity command is too old, the independent safety stop
  (``command_watchdog`` node, the analogue of Nav2 collision_monitor's ``source_timeout``).
* :func:`checked_scenario`: the scenario of a world file, once the world matches the
  configuration the filter was built for.

Everything here is deterministic and unit-testable; the nodes add topics, parameters and time.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import ArrayLike, NDArray

from marsnav.compose.factory import build_stack
from marsnav.controllers.nominal import StraightLinePolicy
from marsnav.env import rules
from marsnav.env.observation import build_observation
from marsnav.env.scenario import Scenario
from marsnav.interfaces import Command, Policy
from marsnav.loop.stack import Decision
from marsnav.loop.stale_pose import StalePose
from marsnav.policy.loading import load_npz
from marsnav.sdf.check import check_scenario, check_world
from marsnav.sdf.reader import read_world
from marsnav.system.config import SystemConfig

STRAIGHT_LINE = "straight_line"
"""The ``policy`` parameter value of the classical baseline (no model file)."""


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

    def __init__(self, boulders: ArrayLike, boulder_radius_m: float) -> None:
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


MAX_FAILED_CYCLES = 3
"""Consecutive failed cycles (no decision: a policy that returns NaN/inf or raises, a failing
filter, non-finite obstacle data) after which ``motion_command`` ends the run with a fault (its
``max_failed_cycles`` parameter). Each failed cycle commands zero, so the rover stands while they
are counted; one bad cycle is survived (an input glitch), a policy broken for good ends the run in
seconds instead of standing until the episode's time limit."""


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


class Watchdog:
    """Stale-input detection: stale when no control cycle completed within ``stale_cycles``
    periods (a cycle completes when a pose and its obstacle data are in, so a silent pose
    source and a silent obstacle detector look alike here; the node names which one).

    Times are the node's clock (sim time under ``use_sim_time``). At a cycle boundary the last
    cycle is about one period old; ``stale_cycles`` periods without one means that many missed
    cycles. The half-period slack absorbs transport jitter around the boundary.
    """

    def __init__(self, period_s: float, stale_cycles: int) -> None:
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


class StaleRows:
    """The control cycles a node missed, as instants to log as flagged rows (never a gap).

    Rows sit one period apart from the last row; an instant is missed once half a period has
    passed after it without a cycle (its pose is overdue), so the instants come out the same
    whether they are found by a timer or by the next cycle, in any order.
    """

    def __init__(self, period_s: float) -> None:
        self.period_s = period_s
        self.last_row_s: float | None = None

    def missed(self, now_s: float) -> list[float]:
        """Instants up to ``now_s`` that no row covers (each returned once)."""
        if self.last_row_s is None:
            return []  # nothing was commanded yet: nothing is missing
        instants = []
        while now_s >= self.last_row_s + 1.5 * self.period_s - 1e-9:
            self.last_row_s = round(self.last_row_s + self.period_s, 9)
            instants.append(self.last_row_s)
        return instants

    def row(self, time_s: float) -> None:
        """A cycle's row was written at ``time_s``."""
        self.last_row_s = time_s


ZERO_REPEAT_S = 0.1
"""While the command stays stale the watchdog repeats its zero Twist this often (s, sim time): a
lost stop (best-effort transport, a bridge restart) is made good within 0.1 s."""


class CommandWatchdog:
    """The safety stage independent of the controller: stale when no fresh velocity command
    arrived within ``period_s + grace_s`` (sim time); a zero Twist is due once that verdict has
    held for ``delivery_s`` of wall time, and again every :data:`ZERO_REPEAT_S` while it stays
    stale. Before the first command nothing is due (the rover has never moved). A clock that goes
    backwards (a simulation reset) starts afresh.

    Why a wall-time confirmation: the clock and the commands reach the watchdog on different
    topics from different publishers, so a clock can arrive before a command published earlier.
    Under lockstep the clock jumps a period as soon as the sim has the cycle's command; read
    before the watchdog has that same command, it would make a fresh controller look stale.
    Anything published before the clock reading has arrived within ``delivery_s`` (the machine's
    delivery bound), so a verdict that survives it is about a silent controller.
    """

    def __init__(self, period_s: float, grace_s: float, delivery_s: float) -> None:
        if not (period_s > 0 and 0 <= grace_s < period_s):
            raise ValueError(f"command watchdog: need period > 0 and 0 <= grace < period, got {period_s}, {grace_s}")
        if not 0 <= delivery_s < period_s:
            raise ValueError(f"command watchdog: need 0 <= delivery < period, got {delivery_s}")
        self.limit_s = period_s + grace_s
        self.delivery_s = delivery_s
        self.last_fresh_s: float | None = None
        self.last_zero_s: float | None = None
        self.stale_since_wall_s: float | None = None
        self.stops = 0

    def fresh(self, now_s: float) -> None:
        """A command from the controller arrived at ``now_s``."""
        self.last_fresh_s, self.last_zero_s, self.stale_since_wall_s = now_s, None, None

    def stale_for(self, now_s: float) -> float | None:
        """Seconds since the last fresh command when that is at least the limit, else None."""
        if self.last_fresh_s is None:
            return None
        if now_s < self.last_fresh_s:  # the clock went back: a reset, nothing is stale
            self.last_fresh_s = self.last_zero_s = self.stale_since_wall_s = None
            return None
        age = now_s - self.last_fresh_s
        return age if age >= self.limit_s - 1e-9 else None

    def zero_due(self, now_s: float, wall_s: float) -> bool:
        """Whether to publish a zero Twist at sim time ``now_s``, wall time ``wall_s`` (both s;
        recorded as published)."""
        if self.stale_for(now_s) is None:
            self.stale_since_wall_s = None
            return False
        if self.stale_since_wall_s is None:
            self.stale_since_wall_s = wall_s
        if self.last_zero_s is None and wall_s - self.stale_since_wall_s < self.delivery_s - 1e-9:
            return False
        if self.last_zero_s is not None and now_s - self.last_zero_s < ZERO_REPEAT_S - 1e-9:
            return False
        if self.last_zero_s is None:
            self.stops += 1
        self.last_zero_s = now_s
        return True


def checked_scenario(world_file: str, config: SystemConfig) -> Scenario:
    """The scenario of ``world_file`` (start, target, boulders), once the world matches
    ``config``: boulder radii, DiffDrive limits and pose rate, placement rules
    (:func:`marsnav.sdf.check.check_world`; :class:`marsnav.sdf.SdfError` names the element)."""
    return check_world(read_world(world_file), config)


def scenario_of(world_file: str, scenario_json: str, config: SystemConfig) -> Scenario:
    """The scenario of a run: ``world_file``'s (:func:`checked_scenario`), else the one in the
    JSON file ``scenario_json`` (:meth:`Scenario.to_dict`'s form), checked against ``config``'s
    placement rules and filter (:func:`marsnav.sdf.check.check_scenario`)."""
    if world_file:
        return checked_scenario(world_file, config)
    path = Path(scenario_json)
    if not scenario_json or not path.is_file():
        raise FileNotFoundError(f"scenario file not found: {scenario_json or '(none given)'}")
    scenario = Scenario.from_dict(json.loads(path.read_text(encoding="utf-8")))
    check_scenario(scenario, config, str(path))
    return scenario


def load_deployed_policy(spec: str) -> Policy:
    """``straight_line`` (the classical baseline) or the path of an exported ``.npz`` policy
    (weights loaded without pickle, SHA-256 checked against its metadata)."""
    if spec == STRAIGHT_LINE:
        return StraightLinePolicy()
    path = Path(spec)
    if path.suffix != ".npz":
        # The deployed path never unpickles (an SB3 .zip can run code on load).
        raise ValueError(f"policy {path}: the deployed rover loads only exported .npz policies; "
                         "convert it with `marsnav export`")
    return load_npz(path)
