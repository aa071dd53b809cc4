"""The deployment filter's margin: numbers, derivation and the gaps it must leave."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from support import ASSIGNMENT_EXECUTION, ASSIGNMENT_RULE, config, deployment_filter

from marsnav.env import sample_scenarios
from marsnav.rover_spec import footprint
from marsnav.safety import CBFFilter, DeploymentMargin
from marsnav.system import ConfigError

MARGIN = ASSIGNMENT_EXECUTION.derived.margin
"""The deployment margin under the assignment's execution rule (ε = 1°)."""


def test_margin_terms_follow_the_stated_bounds():
    m = MARGIN
    assert m.heading_error_rad == pytest.approx(math.radians(1.0))
    assert m.pose_error_m == 0.05 and m.step_m == 0.5
    assert m.physical_radius_m == pytest.approx(1.0 + footprint().circumradius_m)
    assert footprint().circumradius_m == pytest.approx(math.hypot(1.5, 0.5))  # chassis nose corner
    assert m.heading_drift_m == pytest.approx(0.5 * 1.0 * math.radians(1.0))  # 8.7 mm
    assert m.heading_drift_m == pytest.approx(0.0087266, abs=1e-7)
    r = m.physical_radius_m
    assert m.chord_sag_m == pytest.approx(r - math.sqrt(r * r - 0.25 ** 2))
    assert m.boulder_margin_m == pytest.approx(m.pose_error_m + m.heading_drift_m + m.chord_sag_m)
    assert m.wall_margin_m == pytest.approx(m.pose_error_m + m.heading_drift_m)
    assert json.loads(json.dumps(m.to_dict()))["guarded_radius_m"] == pytest.approx(m.guarded_radius_m)


def test_heading_bound_is_the_true_chord_error_bound():
    # the exact end-point error 2ℓ sin(ε/2) never exceeds the margin's ℓε
    for eps in np.linspace(0, math.radians(10), 50):
        assert 2 * 0.5 * math.sin(eps / 2) <= 0.5 * eps + 1e-15


def test_deployment_filter_guards_the_footprint_plus_margin():
    flt = deployment_filter(**ASSIGNMENT_RULE)
    m = MARGIN
    assert flt.guarded_radius_m == pytest.approx(1.0 + 1.5811388 + m.boulder_margin_m, abs=1e-6)
    assert 2.6 < flt.guarded_radius_m < 2.7
    assert flt.wall_margin_m == pytest.approx(m.wall_margin_m)
    rebuilt = CBFFilter(**json.loads(json.dumps(flt.to_dict())))  # what a policy's metadata stores
    assert rebuilt == flt


def test_guarded_disks_leave_the_placement_gaps_open():
    flt = deployment_filter()
    scenarios = sample_scenarios(np.random.default_rng(0), 5000)
    # every start is in the deployment safe set and every target centre far outside every disk
    h_start = flt.barriers(scenarios.rover, scenarios.boulders)
    assert np.all(h_start > 0)
    target_gap = np.linalg.norm(scenarios.target[:, None] - scenarios.boulders, axis=-1) - flt.guarded_radius_m
    assert target_gap.min() > 4.0
    d = np.linalg.norm(scenarios.boulders[:, :, None] - scenarios.boulders[:, None], axis=-1)
    d[:, np.arange(6), np.arange(6)] = np.inf
    assert d.min() - 2 * flt.guarded_radius_m > 1.4  # > 1.5 m of free corridor between disks


def test_starts_on_the_map_stay_in_the_safe_set_of_the_walls():
    flt = deployment_filter()
    # the placement margin (1 m) exceeds the deployment wall margin: starts are never outside
    assert flt.wall_margin_m < 1.0


def test_a_margin_that_closes_the_gaps_is_refused():
    with pytest.raises(ConfigError, match="pose_error_m"):
        config(**{"filter.pose_error_m": 1.0})
    with pytest.raises(ConfigError, match="pose_error_m"):
        config(**{"filter.pose_error_m": -0.1})
    with pytest.raises(ValueError, match="pose_error_m"):
        DeploymentMargin(physical_radius_m=2.58, heading_error_rad=0.0, pose_error_m=-0.1, step_m=0.5)
    with pytest.raises(ValueError, match="heading_error_rad"):
        DeploymentMargin(physical_radius_m=2.58, heading_error_rad=2.0, pose_error_m=0.05, step_m=0.5)
    # The heading error is the alignment tolerance, which the configuration keeps below 90°.
    with pytest.raises(ConfigError, match="rover.align_tolerance_deg"):
        config(**{"rover.align_tolerance_deg": 100.0})


def test_custom_footprint_and_errors():
    # No heading error: the certified execution rule drives only motions every CBF row certifies.
    flt = deployment_filter(**{"filter.footprint_m": 1.0, "filter.pose_error_m": 0.0,
                               "rover.execution": "certified"})
    sag = 2.0 - math.sqrt(4.0 - 0.0625)
    assert flt.guarded_radius_m == pytest.approx(2.0 + sag)
    assert flt.wall_margin_m == 0.0
