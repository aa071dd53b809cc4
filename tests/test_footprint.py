"""The physical safety metric (issue 19): the rover's plan-view footprint against the boulders.

The geometry of :mod:`marsnav.env.footprint` against brute force (the footprint's boundary
sampled, motions sampled densely), the tracker's footprint clearance and breach at F0 and F1
(hand-made episodes where the assignment's rule and the body disagree), the default stack's
episodes, and the campaign rows' breach counts with their Clopper–Pearson bound.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from marsnav.compose import rollout
from marsnav.controllers import StraightLinePolicy
from marsnav.env import ScenarioBatch, sample_scenarios
from marsnav.env.config import EnvConfig
from marsnav.env.footprint import (
    essential_parts,
    placement_clearance,
    rotation_clearance,
    translation_clearance,
    turn_and_drive_clearance,
    turn_and_drive_clearance_below,
)
from marsnav.env.rules import Event, segment_clearance
from marsnav.interfaces import Command
from marsnav.loop.tracker import EpisodeTracker, executed_sweep
from marsnav.policy.loading import load_policy
from marsnav.resources import shipped_policy
from marsnav.rover_spec import Footprint, footprint
from marsnav.system import SystemConfig
from marsnav.verification.campaign import run_campaign
from marsnav.verification.report import markdown_table
from marsnav.verification.shard import campaign_scenarios
from marsnav.verification.spec import CampaignSpec, PolicySpec, Row, row_config
from marsnav.verification.stats import clopper_pearson_upper
from marsnav.verification.summary import RowSummary, footprint_breaches, worst_episodes

ROVER = footprint()
WITH_CIRCLES = Footprint(rectangles=((-0.5, 1.5, -0.5, 0.5), (-0.4, 0.4, 0.5, 0.7)),
                         circles=((1.9, 0.3, 0.25), (-0.8, -0.2, 0.15)))
"""A footprint whose circles stick out of its rectangles (the rover's caster lies inside its
chassis, so only this one exercises the circle parts)."""
SHAPES = st.sampled_from([ROVER, WITH_CIRCLES])
RULES = EnvConfig()
coordinate = st.floats(-3.0, 3.0, allow_nan=False)
heading = st.floats(-4.0, 4.0, allow_nan=False)
radius = st.floats(0.05, 1.5, allow_nan=False)


# --- brute force -----------------------------------------------------------------------------------

def _boundary(shape: Footprint, per_edge: int) -> tuple[np.ndarray, float]:
    """Points on the outline of every part (body frame) and the largest gap between neighbours."""
    points, gap = [], 0.0
    t = np.linspace(0.0, 1.0, per_edge)
    for x0, x1, y0, y1 in shape.rectangles:
        corners = [(x0, y0), (x1, y0), (x1, y1), (x0, y1), (x0, y0)]
        for a, b in zip(corners, corners[1:]):
            a, b = np.array(a), np.array(b)
            points.append(a + t[:, None] * (b - a))
            gap = max(gap, float(np.hypot(*(b - a))) / (per_edge - 1))
    for x, y, r in shape.circles:
        angle = np.linspace(0.0, 2 * math.pi, 4 * per_edge, endpoint=False)
        points.append(np.stack([x + r * np.cos(angle), y + r * np.sin(angle)], axis=-1))
        gap = max(gap, 2 * math.pi * r / (4 * per_edge))
    return np.concatenate(points), gap


def _inside(shape: Footprint, q: np.ndarray) -> bool:
    """Whether the body-frame point ``q`` lies in a part."""
    return (any(x0 <= q[0] <= x1 and y0 <= q[1] <= y1 for x0, x1, y0, y1 in shape.rectangles)
            or any(math.hypot(q[0] - x, q[1] - y) <= r for x, y, r in shape.circles))


def _body(centre, position, yaw) -> np.ndarray:
    c, s = math.cos(yaw), math.sin(yaw)
    ox, oy = centre[0] - position[0], centre[1] - position[1]
    return np.array([c * ox + s * oy, c * oy - s * ox])


def brute_placement(shape, position, yaw, centre, r, per_edge=400) -> tuple[float, float]:
    """The clearance from the sampled outline (−r when the centre is inside a part) and the
    sampling's error bound (half the largest gap)."""
    q = _body(centre, position, yaw)
    if _inside(shape, q):
        return -r, 0.0
    outline, gap = _boundary(shape, per_edge)
    return float(np.min(np.hypot(*(outline - q).T))) - r, gap / 2


# --- the geometry ------------------------------------------------------------------------------------

def test_essential_parts_drop_only_what_lies_inside_a_rectangle():
    assert essential_parts(ROVER) == Footprint(ROVER.rectangles, ())  # the caster lies in the chassis
    assert essential_parts(WITH_CIRCLES) == WITH_CIRCLES
    nested = Footprint(((0.0, 2.0, 0.0, 2.0), (0.5, 1.0, 0.5, 1.0), (0.0, 2.0, 0.0, 2.0)), ((1.0, 1.0, 0.5),))
    assert essential_parts(nested) == Footprint(((0.0, 2.0, 0.0, 2.0),), ())


@given(SHAPES, coordinate, coordinate, heading, coordinate, coordinate, radius)
def test_placement_clearance_matches_the_sampled_outline(shape, x, y, yaw, dx, dy, r):
    position, centre = np.array([x, y]), np.array([x + dx, y + dy])
    exact = float(placement_clearance(position, yaw, centre, r, shape))
    sampled, error = brute_placement(shape, position, yaw, centre, r)
    assert exact <= sampled + 1e-12
    assert sampled - exact <= error + 1e-12


def test_placement_clearance_broadcasts_rovers_against_their_boulders():
    rng = np.random.default_rng(3)
    position, yaw, boulders = rng.uniform(0, 5, (4, 2)), rng.uniform(-3, 3, 4), rng.uniform(0, 5, (4, 6, 2))
    batched = placement_clearance(position[:, None, :], yaw[:, None], boulders, 1.0)
    assert batched.shape == (4, 6)
    for i in range(4):
        for j in range(6):
            assert batched[i, j] == pytest.approx(float(placement_clearance(position[i], yaw[i], boulders[i, j], 1.0)),
                                                  abs=1e-15)


@pytest.mark.parametrize("samples", [200, 2000])
@given(shape=SHAPES, x=coordinate, y=coordinate, yaw=heading, step_x=coordinate, step_y=coordinate,
       dx=coordinate, dy=coordinate, r=radius)
def test_translation_clearance_is_the_densely_sampled_minimum(samples, shape, x, y, yaw, step_x, step_y, dx, dy, r):
    start, end = np.array([x, y]), np.array([x + step_x, y + step_y])
    centre = np.array([x + dx, y + dy])
    exact = float(translation_clearance(start, end, yaw, centre, r, shape))
    t = np.linspace(0.0, 1.0, samples)
    sampled = float(np.min(placement_clearance(start + t[:, None] * (end - start), yaw, centre, r, shape)))
    # Between two samples every point of the footprint moves |step| / (samples − 1).
    assert exact <= sampled + 1e-12
    assert sampled - exact <= 0.5 * math.hypot(step_x, step_y) / (samples - 1) + 1e-12


@pytest.mark.parametrize("samples", [500, 5000])
@given(shape=SHAPES, x=coordinate, y=coordinate, yaw=heading, sweep=st.floats(-3 * math.pi, 3 * math.pi),
       dx=coordinate, dy=coordinate, r=radius)
def test_rotation_clearance_is_the_densely_sampled_minimum(samples, shape, x, y, yaw, sweep, dx, dy, r):
    position, centre = np.array([x, y]), np.array([x + dx, y + dy])
    exact = float(rotation_clearance(position, yaw, sweep, centre, r, shape))
    sampled = float(np.min(placement_clearance(position, yaw + np.linspace(0.0, sweep, samples), centre, r, shape)))
    # Between two samples no point of the footprint moves farther than circumradius · |δ| / (samples − 1).
    assert exact <= sampled + 1e-12
    assert sampled - exact <= 0.5 * shape.circumradius_m * abs(sweep) / (samples - 1) + 1e-12


def test_a_turn_sweeps_the_way_its_sign_says_not_the_shorter_one():
    position, centre = np.zeros(2), np.array([0.0, 2.3])  # a boulder on the left
    short, long_way = math.radians(-10.0), math.radians(350.0)  # the same final heading
    assert float(rotation_clearance(position, 0.0, short, centre, 1.0)) > 0.0
    assert float(rotation_clearance(position, 0.0, long_way, centre, 1.0)) < 0.0
    whole = float(rotation_clearance(position, 0.0, 4 * math.pi, centre, 1.0))
    assert whole == pytest.approx(2.3 - ROVER.circumradius_m - 1.0)  # the front corners pass closest


TURN_RAD = math.radians(100.0)
"""A turn in place by 100° from heading 0 with a boulder 2.5 m away at 60°: both headings clear
it, the front-left corner (1.58 m out) sweeps through it on the way."""


def _sixty_degrees_off(x: float, y: float) -> tuple[float, float]:
    return x + 2.5 * math.cos(math.radians(60)), y + 2.5 * math.sin(math.radians(60))


def test_a_turn_and_a_drive_count_the_worse_order():
    start, end, yaw, sweep = np.zeros(2), np.array([1.0, 0.0]), 0.0, TURN_RAD
    centre = np.array(_sixty_degrees_off(1.0, 0.0))  # the turn at the end sweeps through it
    turn_first = min(float(rotation_clearance(start, yaw, sweep, centre, 1.0)),
                     float(translation_clearance(start, end, yaw + sweep, centre, 1.0)))
    drive_first = min(float(translation_clearance(start, end, yaw, centre, 1.0)),
                      float(rotation_clearance(end, yaw, sweep, centre, 1.0)))
    assert drive_first < 0.0 < turn_first  # turning at the end sweeps the nose through the boulder
    assert float(turn_and_drive_clearance(start, end, yaw, sweep, centre, 1.0)) == pytest.approx(drive_first)


periods = st.tuples(coordinate, coordinate, heading, st.sampled_from(["drive", "turn", "both", "sideways"]),
                    st.floats(0.0, 0.8), st.floats(-0.4, 0.4), coordinate, coordinate,
                    st.one_of(st.just(math.inf), st.floats(-1.0, 2.0)), st.integers(0, 3))


@given(SHAPES, st.lists(periods, min_size=1, max_size=12))
def test_the_running_minimum_version_agrees_with_the_exact_sweep(shape, drawn):
    """``turn_and_drive_clearance_below``: where it skips a sweep it only returns values above the
    threshold and the exact one, element by element and over each group."""
    drawn = sorted(drawn, key=lambda d: d[-1])
    start, end, yaw, sweep, centre, threshold, group = [], [], [], [], [], [], []
    for x, y, psi, kind, length, turn, dx, dy, limit, label in drawn:
        direction = psi + (0.7 if kind == "sideways" else 0.0)
        step = length * np.array([math.cos(direction), math.sin(direction)]) if kind != "turn" else np.zeros(2)
        start.append([x, y])
        end.append([x + step[0], y + step[1]])
        yaw.append(psi)
        sweep.append(0.0 if kind in ("drive", "sideways") else turn)
        centre.append([x + dx, y + dy])
        threshold.append(limit)
        group.append(label)
    args = [np.array(a, dtype=float) for a in (start, end, yaw, sweep, centre)]
    limit, labels = np.array(threshold), np.array(group)
    exact = turn_and_drive_clearance(*args[:4], args[4], 1.0, shape)
    alone = turn_and_drive_clearance_below(*args, 1.0, limit, shape=shape)
    np.testing.assert_allclose(np.minimum(alone, limit), np.minimum(exact, limit), atol=1e-9)
    assert np.all(alone >= exact - 1e-9)
    grouped = turn_and_drive_clearance_below(*args, 1.0, limit, group=labels, shape=shape)
    for label in np.unique(labels):
        mine = labels == label
        assert min(grouped[mine].min(), limit[mine].min()) == pytest.approx(
            min(exact[mine].min(), limit[mine].min()), abs=1e-9)


def test_the_executed_sweep_follows_the_command_across_the_wrap():
    before, after = np.array([3.1, 0.2, -3.0, 0.5]), np.array([-3.1, 0.2, 3.0, 0.5])
    commanded = np.array([0.2, 0.0, -0.3, 2 * math.pi])  # rad/s over 1 s: the last one went round once
    np.testing.assert_allclose(executed_sweep(before, after, commanded, 1.0),
                               [2 * math.pi - 6.2, 0.0, -(2 * math.pi - 6.0), 2 * math.pi])
    assert executed_sweep(np.array([0.3]), np.array([0.3]), np.array([0.17]), 1.0)[0] == 0.0
    np.testing.assert_allclose(executed_sweep(before[:1], after[:1], None, 1.0), [2 * math.pi - 6.2])


# --- the tracker --------------------------------------------------------------------------------------

def _tracker(boulders, position, yaw=0.0) -> EpisodeTracker:
    tracker = EpisodeTracker(1, RULES)
    scenario = ScenarioBatch(np.array([position], dtype=float), np.array([[24.0, 24.0]]),
                             np.array([boulders], dtype=float))
    tracker.start(np.array([0]), scenario, np.array([position], dtype=float), np.array([yaw]))
    return tracker


def _twist(linear, angular) -> Command:
    return Command(None, np.array([linear]), np.array([angular]))


def _step(tracker, position, yaw, command) -> Event:
    return Event(int(tracker.step(np.array([0]), np.array([position], dtype=float), np.array([yaw]),
                                  command, None)[0]))


def test_f0_judges_the_circumradius_disk_along_the_chord():
    boulder = (10.0, 12.4)  # the reference point passes 2.4 m from its centre: 1.4 m from its edge
    tracker = _tracker([boulder], (8.0, 10.0))
    holonomic = Command(np.array([[0.5, 0.0]]), None, None)
    for x in (9.0, 10.0, 11.0):
        assert _step(tracker, (x, 10.0), 0.0, holonomic) == Event.NONE  # the assignment's rule: safe
    batch = tracker.result(twist=False)
    expected = segment_clearance(np.array([9.0, 10.0]), np.array([10.0, 10.0]), np.array([boulder]),
                                 1.0 + ROVER.circumradius_m)
    assert batch.min_footprint_clearance_m[0] == pytest.approx(float(expected))
    assert batch.min_footprint_clearance_m[0] == pytest.approx(1.4 - ROVER.circumradius_m)
    assert batch.footprint_breach[0]  # the 1.58 m disk reaches 1.4 m


def test_f1_a_nose_that_grazes_a_boulder_is_a_breach_the_rule_does_not_see():
    """Driving along +x past a boulder 1.49 m to the left of the path and stopping short of it:
    the chassis' left front corner (1.5, 0.5) passes 0.99 m from its centre, inside its 1 m
    radius, while the reference point never comes within 2 m of it (1 m from its edge)."""
    centre = (10.0, 11.49)
    start, end = (7.5, 10.0), (8.65, 10.0)
    tracker = _tracker([centre], start)
    assert _step(tracker, end, 0.0, _twist(1.15, 0.0)) == Event.NONE
    batch = tracker.result()
    assert batch.min_clearance_m[0] >= RULES.clearance_m and batch.min_segment_clearance_m[0] >= RULES.clearance_m
    assert float(placement_clearance(np.array(start), 0.0, np.array(centre), 1.0)) > 0.0
    assert batch.min_footprint_clearance_m[0] == pytest.approx(0.99 - 1.0)
    assert batch.footprint_breach[0]


def test_f1_a_corner_that_sweeps_through_a_boulder_while_turning_in_place_is_a_breach():
    """:data:`TURN_RAD` in one period: both samples clear the boulder, the turn between does not."""
    centre = _sixty_degrees_off(5.0, 5.0)
    tracker = _tracker([centre], (5.0, 5.0))
    turn = TURN_RAD
    assert _step(tracker, (5.0, 5.0), turn, _twist(0.0, turn)) == Event.NONE
    batch = tracker.result()
    assert batch.min_segment_clearance_m[0] == pytest.approx(1.5)  # the rule: 1.5 m ≥ 1 m, safe
    for yaw in (0.0, turn):
        assert float(placement_clearance(np.array([5.0, 5.0]), yaw, np.array(centre), 1.0)) > 0.0
    assert batch.min_footprint_clearance_m[0] == pytest.approx(2.5 - ROVER.circumradius_m - 1.0)
    assert batch.footprint_breach[0]


def test_f1_a_period_that_drove_and_turned_counts_the_worse_order():
    """The pose changed in position and heading (a command behind latency acts first for part of
    the period): turning at the end sweeps the nose through the boulder, so that order counts."""
    centre = _sixty_degrees_off(6.0, 5.0)
    tracker = _tracker([centre], (5.0, 5.0))
    assert _step(tracker, (6.0, 5.0), TURN_RAD, _twist(0.0, TURN_RAD)) == Event.NONE
    batch = tracker.result()
    worse = float(turn_and_drive_clearance(np.array([5.0, 5.0]), np.array([6.0, 5.0]), 0.0, TURN_RAD,
                                           np.array(centre), 1.0))
    assert batch.min_footprint_clearance_m[0] == pytest.approx(worse) and worse < 0.0
    assert batch.footprint_breach[0]


def test_a_trace_turns_in_place_as_well():
    """With a plant's trace (F2, F3: positions only) a turn in place is a trace that does not move;
    the heading is interpolated between the samples, so the corner's sweep still counts."""
    centre = _sixty_degrees_off(5.0, 5.0)
    tracker = _tracker([centre], (5.0, 5.0))
    turn = TURN_RAD
    trace = [np.array([[5.0, 5.0], [5.0, 5.0], [5.0, 5.0]])]
    tracker.step(np.array([0]), np.array([[5.0, 5.0]]), np.array([turn]), _twist(0.0, turn), None, trace)
    batch = tracker.result()
    assert batch.min_footprint_clearance_m[0] == pytest.approx(2.5 - ROVER.circumradius_m - 1.0)
    assert batch.footprint_breach[0]


def test_touching_exactly_is_not_a_breach():
    centre = (5.0 + 1.5 + 1.0, 5.0)  # the disk's edge at the chassis nose x = 1.5
    tracker = _tracker([centre], (5.0, 5.0))
    _step(tracker, (5.0, 5.0), 0.0, _twist(0.0, 0.0))
    batch = tracker.result()
    assert batch.min_footprint_clearance_m[0] == 0.0 and not batch.footprint_breach[0]


def _exact_episode_minimum(positions: np.ndarray, yaws: np.ndarray, boulders: np.ndarray) -> float:
    """Every period of a recorded F1 episode swept exactly, every boulder, nothing skipped."""
    sweep = executed_sweep(yaws[:-1], yaws[1:], None, 1.0)
    value = turn_and_drive_clearance(positions[:-1, None, :], positions[1:, None, :], yaws[:-1, None],
                                     sweep[:, None], boulders[None, :, :], 1.0)
    return float(np.min(value))


def test_the_default_stack_never_breaches_and_the_tracker_keeps_the_exact_minimum():
    config = SystemConfig()
    policy = load_policy(shipped_policy("ppo_cbf_f1"))
    scenarios = sample_scenarios(np.random.default_rng(19), 60, config.env)
    batch = rollout("F1", policy, scenarios, config, record_trajectories=True)
    assert not batch.footprint_breach.any() and np.all(batch.min_footprint_clearance_m >= 0.0)
    for i in range(len(batch)):  # the bounds skip only what cannot be the minimum
        exact = _exact_episode_minimum(batch.trajectories[i], batch.extra["yaw_trajectories"][i],
                                       scenarios.boulders[i])
        assert batch.min_footprint_clearance_m[i] == pytest.approx(exact, abs=1e-9)
    f0 = rollout("F0", load_policy(shipped_policy("ppo_cbf")), scenarios, config)
    assert not f0.footprint_breach.any()  # the deployment filter guards the circumradius disk too


# --- campaign rows ---------------------------------------------------------------------------------

def test_campaign_rows_count_footprint_breaches_with_their_bound(tmp_path):
    straight = PolicySpec("straight_line")
    spec = CampaignSpec(rows=(Row(straight, "F0", "off"), Row(straight, "F1", "off")), episodes=100, seed=3,
                        shard_sizes={"F0": 100, "F1": 100, "F2": 20}, block_size=100)
    summary = run_campaign(spec, tmp_path, workers=1, progress=False, plots=False)
    scenarios = campaign_scenarios(3, 0, 100, 100, spec.config.env)
    for row, spec_row in zip(summary["rows"], spec.rows):
        direct = rollout(spec_row.fidelity, StraightLinePolicy(), scenarios, row_config(spec_row, spec.config))
        k = int(direct.footprint_breach.sum())
        assert k > 0 and row["counts"]["collision"] > 0  # a straight line through the boulders
        assert row["footprint_breaches"] == k
        assert row["footprint_breach_cp95_upper"] == pytest.approx(clopper_pearson_upper(k, 100))
        assert row["min_footprint_clearance_m"]["min"] == pytest.approx(float(direct.min_footprint_clearance_m.min()))
        assert f"| {k:,} ({row['footprint_breach_cp95_upper']:.2e}) |" in markdown_table(summary)
    assert "| footprint breaches (CP 95%) |" in markdown_table(summary)


def test_at_f2_the_breaches_are_the_physical_contacts():
    arrays = {"event": np.array([3, 3, 3]), "footprint_breach": np.array([False, False, True]),
              "extra_contacts": np.array([0, 2, 0])}
    np.testing.assert_array_equal(footprint_breaches(arrays), [False, True, False])
    del arrays["extra_contacts"]
    np.testing.assert_array_equal(footprint_breaches(arrays), [False, False, True])


def test_worst_episodes_put_breaches_right_after_collisions():
    arrays = {"event": np.array([3, 4, 1, 3, 2, 3]), "min_segment_clearance_m": np.array([0.5, 2.0, 0.9, 0.1, 1.0, 0.2]),
              "footprint_breach": np.array([False, False, False, False, False, True])}
    assert worst_episodes(arrays, 6) == [2, 5, 4, 1, 3, 0]
    arrays["footprint_breach"][2] = True  # a collision that also breached is still a collision
    assert worst_episodes(arrays, 2) == [2, 5]


def test_a_summary_written_before_the_metric_still_loads_and_prints(tmp_path):
    straight = PolicySpec("straight_line")
    spec = CampaignSpec(rows=(Row(straight, "F0", "off"),), episodes=100, seed=1,
                        shard_sizes={"F0": 100, "F1": 100, "F2": 20}, block_size=100)
    summary = run_campaign(spec, tmp_path, workers=1, progress=False, plots=False)
    row = dict(summary["rows"][0])
    for name in ("footprint_breaches", "footprint_breach_cp95_upper", "min_footprint_clearance_m"):
        del row[name]
    old = RowSummary.from_dict(row)
    assert old.footprint_breaches is None and "footprint_breaches" not in old.to_dict()
    table = markdown_table({**summary, "rows": [row]})
    assert f"| {summary['rows'][0]['collision_cp95_upper']:.2e} | – | " in table
