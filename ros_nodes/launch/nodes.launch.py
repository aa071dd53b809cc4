"""The marsnav nodes that run beside a simulator: obstacle_detector, motion_command and
command_watchdog (gazebo.launch.py and sim.launch.py start them too, from this plan).

    ros2 launch marsnav_ros nodes.launch.py world:=/abs/world.sdf policy:=/abs/policy.npz

Every node gets ``params_file`` first (default: the installed ``config/marsnav.yaml``: every
setting of the system configuration and the run defaults), then its run parameters from the
launch arguments; ROS applies them in that order, so the arguments win. A policy trained with
another system configuration runs with a ``params_file`` that holds that configuration (a copy
of ``config/marsnav.yaml`` with those settings).

``ros2 launch`` runs this file in ROS's own Python, which does not see the venv marsnav is
installed in, so it imports nothing from marsnav. Its plan is data and plain functions
(:data:`RUN_PARAMETERS`, :func:`arguments`, :func:`parameters`), which the tests run where
``launch`` is not installed (there are no wheels of it) and compare, where it is, with the
description built here.
"""

from __future__ import annotations

import tempfile
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

import yaml
from ament_index_python.packages import get_package_share_directory

PACKAGE = "marsnav_ros"

RunTable = Mapping[str, Mapping[str, tuple[str, type]]]

RUN_PARAMETERS: dict[str, dict[str, tuple[str, type]]] = {
    "obstacle_detector": {"world_file": ("world", str), "use_sim_time": ("use_sim_time", bool)},
    "motion_command": {"world_file": ("world", str), "policy": ("policy", str),
                       "log_path": ("log", str), "use_sim_time": ("use_sim_time", bool)},
    "command_watchdog": {"use_sim_time": ("use_sim_time", bool)},
}
"""The nodes this file starts (node name = executable name) and, per node, its run parameters:
ROS parameter -> (launch argument, parameter type), applied over ``params_file``."""


def share_directory() -> Path:
    """The installed ``share/marsnav_ros`` (``PackageNotFoundError`` until the workspace's
    ``install/local_setup.sh`` is sourced)."""
    return Path(get_package_share_directory(PACKAGE))


def arguments(share: Path) -> dict[str, tuple[str, str]]:
    """Launch argument -> (default, description); every file defaults to the installed share."""
    return {
        "world": (str(share / "worlds" / "mars_world.sdf"), "SDF world (boulders, target, rover)"),
        "policy": (str(share / "models" / "ppo_cbf_f1.npz"), "exported policy .npz, or straight_line"),
        "params_file": (str(share / "config" / "marsnav.yaml"),
                        "ROS parameters file of the nodes: the system configuration and run defaults"),
        "log": ("rover_log.txt", "TXT log written by motion_command"),
        "use_sim_time": ("true", "follow /clock (Gazebo or the built-in sim)"),
    }


def typed(argument: str, value: str, kind: type) -> Any:
    """A launch argument's text as the type its parameter is declared with (ROS parameters are
    typed: a string where a bool is declared would stop the node)."""
    if kind is bool:
        if value.lower() not in ("true", "false"):
            raise ValueError(f"launch argument {argument} must be true or false, got {value!r}")
        return value.lower() == "true"
    return kind(value)


def run_parameters(node: str, values: Mapping[str, str], table: RunTable = RUN_PARAMETERS) -> dict[str, Any]:
    """The run parameters of ``node`` for the launch arguments ``values``, typed."""
    return {name: typed(argument, values[argument], kind) for name, (argument, kind) in table[node].items()}


def parameters(values: Mapping[str, str]) -> dict[str, dict[str, Any]]:
    """Node name -> its run parameters, for every node this file starts."""
    return {name: run_parameters(name, values) for name in RUN_PARAMETERS}


def overrides_document(node: str, run: Mapping[str, Any]) -> dict[str, Any]:
    """The run parameters of ``node`` as a parameters file keyed by the node's name. ROS gives a
    node's own section precedence over ``/**`` whatever the order of the files, so overrides
    under ``/**`` (where launch_ros puts a dict) would lose to ``params_file``'s section for that
    node (``sim: backend: physics`` over ``backend:=kinematic``)."""
    return {node: {"ros__parameters": dict(run)}}


def launch_values(context, names) -> dict[str, str]:
    """The launch arguments' values in a launch context (what the user passed, else defaults)."""
    from launch.substitutions import LaunchConfiguration

    return {name: LaunchConfiguration(name).perform(context) for name in names}


def node_actions(params_file: str, plan: Mapping[str, Mapping[str, Any]], ends_launch: Iterable[str] = ()) -> list:
    """A ``launch_ros`` ``Node`` per entry of ``plan`` (node name = executable name) with
    ``params_file``, then its run parameters (written to a parameters file of this launch). When
    a node of ``ends_launch`` exits, the launch shuts the others down."""
    from launch.actions import Shutdown
    from launch_ros.actions import Node

    directory = Path(tempfile.mkdtemp(prefix="marsnav_launch_"))
    actions = []
    for name, run in plan.items():
        overrides = directory / f"{name}.yaml"
        overrides.write_text(yaml.safe_dump(overrides_document(name, run), sort_keys=False), encoding="utf-8")
        on_exit = Shutdown(reason=f"{name} exited") if name in ends_launch else None
        actions.append(Node(package=PACKAGE, executable=name, name=name, output="screen",
                            parameters=[params_file, str(overrides)], on_exit=on_exit))
    return actions


def _nodes(context) -> list:
    values = launch_values(context, arguments(share_directory()))
    return node_actions(values["params_file"], parameters(values))


def declare(arguments_: Mapping[str, tuple[str, str]]) -> list:
    """A ``DeclareLaunchArgument`` per launch argument."""
    from launch.actions import DeclareLaunchArgument

    return [DeclareLaunchArgument(name, default_value=default, description=text)
            for name, (default, text) in arguments_.items()]


def generate_launch_description():
    # launch and launch_ros come with ROS (there are no wheels of them): imported where they are
    # used, so that the plan above is importable, and tested, without them.
    from launch import LaunchDescription
    from launch.actions import OpaqueFunction

    return LaunchDescription([*declare(arguments(share_directory())), OpaqueFunction(function=_nodes)])
