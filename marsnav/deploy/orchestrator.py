"""One deployment episode through the real ROS 2 graph, and its deliverables.

:func:`run_deployment` builds ``ros_nodes/`` with colcon (or reuses the workspace), starts
``obstacle_detector``, ``motion_command`` and ``sim`` as three processes with the parameters of
``sim.launch.py``, runs one lockstep episode and writes to the output directory:
``rover_log.txt``, ``trajectory.png``, ``orientation.png``, ``obstacle_distance.png``,
``rover.mp4``, ``summary.json`` (plus ``sim_result.json`` and ``ros_logs/``).
"""

from __future__ import annotations

import hashlib
import json
import os
import time
from pathlib import Path
from typing import Any

from marsnav.deploy.core import STRAIGHT_LINE, load_deployed_policy
from marsnav.deploy.graph import Graph, build_workspace, domain_id_for
from marsnav.deploy.params import graph_parameters
from marsnav.env.scenario import Scenario
from marsnav.sdf.world import SHIPPED_WORLD
from marsnav.system.config import SystemConfig
from marsnav.system.io import resolve_config
from marsnav.telemetry.log import read_log
from marsnav.telemetry.plots import plot_all

ROOT = Path(__file__).resolve().parents[2]
DEFAULT_WORLD = SHIPPED_WORLD
DEFAULT_POLICY = ROOT / "models" / "ppo_cbf.npz"


def _display(path: Path) -> str:
    """Repository-relative when inside the repository (a summary that reads the same anywhere)."""
    resolved = path.resolve()
    try:
        return resolved.relative_to(ROOT).as_posix()
    except ValueError:
        return str(resolved)


def _sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def _check_inputs(world: Path | None, policy: str, scenario_json: Path | None) -> None:
    if world is not None and not world.is_file():
        raise FileNotFoundError(f"world file not found: {world}")
    if world is None and (scenario_json is None or not scenario_json.is_file()):
        raise FileNotFoundError(f"scenario file not found: {scenario_json}")
    if policy != STRAIGHT_LINE and not Path(policy).is_file():
        raise FileNotFoundError(f"policy model file not found: {policy}")


def deployment_config(policy: str | os.PathLike[str], config_path: str | os.PathLike[str] | None = None,
                      filter_mode: str | None = None) -> SystemConfig:
    """The configuration a deployment runs with: ``config_path``, else the policy's own, else
    the defaults; ``filter_mode`` overrides the filter's mode."""
    own = None if str(policy) == STRAIGHT_LINE else getattr(load_deployed_policy(str(policy)), "config", None)
    config = resolve_config(config_path, own)
    return config if filter_mode is None else config.replace(**{"filter.mode": filter_mode})


def run_episode(out_dir: str | os.PathLike[str], config: SystemConfig, *,
                world: str | os.PathLike[str] | None = None,
                policy: str | os.PathLike[str] = DEFAULT_POLICY, backend: str = "physics",
                scenario_json: str | os.PathLike[str] | None = None, video: bool = False,
                workspace: str | os.PathLike[str] | None = None,
                domain_id: int | None = None, timeout_s: float = 900.0,
                **sim_overrides: Any) -> dict[str, Any]:
    """Run one episode through the three node processes with ``config``; returns the sim's
    result dict (with ``node_exit_codes`` and ``log_path`` added). Raises on a node failure or
    timeout."""
    out = Path(out_dir).resolve()
    out.mkdir(parents=True, exist_ok=True)
    world_path = Path(world).resolve() if world is not None else None
    scenario_path = Path(scenario_json).resolve() if scenario_json is not None else None
    policy_spec = str(policy) if str(policy) == STRAIGHT_LINE else str(Path(policy).resolve())
    _check_inputs(world_path, policy_spec, scenario_path)
    install = build_workspace(workspace if workspace is not None else out / "ros_ws")
    log_path = out / "rover_log.txt"
    result_path = out / "sim_result.json"
    result_path.unlink(missing_ok=True)
    params = graph_parameters(str(world_path or ""), policy_spec, str(log_path), config,
                              result_path=str(result_path),
                              video_path=str(out / "rover.mp4") if video else "",
                              backend=backend, scenario_json=str(scenario_path or ""), **sim_overrides)
    domain = domain_id if domain_id is not None else domain_id_for()
    started = time.monotonic()
    with Graph(install, params, out / "ros_logs", domain_id=domain) as graph:
        code = graph.wait_sim(timeout_s)
    codes = {name: node.process.returncode for name, node in graph.nodes.items()}
    if code != 0 or not result_path.is_file():
        raise RuntimeError(f"sim exited with status {code} and no result; see {out / 'ros_logs'}:\n"
                           f"{graph.nodes['sim'].output()[-3000:]}")
    result = json.loads(result_path.read_text())
    result["node_exit_codes"] = codes
    result["log_path"] = str(log_path)
    result["processes_wall_time_s"] = time.monotonic() - started
    result["ros_domain_id"] = domain
    return result


def run_deployment(world: str | os.PathLike[str] | None = None, policy: str | os.PathLike[str] | None = None,
                   out_dir: str | os.PathLike[str] = "deploy_output", *, config: SystemConfig | None = None,
                   video: bool = True, backend: str = "physics",
                   workspace: str | os.PathLike[str] | None = None, **kwargs: Any) -> dict[str, Any]:
    """The demo's deployment: one episode, the plots, the video and ``summary.json``
    (``config``: default the policy's own, see :func:`deployment_config`)."""
    world = Path(world if world is not None else DEFAULT_WORLD)
    policy = policy if policy is not None else DEFAULT_POLICY
    config = config if config is not None else deployment_config(policy)
    out = Path(out_dir).resolve()
    result = run_episode(out, config, world=world, policy=policy, backend=backend, video=video,
                         workspace=workspace, **kwargs)
    scenario = Scenario.from_dict(result["scenario"])
    guarded = config.derived.guarded_radius_m
    filter_info = {"mode": config.filter.mode, "guarded_radius_m": guarded,
                   "wall_margin_m": config.derived.wall_margin_m}
    plots = plot_all(result["log_path"], scenario, out, config.env, guarded_radius_m=guarded)
    rows = read_log(result["log_path"])
    policy_path = Path(policy)
    summary = {
        "event": result["event"],
        "cycles": result["cycles"],
        "sim_time_s": result["sim_time_s"],
        "episode_wall_time_s": result["wall_time_s"],
        "speedup_vs_real_time": result["speedup_vs_real_time"],
        "contacts": result["contacts"],
        "min_clearance_m": result["min_clearance_m"],
        "min_segment_clearance_m": result["min_segment_clearance_m"],
        "path_length_m": result["path_length_m"],
        "min_logged_obstacle_distance_m": min((r.obstacle_distance_m for r in rows), default=None),
        "filter_active_cycles": int(sum(r.filter_active for r in rows)),
        "log_rows": len(rows),
        "missing_commands": result["missing_commands"],
        "backend": backend,
        "fidelity": f"F3 (ROS 2 graph, 3 processes over DDS, sim backend {backend})",
        "world": _display(world),
        "world_sha256": _sha256(world),
        "policy": _display(policy_path) if policy_path.is_file() else str(policy),
        "policy_sha256": _sha256(policy_path) if policy_path.is_file() else None,
        "filter": filter_info,
        "config": config.to_dict(),
        "scenario": result["scenario"],
        "final_pose": result["final_pose"],
        "node_exit_codes": result["node_exit_codes"],
        "ros_domain_id": result["ros_domain_id"],
        "files": {"log": "rover_log.txt", **{k: p.name for k, p in plots.items()},
                  **({"video": "rover.mp4"} if video else {}), "sim_result": "sim_result.json"},
    }
    (out / "summary.json").write_text(json.dumps(summary, indent=2))
    return summary
