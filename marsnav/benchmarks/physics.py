"""Benchmark of the F2 physics, MuJoCo and DART side by side in one run: one JSON line.

For each engine, on the same world (the shipped one unless ``--world``):

* **tracking**: the three open-loop runs of :data:`TRACKING_RUNS` from rest (0.5 m/s for 10 s;
  10°/s for 9 s; 0.5 m/s for 5 s, a 2 s ramped stop, then 10°/s for 9 s), with what each covers
  (distance, lateral drift, turn angle, where the turn left the reference point);
* **speed**: simulated seconds per second over those runs, by wall clock (``x_real_time``, what a
  user waits for; on a shared machine it includes other processes' time) and by the stepping
  thread's CPU time (``x_real_time_cpu``, the engine's own speed), each the median of
  ``--repeats``; and one closed-loop episode through ``rollout("F2" | "F2-dart", ...)`` (straight
  line policy, the configuration's filter, the world's scenario);
* MuJoCo also the bare ``mj_step`` loop of the same model (the floor no emulation can beat); DART
  the collision detector and LCP solver in use and the contact points per step.

``agreement`` compares MuJoCo with DART (the reference: Gazebo's own engine) against
:data:`TRACKING_TOLERANCE`.

    marsnav bench sim [--repeats 3] [--world FILE] [--engines mujoco dart]

(the command: :mod:`marsnav.benchmarks.physics_cli`)
"""

from __future__ import annotations

import math
import statistics
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from marsnav.compose.fidelities import rollout
from marsnav.controllers import StraightLinePolicy
from marsnav.env.rules import Event
from marsnav.env.scenario import ScenarioBatch
from marsnav.sdf.world import read_scenario
from marsnav.sim.dart import load_dart_world
from marsnav.system.config import SystemConfig

DRIVE_M_S = SystemConfig().env.speed_m_s
"""Speed of the drives (m/s): the default configuration's top speed (0.5 m/s)."""
TURN_RAD_S = SystemConfig().rover.max_turn_rate_rad_s
"""Rate of the turns in place (rad/s): the default configuration's turn rate (10°/s)."""
TRACKING_RUNS: dict[str, tuple[tuple[float, float, float], ...]] = {
    "straight": ((DRIVE_M_S, 0.0, 10.0),),
    "turn": ((0.0, TURN_RAD_S, 9.0),),
    "drive_stop_turn": ((DRIVE_M_S, 0.0, 5.0), (0.0, 0.0, 2.0), (0.0, TURN_RAD_S, 9.0)),
}
"""The open-loop tracking runs, from rest: ``(linear m/s, angular rad/s, seconds)`` commands held in
turn. The turn of a run is measured over its last command."""
TRACKING_TOLERANCE = {"distance_rel": 0.01, "turn_deg": 1.0}
"""How closely the MuJoCo stand-in must track like DART: straight-line distance within 1 %, every
turn within 1°."""


def track(sim: Any, commands: tuple[tuple[float, float, float], ...]) -> dict[str, float]:
    """Run ``commands`` on a fresh simulation; what it covered and how long it took.

    Returns ``dx_m``, ``dy_m`` (displacement of the reference point), ``yaw_deg`` (final),
    ``turn_deg`` (over the last command), ``sim_s``, ``wall_s`` and ``cpu_s`` (the stepping).
    """
    x0, y0, _ = sim.pose()
    wall = cpu = 0.0
    yaw_before = 0.0
    for linear, angular, seconds in commands:
        yaw_before = sim.pose()[2]
        sim.apply(linear, angular)
        w, c = time.perf_counter(), time.thread_time()
        sim.advance(seconds)
        wall += time.perf_counter() - w
        cpu += time.thread_time() - c
    x, y, yaw = sim.pose()
    sim.close()
    return {"dx_m": x - x0, "dy_m": y - y0, "yaw_deg": math.degrees(yaw),
            "turn_deg": math.degrees(yaw - yaw_before), "sim_s": sum(c[2] for c in commands),
            "wall_s": wall, "cpu_s": cpu}


def tracking(load: Callable[[], Any], repeats: int) -> tuple[dict[str, dict[str, float]], dict[str, float]]:
    """Every tracking run (the physics is deterministic: the first run's figures) and the speed
    over all of them (median over ``repeats``)."""
    walls, cpus, runs = [], [], {}
    for _ in range(max(1, repeats)):
        results = {name: track(load(), commands) for name, commands in TRACKING_RUNS.items()}
        runs = runs or results
        sim_s = sum(r["sim_s"] for r in results.values())
        walls.append(sim_s / sum(r["wall_s"] for r in results.values()))
        cpus.append(sim_s / sum(r["cpu_s"] for r in results.values()))
    figures = {name: {k: round(v, 5) for k, v in r.items() if k not in ("sim_s", "wall_s", "cpu_s")}
               for name, r in runs.items()}
    return figures, {"x_real_time": statistics.median(walls), "x_real_time_cpu": statistics.median(cpus)}


def episode(fidelity: str, world: Path, config: Any) -> dict[str, Any]:  # noqa: ANN401 - SystemConfig
    """One closed-loop episode at ``fidelity`` on the world's scenario (straight-line policy)."""
    start, start_cpu = time.perf_counter(), time.thread_time()
    batch = rollout(fidelity, StraightLinePolicy(), ScenarioBatch.stack([read_scenario(world)]), config)
    wall, cpu = time.perf_counter() - start, time.thread_time() - start_cpu
    sim_s = float(batch.time_s[0])
    return {"event": Event(int(batch.event[0])).label, "cycles": int(batch.steps[0]), "time_s": sim_s,
            "contacts": int(batch.extra["contacts"][0]), "wall_s": round(wall, 3),
            "x_real_time": sim_s / wall, "x_real_time_cpu": sim_s / cpu,
            "physics_x_real_time": sim_s / max(float(batch.extra["wall_time_s"][0]), 1e-9)}


def mujoco_figures(world: Path, config: Any, repeats: int) -> dict[str, Any]:  # noqa: ANN401
    import mujoco

    from marsnav.sim.simulation import load_world

    sim = load_world(world)
    seconds = sum(c[2] for run in TRACKING_RUNS.values() for c in run)
    steps = round(seconds / sim.options.timestep_s)
    data = mujoco.MjData(sim.model)
    rates = []
    for _ in range(max(1, repeats)):
        c = time.thread_time()
        mujoco.mj_step(sim.model, data, steps)
        rates.append(seconds / (time.thread_time() - c))
    runs, speed = tracking(lambda: load_world(world), repeats)
    return {"timestep_s": sim.options.timestep_s, "tracking": runs, **speed,
            "bare_mj_step_x_real_time_cpu": statistics.median(rates),
            "episode": episode("F2", world, config)}


def dart_figures(world: Path, config: Any, repeats: int) -> dict[str, Any]:  # noqa: ANN401
    with load_dart_world(world) as sim:
        sim.advance(0.1)  # settled on its wheels
        engine = {"timestep_s": sim.timestep_s, "collision_detector": sim.collision_detector,
                  "solver": sim.solver, "contacts_per_step": sim.step_contacts()}
    runs, speed = tracking(lambda: load_dart_world(world), repeats)
    return {**engine, "tracking": runs, **speed, "episode": episode("F2-dart", world, config)}


def agreement(mujoco: dict[str, Any], dart: dict[str, Any]) -> dict[str, Any]:
    """MuJoCo against DART: relative straight-line distance, turn differences (degrees), and
    whether each is within :data:`TRACKING_TOLERANCE`."""
    m, d = mujoco["tracking"], dart["tracking"]
    distance = m["straight"]["dx_m"] / d["straight"]["dx_m"] - 1.0
    turns = {name: m[name]["turn_deg"] - d[name]["turn_deg"] for name in ("turn", "drive_stop_turn")}
    within = abs(distance) <= TRACKING_TOLERANCE["distance_rel"] and all(
        abs(t) <= TRACKING_TOLERANCE["turn_deg"] for t in turns.values())
    return {"straight_distance_rel": round(distance, 5),
            **{f"{name}_deg": round(t, 4) for name, t in turns.items()},
            "tolerance": TRACKING_TOLERANCE, "within_tolerance": within,
            "episode_time_rel": round(mujoco["episode"]["time_s"] / dart["episode"]["time_s"] - 1.0, 5)}

