"""Every rule of DESIGN.md §2, with its edge, for the single env."""

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from hypothesis import given
from hypothesis import strategies as st

import marsnav  # noqa: F401  (registers the env)
from marsnav.env import (
    EnvConfig,
    MarsRoverEnv,
    Scenario,
    nearest_obstacle,
    sample_scenario,
    sample_scenarios,
)
from marsnav.env.config import RewardConfig

BOULDERS = np.array([[5.0, 5.0], [20.0, 20.0], [5.0, 20.0], [20.0, 5.0], [12.5, 20.0], [12.5, 5.0]])


def scenario(rover=(12.5, 12.5), target=(2.0, 12.5), boulders=BOULDERS):
    return Scenario(rover, target, boulders)


def env_at(rover, target=(2.0, 12.5), boulders=BOULDERS, **kwargs):
    env = MarsRoverEnv(**kwargs)
    obs, info = env.reset(seed=0, options={"scenario": scenario(rover, target, boulders)})
    return env, obs, info


# -- registration and the Gymnasium contract ---------------------------------------------------
def test_gymnasium_make_and_check_env():
    env = gym.make("marsnav/MarsRover-v0")
    check_env(env.unwrapped)
    obs, info = env.reset(seed=1)
    assert obs.dtype == np.float32 and obs.shape == (7,)
    assert isinstance(info["scenario"], Scenario)
    assert env.observation_space.contains(obs)


def test_reset_with_scenario_sets_it_exactly():
    s = scenario()
    env = MarsRoverEnv()
    obs, info = env.reset(options={"scenario": s})
    assert info["scenario"] == s
    np.testing.assert_array_equal(obs[:4], np.float32([12.5, 12.5, 2.0, 12.5]))


def test_same_seed_same_scenario_different_seed_different():
    a = MarsRoverEnv().reset(seed=7)[1]["scenario"]
    b = MarsRoverEnv().reset(seed=7)[1]["scenario"]
    c = MarsRoverEnv().reset(seed=8)[1]["scenario"]
    assert a == b and a != c


# -- observation -------------------------------------------------------------------------------
def test_observation_is_distance_to_edge_and_unit_direction_to_centre():
    env, obs, _ = env_at((12.5, 8.0))  # nearest boulder (12.5, 5): 3 m to the centre
    assert obs[4] == pytest.approx(2.0)
    np.testing.assert_allclose(obs[5:], [0.0, -1.0], atol=1e-7)


def test_nearest_obstacle_batched_matches_single():
    rng = np.random.default_rng(0)
    positions = rng.uniform(0, 25, size=(50, 2))
    boulders = np.broadcast_to(BOULDERS, (50, 6, 2))
    d, u = nearest_obstacle(positions, boulders)
    for i in range(50):
        di, ui = nearest_obstacle(positions[i], BOULDERS)
        assert d[i] == di and np.array_equal(u[i], ui)
    np.testing.assert_allclose(np.linalg.norm(u, axis=-1), 1.0)


def test_nearest_obstacle_on_a_centre_is_finite():
    d, u = nearest_obstacle(np.array([5.0, 5.0]), BOULDERS)
    assert d == -1.0 and np.all(np.isfinite(u)) and np.linalg.norm(u) == 1.0


# -- dynamics and actions ----------------------------------------------------------------------
@given(st.floats(-10, 10), st.floats(-10, 10))
def test_step_moves_half_a_metre_along_the_normalised_action(ax, ay):
    env, _, _ = env_at((12.5, 12.5))
    obs, *_ = env.step(np.array([ax, ay]))
    moved = obs[:2].astype(np.float64) - 12.5
    if ax == 0 and ay == 0:
        assert np.all(moved == 0)  # a zero action means "stay"
    else:
        assert np.linalg.norm(moved) == pytest.approx(0.5, abs=1e-5)
        angle = np.arctan2(ay, ax)  # exact even for subnormal components
        np.testing.assert_allclose(moved / 0.5, [np.cos(angle), np.sin(angle)], atol=2e-5)


@pytest.mark.parametrize("bad", [[np.nan, 0.0], [0.0, np.inf], [-np.inf, 1.0]])
def test_non_finite_action_raises_naming_it(bad):
    env, _, _ = env_at((12.5, 12.5))
    with pytest.raises(ValueError, match="action"):
        env.step(np.array(bad))


def test_wrong_shaped_action_raises():
    env, _, _ = env_at((12.5, 12.5))
    with pytest.raises(ValueError, match="action"):
        env.step(np.array([1.0, 0.0, 0.0]))


# -- ends, with their edges --------------------------------------------------------------------
def test_target_square_corner_counts():
    env, _, _ = env_at((3.5, 13.5), target=(2.0, 12.5))  # one step left lands on the corner (3, 13.5)
    _, _, terminated, truncated, info = env.step(np.array([-1.0, 0.0]))
    assert (terminated, truncated, info["event"]) == (True, False, "reached_target")


def test_just_outside_target_square_does_not_count():
    env, _, _ = env_at((3.5 + 1e-9, 13.5))
    _, _, terminated, _, info = env.step(np.array([-1.0, 0.0]))
    assert not terminated and info["event"] == "none"


def test_exactly_two_metres_from_a_boulder_centre_is_not_a_hit():
    env, _, _ = env_at((12.5, 7.5))  # boulder at (12.5, 5): 2.5 m; one step down is 2.0 m
    obs, _, terminated, _, info = env.step(np.array([0.0, -1.0]))
    assert obs[4] == pytest.approx(1.0) and not terminated and info["event"] == "none"


def test_closer_than_two_metres_is_a_collision():
    env, _, _ = env_at((12.5, 7.5 - 1e-9))
    _, reward, terminated, _, info = env.step(np.array([0.0, -1.0]))
    assert terminated and info["event"] == "collision" and reward < -RewardConfig().collision_penalty / 2


@pytest.mark.parametrize("start,action,expected", [
    ((0.3, 12.0), (-1.0, 0.0), "out_of_bounds"),
    ((0.5, 12.0), (-1.0, 0.0), "none"),         # x = 0 exactly is still on the map
    ((24.7, 12.0), (1.0, 0.0), "out_of_bounds"),
    ((12.0, 24.5), (0.0, 1.0), "none"),         # y = 25 exactly is still on the map
])
def test_map_edges(start, action, expected):
    env, _, _ = env_at(start)
    *_, info = env.step(np.array(action))
    assert info["event"] == expected


def test_precedence_collision_before_out_of_bounds_before_target():
    # A boulder at the map edge and the target overlapping the same spot: collision wins.
    boulders = np.array([[0.5, 12.0], [20.0, 20.0]])
    env, _, _ = env_at((0.3, 12.0), target=(0.5, 12.0), boulders=boulders)
    *_, info = env.step(np.array([-1.0, 0.0]))
    assert info["event"] == "collision"
    # Off the map inside the target square: out_of_bounds wins over reached_target.
    env, _, _ = env_at((0.3, 12.0), target=(0.5, 12.0), boulders=np.array([[20.0, 20.0]]))
    *_, info = env.step(np.array([-1.0, 0.0]))
    assert info["event"] == "out_of_bounds"


def test_step_200_truncates_and_199_does_not():
    env, _, _ = env_at((12.5, 12.5))
    for step in range(1, 201):
        _, _, terminated, truncated, info = env.step(np.zeros(2))  # stay put
        assert not terminated
        assert truncated == (step == 200)
        assert info["event"] == ("timeout" if step == 200 else "none")
        assert info["steps"] == step


def test_max_steps_is_a_parameter():
    env, _, _ = env_at((12.5, 12.5), max_steps=3)
    results = [env.step(np.zeros(2))[3] for _ in range(3)]
    assert results == [False, False, True]


# -- reward ------------------------------------------------------------------------------------
def test_reward_terms():
    w = RewardConfig()
    env, _, _ = env_at((12.5, 12.5))
    _, toward, *_ = env.step(np.array([-1.0, 0.0]))  # straight at the target
    assert toward == pytest.approx(w.progress - w.step_penalty)
    _, away, *_ = env.step(np.array([1.0, 0.0]))
    assert away == pytest.approx(-w.progress - w.step_penalty)
    _, stay, *_ = env.step(np.zeros(2))
    assert stay == pytest.approx(-w.step_penalty)
    env, _, _ = env_at((3.5, 12.5))
    _, arrive, *_ = env.step(np.array([-1.0, 0.0]))
    assert arrive == pytest.approx(w.progress - w.step_penalty + w.success_bonus)


def test_correction_penalty_is_paid_for_a_filtered_velocity():
    w = RewardConfig(correction_penalty=0.5)
    env, _, _ = env_at((12.5, 12.5), reward=w)
    _, r, *_ = env.step_velocity(np.zeros(2), nominal_velocity=np.array([0.5, 0.0]))
    assert r == pytest.approx(-w.step_penalty - 0.5 * 1.0)


# -- placement ---------------------------------------------------------------------------------
@given(st.integers(0, 2**32 - 1))
def test_sampled_scenarios_satisfy_every_placement_rule(seed):
    s = sample_scenario(np.random.default_rng(seed))
    assert s.num_boulders == 6 and s.violations() == []


def test_batched_sampling_satisfies_the_rules_and_is_deterministic():
    a = sample_scenarios(np.random.default_rng(5), 2000)
    b = sample_scenarios(np.random.default_rng(5), 2000)
    assert np.array_equal(a.boulders, b.boulders) and np.array_equal(a.rover, b.rover)
    assert all(s.violations() == [] for s in a)


def test_every_rule_is_a_parameter():
    env = MarsRoverEnv(num_boulders=3, boulder_radius_m=0.5, speed_m_s=0.25, map_size_m=30.0)
    obs, info = env.reset(seed=0)
    assert info["scenario"].num_boulders == 3
    config = EnvConfig(num_boulders=3, boulder_radius_m=0.5, speed_m_s=0.25, map_size_m=30.0)
    assert info["scenario"].violations(config) == []
    obs2, *_ = env.step(np.array([1.0, 0.0]))
    assert obs2[0] - obs[0] == pytest.approx(0.25)


def test_unsatisfiable_configuration_fails_fast_with_a_clear_error():
    with pytest.raises(ValueError, match="cannot place 30 boulders"):
        MarsRoverEnv(num_boulders=30).reset(seed=0)
    with pytest.raises(ValueError, match="could not place 12 boulders"):
        sample_scenario(np.random.default_rng(0), num_boulders=12, max_placement_restarts=3)


def test_unknown_rule_is_named():
    with pytest.raises(TypeError, match="boulders_count"):
        MarsRoverEnv(boulders_count=3)


@pytest.mark.parametrize("kwargs,match", [
    ({"rover": [1.0, 2.0, 3.0], "target": [1, 2], "boulders": BOULDERS}, r"rover must have shape \(2,\)"),
    ({"rover": [1.0, 2.0], "target": [1, 2], "boulders": [1.0, 2.0]}, r"boulders must have shape \(k, 2\)"),
    ({"rover": [1.0, np.nan], "target": [1, 2], "boulders": BOULDERS}, "rover must be finite"),
    ({"rover": [1.0, 2.0], "target": "here", "boulders": BOULDERS}, "target must be numeric"),
])
def test_wrong_shaped_scenario_is_rejected(kwargs, match):
    with pytest.raises(ValueError, match=match):
        Scenario(**kwargs)


def test_scenario_round_trips_through_a_dict():
    s = sample_scenario(np.random.default_rng(3))
    assert Scenario.from_dict(s.to_dict()) == s
    with pytest.raises(ValueError, match="boulders"):
        Scenario.from_dict({"rover": [1, 2], "target": [3, 4]})


def test_option_scenario_must_be_a_scenario():
    with pytest.raises(TypeError, match="Scenario"):
        MarsRoverEnv().reset(options={"scenario": {"rover": [1, 2]}})


# -- rendering ---------------------------------------------------------------------------------
def test_rgb_array_render_shows_the_map():
    env = MarsRoverEnv(render_mode="rgb_array")
    obs, _ = env.reset(seed=2)
    for _ in range(5):
        obs, *_ = env.step(obs[2:4] - obs[:2])
    frame = env.render()
    env.close()
    assert frame.dtype == np.uint8 and frame.ndim == 3 and frame.shape[2] == 3
    assert len(np.unique(frame.reshape(-1, 3), axis=0)) > 50  # a picture, not a blank canvas


def test_bad_render_mode_is_rejected():
    with pytest.raises(ValueError, match="render_mode"):
        MarsRoverEnv(render_mode="ascii")


def test_import_marsnav_loads_no_torch():
    """The deployed path (ROS nodes, .npz policies) must not need torch or SB3."""
    import subprocess
    import sys

    code = ("import sys, marsnav, marsnav.system, marsnav.loop.closed_loop, marsnav.loop.plants, "
            "marsnav.controllers; "
            "print(sorted(m for m in ('torch', 'stable_baselines3') if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"


def test_a_margin_of_half_the_map_leaves_no_room_for_placement_or_the_filter() -> None:
    """One rule for both margins kept from every side of the map (env.config.no_room)."""
    from marsnav.env.config import ConfigError, EnvConfig
    from marsnav.safety import CBFFilter

    with pytest.raises(ConfigError, match=r"env.placement_margin_m.*leaves no room on a 25.0 m map; use a margin below 12.5"):
        EnvConfig(placement_margin_m=12.5)
    rows = {"boulder_radius_m": 1.0, "clearance_m": 1.0, "gamma": 0.5, "dt_s": 1.0, "speed_m_s": 0.5, "map_size_m": 25.0}
    with pytest.raises(ValueError, match=r"wall_margin_m=12.5 leaves no room on a 25.0 m map"):
        CBFFilter(wall_margin_m=12.5, **rows)
    assert CBFFilter(wall_margin_m=12.4, **rows).wall_margin_m == 12.4
