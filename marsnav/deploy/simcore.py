"""The logic of the ``sim`` node (the stand-in for Gazebo + ros_gz_bridge), without ROS.

:class:`SimCore` runs one rover under the twists that arrive over ROS, one physics step (tick) at
a time or a whole control period at once, and judges every 1 Hz sample with the closed loop's
:class:`marsnav.loop.tracker.EpisodeTracker` exactly as at F1 and F2. The rover is a
:class:`marsnav.interfaces.Plant` driven as a batch of one, the plant code of F1 and F2: F1's
unicycle behind DiffDrive's limiters (``kinematic``, :class:`DiffDriveUnicyclePlant`) or F2's
:class:`marsnav.sim.plant.PhysicsPlant` on the SDF world (``physics``: MuJoCo; ``dart``: Gazebo's
own engine). Every backend executes a command through
DiffDrive's speed limiters: the physics backends through the world's DiffDrive plugin, the
kinematic one through :class:`marsnav.sim.diff_drive.DiffDrive` with the configuration's limits
(``config.derived.diff_drive``, the numbers the world is written and checked with), so no command,
however large, moves the rover faster than the configured speed and turn rate.

Things a real DiffDrive does not do, on purpose:

* a command takes effect ``latency_s`` after it was received (the transport latency, injected),
  or ``disturbance.command_latency_s`` after it (the configuration's command latency: in lockstep
  the command of a cycle arrives at the period's start, so the previous one acts for the latency
  into each period, as :class:`marsnav.loop.disturbance.DelayedActuation` at F2; switched at the
  physics step nearest it, as F2 does); never both;
* a command older than ``command_timeout_s`` (one control period plus a grace) is treated as
  zero: DiffDrive would hold the last command forever, and the sim must not leave the command
  watchdog as the only safety;
* a non-finite command is treated as zero (DiffDrive would pass a NaN to the wheels);
* :meth:`SimCore.halt` stops the rover for good (a foreign command publisher, see
  :mod:`marsnav.deploy.graph_guard`): every command after it is refused.

The configuration's other disturbances (``config.disturbance``) are the ones of F0–F2, with the
same draws for the same scenario (:mod:`marsnav.loop.disturbance`): every command is executed
scaled by the episode's factors (``speed_scale_error``, ``turn_rate_scale_error``:
:func:`~marsnav.loop.disturbance.actuation_factors`, as ``ScaledActuation``), and
:meth:`SimCore.measured_pose` is the pose the controller is sent, measured by the very
:class:`~marsnav.loop.disturbance.PoseSensor` of F2 (noise, bias, heading noise, dropout) while
the judge keeps the true pose. ``wheel_friction_scale`` is the world file's own
(:func:`friction_problem`).

:class:`PoseFaults` decides which pose messages are dropped or delayed (seeded); :class:`Pacer`
keeps a free-running clock at a real-time factor.
"""

from __future__ import annotations

import math
import time
from collections import deque
from collections.abc import Callable
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any, Protocol

import numpy as np

from marsnav.compose.fidelities import episode_limit
from marsnav.deploy.params import BACKENDS, both_latencies
from marsnav.env.rules import Event
from marsnav.env.scenario import Scenario, ScenarioBatch
from marsnav.interfaces import Command, FloatArray, Plant, Rows
from marsnav.loop.disturbance import actuation_factors, latency_steps, pose_sensor, scaled
from marsnav.loop.plants import UnicyclePlant
from marsnav.loop.tracker import EpisodeBatch, EpisodeTracker
from marsnav.rover_spec import (
    CMD_VEL_TOPIC,
    LEFT_WHEEL_JOINT,
    RIGHT_WHEEL_JOINT,
    WHEEL_RADIUS_M,
    WHEEL_SEPARATION_M,
)
from marsnav.sdf.plugins import DiffDriveParams, SpeedLimits
from marsnav.sdf.reader import read_world
from marsnav.sdf.world import wheel_friction_mismatch
from marsnav.sim.diff_drive import DiffDrive
from marsnav.sim.film import state_period_s as whole_period
from marsnav.sim.plant import PhysicsPlant, engine_loader
from marsnav.sim.timestep import whole_steps
from marsnav.system.config import SystemConfig
from marsnav.system.derived import DiffDriveLimits

ONE = np.array([0])
KINEMATIC_TICK_S = 0.01
"""The kinematic backend's step (s). F1 has no physics step; 10 ms gives a /clock of 100 Hz sim
time when free-running and places a latency or a stale-command stop to the 10 ms."""
REST_SPEED_M_S = 1e-3
"""Below this planar speed (and the same in rad/s of yaw rate) a stopping rover is at rest."""
SOURCES = ("controller", "watchdog")
"""Who sent a command: the controller (motion_command) or the command watchdog's safety stop."""


class SimPlant(Plant, Protocol):
    """A sim-node backend: a :class:`marsnav.interfaces.Plant` (driven by :class:`SimCore` as a
    batch of one) whose advance runs ``dt_s``, which SimCore sets to the span it needs (whole
    physics steps: to the next command taking effect, the next stale-command stop, the next
    period boundary), the way F1 and F2 set it to the control period."""

    dt_s: float
    """The span of the next :meth:`advance` (s)."""


def plant_step_s(plant: SimPlant) -> float:
    """The smallest advance of a sim-node plant (s): the kinematic plant's tick, or the physics
    step of a physics plant's engine (after ``reset``)."""
    tick = getattr(plant, "tick_s", None)
    if tick is None:
        tick = plant.sims[0].timestep_s  # type: ignore[attr-defined]  # PhysicsPlant
    return float(tick)


def diff_drive_params(limits: DiffDriveLimits) -> DiffDriveParams:
    """The DiffDrive plugin's parameters the SDF world is written with for ``limits``
    (:func:`marsnav.sdf.world.write_world`: symmetric velocity and acceleration limits, the lecture
    rover's wheels), for the kinematic backend's limiter."""
    return DiffDriveParams(
        (LEFT_WHEEL_JOINT,), (RIGHT_WHEEL_JOINT,), WHEEL_SEPARATION_M, WHEEL_RADIUS_M,
        SpeedLimits(-limits.linear_velocity_m_s, limits.linear_velocity_m_s,
                    -limits.linear_acceleration_m_s2, limits.linear_acceleration_m_s2),
        SpeedLimits(-limits.angular_velocity_rad_s, limits.angular_velocity_rad_s,
                    -limits.angular_acceleration_rad_s2, limits.angular_acceleration_rad_s2),
        CMD_VEL_TOPIC, 1.0)


class DiffDriveUnicyclePlant:
    """F1's unicycle (:class:`marsnav.loop.plants.UnicyclePlant`) behind DiffDrive's speed
    limiters, stepped ``tick_s`` at a time: the kinematic backend, a
    :class:`marsnav.interfaces.Plant` of ``n`` rovers.

    With ``limits`` (what the sim node always gives it: ``config.derived.diff_drive``) a command
    goes through DiffDrive's speed limiters first (:class:`marsnav.sim.diff_drive.DiffDrive`,
    Gazebo's ``SpeedLimiter``, updated every tick as the physics backends update it every step),
    and the unicycle moves by the limited twist; without them it executes a command exactly as
    F1's plant does (the in-process F1 the tests compare the sim's bookkeeping with). A non-finite
    command is zero. :meth:`trace` is the path of the last advance: every tick while a limiter
    ramps (the path may bend), else its two ends."""

    def __init__(self, n: int, tick_s: float = KINEMATIC_TICK_S, limits: DiffDriveLimits | None = None) -> None:
        self.tick_s = tick_s
        self.dt_s = tick_s
        self.unicycle = UnicyclePlant(n, tick_s)
        self.limits = limits
        self.drives: list[DiffDrive] | None = None if limits is None else [
            DiffDrive(diff_drive_params(limits)) for _ in range(n)]
        self._traces: list[list[tuple[float, float]]] = [[] for _ in range(n)]

    def reset(self, rows: Rows, scenarios: ScenarioBatch, yaw_rad: FloatArray) -> None:
        self.unicycle.reset(rows, scenarios, yaw_rad)
        for r in np.asarray(rows).tolist():
            if self.drives is not None:
                self.drives[r] = DiffDrive(diff_drive_params(self.limits))  # type: ignore[arg-type]
            self._traces[r] = [self._xy(r)]

    def _xy(self, row: int) -> tuple[float, float]:
        return float(self.unicycle.position[row, 0]), float(self.unicycle.position[row, 1])

    def _twist(self, row: int, linear_m_s: float, angular_rad_s: float) -> None:
        self.unicycle.apply(np.array([row]), Command(None, np.array([linear_m_s]), np.array([angular_rad_s])))

    def pose(self, rows: Rows) -> tuple[FloatArray, FloatArray]:
        return self.unicycle.pose(rows)

    def apply(self, rows: Rows, command: Command) -> None:
        if command.linear_m_s is None or command.angular_rad_s is None:
            raise ValueError("the kinematic backend takes a twist (linear, angular); the command has none")
        for r, linear, angular in zip(np.asarray(rows).tolist(), np.asarray(command.linear_m_s).tolist(),
                                      np.asarray(command.angular_rad_s).tolist()):
            if not (math.isfinite(linear) and math.isfinite(angular)):
                linear = angular = 0.0
            if self.drives is None:
                self._twist(r, linear, angular)
            else:
                self.drives[r].command(linear, angular)

    def advance(self, rows: Rows) -> None:
        steps = whole_steps("advance", self.dt_s, self.tick_s)
        for r in np.asarray(rows).tolist():
            drive, kept = None if self.drives is None else self.drives[r], False
            trace = self._traces[r] = [self._xy(r)]
            one = np.array([r])
            for _ in range(steps):
                kept = drive is not None and not drive.steady
                if kept:
                    drive.update(self.tick_s)  # the limited twist of this tick
                    self._twist(r, *drive.limited)
                self.unicycle.advance(one)
                if kept:
                    trace.append(self._xy(r))  # ramping: the path may bend, every tick is kept
            if not kept:
                # Under one steady twist the path is straight (or a turn in place): its end is enough.
                trace.append(self._xy(r))

    def trace(self, rows: Rows) -> list[FloatArray]:
        return [np.asarray(self._traces[r], dtype=np.float64) for r in np.asarray(rows).tolist()]

    def extras(self, rows: Rows) -> dict[str, list[object]]:
        return {}

    def close(self) -> None:
        pass


def make_backend(backend: str, world_file: str | None, state_period_s: float | None = None, *,
                 limits: DiffDriveLimits | None = None) -> SimPlant:
    """The plant of a sim-node backend, for one rover. ``kinematic``:
    :class:`DiffDriveUnicyclePlant`, its commands limited by ``limits`` (the sim node gives it
    ``config.derived.diff_drive``; ``None``: F1's exact, unlimited execution). ``physics``
    (MuJoCo) and ``dart``: F2's :class:`marsnav.sim.plant.PhysicsPlant` on ``world_file`` itself
    (a hand-edited or Gazebo world runs as written; check it with
    :func:`marsnav.sdf.check.check_world` first: it holds DiffDrive's limits), loaded here (a
    missing engine or a bad world fails now, by name); with ``state_period_s`` it records a state
    that often (sim s) for a video."""
    if backend == "kinematic":
        return DiffDriveUnicyclePlant(1, limits=limits)
    if backend not in BACKENDS:
        raise ValueError(f"unknown sim backend {backend!r}; choose from {', '.join(BACKENDS)}")
    if not world_file:
        raise ValueError(f"the {backend} backend needs a world file")
    text = Path(world_file).read_text(encoding="utf-8")
    load = engine_loader("mujoco" if backend == "physics" else "dart")
    loaded = [load(text, str(world_file))]  # the plant's first reset takes it

    def simulation(sdf_text: str, source: str) -> Any:
        return loaded.pop() if loaded else load(sdf_text, str(world_file))

    step_s = float(loaded[0].timestep_s)
    if state_period_s is not None:  # a whole number of this engine's steps (record_states takes no other)
        state_period_s = whole_period(step_s, state_period_s)
    return PhysicsPlant(1, step_s, lambda _scenarios, _i: text, simulation, state_period_s)


@dataclass
class Stop:
    """The command at the wheels became zero while the rover was moving."""

    time_s: float
    """Sim time the zero took effect (s)."""
    reason: str
    """``controller`` (a zero from motion_command), ``watchdog`` (the command watchdog's stop),
    ``stale_command`` (the sim's own rule: the last command grew too old) or the reason of a
    :meth:`SimCore.halt` (``foreign_publisher``)."""
    command_age_s: float
    """Age of the command that was in force (s, since it took effect)."""
    at_rest_s: float | None = None
    """Sim time the rover came to rest after it (None: it did not, before the next command)."""


@dataclass
class _Arrival:
    tick: int
    command: tuple[float, float]
    source: str


class SimCore:
    """One rover's episode under twist commands, judged once per control period.

    Args:
        rover: the rover (see :func:`make_backend`).
        scenario: the episode's scenario (from the checked world file).
        config: the rules and the deployed fidelities' time limit; ``env.dt_s`` must be a whole
            number of the rover's steps.
        initial_yaw_rad: the spawn heading.
        command_timeout_s: treat a command as zero once it has been in force this long (one
            control period plus a grace); ``None``: hold it forever, as DiffDrive does.
        latency_s: every command takes effect this long after it was received (sim time; the
            ``command_latency_ms`` of the sim node). ``ValueError`` when
            ``config.disturbance.command_latency_s`` is set too: both are the one latency at the
            sim (the configuration's takes effect at the step nearest it, this one at the first
            step after it).

    ``config.disturbance`` is applied as at F2 (see the module docstring).
    """

    def __init__(self, plant: SimPlant, scenario: Scenario, config: SystemConfig, initial_yaw_rad: float = 0.0, *,
                 command_timeout_s: float | None = None, latency_s: float = 0.0) -> None:
        self.plant, self.scenario, self.config = plant, scenario, config
        batch = ScenarioBatch.stack([scenario])
        plant.reset(ONE, batch, np.array([float(initial_yaw_rad)]))
        self.tick_s = plant_step_s(plant)
        self.ticks_per_period = whole_steps("env.dt_s", config.env.dt_s, self.tick_s)
        if latency_s < 0 or not math.isfinite(latency_s):
            raise ValueError(f"command latency must be finite and >= 0 s, got {latency_s}")
        disturbance = config.disturbance
        if latency_s > 0 and disturbance.command_latency_s > 0:
            raise ValueError(both_latencies(latency_s * 1000.0, disturbance.command_latency_s))
        self.latency_ticks = (latency_steps(disturbance.command_latency_s, self.tick_s) if disturbance.command_latency_s > 0
                              else math.ceil(latency_s / self.tick_s - 1e-9))
        # The episode's actuation factors and pose sensor: those of F2 for this scenario.
        self._factors = actuation_factors(disturbance, batch)
        self.sensor = pose_sensor(1, config)
        if self.sensor is not None:
            self.sensor.reset(ONE, batch)
        self.poses_reused = 0
        """Measured poses that were the previous measurement again (``disturbance.pose_dropout``)."""
        if command_timeout_s is not None and not (command_timeout_s > 0 and math.isfinite(command_timeout_s)):
            raise ValueError(f"command timeout must be > 0 s, got {command_timeout_s}")
        self.timeout_ticks = None if command_timeout_s is None else _ticks_ceil(command_timeout_s, self.tick_s)
        self.tracker = EpisodeTracker(1, episode_limit(config, "F3"), record_trajectories=True)
        position, yaw = self._pose_arrays()
        self.tracker.start(ONE, batch, position, yaw)
        self.tick = 0
        self.cycles = 0
        self.held = (0.0, 0.0)
        self._held_since = 0
        self._arrivals: deque[_Arrival] = deque()
        self._path: list[tuple[float, float]] = []
        """The reference point's path since the last sample (the plant's traces joined)."""
        self.stops: list[Stop] = []
        self._resting: tuple[Stop, tuple[float, float, float]] | None = None
        self.halted: str | None = None
        """Why :meth:`halt` stopped the rover for good (None: it did not)."""
        self.halted_at_s: float | None = None
        """When it did (sim s)."""

    @property
    def speed_factor(self) -> float:
        """The episode's speed scale (``disturbance.speed_scale_error``; 1 without)."""
        return float(self._factors[0][0])

    @property
    def turn_factor(self) -> float:
        """The episode's turn-rate scale (``disturbance.turn_rate_scale_error``; 1 without)."""
        return float(self._factors[1][0])

    # --- time and pose --------------------------------------------------------------------------
    @property
    def time_s(self) -> float:
        return round(self.tick * self.tick_s, 9)

    def pose(self) -> tuple[float, float, float]:
        position, yaw = self.plant.pose(ONE)
        return float(position[0, 0]), float(position[0, 1]), float(yaw[0])

    def _pose_arrays(self) -> tuple[np.ndarray, np.ndarray]:
        x, y, yaw = self.pose()
        return np.array([[x, y]]), np.array([yaw])

    def measured_pose(self) -> tuple[float, float, float]:
        """The pose the controller is sent for this cycle: the true pose measured by the
        episode's :class:`~marsnav.loop.disturbance.PoseSensor` (the true pose itself when no
        pose error is set). One cycle of the sensor's stream per call: call it once per published
        cycle pose, the first at t = 0, as the closed loop measures once per cycle. A dropped
        measurement (``pose_dropout``) is the previous one again."""
        if self.sensor is None:
            return self.pose()
        position, yaw = self.plant.pose(ONE)
        measured, heading = self.sensor.measure(ONE, position, yaw, self.tracker.boulders[ONE])
        self.poses_reused += int(self.sensor.dropped[0])
        return float(measured[0, 0]), float(measured[0, 1]), float(heading[0])

    @property
    def simulation(self) -> Any | None:
        """The physics engine's simulation of the world (its recorded ``states`` and ``trail``
        for the video); None for the kinematic plant."""
        sims = getattr(self.plant, "sims", None)
        return sims[0] if sims else None

    # --- commands -------------------------------------------------------------------------------
    def receive(self, command: tuple[float, float], source: str = "controller") -> bool:
        """A twist ``(linear, angular)`` arrived now; it takes effect after the latency. A
        non-finite one counts as zero (returns False: the caller says so); after :meth:`halt`
        every command is refused (returns False too)."""
        if source not in SOURCES:
            raise ValueError(f"unknown command source {source!r}")
        if self.halted is not None:
            return False
        finite = all(math.isfinite(v) for v in command)
        twist = (float(command[0]), float(command[1])) if finite else (0.0, 0.0)
        self._arrivals.append(_Arrival(self.tick + self.latency_ticks, twist, source))
        return finite

    def halt(self, reason: str) -> None:
        """Stop the rover now and for good: the command becomes zero at once (no latency), the
        commands still in transit are dropped and every later one is refused. ``reason`` is the
        stop's (e.g. ``foreign_publisher``)."""
        if self.halted is not None:
            return
        self.halted, self.halted_at_s = reason, self.time_s
        self._arrivals.clear()
        self._set((0.0, 0.0), reason)

    @property
    def at_rest(self) -> bool:
        """No stop is still waiting for the rover to come to rest."""
        return self._resting is None

    def _take_effect(self) -> None:
        while self._arrivals and self._arrivals[0].tick <= self.tick:
            arrival = self._arrivals.popleft()
            self._set(arrival.command, arrival.source)

    def _set(self, command: tuple[float, float], reason: str) -> None:
        age_s = (self.tick - self._held_since) * self.tick_s
        moving = self.held != (0.0, 0.0)
        self.held, self._held_since = command, self.tick
        # Executed scaled (disturbance.*_scale_error; factors 1 without), as ScaledActuation at F2.
        self.plant.apply(ONE, scaled(Command(None, np.array([command[0]]), np.array([command[1]])), *self._factors))
        if command != (0.0, 0.0):
            self._resting = None
        elif moving:
            stop = Stop(self.time_s, reason, round(age_s, 9))
            self.stops.append(stop)
            self._resting = (stop, self.pose())

    def _expire(self) -> None:
        if (self.timeout_ticks is not None and self.held != (0.0, 0.0)
                and self.tick - self._held_since >= self.timeout_ticks):
            self._set((0.0, 0.0), "stale_command")

    def _next_break(self, target: int) -> int:
        """The next tick at which something changes (a command takes effect, one expires), so
        that the rover advances in one call up to it."""
        if self._resting is not None:
            return self.tick + 1  # watching the rover come to rest, step by step
        nxt = target
        if self._arrivals:
            nxt = min(nxt, self._arrivals[0].tick)
        if self.timeout_ticks is not None and self.held != (0.0, 0.0):
            nxt = min(nxt, self._held_since + self.timeout_ticks)
        return max(nxt, self.tick + 1)

    def _watch_rest(self, before: tuple[float, float, float]) -> None:
        if self._resting is None:
            return
        x, y, yaw = self.pose()
        speed = math.hypot(x - before[0], y - before[1]) / self.tick_s
        turn = abs(math.remainder(yaw - before[2], 2 * math.pi)) / self.tick_s
        if speed < REST_SPEED_M_S and turn < REST_SPEED_M_S:
            self._resting[0].at_rest_s = round(self.time_s - self.tick_s, 9)
            self._resting = None

    # --- stepping -------------------------------------------------------------------------------
    def advance_to(self, target_tick: int) -> Event | None:
        """Advance to ``target_tick`` or the next period boundary, whichever comes first; the
        sample's outcome when a boundary was reached, else ``None``."""
        boundary = (self.tick // self.ticks_per_period + 1) * self.ticks_per_period
        target = min(target_tick, boundary)
        while self.tick < target:
            self._take_effect()
            self._expire()
            nxt = min(self._next_break(target), target)
            before = self.pose() if self._resting is not None else None
            self._advance(nxt - self.tick)
            self.tick = nxt
            if before is not None:
                self._watch_rest(before)
        return self._sample() if self.tick == boundary else None

    def _advance(self, ticks: int) -> None:
        """The plant, ``ticks`` physics steps on, in one advance; its trace joins the path."""
        start = None if self._path else self.pose()[:2]
        self.plant.dt_s = ticks * self.tick_s
        self.plant.advance(ONE)
        traces = self.plant.trace(ONE)
        points = [start or self._path[-1], self.pose()[:2]] if traces is None else \
            [(float(x), float(y)) for x, y in traces[0]]
        self._path.extend(points if not self._path else points[1:])

    def advance_tick(self) -> Event | None:
        """One physics step (free-running: the clock is published after each)."""
        return self.advance_to(self.tick + 1)

    def run_period(self) -> Event:
        """To the next period boundary (lockstep); returns the sample's outcome."""
        event = self.advance_to(self.tick + self.ticks_per_period)
        assert event is not None
        return event

    def step(self, command: tuple[float, float] | None) -> Event:
        """Receive ``command`` (``None``: none arrived, the last one is held) and run one period."""
        if command is not None:
            self.receive(command)
        return self.run_period()

    def _sample(self) -> Event:
        position, yaw = self._pose_arrays()
        trace = np.asarray(self._path or [self.pose()[:2]], dtype=np.float64)
        twist = Command(None, np.array([self.held[0]]), np.array([self.held[1]]))
        outcome = self.tracker.step(ONE, position, yaw, twist, None, [trace])
        self._path = self._path[-1:]
        self.cycles += 1
        return Event(int(outcome[0]))

    def result(self) -> EpisodeBatch:
        """The episode so far, as every fidelity reports it (interventions are motion_command's
        to count: the sim sees only twists)."""
        found = self.plant.extras(ONE)
        extra = {"contacts": found.get("contacts", np.array([0])),
                 "contact_time_s": found.get("contact_time_s", np.array([0.0])),
                 "contact_events": found.get("contact_events", [[]])}
        return self.tracker.result(ONE, extra=extra)

    def stop_records(self) -> list[dict[str, Any]]:
        return [asdict(s) for s in self.stops]

    def close(self) -> None:
        self.plant.close()


def friction_problem(backend: str, world_file: str | None, config: SystemConfig) -> str | None:
    """Why the sim cannot run ``config.disturbance.wheel_friction_scale`` (None: it can). The
    physics backends run the world file as written, so the file must hold that friction (the
    rule of ``marsnav sim``: :func:`marsnav.sdf.world.wheel_friction_mismatch`; ``marsnav world
    --config`` writes it); the kinematic backend has no wheels on the ground, so a scale other
    than 1 is refused rather than ignored."""
    scale = config.disturbance.wheel_friction_scale
    if scale == 1.0:
        return None
    if backend == "kinematic":
        return (f"disturbance.wheel_friction_scale is {scale:g}, but the kinematic backend (F1 kinematics) "
                "has no wheel friction; use the physics or dart backend, or leave it at 1")
    if not world_file:
        return None  # the backend refuses a missing world itself
    mismatch = wheel_friction_mismatch(read_world(world_file), scale)
    return None if mismatch is None else f"{world_file}: {mismatch}"


def _ticks_ceil(seconds: float, tick_s: float) -> int:
    return max(1, math.ceil(seconds / tick_s - 1e-9))


class PoseFaults:
    """Seeded pose-message faults: drop a fraction, or deliver each pose ``delay_cycles`` late."""

    def __init__(self, drop_fraction: float = 0.0, delay_cycles: int = 0, seed: int = 0) -> None:
        if not (0.0 <= drop_fraction < 1.0):
            raise ValueError(f"drop_fraction must be in [0, 1), got {drop_fraction}")
        if delay_cycles < 0:
            raise ValueError(f"delay_cycles must be >= 0, got {delay_cycles}")
        self.drop_fraction = drop_fraction
        self.delay_cycles = int(delay_cycles)
        self._rng = np.random.default_rng(seed)
        self._queue: deque[tuple[float, float, float]] = deque()
        self.dropped = 0

    def filter(self, pose: tuple[float, float, float], first: bool = False) -> tuple[float, float, float] | None:
        """The pose to publish this cycle, or ``None``. The first pose is never dropped (the
        nodes must learn where the rover is before anything can happen)."""
        self._queue.append(pose)
        if len(self._queue) <= self.delay_cycles:
            return None
        out = self._queue.popleft()
        if not first and self.drop_fraction > 0 and self._rng.random() < self.drop_fraction:
            self.dropped += 1
            return None
        return out


class Pacer:
    """A free-running sim clock against the wall clock: sim time runs ``real_time_factor`` times
    as fast as wall time from :meth:`start` on (a sim that falls behind runs flat out)."""

    def __init__(self, real_time_factor: float, wall: Callable[[], float] = time.monotonic) -> None:
        if not (real_time_factor > 0 and math.isfinite(real_time_factor)):
            raise ValueError(f"real-time factor must be a finite number > 0, got {real_time_factor}")
        self.real_time_factor = real_time_factor
        self._wall = wall
        self._wall0 = 0.0
        self._sim0 = 0.0

    def start(self, sim_s: float) -> None:
        self._wall0, self._sim0 = self._wall(), sim_s

    def due_s(self, lead_s: float = 0.0) -> float:
        """The sim time due ``lead_s`` wall seconds from now (s)."""
        return self._sim0 + (self._wall() + lead_s - self._wall0) * self.real_time_factor

    def ahead_s(self, sim_s: float) -> float:
        """Wall seconds until sim time ``sim_s`` is due (<= 0: it is due or late)."""
        return self._wall0 + (sim_s - self._sim0) / self.real_time_factor - self._wall()

    def achieved(self, sim_s: float) -> float | None:
        """Sim seconds per wall second since :meth:`start`."""
        wall = self._wall() - self._wall0
        return (sim_s - self._sim0) / wall if wall > 0 else None


def contact_dict(contact: Any) -> dict[str, Any]:
    """A physics contact as JSON (time, boulder, link, point, depth)."""
    fields = ("time_s", "boulder", "link", "position", "penetration_m")
    return {f: getattr(contact, f) for f in fields if hasattr(contact, f)}
