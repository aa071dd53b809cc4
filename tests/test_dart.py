"""Gazebo Fortress's own physics (ign-physics5 + dartsim) on the project's worlds: tracking,
DiffDrive's limiter, contacts, the world's physics settings, errors, speed, recorded states for
video, closed-loop episodes at ``F2-dart``, and the MuJoCo stand-in calibrated against it."""

from __future__ import annotations

import json
import math
import os
import re
import signal
import subprocess
import sys
import textwrap
import time

import numpy as np
import pytest

from marsnav.sim import dart

if not dart.library_path().is_file():
    pytest.skip(f"the DART back end is not built ({dart.library_path()} is missing): install "
                f"{' '.join(dart.DEBIAN_PACKAGES)} and run `{dart.BUILD_COMMAND}`",
                allow_module_level=True)

import mujoco  # noqa: E402
from support import config  # noqa: E402

from marsnav.benchmarks.physics import (  # noqa: E402
    TRACKING_RUNS,
    TRACKING_TOLERANCE,
    TURN_RAD_S,
    agreement,
    track,
)
from marsnav.compose import rollout  # noqa: E402
from marsnav.controllers import StraightLinePolicy  # noqa: E402
from marsnav.env import Scenario  # noqa: E402
from marsnav.env.rules import Event  # noqa: E402
from marsnav.env.scenario import ScenarioBatch  # noqa: E402
from marsnav.sdf import SHIPPED_WORLD, SdfError, world_sdf  # noqa: E402
from marsnav.sdf.world import PHYSICS_STEP_S  # noqa: E402
from marsnav.sim.dart import (  # noqa: E402
    DartPlant,
    DartUnavailable,
    load_dart_world,
    load_dart_world_text,
)
from marsnav.sim.diff_drive import DiffDrive  # noqa: E402

SHIPPED_TEXT = SHIPPED_WORLD.read_text()


def run(load, name, path=SHIPPED_WORLD):
    """One of :data:`TRACKING_RUNS` from rest (as ``marsnav bench sim`` runs it)."""
    return track(load(path), TRACKING_RUNS[name])


@pytest.fixture(scope="module")
def dart_runs():
    """The three tracking runs in DART, once for the module (≈ 35 s of sim time)."""
    return {name: run(load_dart_world, name) for name in TRACKING_RUNS}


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
    assert r["dx_m"] == pytest.approx(ideal, abs=0.01)
    assert abs(r["dy_m"]) < 0.01 and abs(r["yaw_deg"]) < 0.1


def test_turn_in_place_covers_the_ramped_ideal(dart_runs, params):
    ideal = math.degrees(ideal_distance(TURN_RAD_S, params.angular.max_acceleration, 9.0))  # 89.5°
    assert ideal == pytest.approx(89.5)
    r = dart_runs["turn"]
    assert r["turn_deg"] == pytest.approx(ideal, abs=0.5)
    # Turning in place: the reference point (axle midpoint) stays within a few centimetres.
    assert math.hypot(r["dx_m"], r["dy_m"]) < 0.1


def test_turn_after_a_drive_and_a_ramped_stop(dart_runs, params):
    ideal = math.degrees(ideal_distance(TURN_RAD_S, params.angular.max_acceleration, 9.0))
    r = dart_runs["drive_stop_turn"]
    assert r["turn_deg"] == pytest.approx(ideal, abs=1.0)
    # 2.5 m: the braking ramp gives back the start ramp's 0.125 m (the turn then moves it ≈ -7 cm).
    assert r["dx_m"] == pytest.approx(2.5, abs=0.1)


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
    """With a jerk limit, the library follows gz-math (jerk·dt² per step), as
    marsnav.sdf.plugins.SpeedLimits does for MuJoCo. At a 1 ms step, so that the 200 steps end
    inside the jerk-limited phase."""
    text = SHIPPED_WORLD.read_text().replace(
        "<max_linear_acceleration>1</max_linear_acceleration>",
        "<max_linear_acceleration>1</max_linear_acceleration>"
        "<min_linear_jerk>-5</min_linear_jerk><max_linear_jerk>5</max_linear_jerk>").replace(
        f"<max_step_size>{PHYSICS_STEP_S:g}<", "<max_step_size>0.001<")
    with load_dart_world_text(text, "jerk.sdf") as sim:
        lim, dt = sim.drive_params.linear, sim.timestep_s
        assert dt == 0.001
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
        assert 4.0 < sim.contact_time_s <= 8.0 - first.time_s + sim.timestep_s + 1e-9  # pushing ever since
        assert sim.pose()[0] < AHEAD[0] - 1.0 - 1.4  # the boulder stopped it
        assert sim.scenario().boulders.tolist() == [list(AHEAD), [22.0, 3.0]]


def test_step_is_the_world_s_max_step_size_and_pose_the_model_frame():
    with load_dart_world(SHIPPED_WORLD) as sim:
        assert sim.timestep_s == PHYSICS_STEP_S
        # The model frame (axle midpoint on the ground), not the chassis at (0.5, 0, 0.4) in it.
        model = sim.rover.pose
        assert sim.pose() == pytest.approx((*model.translation[:2], 0.0), abs=1e-9)
        sim.advance(0.5)  # settling on the wheels moves it by far less than the chassis offset
        assert sim.pose() == pytest.approx((*model.translation[:2], 0.0), abs=1e-3)
    shipped = f"<max_step_size>{PHYSICS_STEP_S:g}<"
    assert shipped in SHIPPED_WORLD.read_text()
    text = SHIPPED_WORLD.read_text().replace(shipped, "<max_step_size>0.002<")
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


DIVERGE = textwrap.dedent("""
    import re, sys
    from marsnav.sdf import SHIPPED_WORLD
    from marsnav.sim.dart import load_dart_world_text
    text = re.sub(r"<(max|min)_(linear|angular)_(velocity|acceleration)>[^<]*</[^>]*>", "",
                  SHIPPED_WORLD.read_text())  # DiffDrive without limits
    sim = load_dart_world_text(text, "unlimited.sdf")
    sim.apply(1e6, 0.0)  # finite, so accepted; it flings the rover out of any world
    for attempt in ("first", "again"):
        try:
            sim.advance(1.0)
        except RuntimeError as error:
            print(attempt, type(error).__name__, error)
    sim.close()
    print("alive")
""")


def test_a_diverging_world_is_an_error_not_an_abort():
    """ODE aborts the process on a far-off bounding box; the library refuses the step first and
    the world refuses to step again. In a child process, so a regression cannot abort the suite."""
    done = subprocess.run([sys.executable, "-c", DIVERGE], capture_output=True, text=True, timeout=300,
                          cwd=dart.REPO_ROOT)
    assert done.returncode == 0, done.stderr[-2000:]
    first, again, alive = done.stdout.strip().splitlines()[-3:]
    # A physics fault of its own kind (issue 22), not an unexpected RuntimeError.
    assert first.startswith("first PhysicsDivergence the simulation diverged at t = ") and "from the origin" in first
    assert "\n" not in first and "DiffDrive limits" in first
    assert again.startswith("again PhysicsFault this world failed earlier and cannot step again")
    assert alive == "alive"


def test_bad_commands_and_durations_are_value_errors():
    with load_dart_world(SHIPPED_WORLD) as sim:
        sim.apply(0.5, 0.0)
        with pytest.raises(ValueError, match="must be finite"):
            sim.apply(float("nan"), 0.0)
        for seconds in (PHYSICS_STEP_S / 2, -1.0, float("inf")):
            with pytest.raises(ValueError, match=f"multiple of the {PHYSICS_STEP_S:g} s timestep"):
                sim.advance(seconds)
        x0 = sim.pose()[0]
        sim.advance(1.0)
        assert sim.pose()[0] - x0 > 0.3  # the previous command stayed in force


def test_advance_refuses_what_it_cannot_step():
    """``advance(1e17)`` used to overflow the native step count and silently do nothing."""
    with load_dart_world(SHIPPED_WORLD) as sim:
        with pytest.raises(ValueError, match=r"advance\(1e\+17\) is 2\.5e\+19 steps of the 0\.004 s timestep, "
                                             r"more than the 1000000 one call may run"):
            sim.advance(1e17)
        with pytest.raises(ValueError, match="non-negative multiple of the 0.004 s timestep"):
            sim.advance(float("nan"))
        # The C ABI refuses the same, for callers that bypass the wrapper, and steps nothing.
        plant = sim._plant
        lib, handle = plant._lib, plant._h()
        for seconds, words in ((1e17, b"more than the 1000000 one call may run"),
                               (float("nan"), b"non-negative multiple")):
            assert lib.marsnav_dart_advance(handle, seconds) == dart._EINVAL
            assert words in lib.marsnav_dart_last_error()
        assert lib.marsnav_dart_advance_steps(handle, 1_000_001) == dart._EINVAL
        assert lib.marsnav_dart_advance_steps(handle, -1) == dart._EINVAL
        assert sim.time_s == 0.0
        sim.advance(0.4)
        assert sim.time_s == pytest.approx(0.4)


@pytest.mark.parametrize(("step", "words"), [("1e-9", "1e-09 s is outside [0.0001, 0.01] s"),
                                             ("0.05", "0.05 s is outside [0.0001, 0.01] s")])
def test_a_step_out_of_bounds_is_refused_when_the_world_loads(step, words):
    """1e-9 s used to load and then hang the first advance (a billion native steps per second)."""
    text = SHIPPED_TEXT.replace(f"<max_step_size>{PHYSICS_STEP_S:g}<", f"<max_step_size>{step}<")
    with pytest.raises(SdfError, match=rf"^tiny\.sdf: <physics><max_step_size> {re.escape(words)}"):
        DartPlant("tiny.sdf", "rover_blue", text=text)


LIGHT = textwrap.dedent(r"""
    import re
    from marsnav.sdf import SHIPPED_WORLD
    from marsnav.sim.dart import load_dart_world_text
    text = re.sub(r'(<link name="caster">.*?<mass>)[^<]*(</mass>)', r'\g<1>1e-9\g<2>',
                  SHIPPED_WORLD.read_text(), flags=re.S)
    try:
        sim = load_dart_world_text(text, "light.sdf")
        sim.apply(0.5, 0.1)
        sim.advance(5.0)
    except Exception as error:
        print(type(error).__name__, error)
""")


def test_a_link_too_light_for_the_solver_is_refused_not_an_abort():
    """A 1e-9 kg caster used to abort the process in the first seconds (an assertion of DART's
    LCP solver on its ill-conditioned matrix). In a child process, so a regression cannot abort
    the suite."""
    done = subprocess.run([sys.executable, "-c", LIGHT], capture_output=True, text=True, timeout=300,
                          cwd=dart.REPO_ROOT)
    assert done.returncode == 0, done.stderr[-2000:]
    assert done.stdout.strip() == ("SdfError light.sdf: model 'rover_blue' link 'caster': mass 1e-09 kg, "
                                   "smallest principal moment 0.016 kg m^2; a moving link needs at least "
                                   "0.001 kg and 1e-06 kg m^2, or the physics solver breaks down")


def test_every_obstacle_counts_for_contacts_whatever_its_name():
    """A box called rock_7 ahead of the rover: before, only models named boulder_* counted, so
    the rover drove into it with no contact reported."""
    text = world_sdf(Scenario(START, [20.0, 12.5], [[22.0, 22.0], [22.0, 3.0]])).replace(
        "</world>", "<model name='rock_7'><static>true</static><pose>9 12.5 1 0 0 0</pose><link name='l'>"
                    "<collision name='c'><geometry><box><size>2 2 2</size></box></geometry></collision>"
                    "</link></model></world>")
    with load_dart_world_text(text, "rock.sdf") as sim:
        sim.apply(0.5, 0.0)
        sim.advance(8.0)
        contacts = sim.contacts()
        assert contacts and {c.boulder for c in contacts} == {"rock_7"}
        assert contacts[0].time_s == pytest.approx(3.25, abs=0.05)  # 1.5 m to the box's face
        assert sim.pose()[0] < 8.0 - 1.4  # the box stopped it
        assert sim.contact_time_s > 4.0


LISTENERS = textwrap.dedent("""
    import json, os
    from marsnav.sdf import SHIPPED_WORLD
    from marsnav.sim.dart import load_dart_world
    sim = load_dart_world(SHIPPED_WORLD)
    sim.advance(0.1)  # the first step starts the profiler, if the plugin has one
    import time; time.sleep(0.2)
    inodes = set()
    for fd in os.listdir("/proc/self/fd"):
        try:
            target = os.readlink(f"/proc/self/fd/{fd}")
        except OSError:
            continue
        if target.startswith("socket:["):
            inodes.add(target[8:-1])
    found = []
    for table in ("/proc/net/tcp", "/proc/net/tcp6"):
        for line in open(table).read().splitlines()[1:]:
            fields = line.split()
            if fields[3] == "0A" and fields[9] in inodes:  # 0A: LISTEN
                address, port = fields[1].split(":")
                found.append([address, int(port, 16)])
    print(json.dumps(found))
""")


def test_the_engine_s_profiler_listens_on_loopback_only():
    """Debian's dartsim plugin starts ign-common's Remotery profiler, which listened on
    0.0.0.0:17815: the library binds it to 127.0.0.1 (and a port of the kernel's choosing)."""
    done = subprocess.run([sys.executable, "-c", LISTENERS], capture_output=True, text=True, timeout=300,
                          cwd=dart.REPO_ROOT, env={k: v for k, v in os.environ.items() if k != "RMT_PORT"})
    assert done.returncode == 0, done.stderr[-2000:]
    listeners = json.loads(done.stdout.strip().splitlines()[-1])
    loopback = {"0100007F", "00000000000000000000000001000000"}  # 127.0.0.1, ::1 (little-endian words)
    assert all(address in loopback for address, _ in listeners), listeners
    assert all(port != 17815 for _, port in listeners), listeners
    assert "Error launching Remotery" not in done.stderr  # nor clashes with another process' port


@pytest.mark.slow
def test_sigterm_ends_sim_physics_dart_promptly_with_exit_143(tmp_path):
    """At the smallest step a world may have (0.1 ms), one control period is 10 000 native steps,
    seconds of wall time; the wrapper steps in short chunks, so the signal is handled at once."""
    world = tmp_path / "fine.sdf"
    world.write_text(SHIPPED_TEXT.replace(f"<max_step_size>{PHYSICS_STEP_S:g}<", "<max_step_size>0.0001<"))
    out = tmp_path / "out"
    process = subprocess.Popen([sys.executable, "-m", "marsnav.cli", "sim", "--world", str(world), "--policy",
                                "straight", "--out", str(out), "--no-video", "--physics", "dart"],
                               stderr=subprocess.PIPE, text=True, cwd=dart.REPO_ROOT)
    try:
        deadline = time.monotonic() + 120
        while not (out / "rover_log.txt").exists():  # the episode has started
            assert process.poll() is None and time.monotonic() < deadline, process.stderr.read()
            time.sleep(0.05)
        time.sleep(1.5)  # inside a control period's stepping
        sent = time.monotonic()
        process.send_signal(signal.SIGTERM)
        code = process.wait(timeout=30)
        waited = time.monotonic() - sent
    finally:
        process.kill()
    err = process.stderr.read().strip().splitlines()
    assert code == 143 and err[-1] == "marsnav sim: interrupted by SIGTERM", err
    assert waited < 1.0, waited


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
    assert "`make dart`" in message
    assert isinstance(error.value, RuntimeError) and isinstance(error.value, OSError)


def test_the_library_is_the_package_s_before_the_checkout_s(monkeypatch, tmp_path):
    """``$MARSNAV_DART_LIBRARY``, else the installed package's copy (a wheel's), else the
    checkout's ``make dart`` build (this editable install's)."""
    from marsnav import resources

    monkeypatch.delenv(dart.LIBRARY_ENV, raising=False)
    assert dart.library_path() == resources.dart_library() == dart.BUILT_LIBRARY
    packaged = tmp_path / "_native" / resources.DART_LIBRARY_NAME
    packaged.parent.mkdir()
    packaged.write_bytes(b"")
    monkeypatch.setattr(dart, "PACKAGED_LIBRARY", packaged)
    monkeypatch.setattr(resources, "packaged_dart_library", lambda: packaged)
    assert dart.library_path() == resources.dart_library() == packaged
    # a wheel built without the Debian packages: no copy, no checkout
    packaged.unlink()
    monkeypatch.setattr(dart, "BUILT_LIBRARY", None)
    monkeypatch.setattr(resources, "checkout_dart_library", lambda: None)
    monkeypatch.setattr(dart, "_library", None)
    assert dart.library_path() == packaged
    with pytest.raises(DartUnavailable) as error:
        load_dart_world(SHIPPED_WORLD)
    message = str(error.value)
    assert "\n" not in message and "the installed package has none" in message and "reinstall marsnav" in message
    assert all(p in message for p in dart.DEBIAN_PACKAGES) and "`make dart`" in message


# --- speed, and the MuJoCo stand-in calibrated against DART ------------------------------------------

def test_runs_faster_than_real_time(dart_runs, capsys):
    """By the stepping thread's CPU time: the engine's own speed, whatever else the machine runs."""
    sim_s = sum(TRACKING_RUNS[name][i][2] for name in TRACKING_RUNS for i in range(len(TRACKING_RUNS[name])))
    cpu_s = sum(r["cpu_s"] for r in dart_runs.values())
    with capsys.disabled():
        print(f"\nDART (ign-physics5 + dartsim): {sim_s:.0f} s sim in {cpu_s:.2f} s CPU = "
              f"{sim_s / cpu_s:.1f}x real time")
    # The bound only catches a gross regression (a debug build, contacts converted every step);
    # `marsnav bench sim` measures the speed itself.
    assert sim_s / cpu_s >= 2.0


@pytest.fixture(scope="module")
def mujoco_runs():
    from marsnav.sim import load_world

    return {name: run(load_world, name) for name in TRACKING_RUNS}


def test_mujoco_tracks_like_dart(dart_runs, mujoco_runs, capsys):
    """The calibration target (marsnav.sim.mjcf.PhysicsOptions): the straight line within 1 %, the
    turns from rest and after a drive and ramped stop within 1°."""
    lines = [f"{'run':16} {'engine':7} {'dx m':>8} {'dy m':>8} {'turn deg':>9}"]
    for name in TRACKING_RUNS:
        for engine, r in (("dart", dart_runs[name]), ("mujoco", mujoco_runs[name])):
            lines.append(f"{name:16} {engine:7} {r['dx_m']:8.4f} {r['dy_m']:8.4f} {r['turn_deg']:9.3f}")
    with capsys.disabled():
        print("\n" + "\n".join(lines))
    episode = {"episode": {"time_s": 1.0}}
    verdict = agreement({"tracking": mujoco_runs, **episode}, {"tracking": dart_runs, **episode})
    assert abs(verdict["straight_distance_rel"]) <= TRACKING_TOLERANCE["distance_rel"]
    assert abs(verdict["turn_deg"]) <= TRACKING_TOLERANCE["turn_deg"]
    assert abs(verdict["drive_stop_turn_deg"]) <= TRACKING_TOLERANCE["turn_deg"]
    assert verdict["within_tolerance"]
    # The drive before the stop lands where DART's does (the turn then moves DART's reference
    # point by centimetres: its rigid wheels pivot on one rim).
    assert mujoco_runs["drive_stop_turn"]["dx_m"] == pytest.approx(dart_runs["drive_stop_turn"]["dx_m"], abs=0.1)


def test_small_turns_and_a_short_drive_end_where_dart_s_do():
    """What a 1 Hz control cycle asks: turn a few degrees then stop, or drive one second then stop.
    The calibrated stand-in ends each within a tenth of a degree and a millimetre of DART."""
    from marsnav.sim import load_world

    def cycles(sim):
        out = []
        for degrees in (2.0, 5.0):
            yaw0 = sim.pose()[2]
            sim.apply(0.0, math.radians(degrees))
            sim.advance(1.0)
            sim.apply(0.0, 0.0)
            sim.advance(1.0)
            out.append(math.degrees(sim.pose()[2] - yaw0))
        x0, y0, _ = sim.pose()
        sim.apply(0.5, 0.0)
        sim.advance(1.0)
        sim.apply(0.0, 0.0)
        sim.advance(1.0)
        out.append(math.hypot(sim.pose()[0] - x0, sim.pose()[1] - y0))
        sim.close()
        return out

    dart_turn2, dart_turn5, dart_drive = cycles(load_dart_world(SHIPPED_WORLD))
    mj_turn2, mj_turn5, mj_drive = cycles(load_world(SHIPPED_WORLD))
    assert dart_turn2 == pytest.approx(2.0, abs=0.05) and dart_drive == pytest.approx(0.5, abs=0.002)
    assert mj_turn2 == pytest.approx(dart_turn2, abs=0.1)
    assert mj_turn5 == pytest.approx(dart_turn5, abs=0.1)
    assert mj_drive == pytest.approx(dart_drive, abs=0.002)


# --- closed-loop episodes at F2-dart ----------------------------------------------------------------

FREE = Scenario([5.0, 5.0], [9.0, 8.0], [[20.0, 20.0], [20.0, 5.0]])
BLOCKED = Scenario([5.0, 12.5], [15.0, 12.5], [[10.0, 12.5], [22.0, 22.0]])
NO_FILTER_27_CYCLES = config(**{"filter.mode": "none", "env.max_steps": 3})
"""No filter, and F1/F2's time limit of 3·(1 + 2) + 18 = 27 cycles: enough to reach the boulder."""


def test_rollout_at_f2_dart_reaches_a_free_target_like_mujoco():
    batch = ScenarioBatch.stack([FREE])
    dart = rollout("F2-dart", StraightLinePolicy(), batch, NO_FILTER_27_CYCLES, record_trajectories=True)
    mujoco_f2 = rollout("F2", StraightLinePolicy(), batch, NO_FILTER_27_CYCLES)
    assert dart.event.tolist() == [Event.REACHED_TARGET] == mujoco_f2.event.tolist()
    assert abs(int(dart.steps[0]) - int(mujoco_f2.steps[0])) <= 1
    assert dart.extra["contacts"].tolist() == [0]
    trajectory = dart.trajectories[0]
    assert np.max(np.abs(trajectory[-1] - FREE.target)) <= 1.0
    assert dart.extra["wall_time_s"][0] > 0.0


def test_rollout_at_f2_dart_without_filter_reports_the_contact_with_the_boulder():
    batch = ScenarioBatch.stack([BLOCKED])
    assert NO_FILTER_27_CYCLES.derived.f1_max_cycles == 27
    f2 = rollout("F2-dart", StraightLinePolicy(), batch, NO_FILTER_27_CYCLES)
    assert f2.extra["contacts"][0] >= 1
    assert f2.extra["contact_time_s"][0] > 1.0  # it keeps pushing: a contact does not end the episode
    assert f2.event[0] in (Event.COLLISION, Event.TIMEOUT)
    first = f2.extra["contact_events"][0][0]
    assert first.boulder == "boulder_0" and first.link in ("caster", "chassis")
    assert first.time_s == pytest.approx(5.25, abs=0.1)  # 2.5 m to the face at 0.5 m/s + half the ramp


# --- the world's physics settings, as Gazebo Fortress applies them -----------------------------------

def with_dart_element(xml: str) -> str:
    return SHIPPED_TEXT.replace("<real_time_factor>1</real_time_factor>",
                                f"<real_time_factor>1</real_time_factor><dart>{xml}</dart>")


def test_dartsim_defaults_are_gazebo_fortress_s():
    """No <dart> element: what dartsim's ConstructEmptyWorld chooses, so what Gazebo runs."""
    with load_dart_world(SHIPPED_WORLD) as sim:
        assert (sim.collision_detector, sim.solver) == ("ode", "DantzigBoxedLcpSolver")
        sim.advance(0.1)
        # ODE's cylinder-box test gives two points per wheel (on the 2100 m ground box), the
        # caster one: the contacts DART's LCP solves every step.
        assert sim.step_contacts() == 5


def test_the_world_s_dart_collision_detector_and_solver_are_honoured():
    text = with_dart_element("<collision_detector>bullet</collision_detector>"
                             "<solver><solver_type>pgs</solver_type></solver>")
    with load_dart_world_text(text, "bullet_pgs.sdf") as sim:
        assert (sim.collision_detector, sim.solver) == ("bullet", "PgsBoxedLcpSolver")
        sim.apply(0.5, 0.0)
        sim.advance(2.0)
        assert sim.pose()[0] - sim.rover.pose.translation[0] == pytest.approx(0.875, abs=0.02)


@pytest.mark.parametrize(("xml", "message"), [
    ("<collision_detector>havok</collision_detector>",
     r"bad_detector\.sdf: <dart><collision_detector> 'havok' is not one dartsim offers \(ode, bullet, fcl, dart\)"),
    ("<solver><solver_type>sor</solver_type></solver>",
     r"bad_detector\.sdf: <dart><solver><solver_type> 'sor' is not one dartsim offers \(dantzig, pgs\)"),
])
def test_an_unknown_dart_setting_is_refused_with_one_line(xml, message):
    with pytest.raises(SdfError, match=message) as error:
        load_dart_world_text(with_dart_element(xml), "bad_detector.sdf")
    assert "\n" not in str(error.value)


# --- recorded states, drawn by MuJoCo's renderer ------------------------------------------------------

def test_recorded_states_place_the_mujoco_model_at_dart_s_link_poses():
    sim = load_dart_world(SHIPPED_WORLD)
    with pytest.raises(ValueError, match=rf"record_states\({PHYSICS_STEP_S / 2:g}\) must be a positive multiple of the {PHYSICS_STEP_S:g} s"):
        sim.record_states(PHYSICS_STEP_S / 2)
    sim.record_states(0.5)
    sim.apply(0.5, TURN_RAD_S)
    sim.advance(3.0)
    poses = sim.link_poses()
    states = sim.states
    assert [t for t, _, _ in states] == pytest.approx([0.5 * k for k in range(7)])
    assert [n for _, _, n in states] == [1 + 5 * k for k in range(7)]  # trail points so far
    viewer = sim._viewer_sim()
    data = mujoco.MjData(viewer.model)
    data.qpos[:] = states[-1][1]
    mujoco.mj_kinematics(viewer.model, data)
    for link, pose in poses.items():
        body = mujoco.mj_name2id(viewer.model, mujoco.mjtObj.mjOBJ_BODY, f"rover_blue/{link}")
        np.testing.assert_allclose(data.xpos[body], pose.translation, atol=1e-9)
        np.testing.assert_allclose(data.xmat[body].reshape(3, 3), pose.rotation, atol=1e-9)
    # The wheels' hinge angles are DART's: 3 s of a ramped 0.5 m/s + 10°/s turn.
    left = viewer.model.jnt_qposadr[mujoco.mj_name2id(viewer.model, mujoco.mjtObj.mjOBJ_JOINT,
                                                      "rover_blue/left_wheel_joint")]
    assert abs(states[-1][1][left]) > 1.0
    frame = sim.render_state(states[-1][1], sim.trail[:states[-1][2]], 64, 48)
    assert frame.shape == (48, 64, 3) and frame.dtype == np.uint8 and frame.std() > 0
    sim.close()
    assert len(sim.states) == 7  # readable, and renderable, after close
    assert sim.render_state(states[0][1], [], 32, 24).shape == (24, 32, 3)
    sim.close()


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
