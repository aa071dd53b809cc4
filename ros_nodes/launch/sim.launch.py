"""The marsnav graph beside the built-in simulator (no Gazebo needed).

    ros2 launch marsnav_ros sim.launch.py world:=sdf/mars_world.sdf policy:=models/ppo_cbf.npz

Starts ``sim`` (MuJoCo rover from the SDF world, lockstep), ``obstacle_detector`` and
``motion_command`` with ``use_sim_time``. The parameters come from
:func:`marsnav.deploy.params.graph_parameters`, the same function ``marsnav deploy`` uses to start
the nodes as processes where ``ros2 launch`` is not installed.
"""

from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, OpaqueFunction
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node

ARGUMENTS = {
    "world": ("sdf/mars_world.sdf", "SDF world (boulders, target, rover)"),
    "policy": ("models/ppo_cbf.npz", "exported policy .npz, or straight_line"),
    "log": ("rover_log.txt", "TXT log written by motion_command"),
    "result": ("sim_result.json", "episode result written by sim"),
    "video": ("", "MP4 of the episode (empty: none)"),
    "backend": ("physics", "physics (MuJoCo, F2) or kinematic (F1)"),
    "lockstep": ("true", "advance a cycle as soon as its command arrived"),
    "config": ("", "system configuration YAML/JSON (empty: the policy's own)"),
}


def _nodes(context):
    from marsnav.deploy.orchestrator import deployment_config
    from marsnav.deploy.params import graph_parameters

    arg = {name: LaunchConfiguration(name).perform(context) for name in ARGUMENTS}
    config = deployment_config(arg["policy"], arg["config"] or None)
    params = graph_parameters(arg["world"], arg["policy"], arg["log"], config, result_path=arg["result"],
                              video_path=arg["video"], backend=arg["backend"],
                              lockstep=arg["lockstep"].lower() == "true")
    return [
        Node(package="marsnav_ros", executable="obstacle_detector", name="obstacle_detector",
             output="screen", parameters=[params["obstacle_detector"]]),
        Node(package="marsnav_ros", executable="motion_command", name="motion_command",
             output="screen", parameters=[params["motion_command"]]),
        Node(package="marsnav_ros", executable="sim", name="sim", output="screen",
             parameters=[params["sim"]]),
    ]


def generate_launch_description():
    declared = [DeclareLaunchArgument(name, default_value=default, description=text)
                for name, (default, text) in ARGUMENTS.items()]
    return LaunchDescription([*declared, OpaqueFunction(function=_nodes)])
