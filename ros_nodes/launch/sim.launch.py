"""The marsnav graph beside the built-in simulator (no Gazebo needed).

    ros2 launch marsnav_ros sim.launch.py                        # the shipped world and policy
    ros2 launch marsnav_ros sim.launch.py world:=/abs/world.sdf policy:=/abs/policy.npz backend:=kinematic

Starts ``sim`` (the rover in physics built from the SDF world, or the F1 kinematics; it publishes
``/clock`` and the pose, lockstep by default; when its episode is over it writes ``result`` and
exits, and the launch shuts the graph down) and the nodes of ``nodes.launch.py``
(obstacle_detector, motion_command, command_watchdog) with ``use_sim_time``. Every node gets
``params_file`` (default: the installed ``config/marsnav.yaml``), then its run parameters from
the launch arguments. ``marsnav deploy`` starts the same processes with the same parameters
(``marsnav.deploy.params.graph_parameters``; a test keeps the two equal). ``backend:=physics``
needs MuJoCo in the nodes' Python (``pip install '.[sim]'``).
"""

from __future__ import annotations

import importlib.util
from pathlib import Path


def _sibling(name: str):
    """A launch file beside this one, as a module (its plan is plain Python)."""
    path = Path(__file__).with_name(name)
    spec = importlib.util.spec_from_file_location(path.stem.replace(".", "_"), path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


nodes_launch = _sibling("nodes.launch.py")

SIM_PARAMETERS: dict[str, dict[str, tuple[str, type]]] = {
    "sim": {"world_file": ("world", str), "backend": ("backend", str), "lockstep": ("lockstep", bool),
            "result_path": ("result", str), "video_path": ("video", str)},
}
"""The sim node's run parameters: ROS parameter -> (launch argument, parameter type)."""

SIM_FIXED: dict[str, object] = {"use_sim_time": False, "scenario_json": ""}
"""The sim is the clock (it never follows /clock itself) and reads the scenario from the world."""


def arguments(share: Path) -> dict[str, tuple[str, str]]:
    """Launch argument -> (default, description): those of nodes.launch.py, and the sim's."""
    return {
        **nodes_launch.arguments(share),
        "result": ("sim_result.json", "episode result written by sim"),
        "video": ("", "MP4 of the episode (empty: none)"),
        "backend": ("physics", "physics (MuJoCo from the SDF, F2), dart (Gazebo's engine) or kinematic (F1)"),
        "lockstep": ("true", "advance a cycle as soon as its command arrived"),
    }


def parameters(values: dict[str, str]) -> dict[str, dict[str, object]]:
    """Node name -> its run parameters, for every node this file starts."""
    sim = {**nodes_launch.run_parameters("sim", values, SIM_PARAMETERS), **SIM_FIXED}
    return {**nodes_launch.parameters(values), "sim": sim}


def _graph(context) -> list:
    values = nodes_launch.launch_values(context, arguments(nodes_launch.share_directory()))
    # The episode ends with the sim (it writes its result and exits): so does the launch.
    return nodes_launch.node_actions(values["params_file"], parameters(values), ends_launch=("sim",))


def generate_launch_description():
    # launch comes with ROS (there are no wheels of it): imported where it is used, so that the
    # plan above is importable, and tested, without it.
    from launch import LaunchDescription
    from launch.actions import OpaqueFunction

    share = nodes_launch.share_directory()
    return LaunchDescription([*nodes_launch.declare(arguments(share)), OpaqueFunction(function=_graph)])
