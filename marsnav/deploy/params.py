"""Parameters of the ROS nodes: defaults, validation, and the graph's one parameter set.

``sim.launch.py`` and the ``marsnav deploy`` orchestrator both call :func:`graph_parameters`, so
the processes started here get exactly the parameters ``ros2 launch`` would give them.
Validation lives here (not in the nodes) so that it is tested without ROS.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

NODE_EXECUTABLES = ("obstacle_detector", "motion_command", "sim")

TOPICS = {
    "pose": "/model/rover_blue/pose",
    "cmd_vel": "/rover_blue_cmd_vel",
    "distance": "/distance_of_closest_obstacle",
    "direction": "/direction_of_closest_obstacle",
    "clock": "/clock",
}

# Defaults: the assignment's values. Types matter: ROS parameters are typed by their default.
OBSTACLE_DETECTOR_DEFAULTS: dict[str, Any] = {
    "world_file": "",            # read boulders from this SDF world when set
    "obstacles": [0.0],          # flat [x1, y1, x2, y2, ...] when no world file (placeholder: unset)
    "boulder_radius_m": 1.0,
}

MOTION_COMMAND_DEFAULTS: dict[str, Any] = {
    "world_file": "",            # read the target and the boulders from this SDF world when set
    "target": [0.0],             # [x, y] when no world file (placeholder: unset)
    "obstacles": [0.0],          # flat [x1, y1, ...] for the safety filter when no world file (placeholder: unset)
    "policy": "",                # exported policy .npz, or "straight_line"
    "filter": "deployment",      # "deployment" (footprint-aware), "policy" (its training filter), "none"
    "gamma": 0.0,                # 0: keep the chosen filter's gamma; else in (0, 1]
    "speed_m_s": 0.5,
    "max_turn_rate_deg_s": 10.0,
    "align_tolerance_deg": 1.0,
    "boulder_radius_m": 1.0,
    "target_half_size_m": 1.0,
    "period_s": 1.0,
    "stale_cycles": 2,
    "log_path": "rover_log.txt",
}

SIM_DEFAULTS: dict[str, Any] = {
    "world_file": "",
    "backend": "physics",        # "physics" (MuJoCo from the SDF, F2) or "kinematic" (F1)
    "scenario_json": "",         # the scenario when there is no world file (kinematic backend)
    "initial_yaw_rad": 0.0,
    "period_s": 1.0,
    "lockstep": True,
    "lockstep_timeout_s": 2.0,   # wall time to wait for a command before holding the last one
    "dropped_wait_s": 0.3,       # wall time to wait for a watchdog command after a dropped pose
    "real_time_factor": 1.0,     # without lockstep
    "max_cycles": 618,
    "max_missing_commands": 8,   # end the episode when the controller is gone this long
    "drop_fraction": 0.0,
    "delay_cycles": 0,
    "fault_seed": 0,
    "expected_nodes_timeout_s": 30.0,
    "result_path": "",
    "video_path": "",
    "video_fps": 5,
}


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


def validate_motion_command(params: Mapping[str, Any]) -> None:
    """Raise ``ValueError`` with the reason for the first invalid parameter."""
    speed = _number(params, "speed_m_s")
    if speed < 0:
        raise ValueError(f"parameter speed_m_s must be >= 0 (a speed is a magnitude; the "
                         f"direction comes from the policy), got {speed!r}")
    if speed > 0.5:
        raise ValueError(f"parameter speed_m_s must not exceed the rover's 0.5 m/s limit, got {speed!r}")
    gamma = _number(params, "gamma")
    if gamma != 0.0 and not (0.0 < gamma <= 1.0):
        raise ValueError(f"parameter gamma must be in (0, 1] (the discrete-time CBF decay "
                         f"h(x') >= (1 - gamma) h(x); 0 keeps the filter's own), got {gamma!r}")
    rate = _positive(params, "max_turn_rate_deg_s", "the rover could never turn")
    if rate > 10.0:
        raise ValueError(f"parameter max_turn_rate_deg_s must not exceed the rover's 10 deg/s, got {rate!r}")
    tol = _positive(params, "align_tolerance_deg", "the rover would never be aligned")
    if tol >= 180.0:
        raise ValueError(f"parameter align_tolerance_deg must be below 180, got {tol!r}")
    _positive(params, "period_s", "the control period")
    _positive(params, "target_half_size_m", "the target square")
    if _number(params, "boulder_radius_m") < 0:
        raise ValueError("parameter boulder_radius_m must be >= 0")
    stale = params["stale_cycles"]
    if isinstance(stale, bool) or not isinstance(stale, int) or stale < 1:
        raise ValueError(f"parameter stale_cycles must be an integer >= 1, got {stale!r}")
    if params["filter"] not in ("policy", "deployment", "none"):
        raise ValueError(f"parameter filter must be one of policy, deployment, none; got {params['filter']!r}")
    if not params["policy"]:
        raise ValueError("parameter policy is required: an exported policy .npz or 'straight_line'")
    if not params["world_file"] and len(params["target"]) != 2:
        raise ValueError(f"parameter target must be [x, y] (or set world_file), got {list(params['target'])!r}")
    if not params["log_path"]:
        raise ValueError("parameter log_path must name the TXT log file")
    flat = list(params["obstacles"])
    if not params["world_file"] and len(flat) > 1 and len(flat) % 2:
        raise ValueError("parameter obstacles must be a flat list [x1, y1, x2, y2, ...] (or set "
                         f"world_file), got {flat!r}")


def validate_obstacle_detector(params: Mapping[str, Any]) -> None:
    if _number(params, "boulder_radius_m") < 0:
        raise ValueError("parameter boulder_radius_m must be >= 0")
    if not params["world_file"]:
        flat = list(params["obstacles"])
        if len(flat) < 2 or len(flat) % 2:
            raise ValueError("parameter obstacles must be a flat list [x1, y1, x2, y2, ...] with at "
                             f"least one obstacle (or set world_file), got {flat!r}")


def validate_sim(params: Mapping[str, Any]) -> None:
    if params["backend"] not in ("physics", "kinematic"):
        raise ValueError(f"parameter backend must be physics or kinematic, got {params['backend']!r}")
    if params["backend"] == "physics" and not params["world_file"]:
        raise ValueError("parameter world_file is required with the physics backend")
    if not params["world_file"] and not params["scenario_json"]:
        raise ValueError("parameter world_file or scenario_json is required")
    for name, reason in (("period_s", "the control period"), ("lockstep_timeout_s", "a wait"),
                         ("real_time_factor", "sim seconds per wall second")):
        _positive(params, name, reason)
    if _number(params, "dropped_wait_s") < 0:
        raise ValueError("parameter dropped_wait_s must be >= 0")
    drop = _number(params, "drop_fraction")
    if not (0.0 <= drop < 1.0):
        raise ValueError(f"parameter drop_fraction must be in [0, 1), got {drop!r}")
    for name in ("delay_cycles", "max_cycles", "max_missing_commands", "video_fps"):
        value = params[name]
        if isinstance(value, bool) or not isinstance(value, int) or value < (0 if name == "delay_cycles" else 1):
            raise ValueError(f"parameter {name} must be a non-negative integer (>= 1 except "
                             f"delay_cycles), got {value!r}")


def graph_parameters(world_file: str, policy: str, log_path: str, *, result_path: str = "",
                     video_path: str = "", backend: str = "physics", lockstep: bool = True,
                     use_sim_time: bool = True, filter_mode: str = "deployment",
                     scenario_json: str = "", **sim_overrides: Any) -> dict[str, dict[str, Any]]:
    """Parameters of the three nodes for one deployment (what ``sim.launch.py`` passes)."""
    detector = {"world_file": world_file, "use_sim_time": use_sim_time}
    motion = {"world_file": world_file, "policy": policy, "log_path": log_path,
              "filter": filter_mode, "use_sim_time": use_sim_time}
    if not world_file and scenario_json:
        import json
        from pathlib import Path

        from marsnav.env.scenario import Scenario

        scenario = Scenario.from_dict(json.loads(Path(scenario_json).read_text()))
        detector["obstacles"] = motion["obstacles"] = [float(v) for v in scenario.boulders.reshape(-1)]
        motion["target"] = [float(v) for v in scenario.target]
    # The sim is the clock: it never follows /clock itself.
    sim = {"world_file": world_file, "backend": backend, "lockstep": lockstep, "use_sim_time": False,
           "result_path": result_path, "video_path": video_path, "scenario_json": scenario_json}
    sim.update(sim_overrides)
    return {"obstacle_detector": detector, "motion_command": motion, "sim": sim}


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
