"""obstacle_detector: rover pose in; distance and direction of the closest boulder out.

Subscribes ``/model/rover_blue/pose`` (geometry_msgs/Pose) and, on each pose, publishes
``/distance_of_closest_obstacle`` (std_msgs/Float32: metres from the reference point to the
boulder's edge) and ``/direction_of_closest_obstacle`` (geometry_msgs/Pose: position = unit
vector (dx, dy, 0) to the boulder's centre, orientation = the yaw of that vector); an answer
waits, in order, until both publishers have matched a subscriber (:meth:`flush`). The boulders
are known in advance (assignment §5.1): parameter ``obstacles`` or the SDF ``world_file``, checked
against the configuration at start-up (a world whose boulders are not the ones the filter
guards is refused by name, exit status 2). It needs no time: under ``use_sim_time`` it does not
follow ``/clock`` at all (see :func:`marsnav_ros.common.detach_clock`).
"""

from __future__ import annotations

import math
import sys
from collections import deque

from geometry_msgs.msg import Pose
from rclpy.node import Node
from std_msgs.msg import Float32

from marsnav.deploy.obstacles import ObstacleDetector
from marsnav.deploy.params import (
    OBSTACLE_DETECTOR_DEFAULTS,
    TOPICS,
    config_of,
    validate_obstacle_detector,
)
from marsnav.deploy.quaternion import quaternion_from_yaw
from marsnav.deploy.scenario import checked_scenario
from marsnav_ros.common import declare_parameters, detach_clock, run, steady_clock

HELD_ANSWERS = 10
"""Answers kept (the oldest dropped) while an obstacle topic has no matched subscriber yet."""
MATCH_POLL_S = 0.01
"""Wall seconds between two looks for the subscribers of held answers."""


class ObstacleDetectorNode(Node):
    def __init__(self) -> None:
        super().__init__("obstacle_detector")
        params = declare_parameters(self, OBSTACLE_DETECTOR_DEFAULTS)
        validate_obstacle_detector(params)
        config = config_of(params)
        if params["world_file"]:
            boulders = checked_scenario(params["world_file"], config).boulders
        else:
            flat = list(params["obstacles"])
            boulders = [flat[i:i + 2] for i in range(0, len(flat), 2)]
        self.detector = ObstacleDetector(boulders, config.env.boulder_radius_m)
        detach_clock(self)  # the detector keeps no time
        self.distance_pub = self.create_publisher(Float32, TOPICS["distance"], 10)
        self.direction_pub = self.create_publisher(Pose, TOPICS["direction"], 10)
        self.create_subscription(Pose, TOPICS["pose"], self.on_pose, 10)
        # Answers not yet published: a topic's publisher has matched no subscriber yet.
        self.held: deque[tuple[Pose, Float32]] = deque(maxlen=HELD_ANSWERS)
        self.retry_timer = None  # looks again for subscribers while answers are held
        self.get_logger().info(f"{len(self.detector.boulders)} obstacles, radius "
                               f"{self.detector.boulder_radius_m} m")

    def on_pose(self, msg: Pose) -> None:
        try:
            reading = self.detector.detect(msg.position.x, msg.position.y)
        except ValueError as error:
            # Publish nothing: motion_command treats missing obstacle data as stale and stops.
            self.get_logger().error(f"ignoring pose: {error}")
            return
        direction = Pose()
        direction.position.x, direction.position.y = reading.direction
        direction.position.z = 0.0
        qx, qy, qz, qw = quaternion_from_yaw(reading.yaw_rad)
        direction.orientation.x, direction.orientation.y = qx, qy
        direction.orientation.z, direction.orientation.w = qz, qw
        distance = reading.distance_m
        self.held.append((direction, Float32(data=float(distance) if math.isfinite(distance) else math.nan)))
        self.flush()

    def flush(self) -> None:
        """Publish the held answers, in order, once both topics' publishers have matched a
        subscriber. The topics are volatile: an answer published before the publisher has
        discovered motion_command's subscription (discovery completes at each end on its own,
        and the sim sends its first pose once its own publisher matched the detector and
        motion_command) would never reach it, and motion_command would wait for the first
        cycle's obstacle data in vain."""
        while self.held and self.direction_pub.get_subscription_count() and self.distance_pub.get_subscription_count():
            direction, distance = self.held.popleft()
            # Direction first: motion_command acts once it holds both for the same pose.
            self.direction_pub.publish(direction)
            self.distance_pub.publish(distance)
        if self.held and self.retry_timer is None:
            self.retry_timer = self.create_timer(MATCH_POLL_S, self.flush, clock=steady_clock())
        elif self.held and self.retry_timer.is_canceled():
            self.retry_timer.reset()
        elif not self.held and self.retry_timer is not None and not self.retry_timer.is_canceled():
            self.retry_timer.cancel()  # nothing held: no wake-ups (the detector needs no time)


def main(args: list[str] | None = None) -> None:
    sys.exit(run("obstacle_detector", ObstacleDetectorNode, args))


if __name__ == "__main__":
    main()
