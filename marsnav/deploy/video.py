"""The deployment's film, rendered from the sim node's recorded physics states in a process of its own.

The sim node keeps the engine's joint states during the episode (``record_states``: a copy of
``qpos`` every :data:`marsnav.sim.film.STATE_PERIOD_S`, nothing rendered) and saves them with
the rover's trail (:func:`save_states`). ``marsnav deploy`` then renders them here, in a separate
process, while it stops the nodes and draws the plots, so the control loop is never slowed. The
film is :mod:`marsnav.sim.filmmaker`'s (frames interpolated between the states, 30 fps, 4x real
time, chase camera and map inset), its overlay from ``motion_command``'s log
(:meth:`marsnav.sim.film.CycleMarks.of_log`):

    python -m marsnav.deploy.video STATES.npz WORLD.sdf OUT.mp4 [--fps 30] [--speed 4]
        [--camera both] [--log rover_log.txt --nominal-speed 0.5] [--boulder-radius 1]
        [--guarded-radius R] [--title T] [--wait S]

With ``--wait`` the process is started with the episode: it imports MuJoCo, builds the film's
world, paints its ground and starts its worker processes, then waits (up to ``S`` seconds) for
the states file, which the sim writes once, atomically, at the end; only the frames are left for
after the episode. Exit status 0, or 1 with one line naming what failed.
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

from marsnav.sdf.reader import read_world
from marsnav.sdf.world import scenario_from_world
from marsnav.sim.episode import render_video
from marsnav.sim.film import (
    CAMERAS,
    DEFAULT_CAMERA,
    DEFAULT_FILM,
    FILM_FPS,
    FILM_SIZE,
    FILM_SPEED,
    CycleMarks,
    FilmSettings,
    RecordedStates,
    video_fps,
    video_speed,
)
from marsnav.sim.filmmaker import (
    film_ground,
    film_pool,
    film_scene,
    film_source,
    film_workers,
    make_film,
)
from marsnav.system.config import SystemConfig
from marsnav.telemetry.log import read_log

VIDEO_SIZE = FILM_SIZE
"""Frame size (width, height) in pixels."""
WAIT_POLL_S = 0.05
"""How often a waiting render process looks for the states file (s)."""


def save_states(path: str | os.PathLike[str], states: list[tuple[float, Any, int]],
                trail: list[tuple[float, float]]) -> Path:
    """Write ``(time_s, qpos, trail_length)`` states and the trail ``(m, 2)`` as one ``.npz``."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    with open(tmp, "wb") as handle:
        np.savez(handle, time_s=np.array([s[0] for s in states], dtype=np.float64),
                 qpos=np.stack([np.asarray(s[1], dtype=np.float64) for s in states]),
                 trail_length=np.array([s[2] for s in states], dtype=np.int64),
                 trail=np.asarray(trail, dtype=np.float64).reshape(-1, 2))
    tmp.replace(path)
    return path


def load_states(path: str | os.PathLike[str]) -> tuple[list[tuple[float, np.ndarray, int]], list[tuple[float, float]]]:
    """The states and trail written by :func:`save_states`."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"recorded states not found: {path}")
    try:
        with np.load(path, allow_pickle=False) as data:
            states = [(float(t), q.copy(), int(n)) for t, q, n in zip(data["time_s"], data["qpos"], data["trail_length"])]
            trail = [(float(x), float(y)) for x, y in data["trail"]]
    except (ValueError, KeyError, OSError) as error:
        raise ValueError(f"{path}: not a file of recorded states ({error})") from None
    return states, trail


def read_cycles(log_path: str | os.PathLike[str], nominal_speed_m_s: float) -> CycleMarks:
    """The cycles' decisions in a rover log, for the overlay. The log may still be being written
    (``motion_command`` stops while the film starts): a last line without its newline is left
    out, as :func:`marsnav.telemetry.log.drop_partial_row` would cut it."""
    data = Path(log_path).read_bytes()
    whole = data[:data.rfind(b"\n") + 1]
    with tempfile.NamedTemporaryFile("wb", suffix=".txt", delete=False) as handle:
        handle.write(whole)
    try:
        return CycleMarks.of_log(read_log(handle.name), nominal_speed_m_s)
    finally:
        os.unlink(handle.name)


def render_sim_states(sim: Any, path: Path, fps: float = FILM_FPS, size: tuple[int, int] = VIDEO_SIZE, *,  # noqa: ANN401
                      speed: float = FILM_SPEED, camera: str = DEFAULT_CAMERA, config: Any = None,  # noqa: ANN401
                      cycles: CycleMarks | None = None, title: str = "marsnav deploy") -> Path:
    """The film of a simulation's recorded states (the sim node's own ``video_path``):
    ``config`` the episode's :class:`~marsnav.system.config.SystemConfig` (the defaults when
    None), ``cycles`` the decisions of the overlay (none: no arrows)."""
    film = FilmSettings(fps=float(fps), size=tuple(size), speed=float(speed), camera=camera)
    made = render_video(sim, Path(path), config if config is not None else SystemConfig(), film, cycles, title)
    return Path(made.path)


def render_file(states_path: str | os.PathLike[str], world_path: str | os.PathLike[str],
                video_path: str | os.PathLike[str], film: FilmSettings = DEFAULT_FILM, *,
                log_path: str | os.PathLike[str] | None = None, nominal_speed_m_s: float | None = None,
                boulder_radius_m: float | None = None, guarded_radius_m: float | None = None,
                title: str = "marsnav deploy", wait_s: float = 0.0) -> Path:
    """Render the states saved by the sim node in the world they were recorded in, with the
    overlay of ``log_path``'s cycles (``w_nom`` at ``nominal_speed_m_s``), the boulders of
    ``boulder_radius_m`` (both None: the default configuration's) and the guarded disks of
    ``guarded_radius_m`` (None: none); with ``wait_s``, get ready first and wait that long for
    the states file to appear."""
    env = SystemConfig().env
    nominal_speed_m_s = env.speed_m_s if nominal_speed_m_s is None else nominal_speed_m_s
    boulder_radius_m = env.boulder_radius_m if boulder_radius_m is None else boulder_radius_m
    world = read_world(Path(world_path))
    source = film_source(world, film.size)
    scenario = scenario_from_world(world)
    empty = film_scene(scenario, boulder_radius_m, guarded_radius_m, source, CycleMarks.empty(), [], title)
    ground = film_ground(source, empty.marks)
    workers = film_workers(sys.maxsize)  # started before the states say how long the film is
    pool = film_pool(workers) if workers > 1 else None
    try:
        if wait_s > 0:
            deadline = time.monotonic() + wait_s
            while not Path(states_path).is_file():
                if time.monotonic() > deadline:
                    raise FileNotFoundError(f"recorded states not found after {wait_s:g} s: {states_path}")
                time.sleep(WAIT_POLL_S)
        states, trail = load_states(states_path)
        if not states:
            raise ValueError(f"{states_path}: no recorded states to render")
        cycles = read_cycles(log_path, nominal_speed_m_s) if log_path is not None and Path(log_path).is_file() \
            else CycleMarks.empty()
        scene = film_scene(scenario, boulder_radius_m, guarded_radius_m, source, cycles, trail, title)
        made = make_film(source, RecordedStates.of(states), scene, video_path, film, ground=ground, pool=pool,
                         workers=1 if pool is None else None)
        return Path(made.path)
    finally:
        if pool is not None:
            pool.terminate()
            pool.join()


def render_command(states_path: Path, world_path: Path, video_path: Path, film: FilmSettings = DEFAULT_FILM, *,
                   log_path: Path | None = None, nominal_speed_m_s: float | None = None,
                   boulder_radius_m: float | None = None, guarded_radius_m: float | None = None,
                   title: str = "marsnav deploy", wait_s: float = 0.0) -> list[str]:
    """The command line of the render process (this interpreter, this module)."""
    command = [sys.executable, "-m", "marsnav.deploy.video", str(states_path), str(world_path), str(video_path),
               "--fps", repr(float(film.fps)), "--speed", repr(float(film.speed)), "--camera", film.camera,
               "--size", f"{film.size[0]}x{film.size[1]}", "--title", title, "--wait", repr(float(wait_s))]
    if nominal_speed_m_s is not None:
        command += ["--nominal-speed", repr(float(nominal_speed_m_s))]
    if boulder_radius_m is not None:
        command += ["--boulder-radius", repr(float(boulder_radius_m))]
    if log_path is not None:
        command += ["--log", str(log_path)]
    if guarded_radius_m is not None:
        command += ["--guarded-radius", repr(float(guarded_radius_m))]
    return command


def _size(text: str) -> tuple[int, int]:
    try:
        width, height = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"must look like 1280x720, got {text!r}") from None
    return width, height


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m marsnav.deploy.video", description=__doc__.splitlines()[0])
    parser.add_argument("states", type=Path, help="states .npz written by the sim node")
    parser.add_argument("world", type=Path, help="the SDF world of the episode")
    parser.add_argument("video", type=Path, help="MP4 to write")
    parser.add_argument("--fps", type=video_fps, default=FILM_FPS, help="frames per second of playback")
    parser.add_argument("--speed", type=video_speed, default=FILM_SPEED, help="sim seconds per film second")
    parser.add_argument("--camera", choices=CAMERAS, default=DEFAULT_CAMERA)
    parser.add_argument("--size", type=_size, default=VIDEO_SIZE, help="WIDTHxHEIGHT")
    parser.add_argument("--log", type=Path, default=None, help="motion_command's rover log (the overlay)")
    parser.add_argument("--nominal-speed", type=float, default=None,
                        help="env.speed_m_s: w_nom's length (default: the default configuration's)")
    parser.add_argument("--boulder-radius", type=float, default=None,
                        help="env.boulder_radius_m (default: the default configuration's)")
    parser.add_argument("--guarded-radius", type=float, default=None, help="the filter's guarded radius")
    parser.add_argument("--title", default="marsnav deploy")
    parser.add_argument("--wait", type=float, default=0.0, metavar="S",
                        help="get ready, then wait up to S seconds for the states file")
    args = parser.parse_args(argv)
    try:
        film = FilmSettings(fps=args.fps, size=args.size, speed=args.speed, camera=args.camera)
        render_file(args.states, args.world, args.video, film, log_path=args.log, nominal_speed_m_s=args.nominal_speed,
                    boulder_radius_m=args.boulder_radius, guarded_radius_m=args.guarded_radius, title=args.title,
                    wait_s=args.wait)
    except (ValueError, OSError, ImportError, RuntimeError) as error:
        print(f"marsnav video: error: {' '.join(str(error).split())}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:  # the deployment stopped it: nothing to show
        return 130
    return 0


if __name__ == "__main__":
    sys.exit(main())
