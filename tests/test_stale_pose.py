"""The stale-pose rule (:mod:`marsnav.loop.stale_pose`): the decision holds the rover on a pose
that is the previous measurement again after a motion, in the loop of every fidelity and in the
ROS ``motion_command`` core, so that no moving command is ever decided on a pose further from the
true one than the measurement error (``pose_noise_m + pose_bias_m``), whatever the dropouts."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from support import DEFAULT

from marsnav.compose import rollout, tangent_policy
from marsnav.controllers import StraightLinePolicy
from marsnav.deploy.motion import MotionCore
from marsnav.env.scenario import ScenarioBatch, sample_scenarios
from marsnav.interfaces import Command
from marsnav.loop.closed_loop import Cycle
from marsnav.loop.stale_pose import MOTION_RESOLUTION, StalePose, command_motion, hold

ONE = np.array([0])
HERE = np.array([[5.0, 6.0]])
THERE = np.array([[5.5, 6.0]])
FACING = np.array([0.3])
SHORT = DEFAULT.replace(**{"env.max_steps": 40})
SCENARIOS = sample_scenarios(np.random.default_rng(11), 3, DEFAULT.env)


def twist(linear: float, angular: float) -> Command:
    return Command(np.array([[linear, 0.0]]), np.array([linear]), np.array([angular]))


STAND = twist(0.0, 0.0)
DRIVE = twist(0.5, 0.0)


def test_a_repeated_pose_after_a_motion_is_stale_until_a_new_one_comes() -> None:
    rule = StalePose(1, 1.0)
    assert not rule.stale(ONE, HERE, FACING)[0]  # the first pose of an episode
    rule.commanded(ONE, DRIVE)
    assert rule.stale(ONE, HERE, FACING)[0]  # told to drive, yet the same pose: a dropped one
    rule.commanded(ONE, STAND)  # the hold
    assert rule.stale(ONE, HERE, FACING)[0]  # dropped again: still stale, however long
    rule.commanded(ONE, STAND)
    assert not rule.stale(ONE, THERE, FACING)[0]  # a new measurement decides again
    assert not rule.stale(ONE, THERE, FACING + 1e-12)[0]  # a heading of its own is a new pose


def test_a_rover_that_stood_still_sends_the_same_pose_and_is_not_held() -> None:
    rule = StalePose(1, 1.0)
    rule.stale(ONE, HERE, FACING)
    rule.commanded(ONE, STAND)
    assert not rule.stale(ONE, HERE, FACING)[0]
    rule.commanded(ONE, twist(0.0, 0.1 * MOTION_RESOLUTION))  # a motion below the resolution is none
    assert not rule.stale(ONE, HERE, FACING)[0]
    rule.commanded(ONE, twist(0.0, 0.1))  # a turn in place is a motion
    assert rule.stale(ONE, HERE, FACING)[0]


def test_the_command_before_a_measurement_counts_since_a_latency_keeps_it_acting() -> None:
    rule = StalePose(1, 1.0)
    rule.stale(ONE, HERE, FACING)
    rule.commanded(ONE, DRIVE)
    assert not rule.stale(ONE, THERE, FACING)[0]  # new; the drive acts on into this period
    rule.commanded(ONE, STAND)
    assert rule.stale(ONE, THERE, FACING)[0]


def test_reset_forgets_the_episode() -> None:
    rule = StalePose(2, 1.0)
    rows = np.array([0, 1])
    rule.stale(rows, np.vstack([HERE, HERE]), np.r_[FACING, FACING])
    rule.commanded(rows, Command(np.zeros((2, 2)), np.array([0.5, 0.5]), np.zeros(2)))
    rule.reset(np.array([1]))
    assert rule.stale(rows, np.vstack([HERE, HERE]), np.r_[FACING, FACING]).tolist() == [True, False]


def test_hold_zeroes_the_motion_of_the_held_rows_only() -> None:
    held = np.array([True, False])
    command = Command(np.array([[0.3, 0.4], [0.5, 0.0]]), np.array([0.5, 0.5]), np.array([0.1, -0.1]))
    out = hold(command, held)
    assert out.linear_m_s.tolist() == [0.0, 0.5] and out.angular_rad_s.tolist() == [0.0, -0.1]
    np.testing.assert_array_equal(out.velocity_m_s, command.velocity_m_s)  # w* is kept, as on arrival
    f0 = hold(Command(command.velocity_m_s, None, None), held)
    assert f0.velocity_m_s.tolist() == [[0.0, 0.0], [0.5, 0.0]] and f0.linear_m_s is None
    assert hold(command, np.array([False, False])) is command and hold(command, None) is command
    assert command_motion(command, 2.0).tolist() == pytest.approx([1.2, 1.2])
    assert command_motion(Command(command.velocity_m_s, None, None), 2.0).tolist() == pytest.approx([1.0, 1.0])


@settings(max_examples=12)
@given(fidelity=st.sampled_from(["F0", "F1"]), dropout=st.floats(0.05, 0.6), noise=st.floats(0.0, 0.1),
       bias=st.floats(0.0, 0.05), latency=st.sampled_from([0.0, 0.2]), seed=st.integers(0, 2**16))
def test_no_moving_command_is_decided_on_a_pose_further_than_the_measurement_error(
        fidelity: str, dropout: float, noise: float, bias: float, latency: float, seed: int) -> None:
    """Every cycle whose command moves the rover decided on a measurement within ``noise + bias``
    of the true pose at the start of its period (the pose-error budget the proof assumes); every
    dropped pose after a motion is held; and some poses were dropped and held."""
    config = SHORT.replace(**{"disturbance.pose_dropout": dropout, "disturbance.pose_noise_m": noise,
                              "disturbance.pose_bias_m": bias, "disturbance.command_latency_s": latency,
                              "disturbance.seed": seed})
    seen: list[Cycle] = []
    batch = rollout(fidelity, tangent_policy(config), SCENARIOS, config, record_trajectories=True,
                    on_cycle=seen.append)
    held_cycles = 0
    for cycle in seen:
        motion = command_motion(cycle.decision.command, config.env.dt_s)
        held = cycle.decision.held
        held_cycles += int(held.sum())
        assert np.all(motion[held] == 0.0)
        for j, row in enumerate(cycle.rows.tolist()):
            true = batch.trajectories[row][int(round(cycle.time_s[j] / config.env.dt_s))]
            error = math.dist(cycle.position[j], true)
            assert motion[j] <= MOTION_RESOLUTION or error <= noise + bias + 1e-9, (row, cycle.time_s[j], error)
    assert held_cycles > 0


def test_the_motion_core_holds_on_the_pose_it_was_sent_again() -> None:
    core = MotionCore(StraightLinePolicy(), (20.0, 6.0), [[22.0, 22.0]], DEFAULT.replace(**{"filter.mode": "none"}))
    drive = core.step(5.0, 6.0, 0.0, 10.0, (1.0, 0.0))
    assert drive.linear_m_s == pytest.approx(0.5) and not drive.held
    again = core.step(5.0, 6.0, 0.0, 10.0, (1.0, 0.0))
    assert again.held and (again.linear_m_s, again.angular_rad_s) == (0.0, 0.0) and again.error is None
    assert again.decision.held.tolist() == [True]
    assert core.step(5.0, 6.0, 0.0, 10.0, (1.0, 0.0)).held
    moved = core.step(5.5, 6.0, 0.0, 10.0, (1.0, 0.0))
    assert not moved.held and moved.linear_m_s == pytest.approx(0.5)
    core.step(5.5, 6.0, 0.0, 10.0, (1.0, 0.0))
    core.reset()  # a simulation reset: the same pose again is a first pose
    assert not core.step(5.5, 6.0, 0.0, 10.0, (1.0, 0.0)).held


def test_the_undisturbed_loop_never_holds() -> None:
    scenarios = ScenarioBatch(SCENARIOS.rover, SCENARIOS.target, SCENARIOS.boulders)
    for fidelity in ("F0", "F1"):
        seen: list[Cycle] = []
        rollout(fidelity, tangent_policy(SHORT), scenarios, SHORT, on_cycle=seen.append)
        assert seen and not any(c.decision.held.any() for c in seen)


class FailsOnce(StraightLinePolicy):
    """Raises in its second call only."""

    calls = 0

    def act(self, obs):
        self.calls += 1
        if self.calls == 2:
            raise FloatingPointError("overflow")
        return super().act(obs)


def test_a_failed_cycles_pose_is_still_the_latest_measurement() -> None:
    """Drive at A; the pose B of a failed cycle (the rover stands, but under a latency the drive
    acted after B was taken); B again is stale."""
    core = MotionCore(FailsOnce(), (20.0, 6.0), [[22.0, 22.0]], DEFAULT.replace(**{"filter.mode": "none"}))
    assert core.step(5.0, 6.0, 0.0, 10.0, (1.0, 0.0)).linear_m_s > 0
    assert core.step(5.5, 6.0, 0.0, 10.0, (1.0, 0.0)).error is not None
    assert core.step(5.5, 6.0, 0.0, 10.0, (1.0, 0.0)).held
