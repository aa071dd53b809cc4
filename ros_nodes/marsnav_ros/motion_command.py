"""motion_command: pose + closest-obstacle data in; safe velocity commands out (assignment §6).

Each cycle, once it holds a pose and the obstacle data published for that pose, the closed loop's
per-cycle decision (:class:`marsnav.deploy.motion.MotionCore`: policy from an exported ``.npz``,
no torch -> CBF safety filter -> heading controller, all from the system configuration in its
parameters) -> ``/rover_blue_cmd_vel`` (geometry_msgs/Twist), and one line of the TXT log
(flushed). It acts once per pose, whatever the rate of ``/clock`` (read on demand, see
:class:`marsnav_ros.common.PolledClock`). The target and the boulders come from the world file,
checked against the configuration at start-up (a world the filter does not match is refused by
name, exit status 2).

It publishes a zero Twist — DiffDrive would otherwise hold the last command forever —

* on arrival in the target square (and stays stopped),
* on non-finite input (pose, distance, direction) or a failing policy/filter (an exception, a
  NaN or infinite action), with an error log; such a cycle is a flagged row of the log (its pose
  and obstacle data, no decision, zero command) after a ``#`` line saying what failed, and after
  ``max_failed_cycles`` (3) failed cycles in a row the node ends with a fault naming the last
  failure (and so the policy): exit status 1, the zero Twist of ``finally``,
* when the clock jumps backwards (a simulation reset): its state is cleared as well,
* on a stale pose: the previous measurement again after the rover was told to move (a dropped
  pose), a logged cycle whose command is zero (:mod:`marsnav.loop.stale_pose`, as every
  fidelity's loop does),
* on shutdown (SIGINT/SIGTERM) and after any exception (``finally``), before the context goes.

On stale input (no fresh pose or obstacle data within ``stale_cycles`` periods, on the node's
clock) it says so once and commands nothing: the ``command_watchdog`` node, and the sim's own
stale-command rule, stop the rover within one period plus their grace. Every missed cycle is a
row of the log flagged ``stale`` (:class:`marsnav.deploy.watchdogs.StaleRows`), never a gap.

Test-only: the environment variable ``MARSNAV_FAULT_AFTER_CYCLES=N`` raises an exception inside
the cycle after ``N`` cycles (the fault path: zero Twist in ``finally``, exit status 1).
"""

from __future__ import annotations

import math
import os
import sys

from geometry_msgs.msg import Pose, Twist
from rclpy.clock import JumpThreshold, TimeJump
from rclpy.duration import Duration
from rclpy.node import Node
from std_msgs.msg import Float32

from marsnav.deploy.motion import CycleResult, MotionCore
from marsnav.deploy.params import (
    MOTION_COMMAND_DEFAULTS,
    TOPICS,
    config_of,
    validate_motion_command,
)
from marsnav.deploy.policy import load_deployed_policy
from marsnav.deploy.quaternion import yaw_from_quaternion
from marsnav.deploy.scenario import checked_scenario
from marsnav.deploy.watchdogs import StaleRows, Watchdog
from marsnav.policy.loading import require_trusted_policy
from marsnav.policy.signing import configured_keys, split_key_list
from marsnav.system.safety_settings import parameter_config, unfiltered_warning
from marsnav.telemetry.log import RoverLogWriter, StepRecord
from marsnav_ros.common import PolledClock, declare_parameters, run

INPUTS = ("pose", "obstacle distance", "obstacle direction")
FAULT_ENV = "MARSNAV_FAULT_AFTER_CYCLES"
"""Test-only: raise inside the control cycle after this many cycles."""
POLL_PERIOD_S = 0.05
"""Wall seconds between timed reads of /clock, after each of which the node checks its input for
staleness and retries a cycle whose clock tick came after its pose."""


class InjectedFault(RuntimeError):
    """The test-only fault of ``MARSNAV_FAULT_AFTER_CYCLES``."""


def fault_after_cycles() -> int | None:
    """``MARSNAV_FAULT_AFTER_CYCLES`` as a cycle count (unset or empty: no fault)."""
    text = os.environ.get(FAULT_ENV, "")
    if not text:
        return None
    if not text.isdigit():
        raise ValueError(f"{FAULT_ENV} must be a number of cycles, got {text!r}")
    return int(text)


class MotionCommandNode(Node):
    def __init__(self) -> None:
        super().__init__("motion_command")
        params = declare_parameters(self, MOTION_COMMAND_DEFAULTS)
        validate_motion_command(params)
        policy = load_deployed_policy(params["policy"])
        keys = configured_keys(split_key_list(params["trusted_keys"]))  # and MARSNAV_TRUSTED_KEYS
        require_trusted_policy(policy, keys, params["policy"])
        # The parameters' filter, margins and limits, which the policy's may only tighten.
        config = parameter_config(config_of(params), getattr(policy, "config", None), params["policy"])
        if params["world_file"]:
            scenario = checked_scenario(params["world_file"], config)
            target, boulders = scenario.target, scenario.boulders
        else:
            target = list(params["target"])
            flat = list(params["obstacles"])
            boulders = [flat[i:i + 2] for i in range(0, len(flat), 2)]
        self.fail_after = fault_after_cycles()
        self.period_s = config.env.dt_s
        self.stale_cycles = params["stale_cycles"]
        self.core = MotionCore(policy, target, boulders, config, policy_name=params["policy"],
                               max_failed_cycles=params["max_failed_cycles"])
        self.log = RoverLogWriter(params["log_path"])
        self.cmd_pub = self.create_publisher(Twist, TOPICS["cmd_vel"], 10)
        self.create_subscription(Pose, TOPICS["pose"], self.on_pose, 10)
        self.create_subscription(Float32, TOPICS["distance"], self.on_distance, 10)
        self.create_subscription(Pose, TOPICS["direction"], self.on_direction, 10)
        self.clock = PolledClock(self, POLL_PERIOD_S, on_poll=self.after_poll)
        self.reset_state()
        self.jumped_back_s: float | None = None
        self.retry = False
        # The lockstep sim jumps /clock by a whole period, then sends the pose; the two travel on
        # different topics and the pose can be processed first. A cycle found at the previous
        # cycle's instant waits for the clock jump (rather than being logged at a stale time).
        # A jump backwards is a simulation reset.
        threshold = JumpThreshold(min_forward=Duration(nanoseconds=int(0.25 * self.period_s * 1e9)),
                                  min_backward=Duration(nanoseconds=-int(0.25 * self.period_s * 1e9)),
                                  on_clock_change=False)
        self._jump_handle = self.get_clock().create_jump_callback(threshold, post_callback=self.on_jump)
        self.get_logger().info(
            f"policy {params['policy']}, filter {config.filter.mode}, execution {config.rover.execution}, "
            f"target {[float(v) for v in target]}, log {params['log_path']}")
        warning = unfiltered_warning("motion_command", config, "parameter filter.mode none")
        if warning:
            self.get_logger().warning(warning)

    def reset_state(self) -> None:
        """Forget every input and cycle (start-up, and a clock that went backwards)."""
        self.core.reset()
        self.pose: tuple[float, float, float] | None = None
        self.distance: float | None = None
        self.direction: tuple[float, float] | None = None
        # What arrived since the last cycle was commanded. A cycle is one pose and the obstacle
        # data for it, in either order (the detector may answer before our copy of the pose is
        # delivered); the sim or Gazebo sends the next pose only a period later.
        self.pending: set[str] = set()
        self.last_cycle: tuple[float, ...] | None = None
        self.last_obstacle: tuple[tuple[float, float], float] | None = None
        self.watchdog = Watchdog(self.period_s, self.stale_cycles)
        self.rows = StaleRows(self.period_s)
        self.stale_reason: str | None = None
        self.cycles = 0

    # --- inputs -------------------------------------------------------------------------------
    def now_s(self) -> float:
        """The node's time, freshly polled; a reset seen by the poll is handled first."""
        now = self.clock.now_s()
        if self.jumped_back_s is not None:
            delta, self.jumped_back_s = self.jumped_back_s, None
            self.on_reset(delta, now)
        return now

    def after_poll(self) -> None:
        self.now_s()
        if self.retry:
            self.retry = False
            self.try_command()
        self.on_watchdog()

    def on_pose(self, msg: Pose) -> None:
        q = msg.orientation
        yaw = yaw_from_quaternion(q.x, q.y, q.z, q.w)
        pose = (msg.position.x, msg.position.y, yaw)
        if not all(math.isfinite(v) for v in pose):
            # Never a cycle: the detector publishes nothing for it either. Stop at once.
            self.stop(f"non-finite pose (x, y, yaw) = {pose}: stopping the rover")
            return
        self.pose = pose
        self.arrived("pose")

    def on_distance(self, msg: Float32) -> None:
        self.distance = float(msg.data)
        self.arrived("obstacle distance")

    def on_direction(self, msg: Pose) -> None:
        self.direction = (msg.position.x, msg.position.y)
        self.arrived("obstacle direction")

    def arrived(self, name: str) -> None:
        self.pending.add(name)
        self.try_command()

    def on_jump(self, jump: TimeJump) -> None:
        # Called from inside rcl while the clock is set: only note it, act after the poll.
        if jump.delta.nanoseconds < 0:
            self.jumped_back_s = jump.delta.nanoseconds / 1e9
        else:
            self.retry = True

    def on_reset(self, delta_s: float, now: float) -> None:
        self.reset_state()
        self.publish(0.0, 0.0)
        self.log.note(f"clock reset: jumped back {-delta_s:.3f} s to t={now:.3f} s; state cleared, rover stopped")
        self.get_logger().warning(f"clock jumped back {-delta_s:.1f} s to t={now:.1f} s (a simulation reset): "
                                  "state cleared, rover stopped")

    # --- the cycle ----------------------------------------------------------------------------
    def try_command(self) -> None:
        """Act once per cycle, when a pose and the obstacle data for it are in."""
        if len(self.pending) < len(INPUTS):
            return
        assert self.pose is not None and self.distance is not None and self.direction is not None
        now = self.now_s()
        if len(self.pending) < len(INPUTS):
            return  # a reset while polling cleared them
        if not self.clock.started:
            self.retry = True  # no /clock yet, so no time to act at: the next poll tries again
            return
        if self.last_cycle is not None and now <= self.last_cycle[0]:
            # A pose before its clock tick: the jump callback retries. The same pose as the last
            # cycle's is no exception: a rover standing still sends it again a period later, a
            # cycle of its own (taking it for a re-send at the same instant dropped that cycle
            # whenever the pose came before the tick). Nobody re-sends a pose: the sim sends
            # each once, as Gazebo's PosePublisher does.
            return
        self.write_stale_rows(now)
        self.pending.clear()
        self.last_cycle = (now, *self.pose)
        self.last_obstacle = (self.direction, self.distance)
        self.watchdog.cycle_done(now)
        self.cycles += 1
        if self.fail_after is not None and self.cycles > self.fail_after:
            raise InjectedFault(f"injected fault in cycle {self.cycles} ({FAULT_ENV}={self.fail_after})")
        x, y, yaw = self.pose
        # Non-finite input is caught by the core: zero Twist and an error, never a NaN command.
        command = self.core.step(x, y, yaw, self.distance, self.direction)
        if command.error is not None:
            self.failed_cycle(now, command)
            return
        d = command.decision
        self.log.write(StepRecord.of_cycle(now, command.position, yaw, d.direction[0], d.velocity[0],
                                           self.direction, self.distance, self.core.target,
                                           command.linear_m_s, command.angular_rad_s, bool(d.intervened[0])))
        self.rows.row(now)
        self.publish(command.linear_m_s, command.angular_rad_s)
        if self.stale_reason is not None:
            self.get_logger().info(f"t={now:.1f} s: fresh input again: resuming")
            self.stale_reason = None
        if command.held:
            self.get_logger().warning(f"t={now:.1f} s: the pose is the previous one again after a motion (a "
                                      "dropped measurement): holding the rover for this cycle")
        if command.arrived:
            self.get_logger().info(f"target reached at t={now:.1f} s: stopped", once=True)

    def failed_cycle(self, now: float, command: CycleResult) -> None:
        """A cycle without a decision: zero Twist, a note and a flagged row in the log, and the
        end of the run once ``max_failed_cycles`` failed in a row (:class:`DecisionFailed`)."""
        self.stop(f"t={now:.1f} s: {command.error} (failed cycle {command.failed_cycles} of at most "
                  f"{self.core.max_failed_cycles} in a row)")
        self.log.note(f"t={now:.3f} s: no decision: {command.error}")
        assert self.direction is not None and self.distance is not None
        self.log.write(StepRecord.of_stale(now, command.position, command.yaw_rad, self.direction, self.distance,
                                           self.core.target))
        self.rows.row(now)
        self.core.check_failures(command)

    def write_stale_rows(self, now: float) -> None:
        """A flagged row for every cycle missed before ``now`` (last known pose and obstacle data)."""
        for instant in self.rows.missed(now):
            assert self.last_cycle is not None and self.last_obstacle is not None  # rows follow a cycle
            _, x, y, yaw = self.last_cycle
            direction, distance = self.last_obstacle
            self.log.write(StepRecord.of_stale(instant, (x, y), yaw, direction, distance, self.core.target))

    def on_watchdog(self) -> None:
        now = self.now_s()
        age = self.watchdog.stale(now)
        if age is None:
            return
        self.write_stale_rows(now)
        missing = [name for name in INPUTS if name not in self.pending] or list(INPUTS)
        reason = f"no fresh {', '.join(missing)}"
        if reason != self.stale_reason:
            self.get_logger().error(f"t={now:.1f} s: stale input: {reason} for {age:.1f} s (limit "
                                    f"{self.watchdog.limit_s:.1f} s); commanding nothing, the command "
                                    "watchdog stops the rover")
        self.stale_reason = reason

    # --- output -------------------------------------------------------------------------------
    def publish(self, linear: float, angular: float) -> None:
        msg = Twist()
        msg.linear.x = float(linear)
        msg.angular.z = float(angular)
        self.cmd_pub.publish(msg)

    def stop(self, reason: str) -> None:
        self.get_logger().error(reason)
        self.publish(0.0, 0.0)

    def on_shutdown(self, signum: int | None) -> None:
        """Zero Twist before the context goes: DiffDrive would hold the last command forever."""
        self.publish(0.0, 0.0)
        # Reliable QoS: wait (bounded) until every subscriber acknowledged the stop.
        self.cmd_pub.wait_for_all_acked(Duration(seconds=1.0))
        why = f"signal {signum}" if signum is not None else "after an error"
        self.get_logger().info(f"shutting down ({why}): zero Twist sent, {self.log.count} rows logged to "
                               f"{self.log.path}")
        self.log.close()


def main(args: list[str] | None = None) -> None:
    sys.exit(run("motion_command", MotionCommandNode, args))


if __name__ == "__main__":
    main()
