"""Parameters of the ROS nodes: defaults, validation, and the graph's one parameter set.

Every node declares the whole system configuration as ROS parameters under its dotted keys
(``env.speed_m_s``, ``rover.align_tolerance_deg``, ``filter.mode``, ...), with
:class:`~marsnav.system.SystemConfig`'s defaults, so ``config/marsnav.yaml`` (nested sections
under ``ros__parameters``) and ``--ros-args -p filter.mode:=assignment`` set the same settings
the command line's ``--config`` does. Besides those, each node has a few run parameters
(the world file, the policy, the log). ``sim.launch.py`` and the ``marsnav deploy`` orchestrator
both give the nodes :func:`graph_parameters`, so the processes started here get exactly the
parameters ``ros2 launch`` would give them. A parameter a node does not declare is refused by
name (:func:`check_declared`): rclpy would silently ignore it. Validation lives here (not in the
nodes) so that it is tested without ROS.
"""

from __future__ import annotations

import json
import math
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

import yaml

from marsnav import rover_spec
from marsnav.deploy.graph_guard import CMD_VEL_PUBLISHERS, STOP_PUBLISHERS, check_allowed
from marsnav.env.scenario import Scenario
from marsnav.system.config import SystemConfig
from marsnav.system.sections import DisturbanceConfig

NODE_EXECUTABLES = ("obstacle_detector", "motion_command", "command_watchdog", "sim")
"""The package's nodes (node name = executable name), in the order ``marsnav deploy`` starts them."""
EPISODE_STARTED = "episode started"
"""What the sim node logs once the graph is up and the first command came back; ``marsnav deploy``
waits for it in the sim's log."""

TOPICS = {
    "pose": rover_spec.POSE_TOPIC,
    "cmd_vel": rover_spec.CMD_VEL_TOPIC,
    "distance": "/distance_of_closest_obstacle",
    "direction": "/direction_of_closest_obstacle",
    "clock": "/clock",
    "stop_cmd_vel": rover_spec.CMD_VEL_TOPIC + "_stop",
}
"""The graph's topics. ``stop_cmd_vel`` carries only the command watchdog's zero Twists: a topic
of their own, so that every subscriber knows a safety stop from a controller command by the topic
it came on (the publisher of a message is not known on every ROS distribution: Jazzy's message
info has no publisher GID). The Gazebo bridge maps it onto the same Gazebo topic as ``cmd_vel``
(DiffDrive's), and the sim node subscribes both."""

CONFIG_DEFAULTS: dict[str, Any] = SystemConfig().flat()
"""Every setting of the system configuration, by dotted key: declared by every node."""

COMMAND_GRACE_S = 0.2
"""How late a velocity command may be beyond one control period before it counts as stale (s,
sim time): the command watchdog publishes a zero Twist, and the sim node treats the held command
as zero, once no fresh command came for ``env.dt_s + command_grace_s`` (1.2 s with the defaults:
the rover is stopped within 1.2 s of a silent controller). The grace absorbs the controller's
compute and transport jitter; a command every period is never stale. Both nodes take it as the
run parameter ``command_grace_s`` (``graph_parameters`` gives them the same value)."""

COMMAND_DELIVERY_WALL_S = 0.2
"""How long (s, wall time) the command watchdog lets a stale verdict stand before it stops the
rover: a bound on how much later than a clock message a command published before it can arrive,
on a loaded machine (:class:`marsnav.deploy.watchdogs.CommandWatchdog`). The sim node's own rule
(the held command counts as zero after ``env.dt_s + command_grace_s`` of sim time) needs no such
bound; in a Gazebo deployment, where the watchdog is the only stage, the rover is stopped within
``env.dt_s + command_grace_s`` of sim time plus this much wall time."""

MAX_FAILED_CYCLES = 3
"""Consecutive failed cycles (no decision: a policy that returns NaN/inf or raises, a failing
filter, non-finite obstacle data) after which ``motion_command`` ends the run with a fault (its
``max_failed_cycles`` parameter; :class:`marsnav.deploy.motion.MotionCore`'s default). Each failed
cycle commands zero, so the rover stands while they are counted; one bad cycle is survived (an
input glitch), a policy broken for good ends the run in seconds instead of standing until the
episode's time limit."""

BACKENDS = ("physics", "dart", "kinematic")
"""The sim node's rovers (its ``backend`` parameter): MuJoCo physics (F2), DART physics (F2), F1
kinematics (:func:`marsnav.deploy.simcore.make_backend`)."""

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
    "trusted_keys": "",          # public key files (os.pathsep-separated) the policy must be signed by
    "stale_cycles": 2,           # input older than this many periods is stale (logged, flagged)
    "max_failed_cycles": MAX_FAILED_CYCLES,  # end the run (exit 1) after this many cycles in a row without a decision
    "log_path": "rover_log.txt",
}

COMMAND_WATCHDOG_DEFAULTS: dict[str, Any] = {
    "command_grace_s": COMMAND_GRACE_S,  # stale after env.dt_s + this without a fresh command
    "cmd_vel_publishers": list(CMD_VEL_PUBLISHERS),  # the only nodes that may publish on cmd_vel
    "stop_publishers": list(STOP_PUBLISHERS),        # ... and on cmd_vel_stop (graph_guard)
}

SIM_DEFAULTS: dict[str, Any] = {
    "world_file": "",
    "backend": "physics",        # "physics" (MuJoCo from the SDF, F2), "dart" (Gazebo's engine), "kinematic" (F1)
    "scenario_json": "",         # the scenario when there is no world file (kinematic backend)
    "initial_yaw_rad": 0.0,
    "lockstep": True,            # false: free-running at real_time_factor, /clock every physics step
    "lockstep_timeout_s": 2.0,   # wall time to wait for a command before holding the last one
    "dropped_wait_s": 0.05,      # wall time to wait for a (late) command after a dropped pose
    "real_time_factor": 1.0,     # free-running: sim seconds per wall second
    "command_latency_ms": 0.0,   # every command takes effect this long after it arrived (sim time)
    "command_grace_s": COMMAND_GRACE_S,  # a command older than env.dt_s + this counts as zero
    "require_watchdog": True,    # do not start the episode before the command watchdog is up
    "cmd_vel_publishers": list(CMD_VEL_PUBLISHERS),  # any other publisher on cmd_vel: rover stopped, exit 1
    "stop_publishers": list(STOP_PUBLISHERS),        # ... the same on cmd_vel_stop (graph_guard)
    "max_missing_commands": 8,   # end the episode when the controller is gone this long
    "drop_fraction": 0.0,
    "delay_cycles": 0,
    "fault_seed": 0,
    "expected_nodes_timeout_s": 30.0,
    "result_path": "",
    "states_path": "",           # recorded physics states for a video rendered by another process
    "video_path": "",            # render the MP4 here at the end (ros2 launch; marsnav deploy renders itself)
    "video_fps": 30,             # film frames per second (marsnav.sim.film.FILM_FPS)
    "video_speedup": 4,          # sim seconds per film second (marsnav.sim.film.FILM_SPEED)
}

PER_RUN_SIM_PARAMETERS = ("world_file", "scenario_json", "result_path", "states_path", "video_path")
"""Sim parameters that name this run's files (given by the launch file or ``marsnav deploy``)."""

RENAMED_PARAMETERS: dict[str, str] = {
    "speed_m_s": "env.speed_m_s",
    "period_s": "env.dt_s",
    "filter": "filter.mode",
    "max_cycles": "env.max_steps (the deployed cycle limit is derived from it)",
    "gamma": "filter.gamma",
    "boulder_radius_m": "env.boulder_radius_m",
    "target_half_size_m": "env.target_half_size_m",
    "max_turn_rate_deg_s": "rover.max_turn_rate_deg_s",
    "align_tolerance_deg": "rover.align_tolerance_deg",
    "video_frames_per_s": "video_fps and video_speedup",
}
"""Parameters of earlier versions of the nodes, and what replaced them."""

RUN_DEFAULTS: dict[str, dict[str, Any]] = {
    "obstacle_detector": OBSTACLE_DETECTOR_DEFAULTS,
    "motion_command": MOTION_COMMAND_DEFAULTS,
    "command_watchdog": COMMAND_WATCHDOG_DEFAULTS,
    "sim": SIM_DEFAULTS,
}
"""Each node's run parameters (besides the system configuration and ``use_sim_time``)."""


def config_of(params: Mapping[str, Any]) -> SystemConfig:
    """The system configuration a node's parameters describe (``ConfigError`` names a bad key)."""
    return SystemConfig.from_flat({key: params[key] for key in CONFIG_DEFAULTS if key in params},
                                  "ROS parameters")


DISTURBANCE_KEYS = tuple(key for key in CONFIG_DEFAULTS if key.startswith("disturbance."))
"""The ``disturbance.*`` parameters: the sim node's alone (it injects them); the deployed nodes
refuse a non-neutral one (:func:`refuse_disturbance`)."""


def refuse_disturbance(node: str, params: Mapping[str, Any]) -> None:
    """``ValueError`` naming the first ``disturbance.*`` parameter of ``node`` (``motion_command``,
    ``obstacle_detector``, ``command_watchdog``: the nodes a real rover runs) that is not neutral.
    A disturbance is injected by the simulator (the ``sim`` node, or a test bench), never by the
    controller: given to a deployed node it is a mistake, and taking it silently would either
    disturb a real rover or run undisturbed while the user thinks otherwise. ``disturbance.seed``
    alone disturbs nothing and is accepted."""
    neutral = DisturbanceConfig()
    for key in DISTURBANCE_KEYS:
        name = key.partition(".")[2]
        if name != "seed" and key in params and params[key] != getattr(neutral, name):
            raise ValueError(f"parameter {key} is {params[key]!r}, but {node} never injects a disturbance: "
                             f"disturbances are the sim node's parameters (leave {key} at "
                             f"{getattr(neutral, name)!r} here)")


def controller_settings(config: SystemConfig) -> dict[str, Any]:
    """``config.flat()`` with the disturbance section neutral: what the deployed nodes get (the
    sim node alone gets ``config``'s disturbances, and injects them)."""
    return config.replace(disturbance=DisturbanceConfig()).flat()


def check_declared(node: str, given: Iterable[str], declared: Iterable[str]) -> None:
    """Refuse, by name, a parameter given to ``node`` (``-p`` or a parameters file) that it does
    not declare: rclpy would ignore it without a word, and the node would run on a default the
    user thought they had changed. Raises ``ValueError`` naming the parameter and what to use."""
    known = set(declared)
    for name in sorted(set(given) - known):
        raise ValueError(f"parameter {name} is not a parameter of {node} (ROS would silently ignore it): "
                         f"{_replacement(name, node)}")


def _replacement(name: str, node: str) -> str:
    if name in RENAMED_PARAMETERS:
        return f"use {RENAMED_PARAMETERS[name]}"
    settings = [key for key in CONFIG_DEFAULTS if key.rsplit(".", 1)[-1] == name]
    if settings:
        return f"use {' or '.join(settings)}"
    owners = [other for other, defaults in RUN_DEFAULTS.items() if name in defaults and other != node]
    if owners:
        return f"it is a parameter of {' and '.join(owners)}"
    run = ", ".join(RUN_DEFAULTS.get(node, {})) or "none"
    return f"{node} takes the system settings (env.*, rover.*, filter.*), use_sim_time and: {run}"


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


def command_timeout_s(params: Mapping[str, Any]) -> float:
    """``env.dt_s + command_grace_s``: how long a command stays fresh (s); ``ValueError`` for a
    grace that is negative or a whole period or more (a missed cycle would go unnoticed)."""
    config = config_of(params)
    grace = _number(params, "command_grace_s")
    if not (0.0 <= grace < config.env.dt_s):
        raise ValueError(f"parameter command_grace_s must be >= 0 and below one control period "
                         f"(env.dt_s = {config.env.dt_s:g} s), got {grace!r}")
    return config.env.dt_s + grace


def max_command_latency_ms(config: SystemConfig) -> float:
    """The bound (exclusive) of an injected command latency: one control period, in ms. A
    command that takes effect a period or more after it was sent acts on the next pose's cycle
    (the controller would steer from a pose it never saw), and an absurd one (``1e9``) leaves
    the rover waiting for commands that never take effect until the cycle limit."""
    return config.env.dt_s * 1000.0


PROGRESS_GRACE_S = 10.0
"""Wall seconds added to :func:`sim_progress_bound_s` for a loaded machine (start-up of a
period's physics, a slow disk, a process not scheduled for a moment)."""


def sim_progress_bound_s(parameters: Mapping[str, Mapping[str, Any]]) -> float:
    """Wall seconds within which a running episode shows progress: a new row of
    ``motion_command``'s log (one per pose the sim publishes, a flagged one when the cycle's
    input is missing), or the sim ending the episode. The longest legitimate silence is the
    controller gone (stopped, killed) for ``max_missing_commands`` periods before the sim ends
    the episode ``stalled``, plus ``stale_cycles`` periods before ``motion_command`` flags a
    missing input, plus the last command's wait and the result's writing: each period waits at
    most ``lockstep_timeout_s`` in lockstep, and takes ``env.dt_s / real_time_factor`` (or the
    final ``lockstep_timeout_s`` wait) free-running. Longer, with the sim still running, the
    sim is hung (a stopped process, a deadlock)."""
    sim, motion = parameters["sim"], parameters.get("motion_command", {})
    merged = {**SIM_DEFAULTS, **sim}
    config = config_of(merged)
    wait_s = float(merged["lockstep_timeout_s"])
    if not merged["lockstep"]:
        wait_s = max(wait_s, config.env.dt_s / float(merged["real_time_factor"]))
    periods = int(merged["max_missing_commands"]) + int(motion.get("stale_cycles",
                                                                   MOTION_COMMAND_DEFAULTS["stale_cycles"])) + 2
    return periods * wait_s + PROGRESS_GRACE_S


def both_latencies(command_latency_ms: float, command_latency_s: float) -> str:
    """Why a sim refuses ``command_latency_ms`` beside ``disturbance.command_latency_s``."""
    return (f"command_latency_ms ({command_latency_ms:g} ms) and disturbance.command_latency_s "
            f"({command_latency_s:g} s) are both set: they are the one command latency at the sim; set only one")


def validate_motion_command(params: Mapping[str, Any]) -> None:
    """Raise ``ValueError`` with the reason for the first invalid parameter."""
    config_of(params)
    refuse_disturbance("motion_command", params)
    stale = params["stale_cycles"]
    if isinstance(stale, bool) or not isinstance(stale, int) or stale < 1:
        raise ValueError(f"parameter stale_cycles must be an integer >= 1, got {stale!r}")
    failed = params["max_failed_cycles"]
    if isinstance(failed, bool) or not isinstance(failed, int) or failed < 1:
        raise ValueError(f"parameter max_failed_cycles must be an integer >= 1, got {failed!r}")
    if not params["policy"]:
        raise ValueError("parameter policy is required: an exported policy .npz or 'straight_line'")
    if not params["world_file"] and len(params["target"]) != 2:
        raise ValueError(f"parameter target must be [x, y] (or set world_file), got {list(params['target'])!r}")
    if not params["log_path"]:
        raise ValueError("parameter log_path must name the TXT log file")
    _obstacles(params)


def validate_obstacle_detector(params: Mapping[str, Any]) -> None:
    config_of(params)
    refuse_disturbance("obstacle_detector", params)
    _obstacles(params)


def _publishers(params: Mapping[str, Any]) -> None:
    for name in ("cmd_vel_publishers", "stop_publishers"):
        check_allowed(params[name], name)


def validate_command_watchdog(params: Mapping[str, Any]) -> None:
    command_timeout_s(params)
    refuse_disturbance("command_watchdog", params)
    _publishers(params)


def validate_sim(params: Mapping[str, Any]) -> None:
    command_timeout_s(params)
    _publishers(params)
    if params["backend"] not in BACKENDS:
        raise ValueError(f"parameter backend must be one of {', '.join(BACKENDS)}, got {params['backend']!r}")
    if params["backend"] != "kinematic" and not params["world_file"]:
        raise ValueError(f"parameter world_file is required with the {params['backend']} backend")
    if not params["world_file"] and not params["scenario_json"]:
        raise ValueError("parameter world_file or scenario_json is required")
    for name, reason in (("lockstep_timeout_s", "a wait"), ("real_time_factor", "sim seconds per wall second")):
        _positive(params, name, reason)
    for name in ("dropped_wait_s", "command_latency_ms"):
        if _number(params, name) < 0:
            raise ValueError(f"parameter {name} must be >= 0, got {params[name]!r}")
    max_latency_ms = max_command_latency_ms(config_of(params))
    if params["command_latency_ms"] >= max_latency_ms:
        raise ValueError(f"parameter command_latency_ms must be below one control period "
                         f"({max_latency_ms:g} ms: env.dt_s = {max_latency_ms / 1000:g} s), got "
                         f"{params['command_latency_ms']!r}")
    disturbance_latency_s = config_of(params).disturbance.command_latency_s
    if params["command_latency_ms"] > 0 and disturbance_latency_s > 0:
        raise ValueError(f"parameters {both_latencies(params['command_latency_ms'], disturbance_latency_s)}")
    drop = _number(params, "drop_fraction")
    if not (0.0 <= drop < 1.0):
        raise ValueError(f"parameter drop_fraction must be in [0, 1), got {drop!r}")
    for name in ("delay_cycles", "max_missing_commands", "video_fps", "video_speedup"):
        value = params[name]
        if isinstance(value, bool) or not isinstance(value, int) or value < (0 if name == "delay_cycles" else 1):
            raise ValueError(f"parameter {name} must be a non-negative integer (>= 1 except "
                             f"delay_cycles), got {value!r}")


def graph_parameters(world_file: str, policy: str, log_path: str, config: SystemConfig, *,
                     result_path: str = "", video_path: str = "", backend: str = "physics",
                     lockstep: bool = True, use_sim_time: bool = True, scenario_json: str = "",
                     **sim_overrides: Any) -> dict[str, dict[str, Any]]:
    """Parameters of the four nodes for one deployment (what ``sim.launch.py`` gives them). The
    command watchdog and the sim get the same ``command_grace_s``. Only the sim gets
    ``config``'s disturbances (it injects them); the other nodes get the section neutral
    (:func:`controller_settings`), as they would on a real rover."""
    settings = controller_settings(config)
    grace = sim_overrides.pop("command_grace_s", COMMAND_GRACE_S)
    detector = {"world_file": world_file, "use_sim_time": use_sim_time, **settings}
    motion = {"world_file": world_file, "policy": policy, "log_path": log_path,
              "use_sim_time": use_sim_time, **settings}
    watchdog = {"use_sim_time": use_sim_time, "command_grace_s": grace, **settings}
    if not world_file and scenario_json:
        scenario = Scenario.from_dict(json.loads(Path(scenario_json).read_text()))
        detector["obstacles"] = motion["obstacles"] = [float(v) for v in scenario.boulders.reshape(-1)]
        motion["target"] = [float(v) for v in scenario.target]
    # The sim is the clock: it never follows /clock itself.
    sim = {"world_file": world_file, "backend": backend, "lockstep": lockstep, "use_sim_time": False,
           "result_path": result_path, "video_path": video_path, "scenario_json": scenario_json,
           "command_grace_s": grace, **config.flat()}
    sim.update(sim_overrides)
    return {"obstacle_detector": detector, "motion_command": motion, "command_watchdog": watchdog, "sim": sim}


def ros_parameters_yaml(config: SystemConfig) -> str:
    """``config/marsnav.yaml``: the system configuration for every node (``/**``), nested by
    section under ``ros__parameters`` (ROS flattens them to the dotted keys the nodes declare),
    and the run defaults of ``motion_command``, ``command_watchdog`` and ``sim``. The shipped
    file is this text for ``SystemConfig()``."""
    document = {
        "/**": {"ros__parameters": config.to_dict()},
        "motion_command": {"ros__parameters": {"stale_cycles": MOTION_COMMAND_DEFAULTS["stale_cycles"]}},
        "command_watchdog": {"ros__parameters": dict(COMMAND_WATCHDOG_DEFAULTS)},
        "sim": {"ros__parameters": {k: v for k, v in SIM_DEFAULTS.items() if k not in PER_RUN_SIM_PARAMETERS}},
    }
    header = ("# Parameters of the marsnav_ros nodes: the system configuration (sections env, rover,\n"
              "# filter, disturbance; see marsnav/system/config.py for what each setting means) and the\n"
              "# run defaults.\n"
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
