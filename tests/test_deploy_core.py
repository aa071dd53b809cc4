"""The nodes' logic without ROS: obstacle detection, one control cycle, the watchdogs, the
stale-row bookkeeping, the sim's backends, judge, latency, stale-command rule and faults, the
parameter validation (and refusal of undeclared parameters) and the ROS domain leases."""

from __future__ import annotations

import math
import os

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from support import DEFAULT, config

from marsnav.compose import build_filter, rollout
from marsnav.controllers import StraightLinePolicy
from marsnav.deploy.graph import domain_id_for, domain_lock_dir, parse_holder, reserve_domain
from marsnav.deploy.motion import DecisionFailed, MotionCore
from marsnav.deploy.obstacles import ObstacleDetector
from marsnav.deploy.params import (
    BACKENDS,
    COMMAND_GRACE_S,
    CONFIG_DEFAULTS,
    MAX_FAILED_CYCLES,
    MOTION_COMMAND_DEFAULTS,
    NODE_EXECUTABLES,
    SIM_DEFAULTS,
    check_declared,
    command_timeout_s,
    config_of,
    graph_parameters,
    to_ros_args,
    validate_motion_command,
    validate_sim,
)
from marsnav.deploy.policy import load_deployed_policy
from marsnav.deploy.quaternion import quaternion_from_yaw, yaw_from_quaternion
from marsnav.deploy.simcore import (
    KINEMATIC_TICK_S,
    DiffDriveUnicyclePlant,
    Pacer,
    PoseFaults,
    SimCore,
    diff_drive_params,
    make_backend,
)
from marsnav.deploy.watchdogs import ZERO_REPEAT_S, CommandWatchdog, StaleRows, Watchdog
from marsnav.env import Scenario, ScenarioBatch, nearest_obstacle, sample_scenario
from marsnav.env.rules import Event
from marsnav.interfaces import Command
from marsnav.loop.tracker import EpisodeTracker
from marsnav.safety.cbf_filter import CBFFilter
from marsnav.system import ConfigError

NO_FILTER = config(**{"filter.mode": "none"})
FAR_BOULDERS = [[22.0, 2.0], [2.0, 22.0]]
"""Boulders nowhere near the cycles below (the core needs to know at least one)."""
ONE = np.array([0])


@given(st.floats(-math.pi + 1e-9, math.pi))
def test_yaw_quaternion_round_trip(yaw: float) -> None:
    assert yaw_from_quaternion(*quaternion_from_yaw(yaw)) == pytest.approx(yaw, abs=1e-12)


def test_detector_is_the_env_rule() -> None:
    rng = np.random.default_rng(3)
    boulders = rng.uniform(1, 24, size=(6, 2))
    detector = ObstacleDetector(boulders, DEFAULT.env.boulder_radius_m)
    for p in rng.uniform(0, 25, size=(20, 2)):
        reading = detector.detect(*p)
        d, u = nearest_obstacle(p, boulders, DEFAULT.env.boulder_radius_m)
        assert reading.distance_m == float(d) and reading.direction == tuple(u)
        assert reading.yaw_rad == pytest.approx(math.atan2(u[1], u[0]))
    with pytest.raises(ValueError, match="finite"):
        detector.detect(math.nan, 1.0)
    with pytest.raises(ValueError, match="at least one"):
        ObstacleDetector(np.zeros((0, 2)), 1.0)


def test_detector_uses_the_boulder_radius_it_is_given() -> None:
    reading = ObstacleDetector([[10.0, 5.0]], 1.5).detect(5.0, 5.0)
    assert reading.distance_m == 3.5 and reading.direction == (1.0, 0.0)


def core(target=(20.0, 20.0), boulders=FAR_BOULDERS, system=NO_FILTER) -> MotionCore:
    return MotionCore(StraightLinePolicy(), target, boulders, system)


def test_cycle_turns_then_drives_and_reports_its_decision() -> None:
    c = core()
    turn = c.step(5.0, 5.0, 0.0, 10.0, (1.0, 0.0))
    assert turn.linear_m_s == 0 and turn.angular_rad_s == pytest.approx(math.radians(10))
    drive = c.step(5.0, 5.0, math.pi / 4, 10.0, (1.0, 0.0))
    assert drive.linear_m_s == pytest.approx(0.5) and drive.angular_rad_s == 0
    # What the node logs of the cycle (StepRecord.of_cycle): pose, policy direction, w*, filter flag.
    d = drive.decision
    assert drive.position.tolist() == [5.0, 5.0] and drive.yaw_rad == math.pi / 4
    assert tuple(d.direction[0]) == pytest.approx((math.sqrt(0.5), math.sqrt(0.5)))
    assert tuple(d.velocity[0]) == pytest.approx((0.5 * math.sqrt(0.5), 0.5 * math.sqrt(0.5)))
    assert not d.intervened[0] and not drive.arrived and drive.error is None


@pytest.mark.parametrize("bad", ["x", "yaw", "distance_m", "direction"])
def test_non_finite_input_stops_with_an_error(bad: str) -> None:
    args = dict(x=5.0, y=5.0, yaw=0.0, distance_m=3.0, direction=(1.0, 0.0))
    args[bad] = (math.nan, 0.0) if bad == "direction" else math.inf
    command = core().step(**args)
    assert (command.linear_m_s, command.angular_rad_s) == (0.0, 0.0)
    assert command.decision is None and "non-finite" in command.error


class NaNPolicy(StraightLinePolicy):
    def act(self, obs):
        return np.full((len(obs), 2), np.nan)


class RaisingPolicy(StraightLinePolicy):
    def act(self, obs):
        raise FloatingPointError("overflow in layer 2")


def test_a_failing_policy_stops_with_an_error() -> None:
    command = MotionCore(NaNPolicy(), (20.0, 20.0), FAR_BOULDERS, DEFAULT).step(5.0, 5.0, 0.0, 3.0, (1.0, 0.0))
    assert (command.linear_m_s, command.angular_rad_s) == (0.0, 0.0)
    assert command.decision is None
    assert command.error == "policy NaNPolicy returned a non-finite action [nan, nan]; stopping"


@pytest.mark.parametrize(("policy", "words"), [
    (NaNPolicy(), "policy my_policy.npz returned a non-finite action [nan, nan]"),
    (RaisingPolicy(), "policy my_policy.npz failed (FloatingPointError: overflow in layer 2)"),
])
def test_a_policy_failing_every_cycle_ends_the_run_after_max_failed_cycles(policy, words) -> None:
    """Every failed cycle commands zero; the third in a row (``max_failed_cycles``, default 3)
    raises DecisionFailed naming the policy; a good cycle in between starts the count again."""
    assert MAX_FAILED_CYCLES == MOTION_COMMAND_DEFAULTS["max_failed_cycles"] == 3
    c = MotionCore(policy, (20.0, 20.0), FAR_BOULDERS, DEFAULT, policy_name="my_policy.npz")
    for n in (1, 2):
        failed = c.step(5.0, 5.0, 0.0, 3.0, (1.0, 0.0))
        assert (failed.linear_m_s, failed.angular_rad_s, failed.failed_cycles) == (0.0, 0.0, n)
        assert failed.decision is None and words in failed.error
        c.check_failures(failed)  # not yet
    c.policy = StraightLinePolicy()  # a good cycle: the count starts again
    good = c.step(5.0, 5.0, 0.0, 3.0, (1.0, 0.0))
    assert good.error is None and good.failed_cycles == 0 and c.failed_cycles == 0
    c.check_failures(good)
    c.policy = policy
    for n in (1, 2, 3):
        failed = c.step(5.0, 5.0, 0.0, 3.0, (1.0, 0.0))
        assert (failed.linear_m_s, failed.angular_rad_s, failed.failed_cycles) == (0.0, 0.0, n)
    with pytest.raises(DecisionFailed) as raised:
        c.check_failures(failed)
    assert str(raised.value) == (f"3 consecutive cycles without a decision (max_failed_cycles = 3), the last: {words}; "
                                 "the rover is stopped")
    with pytest.raises(ValueError, match="max_failed_cycles must be an integer >= 1, got 0"):
        MotionCore(policy, (20.0, 20.0), FAR_BOULDERS, DEFAULT, max_failed_cycles=0)
    with pytest.raises(ValueError, match="parameter max_failed_cycles must be an integer >= 1, got 0"):
        validate_motion_command({**CONFIG_DEFAULTS, **MOTION_COMMAND_DEFAULTS, "policy": "straight_line",
                                 "target": [1.0, 2.0], "max_failed_cycles": 0})


def test_arrival_stops_and_is_re_decided_every_cycle() -> None:
    """Inside the target square the command is zero; the decision is made afresh each cycle
    (no latch), as at F1 and F2: pushed out, the rover drives back."""
    c = core(target=(5.5, 5.5))
    inside = c.step(5.0, 5.0, 0.0, 10.0, (1.0, 0.0))
    assert inside.arrived and (inside.linear_m_s, inside.angular_rad_s) == (0.0, 0.0)
    again = c.step(5.2, 4.9, 1.0, 10.0, (1.0, 0.0))
    assert again.arrived and (again.linear_m_s, again.angular_rad_s) == (0.0, 0.0)
    pushed = c.step(8.0, 8.0, 0.0, 10.0, (1.0, 0.0))
    assert not pushed.arrived and pushed.angular_rad_s == pytest.approx(-math.radians(10))
    back = c.step(8.0, 8.0, -3 * math.pi / 4, 10.0, (1.0, 0.0))
    assert not back.arrived and back.linear_m_s == pytest.approx(0.5)


def test_filter_guards_the_known_boulders_whatever_the_topics_say() -> None:
    """The filter acts on the boulders the node knows (world file or ``obstacles``), the
    constraint set the campaigns verified; the obstacle topics feed the policy."""
    ahead = [[7.7, 5.0]]  # straight ahead, 2.7 m centre distance: heading into it must be corrected
    c = core(target=(20.0, 5.0), boulders=ahead, system=DEFAULT)
    command = c.step(5.0, 5.0, 0.0, 1.7, (1.0, 0.0))
    d = command.decision
    assert d.intervened[0]
    assert d.velocity[0, 0] < 0.5 * d.direction[0, 0]
    # Topics saying "far away" do not blind the filter to the boulder it knows.
    misled = c.step(5.0, 5.0, 0.0, 12.0, (0.0, 1.0))
    np.testing.assert_array_equal(misled.decision.velocity, d.velocity)
    far = core(target=(20.0, 5.0), boulders=[[5.0, 18.0]], system=DEFAULT).step(5.0, 5.0, 0.0, 12.0, (0.0, 1.0))
    assert not far.decision.intervened[0]
    assert tuple(far.decision.velocity[0]) == (0.5, 0.0)


def test_filter_and_controller_come_from_the_configuration() -> None:
    assert core().stack.safety_filter is None
    deployed = core(system=DEFAULT).stack
    assert isinstance(deployed.safety_filter, CBFFilter)
    assert deployed.safety_filter.to_dict() == build_filter(DEFAULT).to_dict()
    assert deployed.safety_filter.guarded_radius_m == pytest.approx(DEFAULT.derived.guarded_radius_m)
    assigned = core(system=config(**{"filter.mode": "assignment"})).stack.safety_filter
    assert assigned.guarded_radius_m == DEFAULT.env.guarded_radius_m == 2.0
    certified = core(system=config(**{"rover.execution": "certified"})).stack.controller
    assigned_rule = core(system=config(**{"rover.execution": "assignment"})).stack.controller
    assert certified.certified and not assigned_rule.certified
    assert deployed.controller.certified == (DEFAULT.rover.execution == "certified")


def test_watchdog_goes_stale_after_two_missed_cycles() -> None:
    w = Watchdog(1.0, 2)
    assert w.stale(100.0) is None  # nothing ever commanded: nothing to stop
    w.cycle_done(10.0)
    assert w.stale(11.0) is None
    assert w.stale(12.0) == pytest.approx(2.0)


def test_missing_policy_file_names_the_path(tmp_path) -> None:
    missing = tmp_path / "nope" / "ppo.npz"
    with pytest.raises(FileNotFoundError, match=str(missing)):
        load_deployed_policy(str(missing))


def test_deployed_policy_is_never_unpickled(tmp_path) -> None:
    archive = tmp_path / "ppo.zip"
    archive.write_bytes(b"PK\x03\x04 not even opened")
    with pytest.raises(ValueError, match=r"only exported \.npz policies.*marsnav export"):
        load_deployed_policy(str(archive))


def test_corrupt_policy_file_names_the_file(tmp_path) -> None:
    corrupt = tmp_path / "ppo.npz"
    corrupt.write_bytes(b"garbage")
    corrupt.with_suffix(".json").write_text("{}")
    with pytest.raises(ValueError, match=str(tmp_path / "ppo.")):  # names the file at fault
        load_deployed_policy(str(corrupt))


def test_straight_line_spec_is_the_baseline() -> None:
    policy = load_deployed_policy("straight_line")
    assert isinstance(policy, StraightLinePolicy)


def valid_motion(**changes):
    params = {**CONFIG_DEFAULTS, **MOTION_COMMAND_DEFAULTS, "policy": "straight_line", "target": [20.0, 20.0],
              "obstacles": [10.0, 10.0, 15.0, 5.0]}
    params.update(changes)
    return params


@pytest.mark.parametrize(("changes", "message"), [
    ({"env.speed_m_s": -0.5}, r"env\.speed_m_s must be a finite number > 0"),
    ({"filter.gamma": 1.5}, r"filter\.gamma must lie in \(0, 1\]"),
    ({"filter.gamma": -0.1}, r"filter\.gamma must lie in \(0, 1\]"),
    ({"rover.max_turn_rate_deg_s": 0.0}, r"rover\.max_turn_rate_deg_s must be a finite number > 0"),
    ({"rover.align_tolerance_deg": 90.0}, r"rover\.align_tolerance_deg must be below 90"),
    ({"stale_cycles": 0}, "stale_cycles"),
    ({"filter.mode": "magic"}, r"filter\.mode must be one of none, assignment, deployment"),
    ({"filter.pose_error_m": 1.0}, r"filter\.pose_error_m makes the guarded radius"),
    ({"env.max_steps": 1.5}, r"env\.max_steps must be an integer"),
    ({"policy": ""}, "policy is required"),
    ({"target": [1.0]}, r"target must be \[x, y\]"),
    # The filter guards known boulders: without a world file the obstacles must be given.
    ({"obstacles": [0.0]}, r"obstacles must be a flat list .* at least one obstacle"),
    ({"obstacles": [1.0, 2.0, 3.0]}, r"obstacles must be a flat list"),
    ({"env.dt_s": math.nan}, r"env\.dt_s must be a finite number > 0"),
])
def test_motion_parameters_rejected_with_a_reason(changes, message) -> None:
    validate_motion_command(valid_motion())
    with pytest.raises(ValueError, match=message):
        validate_motion_command(valid_motion(**changes))


def test_bad_configuration_parameters_are_config_errors_naming_the_key() -> None:
    with pytest.raises(ConfigError) as raised:
        validate_motion_command(valid_motion(**{"filter.mode": "magic"}))
    assert raised.value.key == "filter.mode"


def test_config_of_reads_the_dotted_parameters() -> None:
    assert config_of(valid_motion()) == DEFAULT
    changed = {"filter.mode": "assignment", "rover.align_tolerance_deg": 5.0, "env.speed_m_s": 0.3}
    assert config_of(valid_motion(**changed)) == DEFAULT.replace(**changed)
    assert config_of({"policy": "straight_line"}) == DEFAULT  # unset settings keep their defaults


def test_sim_parameters_rejected_with_a_reason() -> None:
    ok = {**CONFIG_DEFAULTS, **SIM_DEFAULTS, "world_file": "w.sdf"}
    validate_sim(ok)
    with pytest.raises(ValueError, match="drop_fraction"):
        validate_sim(dict(ok, drop_fraction=1.0))
    with pytest.raises(ValueError, match="world_file is required"):
        validate_sim(dict(ok, world_file="", scenario_json="s.json"))
    with pytest.raises(ValueError, match="backend must be one of physics, dart, kinematic"):
        validate_sim(dict(ok, backend="gazebo"))
    with pytest.raises(ConfigError, match=r"env\.max_steps"):
        validate_sim(dict(ok, **{"env.max_steps": 0}))


def test_ros_args_quote_strings() -> None:
    args = to_ros_args({"a": "1.0", "b": 2.0, "c": True, "d": [1.0, 2.0], "e": ""})
    assert args == ["--ros-args", "-p", "a:='1.0'", "-p", "b:=2.0", "-p", "c:=true", "-p",
                    "d:=[1.0, 2.0]", "-p", "e:=''"]


def test_graph_parameters_share_world_sim_time_and_the_configuration() -> None:
    system = config(**{"filter.mode": "assignment", "rover.align_tolerance_deg": 5.0})
    params = graph_parameters("/w.sdf", "straight_line", "/log.txt", system)
    assert params["obstacle_detector"]["world_file"] == params["motion_command"]["world_file"] == "/w.sdf"
    assert params["obstacle_detector"]["use_sim_time"] and params["motion_command"]["use_sim_time"]
    assert params["sim"]["use_sim_time"] is False
    assert set(params) == set(NODE_EXECUTABLES)
    assert params["command_watchdog"]["use_sim_time"]
    assert params["command_watchdog"]["command_grace_s"] == params["sim"]["command_grace_s"] == COMMAND_GRACE_S
    for node in NODE_EXECUTABLES:
        assert config_of(params[node]) == system, node


def test_kinematic_backend_is_f1() -> None:
    """The sim's F1 backend and judge, driven by the node's cycle, give F1's episode."""
    for system in (NO_FILTER, DEFAULT):
        for seed in range(5):
            scenario = sample_scenario(np.random.default_rng(seed))
            expected = rollout("F1", StraightLinePolicy(), ScenarioBatch.stack([scenario]), system,
                               record_trajectories=True)
            sim = SimCore(make_backend("kinematic", None), scenario, system)
            event = node_cycle(sim, scenario, system)  # undisturbed: the measured pose is the true one
            got = sim.result()
            assert event == Event(int(expected.event[0])) and sim.cycles == int(expected.steps[0])
            np.testing.assert_allclose(sim.pose()[:2], expected.trajectories[0][-1], atol=1e-9)
            np.testing.assert_allclose(got.trajectories[0], expected.trajectories[0], atol=1e-9)
            assert got.min_segment_clearance_m[0] == pytest.approx(expected.min_segment_clearance_m[0], abs=1e-9)


def test_sim_holds_the_last_command_like_diff_drive() -> None:
    scenario = sample_scenario(np.random.default_rng(0))
    sim = SimCore(make_backend("kinematic", None), scenario, DEFAULT)
    x0, y0, _ = sim.pose()
    sim.step((0.5, 0.0))
    sim.step(None)  # no new command: the rover keeps driving
    assert sim.held == (0.5, 0.0) and sim.time_s == 2.0
    assert sim.pose()[:2] == pytest.approx((x0 + 1.0, y0))


@pytest.mark.parametrize("bad", [(math.nan, 0.0), (0.5, math.inf), (-math.inf, math.nan)])
@pytest.mark.parametrize("limited", [False, True], ids=["f1", "limited"])
def test_a_non_finite_command_is_zero(bad, limited) -> None:
    """A NaN or infinite twist stops the rover (it used to leave the previous command in force)."""
    scenario = sample_scenario(np.random.default_rng(0))
    sim = SimCore(make_backend("kinematic", None, limits=DEFAULT.derived.diff_drive if limited else None),
                  scenario, DEFAULT)
    sim.step((0.5, 0.0))
    sim.step((0.5, 0.0))
    assert sim.receive(bad) is False
    sim.run_period()
    assert sim.held == (0.0, 0.0) and sim.stops[-1].reason == "controller" and sim.stops[-1].time_s == 2.0
    x, y, _ = sim.pose()
    sim.run_period()
    assert sim.pose()[:2] == (x, y) and all(math.isfinite(v) for v in sim.pose())
    # The plant itself takes a non-finite twist as zero too (DiffDrive would pass it on).
    plant = sim.plant
    plant.dt_s = 1.0
    plant.apply(ONE, Command(None, np.array([0.5]), np.array([0.0])))
    plant.advance(ONE)
    plant.apply(ONE, Command(None, np.array([math.nan]), np.array([0.0])))
    x, y = plant.pose(ONE)[0][0]
    plant.advance(ONE)
    plant.advance(ONE)
    x1, y1 = plant.pose(ONE)[0][0]
    assert math.hypot(x1 - x, y1 - y) <= (0.125 + 1e-9 if limited else 0.0)


@pytest.mark.parametrize("command", [(50.0, 0.0), (-50.0, 0.0), (0.0, 50.0), (50.0, -50.0)])
def test_the_kinematic_backend_applies_diff_drives_limits(command) -> None:
    """A 50 m/s (or 50 rad/s) twist moves the rover no faster than DiffDrive's limits
    (``config.derived.diff_drive``: 0.5 m/s, 10 deg/s, reached at 1 m/s^2 and 100 deg/s^2), as the
    physics backends' DiffDrive does; before, it drove 43 m in one cycle."""
    limits = DEFAULT.derived.diff_drive
    assert (limits.linear_velocity_m_s, limits.linear_acceleration_m_s2) == (0.5, 1.0)
    scenario = Scenario(np.array([12.5, 12.5]), np.array([22.0, 22.0]), np.array(FAR_BOULDERS))
    sim = SimCore(make_backend("kinematic", None, limits=limits), scenario, DEFAULT)
    plant = sim.plant
    assert isinstance(plant, DiffDriveUnicyclePlant) and plant.drives[0].params == diff_drive_params(limits)
    poses = [sim.pose()]
    sim.receive(command)
    for _ in range(3):
        sim.run_period()
        poses.append(sim.pose())
    steps = [math.hypot(b[0] - a[0], b[1] - a[1]) for a, b in zip(poses, poses[1:])]
    turns = [abs(math.remainder(b[2] - a[2], math.tau)) for a, b in zip(poses, poses[1:])]
    v, w = limits.linear_velocity_m_s, limits.angular_velocity_rad_s
    # The first second ramps up at the acceleration limits, then full speed, never more.
    assert all(step <= v * DEFAULT.env.dt_s + 1e-9 for step in steps), steps
    assert all(turn <= w * DEFAULT.env.dt_s + 1e-9 for turn in turns), turns
    if command[0]:
        assert steps[0] == pytest.approx(v - v * v / (2 * limits.linear_acceleration_m_s2), abs=0.01)
        assert steps[1] == pytest.approx(v, abs=1e-6) or command[1]
    if command[1]:
        assert turns[1] == pytest.approx(w, abs=1e-9)
    # Unlimited (F1's exact plant, without limits): the same command would jump.
    f1 = SimCore(make_backend("kinematic", None), scenario, DEFAULT)
    f1.receive((50.0, 0.0))
    f1.run_period()
    assert math.hypot(*(np.array(f1.pose()[:2]) - scenario.rover)) == pytest.approx(50.0)


def test_the_limited_kinematic_backend_still_reaches_f1s_outcomes() -> None:
    """With DiffDrive's limits the kinematic backend is F1 with the wheels' ramps: the same
    events as F1 on the scenarios of test_kinematic_backend_is_f1, at most a cycle later, the
    executed path within the ramp's lag of F1's, and the clearance rule kept."""
    for seed in range(5):
        scenario = sample_scenario(np.random.default_rng(seed))
        expected = rollout("F1", StraightLinePolicy(), ScenarioBatch.stack([scenario]), DEFAULT)
        sim = SimCore(make_backend("kinematic", None, limits=DEFAULT.derived.diff_drive), scenario, DEFAULT)
        event = node_cycle(sim, scenario, DEFAULT)
        assert event == Event(int(expected.event[0])) == Event.REACHED_TARGET
        assert int(expected.steps[0]) <= sim.cycles <= int(expected.steps[0]) + 1
        assert sim.result().min_segment_clearance_m[0] >= DEFAULT.env.clearance_m


def test_halt_stops_the_rover_for_good() -> None:
    """A foreign command publisher: the zero takes effect at once (no latency), commands in
    transit and every later one are refused, the stop is booked with its reason."""
    sim = kinematic_sim(latency_s=0.3)
    sim.step((0.5, 0.0))
    sim.step((0.5, 0.0))
    sim.receive((0.5, 0.1))  # in transit
    sim.advance_to(sim.tick + 10)
    sim.halt("foreign_publisher")
    assert sim.held == (0.0, 0.0) and (sim.halted, sim.halted_at_s) == ("foreign_publisher", 2.1)
    stop = sim.stops[-1]
    assert (stop.reason, stop.time_s) == ("foreign_publisher", 2.1)
    assert sim.receive((50.0, 0.0), "controller") is False and sim.receive((1.0, 1.0), "watchdog") is False
    before = sim.pose()
    sim.run_period()
    sim.run_period()
    assert sim.held == (0.0, 0.0) and sim.pose() == before and sim.at_rest
    sim.halt("again")  # once only
    assert sim.halted == "foreign_publisher" and [s.reason for s in sim.stops] == ["foreign_publisher"]


def test_the_sim_backends_are_the_plants_of_f1_and_f2() -> None:
    """F3's rover is the plant code of F1 and F2 (issue 21, item 2): the kinematic backend is
    F1's UnicyclePlant behind DiffDrive's limiters, the physics backends F2's PhysicsPlant on the
    world file, each a batch of one driven by SimCore."""
    from marsnav.loop.plants import UnicyclePlant

    kinematic = make_backend("kinematic", None, limits=DEFAULT.derived.diff_drive)
    assert isinstance(kinematic, DiffDriveUnicyclePlant) and isinstance(kinematic.unicycle, UnicyclePlant)
    assert kinematic.tick_s == KINEMATIC_TICK_S
    pytest.importorskip("mujoco", reason="the physics backend needs MuJoCo (pip install '.[sim]')")
    from marsnav.deploy.orchestrator import DEFAULT_WORLD
    from marsnav.sdf import read_scenario
    from marsnav.sim.plant import PhysicsPlant

    physics = make_backend("physics", str(DEFAULT_WORLD))
    assert isinstance(physics, PhysicsPlant)
    sim = SimCore(physics, read_scenario(DEFAULT_WORLD), DEFAULT)
    assert sim.tick_s == physics.sims[0].timestep_s == 0.002 and sim.simulation is physics.sims[0]
    sim.close()


def test_backends_need_their_inputs() -> None:
    assert BACKENDS == ("physics", "dart", "kinematic")
    with pytest.raises(ValueError, match="unknown sim backend"):
        make_backend("gazebo", "w.sdf")
    with pytest.raises(ValueError, match="needs a world file"):
        make_backend("physics", "")


def test_pose_faults_drop_a_fraction_and_delay() -> None:
    faults = PoseFaults(drop_fraction=0.2, seed=1)
    out = [faults.filter((float(i), 0.0, 0.0), first=i == 0) for i in range(1000)]
    assert out[0] is not None
    assert 150 < sum(o is None for o in out) < 250 and faults.dropped == sum(o is None for o in out)
    delayed = PoseFaults(delay_cycles=2)
    got = [delayed.filter((float(i), 0.0, 0.0)) for i in range(5)]
    assert got[:2] == [None, None] and got[2][0] == 0.0 and got[4][0] == 2.0


def test_judge_applies_the_env_rules() -> None:
    """The sim's judge is the closed loop's tracker: the env's rules in their precedence."""
    scenario = sample_scenario(np.random.default_rng(0))
    tracker = EpisodeTracker(1, DEFAULT.env.replace(max_steps=3))
    tracker.start(ONE, ScenarioBatch.stack([scenario]), scenario.rover[None], np.zeros(1))
    stop = Command(None, np.zeros(1), np.zeros(1))

    def judge(x: float, y: float) -> Event:
        return Event(int(tracker.step(ONE, np.array([[x, y]]), np.zeros(1), stop, None)[0]))

    assert judge(*scenario.rover) == Event.NONE
    assert judge(*(scenario.boulders[0] + [1.5, 0.0])) == Event.COLLISION
    assert judge(*scenario.target) == Event.REACHED_TARGET
    assert judge(*scenario.rover) == Event.TIMEOUT
    assert judge(-1.0, 5.0) == Event.OUT_OF_BOUNDS
    assert tracker.result().min_clearance_m[0] == pytest.approx(0.5)


def test_sim_judges_with_the_f1_time_limit() -> None:
    """F3's time limit is F1's, derived from the configuration (env.max_steps = 1: 21 cycles)."""
    system = config(**{"env.max_steps": 1})
    limit = system.derived.f1_max_cycles
    assert limit == 1 * 3 + 18
    scenario = sample_scenario(np.random.default_rng(0))
    sim = SimCore(make_backend("kinematic", None), scenario, system)
    events = [sim.step((0.0, 0.0)) for _ in range(limit)]  # standing still at the start
    assert events == [Event.NONE] * (limit - 1) + [Event.TIMEOUT]
    result = sim.result()
    assert result.event.tolist() == [Event.TIMEOUT] and result.steps.tolist() == [limit]


def test_filter_guards_every_known_boulder_not_only_the_nearest():
    """Between two boulders the filter must see both: the nearest one alone is not the
    constraint set the campaigns verified."""
    boulders = np.array([[10.0, 10.0], [10.0, 16.0]])  # closer than the placement rule allows
    position = np.array([10.0, 13.0 - 0.01])           # nearest: the lower one
    distance, direction = nearest_obstacle(position, boulders)
    towards_upper = np.array([0.0, 1.0])
    deployed = build_filter(DEFAULT)
    full = deployed.filter(position[None], boulders[None], 0.5 * towards_upper[None])[0]
    both = MotionCore(StraightLinePolicy(), (10.0, 24.0), boulders, DEFAULT)
    command = both.step(*position, np.pi / 2, float(distance), tuple(direction))
    np.testing.assert_allclose(command.decision.velocity[0], full)
    nearest_only = MotionCore(StraightLinePolicy(), (10.0, 24.0), boulders[:1], DEFAULT)
    seen = nearest_only.step(*position, np.pi / 2, float(distance), tuple(direction))
    assert seen.decision.velocity[0, 1] > command.decision.velocity[0, 1]  # blind to the upper one


# --- the stale-command rule, latency and stepping of the sim ------------------------------------

def kinematic_sim(**kwargs) -> SimCore:
    scenario = sample_scenario(np.random.default_rng(0))
    return SimCore(make_backend("kinematic", None), scenario, DEFAULT, **kwargs)


def test_the_default_timeout_is_one_period_plus_the_grace_at_most_1_2_s() -> None:
    params = {**CONFIG_DEFAULTS, **SIM_DEFAULTS}
    assert command_timeout_s(params) == DEFAULT.env.dt_s + COMMAND_GRACE_S <= 1.2
    for grace in (-0.1, 1.0, math.nan):
        with pytest.raises(ValueError, match="command_grace_s must be (a finite number|>= 0 and below one control period)"):
            validate_sim(dict(params, world_file="w.sdf", command_grace_s=grace))


def test_a_command_older_than_the_timeout_counts_as_zero() -> None:
    """DiffDrive would hold it forever; the sim stops the rover 1.2 s after the last command."""
    sim = kinematic_sim(command_timeout_s=1.2)
    x0, y0, _ = sim.pose()
    sim.step((0.5, 0.0))
    sim.step(None)  # the controller is silent: 0.2 s more, then zero
    sim.step(None)
    assert sim.held == (0.0, 0.0)
    assert sim.pose()[:2] == pytest.approx((x0 + 0.5 * 1.2, y0), abs=1e-9)
    (stop,) = sim.stops
    assert (stop.time_s, stop.reason, stop.command_age_s, stop.at_rest_s) == (1.2, "stale_command", 1.2, 1.2)
    fresh = kinematic_sim(command_timeout_s=1.2)
    for _ in range(5):
        fresh.step((0.5, 0.0))  # a command every period is never stale
    assert fresh.stops == [] and fresh.pose()[0] == pytest.approx(x0 + 2.5)


def test_a_command_takes_effect_after_the_latency() -> None:
    sim = kinematic_sim(latency_s=0.3)
    x0 = sim.pose()[0]
    sim.step((0.5, 0.0))
    assert sim.pose()[0] == pytest.approx(x0 + 0.5 * 0.7)
    sim.step((0.0, 0.0))  # the stop, too, arrives 0.3 s late
    assert sim.pose()[0] == pytest.approx(x0 + 0.5 * 1.0)
    assert [(s.time_s, s.reason) for s in sim.stops] == [(1.3, "controller")]


def test_the_watchdog_s_zero_is_a_stop_of_its_own() -> None:
    sim = kinematic_sim(command_timeout_s=1.2)
    sim.step((0.5, 0.0))
    sim.receive((0.0, 0.0), "watchdog")
    sim.run_period()
    assert [(s.time_s, s.reason) for s in sim.stops] == [(1.0, "watchdog")]
    with pytest.raises(ValueError, match="unknown command source"):
        sim.receive((0.0, 0.0), "someone")


def test_tick_by_tick_is_the_same_episode_as_period_by_period() -> None:
    """Free-running steps the physics one step at a time; lockstep a period at once."""
    commands = [(0.0, 0.17), (0.0, 0.1), (0.5, 0.0), (0.5, 0.0), (0.0, -0.17), (0.3, 0.0)]
    whole, ticked = kinematic_sim(command_timeout_s=1.2), kinematic_sim(command_timeout_s=1.2)
    assert ticked.ticks_per_period == round(DEFAULT.env.dt_s / KINEMATIC_TICK_S)
    for command in commands:
        expected = whole.step(command)
        ticked.receive(command)
        events = [ticked.advance_tick() for _ in range(ticked.ticks_per_period)]
        assert events[:-1] == [None] * (ticked.ticks_per_period - 1) and events[-1] == expected
        assert ticked.pose() == pytest.approx(whole.pose(), abs=1e-12)
    assert ticked.time_s == whole.time_s == len(commands) * DEFAULT.env.dt_s


def test_physics_tick_by_tick_is_the_same_as_a_period_at_once() -> None:
    pytest.importorskip("mujoco", reason="the physics backend needs MuJoCo (pip install '.[sim]')")
    from marsnav.deploy.orchestrator import DEFAULT_WORLD
    from marsnav.sdf import read_scenario

    scenario = read_scenario(DEFAULT_WORLD)
    sims = [SimCore(make_backend("physics", str(DEFAULT_WORLD)), scenario, DEFAULT,
                    command_timeout_s=1.2) for _ in range(2)]
    assert sims[0].tick_s == 0.002
    for command in [(0.5, 0.0), (0.5, 0.0), None]:
        sims[0].step(command)
        if command is not None:
            sims[1].receive(command)
        while sims[1].advance_tick() is None:
            pass
        assert sims[1].pose() == sims[0].pose()
    (stop,) = sims[0].stops
    assert (stop.reason, stop.time_s) == ("stale_command", 1.0 + 1.2)
    # DiffDrive's deceleration limit (1 m/s²): at rest about v/a after the stop, not at once.
    decelerate_s = DEFAULT.env.speed_m_s / DEFAULT.rover.max_linear_acceleration_m_s2
    assert stop.time_s + 0.8 * decelerate_s < stop.at_rest_s <= stop.time_s + decelerate_s + 0.1
    for sim in sims:
        sim.close()


def test_pacer_runs_sim_time_at_the_real_time_factor() -> None:
    wall = [100.0]
    pacer = Pacer(10.0, wall=lambda: wall[0])
    pacer.start(5.0)
    assert pacer.ahead_s(6.0) == pytest.approx(0.1)
    wall[0] = 100.2
    assert pacer.ahead_s(6.0) == pytest.approx(-0.1) and pacer.achieved(7.0) == pytest.approx(10.0)
    with pytest.raises(ValueError, match="real-time factor"):
        Pacer(0.0)


# --- the command watchdog and the stale rows --------------------------------------------------

def test_command_watchdog_stops_after_one_period_plus_the_grace_and_repeats() -> None:
    w = CommandWatchdog(1.0, 0.2, 0.0)
    assert not w.zero_due(50.0, 0.0)  # nothing commanded yet: nothing to stop
    w.fresh(10.0)
    assert not w.zero_due(11.0, 0.0) and not w.zero_due(11.19, 0.0)
    assert w.zero_due(11.2, 0.0) and w.stops == 1
    assert not w.zero_due(11.25, 0.0)  # repeated, not flooded
    assert w.zero_due(11.2 + ZERO_REPEAT_S, 0.0) and w.stops == 1
    w.fresh(11.4)
    assert not w.zero_due(12.0, 0.0) and w.zero_due(12.6, 0.0) and w.stops == 2
    assert not w.zero_due(3.0, 0.0) and w.last_fresh_s is None  # the clock went back: a reset
    with pytest.raises(ValueError, match="grace"):
        CommandWatchdog(1.0, 1.0, 0.0)
    with pytest.raises(ValueError, match="delivery"):
        CommandWatchdog(1.0, 0.2, 1.0)


def test_command_watchdog_waits_for_a_command_that_is_still_being_delivered() -> None:
    """Lockstep: the clock shows the next period (2.0 s after the last command taken) before the
    command that let the sim get there is delivered. A stale verdict stands only once it has
    held for the delivery bound of wall time; the late command, taken within it, cancels it."""
    w = CommandWatchdog(1.0, 0.2, 0.2)
    w.fresh(10.0)
    assert not w.zero_due(12.0, 100.0) and not w.zero_due(12.0, 100.19)
    w.fresh(12.0)  # delivered within the bound: no stop at all
    assert not w.zero_due(12.0, 100.3) and w.stops == 0
    # A controller that is silent: the stop comes once the verdict held for the bound.
    assert not w.zero_due(13.2, 200.0) and not w.zero_due(13.2, 200.1)
    assert w.zero_due(13.2, 200.2) and w.stops == 1
    assert w.zero_due(13.2 + ZERO_REPEAT_S, 200.3)  # the repeats are not delayed again
    # The verdict must hold without a break: a fresh command restarts the confirmation.
    w.fresh(14.0)
    assert not w.zero_due(15.2, 300.0)
    w.fresh(15.2)
    assert not w.zero_due(16.4, 300.25) and w.stops == 1


def test_missed_cycles_are_the_same_rows_from_the_timer_or_the_next_cycle() -> None:
    """A dropped pose at t=11: its row is found at 11.5 or later, whichever path looks first."""
    for looks in ([12.0], [11.6, 12.0], [11.4, 12.0], [12.0, 12.0]):
        rows = StaleRows(1.0)
        assert rows.missed(12.0) == []  # before any cycle nothing is missing
        rows.row(10.0)
        found = [t for now in looks for t in rows.missed(now)]
        assert found == [11.0], looks
        rows.row(12.0)
    rows = StaleRows(1.0)
    rows.row(3.0)
    assert rows.missed(7.2) == [4.0, 5.0, 6.0] and rows.missed(7.6) == [7.0]


# --- parameters a node does not declare -------------------------------------------------------

@pytest.mark.parametrize(("node", "name", "message"), [
    ("motion_command", "speed_m_s", "parameter speed_m_s is not a parameter of motion_command .*use env.speed_m_s"),
    ("obstacle_detector", "filter", "parameter filter is not a parameter of obstacle_detector .*use filter.mode"),
    ("sim", "max_cycles", "parameter max_cycles .*use env.max_steps"),
    ("motion_command", "period_s", "parameter period_s .*use env.dt_s"),
    ("motion_command", "gamma", "use filter.gamma"),
    ("sim", "stale_cycles", "it is a parameter of motion_command"),
    ("command_watchdog", "banana", "command_watchdog takes the system settings .*: command_grace_s"),
])
def test_an_undeclared_parameter_is_refused_with_its_replacement(node, name, message) -> None:
    check_declared(node, ["env.dt_s", "use_sim_time"], ["env.dt_s", "use_sim_time"])
    with pytest.raises(ValueError, match=message) as raised:
        check_declared(node, ["env.dt_s", name], ["env.dt_s"])
    assert "\n" not in str(raised.value) and "silently ignore" in str(raised.value)


# --- ROS domains ------------------------------------------------------------------------------

def test_two_deployments_never_share_a_domain(monkeypatch, tmp_path) -> None:
    monkeypatch.setenv("XDG_RUNTIME_DIR", str(tmp_path))
    with reserve_domain(environ={}) as first, reserve_domain(environ={}) as second:
        assert first.chosen and second.chosen
        assert first.domain_id == domain_id_for()  # the old rule's domain, while it is free
        assert second.domain_id != first.domain_id and 1 <= second.domain_id <= 100
    with reserve_domain(environ={}) as again:
        assert again.domain_id == first.domain_id  # released


def test_a_domain_the_user_set_is_honoured(monkeypatch, tmp_path) -> None:
    """The user's domain, locked; a second request from this process for a domain it reserved
    itself (no output directory: a test's lease for the deployments it runs) is that domain."""
    monkeypatch.setenv("XDG_RUNTIME_DIR", str(tmp_path))
    with reserve_domain(environ={"ROS_DOMAIN_ID": "42"}) as lease, \
            reserve_domain(environ={"ROS_DOMAIN_ID": "42"}, out_dir=tmp_path / "out") as shared:
        assert (lease.domain_id, lease.chosen, lease.shared_with) == (42, False, None)
        assert shared.domain_id == 42 and shared.shared_with.startswith(f"pid {os.getpid()} (")
        assert parse_holder((domain_lock_dir() / "domain_42.lock").read_text())["pid"] == str(os.getpid())
    with pytest.raises(ValueError, match="ROS_DOMAIN_ID='many' is not a ROS domain"):
        reserve_domain(environ={"ROS_DOMAIN_ID": "many"})


# --- the video's trail: thinned without moving it -------------------------------------------------

def _distance_to_polyline(points: np.ndarray, line: np.ndarray) -> np.ndarray:
    """Distance (m) of each of ``points (n, 2)`` to the polyline ``line (k, 2)``."""
    best = np.full(len(points), np.inf)
    for a, b in zip(line[:-1], line[1:]):
        chord = b - a
        length2 = float(chord @ chord)
        t = np.zeros(len(points)) if length2 == 0 else np.clip((points - a) @ chord / length2, 0.0, 1.0)
        best = np.minimum(best, np.hypot(*(points - (a + t[:, None] * chord)).T))
    return best


@given(st.lists(st.tuples(st.floats(-12.5, 12.5), st.floats(-12.5, 12.5)), min_size=0, max_size=40),
       st.floats(0.001, 1.0))
def test_the_video_trail_is_thinned_within_its_tolerance(raw, tolerance_m) -> None:
    """``marsnav.sim.render.simplify`` (Ramer-Douglas-Peucker): the ends kept, the points kept in
    order, and every point dropped within ``tolerance_m`` of the drawn polyline."""
    from marsnav.sim.render import simplify

    points = np.array(raw, dtype=np.float64).reshape(-1, 2)
    kept = simplify(points, tolerance_m)
    if len(points) < 3:
        assert np.array_equal(kept, points)
        return
    assert np.array_equal(kept[0], points[0]) and np.array_equal(kept[-1], points[-1])
    rest = iter(points.tolist())
    assert all(k in rest for k in kept.tolist())  # a subsequence, in order
    assert np.all(_distance_to_polyline(points, kept) <= tolerance_m + 1e-9)


def test_a_straight_leg_of_the_trail_is_two_points() -> None:
    from marsnav.sim.render import simplify

    leg = np.column_stack([np.linspace(0.0, 10.0, 101), np.full(101, 3.0)])
    assert np.array_equal(simplify(leg, 0.02), leg[[0, -1]])


# --- disturbances at F3: injected by the sim, never by the controller ---------------------------

DISTURBED = config(**{"disturbance.pose_noise_m": 0.05, "disturbance.command_latency_s": 0.2,
                      "disturbance.pose_dropout": 0.05})
"""The acceptance's disturbances: pose noise, command latency and dropped poses."""
EVERY_DISTURBANCE = config(**{"disturbance.pose_noise_m": 0.1, "disturbance.pose_bias_m": 0.05,
                              "disturbance.heading_noise_deg": 2.0, "disturbance.speed_scale_error": 0.1,
                              "disturbance.turn_rate_scale_error": 0.1, "disturbance.command_latency_s": 0.3,
                              "disturbance.pose_dropout": 0.2, "disturbance.seed": 3})


def node_cycle(sim: SimCore, scenario: Scenario, system) -> Event:  # noqa: ANN001 - a SystemConfig
    """Run the sim's episode to its end as the graph does: the measured pose to the detector and
    motion_command (Float32 distance on the wire), their command back to the sim."""
    detector = ObstacleDetector(scenario.boulders, system.env.boulder_radius_m)
    core = MotionCore(StraightLinePolicy(), scenario.target, scenario.boulders, system)
    event = Event.NONE
    while event == Event.NONE:
        x, y, yaw = sim.measured_pose()
        reading = detector.detect(x, y)
        command = core.step(x, y, yaw, float(np.float32(reading.distance_m)), reading.direction)
        event = sim.step((command.linear_m_s, command.angular_rad_s))
    return event


@pytest.mark.parametrize("system", [DISTURBED, EVERY_DISTURBANCE], ids=["acceptance", "every"])
def test_the_sims_measured_pose_is_f2s_pose_sensor(system) -> None:
    """One ``measured_pose`` per cycle is ``PoseSensor.measure`` of the true pose, the sensor
    reset with the same scenario (its key from the seed and the scenario, as at F2), boulders
    from the scenario; a dropped pose is the previous measurement again."""
    from marsnav.loop.disturbance import pose_sensor, scenario_keys

    scenario = sample_scenario(np.random.default_rng(4))
    batch = ScenarioBatch.stack([scenario])
    sim = SimCore(make_backend("kinematic", None, limits=system.derived.diff_drive), scenario, system)
    reference = pose_sensor(1, system)
    reference.reset(ONE, batch)
    assert sim.sensor.keys[0] == scenario_keys(system.disturbance.seed, batch)[0]
    bound = system.disturbance.pose_noise_m + system.disturbance.pose_bias_m
    reused = 0
    for cycle in range(40):
        x, y, yaw = sim.pose()
        want_position, want_yaw = reference.measure(ONE, np.array([[x, y]]), np.array([yaw]), scenario.boulders[None])
        got = sim.measured_pose()
        assert got == (want_position[0, 0], want_position[0, 1], want_yaw[0]), cycle
        if reference.dropped[0]:
            reused += 1
        else:
            assert math.hypot(got[0] - x, got[1] - y) <= bound + 1e-12
        sim.step((0.3, 0.05))
    assert sim.poses_reused == reused > 0
    assert sim.pose() != sim.measured_pose()  # the judge's pose is the true one


def test_without_a_pose_disturbance_the_sim_sends_the_true_pose() -> None:
    system = config(**{"disturbance.command_latency_s": 0.2})
    sim = SimCore(make_backend("kinematic", None), sample_scenario(np.random.default_rng(0)), system)
    assert sim.sensor is None
    sim.step((0.5, 0.1))
    assert sim.measured_pose() == sim.pose() and sim.poses_reused == 0


@pytest.mark.parametrize("system", [DISTURBED, EVERY_DISTURBANCE], ids=["acceptance", "every"])
def test_the_sim_under_disturbances_gives_f1s_disturbed_episode(system) -> None:
    """The node cycle on the kinematic backend (F1's unicycle, unlimited) with the sim injecting
    the disturbances is F1's disturbed rollout (sensor, latency, scale errors), sample for sample."""
    for seed in range(4):
        scenario = sample_scenario(np.random.default_rng(seed))
        expected = rollout("F1", StraightLinePolicy(), ScenarioBatch.stack([scenario]), system,
                           record_trajectories=True)
        sim = SimCore(make_backend("kinematic", None), scenario, system)
        event = node_cycle(sim, scenario, system)
        got = sim.result()
        assert event == Event(int(expected.event[0])) and sim.cycles == int(expected.steps[0])
        np.testing.assert_allclose(got.trajectories[0], expected.trajectories[0], atol=1e-9)


def test_the_configurations_command_latency_is_the_sims_latency() -> None:
    """``disturbance.command_latency_s`` is the sim's latency, switched at the physics step
    nearest it (F2's rule); the previous command acts for it into each period, and the first
    period starts standing (``DelayedActuation``)."""
    scenario = Scenario(np.array([5.0, 5.0]), np.array([22.0, 22.0]), np.array(FAR_BOULDERS))
    system = config(**{"disturbance.command_latency_s": 0.25})
    sim = SimCore(make_backend("kinematic", None), scenario, system)
    assert sim.latency_ticks == round(0.25 / KINEMATIC_TICK_S) == 25
    sim.step((0.4, 0.0))
    assert sim.pose()[0] == pytest.approx(5.0 + 0.4 * 0.75)  # standing still for the latency
    sim.step((0.2, 0.0))
    assert sim.pose()[0] == pytest.approx(5.3 + 0.4 * 0.25 + 0.2 * 0.75)  # the previous one first
    # Nearest step, not the next one: 0.204 s is 20 ticks of 10 ms (command_latency_ms rounds up).
    nearest = SimCore(make_backend("kinematic", None), scenario, config(**{"disturbance.command_latency_s": 0.204}))
    assert nearest.latency_ticks == 20
    assert SimCore(make_backend("kinematic", None), scenario, DEFAULT, latency_s=0.204).latency_ticks == 21
    with pytest.raises(ValueError, match=r"command_latency_ms \(100 ms\) and disturbance.command_latency_s "
                                         r"\(0.25 s\) are both set"):
        SimCore(make_backend("kinematic", None), scenario, system, latency_s=0.1)


def test_the_sim_executes_commands_scaled_by_the_episodes_factors() -> None:
    from marsnav.loop.disturbance import actuation_factors

    scenario = Scenario(np.array([5.0, 5.0]), np.array([22.0, 22.0]), np.array(FAR_BOULDERS))
    system = config(**{"disturbance.speed_scale_error": 0.2, "disturbance.turn_rate_scale_error": 0.3})
    speed, turn = actuation_factors(system.disturbance, ScenarioBatch.stack([scenario]))
    sim = SimCore(make_backend("kinematic", None), scenario, system)
    assert (sim.speed_factor, sim.turn_factor) == (speed[0], turn[0]) != (1.0, 1.0)
    sim.step((0.4, 0.0))
    assert sim.pose()[0] == pytest.approx(5.0 + 0.4 * speed[0])
    assert sim.held == (0.4, 0.0)  # the judge books the command sent, as at F2
    sim.step((0.0, 0.1))
    assert sim.pose()[2] == pytest.approx(0.1 * turn[0])


def test_the_sim_refuses_a_wheel_friction_it_cannot_run(tmp_path) -> None:
    from marsnav.deploy.simcore import friction_problem
    from marsnav.sdf.world import SHIPPED_WORLD, write_world

    slippery = config(**{"disturbance.wheel_friction_scale": 0.5})
    assert friction_problem("kinematic", None, DEFAULT) is None
    assert friction_problem("physics", str(SHIPPED_WORLD), DEFAULT) is None
    assert "the kinematic backend (F1 kinematics) has no wheel friction" in friction_problem("kinematic", None, slippery)
    problem = friction_problem("physics", str(SHIPPED_WORLD), slippery)
    assert problem.startswith(f"{SHIPPED_WORLD}: disturbance.wheel_friction_scale is 0.5, but the world's wheel")
    world = write_world(tmp_path / "w.sdf", sample_scenario(np.random.default_rng(0)), config=slippery)
    assert friction_problem("physics", str(world), slippery) is None
    assert friction_problem("dart", str(world), slippery) is None


@pytest.mark.parametrize("key, value", [("disturbance.pose_noise_m", 0.1), ("disturbance.command_latency_s", 0.2),
                                        ("disturbance.wheel_friction_scale", 0.5)])
def test_the_deployed_nodes_refuse_a_disturbance(key, value) -> None:
    """motion_command, obstacle_detector and command_watchdog never inject: a disturbance given
    to them is refused, naming the key (the seed alone disturbs nothing)."""
    from marsnav.deploy.params import (
        COMMAND_WATCHDOG_DEFAULTS,
        OBSTACLE_DETECTOR_DEFAULTS,
        validate_command_watchdog,
        validate_obstacle_detector,
    )

    motion = {**CONFIG_DEFAULTS, **MOTION_COMMAND_DEFAULTS, "policy": "straight_line", "world_file": "w.sdf"}
    detector = {**CONFIG_DEFAULTS, **OBSTACLE_DETECTOR_DEFAULTS, "world_file": "w.sdf"}
    watchdog = {**CONFIG_DEFAULTS, **COMMAND_WATCHDOG_DEFAULTS}
    for node, params, validate in (("motion_command", motion, validate_motion_command),
                                   ("obstacle_detector", detector, validate_obstacle_detector),
                                   ("command_watchdog", watchdog, validate_command_watchdog)):
        validate(dict(params, **{"disturbance.seed": 7}))
        with pytest.raises(ValueError, match=rf"^parameter {key} is {value!r}, but {node} never injects a "
                                             r"disturbance: disturbances are the sim node's parameters"):
            validate(dict(params, **{key: value}))
    validate_sim({**CONFIG_DEFAULTS, **SIM_DEFAULTS, "world_file": "w.sdf", key: value})


def test_only_the_sim_gets_the_disturbances() -> None:
    params = graph_parameters("/w.sdf", "straight_line", "/log.txt", EVERY_DISTURBANCE)
    assert config_of(params["sim"]) == EVERY_DISTURBANCE
    for node in ("motion_command", "obstacle_detector", "command_watchdog"):
        assert config_of(params[node]) == EVERY_DISTURBANCE.replace(disturbance=DEFAULT.disturbance), node
        assert {k for k in params[node] if k.startswith("disturbance.")} == \
            {k for k in CONFIG_DEFAULTS if k.startswith("disturbance.")}


def test_the_sim_refuses_both_command_latencies() -> None:
    params = {**CONFIG_DEFAULTS, **SIM_DEFAULTS, "world_file": "w.sdf", "command_latency_ms": 100.0}
    validate_sim(params)
    validate_sim(dict(params, command_latency_ms=0.0, **{"disturbance.command_latency_s": 0.2}))
    with pytest.raises(ValueError, match=r"^parameters command_latency_ms \(100 ms\) and "
                                         r"disturbance.command_latency_s \(0.2 s\) are both set: they are the "
                                         r"one command latency at the sim; set only one$"):
        validate_sim(dict(params, **{"disturbance.command_latency_s": 0.2}))
