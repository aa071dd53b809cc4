"""One unit of campaign work: run the episodes ``[lo, hi)`` of one row (or the oracle).

A pure function of its :class:`~marsnav.verification.spec.Shard` and the campaign's seed and
rules, so it gives bit-identical arrays in the driver, in a local worker process or in a Ray
task. Policies and scenario blocks are cached per process because a worker runs many shards.
"""

from __future__ import annotations

import functools
from typing import Any

import numpy as np
from numpy.typing import NDArray

from marsnav.env.config import EnvConfig
from marsnav.env.rollout import EpisodeBatch, rollout_f0
from marsnav.env.scenario import ScenarioBatch, sample_scenarios
from marsnav.verification.oracle import oracle_lengths
from marsnav.verification.spec import (
    FILTER_ASSIGNMENT,
    FILTER_DEPLOYMENT,
    FILTER_OFF,
    FILTER_TRAINING,
    PolicySpec,
    Row,
    Shard,
)

Arrays = dict[str, NDArray[Any]]

EPISODE_FIELDS = ("event", "steps", "time_s", "min_clearance_m", "min_segment_clearance_m",
                  "interventions", "path_length_m")
"""Per-episode arrays every fidelity reports (see :class:`marsnav.env.rollout.EpisodeBatch`)."""


@functools.lru_cache(maxsize=4)
def scenario_block(seed: int, block: int, block_size: int, config: EnvConfig) -> ScenarioBatch:
    """Scenarios ``[block·B, (block+1)·B)`` of the campaign with ``seed`` (``B = block_size``)."""
    return sample_scenarios(np.random.default_rng([seed, block]), block_size, config)


def campaign_scenarios(seed: int, lo: int, hi: int, block_size: int, config: EnvConfig) -> ScenarioBatch:
    """Scenarios ``[lo, hi)`` of a campaign, independent of how the campaign is sharded."""
    if not 0 <= lo <= hi:
        raise ValueError(f"need 0 <= lo <= hi, got [{lo}, {hi})")
    parts = []
    for block in range(lo // block_size, (hi - 1) // block_size + 1 if hi > lo else lo // block_size):
        batch = scenario_block(seed, block, block_size, config)
        a, b = max(lo - block * block_size, 0), min(hi - block * block_size, block_size)
        parts.append(ScenarioBatch(batch.rover[a:b], batch.target[a:b], batch.boulders[a:b]))
    if not parts:
        k = config.num_boulders
        return ScenarioBatch(np.zeros((0, 2)), np.zeros((0, 2)), np.zeros((0, k, 2)))
    return ScenarioBatch.concatenate(parts)


@functools.lru_cache(maxsize=8)
def _load_learned(path: str, sha256: str | None):
    from marsnav.policy import load_policy

    policy = load_policy(path)
    actual = policy.metadata.get("weights_sha256")
    if sha256 is not None and actual != sha256:
        raise ValueError(f"policy {path} has weights SHA-256 {actual}, but the campaign was set up "
                         f"with {sha256}; the model changed — start a fresh campaign")
    return policy


def make_policy(spec: PolicySpec, seed: int, lo: int):
    """The policy object of a row. ``random`` gets its own stream per shard (seed, lo)."""
    if spec.path is not None:
        return _load_learned(spec.path, spec.sha256)
    from marsnav.controllers import RandomDirectionPolicy, StraightLinePolicy

    if spec.name == "straight_line":
        return StraightLinePolicy()
    if spec.name == "random":
        return RandomDirectionPolicy(seed=np.random.SeedSequence([seed, lo]).generate_state(1)[0])
    raise ValueError(f"unknown built-in policy {spec.name!r}; give a model as NAME=PATH.npz")


def make_filter(kind: str, policy: PolicySpec):
    """The safety filter object for a filter kind (None when ``off``)."""
    if kind == FILTER_OFF:
        return None
    try:
        from marsnav import safety
    except ImportError as error:  # the safety package is another issue's work
        raise ValueError(f"filter {kind!r} needs marsnav.safety, which is not available: {error}") from error
    if kind == FILTER_ASSIGNMENT:
        return safety.CBFFilter()
    if kind == FILTER_DEPLOYMENT:
        return safety.deployment_filter()
    if kind == FILTER_TRAINING:
        if policy.trained_filter is None:
            raise ValueError(f"policy {policy.name!r} was trained without a filter; it has no "
                             "training filter to use")
        return safety.CBFFilter(**policy.trained_filter)
    raise ValueError(f"unknown filter kind {kind!r}")


def rollout(fidelity: str, policy, scenarios: ScenarioBatch, safety_filter, config: EnvConfig,
            record_trajectories: bool = False) -> EpisodeBatch:
    """Dispatch to the fidelity's batched rollout (all return an :class:`EpisodeBatch`)."""
    if fidelity == "F0":
        return rollout_f0(policy, scenarios, safety_filter, config, record_trajectories=record_trajectories)
    if fidelity == "F1":
        from marsnav.controllers import rollout_f1

        return rollout_f1(policy, scenarios, safety_filter=safety_filter, config=config,
                          record_trajectories=record_trajectories)
    if fidelity == "F2":
        try:
            from marsnav.sim import rollout_f2
        except ImportError as error:
            raise ValueError(f"fidelity F2 needs marsnav.sim.rollout_f2, which is not available: {error}") from error
        return rollout_f2(policy, scenarios, safety_filter=safety_filter, config=config,
                          record_trajectories=record_trajectories)
    raise ValueError(f"unknown fidelity {fidelity!r}")


def episode_arrays(batch: EpisodeBatch) -> Arrays:
    """The per-episode arrays of a batch, with fidelity extras (numeric, one value per episode)
    stored as ``extra_<name>``."""
    n = len(batch)
    out: Arrays = {name: np.asarray(getattr(batch, name)) for name in EPISODE_FIELDS}
    for name, value in sorted(batch.extra.items()):
        if isinstance(value, np.ndarray) and value.shape == (n,) and value.dtype.kind in "biuf":
            out[f"extra_{name}"] = value
    return out


def run_shard(shard: Shard, seed: int, block_size: int, config: EnvConfig, oracle_radius_m: float) -> Arrays:
    """Run one shard: the oracle's lengths, or one row's episodes. Pure and deterministic."""
    scenarios = campaign_scenarios(seed, shard.lo, shard.hi, block_size, config)
    if shard.row is None:
        radius = oracle_radius_m if shard.oracle_radius_m is None else shard.oracle_radius_m
        length = oracle_lengths(scenarios.rover, scenarios.target, scenarios.boulders, radius,
                                config.target_half_size_m, config.map_size_m)
        return {"oracle_length_m": length}
    row: Row = shard.row
    policy = make_policy(row.policy, seed, shard.lo)
    safety_filter = make_filter(row.filter_kind, row.policy)
    return episode_arrays(rollout(row.fidelity, policy, scenarios, safety_filter, config))
