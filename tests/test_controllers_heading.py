"""The heading controller (DESIGN.md §4): limits, turn-or-drive, deadbeat turns, bad input."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from hypothesis import assume, given
from hypothesis import strategies as st
from support import ASSIGNMENT_RULE
from support import controller as default_controller

from marsnav.controllers import (
    HeadingController,
    StraightLinePolicy,
    heading_command,
    heading_error_rad,
    stop_in_target,
)

TOL = math.radians(1.0)
RATE = math.radians(10.0)
ASSIGNMENT_CONTROLLER = default_controller(**ASSIGNMENT_RULE)
"""The controller of the assignment's rule and limits (1°, 10°/s, 0.5 m/s, 1 s)."""

yaws = st.floats(-50.0, 50.0, allow_nan=False)
components = st.floats(-1e3, 1e3, allow_nan=False, allow_subnormal=False)
velocities = st.tuples(components, components)
controllers = st.builds(
    HeadingController,
    max_turn_rate_rad_s=st.floats(1e-3, 3.0), align_tolerance_rad=st.floats(1e-4, 3.0),
    max_speed_m_s=st.floats(1e-3, 10.0), dt_s=st.floats(0.05, 5.0))


def reference_error(yaw: float, velocity: tuple[float, float]) -> float:
    """Independent formula: bearing minus yaw, wrapped with math.remainder."""
    return math.remainder(math.atan2(velocity[1], velocity[0]) - yaw, 2 * math.pi)


@given(controllers, yaws, velocities)
def test_commands_never_exceed_the_limits(controller, yaw, velocity):
    linear, angular = controller.command(yaw, velocity)
    assert 0.0 <= linear <= controller.max_speed_m_s
    assert abs(angular) <= controller.max_turn_rate_rad_s
    assert linear == 0.0 or angular == 0.0, "a cycle either turns or drives, never both"


@given(yaws, velocities)
def test_default_limits_are_the_assignments(yaw, velocity):
    linear, angular = ASSIGNMENT_CONTROLLER.command(yaw, velocity)
    assert linear <= 0.5 and abs(angular) <= math.radians(10.0)


@given(yaws, velocities)
def test_drives_only_when_aligned_and_turns_otherwise(yaw, velocity):
    speed = math.hypot(*velocity)
    assume(speed > 0)
    e = reference_error(yaw, velocity)
    # The two error formulas agree to rounding; exactly at the tolerance either side is right.
    assume(abs(abs(e) - TOL) > 1e-9 and abs(abs(e) - math.pi) > 1e-9)
    linear, angular = ASSIGNMENT_CONTROLLER.command(yaw, velocity)
    if abs(e) < TOL:
        assert (linear, angular) == (min(speed, 0.5), 0.0)
    else:
        assert linear == 0.0
        assert angular == pytest.approx(math.copysign(min(abs(e), RATE), e), abs=1e-9)


@given(yaws, velocities)
def test_a_turn_removes_ten_degrees_or_the_whole_error_without_overshoot(yaw, velocity):
    assume(math.hypot(*velocity) > 0)
    e = float(heading_error_rad(yaw, velocity))
    assume(abs(e) >= TOL and abs(abs(e) - math.pi) > 1e-9)
    _, angular = ASSIGNMENT_CONTROLLER.command(yaw, velocity)
    after = float(heading_error_rad(yaw + angular * 1.0, velocity))
    assert abs(after) == pytest.approx(max(abs(e) - RATE, 0.0), abs=1e-9)
    assert after * e >= -1e-12, "the proportional step is deadbeat: it never turns past the direction"


@given(yaws)
def test_zero_velocity_gives_a_zero_command(yaw):
    assert ASSIGNMENT_CONTROLLER.command(yaw, (0.0, 0.0)) == (0.0, 0.0)


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
def test_non_finite_input_raises_and_names_it(bad):
    controller = ASSIGNMENT_CONTROLLER
    with pytest.raises(ValueError, match="yaw_rad"):
        controller.command(bad, (0.3, 0.1))
    with pytest.raises(ValueError, match="velocity_m_s"):
        controller.command(0.0, (bad, 0.1))
    with pytest.raises(ValueError, match="velocity_m_s"):
        controller.command_batch(np.zeros(3), np.array([[0.1, 0.0], [0.0, bad], [0.2, 0.2]]))


@pytest.mark.parametrize("field", ["max_turn_rate_rad_s", "align_tolerance_rad", "max_speed_m_s", "dt_s"])
@pytest.mark.parametrize("value", [0.0, -1.0, math.nan, math.inf, True, "1"])
def test_invalid_limits_are_rejected_by_name(field, value):
    with pytest.raises(ValueError, match=field):
        dataclasses.replace(ASSIGNMENT_CONTROLLER, **{field: value})


def test_tolerance_in_degrees_by_mistake_is_rejected():
    with pytest.raises(ValueError, match="radians"):
        dataclasses.replace(ASSIGNMENT_CONTROLLER, align_tolerance_rad=5.0)


def test_shapes_are_checked():
    controller = ASSIGNMENT_CONTROLLER
    with pytest.raises(ValueError, match="command_batch"):
        controller.command(np.zeros(2), np.zeros((2, 2)))
    with pytest.raises(ValueError, match="shape|got"):
        controller.command_batch(np.zeros(3), np.zeros((2, 2)))


@given(controllers, st.lists(st.tuples(yaws, velocities), min_size=1, max_size=20))
def test_batch_equals_a_loop_of_singles(controller, rows):
    yaw = np.array([r[0] for r in rows])
    velocity = np.array([r[1] for r in rows], dtype=np.float64)
    linear, angular = controller.command_batch(yaw, velocity)
    singles = [controller.command(y, v) for y, v in zip(yaw, velocity)]
    assert linear.tolist() == [s[0] for s in singles]
    assert angular.tolist() == [s[1] for s in singles]
    pure = heading_command(yaw, velocity, max_turn_rate_rad_s=controller.max_turn_rate_rad_s,
                           align_tolerance_rad=controller.align_tolerance_rad,
                           max_speed_m_s=controller.max_speed_m_s, dt_s=controller.dt_s)
    assert pure[0].tolist() == linear.tolist() and pure[1].tolist() == angular.tolist()


@given(st.floats(-3, 3), st.floats(-3, 3), st.floats(-1.0, 1.0), st.floats(-1.0, 1.0))
def test_stop_in_target_zeroes_the_command_exactly_inside_the_closed_square(dx, dy, linear, angular):
    target = np.array([12.0, 7.0])
    position = target + [dx, dy]
    out = stop_in_target(linear, angular, position, target, 1.0)
    inside = max(abs(dx), abs(dy)) <= 1.0
    assert (float(out[0]), float(out[1])) == ((0.0, 0.0) if inside else (linear, angular))
    assert bool(out[2]) == inside


def test_straight_line_policy_points_at_the_target():
    obs = np.array([[1.0, 2.0, 4.0, 6.0, 3.0, 1.0, 0.0]], dtype=np.float32)
    assert StraightLinePolicy().act(obs).tolist() == [[3.0, 4.0]]
    assert StraightLinePolicy().act(obs[0]).tolist() == [3.0, 4.0]
