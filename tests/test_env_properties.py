"""Hypothesis properties of the env over scenarios and action sequences."""

import numpy as np
from hypothesis import given
from hypothesis import strategies as st

from marsnav.compose.rover_vec_env import MarsRoverVecEnv
from marsnav.env import (
    DEFAULT_CONFIG,
    MarsRoverEnv,
    nearest_obstacle,
    rules,
    sample_scenario,
)

seeds = st.integers(0, 2**32 - 1)
actions = st.lists(
    st.one_of(st.tuples(st.floats(-1e3, 1e3), st.floats(-1e3, 1e3)), st.just((0.0, 0.0))),
    min_size=1, max_size=60,
)


@given(seeds, actions)
def test_every_step_follows_the_rules(seed, action_list):
    env = MarsRoverEnv()
    obs, info = env.reset(seed=seed)
    scenario = info["scenario"]
    for action in action_list:
        before = env.position
        obs, reward, terminated, truncated, info = env.step(np.array(action))
        after = env.position
        moved = np.linalg.norm(after - before)
        assert np.isclose(moved, 0.0 if action == (0.0, 0.0) else DEFAULT_CONFIG.step_length_m)
        d, u = nearest_obstacle(after, scenario.boulders)
        np.testing.assert_allclose(obs, np.concatenate([after, scenario.target, [d], u]).astype(np.float32))
        assert np.isfinite(reward)
        hit = bool(rules.hits_boulder(after, scenario.boulders, DEFAULT_CONFIG))
        off = bool(rules.out_of_bounds(after, DEFAULT_CONFIG))
        home = bool(rules.in_target(after, scenario.target))
        expected = "collision" if hit else "out_of_bounds" if off else "reached_target" if home else "none"
        assert info["event"] == expected
        assert terminated == (expected != "none")
        if terminated or truncated:
            break


@given(seeds, actions)
def test_batched_env_equals_single_env(seed, action_list):
    scenario = sample_scenario(np.random.default_rng(seed))
    single = MarsRoverEnv()
    single.reset(options={"scenario": scenario})
    batched = MarsRoverVecEnv(1, seed=0)
    batched.reset_to([scenario])
    for action in action_list:
        o, r, terminated, truncated, info = single.step(np.array(action))
        bo, br, bd, binfo = batched.step(np.array([action]))
        final = binfo[0]["terminal_observation"] if bd[0] else bo[0]
        np.testing.assert_array_equal(final, o)
        assert br[0] == np.float32(r) and bd[0] == (terminated or truncated)
        if bd[0]:
            assert binfo[0]["event"] == info["event"]
            break
