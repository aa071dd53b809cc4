"""Disturbances of the closed loop: the pose the stack measures, and the command the rover executes.

The configuration's ``disturbance`` section (:class:`marsnav.system.sections.DisturbanceConfig`)
becomes, by :func:`disturb` (the one place), a *sensor* and *actuation* wrappers:

* :class:`PoseSensor` turns the true pose of the plant into the measured one the decision sees
  (uniform noise in a disk, an adversarial bias away from the nearest constraint, heading noise,
  dropped poses that leave the previous measurement in force);
* :class:`ScaledActuation` wraps a plant and scales every command by a per-episode factor
  (speed and turn rate);
* :class:`DelayedActuation` wraps a plant that can switch commands inside a period
  (:class:`SwitchingPlant`): the previous command acts for the latency, the new one for the rest.

The plant keeps moving the true rover and :class:`marsnav.loop.tracker.EpisodeTracker` judges the
true pose; only the decision is misled. With every setting neutral :func:`disturb` inserts
nothing, so the loop runs exactly the undisturbed code.

**Reproducible draws.** Each scenario gets a 64-bit key from ``SeedSequence(seed)`` and the bits
of its rover start, target and boulder centres (:func:`scenario_keys`), and draw ``k`` of a
scenario is SplitMix64's output ``k`` for that key (:func:`uniform`): random access by (cycle,
channel), so a scenario's disturbances depend on the seed and the scenario only, not on its row,
its batch, which rows are still live, how a campaign is sharded or which other disturbance is
on. Two identical scenarios in one batch get identical draws.

Shapes: ``n`` rovers of ``rows``, ``k`` boulders; metres, radians, seconds.
"""

from __future__ import annotations

from typing import Protocol

import numpy as np
from numpy.typing import NDArray

from marsnav.env.scenario import ScenarioBatch
from marsnav.interfaces import Command, FloatArray, Plant, Rows
from marsnav.loop.plants import wrap_angle
from marsnav.system.config import SystemConfig
from marsnav.system.sections import DisturbanceConfig

# Channels of a scenario's stream: draw k of channel c is the stream's number k·NUM_CHANNELS + c + 1,
# so that turning one disturbance on never shifts the numbers another one reads.
NOISE_RADIUS, NOISE_ANGLE, HEADING, DROPOUT, SPEED_FACTOR, TURN_FACTOR = range(6)
NUM_CHANNELS = 6
SENSOR_CHANNELS = np.arange(DROPOUT + 1)[:, None]
"""The channels :class:`PoseSensor` reads (noise radius and angle, heading, dropout), as ``(c, 1)``."""

_GOLDEN = np.uint64(0x9E3779B97F4A7C15)
_MIX_1 = np.uint64(0xBF58476D1CE4E5B9)
_MIX_2 = np.uint64(0x94D049BB133111EB)
_WALL_NORMALS = np.array([[1.0, 0.0], [-1.0, 0.0], [0.0, 1.0], [0.0, -1.0]])
"""Inward normals of the walls ``x = m``, ``x = L − m``, ``y = m``, ``y = L − m``."""


# --- draws ---------------------------------------------------------------------------------------

def _mix64(z: NDArray[np.uint64]) -> NDArray[np.uint64]:
    """SplitMix64's finaliser (Steele, Lea, Flood 2014): a bijection of 64-bit words whose every
    output bit depends on every input bit. Arithmetic modulo 2⁶⁴."""
    with np.errstate(over="ignore"):
        z = (z ^ (z >> np.uint64(30))) * _MIX_1
        z = (z ^ (z >> np.uint64(27))) * _MIX_2
    return z ^ (z >> np.uint64(31))


def scenario_keys(seed: int, scenarios: ScenarioBatch) -> NDArray[np.uint64]:
    """``(n,)`` one 64-bit key per scenario: the state of ``SeedSequence(seed)`` folded with the
    raw float64 bits of the scenario's rover start, target and boulder centres, one word at a
    time (``h ← mix(h ⊕ word + φ)``), in numpy for the whole batch at once."""
    n = len(scenarios)
    words = np.concatenate([scenarios.rover, scenarios.target,
                            scenarios.boulders.reshape(n, 2 * scenarios.boulders.shape[1])], axis=1)
    bits = np.ascontiguousarray(words, dtype=np.float64).view(np.uint64)
    key = np.full(n, np.random.SeedSequence(seed).generate_state(1, np.uint64)[0], dtype=np.uint64)
    with np.errstate(over="ignore"):
        for word in bits.T:
            key = _mix64((key ^ word) + _GOLDEN)
    return key


def uniform(keys: NDArray[np.uint64], draw: NDArray[np.int64], channel: int | NDArray[np.int64]) -> FloatArray:
    """``(n,)`` numbers uniform in ``[0, 1)``: SplitMix64's output number
    ``draw·NUM_CHANNELS + channel + 1`` of the stream seeded by each key (53 bits each); for
    ``channel`` of shape ``(c, 1)``, ``(c, n)``: those of each channel, in one pass."""
    index = np.asarray(draw, dtype=np.uint64) * np.uint64(NUM_CHANNELS) + np.uint64(channel + 1)
    with np.errstate(over="ignore"):  # the arithmetic is modulo 2⁶⁴ by design
        z = _mix64(np.asarray(keys, dtype=np.uint64) + index * _GOLDEN)
    return (z >> np.uint64(11)).astype(np.float64) * 2.0**-53


def symmetric(u: FloatArray, half_width: float) -> FloatArray:
    """``u`` uniform in ``[0, 1)`` mapped to ``[−half_width, half_width)``."""
    return half_width * (2.0 * u - 1.0)


def disk_offsets(radius_m: float, u_radius: FloatArray, u_angle: FloatArray) -> FloatArray:
    """``(n, 2)`` offsets uniform in the disk of ``radius_m`` (area-uniform: ``r = R·√u``)."""
    r = radius_m * np.sqrt(u_radius)
    angle = 2.0 * np.pi * u_angle
    return r[:, None] * np.stack([np.cos(angle), np.sin(angle)], axis=-1)


# --- geometry --------------------------------------------------------------------------------

def outward_normal(position: FloatArray, boulders: FloatArray, guarded_radius_m: float, map_size_m: float,
                   wall_margin_m: float) -> FloatArray:
    """``(n, 2)`` the unit direction away from the nearest constraint at each ``position``.

    The constraints are the guarded disks (gap ``‖x − c‖ − R``) and the wall margins (gap
    ``x − m``, ``L − m − x`` and the same in ``y``); the nearest is the smallest gap (negative
    inside). Away from a disk is away from its centre (``+x`` for a rover exactly on a centre);
    away from a wall is the wall's inward normal.
    """
    offsets = position[:, None, :] - boulders
    distance = np.hypot(offsets[..., 0], offsets[..., 1])
    x, y = position[:, 0], position[:, 1]
    far = map_size_m - wall_margin_m
    wall_gaps = np.stack([x - wall_margin_m, far - x, y - wall_margin_m, far - y], axis=-1)
    nearest = np.argmin(np.concatenate([distance - guarded_radius_m, wall_gaps], axis=-1), axis=-1)
    # Only the nearest constraint's normal is formed (the campaign's cost is per call, not per flop).
    rows, k = np.arange(len(position)), boulders.shape[1]
    disk = np.minimum(nearest, k - 1)
    offset, gap = offsets[rows, disk], distance[rows, disk]
    disk_normal = np.where((gap > 0.0)[:, None], offset / np.where(gap > 0.0, gap, 1.0)[:, None], np.array([1.0, 0.0]))
    return np.where((nearest < k)[:, None], disk_normal, _WALL_NORMALS[np.maximum(nearest - k, 0)])


# --- the sensor ------------------------------------------------------------------------------

class PoseSensor:
    """The pose the decision measures, from the plant's true pose, for ``n`` rover slots.

    Each :meth:`measure` is one cycle's pose: the true position plus noise uniform in a disk of
    ``pose_noise_m`` plus ``pose_bias_m`` along :func:`outward_normal` of the true position; the
    true heading plus noise uniform in ``±heading_noise_deg``; and with probability
    ``pose_dropout`` (never on an episode's first cycle) no new pose: the previous measurement
    again. So ``|measured − true| ≤ pose_noise_m + pose_bias_m`` on every cycle with a new pose.

    Args:
        n: rover slots.
        config: the disturbance settings.
        guarded_radius_m: the radius the bias keeps away from (the filter's guarded radius).
        map_size_m: side of the square map.
        wall_margin_m: the filter's wall margin.
    """

    def __init__(self, n: int, config: DisturbanceConfig, guarded_radius_m: float, map_size_m: float,
                 wall_margin_m: float) -> None:
        self.config = config
        self.guarded_radius_m = guarded_radius_m
        self.map_size_m = map_size_m
        self.wall_margin_m = wall_margin_m
        self.keys = np.zeros(n, dtype=np.uint64)
        self.cycles = np.zeros(n, dtype=np.int64)
        """Poses measured so far in each slot's episode."""
        self.position = np.zeros((n, 2))
        """The last measured position of each slot."""
        self.yaw = np.zeros(n)
        """The last measured heading of each slot."""
        self.dropped = np.zeros(n, dtype=bool)
        """Where the last :meth:`measure` got no new pose."""

    def reset(self, rows: Rows, scenarios: ScenarioBatch) -> None:
        """Start the episodes of ``scenarios`` in ``rows`` (their keys, a fresh count)."""
        self.keys[rows] = scenario_keys(self.config.seed, scenarios)
        self.cycles[rows] = 0
        self.dropped[rows] = False

    def measure(self, rows: Rows, position: FloatArray, yaw: FloatArray, boulders: FloatArray
                ) -> tuple[FloatArray, FloatArray]:
        """``(measured position (n, 2), measured yaw (n,))`` of the true ``position`` and ``yaw``
        of ``rows`` with their ``boulders (n, k, 2)``; one cycle of each row's stream."""
        c = self.config
        keys, draw = self.keys[rows], self.cycles[rows]
        u = uniform(keys, draw, SENSOR_CHANNELS)  # every channel the sensor reads, in one pass
        measured = np.array(position, dtype=np.float64)
        if c.pose_noise_m > 0.0:
            measured = measured + disk_offsets(c.pose_noise_m, u[NOISE_RADIUS], u[NOISE_ANGLE])
        if c.pose_bias_m > 0.0:
            measured = measured + c.pose_bias_m * outward_normal(position, boulders, self.guarded_radius_m,
                                                                 self.map_size_m, self.wall_margin_m)
        heading = np.array(yaw, dtype=np.float64)
        if c.heading_noise_deg > 0.0:
            heading = wrap_angle(heading + symmetric(u[HEADING], c.heading_noise_rad))
        dropped = np.zeros(len(draw), dtype=bool)
        if c.pose_dropout > 0.0:
            dropped = (draw > 0) & (u[DROPOUT] < c.pose_dropout)
            measured[dropped] = self.position[rows][dropped]
            heading[dropped] = self.yaw[rows][dropped]
        self.position[rows], self.yaw[rows], self.dropped[rows] = measured, heading, dropped
        self.cycles[rows] += 1
        return measured, heading


# --- actuation -------------------------------------------------------------------------------

class SwitchingPlant(Plant, Protocol):
    """A plant that can change its command inside a control period (command latency)."""

    def advance_switching(self, rows: Rows, switch_s: float, command: Command) -> None:
        """Run one period: the held command for ``switch_s`` (``0 ≤ switch_s ≤ dt``), then
        ``command`` (held from then on) for the rest."""
        ...


class _Wrapper:
    """A plant around another: everything the closed loop reads passes through."""

    def __init__(self, plant: Plant) -> None:
        self.plant = plant

    def reset(self, rows: Rows, scenarios: ScenarioBatch, yaw_rad: FloatArray) -> None:
        self.plant.reset(rows, scenarios, yaw_rad)

    def pose(self, rows: Rows) -> tuple[FloatArray, FloatArray]:
        return self.plant.pose(rows)

    def apply(self, rows: Rows, command: Command) -> None:
        self.plant.apply(rows, command)

    def advance(self, rows: Rows) -> None:
        self.plant.advance(rows)

    def trace(self, rows: Rows) -> list[FloatArray] | None:
        return self.plant.trace(rows)

    def extras(self, rows: Rows) -> dict[str, list[object]]:
        return self.plant.extras(rows)

    def close(self) -> None:
        self.plant.close()


def latency_steps(latency_s: float, step_s: float) -> int:
    """The whole number of steps of ``step_s`` nearest a command latency ``latency_s`` (both s):
    where a plant that advances in fixed steps (F2's engines, the ROS graph's sim) switches to
    the new command."""
    return round(latency_s / step_s)


def scaled(command: Command, speed_factor: FloatArray, turn_factor: FloatArray) -> Command:
    """``command`` with its speeds (velocity ``w*`` and forward speed) times ``speed_factor (n,)``
    and its yaw rate times ``turn_factor (n,)``."""
    velocity = None if command.velocity_m_s is None else (
        np.asarray(command.velocity_m_s, dtype=np.float64) * speed_factor[:, None])
    linear = None if command.linear_m_s is None else np.asarray(command.linear_m_s, dtype=np.float64) * speed_factor
    angular = None if command.angular_rad_s is None else (
        np.asarray(command.angular_rad_s, dtype=np.float64) * turn_factor)
    return Command(velocity, linear, angular)


def actuation_factors(config: DisturbanceConfig, scenarios: ScenarioBatch) -> tuple[FloatArray, FloatArray]:
    """``(speed factor (n,), turn factor (n,))`` of the episodes of ``scenarios``: uniform in
    ``[1 − e, 1 + e]`` (``speed_scale_error``, ``turn_rate_scale_error``), draw 0 of each
    scenario's stream (what :class:`ScaledActuation` applies for the episode; the ROS graph's sim
    node applies the same, :class:`marsnav.deploy.simcore.SimCore`)."""
    keys, first = scenario_keys(config.seed, scenarios), np.zeros(len(scenarios), dtype=np.int64)
    return (1.0 + symmetric(uniform(keys, first, SPEED_FACTOR), config.speed_scale_error),
            1.0 + symmetric(uniform(keys, first, TURN_FACTOR), config.turn_rate_scale_error))


class ScaledActuation(_Wrapper):
    """The rover executes every command scaled: speeds by ``speed_factor``, the yaw rate by
    ``turn_factor``, each drawn per rover at the start of its episode uniform in ``[1 − e,
    1 + e]`` (``speed_scale_error``, ``turn_rate_scale_error``) and fixed for the episode."""

    def __init__(self, plant: Plant, n: int, config: DisturbanceConfig) -> None:
        super().__init__(plant)
        self.config = config
        self.speed_factor = np.ones(n)
        self.turn_factor = np.ones(n)

    def reset(self, rows: Rows, scenarios: ScenarioBatch, yaw_rad: FloatArray) -> None:
        super().reset(rows, scenarios, yaw_rad)
        self.speed_factor[rows], self.turn_factor[rows] = actuation_factors(self.config, scenarios)

    def apply(self, rows: Rows, command: Command) -> None:
        self.plant.apply(rows, scaled(command, self.speed_factor[rows], self.turn_factor[rows]))


class DelayedActuation(_Wrapper):
    """Command latency: each command takes effect ``latency_s`` into the period it was sent in;
    until then the previous one acts (at an episode's start, standing still).

    The command of :meth:`apply` is kept and handed to the plant's
    :meth:`SwitchingPlant.advance_switching` by the next :meth:`advance` of the same rows.
    """

    def __init__(self, plant: SwitchingPlant, latency_s: float) -> None:
        if not callable(getattr(plant, "advance_switching", None)):
            raise TypeError(f"{type(plant).__name__} cannot switch commands inside a period "
                            "(advance_switching), so it cannot run disturbance.command_latency_s")
        super().__init__(plant)
        self.switching: SwitchingPlant = plant
        self.latency_s = latency_s
        self._pending: tuple[Rows, Command] | None = None

    def reset(self, rows: Rows, scenarios: ScenarioBatch, yaw_rad: FloatArray) -> None:
        super().reset(rows, scenarios, yaw_rad)
        n = len(scenarios)
        # A standing start: the "previous command" of the first period is no motion.
        self.plant.apply(rows, Command(np.zeros((n, 2)), np.zeros(n), np.zeros(n)))
        self._pending = None

    def apply(self, rows: Rows, command: Command) -> None:
        self._pending = (np.array(rows, dtype=np.intp), command)

    def advance(self, rows: Rows) -> None:
        if self._pending is None:  # no new command: the held one acts for the whole period
            self.plant.advance(rows)
            return
        sent, command = self._pending
        if not np.array_equal(sent, rows):
            raise ValueError(f"the command was sent to rows {sent.tolist()} but rows {np.asarray(rows).tolist()} "
                             "advance; a delayed command is executed by the advance of its own rows")
        self._pending = None
        self.switching.advance_switching(rows, self.latency_s, command)


# --- built from the configuration ---------------------------------------------------------------

def disturb(plant: Plant, n: int, config: SystemConfig) -> tuple[Plant, PoseSensor | None]:
    """The plant the loop drives and the sensor it measures with, under ``config.disturbance``:
    ``plant`` itself and None when every setting is neutral (the undisturbed loop, bit for bit);
    else ``plant`` wrapped in :class:`DelayedActuation` (latency), then :class:`ScaledActuation`
    (scale errors), and a :class:`PoseSensor` when a pose error is set. The bias keeps away from
    the filter's guarded disks and wall margin (without a filter: the env's clearance disks and
    the map's edge). ``wheel_friction_scale`` is not here: it is written into the F2 world
    (:func:`marsnav.sdf.world.world_sdf`)."""
    d = config.disturbance
    driven = plant
    if d.command_latency_s > 0.0:
        driven = DelayedActuation(driven, d.command_latency_s)  # type: ignore[arg-type]
    if d.speed_scale_error > 0.0 or d.turn_rate_scale_error > 0.0:
        driven = ScaledActuation(driven, n, d)
    return driven, pose_sensor(n, config)


def pose_sensor(n: int, config: SystemConfig) -> PoseSensor | None:
    """The :class:`PoseSensor` of ``config.disturbance`` for ``n`` slots, or None when no pose
    error is set (the one that :func:`disturb` inserts, and the ROS graph's sim node measures
    its published poses with): the bias keeps away from the filter's guarded disks and wall
    margin (without a filter: the env's clearance disks and the map's edge)."""
    d = config.disturbance
    if not (d.pose_noise_m > 0.0 or d.pose_bias_m > 0.0 or d.heading_noise_deg > 0.0 or d.pose_dropout > 0.0):
        return None
    radius = config.derived.guarded_radius_m
    return PoseSensor(n, d, config.env.guarded_radius_m if radius is None else radius,
                      config.env.map_size_m, config.derived.wall_margin_m)
