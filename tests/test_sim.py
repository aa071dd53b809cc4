"""The MuJoCo stand-in for Gazebo: model built from the SDF, DiffDrive and PosePublisher
emulation, tracking, contacts, errors and rendering."""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest

from marsnav import rover_spec as spec
from marsnav.env.scenario import Scenario
from marsnav.sdf import SdfError, world_sdf
from marsnav.sdf.frames import Transform
from marsnav.sdf.plugins import DiffDriveParams, SpeedLimits
from marsnav.sim import PhysicsDivergence, PhysicsFault, PhysicsOptions, load_world, load_world_text
from marsnav.sim.diff_drive import DiffDrive
from marsnav.system import SystemConfig

START = (5.0, 12.5)
FAR_BOULDERS = [[22.0, 22.0], [22.0, 3.0]]


def make_sim(boulders=FAR_BOULDERS, start=START, **kwargs):
    return load_world_text(world_sdf(Scenario(start, [20.0, 12.5], boulders)), "test.sdf", **kwargs)


# --- the model is the SDF's ----------------------------------------------------------------------

def test_mujoco_model_carries_the_sdf_masses_inertias_and_gravity():
    sim = make_sim()
    m = sim.model
    np.testing.assert_allclose(m.opt.gravity, [0, 0, -3.73])
    body = {name: mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, f"rover_blue/{name}")
            for name in ("chassis", "left_wheel", "right_wheel", "caster")}
    assert m.body_mass[body["chassis"]] == pytest.approx(spec.CHASSIS_MASS_KG)
    assert m.body_mass[body["left_wheel"]] == pytest.approx(1.0)
    np.testing.assert_allclose(sorted(m.body_inertia[body["chassis"]]),
                               sorted(spec.CHASSIS_INERTIA.values()), rtol=1e-9)
    np.testing.assert_allclose(sorted(m.body_inertia[body["left_wheel"]]), [0.043333, 0.043333, 0.08], rtol=1e-9)
    total = spec.CHASSIS_MASS_KG + 2 * spec.WHEEL_MASS_KG + spec.CASTER_MASS_KG
    assert sum(m.body_mass[b] for b in body.values()) == pytest.approx(total)
    # World poses at rest equal the reader's (which test_sdf_reader checks by hand).
    for name, link in sim.rover.links.items():
        np.testing.assert_allclose(sim.data.xpos[body[name]], link.pose.translation, atol=1e-9)
    assert sim.pose() == pytest.approx((*START, 0.0))


def test_diff_drive_limits_are_read_from_the_plugin():
    p = make_sim().diff_drive.params
    assert p.wheel_separation_m == 1.2 and p.wheel_radius_m == 0.4
    assert (p.left_joints, p.right_joints) == (("left_wheel_joint",), ("right_wheel_joint",))
    assert (p.linear.min_velocity, p.linear.max_velocity) == (-0.5, 0.5)
    assert p.angular.max_velocity == pytest.approx(math.radians(10))
    assert p.linear.max_acceleration == SystemConfig().derived.diff_drive.linear_acceleration_m_s2 == 1.0
    assert p.topic == "/rover_blue_cmd_vel"


# --- tracking (DESIGN.md §5, issue 7) -------------------------------------------------------------

def test_tracks_half_a_metre_per_second_forward_over_ten_seconds():
    sim = make_sim()
    sim.apply(0.5, 0.0)
    sim.advance(10.0)
    x, y, yaw = sim.pose()
    distance = x - START[0]
    assert distance == pytest.approx(5.0, rel=0.05)
    assert abs(y - START[1]) < 0.02 and abs(yaw) < math.radians(0.5)


def test_turns_ninety_degrees_at_ten_degrees_per_second():
    sim = make_sim()
    sim.apply(0.0, math.radians(10.0))
    sim.advance(9.0)
    sim.apply(0.0, 0.0)
    sim.advance(1.0)
    x, y, yaw = sim.pose()
    assert math.degrees(yaw) == pytest.approx(90.0, abs=3.0)
    # A turn in place leaves the reference point (the axle midpoint) nearly where it was.
    assert math.hypot(x - START[0], y - START[1]) < 0.1


def test_commands_beyond_the_limits_are_clipped_by_diff_drive():
    sim = make_sim()
    sim.apply(2.0, 0.0)
    sim.advance(4.0)
    assert sim.pose()[0] - START[0] < 4.0 * 0.5 + 1e-3


def test_diff_drive_holds_the_last_command():
    sim = make_sim()
    sim.apply(0.5, 0.0)
    sim.advance(1.0)
    positions = [sim.pose()[0]]
    for _ in range(3):  # no new command: the rover keeps driving at 0.5 m/s
        sim.advance(1.0)
        positions.append(sim.pose()[0])
    np.testing.assert_allclose(np.diff(positions), 0.5, rtol=0.02)
    sim.apply(0.0, 0.0)
    sim.advance(1.0)
    stopped = sim.pose()[0]
    sim.advance(2.0)
    assert sim.pose()[0] == pytest.approx(stopped, abs=1e-3)


def test_a_non_finite_command_is_refused_and_the_previous_one_stays():
    sim = make_sim()
    sim.apply(0.5, 0.0)
    with pytest.raises(ValueError, match="finite"):
        sim.apply(float("nan"), 0.0)
    assert sim.diff_drive.target == (0.5, 0.0)


def test_speed_limiter_ramps_and_clamps_like_gazebo():
    limits = SpeedLimits(-0.5, 0.5, -1.0, 1.0)
    v, prev, prev2 = 0.0, 0.0, 0.0
    history = []
    for _ in range(100):  # 1 s at 10 ms towards 2 m/s
        v = limits.limit(2.0, prev, prev2, 0.01)
        prev2, prev = prev, v
        history.append(v)
    np.testing.assert_allclose(history[:50], np.arange(1, 51) * 0.01, atol=1e-12)
    assert max(history) == 0.5 and history[-1] == 0.5


def test_diff_drive_wheel_speeds():
    params = DiffDriveParams(("l",), ("r",), 1.2, 0.4, SpeedLimits(), SpeedLimits(), "t", 1.0)
    drive = DiffDrive(params)
    drive.command(0.4, 0.5)
    drive.update(0.001)
    assert drive.right_speed_rad_s == pytest.approx((0.4 + 0.5 * 0.6) / 0.4)
    assert drive.left_speed_rad_s == pytest.approx((0.4 - 0.5 * 0.6) / 0.4)
    for _ in range(3):
        drive.update(0.001)
    assert drive.limited == (0.4, 0.5) and drive.steady


# --- PosePublisher -----------------------------------------------------------------------------

def test_pose_publisher_publishes_the_model_pose_at_one_hertz():
    sim = make_sim()
    sim.apply(0.5, 0.0)
    sim.advance(0.5)
    assert sim.published_pose() is None  # the first publication is one period in
    sim.advance(2.5)
    times = [s.time_s for s in sim.pose_publisher.samples]
    assert times == pytest.approx([1.0, 2.0, 3.0])
    last = sim.published_pose()
    assert (last.x_m, last.y_m, last.yaw_rad) == sim.pose()
    assert sim.pose_publisher.params.topic == "/model/rover_blue/pose"


# --- contacts -----------------------------------------------------------------------------------

def test_driving_into_a_boulder_produces_a_contact():
    ahead = [START[0] + 4.0, START[1]]  # edge 3 m ahead; the chassis nose 1.5 m ahead: 1.5 m gap
    sim = make_sim(boulders=[ahead, *FAR_BOULDERS])
    sim.apply(0.5, 0.0)
    sim.advance(2.5)
    assert not sim.contacts()  # 1.2 m driven (0.5 s ramp): not yet
    sim.advance(6.0)
    contacts = sim.contacts()
    assert contacts, "the rover drove into the boulder without touching it"
    assert contacts[0].boulder == "boulder_0" and contacts[0].link == "chassis"
    assert 3.0 < contacts[0].time_s < 3.5  # 1.5 m at 0.5 m/s plus half the 0.5 s ramp
    assert {c.link for c in contacts} <= {"chassis", "caster"}
    assert contacts[0].position[0] == pytest.approx(ahead[0] - 1.0, abs=0.05)
    assert sim.contact_time_s > 1.0
    # The boulder stops it: the nose is at the boulder's edge.
    assert sim.pose()[0] < ahead[0] - 1.0 - 1.4


def test_no_contact_when_driving_past_boulders():
    sim = make_sim(boulders=[[START[0] + 4.0, START[1] + 3.0], *FAR_BOULDERS])
    sim.apply(0.5, 0.0)
    sim.advance(12.0)
    assert sim.contacts() == ()


# --- the wheel/ground contact model (calibrated against DART in tests/test_dart.py) -------------

def geom_names(sim, pair):
    return {mujoco.mj_id2name(sim.model, mujoco.mjtObj.mjOBJ_GEOM, g) for g in pair}


def test_wheels_meet_the_ground_through_their_tyres_and_boulders_through_the_whole_cylinder():
    sim = make_sim(boulders=[[START[0] + 1.0, START[1] + 2.0], *FAR_BOULDERS])
    m = sim.model
    gid = {n: mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, n) for n in (
        "ground_plane/link/c:collision", "rover_blue/left_wheel/c:collision",
        "rover_blue/left_wheel/c:collision/tyre", "rover_blue/chassis/c:collision", "boulder_0/link/c:collision")}

    def collide(a, b):
        return bool(m.geom_contype[gid[a]] & m.geom_conaffinity[gid[b]]
                    or m.geom_contype[gid[b]] & m.geom_conaffinity[gid[a]])

    ground, wheel, tyre = "ground_plane/link/c:collision", "rover_blue/left_wheel/c:collision", \
        "rover_blue/left_wheel/c:collision/tyre"
    assert collide(ground, tyre) and not collide(ground, wheel)
    assert collide("boulder_0/link/c:collision", wheel) and not collide("boulder_0/link/c:collision", tyre)
    assert collide(ground, "rover_blue/chassis/c:collision")
    # The tyre is a thin disc of the wheel's radius on its centre plane, hidden in renders.
    np.testing.assert_allclose(m.geom_size[gid[tyre]][:2], [0.4, 0.0005])
    np.testing.assert_allclose(m.geom_pos[gid[tyre]], m.geom_pos[gid[wheel]])
    assert m.geom_group[gid[tyre]] == 4
    # Only the rover's real collision shapes count for boulder contacts.
    assert all("tyre" not in g for g in sim.built.collision_geoms["rover_blue"])
    sim.apply(0.0, math.radians(10.0))
    sim.advance(1.0)
    pairs = [geom_names(sim, sim.data.contact[i].geom) for i in range(sim.data.ncon)]
    assert pairs and all("rover_blue/left_wheel/c:collision" not in p for p in pairs)
    assert any("rover_blue/left_wheel/c:collision/tyre" in p for p in pairs)


def test_the_cylinder_contact_model_is_mujoco_s_own():
    sim = make_sim(options=PhysicsOptions(wheel_ground_contact="cylinder"))
    assert mujoco.mj_name2id(sim.model, mujoco.mjtObj.mjOBJ_GEOM, "rover_blue/left_wheel/c:collision/tyre") == -1
    sim.advance(0.1)
    pairs = [geom_names(sim, sim.data.contact[i].geom) for i in range(sim.data.ncon)]
    assert any("rover_blue/left_wheel/c:collision" in p for p in pairs)


@pytest.mark.parametrize(("settings", "message"), [
    ({"wheel_ground_contact": "rims"}, "wheel_ground_contact must be one of centre_line, cylinder"),
    ({"condim": 2}, "condim must be 1, 3, 4 or 6"),
    ({"cone": "round"}, "cone must be pyramidal or elliptic"),
    ({"noslip_iterations": -1}, "noslip_iterations must be >= 0"),
    ({"wheel_kv": 0.0}, "wheel_kv and wheel_max_torque_n_m must be > 0"),
])
def test_physics_options_refuse_what_mujoco_cannot_run(settings, message):
    with pytest.raises(ValueError, match=message):
        PhysicsOptions(**settings)


def test_qpos_at_recovers_the_joint_positions_from_the_link_poses():
    sim = make_sim()
    sim.apply(0.5, 0.15)
    sim.advance(2.5)
    m, d = sim.model, sim.data
    poses = {}
    for link in sim.rover.links:
        body = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, f"rover_blue/{link}")
        poses[link] = Transform(d.xmat[body].reshape(3, 3).copy(), d.xpos[body].copy())
    qpos = sim.qpos_at(poses)
    scratch = mujoco.MjData(m)
    scratch.qpos[:] = qpos
    mujoco.mj_kinematics(m, scratch)
    np.testing.assert_allclose(scratch.xpos, d.xpos, atol=1e-9)
    np.testing.assert_allclose(scratch.xmat, d.xmat, atol=1e-9)
    for joint in ("left_wheel_joint", "right_wheel_joint"):
        adr = m.jnt_qposadr[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, f"rover_blue/{joint}")]
        assert math.remainder(qpos[adr] - d.qpos[adr], 2 * math.pi) == pytest.approx(0.0, abs=1e-9)
    with pytest.raises(ValueError, match="no pose for link"):
        sim.qpos_at({k: v for k, v in poses.items() if k != "caster"})


# --- errors ----------------------------------------------------------------------------------------

def test_invalid_world_file_error_names_the_element(tmp_path):
    text = world_sdf(Scenario(START, [20.0, 12.5], FAR_BOULDERS)).replace(
        '<frame name="caster_frame" attached_to="chassis">', '<frame name="caster_frame" attached_to="chasis">')
    path = tmp_path / "bad.sdf"
    path.write_text(text)
    with pytest.raises(SdfError, match=r"bad\.sdf: <model name='rover_blue'>/<frame name='caster_frame'>: "
                                       r"attached_to names unknown frame 'chasis'"):
        load_world(path)


def test_a_world_without_diff_drive_is_refused():
    text = world_sdf(Scenario(START, [20.0, 12.5], FAR_BOULDERS)).replace("DiffDrive", "Nothing")
    with pytest.raises(SdfError, match="exactly one model with a DiffDrive plugin"):
        load_world_text(text, "x.sdf")


def test_advance_needs_whole_timesteps():
    with pytest.raises(ValueError, match="multiple of the"):
        make_sim().advance(0.0031)


def test_advance_refuses_more_steps_than_one_call_may_run():
    sim = make_sim()
    with pytest.raises(ValueError, match=r"advance\(1e\+17\) is 5e\+19 steps of the 0.002 s timestep, "
                                         r"more than the 1000000 one call may run"):
        sim.advance(1e17)
    with pytest.raises(ValueError, match="non-negative multiple"):
        sim.advance(float("nan"))
    assert sim.time_s == 0.0


# --- physics faults (issue 22) -----------------------------------------------------------------------

def test_a_diverging_simulation_is_a_physics_fault_and_writes_no_file(tmp_path, monkeypatch):
    """MuJoCo used to reset the diverged state and go on (the episode read it as out_of_bounds),
    and wrote MUJOCO_LOG.TXT into the working directory."""
    monkeypatch.chdir(tmp_path)
    text = world_sdf(Scenario(START, [20.0, 12.5], FAR_BOULDERS)).replace(
        "<gravity>0 0 -3.73</gravity>", "<gravity>0 0 -1e12</gravity>")  # the check would refuse it
    sim = load_world_text(text, "heavy.sdf")
    sim.apply(0.5, 0.0)
    with pytest.raises(PhysicsDivergence, match=r"^heavy\.sdf: the simulation diverged at t = 0\.002 s: "
                                                r"MuJoCo: Nan, Inf or huge value in QACC") as error:
        sim.advance(1.0)
    assert "\n" not in str(error.value)
    with pytest.raises(PhysicsFault, match="failed earlier and cannot step again"):
        sim.advance(1.0)
    assert list(tmp_path.iterdir()) == []


def test_every_obstacle_counts_for_contacts_whatever_its_name():
    """A box called rock_7 ahead of the rover: before, only models named boulder_* counted."""
    text = world_sdf(Scenario(START, [20.0, 12.5], FAR_BOULDERS)).replace(
        "</world>", "<model name='rock_7'><static>true</static><pose>9 12.5 1 0 0 0</pose><link name='l'>"
                    "<collision name='c'><geometry><box><size>2 2 2</size></box></geometry></collision>"
                    "</link></model></world>")
    sim = load_world_text(text, "rock.sdf")
    assert sim.obstacle_names == ["boulder_0", "boulder_1", "rock_7"]  # not the ground plane
    sim.apply(0.5, 0.0)
    sim.advance(8.0)
    contacts = sim.contacts()
    assert contacts and {c.boulder for c in contacts} == {"rock_7"}
    assert contacts[0].time_s == pytest.approx(3.25, abs=0.25)  # 1.5 m to the box's face
    assert sim.pose()[0] < 8.0 - 1.4  # the box stopped it


# --- rendering ---------------------------------------------------------------------------------

def test_a_short_video_renders(tmp_path):
    import imageio.v2 as imageio

    from marsnav.sim.filmmaker import Mp4Writer

    sim = make_sim()
    path = tmp_path / "v.mp4"
    try:
        sim.apply(0.5, 0.1)
        with Mp4Writer(path, fps=5) as video:
            for _ in range(4):
                sim.advance(0.5)
                frame = sim.render(96, 64)
                assert frame.shape == (64, 96, 3) and frame.dtype == np.uint8
                video.write(frame)
    finally:
        sim.close()
    assert frame.std() > 5  # a real image, not a blank buffer
    reader = imageio.get_reader(path)
    assert reader.count_frames() == 4
    reader.close()


def test_render_refuses_a_frame_larger_than_the_buffer():
    sim = make_sim()
    try:
        with pytest.raises(ValueError, match="offscreen buffer"):
            sim.render(4000, 3000)
    finally:
        sim.close()
