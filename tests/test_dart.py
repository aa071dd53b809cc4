"""Gazebo Fortress's own physics (ign-physics5 + dartsim) on the project's worlds: tracking,
DiffDrive's limiter, contacts, errors, speed, and the MuJoCo stand-in on the same commands."""

from __future__ import annotations

import math
import time

import numpy as np
import pytest

from marsnav.sim import dart

if not dart.library_path().is_file():
    pytest.skip(f"the DART back end is not built ({dart.library_path()} is missing): install "
                f"{' '.join(dart.DEBIAN_PACKAGES)} and run `{dart.BUILD_COMMAND}`",
                allow_module_level=True)

from marsnav.env import Scenario  # noqa: E402
from marsnav.sdf import SHIPPED_WORLD, SdfError, world_sdf  # noqa: E402
from marsnav.sim.dart import (  # noqa: E402
    DartPlant,
    DartUnavailable,
    load_dart_world,
    load_dart_world_text,
)
from marsnav.sim.diff_drive import DiffDrive  # noqa: E402

TEN_DEG_S = math.radians(10.0)
STRAIGHT = ((0.5, 0.0, 10.0),)
TURN = ((0.0, TEN_DEG_S, 9.0),)
DRIVE_STOP_TURN = ((0.5, 0.0, 5.0), (0.0, 0.0, 2.0), (0.0, TEN_DEG_S, 9.0))
"""Drive 2.5 m, brake along the 1 m/s² ramp, then turn in place (the turn is measured)."""


def run(load, commands, path=SHIPPED_WORLD):
    """Run ``commands`` (linear, angular, seconds) from rest; returns pose changes and wall time.

    The turn of the last command is measured from the pose at its start.
    """
    sim = load(path)
    x0, y0, _ = sim.pose()
    wall = 0.0
    for linear, angular, seconds in commands:
        yaw_before = sim.pose()[2]
        sim.apply(linear, angular)
        start = time.perf_counter()
        sim.advance(seconds)
        wall += time.perf_counter() - start
    x, y, yaw = sim.pose()
    sim.close()
    return {"dx": x - x0, "dy": y - y0, "yaw_deg": math.degrees(yaw),
            "turn_deg": math.degrees(yaw - yaw_before), "sim_s": sum(c[2] for c in commands),
            "wall_s": wall}


@pytest.fixture(scope="module")
def dart_runs():
    """The three tracking runs in DART, once for the module (≈ 35 s of sim time)."""
    return {name: run(load_dart_world, commands)
            for name, commands in (("straight", STRAIGHT), ("turn", TURN), ("drive_stop_turn", DRIVE_STOP_TURN))}


@pytest.fixture(scope="module")
def params():
    with load_dart_world(SHIPPED_WORLD) as sim:
        return sim.drive_params


def ideal_distance(v, a, seconds):
    """Distance of a ramp at ``a`` up to ``v`` held until ``seconds`` (what DiffDrive asks for)."""
    return v * seconds - v * v / (2 * a)


# --- tracking ----------------------------------------------------------------------------------------

def test_straight_line_covers_the_ramped_ideal(dart_runs, params):
    r = dart_runs["straight"]
    ideal = ideal_distance(0.5, params.linear.max_acceleration, 10.0)  # 4.875 m
    assert ideal == pytest.approx(4.875)
    assert r["dx"] == pytest.approx(ideal, abs=0.01)
    assert abs(r["dy"]) < 0.01 and abs(r["yaw_deg"]) < 0.1


def test_turn_in_place_covers_the_ramped_ideal(dart_runs, params):
    ideal = math.degrees(ideal_distance(TEN_DEG_S, params.angular.max_acceleration, 9.0))  # 89.5°
    assert ideal == pytest.approx(89.5)
    r = dart_runs["turn"]
    assert r["turn_deg"] == pytest.approx(ideal, abs=0.5)
    # Turning in place: the reference point (axle midpoint) stays within a few centimetres.
    assert math.hypot(r["dx"], r["dy"]) < 0.1


def test_turn_after_a_drive_and_a_ramped_stop(dart_runs, params):
    ideal = math.degrees(ideal_distance(TEN_DEG_S, params.angular.max_acceleration, 9.0))
    r = dart_runs["drive_stop_turn"]
    assert r["turn_deg"] == pytest.approx(ideal, abs=1.0)
    # 2.5 m: the braking ramp gives back the start ramp's 0.125 m (the turn then moves it ≈ -7 cm).
    assert r["dx"] == pytest.approx(2.5, abs=0.1)


def test_diff_drive_limits_like_gazebo_without_jerk_limits(params):
    """The C++ limiter (gz::math::SpeedLimiter) and marsnav.sim.diff_drive agree on the shipped
    world, which sets velocity and acceleration limits only."""
    reference = DiffDrive(params)
    with load_dart_world(SHIPPED_WORLD) as sim:
        for linear, angular, steps in ((0.5, 0.1, 30), (0.7, -0.3, 400), (-0.2, 0.0, 250), (0.0, 0.0, 1)):
            sim.apply(linear, angular)
            reference.command(linear, angular)
            sim.advance(steps * sim.timestep_s)
            for _ in range(steps):
                reference.update(sim.timestep_s)
            assert sim.limited == pytest.approx(reference.limited, abs=1e-12)


def gz_math_limit(v, v0, v1, dt, lim):
    """``gz::math::SpeedLimiter::Limit`` (ign-math6 src/SpeedLimiter.cc), transcribed."""
    clamp = lambda x, lo, hi: min(max(x, lo), hi)  # noqa: E731
    acc, acc_prev = (v - v0) / dt, (v0 - v1) / dt
    v = v0 + (acc_prev + clamp((acc - acc_prev) / dt, lim.min_jerk, lim.max_jerk) * dt) * dt
    v = v0 + clamp((v - v0) / dt, lim.min_acceleration, lim.max_acceleration) * dt
    return clamp(v, lim.min_velocity, lim.max_velocity)


def test_jerk_limit_is_gz_math_s(tmp_path):
    """With a jerk limit, the library follows gz-math (jerk·dt² per step); note that
    marsnav.sim.diff_drive allows twice that (ROS's ``2·dt²`` form)."""
    text = SHIPPED_WORLD.read_text().replace(
        "<max_linear_acceleration>1</max_linear_acceleration>",
        "<max_linear_acceleration>1</max_linear_acceleration>"
        "<min_linear_jerk>-5</min_linear_jerk><max_linear_jerk>5</max_linear_jerk>")
    with load_dart_world_text(text, "jerk.sdf") as sim:
        lim, dt = sim.drive_params.linear, sim.timestep_s
        sim.apply(0.5, 0.0)
        v0 = v1 = 0.0
        for _ in range(4):
            sim.advance(50 * dt)
            for _ in range(50):
                v0, v1 = gz_math_limit(0.5, v0, v1, dt, lim), v0
            assert sim.limited[0] == pytest.approx(v0, abs=1e-12)
        assert v0 == pytest.approx(0.1005, abs=1e-9)  # jerk-limited: a = 5 t, then a = 1 m/s²


# --- contacts ----------------------------------------------------------------------------------------

START = (5.0, 12.5)
AHEAD = (9.0, 12.5)  # boulder centre 4 m straight ahead; its face 3 m ahead, the chassis' front 1.5 m


def test_driving_into_a_boulder_reports_the_contact(tmp_path):
    path = tmp_path / "boulder_ahead.sdf"
    path.write_text(world_sdf(Scenario(START, [20.0, 12.5], [AHEAD, [22.0, 3.0]])), encoding="utf-8")
    with load_dart_world(path) as sim:
        sim.apply(0.5, 0.0)
        sim.advance(2.5)
        assert sim.contacts() == ()  # 1.125 m driven: not yet
        sim.advance(5.5)
        contacts = sim.contacts()
        assert contacts, "the rover drove into the boulder without a contact"
        first = contacts[0]
        assert first.boulder == "boulder_0"
        assert first.time_s == pytest.approx(3.25, abs=0.05)  # 1.5 m at 0.5 m/s + half the ramp
        # The chassis' front face and the caster ball's front are both 1.5 m ahead of the axle.
        assert {c.link for c in contacts if c.time_s < first.time_s + 0.01} == {"caster", "chassis"}
        assert first.position[0] == pytest.approx(AHEAD[0] - 1.0, abs=0.02)
        assert first.penetration_m >= 0.0
        assert {c.boulder for c in contacts} == {"boulder_0"}
        assert {c.link for c in contacts} <= {"chassis", "caster", "left_wheel", "right_wheel"}
        # De-bounced: a link-boulder pair counts again only after 0.5 s without touching.
        for pair in {(c.link, c.boulder) for c in contacts}:
            times = [c.time_s for c in contacts if (c.link, c.boulder) == pair]
            assert all(b - a > 0.5 for a, b in zip(times, times[1:]))
        assert 4.0 < sim.contact_time_s <= 8.0 - first.time_s + sim.timestep_s  # pushing ever since
        assert sim.pose()[0] < AHEAD[0] - 1.0 - 1.4  # the boulder stopped it
        assert sim.scenario().boulders.tolist() == [list(AHEAD), [22.0, 3.0]]


def test_step_is_the_world_s_max_step_size_and_pose_the_model_frame():
    with load_dart_world(SHIPPED_WORLD) as sim:
        assert sim.timestep_s == 0.001
        # The model frame (axle midpoint on the ground), not the chassis at (0.5, 0, 0.4) in it.
        model = sim.rover.pose
        assert sim.pose() == pytest.approx((*model.translation[:2], 0.0), abs=1e-9)
        sim.advance(0.5)  # settling on the wheels moves it by far less than the chassis offset
        assert sim.pose() == pytest.approx((*model.translation[:2], 0.0), abs=1e-3)
    text = SHIPPED_WORLD.read_text().replace("<max_step_size>0.001<", "<max_step_size>0.002<")
    with load_dart_world_text(text, "two_ms.sdf") as sim:
        assert sim.timestep_s == 0.002
        with pytest.raises(ValueError, match="0.002 s timestep"):
            sim.advance(0.001)
        sim.advance(0.01)
        assert sim.time_s == pytest.approx(0.01)


def test_trail_is_the_reference_point_at_ten_hertz():
    sim = load_dart_world(SHIPPED_WORLD)
    start = sim.pose()
    sim.apply(0.5, 0.0)
    sim.advance(1.0)
    trail = sim.trail
    assert len(trail) == 11 and trail[0] == pytest.approx(start[:2])
    assert trail[-1] == pytest.approx(sim.pose()[:2])
    assert np.all(np.diff(np.array(trail)[:, 0]) >= 0)
    sim.close()
    assert sim.trail == trail and sim.pose()[:2] == pytest.approx(trail[-1])  # readable after close
    with pytest.raises(RuntimeError, match="closed"):
        sim.advance(0.1)


# --- errors ------------------------------------------------------------------------------------------

def test_malformed_xml_is_a_clear_sdf_error(tmp_path):
    bad = tmp_path / "bad.sdf"
    bad.write_text(SHIPPED_WORLD.read_text().replace("</world>", "</wrld>"), encoding="utf-8")
    with pytest.raises(SdfError, match="bad.sdf"):
        load_dart_world(bad)  # the Python reader, which reads the DiffDrive plugin, sees it first
    with pytest.raises(SdfError, match=r"bad\.sdf: sdformat12: Unable to read file .*XML_ERROR_MISMATCHED"):
        DartPlant(bad, "rover_blue")  # and sdformat, for the library's own reading
    with pytest.raises(SdfError, match="no model named 'rover_red'"):
        DartPlant(SHIPPED_WORLD, "rover_red")
    with pytest.raises(SdfError, match="world file not found"):
        DartPlant(tmp_path / "missing.sdf", "rover_blue")


def test_unknown_diff_drive_joint_is_a_clear_sdf_error():
    text = SHIPPED_WORLD.read_text()
    with pytest.raises(SdfError, match=r"nojoint\.sdf: DiffDrive <left_joint> 'left_wheel_jnt' is not "
                                       r"a joint of model 'rover_blue' \(joints: left_wheel_joint, "):
        load_dart_world_text(text.replace(">left_wheel_joint</left_joint>", ">left_wheel_jnt</left_joint>"),
                             "nojoint.sdf")
    with pytest.raises(SdfError, match="'caster_wheel' has 3 degrees of freedom"):
        load_dart_world_text(text.replace(">right_wheel_joint</right_joint>", ">caster_wheel</right_joint>"),
                             "ball.sdf")


def test_bad_commands_and_durations_are_value_errors():
    with load_dart_world(SHIPPED_WORLD) as sim:
        sim.apply(0.5, 0.0)
        with pytest.raises(ValueError, match="must be finite"):
            sim.apply(float("nan"), 0.0)
        for seconds in (0.0005, -1.0, float("inf")):
            with pytest.raises(ValueError, match="multiple of the 0.001 s timestep"):
                sim.advance(seconds)
        x0 = sim.pose()[0]
        sim.advance(1.0)
        assert sim.pose()[0] - x0 > 0.3  # the previous command stayed in force


def test_missing_plugin_and_library_say_what_to_install(monkeypatch, tmp_path):
    with pytest.raises(DartUnavailable, match="dartsim plugin not found: .*libignition-physics5-dartsim-plugin5"):
        load_dart_world(SHIPPED_WORLD, plugin=str(tmp_path / "nope.so"))
    monkeypatch.setenv(dart.PLUGIN_ENV, str(tmp_path / "nope_env.so"))
    with pytest.raises(DartUnavailable, match="nope_env.so"):
        load_dart_world(SHIPPED_WORLD)
    monkeypatch.setattr(dart, "_library", None)
    monkeypatch.setenv(dart.LIBRARY_ENV, str(tmp_path / "libnothing.so"))
    with pytest.raises(DartUnavailable) as error:
        load_dart_world(SHIPPED_WORLD)
    message = str(error.value)
    assert "\n" not in message and "libnothing.so does not exist" in message
    assert all(p in message for p in dart.DEBIAN_PACKAGES) and "cmake --build native/dart_plant/build" in message
    assert isinstance(error.value, RuntimeError)


# --- speed, and MuJoCo on the same commands -----------------------------------------------------------

def test_runs_faster_than_real_time(dart_runs, capsys):
    sim_s = sum(r["sim_s"] for r in dart_runs.values())
    wall_s = sum(r["wall_s"] for r in dart_runs.values())
    with capsys.disabled():
        print(f"\nDART (ign-physics5 + dartsim): {sim_s:.0f} s sim in {wall_s:.2f} s wall = "
              f"{sim_s / wall_s:.1f}x real time")
    # ≈ 4x on a slow 2-core VM (MuJoCo's bare loop runs 50x there), ≈ 16x on a desktop; the bound
    # only catches a gross regression (e.g. a debug build).
    assert sim_s / wall_s >= 2.0


def test_mujoco_on_the_same_commands(dart_runs, capsys):
    """No agreement asserted yet: the MuJoCo stand-in is calibrated against these numbers later."""
    from marsnav.sim import load_world

    lines = [f"{'run':16} {'engine':7} {'dx m':>8} {'dy m':>8} {'turn deg':>9} {'x RT':>6}"]
    for name, commands in (("straight", STRAIGHT), ("turn", TURN), ("drive_stop_turn", DRIVE_STOP_TURN)):
        for engine, r in (("dart", dart_runs[name]), ("mujoco", run(load_world, commands))):
            lines.append(f"{name:16} {engine:7} {r['dx']:8.4f} {r['dy']:8.4f} {r['turn_deg']:9.3f} "
                         f"{r['sim_s'] / r['wall_s']:6.1f}")
    with capsys.disabled():
        print("\n" + "\n".join(lines))


def test_separate_worlds_step_in_parallel_threads_deterministically():
    import threading

    def drive(sim):
        sim.apply(0.5, 0.1)
        sim.advance(1.0)

    serial = load_dart_world(SHIPPED_WORLD)
    drive(serial)
    sims = [load_dart_world(SHIPPED_WORLD) for _ in range(2)]
    threads = [threading.Thread(target=drive, args=(s,)) for s in sims]  # ctypes drops the GIL
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert [s.pose() for s in sims] == [serial.pose()] * 2
