"""The heading-loop analysis (python-control) and the ``marsnav analyze`` command."""

from __future__ import annotations

import json
import math
from pathlib import Path

import control
import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from support import ASSIGNMENT_RULE
from support import controller as default_controller

from marsnav.analysis.heading_analysis import (
    analyze_heading,
    closed_loop,
    closed_loop_pole,
    plant,
    step_response,
    transfer_function_text,
)
from marsnav.cli import main
from marsnav.controllers import cycles_to_align


@given(st.floats(0.01, 3.0), st.sampled_from([0.5, 1.0, 2.0]))
def test_closed_loop_pole_is_one_minus_k_dt_and_stable_inside_0_2(gain, dt):
    poles = control.poles(closed_loop(gain, dt))
    assert poles.shape == (1,)
    assert poles[0] == pytest.approx(closed_loop_pole(gain, dt), abs=1e-12)
    assert (abs(poles[0]) < 1) == (0 < gain * dt < 2)


def test_the_default_gain_is_deadbeat():
    assert transfer_function_text(plant(1.0)) == "1 / (z - 1)"
    assert transfer_function_text(closed_loop(1.0, 1.0)) == "1 / z"
    linear = control.step_response(closed_loop(1.0, 1.0), T=np.arange(5.0))
    assert np.allclose(np.asarray(linear.outputs).ravel(), [0, 1, 1, 1, 1])


@pytest.mark.parametrize("turn_deg", [3.0, 9.5, 25.0, 90.0, -135.0, 179.0])
def test_saturated_step_is_a_ten_degree_ramp_then_the_remainder(turn_deg):
    controller = default_controller()
    response = step_response(controller, math.radians(turn_deg), cycles=22)
    steps = np.diff(np.degrees(response.heading_rad))
    assert np.all(np.abs(steps) <= 10.0 + 1e-9)
    assert np.all(np.abs(np.degrees(response.rate_rad_s)) <= 10.0 + 1e-9)
    assert response.cycles_to_align == int(cycles_to_align(
        math.radians(turn_deg), controller.max_turn_rate_rad_s, controller.align_tolerance_rad, controller.dt_s))
    assert abs(response.heading_rad[-1] - math.radians(turn_deg)) < controller.align_tolerance_rad


ASSIGNMENT_CONFIG = Path(__file__).resolve().parents[1] / "configs" / "assignment.yaml"


def test_analysis_numbers_come_from_the_model():
    result = analyze_heading(default_controller(**ASSIGNMENT_RULE), angle_step_deg=2.0)
    assert result["closed_loop_poles"] == [[0.0, 0.0]]
    assert result["closed_loop_dc_gain"] == pytest.approx(1.0)
    table = result["cycles_to_align"]
    assert table["simulated_equals_formula"] and table["max_cycles"] == 18
    by_turn = {s["turn_deg"]: s for s in result["step_responses"]}
    assert not by_turn[5.0]["saturated"] and by_turn[90.0]["saturated"]
    for turn, summary in by_turn.items():
        assert summary["cycles_to_align"] == math.ceil(turn / 10.0)
        assert summary["peak_rate_deg_s"] <= 10.0 + 1e-9


def test_analyze_heading_cli_writes_plots_and_json(tmp_path, capsys):
    assert main(["analyze", "heading", "--out", str(tmp_path)]) == 0
    data = json.loads((tmp_path / "heading.json").read_text())
    assert data["closed_loop"] == "1 / z" and "_responses" not in data
    for name in data["plots"]:
        png = (tmp_path / name).read_bytes()
        assert png[:8] == b"\x89PNG\r\n\x1a\n" and len(png) > 10_000
    assert "poles" in capsys.readouterr().out


def test_analyze_f1_cost_cli_without_filter(tmp_path):
    """Under the assignment's rule (drive along w* once within 1°) F1 follows F0's route."""
    assert main(["analyze", "f1-cost", "--filter", "none", "--episodes", "60", "--seed", "2",
                 "--out", str(tmp_path), "--config", str(ASSIGNMENT_CONFIG)]) == 0
    data = json.loads((tmp_path / "f1_cost.json").read_text())
    assert data["f0"]["episodes"] == data["f1"]["episodes"] == 60
    assert data["f0"]["counts"] == data["f1"]["counts"], "without a filter F1 drives F0's route"
    assert data["paired"]["mean_extra_time_s"] == pytest.approx(data["paired"]["mean_turn_cycles"])
    assert data["paired"]["mean_extra_time_s"] > 0


def test_analyze_rejects_bad_arguments(tmp_path, capsys):
    assert main(["analyze", "f1-cost", "--episodes", "0", "--out", str(tmp_path)]) == 2
    assert "--episodes" in capsys.readouterr().err
