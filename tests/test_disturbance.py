"""Disturbances (the ``disturbance`` section, :mod:`marsnav.loop.disturbance`): the decision sees
the measured pose, the plant moves the true rover, the tracker judges the true pose.

Neutral settings insert nothing and change no bit; each wrapper at zero magnitude is the
undisturbed loop bit for bit; magnitudes are respected; draws are per scenario and seed; dropout
reuses the last measurement; latency runs the old command then the new one exactly; scale
factors are fixed per episode; the configuration refuses what cannot run, naming the key; a
policy's metadata never sets a disturbance; the F2 world carries the wheel friction.
"""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from support import DEFAULT

from marsnav.cli import main
from marsnav.compose import rollout
from marsnav.compose.episode import WorldMismatchError, run_episode
from marsnav.compose.factory import build_stack, tangent_policy
from marsnav.compose.fidelities import episode_limit, make_plant
from marsnav.controllers import StraightLinePolicy
from marsnav.env import ConfigError, rules
from marsnav.env.scenario import Scenario, ScenarioBatch, sample_scenarios
from marsnav.interfaces import Command
from marsnav.loop.closed_loop import Cycle, run_closed_loop
from marsnav.loop.disturbance import (
    DelayedActuation,
    PoseSensor,
    ScaledActuation,
    disturb,
    outward_normal,
    scenario_keys,
    uniform,
)
from marsnav.loop.plants import HolonomicPlant, UnicyclePlant, wrap_angle
from marsnav.loop.tracker import EpisodeBatch
from marsnav.sdf.check import check_world
from marsnav.sdf.reader import parse_world
from marsnav.sdf.world import SHIPPED_WORLD, read_scenario, wheel_friction_mismatch, world_sdf
from marsnav.sim.mjcf import build_mjcf
from marsnav.sim.plant import PhysicsPlant
from marsnav.system.config import SECTIONS, SystemConfig
from marsnav.system.safety_settings import conservative_config
from marsnav.system.sections import DisturbanceConfig
from marsnav.verification.shard import run_shard
from marsnav.verification.spec import (
    FILTER_DEPLOYMENT,
    FILTER_OFF,
    FILTER_TRAINING,
    PolicySpec,
    Row,
    Shard,
    row_config,
)

ALL_ZERO = {"disturbance": {"pose_noise_m": 0, "pose_bias_m": 0.0, "heading_noise_deg": 0.0,
                            "speed_scale_error": 0.0, "turn_rate_scale_error": 0.0, "command_latency_s": 0.0,
                            "pose_dropout": 0.0, "wheel_friction_scale": 1.0, "seed": 12345}}
"""Every disturbance key at its neutral value, explicitly (and a seed, which draws nothing)."""
SCENARIOS = sample_scenarios(np.random.default_rng(7), 6, DEFAULT.env)
SHORT = DEFAULT.replace(**{"env.max_steps": 40})
"""F0 episodes of at most 40 steps, F1 of at most 40·3 + 18 cycles: fast, and long enough to
round boulders."""


def first(n: int) -> ScenarioBatch:
    """The first ``n`` of ``SCENARIOS``."""
    return ScenarioBatch(SCENARIOS.rover[:n], SCENARIOS.target[:n], SCENARIOS.boulders[:n])


def disturbed(**settings: float) -> SystemConfig:
    """``SHORT`` with ``disturbance.<key>`` settings."""
    return SHORT.replace(**{f"disturbance.{k}": v for k, v in settings.items()})


def assert_same_batch(a: EpisodeBatch, b: EpisodeBatch) -> None:
    """Every array of two batches equal, bit for bit (trajectories and extras included)."""
    for f in dataclasses.fields(EpisodeBatch):
        x, y = getattr(a, f.name), getattr(b, f.name)
        if f.name == "trajectories":
            assert (x is None) == (y is None)
            if x is not None:
                assert len(x) == len(y) and all(np.array_equal(p, q) for p, q in zip(x, y)), f.name
        elif f.name == "extra":
            assert set(x) == set(y)
            for key in x:
                if isinstance(x[key], list):
                    assert len(x[key]) == len(y[key]) and all(
                        np.array_equal(p, q) for p, q in zip(x[key], y[key])), key
                else:
                    assert np.array_equal(x[key], y[key]), key
        else:
            assert np.array_equal(x, y), f.name


def batches_differ(a: EpisodeBatch, b: EpisodeBatch) -> bool:
    try:
        assert_same_batch(a, b)
    except AssertionError:
        return True
    return False


def cycles_of(fidelity: str, config: SystemConfig, scenarios: ScenarioBatch = SCENARIOS,
              policy=None) -> tuple[EpisodeBatch, list[Cycle]]:
    """A recorded rollout and every cycle it ran."""
    seen: list[Cycle] = []
    batch = rollout(fidelity, policy or tangent_policy(config), scenarios, config, record_trajectories=True,
                    on_cycle=seen.append)
    return batch, seen


def run_wrapped(fidelity: str, config: SystemConfig, wrap, sensor: PoseSensor | None = None) -> EpisodeBatch:
    """``rollout`` by hand, with the plant passed through ``wrap`` and the given sensor."""
    plant = make_plant(fidelity, len(SCENARIOS), config)
    return run_closed_loop(wrap(plant), tangent_policy(config), build_stack(config, fidelity), SCENARIOS,
                           episode_limit(config, fidelity), record_trajectories=True, sensor=sensor)


# --- neutral: nothing inserted, nothing changed -------------------------------------------------

def test_neutral_settings_insert_no_wrapper() -> None:
    config = SystemConfig.from_dict(ALL_ZERO)
    assert config.disturbance.neutral and config.disturbance.seed == 12345
    plant = HolonomicPlant(2, 1.0)
    assert disturb(plant, 2, config) == (plant, None)
    assert not disturbed(pose_noise_m=0.1).disturbance.neutral
    assert not disturbed(wheel_friction_scale=0.9).disturbance.neutral


@pytest.mark.parametrize("fidelity", ["F0", "F1"])
def test_an_explicit_all_zero_section_is_bit_identical(fidelity: str) -> None:
    base = SHORT
    zero = SystemConfig.from_dict({**base.to_dict(), **ALL_ZERO})
    plain = rollout(fidelity, tangent_policy(base), SCENARIOS, base, record_trajectories=True)
    assert_same_batch(plain, rollout(fidelity, tangent_policy(zero), SCENARIOS, zero, record_trajectories=True))
    # ... and the comparison can fail: a disturbance changes the arrays.
    noisy = disturbed(pose_noise_m=0.2)
    assert batches_differ(plain, rollout(fidelity, tangent_policy(noisy), SCENARIOS, noisy, record_trajectories=True))


@pytest.mark.parametrize("fidelity", ["F0", "F1"])
def test_each_wrapper_at_zero_magnitude_is_the_undisturbed_loop_bit_for_bit(fidelity: str) -> None:
    """Inserted by hand at zero magnitude (``disturb`` would insert none), each wrapper leaves
    every bit as it is: the sensor measures the true pose, scale factors are exactly 1, a
    latency of 0 runs the new command for the whole period."""
    config = SHORT
    n = len(SCENARIOS)
    plain = run_wrapped(fidelity, config, lambda p: p)
    zero = DisturbanceConfig(seed=3)
    sensor = PoseSensor(n, zero, config.derived.guarded_radius_m, config.env.map_size_m, config.derived.wall_margin_m)
    assert_same_batch(plain, run_wrapped(fidelity, config, lambda p: p, sensor=sensor))
    assert_same_batch(plain, run_wrapped(fidelity, config, lambda p: ScaledActuation(p, n, zero)))
    assert_same_batch(plain, run_wrapped(fidelity, config, lambda p: DelayedActuation(p, 0.0)))


def test_the_world_of_a_neutral_friction_is_byte_identical() -> None:
    scenario = read_scenario(SHIPPED_WORLD)
    shipped = Path(SHIPPED_WORLD).read_text(encoding="utf-8")
    assert world_sdf(scenario, seed=10, config=SystemConfig.from_dict(ALL_ZERO)) == shipped
    assert world_sdf(scenario, seed=10) == shipped
    assert "<surface>" not in shipped and "priority" not in build_mjcf(parse_world(shipped, "shipped")).xml


# --- the true pose is judged ----------------------------------------------------------------

def test_a_huge_bias_misleads_the_filter_but_the_true_path_is_judged() -> None:
    """A 1.5 m bias away from the nearest guarded disk: the filter keeps the *measured* position
    out of the 2 m disks, the true rover comes closer. The tracker's clearances, events and
    paths are those of the true trajectory (recomputed here from it), never the measured one."""
    config = DEFAULT.replace(**{"filter.mode": "assignment", "env.max_steps": 60, "disturbance.pose_bias_m": 1.5})
    scenarios = ScenarioBatch.stack([Scenario([5.0, 12.5], [20.0, 12.5], [[11.0, 12.3], [3.0, 3.0]]),
                                     Scenario([5.0, 5.0], [20.0, 20.0], [[12.6, 12.4], [22.0, 3.0]])])
    batch, seen = cycles_of("F0", config, scenarios, StraightLinePolicy())
    radius = config.env.boulder_radius_m
    for i, path in enumerate(batch.trajectories):
        distance, _ = rules.nearest_obstacle(path, np.broadcast_to(scenarios.boulders[i], (len(path), 2, 2)), radius)
        assert batch.min_clearance_m[i] == distance.min()
        segment = rules.segment_clearance(path[:-1], path[1:], np.broadcast_to(scenarios.boulders[i],
                                                                               (len(path) - 1, 2, 2)), radius)
        assert batch.min_segment_clearance_m[i] == min(distance.min(), segment.min())
        assert batch.path_length_m[i] == pytest.approx(np.hypot(*np.diff(path, axis=0).T).sum(), abs=1e-9)
        final = rules.classify(path[-1:], scenarios.target[i:i + 1], scenarios.boulders[i:i + 1],
                               np.array([batch.steps[i]]), config.env)
        assert batch.event[i] == final[0]
    # The decision saw positions 1.5 m from the true ones, and believed itself safer than it was.
    seen_clearance = min(float(c.distance.min()) for c in seen)
    assert seen_clearance >= 1.0 - 1e-9  # the filter kept the measured position out of the 2 m disk
    assert batch.min_clearance_m.min() < seen_clearance - 1.0  # the true rover came ~1.5 m closer
    for c in seen:
        true = np.array([batch.trajectories[r][int(round(t))] for r, t in zip(c.rows, c.time_s)])
        assert np.allclose(np.hypot(*(c.position - true).T), 1.5, atol=1e-9)


@settings(max_examples=12)
@given(noise=st.floats(0.0, 1.0), bias=st.floats(0.0, 0.5), heading=st.floats(0.0, 30.0),
       seed=st.integers(0, 2**63 - 1))
def test_measurement_errors_stay_within_their_magnitudes(noise: float, bias: float, heading: float,
                                                         seed: int) -> None:
    """Every cycle: ``|measured − true| ≤ noise + bias`` and ``|measured ψ − true ψ| ≤ e``
    (the true pose at a cycle's start is the trajectory's sample of that step)."""
    config = disturbed(pose_noise_m=noise, pose_bias_m=bias, heading_noise_deg=heading, seed=seed)
    batch, seen = cycles_of("F1", config, first(3))
    for c in seen:
        steps = np.rint(c.time_s).astype(int)
        true = np.array([batch.trajectories[r][s] for r, s in zip(c.rows, steps)])
        true_yaw = np.array([batch.extra["yaw_trajectories"][r][s] for r, s in zip(c.rows, steps)])
        assert np.all(np.hypot(*(c.position - true).T) <= noise + bias + 1e-9)
        assert np.all(np.abs(wrap_angle(c.yaw - true_yaw)) <= math.radians(heading) + 1e-9)
        if bias > 0.0 and noise == 0.0:
            assert np.allclose(np.hypot(*(c.position - true).T), bias, atol=1e-9)


@settings(max_examples=50)
@given(x=st.floats(0.5, 24.5), y=st.floats(0.5, 24.5), bias=st.floats(0.01, 2.0))
def test_the_bias_pushes_away_from_the_nearest_constraint(x: float, y: float, bias: float) -> None:
    """The bias is along the outward normal of the nearest constraint: away from the nearest
    guarded disk's centre, or inward from the nearest wall margin, whichever gap is smaller."""
    boulders = np.array([[[8.0, 8.0], [17.0, 16.0]]])
    position = np.array([[x, y]])
    radius, size, margin = 2.6, 25.0, 0.2
    normal = outward_normal(position, boulders, radius, size, margin)[0]
    gaps = {**{f"b{i}": float(np.hypot(*(position[0] - c)) - radius) for i, c in enumerate(boulders[0])},
            "left": x - margin, "right": size - margin - x, "bottom": y - margin, "top": size - margin - y}
    nearest = min(gaps, key=gaps.__getitem__)
    expected = {"left": [1, 0], "right": [-1, 0], "bottom": [0, 1], "top": [0, -1]}.get(nearest)
    if expected is None:
        centre = boulders[0, int(nearest[1])]
        expected = (position[0] - centre) / np.hypot(*(position[0] - centre))
    assert np.allclose(normal, expected, atol=1e-12)
    sensor = PoseSensor(1, DisturbanceConfig(pose_bias_m=bias), radius, size, margin)
    sensor.reset(np.array([0]), ScenarioBatch(position, np.array([[1.0, 1.0]]), boulders))
    measured, _ = sensor.measure(np.array([0]), position, np.zeros(1), boulders)
    assert np.allclose(measured[0], position[0] + bias * np.asarray(expected), atol=1e-12)


# --- reproducibility -------------------------------------------------------------------------

NOISY = {"pose_noise_m": 0.3, "heading_noise_deg": 5.0, "pose_dropout": 0.2, "speed_scale_error": 0.1,
         "turn_rate_scale_error": 0.1, "command_latency_s": 0.2}


@pytest.mark.parametrize("fidelity", ["F0", "F1"])
def test_the_same_seed_gives_the_same_batch_and_another_seed_another(fidelity: str) -> None:
    config = disturbed(**NOISY, seed=11)
    first = rollout(fidelity, tangent_policy(config), SCENARIOS, config, record_trajectories=True)
    assert_same_batch(first, rollout(fidelity, tangent_policy(config), SCENARIOS, config, record_trajectories=True))
    other = disturbed(**NOISY, seed=12)
    assert batches_differ(first, rollout(fidelity, tangent_policy(other), SCENARIOS, other, record_trajectories=True))


def test_draws_belong_to_the_scenario_not_to_its_row_or_batch() -> None:
    """A scenario's disturbances depend on the seed and the scenario only: a batch split in two
    (as campaign shards split it, whatever the worker count) gives the same rows."""
    config = disturbed(**NOISY, seed=5)
    whole = rollout("F1", tangent_policy(config), SCENARIOS, config)
    for part in (slice(0, 2), slice(2, 6), slice(5, 6)):
        sub = ScenarioBatch(SCENARIOS.rover[part], SCENARIOS.target[part], SCENARIOS.boulders[part])
        piece = rollout("F1", tangent_policy(config), sub, config)
        for name in ("event", "steps", "min_clearance_m", "min_segment_clearance_m", "path_length_m", "interventions"):
            assert np.array_equal(getattr(piece, name), getattr(whole, name)[part]), name
    keys = scenario_keys(5, SCENARIOS)
    assert len(set(keys.tolist())) == len(SCENARIOS) and keys.dtype == np.uint64
    assert np.array_equal(scenario_keys(5, SCENARIOS), keys) and not np.array_equal(scenario_keys(6, SCENARIOS), keys)


def test_a_campaign_shard_carries_the_disturbance_and_does_not_depend_on_sharding() -> None:
    """``marsnav verify --config FILE``: the campaign's disturbance reaches every row's rollout
    (``row_config``, then ``rollout`` in the shard), and shards of different sizes agree."""
    config = DEFAULT.replace(**{f"disturbance.{k}": v for k, v in NOISY.items()})
    row = Row(PolicySpec("straight_line"), "F1", FILTER_DEPLOYMENT)
    assert row_config(row, config).disturbance == config.disturbance
    whole = run_shard(Shard(row, 0, 4), 3, 1000, config, 2.0)
    halves = [run_shard(Shard(row, lo, lo + 2), 3, 1000, config, 2.0) for lo in (0, 2)]
    for name in ("event", "steps", "min_clearance_m", "path_length_m"):
        assert np.array_equal(whole[name], np.concatenate([h[name] for h in halves])), name
    plain = run_shard(Shard(row, 0, 4), 3, 1000, DEFAULT, 2.0)
    assert not all(np.array_equal(whole[k], plain[k]) for k in ("steps", "min_clearance_m", "path_length_m"))


# --- dropout -------------------------------------------------------------------------------

def test_a_dropped_pose_is_the_previous_measurement_again() -> None:
    config = DisturbanceConfig(pose_noise_m=0.5, heading_noise_deg=10.0, pose_dropout=0.5, seed=9)
    n, cycles = 4, 60
    sensor = PoseSensor(n, config, 2.6, 25.0, 0.2)
    rows = np.arange(n)
    scenarios = first(n)
    sensor.reset(rows, scenarios)
    previous = None
    dropped_count = 0
    for k in range(cycles):
        true = scenarios.rover + 0.1 * k  # the rover moves every cycle
        position, yaw = sensor.measure(rows, true, np.full(n, 0.01 * k), scenarios.boulders)
        dropped = sensor.dropped.copy()
        if k == 0:
            assert not dropped.any()  # the first cycle always gets a pose
        else:
            assert np.array_equal(position[dropped], previous[0][dropped])
            assert np.array_equal(yaw[dropped], previous[1][dropped])
            fresh = ~dropped
            assert np.all(np.hypot(*(position[fresh] - true[fresh]).T) <= 0.5)
            assert not np.any(np.all(position[fresh] == previous[0][fresh], axis=1))
        dropped_count += int(dropped.sum())
        previous = (position, yaw)
    assert 0.35 < dropped_count / (n * (cycles - 1)) < 0.65  # about the probability asked for


def test_dropout_in_the_loop_reuses_the_last_measured_pose() -> None:
    config = disturbed(pose_dropout=0.4, pose_noise_m=0.1, seed=2)
    batch, seen = cycles_of("F1", config)
    repeats = 0
    last: dict[int, np.ndarray] = {}
    for c in seen:
        for j, r in enumerate(c.rows.tolist()):
            step = int(round(c.time_s[j]))
            moved = step > 0 and not np.array_equal(batch.trajectories[r][step], batch.trajectories[r][step - 1])
            if r in last and np.array_equal(c.position[j], last[r]):
                repeats += 1
            elif r in last and moved:
                assert not np.array_equal(c.position[j], last[r])
            last[r] = c.position[j]
    assert repeats > 10


# --- latency -------------------------------------------------------------------------------

ONE = np.array([0])
START = ScenarioBatch(np.array([[5.0, 6.0]]), np.array([[20.0, 20.0]]), np.array([[[15.0, 15.0]]]))


def twist(linear: float, angular: float) -> Command:
    return Command(None, np.array([linear]), np.array([angular]))


def test_f1_latency_runs_the_old_command_then_the_new_one_exactly() -> None:
    """L = 0.3 s of a 1 s period. Period 1: standing still for 0.3 s, then the turn (0.2 rad/s)
    for 0.7 s. Period 2: the turn for 0.3 s, then the drive (0.5 m/s) for 0.7 s along the new
    heading. Period 3 (no new command): the drive for the whole period."""
    plant = DelayedActuation(UnicyclePlant(1, 1.0), 0.3)
    plant.reset(ONE, START, np.zeros(1))
    plant.apply(ONE, twist(0.0, 0.2))
    plant.advance(ONE)
    position, yaw = plant.pose(ONE)
    assert position.tolist() == [[5.0, 6.0]] and yaw[0] == pytest.approx(0.2 * 0.7, abs=1e-15)
    plant.apply(ONE, twist(0.5, 0.0))
    plant.advance(ONE)
    position, yaw = plant.pose(ONE)
    heading = 0.2 * 0.7 + 0.2 * 0.3
    assert yaw[0] == pytest.approx(heading, abs=1e-15)
    expected = [5.0 + 0.5 * 0.7 * math.cos(heading), 6.0 + 0.5 * 0.7 * math.sin(heading)]
    assert position[0] == pytest.approx(expected, abs=1e-15)
    plant.advance(ONE)
    assert plant.pose(ONE)[0][0] == pytest.approx([expected[0] + 0.5 * math.cos(heading),
                                                   expected[1] + 0.5 * math.sin(heading)], abs=1e-14)


def test_f0_latency_moves_by_the_old_velocity_then_the_new() -> None:
    plant = DelayedActuation(HolonomicPlant(1, 1.0), 0.25)
    plant.reset(ONE, START, np.zeros(1))
    plant.apply(ONE, Command(np.array([[0.4, 0.0]]), None, None))
    plant.advance(ONE)
    assert plant.pose(ONE)[0][0] == pytest.approx([5.0 + 0.4 * 0.75, 6.0], abs=1e-15)
    plant.apply(ONE, Command(np.array([[0.0, -0.2]]), None, None))
    plant.advance(ONE)
    assert plant.pose(ONE)[0][0] == pytest.approx([5.0 + 0.4 * 0.75 + 0.4 * 0.25, 6.0 - 0.2 * 0.75], abs=1e-15)


def test_latency_refuses_a_command_sent_to_other_rows_and_a_plant_that_cannot_switch() -> None:
    plant = DelayedActuation(UnicyclePlant(2, 1.0), 0.5)
    plant.reset(np.arange(2), ScenarioBatch.concatenate([START, START]), np.zeros(2))
    plant.apply(ONE, twist(0.5, 0.0))
    with pytest.raises(ValueError, match="rows"):
        plant.advance(np.arange(2))

    class NoSwitch:
        pass

    with pytest.raises(TypeError, match="command_latency_s"):
        DelayedActuation(NoSwitch(), 0.5)  # type: ignore[arg-type]


class _FakeSim:
    """A physics simulation that records what the plant asks of it (4 ms steps)."""

    timestep_s = 0.004
    contact_time_s = 0.0

    def __init__(self) -> None:
        self.trail = [(0.0, 0.0)]
        self.calls: list[tuple[str, float, float]] = []

    def apply(self, linear_m_s: float, angular_rad_s: float) -> None:
        self.calls.append(("apply", linear_m_s, angular_rad_s))

    def advance(self, seconds: float) -> None:
        self.calls.append(("advance", seconds, 0.0))
        self.trail.append((len(self.trail), 0.0))

    def pose(self) -> tuple[float, float, float]:
        return (*self.trail[-1], 0.0)

    def contacts(self) -> list[object]:
        return []

    def close(self) -> None:
        pass

    def record_states(self, period_s: float) -> None:
        pass


def test_f2_latency_switches_at_the_physics_step_nearest_it() -> None:
    """The physics plant runs the held command until the step nearest L (0.301 s → 75 steps of
    4 ms = 0.3 s), then the new one for the rest; the trace covers the whole period."""
    sims: list[_FakeSim] = []
    plant = PhysicsPlant(1, 1.0, lambda _b, _i: "", lambda _t, _s: sims.append(_FakeSim()) or sims[-1])
    delayed = DelayedActuation(plant, 0.301)
    delayed.reset(ONE, START, np.zeros(1))
    delayed.apply(ONE, twist(0.5, 0.1))
    delayed.advance(ONE)
    calls = sims[0].calls
    assert calls[0] == ("apply", 0.0, 0.0)  # the standing start
    assert [c[0] for c in calls[1:]] == ["advance", "apply", "advance"]
    assert calls[1][1] == pytest.approx(0.3, abs=1e-12) and calls[2][1:] == (0.5, 0.1)
    assert calls[3][1] == pytest.approx(0.7, abs=1e-12)
    assert len(plant.trace(ONE)[0]) == 3  # both parts of the period
    with pytest.raises(ValueError, match="non-finite"):
        plant.advance_switching(ONE, 0.3, twist(math.nan, 0.0))
    assert len(calls) == 4  # nothing ran


# --- actuation scale factors ---------------------------------------------------------------

@settings(max_examples=20)
@given(speed=st.floats(0.0, 1.0), turn=st.floats(0.0, 1.0), seed=st.integers(0, 2**32))
def test_scale_factors_lie_in_their_interval_and_hold_for_the_episode(speed: float, turn: float, seed: int) -> None:
    n = len(SCENARIOS)
    plant = ScaledActuation(UnicyclePlant(n, 1.0), n, DisturbanceConfig(speed_scale_error=speed,
                                                                        turn_rate_scale_error=turn, seed=seed))
    rows = np.arange(n)
    plant.reset(rows, SCENARIOS, np.zeros(n))
    speed_factor, turn_factor = plant.speed_factor.copy(), plant.turn_factor.copy()
    assert np.all((1 - speed <= speed_factor) & (speed_factor <= 1 + speed))
    assert np.all((1 - turn <= turn_factor) & (turn_factor <= 1 + turn))
    for k in range(3):
        linear, angular = np.full(n, 0.1 * (k + 1)), np.full(n, -0.05 * (k + 1))
        plant.apply(rows, Command(None, linear, angular))
        inner = plant.plant
        assert np.array_equal(inner.linear, linear * speed_factor)  # type: ignore[attr-defined]
        assert np.array_equal(inner.angular, angular * turn_factor)  # type: ignore[attr-defined]
        plant.advance(rows)
    assert np.array_equal(plant.speed_factor, speed_factor) and np.array_equal(plant.turn_factor, turn_factor)


def test_a_speed_factor_scales_the_f0_step() -> None:
    config = disturbed(speed_scale_error=0.3, seed=4)
    plant = make_plant("F0", len(SCENARIOS), config)
    driven, sensor = disturb(plant, len(SCENARIOS), config)
    assert isinstance(driven, ScaledActuation) and sensor is None
    rows = np.arange(len(SCENARIOS))
    driven.reset(rows, SCENARIOS, np.zeros(len(SCENARIOS)))
    velocity = np.tile([0.5, 0.0], (len(SCENARIOS), 1))
    driven.apply(rows, Command(velocity, None, None))
    driven.advance(rows)
    moved = driven.pose(rows)[0] - SCENARIOS.rover
    assert np.allclose(moved[:, 0], 0.5 * driven.speed_factor, atol=1e-12)
    assert np.ptp(driven.speed_factor) > 0  # each rover its own factor


def test_uniform_draws_are_uniform_and_random_access() -> None:
    keys = scenario_keys(0, SCENARIOS)
    u = np.concatenate([uniform(keys, np.full(len(keys), k), c) for k in range(400) for c in range(6)])
    assert u.min() >= 0.0 and u.max() < 1.0 and abs(u.mean() - 0.5) < 0.02
    assert np.array_equal(uniform(keys[2:3], np.array([17]), 3), uniform(keys, np.full(len(keys), 17), 3)[2:3])


# --- the configuration ----------------------------------------------------------------------

@pytest.mark.parametrize("settings_, key", [
    ({"disturbance": {"command_latency_s": 1.0}}, "disturbance.command_latency_s"),
    ({"disturbance": {"command_latency_s": 0.5}, "env": {"dt_s": 0.5}}, "disturbance.command_latency_s"),
    ({"disturbance": {"pose_dropout": 1.0}}, "disturbance.pose_dropout"),
    ({"disturbance": {"pose_dropout": 1.5}}, "disturbance.pose_dropout"),
    ({"disturbance": {"pose_noise_m": -0.1}}, "disturbance.pose_noise_m"),
    ({"disturbance": {"pose_bias_m": -1}}, "disturbance.pose_bias_m"),
    ({"disturbance": {"heading_noise_deg": -1.0}}, "disturbance.heading_noise_deg"),
    ({"disturbance": {"speed_scale_error": -0.1}}, "disturbance.speed_scale_error"),
    ({"disturbance": {"turn_rate_scale_error": 1.5}}, "disturbance.turn_rate_scale_error"),
    ({"disturbance": {"command_latency_s": -0.2}}, "disturbance.command_latency_s"),
    ({"disturbance": {"pose_dropout": -0.1}}, "disturbance.pose_dropout"),
    ({"disturbance": {"wheel_friction_scale": 0.0}}, "disturbance.wheel_friction_scale"),
    ({"disturbance": {"seed": -1}}, "disturbance.seed"),
    ({"disturbance": {"seed": 1.5}}, "disturbance.seed"),
    ({"disturbance": {"noise_m": 0.1}}, "disturbance.noise_m"),
])
def test_settings_that_cannot_run_are_errors_naming_the_key(settings_: dict, key: str) -> None:
    with pytest.raises(ConfigError) as error:
        SystemConfig.from_dict(settings_)
    assert error.value.key == key


def test_config_show_prints_the_disturbance_section(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path = tmp_path / "d.yaml"
    path.write_text("disturbance: {pose_noise_m: 0.2, command_latency_s: 0.1, seed: 4}\n")
    assert main(["config", "show", "--config", str(path)]) == 0
    shown = json.loads(capsys.readouterr().out)["config"]["disturbance"]
    assert shown == {**dataclasses.asdict(DisturbanceConfig()), "pose_noise_m": 0.2, "command_latency_s": 0.1, "seed": 4}
    assert "disturbance" in SECTIONS


def test_a_policys_metadata_never_sets_a_disturbance() -> None:
    """Disturbances are the user's (their file's, else neutral), never the policy file's, even
    where the policy's training configuration set them and the user's file did not."""
    trained = DEFAULT.replace(**{"disturbance.pose_noise_m": 2.0, "disturbance.pose_bias_m": 1.0,
                                 "disturbance.seed": 99, "rover.min_speed_fraction": 0.4})
    merged = conservative_config(DEFAULT, trained)
    assert merged.disturbance == DisturbanceConfig()
    assert merged.rover.min_speed_fraction == 0.4  # other unset settings are still the policy's
    user = DEFAULT.replace(**{"disturbance.pose_noise_m": 0.1})
    assert conservative_config(user, trained).disturbance == user.disturbance  # set or not: the user's
    assert conservative_config(user, trained, {"disturbance.pose_noise_m"}).disturbance == user.disturbance
    # The campaign's training rows merge the same way.
    spec = PolicySpec("p", path="p.npz", trained_config=trained.to_dict())
    for kind, fidelity in ((FILTER_TRAINING, "F1"), (FILTER_OFF, "F0"), (FILTER_DEPLOYMENT, "F1")):
        assert row_config(Row(spec, fidelity, kind), user).disturbance == user.disturbance


# --- F2: the world's friction, the episode ---------------------------------------------------

def test_the_wheel_friction_is_written_into_the_world_and_the_guard_accepts_it() -> None:
    scenario = read_scenario(SHIPPED_WORLD)
    for scale, ground in ((0.5, None), (2.0, 2.0)):
        config = DEFAULT.replace(**{"disturbance.wheel_friction_scale": scale})
        world = parse_world(world_sdf(scenario, config=config), "w")
        assert check_world(world, config) == scenario
        rover = world.models["rover_blue"]
        assert [c.friction for name in ("left_wheel", "right_wheel") for c in rover.links[name].collisions] == [scale] * 2
        assert rover.links["caster"].collisions[0].friction is None
        assert world.models["ground_plane"].links["link"].collisions[0].friction == ground
        assert wheel_friction_mismatch(world, scale) is None
        assert "wheel_friction_scale" in wheel_friction_mismatch(parse_world(Path(SHIPPED_WORLD).read_text(), "s"), scale)
        # MuJoCo takes a contact's friction from the smaller coefficient, as DART does.
        xml = build_mjcf(world).xml
        wheel = next(line for line in xml.splitlines() if "left_wheel/c:collision" in line)
        assert ('priority="1"' in wheel) == (scale < 1)


@pytest.mark.parametrize("physics", ["mujoco", "dart"])
def test_a_slippery_world_drives_shorter_in_both_engines(physics: str) -> None:
    from marsnav.sim.dart import dart_available
    from marsnav.sim.plant import engine_loader

    if physics == "dart" and not dart_available():
        pytest.skip("the DART plant is not built")
    pytest.importorskip("mujoco")
    scenario = read_scenario(SHIPPED_WORLD)
    driven = {}
    for scale in (1.0, 0.05):
        config = DEFAULT.replace(**{"disturbance.wheel_friction_scale": scale})
        sim = engine_loader(physics)(world_sdf(scenario, config=config), "w")
        try:
            start = sim.pose()
            sim.apply(0.5, 0.0)
            sim.advance(1.0)
            end = sim.pose()
        finally:
            sim.close()
        driven[scale] = math.hypot(end[0] - start[0], end[1] - start[1])
    assert driven[0.05] < 0.5 * driven[1.0]


def test_f2_with_a_neutral_section_is_bit_identical_and_a_disturbed_one_runs() -> None:
    pytest.importorskip("mujoco")
    batch = ScenarioBatch.stack([Scenario([5.0, 5.0], [9.0, 8.0], [[20.0, 20.0], [20.0, 5.0]])])
    config = DEFAULT.replace(**{"filter.mode": "none", "env.max_steps": 7})
    zero = SystemConfig.from_dict({**config.to_dict(), **ALL_ZERO})
    plain = rollout("F2", StraightLinePolicy(), batch, config, record_trajectories=True)
    same = rollout("F2", StraightLinePolicy(), batch, zero, record_trajectories=True)
    plain.extra.pop("wall_time_s"), same.extra.pop("wall_time_s")  # wall clock, not physics
    assert_same_batch(plain, same)
    shaken = config.replace(**{"disturbance.command_latency_s": 0.3, "disturbance.pose_noise_m": 0.1,
                               "disturbance.wheel_friction_scale": 0.5})
    moved = rollout("F2", StraightLinePolicy(), batch, shaken, record_trajectories=True)
    assert not np.array_equal(moved.trajectories[0][:5], plain.trajectories[0][:5])


def test_marsnav_sim_runs_the_disturbance_and_refuses_a_world_without_its_friction(tmp_path: Path) -> None:
    pytest.importorskip("mujoco")
    scenario = Scenario([5.0, 5.0], [9.0, 8.0], [[20.0, 20.0], [20.0, 5.0]])
    world = tmp_path / "w.sdf"
    world.write_text(world_sdf(scenario))
    config = DEFAULT.replace(**{"disturbance.pose_bias_m": 0.4, "env.max_steps": 10})
    summary = run_episode(world, StraightLinePolicy(), tmp_path / "out", config, video=False, plots=False)
    assert summary.config["disturbance"]["pose_bias_m"] == 0.4
    log = (tmp_path / "out" / "rover_log.txt").read_text().splitlines()
    plain = run_episode(world, StraightLinePolicy(), tmp_path / "plain", DEFAULT.replace(**{"env.max_steps": 10}),
                        video=False, plots=False)
    assert log != (tmp_path / "plain" / "rover_log.txt").read_text().splitlines()  # the log saw the measured pose
    assert plain.event == "reached_target"
    slippery = DEFAULT.replace(**{"disturbance.wheel_friction_scale": 0.5})
    with pytest.raises(WorldMismatchError, match="disturbance.wheel_friction_scale"):
        run_episode(world, StraightLinePolicy(), tmp_path / "refused", slippery, video=False, plots=False)
    assert not (tmp_path / "refused").exists()


# --- liveness: arrival judged from the measured pose ------------------------------------------

@given(st.floats(-3.0, 3.0), st.floats(-3.0, 3.0), st.floats(0.0, 1.0), st.floats(-math.pi, math.pi),
       st.floats(-math.pi, math.pi))
def test_the_stop_rule_never_stops_a_rover_outside_the_target_for_an_error_within_the_budget(
        dx: float, dy: float, error_fraction: float, error_angle: float, yaw: float) -> None:
    """Whatever the measured pose within ``filter.pose_error_m`` of the true one, the decision
    stops the rover (``arrived``) only where the true pose is in the target square: the judge then
    ends the episode, so no error within the budget leaves the rover stopped outside."""
    stack = build_stack(DEFAULT, "F1")
    target = np.array([[12.0, 12.0]])
    true = target + np.array([[dx, dy]])
    delta = DEFAULT.filter.pose_error_m * error_fraction
    measured = true + delta * np.array([[math.cos(error_angle), math.sin(error_angle)]])
    boulders = np.array([[[2.0, 2.0], [22.0, 2.0], [2.0, 22.0], [22.0, 22.0], [5.0, 18.0], [18.0, 5.0]]])
    decision = stack.decide(np.array([[1.0, 0.0]]), measured, np.array([yaw]), boulders, target)
    if decision.arrived[0]:
        assert rules.in_target(true, target, DEFAULT.env.target_half_size_m)[0]


def test_a_pose_bias_at_the_budget_no_longer_stalls_the_rover_beside_the_target() -> None:
    """The issue's finding: with the bias at the budget, rovers stopped for good just outside
    the target square (they judged arrival from the measured pose). Judged from the square shrunk
    by the budget, every episode of the tangent planner arrives."""
    config = DEFAULT.replace(**{"disturbance.pose_bias_m": DEFAULT.filter.pose_error_m})
    scenarios = sample_scenarios(np.random.default_rng(4), 300)
    batch = rollout("F1", tangent_policy(config), scenarios, config)
    assert batch.counts()["reached_target"] == 300, batch.counts()


def test_bench_disturbance_prints_the_cost_ratio_of_a_disturbed_rollout(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["bench", "disturbance", "--episodes", "40", "--repeats", "1"]) == 0
    result = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert result["benchmark"] == "disturbance" and result["policy"] == "ppo_cbf_f1"
    assert result["ratio_disturbed_vs_undisturbed"] == pytest.approx(result["disturbed_s"] / result["undisturbed_s"], rel=0.01)
    assert result["cycles_disturbed"] != result["cycles_undisturbed"]  # the disturbances were on
