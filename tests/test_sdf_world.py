"""The generated SDF world: content per DESIGN.md §5, validity under the real SDFormat library,
the shipped default world, the scenario round trip and the ``marsnav world`` command."""

from __future__ import annotations

import json
import math
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from marsnav.cli import main
from marsnav.env.scenario import Scenario, sample_scenario
from marsnav.sdf import parse_world, read_scenario, read_world, world_sdf, write_world
from marsnav.sdf.world import SHIPPED_WORLD, SHIPPED_WORLD_SEED, scenario_from_world
from marsnav.system import SystemConfig

SDF_CHECKER = shutil.which("ign") or shutil.which("gz")
needs_sdformat = pytest.mark.skipif(SDF_CHECKER is None, reason="needs `ign sdf` (Debian ignition-tools + libsdformat-dev)")


def sdf_check(path: Path) -> subprocess.CompletedProcess:
    return subprocess.run([SDF_CHECKER, "sdf", "-k", str(path)], capture_output=True, text=True, timeout=60)


def scenario(seed: int = 3) -> Scenario:
    return sample_scenario(np.random.default_rng(seed))


# --- validity under libsdformat ------------------------------------------------------------------

@needs_sdformat
def test_shipped_world_passes_sdformat_check():
    result = sdf_check(SHIPPED_WORLD)
    assert result.returncode == 0, result.stdout + result.stderr
    assert "Valid" in result.stdout


@needs_sdformat
@pytest.mark.parametrize("gazebo", ["harmonic", "fortress"])
@pytest.mark.parametrize("seed", [1, 7])
def test_generated_worlds_pass_sdformat_check(tmp_path, gazebo, seed):
    path = write_world(tmp_path / "w.sdf", scenario(seed), gazebo=gazebo, seed=seed)
    result = sdf_check(path)
    assert result.returncode == 0, result.stdout + result.stderr


@needs_sdformat
def test_sdformat_check_rejects_a_broken_frame(tmp_path):
    """The validation step can fail: a dangling relative_to is caught by libsdformat too."""
    text = world_sdf(scenario()).replace('relative_to="caster_frame"', 'relative_to="nope"')
    path = tmp_path / "bad.sdf"
    path.write_text(text)
    result = sdf_check(path)
    assert result.returncode != 0
    assert "nope" in result.stdout + result.stderr


# --- the shipped world -----------------------------------------------------------------------------

def test_shipped_world_is_what_the_generator_writes():
    expected = world_sdf(sample_scenario(np.random.default_rng(SHIPPED_WORLD_SEED)), "harmonic",
                         seed=SHIPPED_WORLD_SEED)
    assert SHIPPED_WORLD.read_text(encoding="utf-8") == expected, (
        "sdf/mars_world.sdf is stale: regenerate it with "
        f"`marsnav world --seed {SHIPPED_WORLD_SEED} --out sdf/mars_world.sdf`")


def test_shipped_world_scenario_is_a_valid_draw():
    assert read_scenario(SHIPPED_WORLD).violations() == []


# --- content per DESIGN.md §5 ----------------------------------------------------------------------

def test_world_physics_ground_target_boulders():
    sc = scenario()
    world = parse_world(world_sdf(sc))
    assert world.gravity.tolist() == [0.0, 0.0, -3.73]
    ground = world.models["ground_plane"]
    assert ground.static
    (shape,) = ground.links["link"].collisions
    assert shape.geometry.kind == "plane" and shape.geometry.size == (25.0, 25.0)
    assert shape.pose.translation.tolist() == [12.5, 12.5, 0.0]
    target = world.models["target"]
    assert target.static and not target.links["link"].collisions  # a marker: planes collide infinitely
    (marker,) = target.links["link"].visuals
    assert marker.geometry.kind == "plane" and marker.geometry.size == (2.0, 2.0)
    assert marker.pose.translation.tolist() == [*sc.target.tolist(), 0.02]
    boulders = [m for name, m in world.models.items() if name.startswith("boulder_")]
    assert len(boulders) == 6
    for model, centre in zip(boulders, sc.boulders):
        (cyl,) = model.links["link"].collisions
        assert model.static
        assert cyl.geometry.kind == "cylinder" and cyl.geometry.size == (1.0, 2.0)
        assert cyl.pose.translation.tolist() == [*centre.tolist(), 1.0]  # standing on the ground


def test_rover_is_the_lecture_rover():
    sc = scenario()
    rover = parse_world(world_sdf(sc)).models["rover_blue"]
    assert not rover.static and rover.canonical_link == "chassis"
    assert set(rover.links) == {"chassis", "left_wheel", "right_wheel", "caster"}
    chassis = rover.links["chassis"]
    assert chassis.inertial.mass == 1.14395
    assert np.diag(chassis.inertial.inertia).tolist() == [0.095329, 0.381317, 0.476646]
    assert chassis.collisions[0].geometry.size == (2.0, 1.0, 0.5)
    assert chassis.visuals[0].rgba == (0.0, 0.0, 1.0, 1.0)
    for name in ("left_wheel", "right_wheel"):
        wheel = rover.links[name]
        assert wheel.inertial.mass == 1.0
        assert np.diag(wheel.inertial.inertia).tolist() == [0.043333, 0.043333, 0.08]
        assert wheel.collisions[0].geometry == wheel.visuals[0].geometry
        assert wheel.collisions[0].geometry.kind == "cylinder"
        assert wheel.collisions[0].geometry.size == (0.4, 0.2)
        assert wheel.visuals[0].rgba == (1.0, 0.0, 0.0, 1.0)
    caster = rover.links["caster"]
    assert caster.inertial.mass == 1.0
    assert np.diag(caster.inertial.inertia).tolist() == [0.016] * 3
    assert caster.collisions[0].geometry.kind == "sphere" and caster.collisions[0].geometry.size == (0.2,)
    assert caster.visuals[0].rgba == (0.0, 1.0, 0.0, 1.0)
    assert "caster_frame" in rover.frames
    for name, child in (("left_wheel_joint", "left_wheel"), ("right_wheel_joint", "right_wheel")):
        joint = rover.joints[name]
        assert (joint.type, joint.parent, joint.child) == ("revolute", "chassis", child)
        np.testing.assert_allclose(joint.axis, [0, 1, 0], atol=1e-12)
        assert joint.lower == -math.inf and joint.upper == math.inf
    ball = rover.joints["caster_wheel"]
    assert (ball.type, ball.parent, ball.child) == ("ball", "chassis", "caster")
    # Spawned at the scenario's start, facing +x, origin on the ground.
    np.testing.assert_array_equal(rover.pose.translation, [*sc.rover, 0.0])
    np.testing.assert_array_equal(rover.pose.rotation, np.eye(3))


def test_rover_plugins_and_topics():
    rover = parse_world(world_sdf(scenario())).models["rover_blue"]
    drive = rover.plugin("DiffDrive")
    assert (drive.filename, drive.name) == ("gz-sim-diff-drive-system", "gz::sim::systems::DiffDrive")
    assert drive.texts("left_joint") == ("left_wheel_joint",)
    assert drive.texts("right_joint") == ("right_wheel_joint",)
    assert drive.number("wheel_separation") == 1.2 and drive.number("wheel_radius") == 0.4
    assert drive.number("odom_publish_frequency") == 1.0
    assert drive.text("topic") == "/rover_blue_cmd_vel"
    assert drive.number("max_linear_velocity") == 0.5 == -drive.number("min_linear_velocity")
    assert drive.number("max_angular_velocity") == pytest.approx(math.radians(10), rel=1e-15)
    assert drive.number("min_angular_velocity") == -drive.number("max_angular_velocity")
    limits = SystemConfig().derived.diff_drive
    assert drive.number("max_linear_acceleration") == limits.linear_acceleration_m_s2 == 1.0
    assert drive.number("max_angular_acceleration") == limits.angular_acceleration_rad_s2 == math.radians(100)
    assert drive.number("min_linear_acceleration") == -limits.linear_acceleration_m_s2
    assert drive.number("min_angular_acceleration") == -limits.angular_acceleration_rad_s2
    pose = rover.plugin("PosePublisher")
    assert pose.filename == "gz-sim-pose-publisher-system"
    assert pose.flag("publish_model_pose", False) and pose.flag("publish_nested_model_pose", False)
    assert not pose.flag("publish_link_pose", True)
    assert not pose.flag("use_pose_vector_msg", True)
    assert pose.number("update_frequency") == 1.0


def test_world_carries_the_configurations_limits_and_rules():
    """The map, boulders, target and DiffDrive limits come from the system configuration."""
    config = SystemConfig().replace(**{
        "env.speed_m_s": 0.3, "env.dt_s": 0.5, "env.boulder_radius_m": 1.2,
        "env.target_half_size_m": 0.75, "rover.max_turn_rate_deg_s": 15.0,
        "rover.max_linear_acceleration_m_s2": 0.6, "rover.max_angular_acceleration_deg_s2": 50.0})
    world = parse_world(world_sdf(scenario(), config=config))
    drive = world.models["rover_blue"].plugin("DiffDrive")
    assert drive.number("max_linear_velocity") == 0.3 == -drive.number("min_linear_velocity")
    assert drive.number("max_angular_velocity") == math.radians(15.0)
    assert drive.number("max_linear_acceleration") == 0.6
    assert drive.number("max_angular_acceleration") == math.radians(50.0)
    assert drive.number("odom_publish_frequency") == 2.0  # one pose per 0.5 s control period
    pose = world.models["rover_blue"].plugin("PosePublisher")
    assert pose.number("update_frequency") == 2.0
    (cyl,) = world.models["boulder_0"].links["link"].collisions
    assert cyl.geometry.size == (1.2, 2.0)
    (marker,) = world.models["target"].links["link"].visuals
    assert marker.geometry.size == (1.5, 1.5)


@pytest.mark.parametrize("gazebo, prefix, namespace", [
    ("harmonic", "gz-sim-", "gz::sim::systems::"),
    ("fortress", "ignition-gazebo-", "ignition::gazebo::systems::"),
])
def test_plugin_names_per_gazebo_release(gazebo, prefix, namespace):
    world = parse_world(world_sdf(scenario(), gazebo=gazebo))
    systems = {p.name.split("::")[-1]: p for p in world.plugins}
    assert set(systems) == {"Physics", "UserCommands", "SceneBroadcaster"}
    plugins = [*world.plugins, *world.models["rover_blue"].plugins]
    for plugin in plugins:
        assert plugin.filename.startswith(prefix) and plugin.filename.endswith("-system")
        assert plugin.name.startswith(namespace)


def test_unknown_gazebo_release_is_an_error():
    with pytest.raises(ValueError, match="harmonic, fortress"):
        world_sdf(scenario(), gazebo="garden")


# --- scenario round trip ---------------------------------------------------------------------------

@pytest.mark.parametrize("seed", range(5))
def test_read_scenario_gives_back_the_exact_scenario(tmp_path, seed):
    sc = scenario(seed)
    path = write_world(tmp_path / "w.sdf", sc)
    assert read_scenario(path) == sc  # bit-exact: floats are written as shortest round-trip text


def test_read_scenario_follows_a_hand_edited_world(tmp_path):
    sc = scenario()
    x = repr(float(sc.boulders[2][0])).removesuffix(".0")
    text = world_sdf(sc).replace(f"<pose>{x} ", "<pose>7.25 ", 1)
    path = tmp_path / "edited.sdf"
    path.write_text(text)
    assert read_scenario(path).boulders[2][0] == 7.25


def test_read_scenario_names_what_is_missing(tmp_path):
    text = world_sdf(scenario()).replace('<model name="target">', '<model name="goal">')
    path = tmp_path / "w.sdf"
    path.write_text(text)
    with pytest.raises(ValueError, match="'target'"):
        read_scenario(path)


# --- the command -----------------------------------------------------------------------------------

def test_world_command_with_seed(tmp_path, capsys):
    out = tmp_path / "seeded.sdf"
    assert main(["world", "--seed", "4", "--out", str(out), "--gazebo", "fortress"]) == 0
    assert read_scenario(out) == scenario(4)
    assert "ignition-gazebo-diff-drive-system" in out.read_text()
    printed = json.loads(capsys.readouterr().out)
    assert printed["seed"] == 4 and printed["gazebo"] == "fortress"


def test_world_command_with_exact_scenario(tmp_path):
    sc = Scenario([3.0, 4.0], [20.0, 21.0], [[10.0, 10.0], [3.0, 20.0]])
    out = tmp_path / "exact.sdf"
    assert main(["world", "--scenario", json.dumps(sc.to_dict()), "--out", str(out)]) == 0
    assert read_scenario(out) == sc
    file = tmp_path / "s.json"
    file.write_text(json.dumps(sc.to_dict()))
    assert main(["world", "--scenario", str(file), "--out", str(out)]) == 0
    assert read_scenario(out) == sc


def test_world_command_rejects_a_bad_scenario(tmp_path, capsys):
    assert main(["world", "--scenario", '{"rover": [1, 2]}', "--out", str(tmp_path / "x.sdf")]) == 1
    assert "target" in capsys.readouterr().err


def test_read_world_missing_file_names_it(tmp_path):
    with pytest.raises(FileNotFoundError, match="nothere.sdf"):
        read_world(tmp_path / "nothere.sdf")


position = st.tuples(st.floats(0, 25, allow_nan=False), st.floats(0, 25, allow_nan=False))


@settings(max_examples=30)
@given(rover=position, target=position, boulders=st.lists(position, min_size=0, max_size=8))
def test_any_scenario_round_trips_exactly(rover, target, boulders):
    sc = Scenario(rover, target, np.array(boulders).reshape(-1, 2))
    assert scenario_from_world(parse_world(world_sdf(sc))) == sc
