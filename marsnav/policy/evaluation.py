"""Held-out evaluation: run a policy on seeded scenarios and summarise what happened.

Shared by the training callback (periodic evaluation) and ``marsnav evaluate``. numpy only.
"""

from __future__ import annotations

import math
import time
from typing import Any

import numpy as np
from numpy.typing import NDArray

from marsnav.compose.fidelities import rollout
from marsnav.env import rules
from marsnav.env.config import EnvConfig
from marsnav.env.rules import Event
from marsnav.env.scenario import ScenarioBatch, sample_scenarios
from marsnav.interfaces import Policy
from marsnav.loop.tracker import EpisodeBatch
from marsnav.system.config import SystemConfig

EVAL_SEED = 20_250_777
"""Seed of the held-out scenarios the training callback evaluates on. Training draws its
scenarios from ``default_rng(settings.seed)``; this is a different stream, never a training seed."""


def eval_scenarios(n: int, seed: int, config: EnvConfig) -> ScenarioBatch:
    """The fixed held-out scenarios: ``sample_scenarios(np.random.default_rng(seed), n)``."""
    return sample_scenarios(np.random.default_rng(seed), n, config)


def straight_line_lower_bound_steps(scenarios: ScenarioBatch, config: EnvConfig) -> NDArray[np.int64]:
    """Fewest steps any policy could need: ``ceil(distance to the target square / (v·Δt))``.

    Each step moves at most ``v·Δt`` (the filter only slows the rover), so no path is faster.
    """
    distance = rules.distance_to_target_square(scenarios.rover, scenarios.target, config.target_half_size_m)
    return np.ceil(distance / config.step_length_m - 1e-9).astype(np.int64)


def summarize(batch: EpisodeBatch, scenarios: ScenarioBatch, config: EnvConfig) -> dict[str, Any]:
    """JSON-able summary of ``batch`` (one row per scenario of ``scenarios``).

    Times are over successful episodes (a timeout's time says nothing about speed);
    ``time_ratio_mean`` is the mean over successes of ``steps / lower bound`` and
    ``time_ratio_of_means`` the ratio of their means. Interventions count control cycles in which
    the filter changed the policy's velocity.
    """
    n = len(batch)
    if n == 0:
        raise ValueError("cannot summarise zero episodes")
    counts = batch.counts()
    success = batch.event == Event.REACHED_TARGET
    bound = straight_line_lower_bound_steps(scenarios, config)
    total_steps = int(batch.steps.sum())
    summary: dict[str, Any] = {
        "episodes": n,
        "counts": counts,
        "success_rate": counts["reached_target"] / n,
        "collision_rate": counts["collision"] / n,
        "out_of_bounds_rate": counts["out_of_bounds"] / n,
        "timeout_rate": counts["timeout"] / n,
        "interventions_per_episode": float(batch.interventions.mean()),
        "intervention_rate": float(batch.interventions.sum() / max(total_steps, 1)),
        "episodes_with_intervention": float(np.mean(batch.interventions > 0)),
        "min_clearance_m": float(batch.min_clearance_m.min()),
        "min_segment_clearance_m": float(batch.min_segment_clearance_m.min()),
    }
    if success.any():
        t = batch.time_s[success]
        ratio = batch.steps[success] / np.maximum(bound[success], 1)
        summary.update(
            mean_time_s=float(t.mean()),
            p95_time_s=float(np.percentile(t, 95)),
            lower_bound_mean_time_s=float(bound[success].mean() * config.dt_s),
            time_ratio_mean=float(ratio.mean()),
            time_ratio_p95=float(np.percentile(ratio, 95)),
            time_ratio_of_means=float(batch.steps[success].mean() / bound[success].mean()),
        )
    else:
        summary.update(mean_time_s=math.nan, p95_time_s=math.nan, lower_bound_mean_time_s=math.nan,
                       time_ratio_mean=math.nan, time_ratio_p95=math.nan, time_ratio_of_means=math.nan)
    return summary


def evaluate(policy: Policy, scenarios: ScenarioBatch, config: SystemConfig, fidelity: str) -> dict[str, Any]:
    """:func:`marsnav.compose.rollout` of ``policy`` on ``scenarios`` and its :func:`summarize`."""
    return summarize(rollout(fidelity, policy, scenarios, config), scenarios, config.env)


def held_out(policy: Policy, config: SystemConfig, episodes: int, seed: int, fidelity: str) -> dict[str, Any]:
    """:func:`evaluate` on ``episodes`` scenarios of ``default_rng(seed)``, with the configuration
    and the wall time (what ``marsnav evaluate`` prints)."""
    scenarios = sample_scenarios(np.random.default_rng(seed), episodes, config.env)
    start = time.perf_counter()
    summary = evaluate(policy, scenarios, config, fidelity)
    return {"fidelity": fidelity, "seed": seed, "config": config.to_dict(), **summary,
            "wall_time_s": time.perf_counter() - start}
