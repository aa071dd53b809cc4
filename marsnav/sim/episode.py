"""One closed-loop episode in F2 with every deliverable: the per-step TXT log, the three plots,
an MP4 of the rover crossing the map and a JSON summary (what ``marsnav sim`` and the demo run).

The episode runs through the same closed loop as every fidelity (:func:`run_closed_loop`) on a
physics plant of one rover built from the world file itself; the video is rendered after the
episode from the recorded joint states, so it costs the control loop nothing.

The world is checked first (:func:`marsnav.sdf.check.check_world`): nothing moves in a world
whose physics, obstacles or rover the filter does not match. ``allow_unguarded=True`` runs a
world with obstacles (or a rover) the filter does not guard all the same, to study what happens:
the summary lists them (``unguarded``) and every contact, against any obstacle.
"""

from __future__ import annotations

import json
import os
import time
from pathlib import Path
from typing import Any

import numpy as np

from marsnav.env.rules import Event, nearest_obstacle
from marsnav.env.scenario import ScenarioBatch
from marsnav.interfaces import Command, Policy
from marsnav.loop.closed_loop import Cycle, run_closed_loop
from marsnav.sdf.check import UnguardedWorldError, check_world, world_guard
from marsnav.sdf.reader import parse_world
from marsnav.sdf.schema import SdfError
from marsnav.sim.plant import PhysicsPlant, engine_loader
from marsnav.system.config import SystemConfig
from marsnav.system.factory import build_stack
from marsnav.telemetry.log import RoverLogWriter, StepRecord

LOG_NAME = "rover_log.txt"
VIDEO_NAME = "episode.mp4"
SUMMARY_NAME = "summary.json"
ONE = np.array([0])
"""The rows of a plant of one rover."""


class WorldMismatchError(SdfError):
    """The world does not match the configuration (:func:`marsnav.sdf.check.check_world`):
    nothing was driven. ``unguarded``: it failed only because it holds something the filter does
    not guard (``allow_unguarded=True`` would run it)."""

    def __init__(self, message: str, unguarded: bool = False) -> None:
        super().__init__(message)
        self.unguarded = unguarded


def run_episode(world_path: str | os.PathLike[str], policy: Policy, out_dir: str | os.PathLike[str],
                config: SystemConfig, *, physics: str = "mujoco", video: bool = True,
                frames_per_cycle: int = 2, fps: float = 10.0, size: tuple[int, int] = (640, 480),
                plots: bool = True, allow_unguarded: bool = False) -> dict[str, Any]:
    """Run the world's scenario to its end in the physics and write the deliverables.

    Args:
        world_path: the SDF world (its scenario is read from it).
        policy: ``.act(obs)``.
        out_dir: receives ``rover_log.txt``, the plots, ``episode.mp4`` and ``summary.json``.
        config: the system configuration (filter, controller, rules, F2's time limit).
        physics: ``mujoco`` or ``dart``.
        video: render an MP4 (``frames_per_cycle`` frames per simulated second, played at
            ``fps``, ``size = (width, height)`` pixels).
        plots: draw trajectory.png, orientation.png and obstacle_distance.png.
        allow_unguarded: run a world holding obstacles (or a rover) the filter does not guard
            (see the module docstring); the filter guards the boulders it can.

    Raises:
        SdfError: the world file cannot be read; :class:`WorldMismatchError` (before anything
            is driven or written): it does not match ``config``.
        marsnav.sim.faults.PhysicsFault: the physics failed (a diverging state is its subclass
            ``PhysicsDivergence``); the log so far is kept.

    Returns:
        The summary (also written as ``summary.json``): event, cycles, time, contacts, clearance,
        physics speed and the paths written.
    """
    if frames_per_cycle < 1:
        raise ValueError(f"frames_per_cycle must be >= 1, got {frames_per_cycle}")
    try:
        text = Path(world_path).read_text(encoding="utf-8")
    except UnicodeDecodeError:
        raise SdfError(f"{world_path} is not a UTF-8 text file, so not an SDF world") from None
    world = parse_world(text, str(world_path))  # SdfError: the file cannot be read as a world
    try:
        scenario = check_world(world, config, allow_unguarded=allow_unguarded)
    except SdfError as error:
        raise WorldMismatchError(str(error), isinstance(error, UnguardedWorldError)) from None
    unguarded = list(world_guard(world, config).unguarded) if allow_unguarded else []
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    plant = PhysicsPlant(1, config.env.dt_s, lambda _batch, _i: text, engine_loader(physics),
                         state_period_s=config.env.dt_s / frames_per_cycle if video else None)
    stack = build_stack(config, "F2")
    rules = config.env.replace(max_steps=config.derived.f1_max_cycles)
    log_path = out / LOG_NAME

    def log_cycle(cycle: Cycle) -> None:
        d = cycle.decision
        log.write(StepRecord.of_cycle(cycle.time_s[0], cycle.position[0], cycle.yaw[0], d.direction[0],
                                      d.velocity[0], cycle.direction[0], cycle.distance[0], scenario.target,
                                      d.command.linear_m_s[0], d.command.angular_rad_s[0],
                                      bool(d.intervened[0])))

    started = time.perf_counter()
    try:
        with RoverLogWriter(log_path) as log:
            batch = run_closed_loop(plant, policy, stack, ScenarioBatch.stack([scenario]), rules,
                                    on_cycle=log_cycle)
            # The last line: where the episode ended, with the stop the node sends on arrival.
            position, yaw = plant.pose(ONE)
            plant.apply(ONE, Command(np.zeros((1, 2)), np.zeros(1), np.zeros(1)))
            distance, direction = nearest_obstacle(position[0], scenario.boulders, config.env.boulder_radius_m)
            log.write(StepRecord.of_cycle(float(batch.time_s[0]), position[0], yaw[0], np.zeros(2),
                                          np.zeros(2), direction, float(distance), scenario.target,
                                          0.0, 0.0, False))
        episode_s = time.perf_counter() - started
        written = {"log": str(log_path)}
        render_s = 0.0
        if video:
            start = time.perf_counter()
            written["video"] = str(render_video(plant.sims[0], out / VIDEO_NAME, fps, size))
            render_s = time.perf_counter() - start
        extras = plant.extras(ONE)
    finally:
        plant.close()
    if plots:
        from marsnav.telemetry import plot_all

        for name, path in plot_all(log_path, scenario, out, config.env,
                                   guarded_radius_m=config.derived.guarded_radius_m).items():
            written[name] = str(path)
    contacts = extras["contact_events"][0]
    summary = {
        "world": str(world_path), "physics": physics, "event": Event(int(batch.event[0])).label,
        "cycles": int(batch.steps[0]), "time_s": float(batch.time_s[0]),
        "contacts": len(contacts), "contact_time_s": float(extras["contact_time_s"][0]),
        "unguarded": unguarded,
        "contact_events": [{"time_s": c.time_s, "boulder": c.boulder, "link": c.link} for c in contacts],
        "min_clearance_m": float(batch.min_clearance_m[0]),
        "min_segment_clearance_m": float(batch.min_segment_clearance_m[0]),
        "path_length_m": float(batch.path_length_m[0]),
        "filter_interventions": int(batch.interventions[0]),
        "config": config.to_dict(),
        "final_pose": {"x_m": float(position[0, 0]), "y_m": float(position[0, 1]), "yaw_rad": float(yaw[0])},
        "episode_wall_time_s": episode_s,
        "physics_x_real_time": float(batch.time_s[0]) / max(float(extras["wall_time_s"][0]), 1e-9),
        "video_render_s": render_s,
        "files": written,
    }
    (out / SUMMARY_NAME).write_text(json.dumps(summary, indent=2) + "\n", encoding="utf-8")
    return summary


def render_video(sim, path: Path, fps: float, size: tuple[int, int]) -> Path:  # noqa: ANN001 - a Simulation
    """The MP4 of a simulation's recorded states (:meth:`Simulation.record_states`): the rover
    and its trail so far in each frame."""
    from marsnav.sim.render import VideoWriter

    with VideoWriter(path, fps=fps) as writer:
        for _, qpos, trail_length in sim.states:
            writer.write(sim.render_state(qpos, sim.trail[:trail_length], *size))
    return path
