"""The filter in the loop: the single-env wrapper, the batched env, and the campaign smoke test."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from support import ASSIGNMENT, DEFAULT, assignment_filter, config, deployment_filter

import marsnav  # noqa: F401  (registers the env)
from marsnav.compose import rollout
from marsnav.compose.filtered_env import SafetyFilterWrapper
from marsnav.compose.rover_vec_env import MarsRoverVecEnv
from marsnav.controllers.nominal import RandomDirectionPolicy, StraightLinePolicy
from marsnav.env import EnvConfig, MarsRoverEnv, sample_scenarios
from marsnav.env.rules import Event

NO_FILTER = config(**{"filter.mode": "none"})


def _episode_single(scenario, actions, flt):
    env = SafetyFilterWrapper(MarsRoverEnv(), flt)
    obs, _ = env.reset(options={"scenario": scenario})
    record = [(obs, 0.0, False, None, None)]
    for action in actions:
        obs, reward, terminated, truncated, info = env.step(action)
        record.append((obs, reward, terminated or truncated, info["filter_active"], info["correction_norm"]))
        if terminated or truncated:
            return record, info["event"]
    return record, None


def test_wrapper_and_vec_env_give_identical_trajectories():
    n, steps = 12, 60
    rng = np.random.default_rng(3)
    scenarios = sample_scenarios(rng, n)
    # aim at the nearest boulder half of the time so the filter really acts
    actions = rng.normal(size=(steps, n, 2))
    actions[:, : n // 2] = scenarios.boulders[None, : n // 2, 0] - scenarios.rover[None, : n // 2]
    flt = assignment_filter()
    venv = MarsRoverVecEnv(n, safety_filter=flt)
    obs = venv.reset_to(scenarios)
    vec = {i: [(obs[i], 0.0, False, None, None)] for i in range(n)}
    done_at = {}
    for t in range(steps):
        obs, rewards, dones, infos = venv.step(actions[t])
        for i in range(n):
            if i in done_at:
                continue
            o = infos[i]["terminal_observation"] if dones[i] else obs[i]
            vec[i].append((o, float(rewards[i]), bool(dones[i]), infos[i]["filter_active"],
                           infos[i]["correction_norm"]))
            if dones[i]:
                done_at[i] = infos[i]["event"]
    active_steps = 0
    for i in range(n):
        single, event = _episode_single(scenarios[i], actions[:, i], flt)
        assert event == done_at.get(i)
        assert len(single) == len(vec[i])
        for (o1, r1, d1, a1, c1), (o2, r2, d2, a2, c2) in zip(single, vec[i]):
            assert o1.tobytes() == o2.tobytes()
            assert np.float32(r1) == np.float32(r2) and d1 == d2 and a1 == a2 and c1 == c2
            active_steps += bool(a1)
    assert active_steps > 10  # the comparison covered corrected steps, not only nominal ones


def test_wrapper_reports_interventions_and_moves_by_the_safe_velocity():
    env = SafetyFilterWrapper(gym.make("marsnav/MarsRover-v0"), assignment_filter())
    env.reset(seed=0)
    base = env.unwrapped
    boulder = base.scenario.boulders[0]
    infos = []
    for _ in range(60):
        before = base.position
        _, _, terminated, truncated, info = env.step(boulder - before)
        infos.append(info)
        moved = base.position - before  # Δt = 1 s: the displacement is the velocity used
        assert np.linalg.norm(moved) <= 0.5 + 1e-12
        w_nom = 0.5 * (boulder - before) / np.linalg.norm(boulder - before)
        assert info["correction_norm"] == pytest.approx(np.linalg.norm(moved - w_nom), abs=1e-12)
        assert info["filter_active"] == (info["correction_norm"] > 0)
        if terminated or truncated:
            break
    assert any(i["filter_active"] for i in infos) and not any(i["event"] == "collision" for i in infos)
    assert np.linalg.norm(base.position - boulder) >= 2.0
    assert all(isinstance(i["filter_active"], bool) and isinstance(i["correction_norm"], float) for i in infos)


def test_wrapper_refuses_a_filter_for_another_env():
    with pytest.raises(ValueError, match="dt_s"):
        SafetyFilterWrapper(MarsRoverEnv(), assignment_filter(**{"env.dt_s": 0.5}))
    with pytest.raises(ValueError, match="speed_m_s"):
        SafetyFilterWrapper(MarsRoverEnv(speed_m_s=0.3), assignment_filter())
    SafetyFilterWrapper(MarsRoverEnv(speed_m_s=0.3), assignment_filter(**{"env.speed_m_s": 0.3}))
    with pytest.raises(ValueError, match="MarsRoverEnv"):
        SafetyFilterWrapper(gym.make("CartPole-v1"), assignment_filter())


def test_without_a_filter_the_env_is_unchanged():
    rng = np.random.default_rng(5)
    scenarios = sample_scenarios(rng, 4)
    actions = rng.normal(size=(30, 4, 2))
    plain, filtered = MarsRoverVecEnv(4), MarsRoverVecEnv(4, safety_filter=assignment_filter())
    plain.reset_to(scenarios)
    filtered.reset_to(scenarios)
    # far from everything the filter passes the nominal through: both envs agree until it acts
    obs_p, *_ = plain.step(actions[0])
    obs_f, _, _, infos = filtered.step(actions[0])
    inactive = np.array([not i["filter_active"] for i in infos])
    assert np.array_equal(obs_p[inactive], obs_f[inactive])


CAMPAIGN_N = 10_000


@pytest.mark.parametrize("policy", [RandomDirectionPolicy(seed=11), StraightLinePolicy()],
                         ids=["random", "straight_line"])
def test_campaign_smoke_no_collision_no_out_of_bounds(policy):
    scenarios = sample_scenarios(np.random.default_rng(2026), CAMPAIGN_N)
    episodes = rollout("F0", policy, scenarios, ASSIGNMENT)
    counts = episodes.counts()
    assert counts["collision"] == 0 and counts["out_of_bounds"] == 0, counts
    assert np.min(episodes.min_clearance_m) >= 1.0  # the clearance held at every 1 Hz sample
    assert sum(counts.values()) == CAMPAIGN_N
    if isinstance(policy, StraightLinePolicy):
        # the filtered straight line reaches most targets; the rest is the CBF deadlock
        assert counts["reached_target"] > 0.9 * CAMPAIGN_N
        assert counts["timeout"] == CAMPAIGN_N - counts["reached_target"]


def test_straight_line_deadlocks_when_boulder_and_target_are_collinear():
    """The CBF deadlock the literature warns about: heading straight at the target through a
    boulder's centre, the minimal correction has no sideways component, so the rover brakes
    geometrically towards the guarded circle and stalls there until the timeout."""
    from marsnav.env import Scenario, ScenarioBatch

    scenario = Scenario(rover=[5.0, 12.5], target=[20.0, 12.5], boulders=[[12.5, 12.5]])
    assert scenario.violations(EnvConfig(num_boulders=1)) == []
    one_boulder = ASSIGNMENT.replace(**{"env.num_boulders": 1})
    episodes = rollout("F0", StraightLinePolicy(), ScenarioBatch.stack([scenario]), one_boulder,
                       record_trajectories=True)
    assert episodes.event[0] == Event.TIMEOUT
    end = episodes.trajectories[0][-1]
    assert end[1] == 12.5 and 12.5 - 2.0 - 1e-6 <= end[0] <= 12.5 - 2.0
    # a hair off the line, the same policy slides round the boulder and arrives
    tilted = Scenario(rover=[5.0, 12.4], target=[20.0, 12.5], boulders=[[12.5, 12.5]])
    episodes = rollout("F0", StraightLinePolicy(), ScenarioBatch.stack([tilted]), one_boulder)
    assert episodes.event[0] == Event.REACHED_TARGET


def test_without_the_filter_the_same_campaign_does_collide():
    """The smoke test above is not vacuous: the same policies unfiltered do hit boulders."""
    scenarios = sample_scenarios(np.random.default_rng(2026), 2000)
    counts = rollout("F0", StraightLinePolicy(), scenarios, NO_FILTER).counts()
    assert counts["collision"] > 0


def test_deployment_filter_campaign_keeps_the_physical_radius():
    scenarios = sample_scenarios(np.random.default_rng(9), 2000)
    flt = deployment_filter()
    episodes = rollout("F0", StraightLinePolicy(), scenarios, DEFAULT)
    counts = episodes.counts()
    assert counts["collision"] == 0 and counts["out_of_bounds"] == 0
    # samples keep the guarded radius, segments the physical one (the sag term of the margin)
    assert np.min(episodes.min_clearance_m) >= flt.clearance_m - 1e-9
    assert np.min(episodes.min_segment_clearance_m) >= flt.guarded_radius_m - 1.0 - 0.0122
    assert counts["reached_target"] > 0.8 * len(scenarios)


@pytest.mark.slow
@pytest.mark.parametrize("system", [ASSIGNMENT, DEFAULT], ids=["assignment", "deployment"])
def test_large_campaign_no_collision_no_out_of_bounds(system):
    scenarios = sample_scenarios(np.random.default_rng(77), 100_000)
    for policy in (RandomDirectionPolicy(seed=5), StraightLinePolicy()):
        counts = rollout("F0", policy, scenarios, system).counts()
        assert counts["collision"] == 0 and counts["out_of_bounds"] == 0, counts
