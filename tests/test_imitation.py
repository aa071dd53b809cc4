"""The tangent planner (the baseline and teacher) and behaviour cloning (marsnav.policy.imitation)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from support import DEFAULT

from marsnav.compose import rollout, tangent_policy
from marsnav.env import sample_scenarios
from marsnav.env.observation import ASSIGNMENT_OBSERVATION, build_observation
from marsnav.env.rules import nearest_obstacle
from marsnav.policy.evaluation import held_out

R = DEFAULT.derived.guarded_radius_m


def _obs(rover, target, boulders):
    rover, boulders = np.array([rover], float), np.array([boulders], float)
    d, u = nearest_obstacle(rover, boulders, DEFAULT.env.boulder_radius_m)
    return build_observation(ASSIGNMENT_OBSERVATION, rover, np.zeros(1), np.array([target], float), d, u)


def _angle(a, b):
    return math.degrees(math.atan2(a[0] * b[1] - a[1] * b[0], a[0] * b[0] + a[1] * b[1]))


def test_clear_path_aims_at_the_nearest_point_of_the_target_square():
    out = tangent_policy(DEFAULT).act(_obs([3.0, 3.0], [20.0, 10.0], [[3.0, 20.0]]))[0]
    # the square [19, 21] x [9, 11]: its nearest point to (3, 3) is its corner (19, 9)
    assert _angle(out, [16.0, 6.0]) == pytest.approx(0.0, abs=1e-9)


def test_a_blocking_boulder_is_rounded_along_the_tangent_on_the_target_side():
    # Boulder on the line, a little to the right (below) of it: the planner passes on the left.
    rover, target, centre = np.array([2.0, 12.0]), np.array([22.0, 12.0]), np.array([12.0, 11.0])
    out = tangent_policy(DEFAULT).act(_obs(rover, target, [centre]))[0]
    to_centre = centre - rover
    expected = math.degrees(math.asin(R / np.linalg.norm(to_centre)))
    assert _angle(to_centre, out) == pytest.approx(expected, abs=1e-5)  # float32 observation; left
    assert out[1] > 0


def test_the_planner_is_a_safe_fast_baseline_with_the_filter():
    """With its filter the planner never collides; it beats going straight (which stalls on
    boulders in its way) on the training's held-out scenarios."""
    from marsnav.controllers import StraightLinePolicy

    tangent = held_out(tangent_policy(DEFAULT), DEFAULT, 300, 20250777, "F0")
    straight = held_out(StraightLinePolicy(), DEFAULT, 300, 20250777, "F0")
    assert tangent["collision_rate"] == 0 and tangent["success_rate"] == 1.0
    assert tangent["time_ratio_mean"] < straight["time_ratio_mean"]


def test_without_a_filter_the_planner_rounds_the_disks_the_deployment_filter_guards():
    """No filter corrects it, so it keeps the deployment clearance, not the env's bare 2 m rule:
    without a filter, it never collides on its own."""
    unfiltered = DEFAULT.replace(**{"filter.mode": "none"})
    assert tangent_policy(unfiltered).radius_m == DEFAULT.derived.guarded_radius_m
    assert tangent_policy(DEFAULT.replace(**{"filter.mode": "assignment"})).radius_m == DEFAULT.env.guarded_radius_m
    alone = held_out(tangent_policy(unfiltered), unfiltered, 300, 20250777, "F0")
    assert alone["collision_rate"] == 0


def test_single_observation_gives_one_direction():
    obs = _obs([3.0, 3.0], [20.0, 10.0], [[3.0, 20.0]])[0]
    assert tangent_policy(DEFAULT).act(obs).shape == (2,)


def test_cloning_reproduces_the_teacher(tmp_path):
    """A short DAgger run: the clone's directions stay within a few degrees of the teacher's
    on scenarios it never saw, and it drives them as safely."""
    pytest.importorskip("stable_baselines3")
    from marsnav.policy.imitation import clone
    from marsnav.policy.train import TrainSettings, build_model, make_env

    settings = TrainSettings(n_envs=16, n_steps=64, batch_size=256, imitation_steps=80, imitation_epochs=8)
    env = make_env(settings, DEFAULT)
    model = build_model(settings, env, DEFAULT.env)
    teacher = tangent_policy(DEFAULT)
    report = clone(model, env, teacher, settings.observation_names, settings.imitation_rounds,
                   settings.imitation_steps, settings.imitation_action_norm, settings.imitation_epochs, seed=0)
    assert report.transitions == (1280, 2560, 3840)
    assert all(math.isfinite(loss) for loss in report.loss)

    class Clone:
        observation_names = settings.observation_names

        def act(self, obs):
            return model.predict(obs, deterministic=True)[0]

    scenarios = sample_scenarios(np.random.default_rng(5), 100, DEFAULT.env)
    driven = rollout("F0", Clone(), scenarios, DEFAULT, record_trajectories=True)
    assert driven.counts()["collision"] == 0
    # Compare the two on the clone's own first observations.
    obs = _obs_batch(scenarios)
    a, b = Clone().act(obs), teacher.act(obs)
    error = np.degrees(np.abs(np.angle((a[:, 0] + 1j * a[:, 1]) / (b[:, 0] + 1j * b[:, 1]))))
    assert np.median(error) < 5.0


def _obs_batch(scenarios):
    d, u = nearest_obstacle(scenarios.rover, scenarios.boulders, DEFAULT.env.boulder_radius_m)
    return build_observation(ASSIGNMENT_OBSERVATION, scenarios.rover, np.zeros(len(scenarios)),
                             scenarios.target, d, u)


def test_imitation_settings_are_validated():
    from marsnav.policy.train import TrainSettings

    with pytest.raises(ValueError, match="imitate"):
        TrainSettings(imitate="oracle")
    with pytest.raises(ValueError, match="imitation_action_norm"):
        TrainSettings(imitation_action_norm=6.0)
    TrainSettings(imitate="", imitation_rounds=0)  # no teacher: its settings do not matter
