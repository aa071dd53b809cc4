"""The nodes' logic without ROS: obstacle detection, one control cycle, the watchdog, the sim's
backends, judge and faults, and the parameter validation."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from support import DEFAULT, config

from marsnav.controllers import StraightLinePolicy
from marsnav.deploy.core import (
    MotionCore,
    ObstacleDetector,
    Watchdog,
    load_deployed_policy,
    quaternion_from_yaw,
    yaw_from_quaternion,
)
from marsnav.deploy.params import (
    CONFIG_DEFAULTS,
    MOTION_COMMAND_DEFAULTS,
    SIM_DEFAULTS,
    config_of,
    graph_parameters,
    to_ros_args,
    validate_motion_command,
    validate_sim,
)
from marsnav.deploy.simcore import BACKENDS, PoseFaults, SimCore, make_backend
from marsnav.env import ScenarioBatch, nearest_obstacle, sample_scenario
from marsnav.env.rules import Event
from marsnav.interfaces import Command
from marsnav.loop.tracker import EpisodeTracker
from marsnav.safety.cbf_filter import CBFFilter
from marsnav.system import ConfigError, build_filter, rollout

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


def test_a_failing_policy_stops_with_an_error() -> None:
    class Broken(StraightLinePolicy):
        def act(self, obs):
            return np.full((len(obs), 2), np.nan)

    command = MotionCore(Broken(), (20.0, 20.0), FAR_BOULDERS, DEFAULT).step(5.0, 5.0, 0.0, 3.0, (1.0, 0.0))
    assert (command.linear_m_s, command.angular_rad_s) == (0.0, 0.0)
    assert command.decision is None and "policy or filter failed" in command.error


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
    assert certified.certified and not deployed.controller.certified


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
    for node in ("obstacle_detector", "motion_command", "sim"):
        assert config_of(params[node]) == system, node


def test_kinematic_backend_is_f1() -> None:
    """The sim's F1 backend and judge, driven by the node's cycle, give F1's episode."""
    for system in (NO_FILTER, DEFAULT):
        for seed in range(5):
            scenario = sample_scenario(np.random.default_rng(seed))
            expected = rollout("F1", StraightLinePolicy(), ScenarioBatch.stack([scenario]), system,
                               record_trajectories=True)
            sim = SimCore(make_backend("kinematic", None, system), scenario, system)
            detector = ObstacleDetector(scenario.boulders, system.env.boulder_radius_m)
            c = MotionCore(StraightLinePolicy(), scenario.target, scenario.boulders, system)
            event = Event.NONE
            while event == Event.NONE:
                x, y, yaw = sim.pose()
                reading = detector.detect(x, y)
                # Float32 on the wire, as in the ROS graph.
                command = c.step(x, y, yaw, float(np.float32(reading.distance_m)), reading.direction)
                event = sim.step((command.linear_m_s, command.angular_rad_s))
            got = sim.result()
            assert event == Event(int(expected.event[0])) and sim.cycles == int(expected.steps[0])
            np.testing.assert_allclose(sim.pose()[:2], expected.trajectories[0][-1], atol=1e-9)
            np.testing.assert_allclose(got.trajectories[0], expected.trajectories[0], atol=1e-9)
            assert got.min_segment_clearance_m[0] == pytest.approx(expected.min_segment_clearance_m[0], abs=1e-9)


def test_sim_holds_the_last_command_like_diff_drive() -> None:
    scenario = sample_scenario(np.random.default_rng(0))
    sim = SimCore(make_backend("kinematic", None, DEFAULT), scenario, DEFAULT)
    x0, y0, _ = sim.pose()
    sim.step((0.5, 0.0))
    sim.step(None)  # no new command: the rover keeps driving
    assert sim.held == (0.5, 0.0) and sim.time_s == 2.0
    assert sim.pose()[:2] == pytest.approx((x0 + 1.0, y0))
    with pytest.raises(ValueError, match="non-finite"):
        sim.step((math.nan, 0.0))
    assert sim.held == (0.5, 0.0)


def test_backends_need_their_inputs() -> None:
    assert BACKENDS == ("physics", "dart", "kinematic")
    with pytest.raises(ValueError, match="unknown sim backend"):
        make_backend("gazebo", "w.sdf", DEFAULT)
    with pytest.raises(ValueError, match="needs a world file"):
        make_backend("physics", "", DEFAULT)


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
    sim = SimCore(make_backend("kinematic", None, system), scenario, system)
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
