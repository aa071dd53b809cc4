"""marsnav_ros: ROS 2 nodes over the marsnav library (all logic lives in marsnav.deploy)."""
