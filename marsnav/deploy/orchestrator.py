"""One deployment episode through the real ROS 2 graph, and its deliverables.

:func:`run_deployment` checks the world against the configuration, builds ``ros_nodes/`` with
colcon (or reuses the workspace), starts ``obstacle_detector``, ``motion_command``,
``command_watchdog`` and ``sim`` as four processes with the parameters of ``sim.launch.py`` on a
ROS domain of their own, runs one episode (lockstep, or free-running at a real-time factor with
an injected command latency) and writes to the output directory: ``rover_log.txt``,
``trajectory.png``, ``orientation.png``, ``obstacle_distance.png``, ``rover.mp4`` (rendered in a
separate process from the recorded physics states, while the nodes stop and the plots are
drawn), ``summary.json`` (plus ``sim_result.json`` and ``ros_logs/``).

A node that fails mid-episode (killed, stopped, an exception) does not end the deployment: the
command watchdog and the sim's stale-command rule stop the rover, the sim ends the episode
(``stalled``), and the summary names the fault. SIGINT/SIGTERM stop the graph the same way and
keep the partial episode.
"""

from __future__ import annotations

import contextlib
import hashlib
import importlib.util
import json
import os
import signal
import subprocess
import threading
import time
from collections.abc import Callable, Iterator, Mapping
from pathlib import Path
from typing import Any

from marsnav.deploy.core import STRAIGHT_LINE, load_deployed_policy, scenario_of
from marsnav.deploy.graph import (
    DeployInterrupted,
    Graph,
    NodeFault,
    build_workspace,
    kill_all,
    reserve_domain,
    ros_environment,
    spawn,
    stop_child,
)
from marsnav.deploy.params import SIM_DEFAULTS, graph_parameters
from marsnav.deploy.video import render_command
from marsnav.env.scenario import Scenario
from marsnav.sdf.world import SHIPPED_WORLD
from marsnav.system.config import SystemConfig
from marsnav.system.io import resolve_config
from marsnav.telemetry.log import read_log
from marsnav.telemetry.plots import plot_all

ROOT = Path(__file__).resolve().parents[2]
DEFAULT_WORLD = SHIPPED_WORLD
DEFAULT_POLICY = ROOT / "models" / "ppo_cbf_f1.npz"
"""The policy trained for deployment (F1, heading in the observation)."""
RENDER_NICENESS = 10
"""The render process gets ready during the episode on the CPU the nodes leave idle."""
RENDER_TIMEOUT_S = 600.0
"""Wall seconds the video may take before it is given up (the rest of the deliverables stand)."""
NO_PLOTS = "no plots: they need matplotlib, which the slim install leaves out; install it with pip install 'marsnav[plots]'"
"""What a deployment without Matplotlib (the slim install of a ROS venv) says instead of its plots."""


def plots_available() -> bool:
    """Matplotlib is installed (the ``plots`` extra): a deployment draws its plots."""
    return importlib.util.find_spec("matplotlib") is not None


def _display(path: Path) -> str:
    """Repository-relative when inside the repository (a summary that reads the same anywhere)."""
    resolved = path.resolve()
    try:
        return resolved.relative_to(ROOT).as_posix()
    except ValueError:
        return str(resolved)


def _sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


class Interrupts:
    """SIGINT/SIGTERM for ``marsnav deploy``: while :meth:`armed` (the build, the episode) the
    first one raises :class:`DeployInterrupted`, so that the graph is stopped in order and the
    partial episode kept; outside it is only remembered. A second one kills every node group at
    once. Installed by the command (:meth:`install`, main thread only); a library caller that
    does not install it keeps its own signal handling."""

    def __init__(self) -> None:
        self.signum: int | None = None
        self._armed = 0

    def install(self) -> None:
        for signum in (signal.SIGINT, signal.SIGTERM):
            signal.signal(signum, self)

    def __call__(self, signum: int, _frame: Any) -> None:
        if self.signum is not None:
            kill_all()  # asked twice: no more waiting
            return
        self.signum = signum
        if self._armed and threading.current_thread() is threading.main_thread():
            raise DeployInterrupted(signum)

    @contextlib.contextmanager
    def armed(self) -> Iterator[None]:
        if self.signum is not None:
            raise DeployInterrupted(self.signum)
        self._armed += 1
        try:
            yield
        finally:
            self._armed -= 1

    @property
    def name(self) -> str | None:
        return signal.Signals(self.signum).name if self.signum is not None else None


INTERRUPTS = Interrupts()


def _check_inputs(world: Path | None, policy: str, scenario_json: Path | None, config: SystemConfig) -> None:
    if world is not None and not world.is_file():
        raise FileNotFoundError(f"world file not found: {world}")
    if world is None and (scenario_json is None or not scenario_json.is_file()):
        raise FileNotFoundError(f"scenario file not found: {scenario_json}")
    if policy != STRAIGHT_LINE and not Path(policy).is_file():
        raise FileNotFoundError(f"policy model file not found: {policy}")
    # The nodes refuse such a world too; refusing it here says so before anything starts.
    scenario_of(str(world) if world is not None else "", str(scenario_json or ""), config)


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
                domain_id: int | None = None, timeout_s: float = 900.0, free_running: bool = False,
                real_time_factor: float = 1.0, command_latency_ms: float = 0.0,
                env: Mapping[str, str] | None = None,
                after_episode: Callable[[dict[str, Any]], Any] | None = None,
                **sim_overrides: Any) -> dict[str, Any]:
    """Run one episode through the node processes with ``config``; returns the sim's result
    dict with ``node_exit_codes``, ``faults`` (nodes that failed mid-episode), ``interrupted``
    (the signal's name, or None), ``ros_domain_id``, ``log_path`` and, with ``video``, the
    running render process (``render``) added.

    ``free_running``: the sim's clock runs at ``real_time_factor`` (else lockstep);
    ``command_latency_ms`` delays every command at the sim. ``env``: the environment of the node
    processes (default ``os.environ``; its ``ROS_DOMAIN_ID`` is honoured, see
    :func:`marsnav.deploy.graph.reserve_domain`). ``after_episode(result)`` runs as soon as the
    sim has written its result, while the other nodes shut down; its value is the result's
    ``after_episode``. Raises ``SdfError`` for a world the configuration does not fit,
    ``RuntimeError`` when the sim ended without a result.
    """
    out = Path(out_dir).resolve()
    out.mkdir(parents=True, exist_ok=True)
    world_path = Path(world).resolve() if world is not None else None
    scenario_path = Path(scenario_json).resolve() if scenario_json is not None else None
    policy_spec = str(policy) if str(policy) == STRAIGHT_LINE else str(Path(policy).resolve())
    _check_inputs(world_path, policy_spec, scenario_path, config)
    started = time.monotonic()
    with INTERRUPTS.armed():
        install = build_workspace(workspace if workspace is not None else out / "ros_ws")
    build_s = time.monotonic() - started
    log_path = out / "rover_log.txt"
    result_path = out / "sim_result.json"
    states_path = out / "sim_states.npz"
    for stale in (result_path, states_path):
        stale.unlink(missing_ok=True)
    if video:
        sim_overrides["states_path"] = str(states_path)
    if free_running:
        sim_overrides.update(real_time_factor=float(real_time_factor))
    if command_latency_ms:
        sim_overrides["command_latency_ms"] = float(command_latency_ms)
    params = graph_parameters(str(world_path or ""), policy_spec, str(log_path), config,
                              result_path=str(result_path), backend=backend, lockstep=not free_running,
                              scenario_json=str(scenario_path or ""), **sim_overrides)
    environ = dict(os.environ if env is None else env)
    render: subprocess.Popen | None = None
    extra: Any = None
    with reserve_domain(domain_id, environ) as lease:
        graph_started = time.monotonic()
        code: int | None = None
        faults: list[NodeFault] = []
        with Graph(install, params, out / "ros_logs", domain_id=lease.domain_id, env=environ) as graph:
            if video and world_path is not None:
                # Started with the episode: it gets ready (MuJoCo, the world, its GL context) and
                # renders once the sim has written its states, while the nodes stop and the plots
                # are drawn. It never runs beside the control loop but to wait.
                with open(out / "ros_logs" / "render.log", "w") as render_log:  # the child keeps its copy
                    render = spawn(render_command(states_path, world_path, out / "rover.mp4",
                                                  params["sim"].get("video_fps", SIM_DEFAULTS["video_fps"]),
                                                  wait_s=timeout_s + 60.0),
                                   env=ros_environment(lease.domain_id, environ), stdout=render_log,
                                   niceness=RENDER_NICENESS)
            try:
                with INTERRUPTS.armed():
                    code = graph.wait_sim(timeout_s)
            except DeployInterrupted:
                pass  # leaving the graph stops the sim first: it writes the partial episode
            finally:
                faults = graph.faults()
                if render is not None and (code is None or INTERRUPTS.signum is not None or not states_path.is_file()):
                    stop_child(render, timeout_s=2.0)  # no whole episode to show
                    render = None
            stopping = threading.Thread(target=graph.stop, name="graph-stop")
            stopping.start()  # the sim first (it writes what ran), then the others
            try:
                if after_episode is not None and code is not None and result_path.is_file():
                    extra = after_episode(json.loads(result_path.read_text()))
            finally:
                stopping.join()
        sim_code = graph.nodes["sim"].process.returncode
        codes = {name: node.process.returncode for name, node in graph.nodes.items()}
        cpu = {name: node.cpu_s for name, node in graph.nodes.items()}
    if not result_path.is_file():
        if render is not None:
            stop_child(render)
        error = graph.nodes["sim"].error_line() or f"see {out / 'ros_logs' / 'sim.log'}"
        raise RuntimeError(f"the sim ended (status {sim_code}) without a result: {error}")
    result = json.loads(result_path.read_text())
    result.update(node_exit_codes=codes, node_cpu_s=cpu, faults=[f.__dict__ for f in faults],
                  fault_messages=[f.message() for f in faults], interrupted=INTERRUPTS.name,
                  log_path=str(log_path), ros_domain_id=lease.domain_id, ros_domain_chosen=lease.chosen,
                  ros_domain_shared_with=lease.shared_with, build_s=build_s,
                  processes_wall_time_s=time.monotonic() - graph_started, render=render, after_episode=extra)
    return result


def _stale_rows(log_path: Path) -> tuple[list[Any], int]:
    try:
        rows = read_log(log_path)
    except (FileNotFoundError, ValueError):
        return [], 0
    return rows, sum(1 for r in rows if r.stale)


def run_deployment(world: str | os.PathLike[str] | None = None, policy: str | os.PathLike[str] | None = None,
                   out_dir: str | os.PathLike[str] = "deploy_output", *, config: SystemConfig | None = None,
                   video: bool = True, backend: str = "physics",
                   workspace: str | os.PathLike[str] | None = None, **kwargs: Any) -> dict[str, Any]:
    """The demo's deployment: one episode, the plots, the video and ``summary.json``
    (``config``: default the policy's own, see :func:`deployment_config`; ``kwargs``: those of
    :func:`run_episode`). The summary is written whatever happened to the nodes."""
    wall0 = time.monotonic()
    world = Path(world if world is not None else DEFAULT_WORLD)
    policy = policy if policy is not None else DEFAULT_POLICY
    config = config if config is not None else deployment_config(policy)
    out = Path(out_dir).resolve()
    (out / "rover.mp4").unlink(missing_ok=True)
    guarded = config.derived.guarded_radius_m
    filter_info = {"mode": config.filter.mode, "guarded_radius_m": guarded,
                   "wall_margin_m": config.derived.wall_margin_m}
    log_path = out / "rover_log.txt"
    drawing = plots_available()
    if drawing:
        # Matplotlib takes seconds to import: done while the nodes start and the episode runs.
        threading.Thread(target=_import_pyplot, name="import-pyplot", daemon=True).start()

    def plots(result: dict[str, Any]) -> tuple[dict[str, Path], float]:
        started = time.monotonic()
        rows, _ = _stale_rows(log_path)
        drawn = plot_all(log_path, Scenario.from_dict(result["scenario"]), out, config.env,
                         guarded_radius_m=guarded) if rows and drawing else {}
        return drawn, time.monotonic() - started

    result = run_episode(out, config, world=world, policy=policy, backend=backend, video=video,
                         workspace=workspace, after_episode=plots, **kwargs)
    render: subprocess.Popen | None = result.pop("render")
    # A partial episode (interrupted, then the sim stopped) has its plots drawn here.
    drawn, plots_s = result["after_episode"] or plots(result)
    rows, stale_rows = _stale_rows(log_path)
    video_file, render_s = _finish_render(render, out, time.monotonic())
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
        "min_logged_obstacle_distance_m": min((r.obstacle_distance_m for r in rows if not r.stale), default=None),
        "filter_active_cycles": int(sum(r.filter_active for r in rows)),
        "log_rows": len(rows),
        "stale_rows": stale_rows,
        "missing_commands": result["missing_commands"],
        "stops": result["stops"],
        "faults": result["fault_messages"],
        "interrupted": result["interrupted"],
        "mode": "lockstep" if result["lockstep"] else "free_running",
        "real_time_factor": result["real_time_factor"],
        "achieved_real_time_factor": result["achieved_real_time_factor"],
        "command_latency_ms": result["command_latency_ms"],
        "command_timeout_s": result["command_timeout_s"],
        "clock_messages": result["clock_messages"],
        "node_cpu_s": {**result["node_cpu_s"], "sim": result["cpu_s"]},
        "backend": backend,
        "fidelity": f"F3 (ROS 2 graph, 4 processes over DDS, sim backend {backend})",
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
        "timings_s": {"total": time.monotonic() - wall0, "build": result["build_s"],
                      "graph": result["processes_wall_time_s"], "plots": plots_s, "video": render_s},
        "notes": [] if drawing else [NO_PLOTS],
        "files": {"log": "rover_log.txt", **{k: p.name for k, p in drawn.items()},
                  **({"video": video_file} if video_file else {}), "sim_result": "sim_result.json"},
    }
    (out / "summary.json").write_text(json.dumps(summary, indent=2))
    return summary


def _import_pyplot() -> None:
    os.setpriority(os.PRIO_PROCESS, 0, RENDER_NICENESS)  # this thread only (Linux): after the nodes
    from marsnav.telemetry import plots

    plots._pyplot()  # noqa: SLF001 - the one place that picks the backend


def _finish_render(render: subprocess.Popen | None, out: Path, started: float) -> tuple[str | None, float | None]:
    """Wait for the render process; the video's file name (None when there is none) and the
    wall seconds waited for it after everything else was done."""
    if render is None:
        return None, None
    try:
        with INTERRUPTS.armed():
            code = render.wait(timeout=RENDER_TIMEOUT_S)
    except (DeployInterrupted, subprocess.TimeoutExpired):
        code = stop_child(render, timeout_s=2.0)
    elapsed = time.monotonic() - started
    return ("rover.mp4" if code == 0 and (out / "rover.mp4").is_file() else None), elapsed
