"""Top-down films of a campaign's worst episodes (``marsnav verify --video-worst K``), by
clearance (the default) or by time (``--video-by time``).

Each shard keeps the trajectories of its worst episodes (:func:`marsnav.verification.shard.worst_arrays`);
these are F0/F1 episodes, positions at the control samples and no physics, so a film is drawn
from the trajectory alone: the map (boulders, the clearance rule's disks, the row's guarded
disks, the target) drawn once with Matplotlib, then per frame the trail so far and the rover,
with Pillow, on a copy of that picture. One Matplotlib draw per film rather than per frame: a
720p Matplotlib frame costs tens of milliseconds, a Pillow trail on a cached picture one or two.

The slowest episodes (time over the oracle's, successful ones) are not among the trajectories the
shards keep; they are run again, one scenario each, through the same rollout (every episode is a
pure function of its scenario, policy and configuration, so the replay is that episode: its cycle
count is checked against the campaign's).

Frames are interpolated as the physics films' are (:func:`marsnav.sim.film.frame_times`): at
``speed`` sim seconds per film second, the position linear between the two samples around each
frame's instant (exact for both plants: F0 moves straight between samples; F1 either drives
straight or turns in place), the heading along the motion, turning during a sample spent in
place (F1's turn).
"""

from __future__ import annotations

import math
from functools import lru_cache
from pathlib import Path
from types import SimpleNamespace
from typing import Any

import numpy as np
from numpy.typing import NDArray

from marsnav.compose.fidelities import rollout
from marsnav.env.render import BOULDER, GUARD, ROVER, SOIL, TARGET, TRAIL
from marsnav.env.rules import Event
from marsnav.sim.film import DEFAULT_FILM, FilmSettings, frame_times, wrap_angle
from marsnav.sim.filmmaker import Mp4Writer
from marsnav.sim.overlay import font
from marsnav.verification.campaign import load_row, worst_trajectories
from marsnav.verification.shard import campaign_scenarios, make_policy
from marsnav.verification.spec import CampaignSpec, row_config
from marsnav.verification.summary import worst_episodes

FILM_ORDERS = ("clearance", "time")
"""What ``--video-by`` ranks the worst episodes by."""
FILMS_DIR = "films"
"""The films are written into this folder of the campaign's directory."""
MAX_FILMS = 100
"""``--video-worst`` at most: a film takes a second or two to write, and the worst few say it all."""
MAP_MARGIN_PX = 20


@lru_cache(maxsize=1)
def _matplotlib() -> SimpleNamespace:
    """The pieces of Matplotlib (extra ``plots``) the map is drawn with, imported on first use:
    the one import of it in this module."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.colors import to_rgb
    from matplotlib.figure import Figure
    from matplotlib.patches import Circle, Rectangle

    return SimpleNamespace(FigureCanvasAgg=FigureCanvasAgg, to_rgb=to_rgb, Figure=Figure, Circle=Circle,
                           Rectangle=Rectangle)


def _rgb(colour: str) -> tuple[int, int, int]:
    return tuple(int(round(255 * c)) for c in _matplotlib().to_rgb(colour))  # type: ignore[return-value]


def headings(trajectory: NDArray[np.float64]) -> NDArray[np.float64]:
    """The heading the rover leaves each sample of a trajectory ``(n, 2)`` with: along the
    segment that leaves it, or, where it stays (a turn in place), along the next segment that
    moves; after the last move, that move's (no move at all: 0, the spawn's heading)."""
    steps = np.diff(np.asarray(trajectory, dtype=np.float64).reshape(-1, 2), axis=0)
    moving = np.hypot(steps[:, 0], steps[:, 1]) > 1e-9
    out = np.zeros(len(steps) + 1)
    following = None
    for i in range(len(steps) - 1, -1, -1):  # backwards: a stay takes the next move's heading
        if moving[i]:
            following = math.atan2(steps[i, 1], steps[i, 0])
        out[i] = following if following is not None else np.nan
    last = 0.0
    for i in range(len(out)):  # forwards: after the last move, hold it
        if np.isnan(out[i]) or i == len(steps):
            out[i] = last
        last = out[i]
    return out


def trajectory_frames(trajectory: NDArray[np.float64], dt_s: float, fps: float, speed: float,
                      hold_s: float = 1.0, initial_heading_rad: float = 0.0,
                      ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """The frames of a trajectory sampled every ``dt_s``: their instants ``(F,)``, positions
    ``(F, 2)`` (linear between samples) and headings ``(F,)``: a moving segment's own, a
    segment spent in place turning from the heading the rover arrived with (at first
    ``initial_heading_rad``, the spawn's) to the one it leaves with (:func:`headings`)."""
    trajectory = np.asarray(trajectory, dtype=np.float64).reshape(-1, 2)
    times = frame_times(0.0, (len(trajectory) - 1) * dt_s, fps, speed, hold_s)
    if len(trajectory) < 2:
        return times, np.repeat(trajectory, len(times), axis=0), np.full(len(times), initial_heading_rad)
    sample_t = np.arange(len(trajectory)) * dt_s
    xy = np.stack([np.interp(times, sample_t, trajectory[:, c]) for c in (0, 1)], axis=1)
    leave = headings(trajectory)
    arrive = np.concatenate([[initial_heading_rad], leave[:-1]])
    i = np.clip(np.floor(times / dt_s + 1e-9).astype(int), 0, len(trajectory) - 2)
    s = np.clip(times / dt_s - i, 0.0, 1.0)
    steps = np.diff(trajectory, axis=0)
    moving = np.hypot(steps[:, 0], steps[:, 1]) > 1e-9
    turning = arrive[i] + s * wrap_angle(leave[i] - arrive[i])
    return times, xy, np.where(moving[i], leave[i], turning)


class MapPicture:
    """The map of one scenario, drawn once with Matplotlib at ``size`` pixels, and where a world
    point falls in it (:meth:`pixels`)."""

    def __init__(self, scenario: Any, config: Any, guarded_radius_m: float | None, size: tuple[int, int]) -> None:  # noqa: ANN401
        mpl = _matplotlib()
        FigureCanvasAgg, Figure, Circle, Rectangle = (  # noqa: N806 - Matplotlib's class names
            mpl.FigureCanvasAgg, mpl.Figure, mpl.Circle, mpl.Rectangle)

        width, height = size
        env = config.env
        self.map_px = min(height, width) - 2 * MAP_MARGIN_PX
        self.origin_px = (MAP_MARGIN_PX, MAP_MARGIN_PX)  # top-left corner of the map in the picture
        self.map_size_m = env.map_size_m
        fig = Figure(figsize=(width / 100, height / 100), dpi=100, facecolor="#2b211c")
        canvas = FigureCanvasAgg(fig)
        ax = fig.add_axes((MAP_MARGIN_PX / width, MAP_MARGIN_PX / height, self.map_px / width, self.map_px / height))
        ax.set_xlim(0, env.map_size_m)
        ax.set_ylim(0, env.map_size_m)
        ax.set_facecolor(SOIL)
        ax.set_xticks([])
        ax.set_yticks([])
        for c in scenario.boulders:
            if guarded_radius_m is not None:
                ax.add_patch(Circle(c, guarded_radius_m, color=GUARD, alpha=0.18, lw=0))
                ax.add_patch(Circle(c, guarded_radius_m, fill=False, color=GUARD, lw=1.2))
            ax.add_patch(Circle(c, env.guarded_radius_m, fill=False, ls="--", color=BOULDER, lw=1))
            ax.add_patch(Circle(c, env.boulder_radius_m, color=BOULDER))
        h = env.target_half_size_m
        ax.add_patch(Rectangle(np.asarray(scenario.target) - h, 2 * h, 2 * h, color=TARGET, alpha=0.6))
        canvas.draw()
        self.picture = np.asarray(canvas.buffer_rgba())[:, :, :3].copy()
        self.rover_radius_m = env.rover_size_m / 2

    def pixels(self, xy: NDArray[np.float64]) -> NDArray[np.float64]:
        """Picture coordinates ``(n, 2)`` (x right, y down) of map points ``(n, 2)``."""
        scale = self.map_px / self.map_size_m
        xy = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
        u = self.origin_px[0] + xy[:, 0] * scale
        v = self.picture.shape[0] - self.origin_px[1] - xy[:, 1] * scale
        return np.stack([u, v], axis=1)


def render_trajectory_film(path: Path, trajectory: NDArray[np.float64], scenario: Any, config: Any,  # noqa: ANN401
                           guarded_radius_m: float | None, caption: tuple[str, ...], settings: FilmSettings) -> int:
    """Write the film of one trajectory (module docstring); the number of frames."""
    from PIL import Image, ImageDraw

    picture = MapPicture(scenario, config, guarded_radius_m, settings.size)
    times, xy, heading = trajectory_frames(trajectory, config.env.dt_s, settings.fps, settings.speed)
    trail_px = picture.pixels(np.asarray(trajectory, dtype=np.float64))
    rover_px = picture.pixels(xy)
    radius_px = picture.rover_radius_m * picture.map_px / picture.map_size_m
    px = max(10, round(settings.size[1] / 36))
    face = font(px)
    boulders = np.asarray(scenario.boulders, dtype=np.float64).reshape(-1, 2)
    text_x = picture.map_px + 2 * MAP_MARGIN_PX
    with Mp4Writer(path, settings.fps) as writer:
        for k, t in enumerate(times):
            image = Image.fromarray(picture.picture)
            draw = ImageDraw.Draw(image)
            done = int(min(len(trajectory) - 1, math.floor(t / config.env.dt_s + 1e-9)))
            line = [tuple(p) for p in trail_px[:done + 1]] + [tuple(rover_px[k])]
            if len(line) > 1:
                draw.line(line, fill=_rgb(TRAIL), width=max(2, px // 5))
            u, v = rover_px[k]
            draw.ellipse([u - radius_px, v - radius_px, u + radius_px, v + radius_px], fill=_rgb(ROVER),
                         outline=(250, 250, 250))
            tip = (u + 1.4 * radius_px * math.cos(heading[k]), v - 1.4 * radius_px * math.sin(heading[k]))
            draw.line([(u, v), tip], fill=(250, 250, 250), width=max(2, px // 6))
            edge = (float(np.min(np.hypot(*(boulders - xy[k]).T))) - config.env.boulder_radius_m
                    if len(boulders) else math.inf)
            lines = (*caption, f"t {t:5.1f} s", f"nearest boulder edge {edge:5.2f} m" if math.isfinite(edge) else "")
            y = MAP_MARGIN_PX
            for text in lines:
                draw.text((text_x, y), text, font=face, fill=(240, 236, 228))
                y += px + px // 3
            writer.write(np.asarray(image))
    return len(times)


def worst_films(spec: CampaignSpec, out_dir: Path, count: int, settings: FilmSettings = DEFAULT_FILM) -> list[Path]:
    """Films of the campaign's ``count`` worst episodes among those its shards kept (collisions,
    then footprint breaches, leaving the map, timeouts, then the smallest clearance along the
    path, across every row), into ``out_dir/films/worst_<rank>_<row>_<episode>.mp4``."""
    found = worst_trajectories(spec, Path(out_dir), count * max(1, len(spec.rows)))  # up to count per row
    if not found:
        return []
    codes = {e.label: int(e) for e in Event}
    arrays = {"event": np.array([codes[item["event"]] for item in found]),
              "min_segment_clearance_m": np.array([item["clearance"] for item in found])}
    films = Path(out_dir) / FILMS_DIR
    films.mkdir(parents=True, exist_ok=True)
    written = []
    for rank, pick in enumerate(worst_episodes(arrays, min(count, len(found))), start=1):
        item = found[pick]
        row = item["row"]
        config = row_config(row, spec.config)
        path = films / f"worst_{rank:02d}_{row.key}_{item['index']}.mp4"
        caption = (f"worst #{rank}: {row.key}", f"episode {item['index']} (seed {spec.seed})",
                   f"{item['event']} after {item['steps']} steps",
                   f"min clearance {item['clearance']:.2f} m")
        render_trajectory_film(path, item["trajectory"], item["scenario"], config, config.derived.guarded_radius_m,
                               caption, settings)
        written.append(path)
    return written


def slowest_episodes(time_s: NDArray[np.float64], event: NDArray[np.int64], oracle_time_s: NDArray[np.float64],
                     count: int) -> list[int]:
    """Indices of the ``count`` successful episodes with the largest time over the oracle's
    (ties: the earlier episode first)."""
    ratio = np.where(event == int(Event.REACHED_TARGET), time_s / np.maximum(oracle_time_s, 1e-9), -np.inf)
    order = np.lexsort((np.arange(len(ratio)), -ratio))
    return [int(i) for i in order[:count] if np.isfinite(ratio[i])]


def replay_refusal(spec: CampaignSpec) -> str | None:
    """Why :func:`slowest_films` cannot replay ``spec``'s episodes (None: it can): the ``random``
    policy's directions depend on its shard's stream, not on the scenario alone."""
    if any(row.policy.name == "random" for row in spec.rows):
        return ("--video-by time replays episodes one by one, which the random policy's per-shard stream "
                "does not allow; leave random out or use --video-by clearance")
    return None


def slowest_films(spec: CampaignSpec, out_dir: Path, count: int, settings: FilmSettings = DEFAULT_FILM) -> list[Path]:
    """Films of the ``count`` slowest successful episodes (time over the oracle's; shared evenly
    between the rows, at least one each), replayed (module docstring), into
    ``out_dir/films/slowest_<rank>_<row>_<episode>.mp4``. ``ValueError`` when they cannot be
    replayed (:func:`replay_refusal`)."""
    refusal = replay_refusal(spec)
    if refusal is not None:
        raise ValueError(refusal)
    out_dir = Path(out_dir)
    shards = spec.shards()
    speed = spec.config.env.speed_m_s
    oracle_time = load_row(out_dir, shards.oracle(None), spec)["oracle_length_m"] / speed
    per_row = max(1, count // max(1, len(spec.rows)))
    films = out_dir / FILMS_DIR
    written = []
    for row in spec.rows[:count]:
        arrays = load_row(out_dir, shards.of_row(row), spec)
        config = row_config(row, spec.config)
        for rank, index in enumerate(slowest_episodes(arrays["time_s"], arrays["event"], oracle_time, per_row), 1):
            scenarios = campaign_scenarios(spec.seed, index, index + 1, spec.block_size, spec.config.env)
            policy = make_policy(row.policy, spec.seed, index, config)
            batch = rollout(row.fidelity, policy, scenarios, config, record_trajectories=True)
            if int(batch.steps[0]) != int(arrays["steps"][index]):
                raise RuntimeError(f"episode {index} of row {row.key} replayed in {int(batch.steps[0])} cycles, "
                                   f"the campaign's took {int(arrays['steps'][index])}: a bug, please report it")
            films.mkdir(parents=True, exist_ok=True)
            path = films / f"slowest_{rank:02d}_{row.key}_{index}.mp4"
            ratio = float(arrays["time_s"][index] / oracle_time[index])
            caption = (f"slowest #{rank}: {row.key}", f"episode {index} (seed {spec.seed})",
                       f"reached the target in {int(batch.steps[0])} cycles", f"time {ratio:.2f} x the oracle's")
            render_trajectory_film(path, batch.trajectories[0], scenarios[0], config,
                                   config.derived.guarded_radius_m, caption, settings)
            written.append(path)
    return written


def films_by(order: str, spec: CampaignSpec, out_dir: Path, count: int) -> list[Path]:
    """The films ``--video-worst count --video-by order`` asks for (:data:`FILM_ORDERS`)."""
    return (worst_films if order == "clearance" else slowest_films)(spec, out_dir, count)
