"""The ROS 2 nodes for real: colcon-built into a temporary workspace, started from its install
space as separate processes, talking over DDS (rclpy, Fast DDS) on a ROS domain of their own
(leased: no other deployment or test on the machine holds it).

Black-box tests publish and read topics from a test node; episode tests run the four nodes
with the sim node in lockstep and read the sim's result and motion_command's TXT log. Tests of
the physics backend skip where MuJoCo is not installed (a slim install).
"""

from __future__ import annotations

import json
import math
import os
import signal
import time
from pathlib import Path

import numpy as np
import pytest

rclpy = pytest.importorskip("rclpy")

from geometry_msgs.msg import Pose, Twist  # noqa: E402
from std_msgs.msg import Float32  # noqa: E402

from marsnav.compose import rollout  # noqa: E402
from marsnav.controllers import StraightLinePolicy  # noqa: E402
from marsnav.deploy.graph import (  # noqa: E402
    ROS_NODES_DIR,
    Graph,
    NodeProcess,
    reserve_domain,
    ros_environment,
)
from marsnav.deploy.motion import MotionCore  # noqa: E402
from marsnav.deploy.obstacles import ObstacleDetector  # noqa: E402
from marsnav.deploy.orchestrator import (  # noqa: E402
    DEFAULT_POLICY,
    DEFAULT_WORLD,
    deployment_config,
    run_episode,
)
from marsnav.deploy.params import COMMAND_GRACE_S, config_of, graph_parameters, ros_parameters_yaml  # noqa: E402
from marsnav.deploy.quaternion import quaternion_from_yaw, yaw_from_quaternion  # noqa: E402
from marsnav.deploy.simcore import SimCore, make_backend  # noqa: E402
from marsnav.env import Scenario, ScenarioBatch, nearest_obstacle, sample_scenario  # noqa: E402
from marsnav.env.rules import Event  # noqa: E402
from marsnav.system import SystemConfig  # noqa: E402
from marsnav.telemetry import read_log  # noqa: E402

pytestmark = pytest.mark.ros

_leases = []


def next_domain() -> int:
    """A ROS domain of this test's own (leased until the session ends), so that tests, and
    deployments of other users of the machine, cannot hear each other."""
    _leases.append(reserve_domain(environ={}))
    return _leases[-1].domain_id


def needs_mujoco() -> None:
    pytest.importorskip("mujoco", reason="the physics backend needs MuJoCo (pip install '.[sim]'); "
                                         "a slim install runs the kinematic backend only")


def deployment_policy() -> str:
    """The shipped policy when it is there; the classical baseline otherwise."""
    return str(DEFAULT_POLICY) if DEFAULT_POLICY.is_file() else "straight_line"


@pytest.fixture(scope="session")
def install(ros_workspace) -> Path:
    return ros_workspace / "install"


class Probe:
    """A test-side rclpy node on its own context (publishes the pose, records the outputs)."""

    def __init__(self, domain: int) -> None:
        self.context = rclpy.Context()
        rclpy.init(context=self.context, domain_id=domain)
        self.node = rclpy.create_node("probe", context=self.context)
        self.executor = rclpy.executors.SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.pose_pub = self.node.create_publisher(Pose, "/model/rover_blue/pose", 10)
        self.distances: list[float] = []
        self.directions: list[Pose] = []
        self.twists: list[tuple[float, float]] = []
        self.node.create_subscription(Float32, "/distance_of_closest_obstacle",
                                      lambda m: self.distances.append(m.data), 10)
        self.node.create_subscription(Pose, "/direction_of_closest_obstacle", self.directions.append, 10)
        self.node.create_subscription(Twist, "/rover_blue_cmd_vel",
                                      lambda m: self.twists.append((m.linear.x, m.angular.z)), 10)

    def publish_pose(self, x: float, y: float, yaw: float) -> None:
        msg = Pose()
        msg.position.x, msg.position.y = float(x), float(y)
        msg.orientation.x, msg.orientation.y, msg.orientation.z, msg.orientation.w = quaternion_from_yaw(yaw) \
            if math.isfinite(yaw) else (0.0, 0.0, math.nan, math.nan)
        self.pose_pub.publish(msg)

    def spin_until(self, condition, timeout_s: float, every=None, period_s: float = 0.3) -> bool:
        deadline = time.monotonic() + timeout_s
        next_call = 0.0
        while time.monotonic() < deadline:
            if condition():
                return True
            if every is not None and time.monotonic() >= next_call:
                every()
                next_call = time.monotonic() + period_s
            self.executor.spin_once(timeout_sec=0.05)
        return condition()

    def close(self) -> None:
        self.executor.shutdown()
        self.node.destroy_node()
        rclpy.shutdown(context=self.context)


def start(install: Path, name: str, params: dict, domain: int, log_dir: Path, extra_args=()) -> NodeProcess:
    return NodeProcess(install, name, params, ros_environment(domain), log_dir, extra_args)


def test_obstacle_detector_black_box(install, tmp_path) -> None:
    domain = next_domain()
    boulders = np.array([[5.0, 5.0], [15.0, 12.0], [20.0, 3.0]])
    node = start(install, "obstacle_detector", {"obstacles": boulders.reshape(-1).tolist()}, domain, tmp_path)
    probe = Probe(domain)
    try:
        for x, y in [(8.0, 9.0), (17.0, 4.5)]:
            probe.distances.clear()
            probe.directions.clear()
            assert probe.spin_until(lambda: probe.distances and probe.directions, 30.0,
                                    every=lambda x=x, y=y: probe.publish_pose(x, y, 0.3)), node.output()
            d, u = nearest_obstacle(np.array([x, y]), boulders)
            assert probe.distances[-1] == pytest.approx(float(d), abs=1e-5)  # Float32 on the wire
            direction = probe.directions[-1]
            assert (direction.position.x, direction.position.y, direction.position.z) == pytest.approx(
                (u[0], u[1], 0.0), abs=1e-12)
            q = direction.orientation
            yaw = math.atan2(2 * (q.w * q.z + q.x * q.y), 1 - 2 * (q.y ** 2 + q.z ** 2))
            assert yaw == pytest.approx(math.atan2(u[1], u[0]), abs=1e-9)
    finally:
        probe.close()
        assert node.stop() == 0


def motion_params(tmp_path: Path, **changes) -> dict:
    params = {"policy": "straight_line", "target": [20.0, 20.0], "obstacles": [3.0, 20.0],
              "log_path": str(tmp_path / "log.txt"), "use_sim_time": False}
    params.update(changes)
    return params


def test_nan_pose_gives_zero_twist_and_an_error(install, tmp_path) -> None:
    domain = next_domain()
    detector = start(install, "obstacle_detector", {"obstacles": [3.0, 20.0]}, domain, tmp_path)
    motion = start(install, "motion_command", motion_params(tmp_path), domain, tmp_path)
    probe = Probe(domain)
    try:
        # A valid pose first: the rover is commanded to turn towards the target (not zero).
        assert probe.spin_until(lambda: probe.twists, 30.0, every=lambda: probe.publish_pose(5.0, 5.0, 0.0))
        # At (5, 5) facing +x with the target at (20, 20): turn left at the 10 deg/s limit.
        assert probe.twists[0] == (0.0, pytest.approx(math.radians(10.0)))
        probe.twists.clear()
        probe.publish_pose(math.nan, 5.0, 0.0)
        assert probe.spin_until(lambda: probe.twists, 5.0)
        assert probe.twists[0] == (0.0, 0.0)
        assert all(math.isfinite(v) for t in probe.twists for v in t)
        assert probe.spin_until(lambda: "non-finite pose" in motion.output(), 5.0), motion.output()
        assert "[ERROR]" in motion.output()
    finally:
        probe.close()
        motion.stop()
        detector.stop()
    assert len(read_log(tmp_path / "log.txt")) == 1  # the NaN cycle is never logged as data


def test_missing_model_file_and_bad_parameters_fail_clearly(install, tmp_path) -> None:
    domain = next_domain()
    missing = tmp_path / "models" / "missing_policy.npz"
    cases = {
        "missing": (motion_params(tmp_path, policy=str(missing)), [f"policy weights {missing} do not exist"]),
        "speed": (motion_params(tmp_path, **{"env.speed_m_s": -0.5}), ["env.speed_m_s must be a finite number > 0"]),
        "gamma": (motion_params(tmp_path, **{"filter.gamma": 1.5}), ["filter.gamma must lie in (0, 1]"]),
        # Settings take any ROS type; the configuration names the key of a wrong one.
        "type": (motion_params(tmp_path, **{"env.max_steps": 1.5}), ["env.max_steps must be an integer"]),
        # The controller never injects a disturbance: they are the sim node's parameters.
        "disturbance": (motion_params(tmp_path, **{"disturbance.pose_noise_m": 0.1}),
                        ["motion_command: error: parameter disturbance.pose_noise_m is 0.1, but motion_command "
                         "never injects a disturbance"]),
    }
    procs = {k: start(install, "motion_command", p, domain, tmp_path / k) for k, (p, _) in cases.items()}
    detector = start(install, "obstacle_detector", {"obstacles": [3.0, 20.0], "disturbance.pose_dropout": 0.1},
                     domain, tmp_path / "detector")
    for key, (_, messages) in cases.items():
        assert procs[key].wait(60) == 2
        for message in messages:
            assert message in procs[key].output()
    assert detector.wait(60) == 2
    assert ("obstacle_detector: error: parameter disturbance.pose_dropout is 0.1, but obstacle_detector never "
            "injects a disturbance") in detector.output()
    with pytest.raises(FileNotFoundError, match=str(missing)):
        run_episode(tmp_path / "out", SystemConfig(), world=DEFAULT_WORLD, policy=missing, workspace=install.parent)


def first_twists(install: Path, tmp_path: Path, params: dict, poses, extra_args=()) -> tuple[list, str]:
    """Start obstacle_detector and motion_command, send each pose until a twist answers it;
    returns the first twist per pose and motion_command's output."""
    domain = next_domain()
    detector = start(install, "obstacle_detector", {"obstacles": params["obstacles"]}, domain, tmp_path / "d")
    motion = start(install, "motion_command", params, domain, tmp_path / "m", extra_args)
    probe = Probe(domain)
    twists = []
    try:
        for pose in poses:
            probe.twists.clear()
            assert probe.spin_until(lambda: probe.twists, 30.0, every=lambda p=pose: probe.publish_pose(*p)), \
                motion.output()
            twists.append(probe.twists[0])
        output = motion.output()
    finally:
        probe.close()
        assert motion.stop() == 0
        detector.stop()
    return twists, output


def expected_twist(params: dict, config: SystemConfig, pose) -> tuple[float, float]:
    """What the configuration's closed-loop decision commands at ``pose`` (in-process)."""
    boulders = np.reshape(params["obstacles"], (-1, 2))
    reading = ObstacleDetector(boulders, config.env.boulder_radius_m).detect(*pose[:2])
    cycle = MotionCore(StraightLinePolicy(), params["target"], boulders, config).step(
        *pose, float(np.float32(reading.distance_m)), reading.direction)
    return cycle.linear_m_s, cycle.angular_rad_s


# A boulder centre 3 m straight ahead of the rover: the deployment filter brakes it to 0.164 m/s,
# the assignment's 2 m rule to 0.417 m/s.
AHEAD = {"target": [20.0, 5.0], "obstacles": [8.0, 5.0]}
FACING_IT = (5.0, 5.0, 0.0)


def test_a_ros_parameter_sets_the_system_configuration(install, tmp_path) -> None:
    """``-p filter.mode:=assignment``: the node builds that configuration's filter."""
    params = motion_params(tmp_path, **AHEAD, **{"filter.mode": "assignment"})
    assignment = config_of(params)
    assert assignment == SystemConfig().replace(**{"filter.mode": "assignment"})
    expected = expected_twist(params, assignment, FACING_IT)
    assert expected[0] == pytest.approx(0.41667, abs=1e-4)
    assert expected[0] != pytest.approx(expected_twist(params, SystemConfig(), FACING_IT)[0], abs=0.1)
    (twist,), output = first_twists(install, tmp_path, params, [FACING_IT])
    assert twist == pytest.approx(expected, abs=1e-12)
    assert f"filter assignment, execution {assignment.rover.execution}" in output


def test_a_params_file_sets_the_system_configuration(install, tmp_path) -> None:
    """``--params-file`` with the YAML of a configuration (nested sections under ``/**``, as
    the shipped config/marsnav.yaml): the node builds exactly that configuration."""
    config = SystemConfig().replace(**{"filter.mode": "assignment", "rover.max_turn_rate_deg_s": 5.0})
    path = tmp_path / "config.yaml"
    path.write_text(ros_parameters_yaml(config))
    params = motion_params(tmp_path, **AHEAD)
    turning = (5.0, 5.0, math.pi / 2)  # facing +y with the target along +x: turn right at 5 deg/s
    twists, output = first_twists(install, tmp_path, params, [FACING_IT, turning],
                                  extra_args=["--params-file", str(path)])
    assert twists == [pytest.approx(expected_twist(params, config, p), abs=1e-12) for p in (FACING_IT, turning)]
    assert twists[0][0] == pytest.approx(0.41667, abs=1e-4)  # the assignment filter's braking
    assert twists[1] == (0.0, pytest.approx(-math.radians(5.0)))
    assert f"filter assignment, execution {config.rover.execution}" in output


def scenario_file(tmp_path: Path, seed: int) -> Path:
    path = tmp_path / f"scenario_{seed}.json"
    path.write_text(json.dumps(sample_scenario(np.random.default_rng(seed)).to_dict()))
    return path


def test_full_episode_reaches_target_without_contact(install, tmp_path) -> None:
    needs_mujoco()
    result = run_episode(tmp_path, deployment_config(deployment_policy()), world=DEFAULT_WORLD, policy=deployment_policy(), backend="physics",
                         workspace=install.parent, domain_id=next_domain())
    assert result["event"] == "reached_target", result["event"]
    assert result["contacts"] == [] and result["min_clearance_m"] >= 1.0
    assert result["missing_commands"] == 0
    assert set(result["node_exit_codes"].values()) == {0}
    rows = read_log(result["log_path"])
    assert len(rows) == result["cycles"] + 1  # every cycle, and the arrival
    assert all(abs(r.linear_m_s) <= 0.5 and abs(r.angular_rad_s) <= math.radians(10) + 1e-12 for r in rows)
    assert (rows[-1].linear_m_s, rows[-1].angular_rad_s) == (0.0, 0.0)
    assert result["commands"][-1][1:3] == [0.0, 0.0]  # the zero Twist of the arrival reached the sim
    assert result["speedup_vs_real_time"] > 1.0
    assert not any(r.stale for r in rows) and result["faults"] == []
    assert all(s["reason"] == "controller" for s in result["stops"])  # no safety stop was needed
    # The watchdog's stops come on a topic of their own: none here, only the controller's commands.
    assert {r[3] for r in result["received"]} == {"controller"}


def test_twenty_percent_of_poses_dropped_still_no_contact(install, tmp_path) -> None:
    needs_mujoco()
    result = run_episode(tmp_path, deployment_config(deployment_policy()), world=DEFAULT_WORLD, policy=deployment_policy(), backend="physics",
                         workspace=install.parent, domain_id=next_domain(), drop_fraction=0.2,
                         fault_seed=7)
    assert result["poses_dropped"] >= 5
    assert result["contacts"] == [] and result["min_clearance_m"] >= 1.0
    assert result["event"] == "reached_target"
    # Every cycle is a row, the missed ones flagged: no gaps in the log.
    rows = read_log(result["log_path"])
    times = [r.time_s for r in rows]
    assert np.allclose(np.diff(times), 1.0), times
    assert result["poses_dropped"] - 1 <= sum(r.stale for r in rows) <= result["poses_dropped"]


SHORT_EPISODES = SystemConfig().replace(**{"env.max_steps": 21})
"""F1's time limit 21·3 + 18 = 81 cycles: a bounded real-time episode."""


def run_graph_until(install: Path, tmp_path: Path, domain: int, condition, **sim) -> tuple[Graph, dict]:
    """Start the graph in real-time mode (slow enough to act on mid-episode) on a long drive."""
    scenario = scenario_file(tmp_path, 0)
    params = graph_parameters("", "straight_line", str(tmp_path / "rover_log.txt"), SHORT_EPISODES,
                              result_path=str(tmp_path / "result.json"), backend="kinematic",
                              scenario_json=str(scenario), lockstep=False, real_time_factor=8.0,
                              max_missing_commands=4, **sim)
    return Graph(install, params, tmp_path / "ros_logs", domain_id=domain), params


def wait_for_log(path: Path, condition, timeout_s: float) -> None:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if path.exists():
            try:
                if condition(read_log(path)):
                    return
            except ValueError:
                pass  # a line being written
        time.sleep(0.05)
    raise AssertionError(f"log condition not met within {timeout_s} s")


def test_obstacle_data_stopped_means_stop_within_two_cycles(install, tmp_path) -> None:
    graph, _ = run_graph_until(install, tmp_path, next_domain(), None)
    log = tmp_path / "rover_log.txt"
    with graph:
        wait_for_log(log, lambda rows: len(rows) >= 22 and rows[-1].linear_m_s > 0, 90)
        graph.nodes["obstacle_detector"].signal(signal.SIGTERM)
        assert graph.nodes["obstacle_detector"].wait(30) == 0
        graph.wait_sim(120)
        motion_output = graph.nodes["motion_command"].output()
    result = json.loads((tmp_path / "result.json").read_text())
    rows = read_log(log)
    last = max(r.time_s for r in rows if not r.stale)  # the last cycle with obstacle data
    assert "stale input: no fresh obstacle distance, obstacle direction" in motion_output
    # motion_command commands nothing; the command watchdog and the sim's rule stop the rover. The
    # sim's rule counts from the last command it received: the answer to the last cycle with data,
    # which reaches a free-running sim (8x real time) later in sim time the busier the machine.
    answered = max(r[0] for r in result["received"] if r[3] == "controller")
    assert answered >= last
    stop = next(s for s in result["stops"] if s["time_s"] > last - 1)
    assert stop["reason"] in ("stale_command", "watchdog") and stop["time_s"] <= answered + 1.2 + 0.1
    after = [c for c in result["commands"] if c[0] >= last + 2]
    assert after and all(c[1:3] == [0.0, 0.0] for c in after)
    poses = [tuple(p[1:]) for p in result["trajectory"] if p[0] >= last + 2]
    assert len(poses) >= 3 and len(set(poses)) == 1, "the rover kept moving"
    moved = [p for p in result["trajectory"] if last - 3 <= p[0] <= last]
    assert len({tuple(p[1:3]) for p in moved}) > 1, "the rover was not driving when the data stopped"
    # The missed cycles are flagged rows, one a period, not a gap. (Real time: a pose answered half
    # a period late on a busy machine is flagged too, earlier in the episode.)
    stale = [r.time_s for r in rows if r.stale and r.time_s > last]
    assert len(stale) >= 2
    assert np.allclose(np.diff([last, *stale]), 1.0, atol=0.2), stale


@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_shutdown_sends_a_zero_twist_that_reaches_the_sim(install, tmp_path, signum) -> None:
    graph, _ = run_graph_until(install, tmp_path, next_domain(), None)
    log = tmp_path / "rover_log.txt"
    with graph:
        wait_for_log(log, lambda rows: len(rows) >= 22 and rows[-1].linear_m_s > 0, 90)
        motion = graph.nodes["motion_command"]
        motion.signal(signum)
        assert motion.wait(30) == 0, motion.output()
        graph.wait_sim(120)
        output = motion.output()
    result = json.loads((tmp_path / "result.json").read_text())
    received = [r for r in result["received"] if r[3] == "controller"]
    assert received[-1][1:3] == [0.0, 0.0], received[-3:]
    assert any(r[1] > 0 for r in received[-5:-1]), "the rover was not driving at the signal"
    assert f"shutting down (signal {int(signum)}): zero Twist sent" in output
    assert result["event"] == "stalled"  # the controller is gone; the sim ends the episode


def kinematic_loop(scenario: Scenario, config: SystemConfig, policy) -> dict:
    """The lockstep episode of the ROS graph with the kinematic backend, in one process: the
    sim's core on the same rover (DiffDrive's limits from the configuration, the sim node's
    stale-command rule, its disturbances: the pose it sends is measured), the detector, the
    controller's cycle, and what the wire does to the numbers (the distance as Float32, the yaw
    through a quaternion)."""
    sim = SimCore(make_backend("kinematic", None, limits=config.derived.diff_drive), scenario, config,
                  command_timeout_s=config.env.dt_s + COMMAND_GRACE_S)
    detector = ObstacleDetector(scenario.boulders, config.env.boulder_radius_m)
    core = MotionCore(policy, scenario.target, scenario.boulders, config)
    trajectory = [[sim.time_s, *sim.pose()]]
    event = Event.NONE
    while event == Event.NONE:
        x, y, yaw = sim.measured_pose()
        yaw = yaw_from_quaternion(*quaternion_from_yaw(yaw))
        reading = detector.detect(x, y)
        command = core.step(x, y, yaw, float(np.float32(reading.distance_m)), reading.direction)
        event = sim.step((command.linear_m_s, command.angular_rad_s))
        trajectory.append([sim.time_s, *sim.pose()])
    return {"event": event.label, "cycles": sim.cycles, "trajectory": trajectory}


def test_f3_lockstep_equals_the_kinematic_loop_and_f1s_events(install, tmp_path) -> None:
    """The ROS graph with the kinematic backend reproduces the same closed loop run in one
    process (same configuration, policy and rover: F1's unicycle behind DiffDrive's limiters),
    cycle for cycle; and F1's events, at most a cycle later (the limiters' ramps)."""
    config = SystemConfig()
    for seed in (1, 2):
        path = scenario_file(tmp_path, seed)
        result = run_episode(tmp_path / str(seed), config, scenario_json=path, policy="straight_line",
                             backend="kinematic", workspace=install.parent, domain_id=next_domain())
        scenario = Scenario.from_dict(json.loads(path.read_text()))
        expected = kinematic_loop(scenario, config, StraightLinePolicy())
        assert (result["event"], result["cycles"]) == (expected["event"], expected["cycles"])
        assert len(result["trajectory"]) == len(expected["trajectory"])
        np.testing.assert_allclose(result["trajectory"], expected["trajectory"], atol=1e-4)
        np.testing.assert_allclose(result["final_pose"][:2], expected["trajectory"][-1][1:3], atol=1e-4)
        # Every row's obstacle data is the detector's answer to that row's pose, never the previous
        # pose's (the straight-line policy ignores it, so the trajectory alone would not tell).
        detector = ObstacleDetector(scenario.boulders, config.env.boulder_radius_m)
        rows = read_log(result["log_path"])
        assert len(rows) == result["cycles"] + 1
        for row in rows:
            reading = detector.detect(row.x_m, row.y_m)
            assert (row.obstacle_distance_m, (row.obstacle_dx, row.obstacle_dy)) == (
                float(np.float32(reading.distance_m)), reading.direction), row
        f1 = rollout("F1", StraightLinePolicy(), ScenarioBatch.stack([scenario]), config)
        assert result["event"] == Event(int(f1.event[0])).label
        assert int(f1.steps[0]) <= result["cycles"] <= int(f1.steps[0]) + 1
        # Wall time: the bound holds on an idle machine; a shared one more loaded than its cores says nothing.
        load = os.getloadavg()[0] / os.cpu_count()
        assert result["speedup_vs_real_time"] >= 30.0 or load > 1.0 or os.environ.get("CI_SLOW_MACHINE"), load
        if seed == 1:  # lockstep is deterministic: the same run again, bit for bit
            again = run_episode(tmp_path / "again", config, scenario_json=path, policy="straight_line",
                                backend="kinematic", workspace=install.parent, domain_id=next_domain())
            assert again["trajectory"] == result["trajectory"] and again["commands"] == result["commands"]


def test_a_disturbed_episode_misleads_the_controller_never_the_judge(install, tmp_path) -> None:
    """The sim injects the configuration's disturbances (issue 19): motion_command's log holds the
    measured poses the sim sent, within noise + bias of the true trajectory on every cycle with a
    new pose (the previous measurement again on a dropped one), while the sim judges the true
    trajectory (its clearance is the true one); and the graph is the in-process loop with the
    same disturbances, cycle for cycle."""
    config = SystemConfig().replace(**{
        "disturbance.pose_noise_m": 0.05, "disturbance.pose_bias_m": 0.03, "disturbance.heading_noise_deg": 2.0,
        "disturbance.command_latency_s": 0.2, "disturbance.pose_dropout": 0.1, "disturbance.speed_scale_error": 0.1})
    path = scenario_file(tmp_path, 1)
    scenario = Scenario.from_dict(json.loads(path.read_text()))
    result = run_episode(tmp_path / "run", config, scenario_json=path, policy="straight_line", backend="kinematic",
                         workspace=install.parent, domain_id=next_domain())
    assert result["event"] == "reached_target" and result["faults"] == []
    rows = read_log(result["log_path"])
    true, measured = np.array(result["trajectory"]), np.array(result["measured"])
    assert len(rows) == len(true) == len(measured) == result["cycles"] + 1 and not any(r.stale for r in rows)
    for row, sent in zip(rows, measured):  # the controller decided on the measured pose
        assert (row.x_m, row.y_m) == (sent[1], sent[2]) and row.yaw_rad == pytest.approx(sent[3], abs=1e-9)
    new = measured[:, 4] == 0.0
    assert result["poses_reused"] == int((~new).sum()) > 0 and new[0]
    for i in np.flatnonzero(~new):  # a dropped pose: the previous measurement again
        assert np.array_equal(measured[i, 1:4], measured[i - 1, 1:4])
    offset = np.hypot(*(measured[:, 1:3] - true[:, 1:3]).T)
    assert 0.0 < offset[new].max() <= 0.05 + 0.03 + 1e-9
    # The judge's clearance is the true trajectory's, not what the controller was told.
    true_clearance = min(float(nearest_obstacle(p, scenario.boulders)[0]) for p in true[:, 1:3])
    assert result["min_clearance_m"] == pytest.approx(true_clearance, abs=1e-9)
    assert min(r.obstacle_distance_m for r in rows) != pytest.approx(true_clearance, abs=1e-3)
    expected = kinematic_loop(scenario, config, StraightLinePolicy())
    assert (result["event"], result["cycles"]) == (expected["event"], expected["cycles"])
    np.testing.assert_allclose(result["trajectory"], expected["trajectory"], atol=1e-4)


def test_the_sim_node_refuses_a_disturbance_it_cannot_run(install, tmp_path) -> None:
    """Exit status 2 and one line, never an undisturbed run: a wheel friction the world file does
    not hold (or on the kinematic backend), two command latencies."""
    slippery = {"disturbance.wheel_friction_scale": 0.5}
    cases = {
        "world": ({"world_file": str(DEFAULT_WORLD), "backend": "physics", **slippery},
                  f"sim: error: {DEFAULT_WORLD}: disturbance.wheel_friction_scale is 0.5, but the world's wheel"),
        "kinematic": ({"world_file": str(DEFAULT_WORLD), "backend": "kinematic", **slippery},
                      "sim: error: disturbance.wheel_friction_scale is 0.5, but the kinematic backend"),
        "latencies": ({"world_file": str(DEFAULT_WORLD), "backend": "kinematic", "command_latency_ms": 100.0,
                       "disturbance.command_latency_s": 0.2},
                      "sim: error: parameters command_latency_ms (100 ms) and disturbance.command_latency_s "
                      "(0.2 s) are both set"),
    }
    procs = {case: start(install, "sim", params, next_domain(), tmp_path / case) for case, (params, _) in cases.items()}
    for case, (_, words) in cases.items():
        assert procs[case].wait(60) == 2, procs[case].output()
        errors = [line for line in procs[case].output().splitlines() if line.startswith("sim: error:")]
        assert len(errors) == 1 and errors[0].startswith(words), errors
        assert "Traceback" not in procs[case].output()


# --- the private rclpy the nodes use, on this distribution ------------------------------------------

def test_the_private_rclpy_the_nodes_rely_on_is_there(tmp_path) -> None:
    """``marsnav_ros.rclpy_private`` (the one module reaching past public rclpy, for the /clock
    flood) on this rclpy: the node's time source drives its clock, take_message takes what a
    never-spun subscription queued. Under .venv (Kilted) and .venv-jazzy (Jazzy) alike; a
    release without one of them fails here, naming it."""
    import sys
    from importlib import import_module

    from builtin_interfaces.msg import Time
    from rclpy.parameter import Parameter
    from rosgraph_msgs.msg import Clock

    sys.path.insert(0, str(ROS_NODES_DIR))
    try:
        private = import_module("marsnav_ros.rclpy_private")
    finally:
        sys.path.remove(str(ROS_NODES_DIR))
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=next_domain())
    try:
        node = rclpy.create_node("private_api_probe", context=context,
                                 parameter_overrides=[Parameter("use_sim_time", value=True)])
        reader = rclpy.create_node("private_api_reader", context=context)
        subscription = reader.create_subscription(Twist, "/private_api_probe", lambda _msg: None, 10)
        publisher = node.create_publisher(Twist, "/private_api_probe", 10)
        try:
            private.check(node, subscription)  # names the attribute a release removed
            source = private.time_source(node)
            source.detach_node()
            source.clock_callback(Clock(clock=Time(sec=42, nanosec=5)))
            assert node.get_clock().now().nanoseconds == 42_000_000_005
            deadline = time.monotonic() + 30
            while publisher.get_subscription_count() < 1 and time.monotonic() < deadline:
                time.sleep(0.05)
            sent = Twist()
            sent.linear.x = 0.25
            publisher.publish(sent)
            publisher.publish(sent)
            taken: list = []
            deadline = time.monotonic() + 10
            while len(taken) < 2 and time.monotonic() < deadline:
                taken += private.take_all(subscription, Twist)
                time.sleep(0.02)
            assert [msg.linear.x for msg, _info in taken] == [0.25, 0.25]
            assert all("received_timestamp" in info for _msg, info in taken)
        finally:
            reader.destroy_node()
            node.destroy_node()
    finally:
        rclpy.shutdown(context=context)

    class Gone:
        handle = object()

    with pytest.raises(private.PrivateApiGone, match=r"rclpy .* has no Node\._time_source, which "
                                                     "marsnav_ros.rclpy_private relies on"):
        private.time_source(Gone())
    with pytest.raises(private.PrivateApiGone, match=r"has no Subscription\.handle\.take_message"):
        private.take_all(Gone(), Twist)
