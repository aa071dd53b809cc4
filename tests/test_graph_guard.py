"""One controller per rover, enforced in the graph (issue 22).

* the rule (:mod:`marsnav.deploy.graph_guard`): which publishers of the command topics are not
  the graph's own, as a pure function;
* a ``ROS_DOMAIN_ID`` another deployment holds is refused (two processes, no ROS), and by
  ``marsnav deploy`` (exit 2, one line naming the other deployment);
* the real graph: a foreign node publishing 50 m/s Twists on ``/rover_blue_cmd_vel`` (or on the
  stop topic) during a deployment stops the rover within 1.2 s of sim time, is named in the
  summary's faults, and the sim and the watchdog exit 1; the watchdog alone does the same;
* a policy that returns NaN every cycle ends the run after ``max_failed_cycles`` flagged rows.
"""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
import textwrap
import time
import uuid
from pathlib import Path

import numpy as np
import pytest

from marsnav.deploy.graph import DomainHeld, parse_holder, reserve_domain
from marsnav.deploy.graph_guard import (
    CMD_VEL_PUBLISHERS,
    STOP_PUBLISHERS,
    UNKNOWN_GRACE_S,
    UNKNOWN_NAMESPACE,
    UNKNOWN_NODE,
    ForeignPublisher,
    Publisher,
    PublisherGuard,
    check_allowed,
    foreign_publishers,
    qualified,
    resolve,
)
from marsnav.deploy.motion import DecisionFailed, MotionCore
from marsnav.deploy.params import (
    COMMAND_WATCHDOG_DEFAULTS,
    CONFIG_DEFAULTS,
    SIM_DEFAULTS,
    TOPICS,
    validate_command_watchdog,
    validate_sim,
)
from marsnav.deploy.policy import load_deployed_policy
from marsnav.policy.loading import SIGNATURE, seal
from marsnav.system import SystemConfig

ROOT = Path(__file__).resolve().parents[1]
DEFAULT = SystemConfig()
CMD_VEL, STOP = TOPICS["cmd_vel"], TOPICS["stop_cmd_vel"]
GRAPH = [("motion_command", "/"), ("command_watchdog", "/")]

DEPLOY_RUNS: dict[str, tuple[str, ...]] = {
    "foreign_publisher": ("--free-running", "--rtf", "5", "--backend", "kinematic", "--no-video"),
    "failing_policy": ("--free-running", "--rtf", "5", "--backend", "kinematic", "--no-video",
                       "--policy", "OVERFLOWING_POLICY"),
    "held_domain": ("--backend", "kinematic", "--no-video"),
}
"""The ``marsnav deploy`` flags of every run here (``--out`` and ``--workspace`` added; the
default policy unless ``--policy``); docs/ROS.md lists them (tests/test_ros_package.py checks)."""


# --- the rule ------------------------------------------------------------------------------------

def test_the_graphs_own_publishers_are_not_foreign() -> None:
    assert CMD_VEL_PUBLISHERS == ("motion_command",) and STOP_PUBLISHERS == ("command_watchdog",)
    assert SIM_DEFAULTS["cmd_vel_publishers"] == COMMAND_WATCHDOG_DEFAULTS["cmd_vel_publishers"] == ["motion_command"]
    assert SIM_DEFAULTS["stop_publishers"] == COMMAND_WATCHDOG_DEFAULTS["stop_publishers"] == ["command_watchdog"]
    assert foreign_publishers([GRAPH[0]], CMD_VEL_PUBLISHERS) == []
    assert foreign_publishers([GRAPH[1]], STOP_PUBLISHERS) == []
    assert foreign_publishers([], CMD_VEL_PUBLISHERS) == []  # no publisher (yet) is no fault


def test_any_other_publisher_is_foreign() -> None:
    found = foreign_publishers([GRAPH[0], ("teleop", "/"), ("motion_command", "/other")], CMD_VEL_PUBLISHERS)
    assert found == [Publisher("teleop", "/"), Publisher("motion_command", "/other")]
    assert [p.name for p in found] == ["/teleop", "/other/motion_command"]
    # The watchdog is the stop topic's publisher, not the controller's, and the other way round.
    assert foreign_publishers([GRAPH[1]], CMD_VEL_PUBLISHERS) == [Publisher("command_watchdog", "/")]
    assert foreign_publishers([GRAPH[0]], STOP_PUBLISHERS) == [Publisher("motion_command", "/")]


def test_a_second_controller_of_the_same_name_is_foreign() -> None:
    """Two deployments on one domain: two ``motion_command`` publishers; the second is foreign."""
    assert foreign_publishers([GRAPH[0], GRAPH[0]], CMD_VEL_PUBLISHERS) == [Publisher("motion_command", "/")]
    assert foreign_publishers([GRAPH[0], GRAPH[0], GRAPH[0]], CMD_VEL_PUBLISHERS) == [Publisher("motion_command", "/")] * 2


def test_allowed_names_resolve_against_the_checking_nodes_namespace() -> None:
    assert resolve("motion_command", "/") == "/motion_command"
    assert resolve("motion_command", "/rover_blue") == "/rover_blue/motion_command"
    assert resolve("/tools/teleop", "/rover_blue") == "/tools/teleop"
    assert qualified("n", "/a/b/") == "/a/b/n" and qualified("n", "") == "/n"
    ns = "/rover_blue"
    assert foreign_publishers([("motion_command", ns)], ["motion_command"], ns) == []
    assert foreign_publishers([("motion_command", "/")], ["motion_command"], ns) == [Publisher("motion_command", "/")]
    assert foreign_publishers([("teleop", "/tools")], ["/tools/teleop"], ns) == []


def test_a_plain_dds_writer_is_foreign_after_a_grace_and_said_so() -> None:
    """Discovery reports a new publisher a moment before its node (the graph's own too, at
    start-up): a nameless publisher is foreign once it stayed nameless UNKNOWN_GRACE_S."""
    raw = Publisher(UNKNOWN_NODE, UNKNOWN_NAMESPACE, (1, 2))
    assert foreign_publishers([GRAPH[0], (UNKNOWN_NODE, UNKNOWN_NAMESPACE, (1, 2))], CMD_VEL_PUBLISHERS) == [raw]
    assert raw.unknown and raw.describe() == "a DDS writer outside any ROS node"
    now = [100.0]
    guard = PublisherGuard({CMD_VEL: CMD_VEL_PUBLISHERS}, clock=lambda: now[0])
    assert guard.unknown_grace_s == UNKNOWN_GRACE_S == 2.0
    graph = {CMD_VEL: [(UNKNOWN_NODE, UNKNOWN_NAMESPACE, (7,))]}  # motion_command, not named yet
    guard.check(graph.__getitem__)
    now[0] += 0.05
    graph[CMD_VEL] = [("motion_command", "/", (7,)), (UNKNOWN_NODE, UNKNOWN_NAMESPACE, (9,))]
    guard.check(graph.__getitem__)  # named now; a second one appears, nameless
    now[0] += 1.9
    guard.check(graph.__getitem__)  # 1.9 s nameless: still within the grace
    now[0] += 0.2
    with pytest.raises(ForeignPublisher, match="on /rover_blue_cmd_vel: a DDS writer outside any ROS node; only "
                                               "/motion_command may publish there"):
        guard.check(graph.__getitem__)
    # Gone and back: a new endpoint's grace starts afresh.
    graph[CMD_VEL] = [("motion_command", "/", (7,))]
    guard.check(graph.__getitem__)
    graph[CMD_VEL].append((UNKNOWN_NODE, UNKNOWN_NAMESPACE, (9,)))
    guard.check(graph.__getitem__)
    # A named foreign publisher has no grace.
    graph[CMD_VEL].append(("teleop", "/", (11,)))
    with pytest.raises(ForeignPublisher, match="/teleop"):
        guard.check(graph.__getitem__)


def test_the_guard_names_the_publisher_topic_and_who_may_publish() -> None:
    guard = PublisherGuard({CMD_VEL: CMD_VEL_PUBLISHERS, STOP: STOP_PUBLISHERS})
    graph = {CMD_VEL: [GRAPH[0]], STOP: [GRAPH[1]]}
    guard.check(graph.__getitem__)  # the graph's own: nothing raised
    graph[STOP] = [GRAPH[1], ("intruder", "/lab")]
    with pytest.raises(ForeignPublisher) as raised:
        guard.check(graph.__getitem__)
    assert str(raised.value) == ("foreign publisher on /rover_blue_cmd_vel_stop: /lab/intruder (node 'intruder', "
                                 "namespace '/lab'); only /command_watchdog may publish there (one controller "
                                 "per rover): the rover is stopped")
    assert raised.value.topic == STOP and raised.value.publishers == (Publisher("intruder", "/lab"),)


@pytest.mark.parametrize("names", [[], "motion_command", [""], ["motion command"], ["1node"], ["/a//b"], [3]])
def test_the_allowed_names_are_checked_by_parameter(names) -> None:
    with pytest.raises(ValueError, match="parameter cmd_vel_publishers"):
        check_allowed(names, "cmd_vel_publishers")
    params = {**CONFIG_DEFAULTS, **SIM_DEFAULTS, "world_file": "w.sdf", "cmd_vel_publishers": names}
    with pytest.raises(ValueError, match="parameter cmd_vel_publishers"):
        validate_sim(params)
    with pytest.raises(ValueError, match="parameter stop_publishers"):
        validate_command_watchdog({**CONFIG_DEFAULTS, **COMMAND_WATCHDOG_DEFAULTS, "stop_publishers": names})
    assert check_allowed(["motion_command", "/ns/teleop_2", "_x"], "p") == ("motion_command", "/ns/teleop_2", "_x")


# --- a ROS domain another deployment holds ----------------------------------------------------------

HOLDER = textwrap.dedent("""
    import sys, time
    from marsnav.deploy.graph import reserve_domain
    lease = reserve_domain(environ={"ROS_DOMAIN_ID": sys.argv[1]}, out_dir=sys.argv[2] or None)
    print("held", lease.domain_id, flush=True)
    time.sleep(120)
""")


def free_domain() -> int:
    """A domain nobody holds now, above the range deployments pick from (1..100): no deployment
    takes it before the test hands it on."""
    for domain in range(232, 100, -1):
        try:
            reserve_domain(domain, environ={}).release()
        except DomainHeld:
            continue
        return domain
    raise AssertionError("every domain in 101..232 is held")


def hold_domain(domain: int, out_dir: str, env: dict[str, str]) -> subprocess.Popen:
    """Another process holding ``domain`` (as a deployment writing into ``out_dir``, or a plain
    reservation when it is empty), until killed."""
    holder = subprocess.Popen([sys.executable, "-c", HOLDER, str(domain), out_dir], env=env,
                              stdout=subprocess.PIPE, text=True)
    assert holder.stdout.readline().split() == ["held", str(domain)]
    return holder


def test_a_user_set_domain_another_deployment_holds_is_refused(tmp_path, monkeypatch) -> None:
    """Two deployments on one user-set ROS_DOMAIN_ID would hear each other (the clocks jump, each
    rover takes the other's commands): the second is refused, naming the first from its lock."""
    monkeypatch.setenv("XDG_RUNTIME_DIR", str(tmp_path))
    out = tmp_path / "first_run"
    holder = hold_domain(57, str(out), {**os.environ})
    try:
        with pytest.raises(DomainHeld) as raised:
            reserve_domain(environ={"ROS_DOMAIN_ID": "57"}, out_dir=tmp_path / "second_run")
        message = str(raised.value)
        assert "\n" not in message
        assert message.startswith(f"ROS_DOMAIN_ID=57 is held by another marsnav deployment, pid {holder.pid} "
                                  f"({sys.executable} -c import sys, time")
        assert f"57 {out}), output in {out} (lock {tmp_path}" in message, message
        assert "unset ROS_DOMAIN_ID to let marsnav deploy pick a free domain" in message
        # An explicit domain of a library caller is refused the same way.
        with pytest.raises(DomainHeld, match=f"the requested ROS domain is held by .*pid {holder.pid}"):
            reserve_domain(57, environ={})
        # Another domain, or one picked freely, is no problem meanwhile.
        with reserve_domain(environ={"ROS_DOMAIN_ID": "58"}) as other, reserve_domain(environ={}) as picked:
            assert other.domain_id == 58 and picked.domain_id != 57
    finally:
        holder.kill()
        holder.wait()
    with reserve_domain(environ={"ROS_DOMAIN_ID": "57"}, out_dir=tmp_path / "second_run") as lease:
        assert (lease.domain_id, lease.chosen, lease.shared_with) == (57, False, None)  # free again
        record = parse_holder((tmp_path / f"marsnav-ros-domains-{os.getuid()}" / "domain_57.lock").read_text())
        assert record["pid"] == str(os.getpid()) and record["out"] == str(tmp_path / "second_run")


def test_a_domain_another_process_reserved_is_refused_too(tmp_path, monkeypatch) -> None:
    """A lease without an output directory (a test session's, for its own deployments) is a
    reservation: honoured in its own process only."""
    monkeypatch.setenv("XDG_RUNTIME_DIR", str(tmp_path))
    holder = hold_domain(61, "", {**os.environ})
    try:
        with pytest.raises(DomainHeld, match=f"ROS_DOMAIN_ID=61 is held by another marsnav deployment, pid {holder.pid}"):
            reserve_domain(environ={"ROS_DOMAIN_ID": "61"})
    finally:
        holder.kill()
        holder.wait()


# --- a policy that fails every cycle ------------------------------------------------------------

def overflowing_policy(directory: Path) -> Path:
    """The shipped deployment policy with its observation matrix scaled to 3e38: every array
    finite and the seal valid (the loader accepts it), but the features overflow float32, so the
    action is NaN whatever the observation."""
    shipped = ROOT / "models" / "ppo_cbf_f1.npz"
    arrays = dict(np.load(shipped))
    arrays["obs_matrix"] = (arrays["obs_matrix"] * np.float32(3e38)).astype(np.float32)
    assert np.all(np.isfinite(arrays["obs_matrix"]))
    metadata = json.loads(shipped.with_suffix(".json").read_text())
    metadata.pop(SIGNATURE, None)
    path = directory / "overflowing.npz"
    np.savez(path, **arrays)
    path.with_suffix(".json").write_text(json.dumps(seal(metadata, arrays)))
    return path


def test_a_policy_whose_finite_weights_overflow_fails_every_cycle(tmp_path) -> None:
    """Each cycle fails (zero command, the policy named by its file); the third in a row ends
    the run (DecisionFailed)."""
    path = overflowing_policy(tmp_path)
    c = MotionCore(load_deployed_policy(str(path)), (20.0, 20.0), [[22.0, 2.0]], DEFAULT, policy_name=str(path))
    with np.errstate(all="ignore"):
        cycles = [c.step(5.0, 5.0 + i, 0.0, 3.0, (1.0, 0.0)) for i in range(3)]
    assert [(r.linear_m_s, r.angular_rad_s, r.failed_cycles) for r in cycles] == [(0.0, 0.0, n) for n in (1, 2, 3)]
    assert cycles[0].error == f"policy {path} returned a non-finite action [nan, nan]; stopping"
    for result in cycles[:2]:
        c.check_failures(result)
    with pytest.raises(DecisionFailed, match=f"the last: policy {path} returned a non-finite action"):
        c.check_failures(cycles[-1])


# --- the real graph ----------------------------------------------------------------------------------

def rclpy_or_skip():
    return pytest.importorskip("rclpy")


@pytest.fixture(scope="module")
def workspace(request) -> Path:
    rclpy_or_skip()
    return request.getfixturevalue("ros_workspace")


def deploy_env(**extra: str) -> tuple[dict[str, str], str]:
    """A ``deploy`` environment: no ROS_DOMAIN_ID unless given (deploy picks one), a tag every
    descendant inherits (to find survivors)."""
    tag = uuid.uuid4().hex
    env = {k: v for k, v in os.environ.items() if k != "ROS_DOMAIN_ID"}
    env.update(MARSNAV_TEST_TAG=tag, MUJOCO_GL="osmesa", MPLBACKEND="Agg", **extra)
    return env, tag


def start_deploy(out: Path, workspace: Path, env: dict[str, str], run: str, **paths: str) -> subprocess.Popen:
    flags = [paths.get(flag, flag) for flag in DEPLOY_RUNS[run]]
    out.mkdir(parents=True, exist_ok=True)
    return subprocess.Popen([sys.executable, "-m", "marsnav.cli", "deploy", "--out", str(out), "--workspace",
                             str(workspace), *flags], env=env,
                            stdout=open(out / "deploy.stdout", "w"), stderr=open(out / "deploy.stderr", "w"))  # noqa: SIM115


def deploy_result(process: subprocess.Popen, out: Path, timeout_s: float = 240.0) -> tuple[int, list[str]]:
    code = process.wait(timeout=timeout_s)
    text = (out / "deploy.stderr").read_text()
    assert "Traceback" not in text, text
    return code, [line for line in text.splitlines() if line.strip() and "no plots: they need matplotlib" not in line]


def survivors(tag: str, within_s: float = 20.0) -> list[str]:
    needle = f"MARSNAV_TEST_TAG={tag}".encode()
    deadline = time.monotonic() + within_s
    while True:
        found = []
        for entry in Path("/proc").iterdir():
            if not entry.name.isdigit() or int(entry.name) == os.getpid():
                continue
            try:
                if needle in (entry / "environ").read_bytes().split(b"\0") and \
                        (entry / "stat").read_text().rsplit(")", 1)[1].split()[0] != "Z":
                    found.append(f"{entry.name} {(entry / 'cmdline').read_bytes()[:120]!r}")
            except OSError:
                continue
        if not found or time.monotonic() > deadline:
            return found
        time.sleep(0.2)


def node_domain(name: str, out: Path, timeout_s: float = 120.0) -> int:
    """The ROS domain of the node ``name`` of the deployment writing into ``out`` (its environment)."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        for entry in Path("/proc").iterdir():
            try:
                command = (entry / "cmdline").read_bytes().decode(errors="replace")
                if f"lib/marsnav_ros/{name}\0" in command and str(out) in command and not command.startswith("bash"):
                    env = dict(v.split("=", 1) for v in (entry / "environ").read_bytes().decode().split("\0") if "=" in v)
                    return int(env["ROS_DOMAIN_ID"])
            except (OSError, KeyError, ValueError):
                continue
        time.sleep(0.1)
    raise AssertionError(f"no {name} node of {out} within {timeout_s} s")


class Intruder:
    """A foreign rclpy node (``/intruder``) on a deployment's domain: it follows ``/clock`` and,
    once :meth:`attack` is called, publishes a 50 m/s Twist every 50 ms on ``topic``."""

    def __init__(self, domain: int, name: str = "intruder") -> None:
        rclpy = rclpy_or_skip()
        from rclpy.qos import QoSProfile, ReliabilityPolicy
        from rosgraph_msgs.msg import Clock

        self.rclpy = rclpy
        self.context = rclpy.Context()
        rclpy.init(context=self.context, domain_id=domain)
        self.node = rclpy.create_node(name, context=self.context)
        self.executor = rclpy.executors.SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.sim_time_s: float | None = None
        self.node.create_subscription(Clock, TOPICS["clock"], self._clock,
                                      QoSProfile(depth=1, reliability=ReliabilityPolicy.BEST_EFFORT))
        self.publisher = None
        self.started_s: float | None = None

    def _clock(self, msg) -> None:
        self.sim_time_s = msg.clock.sec + msg.clock.nanosec / 1e9

    def spin(self, seconds: float) -> None:
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self.executor.spin_once(timeout_sec=0.01)
            if self.publisher is not None:
                self.publish()

    def attack(self, topic: str) -> None:
        from geometry_msgs.msg import Twist

        self.spin(0.2)  # the newest clock
        self.started_s = self.sim_time_s
        self.publisher = self.node.create_publisher(Twist, topic, 10)
        self._twist = Twist()
        self._twist.linear.x = 50.0
        self._last = 0.0

    def publish(self) -> None:
        if time.monotonic() - self._last >= 0.05:
            self.publisher.publish(self._twist)
            self._last = time.monotonic()

    def close(self) -> None:
        self.executor.shutdown()
        self.node.destroy_node()
        self.rclpy.shutdown(context=self.context)


def wait_rows(out: Path, rows: int, process: subprocess.Popen, timeout_s: float = 180.0) -> None:
    from marsnav.telemetry import read_log

    log = out / "rover_log.txt"
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        assert process.poll() is None, (out / "deploy.stderr").read_text()
        try:
            got = read_log(log) if log.exists() else []
        except ValueError:
            got = []
        if len(got) >= rows and got[-1].linear_m_s > 0:
            return
        time.sleep(0.05)
    raise AssertionError(f"the rover was not driving after {timeout_s} s")


@pytest.mark.ros
@pytest.mark.parametrize("topic", ["cmd_vel", pytest.param("stop_cmd_vel", marks=pytest.mark.slow)])
def test_a_foreign_command_publisher_stops_the_rover_and_is_named(workspace, tmp_path, topic) -> None:
    """A node of nobody's graph publishes 50 m/s Twists on the rover's command topic mid-episode:
    the sim (which owns the clock) stops the rover within 1.2 s of sim time of the publisher's
    creation and holds it, the episode ends ``foreign_publisher``, the summary's faults name the
    publisher (node and namespace), the sim exits 1, and no foreign command ever drove the rover
    beyond DiffDrive's limits."""
    out = tmp_path / "run"
    env, tag = deploy_env()
    process = start_deploy(out, workspace, env, "foreign_publisher")
    intruder = None
    try:
        domain = node_domain("sim", out)
        intruder = Intruder(domain)
        wait_rows(out, 10, process)
        intruder.attack(TOPICS[topic])
        deadline = time.monotonic() + 120
        while process.poll() is None and time.monotonic() < deadline:
            intruder.spin(0.1)
        started = intruder.started_s
    finally:
        if intruder is not None:
            intruder.close()
    code, err = deploy_result(process, out)
    summary = json.loads((out / "summary.json").read_text())
    result = json.loads((out / "sim_result.json").read_text())
    named = f"foreign publisher on {TOPICS[topic]}: /intruder (node 'intruder', namespace '/')"
    assert code == 1 and len(err) == 1 and err[0].startswith("marsnav deploy: fault: ") and named in err[0], err
    assert summary["event"] == "foreign_publisher", summary["event"]
    assert any(named in fault for fault in summary["faults"]), summary["faults"]
    # The sim ends the episode (the watchdog, which finds the publisher too, may still be on its way
    # out when deploy stops the graph; it is tested alone below).
    assert summary["node_exit_codes"]["sim"] == 1
    assert "Traceback" not in (out / "ros_logs" / "command_watchdog.log").read_text()
    assert named in result["error"]
    # Halted (every command refused from then on) within 1.2 s of the publisher's creation, the
    # command at the wheels zero by then: the halt's own stop, or, when the rover was already
    # stopped, a zero just before it: the watchdog's (it finds the publisher too) or the sim's own
    # stale-command stop (free running at 5x, a controller 0.24 s late on a loaded machine).
    assert started is not None and result["halted"]["reason"] == "foreign_publisher"
    assert 0.0 <= result["halted"]["time_s"] - started <= 1.2, (result["halted"], started)
    stops = [s for s in result["stops"] if started <= s["time_s"] <= result["halted"]["time_s"]]
    assert stops and all(s["reason"] in ("foreign_publisher", "watchdog", "stale_command") for s in stops), \
        result["stops"]
    # The stop in force at the halt brings the rover to rest (a watchdog zero a cycle before the
    # halt is superseded by the halt's own stop, which is then the one that comes to rest).
    stop = stops[-1]
    assert stop["at_rest_s"] is not None, result["stops"]
    # Never beyond the limits: at most v*dt between two samples, and standing still once at rest.
    trajectory = result["trajectory"]
    steps = [math.hypot(b[1] - a[1], b[2] - a[2]) for a, b in zip(trajectory, trajectory[1:])]
    assert max(steps) <= 0.5 + 1e-6, max(steps)
    rest = [p for p in trajectory if p[0] >= stop["at_rest_s"]]
    assert rest and max(math.hypot(p[1] - rest[0][1], p[2] - rest[0][2]) for p in rest) < 0.01
    assert summary["contacts"] == [] and summary["min_clearance_m"] >= DEFAULT.env.clearance_m
    assert survivors(tag) == []


@pytest.mark.ros
def test_the_watchdog_alone_stops_and_names_a_foreign_publisher(workspace, tmp_path) -> None:
    """The Gazebo setup has no sim node: the command watchdog is the guard there. A foreign
    publisher on the command topic: a zero Twist on the stop topic, one error line naming it,
    exit 1."""
    rclpy_or_skip()
    from geometry_msgs.msg import Twist

    from marsnav.deploy.graph import NodeProcess, ros_environment

    lease = reserve_domain(environ={})
    try:
        watchdog = NodeProcess(workspace / "install", "command_watchdog", {"use_sim_time": True},
                               ros_environment(lease.domain_id), tmp_path)
        intruder = Intruder(lease.domain_id, "teleop")
        stops: list[tuple[float, float]] = []
        intruder.node.create_subscription(Twist, STOP, lambda m: stops.append((m.linear.x, m.angular.z)), 10)
        try:
            deadline = time.monotonic() + 60
            while "stops the rover on" not in watchdog.output() and time.monotonic() < deadline:
                intruder.spin(0.1)
            intruder.spin(0.5)
            intruder.attack(CMD_VEL)
            deadline = time.monotonic() + 30
            while watchdog.running() and time.monotonic() < deadline:
                intruder.spin(0.05)
            intruder.spin(0.3)
        finally:
            intruder.close()
        assert watchdog.wait(10) == 1, watchdog.output()
    finally:
        lease.release()
    errors = [line for line in watchdog.output().splitlines() if line.startswith("command_watchdog: error")]
    assert errors == ["command_watchdog: error: ForeignPublisher: foreign publisher on /rover_blue_cmd_vel: /teleop "
                      "(node 'teleop', namespace '/'); only /motion_command may publish there (one controller per "
                      "rover): the rover is stopped"], watchdog.output()
    assert stops and set(stops) == {(0.0, 0.0)}
    assert "Traceback" not in watchdog.output()


@pytest.mark.ros
def test_deploy_refuses_a_user_set_domain_another_deployment_holds(workspace, tmp_path) -> None:
    holder_env = {k: v for k, v in os.environ.items() if k != "ROS_DOMAIN_ID"}
    domain = free_domain()
    first = tmp_path / "first"
    holder = hold_domain(domain, str(first), holder_env)
    out = tmp_path / "second"
    try:
        env, tag = deploy_env(ROS_DOMAIN_ID=str(domain))
        code, err = deploy_result(start_deploy(out, workspace, env, "held_domain"), out, timeout_s=180)
    finally:
        holder.kill()
        holder.wait()
    assert code == 2 and len(err) == 1, err
    assert err[0].startswith(f"marsnav deploy: ROS_DOMAIN_ID={domain} is held by another marsnav deployment, "
                             f"pid {holder.pid} (") and f"output in {first}" in err[0], err
    assert not (out / "summary.json").exists() and not (out / "ros_logs").exists()  # nothing started
    assert survivors(tag) == []


@pytest.mark.ros
def test_a_policy_returning_nan_every_cycle_ends_the_run_with_a_fault(workspace, tmp_path) -> None:
    """The policy's finite weights overflow to NaN: every cycle is a flagged row after a note
    naming the policy, the rover never moves, motion_command ends after max_failed_cycles (3)
    cycles with exit 1, and deploy names the fault, writes the summary (and plots) and exits 1,
    long before the 618-cycle time limit."""
    from marsnav.telemetry import read_log

    policy = overflowing_policy(tmp_path)
    out = tmp_path / "run"
    env, tag = deploy_env()
    code, err = deploy_result(start_deploy(out, workspace, env, "failing_policy", OVERFLOWING_POLICY=str(policy)), out)
    summary = json.loads((out / "summary.json").read_text())
    assert code == 1 and len(err) == 1, err
    assert err[0].startswith("marsnav deploy: fault: motion_command exited with status 1 (motion_command: error: "
                             "DecisionFailed: 3 consecutive cycles without a decision (max_failed_cycles = 3), the "
                             f"last: policy {policy} returned a non-finite action [nan, nan]"), err
    assert summary["node_exit_codes"]["motion_command"] == 1
    rows = read_log(out / "rover_log.txt")
    assert len(rows) >= 3 and all(r.stale for r in rows) and summary["log_rows"] == summary["stale_rows"] == len(rows)
    assert all((r.linear_m_s, r.angular_rad_s) == (0.0, 0.0) and math.isnan(r.policy_dx) for r in rows)
    notes = [line for line in (out / "rover_log.txt").read_text().splitlines()
             if line.startswith("# t=") and "no decision" in line]
    assert len(notes) == 3 and all(f"policy {policy} returned a non-finite action [nan, nan]" in n for n in notes)
    # Every cycle a flagged row at the time motion_command acted (its note's "# t=1.720 s: ..."),
    # never a gap: free-running on a loaded machine a pose answered more than half a period late
    # is still its cycle's row, at the late time, after the flagged row of the instant it missed,
    # one period after the row before (marsnav.deploy.watchdogs.StaleRows): [0.0, 1.0, 1.72, 2.05].
    period = SystemConfig().env.dt_s
    times = [r.time_s for r in rows]
    decided = [float(note.split()[1].removeprefix("t=")) for note in notes]
    assert [round(t, 3) for t in times if round(t, 3) in decided] == decided, (times, decided)
    assert times[0] == 0.0 and all(0.0 < t - before < 1.5 * period for before, t in zip(times, times[1:])), times
    assert all(round(t, 3) in decided or t == pytest.approx(before + period, abs=1e-6)
               for before, t in zip(times, times[1:])), (times, decided)
    assert summary["cycles"] <= len(rows) + SIM_DEFAULTS["max_missing_commands"] + 1
    assert summary["final_pose"][:2] == pytest.approx(summary["scenario"]["rover"], abs=1e-12)  # never moved
    if "trajectory" in summary["files"]:
        for name in ("trajectory.png", "orientation.png", "obstacle_distance.png"):
            assert (out / name).stat().st_size > 0
    else:
        assert summary["notes"], summary  # the slim install says why there are no plots
    assert survivors(tag) == []
