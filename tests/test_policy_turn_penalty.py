"""The training-only turning-cycle reward term (marsnav.policy.turn_penalty)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from marsnav.env import MarsRoverVecEnv, Scenario
from marsnav.policy.turn_penalty import TurnPenalty

SCENARIO = Scenario([5.0, 5.0], [20.0, 20.0], [[5.0, 20.0], [20.0, 5.0]])


def _pair(weight: float = 0.3):
    plain = MarsRoverVecEnv(1, seed=0, num_boulders=2)
    wrapped = TurnPenalty(MarsRoverVecEnv(1, seed=0, num_boulders=2), weight)
    for env in (plain, wrapped):
        env.reset()
    plain.reset_to([SCENARIO])
    wrapped.venv.reset_to([SCENARIO])
    wrapped._position = np.asarray(SCENARIO.rover)[None].copy()
    return plain, wrapped


def _step(env, angle_deg: float) -> float:
    a = math.radians(angle_deg)
    _, reward, _, _ = env.step(np.array([[math.cos(a), math.sin(a)]]))
    return float(reward[0])


@pytest.mark.parametrize("angles, cycles", [
    ([45, 45, 45, 45], [0, 0, 0, 0]),          # straight: never charged
    ([45, 45.5, 46, 46.9], [0, 0, 0, 0]),      # within the 1° alignment tolerance
    ([45, 47, 45, 47], [0, 1, 1, 1]),          # a 2° wobble costs a full cycle each time
    ([45, 70, 70, 10], [0, 3, 0, 6]),          # ceil(25/10) = 3, ceil(60/10) = 6
])
def test_charges_the_turning_cycles_deployment_would_need(angles, cycles) -> None:
    plain, wrapped = _pair(weight=0.3)
    for angle, expected in zip(angles, cycles):
        base, charged = _step(plain, angle), _step(wrapped, angle)
        assert base - charged == pytest.approx(0.3 * expected, abs=1e-6)


def test_first_move_of_each_episode_is_free() -> None:
    env = TurnPenalty(MarsRoverVecEnv(4, seed=1), 1.0)
    env.reset()
    plain = MarsRoverVecEnv(4, seed=1)
    plain.reset()
    actions = np.array([[1.0, 0.0], [0.0, 1.0], [-1.0, 0.0], [0.0, -1.0]])
    _, charged, _, _ = env.step(actions)
    _, base, _, _ = plain.step(actions)
    np.testing.assert_allclose(charged, base)
