"""The rover TXT log and the deliverable plots (no ROS needed)."""

from __future__ import annotations

import dataclasses
import json
import math
import subprocess
import sys

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from marsnav.cli import main
from marsnav.deploy.plot_cli import scenario_for
from marsnav.env import EnvConfig, Scenario
from marsnav.system import SystemConfig
from marsnav.telemetry import COLUMNS, RoverLogWriter, StepRecord, plot_all, read_log

EXPECTED_COLUMNS = (
    "time_s", "x_m", "y_m", "yaw_rad", "policy_dx", "policy_dy", "filtered_vx_m_s",
    "filtered_vy_m_s", "obstacle_dx", "obstacle_dy", "obstacle_distance_m", "target_distance_m",
    "linear_m_s", "angular_rad_s", "filter_active", "stale",
)


def record(i: float, **changes: float) -> StepRecord:
    base = dict(zip(EXPECTED_COLUMNS, [float(i), 2 + 0.5 * i, 3.0, 0.1 * i, 1.0, 0.0, 0.5, 0.0,
                                       0.0, 1.0, 4.0 - 0.1 * i, 10.0, 0.5, 0.0, 0.0]))
    base.update(changes)
    return StepRecord(**base)


def test_columns_are_the_contract() -> None:
    assert COLUMNS == EXPECTED_COLUMNS
    assert all(f.type in (float, "float") for f in dataclasses.fields(StepRecord))


def test_record_of_a_cycle_is_what_the_cycle_saw_and_decided() -> None:
    r = StepRecord.of_cycle(3.0, np.array([5.0, 6.0]), 0.25, np.array([0.6, 0.8]), np.array([0.3, 0.2]),
                            np.array([1.0, 0.0]), 2.5, np.array([8.0, 10.0]), 0.4, -0.1, True)
    assert (r.time_s, r.x_m, r.y_m, r.yaw_rad) == (3.0, 5.0, 6.0, 0.25)
    assert (r.policy_dx, r.policy_dy, r.filtered_vx_m_s, r.filtered_vy_m_s) == (0.6, 0.8, 0.3, 0.2)
    assert (r.obstacle_dx, r.obstacle_dy, r.obstacle_distance_m) == (1.0, 0.0, 2.5)
    assert r.target_distance_m == 5.0  # from (5, 6) to (8, 10)
    assert (r.linear_m_s, r.angular_rad_s, r.filter_active) == (0.4, -0.1, 1.0)
    assert all(type(getattr(r, name)) is float for name in COLUMNS)


def test_header_names_columns_with_units(tmp_path) -> None:
    path = tmp_path / "log.txt"
    with RoverLogWriter(path):
        pass
    header = [line for line in path.read_text().splitlines() if line.startswith("#")]
    text = "\n".join(header)
    for name in COLUMNS:
        assert name in text
    assert "m/s" in text and "rad/s" in text and "rad" in text
    assert read_log(path) == []


def test_each_line_is_flushed_before_close(tmp_path) -> None:
    path = tmp_path / "log.txt"
    writer = RoverLogWriter(path)
    writer.write(record(0))
    writer.write(record(1))
    # Read through a separate handle while the writer is still open (a killed node's log).
    assert read_log(path) == [record(0), record(1)]
    writer.close()
    with pytest.raises(ValueError, match="closed"):
        writer.write(record(2))


def test_log_survives_a_killed_writer_process(tmp_path) -> None:
    path = tmp_path / "log.txt"
    code = (
        "import os, sys\n"
        "from marsnav.telemetry import RoverLogWriter, StepRecord\n"
        f"w = RoverLogWriter({str(path)!r})\n"
        "for i in range(3): w.write(StepRecord(*([float(i)] * 15)))\n"
        "os._exit(9)\n"  # no close, no atexit, no buffer flush at exit
    )
    subprocess.run([sys.executable, "-c", code], check=False, timeout=60)
    assert [r.time_s for r in read_log(path)] == [0.0, 1.0, 2.0]


finite = st.floats(allow_nan=False, allow_infinity=False, width=64)


@given(st.lists(st.tuples(*[finite] * len(EXPECTED_COLUMNS)), max_size=5))
def test_round_trip_is_exact(tmp_path_factory, rows) -> None:
    path = tmp_path_factory.mktemp("rt") / "log.txt"
    records = [StepRecord(*row) for row in rows]
    with RoverLogWriter(path) as writer:
        for r in records:
            writer.write(r)
    assert read_log(path) == records


def test_nan_is_recorded_not_rejected(tmp_path) -> None:
    path = tmp_path / "log.txt"
    with RoverLogWriter(path) as writer:
        writer.write(record(0, x_m=math.nan))
    (back,) = read_log(path)
    assert math.isnan(back.x_m)


def test_bad_row_names_file_and_line(tmp_path) -> None:
    path = tmp_path / "log.txt"
    with RoverLogWriter(path) as writer:
        writer.write(record(0))
    with open(path, "a") as handle:
        handle.write(" ".join(["1"] * 14 + ["oops"]) + "\n")
    lines = path.read_text().splitlines()
    with pytest.raises(ValueError, match=rf"{path.name}:{len(lines)}: column filter_active .*oops"):
        read_log(path)


def test_short_row_names_file_and_line(tmp_path) -> None:
    path = tmp_path / "log.txt"
    path.write_text("# header\n1 2 3\n")
    with pytest.raises(ValueError, match=r"log.txt:2: expected 16 columns"):
        read_log(path)


def test_a_log_without_the_stale_column_reads_back_unflagged(tmp_path) -> None:
    path = tmp_path / "old.txt"
    path.write_text("# a log of 15 columns\n" + " ".join(["1.5"] * 15) + "\n")
    (row,) = read_log(path)
    assert row == StepRecord(*([1.5] * 15)) and row.stale == 0.0


def test_a_stale_cycle_is_a_flagged_row_and_the_plots_draw_it(tmp_path) -> None:
    """A cycle without fresh input is a row (last known pose, no decision, no command), not a gap."""
    stale = StepRecord.of_stale(4.0, np.array([5.0, 6.0]), 0.25, np.array([1.0, 0.0]), 2.5, np.array([8.0, 10.0]))
    assert (stale.stale, stale.linear_m_s, stale.angular_rad_s, stale.filter_active) == (1.0, 0.0, 0.0, 0.0)
    assert (stale.x_m, stale.y_m, stale.yaw_rad, stale.obstacle_distance_m) == (5.0, 6.0, 0.25, 2.5)
    assert math.isnan(stale.policy_dx) and math.isnan(stale.filtered_vx_m_s)
    path = tmp_path / "log.txt"
    with RoverLogWriter(path) as writer:
        for i in range(4):
            writer.write(record(i))
        writer.write(stale)
        writer.note("a line between rows")
        writer.write(record(5))
    rows = read_log(path)
    assert [r.stale for r in rows] == [0.0] * 4 + [1.0, 0.0]
    paths = plot_all(path, None, tmp_path / "plots", EnvConfig())
    assert all(p.stat().st_size > 0 for p in paths.values())


def test_missing_log_names_path(tmp_path) -> None:
    with pytest.raises(FileNotFoundError, match="nope.txt"):
        read_log(tmp_path / "nope.txt")


def _episode_log(path) -> None:
    with RoverLogWriter(path) as writer:
        for i in range(30):
            # A heading crossing ±180° exercises the unwrap in the orientation plot.
            writer.write(record(i, yaw_rad=float(np.angle(np.exp(1j * (3.0 + 0.05 * i))))))


def test_plot_all_writes_the_three_pngs(tmp_path) -> None:
    log = tmp_path / "log.txt"
    _episode_log(log)
    scenario = Scenario([2, 3], [20, 20], [[10, 10], [5, 18]])
    paths = plot_all(log, scenario, tmp_path / "plots", EnvConfig(), guarded_radius_m=2.6)
    assert sorted(p.name for p in paths.values()) == ["obstacle_distance.png", "orientation.png",
                                                      "trajectory.png"]
    for p in paths.values():
        assert p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and p.stat().st_size > 5000


def test_plot_all_rejects_an_empty_log(tmp_path) -> None:
    log = tmp_path / "log.txt"
    with RoverLogWriter(log):
        pass
    with pytest.raises(ValueError, match="no data rows"):
        plot_all(log, None, tmp_path, EnvConfig())


def test_plot_command_redraws_from_log_and_summary(tmp_path) -> None:
    log = tmp_path / "rover_log.txt"
    _episode_log(log)
    scenario = Scenario([2, 3], [20, 20], [[10, 10], [5, 18]])
    (tmp_path / "summary.json").write_text(json.dumps({"scenario": scenario.to_dict()}))
    out = tmp_path / "again"
    assert main(["plot", str(log), "--out", str(out)]) == 0
    assert {p.name for p in out.iterdir()} == {"trajectory.png", "orientation.png",
                                               "obstacle_distance.png"}


def test_plot_command_uses_the_configuration_the_episode_ran_with(tmp_path) -> None:
    log = tmp_path / "rover_log.txt"
    _episode_log(log)
    scenario = Scenario([2, 3], [20, 20], [[10, 10], [5, 18]])
    ran = SystemConfig().replace(**{"filter.mode": "assignment", "env.boulder_radius_m": 1.5})
    (tmp_path / "summary.json").write_text(json.dumps({"scenario": scenario.to_dict(), "config": ran.to_dict()}))
    assert scenario_for(log, None, None) == (scenario, ran)
    other = tmp_path / "other.yaml"
    other.write_text("filter: {mode: none}\n")
    assert scenario_for(log, None, other) == (scenario, SystemConfig().replace(**{"filter.mode": "none"}))
    (tmp_path / "summary.json").unlink()
    assert scenario_for(log, None, None) == (None, SystemConfig())
