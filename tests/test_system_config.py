"""One configuration for the whole system: strict files, derived numbers, and a non-default
configuration that reaches every component and every fidelity.

The non-default configuration is the one a user would write (a slower rover with bigger
boulders, turning faster); each component built from it must see the same values, from the
filter's radius to the SDF's cylinders and DiffDrive limits and the ROS parameters, and no
fidelity may collide with it.
"""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from marsnav.compose import build_controller, build_filter, rollout
from marsnav.controllers import StraightLinePolicy
from marsnav.deploy.motion import MotionCore
from marsnav.deploy.params import config_of, graph_parameters
from marsnav.env import ConfigError, sample_scenarios
from marsnav.sdf import parse_world, world_sdf
from marsnav.sdf.check import check_world
from marsnav.sdf.plugins import DiffDriveParams, PosePublisherParams
from marsnav.system import SystemConfig, load_config
from marsnav.system.io import parse_config_text

ROOT = Path(__file__).resolve().parents[1]
USER_YAML = """\
env:    {speed_m_s: 0.3, boulder_radius_m: 1.2}
rover:  {max_turn_rate_deg_s: 15, align_tolerance_deg: 1}
filter: {mode: deployment, gamma: 0.5, pose_error_m: 0.05}
"""


@pytest.fixture(scope="module")
def user_config() -> SystemConfig:
    return parse_config_text(USER_YAML, "user.yaml")


def _marsnav(*args: str, cwd: Path | None = None) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "marsnav.cli", *args], capture_output=True, text=True,
                          cwd=cwd or ROOT, timeout=900)


# -- the file --------------------------------------------------------------------------------------

def test_the_user_file_is_accepted_as_is(user_config: SystemConfig) -> None:
    assert user_config.env.speed_m_s == 0.3 and user_config.env.boulder_radius_m == 1.2
    assert user_config.rover.max_turn_rate_deg_s == 15.0 and user_config.rover.align_tolerance_deg == 1.0
    assert user_config.filter.mode == "deployment" and user_config.filter.pose_error_m == 0.05
    # everything else keeps its default
    default = SystemConfig()
    assert user_config.env.map_size_m == default.env.map_size_m
    assert user_config.filter.footprint_m == default.filter.footprint_m


@pytest.mark.parametrize("text, key", [
    ("rover: {align_tolerance: 1}", "rover.align_tolerance"),
    ("env: {speed_m_s: fast}", "env.speed_m_s"),
    ("env: {num_boulders: 6.5}", "env.num_boulders"),
    ("filter: {mode: strict}", "filter.mode"),
    ("filter: {gamma: 0}", "filter.gamma"),
    ("sensors: {lidar_hz: 1}", "sensors"),
    ("env: {speed_m_s: 0.3}\nenv: {speed_m_s: 0.4}", "env"),
    # guarded disks that close every gap between boulders 6.8 m apart
    ("filter: {pose_error_m: 0.9}", "filter.pose_error_m"),
    # a filter that guards less than the env's clearance rule
    ("filter: {footprint_m: 0.2}", "filter.footprint_m"),
    ("- env\n- rover", "f.yaml"),
    ("env: [1, 2", "f.yaml"),
    # issue 22: numbers that overflowed, underflowed or divided by zero downstream
    ("env: {speed_m_s: 1" + "0" * 400 + "}", "env.speed_m_s"),
    ("env: {speed_m_s: 1.0e+308}", "env.speed_m_s"),
    ("rover: {max_turn_rate_deg_s: 1.0e-323}", "rover.max_turn_rate_deg_s"),
    ("? [1, 2]\n: 3", "f.yaml"),
    ("env: {speed_m_s: &v 0.3}\nrover: {min_speed_fraction: *v}", "rover.min_speed_fraction"),
    # settings that can never run
    ("env: {num_boulders: 0}", "env.num_boulders"),
    ("env: {num_boulders: 500}", "env.num_boulders"),
    ("env: {num_boulders: 30}", "env.num_boulders"),
    ("env: {map_size_m: 2.5}", "env.map_size_m"),
    # a combination names the setting the file changed, not a default it depends on
    ("env: {speed_m_s: 50}", "env.speed_m_s"),
    ("filter: {mode: assignment}\nenv: {clearance_m: 2.5}", "env.clearance_m"),
])
def test_a_bad_file_is_an_error_naming_the_key(text: str, key: str) -> None:
    with pytest.raises(ConfigError) as error:
        parse_config_text(text, "f.yaml")
    assert error.value.key == key and str(error.value).startswith(key)


@pytest.mark.parametrize("text, key", [
    ('{"env": {"speed_m_s": 0.3, "speed_m_s": 0.4}}', "env.speed_m_s"),
    ('{"env": {"speed_m_s": 1e400}}', "env.speed_m_s"),
    ('{"env": {"num_boulders": 6.0}}', "env.num_boulders"),
    ('{"env": {"speed_m_s": 0.3', "f.json"),
    ("env: {speed_m_s: 0.3}", "f.json"),  # YAML is not JSON
])
def test_a_bad_json_file_is_an_error_naming_the_key(text: str, key: str) -> None:
    with pytest.raises(ConfigError) as error:
        parse_config_text(text, "f.json")
    assert error.value.key == key and str(error.value).startswith(key)


def test_json_numbers_are_json_numbers() -> None:
    """PyYAML's YAML 1.1 read ``4e-1`` as a string; a .json file is read by json."""
    config = parse_config_text('{"env": {"speed_m_s": 4e-1}, "filter": {"gamma": 5E-1}}', "f.json")
    assert config.env.speed_m_s == 0.4 and config.filter.gamma == 0.5


def test_config_show_prints_the_effective_configuration(tmp_path: Path, user_config: SystemConfig) -> None:
    path = tmp_path / "user.yaml"
    path.write_text(USER_YAML)
    done = _marsnav("config", "show", "--config", str(path))
    assert done.returncode == 0, done.stderr
    shown = json.loads(done.stdout)
    assert SystemConfig.from_dict(shown["config"]) == user_config
    assert shown["derived"]["guarded_radius_m"] == pytest.approx(user_config.derived.guarded_radius_m)
    assert shown["derived"]["f1_max_cycles"] == user_config.derived.f1_max_cycles
    # the same file as JSON gives the same configuration
    json_path = tmp_path / "user.json"
    json_path.write_text(json.dumps(user_config.to_dict()))
    assert load_config(json_path) == user_config
    bad = tmp_path / "bad.yaml"
    bad.write_text("rover: {align_tolerance: 1}\n")
    done = _marsnav("config", "show", "--config", str(bad))
    assert done.returncode == 2
    assert done.stderr.strip().count("\n") == 0 and "rover.align_tolerance" in done.stderr


# -- derived numbers, one place ------------------------------------------------------------------

def test_derived_numbers_follow_the_settings(user_config: SystemConfig) -> None:
    d = user_config.derived
    m = d.margin
    assert m.physical_radius_m == pytest.approx(1.2 + user_config.filter.footprint_m)
    assert m.step_m == pytest.approx(0.3)
    # The file names no execution rule: the default, certified, whose margin has no heading term.
    assert user_config.rover.execution == "certified" and m.heading_error_rad == 0.0
    assert d.guarded_radius_m == pytest.approx(m.physical_radius_m + 0.05 + m.chord_sag_m)
    assert d.wall_margin_m == pytest.approx(0.05)
    assignment = user_config.replace(**{"rover.execution": "assignment"}).derived
    assert assignment.margin.heading_error_rad == pytest.approx(math.radians(1.0))
    assert assignment.guarded_radius_m == pytest.approx(d.guarded_radius_m + 0.3 * math.radians(1.0))
    assert assignment.wall_margin_m == pytest.approx(0.05 + 0.3 * math.radians(1.0))
    # F1's limit: 200 drive cycles, one turn cycle each (0.3 m on a 2.2 m circle is 7.8°, under
    # 15° a cycle), and 12 cycles for the first half turn.
    assert d.f1_max_cycles == 200 * (1 + 1) + 12
    assert SystemConfig().derived.f1_max_cycles == 618


def test_every_component_sees_the_same_values(user_config: SystemConfig) -> None:
    c, d = user_config, user_config.derived
    f = build_filter(c)
    assert f.guarded_radius_m == pytest.approx(d.guarded_radius_m)
    assert f.wall_margin_m == pytest.approx(d.wall_margin_m)
    assert (f.speed_m_s, f.dt_s, f.gamma, f.boulder_radius_m) == (0.3, 1.0, 0.5, 1.2)
    controller = build_controller(c)
    assert controller.max_turn_rate_rad_s == pytest.approx(math.radians(15))
    assert controller.align_tolerance_rad == pytest.approx(math.radians(1))
    assert controller.max_speed_m_s == 0.3
    # the SDF world: boulder cylinders, DiffDrive's limits, PosePublisher's rate
    scenario = sample_scenarios(np.random.default_rng(4), 1, c.env)[0]
    world = parse_world(world_sdf(scenario, config=c), "<user world>")
    assert check_world(world, c) == scenario
    for name, model in world.models.items():
        if name.startswith("boulder_"):
            (shape,) = [s for link in model.links.values() for s in link.collisions]
            assert shape.geometry.size[0] == pytest.approx(1.2)
    rover = world.models["rover_blue"]
    drive = DiffDriveParams.from_plugin(rover.plugin("DiffDrive"))
    assert drive.linear.max_velocity == pytest.approx(0.3) and drive.linear.min_velocity == pytest.approx(-0.3)
    assert drive.angular.max_velocity == pytest.approx(math.radians(15))
    assert drive.linear.max_acceleration == pytest.approx(d.diff_drive.linear_acceleration_m_s2)
    period = PosePublisherParams.from_plugin(rover.plugin("PosePublisher"), "rover_blue").update_period_ns
    assert period == round(1e9 / d.pose_rate_hz)
    # a world written for another configuration is refused against this one
    with pytest.raises(ValueError, match="radius 1 m"):
        check_world(parse_world(world_sdf(scenario.__class__(scenario.rover, scenario.target,
                                                                scenario.boulders), config=SystemConfig()),
                                "<default world>"), c)
    # the ROS parameters of every node describe this very configuration
    params = graph_parameters("w.sdf", "straight_line", "log.txt", c)
    assert {config_of(p) for p in params.values()} == {c}


def test_a_non_default_configuration_runs_every_fidelity_without_collision(user_config: SystemConfig) -> None:
    c = user_config
    scenarios = sample_scenarios(np.random.default_rng(11), 300, c.env)
    few = sample_scenarios(np.random.default_rng(11), 3, c.env)
    for fidelity, batch_of in (("F0", scenarios), ("F1", scenarios), ("F2", few)):
        batch = rollout(fidelity, StraightLinePolicy(), batch_of, c)
        assert batch.counts()["collision"] == 0, fidelity
        assert batch.counts()["out_of_bounds"] == 0, fidelity
        assert batch.min_clearance_m.min() >= c.env.clearance_m, fidelity
        if fidelity != "F0":  # F1/F2 run to F1's limit of this configuration, not F0's 200 steps
            assert batch.steps.max() <= c.derived.f1_max_cycles
        if fidelity == "F2":
            assert int(np.sum(batch.extra["contacts"])) == 0
    # the ROS node's core decides with the same stack
    core = MotionCore(StraightLinePolicy(), scenarios[0].target, scenarios[0].boulders, c)
    x, y = scenarios[0].rover
    from marsnav.env.rules import nearest_obstacle

    distance, direction = nearest_obstacle(scenarios[0].rover, scenarios[0].boulders, c.env.boulder_radius_m)
    result = core.step(float(x), float(y), 0.0, float(distance), tuple(direction.tolist()))
    assert result.error is None
    assert abs(result.linear_m_s) <= 0.3 and abs(result.angular_rad_s) <= math.radians(15) + 1e-12


def test_world_and_verify_take_the_configuration_from_the_command_line(tmp_path: Path,
                                                                       user_config: SystemConfig) -> None:
    path = tmp_path / "user.yaml"
    path.write_text(USER_YAML)
    world = tmp_path / "user.sdf"
    done = _marsnav("world", "--seed", "3", "--out", str(world), "--config", str(path))
    assert done.returncode == 0, done.stderr
    assert check_world(parse_world(world.read_text(), str(world)), user_config).num_boulders == 6
    out = tmp_path / "campaign"
    done = _marsnav("verify", "--policies", "straight_line", "--fidelity", "F0", "F1", "--filter", "on",
                    "--episodes", "200", "--out", str(out), "--no-plots", "--no-progress", "--workers", "1",
                    "--config", str(path))
    assert done.returncode == 0, done.stderr
    summary = json.loads((out / "summary.json").read_text())
    assert SystemConfig.from_dict(summary["campaign"]["config"]) == user_config
    for row in summary["rows"]:
        assert row["counts"]["collision"] == 0
        radius = row["filter_config"]["guarded_radius_m"]
        expected = user_config.replace(**{"filter.mode": row["filter"]}).derived.guarded_radius_m
        assert radius == pytest.approx(expected)
