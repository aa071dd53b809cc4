"""command_watchdog: the safety stage independent of the controller.

Subscribes ``/rover_blue_cmd_vel`` (geometry_msgs/Twist, the controller's commands) and publishes
a zero Twist on ``/rover_blue_cmd_vel_stop`` when no fresh command arrived within one control
period plus a grace (``env.dt_s + command_grace_s``, 1.2 s with the defaults, on the node's
clock: sim time under ``use_sim_time``), confirmed over
:data:`marsnav.deploy.params.COMMAND_DELIVERY_WALL_S` of wall time (a command published before a
clock message can arrive after it), and again every 0.1 s while no fresh command comes: the
analogue of Nav2 collision_monitor's ``source_timeout`` and ``stop_pub_timeout``. DiffDrive holds
the last command forever, so a controller that hangs (SIGSTOP), dies (SIGKILL) or stops
commanding would otherwise leave the rover driving. The stop topic reaches the wheels beside the
controller's (the Gazebo bridge maps both onto DiffDrive's Gazebo topic; the sim node subscribes
both); being a topic of its own, the watchdog never takes its own zeros for fresh commands, and
nothing needs to know who published a message (Jazzy's message info does not say).

**One controller per rover.** Every check it also looks at who publishes on the two command
topics (:mod:`marsnav.deploy.graph_guard`): a publisher on ``/rover_blue_cmd_vel`` that is not
one of ``cmd_vel_publishers`` (default ``motion_command``), or on ``/rover_blue_cmd_vel_stop``
that is not one of ``stop_publishers`` (default ``command_watchdog``), is a fault: it publishes a
zero Twist (waiting for its subscribers to acknowledge it), names the publisher (node and
namespace) and exits with status 1. (In a Gazebo setup the bridge only subscribes both topics,
``ROS_TO_GZ``, so it is no publisher there.)

Every 10 ms of wall time (a plain loop: the node has no callbacks, so no executor) it reads
``/clock`` (:class:`marsnav_ros.common.PolledClock`), then takes the commands that arrived, then
decides (:class:`marsnav.deploy.watchdogs.CommandWatchdog`): in that order, so that a command the
middleware delivered before the clock it judges by is never judged stale, whether the watchdog
was scheduled late or the clock moved on between the two (under lockstep the clock jumps a period
at a time, as soon as the sim has the command: read after taking, the clock could be a period
ahead of the commands taken).

Parameters: the system configuration (for ``env.dt_s``), ``use_sim_time``,
``command_grace_s`` (s, default :data:`marsnav.deploy.params.COMMAND_GRACE_S`; >= 0 and below one
period), ``cmd_vel_publishers`` and ``stop_publishers`` (node names).
"""

from __future__ import annotations

import sys
import time

from geometry_msgs.msg import Twist
from rclpy.duration import Duration
from rclpy.node import Node

from marsnav.deploy.graph_guard import ForeignPublisher
from marsnav.deploy.params import (
    COMMAND_DELIVERY_WALL_S,
    COMMAND_WATCHDOG_DEFAULTS,
    TOPICS,
    command_timeout_s,
    config_of,
    validate_command_watchdog,
)
from marsnav.deploy.watchdogs import CommandWatchdog
from marsnav_ros.common import (
    POLL_PERIOD_S,
    PolledClock,
    StopRequest,
    command_guard,
    declare_parameters,
    publishers_of,
    reader_node,
    run,
    unread,
)
from marsnav_ros.rclpy_private import take_all


class CommandWatchdogNode(Node):
    def __init__(self) -> None:
        super().__init__("command_watchdog")
        params = declare_parameters(self, COMMAND_WATCHDOG_DEFAULTS)
        validate_command_watchdog(params)
        period_s = config_of(params).env.dt_s
        self.core = CommandWatchdog(period_s, command_timeout_s(params) - period_s, COMMAND_DELIVERY_WALL_S)
        self.stop_pub = self.create_publisher(Twist, TOPICS["stop_cmd_vel"], 10)
        self.inbox = reader_node(self, "inbox")
        self.cmd_sub = self.inbox.create_subscription(Twist, TOPICS["cmd_vel"], unread, 10)
        self.clock = PolledClock(self)  # polled by check()
        self.guard = command_guard(self, params)
        self.topic_publishers = publishers_of(self)
        self.get_logger().info(f"stops the rover on {TOPICS['stop_cmd_vel']} after {self.core.limit_s:.2f} s "
                               f"without a fresh command on {TOPICS['cmd_vel']}")

    def check(self) -> None:
        self.guard_commands()
        now = self.clock.now_s()
        if not self.clock.started:
            return  # no /clock yet: nothing can be judged (commands wait in the reader)
        # Taken after the clock was read: every command delivered by then is fresh at ``now``.
        fresh = bool(take_all(self.cmd_sub, Twist))  # only the controller publishes there
        if fresh:
            if self.core.last_zero_s is not None:
                self.get_logger().info(f"t={now:.2f} s: fresh command again")
            self.core.fresh(now)
        first = self.core.last_zero_s is None
        if not self.core.zero_due(now, time.monotonic()):
            return
        self.stop_pub.publish(Twist())
        if first:
            age = now - (self.core.last_fresh_s or now)
            self.get_logger().warning(f"t={now:.2f} s: no fresh command for {age:.2f} s: zero Twist "
                                      f"(stop {self.core.stops}), repeated while stale")

    def guard_commands(self) -> None:
        """A publisher on a command topic that is not the graph's own: zero Twist, acknowledged
        (bounded), then :class:`ForeignPublisher` (the node exits 1 naming it)."""
        try:
            self.guard.check(self.topic_publishers)
        except ForeignPublisher as error:
            self.stop_pub.publish(Twist())
            self.stop_pub.wait_for_all_acked(Duration(seconds=1.0))
            self.get_logger().error(f"{error}; zero Twist sent, exiting")
            raise

    def loop(self, stop: StopRequest) -> None:
        """Check every :data:`POLL_PERIOD_S` of wall time until a signal: the node has no
        callbacks (commands and clock are taken by :meth:`check`), so no executor runs."""
        while not stop:
            self.check()
            time.sleep(POLL_PERIOD_S)

    def destroy_node(self) -> None:
        self.inbox.destroy_node()
        super().destroy_node()


def main(args: list[str] | None = None) -> None:
    sys.exit(run("command_watchdog", CommandWatchdogNode, args, loop=lambda node, stop: node.loop(stop)))


if __name__ == "__main__":
    main()
