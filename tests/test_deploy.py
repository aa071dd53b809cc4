"""``marsnav deploy``: one episode through the ROS graph and its deliverables; F3 against F2."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("rclpy")

from marsnav.cli import main  # noqa: E402
from marsnav.deploy.graph import build_workspace  # noqa: E402
from marsnav.deploy.orchestrator import (  # noqa: E402
    DEFAULT_POLICY,
    DEFAULT_WORLD,
    DeploymentResult,
    deployment_config,
    run_deployment,  # noqa: E402
)
from marsnav.deploy.parity import f3_vs_f2  # noqa: E402
from marsnav.deploy.policy import load_deployed_policy  # noqa: E402
from marsnav.system import SystemConfig  # noqa: E402
from marsnav.telemetry import read_log  # noqa: E402

pytestmark = pytest.mark.ros

DEPLOY_RUNS: dict[str, tuple[str, ...]] = {
    "kinematic": ("--world", "WORLD", "--policy", "POLICY", "--backend", "kinematic", "--no-video"),
    "missing_world": ("--world", "MISSING"),
    "missing_policy": ("--policy", "MISSING"),
    "bad_rtf": ("--free-running", "--rtf", "0"),
    "bad_latency": ("--command-latency-ms", "-5"),
    "parity": ("--parity", "100", "--policy", "POLICY"),
    "parity_free_running": ("--parity", "2", "--free-running", "--rtf", "10", "--command-latency-ms", "300",
                            "--policy", "POLICY"),
    "parity_disturbed": ("--parity", "3", "--config", "DISTURBED", "--policy", "POLICY"),
    "both_latencies": ("--config", "DISTURBED", "--command-latency-ms", "100"),
    "kinematic_friction": ("--config", "SLIPPERY", "--backend", "kinematic", "--no-video"),
    "world_without_friction": ("--config", "SLIPPERY", "--world", "WORLD", "--no-video"),
}
"""The ``marsnav deploy`` flags of every run here, besides ``--out`` and ``--workspace``;
docs/ROS.md lists them (tests/test_ros_package.py checks)."""


def deploy(run: str, out: Path, workspace: Path | None = None, **paths: str) -> int:
    """``marsnav deploy`` with the flags of ``DEPLOY_RUNS[run]``, its placeholders (``WORLD``,
    ``POLICY``, ``MISSING``) replaced; its exit status."""
    flags = [paths.get(flag, flag) for flag in DEPLOY_RUNS[run]]
    return main(["deploy", *flags, "--out", str(out), *(["--workspace", str(workspace)] if workspace else [])])


def deployment_policy() -> str:
    return str(DEFAULT_POLICY) if DEFAULT_POLICY.is_file() else "straight_line"


@pytest.fixture(scope="module")
def workspace(ros_workspace) -> Path:
    return ros_workspace


def test_workspace_is_reused_until_the_sources_change(workspace) -> None:
    install = workspace / "install"
    stamp = install / "marsnav_ros" / ".marsnav_source_stamp"
    before = stamp.stat().st_mtime_ns
    assert build_workspace(workspace) == install and stamp.stat().st_mtime_ns == before
    assert (install / "local_setup.sh").is_file()
    assert (install / "marsnav_ros" / "share" / "marsnav_ros" / "launch" / "sim.launch.py").is_file()


def test_deploy_command_writes_log_plots_and_summary(workspace, tmp_path) -> None:
    # The slim install (make test-jazzy) has neither: deploy would write no plots there.
    pytest.importorskip("matplotlib", reason="deploy's plots need Matplotlib (pip install '.[plots]'); the slim "
                                             "install has none")
    out = tmp_path / "run"
    code = deploy("kinematic", out, workspace, WORLD=str(DEFAULT_WORLD), POLICY=deployment_policy())
    summary = json.loads((out / "summary.json").read_text())
    assert code == 0 and summary["event"] == "reached_target"
    for name in ("rover_log.txt", "trajectory.png", "orientation.png", "obstacle_distance.png"):
        assert (out / name).stat().st_size > 0
    assert summary["log_rows"] == len(read_log(out / "rover_log.txt")) == summary["cycles"] + 1
    assert summary["filter"]["guarded_radius_m"] > 2.0 and summary["min_clearance_m"] >= 1.0
    # The policy's own configuration (from its metadata) ran the graph.
    own = deployment_config(deployment_policy())
    assert summary["config"] == own.to_dict()
    assert summary["filter"] == {"mode": own.filter.mode, "guarded_radius_m": own.derived.guarded_radius_m,
                                 "wall_margin_m": own.derived.wall_margin_m}
    assert set(summary["node_exit_codes"].values()) == {0}
    assert DeploymentResult.from_dict(summary).to_dict() == summary
    # `marsnav plot` redraws from the log alone (boulders from the world file).
    again = tmp_path / "again"
    assert main(["plot", str(out / "rover_log.txt"), "--world", str(DEFAULT_WORLD), "--out", str(again)]) == 0
    assert {p.name for p in again.iterdir()} == {"trajectory.png", "orientation.png", "obstacle_distance.png"}


def test_deploy_missing_inputs_name_the_path(tmp_path, capsys) -> None:
    missing = tmp_path / "no_world.sdf"
    assert deploy("missing_world", tmp_path / "o", MISSING=str(missing)) == 1
    assert f"world file not found: {missing}" in capsys.readouterr().err
    policy = tmp_path / "no_policy.npz"
    assert deploy("missing_policy", tmp_path / "o", MISSING=str(policy)) == 1
    assert f"policy weights {policy} do not exist" in capsys.readouterr().err


def test_deployment_config_is_the_policys_own_unless_overridden(tmp_path) -> None:
    if DEFAULT_POLICY.is_file():
        own = load_deployed_policy(str(DEFAULT_POLICY)).config  # from its metadata
        assert own is not None and deployment_config(DEFAULT_POLICY) == own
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
    assert summary.event == "reached_target" and summary.contacts == []
    assert DeploymentResult.read(tmp_path / "summary.json") == summary  # the frozen result, key for key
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


@pytest.mark.parametrize(("run", "words"), [
    ("bad_rtf", "--rtf must be > 0, got 0.0"),
    ("bad_latency", "--command-latency-ms must be >= 0, got -5.0"),
])
def test_bad_free_running_flags_are_usage_errors(tmp_path, capsys, run, words) -> None:
    assert deploy(run, tmp_path / "o") == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == [f"marsnav deploy: {words}"]
    assert not (tmp_path / "o").exists()


@pytest.mark.slow
def test_parity_free_running_command_writes_its_comparison(workspace, tmp_path) -> None:
    pytest.importorskip("mujoco", reason="the parity runs the physics backend (pip install '.[sim]')")
    code = deploy("parity_free_running", tmp_path, workspace, POLICY=deployment_policy())
    summary = json.loads((tmp_path / "parity_free_running.json").read_text())
    assert code == 0 and summary["same_events"] and summary["free_running_contacts"] == 0
    assert [r["command_latency_ms"] for r in summary["rows"]] == [0.0, 300.0]
    assert {"cycle_difference", "achieved_real_time_factor", "safety_stops"} <= set(summary)


@pytest.mark.slow
def test_parity_command_gives_the_events_of_f2_on_100_scenarios(workspace, tmp_path) -> None:
    """``marsnav deploy --parity 100`` (docs/deploy/parity.json is its output for the shipped policy)."""
    pytest.importorskip("mujoco", reason="the parity runs the physics backend (pip install '.[sim]')")
    code = deploy("parity", tmp_path, workspace, POLICY=deployment_policy())
    summary = json.loads((tmp_path / "parity.json").read_text())
    assert summary["episodes"] == summary["requested"] == 100 and summary["interrupted"] is None
    assert summary["same_events"], summary["event_mismatches"]
    assert summary["f3_contacts"] == 0 and summary["f3_faults"] == 0
    assert code == 0


DISTURBED_YAML = "disturbance: {pose_noise_m: 0.05, command_latency_s: 0.2, pose_dropout: 0.05}\n"
"""Issue 19's acceptance: pose noise, command latency and dropped poses, injected by the sim node."""


def config_file(tmp_path: Path, text: str) -> str:
    path = tmp_path / "config.yaml"
    path.write_text(text)
    return str(path)


@pytest.mark.parametrize(("run", "text", "words"), [
    ("both_latencies", DISTURBED_YAML,
     "--command-latency-ms (100 ms) and disturbance.command_latency_s (0.2 s) are both set: they are the one "
     "command latency at the sim; set only one"),
    ("kinematic_friction", "disturbance: {wheel_friction_scale: 0.5}\n",
     "disturbance.wheel_friction_scale is 0.5, but the kinematic backend (F1 kinematics) has no wheel friction; "
     "use the physics or dart backend, or leave it at 1"),
    ("world_without_friction", "disturbance: {wheel_friction_scale: 0.5}\n",
     f"refused world: {DEFAULT_WORLD}: disturbance.wheel_friction_scale is 0.5, but the world's wheel"),
])
def test_a_disturbance_the_sim_cannot_run_is_refused(tmp_path, capsys, run, text, words) -> None:
    """Refused in one line, exit 2, before anything is built: never run silently undisturbed."""
    assert deploy(run, tmp_path / "o", DISTURBED=config_file(tmp_path, text), SLIPPERY=config_file(tmp_path, text),
                  WORLD=str(DEFAULT_WORLD)) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith(f"marsnav deploy: {words}"), err
    assert not (tmp_path / "o" / "ros_ws").exists()


@pytest.mark.slow
def test_parity_with_disturbances_gives_the_events_of_f2(workspace, tmp_path) -> None:
    """``marsnav deploy --parity 3 --config FILE`` with pose noise, command latency and dropped
    poses: the sim node injects them with F2's draws, so F3 gives F2's events (and, lockstep, its
    cycles), with 0 contacts."""
    pytest.importorskip("mujoco", reason="the parity runs the physics backend (pip install '.[sim]')")
    code = deploy("parity_disturbed", tmp_path, workspace, DISTURBED=config_file(tmp_path, DISTURBED_YAML),
                  POLICY=deployment_policy())
    summary = json.loads((tmp_path / "parity.json").read_text())
    assert summary["config"]["disturbance"]["pose_noise_m"] == 0.05
    assert code == 0 and summary["episodes"] == 3 and summary["same_events"], summary["event_mismatches"]
    assert summary["f3_contacts"] == 0 and summary["f3_faults"] == 0
    assert summary["max_cycle_difference"] == 0
    for row in summary["rows"]:
        sim = json.loads((tmp_path / "episodes" / f"{row['scenario']:03d}" / "sim_result.json").read_text())
        measured, true = np.array(sim["measured"]), np.array(sim["trajectory"])
        assert 0.0 < np.hypot(*(measured[:, 1:3] - true[:, 1:3]).T).max()  # the controller was misled
        assert row["f3_final_pose"][:2] == pytest.approx(row["f2_final_position_m"], abs=1e-6)
