"""The oracle: closed-form cases, agreement with a fine-grid search, and lower-bound properties."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from marsnav.env import DEFAULT_CONFIG, sample_scenarios
from marsnav.env.rules import distance_to_target_square
from marsnav.verification.grid import grid_path_length, primitive_offsets
from marsnav.verification.oracle import oracle_lengths, oracle_times

SQUARE = {"half_size": DEFAULT_CONFIG.target_half_size_m, "map_size": DEFAULT_CONFIG.map_size_m}
"""The assignment's target square (half side 1 m) and map (25 m)."""


def test_clear_line_is_the_distance_to_the_square():
    start, target = np.array([3.0, 4.0]), np.array([20.0, 21.0])
    boulders = np.array([[20.0, 5.0], [5.0, 20.0]])
    expected = math.hypot(20.0 - 1 - 3, 21.0 - 1 - 4)
    assert oracle_lengths(start, target, boulders, 2.0, **SQUARE) == pytest.approx(expected, rel=1e-12)
    assert oracle_times(start, target, boulders, 2.0, speed_m_s=0.5, **SQUARE) == pytest.approx(2 * expected, rel=1e-12)


def test_no_boulders():
    out = oracle_lengths(np.array([[2.0, 2.0]]), np.array([[2.0, 20.0]]), np.zeros((1, 0, 2)), 2.0, **SQUARE)
    assert out[0] == pytest.approx(17.0)


def _tangent_arc_tangent(start, centre, end, radius):
    """Closed form: tangent from start, arc, tangent to end around one disk (same side)."""
    d1, d2 = np.linalg.norm(start - centre), np.linalg.norm(end - centre)
    between = math.acos(np.dot(start - centre, end - centre) / (d1 * d2))
    arc = between - math.acos(radius / d1) - math.acos(radius / d2)
    return math.sqrt(d1**2 - radius**2) + radius * arc + math.sqrt(d2**2 - radius**2)


def test_one_blocking_disk_matches_the_closed_form():
    """Disk dead ahead: the path goes round it and ends at the nearer corner of the square."""
    start, target, centre = np.array([5.0, 12.5]), np.array([20.0, 12.5]), np.array([12.5, 12.5])
    expected = _tangent_arc_tangent(start, centre, np.array([19.0, 13.5]), 2.0)
    got = oracle_lengths(start, target, centre[None], 2.0, **SQUARE)
    assert got == pytest.approx(expected, rel=1e-12)
    assert got > 14.0  # strictly longer than the blocked straight line


def test_wall_forces_the_long_way_round():
    """A disk overlapping the bottom wall cannot be passed below: only the upper arc remains."""
    start, target = np.array([3.0, 1.5]), np.array([22.0, 1.5])
    centre = np.array([12.5, 1.8])  # 0.3 m above the line: below would be shorter, but the
    up = oracle_lengths(start, target, centre[None], 2.0, **SQUARE)  # disk reaches y = -0.2, off the map
    # The same layout 10 m up, away from the wall, passes below.
    free = oracle_lengths(start + [0, 10], target + [0, 10], (centre + [0, 10])[None], 2.0, **SQUARE)
    assert up > free + 0.1
    assert up == pytest.approx(_tangent_arc_tangent(start, centre, np.array([21.0, 2.5]), 2.0), rel=1e-12)


def test_batched_equals_single():
    batch = sample_scenarios(np.random.default_rng(3), 50)
    together = oracle_lengths(batch.rover, batch.target, batch.boulders, 2.0, **SQUARE)
    alone = [oracle_lengths(s.rover, s.target, s.boulders, 2.0, **SQUARE) for s in batch]
    np.testing.assert_array_equal(together, alone)


@pytest.mark.parametrize("radius", [2.0, 2.65])
def test_oracle_agrees_with_a_fine_grid(radius):
    """Never longer than the grid path (it is exact), and within 1% of it."""
    batch = sample_scenarios(np.random.default_rng(11), 300)
    lengths = oracle_lengths(batch.rover, batch.target, batch.boulders, radius, **SQUARE)
    straight = distance_to_target_square(batch.rover, batch.target)
    detours = np.flatnonzero(lengths > straight + 1e-6)[:5]  # the interesting ones
    assert detours.size == 5
    for i in [*detours, 0]:
        grid = grid_path_length(batch.rover[i], batch.target[i], batch.boulders[i], radius,
                                spacing=0.25, reach=5)
        assert lengths[i] <= grid + 1e-9
        assert grid <= 1.01 * lengths[i], (i, grid, lengths[i])


@pytest.mark.slow
def test_oracle_agrees_with_a_fine_grid_on_many_scenarios():
    batch = sample_scenarios(np.random.default_rng(12), 60)
    lengths = oracle_lengths(batch.rover, batch.target, batch.boulders, 2.0, **SQUARE)
    ratios = [grid_path_length(s.rover, s.target, s.boulders, 2.0, spacing=0.1, reach=5) / lengths[i]
              for i, s in enumerate(batch)]
    assert min(ratios) >= 1.0 - 1e-12
    assert max(ratios) <= 1.01


disk = st.tuples(st.floats(-1.0, 26.0), st.floats(-1.0, 26.0))


@settings(max_examples=25)
@given(st.lists(disk, min_size=1, max_size=4), st.floats(1.5, 23.5), st.floats(1.5, 23.5),
       st.floats(1.5, 23.5), st.floats(1.5, 23.5))
def test_oracle_is_a_lower_bound_of_the_grid_anywhere(centres, sx, sy, tx, ty):
    """Disks anywhere (also across the walls): the oracle never exceeds a feasible grid path."""
    centres = np.array(centres)
    radius = 1.5
    start, target = np.array([sx, sy]), np.array([tx, ty])
    d = np.linalg.norm(centres[:, None] - centres[None], axis=-1) + 10 * np.eye(len(centres))
    if (np.min(d) <= 2 * radius or np.min(np.linalg.norm(centres - start, axis=1)) < radius
            or np.min(np.abs(centres - target).max(axis=1)) < radius + 1.0):
        return
    exact = oracle_lengths(start, target, centres, radius, **SQUARE)
    assert exact >= distance_to_target_square(start, target) - 1e-9
    grid = grid_path_length(start, target, centres, radius, spacing=0.5, reach=3)
    assert exact <= grid + 1e-9


def test_oracle_grows_with_the_radius():
    batch = sample_scenarios(np.random.default_rng(5), 400)
    small = oracle_lengths(batch.rover, batch.target, batch.boulders, 2.0, **SQUARE)
    large = oracle_lengths(batch.rover, batch.target, batch.boulders, 2.65, **SQUARE)
    assert np.all(large >= small - 1e-9)
    assert np.all(small >= distance_to_target_square(batch.rover, batch.target) - 1e-9)
    assert np.mean(large > small + 1e-6) > 0.1


def test_bad_input_fails_clearly():
    with pytest.raises(ValueError, match="inside a disk"):
        oracle_lengths([5.0, 5.0], [20.0, 20.0], [[5.5, 5.0]], 2.0, **SQUARE)
    with pytest.raises(ValueError, match="overlap"):
        oracle_lengths([1.0, 1.0], [20.0, 20.0], [[10.0, 10.0], [12.0, 10.0]], 2.0, **SQUARE)
    with pytest.raises(ValueError, match="expects"):
        oracle_lengths([1.0, 1.0, 1.0], [20.0, 20.0], [[10.0, 10.0]], 2.0, **SQUARE)
    with pytest.raises(ValueError, match="radius"):
        oracle_lengths([1.0, 1.0], [20.0, 20.0], [[10.0, 10.0]], 0.0, **SQUARE)


def test_primitive_offsets():
    offsets = primitive_offsets(2)
    assert {tuple(o) for o in offsets} == {(0, 1), (1, -2), (1, -1), (1, 0), (1, 1), (1, 2), (2, -1), (2, 1)}


@pytest.mark.parametrize("radius", [2.0, 2.65])
def test_pruning_far_disks_changes_nothing(radius, monkeypatch):
    """The bound-checked pruning gives the full graph search's answer (to rounding)."""
    from marsnav.verification import oracle

    batch = sample_scenarios(np.random.default_rng(21), 3000)
    pruned = oracle_lengths(batch.rover, batch.target, batch.boulders, radius, **SQUARE)
    monkeypatch.setattr(oracle, "_pruned_graph_lengths", oracle._graph_lengths)
    full = oracle_lengths(batch.rover, batch.target, batch.boulders, radius, **SQUARE)
    np.testing.assert_allclose(pruned, full, rtol=1e-12, atol=0)
