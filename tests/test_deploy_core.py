"""The nodes' logic without ROS: obstacle detection, one control cycle, the watchdog, the sim's
backends, judge and faults, and the parameter validation."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from marsnav.controllers import HeadingController, StraightLinePolicy, rollout_f1
from marsnav.deploy.core import (
    MotionCore,
    ObstacleDetector,
    Watchdog,
    build_filter,
    policy_from_spec,
    quaternion_from_yaw,
    yaw_from_quaternion,
)
from marsnav.deploy.params import (
    MOTION_COMMAND_DEFAULTS,
    SIM_DEFAULTS,
    graph_parameters,
    to_ros_args,
    validate_motion_command,
    validate_sim,
)
from marsnav.deploy.simcore import EpisodeJudge, KinematicRover, PoseFaults
from marsnav.env import ScenarioBatch, nearest_obstacle, sample_scenario
from marsnav.env.rules import Event


@given(st.floats(-math.pi + 1e-9, math.pi))
def test_yaw_quaternion_round_trip(yaw: float) -> None:
    assert yaw_from_quaternion(*quaternion_from_yaw(yaw)) == pytest.approx(yaw, abs=1e-12)


def test_detector_is_the_env_rule() -> None:
    rng = np.random.default_rng(3)
    boulders = rng.uniform(1, 24, size=(6, 2))
    detector = ObstacleDetector(boulders)
    for p in rng.uniform(0, 25, size=(20, 2)):
        reading = detector.detect(*p)
        d, u = nearest_obstacle(p, boulders)
        assert reading.distance_m == float(d) and reading.direction == tuple(u)
        assert reading.yaw_rad == pytest.approx(math.atan2(u[1], u[0]))
    with pytest.raises(ValueError, match="finite"):
        detector.detect(math.nan, 1.0)
    with pytest.raises(ValueError, match="at least one"):
        ObstacleDetector(np.zeros((0, 2)))


def core(**kwargs) -> MotionCore:
    return MotionCore(StraightLinePolicy(), kwargs.pop("target", (20.0, 20.0)), HeadingController(), **kwargs)


def test_cycle_turns_then_drives_and_logs() -> None:
    c = core()
    turn = c.step(0.0, 5.0, 5.0, 0.0, 10.0, (1.0, 0.0))
    assert turn.linear_m_s == 0 and turn.angular_rad_s == pytest.approx(math.radians(10))
    drive = c.step(1.0, 5.0, 5.0, math.pi / 4, 10.0, (1.0, 0.0))
    assert drive.linear_m_s == pytest.approx(0.5) and drive.angular_rad_s == 0
    r = drive.record
    assert (r.x_m, r.y_m, r.time_s) == (5.0, 5.0, 1.0)
    assert (r.policy_dx, r.policy_dy) == pytest.approx((math.sqrt(0.5), math.sqrt(0.5)))
    assert r.target_distance_m == pytest.approx(math.hypot(15, 15)) and r.filter_active == 0.0


@pytest.mark.parametrize("bad", ["x", "yaw", "distance_m", "direction"])
def test_non_finite_input_stops_with_an_error(bad: str) -> None:
    args = dict(time_s=0.0, x=5.0, y=5.0, yaw=0.0, distance_m=3.0, direction=(1.0, 0.0))
    args[bad] = (math.nan, 0.0) if bad == "direction" else math.inf
    command = core().step(**args)
    assert (command.linear_m_s, command.angular_rad_s) == (0.0, 0.0)
    assert command.record is None and "non-finite" in command.error


def test_arrival_stops_and_stays_stopped() -> None:
    c = core(target=(5.5, 5.5))
    inside = c.step(0.0, 5.0, 5.0, 0.0, 10.0, (1.0, 0.0))
    assert inside.arrived and (inside.linear_m_s, inside.angular_rad_s) == (0.0, 0.0)
    later = c.step(1.0, 8.0, 8.0, 0.0, 10.0, (1.0, 0.0))  # pushed out: still done
    assert later.arrived and (later.linear_m_s, later.angular_rad_s) == (0.0, 0.0)


def test_filter_sees_the_boulder_from_the_obstacle_topics() -> None:
    safety = build_filter("deployment", {})
    c = core(safety_filter=safety, target=(20.0, 5.0))
    # A boulder straight ahead at 2.7 m centre distance: heading into it must be corrected.
    command = c.step(0.0, 5.0, 5.0, 0.0, 1.7, (1.0, 0.0))
    r = command.record
    assert r.filter_active == 1.0
    assert r.filtered_vx_m_s < 0.5 * r.policy_dx
    far = c.step(1.0, 5.0, 5.0, 0.0, 12.0, (0.0, 1.0))
    assert far.record.filter_active == 0.0
    assert (far.record.filtered_vx_m_s, far.record.filtered_vy_m_s) == (0.5, 0.0)


def test_watchdog_goes_stale_after_two_missed_cycles() -> None:
    w = Watchdog(1.0, 2)
    assert w.stale(100.0) is None  # nothing ever commanded: nothing to stop
    w.cycle_done(10.0)
    assert w.stale(11.0) is None
    assert w.stale(12.0) == pytest.approx(2.0)


def test_missing_policy_file_names_the_path(tmp_path) -> None:
    missing = tmp_path / "nope" / "ppo.npz"
    with pytest.raises(FileNotFoundError, match=str(missing)):
        policy_from_spec(str(missing))


def test_deployed_policy_is_never_unpickled(tmp_path) -> None:
    archive = tmp_path / "ppo.zip"
    archive.write_bytes(b"PK\x03\x04 not even opened")
    with pytest.raises(ValueError, match=r"only exported \.npz policies.*marsnav export"):
        policy_from_spec(str(archive))


def test_corrupt_policy_file_names_the_file(tmp_path) -> None:
    corrupt = tmp_path / "ppo.npz"
    corrupt.write_bytes(b"garbage")
    corrupt.with_suffix(".json").write_text("{}")
    with pytest.raises(ValueError, match=str(tmp_path / "ppo.")):  # names the file at fault
        policy_from_spec(str(corrupt))


def valid_motion(**changes):
    params = dict(MOTION_COMMAND_DEFAULTS, policy="straight_line", target=[20.0, 20.0])
    params.update(changes)
    return params


@pytest.mark.parametrize(("changes", "message"), [
    ({"speed_m_s": -0.5}, "speed_m_s must be >= 0"),
    ({"speed_m_s": 0.7}, "0.5 m/s"),
    ({"gamma": 1.5}, r"gamma must be in \(0, 1\]"),
    ({"gamma": -0.1}, r"gamma must be in \(0, 1\]"),
    ({"max_turn_rate_deg_s": 20.0}, "10 deg/s"),
    ({"stale_cycles": 0}, "stale_cycles"),
    ({"filter": "magic"}, "filter must be one of"),
    ({"policy": ""}, "policy is required"),
    ({"target": [1.0]}, r"target must be \[x, y\]"),
    ({"period_s": math.nan}, "finite"),
])
def test_motion_parameters_rejected_with_a_reason(changes, message) -> None:
    validate_motion_command(valid_motion())
    with pytest.raises(ValueError, match=message):
        validate_motion_command(valid_motion(**changes))


def test_sim_parameters_rejected_with_a_reason() -> None:
    ok = dict(SIM_DEFAULTS, world_file="w.sdf")
    validate_sim(ok)
    with pytest.raises(ValueError, match="drop_fraction"):
        validate_sim(dict(ok, drop_fraction=1.0))
    with pytest.raises(ValueError, match="world_file is required"):
        validate_sim(dict(ok, world_file="", scenario_json="s.json"))


def test_ros_args_quote_strings() -> None:
    args = to_ros_args({"a": "1.0", "b": 2.0, "c": True, "d": [1.0, 2.0], "e": ""})
    assert args == ["--ros-args", "-p", "a:='1.0'", "-p", "b:=2.0", "-p", "c:=true", "-p",
                    "d:=[1.0, 2.0]", "-p", "e:=''"]


def test_graph_parameters_share_world_and_sim_time() -> None:
    params = graph_parameters("/w.sdf", "straight_line", "/log.txt")
    assert params["obstacle_detector"]["world_file"] == params["motion_command"]["world_file"] == "/w.sdf"
    assert params["obstacle_detector"]["use_sim_time"] and params["motion_command"]["use_sim_time"]
    assert params["sim"]["use_sim_time"] is False


def test_kinematic_backend_is_f1() -> None:
    """The sim's F1 backend + judge, driven by the node's cycle, gives rollout_f1's episode."""
    for seed in range(5):
        scenario = sample_scenario(np.random.default_rng(seed))
        expected = rollout_f1(StraightLinePolicy(), ScenarioBatch.stack([scenario]), record_trajectories=True)
        rover = KinematicRover(*scenario.rover, 0.0)
        judge = EpisodeJudge(scenario)
        detector = ObstacleDetector(scenario.boulders)
        c = core(target=scenario.target)
        event = Event.NONE
        while event == Event.NONE:
            x, y, yaw = rover.pose()
            reading = detector.detect(x, y)
            # Float32 on the wire, as in the ROS graph.
            command = c.step(0.0, x, y, yaw, float(np.float32(reading.distance_m)), reading.direction)
            rover.apply(command.linear_m_s, command.angular_rad_s)
            rover.advance(1.0)
            event = judge.judge(*rover.pose()[:2])
        assert event == Event(int(expected.event[0])) and judge.cycles == int(expected.steps[0])
        np.testing.assert_allclose(rover.pose()[:2], expected.trajectories[0][-1], atol=1e-9)


def test_pose_faults_drop_a_fraction_and_delay() -> None:
    faults = PoseFaults(drop_fraction=0.2, seed=1)
    out = [faults.filter((float(i), 0.0, 0.0), first=i == 0) for i in range(1000)]
    assert out[0] is not None
    assert 150 < sum(o is None for o in out) < 250 and faults.dropped == sum(o is None for o in out)
    delayed = PoseFaults(delay_cycles=2)
    got = [delayed.filter((float(i), 0.0, 0.0)) for i in range(5)]
    assert got[:2] == [None, None] and got[2][0] == 0.0 and got[4][0] == 2.0


def test_judge_applies_the_env_rules_with_the_f1_time_limit() -> None:
    scenario = sample_scenario(np.random.default_rng(0))
    judge = EpisodeJudge(scenario, max_cycles=3)
    assert judge.judge(*scenario.rover) == Event.NONE
    assert judge.judge(*(scenario.boulders[0] + [1.5, 0.0])) == Event.COLLISION
    assert judge.judge(*scenario.target) == Event.REACHED_TARGET
    assert judge.judge(*scenario.rover) == Event.TIMEOUT
    assert judge.judge(-1.0, 5.0) == Event.OUT_OF_BOUNDS
    assert judge.min_clearance_m == pytest.approx(0.5)


def test_filter_guards_every_known_boulder_not_only_the_nearest():
    """Between two boulders the filter must see both: the nearest one alone is not the
    constraint set the campaigns verified."""
    from marsnav.safety import deployment_filter

    boulders = np.array([[10.0, 10.0], [10.0, 16.0]])  # closer than the placement rule allows
    position = np.array([10.0, 13.0 - 0.01])           # nearest: the lower one
    distance, direction = nearest_obstacle(position, boulders)
    towards_upper = np.array([0.0, 1.0])
    full = deployment_filter().filter(position, boulders, 0.5 * towards_upper)
    core = MotionCore(StraightLinePolicy(), (10.0, 24.0), HeadingController(),
                      deployment_filter(), boulders=boulders)
    command = core.step(1.0, *position, np.pi / 2, float(distance), tuple(direction))
    np.testing.assert_allclose([command.record.filtered_vx_m_s, command.record.filtered_vy_m_s], full)
    blind = MotionCore(StraightLinePolicy(), (10.0, 24.0), HeadingController(), deployment_filter())
    seen = blind.step(1.0, *position, np.pi / 2, float(distance), tuple(direction))
    assert seen.record.filtered_vy_m_s > command.record.filtered_vy_m_s  # blind to the upper one
