"""The marsnav graph beside Gazebo (Harmonic by default; Fortress with gz_version:=fortress).

    ros2 launch marsnav_ros gazebo.launch.py world:=/abs/path/mars_world.sdf policy:=/abs/path/ppo_cbf.npz

Starts Gazebo with the world, ``ros_gz_bridge``'s parameter_bridge for the rover's pose (Gazebo ->
ROS), the velocity command (ROS -> Gazebo) and the clock (Gazebo -> ROS), and the two marsnav
nodes with ``use_sim_time``. A Fortress world needs Fortress plugin names: write it with
``marsnav world --gazebo fortress``.
"""

from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, ExecuteProcess
from launch.conditions import LaunchConfigurationEquals
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node

# ros_gz_bridge syntax: topic@ROS type[gz type (Gazebo -> ROS) or ]gz type (ROS -> Gazebo).
BRIDGE_TOPICS = [
    "/model/rover_blue/pose@geometry_msgs/msg/Pose[gz.msgs.Pose",
    "/rover_blue_cmd_vel@geometry_msgs/msg/Twist]gz.msgs.Twist",
    "/clock@rosgraph_msgs/msg/Clock[gz.msgs.Clock",
]
# Fortress's bridge (ros_gz_bridge on Humble) still names the messages ignition.msgs.*.
FORTRESS_BRIDGE_TOPICS = [t.replace("gz.msgs.", "ignition.msgs.") for t in BRIDGE_TOPICS]


def generate_launch_description():
    world = LaunchConfiguration("world")
    policy = LaunchConfiguration("policy")
    log = LaunchConfiguration("log")
    common = {"use_sim_time": True}
    return LaunchDescription([
        DeclareLaunchArgument("world", description="absolute path of the SDF world"),
        DeclareLaunchArgument("policy", description="exported policy .npz, or straight_line"),
        DeclareLaunchArgument("log", default_value="rover_log.txt", description="TXT log path"),
        DeclareLaunchArgument("gz_version", default_value="harmonic",
                              description="harmonic (gz sim) or fortress (ign gazebo)"),
        # -r: start running (the rover waits for commands; DiffDrive starts at rest).
        ExecuteProcess(cmd=["gz", "sim", "-r", world], output="screen",
                       condition=LaunchConfigurationEquals("gz_version", "harmonic")),
        ExecuteProcess(cmd=["ign", "gazebo", "-r", world], output="screen",
                       condition=LaunchConfigurationEquals("gz_version", "fortress")),
        Node(package="ros_gz_bridge", executable="parameter_bridge", name="bridge",
             arguments=BRIDGE_TOPICS, output="screen",
             condition=LaunchConfigurationEquals("gz_version", "harmonic")),
        Node(package="ros_gz_bridge", executable="parameter_bridge", name="bridge",
             arguments=FORTRESS_BRIDGE_TOPICS, output="screen",
             condition=LaunchConfigurationEquals("gz_version", "fortress")),
        Node(package="marsnav_ros", executable="obstacle_detector", name="obstacle_detector",
             output="screen", parameters=[{**common, "world_file": world}]),
        Node(package="marsnav_ros", executable="motion_command", name="motion_command",
             output="screen", parameters=[{**common, "world_file": world, "policy": policy,
                                           "log_path": log}]),
    ])
