"""One closed-loop episode in F2 with every deliverable: the per-step TXT log, the three plots,
an MP4 of the rover crossing the map and a JSON summary (what ``marsnav sim`` and the demo run).

The episode runs through the same closed loop as every fidelity (:func:`run_closed_loop`) on a
physics plant of one rover built from the world file itself; the video is rendered after the
episode from the recorded joint states, so it costs the control loop nothing.

The world is checked first (:func:`marsnav.sdf.check.check_world`): nothing moves in a world
whose physics, obstacles or rover the filter does not match. ``allow_unguarded=True`` runs a
world with obstacles (or a rover) the filter does not guard all the same, to study what happens:
the summary lists them (``unguarded``) and every contact, against any obstacle.

The configuration's disturbances apply as in every rollout (:func:`marsnav.loop.disturbance.disturb`:
the log records the pose the decision measured); the wheel friction is the world file's own,
which must hold the one ``disturbance.wheel_friction_scale`` asks for when it is not 1
(:func:`marsnav.sdf.world.wheel_friction_mismatch`).
"""

from __future__ import annotations

import copy
import dataclasses
import json
import os
import time
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from marsnav.compose.factory import build_stack
from marsnav.compose.fidelities import episode_limit
from marsnav.env.rules import Event, nearest_obstacle
from marsnav.env.scenario import ScenarioBatch
from marsnav.interfaces import Command, Policy
from marsnav.loop.closed_loop import Cycle, run_closed_loop
from marsnav.loop.disturbance import disturb
from marsnav.sdf.check import UnguardedWorldError, check_world, world_guard
from marsnav.sdf.reader import parse_world
from marsnav.sdf.schema import SdfError
from marsnav.sdf.world import wheel_friction_mismatch
from marsnav.sim.episode import render_video
from marsnav.sim.film import (
    DEFAULT_CAMERA,
    FILM_FPS,
    FILM_SIZE,
    FILM_SPEED,
    CycleMarks,
    FilmSettings,
    state_period_s,
)
from marsnav.sim.mjcf import DEFAULT_PHYSICS
from marsnav.sim.plant import PhysicsPlant, engine_loader
from marsnav.system.config import SystemConfig
from marsnav.telemetry.log import RoverLogWriter, StepRecord
from marsnav.telemetry.plots import plot_all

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


@dataclass(frozen=True)
class EpisodeSummary:
    """The result of one F2 episode: the ``summary.json`` document :func:`run_episode` writes
    (and ``marsnav sim`` prints), field for key."""

    world: str
    physics: str
    event: str
    cycles: int
    time_s: float
    contacts: int
    contact_time_s: float
    unguarded: list[str]
    """What the filter does not guard in the world (``allow_unguarded=True`` only)."""
    contact_events: list[dict[str, Any]]
    """Each contact: ``time_s``, ``boulder``, ``link``."""
    min_clearance_m: float
    min_segment_clearance_m: float
    footprint_breach: bool
    """A physical contact of the rover with an obstacle: at F2 the footprint breach is the
    contact the physics reports, as in a campaign row."""
    min_footprint_clearance_m: float
    """The footprint's smallest clearance from a boulder along the physics trace (m; the chassis
    polygon at the interpolated heading, :mod:`marsnav.env.footprint`): a geometric estimate
    beside the physical contacts."""
    path_length_m: float
    filter_interventions: int
    config: dict[str, Any]
    final_pose: dict[str, float]
    """``x_m``, ``y_m``, ``yaw_rad``."""
    episode_wall_time_s: float
    physics_x_real_time: float
    video_render_s: float
    files: dict[str, str]
    filter: dict[str, Any] | None = None
    """What ``marsnav sim`` records of its filter (``mode``, ``set_by``); absent from the
    document when None."""
    film: dict[str, Any] | None = None
    """The film's frames, fps, size, speed, camera and largest step between two frames
    (:class:`marsnav.sim.filmmaker.FilmResult`); absent from the document without a video."""

    def to_dict(self) -> dict[str, Any]:
        """The ``summary.json`` document (a deep copy: the result stays as it is)."""
        data = {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}
        for optional in ("filter", "film"):
            if data[optional] is None:
                del data[optional]
        return copy.deepcopy(data)

    @classmethod
    def from_dict(cls, data: Mapping[str, Any], source: str = "episode summary") -> EpisodeSummary:
        """The result a ``summary.json`` document holds; ``ValueError`` naming a missing or
        unknown key."""
        names = [f.name for f in dataclasses.fields(cls)]
        optional = {"filter", "film"}
        missing = [n for n in names if n not in data and n not in optional]
        unknown = sorted(set(data) - set(names))
        if missing or unknown:
            raise ValueError(f"{source}: " + "; ".join(
                ([f"missing {', '.join(missing)}"] if missing else []) + ([f"unknown {', '.join(unknown)}"] if unknown else [])))
        return cls(**copy.deepcopy({n: data[n] for n in names if n in data}))

    def write(self, path: str | os.PathLike[str]) -> Path:
        """Write it as JSON at ``path``."""
        path = Path(path)
        path.write_text(json.dumps(self.to_dict(), indent=2) + "\n", encoding="utf-8")
        return path


def run_episode(world_path: str | os.PathLike[str], policy: Policy, out_dir: str | os.PathLike[str],
                config: SystemConfig, *, physics: str = "mujoco", video: bool = True,
                fps: float = FILM_FPS, size: tuple[int, int] = FILM_SIZE, video_speed: float = FILM_SPEED,
                camera: str = DEFAULT_CAMERA, plots: bool = True, allow_unguarded: bool = False) -> EpisodeSummary:
    """Run the world's scenario to its end in the physics and write the deliverables.

    Args:
        world_path: the SDF world (its scenario is read from it).
        policy: ``.act(obs)``.
        out_dir: receives ``rover_log.txt``, the plots, ``episode.mp4`` and ``summary.json``.
        config: the system configuration (filter, controller, rules, F2's time limit).
        physics: ``mujoco`` or ``dart``.
        video: render the film ``episode.mp4`` (:func:`marsnav.sim.episode.render_video`): ``fps``
            frames per second, ``size = (width, height)`` pixels, ``video_speed`` sim seconds
            per film second, ``camera`` one of :data:`marsnav.sim.film.CAMERAS`; its wall time
            and properties are in the summary (``video_render_s``, ``film``).
        plots: draw trajectory.png, orientation.png and obstacle_distance.png.
        allow_unguarded: run a world holding obstacles (or a rover) the filter does not guard
            (see the module docstring); the filter guards the boulders it can.

    Raises:
        SdfError: the world file cannot be read; :class:`WorldMismatchError` (before anything
            is driven or written): it does not match ``config``.
        marsnav.sim.faults.PhysicsFault: the physics failed (a diverging state is its subclass
            ``PhysicsDivergence``); the log so far is kept.

    Returns:
        The :class:`EpisodeSummary` (also written as ``summary.json``): event, cycles, time, contacts, clearance,
        physics speed and the paths written.
    """
    film = FilmSettings(fps=fps, size=size, speed=video_speed, camera=camera) if video else None
    try:
        text = Path(world_path).read_text(encoding="utf-8")
    except UnicodeDecodeError:
        raise SdfError(f"{world_path} is not a UTF-8 text file, so not an SDF world") from None
    world = parse_world(text, str(world_path))  # SdfError: the file cannot be read as a world
    try:
        scenario = check_world(world, config, allow_unguarded=allow_unguarded)
    except SdfError as error:
        raise WorldMismatchError(str(error), isinstance(error, UnguardedWorldError)) from None
    friction = wheel_friction_mismatch(world, config.disturbance.wheel_friction_scale)
    if friction is not None:
        raise WorldMismatchError(f"{world_path}: {friction}")
    unguarded = list(world_guard(world, config).unguarded) if allow_unguarded else []
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    # The film interpolates between states recorded a whole number of the engine's steps apart.
    step_s = world.max_step_size_s if physics == "dart" else DEFAULT_PHYSICS.timestep_s
    plant = PhysicsPlant(1, config.env.dt_s, lambda _batch, _i: text, engine_loader(physics),
                         state_period_s=state_period_s(step_s) if video else None)
    driven, sensor = disturb(plant, 1, config)
    stack = build_stack(config, "F2")
    rules = episode_limit(config, "F2")
    log_path = out / LOG_NAME

    decisions: list[tuple[float, Any, Any, bool]] = []  # the film's overlay: w_nom, w* per cycle

    def log_cycle(cycle: Cycle) -> None:
        d = cycle.decision
        decisions.append((float(cycle.time_s[0]), d.nominal[0].copy(), d.velocity[0].copy(), bool(d.intervened[0])))
        log.write(StepRecord.of_cycle(cycle.time_s[0], cycle.position[0], cycle.yaw[0], d.direction[0],
                                      d.velocity[0], cycle.direction[0], cycle.distance[0], scenario.target,
                                      d.command.linear_m_s[0], d.command.angular_rad_s[0],
                                      bool(d.intervened[0])))

    started = time.perf_counter()
    try:
        with RoverLogWriter(log_path) as log:
            batch = run_closed_loop(driven, policy, stack, ScenarioBatch.stack([scenario]), rules,
                                    on_cycle=log_cycle, sensor=sensor)
            # The last line: where the episode ended, with the stop the node sends on arrival.
            position, yaw = plant.pose(ONE)
            plant.apply(ONE, Command(np.zeros((1, 2)), np.zeros(1), np.zeros(1)))
            distance, direction = nearest_obstacle(position[0], scenario.boulders, config.env.boulder_radius_m)
            log.write(StepRecord.of_cycle(float(batch.time_s[0]), position[0], yaw[0], np.zeros(2),
                                          np.zeros(2), direction, float(distance), scenario.target,
                                          0.0, 0.0, False))
        episode_s = time.perf_counter() - started
        written = {"log": str(log_path)}
        render_s, film_record = 0.0, None
        if film is not None:
            decisions.append((float(batch.time_s[0]), np.zeros(2), np.zeros(2), False))  # the final stop
            made = render_video(plant.sims[0], out / VIDEO_NAME, config, film, CycleMarks.of_rows(decisions),
                                f"marsnav sim · {physics} (F2)", scenario)
            written["video"], render_s = made.path, made.render_s
            film_record = {k: v for k, v in made.to_dict().items() if k != "path"}
        extras = plant.extras(ONE)
    finally:
        plant.close()
    if plots:
        for name, path in plot_all(log_path, scenario, out, config.env,
                                   guarded_radius_m=config.derived.guarded_radius_m).items():
            written[name] = str(path)
    contacts = extras["contact_events"][0]
    summary = EpisodeSummary(
        world=str(world_path), physics=physics, event=Event(int(batch.event[0])).label,
        cycles=int(batch.steps[0]), time_s=float(batch.time_s[0]),
        contacts=len(contacts), contact_time_s=float(extras["contact_time_s"][0]),
        unguarded=unguarded,
        contact_events=[{"time_s": c.time_s, "boulder": c.boulder, "link": c.link} for c in contacts],
        min_clearance_m=float(batch.min_clearance_m[0]),
        min_segment_clearance_m=float(batch.min_segment_clearance_m[0]),
        footprint_breach=bool(contacts),
        min_footprint_clearance_m=float(batch.min_footprint_clearance_m[0]),
        path_length_m=float(batch.path_length_m[0]),
        filter_interventions=int(batch.interventions[0]),
        config=config.to_dict(),
        final_pose={"x_m": float(position[0, 0]), "y_m": float(position[0, 1]), "yaw_rad": float(yaw[0])},
        episode_wall_time_s=episode_s,
        physics_x_real_time=float(batch.time_s[0]) / max(float(extras["wall_time_s"][0]), 1e-9),
        video_render_s=render_s,
        files=written,
        film=film_record,
    )
    summary.write(out / SUMMARY_NAME)
    return summary
