"""F3 against F2: the same scenarios through the ROS graph and through the in-process physics.

For each scenario the SDF world is written to a file; F3 runs the three node processes on it
(sim node on the MuJoCo backend, lockstep) and F2 runs :func:`marsnav.sim.rollout.rollout_f2`
on the same scenario with the same policy and filter. Same events and 0 contacts is the goal;
the ROS graph's lockstep speed against real time is measured on the way.
"""

from __future__ import annotations

import json
import os
import statistics
from pathlib import Path
from typing import Any

import numpy as np

from marsnav.deploy.core import load_deployed_policy
from marsnav.deploy.graph import build_workspace
from marsnav.deploy.orchestrator import DEFAULT_POLICY, _display, run_episode
from marsnav.env.rules import Event
from marsnav.env.scenario import sample_scenarios
from marsnav.sdf.world import write_world
from marsnav.system.config import SystemConfig
from marsnav.system.fidelities import rollout

PARITY_FILE = "parity.json"


def f3_vs_f2(out_dir: str | os.PathLike[str], config: SystemConfig, n: int = 20, seed: int = 0,
             policy: str | os.PathLike[str] = DEFAULT_POLICY,
             workspace: str | os.PathLike[str] | None = None) -> dict[str, Any]:
    """Run ``n`` scenarios drawn from ``default_rng(seed)`` at F3 and F2 with ``config``; write
    and return the comparison (``out_dir/parity.json``)."""
    out = Path(out_dir).resolve()
    out.mkdir(parents=True, exist_ok=True)
    install = build_workspace(workspace if workspace is not None else out / "ros_ws")
    scenarios = sample_scenarios(np.random.default_rng(seed), n, config.env)
    f2 = rollout("F2", load_deployed_policy(str(policy)), scenarios, config)
    rows = []
    for i, scenario in enumerate(scenarios):
        world = write_world(out / "worlds" / f"scenario_{i:03d}.sdf", scenario, config=config)
        f3 = run_episode(out / "episodes" / f"{i:03d}", config, world=world, policy=policy,
                         backend="physics", workspace=install.parent)
        rows.append({
            "scenario": i,
            "f2_event": Event(int(f2.event[i])).label, "f3_event": f3["event"],
            "f2_cycles": int(f2.steps[i]), "f3_cycles": f3["cycles"],
            "f2_contacts": int(f2.extra["contacts"][i]), "f3_contacts": len(f3["contacts"]),
            "f2_min_clearance_m": float(f2.min_clearance_m[i]), "f3_min_clearance_m": f3["min_clearance_m"],
            "f3_final_pose": f3["final_pose"],
            "f2_final_position_m": f2.extra["final_position_m"][i].tolist(),
            "f3_speedup_vs_real_time": f3["speedup_vs_real_time"],
            "f3_wall_time_s": f3["wall_time_s"],
            "f3_processes_wall_time_s": f3["processes_wall_time_s"],  # with start-up and discovery
        })
    speedups = [r["f3_speedup_vs_real_time"] for r in rows]
    summary = {
        "episodes": n, "seed": seed, "policy": _display(Path(policy)) if Path(policy).is_file() else str(policy),
        "config": config.to_dict(),
        "same_events": all(r["f2_event"] == r["f3_event"] for r in rows),
        "event_mismatches": [r["scenario"] for r in rows if r["f2_event"] != r["f3_event"]],
        "f3_events": _counts(r["f3_event"] for r in rows),
        "f2_events": _counts(r["f2_event"] for r in rows),
        "f3_contacts": sum(r["f3_contacts"] for r in rows),
        "f2_contacts": sum(r["f2_contacts"] for r in rows),
        "max_cycle_difference": max(abs(r["f2_cycles"] - r["f3_cycles"]) for r in rows),
        "f3_speedup_vs_real_time": {"median": statistics.median(speedups), "min": min(speedups),
                                    "max": max(speedups)},
        "rows": rows,
    }
    (out / PARITY_FILE).write_text(json.dumps(summary, indent=1))
    return summary


def _counts(labels) -> dict[str, int]:
    counts: dict[str, int] = {}
    for label in labels:
        counts[label] = counts.get(label, 0) + 1
    return counts
