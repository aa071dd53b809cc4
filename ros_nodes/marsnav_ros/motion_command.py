"""motion_command: pose + closest-obstacle data in; safe velocity commands out (assignment §6).

Each cycle, once it holds a pose and the obstacle data published for that pose, the closed loop's
per-cycle decision (:class:`marsnav.deploy.core.MotionCore`: policy from an exported ``.npz``,
no torch -> CBF safety filter -> heading controller, all from the system configuration in its
parameters) -> ``/rover_blue_cmd_vel`` (geometry_msgs/Twist), and one line of the TXT log
(flushed).

It publishes a zero Twist — DiffDrive would otherwise hold the last command forever —

* on arrival in the target square (and stays stopped),
* on non-finite input (pose, distance, direction) or a failing policy/filter, with an error log,
* on stale input: no fresh pose or obstacle data within ``stale_cycles`` periods (a watchdog on
  the node's clock, i.e. sim time under ``use_sim_time``),
* on shutdown (SIGINT/SIGTERM), before the ROS context goes away.
"""

from __future__ import annotations

import math
import sys

from geometry_msgs.msg import Pose, Twist
from rclpy.clock import JumpThreshold
from rclpy.duration import Duration
from rclpy.node import Node
from std_msgs.msg import Float32

from marsnav.deploy.core import MotionCore, Watchdog, load_deployed_policy, yaw_from_quaternion
from marsnav.deploy.params import (
    MOTION_COMMAND_DEFAULTS,
    TOPICS,
    config_of,
    validate_motion_command,
)
from marsnav.telemetry.log import RoverLogWriter, StepRecord
from marsnav_ros.common import declare_parameters, run

INPUTS = ("pose", "obstacle distance", "obstacle direction")


class MotionCommandNode(Node):
    def __init__(self) -> None:
        super().__init__("motion_command")
        params = declare_parameters(self, MOTION_COMMAND_DEFAULTS)
        validate_motion_command(params)
        config = config_of(params)
        if params["world_file"]:
            from marsnav.sdf import read_scenario

            scenario = read_scenario(params["world_file"])
            target, boulders = scenario.target, scenario.boulders
        else:
            target = list(params["target"])
            flat = list(params["obstacles"])
            boulders = [flat[i:i + 2] for i in range(0, len(flat), 2)]
        policy = load_deployed_policy(params["policy"])
        self.period_s = config.env.dt_s
        self.core = MotionCore(policy, target, boulders, config)
        self.watchdog = Watchdog(self.period_s, params["stale_cycles"])
        self.log = RoverLogWriter(params["log_path"])
        self.cmd_pub = self.create_publisher(Twist, TOPICS["cmd_vel"], 10)
        self.create_subscription(Pose, TOPICS["pose"], self.on_pose, 10)
        self.create_subscription(Float32, TOPICS["distance"], self.on_distance, 10)
        self.create_subscription(Pose, TOPICS["direction"], self.on_direction, 10)
        self.create_timer(self.period_s, self.on_watchdog)
        self.pose: tuple[float, float, float] | None = None
        self.distance: float | None = None
        self.direction: tuple[float, float] | None = None
        # What arrived since the last cycle was commanded. A cycle is one pose and the obstacle
        # data for it, in either order (the detector may answer before our copy of the pose is
        # delivered); the sim or Gazebo sends the next pose only a period later.
        self.pending: set[str] = set()
        self.last_cycle: tuple[float, ...] | None = None
        # The lockstep sim jumps /clock by a whole period, then sends the pose; the two travel on
        # different topics and the pose can be processed first. A cycle found at the previous
        # cycle's instant waits for the clock jump (rather than being logged at a stale time).
        self.create_time_jump_callback()
        self.stale_reason: str | None = None
        self.get_logger().info(
            f"policy {params['policy']}, filter {config.filter.mode}, execution {config.rover.execution}, "
            f"target {list(target)}, log {params['log_path']}")

    # --- inputs -------------------------------------------------------------------------------
    def now_s(self) -> float:
        return self.get_clock().now().nanoseconds / 1e9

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

    def create_time_jump_callback(self) -> None:
        threshold = JumpThreshold(min_forward=Duration(nanoseconds=int(0.25 * self.period_s * 1e9)),
                                  min_backward=None, on_clock_change=False)
        self._jump_handle = self.get_clock().create_jump_callback(
            threshold, post_callback=lambda _jump: self.try_command())

    # --- the cycle ----------------------------------------------------------------------------
    def try_command(self) -> None:
        """Act once per cycle, when a pose and the obstacle data for it are in."""
        if len(self.pending) < len(INPUTS):
            return
        assert self.pose is not None and self.distance is not None and self.direction is not None
        now = self.now_s()
        if self.last_cycle is not None and now <= self.last_cycle[0]:
            if self.pose == self.last_cycle[1:]:
                self.pending.clear()  # the same pose re-sent at the same instant: one cycle
            return  # a new pose before its clock tick: the jump callback retries
        self.pending.clear()
        self.last_cycle = (now, *self.pose)
        self.watchdog.cycle_done(now)
        x, y, yaw = self.pose
        # Non-finite input is caught by the core: zero Twist and an error, never a NaN command.
        command = self.core.step(x, y, yaw, self.distance, self.direction)
        if command.error is not None:
            self.stop(f"t={now:.1f} s: {command.error}")
            return
        d = command.decision
        self.log.write(StepRecord.of_cycle(now, command.position, yaw, d.direction[0], d.velocity[0],
                                           self.direction, self.distance, self.core.target,
                                           command.linear_m_s, command.angular_rad_s, bool(d.intervened[0])))
        self.publish(command.linear_m_s, command.angular_rad_s)
        if self.stale_reason is not None:
            self.get_logger().info("fresh input again: resuming")
            self.stale_reason = None
        if command.arrived:
            self.get_logger().info(f"target reached at t={now:.1f} s: stopped", once=True)

    def on_watchdog(self) -> None:
        age = self.watchdog.stale(self.now_s())
        if age is None:
            return
        missing = [name for name in INPUTS if name not in self.pending] or list(INPUTS)
        reason = f"no fresh {', '.join(missing)}"
        if reason != self.stale_reason:
            self.get_logger().error(f"stale input: {reason} for {age:.1f} s "
                                    f"(limit {self.watchdog.limit_s:.1f} s); stopping the rover")
        self.stale_reason = reason
        self.publish(0.0, 0.0)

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
        self.get_logger().info(f"shutting down (signal {signum}): zero Twist sent, "
                               f"{self.log.count} cycles logged to {self.log.path}")
        self.log.close()


def main(args: list[str] | None = None) -> None:
    sys.exit(run("motion_command", MotionCommandNode, args))


if __name__ == "__main__":
    main()
