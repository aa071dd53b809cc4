"""One closed-loop episode in F2 with every deliverable: the per-step TXT log, the three plots
and an MP4 of the rover crossing the map (what ``marsnav sim`` and the demo run)."""

from __future__ import annotations

import json
import math
import os
import time
from pathlib import Path
from typing import Any

import numpy as np

from marsnav.env import rules
from marsnav.env.config import DEFAULT_CONFIG, EnvConfig
from marsnav.env.rules import Event
from marsnav.sim.loop import Cycle, control_cycle, default_controller
from marsnav.sim.mjcf import DEFAULT_PHYSICS, PhysicsOptions
from marsnav.sim.simulation import load_world

LOG_NAME = "rover_log.txt"
VIDEO_NAME = "episode.mp4"
SUMMARY_NAME = "summary.json"


def _record(cycle: Cycle, scenario, config: EnvConfig):  # noqa: ANN001, ANN202
    from marsnav.telemetry.log import StepRecord

    distance, direction = rules.nearest_obstacle(cycle.position, scenario.boulders, config.boulder_radius_m)
    return StepRecord(
        time_s=cycle.time_s, x_m=float(cycle.position[0]), y_m=float(cycle.position[1]),
        yaw_rad=cycle.yaw_rad, policy_dx=float(cycle.direction[0]), policy_dy=float(cycle.direction[1]),
        filtered_vx_m_s=float(cycle.velocity[0]), filtered_vy_m_s=float(cycle.velocity[1]),
        obstacle_dx=float(direction[0]), obstacle_dy=float(direction[1]),
        obstacle_distance_m=float(distance),
        target_distance_m=float(np.hypot(*(cycle.position - scenario.target))),
        linear_m_s=cycle.linear_m_s, angular_rad_s=cycle.angular_rad_s,
        filter_active=float(cycle.filter_active))


def run_episode(world_path: str | os.PathLike[str], policy: Any, out_dir: str | os.PathLike[str],
                safety_filter: Any = None, controller: Any = None, config: EnvConfig = DEFAULT_CONFIG,
                max_cycles: int | None = None, video: bool = True, frames_per_cycle: int = 2,
                fps: float = 10.0, size: tuple[int, int] = (640, 480), plots: bool = True,
                options: PhysicsOptions = DEFAULT_PHYSICS) -> dict[str, Any]:
    """Run the world's scenario to its end in the physics and write the deliverables.

    Args:
        world_path: the SDF world (its scenario is read from it).
        policy: ``.act(obs) -> direction``.
        out_dir: receives ``rover_log.txt``, the plots, ``episode.mp4`` and ``summary.json``.
        safety_filter: ``.filter(position, boulders, w_nom)`` or None.
        controller: heading controller (default: the assignment's limits).
        config: the rules.
        max_cycles: time limit in 1 Hz cycles (default: F1's).
        video: render an MP4 (``frames_per_cycle`` frames per simulated second, played at
            ``fps``, ``size = (width, height)`` pixels).
        plots: draw trajectory.png, orientation.png and obstacle_distance.png.

    Returns:
        The summary (also written as ``summary.json``): event, cycles, time, contacts, clearance,
        physics speed and the paths written.
    """
    from marsnav.controllers.kinematics import DEFAULT_F1_MAX_CYCLES
    from marsnav.telemetry.log import RoverLogWriter

    if frames_per_cycle < 1:
        raise ValueError(f"frames_per_cycle must be >= 1, got {frames_per_cycle}")
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    controller = controller or default_controller(config)
    max_cycles = DEFAULT_F1_MAX_CYCLES if max_cycles is None else int(max_cycles)
    cfg = config.replace(max_steps=max_cycles)
    sim = load_world(world_path, options)
    scenario = sim.scenario()
    log_path = out / LOG_NAME
    writer = None
    if video:
        from marsnav.sim.render import VideoWriter

        writer = VideoWriter(out / VIDEO_NAME, fps=fps)
    physics_s = 0.0
    render_s = 0.0
    min_clear = float(rules.nearest_obstacle(np.array(sim.pose()[:2]), scenario.boulders,
                                             config.boulder_radius_m)[0])
    outcome, steps, interventions = Event.NONE, 0, 0
    try:
        with RoverLogWriter(log_path) as log:
            if writer is not None:
                writer.write(sim.render(*size))
            while outcome == Event.NONE:
                cycle = control_cycle(sim, scenario, policy, safety_filter, controller, cfg)
                log.write(_record(cycle, scenario, config))
                for _ in range(frames_per_cycle if writer is not None else 1):
                    start = time.perf_counter()
                    sim.advance(cfg.dt_s / (frames_per_cycle if writer is not None else 1))
                    physics_s += time.perf_counter() - start
                    if writer is not None:
                        start = time.perf_counter()
                        writer.write(sim.render(*size))
                        render_s += time.perf_counter() - start
                steps += 1
                interventions += cycle.filter_active
                position = np.array(sim.pose()[:2])
                min_clear = min(min_clear, float(rules.nearest_obstacle(
                    position, scenario.boulders, config.boulder_radius_m)[0]))
                outcome = Event(int(rules.classify(position, scenario.target, scenario.boulders, steps, cfg)))
            # The last line: where the episode ended, with the stop the node sends on arrival.
            x, y, yaw = sim.pose()
            sim.apply(0.0, 0.0)
            final = Cycle(sim.time_s, np.array([x, y]), yaw, cycle.observation, cycle.direction,
                          cycle.nominal * 0, cycle.velocity * 0, 0.0, 0.0)
            log.write(_record(final, scenario, config))
    finally:
        if writer is not None:
            writer.close()
        sim.close()
    written = {"log": str(log_path)}
    if writer is not None:
        written["video"] = str(out / VIDEO_NAME)
    if plots:
        from marsnav.telemetry import plot_all

        guarded = getattr(safety_filter, "guarded_radius_m", None)
        for name, path in plot_all(log_path, scenario, out, boulder_radius_m=config.boulder_radius_m,
                                   clearance_m=config.clearance_m, guarded_radius_m=guarded,
                                   target_half_size_m=config.target_half_size_m,
                                   map_size_m=config.map_size_m).items():
            written[name] = str(path)
    contacts = sim.contacts()
    summary = {
        "world": str(world_path), "event": outcome.label, "cycles": steps, "time_s": steps * cfg.dt_s,
        "contacts": len(contacts), "contact_time_s": sim.contact_time_s,
        "contact_events": [{"time_s": c.time_s, "boulder": c.boulder, "link": c.link} for c in contacts],
        "min_clearance_m": min_clear, "filter_interventions": int(interventions),
        "filter": getattr(safety_filter, "to_dict", lambda: None)(),
        "final_pose": {"x_m": x, "y_m": y, "yaw_rad": yaw},
        "physics_x_real_time": (steps * cfg.dt_s / physics_s) if physics_s > 0 else math.inf,
        "render_s_per_frame": render_s / max(1, writer.frames - 1) if writer is not None else None,
        "files": written,
    }
    (out / SUMMARY_NAME).write_text(json.dumps(summary, indent=2) + "\n", encoding="utf-8")
    return summary
