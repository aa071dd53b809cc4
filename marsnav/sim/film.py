"""The film of an episode as data: its settings, the recorded states it is drawn from, and the
frame schedule (which instant each frame shows and where the rover is in it).

Frames are never one per control cycle. The physics records its joint positions every
:func:`state_period_s` (a whole number of physics steps near :data:`STATE_PERIOD_S`); the film
shows the episode at ``speed`` sim seconds per film second, so frame ``k`` is the instant
``t_k = k · speed / fps``, and the rover's pose there is interpolated between the two recorded
states around ``t_k``: positions (free joints, slides) linearly, rotations (free and ball
joints) by spherical linear interpolation of their quaternions, hinge angles along the shorter
way round (DART's states come back through :meth:`Simulation.qpos_at`, whose hinge angles are
wrapped to (-π, π]). Everything here is a pure function of arrays, so the schedule a test checks
is the one the renderer draws (:mod:`marsnav.sim.filmmaker`).

Nothing here imports MuJoCo: :func:`joint_layout` reads a model it is given.
"""

from __future__ import annotations

import argparse
import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

FILM_FPS = 30.0
"""Frames per second of playback: what every player shows smoothly (25 is the least that does)."""
FILM_SIZE = (1280, 720)
"""Frame size (width, height) in pixels: 720p, the smallest size that reads as HD."""
FILM_SPEED = 4.0
"""Sim seconds per film second: the default 46 s episode plays in 11.5 s, and at the rover's
0.5 m/s and 10°/s a frame moves it 0.067 m and 1.3° (the film's smoothness bound is 0.1 m and
2°, :data:`MAX_STEP_M`, :data:`MAX_STEP_DEG`)."""
MAX_FILM_SPEED = 60.0
"""Fastest ``--video-speed``: at 60× and 30 fps a frame moves the rover 1 m, a boulder's radius;
beyond, the film is a slide show again."""
MAX_FILM_FPS = 120.0
"""Highest frame rate: more than any display shows, and every frame costs render time."""
MIN_FILM_SIZE = (16, 16)
MAX_FILM_SIZE = (1920, 1080)
"""Frame size bounds: the encoder's smallest block, and full HD (the offscreen buffer and the
render time grow with the pixels)."""
MAX_STEP_M = 0.1
MAX_STEP_DEG = 2.0
"""The film's smoothness bound at the default settings: the rover moves at most this far (and
turns at most this much) from one frame to the next (``tests/test_film.py`` checks it)."""
STATE_PERIOD_S = 0.02
"""Recorded states are at least this far apart (sim s; :func:`state_period_s` makes it a whole
number of physics steps): 6.7 states per frame at the default speed, 1.7 at 1× real time, so
interpolation never bridges more than a wheel's 0.05 rad or the chassis' 0.2° of motion. A
46 s episode records 2300 states of a dozen numbers (negligible)."""
END_HOLD_S = 1.0
"""The last state stays on screen this long (film s) so the ending can be read."""
CAMERAS = ("follow", "overview", "both")
"""``follow``: a chase camera behind and above the rover; ``overview``: the whole map;
``both``: the chase camera with the overview as a picture-in-picture."""
DEFAULT_CAMERA = "both"
FOLLOW_HEADING_SMOOTHING_S = 1.2
FOLLOW_POSITION_SMOOTHING_S = 0.4
"""Gaussian smoothing (σ, sim s) of the chase camera's heading and aim point: the rover turns in
place at up to 10°/s and its measured yaw wobbles by tenths of a degree; a camera that followed
either exactly would swing and shake. Zero-phase (the film is made after the episode), so the
camera does not lag behind the rover."""


def state_period_s(step_s: float, target_s: float = STATE_PERIOD_S) -> float:
    """The recording period for a physics step: the fewest whole steps that last at least
    ``target_s`` (``record_states`` takes whole steps only)."""
    if not (math.isfinite(step_s) and step_s > 0):
        raise ValueError(f"the physics step must be finite and > 0 s, got {step_s!r}")
    return step_s * max(1, math.ceil(target_s / step_s - 1e-9))


def check_video_speed(speed: float) -> float:
    """``speed`` if it is a film speed (finite, > 0, at most :data:`MAX_FILM_SPEED`), else ValueError."""
    if isinstance(speed, bool) or not isinstance(speed, (int, float)) or not math.isfinite(speed) \
            or not 0 < speed <= MAX_FILM_SPEED:
        raise ValueError(f"must be a finite number > 0 and at most {MAX_FILM_SPEED:g} (sim seconds per film "
                         f"second), got {speed!r}")
    return float(speed)


def video_speed(text: str) -> float:
    """argparse ``type=`` of ``--video-speed``."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a number, got {text!r}") from None
    try:
        return check_video_speed(value)
    except ValueError as error:
        raise argparse.ArgumentTypeError(str(error)) from None


def video_fps(text: str) -> float:
    """argparse ``type=`` of ``--fps``: finite, > 0, at most :data:`MAX_FILM_FPS`."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a number, got {text!r}") from None
    if not (math.isfinite(value) and 0 < value <= MAX_FILM_FPS):
        raise argparse.ArgumentTypeError(f"must be a finite number > 0 and at most {MAX_FILM_FPS:g}, got {text!r}")
    return value


def add_film_arguments(parser: argparse.ArgumentParser) -> None:
    """``--video-speed`` and ``--camera`` (``marsnav sim``, ``marsnav deploy``)."""
    parser.add_argument("--video-speed", type=video_speed, default=FILM_SPEED, metavar="X",
                        help=f"film speed, sim seconds per film second (default {FILM_SPEED:g}: "
                             f"{FILM_SPEED:g}x real time; at most {MAX_FILM_SPEED:g})")
    parser.add_argument("--camera", choices=CAMERAS, default=DEFAULT_CAMERA,
                        help="follow: a chase camera behind the rover; overview: the whole map; "
                             "both (default): the chase camera with the map in a corner")


@dataclass(frozen=True)
class FilmSettings:
    """What a film looks like: ``fps`` frames per second of playback, ``size`` (width, height)
    pixels, ``speed`` sim seconds per film second, ``camera`` one of :data:`CAMERAS`."""

    fps: float = FILM_FPS
    size: tuple[int, int] = FILM_SIZE
    speed: float = FILM_SPEED
    camera: str = DEFAULT_CAMERA

    def __post_init__(self) -> None:
        if not (isinstance(self.fps, (int, float)) and math.isfinite(self.fps) and 0 < self.fps <= MAX_FILM_FPS):
            raise ValueError(f"film fps must be finite, > 0 and at most {MAX_FILM_FPS:g}, got {self.fps!r}")
        width, height = self.size
        if not all(isinstance(v, int) and not isinstance(v, bool) for v in (width, height)) or not (
                MIN_FILM_SIZE[0] <= width <= MAX_FILM_SIZE[0] and MIN_FILM_SIZE[1] <= height <= MAX_FILM_SIZE[1]):
            raise ValueError(f"film size must be whole pixels within {MIN_FILM_SIZE[0]}x{MIN_FILM_SIZE[1]} .. "
                             f"{MAX_FILM_SIZE[0]}x{MAX_FILM_SIZE[1]}, got {self.size!r}")
        try:
            check_video_speed(self.speed)
        except ValueError as error:
            raise ValueError(f"film speed {error}") from None
        if self.camera not in CAMERAS:
            raise ValueError(f"film camera must be one of {', '.join(CAMERAS)}, got {self.camera!r}")

    @property
    def frame_period_s(self) -> float:
        """Sim seconds between two frames."""
        return self.speed / self.fps


DEFAULT_FILM = FilmSettings()
"""The film every command makes unless told otherwise."""


# --- recorded states ------------------------------------------------------------------------------

@dataclass(frozen=True)
class RecordedStates:
    """An episode's recorded joint positions: ``time_s`` ``(n,)`` strictly increasing sim
    seconds, ``qpos`` ``(n, nq)``, ``trail_length`` ``(n,)`` the number of trail points recorded
    by then (the trail is the reference point every 0.1 s)."""

    time_s: NDArray[np.float64]
    qpos: NDArray[np.float64]
    trail_length: NDArray[np.int64]

    def __post_init__(self) -> None:
        t, q, n = self.time_s, self.qpos, self.trail_length
        if t.ndim != 1 or q.ndim != 2 or n.shape != t.shape or q.shape[0] != t.size or t.size == 0:
            raise ValueError(f"recorded states need time (n,), qpos (n, nq) and trail lengths (n,) with "
                             f"n >= 1; got {t.shape}, {q.shape}, {n.shape}")
        if not (np.all(np.isfinite(t)) and np.all(np.isfinite(q))):
            raise ValueError("recorded states must be finite")
        if np.any(np.diff(t) <= 0):
            raise ValueError("recorded states must be in strictly increasing time")

    @classmethod
    def of(cls, states: Sequence[tuple[float, Any, int]]) -> RecordedStates:
        """From ``(time_s, qpos, trail_length)`` tuples (:attr:`Simulation.states`)."""
        if not states:
            raise ValueError("no recorded states: was record_states called?")
        return cls(np.array([s[0] for s in states], dtype=np.float64),
                   np.stack([np.asarray(s[1], dtype=np.float64) for s in states]),
                   np.array([s[2] for s in states], dtype=np.int64))


@dataclass(frozen=True)
class JointLayout:
    """How to interpolate a model's ``qpos``: which entries are positions (linear), hinge angles
    (the shorter way round) and unit quaternions ``(w, x, y, z)`` (spherical); ``rover_free`` is
    the address of the rover's free joint (its root link: ``x y z`` then the quaternion), whose
    pose the schedule reports."""

    nq: int
    linear: tuple[int, ...]
    angles: tuple[int, ...]
    quaternions: tuple[int, ...]
    rover_free: int

    def __post_init__(self) -> None:
        covered = sorted([*self.linear, *self.angles, *(q + i for q in self.quaternions for i in range(4))])
        if covered != list(range(self.nq)):
            raise ValueError(f"joint layout covers qpos entries {covered}, not 0..{self.nq - 1} once each")
        if self.rover_free + 3 not in self.quaternions:
            raise ValueError(f"qpos {self.rover_free} is not the start of a free joint")


def joint_layout(model: Any, rover_prefix: str) -> JointLayout:  # noqa: ANN401 - a mujoco.MjModel
    """The :class:`JointLayout` of a MuJoCo model; the rover's free joint is the one named
    ``<rover_prefix>...`` (``"<model>/"``, :mod:`marsnav.sim.mjcf`'s names)."""
    import mujoco

    linear: list[int] = []
    angles: list[int] = []
    quaternions: list[int] = []
    rover_free = None
    for j in range(model.njnt):
        adr, kind = int(model.jnt_qposadr[j]), int(model.jnt_type[j])
        if kind == mujoco.mjtJoint.mjJNT_FREE:
            linear += [adr, adr + 1, adr + 2]
            quaternions.append(adr + 3)
            name = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_JOINT, j) or ""
            if name.startswith(rover_prefix) and rover_free is None:
                rover_free = adr
        elif kind == mujoco.mjtJoint.mjJNT_BALL:
            quaternions.append(adr)
        elif kind == mujoco.mjtJoint.mjJNT_HINGE:
            angles.append(adr)
        else:
            linear.append(adr)
    if rover_free is None:
        raise ValueError(f"the model has no free joint named {rover_prefix}...: no rover to film")
    return JointLayout(int(model.nq), tuple(linear), tuple(angles), tuple(quaternions), rover_free)


def slerp(q0: NDArray[np.float64], q1: NDArray[np.float64], s: NDArray[np.float64]) -> NDArray[np.float64]:
    """Spherical linear interpolation of unit quaternions ``(m, 4)`` at fractions ``s`` ``(m,)``,
    the shorter way (``q`` and ``-q`` are one rotation)."""
    q0 = q0 / np.linalg.norm(q0, axis=1, keepdims=True)
    q1 = q1 / np.linalg.norm(q1, axis=1, keepdims=True)
    dot = np.sum(q0 * q1, axis=1)
    q1 = np.where(dot[:, None] < 0, -q1, q1)
    dot = np.abs(dot)
    theta = np.arccos(np.clip(dot, -1.0, 1.0))
    sin = np.sin(theta)
    near = sin < 1e-6  # (almost) the same rotation: the linear blend is exact to rounding
    safe = np.where(near, 1.0, sin)
    a = np.where(near, 1.0 - s, np.sin((1.0 - s) * theta) / safe)
    b = np.where(near, s, np.sin(s * theta) / safe)
    out = a[:, None] * q0 + b[:, None] * q1
    return out / np.linalg.norm(out, axis=1, keepdims=True)


def wrap_angle(a: NDArray[np.float64]) -> NDArray[np.float64]:
    """Angles into [-π, π)."""
    return (np.asarray(a) + np.pi) % (2 * np.pi) - np.pi


def interpolate(states: RecordedStates, layout: JointLayout, t: NDArray[np.float64]) -> NDArray[np.float64]:
    """``qpos`` ``(m, nq)`` at the instants ``t`` ``(m,)``, each between the two recorded states
    around it (held at the first and last state outside them)."""
    if states.qpos.shape[1] != layout.nq:
        raise ValueError(f"states of {states.qpos.shape[1]} joint positions do not fit a model of {layout.nq}")
    times, qpos = states.time_s, states.qpos
    t = np.asarray(t, dtype=np.float64)
    if times.size == 1:
        return np.repeat(qpos, t.size, axis=0)
    i = np.clip(np.searchsorted(times, t, side="right") - 1, 0, times.size - 2)
    s = np.clip((t - times[i]) / (times[i + 1] - times[i]), 0.0, 1.0)
    a, b = qpos[i], qpos[i + 1]
    out = np.empty_like(a)
    lin = list(layout.linear)
    out[:, lin] = a[:, lin] + s[:, None] * (b[:, lin] - a[:, lin])
    ang = list(layout.angles)
    out[:, ang] = a[:, ang] + s[:, None] * wrap_angle(b[:, ang] - a[:, ang])
    for q in layout.quaternions:
        out[:, q:q + 4] = slerp(a[:, q:q + 4], b[:, q:q + 4], s)
    return out


def yaw_of(quaternion_wxyz: NDArray[np.float64]) -> NDArray[np.float64]:
    """Heading (rad) of unit quaternions ``(m, 4)``: the rotation's x axis seen from above."""
    w, x, y, z = np.moveaxis(np.asarray(quaternion_wxyz, dtype=np.float64), -1, 0)
    return np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))


# --- the schedule ---------------------------------------------------------------------------------

@dataclass(frozen=True)
class FrameSchedule:
    """Every frame of a film: the sim instant it shows (``time_s`` ``(F,)``, non-decreasing: the
    last instant is held for :data:`END_HOLD_S`), the interpolated ``qpos`` ``(F, nq)`` drawn,
    the rover's root-link position ``xy`` ``(F, 2)`` and heading ``yaw`` ``(F,)`` in it, and the
    trail points recorded by then (``trail_length`` ``(F,)``)."""

    time_s: NDArray[np.float64]
    qpos: NDArray[np.float64]
    xy: NDArray[np.float64]
    yaw: NDArray[np.float64]
    trail_length: NDArray[np.int64]
    fps: float
    speed: float

    def __len__(self) -> int:
        return int(self.time_s.size)

    def largest_step(self) -> tuple[float, float]:
        """The rover's largest move between two consecutive frames: ``(metres, degrees)``."""
        if len(self) < 2:
            return 0.0, 0.0
        moved = np.hypot(*np.diff(self.xy, axis=0).T)
        turned = np.abs(wrap_angle(np.diff(self.yaw)))
        return float(moved.max()), float(np.degrees(turned.max()))


def frame_times(start_s: float, end_s: float, fps: float, speed: float, hold_s: float = END_HOLD_S) -> NDArray[np.float64]:
    """The instants the frames show: every ``speed / fps`` sim s from ``start_s``, the last one
    exactly ``end_s``, then ``end_s`` again for ``hold_s`` film seconds."""
    if not end_s >= start_s:
        raise ValueError(f"a film needs end >= start, got {start_s!r} .. {end_s!r}")
    period = speed / fps
    count = int(math.floor((end_s - start_s) / period + 1e-9)) + 1
    times = start_s + period * np.arange(count)
    if times[-1] < end_s - 1e-9:
        times = np.append(times, end_s)
    return np.concatenate([times, np.full(int(round(hold_s * fps)), end_s)])


def frame_schedule(states: RecordedStates, layout: JointLayout, fps: float = FILM_FPS,
                   speed: float = FILM_SPEED, hold_s: float = END_HOLD_S) -> FrameSchedule:
    """The film's frames over the recorded states (module docstring)."""
    times = frame_times(float(states.time_s[0]), float(states.time_s[-1]), fps, speed, hold_s)
    qpos = interpolate(states, layout, times)
    free = layout.rover_free
    before = np.clip(np.searchsorted(states.time_s, times, side="right") - 1, 0, states.time_s.size - 1)
    return FrameSchedule(time_s=times, qpos=qpos, xy=qpos[:, free:free + 2].copy(),
                         yaw=yaw_of(qpos[:, free + 3:free + 7]), trail_length=states.trail_length[before],
                         fps=float(fps), speed=float(speed))


def gaussian_smooth(values: NDArray[np.float64], sigma_samples: float) -> NDArray[np.float64]:
    """Zero-phase Gaussian smoothing of ``(F,)`` or ``(F, d)`` samples along the first axis (σ in
    samples), the ends held (edge padding), so a still start or end stays still."""
    values = np.asarray(values, dtype=np.float64)
    if sigma_samples <= 0 or len(values) < 2:
        return values.copy()
    radius = int(math.ceil(3 * sigma_samples))
    kernel = np.exp(-0.5 * (np.arange(-radius, radius + 1) / sigma_samples) ** 2)
    kernel /= kernel.sum()
    flat = values.reshape(len(values), -1)
    padded = np.pad(flat, ((radius, radius), (0, 0)), mode="edge")
    out = np.stack([np.convolve(padded[:, c], kernel, mode="valid") for c in range(flat.shape[1])], axis=1)
    return out.reshape(values.shape)


def follow_track(schedule: FrameSchedule) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """The chase camera of each frame: its aim point ``(F, 2)`` and heading ``(F,)`` (rad), the
    rover's position and unwrapped heading smoothed by :data:`FOLLOW_POSITION_SMOOTHING_S` and
    :data:`FOLLOW_HEADING_SMOOTHING_S`."""
    per_frame_s = schedule.speed / schedule.fps
    aim = gaussian_smooth(schedule.xy, FOLLOW_POSITION_SMOOTHING_S / per_frame_s)
    heading = gaussian_smooth(np.unwrap(schedule.yaw), FOLLOW_HEADING_SMOOTHING_S / per_frame_s)
    return aim, heading


# --- what the controller decided ------------------------------------------------------------------

@dataclass(frozen=True)
class CycleMarks:
    """The control cycles' decisions, for the overlay: ``time_s`` ``(n,)`` each cycle's start,
    ``nominal`` ``(n, 2)`` the policy's velocity ``w_nom``, ``filtered`` ``(n, 2)`` the filter's
    ``w*`` (NaN: a cycle without a decision, a stale row of a deployment log), ``active``
    ``(n,)`` where the safety layer changed ``w_nom``."""

    time_s: NDArray[np.float64]
    nominal: NDArray[np.float64]
    filtered: NDArray[np.float64]
    active: NDArray[np.bool_]

    def __post_init__(self) -> None:
        n = self.time_s.shape
        if len(n) != 1 or self.nominal.shape != (*n, 2) or self.filtered.shape != (*n, 2) or self.active.shape != n:
            raise ValueError("cycle marks need time (n,), nominal (n, 2), filtered (n, 2), active (n,)")

    def __len__(self) -> int:
        return int(self.time_s.size)

    @classmethod
    def empty(cls) -> CycleMarks:
        return cls(np.zeros(0), np.zeros((0, 2)), np.zeros((0, 2)), np.zeros(0, dtype=bool))

    @classmethod
    def of_rows(cls, rows: Sequence[tuple[float, Sequence[float], Sequence[float], bool]]) -> CycleMarks:
        """From ``(time_s, w_nom, w*, active)`` per cycle (the closed loop's :class:`Cycle` records)."""
        if not rows:
            return cls.empty()
        return cls(np.array([r[0] for r in rows], dtype=np.float64),
                   np.array([r[1] for r in rows], dtype=np.float64).reshape(-1, 2),
                   np.array([r[2] for r in rows], dtype=np.float64).reshape(-1, 2),
                   np.array([bool(r[3]) for r in rows], dtype=bool))

    @classmethod
    def of_log(cls, records: Sequence[Any], speed_m_s: float) -> CycleMarks:
        """From a rover log's rows (:class:`marsnav.telemetry.log.StepRecord`): ``w_nom`` is the
        logged policy direction at the nominal speed ``speed_m_s``; the final row (the stop on
        arrival) is a cycle like the others."""
        return cls.of_rows([(r.time_s, (speed_m_s * r.policy_dx, speed_m_s * r.policy_dy),
                             (r.filtered_vx_m_s, r.filtered_vy_m_s), bool(r.filter_active) and not r.stale)
                            for r in records])

    def index_at(self, t: NDArray[np.float64]) -> NDArray[np.int64]:
        """The cycle in force at each instant ``t``: the last one started by then (-1 before the first)."""
        return np.searchsorted(self.time_s, np.asarray(t, dtype=np.float64) + 1e-9, side="right") - 1
