"""``marsnav deploy``: one episode through the ROS graph and its deliverables; F3 against F2."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

pytest.importorskip("rclpy")

from marsnav.cli import main  # noqa: E402
from marsnav.deploy import run_deployment  # noqa: E402
from marsnav.deploy.graph import build_workspace  # noqa: E402
from marsnav.deploy.orchestrator import DEFAULT_POLICY, DEFAULT_WORLD, deployment_config  # noqa: E402
from marsnav.deploy.parity import f3_vs_f2  # noqa: E402
from marsnav.system import SystemConfig  # noqa: E402
from marsnav.telemetry import read_log  # noqa: E402

pytestmark = pytest.mark.ros


def deployment_policy() -> str:
    return str(DEFAULT_POLICY) if DEFAULT_POLICY.is_file() else "straight_line"


@pytest.fixture(scope="module")
def workspace(tmp_path_factory) -> Path:
    ws = tmp_path_factory.mktemp("deploy_ws")
    build_workspace(ws)
    return ws


def test_workspace_is_reused_until_the_sources_change(workspace) -> None:
    install = workspace / "install"
    stamp = install / "marsnav_ros" / ".marsnav_source_stamp"
    before = stamp.stat().st_mtime_ns
    assert build_workspace(workspace) == install and stamp.stat().st_mtime_ns == before
    assert (install / "local_setup.sh").is_file()
    assert (install / "marsnav_ros" / "share" / "marsnav_ros" / "launch" / "sim.launch.py").is_file()


def test_deploy_command_writes_log_plots_and_summary(workspace, tmp_path) -> None:
    out = tmp_path / "run"
    code = main(["deploy", "--world", str(DEFAULT_WORLD), "--policy", deployment_policy(), "--out", str(out),
                 "--backend", "kinematic", "--no-video", "--workspace", str(workspace)])
    summary = json.loads((out / "summary.json").read_text())
    assert code == 0 and summary["event"] == "reached_target"
    for name in ("rover_log.txt", "trajectory.png", "orientation.png", "obstacle_distance.png"):
        assert (out / name).stat().st_size > 0
    assert summary["log_rows"] == len(read_log(out / "rover_log.txt")) == summary["cycles"] + 1
    assert summary["filter"]["guarded_radius_m"] > 2.0 and summary["min_clearance_m"] >= 1.0
    # The policy's own configuration (the shipped ppo_cbf: SystemConfig()) ran the graph.
    assert summary["config"] == SystemConfig().to_dict()
    assert summary["filter"] == {"mode": "deployment", "guarded_radius_m": SystemConfig().derived.guarded_radius_m,
                                 "wall_margin_m": SystemConfig().derived.wall_margin_m}
    assert set(summary["node_exit_codes"].values()) == {0}
    # `marsnav plot` redraws from the log alone (boulders from the world file).
    again = tmp_path / "again"
    assert main(["plot", str(out / "rover_log.txt"), "--world", str(DEFAULT_WORLD), "--out", str(again)]) == 0
    assert {p.name for p in again.iterdir()} == {"trajectory.png", "orientation.png", "obstacle_distance.png"}


def test_deploy_missing_inputs_name_the_path(tmp_path, capsys) -> None:
    missing = tmp_path / "no_world.sdf"
    assert main(["deploy", "--world", str(missing), "--out", str(tmp_path / "o")]) == 1
    assert f"world file not found: {missing}" in capsys.readouterr().err
    policy = tmp_path / "no_policy.npz"
    assert main(["deploy", "--policy", str(policy), "--out", str(tmp_path / "o")]) == 1
    assert f"policy weights {policy} do not exist" in capsys.readouterr().err


def test_deployment_config_is_the_policys_own_unless_overridden(tmp_path) -> None:
    if DEFAULT_POLICY.is_file():
        assert deployment_config(DEFAULT_POLICY) == SystemConfig()  # ppo_cbf's metadata
    assert deployment_config("straight_line") == SystemConfig()
    assert deployment_config("straight_line", filter_mode="assignment").filter.mode == "assignment"
    file = tmp_path / "c.yaml"
    file.write_text("filter: {mode: none}\nrover: {align_tolerance_deg: 5}\n")
    chosen = deployment_config("straight_line", file)
    assert chosen == SystemConfig().replace(**{"filter.mode": "none", "rover.align_tolerance_deg": 5.0})
    assert deployment_config("straight_line", file, "deployment").filter.mode == "deployment"


@pytest.mark.slow
def test_run_deployment_writes_every_deliverable(workspace, tmp_path) -> None:
    summary = run_deployment(DEFAULT_WORLD, deployment_policy(), tmp_path, workspace=workspace)
    assert summary["event"] == "reached_target" and summary["contacts"] == []
    for name in ("rover_log.txt", "trajectory.png", "orientation.png", "obstacle_distance.png",
                 "rover.mp4", "summary.json"):
        assert (tmp_path / name).stat().st_size > 0, name
    assert (tmp_path / "rover.mp4").read_bytes()[4:8] == b"ftyp"


@pytest.mark.slow
def test_f3_gives_the_events_of_f2_on_20_scenarios(workspace, tmp_path) -> None:
    policy = deployment_policy()
    summary = f3_vs_f2(tmp_path, deployment_config(policy), n=20, seed=0, policy=policy, workspace=workspace)
    assert summary["same_events"], summary["event_mismatches"]
    assert summary["f3_contacts"] == 0
    assert summary["f3_speedup_vs_real_time"]["median"] >= 30.0
