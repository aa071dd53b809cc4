"""F2 closed loop: ``rollout("F2", ...)`` against F1 on the same scenarios, and the
``marsnav sim`` episode with its log, plots and video."""

from __future__ import annotations

import json

import numpy as np
import pytest
from support import ASSIGNMENT, DEFAULT, config

from marsnav.cli import main
from marsnav.compose import rollout
from marsnav.compose.episode import EpisodeSummary, run_episode
from marsnav.controllers import StraightLinePolicy
from marsnav.env.rules import Event
from marsnav.env.scenario import Scenario, ScenarioBatch, sample_scenarios
from marsnav.sdf import write_world
from marsnav.telemetry.log import read_log

# Short episodes (the placement rules would make them ~30+ cycles): target 5 m ahead-left.
FREE = Scenario([5.0, 5.0], [9.0, 8.0], [[20.0, 20.0], [20.0, 5.0]])
BLOCKED = Scenario([5.0, 12.5], [15.0, 12.5], [[10.0, 12.5], [22.0, 22.0]])
NO_FILTER = config(**{"filter.mode": "none"})
# F1/F2's time limit is derived from env.max_steps (3 cycles per step + 18 for the first turn):
# 7 steps give 39 cycles, 34 give 120 (the limits these tests used to set directly).
NO_FILTER_39_CYCLES = NO_FILTER.replace(**{"env.max_steps": 7})
DEPLOYMENT_120_CYCLES = DEFAULT.replace(**{"env.max_steps": 34})


def test_f2_reaches_a_free_target_like_f1():
    batch = ScenarioBatch.stack([FREE])
    f2 = rollout("F2", StraightLinePolicy(), batch, NO_FILTER, record_trajectories=True)
    f1 = rollout("F1", StraightLinePolicy(), batch, NO_FILTER)
    assert f2.event.tolist() == [Event.REACHED_TARGET]
    assert f1.event.tolist() == [Event.REACHED_TARGET]
    assert abs(int(f2.steps[0]) - int(f1.steps[0])) <= 2
    assert f2.extra["contacts"].tolist() == [0]
    traj = f2.trajectories[0]
    assert traj.shape == (f2.steps[0] + 1, 2)
    assert np.max(np.abs(traj[-1] - FREE.target)) <= 1.0
    assert f2.path_length_m[0] == pytest.approx(np.hypot(*(traj[-1] - traj[0])), rel=0.05)


def test_f2_without_filter_drives_into_the_boulder_and_touches_it():
    batch = ScenarioBatch.stack([BLOCKED])
    assert NO_FILTER_39_CYCLES.derived.f1_max_cycles == 39
    f2 = rollout("F2", StraightLinePolicy(), batch, NO_FILTER_39_CYCLES)
    assert f2.extra["contacts"][0] >= 1
    assert f2.extra["contact_time_s"][0] > 1.0
    assert f2.event[0] in (Event.COLLISION, Event.TIMEOUT)
    assert f2.extra["contact_events"][0][0].boulder == "boulder_0"


def test_f2_with_the_deployment_filter_goes_around_without_contact():
    batch = ScenarioBatch.stack([BLOCKED])
    assert DEPLOYMENT_120_CYCLES.derived.f1_max_cycles == 120
    f2 = rollout("F2", StraightLinePolicy(), batch, DEPLOYMENT_120_CYCLES)
    assert f2.extra["contacts"].tolist() == [0]
    assert f2.interventions[0] > 0
    assert f2.min_clearance_m[0] > DEFAULT.derived.guarded_radius_m - 1.0 - 0.05


def test_run_episode_writes_log_plots_video_and_summary(tmp_path):
    world = write_world(tmp_path / "free.sdf", FREE)
    summary = run_episode(world, StraightLinePolicy(), tmp_path / "out", ASSIGNMENT,
                          fps=5, size=(96, 64))
    assert summary.event == "reached_target"
    assert summary.contacts == 0 and summary.footprint_breach is False
    assert summary.min_footprint_clearance_m > 0  # the chassis polygon along the physics trace
    files = summary.files
    for key in ("log", "video", "trajectory", "orientation", "obstacle_distance"):
        assert (tmp_path / "out" / files[key].split("/")[-1]).is_file(), key
    records = read_log(files["log"])
    assert len(records) == summary.cycles + 1  # one per cycle plus the final stop
    assert records[0].time_s == 0.0 and records[1].time_s == 1.0
    assert (records[0].x_m, records[0].y_m) == (5.0, 5.0)
    assert records[-1].linear_m_s == 0.0 and records[-1].angular_rad_s == 0.0
    assert json.loads((tmp_path / "out" / "summary.json").read_text())["cycles"] == summary.cycles
    # the summary is a typed result written from its one to_dict: the file reads back as itself
    written = json.loads((tmp_path / "out" / "summary.json").read_text())
    assert EpisodeSummary.from_dict(written) == summary and summary.to_dict() == written
    assert "filter" not in written  # only `marsnav sim` records its filter


def test_sim_command_runs_an_episode(tmp_path, capsys):
    world = write_world(tmp_path / "free.sdf", FREE)
    out = tmp_path / "run"
    assert main(["sim", "--world", str(world), "--policy", "straight", "--out", str(out), "--no-video"]) == 0
    printed = json.loads(capsys.readouterr().out)
    assert printed["event"] == "reached_target"
    # No --config and no --filter: the straight line runs with the default configuration's filter.
    assert json.loads((out / "summary.json").read_text())["config"] == DEFAULT.to_dict()
    assert (out / "rover_log.txt").is_file() and (out / "trajectory.png").is_file()
    assert not (out / "episode.mp4").exists()


def test_sim_command_names_a_missing_policy(tmp_path, capsys):
    world = write_world(tmp_path / "free.sdf", FREE)
    code = main(["sim", "--world", str(world), "--policy", str(tmp_path / "none.npz"), "--out", str(tmp_path)])
    assert code == 1
    assert "none" in capsys.readouterr().err


@pytest.mark.slow
def test_shipped_world_episode_with_video(tmp_path):
    """The demo's episode: straight line + deployment filter on the shipped world, full video."""
    from marsnav.sdf.world import SHIPPED_WORLD

    summary = run_episode(SHIPPED_WORLD, StraightLinePolicy(), tmp_path, DEFAULT)
    assert summary.event == "reached_target"
    assert summary.contacts == 0
    assert summary.filter_interventions > 0
    # Speed is measured by `python -m marsnav.benchmarks.physics`, not asserted here (DESIGN.md §9).


@pytest.mark.slow
def test_f2_mini_campaign_straight_line_with_deployment_filter():
    scenarios = sample_scenarios(np.random.default_rng(2026), 10)
    f2 = rollout("F2", StraightLinePolicy(), scenarios, DEFAULT)
    f1 = rollout("F1", StraightLinePolicy(), scenarios, DEFAULT)
    assert f2.extra["contacts"].sum() == 0
    assert np.sum(f2.event == Event.COLLISION) == 0
    assert np.sum(f2.event == Event.REACHED_TARGET) >= np.sum(f1.event == Event.REACHED_TARGET) - 1
