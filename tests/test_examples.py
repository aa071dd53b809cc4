"""The scripts of examples/ (docs/USAGE.md) run as a user runs them: ``python examples/X.py`` in a
directory of their own, outside the checkout, and do what docs/USAGE.md says they do."""

from __future__ import annotations

import importlib.util
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = ROOT / "examples"
DOCUMENTED = ("evaluate_my_sb3_policy.py", "my_filter_and_plant.py", "campaign_on_my_scenarios.py",
              "change_rover_speed.py")


def run_example(name: str, cwd: Path, *args: str) -> subprocess.CompletedProcess:
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    env.setdefault("MPLBACKEND", "Agg")
    done = subprocess.run([sys.executable, str(EXAMPLES / name), *args], cwd=cwd, env=env,
                          capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stdout[-3000:] + done.stderr[-3000:]
    return done


def test_every_example_is_documented_and_tested():
    assert sorted(p.name for p in EXAMPLES.glob("*.py")) == sorted(DOCUMENTED)
    usage = (ROOT / "docs" / "USAGE.md").read_text(encoding="utf-8")
    for name in DOCUMENTED:
        assert f"examples/{name}" in usage, name


@pytest.mark.skipif(importlib.util.find_spec("stable_baselines3") is None, reason="the export needs the train extra")
def test_evaluate_my_sb3_policy(tmp_path):
    done = run_example("evaluate_my_sb3_policy.py", tmp_path, "--out", "mine", "--episodes", "200")
    assert (tmp_path / "mine" / "ppo_cbf_f1.npz").is_file() and (tmp_path / "mine" / "ppo_cbf_f1.json").is_file()
    filtered = json.loads((tmp_path / "mine" / "evaluate_on.json").read_text())
    alone = json.loads((tmp_path / "mine" / "evaluate_none.json").read_text())
    assert filtered["episodes"] == alone["episodes"] == 200
    assert filtered["counts"]["collision"] == 0 and filtered["filter"]["mode"] == "deployment"
    assert alone["filter"]["mode"] == "none"
    assert "filter on  : success" in done.stdout and "filter none: success" in done.stdout


def test_my_filter_and_plant(tmp_path):
    done = run_example("my_filter_and_plant.py", tmp_path, "--episodes", "100")
    lines = dict(line.split(" + 10% slip: ") for line in done.stdout.strip().splitlines())
    counts = {name.strip(): eval(text, {}) for name, text in lines.items()}  # the printed dicts
    assert set(counts) == {"cbf", "cautious"}
    for result in counts.values():
        assert result["collision"] == 0 and result["reached_target"] + result["timeout"] + result["out_of_bounds"] == 100
    assert counts["cautious"]["mean_steps"] > counts["cbf"]["mean_steps"]  # the cap slows it down near boulders


def test_campaign_on_my_scenarios(tmp_path):
    done = run_example("campaign_on_my_scenarios.py", tmp_path, "--out", "mine", "--episodes", "100")
    summary = json.loads((tmp_path / "mine" / "campaign" / "summary.json").read_text())
    assert {row["policy"] for row in summary["rows"]} >= {"straight_line", "tangent"}
    assert all(row["episodes"] == 100 for row in summary["rows"])
    assert summary["campaign"]["config"]["env"]["num_boulders"] == 8  # the file's distribution ran
    listed = json.loads(done.stdout[done.stdout.rindex("\n{") + 1:])
    assert listed["events"] == ["reached_target"] * 3 and listed["reached"] == 3
    assert 0 < listed["wilson95"][0] < 1 == listed["wilson95"][1]


def test_change_rover_speed(tmp_path):
    run_example("change_rover_speed.py", tmp_path, "--out", "speed")
    speeds = {name: json.loads((tmp_path / "speed" / f"evaluate_{name}.json").read_text())
              for name in ("default", "slow", "fast")}
    assert speeds["default"]["config"]["env"]["speed_m_s"] == 0.5
    assert speeds["slow"]["config"]["env"]["speed_m_s"] == 0.3  # slower than trained: as given
    assert speeds["fast"]["config"]["env"]["speed_m_s"] == 0.5  # faster: capped at the training speed
    assert speeds["slow"]["mean_time_s"] > speeds["default"]["mean_time_s"]
    assert "<max_linear_velocity>0.3<" in (tmp_path / "speed" / "slow_world.sdf").read_text()
