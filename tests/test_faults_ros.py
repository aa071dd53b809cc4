"""The ROS graph at run time, under faults: what a user of ``marsnav deploy`` sees.

Every probe runs the real processes (``marsnav deploy`` as a process when signals and children
are the point, or the node executables from a colcon-built install space) and checks the exit
code, the one line on stderr, the files written, the rover's stop and the processes left:

* free-running: the sim's clock at a real-time factor, ``/clock`` every physics step, an injected
  command latency; the nodes' load under such a ``/clock``; free-running against lockstep;
* the command watchdog, and the faults it covers: SIGSTOP, SIGKILL and an exception inside
  ``motion_command`` (the rover stops within 1.2 s of sim time, no contact, the clearance rule
  holds, ``deploy`` reports the fault, writes its summary and plots, exits 1 with one line);
* a clock that jumps backwards (a simulation reset);
* isolation: two deployments at once on the domain the old rule gave both; a ``ROS_DOMAIN_ID``
  the user set;
* clean shutdown: SIGINT/SIGTERM to ``deploy`` keep the partial episode; nothing survives, not
  even a SIGKILL of ``deploy``;
* refusals: a world the filter does not match, an undeclared parameter;
* a deployment with video in bounded wall time.

Children of ``deploy`` run in process groups of their own, so survivors are found by an
environment variable the test gives ``deploy`` (every descendant inherits it). Physics probes
skip where MuJoCo is not installed (a slim install); the kinematic backend runs where physics is
not the point.
"""

from __future__ import annotations

import fcntl
import json
import math
import os
import signal
import subprocess
import sys
import threading
import time
import uuid
from pathlib import Path

import numpy as np
import pytest

rclpy = pytest.importorskip("rclpy")

from builtin_interfaces.msg import Time  # noqa: E402
from geometry_msgs.msg import Pose, Twist  # noqa: E402
from rosgraph_msgs.msg import Clock  # noqa: E402

from marsnav.deploy.graph import (  # noqa: E402
    DomainHeld,
    NodeProcess,
    domain_id_for,
    reserve_domain,
    ros_environment,
)
from marsnav.deploy.orchestrator import (  # noqa: E402
    DEFAULT_POLICY,
    DEFAULT_WORLD,
    NO_PLOTS,
    plots_available,
    run_episode,
)
from marsnav.deploy.params import COMMAND_DELIVERY_WALL_S, COMMAND_GRACE_S, graph_parameters  # noqa: E402
from marsnav.deploy.parity import free_running_vs_lockstep  # noqa: E402
from marsnav.deploy.quaternion import quaternion_from_yaw  # noqa: E402
from marsnav.env.scenario import Scenario  # noqa: E402
from marsnav.sdf import read_scenario  # noqa: E402
from marsnav.sdf.world import write_world  # noqa: E402
from marsnav.system import SystemConfig  # noqa: E402
from marsnav.telemetry import read_log  # noqa: E402

pytestmark = pytest.mark.ros

DEFAULT = SystemConfig()
STOP_WITHIN_S = DEFAULT.env.dt_s + COMMAND_GRACE_S
"""The rover is stopped this long (sim time) after the last command of a failed controller."""
assert STOP_WITHIN_S <= 1.2
CLEARANCE_M = DEFAULT.env.clearance_m
HAS_MUJOCO = __import__("importlib").util.find_spec("mujoco") is not None
PHYSICS = pytest.mark.skipif(not HAS_MUJOCO, reason="the physics backend needs MuJoCo (pip install '.[sim]'); "
                                                    "a slim install runs the kinematic backend only")
PLOTS = ("trajectory.png", "orientation.png", "obstacle_distance.png")
HAS_PLOTS = plots_available()
"""Matplotlib is installed: deploy draws its plots (not in the slim install of make test-jazzy)."""
DRAWN = PLOTS if HAS_PLOTS else ()
POLICY = str(DEFAULT_POLICY) if DEFAULT_POLICY.is_file() else "straight_line"
_leases = []

DEPLOY_RUNS: dict[str, tuple[str, ...]] = {
    "free_running_physics": ("--free-running", "--rtf", "10", "--command-latency-ms", "200", "--backend", "physics",
                             "--no-video"),
    "free_running_kinematic": ("--free-running", "--rtf", "10", "--command-latency-ms", "200", "--backend",
                               "kinematic", "--no-video"),
    "fault_physics": ("--free-running", "--rtf", "5", "--backend", "physics", "--no-video"),
    "fault_kinematic": ("--free-running", "--rtf", "5", "--backend", "kinematic", "--no-video"),
    "kinematic": ("--backend", "kinematic", "--no-video"),
    "interrupted": ("--free-running", "--rtf", "4", "--backend", "kinematic", "--no-video"),
    "timeout": ("--free-running", "--rtf", "1", "--timeout", "25", "--backend", "kinematic", "--no-video"),
    "refused": ("--world", "BAD_WORLD", "--backend", "kinematic", "--no-video"),
    "video": (),
    "parity_killed": ("--parity", "2", "--free-running", "--rtf", "10", "--command-latency-ms", "0", "--backend",
                      "kinematic"),
}
"""The ``marsnav deploy`` flags of every run here (:func:`start_deploy` adds ``--out``,
``--workspace`` and ``--policy``); docs/ROS.md lists them (tests/test_ros_package.py checks)."""


def deploy_flags(run: str, **paths: str) -> tuple[str, ...]:
    """The flags of ``DEPLOY_RUNS[run]`` with its placeholders (``BAD_WORLD``) replaced."""
    return tuple(paths.get(flag, flag) for flag in DEPLOY_RUNS[run])


@pytest.fixture(scope="module")
def workspace(ros_workspace) -> Path:
    return ros_workspace


def a_domain() -> int:
    """A ROS domain no other deployment or test holds, kept for this test session."""
    _leases.append(reserve_domain(environ={}))
    return _leases[-1].domain_id


# --- processes ---------------------------------------------------------------------------------

def tagged_env(**extra: str) -> tuple[dict[str, str], str]:
    """The environment of a ``deploy`` process: a tag every descendant inherits, no
    ``ROS_DOMAIN_ID`` (deploy picks one) unless given."""
    tag = uuid.uuid4().hex
    env = {k: v for k, v in os.environ.items() if k != "ROS_DOMAIN_ID"}
    env.update(MARSNAV_TEST_TAG=tag, MUJOCO_GL="osmesa", MPLBACKEND="Agg", **extra)
    return env, tag


def tagged_processes(tag: str) -> list[str]:
    """Live (not zombie) processes carrying ``tag`` in their environment, as ``pid cmdline``."""
    found = []
    needle = f"MARSNAV_TEST_TAG={tag}".encode()
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit() or int(entry.name) == os.getpid():
            continue
        try:
            if needle not in (entry / "environ").read_bytes().split(b"\0"):
                continue
            state = (entry / "stat").read_text().rsplit(")", 1)[1].split()[0]
            command = (entry / "cmdline").read_bytes().replace(b"\0", b" ").decode(errors="replace")
        except OSError:
            continue
        if state != "Z":
            found.append(f"{entry.name} {command[:160]}")
    return found


def no_survivors(tag: str, within_s: float = 20.0) -> list[str]:
    deadline = time.monotonic() + within_s
    while (left := tagged_processes(tag)) and time.monotonic() < deadline:
        time.sleep(0.1)
    return left


def node_pid(name: str, out: Path) -> int | None:
    """The pid of node ``name`` of the deployment writing into ``out``."""
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            command = (entry / "cmdline").read_bytes().decode(errors="replace")
        except OSError:
            continue
        if f"lib/marsnav_ros/{name}\0" in command and str(out) in command and not command.startswith("bash"):
            return int(entry.name)
    return None


def tagged_node_pid(name: str, tag: str) -> int | None:
    """The pid of node ``name`` of the deployment tagged ``tag`` (not its bash wrapper)."""
    for line in tagged_processes(tag):
        pid, _, command = line.partition(" ")
        if command.split(" ")[:2][-1].endswith(f"lib/marsnav_ros/{name}"):
            return int(pid)
    return None


def start_deploy(out: Path, workspace: Path, env: dict[str, str], *args: str) -> subprocess.Popen:
    out.mkdir(parents=True, exist_ok=True)
    return subprocess.Popen([sys.executable, "-m", "marsnav.cli", "deploy", "--out", str(out), "--workspace",
                             str(workspace), "--policy", POLICY, *args], env=env,
                            stdout=open(out.parent / f"{out.name}.stdout", "w"),  # noqa: SIM115
                            stderr=open(out.parent / f"{out.name}.stderr", "w"))  # noqa: SIM115


def finished(process: subprocess.Popen, out: Path, timeout_s: float = 300.0) -> tuple[int, list[str]]:
    """Exit status and the lines on stderr, but for the note of a slim install that a written
    summary comes without plots (checked here: there exactly when Matplotlib is missing)."""
    code = process.wait(timeout=timeout_s)
    text = (out.parent / f"{out.name}.stderr").read_text()
    assert "Traceback" not in text, text
    lines = [line for line in text.splitlines() if line.strip()]
    note = f"marsnav deploy: {NO_PLOTS}"
    summary = out / "summary.json"
    assert (note in lines) == (not HAS_PLOTS and summary.is_file()), lines
    if summary.is_file():
        assert read_json(summary)["notes"] == ([] if HAS_PLOTS else [NO_PLOTS])
    return code, [line for line in lines if line != note]


def wait_driving(out: Path, process: subprocess.Popen, rows: int = 12, timeout_s: float = 180.0,
                 log: Path | None = None) -> None:
    """Until the log (``log``, default the deployment's ``out/rover_log.txt``) holds ``rows`` cycles
    and the rover is driving (linear > 0)."""
    log = log if log is not None else out / "rover_log.txt"
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        assert process.poll() is None, (out.parent / f"{out.name}.stderr").read_text()
        try:
            got = read_log(log) if log.exists() else []
        except ValueError:
            got = []  # a line being written
        if len(got) >= rows and got[-1].linear_m_s > 0:
            return
        time.sleep(0.05)
    raise AssertionError(f"the rover was not driving after {timeout_s} s")


def read_json(path: Path) -> dict:
    return json.loads(path.read_text())


# --- 1. free-running -------------------------------------------------------------------------------

@pytest.mark.parametrize("backend", [pytest.param("physics", marks=[PHYSICS, pytest.mark.slow]), "kinematic"])
def test_free_running_deploy_with_a_command_latency(workspace, tmp_path, backend) -> None:
    """``marsnav deploy --free-running --rtf 10 --command-latency-ms 200``: one episode with the
    clock free-running, /clock after every physics step, commands 200 ms late."""
    out = tmp_path / "run"
    env, tag = tagged_env()
    process = start_deploy(out, workspace, env, *deploy_flags(f"free_running_{backend}"))
    code, err = finished(process, out)
    summary = read_json(out / "summary.json")
    assert (code, err) == (0, []), err
    assert summary["event"] == "reached_target" and summary["contacts"] == []
    assert summary["min_clearance_m"] >= CLEARANCE_M
    assert summary["mode"] == "free_running" and summary["real_time_factor"] == 10.0
    assert summary["command_latency_ms"] == 200.0
    result = read_json(out / "sim_result.json")
    # Unthrottled: one /clock per physics step of the episode.
    assert summary["clock_messages"] >= summary["sim_time_s"] / result["physics_step_s"]
    # motion_command acted at most once per pose (the start, every cycle), and every pose it did not
    # act on is a flagged row, never a gap: on a loaded machine at 10x real time (a period is 0.1 s
    # of wall time) a pose can be answered more than half a period late (a flagged row, then the
    # answer) or be replaced by the next one before its obstacle data came (a flagged row only).
    rows = read_log(out / "rover_log.txt")
    acted = [r for r in rows if not r.stale]
    assert summary["stale_rows"] == len(rows) - len(acted)
    assert len(acted) <= summary["cycles"] + 1 <= len(acted) + summary["stale_rows"], (len(acted), summary)
    # The controller's answer to the last pose reached the sim: a stop when that pose is in the
    # arrival square (the target's shrunk by the pose-error budget), else the drive it logged. The
    # judge ends the episode in the full target square, so a sample can land in the band between
    # (free-running: where samples land depends on the load).
    last, config = acted[-1], SystemConfig.from_dict(summary["config"])
    offset = np.subtract([last.x_m, last.y_m], summary["scenario"]["target"])
    in_arrival_square = bool(np.all(np.abs(offset) <= config.derived.arrival_half_size_m))
    assert result["commands"][-1][1:] == pytest.approx([last.linear_m_s, last.angular_rad_s, 1.0], abs=1e-6)
    assert not in_arrival_square or (last.linear_m_s, last.angular_rad_s) == (0.0, 0.0)
    assert summary["faults"] == [] and set(summary["node_exit_codes"].values()) == {0}
    assert no_survivors(tag) == []


def clock_flood(domain: int, seconds: float, rate_hz: float,
                poses: list[tuple[float, float, float]], warmup_s: float = 2.0) -> tuple[int, int]:
    """Publish /clock at ``rate_hz`` (sim time 1 ms a message) for ``seconds`` of wall time and,
    after ``warmup_s`` (every reader matched), a pose every 1000 messages (one a second of sim
    time); the numbers of clock messages and poses."""
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=domain)
    node = rclpy.create_node("flood", context=context)
    clock = node.create_publisher(Clock, "/clock", 10)
    pose_pub = node.create_publisher(Pose, "/model/rover_blue/pose", 10)
    time.sleep(1.0)  # discovery
    start, sent, posed = time.monotonic(), 0, 0
    try:
        while time.monotonic() - start < seconds:
            sent += 1
            ns = 10_000_000_000 + sent * 1_000_000
            clock.publish(Clock(clock=Time(sec=ns // 10**9, nanosec=ns % 10**9)))
            if sent % 1000 == 0 and poses and time.monotonic() - start >= warmup_s:
                x, y, yaw = poses.pop(0)
                msg = Pose()
                msg.position.x, msg.position.y = x, y
                msg.orientation.z, msg.orientation.w = quaternion_from_yaw(yaw)[2:]
                pose_pub.publish(msg)
                posed += 1
            lag = start + sent / rate_hz - time.monotonic()
            if lag > 0:
                time.sleep(lag)
    finally:
        node.destroy_node()
        rclpy.shutdown(context=context)
    return sent, posed


def test_the_nodes_do_not_choke_on_a_clock_every_physics_step(workspace, tmp_path) -> None:
    """A /clock message every physics step (thousands a second, as Gazebo's bridge sends it): the
    nodes read it on demand, so it costs them little, and motion_command still acts once a pose."""
    domain = a_domain()
    install = workspace / "install"
    params = graph_parameters(str(DEFAULT_WORLD), POLICY, str(tmp_path / "log.txt"), DEFAULT)
    env = ros_environment(domain)
    nodes = {name: NodeProcess(install, name, params[name], env, tmp_path / "logs")
             for name in ("obstacle_detector", "motion_command", "command_watchdog")}
    try:
        deadline = time.monotonic() + 60
        while "policy" not in nodes["motion_command"].output() and time.monotonic() < deadline:
            time.sleep(0.1)
        time.sleep(1.0)
        before = {name: _cpu(node.pid) for name, node in nodes.items()}
        start = read_scenario(DEFAULT_WORLD).rover
        poses = [(start[0] - 0.05 * i, start[1], 0.0) for i in range(100)]
        wall0 = time.monotonic()
        sent, posed = clock_flood(domain, 6.0, 4000.0, poses)
        wall = time.monotonic() - wall0
        time.sleep(0.5)
        used = {name: _cpu(node.pid) - before[name] for name, node in nodes.items()}
        output = nodes["motion_command"].output()
    finally:
        for node in nodes.values():
            node.stop()
    assert sent > 12000 and posed >= 6
    # rclpy's own time source runs a Python callback per message: about half a core at this rate.
    for name, cpu in used.items():
        assert cpu < 0.25 * wall, (name, cpu, wall, used)
    rows = read_log(tmp_path / "log.txt")
    # One cycle per pose (the first may go out before discovery), no cycle missed.
    assert posed - 1 <= len(rows) <= posed and not any(r.stale for r in rows), (posed, rows, output)
    times = [r.time_s for r in rows]
    assert all(b - a == pytest.approx(1.0, abs=0.4) for a, b in zip(times, times[1:])), times


def _cpu(pid: int) -> float:
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


@pytest.mark.slow
@PHYSICS
def test_free_running_with_latency_gives_the_events_of_lockstep_on_20_scenarios(workspace, tmp_path) -> None:
    summary = free_running_vs_lockstep(tmp_path, DEFAULT, n=20, seed=0, policy=POLICY, workspace=workspace,
                                       real_time_factor=10.0, max_latency_ms=300.0)
    assert summary["episodes"] == 20 and summary["command_latency_ms"] == {"min": 0.0, "max": 300.0}
    assert summary["same_events"], summary["event_mismatches"]
    assert summary["free_running_contacts"] == 0 and summary["lockstep_contacts"] == 0
    assert summary["free_running_min_clearance_m"] >= CLEARANCE_M
    assert summary["faults"] == 0
    assert (tmp_path / "parity_free_running.json").is_file()


# --- 2. the command watchdog and the faults it covers ----------------------------------------------

def probe(domain: int):
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=domain)
    node = rclpy.create_node("probe", context=context)
    executor = rclpy.executors.SingleThreadedExecutor(context=context)
    executor.add_node(node)
    return context, node, executor


def test_the_command_watchdog_stops_a_silent_controller_and_keeps_stopping_it(workspace, tmp_path) -> None:
    domain = a_domain()
    # The test's node stands in for motion_command: it is the one allowed to command (graph_guard).
    watchdog = NodeProcess(workspace / "install", "command_watchdog",
                           {"use_sim_time": True, "cmd_vel_publishers": ["probe"]}, ros_environment(domain), tmp_path)
    context, node, executor = probe(domain)
    clock_pub = node.create_publisher(Clock, "/clock", 10)
    cmd_pub = node.create_publisher(Twist, "/rover_blue_cmd_vel", 10)
    zeros: list[float] = []
    now = [8.0]
    stops: list[tuple[float, float]] = []  # (linear, angular) of every stop, to check they are zero
    node.create_subscription(Twist, "/rover_blue_cmd_vel_stop",
                             lambda m: (zeros.append(now[0]), stops.append((m.linear.x, m.angular.z))), 10)

    def tick(to_s: float, step_s: float = 0.02) -> None:
        while now[0] < to_s - 1e-9:
            now[0] = round(now[0] + step_s, 6)
            sec = int(now[0])
            clock_pub.publish(Clock(clock=Time(sec=sec, nanosec=int(round((now[0] - sec) * 1e9)))))
            end = time.monotonic() + 0.02
            while time.monotonic() < end:
                executor.spin_once(timeout_sec=0.005)

    try:
        deadline = time.monotonic() + 60
        while ((cmd_pub.get_subscription_count() < 1 or clock_pub.get_subscription_count() < 1
                or node.count_publishers("/rover_blue_cmd_vel_stop") < 1) and time.monotonic() < deadline):
            executor.spin_once(timeout_sec=0.1)
        tick(10.0)  # the watchdog's readers are matched and it has the clock before anything is judged
        drive = Twist()
        drive.linear.x = 0.5
        for _ in range(3):  # a fresh command every period: never stale
            cmd_pub.publish(drive)
            sent = now[0]
            tick(sent + 1.0)
        assert zeros == [], zeros
        tick(sent + 3.0)  # silence
        assert zeros, watchdog.output()
        # Sim time runs no faster than wall time here: the confirmation adds at most its wall time.
        assert STOP_WITHIN_S - 0.01 <= zeros[0] - sent <= STOP_WITHIN_S + COMMAND_DELIVERY_WALL_S + 0.1, (zeros[0], sent)
        # It keeps publishing while stale (its own zeros are not fresh commands), zeros only.
        assert len([t for t in zeros if t > zeros[0]]) >= 5
        assert set(stops) == {(0.0, 0.0)}
        cmd_pub.publish(drive)
        resumed = now[0]
        tick(resumed + 1.0)
        assert not [t for t in zeros if resumed + 0.1 < t], "still stopping after a fresh command"
    finally:
        executor.shutdown()
        node.destroy_node()
        rclpy.shutdown(context=context)
        assert watchdog.stop() == 0
    assert "no fresh command for" in watchdog.output()


def faulted_deploy(workspace: Path, tmp_path: Path, backend: str, fault: str) -> tuple[Path, int, list[str], str]:
    out = tmp_path / "run"
    extra = {"MARSNAV_FAULT_AFTER_CYCLES": "14"} if fault == "exception" else {}
    env, tag = tagged_env(**extra)
    process = start_deploy(out, workspace, env, *deploy_flags(f"fault_{backend}"))
    if fault != "exception":
        wait_driving(out, process, rows=14)
        pid = node_pid("motion_command", out)
        assert pid is not None
        os.kill(pid, {"SIGSTOP": signal.SIGSTOP, "SIGKILL": signal.SIGKILL}[fault])
    code, err = finished(process, out)
    return out, code, err, tag


def check_the_rover_stopped(out: Path) -> dict:
    """The rover stopped within 1.2 s of the controller's last command, came to rest, touched
    nothing and kept the clearance rule; the summary and plots are there."""
    summary = read_json(out / "summary.json")
    result = read_json(out / "sim_result.json")
    assert summary["event"] == "stalled" and summary["contacts"] == []
    assert summary["min_clearance_m"] >= CLEARANCE_M
    for name in ("rover_log.txt", *DRAWN):
        assert (out / name).stat().st_size > 0, name
    moving = [r for r in result["received"] if r[3] == "controller" and (r[1], r[2]) != (0.0, 0.0)]
    last = moving[-1][0]
    stop = next(s for s in result["stops"] if s["time_s"] >= last)
    assert stop["time_s"] - last <= STOP_WITHIN_S + 1e-6, (stop, last)
    assert stop["at_rest_s"] is not None
    rest = [p for p in result["trajectory"] if p[0] >= stop["at_rest_s"] + 0.001]
    assert len(rest) >= 3 and max(math.hypot(p[1] - rest[0][1], p[2] - rest[0][2]) for p in rest) < 0.01
    return summary


@pytest.mark.parametrize("fault", ["SIGSTOP", "SIGKILL", "exception"])
@pytest.mark.slow
@PHYSICS
def test_a_failed_controller_is_stopped_in_physics(workspace, tmp_path, fault) -> None:
    out, code, err, tag = faulted_deploy(workspace, tmp_path, "physics", fault)
    assert code == 1 and len(err) == 1 and err[0].startswith("marsnav deploy: fault: motion_command"), err
    assert {"SIGSTOP": "stopped responding", "SIGKILL": "killed by SIGKILL",
            "exception": "exited with status 1 (motion_command: error: InjectedFault"}[fault] in err[0]
    assert "summary and plots in" in err[0]
    summary = check_the_rover_stopped(out)
    reasons = {s["reason"] for s in summary["stops"]}
    assert reasons & ({"controller"} if fault == "exception" else {"stale_command", "watchdog"}), summary["stops"]
    assert no_survivors(tag) == []


def test_an_exception_in_motion_command_stops_the_rover_kinematic(workspace, tmp_path) -> None:
    """The fault path without physics: the zero Twist of ``finally``, exit status 1 of the node,
    the fault named by ``deploy`` (exit 1, one line), the summary and plots written."""
    out, code, err, tag = faulted_deploy(workspace, tmp_path, "kinematic", "exception")
    assert code == 1 and len(err) == 1, err
    assert err[0].startswith("marsnav deploy: fault: motion_command exited with status 1 (motion_command: "
                             "error: InjectedFault: injected fault in cycle 15"), err
    summary = check_the_rover_stopped(out)
    assert summary["node_exit_codes"]["motion_command"] == 1
    stop = next(s for s in summary["stops"] if s["reason"] == "controller")
    assert stop["time_s"] <= 15.0 + STOP_WITHIN_S  # the node's own zero, at once
    assert no_survivors(tag) == []


class DdsFiles:
    """The Fast DDS shared-memory files (``/dev/shm``) of a deployment, seen from outside: what
    its processes map or hold open while they run, and the ports of its domain (numbered from
    the domain: 7400 + 250 * domain + ...; the domain is the deployment's alone)."""

    SHM = Path("/dev/shm")

    def __init__(self, tag: str) -> None:
        self.tag = tag
        self.seen: dict[str, int] = {}

    def record(self) -> None:
        needle = f"MARSNAV_TEST_TAG={self.tag}".encode()
        for entry in Path("/proc").iterdir():
            if not entry.name.isdigit():
                continue
            try:
                if needle not in (entry / "environ").read_bytes().split(b"\0"):
                    continue
                for line in (entry / "maps").read_text().splitlines():
                    fields = line.split(None, 5)
                    if len(fields) == 6 and self._ours(fields[5]):
                        self.seen[Path(fields[5]).name] = int(fields[4])
                for fd in (entry / "fd").iterdir():
                    target = os.readlink(fd)
                    if self._ours(target):
                        self.seen[Path(target).name] = os.stat(fd).st_ino
            except OSError:
                continue

    @staticmethod
    def _ours(path: str) -> bool:
        name = Path(path).name
        return path.startswith("/dev/shm/") and name.removeprefix("sem.").startswith(("fastdds_", "fastrtps_"))

    @classmethod
    def abandoned(cls, name: str) -> bool:
        """Nobody holds the lock of the file's segment or port (or it has none left)."""
        base = name.removeprefix("sem.").removesuffix("_mutex").removesuffix("_el").removesuffix("_sl")
        for lock in (base + "_el", base + "_sl"):
            try:
                fd = os.open(cls.SHM / lock, os.O_RDONLY)
            except FileNotFoundError:
                continue
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except OSError:
                return False  # a live participant's (someone else's: it was recreated)
            finally:
                os.close(fd)
        return True

    def left(self, domain: int) -> list[str]:
        """The deployment's files still there and abandoned."""
        ports = range(7400 + 250 * domain, 7400 + 250 * (domain + 1))
        left = set()
        for path in self.SHM.iterdir():
            name = path.name
            try:
                inode = path.stat().st_ino
            except OSError:
                continue
            port = name.removeprefix("sem.").removesuffix("_mutex").removesuffix("_el").removesuffix("_sl")
            in_domain = port.startswith(("fastdds_port", "fastrtps_port")) and \
                port.rpartition("port")[2].isdigit() and int(port.rpartition("port")[2]) in ports
            if (self.seen.get(name) == inode or in_domain) and self.abandoned(name):
                left.add(name)
        return sorted(left)


def node_fault_deploy(workspace: Path, tmp_path: Path, node: str, signum: int) -> tuple[Path, int, list[str], str,
                                                                                       DdsFiles, float]:
    """``deploy`` (kinematic, free-running at 5x) with ``signum`` sent to ``node`` once the rover
    drives; its exit status, stderr, the test tag, its Fast DDS files and the wall seconds from
    the signal to deploy's exit."""
    out = tmp_path / "run"
    env, tag = tagged_env()
    files = DdsFiles(tag)
    process = start_deploy(out, workspace, env, *deploy_flags("fault_kinematic"))
    log = out / "rover_log.txt"
    deadline = time.monotonic() + 180
    while time.monotonic() < deadline:  # as wait_driving, recording the files on the way
        assert process.poll() is None, (out.parent / f"{out.name}.stderr").read_text()
        files.record()
        try:
            rows = read_log(log) if log.exists() else []
        except ValueError:
            rows = []
        if len(rows) >= 14 and rows[-1].linear_m_s > 0:
            break
        time.sleep(0.1)
    else:
        raise AssertionError("the rover was not driving after 180 s")
    files.record()
    pid = tagged_node_pid(node, tag)
    assert pid is not None, tagged_processes(tag)
    os.kill(pid, signum)
    signalled = time.monotonic()
    while process.poll() is None and time.monotonic() < signalled + 300:
        files.record()
        time.sleep(0.2)
    code, err = finished(process, out)
    return out, code, err, tag, files, time.monotonic() - signalled


@pytest.mark.slow
@pytest.mark.parametrize("node", ["motion_command", "obstacle_detector", "command_watchdog", "sim"])
def test_a_sigkill_of_any_node_keeps_the_summary_and_plots_and_leaves_no_shared_memory(workspace, tmp_path,
                                                                                       node) -> None:
    """Whichever node is killed: ``deploy`` names it (exit 1, one line), writes the summary, the
    log rows so far and the plots, and no Fast DDS file of the deployment stays in /dev/shm (a
    killed participant's segments, ports and locks; the ports it kept of the others)."""
    out, code, err, tag, files, _ = node_fault_deploy(workspace, tmp_path, node, signal.SIGKILL)
    assert code == 1 and len(err) == 1, err
    assert err[0].startswith(f"marsnav deploy: fault: {node} was killed by SIGKILL"), err
    assert (f"summary and plots in {out}" if HAS_PLOTS else f"summary in {out}") in err[0]
    summary = read_json(out / "summary.json")
    assert summary["faults"] == [f"{node} was killed by SIGKILL"] and summary["node_exit_codes"][node] == -9
    rows = read_log(out / "rover_log.txt")
    assert len(rows) >= 14 and summary["log_rows"] == len(rows)
    for plot in DRAWN:
        assert (out / plot).stat().st_size > 0, plot
    assert set(summary["files"]) == {"log", *(p.removesuffix(".png") for p in DRAWN),
                                     *(["sim_result"] if node != "sim" else [])}
    if node == "sim":  # its record is lost: the log tells the cycles, the rest is unknown
        assert summary["event"] == "aborted" and summary["contacts"] is None and summary["stops"] is None
        assert summary["cycles"] == len(rows) - 1 and summary["sim_time_s"] == rows[-1].time_s
        assert summary["final_pose"] == [rows[-1].x_m, rows[-1].y_m, rows[-1].yaw_rad]
        assert "contacts and clearance unknown" in err[0] and not (out / "sim_result.json").exists()
    else:
        assert summary["event"] == ("reached_target" if node == "command_watchdog" else "stalled"), summary["event"]
        assert summary["contacts"] == [] and summary["min_clearance_m"] >= CLEARANCE_M
    assert len(files.seen) >= 8, files.seen  # every node's participants were seen
    assert files.left(summary["ros_domain_id"]) == []
    assert no_survivors(tag) == []


@pytest.mark.slow
def test_a_sim_killed_in_a_parity_run_keeps_the_scenarios_done(workspace, tmp_path) -> None:
    """``marsnav deploy --parity 2 --free-running``: the sim of the second scenario's free-running
    episode is killed mid-episode. The comparison of the first scenario is written with the
    second named in ``failed``; deploy says so on one line (exit 1); no process is left."""
    out = tmp_path / "run"
    env, tag = tagged_env()
    process = start_deploy(out, workspace, env, *deploy_flags("parity_killed"))
    episode = out / "episodes" / "001_free"
    wait_driving(out, process, rows=3, log=episode / "rover_log.txt")
    pid = node_pid("sim", episode)
    assert pid is not None
    os.kill(pid, signal.SIGKILL)
    code, err = finished(process, out)
    assert code == 1 and len(err) == 1, err
    assert err[0].startswith("marsnav deploy: fault: scenario 1: sim was killed by SIGKILL without a result"), err
    assert err[0].endswith(f"the scenarios done before it (1 of 2) are compared in {out}"), err
    summary = read_json(out / "parity_free_running.json")
    assert (summary["episodes"], summary["requested"], summary["interrupted"]) == (1, 2, None)
    assert summary["failed"].startswith("scenario 1: sim was killed by SIGKILL"), summary["failed"]
    assert [r["scenario"] for r in summary["rows"]] == [0] and summary["same_events"], summary["rows"]
    assert no_survivors(tag) == []


@pytest.mark.slow
def test_a_stopped_sim_is_found_and_its_partial_episode_kept(workspace, tmp_path) -> None:
    """SIGSTOP of the sim (which owns the clock: nobody else would end the episode) is found at
    once, not after ``--timeout``: the sim is resumed to stop and writes what ran, ``deploy``
    names the fault (exit 1, one line) and writes the summary and plots."""
    out, code, err, tag, files, waited = node_fault_deploy(workspace, tmp_path, "sim", signal.SIGSTOP)
    assert code == 1 and len(err) == 1, err
    assert err[0].startswith("marsnav deploy: fault: sim stopped responding (process stopped, e.g. SIGSTOP)"), err
    assert waited < 60.0, waited  # --timeout is 900 s
    summary = read_json(out / "summary.json")
    assert summary["event"] == "aborted" and summary["faults"] == ["sim stopped responding (process stopped, "
                                                                   "e.g. SIGSTOP)"]
    assert summary["contacts"] == [] and summary["min_clearance_m"] >= CLEARANCE_M
    assert read_json(out / "sim_result.json")["cycles"] == summary["cycles"] >= 13
    rows = read_log(out / "rover_log.txt")
    assert summary["log_rows"] == len(rows) >= 14
    for plot in DRAWN:
        assert (out / plot).stat().st_size > 0, plot
    assert files.left(summary["ros_domain_id"]) == []
    assert no_survivors(tag) == []


@pytest.mark.slow
def test_an_episode_past_the_timeout_keeps_its_summary_and_plots(workspace, tmp_path) -> None:
    """``--timeout 25`` for an episode of about 46 s at real time: the deployment stops the sim
    itself (nobody else would), keeps what ran, names the timeout (exit 1, one line)."""
    out = tmp_path / "run"
    env, tag = tagged_env()
    started = time.monotonic()
    process = start_deploy(out, workspace, env, *deploy_flags("timeout"))
    code, err = finished(process, out)
    assert time.monotonic() - started < 25 + 60
    assert code == 1 and len(err) == 1, err
    assert err[0].startswith("marsnav deploy: fault: sim did not end the episode within 25 s of wall time "
                             "(the deployment's timeout)"), err
    summary = read_json(out / "summary.json")
    assert summary["event"] == "aborted" and summary["interrupted"] is None
    assert len(summary["faults"]) == 1
    assert summary["faults"][0].startswith("sim did not end the episode within 25 s of wall time"), summary["faults"]
    rows = read_log(out / "rover_log.txt")
    assert len(rows) >= 3 and summary["log_rows"] == len(rows) and summary["contacts"] == []
    assert read_json(out / "sim_result.json")["cycles"] == summary["cycles"] >= 2
    for plot in DRAWN:
        assert (out / plot).stat().st_size > 0, plot
    assert no_survivors(tag) == []


# --- a clock that jumps backwards -----------------------------------------------------------------

def test_a_clock_reset_clears_motion_command_and_stops_the_rover(workspace, tmp_path) -> None:
    domain = a_domain()
    install = workspace / "install"
    params = graph_parameters(str(DEFAULT_WORLD), "straight_line", str(tmp_path / "log.txt"), DEFAULT)
    env = ros_environment(domain)
    nodes = [NodeProcess(install, name, params[name], env, tmp_path / "logs")
             for name in ("obstacle_detector", "motion_command")]
    context, node, executor = probe(domain)
    clock_pub = node.create_publisher(Clock, "/clock", 10)
    pose_pub = node.create_publisher(Pose, "/model/rover_blue/pose", 10)
    twists: list[tuple[float, float]] = []
    node.create_subscription(Twist, "/rover_blue_cmd_vel", lambda m: twists.append((m.linear.x, m.angular.z)), 10)
    start = read_scenario(DEFAULT_WORLD).rover

    def at(t: float, x: float) -> None:
        """Clock t, then a pose, until a twist answers."""
        twists.clear()
        deadline = time.monotonic() + 60
        while not twists and time.monotonic() < deadline:
            clock_pub.publish(Clock(clock=Time(sec=int(t), nanosec=0)))
            time.sleep(0.05)
            msg = Pose()
            msg.position.x, msg.position.y = x, float(start[1])
            msg.orientation.w = 1.0
            pose_pub.publish(msg)
            for _ in range(10):
                executor.spin_once(timeout_sec=0.03)
        assert twists, nodes[1].output()

    try:
        deadline = time.monotonic() + 60  # motion_command reads /clock from a node of its own
        while clock_pub.get_subscription_count() < 1 and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.1)
        for _ in range(40):  # ... whose side of the match may come later: the clock first
            clock_pub.publish(Clock(clock=Time(sec=20, nanosec=0)))
            executor.spin_once(timeout_sec=0.05)
        at(20.0, float(start[0]))
        at(21.0, float(start[0]) - 0.1)
        twists.clear()
        clock_pub.publish(Clock(clock=Time(sec=3, nanosec=0)))  # a reset: 18 s back
        deadline = time.monotonic() + 30
        while (0.0, 0.0) not in twists and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.05)
            clock_pub.publish(Clock(clock=Time(sec=3, nanosec=0)))
        assert (0.0, 0.0) in twists, nodes[1].output()
        at(4.0, float(start[0]))  # acts again at the earlier time: not refused as "stale"
    finally:
        executor.shutdown()
        node.destroy_node()
        rclpy.shutdown(context=context)
        for process in nodes:
            process.stop()
    output = nodes[1].output()
    assert "clock jumped back 18.0 s to t=3.0 s (a simulation reset): state cleared, rover stopped" in output
    rows = read_log(tmp_path / "log.txt")
    assert [r.time_s for r in rows] == [20.0, 21.0, 4.0] and not any(r.stale for r in rows)
    assert "# clock reset: jumped back 18.000 s to t=3.000 s" in (tmp_path / "log.txt").read_text()


# --- 3. isolation ----------------------------------------------------------------------------------

def test_two_deployments_at_once_on_the_domain_the_old_rule_gave_both(workspace, tmp_path) -> None:
    """In one process both would get pid % 100 + 1 under the old rule; each runs on its own."""
    scenario = tmp_path / "scenario.json"
    scenario.write_text(json.dumps(read_scenario(DEFAULT_WORLD).to_dict()))
    results: dict[int, dict] = {}
    errors: list[BaseException] = []
    env = {k: v for k, v in os.environ.items() if k != "ROS_DOMAIN_ID"}

    def deploy(i: int) -> None:
        try:
            results[i] = run_episode(tmp_path / f"d{i}", DEFAULT, scenario_json=scenario, policy="straight_line",
                                     backend="kinematic", workspace=workspace, env=env)
        except BaseException as error:  # noqa: BLE001 - reported below
            errors.append(error)

    threads = [threading.Thread(target=deploy, args=(i,)) for i in range(2)]
    for thread in threads:
        thread.start()
    for thread in threads:
        thread.join(timeout=600)
    assert not errors, errors
    # Both threads are one process: the old rule gave both domain_id_for() (the search's start).
    domains = {results[i]["ros_domain_id"] for i in range(2)}
    assert len(domains) == 2 and domains <= set(range(1, 101)), (domains, domain_id_for())
    assert all(results[i]["ros_domain_chosen"] and results[i]["ros_domain_shared_with"] is None for i in range(2))
    assert results[0]["event"] == results[1]["event"] == "reached_target"
    # Neither heard the other: the same deterministic lockstep episode, every command answered.
    assert results[0]["cycles"] == results[1]["cycles"] and results[0]["trajectory"] == results[1]["trajectory"]
    assert all(results[i]["missing_commands"] == 0 and results[i]["faults"] == [] for i in range(2))


def test_a_ros_domain_id_the_user_set_is_honoured(workspace, tmp_path) -> None:
    # A domain nobody holds, handed to the user: above the range deployments pick from (1..100),
    # so that no other deployment takes it in between (a held one would be refused).
    lease = next(lease for d in range(150, 233) if (lease := _free_domain(d)) is not None)
    domain = lease.domain_id
    lease.release()
    out = tmp_path / "run"
    env, tag = tagged_env(ROS_DOMAIN_ID=str(domain))
    process = start_deploy(out, workspace, env, *deploy_flags("kinematic"))
    code, err = finished(process, out)
    assert (code, err) == (0, []), err
    assert read_json(out / "summary.json")["ros_domain_id"] == domain
    assert no_survivors(tag) == []


def _free_domain(domain: int):
    try:
        return reserve_domain(domain, environ={})
    except DomainHeld:
        return None


# --- 4. clean shutdown -------------------------------------------------------------------------

@pytest.mark.parametrize("signum", [signal.SIGINT, pytest.param(signal.SIGTERM, marks=pytest.mark.slow)],
                         ids=["SIGINT", "SIGTERM"])
def test_a_signal_to_deploy_keeps_the_partial_episode_and_ends_every_child(workspace, tmp_path, signum) -> None:
    out = tmp_path / "run"
    env, tag = tagged_env()
    process = start_deploy(out, workspace, env, *deploy_flags("interrupted"))
    wait_driving(out, process, rows=8)
    children = tagged_processes(tag)
    assert len(children) >= 5, children  # deploy's nodes: 4 (and their wrappers)
    process.send_signal(signum)
    code, err = finished(process, out, timeout_s=60)
    name = signal.Signals(signum).name
    assert code == 128 + signum and len(err) == 1, err  # 130, 143: as marsnav.cli promises
    assert err[0].startswith(f"marsnav deploy: {name.lower()}: interrupted at t=") and "partial episode kept" in err[0]
    summary = read_json(out / "summary.json")
    assert summary["event"] == "interrupted" and summary["interrupted"] == name
    rows = read_log(out / "rover_log.txt")
    assert len(rows) >= 8 and summary["log_rows"] == len(rows)
    assert summary["cycles"] >= 8 and summary["contacts"] == []
    for plot in DRAWN:
        assert (out / plot).stat().st_size > 0
    assert no_survivors(tag) == []


def test_a_sigkill_of_deploy_still_ends_the_nodes(workspace, tmp_path) -> None:
    """PR_SET_PDEATHSIG: the nodes get SIGTERM when deploy dies, and shut down as on Ctrl-C."""
    out = tmp_path / "run"
    env, tag = tagged_env()
    process = start_deploy(out, workspace, env, *deploy_flags("interrupted"))
    wait_driving(out, process, rows=6)
    assert len(tagged_processes(tag)) >= 5
    process.kill()
    process.wait(timeout=30)
    assert no_survivors(tag) == []
    # The sim took the SIGTERM as a stop: it kept the partial episode.
    assert read_json(out / "sim_result.json")["event"] == "interrupted"


# --- 5. refusals ---------------------------------------------------------------------------------

def bad_worlds(tmp_path: Path) -> dict[str, tuple[Path, str]]:
    wide = DEFAULT.replace(**{"env.boulder_radius_m": 1.5})
    scenario = read_scenario(DEFAULT_WORLD)
    on_start = Scenario(scenario.rover, scenario.target,
                        np.vstack([scenario.rover + [1.0, 0.0], scenario.boulders[1:]]))
    return {
        "radius": (write_world(tmp_path / "radius.sdf", scenario, config=wide),
                   "has radius 1.5 m, but the safety filter guards boulders of env.boulder_radius_m = 1 m"),
        "boulder_on_start": (write_world(tmp_path / "start.sdf", on_start),
                             "<model name='boulder_0'> is 1.000 m from the rover start"),
    }


@pytest.mark.parametrize("case", ["radius", "boulder_on_start"])
def test_deploy_refuses_a_world_the_filter_does_not_match(workspace, tmp_path, case) -> None:
    world, words = bad_worlds(tmp_path)[case]
    out = tmp_path / "run"
    env, tag = tagged_env()
    process = start_deploy(out, workspace, env, *deploy_flags("refused", BAD_WORLD=str(world)))
    code, err = finished(process, out, timeout_s=120)
    assert code == 2 and len(err) == 1, err
    assert err[0].startswith(f"marsnav deploy: refused world: {world}") and words in err[0], err
    assert not (out / "ros_logs").exists() and not (out / "summary.json").exists()  # nothing started
    assert no_survivors(tag) == []


@pytest.mark.parametrize("node", ["obstacle_detector", "motion_command", "sim"])
def test_each_node_refuses_a_world_the_filter_does_not_match(workspace, tmp_path, node) -> None:
    worlds = bad_worlds(tmp_path)
    params = {"obstacle_detector": {}, "motion_command": {"policy": "straight_line", "log_path": str(tmp_path / "l.txt")},
              "sim": {"backend": "kinematic"}}[node]
    for case, (world, words) in worlds.items():
        process = NodeProcess(workspace / "install", node, {"world_file": str(world), **params},
                              ros_environment(a_domain()), tmp_path / case)
        assert process.wait(60) == 2, process.output()
        lines = [line for line in process.output().splitlines() if "error" in line.lower()]
        assert len(lines) == 1 and lines[0].startswith(f"{node}: error: {world}") and words in lines[0], lines
        assert "Traceback" not in process.output()


@pytest.mark.parametrize(("node", "name", "value", "replacement"), [
    ("motion_command", "speed_m_s", "0.3", "use env.speed_m_s"),
    ("obstacle_detector", "filter", "none", "use filter.mode"),
    ("sim", "max_cycles", "10", "use env.max_steps"),
    ("command_watchdog", "period_s", "1.0", "use env.dt_s"),
])
def test_a_parameter_the_node_does_not_declare_is_refused_by_name(workspace, tmp_path, node, name, value,
                                                                  replacement) -> None:
    base = {"motion_command": {"policy": "straight_line", "world_file": str(DEFAULT_WORLD),
                               "log_path": str(tmp_path / "l.txt")},
            "obstacle_detector": {"world_file": str(DEFAULT_WORLD)},
            "sim": {"world_file": str(DEFAULT_WORLD), "backend": "kinematic"}, "command_watchdog": {}}[node]
    process = NodeProcess(workspace / "install", node, base, ros_environment(a_domain()), tmp_path,
                          extra_args=["-p", f"{name}:={value}"])
    assert process.wait(60) == 2, process.output()
    lines = [line for line in process.output().splitlines() if line.strip()]
    error = [line for line in lines if line.startswith(f"{node}: error:")]
    assert error == [f"{node}: error: parameter {name} is not a parameter of {node} (ROS would silently "
                     f"ignore it): {replacement}" + (" (the deployed cycle limit is derived from it)"
                                                     if name == "max_cycles" else "")], lines
    assert "Traceback" not in process.output()


def test_an_undeclared_parameter_in_a_parameters_file_is_refused_too(workspace, tmp_path) -> None:
    params_file = tmp_path / "p.yaml"
    params_file.write_text("motion_command:\n  ros__parameters:\n    filter: none\n")
    process = NodeProcess(workspace / "install", "motion_command",
                          {"policy": "straight_line", "world_file": str(DEFAULT_WORLD), "log_path": str(tmp_path / "l")},
                          ros_environment(a_domain()), tmp_path, extra_args=["--params-file", str(params_file)])
    assert process.wait(60) == 2
    assert "motion_command: error: parameter filter is not a parameter of motion_command" in process.output()
    assert "use filter.mode" in process.output()


# --- 6. a deployment with video, in bounded wall time -----------------------------------------------

@pytest.mark.slow
@PHYSICS
def test_a_deployment_with_video_takes_at_most_15_s_of_wall_time(workspace, tmp_path) -> None:
    """The shipped world, physics, lockstep, with video: rendered in its own processes beside and
    after the episode. The episode (everything but the wait for the film) takes at most 15 s on
    an idle machine, scaled by the load of the shared machine; the film (1280×720 at 30 fps,
    interpolated from the physics states) is done at most 30 s after the episode."""
    out = tmp_path / "run"
    env, tag = tagged_env()
    load = os.getloadavg()[0] / os.cpu_count()
    started = time.monotonic()
    process = start_deploy(out, workspace, env, *deploy_flags("video"))
    code, err = finished(process, out)
    wall = time.monotonic() - started
    assert (code, err) == (0, []), err
    summary = read_json(out / "summary.json")
    assert summary["files"]["video"] == "rover.mp4" and (out / "rover.mp4").read_bytes()[4:8] == b"ftyp"
    film_wait = summary["timings_s"]["video"]
    episode_wall = wall - film_wait
    assert summary["sim_time_s"] >= 5 * episode_wall or load > 1.0, (episode_wall, summary["sim_time_s"], load)
    assert episode_wall <= 15.0 * max(1.0, load), (episode_wall, load, summary["timings_s"])
    assert film_wait <= 30.0 * max(1.0, load), (film_wait, load, summary["timings_s"])
    assert no_survivors(tag) == []
