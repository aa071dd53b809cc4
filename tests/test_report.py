"""``marsnav report``: the report is built from files, and says what is missing."""

from __future__ import annotations

import json

import numpy as np

from marsnav.cli import main
from marsnav.deploy.params import TOPICS
from marsnav.report import build_report, ros_graph_mermaid
from marsnav.system import SystemConfig

DEPLOYMENT = SystemConfig()


def test_mermaid_graph_has_every_node_and_topic() -> None:
    text = ros_graph_mermaid()
    assert text.startswith("```mermaid") and text.endswith("```")
    for topic in TOPICS.values():
        assert topic in text
    for node in ("sim", "obstacle_detector", "motion_command"):
        assert node in text


def write_inputs(tmp_path, success_rate: float, speedup: float, deployed: SystemConfig = DEPLOYMENT):
    """A policy trained without a filter, its evaluation, an F3-F2 parity run and a deployment
    with the configuration ``deployed``, as the commands write them."""
    trained = SystemConfig().replace(**{"filter.mode": "none"})
    models, results, deploy = tmp_path / "models", tmp_path / "results", tmp_path / "deploy_run"
    models.mkdir(parents=True)
    (models / "ppo_x.npz").write_bytes(b"")
    (models / "ppo_x.json").write_text(json.dumps({
        "algorithm": "PPO (stable-baselines3 2.x)",
        "architecture": {"input_dim": 7, "hidden": [64, 64], "activation": "tanh", "output_dim": 2},
        "observation": {"names": ["x", "y", "xT", "yT", "d", "dx", "dy"]},
        "reward": {"progress": 1.0, "collision_penalty": 50.0},
        "config": trained.to_dict(),
        "training": {"total_timesteps": 123456, "seed": 7, "settings": {"learning_rate": 0.0003}},
    }))
    (models / "ppo_x.eval.json").write_text(json.dumps({"evaluations": {
        "F0_filter_off": {"episodes": 1000, "success_rate": success_rate, "command": "marsnav evaluate"}}}))
    (results / "f3").mkdir(parents=True)
    (results / "f3" / "parity.json").write_text(json.dumps({
        "episodes": 20, "seed": 0, "policy": "models/ppo_x.npz", "config": deployed.to_dict(),
        "same_events": True, "event_mismatches": [], "f3_events": {"reached_target": 20},
        "f2_events": {"reached_target": 20}, "f3_contacts": 0, "f2_contacts": 0,
        "max_cycle_difference": 0, "f3_speedup_vs_real_time": {"median": speedup, "min": 1.0, "max": 99.0}}))
    deploy.mkdir()
    for name in ("trajectory.png", "orientation.png", "obstacle_distance.png", "rover.mp4", "rover_log.txt"):
        (deploy / name).write_bytes(np.random.default_rng(0).bytes(16))
    (deploy / "summary.json").write_text(json.dumps({
        "event": "reached_target", "cycles": 61, "sim_time_s": 61.0, "episode_wall_time_s": 1.5,
        "speedup_vs_real_time": 40.7, "contacts": [], "min_clearance_m": 1.72, "filter_active_cycles": 20,
        "filter": {"mode": deployed.filter.mode, "guarded_radius_m": deployed.derived.guarded_radius_m,
                   "wall_margin_m": deployed.derived.wall_margin_m},
        "config": deployed.to_dict(), "fidelity": "F3", "world": "sdf/w.sdf", "policy": "models/ppo_x.npz"}))
    return models, results, deploy


def test_report_numbers_come_from_the_files(tmp_path) -> None:
    out = tmp_path / "docs" / "REPORT.md"
    models, results, deploy = write_inputs(tmp_path, success_rate=0.9731, speedup=47.25)
    text = build_report(out, models, results, deploy).read_text()
    assert "0.9731" in text and "47.2×" in text and "123456" in text and "MLP 7 → [64, 64] → 2" in text
    radius = f"{SystemConfig().derived.guarded_radius_m:.3f}"
    assert "61" in text and radius in text and "```mermaid" in text
    assert "| safety filter in training | none |" in text
    assert f"filter `deployment (R = {radius} m)`" in text  # the parity run's configuration
    assert "![trajectory](deploy/trajectory.png)" in text
    assert (tmp_path / "docs" / "deploy" / "rover.mp4").exists()
    # Change the files, and the report changes with them.
    models, results, deploy = write_inputs(tmp_path / "again", success_rate=0.5, speedup=12.0,
                                           deployed=SystemConfig().replace(**{"filter.mode": "assignment"}))
    text = build_report(out, models, results, deploy).read_text()
    assert "0.9731" not in text and "0.5" in text and "12.0×" in text
    assert radius not in text and "filter `assignment (R = 2.000 m)`" in text


def test_report_says_what_is_missing(tmp_path) -> None:
    text = build_report(tmp_path / "docs" / "REPORT.md", tmp_path / "none", tmp_path / "none", None).read_text()
    assert "No exported policy metadata" in text and "No campaign results" in text and "No deployment yet" in text


def test_report_command(tmp_path) -> None:
    models, results, deploy = write_inputs(tmp_path, success_rate=0.8, speedup=33.0)
    out = tmp_path / "docs" / "REPORT.md"
    assert main(["report", "--out", str(out), "--models", str(models), "--results", str(results),
                 "--deploy", str(deploy)]) == 0
    assert "33.0×" in out.read_text()
    assert main(["report", "--out", str(out), "--deploy", str(tmp_path / "nope")]) == 1


def test_the_report_gathers_every_sweep_into_one_envelope_table(tmp_path) -> None:
    """Section 3: one row per swept disturbance and campaign row, read from its
    ``envelope.json``; the sweep's per-magnitude campaigns are not listed again as campaigns."""
    results = tmp_path / "results"
    sweep = results / "envelope" / "sweep_pose_bias_m"
    point = sweep / "pose_bias_m=0.1"
    point.mkdir(parents=True)
    (point / "summary.json").write_text(json.dumps({"rows": [], "campaign": {}}))

    def at(value: float, breaches: int, success: float) -> dict:
        return {"value": value, "episodes": 500, "footprint_breaches": breaches,
                "footprint_breach_cp95_upper": 0.0123 if breaches else 0.006, "success_rate": success}

    (sweep / "envelope.json").write_text(json.dumps({
        "disturbance": "pose_bias_m", "episodes": 500,
        "rows": [{"label": "tangent + CBF", "fidelity": "F1", "budget": 0.05, "first_breach": 0.1,
                  "points": [at(0.0, 0, 1.0), at(0.05, 0, 0.998), at(0.1, 4, 0.9731)]}]}))
    text = build_report(tmp_path / "docs" / "REPORT.md", tmp_path / "none", results, None).read_text()
    section = text[text.index("## 3. Under the deployment's errors"):text.index("## 4. The ROS graph")]
    assert ("| `pose_bias_m` | tangent + CBF (F1) | 0 0.05 0.1 | 500 | 0.05 m | 0.05 | 0.1 | 4 (1.23e-02) | "
            "97.31 % |") in section
    assert "pose_bias_m=0.1" not in text  # the point's campaign is the envelope's, not a section of its own
