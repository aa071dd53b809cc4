"""What turning in place costs: the same scenarios at F0 (assignment kinematics) and F1
(deployment kinematics), same policy and filter (issue 4's "done when" figure)."""

from __future__ import annotations

from typing import Any

import numpy as np

from marsnav.compose.fidelities import rollout
from marsnav.controllers.nominal import StraightLinePolicy
from marsnav.env.rules import Event
from marsnav.env.scenario import ScenarioBatch, sample_scenarios
from marsnav.interfaces import Policy
from marsnav.loop.tracker import EpisodeBatch
from marsnav.system.config import SystemConfig


def summarize(batch: EpisodeBatch) -> dict[str, Any]:
    """Outcome counts, success rate, time to target (s, over successes) and clearances (m)."""
    success = batch.event == Event.REACHED_TARGET
    times = batch.time_s[success]
    summary: dict[str, Any] = {
        "episodes": len(batch), "counts": batch.counts(),
        "success_rate": float(np.mean(success)) if len(batch) else float("nan"),
        "mean_time_to_target_s": float(np.mean(times)) if times.size else None,
        "median_time_to_target_s": float(np.median(times)) if times.size else None,
        "min_clearance_m": float(np.min(batch.min_clearance_m)),
        "min_segment_clearance_m": float(np.min(batch.min_segment_clearance_m)),
        "mean_interventions": float(np.mean(batch.interventions)),
    }
    if "turn_cycles" in batch.extra:
        summary["mean_turn_cycles"] = float(np.mean(batch.extra["turn_cycles"]))
        summary["mean_turn_cycles_successes"] = (
            float(np.mean(batch.extra["turn_cycles"][success])) if times.size else None)
        summary["max_turn_cycles"] = int(np.max(batch.extra["turn_cycles"]))
    summary["max_steps_successes"] = int(np.max(batch.steps[success])) if times.size else None
    return summary


def compare_f0_f1(policy: Policy, scenarios: ScenarioBatch, config: SystemConfig) -> dict[str, Any]:
    """Run both fidelities on the same scenarios and compare them.

    Besides each fidelity's :func:`summarize`, ``paired`` compares the episodes that reached
    the target in both: mean times and the mean extra time F1 spends (turning, mostly), so the
    figure is not skewed by episodes only one fidelity completes.
    """
    f0 = rollout("F0", policy, scenarios, config)
    f1 = rollout("F1", policy, scenarios, config)
    both = (f0.event == Event.REACHED_TARGET) & (f1.event == Event.REACHED_TARGET)
    paired: dict[str, Any] = {"episodes": int(np.sum(both))}
    if both.any():
        extra = f1.time_s[both] - f0.time_s[both]
        paired.update({
            "mean_time_f0_s": float(np.mean(f0.time_s[both])),
            "mean_time_f1_s": float(np.mean(f1.time_s[both])),
            "mean_extra_time_s": float(np.mean(extra)),
            "mean_time_ratio_f1_over_f0": float(np.mean(f1.time_s[both] / f0.time_s[both])),
            "mean_turn_cycles": float(np.mean(f1.extra["turn_cycles"][both])),
        })
    return {"f0": summarize(f0), "f1": summarize(f1), "paired": paired,
            "f1_max_cycles": config.derived.f1_max_cycles, "f0_max_steps": config.env.max_steps}


def f1_cost_campaign(seed: int, episodes: int, config: SystemConfig) -> dict[str, Any]:
    """The straight-line baseline on ``sample_scenarios(default_rng(seed), episodes)`` at F0 and F1."""
    scenarios = sample_scenarios(np.random.default_rng(seed), episodes, config.env)
    result = compare_f0_f1(StraightLinePolicy(), scenarios, config)
    result.update({"seed": seed, "policy": "straight_line", "config": config.to_dict()})
    return result
