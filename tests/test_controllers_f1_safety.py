"""F1 with the safety filter: the straight-line baseline on seeded campaigns.

Findings these tests pin down (seed 0, 10,000 scenarios):

* With the assignment's filter (``filter.mode: assignment``, the env's 2 m rule) F1 is *not*
  collision-free: the rover drives along a heading up to 1° off ``w*``, so a sample may land up to
  ``v·Δt·2·sin(0.5°) ≈ 8.7 mm`` inside the guarded disk or past a wall (measured: 13 collisions
  and 1 out_of_bounds, at most 0.14 mm deep). The test checks that every violation stays within
  that bound, not that violations exist.
* With the margin for the heading error only (deployment filter with ``filter.footprint_m = 1``
  and ``filter.pose_error_m = 0``, guarded radius 2.024 m) and with the full deployment filter
  (``SystemConfig()``) there are 0 collisions and 0 out_of_bounds. A deadlock in front of a
  boulder is a timeout, not a collision: the success rate is reported and only checked against
  a sanity floor.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from support import ASSIGNMENT_EXECUTION

from marsnav.analysis.fidelity_cost import summarize
from marsnav.compose import rollout
from marsnav.controllers import StraightLinePolicy
from marsnav.env import DEFAULT_CONFIG, sample_scenarios
from marsnav.env.rules import Event

SEED = 0
HEADING_ERROR_BOUND_M = DEFAULT_CONFIG.step_length_m * 2 * math.sin(math.radians(1.0) / 2)
"""Largest distance between where ``w*`` would put the rover and where a drive along a heading
within 1° of it does, in one step (chord of a 1° arc of radius 0.5 m)."""

CONFIGS = {
    "cbf": ASSIGNMENT_EXECUTION.replace(**{"filter.mode": "assignment"}),
    "heading-margin": ASSIGNMENT_EXECUTION.replace(**{"filter.footprint_m": DEFAULT_CONFIG.clearance_m,
                                                      "filter.pose_error_m": 0.0}),
    "deployment": ASSIGNMENT_EXECUTION,
}
"""The filters under test, all with the assignment's execution rule (1°, 10°/s)."""


def _campaign(kind: str, episodes: int, record_property):
    scenarios = sample_scenarios(np.random.default_rng(SEED), episodes)
    result = rollout("F1", StraightLinePolicy(), scenarios, CONFIGS[kind])
    summary = summarize(result)
    record_property(f"f1_{kind}_{episodes}", summary)
    print(f"F1 straight line + {kind} filter, {episodes} episodes: {summary}")
    return result, summary


def test_the_filters_under_test_are_the_ones_described():
    assert CONFIGS["cbf"].derived.guarded_radius_m == DEFAULT_CONFIG.guarded_radius_m
    assert CONFIGS["heading-margin"].derived.guarded_radius_m == pytest.approx(2.024, abs=5e-4)
    for kind in CONFIGS:
        assert CONFIGS[kind].rover.execution == "assignment"
        assert CONFIGS[kind].derived.align_tolerance_rad == pytest.approx(math.radians(1.0))


@pytest.mark.parametrize("episodes", [10_000, pytest.param(100_000, marks=pytest.mark.slow)])
@pytest.mark.parametrize("kind", ["heading-margin", "deployment"])
def test_f1_with_the_margin_for_heading_error_is_collision_free(kind, episodes, record_property):
    result, summary = _campaign(kind, episodes, record_property)
    assert summary["counts"]["collision"] == 0, summary
    assert summary["counts"]["out_of_bounds"] == 0, summary
    assert np.all(result.min_clearance_m >= DEFAULT_CONFIG.clearance_m)
    assert summary["success_rate"] > 0.99, summary
    # The turning budget behind derived.f1_max_cycles: the first turn plus two per drive cycle,
    # for every episode that makes progress. A deadlock may chatter instead: w* of a few mm/s
    # that flips direction each cycle costs a 180° turn per flip (seed 0, episode 63964 of
    # 100,000 with the deployment filter: wedged between the wall and a guarded disk that closes
    # the gap, 467 turning cycles); it ends in a timeout either way.
    turn_budget = math.ceil(180 / 10) + 2 * result.extra["drive_cycles"]
    progressing = result.event != Event.TIMEOUT
    assert np.all(result.extra["turn_cycles"][progressing] <= turn_budget[progressing])
    assert summary["counts"]["timeout"] == int(np.sum(result.steps == ASSIGNMENT_EXECUTION.derived.f1_max_cycles))


@pytest.mark.parametrize("episodes", [10_000, pytest.param(100_000, marks=pytest.mark.slow)])
def test_f1_plain_cbf_violations_stay_within_the_heading_error_bound(episodes, record_property):
    result, summary = _campaign("cbf", episodes, record_property)
    depth = DEFAULT_CONFIG.clearance_m - result.min_clearance_m
    assert np.all(depth <= HEADING_ERROR_BOUND_M), float(depth.max())
    final = result.extra["final_position_m"][result.event == Event.OUT_OF_BOUNDS]
    overshoot = np.maximum(-final, final - DEFAULT_CONFIG.map_size_m)
    assert np.all(overshoot <= HEADING_ERROR_BOUND_M), overshoot
    assert summary["success_rate"] > 0.99, summary
