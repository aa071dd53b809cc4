"""The ament_python package as files: package.xml, setup.py, launch files, config.

``ros2 launch`` is not installable here, so the launch files are read as Python source (``ast``)
and checked against what must hold for them to work on a ROS 2 installation: the executables
they start are the package's console scripts, the bridge strings are the three of DESIGN.md §6,
and the nodes get ``use_sim_time``.
"""

from __future__ import annotations

import ast
import re
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest
import yaml

from marsnav.deploy.params import (
    CONFIG_DEFAULTS,
    MOTION_COMMAND_DEFAULTS,
    NODE_EXECUTABLES,
    SIM_DEFAULTS,
    config_of,
    ros_parameters_yaml,
)
from marsnav.system import SystemConfig

PKG = Path(__file__).resolve().parents[1] / "ros_nodes"

BRIDGES = {
    "/model/rover_blue/pose@geometry_msgs/msg/Pose[gz.msgs.Pose",
    "/rover_blue_cmd_vel@geometry_msgs/msg/Twist]gz.msgs.Twist",
    "/clock@rosgraph_msgs/msg/Clock[gz.msgs.Clock",
}


def console_scripts() -> dict[str, str]:
    tree = ast.parse((PKG / "setup.py").read_text())
    for node in ast.walk(tree):
        if isinstance(node, ast.Dict):
            for key, value in zip(node.keys, node.values):
                if isinstance(key, ast.Constant) and key.value == "console_scripts":
                    entries = ast.literal_eval(value)
                    return dict(re.fullmatch(r"\s*(\S+)\s*=\s*(\S+)\s*", e).groups() for e in entries)
    raise AssertionError("setup.py has no console_scripts")


def launch_nodes(name: str) -> list[dict[str, object]]:
    """Keyword arguments of every ``Node(...)`` call in a launch file (literals only)."""
    tree = ast.parse((PKG / "launch" / name).read_text())
    nodes = []
    for call in ast.walk(tree):
        if isinstance(call, ast.Call) and getattr(call.func, "id", None) == "Node":
            kw = {}
            for k in call.keywords:
                try:
                    kw[k.arg] = ast.literal_eval(k.value)
                except ValueError:
                    kw[k.arg] = ast.unparse(k.value)
            nodes.append(kw)
    return nodes


def test_package_xml_is_format_3_ament_python() -> None:
    root = ET.parse(PKG / "package.xml").getroot()
    assert root.tag == "package" and root.get("format") == "3"
    assert root.findtext("name") == "marsnav_ros"
    assert root.find("export/build_type").text == "ament_python"
    depends = {e.text for e in root.iter("exec_depend")}
    assert {"rclpy", "std_msgs", "geometry_msgs", "rosgraph_msgs", "ros_gz_bridge"} <= depends
    assert (PKG / "resource" / "marsnav_ros").is_file()
    assert "install_scripts=$base/lib/marsnav_ros" in (PKG / "setup.cfg").read_text()


def test_console_scripts_point_at_main_functions() -> None:
    scripts = console_scripts()
    assert set(scripts) == set(NODE_EXECUTABLES)
    for name, target in scripts.items():
        module, func = target.split(":")
        source = (PKG / (module.replace(".", "/") + ".py")).read_text()
        assert f"def {func}(" in source, f"{name}: {target} has no {func}()"


@pytest.mark.parametrize("launch", ["sim.launch.py", "gazebo.launch.py"])
def test_launch_files_start_the_package_executables(launch: str) -> None:
    ast.parse((PKG / "launch" / launch).read_text())  # valid Python
    assert "def generate_launch_description" in (PKG / "launch" / launch).read_text()
    ours = [n for n in launch_nodes(launch) if n.get("package") == "marsnav_ros"]
    assert ours and {n["executable"] for n in ours} <= set(console_scripts())
    for node in ours:
        assert node["name"] == node["executable"]


def test_gazebo_launch_bridges_pose_cmd_vel_and_clock_with_sim_time() -> None:
    tree = ast.parse((PKG / "launch" / "gazebo.launch.py").read_text())
    assigned = {t.id: ast.literal_eval(node.value) for node in tree.body if isinstance(node, ast.Assign)
                for t in node.targets if isinstance(t, ast.Name) and t.id == "BRIDGE_TOPICS"}
    assert set(assigned["BRIDGE_TOPICS"]) == BRIDGES
    bridges = [n for n in launch_nodes("gazebo.launch.py") if n.get("package") == "ros_gz_bridge"]
    assert bridges and all(n["executable"] == "parameter_bridge" for n in bridges)
    source = (PKG / "launch" / "gazebo.launch.py").read_text()
    assert '"gz", "sim"' in source and '"ign", "gazebo"' in source  # Harmonic and Fortress
    assert '"use_sim_time": True' in source
    ours = {n["executable"] for n in launch_nodes("gazebo.launch.py") if n.get("package") == "marsnav_ros"}
    assert ours == {"obstacle_detector", "motion_command"}  # Gazebo replaces the sim node


def ros_flattened(tree: dict, prefix: str = "") -> dict:
    """Nested ``ros__parameters`` as ROS names them: ``{"env": {"speed_m_s": 0.5}}`` → ``env.speed_m_s``."""
    flat = {}
    for key, value in tree.items():
        name = f"{prefix}{key}"
        flat.update(ros_flattened(value, f"{name}.") if isinstance(value, dict) else {name: value})
    return flat


def test_config_yaml_matches_the_declared_defaults() -> None:
    document = yaml.safe_load((PKG / "config" / "marsnav.yaml").read_text())
    assert set(document) == {"/**", "motion_command", "sim"}
    # Every node: the whole system configuration with SystemConfig()'s values and types.
    shared = ros_flattened(document["/**"]["ros__parameters"])
    assert set(shared) == set(CONFIG_DEFAULTS)
    for name, value in shared.items():
        assert value == CONFIG_DEFAULTS[name] and type(value) is type(CONFIG_DEFAULTS[name]), name
    for node, defaults in (("motion_command", MOTION_COMMAND_DEFAULTS), ("sim", SIM_DEFAULTS)):
        for name, value in document[node]["ros__parameters"].items():
            assert name in defaults, f"{node}.{name} is not a declared parameter"
            assert value == defaults[name] and type(value) is type(defaults[name]), (node, name)


def test_config_yaml_is_the_generated_one() -> None:
    assert (PKG / "config" / "marsnav.yaml").read_text(encoding="utf-8") == ros_parameters_yaml(SystemConfig()), (
        "ros_nodes/config/marsnav.yaml is stale: regenerate it with "
        "marsnav.deploy.params.ros_parameters_yaml(SystemConfig())")


@pytest.mark.parametrize("settings", [
    {},
    {"filter.mode": "assignment"},
    {"filter.mode": "none", "rover.execution": "certified", "rover.align_tolerance_deg": 5.0},
    {"env.speed_m_s": 0.3, "env.num_boulders": 4, "filter.pose_error_m": 0.1, "filter.solver": "osqp"},
])
def test_parameters_yaml_gives_the_nodes_its_configuration(settings) -> None:
    """The YAML of a configuration, as the nodes read it (ROS flattens the nested sections to
    the dotted names they declare), is that configuration again."""
    config = SystemConfig().replace(**settings)
    document = yaml.safe_load(ros_parameters_yaml(config))
    assert config_of(ros_flattened(document["/**"]["ros__parameters"])) == config
