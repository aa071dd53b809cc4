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
(``stalled``), and the summary names the fault. The sim owns the clock: when it is stopped, hangs
or outlasts the timeout (:meth:`marsnav.deploy.graph.Graph.wait_sim`) the deployment stops it and
keeps what it wrote (event :data:`ABORTED`); when it is killed, the summary comes from the log.
SIGINT/SIGTERM stop the graph the same way and keep the partial episode. Every one of these
writes ``summary.json`` (:class:`DeploymentResult`), keeps the log rows and draws the plots; the
Fast DDS files of a killed node are removed (:mod:`marsnav.deploy.shm`).
"""

from __future__ import annotations

import contextlib
import copy
import dataclasses
import hashlib
import importlib.util
import json
import math
import os
import signal
import subprocess
import threading
import time
from collections.abc import Callable, Iterator, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from marsnav import resources
from marsnav.deploy.graph import (
    DeployInterrupted,
    Graph,
    NodeFault,
    SimFault,
    build_workspace,
    kill_all,
    reserve_domain,
    ros_environment,
    spawn,
    stop_child,
)
from marsnav.deploy.params import (
    SIM_DEFAULTS,
    both_latencies,
    graph_parameters,
    max_command_latency_ms,
)
from marsnav.deploy.policy import STRAIGHT_LINE, load_deployed_policy
from marsnav.deploy.scenario import scenario_of
from marsnav.deploy.simcore import friction_problem
from marsnav.deploy.video import render_command
from marsnav.env.scenario import Scenario
from marsnav.sdf.schema import SdfError
from marsnav.sdf.world import SHIPPED_WORLD
from marsnav.sim.film import FilmSettings
from marsnav.system.config import SystemConfig
from marsnav.system.io import resolve_config
from marsnav.telemetry import plots
from marsnav.telemetry.log import StepRecord, drop_partial_row, read_log
from marsnav.telemetry.plots import plot_all

DEFAULT_WORLD = SHIPPED_WORLD
DEFAULT_POLICY = resources.shipped_policy(resources.DEPLOYED_POLICY)
"""The policy trained for deployment (F1, heading in the observation), shipped as package data."""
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
    """Relative to the checkout (an editable install) or to the shipped data (an installed wheel:
    ``models/ppo_cbf_f1.npz`` either way) when inside it: a summary that reads the same anywhere."""
    resolved = path.resolve()
    for root in (resources.source_checkout(), resources.data_dir().resolve()):
        if root is not None and resolved.is_relative_to(root):
            return resolved.relative_to(root).as_posix()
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


def _check_inputs(world: Path | None, policy: str, scenario_json: Path | None, config: SystemConfig) -> Scenario:
    """The episode's scenario, once the inputs exist and fit ``config``."""
    if world is not None and not world.is_file():
        raise FileNotFoundError(f"world file not found: {world}")
    if world is None and (scenario_json is None or not scenario_json.is_file()):
        raise FileNotFoundError(f"scenario file not found: {scenario_json}")
    if policy != STRAIGHT_LINE and not Path(policy).is_file():
        raise FileNotFoundError(f"policy model file not found: {policy}")
    # The nodes refuse such a world too; refusing it here says so before anything starts.
    return scenario_of(str(world) if world is not None else "", str(scenario_json or ""), config)


def deployment_config(policy: str | os.PathLike[str], config_path: str | os.PathLike[str] | None = None,
                      filter_mode: str | None = None) -> SystemConfig:
    """The configuration a deployment runs with: ``config_path`` (else the defaults), made more
    conservative by the policy's own (:func:`marsnav.system.io.resolve_config`); ``filter_mode``
    overrides the filter's mode (``none``: the only way to run without a filter)."""
    own = None if str(policy) == STRAIGHT_LINE else getattr(load_deployed_policy(str(policy)), "config", None)
    return resolve_config(config_path, own, filter_mode, str(policy))


ABORTED = "aborted"
"""The event of an episode the deployment had to end itself because the sim node failed in it
(killed, stopped, hung, or past the wall-clock timeout): the faults name how. The sim's record
of the episode, when it could still write one (a stopped or hung sim resumed to stop), gives the
numbers; without it (killed) they come from the log, and what only the sim knew (contacts,
clearances, stops) is ``None``."""


@dataclass(frozen=True)
class _Episode:
    """What one run of the graph left: the sim's result (None when it wrote none) and what the
    deployment saw of the processes."""

    result: dict[str, Any] | None
    started: bool
    """The sim started the episode (the graph came up and answered a first pose)."""
    scenario: Scenario
    log_path: Path
    sim_params: dict[str, Any]
    """The sim node's run parameters (with their defaults)."""
    faults: tuple[NodeFault, ...]
    interrupted: str | None
    sim_code: int | None
    sim_error: str | None
    node_exit_codes: dict[str, int | None]
    node_cpu_s: dict[str, float | None]
    ros_domain_id: int
    ros_domain_chosen: bool
    ros_domain_shared_with: str | None
    build_s: float
    processes_wall_time_s: float
    shm_removed: tuple[str, ...]
    render: subprocess.Popen | None = field(default=None, compare=False)
    after_episode: Any = None

    def fault_messages(self) -> list[str]:
        return [f.message() for f in self.faults]

    def missing_result(self) -> RuntimeError:
        """The error of an episode without the sim's result."""
        fault = next((f for f in self.faults if f.node == "sim"), None)
        what = fault.message() if fault is not None else f"the sim ended (status {self.sim_code})"
        said = f": {self.sim_error}" if self.sim_error and self.sim_error not in what else ""
        return RuntimeError(f"{what} without a result{said}")


def _run_graph(out: Path, config: SystemConfig, *, world: Path | None, policy: str, backend: str,
               scenario_json: Path | None, video: bool | FilmSettings, workspace: str | os.PathLike[str] | None,
               domain_id: int | None, timeout_s: float, free_running: bool, real_time_factor: float,
               command_latency_ms: float, env: Mapping[str, str] | None,
               after_episode: Callable[[dict[str, Any]], Any] | None, sim_overrides: dict[str, Any],
               after_start: Callable[[], None] | None = None) -> _Episode:
    """One run of the node processes (see :func:`run_episode`), whatever happens in it: a node
    that fails, a sim that stops, hangs or dies, the timeout, SIGINT/SIGTERM. Raises only for
    what comes before an episode (inputs, the build, a node refusing to start). ``after_start``
    runs once every child is spawned (the nodes and the renderer): a thread started there never
    runs beside a fork, whose child would inherit its locks (logging's among them)."""
    out.mkdir(parents=True, exist_ok=True)
    scenario = _check_inputs(world, policy, scenario_json, config)
    _check_latency(command_latency_ms, config)
    _check_disturbance(config, backend, world, command_latency_ms)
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
    params = graph_parameters(str(world or ""), policy, str(log_path), config,
                              result_path=str(result_path), backend=backend, lockstep=not free_running,
                              scenario_json=str(scenario_json or ""), **sim_overrides)
    environ = dict(os.environ if env is None else env)
    render: subprocess.Popen | None = None
    extra: Any = None
    with reserve_domain(domain_id, environ, out_dir=out) as lease:
        graph_started = time.monotonic()
        code: int | None = None
        faults: list[NodeFault] = []
        with Graph(install, params, out / "ros_logs", domain_id=lease.domain_id, env=environ) as graph:
            if video and world is not None:
                # Started with the episode: it gets ready (MuJoCo, the world, its GL context) and
                # renders once the sim has written its states, while the nodes stop and the plots
                # are drawn. It never runs beside the control loop but to wait.
                with open(out / "ros_logs" / "render.log", "w") as render_log:  # the child keeps its copy
                    film = video if isinstance(video, FilmSettings) else FilmSettings()
                    render = spawn(render_command(states_path, world, out / "rover.mp4", film, log_path=log_path,
                                                  nominal_speed_m_s=config.env.speed_m_s,
                                                  boulder_radius_m=config.env.boulder_radius_m,
                                                  guarded_radius_m=config.derived.guarded_radius_m,
                                                  title=f"marsnav deploy · ROS 2 graph ({backend})",
                                                  wait_s=timeout_s + 60.0),
                                   env=ros_environment(lease.domain_id, environ), stdout=render_log,
                                   niceness=RENDER_NICENESS)
            if after_start is not None:
                after_start()
            try:
                with INTERRUPTS.armed():
                    code = graph.wait_sim(timeout_s)
            except DeployInterrupted:
                pass  # leaving the graph stops the sim first: it writes the partial episode
            except SimFault:
                pass  # stopped, hung or past the timeout: stopping it (SIGINT, SIGCONT) keeps what ran
            finally:
                faults = graph.faults()
                if render is not None and (code is None or INTERRUPTS.signum is not None or not states_path.is_file()):
                    stop_child(render, timeout_s=2.0)  # no whole episode to show
                    render = None
            stopping = threading.Thread(target=graph.stop, name="graph-stop")
            stopping.start()  # the sim first (it writes what ran), then the others
            try:
                # With a fault, the log is read once every node is down (a row cut short dropped).
                if after_episode is not None and code == 0 and not faults and result_path.is_file():
                    extra = after_episode(json.loads(result_path.read_text()))
            finally:
                stopping.join()
        episode_started = graph.episode_started
        sim = graph.nodes["sim"]
    # A row cut short by a node killed while writing it is dropped: the log reads back whole.
    drop_partial_row(log_path)
    result = json.loads(result_path.read_text()) if result_path.is_file() else None
    if result is not None and graph.sim_fault is not None and INTERRUPTS.signum is None:
        result["event"] = ABORTED  # the sim recorded our stop ("interrupted"); the fault is why
    return _Episode(result=result, started=episode_started, scenario=scenario, log_path=log_path,
                    sim_params={**SIM_DEFAULTS, **params["sim"]}, faults=tuple(faults),
                    interrupted=INTERRUPTS.name, sim_code=sim.process.returncode,
                    sim_error=sim.error_line() or f"see {sim.log_path}",
                    node_exit_codes={name: node.process.returncode for name, node in graph.nodes.items()},
                    node_cpu_s={name: node.cpu_s for name, node in graph.nodes.items()},
                    ros_domain_id=lease.domain_id, ros_domain_chosen=lease.chosen,
                    ros_domain_shared_with=lease.shared_with, build_s=build_s,
                    processes_wall_time_s=time.monotonic() - graph_started, shm_removed=tuple(graph.shm_removed),
                    render=render, after_episode=extra)


def _check_latency(command_latency_ms: float, config: SystemConfig) -> None:
    bound = max_command_latency_ms(config)
    if not (math.isfinite(command_latency_ms) and 0.0 <= command_latency_ms < bound):
        raise ValueError(f"command latency must be finite, >= 0 and below one control period ({bound:g} ms), "
                         f"got {command_latency_ms!r} ms")


def _check_disturbance(config: SystemConfig, backend: str, world: Path | None, command_latency_ms: float) -> None:
    """What the sim node would refuse of ``config.disturbance``, before anything is built:
    ``ValueError`` for a ``command_latency_ms`` beside ``disturbance.command_latency_s`` or a
    wheel friction scale on the kinematic backend; ``SdfError`` for a world file that does not
    hold the wheel friction asked for (the rule of ``marsnav sim``)."""
    if command_latency_ms and config.disturbance.command_latency_s > 0:
        raise ValueError(both_latencies(command_latency_ms, config.disturbance.command_latency_s))
    problem = friction_problem(backend, str(world) if world is not None else None, config)
    if problem is not None:
        raise (ValueError if backend == "kinematic" else SdfError)(problem)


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
    (the signal's name, or None), ``ros_domain_id``, ``log_path``, ``shm_removed`` (the Fast
    DDS files a killed node left, removed) and, with ``video``, the running render process
    (``render``) added. An episode the deployment had to end because the sim failed in it has
    the event :data:`ABORTED`.

    ``free_running``: the sim's clock runs at ``real_time_factor`` (else lockstep);
    ``command_latency_ms`` delays every command at the sim (``ValueError`` unless finite, >= 0
    and below one control period). ``env``: the environment of the node processes (default
    ``os.environ``; its ``ROS_DOMAIN_ID`` is honoured, see
    :func:`marsnav.deploy.graph.reserve_domain`). ``after_episode(result)`` runs as soon as the
    sim has written the result of an episode without faults, while the other nodes shut down;
    its value is the result's ``after_episode``. Raises ``SdfError`` for a world the
    configuration does not fit, ``RuntimeError`` when the sim ended without a result (killed,
    or failed before the episode).
    """
    out = Path(out_dir).resolve()
    episode = _run_graph(out, config, world=Path(world).resolve() if world is not None else None,
                         policy=_policy_spec(policy), backend=backend,
                         scenario_json=Path(scenario_json).resolve() if scenario_json is not None else None,
                         video=video, workspace=workspace, domain_id=domain_id, timeout_s=timeout_s,
                         free_running=free_running, real_time_factor=real_time_factor,
                         command_latency_ms=command_latency_ms, env=env, after_episode=after_episode,
                         sim_overrides=sim_overrides)
    if episode.result is None:
        if episode.render is not None:
            stop_child(episode.render)
        raise episode.missing_result()
    return _merged(episode, episode.result)


def _policy_spec(policy: str | os.PathLike[str]) -> str:
    return str(policy) if str(policy) == STRAIGHT_LINE else str(Path(policy).resolve())


def _merged(episode: _Episode, result: dict[str, Any]) -> dict[str, Any]:
    return {**result, "node_exit_codes": episode.node_exit_codes, "node_cpu_s": episode.node_cpu_s,
            "faults": [dataclasses.asdict(f) for f in episode.faults], "fault_messages": episode.fault_messages(),
            "interrupted": episode.interrupted, "log_path": str(episode.log_path),
            "ros_domain_id": episode.ros_domain_id, "ros_domain_chosen": episode.ros_domain_chosen,
            "ros_domain_shared_with": episode.ros_domain_shared_with, "build_s": episode.build_s,
            "processes_wall_time_s": episode.processes_wall_time_s, "shm_removed": list(episode.shm_removed),
            "render": episode.render, "after_episode": episode.after_episode}


def _log_rows(log_path: Path) -> list[StepRecord]:
    try:
        return read_log(log_path)
    except (FileNotFoundError, ValueError):
        return []


def _from_log(episode: _Episode, config: SystemConfig) -> dict[str, Any]:
    """The sim's result as far as the log tells it, for an episode whose sim died without one:
    the cycles and the time the rows reach, the last pose; what only the sim knew is None."""
    rows = _log_rows(episode.log_path)
    params = episode.sim_params
    return {
        "event": ABORTED, "cycles": max(0, len(rows) - 1), "sim_time_s": rows[-1].time_s if rows else None,
        "wall_time_s": None, "speedup_vs_real_time": None, "contacts": None, "min_clearance_m": None,
        "min_segment_clearance_m": None, "path_length_m": None, "missing_commands": None, "stops": None,
        "lockstep": params["lockstep"], "real_time_factor": None if params["lockstep"] else params["real_time_factor"],
        "achieved_real_time_factor": None, "command_latency_ms": params["command_latency_ms"],
        "command_timeout_s": config.env.dt_s + params["command_grace_s"], "clock_messages": None,
        "cpu_s": episode.node_cpu_s.get("sim"), "scenario": episode.scenario.to_dict(),
        "final_pose": [rows[-1].x_m, rows[-1].y_m, rows[-1].yaw_rad] if rows else None,
    }


@dataclass(frozen=True)
class DeploymentResult:
    """The result of ``marsnav deploy`` (one episode through the ROS graph): what
    ``summary.json`` holds, key for key in this order (:meth:`to_dict`, :meth:`from_dict`).

    A field the episode could not tell is ``None``: with the sim killed mid-episode
    (``event`` :data:`ABORTED`) the contacts, clearances, stops and timings it kept are lost,
    and the cycles, the sim time and the final pose come from the log."""

    event: str
    """How the episode ended: an event of the rules (``reached_target``, ``hit``, ``timeout``,
    ...), ``stalled`` (no controller), ``interrupted`` (SIGINT/SIGTERM), ``error`` (the sim
    raised) or :data:`ABORTED`."""
    cycles: int
    sim_time_s: float | None
    episode_wall_time_s: float | None
    speedup_vs_real_time: float | None
    contacts: list[dict[str, Any]] | None
    min_clearance_m: float | None
    min_segment_clearance_m: float | None
    path_length_m: float | None
    min_logged_obstacle_distance_m: float | None
    filter_active_cycles: int
    log_rows: int
    stale_rows: int
    missing_commands: int | None
    stops: list[dict[str, Any]] | None
    faults: list[str]
    """One line per node that failed: ``<node> <what happened>`` (``was killed by SIGKILL``,
    ``stopped responding ...``, ``exited with status N (<its last line>)``, ...)."""
    interrupted: str | None
    """The signal (``SIGINT``, ``SIGTERM``) that interrupted the deployment, or None."""
    mode: str
    real_time_factor: float | None
    achieved_real_time_factor: float | None
    command_latency_ms: float
    command_timeout_s: float
    clock_messages: int | None
    node_cpu_s: dict[str, float | None]
    backend: str
    fidelity: str
    world: str
    world_sha256: str
    policy: str
    policy_sha256: str | None
    filter: dict[str, Any]
    config: dict[str, Any]
    scenario: dict[str, Any]
    final_pose: list[float] | None
    node_exit_codes: dict[str, int | None]
    ros_domain_id: int
    timings_s: dict[str, float | None]
    notes: list[str]
    files: dict[str, str]

    def to_dict(self) -> dict[str, Any]:
        """The ``summary.json`` document (a deep copy: the result stays as it is)."""
        return copy.deepcopy({f.name: getattr(self, f.name) for f in dataclasses.fields(self)})

    @classmethod
    def from_dict(cls, data: Mapping[str, Any], source: str = "deployment summary") -> DeploymentResult:
        """The result a ``summary.json`` document holds; ``ValueError`` naming a missing or
        unknown key."""
        names = [f.name for f in dataclasses.fields(cls)]
        missing = [n for n in names if n not in data]
        unknown = sorted(set(data) - set(names))
        if missing or unknown:
            raise ValueError(f"{source}: " + "; ".join(
                ([f"missing {', '.join(missing)}"] if missing else []) + ([f"unknown {', '.join(unknown)}"] if unknown else [])))
        return cls(**copy.deepcopy({n: data[n] for n in names}))

    def write(self, path: str | os.PathLike[str]) -> Path:
        """Write it as ``summary.json`` at ``path`` (atomically: a reader never sees half of it)."""
        path = Path(path)
        tmp = path.with_name(path.name + ".tmp")
        tmp.write_text(json.dumps(self.to_dict(), indent=2))
        tmp.replace(path)
        return path

    @classmethod
    def read(cls, path: str | os.PathLike[str]) -> DeploymentResult:
        path = Path(path)
        try:
            data = json.loads(path.read_text())
        except json.JSONDecodeError as error:
            raise ValueError(f"{path}: not valid JSON ({error})") from None
        if not isinstance(data, dict):
            raise ValueError(f"{path}: not a deployment summary (a JSON object)")
        return cls.from_dict(data, str(path))


def run_deployment(world: str | os.PathLike[str] | None = None, policy: str | os.PathLike[str] | None = None,
                   out_dir: str | os.PathLike[str] = "deploy_output", *, config: SystemConfig | None = None,
                   video: bool | FilmSettings = True, backend: str = "physics",
                   workspace: str | os.PathLike[str] | None = None, timeout_s: float = 900.0,
                   free_running: bool = False, real_time_factor: float = 1.0, command_latency_ms: float = 0.0,
                   domain_id: int | None = None, env: Mapping[str, str] | None = None,
                   **sim_overrides: Any) -> DeploymentResult:
    """The demo's deployment: one episode, the plots, the film and ``summary.json``
    (``config``: default the policy's own, see :func:`deployment_config`; ``video``: True for the
    default film, a :class:`~marsnav.sim.film.FilmSettings` for another; the other arguments
    those of :func:`run_episode`). Whatever happens once the episode has started (a node
    killed, stopped or failing, the sim dying or hanging, the timeout, SIGINT/SIGTERM), the
    summary, the log rows written so far and the plots are kept, and the faults named."""
    wall0 = time.monotonic()
    world = Path(world if world is not None else DEFAULT_WORLD).resolve()
    policy = policy if policy is not None else DEFAULT_POLICY
    config = config if config is not None else deployment_config(policy)
    out = Path(out_dir).resolve()
    (out / "rover.mp4").unlink(missing_ok=True)
    guarded = config.derived.guarded_radius_m
    log_path = out / "rover_log.txt"
    drawing = plots_available()

    def import_pyplot() -> None:
        # Matplotlib takes seconds to import: done while the episode runs.
        if drawing:
            threading.Thread(target=_import_pyplot, name="import-pyplot", daemon=True).start()

    def plots(scenario: Scenario) -> tuple[dict[str, Path], float]:
        started = time.monotonic()
        drawn = plot_all(log_path, scenario, out, config.env, guarded_radius_m=guarded) \
            if drawing and _log_rows(log_path) else {}
        return drawn, time.monotonic() - started

    episode = _run_graph(out, config, world=world, policy=_policy_spec(policy), backend=backend, scenario_json=None,
                         video=video, workspace=workspace, domain_id=domain_id, timeout_s=timeout_s,
                         free_running=free_running, real_time_factor=real_time_factor,
                         command_latency_ms=command_latency_ms, env=env,
                         after_episode=lambda result: plots(Scenario.from_dict(result["scenario"])),
                         sim_overrides=dict(sim_overrides), after_start=import_pyplot)
    if episode.result is None and not episode.started:
        if episode.render is not None:
            stop_child(episode.render)
        raise episode.missing_result()
    result = episode.result if episode.result is not None else _from_log(episode, config)
    # An episode with a fault or cut short has its plots drawn here, once the nodes are down.
    drawn, plots_s = episode.after_episode or plots(episode.scenario)
    rows = _log_rows(log_path)
    video_file, render_s = _finish_render(episode.render, out, time.monotonic())
    policy_path = Path(policy)
    summary = DeploymentResult(
        event=result["event"],
        cycles=result["cycles"],
        sim_time_s=result["sim_time_s"],
        episode_wall_time_s=result["wall_time_s"],
        speedup_vs_real_time=result["speedup_vs_real_time"],
        contacts=result["contacts"],
        min_clearance_m=result["min_clearance_m"],
        min_segment_clearance_m=result["min_segment_clearance_m"],
        path_length_m=result["path_length_m"],
        min_logged_obstacle_distance_m=min((r.obstacle_distance_m for r in rows if not r.stale), default=None),
        filter_active_cycles=int(sum(r.filter_active for r in rows)),
        log_rows=len(rows),
        stale_rows=sum(1 for r in rows if r.stale),
        missing_commands=result["missing_commands"],
        stops=result["stops"],
        faults=episode.fault_messages(),
        interrupted=episode.interrupted,
        mode="lockstep" if result["lockstep"] else "free_running",
        real_time_factor=result["real_time_factor"],
        achieved_real_time_factor=result["achieved_real_time_factor"],
        command_latency_ms=result["command_latency_ms"],
        command_timeout_s=result["command_timeout_s"],
        clock_messages=result["clock_messages"],
        node_cpu_s={**episode.node_cpu_s, "sim": result["cpu_s"]},
        backend=backend,
        fidelity=f"F3 (ROS 2 graph, 4 processes over DDS, sim backend {backend})",
        world=_display(world),
        world_sha256=_sha256(world),
        policy=_display(policy_path) if policy_path.is_file() else str(policy),
        policy_sha256=_sha256(policy_path) if policy_path.is_file() else None,
        filter={"mode": config.filter.mode, "guarded_radius_m": guarded, "wall_margin_m": config.derived.wall_margin_m},
        config=config.to_dict(),
        scenario=result["scenario"],
        final_pose=result["final_pose"],
        node_exit_codes=episode.node_exit_codes,
        ros_domain_id=episode.ros_domain_id,
        timings_s={"total": time.monotonic() - wall0, "build": episode.build_s,
                   "graph": episode.processes_wall_time_s, "plots": plots_s, "video": render_s},
        notes=[] if drawing else [NO_PLOTS],
        files={"log": "rover_log.txt", **{k: p.name for k, p in drawn.items()},
               **({"video": video_file} if video_file else {}),
               **({"sim_result": "sim_result.json"} if episode.result is not None else {})},
    )
    summary.write(out / "summary.json")
    return summary


def _import_pyplot() -> None:
    os.setpriority(os.PRIO_PROCESS, 0, RENDER_NICENESS)  # this thread only (Linux): after the nodes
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
