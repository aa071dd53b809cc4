"""The ament_python package marsnav_ros as a ROS user gets it.

* the sources: ``package.xml`` (its runtime dependencies), ``setup.py`` (console scripts, data
  files), the bridge configurations, the shipped Fortress world, ``config/marsnav.yaml``;
* the install space after ``colcon build`` (``marsnav.deploy.graph.build_workspace``): every file
  the launch files default to, the node scripts;
* the launch files' plans, loaded from the *installed* share directory and run with the real
  ``ament_index_python`` (``ros2 launch`` and ``launch``/``launch_ros`` have no wheels): every
  argument's default, the world and bridge of each Gazebo release, and the parameters each node
  receives, resolved with ROS's precedence rules and compared with
  ``marsnav.deploy.params.graph_parameters`` (what ``marsnav deploy`` gives the same nodes);
* where ``launch_ros`` is importable (a ROS installation), the launch descriptions themselves;
* docs/ROS.md's list of what ``make test-jazzy`` runs, against the Makefile.
"""

from __future__ import annotations

import ast
import importlib.util
import os
import re
import shutil
import stat
import subprocess
import sys
import xml.etree.ElementTree as ET
from pathlib import Path
from types import ModuleType
from typing import Any

import numpy as np
import pytest
import yaml

from marsnav.deploy.params import (
    CONFIG_DEFAULTS,
    MOTION_COMMAND_DEFAULTS,
    NODE_EXECUTABLES,
    SIM_DEFAULTS,
    TOPICS,
    config_of,
    graph_parameters,
    ros_parameters_yaml,
)
from marsnav.env.scenario import sample_scenario
from marsnav.sdf import read_scenario, world_sdf
from marsnav.sdf.world import SHIPPED_WORLD, SHIPPED_WORLD_SEED
from marsnav.system import SystemConfig

pytestmark = pytest.mark.ros

ROOT = Path(__file__).resolve().parents[1]
PKG = ROOT / "ros_nodes"
FORTRESS_WORLD = ROOT / "sdf" / "mars_world_fortress.sdf"
LAUNCH_FILES = ("nodes.launch.py", "sim.launch.py", "gazebo.launch.py")

RUNTIME_DEPENDS = {"rclpy", "std_msgs", "geometry_msgs", "rosgraph_msgs", "python3-numpy", "python3-yaml",
                   "ros_gz_sim", "ros_gz_bridge", "launch", "launch_ros"}

# The bridge contract: ROS topic, Gazebo topic, ROS type, Gazebo type (without its namespace),
# direction. The watchdog's stops reach DiffDrive's Gazebo topic from a ROS topic of their own.
BRIDGED = {
    (TOPICS["pose"], TOPICS["pose"], "geometry_msgs/msg/Pose", "Pose", "GZ_TO_ROS"),
    (TOPICS["cmd_vel"], TOPICS["cmd_vel"], "geometry_msgs/msg/Twist", "Twist", "ROS_TO_GZ"),
    (TOPICS["stop_cmd_vel"], TOPICS["cmd_vel"], "geometry_msgs/msg/Twist", "Twist", "ROS_TO_GZ"),
    (TOPICS["clock"], TOPICS["clock"], "rosgraph_msgs/msg/Clock", "Clock", "GZ_TO_ROS"),
}
GZ_NAMESPACE = {"harmonic": "gz.msgs", "fortress": "ignition.msgs"}
# The keys ros_gz_bridge's YAML parser reads (ros_gz_bridge/src/bridge_config.cpp).
BRIDGE_KEYS = {"topic_name", "ros_topic_name", "gz_topic_name", "ros_type_name", "gz_type_name", "direction",
               "publisher_queue", "subscriber_queue", "lazy"}


# --- helpers ---------------------------------------------------------------------------------------

def setup_keywords() -> dict[str, Any]:
    """The keyword arguments ``setup.py`` passes to ``setup()``, by running it with ``setup``
    replaced (from the package directory, as colcon runs it)."""
    import setuptools

    captured: dict[str, Any] = {}
    cwd = os.getcwd()
    original = setuptools.setup
    try:
        os.chdir(PKG)
        setuptools.setup = lambda **kw: captured.update(kw)
        exec(compile((PKG / "setup.py").read_text(), str(PKG / "setup.py"), "exec"), {"__name__": "__main__"})
    finally:
        setuptools.setup = original
        os.chdir(cwd)
    return captured


def console_scripts() -> dict[str, str]:
    entries = setup_keywords()["entry_points"]["console_scripts"]
    return dict(re.fullmatch(r"\s*(\S+)\s*=\s*(\S+)\s*", e).groups() for e in entries)


def ros_flattened(tree: dict, prefix: str = "") -> dict:
    """Nested ``ros__parameters`` as ROS names them: ``{"env": {"speed_m_s": 0.5}}`` → ``env.speed_m_s``."""
    flat = {}
    for key, value in tree.items():
        name = f"{prefix}{key}"
        flat.update(ros_flattened(value, f"{name}.") if isinstance(value, dict) else {name: value})
    return flat


def effective_parameters(node: str, documents: list[dict]) -> dict[str, Any]:
    """What a node named ``node`` receives from its parameters files, in ROS's order: every
    file's ``/**`` section first, then every file's section for the node itself (rclpy applies
    the wildcard, then the node's name; within each, later files win)."""
    params: dict[str, Any] = {}
    for keys in (("/**",), (node, "/" + node)):
        for document in documents:
            for key in keys:
                params.update(ros_flattened(document.get(key, {}).get("ros__parameters", {})))
    return params


def load_module(path: Path) -> ModuleType:
    """A launch file as a module, as ``ros2 launch`` loads it (by path)."""
    spec = importlib.util.spec_from_file_location(path.name.replace(".", "_"), path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def defaults(arguments: dict[str, tuple[str, str]], **given: str) -> dict[str, str]:
    """Launch argument values: the defaults, with ``given`` ones as on the command line."""
    assert set(given) <= set(arguments), set(given) - set(arguments)
    return {name: given.get(name, default) for name, (default, _) in arguments.items()}


# --- sources ---------------------------------------------------------------------------------------

def test_package_xml_declares_the_runtime_dependencies() -> None:
    root = ET.parse(PKG / "package.xml").getroot()
    assert root.tag == "package" and root.get("format") == "3"
    assert root.findtext("name") == "marsnav_ros"
    assert root.find("export/build_type").text == "ament_python"
    assert RUNTIME_DEPENDS <= {e.text for e in root.iter("exec_depend")}
    assert (PKG / "resource" / "marsnav_ros").is_file()
    assert "install_scripts=$base/lib/marsnav_ros" in (PKG / "setup.cfg").read_text()


def test_versions_agree() -> None:
    # the one version, marsnav.__version__, which pyproject.toml reads (tests/test_package.py)
    from marsnav import __version__ as project
    assert re.search(r'^field = "version"\ninput = "marsnav/__init__.py"$', (ROOT / "pyproject.toml").read_text(), re.M)
    assert ET.parse(PKG / "package.xml").getroot().findtext("version") == project
    assert setup_keywords()["version"] == project


def test_console_scripts_are_the_nodes_and_point_at_main_functions() -> None:
    scripts = console_scripts()
    assert set(NODE_EXECUTABLES) | {"command_watchdog"} <= set(scripts)
    for name, target in scripts.items():
        module, func = target.split(":")
        source = PKG / (module.replace(".", "/") + ".py")
        assert source.is_file(), f"{name}: {target}: {source} does not exist"
        assert f"def {func}(" in source.read_text(), f"{name}: {target} has no {func}()"


def test_setup_installs_both_worlds_the_policies_and_the_yamls() -> None:
    files = {destination: sorted(Path(PKG, f).resolve() for f in sources)
             for destination, sources in setup_keywords()["data_files"]}
    share = "share/marsnav_ros"
    assert files[f"{share}/worlds"] == sorted([SHIPPED_WORLD.resolve(), FORTRESS_WORLD.resolve()])
    policies = sorted((ROOT / "models").glob("*.npz"))
    assert policies and files[f"{share}/models"] == sorted(policies + [p.with_suffix(".json") for p in policies])
    assert {p.name for p in files[f"{share}/config"]} >= {"marsnav.yaml", "bridge_harmonic.yaml", "bridge_fortress.yaml"}
    assert {p.name for p in files[f"{share}/launch"]} == set(LAUNCH_FILES)


@pytest.mark.parametrize("gazebo", ["harmonic", "fortress"])
def test_bridge_config_names_each_topic_type_and_direction(gazebo: str) -> None:
    entries = yaml.safe_load((PKG / "config" / f"bridge_{gazebo}.yaml").read_text())
    assert isinstance(entries, list) and all(isinstance(e, dict) for e in entries)
    for entry in entries:
        assert set(entry) <= BRIDGE_KEYS, set(entry) - BRIDGE_KEYS
    found = {(e["ros_topic_name"], e["gz_topic_name"], e["ros_type_name"], e["gz_type_name"], e["direction"])
             for e in entries}
    assert len(entries) == len(found) == len(BRIDGED)
    assert found == {(ros_topic, gz_topic, ros, f"{GZ_NAMESPACE[gazebo]}.{gz}", direction)
                     for ros_topic, gz_topic, ros, gz, direction in BRIDGED}


def test_fortress_world_is_what_the_generator_writes() -> None:
    expected = world_sdf(sample_scenario(np.random.default_rng(SHIPPED_WORLD_SEED)), "fortress",
                         seed=SHIPPED_WORLD_SEED)
    assert FORTRESS_WORLD.read_text(encoding="utf-8") == expected, (
        "sdf/mars_world_fortress.sdf is stale: regenerate it with "
        f"`marsnav world --seed {SHIPPED_WORLD_SEED} --gazebo fortress --out sdf/mars_world_fortress.sdf`")
    assert read_scenario(FORTRESS_WORLD) == read_scenario(SHIPPED_WORLD)
    assert "ignition::gazebo::systems::DiffDrive" in expected and "gz::sim::" not in expected


@pytest.mark.skipif(shutil.which("ign") is None, reason="needs `ign sdf` (Debian ignition-tools + libsdformat-dev)")
def test_fortress_world_passes_sdformat_check() -> None:
    result = subprocess.run(["ign", "sdf", "-k", str(FORTRESS_WORLD)], capture_output=True, text=True, timeout=60)
    assert result.returncode == 0 and "Valid" in result.stdout, result.stdout + result.stderr


def test_config_yaml_matches_the_declared_defaults() -> None:
    document = yaml.safe_load((PKG / "config" / "marsnav.yaml").read_text())
    assert {"/**", "motion_command", "sim"} <= set(document)
    # Every node: the whole system configuration with SystemConfig()'s values and types.
    shared = ros_flattened(document["/**"]["ros__parameters"])
    assert set(shared) == set(CONFIG_DEFAULTS)
    for name, value in shared.items():
        assert value == CONFIG_DEFAULTS[name] and type(value) is type(CONFIG_DEFAULTS[name]), name
    assert set(document) - {"/**"} <= set(console_scripts()), "a section for a node the package does not have"
    for node, defaults_ in (("motion_command", MOTION_COMMAND_DEFAULTS), ("sim", SIM_DEFAULTS)):
        for name, value in document[node]["ros__parameters"].items():
            assert name in defaults_, f"{node}.{name} is not a declared parameter"
            assert value == defaults_[name] and type(value) is type(defaults_[name]), (node, name)


def test_config_yaml_is_the_generated_one() -> None:
    assert (PKG / "config" / "marsnav.yaml").read_text(encoding="utf-8") == ros_parameters_yaml(SystemConfig()), (
        "ros_nodes/config/marsnav.yaml is stale: regenerate it with "
        "marsnav.deploy.params.ros_parameters_yaml(SystemConfig())")


def test_config_yaml_is_the_default_policys_own_configuration() -> None:
    """The launch files run their default policy (``ppo_cbf_f1``) with ``config/marsnav.yaml``: it
    must be the configuration that policy was trained and exported with."""
    import json

    own = json.loads((ROOT / "models" / "ppo_cbf_f1.json").read_text())["config"]
    assert SystemConfig.from_dict(own) == SystemConfig()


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


# --- the install space ---------------------------------------------------------------------------

@pytest.fixture(scope="module")
def install(request) -> Path:
    pytest.importorskip("colcon_core", reason="colcon builds the package (the ros extra)")
    return request.getfixturevalue("ros_workspace") / "install"


@pytest.fixture(scope="module")
def share(install) -> Path:
    return install / "marsnav_ros" / "share" / "marsnav_ros"


@pytest.fixture
def sourced(install, monkeypatch) -> Path:
    """The environment ``. install/local_setup.sh`` gives ament_index_python: the package's
    prefix before those already there (ROS's own, on a ROS installation)."""
    pytest.importorskip("ament_index_python", reason="ament_index_python comes with rclpy (the ros extra)")
    underlay = os.environ.get("AMENT_PREFIX_PATH")
    monkeypatch.setenv("AMENT_PREFIX_PATH", os.pathsep.join([str(install / "marsnav_ros"), *([underlay] if underlay else [])]))
    return install


def test_installed_tree_holds_the_nodes_launch_files_configs_worlds_and_policies(install, share) -> None:
    prefix = install / "marsnav_ros"
    assert (prefix / "share" / "ament_index" / "resource_index" / "packages" / "marsnav_ros").is_file()
    assert (install / "local_setup.sh").is_file()
    for name in console_scripts():
        script = prefix / "lib" / "marsnav_ros" / name
        assert script.is_file() and script.stat().st_mode & stat.S_IXUSR, script
        # The Python that ran colcon runs the nodes (docs/ROS.md: colcon in the marsnav venv).
        interpreter = Path(script.read_text().splitlines()[0].removeprefix("#!"))
        assert interpreter.parent == Path(sys.executable).parent and interpreter.name.startswith("python"), script
    for name in LAUNCH_FILES:
        assert (share / "launch" / name).read_bytes() == (PKG / "launch" / name).read_bytes()
    for source in (PKG / "config").glob("*.yaml"):
        assert (share / "config" / source.name).read_bytes() == source.read_bytes()
    for source in (SHIPPED_WORLD, FORTRESS_WORLD):
        assert (share / "worlds" / source.name).read_bytes() == source.read_bytes()
    for source in (ROOT / "models").glob("*.npz"):
        for path in (source, source.with_suffix(".json")):
            assert (share / "models" / path.name).read_bytes() == path.read_bytes()


def test_an_installed_node_loads_numpy_with_one_openblas_thread_unless_the_user_set_one(install) -> None:
    """``marsnav_ros`` sets ``OPENBLAS_NUM_THREADS`` before a node module loads numpy (OpenBLAS
    reads it once, at load); a value in the environment is kept."""
    site = next((install / "marsnav_ros" / "lib").glob("python*/site-packages"))
    probe = ("import os, sys, marsnav_ros.obstacle_detector; "
             "assert 'numpy' in sys.modules; print(os.environ['OPENBLAS_NUM_THREADS'])")
    base = {k: v for k, v in os.environ.items() if k != "OPENBLAS_NUM_THREADS"}
    base["PYTHONPATH"] = os.pathsep.join([str(site), *filter(None, [base.get("PYTHONPATH")])])
    for user, expected in ((None, "1"), ("3", "3")):
        env = base if user is None else {**base, "OPENBLAS_NUM_THREADS": user}
        done = subprocess.run([sys.executable, "-c", probe], env=env, capture_output=True, text=True, timeout=120)
        assert done.returncode == 0 and done.stdout.split() == [expected], (user, done.stdout, done.stderr[-2000:])


def test_installed_policy_loads(share) -> None:
    from marsnav.deploy.policy import load_deployed_policy

    policy = load_deployed_policy(str(share / "models" / "ppo_cbf_f1.npz"))
    assert np.isfinite(policy.act(np.zeros((1, len(policy.observation_names))))).all()


# --- the launch files' plans, from the installed share --------------------------------------------

def launch_module(sourced: Path, name: str) -> ModuleType:
    return load_module(sourced / "marsnav_ros" / "share" / "marsnav_ros" / "launch" / name)


@pytest.mark.parametrize("name", LAUNCH_FILES)
def test_every_launch_argument_defaults_to_the_installed_share(sourced, share, name) -> None:
    module = launch_module(sourced, name)
    plan = getattr(module, "nodes_launch", module)  # sim and gazebo share nodes.launch.py's plan
    assert plan.share_directory() == share
    arguments = module.arguments(share)
    for argument, (default, description) in arguments.items():
        assert description, argument
        if "/" in default:
            assert Path(default).is_file() and Path(default).resolve().is_relative_to(share.resolve()), (argument, default)
    assert {"policy", "params_file", "log", "use_sim_time"} <= set(arguments)
    assert Path(arguments["params_file"][0]).name == "marsnav.yaml"
    assert Path(arguments["policy"][0]).name == "ppo_cbf_f1.npz"


def test_launch_files_start_every_node_once(sourced, share) -> None:
    scripts = set(console_scripts())
    sim = launch_module(sourced, "sim.launch.py")
    nodes = launch_module(sourced, "nodes.launch.py")
    started = set(sim.parameters(defaults(sim.arguments(share))))
    assert started == scripts and started == set(NODE_EXECUTABLES) | {"command_watchdog"}
    assert set(nodes.parameters(defaults(nodes.arguments(share)))) == scripts - {"sim"}


def sim_cases(share: Path) -> list[dict[str, str]]:
    return [{}, {"backend": "kinematic", "lockstep": "false", "log": "/tmp/x/log.txt", "result": "r.json",
                 "video": "v.mp4", "policy": "straight_line", "use_sim_time": "true"},
            {"backend": "dart", "world": str(share / "worlds" / "mars_world_fortress.sdf")}]


@pytest.mark.parametrize("case", [0, 1, 2])
def test_sim_launch_gives_the_nodes_what_marsnav_deploy_gives_them(sourced, share, case) -> None:
    """Each node's parameters (the parameters file, then the run parameters, under ROS's
    precedence) are ``graph_parameters`` of the same inputs: the launch file and ``marsnav
    deploy`` start the same graph."""
    sim = launch_module(sourced, "sim.launch.py")
    values = defaults(sim.arguments(share), **sim_cases(share)[case])
    params_file = yaml.safe_load(Path(values["params_file"]).read_text())
    expected = graph_parameters(values["world"], values["policy"], values["log"], SystemConfig(),
                                result_path=values["result"], video_path=values["video"],
                                backend=values["backend"], lockstep=values["lockstep"] == "true")
    plan = sim.parameters(values)
    assert set(plan) == set(expected)
    for node, run in plan.items():
        got = effective_parameters(node, [params_file, sim.nodes_launch.overrides_document(node, run)])
        for name, value in expected[node].items():
            assert name in got, f"{node}: the launch file does not set {name}"
            assert got[name] == value and type(got[name]) is type(value), (node, name, got[name], value)


@pytest.mark.parametrize("gazebo", ["harmonic", "fortress"])
def test_gazebo_launch_picks_the_world_and_bridge_of_the_gazebo_release(sourced, share, gazebo) -> None:
    module = launch_module(sourced, "gazebo.launch.py")
    values = module.resolve(defaults(module.arguments(share), gazebo=gazebo), share)
    world = share / "worlds" / ("mars_world.sdf" if gazebo == "harmonic" else "mars_world_fortress.sdf")
    assert values["world"] == str(world)
    assert values["bridge_config"] == str(share / "config" / f"bridge_{gazebo}.yaml")
    # ros_gz_sim's gz_sim.launch.py: gz_version < 7 runs `ign gazebo`, else `gz sim`.
    assert module.gz_sim_arguments(values) == {"gz_args": f"-r {world}", "on_exit_shutdown": "true",
                                               "gz_version": {"harmonic": "8", "fortress": "6"}[gazebo]}
    assert module.bridge_parameters(values) == [{"config_file": values["bridge_config"]}]
    # The marsnav nodes beside Gazebo: those of marsnav deploy but the sim, on sim time.
    params_file = yaml.safe_load(Path(values["params_file"]).read_text())
    expected = graph_parameters(str(world), values["policy"], values["log"], SystemConfig())
    plan = module.nodes_launch.parameters(values)
    assert set(plan) == set(expected) - {"sim"}
    for node, run in plan.items():
        got = effective_parameters(node, [params_file, module.nodes_launch.overrides_document(node, run)])
        assert got["use_sim_time"] is True
        assert {k: got[k] for k in CONFIG_DEFAULTS} == CONFIG_DEFAULTS, node  # the same configuration
        for name, value in expected[node].items():
            assert got[name] == value and type(got[name]) is type(value), (node, name, got[name], value)


def test_a_given_world_and_bridge_config_are_used_as_given(sourced, share, tmp_path) -> None:
    module = launch_module(sourced, "gazebo.launch.py")
    world, bridge = tmp_path / "w.sdf", tmp_path / "b.yaml"
    world.write_text(FORTRESS_WORLD.read_text())
    bridge.write_text((PKG / "config" / "bridge_fortress.yaml").read_text())
    values = module.resolve(defaults(module.arguments(share), gazebo="fortress", world=str(world),
                                     bridge_config=str(bridge)), share)
    assert (values["world"], values["bridge_config"]) == (str(world), str(bridge))


@pytest.mark.parametrize(("given", "message"), [
    ({"gazebo": "garden"}, "launch argument gazebo must be one of harmonic, fortress, got 'garden'"),
    ({"world": "/nonexistent/w.sdf"}, "launch argument world: file not found: /nonexistent/w.sdf"),
    ({"bridge_config": "/nonexistent/b.yaml"}, "launch argument bridge_config: file not found"),
])
def test_gazebo_launch_refuses_a_bad_argument_by_name(sourced, share, given, message) -> None:
    module = launch_module(sourced, "gazebo.launch.py")
    with pytest.raises(ValueError, match=re.escape(message)):
        module.resolve(defaults(module.arguments(share), **given), share)


def test_a_bad_boolean_argument_is_refused_by_name(sourced, share) -> None:
    sim = launch_module(sourced, "sim.launch.py")
    with pytest.raises(ValueError, match="launch argument lockstep must be true or false, got 'yes'"):
        sim.parameters(defaults(sim.arguments(share), lockstep="yes"))


@pytest.mark.parametrize(("executables", "expected"), [
    ({"gz"}, "harmonic"), ({"ign"}, "fortress"), ({"gz", "ign"}, "harmonic"), (set(), "harmonic")])
def test_gazebo_defaults_from_the_installed_executable(sourced, share, tmp_path, monkeypatch,
                                                       executables, expected) -> None:
    """``shutil.which`` on a PATH holding only the given executables."""
    module = launch_module(sourced, "gazebo.launch.py")
    for name in executables:
        path = tmp_path / name
        path.write_text("#!/bin/sh\n")
        path.chmod(0o755)
    monkeypatch.setenv("PATH", str(tmp_path))
    assert module.default_gazebo() == expected
    assert module.arguments(share)["gazebo"][0] == expected


# --- the launch descriptions, where launch is installed (a ROS installation) ----------------------

def visited(share: Path, name: str, given: dict[str, str]) -> list:
    """The actions a launch file's description produces for the arguments ``given`` (the
    arguments declared, the opaque functions run), as ``ros2 launch`` would."""
    from launch import LaunchContext
    from launch.actions import DeclareLaunchArgument, OpaqueFunction
    from launch.launch_description_sources import PythonLaunchDescriptionSource

    description = PythonLaunchDescriptionSource(str(share / "launch" / name)).get_launch_description(LaunchContext())
    context = LaunchContext()
    context.launch_configurations.update(given)
    actions = []
    for entity in description.entities:
        if isinstance(entity, DeclareLaunchArgument):
            entity.visit(context)
        elif isinstance(entity, OpaqueFunction):
            actions += entity.visit(context) or []
    return actions, context


@pytest.mark.parametrize(("name", "given"), [("sim.launch.py", {}), ("sim.launch.py", {"backend": "kinematic"}),
                                             ("nodes.launch.py", {})])
def test_launch_description_starts_the_planned_nodes(sourced, share, name, given) -> None:
    pytest.importorskip("launch_ros", reason="launch and launch_ros come with ROS (no wheels)")
    from launch_ros.actions import Node

    actions, context = visited(share, name, given)
    module = launch_module(sourced, name)
    plan = module.parameters(defaults(module.arguments(share), **given))
    nodes = [a for a in actions if isinstance(a, Node)]
    assert [n.node_executable for n in nodes] == list(plan)
    for node in nodes:
        node._perform_substitutions(context)
        assert node.node_package == "marsnav_ros" and node.node_name.endswith(node.node_executable)
        files = [Path(path) for path, _is_file in node._Node__expanded_parameter_arguments]
        assert files[0] == share / "config" / "marsnav.yaml"
        assert yaml.safe_load(files[1].read_text()) == {node.node_executable: {"ros__parameters": plan[node.node_executable]}}


@pytest.mark.parametrize("gazebo", ["harmonic", "fortress"])
def test_gazebo_launch_description_includes_gz_sim_and_the_bridge(sourced, share, gazebo) -> None:
    pytest.importorskip("launch_ros", reason="launch and launch_ros come with ROS (no wheels)")
    from ament_index_python.packages import PackageNotFoundError, get_package_share_directory
    from launch.actions import IncludeLaunchDescription
    from launch.utilities import perform_substitutions
    from launch_ros.actions import Node

    try:
        gz_sim = Path(get_package_share_directory("ros_gz_sim")) / "launch" / "gz_sim.launch.py"
    except PackageNotFoundError:
        pytest.skip("ros_gz_sim is not installed (ros-$ROS_DISTRO-ros-gz)")
    actions, context = visited(share, "gazebo.launch.py", {"gazebo": gazebo})
    module = launch_module(sourced, "gazebo.launch.py")
    values = module.resolve(defaults(module.arguments(share), gazebo=gazebo), share)
    include, bridge, *ours = actions
    assert isinstance(include, IncludeLaunchDescription)
    location = include.launch_description_source._LaunchDescriptionSource__location  # before it is loaded
    assert perform_substitutions(context, location) == str(gz_sim)
    assert dict(include.launch_arguments) == module.gz_sim_arguments(values)
    assert isinstance(bridge, Node) and (bridge.node_package, bridge.node_executable) == ("ros_gz_bridge", "parameter_bridge")
    assert [n.node_executable for n in ours] == list(module.nodes_launch.parameters(values))


# --- docs/ROS.md: what make test-jazzy runs -------------------------------------------------------

def fenced_after(text: str, marker: str) -> list[str]:
    """The command lines of the first fenced block after ``marker`` (comments dropped)."""
    block = re.search(re.escape(marker) + r".*?```bash\n(.*?)```", text, re.S)
    assert block, f"docs/ROS.md has no fenced block after {marker!r}"
    lines = [line.split("  #")[0].rstrip() for line in block.group(1).splitlines()]
    return [line for line in lines if line and not line.startswith("#")]


@pytest.mark.skipif(shutil.which("make") is None, reason="needs make")
def test_docs_list_exactly_what_make_test_jazzy_runs() -> None:
    ros_tests = " ".join(sorted(str(p.relative_to(ROOT)) for p in ROOT.glob("tests/test_*.py")
                                if "pytest.mark.ros" in p.read_text()))
    documented = [line.replace("$(grep -l 'pytest.mark.ros' tests/test_*.py)", ros_tests)
                  for line in fenced_after((ROOT / "docs" / "ROS.md").read_text(), "<!-- make test-jazzy -->")]
    # Run by make itself (make test-jazzy), the child must not inherit the parent's flags.
    env = {k: v for k, v in os.environ.items() if k not in ("MAKEFLAGS", "MFLAGS", "MAKELEVEL", "MAKEOVERRIDES")}
    dry = subprocess.run(["make", "--no-print-directory", "-n", "-B", "test-jazzy"], cwd=ROOT,
                         capture_output=True, text=True, timeout=60, env=env)
    assert dry.returncode == 0, dry.stderr
    recipe = [line for line in dry.stdout.splitlines() if not line.startswith("touch ")]
    assert documented == recipe


# --- docs/ROS.md: the marsnav deploy runs of the tests ---------------------------------------------

def deploy_runs(module: str) -> dict[str, tuple[str, ...]]:
    """The ``DEPLOY_RUNS`` table of ``tests/<module>.py``, read from its source (a literal)."""
    tree = ast.parse((ROOT / "tests" / f"{module}.py").read_text())
    for node in tree.body:
        if isinstance(node, ast.AnnAssign) and getattr(node.target, "id", None) == "DEPLOY_RUNS":
            return ast.literal_eval(node.value)
    raise AssertionError(f"tests/{module}.py has no DEPLOY_RUNS")


@pytest.mark.parametrize("module", ["test_faults_ros", "test_deploy", "test_graph_guard"])
def test_docs_list_exactly_the_deploy_runs_of_the_tests(module: str) -> None:
    documented = fenced_after((ROOT / "docs" / "ROS.md").read_text(), f"<!-- tests/{module}.py runs -->")
    runs = {" ".join(["marsnav deploy", *flags]) for flags in deploy_runs(module).values()}
    assert sorted(documented) == sorted(runs)
