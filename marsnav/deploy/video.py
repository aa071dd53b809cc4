"""The deployment's MP4, rendered from the sim node's recorded physics states in a process of its own.

The sim node keeps MuJoCo joint states during the episode (``Simulation.record_states``: a copy
of ``qpos`` every ``video_speedup / video_fps`` sim seconds, nothing rendered) and saves them with
the rover's trail (:func:`save_states`). ``marsnav deploy`` then renders them here, in a separate
process, while it stops the nodes and draws the plots, so the control loop is never slowed:

    python -m marsnav.deploy.video STATES.npz WORLD.sdf OUT.mp4 [--fps 10] [--wait S]

With ``--wait`` the process is started with the episode: it imports MuJoCo, builds the world and
its renderer, then waits (up to ``S`` seconds) for the states file, which the sim writes once,
atomically, at the end; only the frames are left for after the episode. Exit status 0, or 1 with
one line naming what failed.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

VIDEO_SIZE = (640, 480)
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


def render_sim_states(sim: Any, path: Path, fps: float, size: tuple[int, int] = VIDEO_SIZE) -> Path:
    """The MP4 of a MuJoCo simulation's recorded states (the rover and its trail so far)."""
    from marsnav.sim.episode import render_video

    return render_video(sim, Path(path), fps, size)


def render_file(states_path: str | os.PathLike[str], world_path: str | os.PathLike[str],
                video_path: str | os.PathLike[str], fps: float, size: tuple[int, int] = VIDEO_SIZE,
                wait_s: float = 0.0) -> Path:
    """Render the states saved by the sim node in the world they were recorded in; with
    ``wait_s``, get ready first and wait that long for the states file to appear."""
    from marsnav.sim.simulation import load_world_text

    world = Path(world_path)
    sim = load_world_text(world.read_text(encoding="utf-8"), str(world))
    try:
        if wait_s > 0:
            sim.render_state(sim.data.qpos.copy(), [], *size)  # the GL context and its shaders, now
            deadline = time.monotonic() + wait_s
            while not Path(states_path).is_file():
                if time.monotonic() > deadline:
                    raise FileNotFoundError(f"recorded states not found after {wait_s:g} s: {states_path}")
                time.sleep(WAIT_POLL_S)
        states, trail = load_states(states_path)
        if not states:
            raise ValueError(f"{states_path}: no recorded states to render")
        if sim.data.qpos.shape != states[0][1].shape:
            raise ValueError(f"{states_path}: states of {states[0][1].size} joint positions do not fit "
                             f"{world} ({sim.data.qpos.size})")
        sim.states, sim.trail = states, trail
        return render_sim_states(sim, Path(video_path), fps, size)
    finally:
        sim.close()


def render_command(states_path: Path, world_path: Path, video_path: Path, fps: float,
                   wait_s: float = 0.0) -> list[str]:
    """The command line of the render process (this interpreter, this module)."""
    return [sys.executable, "-m", "marsnav.deploy.video", str(states_path), str(world_path), str(video_path),
            "--fps", repr(float(fps)), "--wait", repr(float(wait_s))]


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m marsnav.deploy.video", description=__doc__.splitlines()[0])
    parser.add_argument("states", type=Path, help="states .npz written by the sim node")
    parser.add_argument("world", type=Path, help="the SDF world of the episode")
    parser.add_argument("video", type=Path, help="MP4 to write")
    parser.add_argument("--fps", type=float, default=10.0, help="frames per second of playback")
    parser.add_argument("--wait", type=float, default=0.0, metavar="S",
                        help="get ready, then wait up to S seconds for the states file")
    args = parser.parse_args(argv)
    try:
        render_file(args.states, args.world, args.video, args.fps, wait_s=args.wait)
    except (ValueError, OSError, ImportError) as error:
        print(f"marsnav video: error: {' '.join(str(error).split())}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:  # the deployment stopped it: nothing to show
        return 130
    return 0


if __name__ == "__main__":
    sys.exit(main())
