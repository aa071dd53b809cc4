"""obstacle_detector: rover pose in; distance and direction of the closest boulder out.

Subscribes ``/model/rover_blue/pose`` (geometry_msgs/Pose) and, on each pose, publishes
``/distance_of_closest_obstacle`` (std_msgs/Float32: metres from the reference point to the
boulder's edge) and ``/direction_of_closest_obstacle`` (geometry_msgs/Pose: position = unit
vector (dx, dy, 0) to the boulder's centre, orientation = the yaw of that vector). The boulders
are known in advance (assignment §5.1): parameter ``obstacles`` or the SDF ``world_file``, checked
against the configuration at start-up (a world whose boulders are not the ones the filter
guards is refused by name, exit status 2). It needs no time: under ``use_sim_time`` it does not
follow ``/clock`` at all (see :func:`marsnav_ros.common.detach_clock`).
"""

from __future__ import annotations

import math
import sys

from geometry_msgs.msg import Pose
from rclpy.node import Node
from std_msgs.msg import Float32

from marsnav.deploy.core import ObstacleDetector, checked_scenario, quaternion_from_yaw
from marsnav.deploy.params import (
    OBSTACLE_DETECTOR_DEFAULTS,
    TOPICS,
    config_of,
    validate_obstacle_detector,
)
from marsnav_ros.common import declare_parameters, detach_clock, run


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
        # Direction first: motion_command acts once it holds both for the same pose.
        self.direction_pub.publish(direction)
        distance = reading.distance_m
        self.distance_pub.publish(Float32(data=float(distance) if math.isfinite(distance) else math.nan))


def main(args: list[str] | None = None) -> None:
    sys.exit(run("obstacle_detector", ObstacleDetectorNode, args))


if __name__ == "__main__":
    main()
