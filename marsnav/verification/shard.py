"""One unit of campaign work: run the episodes ``[lo, hi)`` of one row (or the oracle).

A pure function of its :class:`~marsnav.verification.spec.Shard` and the campaign's seed and
rules, so it gives bit-identical arrays in the driver, in a local worker process or in a Ray
task. Policies and scenario blocks are cached per process because a worker runs many shards.
"""

from __future__ import annotations

import functools

import numpy as np

from marsnav.compose.factory import tangent_policy
from marsnav.compose.fidelities import rollout
from marsnav.controllers.nominal import RandomDirectionPolicy, StraightLinePolicy
from marsnav.env.config import EnvConfig
from marsnav.env.scenario import ScenarioBatch, sample_scenarios
from marsnav.loop.tracker import EpisodeBatch
from marsnav.policy.loading import load_policy
from marsnav.system.config import SystemConfig
from marsnav.verification.oracle import oracle_routes
from marsnav.verification.spec import Arrays, PolicySpec, Row, Shard, row_config
from marsnav.verification.summary import worst_episodes

EPISODE_FIELDS = ("event", "steps", "time_s", "min_clearance_m", "min_segment_clearance_m",
                  "interventions", "path_length_m", "min_footprint_clearance_m", "footprint_breach")
"""Per-episode arrays every fidelity reports (see :class:`marsnav.loop.tracker.EpisodeBatch`)."""
ORACLE_FIELDS = ("oracle_length_m", "oracle_first_heading_rad", "oracle_arc_turn_rad")
"""Per-episode arrays of an oracle shard (the shortest routes, :func:`oracle_routes`)."""
WORST_PER_SHARD = 2
"""Trajectories a shard keeps of its worst episodes, for the campaign's worst-episodes figure."""
WORST_PREFIX = "worst_"
"""Shard arrays under this prefix hold those trajectories (not one value per episode)."""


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
    policy = load_policy(path)
    if sha256 is not None and policy.sha256 != sha256:
        raise ValueError(f"policy {path} has SHA-256 {policy.sha256}, but the campaign was set up "
                         f"with {sha256}; the model changed: start a fresh campaign")
    return policy


def make_policy(spec: PolicySpec, seed: int, lo: int, config: SystemConfig):
    """The policy object of a row running with ``config``. ``random`` gets its own stream per
    shard (seed, lo); ``tangent`` rounds the disks the row's filter guards."""
    if spec.path is not None:
        return _load_learned(spec.path, spec.sha256)
    if spec.name == "straight_line":
        return StraightLinePolicy()
    if spec.name == "tangent":
        return tangent_policy(config)
    if spec.name == "random":
        return RandomDirectionPolicy(seed=np.random.SeedSequence([seed, lo]).generate_state(1)[0])
    raise ValueError(f"unknown built-in policy {spec.name!r}; give a model as NAME=PATH.npz")


def episode_arrays(batch: EpisodeBatch) -> Arrays:
    """The per-episode arrays of a batch, with fidelity extras (numeric, one value per episode)
    stored as ``extra_<name>``."""
    n = len(batch)
    out: Arrays = {name: np.asarray(getattr(batch, name)) for name in EPISODE_FIELDS}
    for name, value in sorted(batch.extra.items()):
        if isinstance(value, np.ndarray) and value.shape == (n,) and value.dtype.kind in "biuf":
            out[f"extra_{name}"] = value
    return out


def worst_arrays(batch: EpisodeBatch, arrays: Arrays, lo: int) -> Arrays:
    """The trajectories of the shard's :data:`WORST_PER_SHARD` worst episodes, as arrays:
    ``worst_index`` (campaign episode numbers) and ``worst_trajectory_<j>`` ``(steps + 1, 2)``."""
    picked = worst_episodes(arrays, min(WORST_PER_SHARD, len(batch)))
    out: Arrays = {f"{WORST_PREFIX}index": np.array([lo + i for i in picked], dtype=np.int64)}
    for j, i in enumerate(picked):
        out[f"{WORST_PREFIX}trajectory_{j}"] = np.asarray(batch.trajectories[i], dtype=np.float64)
    return out


def run_shard(shard: Shard, seed: int, block_size: int, config: SystemConfig, oracle_radius_m: float) -> Arrays:
    """Run one shard: the oracle's lengths, or one row's episodes (and its worst trajectories).
    Pure and deterministic."""
    scenarios = campaign_scenarios(seed, shard.lo, shard.hi, block_size, config.env)
    if shard.row is None:
        radius = oracle_radius_m if shard.oracle_radius_m is None else shard.oracle_radius_m
        env = config.env
        routes = oracle_routes(scenarios.rover, scenarios.target, scenarios.boulders, radius,
                               env.target_half_size_m, env.map_size_m)
        return dict(zip(ORACLE_FIELDS, (routes.length_m, routes.first_heading_rad, routes.arc_turn_rad)))
    row: Row = shard.row
    run_config = row_config(row, config)
    policy = make_policy(row.policy, seed, shard.lo, run_config)
    batch = rollout(row.fidelity, policy, scenarios, run_config, record_trajectories=True)
    arrays = episode_arrays(batch)
    return {**arrays, **worst_arrays(batch, arrays, shard.lo)}
