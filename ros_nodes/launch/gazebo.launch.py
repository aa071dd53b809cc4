"""The marsnav graph beside Gazebo: Harmonic (Jazzy, Kilted) or Fortress (Humble).

    ros2 launch marsnav_ros gazebo.launch.py                     # the shipped world and policy
    ros2 launch marsnav_ros gazebo.launch.py gazebo:=fortress world:=/abs/world.sdf policy:=/abs/policy.npz

Starts Gazebo through ``ros_gz_sim``'s ``gz_sim.launch.py`` (``-r``: running from the start;
DiffDrive starts at rest and the rover waits for commands), ``ros_gz_bridge``'s
``parameter_bridge`` configured by ``config/bridge_<gazebo>.yaml`` (the rover's pose and
``/clock`` Gazebo -> ROS; motion_command's velocity commands and the command watchdog's stops,
two ROS topics, onto DiffDrive's one Gazebo topic), and the nodes of
``nodes.launch.py`` (obstacle_detector, motion_command, command_watchdog) with ``use_sim_time``,
``params_file`` (default: the installed ``config/marsnav.yaml``) and the launch arguments as
overrides. ``gazebo`` defaults to harmonic where a ``gz`` executable is installed, else to
fortress where ``ign`` is; it picks the world (the shipped world is written for each, with that
release's plugin names) and the bridge's message names (``gz.msgs.*`` or ``ignition.msgs.*``).
"""

from __future__ import annotations

import importlib.util
import shutil
from collections.abc import Callable, Mapping
from pathlib import Path


def _sibling(name: str):
    """A launch file beside this one, as a module (its plan is plain Python)."""
    path = Path(__file__).with_name(name)
    spec = importlib.util.spec_from_file_location(path.stem.replace(".", "_"), path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


nodes_launch = _sibling("nodes.launch.py")

FLAVOURS: dict[str, dict[str, str]] = {
    "harmonic": {"executable": "gz", "gz_version": "8", "world": "mars_world.sdf",
                 "bridge": "bridge_harmonic.yaml"},
    "fortress": {"executable": "ign", "gz_version": "6", "world": "mars_world_fortress.sdf",
                 "bridge": "bridge_fortress.yaml"},
}
"""Per Gazebo release: its command-line executable, its gz-sim major version (what
``gz_sim.launch.py``'s ``gz_version`` takes), the shipped world and the bridge configuration."""

MISSING_GZ = ("gazebo.launch.py needs ros_gz_sim and ros_gz_bridge: install ros-$ROS_DISTRO-ros-gz "
              "(Gazebo Harmonic on Jazzy, Fortress on Humble), or use sim.launch.py")


def default_gazebo(which: Callable[[str], str | None] = shutil.which) -> str:
    """``harmonic`` where ``gz`` is on the PATH, else ``fortress`` where ``ign`` is, else
    ``harmonic`` (Jazzy's and Kilted's Gazebo)."""
    for name, flavour in FLAVOURS.items():
        if which(flavour["executable"]):
            return name
    return "harmonic"


def arguments(share: Path, which: Callable[[str], str | None] = shutil.which) -> dict[str, tuple[str, str]]:
    """Launch argument -> (default, description). ``world`` and ``bridge_config`` default to the
    installed files of the chosen ``gazebo``, resolved by :func:`resolve`."""
    return {
        **nodes_launch.arguments(share),
        "world": ("", f"SDF world (empty: {share / 'worlds'}/<the shipped world of the chosen gazebo>)"),
        "gazebo": (default_gazebo(which), "harmonic (gz sim) or fortress (ign gazebo); default: the "
                                          "installed gz (harmonic), else ign (fortress)"),
        "bridge_config": ("", f"ros_gz_bridge config_file (empty: {share / 'config'}/bridge_<gazebo>.yaml)"),
    }


def resolve(values: Mapping[str, str], share: Path) -> dict[str, str]:
    """The launch arguments with ``world`` and ``bridge_config`` filled in for ``gazebo``;
    ``ValueError`` naming a wrong ``gazebo`` or a file that is not there."""
    gazebo = values["gazebo"]
    if gazebo not in FLAVOURS:
        raise ValueError(f"launch argument gazebo must be one of {', '.join(FLAVOURS)}, got {gazebo!r}")
    flavour = FLAVOURS[gazebo]
    resolved = {**values,
                "world": values["world"] or str(share / "worlds" / flavour["world"]),
                "bridge_config": values["bridge_config"] or str(share / "config" / flavour["bridge"])}
    for name in ("world", "bridge_config"):
        if not Path(resolved[name]).is_file():
            raise ValueError(f"launch argument {name}: file not found: {resolved[name]}")
    return resolved


def gz_sim_arguments(values: Mapping[str, str]) -> dict[str, str]:
    """The launch arguments of ``ros_gz_sim``'s ``gz_sim.launch.py`` for resolved ``values``."""
    return {"gz_args": f"-r {values['world']}", "gz_version": FLAVOURS[values["gazebo"]]["gz_version"],
            "on_exit_shutdown": "true"}


def bridge_parameters(values: Mapping[str, str]) -> list[dict[str, str]]:
    """``parameter_bridge``'s parameters: the YAML naming each topic, type and direction."""
    return [{"config_file": values["bridge_config"]}]


def _graph(context) -> list:
    from ament_index_python.packages import PackageNotFoundError, get_package_share_directory
    from launch.actions import IncludeLaunchDescription
    from launch.launch_description_sources import PythonLaunchDescriptionSource
    from launch_ros.actions import Node

    share = nodes_launch.share_directory()
    values = resolve(nodes_launch.launch_values(context, arguments(share)), share)
    try:
        gz_sim = Path(get_package_share_directory("ros_gz_sim")) / "launch" / "gz_sim.launch.py"
        get_package_share_directory("ros_gz_bridge")
    except PackageNotFoundError as error:
        raise RuntimeError(MISSING_GZ) from error
    return [
        IncludeLaunchDescription(PythonLaunchDescriptionSource(str(gz_sim)),
                                 launch_arguments=gz_sim_arguments(values).items()),
        Node(package="ros_gz_bridge", executable="parameter_bridge", name="bridge", output="screen",
             parameters=bridge_parameters(values)),
        *nodes_launch.node_actions(values["params_file"], nodes_launch.parameters(values)),
    ]


def generate_launch_description():
    # launch comes with ROS (there are no wheels of it): imported where it is used, so that the
    # plan above is importable, and tested, without it.
    from launch import LaunchDescription
    from launch.actions import OpaqueFunction

    share = nodes_launch.share_directory()
    return LaunchDescription([*nodes_launch.declare(arguments(share)), OpaqueFunction(function=_graph)])
