"""Parameters of the ROS nodes: defaults, validation, and the graph's one parameter set.

Every node declares the whole system configuration as ROS parameters under its dotted keys
(``env.speed_m_s``, ``rover.align_tolerance_deg``, ``filter.mode``, ...), with
:class:`~marsnav.system.SystemConfig`'s defaults, so ``config/marsnav.yaml`` (nested sections
under ``ros__parameters``) and ``--ros-args -p filter.mode:=assignment`` set the same settings
the command line's ``--config`` does. Besides those, each node has a few run parameters
(the world file, the policy, the log). ``sim.launch.py`` and the ``marsnav deploy`` orchestrator
both call :func:`graph_parameters`, so the processes started here get exactly the parameters
``ros2 launch`` would give them. Validation lives here (not in the nodes) so that it is tested
without ROS.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from marsnav import rover_spec
from marsnav.deploy.simcore import BACKENDS
from marsnav.env.scenario import Scenario
from marsnav.system.config import SystemConfig

NODE_EXECUTABLES = ("obstacle_detector", "motion_command", "sim")

TOPICS = {
    "pose": rover_spec.POSE_TOPIC,
    "cmd_vel": rover_spec.CMD_VEL_TOPIC,
    "distance": "/distance_of_closest_obstacle",
    "direction": "/direction_of_closest_obstacle",
    "clock": "/clock",
}

CONFIG_DEFAULTS: dict[str, Any] = SystemConfig().flat()
"""Every setting of the system configuration, by dotted key: declared by every node."""

# Run parameters. Types matter: ROS parameters are typed by their default.
OBSTACLE_DETECTOR_DEFAULTS: dict[str, Any] = {
    "world_file": "",            # read boulders from this SDF world when set
    "obstacles": [0.0],          # flat [x1, y1, x2, y2, ...] when no world file (placeholder: unset)
}

MOTION_COMMAND_DEFAULTS: dict[str, Any] = {
    "world_file": "",            # read the target and the boulders from this SDF world when set
    "target": [0.0],             # [x, y] when no world file (placeholder: unset)
    "obstacles": [0.0],          # flat [x1, y1, ...] for the safety filter when no world file
    "policy": "",                # exported policy .npz, or "straight_line"
    "stale_cycles": 2,           # stop when no fresh pose and obstacle data for this many periods
    "log_path": "rover_log.txt",
}

SIM_DEFAULTS: dict[str, Any] = {
    "world_file": "",
    "backend": "physics",        # "physics" (MuJoCo from the SDF, F2), "dart" (Gazebo's engine), "kinematic" (F1)
    "scenario_json": "",         # the scenario when there is no world file (kinematic backend)
    "initial_yaw_rad": 0.0,
    "lockstep": True,
    "lockstep_timeout_s": 2.0,   # wall time to wait for a command before holding the last one
    "dropped_wait_s": 0.3,       # wall time to wait for a watchdog command after a dropped pose
    "real_time_factor": 1.0,     # without lockstep
    "max_missing_commands": 8,   # end the episode when the controller is gone this long
    "drop_fraction": 0.0,
    "delay_cycles": 0,
    "fault_seed": 0,
    "expected_nodes_timeout_s": 30.0,
    "result_path": "",
    "video_path": "",
    "video_fps": 5,
}


def config_of(params: Mapping[str, Any]) -> SystemConfig:
    """The system configuration a node's parameters describe (``ConfigError`` names a bad key)."""
    return SystemConfig.from_flat({key: params[key] for key in CONFIG_DEFAULTS if key in params},
                                  "ROS parameters")


def _number(params: Mapping[str, Any], name: str) -> float:
    value = params[name]
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise ValueError(f"parameter {name} must be a finite number, got {value!r}")
    return float(value)


def _positive(params: Mapping[str, Any], name: str, reason: str) -> float:
    value = _number(params, name)
    if value <= 0:
        raise ValueError(f"parameter {name} must be > 0 ({reason}), got {value!r}")
    return value


def _obstacles(params: Mapping[str, Any]) -> None:
    flat = list(params["obstacles"])
    if not params["world_file"] and (len(flat) < 2 or len(flat) % 2):
        raise ValueError("parameter obstacles must be a flat list [x1, y1, x2, y2, ...] with at "
                         f"least one obstacle (or set world_file), got {flat!r}")


def validate_motion_command(params: Mapping[str, Any]) -> None:
    """Raise ``ValueError`` with the reason for the first invalid parameter."""
    config_of(params)
    stale = params["stale_cycles"]
    if isinstance(stale, bool) or not isinstance(stale, int) or stale < 1:
        raise ValueError(f"parameter stale_cycles must be an integer >= 1, got {stale!r}")
    if not params["policy"]:
        raise ValueError("parameter policy is required: an exported policy .npz or 'straight_line'")
    if not params["world_file"] and len(params["target"]) != 2:
        raise ValueError(f"parameter target must be [x, y] (or set world_file), got {list(params['target'])!r}")
    if not params["log_path"]:
        raise ValueError("parameter log_path must name the TXT log file")
    _obstacles(params)


def validate_obstacle_detector(params: Mapping[str, Any]) -> None:
    config_of(params)
    _obstacles(params)


def validate_sim(params: Mapping[str, Any]) -> None:
    config_of(params)
    if params["backend"] not in BACKENDS:
        raise ValueError(f"parameter backend must be one of {', '.join(BACKENDS)}, got {params['backend']!r}")
    if params["backend"] != "kinematic" and not params["world_file"]:
        raise ValueError(f"parameter world_file is required with the {params['backend']} backend")
    if not params["world_file"] and not params["scenario_json"]:
        raise ValueError("parameter world_file or scenario_json is required")
    for name, reason in (("lockstep_timeout_s", "a wait"), ("real_time_factor", "sim seconds per wall second")):
        _positive(params, name, reason)
    if _number(params, "dropped_wait_s") < 0:
        raise ValueError("parameter dropped_wait_s must be >= 0")
    drop = _number(params, "drop_fraction")
    if not (0.0 <= drop < 1.0):
        raise ValueError(f"parameter drop_fraction must be in [0, 1), got {drop!r}")
    for name in ("delay_cycles", "max_missing_commands", "video_fps"):
        value = params[name]
        if isinstance(value, bool) or not isinstance(value, int) or value < (0 if name == "delay_cycles" else 1):
            raise ValueError(f"parameter {name} must be a non-negative integer (>= 1 except "
                             f"delay_cycles), got {value!r}")


def graph_parameters(world_file: str, policy: str, log_path: str, config: SystemConfig, *,
                     result_path: str = "", video_path: str = "", backend: str = "physics",
                     lockstep: bool = True, use_sim_time: bool = True, scenario_json: str = "",
                     **sim_overrides: Any) -> dict[str, dict[str, Any]]:
    """Parameters of the three nodes for one deployment (what ``sim.launch.py`` passes)."""
    settings = config.flat()
    detector = {"world_file": world_file, "use_sim_time": use_sim_time, **settings}
    motion = {"world_file": world_file, "policy": policy, "log_path": log_path,
              "use_sim_time": use_sim_time, **settings}
    if not world_file and scenario_json:
        scenario = Scenario.from_dict(json.loads(Path(scenario_json).read_text()))
        detector["obstacles"] = motion["obstacles"] = [float(v) for v in scenario.boulders.reshape(-1)]
        motion["target"] = [float(v) for v in scenario.target]
    # The sim is the clock: it never follows /clock itself.
    sim = {"world_file": world_file, "backend": backend, "lockstep": lockstep, "use_sim_time": False,
           "result_path": result_path, "video_path": video_path, "scenario_json": scenario_json, **settings}
    sim.update(sim_overrides)
    return {"obstacle_detector": detector, "motion_command": motion, "sim": sim}


def ros_parameters_yaml(config: SystemConfig) -> str:
    """``config/marsnav.yaml``: the system configuration for every node (``/**``), nested by
    section under ``ros__parameters`` (ROS flattens them to the dotted keys the nodes declare),
    and the run defaults of ``motion_command`` and ``sim``. The shipped file is this text for
    ``SystemConfig()``."""
    import yaml

    document = {
        "/**": {"ros__parameters": config.to_dict()},
        "motion_command": {"ros__parameters": {"stale_cycles": MOTION_COMMAND_DEFAULTS["stale_cycles"]}},
        "sim": {"ros__parameters": {k: v for k, v in SIM_DEFAULTS.items()
                                    if k not in ("world_file", "scenario_json", "result_path", "video_path")}},
    }
    header = ("# Parameters of the marsnav_ros nodes: the system configuration (sections env, rover,\n"
              "# filter; see marsnav/system/config.py for what each setting means) and the run defaults.\n"
              "# Generated by marsnav.deploy.params.ros_parameters_yaml(SystemConfig()); a test keeps it so.\n"
              "# Per-run values (world_file, policy, log_path, result_path) come from the launch files.\n")
    return header + yaml.safe_dump(document, sort_keys=False, default_flow_style=False)


def to_ros_args(params: Mapping[str, Any]) -> list[str]:
    """``--ros-args -p name:=value ...`` for a node started as a plain process."""
    args = ["--ros-args"]
    for name, value in params.items():
        args += ["-p", f"{name}:={_yaml_value(value)}"]
    return args


def _yaml_value(value: Any) -> str:
    # ROS parses -p values as YAML: quote strings so that "1.0" or "" stay strings.
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, (int, float)):
        return repr(value)
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(_yaml_value(v) for v in value) + "]"
    text = str(value).replace("'", "''")
    return f"'{text}'"
