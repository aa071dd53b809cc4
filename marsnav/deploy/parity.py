"""The ROS graph against its references, on seeded scenarios.

* :func:`f3_vs_f2`: F3 (the node processes, sim node on the MuJoCo or DART backend, lockstep)
  against the same engine's F2 (:func:`marsnav.compose.fidelities.rollout` in-process: ``F2`` or
  ``F2-dart``) with the same policy and filter: same
  events and 0 contacts is the goal; the graph's lockstep speed is measured on the way.
* :func:`free_running_vs_lockstep`: F3 free-running (the sim's clock at a real-time factor,
  ``/clock`` every physics step, the scenarios' command latencies spread evenly over
  ``0..max_latency_ms``) against F3 lockstep: same events and 0 contacts; how many more or fewer
  cycles the latency costs is reported.

Each scenario's SDF world is written to a file and read back by the nodes, as a user's would.
An interrupted comparison keeps the scenarios done (``interrupted`` names the signal), and so
does one cut short by an episode without the sim's result (``failed`` names the scenario and the
fault: a sim that was killed or failed).
"""

from __future__ import annotations

import json
import os
import statistics
from collections.abc import Callable, Iterable
from pathlib import Path
from typing import Any

import numpy as np

from marsnav.compose.fidelities import rollout
from marsnav.deploy.graph import DeployInterrupted, build_workspace
from marsnav.deploy.orchestrator import DEFAULT_POLICY, INTERRUPTS, _display, run_episode
from marsnav.deploy.params import both_latencies
from marsnav.deploy.policy import load_deployed_policy
from marsnav.env.rules import Event
from marsnav.env.scenario import sample_scenarios
from marsnav.sdf.world import write_world
from marsnav.system.config import SystemConfig

PARITY_FILE = "parity.json"
FREE_RUNNING_FILE = "parity_free_running.json"


def _scenario_worlds(out: Path, config: SystemConfig, n: int, seed: int) -> tuple[Any, list[Path]]:
    scenarios = sample_scenarios(np.random.default_rng(seed), n, config.env)
    worlds = [write_world(out / "worlds" / f"scenario_{i:03d}.sdf", scenarios[i], config=config) for i in range(n)]
    return scenarios, worlds


def _each(n: int, run_one: Callable[[int], dict[str, Any]]) -> tuple[list[dict[str, Any]], str | None, str | None]:
    """Rows of the scenarios run until all are done, an interrupt (its signal's name, second) or
    an episode without the sim's result (``scenario I: the fault``, third: a sim that was killed
    or failed); the scenarios done before either are kept."""
    rows = []
    for i in range(n):
        try:
            rows.append(run_one(i))
        except DeployInterrupted:
            return rows, INTERRUPTS.name, None
        except RuntimeError as error:  # run_episode: the sim ended without a result
            return rows, None, f"scenario {i}: {error}"
        if INTERRUPTS.signum is not None:
            return rows, INTERRUPTS.name, None
    return rows, None, None


def _episode_row(f3: dict[str, Any], prefix: str) -> dict[str, Any]:
    return {f"{prefix}_event": f3["event"], f"{prefix}_cycles": f3["cycles"],
            f"{prefix}_contacts": len(f3["contacts"]), f"{prefix}_min_clearance_m": f3["min_clearance_m"],
            f"{prefix}_final_pose": f3["final_pose"], f"{prefix}_speedup_vs_real_time": f3["speedup_vs_real_time"],
            f"{prefix}_wall_time_s": f3["wall_time_s"], f"{prefix}_faults": f3["fault_messages"]}


def _spread(values: Iterable[float]) -> dict[str, float] | None:
    values = [v for v in values if v is not None]
    if not values:
        return None
    return {"median": statistics.median(values), "min": min(values), "max": max(values)}


def _counts(labels: Iterable[str]) -> dict[str, int]:
    counts: dict[str, int] = {}
    for label in labels:
        counts[label] = counts.get(label, 0) + 1
    return counts


def _events_compared(rows: list[dict[str, Any]], left: str, right: str) -> dict[str, Any]:
    """``same_events`` and ``event_mismatches`` (scenario numbers) of the rows' ``{left}_event``
    against their ``{right}_event``."""
    mismatches = [r["scenario"] for r in rows if r[f"{left}_event"] != r[f"{right}_event"]]
    return {"same_events": not mismatches, "event_mismatches": mismatches}


def _policy_name(policy: str | os.PathLike[str]) -> str:
    return _display(Path(policy)) if Path(policy).is_file() else str(policy)


F2_OF_BACKEND = {"physics": "F2", "dart": "F2-dart"}
"""The in-process fidelity of each physics backend of the sim node."""


def f3_vs_f2(out_dir: str | os.PathLike[str], config: SystemConfig, n: int = 20, seed: int = 0,
             policy: str | os.PathLike[str] = DEFAULT_POLICY,
             workspace: str | os.PathLike[str] | None = None, backend: str = "physics") -> dict[str, Any]:
    """Run ``n`` scenarios drawn from ``default_rng(seed)`` at F3 (lockstep, the sim node on
    ``backend``: ``physics`` MuJoCo or ``dart``) and in-process at the same engine's F2 with
    ``config``; write and return the comparison (``out_dir/parity.json``)."""
    if backend not in F2_OF_BACKEND:
        raise ValueError(f"parity compares a physics backend with its F2; --backend must be one of "
                         f"{', '.join(F2_OF_BACKEND)}, got {backend!r}")
    out = Path(out_dir).resolve()
    out.mkdir(parents=True, exist_ok=True)
    install = build_workspace(workspace if workspace is not None else out / "ros_ws")
    scenarios, worlds = _scenario_worlds(out, config, n, seed)
    f2 = rollout(F2_OF_BACKEND[backend], load_deployed_policy(str(policy)), scenarios, config)

    def one(i: int) -> dict[str, Any]:
        f3 = run_episode(out / "episodes" / f"{i:03d}", config, world=worlds[i], policy=policy,
                         backend=backend, workspace=install.parent)
        return {"scenario": i, "f2_event": Event(int(f2.event[i])).label, "f2_cycles": int(f2.steps[i]),
                "f2_contacts": int(f2.extra["contacts"][i]), "f2_min_clearance_m": float(f2.min_clearance_m[i]),
                "f2_final_position_m": f2.extra["final_position_m"][i].tolist(), **_episode_row(f3, "f3"),
                "f3_processes_wall_time_s": f3["processes_wall_time_s"]}  # with start-up and discovery

    rows, interrupted, failed = _each(n, one)
    summary = {
        "episodes": len(rows), "requested": n, "seed": seed, "policy": _policy_name(policy),
        "backend": backend, "f2_fidelity": F2_OF_BACKEND[backend],
        "config": config.to_dict(), "interrupted": interrupted, "failed": failed,
        **_events_compared(rows, "f2", "f3"),
        "f3_events": _counts(r["f3_event"] for r in rows),
        "f2_events": _counts(r["f2_event"] for r in rows),
        "f3_contacts": sum(r["f3_contacts"] for r in rows),
        "f2_contacts": sum(r["f2_contacts"] for r in rows),
        "f3_faults": sum(len(r["f3_faults"]) for r in rows),
        "max_cycle_difference": max((abs(r["f2_cycles"] - r["f3_cycles"]) for r in rows), default=None),
        "f3_min_clearance_m": min((r["f3_min_clearance_m"] for r in rows), default=None),
        "f3_speedup_vs_real_time": _spread(r["f3_speedup_vs_real_time"] for r in rows),
        "f3_processes_wall_time_s": sum(r["f3_processes_wall_time_s"] for r in rows),
        "rows": rows,
    }
    (out / PARITY_FILE).write_text(json.dumps(summary, indent=1))
    return summary


def latencies_ms(n: int, max_latency_ms: float) -> list[float]:
    """The scenarios' command latencies: evenly spread over ``0..max_latency_ms`` (ms)."""
    if n == 1:
        return [float(max_latency_ms)]
    return [round(max_latency_ms * i / (n - 1), 3) for i in range(n)]


def free_running_vs_lockstep(out_dir: str | os.PathLike[str], config: SystemConfig, n: int = 20, seed: int = 0,
                             policy: str | os.PathLike[str] = DEFAULT_POLICY,
                             workspace: str | os.PathLike[str] | None = None, real_time_factor: float = 10.0,
                             max_latency_ms: float = 300.0, backend: str = "physics") -> dict[str, Any]:
    """Run ``n`` scenarios at F3 lockstep and F3 free-running at ``real_time_factor`` with
    the command latencies of :func:`latencies_ms`; write and return the comparison
    (``out_dir/parity_free_running.json``)."""
    if max_latency_ms > 0 and config.disturbance.command_latency_s > 0:
        raise ValueError(both_latencies(max_latency_ms, config.disturbance.command_latency_s))
    out = Path(out_dir).resolve()
    out.mkdir(parents=True, exist_ok=True)
    install = build_workspace(workspace if workspace is not None else out / "ros_ws")
    _, worlds = _scenario_worlds(out, config, n, seed)
    latency = latencies_ms(n, max_latency_ms)

    def one(i: int) -> dict[str, Any]:
        common = dict(world=worlds[i], policy=policy, backend=backend, workspace=install.parent)
        lockstep = run_episode(out / "episodes" / f"{i:03d}_lockstep", config, **common)
        free = run_episode(out / "episodes" / f"{i:03d}_free", config, free_running=True,
                           real_time_factor=real_time_factor, command_latency_ms=latency[i], **common)
        return {"scenario": i, "command_latency_ms": latency[i], **_episode_row(lockstep, "lockstep"),
                **_episode_row(free, "free"), "cycle_difference": free["cycles"] - lockstep["cycles"],
                "free_achieved_real_time_factor": free["achieved_real_time_factor"],
                "free_clock_messages": free["clock_messages"],
                "free_stops": [s for s in free["stops"] if s["reason"] != "controller"],
                "free_node_cpu_s": free["node_cpu_s"], "free_sim_cpu_s": free["cpu_s"]}

    rows, interrupted, failed = _each(n, one)
    differences = [r["cycle_difference"] for r in rows]
    summary = {
        "episodes": len(rows), "requested": n, "seed": seed, "policy": _policy_name(policy), "backend": backend,
        "config": config.to_dict(), "interrupted": interrupted, "failed": failed, "real_time_factor": real_time_factor,
        "command_latency_ms": {"min": min(latency), "max": max(latency)},
        **_events_compared(rows, "free", "lockstep"),
        "free_running_events": _counts(r["free_event"] for r in rows),
        "lockstep_events": _counts(r["lockstep_event"] for r in rows),
        "free_running_contacts": sum(r["free_contacts"] for r in rows),
        "lockstep_contacts": sum(r["lockstep_contacts"] for r in rows),
        "free_running_min_clearance_m": min((r["free_min_clearance_m"] for r in rows), default=None),
        "cycle_difference": {**(_spread(differences) or {}),
                             "mean": statistics.fmean(differences) if differences else None,
                             "max_abs": max((abs(d) for d in differences), default=None)},
        "achieved_real_time_factor": _spread(r["free_achieved_real_time_factor"] for r in rows),
        "safety_stops": sum(len(r["free_stops"]) for r in rows),
        "faults": sum(len(r["free_faults"]) + len(r["lockstep_faults"]) for r in rows),
        "rows": rows,
    }
    (out / FREE_RUNNING_FILE).write_text(json.dumps(summary, indent=1))
    return summary
