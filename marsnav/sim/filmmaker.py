"""Rendering a film: the frame schedule (:mod:`marsnav.sim.film`) drawn by MuJoCo's renderer in
the Mars look (:mod:`marsnav.sim.scenery`), with the overlay (:mod:`marsnav.sim.overlay`), into
an H.264 MP4.

>>> source = film_source(world)                                        # doctest: +SKIP
>>> make_film(source, RecordedStates.of(sim.states), scene, "f.mp4")   # doctest: +SKIP

Cameras (:data:`marsnav.sim.film.CAMERAS`): ``follow``, a chase camera behind and above the
rover (aim and heading smoothed, :func:`marsnav.sim.film.follow_track`); ``overview``, the whole
map seen from the south at 75°; ``both``, the chase camera with a top-down map in the
bottom-right corner. The film is rendered after the episode, never in its control loop, and
works headless (OSMesa; EGL when ``MUJOCO_GL=egl``).
"""

from __future__ import annotations

import math
import multiprocessing
import os
import subprocess
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from marsnav.sdf.plugins import driven_model
from marsnav.sim.film import (
    DEFAULT_FILM,
    CycleMarks,
    FilmSettings,
    FrameSchedule,
    JointLayout,
    RecordedStates,
    follow_track,
    frame_schedule,
    joint_layout,
)
from marsnav.sim.mjcf import build_mjcf
from marsnav.sim.overlay import (
    ACTIVE_RGBA,
    ARROW_CLEARANCE_M,
    FILTERED_RGBA,
    NOMINAL_RGBA,
    Caster,
    MapMarks,
    PanelText,
    PinholeView,
    add_moving_marks,
    add_shadow,
    cast_shadow,
    draw_inset,
    draw_panel,
    paint_marks,
    paste_inset,
    simplify_indices,
)
from marsnav.sim.scenery import SUN_DIR, GroundPlane, film_mjcf, ground_texels, set_ground

FOLLOW_DISTANCE_M = 7.5
FOLLOW_ELEVATION_DEG = -17.0
FOLLOW_LOOKAHEAD_M = 2.0
"""The chase camera: 7.5 m behind the aim point, 17° down, the aim 2 m ahead of the rover, so
the rover sits in the lower middle of the frame, the ground it is heading for above it and a
band of sky at the top."""
OVERVIEW_ELEVATION_DEG = -75.0
OVERVIEW_DISTANCE_EXTENTS = 1.55
"""The overview: the map from the south, 75° down (boulders read as cylinders), far enough that
the near edge, which perspective enlarges, fits the 45° field of view."""
INSET_FRACTION = 0.38
"""Side of the picture-in-picture map as a fraction of the frame height (274 px at 720p)."""
INSET_MARGIN_FRACTION = 0.02
TRAIL_TOLERANCE_M = 0.01
"""Trail points within 1 cm of the line through their neighbours are not drawn (the path is
mostly straight legs; 1 cm is under a pixel of the chase view's near ground)."""
MAX_GEOMS = 4000
"""Scene geoms: the world's two dozen, six guarded rims of 32 lines, the trail (simplified)."""
INSET_ELEVATION_DEG = -89.9
"""The inset looks straight down (-90 exactly leaves MuJoCo's free camera without an up)."""
INSET_MARGIN_MAP = 1.06
"""The inset frames the map with 3 % of its side to spare on each edge."""
HIDDEN_DEPTH_M = 50.0
"""The inset's background is rendered with the rover this far under the (opaque) ground."""
RENDER_WORKERS = 2
"""Processes that render a film's frames, each a contiguous range of them into its own MP4
segment (joined without re-encoding): the machines this runs on have 2 cores, and software GL
renders one frame on one core."""
MIN_FRAMES_PER_WORKER = 150
"""A worker process costs one to two seconds to start (the interpreter, MuJoCo, the model, a GL
context and its 12 MB ground texture), some 40 frames of 720p: below this many frames each, one
process renders them all."""
ENCODER = ("-preset", "ultrafast", "-crf", "23")
"""libx264 at ``ultrafast``, CRF 23: measured on this film's 720p frames, 8 ms of CPU a frame
against 17 ms at ``veryfast`` (a fifth of a frame's whole cost saved) for a file twice as large
(3 MB for the default episode); the overlay's text stays crisp."""


def _mujoco() -> Any:  # noqa: ANN401 - the mujoco module
    """MuJoCo (extra ``sim``), imported on first use: the one import of it in this module."""
    import mujoco

    return mujoco



def map_frame(world: Any) -> tuple[tuple[float, float], float]:  # noqa: ANN401 - a parsed World
    """Centre ``(x, y)`` and side (m) of the world's ground plane (the map): the largest plane
    collision shape (25 × 25 m around (12.5, 12.5) when there is none)."""
    best = ((12.5, 12.5), 25.0)
    area = -1.0
    for model in world.models.values():
        for link in model.links.values():
            for shape in link.collisions:
                if shape.geometry.kind == "plane":
                    sx, sy = shape.geometry.size[:2]
                    if sx * sy > area:
                        x, y = shape.pose.translation[:2]
                        best, area = ((float(x), float(y)), float(max(sx, sy))), sx * sy
    return best


@dataclass(frozen=True)
class FilmSource:
    """The render-only model of a world (:func:`marsnav.sim.scenery.film_mjcf`), as text and
    texture bytes so that a worker process can build it too, and the map it shows."""

    xml: str
    assets: dict[str, bytes] = field(repr=False)
    rover_prefix: str
    centre: tuple[float, float]
    side_m: float
    ground: GroundPlane | None

    def model(self) -> Any:  # noqa: ANN401 - a mujoco.MjModel
        mujoco = _mujoco()
        return mujoco.MjModel.from_xml_string(self.xml, self.assets)


def film_source(world: Any, size: tuple[int, int]) -> FilmSource:  # noqa: ANN401 - a parsed World
    """The :class:`FilmSource` of a parsed SDF world, for frames up to ``size`` pixels."""
    centre, side = map_frame(world)
    xml, assets, ground = film_mjcf(build_mjcf(world).xml, size)
    return FilmSource(xml, assets, f"{driven_model(world).name}/", centre, side, ground)


def rover_geoms(model: Any, prefix: str) -> list[int]:  # noqa: ANN401 - a mujoco.MjModel
    """The rover's visible geoms (group 0, named ``<prefix>...``)."""
    mujoco = _mujoco()
    return [g for g in range(model.ngeom) if model.geom_group[g] == 0
            and (mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_GEOM, g) or "").startswith(prefix)]


def static_casters(model: Any, prefix: str) -> tuple[Caster, ...]:  # noqa: ANN401 - a mujoco.MjModel
    """Every visible shape but the rover's that stands above the ground (the boulders), as the
    model has them at rest, for their painted shadows."""
    mujoco = _mujoco()
    data = mujoco.MjData(model)
    mujoco.mj_kinematics(model, data)
    rover = set(rover_geoms(model, prefix))
    casters = []
    for g in range(model.ngeom):
        kind = model.geom_type[g]
        if g in rover or model.geom_group[g] != 0 or kind == mujoco.mjtGeom.mjGEOM_PLANE:
            continue
        size, pos, rot = model.geom_size[g], data.geom_xpos[g], data.geom_xmat[g].reshape(3, 3)
        if kind == mujoco.mjtGeom.mjGEOM_BOX:
            caster = Caster((float(pos[0]), float(pos[1])), float(size[0]), float(size[1]),
                            math.atan2(rot[1, 0], rot[0, 0]), float(pos[2] + np.abs(rot[2]) @ size), False)
        else:  # a cylinder's radius, else the bounding sphere's
            radius = float(size[0]) if kind == mujoco.mjtGeom.mjGEOM_CYLINDER else float(model.geom_rbound[g])
            top = float(pos[2] + (size[1] if kind == mujoco.mjtGeom.mjGEOM_CYLINDER else model.geom_rbound[g]))
            caster = Caster((float(pos[0]), float(pos[1])), radius, radius, 0.0, top, True)
        if caster.height_m > 0.05:
            casters.append(caster)
    return tuple(casters)


def film_ground(source: FilmSource, marks: MapMarks) -> NDArray[np.uint8] | None:
    """The ground texels of a film: the regolith with ``marks`` and the shadows painted in."""
    if source.ground is None:
        return None
    casters = static_casters(source.model(), source.rover_prefix)
    return ground_texels(source.ground, lambda rgb, bounds: paint_marks(rgb, bounds, marks, casters, SUN_DIR))


@dataclass(frozen=True)
class FilmScene:
    """What the overlay shows beside the world: the map's marks, the cycles' decisions, the
    rover's trail ``(n, 2)`` (every 0.1 s of sim time), and the title in the top-right corner."""

    marks: MapMarks
    cycles: CycleMarks
    trail: NDArray[np.float64]
    title: str


@dataclass(frozen=True)
class FilmResult:
    """A written film: ``frames`` at ``fps``, ``size`` pixels, showing ``sim_s`` sim seconds at
    ``speed``× in ``film_s`` seconds; ``render_s`` wall seconds to make; the rover's largest move
    between two frames (m, degrees)."""

    path: str
    frames: int
    fps: float
    size: tuple[int, int]
    camera: str
    speed: float
    film_s: float
    sim_s: float
    render_s: float
    largest_step_m: float
    largest_step_deg: float

    def to_dict(self) -> dict[str, Any]:
        return {"path": self.path, "frames": self.frames, "fps": self.fps, "size": list(self.size),
                "camera": self.camera, "speed": self.speed, "film_s": self.film_s, "sim_s": self.sim_s,
                "render_s": self.render_s, "largest_step_m": self.largest_step_m,
                "largest_step_deg": self.largest_step_deg}


class FilmRenderer:
    """Draws the frames of one film (one GL context per view; not thread-safe)."""

    def __init__(self, source: FilmSource, settings: FilmSettings, scene: FilmScene,
                 ground: NDArray[np.uint8] | None = None) -> None:
        self._mujoco = mujoco = _mujoco()
        self.settings, self.scene, self.source = settings, scene, source
        self.model = source.model()
        if source.ground is not None:  # before the renderers: each uploads the textures once
            set_ground(self.model, source.ground, film_ground(source, scene.marks) if ground is None else ground)
        self.data = mujoco.MjData(self.model)
        self.layout = joint_layout(self.model, source.rover_prefix)
        width, height = settings.size
        self.main = mujoco.Renderer(self.model, height=height, width=width, max_geom=MAX_GEOMS)
        self._effects(self.main.scene)
        self.follow_camera = mujoco.MjvCamera()
        self.overview_camera = self._free_camera(OVERVIEW_ELEVATION_DEG, OVERVIEW_DISTANCE_EXTENTS * source.side_m)
        mujoco.mj_kinematics(self.model, self.data)
        self.footprint_m, self.footprint_offset_m, top = self._rover_plan()
        self.arrow_z_m = top + ARROW_CLEARANCE_M
        self.rover_height_m = top
        self._trail_kept = simplify_indices(scene.trail, TRAIL_TOLERANCE_M)
        self.inset_background = None
        side = max(16, round(INSET_FRACTION * height))
        if settings.camera == "both" and side * 2 < width:
            distance = 0.5 * INSET_MARGIN_MAP * source.side_m / math.tan(math.radians(self.model.vis.global_.fovy) / 2)
            camera = self._free_camera(INSET_ELEVATION_DEG, distance)
            self.inset_view = PinholeView.of_camera(np.array(camera.lookat), camera.distance, camera.azimuth,
                                                    camera.elevation, float(self.model.vis.global_.fovy), side, side)
            self.inset_background = self._render_background(camera, side)

    def _effects(self, scene: Any) -> None:  # noqa: ANN401
        flags = self._mujoco.mjtRndFlag
        scene.flags[flags.mjRND_SHADOW] = 0  # drawn shadows instead (marsnav.sim.scenery)
        scene.flags[flags.mjRND_SKYBOX] = 1
        scene.flags[flags.mjRND_FOG] = 0  # MuJoCo fogs the skybox too, into one flat colour
        scene.flags[flags.mjRND_REFLECTION] = 0  # the ground does not reflect; a pass saved

    def _free_camera(self, elevation_deg: float, distance_m: float) -> Any:  # noqa: ANN401
        camera = self._mujoco.MjvCamera()
        (cx, cy), side = self.source.centre, self.source.side_m
        # A camera tilted from the south looks a little south of the centre: perspective
        # enlarges the near edge, and this keeps both edges in the frame.
        offset = 0.02 * side if elevation_deg > -89 else 0.0
        camera.lookat[:] = (cx, cy - offset, 0.0)
        camera.distance = distance_m
        camera.azimuth = 90.0
        camera.elevation = elevation_deg
        return camera

    def _root(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        q = self.data.qpos[self.layout.rover_free:self.layout.rover_free + 7]
        w, x, y, z = q[3:7] / np.linalg.norm(q[3:7])
        yaw = math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
        c, s = math.cos(yaw), math.sin(yaw)
        return np.array(q[:2]), np.array([[c, -s], [s, c]])

    def _rover_plan(self) -> tuple[tuple[float, float], NDArray[np.float64], float]:
        """The rover's plan at rest: half length and half width (m) around the centre of its
        outline, that centre in its root link's frame, and its highest point (m)."""
        model, data = self.model, self.data
        points = []
        for g in rover_geoms(model, self.source.rover_prefix):
            centre, half = model.geom_aabb[g, :3], model.geom_aabb[g, 3:]
            signs = np.array([[a, b, c] for a in (-1, 1) for b in (-1, 1) for c in (-1, 1)])
            points.append((centre + signs * half) @ data.geom_xmat[g].reshape(3, 3).T + data.geom_xpos[g])
        if not points:
            return (0.5, 0.5), np.zeros(2), 0.5
        world = np.concatenate(points)
        origin, rotation = self._root()
        local = (world[:, :2] - origin) @ rotation
        low, high = local.min(axis=0), local.max(axis=0)
        return (float(high[0] - low[0]) / 2, float(high[1] - low[1]) / 2), (low + high) / 2, float(world[:, 2].max())

    def _render_background(self, camera: Any, side: int) -> NDArray[np.uint8]:  # noqa: ANN401
        """The inset's picture without the rover (under the ground)."""
        mujoco = self._mujoco
        renderer = mujoco.Renderer(self.model, height=side, width=side, max_geom=MAX_GEOMS)
        try:
            self._effects(renderer.scene)
            saved = self.data.qpos.copy()
            self.data.qpos[self.layout.rover_free + 2] -= HIDDEN_DEPTH_M
            mujoco.mj_kinematics(self.model, self.data)
            mujoco.mj_camlight(self.model, self.data)
            renderer.update_scene(self.data, camera=camera)
            picture = renderer.render().copy()
            self.data.qpos[:] = saved
            return picture
        finally:
            renderer.close()

    def _trail(self, schedule: FrameSchedule, k: int) -> NDArray[np.float64]:
        n = int(schedule.trail_length[k])
        kept = self._trail_kept[self._trail_kept < n]
        return np.vstack([self.scene.trail[kept], schedule.xy[k][None, :]])

    def frame(self, schedule: FrameSchedule, k: int, aim: NDArray[np.float64], heading: NDArray[np.float64]) -> NDArray[np.uint8]:
        """Frame ``k`` of ``schedule`` (``aim``, ``heading``: :func:`follow_track`)."""
        mujoco = self._mujoco
        self.data.qpos[:] = schedule.qpos[k]
        mujoco.mj_kinematics(self.model, self.data)
        mujoco.mj_camlight(self.model, self.data)
        cycles = self.scene.cycles
        index = int(cycles.index_at(schedule.time_s[k:k + 1])[0]) if len(cycles) else -1
        nominal = cycles.nominal[index] if index >= 0 else None
        filtered = cycles.filtered[index] if index >= 0 else None
        active = bool(cycles.active[index]) if index >= 0 else False
        origin, rotation = self._root()
        yaw = float(schedule.yaw[k])
        rover_centre = origin + rotation @ self.footprint_offset_m
        rover_shadow = cast_shadow(rover_centre, *self.footprint_m, yaw, self.rover_height_m, SUN_DIR)
        trail = self._trail(schedule, k)
        if self.settings.camera == "overview":
            camera, trail_px = self.overview_camera, 3.0
        else:
            camera, trail_px = self.follow_camera, 4.0
            h = float(heading[k])
            camera.lookat[:] = (aim[k, 0] + FOLLOW_LOOKAHEAD_M * math.cos(h),
                                aim[k, 1] + FOLLOW_LOOKAHEAD_M * math.sin(h), 0.3)
            camera.distance = FOLLOW_DISTANCE_M
            camera.azimuth = math.degrees(h)
            camera.elevation = FOLLOW_ELEVATION_DEG
        self.main.update_scene(self.data, camera=camera)
        add_shadow(self.main.scene, rover_shadow)
        add_moving_marks(self.main.scene, trail, schedule.xy[k], self.arrow_z_m, nominal, filtered, active, trail_px)
        frame = self.main.render()
        if self.inset_background is not None:
            inset = draw_inset(self.inset_background, self.inset_view, trail, rover_centre, yaw, self.footprint_m,
                               nominal, filtered, active)
            paste_inset(frame, inset, max(2, round(INSET_MARGIN_FRACTION * frame.shape[0])))
        edge = float(self.scene.marks.nearest_edge_m(schedule.xy[k])[0])
        lines: list[tuple[str, tuple[float, ...] | None]] = [
            (f"t {schedule.time_s[k]:6.1f} s   cycle {index + 1}/{len(cycles)}", None),
            (f"w_nom {_speed(nominal)}", NOMINAL_RGBA),
            (f"w*    {_speed(filtered)}", ACTIVE_RGBA if active else FILTERED_RGBA),
            (f"nearest boulder edge {edge:5.2f} m" if math.isfinite(edge) else "no boulders", None),
        ]
        radius = self.scene.marks.guarded_radius_m
        lines.append((f"guarded disks R = {radius:.2f} m" if radius is not None else "no filter", None))
        badge = ("FILTER ACTIVE", ACTIVE_RGBA) if active else None
        title = f"{self.scene.title}   {self.settings.speed:g}x real time"
        return draw_panel(frame, PanelText(tuple(lines), badge, title))

    def close(self) -> None:
        self.main.close()


def _speed(velocity: NDArray[np.float64] | None) -> str:
    if velocity is None or not np.all(np.isfinite(velocity)):
        return "  -"
    speed = float(np.hypot(*velocity))
    heading = math.degrees(math.atan2(velocity[1], velocity[0])) if speed > 1e-9 else 0.0
    return f"{speed:4.2f} m/s  {heading:+5.0f} deg"


class Mp4Writer:
    """Frames to an H.264 MP4 (``yuv420p``, plays everywhere) through imageio-ffmpeg, encoded
    with :data:`ENCODER` in ffmpeg's own process (so it runs beside the rendering)."""

    def __init__(self, path: str | os.PathLike[str], fps: float) -> None:
        import imageio.v2 as imageio

        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._writer = imageio.get_writer(self.path, fps=fps, codec="libx264", quality=None,
                                          pixelformat="yuv420p", macro_block_size=16,
                                          ffmpeg_log_level="error", output_params=list(ENCODER))
        self.frames = 0

    def write(self, frame: NDArray[np.uint8]) -> None:
        self._writer.append_data(frame)
        self.frames += 1

    def close(self) -> None:
        self._writer.close()

    def __enter__(self) -> Mp4Writer:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def schedule_of(source: FilmSource, states: RecordedStates, settings: FilmSettings) -> tuple[FrameSchedule, JointLayout]:
    """The frame schedule of ``states`` in ``source``'s model (whose joints must be the states')."""
    layout = joint_layout(source.model(), source.rover_prefix)
    if states.qpos.shape[1] != layout.nq:
        raise ValueError(f"recorded states of {states.qpos.shape[1]} joint positions do not fit the "
                         f"world's model ({layout.nq})")
    return frame_schedule(states, layout, settings.fps, settings.speed), layout


def render_range(source: FilmSource, settings: FilmSettings, scene: FilmScene, schedule: FrameSchedule,
                 lo: int, hi: int, path: str | os.PathLike[str], ground: NDArray[np.uint8] | None = None) -> int:
    """Render frames ``[lo, hi)`` of ``schedule`` into the MP4 ``path`` (``ground``: the film's
    ground texels, :func:`film_ground`); the number written."""
    aim, heading = follow_track(schedule)  # of the whole film: a range's camera moves as the film's
    renderer = FilmRenderer(source, settings, scene, ground)
    try:
        with Mp4Writer(path, settings.fps) as writer:
            frame = None
            for k in range(lo, hi):
                # The held ending repeats one instant: drawn once.
                if frame is None or schedule.time_s[k] != schedule.time_s[k - 1]:
                    frame = renderer.frame(schedule, k, aim, heading)
                writer.write(frame)
            return writer.frames
    finally:
        renderer.close()


def _prepare_worker() -> None:
    """A worker's start: one core for its software GL (llvmpipe's own rasteriser threads would
    only contend with the other worker; read when a GL context is made), MuJoCo imported now."""
    os.environ["LP_NUM_THREADS"] = "1"
    _mujoco()


def _worker(job: tuple) -> int:
    return render_range(*job)


def film_pool(workers: int) -> Any:  # noqa: ANN401 - a multiprocessing Pool
    """The worker processes of :func:`make_film`, started now (``spawn``, not ``fork``: the
    parent may hold threads or a GL context a child must not inherit); a context manager."""
    return multiprocessing.get_context("spawn").Pool(workers, initializer=_prepare_worker)


def concatenate(parts: Sequence[Path], path: Path) -> None:
    """Join MP4 segments of one encoding into ``path`` without re-encoding (ffmpeg's concat
    demuxer, stream copy)."""
    import imageio_ffmpeg

    listing = path.with_name(f".{path.name}.parts.txt")
    listing.write_text("".join(f"file '{p.resolve()}'\n" for p in parts), encoding="utf-8")
    try:
        done = subprocess.run([imageio_ffmpeg.get_ffmpeg_exe(), "-loglevel", "error", "-y", "-f", "concat",
                               "-safe", "0", "-i", str(listing), "-c", "copy", "-movflags", "+faststart", str(path)],
                              capture_output=True, text=True, check=False)
    finally:
        listing.unlink(missing_ok=True)
    if done.returncode != 0:
        last = (done.stderr.strip().splitlines() or ["no message"])[-1]
        raise RuntimeError(f"ffmpeg could not join the film's segments into {path}: {last}")


def film_workers(frames: int, available: int | None = None) -> int:
    """How many processes render a film of ``frames`` (:data:`RENDER_WORKERS`,
    :data:`MIN_FRAMES_PER_WORKER`, never more than the cores this process may use)."""
    if available is None:
        available = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)
    return max(1, min(RENDER_WORKERS, available, frames // MIN_FRAMES_PER_WORKER))


def make_film(source: FilmSource, states: RecordedStates, scene: FilmScene, path: str | os.PathLike[str],
              settings: FilmSettings = DEFAULT_FILM, workers: int | None = None,
              ground: NDArray[np.uint8] | None = None, pool: Any = None) -> FilmResult:  # noqa: ANN401
    """Render the film of ``states`` to ``path`` (module docstring), in ``workers`` processes
    (default :func:`film_workers`; ``pool``: a :func:`film_pool` already started, whose size it
    is). ``ground``: the ground texels (:func:`film_ground`, painted here when None)."""
    started = time.perf_counter()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    schedule, _ = schedule_of(source, states, settings)
    count = len(schedule)
    if pool is not None:
        workers = pool._processes  # noqa: SLF001 - multiprocessing has no public size
    workers = film_workers(count) if workers is None else max(1, min(int(workers), count))
    if ground is None:
        ground = film_ground(source, scene.marks)  # painted once, for every worker
    if workers == 1:
        render_range(source, settings, scene, schedule, 0, count, path, ground)
    else:
        bounds = np.linspace(0, count, workers + 1).round().astype(int)
        parts = [path.with_name(f".{path.stem}.part{i}{path.suffix}") for i in range(workers)]
        jobs = [(source, settings, scene, schedule, int(lo), int(hi), str(part), ground)
                for lo, hi, part in zip(bounds[:-1], bounds[1:], parts)]
        try:
            if pool is not None:
                written = pool.map(_worker, jobs)
            else:
                with film_pool(workers) as own:
                    written = own.map(_worker, jobs)
            if sum(written) != count:
                raise RuntimeError(f"the film's workers wrote {sum(written)} frames of {count}")
            concatenate(parts, path)
        finally:
            for part in parts:
                part.unlink(missing_ok=True)
    step_m, step_deg = schedule.largest_step()
    return FilmResult(path=str(path), frames=count, fps=settings.fps, size=settings.size,
                      camera=settings.camera, speed=settings.speed, film_s=count / settings.fps,
                      sim_s=float(states.time_s[-1] - states.time_s[0]), render_s=time.perf_counter() - started,
                      largest_step_m=step_m, largest_step_deg=step_deg)


def film_scene(scenario: Any, boulder_radius_m: float, guarded_radius_m: float | None, source: FilmSource,  # noqa: ANN401
               cycles: CycleMarks, trail: Sequence[tuple[float, float]], title: str) -> FilmScene:
    """The :class:`FilmScene` of a scenario's map (``scenario.boulders``) in ``source``'s world."""
    (cx, cy), side = source.centre, source.side_m
    marks = MapMarks(np.asarray(scenario.boulders, dtype=np.float64).reshape(-1, 2), float(boulder_radius_m),
                     None if guarded_radius_m is None else float(guarded_radius_m),
                     (cx - side / 2, cy - side / 2, cx + side / 2, cy + side / 2))
    return FilmScene(marks, cycles, np.asarray(trail, dtype=np.float64).reshape(-1, 2), title)
