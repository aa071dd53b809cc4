"""F1 deployment kinematics (``rollout("F1", ...)``, the closed loop on the unicycle plant):
turning costs, event rules, determinism, and the shape of results."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import assume, given
from hypothesis import strategies as st
from support import ASSIGNMENT_EXECUTION, ASSIGNMENT_RULE, DEFAULT, controller

from marsnav.compose import rollout
from marsnav.controllers import RandomDirectionPolicy, StraightLinePolicy
from marsnav.controllers import cycles_to_align as cycles_to_align_with
from marsnav.env import ConfigError, ScenarioBatch, sample_scenarios
from marsnav.env.observation import ASSIGNMENT_OBSERVATION
from marsnav.env.rules import Event, in_target
from marsnav.interfaces import Command
from marsnav.loop.plants import UnicyclePlant
from marsnav.loop.stack import ControlStack

STEP_RAD = math.radians(10.0)
TOL_RAD = math.radians(1.0)
# Far from the straight line y = 12.5 from the start to the target.
FAR_BOULDERS = [(3.0, 3.0), (12.0, 3.0), (21.0, 3.0), (3.0, 22.0), (12.0, 22.0), (21.0, 22.0)]
NO_FILTER = ASSIGNMENT_EXECUTION.replace(**{"filter.mode": "none"})
"""The assignment's execution rule (1°, 10°/s) without a safety filter."""
SHORT = NO_FILTER.replace(**{"env.max_steps": 3})
"""F1's time limit derives from ``env.max_steps``: 3 steps give ``3·(1 + 2) + 18 = 27`` cycles,
enough for the longest first turn (18 cycles) and a drive."""


def cycles_to_align(theta_rad):
    """Turning cycles before the first drive under the assignment's limits (1°, 10°/s, 1 s)."""
    return cycles_to_align_with(theta_rad, STEP_RAD, TOL_RAD, DEFAULT.env.dt_s)


def line_scenarios(n: int) -> ScenarioBatch:
    """``n`` copies of: start (5, 12.5), target (20, 12.5) straight ahead (+x), boulders far off."""
    return ScenarioBatch(np.tile([5.0, 12.5], (n, 1)), np.tile([20.0, 12.5], (n, 1)),
                         np.tile(np.array(FAR_BOULDERS), (n, 1, 1)))


def turns_before_first_drive(theta_rad: np.ndarray) -> np.ndarray:
    """Start facing ``−θ`` from the target direction, so the first heading error is ``θ``."""
    result = rollout("F1", StraightLinePolicy(), line_scenarios(theta_rad.size), SHORT,
                     record_trajectories=True, initial_yaw_rad=-theta_rad)
    counts = []
    for path, yaws in zip(result.trajectories, result.extra["yaw_trajectories"]):
        moved = np.flatnonzero(np.any(path[1:] != path[:-1], axis=1))
        assert moved.size, f"the rover must drive within {SHORT.derived.f1_max_cycles} cycles"
        first = int(moved[0])
        assert abs(math.remainder(yaws[first], 2 * math.pi)) < TOL_RAD, "drives only when aligned"
        counts.append(first)
    return np.array(counts)


def test_the_unicycle_plant_turns_in_place_or_drives_along_its_heading():
    """F1's plant: a turn keeps the position bit for bit, a drive keeps the heading, a command
    is held until the next one (as DiffDrive holds it), and yaw stays in (−π, π]."""
    plant = UnicyclePlant(2, DEFAULT.env.dt_s)
    rows = np.arange(2)
    plant.reset(rows, line_scenarios(2), np.array([0.0, 3.0]))
    plant.apply(rows, Command(None, np.zeros(2), np.array([STEP_RAD, STEP_RAD])))
    plant.advance(rows)
    position, yaw = plant.pose(rows)
    assert position.tolist() == [[5.0, 12.5], [5.0, 12.5]]
    assert yaw[0] == STEP_RAD and yaw[1] == pytest.approx(3.0 + STEP_RAD - 2 * math.pi)
    plant.apply(rows, Command(None, np.array([0.5, 0.25]), np.zeros(2)))
    for _ in range(2):  # held
        plant.advance(rows)
    position, after = plant.pose(rows)
    assert after.tolist() == yaw.tolist()
    expected = np.array([5.0, 12.5]) + 2 * np.array([0.5, 0.25])[:, None] * np.stack([np.cos(yaw), np.sin(yaw)], -1)
    np.testing.assert_allclose(position, expected, rtol=0, atol=1e-12)
    with pytest.raises(ValueError, match="twist"):
        plant.apply(rows, Command(np.zeros((2, 2)), None, None))


def distance_to_edge(theta_rad: np.ndarray) -> np.ndarray:
    """How far ``|θ| mod 10°`` lies from the two places where rounding decides: 0 and 1°."""
    residue = np.mod(np.abs(theta_rad), STEP_RAD)
    return np.minimum.reduce([residue, STEP_RAD - residue, np.abs(residue - TOL_RAD)])


@given(st.lists(st.floats(-math.pi, math.pi), min_size=1, max_size=40))
def test_a_turn_of_theta_aligns_in_ceil_theta_over_ten_degrees_cycles(thetas):
    """Holds exactly for ``|θ| ≥ 1°`` with ``|θ| mod 10° ∉ (0, 1°)``; inside that window the
    leftover is already within the tolerance after ``floor(|θ|/10°)`` cycles (one fewer)."""
    theta = np.array(thetas)
    assume(np.all(distance_to_edge(theta) > 1e-9))
    counts = turns_before_first_drive(theta)
    assert counts.tolist() == cycles_to_align(theta).tolist()
    ceil_rule = np.abs(theta) >= TOL_RAD
    ceil_rule &= ~((np.mod(np.abs(theta), STEP_RAD) > 0) & (np.mod(np.abs(theta), STEP_RAD) < TOL_RAD))
    assert counts[ceil_rule].tolist() == np.ceil(np.abs(theta[ceil_rule]) / STEP_RAD).astype(int).tolist()
    early = ~ceil_rule & (np.abs(theta) >= TOL_RAD)
    assert counts[early].tolist() == np.floor(np.abs(theta[early]) / STEP_RAD).astype(int).tolist()
    assert np.all(counts[np.abs(theta) < TOL_RAD] == 0)


def test_every_angle_on_a_fine_grid_including_the_edges():
    """A 0.05° grid over (−180°, 180°]: away from the edges the exact count; at the edges
    ``|θ| = k·10°`` and ``k·10° + 1°`` rounding picks one of the two neighbouring counts."""
    degrees = np.arange(-3599, 3601) / 20.0
    theta = np.radians(degrees)
    counts = turns_before_first_drive(theta)
    exact = cycles_to_align(theta)
    edge = distance_to_edge(theta) <= 1e-9
    assert edge.sum() > 0 and (~edge).sum() > 7000
    assert np.array_equal(counts[~edge], exact[~edge])
    below = cycles_to_align(np.abs(theta[edge]) - 1e-6)
    above = cycles_to_align(np.abs(theta[edge]) + 1e-6)
    assert np.all((counts[edge] == below) | (counts[edge] == above))
    assert counts.max() == math.ceil(180 / 10)


def test_it_stops_inside_the_target_and_turning_cycles_never_collide():
    scenarios = sample_scenarios(np.random.default_rng(7), 300)
    result = rollout("F1", StraightLinePolicy(), scenarios, NO_FILTER, record_trajectories=True)
    counts = result.counts()
    assert counts["reached_target"] > 100 and counts["collision"] > 10, counts
    for i, path in enumerate(result.trajectories):
        assert path.shape == (result.steps[i] + 1, 2)
        inside = in_target(path, scenarios.target[i])
        if result.event[i] == Event.REACHED_TARGET:
            assert inside[-1] and not inside[:-1].any(), "stops at the first cycle inside the target"
        if result.event[i] in (Event.COLLISION, Event.OUT_OF_BOUNDS):
            assert np.any(path[-1] != path[-2]), "only a drive cycle can end in a collision"
    assert np.array_equal(result.extra["turn_cycles"] + result.extra["drive_cycles"], result.steps)
    assert np.allclose(result.path_length_m,
                       [np.sum(np.hypot(*np.diff(p, axis=0).T)) for p in result.trajectories])
    assert np.all(result.path_length_m <= 0.5 * result.extra["drive_cycles"] + 1e-9)


class _Stay:
    observation_names = ASSIGNMENT_OBSERVATION

    def act(self, obs):
        return np.zeros((np.shape(obs)[0], 2))


def test_the_time_limit_is_the_derived_f1_max_cycles():
    scenarios = sample_scenarios(np.random.default_rng(1), 20)
    short = NO_FILTER.replace(**{"env.max_steps": 7})
    assert short.derived.f1_max_cycles == 7 * (1 + 2) + 18
    result = rollout("F1", _Stay(), scenarios, short)
    assert np.all(result.event == Event.TIMEOUT) and np.all(result.steps == 39)
    assert np.all(result.extra["turn_cycles"] == 0) and np.all(result.path_length_m == 0)
    assert DEFAULT.derived.f1_max_cycles == 618 > DEFAULT.env.max_steps


def test_same_scenarios_same_result_and_batch_equals_singles():
    scenarios = sample_scenarios(np.random.default_rng(3), 40)
    a = rollout("F1", StraightLinePolicy(), scenarios, NO_FILTER)
    b = rollout("F1", StraightLinePolicy(), sample_scenarios(np.random.default_rng(3), 40), NO_FILTER)
    for name in ("event", "steps", "min_clearance_m", "min_segment_clearance_m", "path_length_m"):
        assert np.array_equal(getattr(a, name), getattr(b, name)), name
    for key in ("turn_cycles", "drive_cycles", "final_yaw_rad"):
        assert np.array_equal(a.extra[key], b.extra[key]), key
    for i in range(0, 40, 7):
        single = rollout("F1", StraightLinePolicy(), ScenarioBatch.stack([scenarios[i]]), NO_FILTER)
        assert single.event[0] == a.event[i] and single.steps[0] == a.steps[i]
        assert single.min_clearance_m[0] == a.min_clearance_m[i]
        assert single.extra["final_yaw_rad"][0] == a.extra["final_yaw_rad"][i]


def test_turning_costs_time_but_the_route_is_f0s():
    """Without a filter the straight line drives F0's route: the same events, and F1's drive
    cycles equal F0's steps. Turning: the initial turn (``cycles_to_align`` of the bearing from
    yaw 0), plus at most one correction where that turn stopped early (``|θ| mod 10° < 1°``),
    leaving a residual heading error that grows past 1° as the rover nears the target."""
    scenarios = sample_scenarios(np.random.default_rng(11), 200)
    f0 = rollout("F0", StraightLinePolicy(), scenarios, NO_FILTER)
    f1 = rollout("F1", StraightLinePolicy(), scenarios, NO_FILTER)
    assert np.array_equal(f0.event, f1.event)
    assert np.array_equal(f1.extra["drive_cycles"], f0.steps)
    bearing = np.arctan2(*(scenarios.target - scenarios.rover)[:, ::-1].T)
    correction = f1.extra["turn_cycles"] - cycles_to_align(bearing)
    residue = np.mod(np.abs(bearing), STEP_RAD)
    left_an_error = (residue > 0) & (residue < TOL_RAD)
    assert set(correction.tolist()) <= {0, 1}
    assert not np.any(correction[~left_an_error]), "an exact initial turn needs no correction"
    assert np.all(f1.time_s == f0.time_s + f1.extra["turn_cycles"])


def test_bad_arguments_are_reported():
    scenarios = sample_scenarios(np.random.default_rng(0), 3)
    env = NO_FILTER.env
    half_period = ControlStack(speed_m_s=env.speed_m_s, arrival_half_size_m=DEFAULT.derived.arrival_half_size_m,
                               safety_filter=None, controller=controller(**ASSIGNMENT_RULE, **{"env.dt_s": 0.5}))
    with pytest.raises(ValueError, match="dt_s"):
        rollout("F1", StraightLinePolicy(), scenarios, NO_FILTER, stack=half_period)
    with pytest.raises(ValueError, match="initial_yaw_rad"):
        rollout("F1", StraightLinePolicy(), scenarios, NO_FILTER, initial_yaw_rad=math.nan)
    with pytest.raises(ValueError, match="initial_yaw_rad"):
        rollout("F1", StraightLinePolicy(), scenarios, NO_FILTER, initial_yaw_rad=np.zeros(2))
    # The time limit derives from env.max_steps, which the configuration checks.
    for bad in (0, 2.5, True):
        with pytest.raises(ConfigError, match="env.max_steps"):
            NO_FILTER.replace(**{"env.max_steps": bad})

    class _NaN:
        observation_names = ASSIGNMENT_OBSERVATION

        def act(self, obs):
            return np.full((np.shape(obs)[0], 2), np.nan)

    with pytest.raises(ValueError, match="policy output"):
        rollout("F1", _NaN(), scenarios, NO_FILTER)


def test_random_policy_runs_and_respects_the_rules():
    scenarios = sample_scenarios(np.random.default_rng(5), 100)
    limited = NO_FILTER.replace(**{"env.max_steps": 94})
    assert limited.derived.f1_max_cycles == 300
    result = rollout("F1", RandomDirectionPolicy(seed=0), scenarios, limited)
    assert len(result) == 100 and sum(result.counts().values()) == 100
    assert np.all(result.steps <= 300)
