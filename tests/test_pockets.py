"""The pocket rule (marsnav.safety.pockets): out of wall–disk corners, without touching the proof."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from support import DEFAULT, config, deployment_filter

from marsnav.compose import build_stack, rollout
from marsnav.controllers.nominal import StraightLinePolicy
from marsnav.env.rules import Event
from marsnav.env.scenario import ScenarioBatch
from marsnav.safety.pockets import PocketRule, escape_pockets

# A rover along the bottom wall, its target beyond a boulder whose guarded disk reaches into the
# wall margin (found by a 10⁵-episode F0 campaign of the shipped policy: it waited there 200 s).
POCKET = ScenarioBatch(np.array([[22.734, 1.896]]), np.array([[4.171, 1.666]]),
                       np.array([[[17.289, 18.221], [9.813, 9.872], [7.499, 17.889], [22.592, 12.666],
                                  [13.223, 2.624], [1.945, 13.332]]]))


def _rule() -> PocketRule:
    near = DEFAULT.derived.pocket_near_m
    assert near is not None
    return PocketRule.for_filter(deployment_filter(), near)


@pytest.mark.parametrize("fidelity", ["F0", "F1"])
def test_a_pocket_holds_the_rover_without_the_rule_and_not_with_it(fidelity):
    policy = StraightLinePolicy()
    held = rollout(fidelity, policy, POCKET, config(**{"filter.pocket_escape": False}))
    assert held.event.tolist() == [Event.TIMEOUT]
    freed = rollout(fidelity, policy, POCKET, DEFAULT)
    assert freed.event.tolist() == [Event.REACHED_TARGET]
    assert freed.min_clearance_m[0] >= DEFAULT.env.clearance_m


def test_the_stack_is_built_with_the_rule_only_where_a_filter_guards():
    assert build_stack(DEFAULT, "F0").pocket_rule == _rule()
    assert build_stack(config(**{"filter.pocket_escape": False}), "F1").pocket_rule is None
    assert build_stack(config(**{"filter.mode": "none"}), "F1").pocket_rule is None


def test_the_setting_is_validated_by_name():
    with pytest.raises(Exception, match="filter.pocket_escape"):
        config(**{"filter.pocket_escape": 1})


coordinate = st.floats(0.0, 25.0, allow_nan=False)
component = st.floats(-0.5, 0.5, allow_nan=False)


@given(st.tuples(coordinate, coordinate), st.lists(st.tuples(coordinate, coordinate), min_size=1, max_size=6),
       st.tuples(component, component))
def test_the_rule_keeps_the_speed_and_only_swaps_in_a_tangent(position, boulders, w_nom):
    rule = _rule()
    p, b, w = np.array([position]), np.array([boulders]), np.array([w_nom])
    out = rule.apply(p, b, w)
    assert np.all(np.isfinite(out))
    np.testing.assert_allclose(np.hypot(*out.T), np.hypot(*w.T), rtol=1e-12, atol=1e-15)
    if not np.array_equal(out, w):
        # It acted: the new direction is tangent to one guarded circle within reach (so that
        # disk's CBF row holds with zero motion into it) and points away from a wall.
        rel = p[:, None, :] - b  # (1, k, 2)
        gap = np.hypot(*rel[0].T) - rule.radius_m
        tangent = np.abs(rel[0] @ out[0]) <= 1e-9 * np.hypot(*rel[0].T) * max(np.hypot(*out[0]), 1e-12)
        assert np.any(tangent & (gap < rule.near_m))


def test_no_boulders_no_change():
    w = np.array([[0.3, -0.4]])
    np.testing.assert_array_equal(escape_pockets(np.array([[1.0, 1.0]]), np.zeros((1, 0, 2)), w, 2.0, 0.1, 25.0, 0.5), w)


@pytest.mark.parametrize("pocket_escape", [True, False])
def test_the_single_env_and_the_batched_env_decide_with_the_factorys_stack(pocket_escape):
    """One path at F0: the single env (``single_env``, the wrapper) and ``MarsRoverVecEnv`` decide
    with the stack ``build_stack`` builds, pocket rule included, so the pocket frees (or, with the
    rule off, holds) the rover in all three exactly as in the F0 rollout."""
    from marsnav.compose.filtered_env import SafetyFilterWrapper, single_env
    from marsnav.compose.rover_vec_env import MarsRoverVecEnv
    from marsnav.env.rover_env import MarsRoverEnv

    system = config(**{"filter.pocket_escape": pocket_escape})
    factory = build_stack(system, "F0")
    single = single_env(system)
    wrapped = SafetyFilterWrapper(MarsRoverEnv(config=system.env), deployment_filter(), pocket_escape=pocket_escape)
    batched = MarsRoverVecEnv(1, safety_filter=deployment_filter(), config=system.env, pocket_escape=pocket_escape)
    assert single.stack.pocket_rule == wrapped.stack.pocket_rule == batched.stack.pocket_rule == factory.pocket_rule
    episode = rollout("F0", StraightLinePolicy(), POCKET, system, record_trajectories=True)
    expected = Event.REACHED_TARGET if pocket_escape else Event.TIMEOUT
    assert episode.event.tolist() == [expected]
    obs = batched.reset_to(POCKET)
    for env in (single, wrapped):
        env.reset(options={"scenario": POCKET[0]})
    trail, event, done = [POCKET.rover[0]], None, False
    while not done:
        action = StraightLinePolicy().act(obs)
        obs, _, dones, infos = batched.step(action)
        steps = [env.step(action[0]) for env in (single, wrapped)]
        assert steps[0][0].tobytes() == steps[1][0].tobytes()
        done = bool(dones[0])
        trail.append(single.unwrapped.position)
        if done:
            event = infos[0]["event"]
            assert steps[0][4]["event"] == steps[1][4]["event"] == event
        else:
            assert steps[0][0].tobytes() == obs[0].tobytes()
    assert event == Event(expected).label
    np.testing.assert_array_equal(np.array(trail), episode.trajectories[0])
