"""The batched env: exactly the single env's rules, and Stable-Baselines3's VecEnv semantics."""

import numpy as np
import pytest
from stable_baselines3.common.vec_env import VecEnv
from support import assignment_filter, config

from marsnav.compose import rollout
from marsnav.compose.rover_vec_env import MarsRoverVecEnv
from marsnav.controllers import StraightLinePolicy
from marsnav.env import DEFAULT_CONFIG, Event, MarsRoverEnv, sample_scenarios

N_SCENARIOS = 100
"""25 per noise level: every outcome occurs (seeds 11 and 12: 48 reached_target, 32 collision,
4 out_of_bounds, 16 timeout) in about 8,600 single-env steps. The single env (one rover per
Python call, ~0.6 ms a step) is the cost: the 1,000 scenarios of the slow run take a minute."""


def noisy_actions(rng, obs, noise):
    """Towards the target plus noise: every outcome occurs (targets, hits, exits, timeouts)."""
    return (obs[..., 2:4] - obs[..., :2]) / 10.0 + rng.normal(scale=noise, size=obs[..., :2].shape)


@pytest.mark.parametrize("n_scenarios", [N_SCENARIOS, pytest.param(1000, marks=pytest.mark.slow)])
def test_same_scenarios_and_actions_give_the_same_trajectories_as_the_single_env(n_scenarios):
    scenarios = sample_scenarios(np.random.default_rng(11), n_scenarios)
    rng = np.random.default_rng(12)
    noise = np.repeat([0.05, 0.5, 2.0, 20.0], n_scenarios // 4)[:, None]
    venv = MarsRoverVecEnv(n_scenarios, seed=0)
    obs = venv.reset_to(scenarios)
    singles = [MarsRoverEnv() for _ in range(n_scenarios)]
    single_obs = np.stack([e.reset(options={"scenario": s})[0] for e, s in zip(singles, scenarios)])
    np.testing.assert_array_equal(obs, single_obs)
    live = np.ones(n_scenarios, dtype=bool)
    events = {}
    for _ in range(DEFAULT_CONFIG.max_steps):
        actions = noisy_actions(rng, obs, noise)
        obs, rewards, dones, infos = venv.step(actions)
        rows = np.flatnonzero(live)
        results = [singles[i].step(actions[i]) for i in rows]
        # Compared all live rows at once: the same checks as one assertion per rover, cheaper.
        final = np.stack([infos[i]["terminal_observation"] if dones[i] else obs[i] for i in rows])
        np.testing.assert_array_equal(final, np.stack([o for o, *_ in results]))
        assert np.array_equal(rewards[rows], np.float32([r for _, r, *_ in results]))
        assert np.array_equal(dones[rows], [terminated or truncated for _, _, terminated, truncated, _ in results])
        for i, (_, _, _, truncated, info) in zip(rows.tolist(), results):
            if dones[i]:
                assert infos[i]["event"] == info["event"] and infos[i]["steps"] == info["steps"]
                assert infos[i]["TimeLimit.truncated"] == truncated
                assert infos[i]["scenario"] == scenarios[i]
                events[info["event"]] = events.get(info["event"], 0) + 1
                live[i] = False
        if not live.any():
            break
    assert not live.any()
    assert set(events) == {"reached_target", "collision", "out_of_bounds", "timeout"}, events


def test_is_an_sb3_vecenv_with_auto_reset():
    venv = MarsRoverVecEnv(8, seed=3)
    assert isinstance(venv, VecEnv)
    obs = venv.reset()
    assert obs.shape == (8, 7) and obs.dtype == np.float32
    assert all(venv.observation_space.contains(o) for o in obs)
    first = [venv.scenario(i) for i in range(8)]
    for _ in range(400):
        obs, rewards, dones, infos = venv.step(np.tile([1.0, 0.0], (8, 1)))  # all drive east
        if dones.any():
            break
    i = int(np.flatnonzero(dones)[0])
    assert "terminal_observation" in infos[i]
    assert venv.scenario(i) != first[i]  # a fresh scenario
    np.testing.assert_array_equal(obs[i, :2], venv.scenario(i).rover.astype(np.float32))


def test_seed_gives_the_same_stream_of_scenarios():
    a, b = MarsRoverVecEnv(4, seed=9), MarsRoverVecEnv(4, seed=9)
    np.testing.assert_array_equal(a.reset(), b.reset())
    c = MarsRoverVecEnv(4)
    c.seed(9)
    np.testing.assert_array_equal(c.reset(), a.observe())


def test_non_finite_actions_raise_naming_them():
    venv = MarsRoverVecEnv(2, seed=0)
    venv.reset()
    with pytest.raises(ValueError, match="actions must be finite"):
        venv.step(np.array([[1.0, 0.0], [np.nan, 0.0]]))
    with pytest.raises(ValueError, match=r"actions must have shape \(2, 2\)"):
        venv.step(np.zeros((3, 2)))


def test_reset_to_checks_the_scenarios():
    venv = MarsRoverVecEnv(3, seed=0)
    with pytest.raises(ValueError, match="needs 3 scenarios"):
        venv.reset_to(sample_scenarios(np.random.default_rng(0), 2))


def test_rollout_f0_matches_the_vec_env():
    scenarios = sample_scenarios(np.random.default_rng(21), 64)
    batch = rollout("F0", StraightLinePolicy(), scenarios, config(**{"filter.mode": "none"}))
    venv = MarsRoverVecEnv(64, seed=0)
    obs = venv.reset_to(scenarios)
    done_at = np.zeros(64, dtype=int)
    events = [None] * 64
    for step in range(1, 201):
        obs, _, dones, infos = venv.step(StraightLinePolicy().act(obs))
        for i in np.flatnonzero(dones & (done_at == 0)):
            done_at[i], events[i] = step, infos[i]["event"]
    assert np.array_equal(batch.steps, done_at)
    assert [Event(e).label for e in batch.event] == events


def test_a_filter_for_another_time_step_is_refused():
    half_step = assignment_filter(**{"env.dt_s": 0.5})
    assert half_step.dt_s == 0.5
    with pytest.raises(ValueError, match="dt_s"):
        MarsRoverVecEnv(2, safety_filter=half_step)
    MarsRoverVecEnv(2, safety_filter=half_step, dt_s=0.5)  # consistent: accepted
