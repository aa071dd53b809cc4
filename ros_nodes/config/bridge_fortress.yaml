# ros_gz_bridge parameter_bridge configuration (its config_file parameter) for
# Gazebo Fortress (ignition-gazebo 6; ros_gz_bridge on Humble, which names the messages ignition.msgs.*).
# gazebo.launch.py picks this file with gazebo:=fortress. One entry per bridged topic: the rover's
# pose and the clock from Gazebo to ROS; the velocity commands from ROS to Gazebo's DiffDrive:
# motion_command's and, onto the same Gazebo topic, the command watchdog's zero Twists (a ROS
# topic of their own, so that the watchdog never takes its own stops for fresh commands).
- ros_topic_name: /model/rover_blue/pose
  gz_topic_name: /model/rover_blue/pose
  ros_type_name: geometry_msgs/msg/Pose
  gz_type_name: ignition.msgs.Pose
  direction: GZ_TO_ROS
- ros_topic_name: /rover_blue_cmd_vel
  gz_topic_name: /rover_blue_cmd_vel
  ros_type_name: geometry_msgs/msg/Twist
  gz_type_name: ignition.msgs.Twist
  direction: ROS_TO_GZ
- ros_topic_name: /rover_blue_cmd_vel_stop
  gz_topic_name: /rover_blue_cmd_vel
  ros_type_name: geometry_msgs/msg/Twist
  gz_type_name: ignition.msgs.Twist
  direction: ROS_TO_GZ
- ros_topic_name: /clock
  gz_topic_name: /clock
  ros_type_name: rosgraph_msgs/msg/Clock
  gz_type_name: ignition.msgs.Clock
  direction: GZ_TO_ROS
